#include "tomofluid/calib/rig_compare.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <ceres/ceres.h>
#include <Eigen/Geometry>
#include <fmt/format.h>

namespace tomofluid::calib {

std::string RigCompareOptions::Check() const {
  if (points_per_axis < 2) {
    return fmt::format("RigCompareOptions::points_per_axis = {}, expected >= 2", points_per_axis);
  }
  if (!(volume_max.array() > volume_min.array()).all() || !volume_min.allFinite() ||
      !volume_max.allFinite()) {
    return "RigCompareOptions::volume_min/volume_max: expected a finite box with max > min";
  }
  if (reference_camera < 0) {
    return fmt::format("RigCompareOptions::reference_camera = {}, expected >= 0", reference_camera);
  }
  return {};
}

namespace {

constexpr double kPi = 3.14159265358979323846;

// One volume point seen by one true camera.
struct Sample {
  int camera;
  Eigen::Vector3d p_true;
  Eigen::Vector2d q_true;
};

// The pixel of p_true through recovered camera `camera` after the alignment rt (recovered from
// true); false where that camera cannot image it.
bool ProjectAligned(const CameraModel& camera, const double* rt, const Eigen::Vector3d& p_true,
                    Eigen::Vector2d* q) {
  const Pose recovered_from_true = Pose::FromRt({rt[0], rt[1], rt[2], rt[3], rt[4], rt[5]});
  return camera.Project(recovered_from_true * p_true, q);
}

// The alignment's residual for one sample; a point the recovered camera cannot image fails the
// evaluation, so that Ceres rejects that step.
struct AlignmentResidual {
  const CameraModel* camera;
  const Sample* sample;
  bool operator()(const double* rt, double* residual) const {
    Eigen::Vector2d q;
    if (!ProjectAligned(*camera, rt, sample->p_true, &q)) return false;
    residual[0] = q.x() - sample->q_true.x();
    residual[1] = q.y() - sample->q_true.y();
    return true;
  }
};

}  // namespace

RigComparison CompareRigs(const std::vector<CameraModel>& truth,
                          const std::vector<CameraModel>& recovered,
                          const RigCompareOptions& options) {
  if (const std::string error = options.Check(); !error.empty()) throw std::runtime_error(error);
  if (truth.size() != recovered.size()) {
    throw std::runtime_error(fmt::format("rig comparison: {} true cameras, {} recovered",
                                         truth.size(), recovered.size()));
  }
  if (options.reference_camera >= static_cast<int>(truth.size())) {
    throw std::runtime_error(fmt::format("rig comparison: reference camera {} of {} cameras",
                                         options.reference_camera, truth.size()));
  }
  for (size_t c = 0; c < truth.size(); ++c) {
    for (const CameraModel* camera : {&truth[c], &recovered[c]}) {
      const std::string error = camera->Check();
      if (!error.empty()) throw std::runtime_error(error);
    }
    if (truth[c].width != recovered[c].width || truth[c].height != recovered[c].height) {
      throw std::runtime_error(fmt::format(
          "rig comparison: camera '{}' is {} x {} px, recovered {} x {}", truth[c].name,
          truth[c].width, truth[c].height, recovered[c].width, recovered[c].height));
    }
  }

  // The volume grid through every true camera.
  std::vector<Sample> samples;
  const int n = options.points_per_axis;
  const Eigen::Vector3d step = (options.volume_max - options.volume_min) / (n - 1);
  for (size_t c = 0; c < truth.size(); ++c) {
    const CameraModel& camera = truth[c];
    for (int k = 0; k < n; ++k) {
      for (int j = 0; j < n; ++j) {
        for (int i = 0; i < n; ++i) {
          const Eigen::Vector3d p =
              options.volume_min + step.cwiseProduct(Eigen::Vector3d(i, j, k));
          Eigen::Vector2d q;
          if (!camera.Project(p, &q)) continue;
          if (!camera.IsOrthographic() && (camera.CamFromWorld() * p).z() <= 0) continue;
          if (q.x() < 0 || q.y() < 0 || q.x() > camera.width - 1 || q.y() > camera.height - 1) {
            continue;
          }
          samples.push_back({static_cast<int>(c), p, q});
        }
      }
    }
  }
  if (samples.empty()) {
    throw std::runtime_error("rig comparison: no point of the volume is seen by any true camera");
  }

  RigComparison out;
  ceres::Problem problem;
  double* rt = out.rt_recovered_from_true.data();
  for (const Sample& s : samples) {
    problem.AddResidualBlock(
        new ceres::NumericDiffCostFunction<AlignmentResidual, ceres::CENTRAL, 2, 6>(
            new AlignmentResidual{&recovered[s.camera], &s}),
        nullptr, rt);
  }
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::DENSE_QR;
  solver.max_num_iterations = 100;
  solver.function_tolerance = 1e-12;
  solver.parameter_tolerance = 1e-12;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);

  out.cameras.resize(truth.size());
  double total_sq = 0;
  int total = 0;
  for (const Sample& s : samples) {
    CameraComparison& cc = out.cameras[s.camera];
    Eigen::Vector2d q;
    // A point the recovered camera cannot image at all is as wrong as it gets: count it at the
    // imager's diagonal rather than hide it.
    const CameraModel& camera = recovered[s.camera];
    const double d = ProjectAligned(camera, rt, s.p_true, &q)
                         ? (q - s.q_true).norm()
                         : std::hypot(camera.width, camera.height);
    cc.volume_rms_px += d * d;
    cc.volume_max_px = std::max(cc.volume_max_px, d);
    ++cc.points;
    total_sq += d * d;
    ++total;
  }
  out.volume_rms_px = std::sqrt(total_sq / total);

  const Pose true_world_from_ref = truth[options.reference_camera].CamFromWorld().Inverse();
  const Pose recovered_world_from_ref =
      recovered[options.reference_camera].CamFromWorld().Inverse();
  for (size_t c = 0; c < truth.size(); ++c) {
    CameraComparison& cc = out.cameras[c];
    if (cc.points > 0) cc.volume_rms_px = std::sqrt(cc.volume_rms_px / cc.points);
    const CameraModel& t = truth[c];
    const CameraModel& r = recovered[c];
    if (t.IsOrthographic() == r.IsOrthographic()) {
      cc.focal_rel_error = std::max(std::abs(r.intrinsics[0] - t.intrinsics[0]) / t.intrinsics[0],
                                    std::abs(r.intrinsics[1] - t.intrinsics[1]) / t.intrinsics[1]);
      cc.principal_error_px = std::hypot(r.intrinsics[2] - t.intrinsics[2],
                                         r.intrinsics[3] - t.intrinsics[3]);
    } else {
      cc.focal_rel_error = cc.principal_error_px = NAN;
    }
    const Pose true_cam_from_ref = t.CamFromWorld() * true_world_from_ref;
    const Pose recovered_cam_from_ref = r.CamFromWorld() * recovered_world_from_ref;
    cc.rotation_deg = Eigen::AngleAxisd(true_cam_from_ref.rotation.transpose() *
                                        recovered_cam_from_ref.rotation)
                          .angle() *
                      180.0 / kPi;
    cc.translation_m = (true_cam_from_ref.translation - recovered_cam_from_ref.translation).norm();
  }
  return out;
}

}  // namespace tomofluid::calib
