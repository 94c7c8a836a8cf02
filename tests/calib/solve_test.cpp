// The rig solve on synthetic corners with exact ground truth: the true projections of board
// corners through known cameras plus Gaussian noise (SynthesizeCornerViews). The rendered-image
// path (render, detect, solve through the CLI) is calib_solve_cli_test.cpp's.
#include <cmath>
#include <random>
#include <set>
#include <tuple>
#include <string>
#include <vector>

#include <ceres/gradient_checker.h>
#include <fmt/format.h>
#include <gtest/gtest.h>

#include "calib_internal.hpp"
#include "calib_targets.hpp"
#include "calib_test_models.hpp"
#include "reprojection_cost.hpp"
#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/board_render.hpp"
#include "tomofluid/calib/rendered_rig.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/calib/solve.hpp"
#include "tomofluid/calib/solve_report.hpp"
#include "tomofluid/calib/synthetic_views.hpp"

namespace tomofluid::calib {
namespace {

using testing::ErrorOf;
using testing::TempDir;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

Board OurGrid() {
  Board board;
  board.tag_cols = 7, board.tag_rows = 5, board.tag_size_m = 0.025;
  return board;
}

// A 6 x 4 grid of 12 mm tags (0.14 x 0.09 m) for the narrow fields of long and telecentric lenses.
Board SmallBoard() {
  Board board;
  board.tag_cols = 6, board.tag_rows = 4, board.tag_size_m = 0.012;
  return board;
}

// A 1024 x 1024 camera at the world origin.
CameraModel SquareCamera(const std::string& name, const std::string& model,
                         const std::vector<double>& intrinsics) {
  CameraModel camera;
  camera.name = name;
  camera.width = camera.height = 1024;
  camera.lensmodel = model;
  camera.intrinsics = intrinsics;
  return camera;
}

// The tank rig of issue 4 (rendered_rig.hpp): cameras at 0, 45 and 90 deg around a volume
// centred 0.6 m in front of camera 0 (world = camera 0's frame), OPENCV8, 1024 x 1024.
const Eigen::Vector3d kTankCentre = TankCentre();
std::vector<CameraModel> TankRig() { return TankRigCameras(); }
std::vector<Pose> WavedBoard(const Board& board, int count, uint64_t seed) {
  return WaveBoardThroughTank(board, count, seed);
}

std::vector<RigCameraSpec> SpecsOf(const std::vector<CameraModel>& cameras, const std::string& model) {
  std::vector<RigCameraSpec> specs;
  for (const CameraModel& c : cameras) specs.push_back({c.name, c.width, c.height, model});
  return specs;
}

double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() / kDeg;
}

// Issue 4's accuracy targets (calib_targets.hpp).
using test::kRmsRelTol;
using test::kRotationTol_deg;
using test::kTranslationTol_m;

// Noise per corner coordinate, px: above the refined detector's worst measured RMS on rendered
// boards (0.034 px, docs/calibration.md). At 0.06 px a camera translation came out 0.2025 mm off
// in one of 8 scenes (target 0.2 mm).
constexpr double kNoise_px = 0.04;

void ExpectRigMatches(const std::vector<CameraModel>& truth, const RigSolveResult& result) {
  ASSERT_EQ(result.rig.cameras.size(), truth.size());
  const Pose world_from_cam0 = truth[0].CamFromWorld().Inverse();  // truth's world is cam0 here
  for (size_t c = 0; c < truth.size(); ++c) {
    const CameraModel& t = truth[c];
    const CameraModel& s = result.rig.cameras[c];
    SCOPED_TRACE(t.name);
    test::ExpectIntrinsicsWithinTargets(t, s);
    const Pose true_cam_from_cam0 = t.CamFromWorld() * world_from_cam0;
    const Pose solved = s.CamFromWorld();
    const double angle = AngleDeg(true_cam_from_cam0.rotation, solved.rotation);
    const double shift = (true_cam_from_cam0.translation - solved.translation).norm();
    const CameraSolveStats& stats = result.stats[c];
    std::printf("%s: f %.3f %.3f (true %.1f %.1f), c %.3f %.3f (true %.2f %.2f), rotation %.5f deg, "
                "translation %.4f mm, RMS %.4f px over %d corners in %d views, %d dropped\n",
                t.name.c_str(), s.intrinsics[0], s.intrinsics[1], t.intrinsics[0], t.intrinsics[1],
                s.intrinsics[2], s.intrinsics[3], t.intrinsics[2], t.intrinsics[3], angle,
                shift * 1e3, stats.rms_px, stats.corners, stats.views, stats.dropped);
    EXPECT_LT(angle, kRotationTol_deg);
    EXPECT_LT(shift, kTranslationTol_m);
    EXPECT_NEAR(stats.rms_px, kNoise_px, kRmsRelTol * kNoise_px);
  }
}

TEST(Solve, ThreeCamerasOpenCv8FromNoisyCorners) {
  const Board board = OurGrid();
  const std::vector<CameraModel> truth = TankRig();
  SyntheticCornerOptions synth;
  synth.noise_sigma_px = kNoise_px;
  // 36 poses: over 10 scenes (seeds 1-10) the worst camera errors measured 0.014 deg and
  // 0.10 mm (at 0.06 px noise, 0.013 % in focal length); with 24 poses and 0.06 px noise the
  // 90 deg camera, which sees fewest poses, missed the 0.02 deg and 0.2 mm targets.
  const std::vector<RigView> views = SynthesizeCornerViews(board, truth, WavedBoard(board, 36, 7), synth);
  // The scene must be what the test claims: partial boards and poses shared by cameras.
  int partial = 0;
  for (const RigView& v : views) partial += v.corners.size() < static_cast<size_t>(board.NumCorners());
  std::printf("%zu views, %d of them partial boards\n", views.size(), partial);
  EXPECT_GT(partial, 15);
  ASSERT_EQ(CameraIslands(3, views).size(), 1u);

  const RigSolveResult result = SolveRig(board, SpecsOf(truth, "LENSMODEL_OPENCV8"), views);
  EXPECT_TRUE(result.converged) << result.ceres_summary;
  ExpectRigMatches(truth, result);
  // Gaussian noise has no 5-sigma corners to speak of (4e-6 of them).
  EXPECT_LE(result.dropped.size(), 2u);
}

TEST(Solve, OutliersAreDroppedAndReported) {
  const Board board = OurGrid();
  const std::vector<CameraModel> truth = TankRig();
  SyntheticCornerOptions synth;
  synth.noise_sigma_px = kNoise_px;
  synth.seed = 3;
  std::vector<RigView> views = SynthesizeCornerViews(board, truth, WavedBoard(board, 36, 11), synth);
  // Plant 12 outliers of 1-6 px (a grazing-angle bias is up to 2.7 px, a misdecoded corner more)
  // in different views.
  std::mt19937_64 rng(5);
  std::set<std::tuple<std::string, int, int>> planted;
  for (size_t i = 0; planted.size() < 12; i += 3) {
    RigView& v = views[i % views.size()];
    TagCorner& corner = v.corners[(7 * i) % v.corners.size()];
    if (planted.count({v.image, corner.tag_id, corner.corner})) continue;
    const double size = 1.0 + 5.0 * std::uniform_real_distribution<double>(0, 1)(rng);
    const double angle = std::uniform_real_distribution<double>(0, 2 * kPi)(rng);
    corner.pixel += size * Eigen::Vector2d(std::cos(angle), std::sin(angle));
    planted.insert({v.image, corner.tag_id, corner.corner});
  }
  const RigSolveResult result = SolveRig(board, SpecsOf(truth, "LENSMODEL_OPENCV8"), views);
  std::set<std::tuple<std::string, int, int>> dropped;
  for (const DroppedCorner& d : result.dropped) dropped.insert({d.image, d.tag_id, d.corner});
  for (const auto& p : planted) {
    EXPECT_TRUE(dropped.count(p)) << std::get<0>(p) << " tag " << std::get<1>(p) << " corner "
                                  << std::get<2>(p) << " was planted but not dropped";
  }
  // Beyond the planted ones, only what 5 sigma of Gaussian noise leaves.
  EXPECT_LE(dropped.size(), planted.size() + 2);
  ExpectRigMatches(truth, result);

  // The report names them.
  TempDir dir("solve_report");
  WriteCalibReport(result, {"a note"}, dir / "calib-report.yaml");
  const std::string report = testing::ReadText(dir / "calib-report.yaml");
  const auto& first = *planted.begin();
  EXPECT_NE(report.find(fmt::format("image: \"{}\", tag: {}, corner: {}", std::get<0>(first),
                                    std::get<1>(first), std::get<2>(first))),
            std::string::npos)
      << report;
  EXPECT_NE(report.find("a note"), std::string::npos);
}

// The mrcal Jacobians wrapped for Ceres, against central differences, for every model the solve
// fits, at a point off the optical axis, with one and two pose blocks.
TEST(Solve, ReprojectionJacobiansMatchNumericalDifferences) {
  const std::vector<CameraModel> models = {test::Pinhole(),    test::OpenCv4(), test::OpenCv5(),
                                           test::OpenCv8(),    test::OpenCv12(), test::Stereographic(),
                                           test::Splined()};
  const Eigen::Vector3d p_board(0.04, -0.03, 0.0);
  const std::vector<double> rt_world_from_board = {0.3, -0.2, 0.1, 0.02, 0.05, 0.3};
  const std::vector<double> rt_cam_from_board = {0.25, -0.35, 0.12, 0.12, -0.04, 1.4};
  const std::array<double, 6> some_pose = test::SomePose();
  std::vector<double> rt_cam_from_world(some_pose.begin(), some_pose.end());
  ceres::NumericDiffOptions numeric;
  const std::vector<const ceres::Manifold*>* kNoManifolds = nullptr;  // plain Euclidean blocks
  // mrcal's analytic gradients against central differences: relative agreement to 1e-5. Ceres'
  // relative error divides by the entry itself, and central differences of entries ~1e-8 (the
  // OPENCV12 thin-prism terms) carry ~1e-13 absolute noise, ~2e-6 relative (measured).
  constexpr double kRelativeTolerance = 1e-5;
  for (const CameraModel& camera : models) {
    SCOPED_TRACE(camera.lensmodel);
    mrcal_lensmodel_t lensmodel;
    ASSERT_EQ(internal::ParseLensModel(camera.lensmodel, &lensmodel), "");
    std::vector<double> intrinsics = camera.intrinsics;
    for (int num_poses = 1; num_poses <= 2; ++num_poses) {
      std::unique_ptr<ceres::CostFunction> cost(internal::MakeMrcalReprojectionCost(
          lensmodel, num_poses, p_board, Eigen::Vector2d(300.0, 200.0)));
      std::vector<double*> blocks = {intrinsics.data()};
      if (num_poses == 1) {
        blocks.push_back(const_cast<double*>(rt_cam_from_board.data()));
      } else {
        blocks.push_back(rt_cam_from_world.data());
        blocks.push_back(const_cast<double*>(rt_world_from_board.data()));
      }
      ceres::GradientChecker checker(cost.get(), kNoManifolds, numeric);
      ceres::GradientChecker::ProbeResults probe;
      EXPECT_TRUE(checker.Probe(blocks.data(), kRelativeTolerance, &probe))
          << num_poses << " poses: " << probe.error_log;
      // Not vacuous: the residual is finite and depends on every block.
      EXPECT_TRUE(std::isfinite(probe.residuals[0]) && std::isfinite(probe.residuals[1]));
      for (const auto& j : probe.jacobians) EXPECT_GT(j.norm(), 0.0);
    }
  }
  // The orthographic cost is autodiff; check it too (a wrong formula would still differentiate).
  std::vector<double> ortho = {2000.0, 2010.0, 79.5, 119.5, 3.0, -20.0};  // k1, k2 in m^-2, m^-4
  std::unique_ptr<ceres::CostFunction> cost(
      internal::MakeOrthographicReprojectionCost(6, 2, p_board, Eigen::Vector2d(50.0, 60.0)));
  std::vector<double*> blocks = {ortho.data(), rt_cam_from_world.data(),
                                 const_cast<double*>(rt_world_from_board.data())};
  // Central differences by hand: on this cost (with k1, k2) Ceres 2.1's GradientChecker reported
  // numeric translation derivatives 5 % off (2161 against 2056) while its own rotation columns
  // and central differences of the very same Evaluate() at its step (1e-7) agree with autodiff to
  // 1e-10 relative; unexplained, so the check is explicit here.
  Eigen::Vector2d value;
  std::vector<Eigen::Matrix<double, 2, 6, Eigen::RowMajor>> jacobians(3);
  double* jacobian_ptrs[3] = {jacobians[0].data(), jacobians[1].data(), jacobians[2].data()};
  ASSERT_TRUE(cost->Evaluate(blocks.data(), value.data(), jacobian_ptrs));
  for (int b = 0; b < 3; ++b) {
    for (int j = 0; j < 6; ++j) {
      double* x = blocks[b] + j;
      const double saved = *x, step = 1e-6 * std::max(1.0, std::abs(saved));
      Eigen::Vector2d plus, minus;
      *x = saved + step;
      cost->Evaluate(blocks.data(), plus.data(), nullptr);
      *x = saved - step;
      cost->Evaluate(blocks.data(), minus.data(), nullptr);
      *x = saved;
      const Eigen::Vector2d numeric_column = (plus - minus) / (2 * step);
      for (int r = 0; r < 2; ++r) {
        EXPECT_NEAR(jacobians[b](r, j), numeric_column[r],
                    kRelativeTolerance * std::max(1.0, std::abs(numeric_column[r])))
            << "block " << b << " row " << r << " column " << j;
      }
    }
  }
  struct {
    double residuals[2];
  } probe{{value.x(), value.y()}};
  // And its value is the camera model's projection.
  CameraModel camera = test::Orthographic();
  camera.intrinsics = ortho;
  camera.rt_cam_from_world = {rt_cam_from_world[0], rt_cam_from_world[1], rt_cam_from_world[2],
                              rt_cam_from_world[3], rt_cam_from_world[4], rt_cam_from_world[5]};
  Eigen::Vector2d pixel;
  std::array<double, 6> rt_wb;
  std::copy(rt_world_from_board.begin(), rt_world_from_board.end(), rt_wb.begin());
  ASSERT_TRUE(camera.Project(Pose::FromRt(rt_wb) * p_board, &pixel));
  EXPECT_NEAR(probe.residuals[0], pixel.x() - 50.0, 1e-9);
  EXPECT_NEAR(probe.residuals[1], pixel.y() - 60.0, 1e-9);
}

TEST(Solve, CamerasThatShareNoBoardPoseAreNamed) {
  const Board board = OurGrid();
  const std::vector<CameraModel> truth = TankRig();
  std::vector<RigView> views = SynthesizeCornerViews(board, truth, WavedBoard(board, 20, 7));
  // cam2 saw the board only at instants no other camera saw it.
  std::vector<RigView> kept;
  for (RigView v : views) {
    if (v.camera == 2) v.time += 1000;
    kept.push_back(std::move(v));
  }
  EXPECT_EQ(ErrorOf([&] { SolveRig(board, SpecsOf(truth, "LENSMODEL_OPENCV8"), kept); }),
            "cameras {cam2} share no board pose with {cam0, cam1}");
  const auto islands = CameraIslands(3, kept);
  ASSERT_EQ(islands.size(), 2u);
  EXPECT_EQ(islands[0], (std::vector<int>{0, 1}));
}

TEST(Solve, TooFewViewsForTheModel) {
  const Board board = OurGrid();
  const std::vector<CameraModel> truth = TankRig();
  std::vector<RigView> views = SynthesizeCornerViews(board, truth, WavedBoard(board, 20, 7));
  std::vector<RigView> kept;
  int cam1_views = 0;
  for (const RigView& v : views) {
    if (v.camera == 1 && ++cam1_views > 2) continue;
    kept.push_back(v);
  }
  EXPECT_EQ(ErrorOf([&] { SolveRig(board, SpecsOf(truth, "LENSMODEL_OPENCV8"), kept); }),
            "camera 'cam1': 2 board view(s) with >= 8 corners (LENSMODEL_OPENCV8 needs >= 3)");
}

// The solve's outputs: rig.yaml reads back (as `tomofluid recon` reads it) to the very same
// numbers, and so do the .cameramodel files, at full precision.
TEST(Solve, OutputsReadBackAtFullPrecision) {
  const Board board = OurGrid();
  const std::vector<CameraModel> truth = TankRig();
  const std::vector<RigView> views = SynthesizeCornerViews(board, truth, WavedBoard(board, 14, 21));
  const RigSolveResult result = SolveRig(board, SpecsOf(truth, "LENSMODEL_OPENCV8"), views);
  TempDir dir("solve_outputs");
  const std::vector<std::string> written = SaveRigSolve(result, {}, dir.path());
  EXPECT_EQ(written.size(), 5u);  // rig.yaml, 3 .cameramodel, calib-report.yaml
  const Rig rig = LoadRig(dir / "rig.yaml");
  ASSERT_EQ(rig.cameras.size(), 3u);
  for (size_t c = 0; c < 3; ++c) {
    const CameraModel& solved = result.rig.cameras[c];
    const CameraModel from_rig = rig.cameras[c];
    const CameraModel from_model = LoadCameraModel(dir / (solved.name + ".cameramodel"));
    for (const CameraModel* read : {&from_rig, &from_model}) {
      EXPECT_EQ(read->name, solved.name);
      EXPECT_EQ(read->lensmodel, solved.lensmodel);
      EXPECT_EQ(read->intrinsics, solved.intrinsics);  // bit-exact
      EXPECT_EQ(read->rt_cam_from_world, solved.rt_cam_from_world);
    }
    // The small distortion terms that mrcal's own 6-decimal writer would round away survive.
    EXPECT_NE(solved.intrinsics[6], 0.0);
  }
}

// The reported projection uncertainty matches the spread of the solution over noise draws: the
// same scene solved with 12 noise seeds, the projection of a fixed camera-frame point at the
// imager centre, 0.6 m out, through each solved camera.
TEST(Solve, ProjectionUncertaintyMatchesTheSpreadOverNoise) {
  const Board board = OurGrid();
  CameraModel camera = TankCamera(0, 0);
  camera.lensmodel = "LENSMODEL_OPENCV4";
  camera.intrinsics.resize(8);
  const std::vector<Pose> poses = WavedBoard(board, 12, 9);
  const Ray axis = camera.Unproject(Eigen::Vector2d(511.5, 511.5));
  const Eigen::Vector3d point = axis.origin + 0.6 * axis.direction;
  Eigen::Vector2d truth;
  ASSERT_TRUE(camera.Project(point, &truth));
  constexpr int kDraws = 12;
  std::vector<Eigen::Vector2d> deviations;
  double predicted = 0;
  for (int draw = 0; draw < kDraws; ++draw) {
    SyntheticCornerOptions synth;
    synth.noise_sigma_px = kNoise_px;
    synth.seed = 100 + draw;
    const RigSolveResult result =
        SolveRig(board, {{camera.name, camera.width, camera.height, camera.lensmodel}},
                 SynthesizeCornerViews(board, {camera}, poses, synth));
    Eigen::Vector2d q;
    ASSERT_TRUE(result.rig.cameras[0].Project(point, &q));
    deviations.push_back(q - truth);
    predicted += result.stats[0].uncertainty.centre_px / kDraws;
    EXPECT_GE(result.stats[0].uncertainty.worst_px, result.stats[0].uncertainty.centre_px);
  }
  Eigen::Matrix2d spread = Eigen::Matrix2d::Zero();
  for (const Eigen::Vector2d& d : deviations) spread += d * d.transpose() / kDraws;
  const double measured = std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(spread).eigenvalues()(1));
  std::printf("projection uncertainty at the centre: predicted %.4f px, measured over %d draws %.4f px\n",
              predicted, kDraws, measured);
  // 12 draws estimate a standard deviation to ~+-20 %; a factor 2 either way catches a missing
  // variance scale (0.04^2 = 1/625) or a covariance of the wrong block.
  EXPECT_GT(predicted, 0.5 * measured);
  EXPECT_LT(predicted, 2.0 * measured);
}

// --model auto on one camera: a distorted lens needs distortion terms, a pinhole lens does not.
TEST(Solve, AutoModelFitsWhatTheLensNeeds) {
  const Board board = OurGrid();
  for (const bool distorted : {true, false}) {
    CameraModel camera = TankCamera(0, 0);
    if (!distorted) {
      camera.lensmodel = "LENSMODEL_PINHOLE";
      camera.intrinsics.resize(4);
    }
    SyntheticCornerOptions synth;
    synth.noise_sigma_px = kNoise_px;
    const std::vector<RigView> views =
        SynthesizeCornerViews(board, {camera}, WavedBoard(board, 16, 5), synth);
    const RigSolveResult result =
        SolveRig(board, {{camera.name, camera.width, camera.height, kAutoModel}}, views);
    const std::string chosen = result.rig.cameras[0].lensmodel;
    std::printf("%s lens: %s\n", distorted ? "OPENCV8" : "pinhole", result.model_reasons[0].c_str());
    if (distorted) {
      // ~25 px of distortion at the corners: pinhole and orthographic are far worse on held-out
      // poses. OPENCV4 may do as well as the true OPENCV8 (the extra terms are small here).
      EXPECT_TRUE(chosen == "LENSMODEL_OPENCV4" || chosen == "LENSMODEL_OPENCV8") << chosen;
    } else {
      EXPECT_EQ(chosen, "LENSMODEL_PINHOLE");
    }
    EXPECT_NE(result.model_reasons[0].find("cross-validation"), std::string::npos);
    EXPECT_NEAR(result.stats[0].rms_px, kNoise_px, kRmsRelTol * kNoise_px);
  }
}

// A perspective camera and a telecentric one 45 deg apart: the telecentric camera's board poses
// have a tilt-sign ambiguity that the camera graph must resolve, and its depth along its axis is
// not observable (only its rotation and sideways position are compared).
TEST(Solve, MixedPerspectiveAndTelecentricRig) {
  const Board board = OurGrid();
  CameraModel perspective = TankCamera(0, 0);
  // A 0.41 m field.
  CameraModel telecentric = SquareCamera("tele", kOrthographic, {2500.0, 2500.0, 511.5, 511.5});
  telecentric.rt_cam_from_world = test::RingCameraPose(45.0, kTankCentre, kTankDistance_m);
  SyntheticCornerOptions synth;
  synth.noise_sigma_px = kNoise_px;
  const std::vector<CameraModel> truth = {perspective, telecentric};
  const std::vector<RigView> views = SynthesizeCornerViews(board, truth, WavedBoard(board, 24, 13), synth);
  std::vector<RigCameraSpec> specs = {{perspective.name, 1024, 1024, "LENSMODEL_OPENCV8"},
                                      {telecentric.name, 1024, 1024, kOrthographic}};
  const RigSolveResult result = SolveRig(board, specs, views);
  const CameraModel& solved = result.rig.cameras[1];
  const Pose true_pose = telecentric.CamFromWorld(), pose = solved.CamFromWorld();
  const double angle = AngleDeg(true_pose.rotation, pose.rotation);
  const Eigen::Vector2d sideways_mm =
      1e3 * (true_pose.translation - pose.translation).head<2>();
  std::printf("telecentric: %.3f %.3f px/m (true 2500), rotation %.4f deg, sideways %.4f %.4f mm, "
              "RMS %.4f / %.4f px\n",
              solved.intrinsics[0], solved.intrinsics[1], angle, sideways_mm.x(), sideways_mm.y(),
              result.stats[0].rms_px, result.stats[1].rms_px);
  EXPECT_NEAR(solved.intrinsics[0], 2500.0, 1e-3 * 2500.0);
  EXPECT_NEAR(solved.intrinsics[1], 2500.0, 1e-3 * 2500.0);
  EXPECT_LT(angle, 0.02);
  EXPECT_LT(sideways_mm.norm(), 0.2);
  EXPECT_NEAR(result.stats[1].rms_px, kNoise_px, kRmsRelTol * kNoise_px);
}

// A telecentric lens with radial distortion, solved with and without the k1 term.
TEST(Solve, TelecentricRadialDistortion) {
  const Board board = SmallBoard();
  // 4000 px/m (a 0.26 m field); k1 = 1.5 m^-2 moves the imager edge (rho 0.128 m) by 2.5 %, 12 px.
  const CameraModel camera =
      SquareCamera("telecentric", kOrthographic, {4000.0, 4004.0, 511.5, 511.5, 1.5});
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> lateral(-0.06, 0.06), tilt(-30.0, 30.0);
  std::vector<Pose> poses;
  for (int i = 0; i < 12; ++i) {
    const double tx = tilt(rng), ty = tilt(rng);
    poses.push_back(BoardFacingCamera(board, tx, ty,
                                      Eigen::Vector3d(lateral(rng), lateral(rng), 1.0 + lateral(rng))));
  }
  SyntheticCornerOptions synth;
  synth.noise_sigma_px = kNoise_px;
  const std::vector<RigView> views = SynthesizeCornerViews(board, {camera}, poses, synth);
  RigCameraSpec spec{camera.name, camera.width, camera.height, kOrthographic};
  spec.orthographic_radial_terms = 1;
  const RigSolveResult with_k1 = SolveRig(board, {spec}, views);
  const std::vector<double>& k = with_k1.rig.cameras[0].intrinsics;
  ASSERT_EQ(k.size(), 5u);
  std::printf("with k1: %.3f %.3f px/m, k1 %.5f m^-2 (true 4000, 4004, 1.5), RMS %.4f px\n", k[0],
              k[1], k[4], with_k1.stats[0].rms_px);
  EXPECT_NEAR(k[0], 4000.0, 1e-3 * 4000.0);
  EXPECT_NEAR(k[1], 4004.0, 1e-3 * 4004.0);
  // k1 is the size of a ~12 px effect seen with 0.04 px noise: 2 % is loose.
  EXPECT_NEAR(k[4], 1.5, 0.02 * 1.5);
  EXPECT_NEAR(with_k1.stats[0].rms_px, kNoise_px, kRmsRelTol * kNoise_px);
  // Without it the distortion stays in the residuals.
  spec.orthographic_radial_terms = 0;
  const RigSolveResult without = SolveRig(board, {spec}, views);
  std::printf("without k1: RMS %.4f px, %d dropped, %zu kept as the model's misfit\n",
              without.stats[0].rms_px, without.stats[0].dropped, without.systematic.size());
  EXPECT_GT(without.stats[0].rms_px, 5 * kNoise_px);
  // The corners at the imager's edge that the missing term misses by up to 12 px are right
  // (they agree with their neighbours): they are kept and named, not dropped as outliers.
  EXPECT_EQ(without.stats[0].dropped, 0);
  EXPECT_GT(without.systematic.size(), 10u);
  EXPECT_NE(::testing::PrintToString(without.warnings).find("the model does not fit there"),
            std::string::npos);
  EXPECT_TRUE(with_k1.systematic.empty());
  // The rig file keeps the term (recon reads it through CameraModel).
  TempDir dir("solve_telecentric");
  SaveRig(with_k1.rig, dir / "rig.yaml");
  EXPECT_EQ(LoadRig(dir / "rig.yaml").cameras[0].intrinsics, k);
}

// A long lens: f = 20 000 px at 6 m (a 2.9 deg field of view). A pinhole fit is ill-posed there
// (focal length and distance correlate > 0.99, issue 4); the orthographic model recovers the
// magnification, f / distance, in pixels per metre.
TEST(Solve, LongLensOrthographicMagnification) {
  const Board board = SmallBoard();
  constexpr double kFocal_px = 20000.0, kDistance_m = 6.0;
  const CameraModel camera =
      SquareCamera("longlens", "LENSMODEL_PINHOLE", {kFocal_px, kFocal_px, 511.5, 511.5});
  // Boards about 6 m away, tilted up to 15 deg (a long lens has a shallow depth of field), their
  // centres within +-1 cm of 6 m in depth, so each board's magnification is f/6 within 0.2 %.
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> lateral(-0.04, 0.04), depth(-0.01, 0.01), tilt(-15.0, 15.0);
  std::vector<Pose> poses;
  for (int i = 0; i < 10; ++i) {
    const double tx = tilt(rng), ty = tilt(rng);
    poses.push_back(BoardFacingCamera(
        board, tx, ty, Eigen::Vector3d(lateral(rng), lateral(rng), kDistance_m + depth(rng))));
  }
  SyntheticCornerOptions synth;
  synth.noise_sigma_px = kNoise_px;
  const std::vector<RigView> views = SynthesizeCornerViews(board, {camera}, poses, synth);
  ASSERT_GE(views.size(), 8u);
  const RigSolveResult result =
      SolveRig(board, {{camera.name, camera.width, camera.height, kOrthographic}}, views);
  const CameraModel& solved = result.rig.cameras[0];
  constexpr double kMagnification_px_per_m = kFocal_px / kDistance_m;
  std::printf("orthographic fit: %.3f %.3f px/m (f / distance %.3f), RMS %.4f px, %zu dropped\n",
              solved.intrinsics[0], solved.intrinsics[1], kMagnification_px_per_m,
              result.stats[0].rms_px, result.dropped.size());
  // Issue 4: within 0.1 %.
  EXPECT_NEAR(solved.intrinsics[0], kMagnification_px_per_m, 1e-3 * kMagnification_px_per_m);
  EXPECT_NEAR(solved.intrinsics[1], kMagnification_px_per_m, 1e-3 * kMagnification_px_per_m);
  // The residual is the noise plus the perspective the model leaves out: ~1 px on a 15 deg
  // tilted board.
  EXPECT_LT(result.stats[0].rms_px, 1.0);

  // --model auto finds the pinhole fit degenerate and picks the orthographic model.
  const RigSolveResult automatic =
      SolveRig(board, {{camera.name, camera.width, camera.height, kAutoModel}}, views);
  std::printf("auto: %s\n", automatic.model_reasons[0].c_str());
  EXPECT_EQ(automatic.rig.cameras[0].lensmodel, kOrthographic);
  EXPECT_NE(automatic.model_reasons[0].find("degenerate"), std::string::npos);
  EXPECT_NEAR(automatic.rig.cameras[0].intrinsics[0], kMagnification_px_per_m,
              1e-3 * kMagnification_px_per_m);
}

}  // namespace
}  // namespace tomofluid::calib
