// The rig solve's uncertainty (calib/solve.hpp): the covariance of every camera's intrinsics and
// pose, board poses marginalized, propagated to projections in the world, to the camera poses and
// to the reconstruction rays in the volume box. Checked against the spread of the solution over
// noise re-draws of the same synthetic scene (SynthesizeCornerViews), as
// Solve.ProjectionUncertaintyMatchesTheSpreadOverNoise does for the intrinsics alone.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include "calib_test_models.hpp"
#include "rig_scene.hpp"
#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/calib/solve.hpp"
#include "tomofluid/calib/solve_report.hpp"
#include "tomofluid/calib/synthetic_views.hpp"

namespace tomofluid::calib {
namespace {

using testing::ErrorOf;
using testing::TempDir;
using test::BoardPoses;
using test::Grid;
using test::kTarget;
using test::Specs;
using test::TankVolume;
using test::TwoCameraRig;

constexpr double kPi = 3.14159265358979323846;
// Noise per corner coordinate, px: the refined detector's measured RMS on rendered boards
// (0.02-0.03 px, docs/calibration.md), rounded up.
constexpr double kNoise_px = 0.04;
// Monte-Carlo draws: 16 estimate a standard deviation of 2-3 degrees of freedom to about
// +-12 %, and each draw solves the two-camera rig in ~0.3 s. TOMOFLUID_UNCERTAINTY_DRAWS sets
// another count, for a tighter measurement by hand (docs/calibration.md).
int Draws() {
  const char* text = std::getenv("TOMOFLUID_UNCERTAINTY_DRAWS");
  return text ? std::max(2, std::atoi(text)) : 16;
}
// Predicted and measured sigmas agree within this factor either way. Linearization and the
// draws' own spread account for ~20 %; a missing variance scale (0.04^2), a pose block left out
// (the world figures would equal the intrinsics-only ones, several times smaller) or a wrong
// Jacobian frame would miss by far more.
constexpr double kSigmaFactor = 1.6;

double LargerSigma(const Eigen::Matrix2d& second_moment) {
  return std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(second_moment).eigenvalues()(1));
}

// The same 5 x 5 x 5 grid that RayErrorInBox samples.
std::vector<Eigen::Vector3d> GridPoints(const VolumeBox& box) {
  std::vector<Eigen::Vector3d> points;
  for (int iz = 0; iz < 5; ++iz) {
    for (int iy = 0; iy < 5; ++iy) {
      for (int ix = 0; ix < 5; ++ix) {
        points.push_back(box.min_m + (box.max_m - box.min_m)
                                         .cwiseProduct(Eigen::Vector3d(ix, iy, iz) / 4.0));
      }
    }
  }
  return points;
}

// The spread over noise draws of (a) the second camera's pose relative to the first, (b) where a
// world point projects, (c) where each camera's ray through the true projection of volume points
// passes them, against the reported 1-sigma figures averaged over the draws.
TEST(Uncertainty, PoseProjectionAndRayErrorsMatchTheSpreadOverNoise) {
  const Board board = Grid();
  const std::vector<CameraModel> truth = TwoCameraRig();
  const std::vector<Pose> poses = BoardPoses(board, 14);
  const VolumeBox volume = TankVolume();
  const std::vector<Eigen::Vector3d> points = GridPoints(volume);
  RigSolveOptions options;
  options.volume = volume;
  const int kDraws = Draws();

  // Predicted, averaged over draws.
  double rotation_deg = 0, translation_mm = 0, centre_mm = 0, world_px = 0, own_px = 0,
         range_m = 0;
  std::vector<double> ray_mm(2, 0.0);
  // The same without the correlation of camera 1's intrinsics and pose (cross blocks zeroed).
  double ray_uncorrelated_mm = 0;
  // Measured: sums of squares over draws.
  double rotation_sq = 0, translation_sq = 0, centre_sq = 0;
  std::vector<Eigen::Vector2d> world_deviation, own_deviation;
  std::vector<std::vector<Eigen::Matrix3d>> ray_spread(
      2, std::vector<Eigen::Matrix3d>(points.size(), Eigen::Matrix3d::Zero()));
  std::vector<RigSolveResult> results;
  for (int draw = 0; draw < kDraws; ++draw) {
    SyntheticCornerOptions synth;
    synth.noise_sigma_px = kNoise_px;
    synth.seed = 300 + draw;
    results.push_back(
        SolveRig(board, Specs(truth), SynthesizeCornerViews(board, truth, poses, synth), options));
  }
  for (const RigSolveResult& result : results) {
    const CameraSolveStats& s = result.stats[1];
    rotation_deg += s.pose_uncertainty.rotation_deg / kDraws;
    translation_mm += s.pose_uncertainty.translation_mm / kDraws;
    centre_mm += s.pose_uncertainty.centre_mm / kDraws;
    world_px += s.uncertainty.world_centre_px / kDraws;
    own_px += s.uncertainty.centre_px / kDraws;
    range_m += s.uncertainty.range_m / kDraws;
    for (int c = 0; c < 2; ++c) ray_mm[c] += result.stats[c].ray_uncertainty.mean_mm / kDraws;
    Eigen::MatrixXd uncorrelated = s.covariance;
    uncorrelated.topRightCorner(8, 6).setZero();
    uncorrelated.bottomLeftCorner(6, 8).setZero();
    ray_uncorrelated_mm +=
        RayErrorInBox(result.rig.cameras[1], uncorrelated, volume).mean_mm / kDraws;
  }
  // The world point the centre figures are about: range_m along the centre pixel's ray.
  const CameraModel& true1 = truth[1];
  const Ray axis =
      true1.Unproject(Eigen::Vector2d((true1.width - 1) / 2.0, (true1.height - 1) / 2.0));
  const Eigen::Vector3d p_world = axis.origin + range_m * axis.direction;
  const Eigen::Vector3d p_cam = true1.CamFromWorld() * p_world;
  Eigen::Vector2d q_true;
  ASSERT_TRUE(true1.Project(p_world, &q_true));
  for (const RigSolveResult& result : results) {
    const CameraModel& solved = result.rig.cameras[1];
    const Pose truth_pose = true1.CamFromWorld(), pose = solved.CamFromWorld();
    const double angle_deg =
        Eigen::AngleAxisd(truth_pose.rotation.transpose() * pose.rotation).angle() * 180.0 / kPi;
    rotation_sq += angle_deg * angle_deg;
    translation_sq += (1e3 * (pose.translation - truth_pose.translation)).squaredNorm();
    centre_sq += (1e3 * (solved.CentreInWorld() - true1.CentreInWorld())).squaredNorm();
    Eigen::Vector2d q;
    ASSERT_TRUE(solved.Project(p_world, &q));
    world_deviation.push_back(q - q_true);
    CameraModel own = solved;
    own.rt_cam_from_world = {0, 0, 0, 0, 0, 0};
    ASSERT_TRUE(own.Project(p_cam, &q));
    own_deviation.push_back(q - q_true);
    for (int c = 0; c < 2; ++c) {
      for (size_t i = 0; i < points.size(); ++i) {
        Eigen::Vector2d pixel;
        ASSERT_TRUE(truth[c].Project(points[i], &pixel));
        const Ray ray = result.rig.cameras[c].Unproject(pixel);
        const Eigen::Vector3d to_point = points[i] - ray.origin;
        const Eigen::Vector3d d =
            ray.origin + to_point.dot(ray.direction) * ray.direction - points[i];
        ray_spread[c][i] += 1e6 * d * d.transpose() / kDraws;  // mm^2
      }
    }
  }
  Eigen::Matrix2d world_moment = Eigen::Matrix2d::Zero(), own_moment = Eigen::Matrix2d::Zero();
  for (const Eigen::Vector2d& d : world_deviation) world_moment += d * d.transpose() / kDraws;
  for (const Eigen::Vector2d& d : own_deviation) own_moment += d * d.transpose() / kDraws;

  struct Check {
    const char* what;
    double predicted, measured;
  };
  std::vector<Check> checks = {
      {"cam1 rotation, deg", rotation_deg, std::sqrt(rotation_sq / kDraws)},
      {"cam1 translation, mm", translation_mm, std::sqrt(translation_sq / kDraws)},
      {"cam1 centre, mm", centre_mm, std::sqrt(centre_sq / kDraws)},
      {"cam1 projection of a world point, px", world_px, LargerSigma(world_moment)},
      {"cam1 projection of a camera-frame point, px", own_px, LargerSigma(own_moment)},
  };
  for (int c = 0; c < 2; ++c) {
    double measured = 0;
    for (const Eigen::Matrix3d& m : ray_spread[c]) {
      measured += std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(m).eigenvalues()(2)) /
                  static_cast<double>(points.size());
    }
    checks.push_back({c == 0 ? "cam0 ray error in the volume, mean mm"
                             : "cam1 ray error in the volume, mean mm",
                      ray_mm[c], measured});
  }
  for (const Check& check : checks) {
    std::printf("%-46s predicted %.5f, measured over %d draws %.5f (ratio %.2f)\n", check.what,
                check.predicted, kDraws, check.measured, check.predicted / check.measured);
    EXPECT_GT(check.predicted, check.measured / kSigmaFactor) << check.what;
    EXPECT_LT(check.predicted, check.measured * kSigmaFactor) << check.what;
  }
  // The intrinsics' correlation with the pose matters: without it camera 1's rays would look
  // about twice as uncertain as the prediction that matches the spread (the principal point and
  // the rotation trade).
  std::printf("cam1 ray error without the intrinsics-pose correlation: %.5f mm (ratio %.2f)\n",
              ray_uncorrelated_mm, ray_uncorrelated_mm / checks.back().measured);
  EXPECT_GT(ray_uncorrelated_mm, 1.5 * ray_mm[1]);
}

// The reference camera defines the world: its pose has no uncertainty, and its world figures are
// its intrinsics-only ones. The ray error in voxels is the error in mm over the voxel size, and
// grows as the square root of the covariance. The report carries every figure, readable as YAML.
TEST(Uncertainty, RayErrorInVoxelsAndTheReport) {
  const Board board = Grid();
  const std::vector<CameraModel> truth = TwoCameraRig();
  SyntheticCornerOptions synth;
  synth.noise_sigma_px = kNoise_px;
  RigSolveOptions options;
  options.volume = TankVolume();
  const std::vector<RigView> views =
      SynthesizeCornerViews(board, truth, BoardPoses(board, 14), synth);
  const RigSolveResult result = SolveRig(board, Specs(truth), views, options);
  ASSERT_TRUE(result.rig.volume.has_value());
  EXPECT_EQ(result.rig.volume->voxel_size_m, options.volume->voxel_size_m);

  const CameraSolveStats& reference = result.stats[0];
  ASSERT_EQ(reference.covariance.rows(), 8 + 6);
  EXPECT_EQ(reference.covariance.bottomRightCorner(6, 6).norm(), 0.0);
  EXPECT_EQ(reference.pose_uncertainty.rotation_deg, 0.0);
  EXPECT_EQ(reference.pose_uncertainty.translation_mm, 0.0);
  EXPECT_DOUBLE_EQ(reference.uncertainty.world_centre_px, reference.uncertainty.centre_px);
  EXPECT_GT(result.stats[1].pose_uncertainty.rotation_deg, 0.0);

  for (int c = 0; c < 2; ++c) {
    SCOPED_TRACE(c);
    const CameraModel& camera = result.rig.cameras[c];
    const Eigen::MatrixXd& covariance = result.stats[c].covariance;
    const RayUncertainty& reported = result.stats[c].ray_uncertainty;
    EXPECT_EQ(reported.box, "volume");
    EXPECT_EQ(reported.points, 125);  // the whole cube is in view of both cameras
    VolumeBox box = *options.volume;
    const RayUncertainty at_1mm = RayErrorInBox(camera, covariance, box);
    EXPECT_DOUBLE_EQ(at_1mm.mean_mm, reported.mean_mm);
    EXPECT_DOUBLE_EQ(at_1mm.worst_voxels, reported.worst_voxels);
    box.voxel_size_m = 0.25e-3;
    const RayUncertainty at_quarter = RayErrorInBox(camera, covariance, box);
    EXPECT_DOUBLE_EQ(at_quarter.mean_mm, at_1mm.mean_mm);
    EXPECT_NEAR(at_quarter.mean_voxels, 4 * at_1mm.mean_voxels, 1e-12 * at_1mm.mean_voxels);
    EXPECT_NEAR(at_quarter.worst_voxels, 4 * at_1mm.worst_voxels, 1e-12 * at_1mm.worst_voxels);
    EXPECT_NEAR(at_1mm.mean_voxels, at_1mm.mean_mm, 1e-12);  // 1 mm voxels
    const RayUncertainty scaled = RayErrorInBox(camera, 4.0 * covariance, box);
    EXPECT_NEAR(scaled.mean_mm, 2 * at_1mm.mean_mm, 1e-9 * at_1mm.mean_mm);
    EXPECT_GE(at_1mm.worst_mm, at_1mm.mean_mm);
    box.voxel_size_m = 0;
    EXPECT_TRUE(std::isnan(RayErrorInBox(camera, covariance, box).mean_voxels));
    // A box behind the camera: no point in view.
    VolumeBox behind = *options.volume;
    behind.min_m = camera.CentreInWorld() - 0.6 * camera.Unproject({511.5, 511.5}).direction -
                   Eigen::Vector3d::Constant(0.01);
    behind.max_m = behind.min_m + Eigen::Vector3d::Constant(0.02);
    EXPECT_EQ(RayErrorInBox(camera, covariance, behind).points, 0);
  }
  EXPECT_EQ(ErrorOf([&] {
              RayErrorInBox(result.rig.cameras[0], Eigen::MatrixXd(3, 3), TankVolume());
            }),
            "RayErrorInBox: camera 'cam0': covariance 3 x 3, expected 14 x 14 (intrinsics, "
            "rt_cam_from_world)");

  TempDir dir("uncertainty_report");
  WriteCalibReport(result, {}, dir / "calib-report.yaml");
  const YAML::Node report = YAML::LoadFile(dir / "calib-report.yaml");
  for (int c = 0; c < 2; ++c) {
    const YAML::Node camera = report["cameras"][c];
    const CameraSolveStats& s = result.stats[c];
    EXPECT_NEAR(camera["pose_uncertainty"]["rotation_deg"].as<double>(),
                s.pose_uncertainty.rotation_deg, 1e-6);
    EXPECT_NEAR(camera["projection_uncertainty"]["world_worst_px"].as<double>(),
                s.uncertainty.world_worst_px, 1e-5);
    EXPECT_EQ(camera["ray_uncertainty"]["box"].as<std::string>(), "volume");
    EXPECT_EQ(camera["ray_uncertainty"]["points"].as<int>(), 125);
    EXPECT_NEAR(camera["ray_uncertainty"]["worst_voxels"].as<double>(),
                s.ray_uncertainty.worst_voxels, 1e-4);
    EXPECT_NEAR(camera["ray_uncertainty"]["voxel_size_m"].as<double>(), 1e-3, 1e-9);
  }

  // Without a volume the rays are judged in the box of the board corners, in mm only; an invalid
  // volume is refused.
  options.volume.reset();
  const RigSolveResult boards = SolveRig(board, Specs(truth), views, options);
  EXPECT_FALSE(boards.rig.volume.has_value());
  EXPECT_EQ(boards.stats[1].ray_uncertainty.box, "boards");
  EXPECT_GT(boards.stats[1].ray_uncertainty.points, 0);
  EXPECT_GT(boards.stats[1].ray_uncertainty.mean_mm, 0.0);
  EXPECT_TRUE(std::isnan(boards.stats[1].ray_uncertainty.mean_voxels));
  options.volume = TankVolume();
  options.volume->voxel_size_m = -1;
  EXPECT_EQ(options.Check().rfind("RigSolveOptions::volume: ", 0), 0u) << options.Check();
}

}  // namespace
}  // namespace tomofluid::calib
