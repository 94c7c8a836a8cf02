// The rig solve's uncertainty: Ceres' covariance at the solution, and what it means for the
// projections, the camera poses and the reconstruction rays (solve.hpp's ProjectionUncertainty,
// PoseUncertainty, RayUncertainty).
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <Eigen/Eigenvalues>

#include "solve_internal.hpp"

namespace tomofluid::calib {

namespace internal {

namespace {

// d pixel / d [intrinsics, rt_cam_from_world] of `camera` at the world point `p_world`, by central
// differences of CameraModel::Project (2 x (n + 6)). False if a perturbed camera cannot project
// the point.
bool ProjectionJacobian(const CameraModel& camera, const Eigen::Vector3d& p_world,
                        Eigen::MatrixXd* jacobian) {
  const int n = static_cast<int>(camera.intrinsics.size());
  jacobian->resize(2, n + 6);
  for (int i = 0; i < n + 6; ++i) {
    CameraModel plus = camera, minus = camera;
    double* value_plus = i < n ? &plus.intrinsics[i] : &plus.rt_cam_from_world[i - n];
    double* value_minus = i < n ? &minus.intrinsics[i] : &minus.rt_cam_from_world[i - n];
    // Relative steps for the intrinsics (focal lengths ~1e3 px, coefficients ~0.1); 1e-6 rad and
    // 1e-6 m for the pose, where the projections are smooth over millimetres.
    const double step = i < n ? 1e-6 * std::max(1.0, std::abs(*value_plus)) : 1e-6;
    *value_plus += step;
    *value_minus -= step;
    Eigen::Vector2d qp, qm;
    if (!plus.Project(p_world, &qp) || !minus.Project(p_world, &qm)) return false;
    jacobian->col(i) = (qp - qm) / (2 * step);
  }
  return true;
}

// The larger 1-sigma axis of a 2 x 2 covariance.
double LargerSigma(const Eigen::Matrix2d& covariance) {
  return std::sqrt(std::max(
      0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(covariance).eigenvalues()(1)));
}

}  // namespace

// min over board poses b of |corr(fx, tz_b)| from Ceres' covariance at the solution (a dense
// SVD: the problems are one camera's, and near-degenerate is what is being measured): how well
// even the best-determined board's distance trades with the focal length. The minimum, not the
// maximum: a board's distance inherits the focal length's uncertainty, so with few views some
// board correlates highly for any lens (measured on 16 views of a 1150 px lens: max 0.971,
// min 0.86-0.88; f = 20 000 px at 6 m: min 0.99991). NaN if the covariance cannot be computed.
double FocalDistanceCorrelation(ceres::Problem* problem, double* intrinsics,
                                const std::set<std::pair<int, int>>& board_keys, State* state) {
  ceres::Covariance::Options covariance_options;
  covariance_options.algorithm_type = ceres::DENSE_SVD;
  // No pseudo-inverse: dropping the weakest directions would drop the very degeneracy measured.
  covariance_options.null_space_rank = 0;
  covariance_options.min_reciprocal_condition_number = 1e-300;
  ceres::Covariance covariance(covariance_options);
  std::vector<std::pair<const double*, const double*>> blocks = {{intrinsics, intrinsics}};
  for (const auto& key : board_keys) {
    const double* pose = state->rt_cam_from_board.at(key).data();
    blocks.push_back({pose, pose});
    blocks.push_back({intrinsics, pose});
  }
  if (!covariance.Compute(blocks, problem)) return NAN;
  const int n = problem->ParameterBlockSize(intrinsics);
  std::vector<double> c_ii(n * n), c_pp(36), c_ip(n * 6);
  covariance.GetCovarianceBlock(intrinsics, intrinsics, c_ii.data());
  double weakest = 1.0;
  for (const auto& key : board_keys) {
    const double* pose = state->rt_cam_from_board.at(key).data();
    covariance.GetCovarianceBlock(pose, pose, c_pp.data());
    covariance.GetCovarianceBlock(intrinsics, pose, c_ip.data());
    // fx is intrinsics[0]; the distance is the pose's z translation, index 5.
    const double denominator = std::sqrt(c_ii[0] * c_pp[5 * 6 + 5]);
    if (denominator > 0) weakest = std::min(weakest, std::abs(c_ip[5]) / denominator);
  }
  return weakest;
}

// Ceres' covariance of every camera's [intrinsics, rt_cam_from_world] at the solution, for
// unit-variance residuals (scale by the residual variance): the blocks of the inverse of the whole
// problem's information matrix, so the board poses and the other cameras are marginalized, not
// held. A dense SVD pseudo-inverse: the problems have a few hundred parameters, and a direction
// the data and priors leave free must not fail the report. A pose block that is constant (the
// reference camera) or not in the problem stays zero, as do held (SubsetManifold) parameters.
std::vector<Eigen::MatrixXd> CameraCovariance(ceres::Problem* problem,
                                              const std::vector<int>& cameras, State* state) {
  std::vector<Eigen::MatrixXd> out(state->intrinsics.size());
  ceres::Covariance::Options covariance_options;
  covariance_options.algorithm_type = ceres::DENSE_SVD;
  covariance_options.null_space_rank = -1;
  ceres::Covariance covariance(covariance_options);
  auto free_pose = [&](int c) -> const double* {
    const double* pose = state->rt_cam_from_world[c].data();
    return problem->HasParameterBlock(pose) && !problem->IsParameterBlockConstant(pose) ? pose
                                                                                        : nullptr;
  };
  std::vector<std::pair<const double*, const double*>> blocks;
  for (const int c : cameras) {
    const double* k = state->intrinsics[c].data();
    if (!problem->HasParameterBlock(k)) continue;
    blocks.push_back({k, k});
    if (const double* pose = free_pose(c)) {
      blocks.push_back({k, pose});
      blocks.push_back({pose, pose});
    }
  }
  if (!covariance.Compute(blocks, problem)) return out;
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  for (const int c : cameras) {
    const double* k = state->intrinsics[c].data();
    if (!problem->HasParameterBlock(k)) continue;
    const int n = static_cast<int>(state->intrinsics[c].size());
    Eigen::MatrixXd joint = Eigen::MatrixXd::Zero(n + 6, n + 6);
    RowMajor kk(n, n), kp(n, 6), pp(6, 6);
    if (!covariance.GetCovarianceBlock(k, k, kk.data())) continue;
    joint.topLeftCorner(n, n) = kk;
    if (const double* pose = free_pose(c)) {
      if (!covariance.GetCovarianceBlock(k, pose, kp.data()) ||
          !covariance.GetCovarianceBlock(pose, pose, pp.data())) {
        continue;
      }
      joint.topRightCorner(n, 6) = kp;
      joint.bottomLeftCorner(6, n) = kp.transpose();
      joint.bottomRightCorner(6, 6) = pp;
    }
    out[c] = joint;
  }
  return out;
}

// ProjectionUncertainty of `camera` (with its solved pose) under `covariance` (n + 6 square), on
// a 9 x 9 grid of pixels over the imager, for points `range_m` away along each pixel's ray.
ProjectionUncertainty GridUncertainty(const CameraModel& camera, const Eigen::MatrixXd& covariance,
                                      double range_m) {
  ProjectionUncertainty u;
  u.range_m = range_m;
  const int n = static_cast<int>(camera.intrinsics.size());
  if (covariance.rows() != n + 6 || !(range_m > 0)) return u;
  constexpr int kGrid = 9;
  u.worst_px = u.world_worst_px = 0;
  double sum = 0, world_sum = 0;
  int count = 0;
  for (int gy = 0; gy < kGrid; ++gy) {
    for (int gx = 0; gx < kGrid; ++gx) {
      const Eigen::Vector2d pixel((camera.width - 1) * (0.05 + 0.9 * gx / (kGrid - 1)),
                                  (camera.height - 1) * (0.05 + 0.9 * gy / (kGrid - 1)));
      Eigen::Vector3d p;
      try {
        const Ray ray = camera.Unproject(pixel);
        p = ray.origin + range_m * ray.direction;
      } catch (const std::runtime_error&) {
        continue;
      }
      Eigen::MatrixXd j;
      if (!ProjectionJacobian(camera, p, &j)) continue;
      const double sigma = LargerSigma(j.leftCols(n) * covariance.topLeftCorner(n, n) *
                                       j.leftCols(n).transpose());
      const double world_sigma = LargerSigma(j * covariance * j.transpose());
      if (gx == kGrid / 2 && gy == kGrid / 2) {
        u.centre_px = sigma;
        u.world_centre_px = world_sigma;
      }
      u.worst_px = std::max(u.worst_px, sigma);
      u.world_worst_px = std::max(u.world_worst_px, world_sigma);
      sum += sigma;
      world_sum += world_sigma;
      ++count;
    }
  }
  u.mean_px = count ? sum / count : NAN;
  u.world_mean_px = count ? world_sum / count : NAN;
  if (!count) u.worst_px = u.world_worst_px = NAN;
  return u;
}

// PoseUncertainty from the pose block of `covariance` (n + 6 square): the small rotation
// log(R(r + dr) R(r)^T), the translation and the centre -R^T t, linearized by central
// differences in the rotation vector.
PoseUncertainty PoseSigmas(const CameraModel& camera, const Eigen::MatrixXd& covariance) {
  PoseUncertainty u;
  const int n = static_cast<int>(camera.intrinsics.size());
  if (covariance.rows() != n + 6) return u;
  const Eigen::Matrix<double, 6, 6> c = covariance.bottomRightCorner(6, 6);
  const Pose pose = camera.CamFromWorld();
  Eigen::Matrix3d j_rotation;
  Eigen::Matrix<double, 3, 6> j_centre;
  constexpr double kStep = 1e-6;  // rad, m
  for (int i = 0; i < 6; ++i) {
    std::array<double, 6> plus = camera.rt_cam_from_world, minus = plus;
    plus[i] += kStep;
    minus[i] -= kStep;
    const Pose pose_plus = Pose::FromRt(plus), pose_minus = Pose::FromRt(minus);
    if (i < 3) {
      const Eigen::AngleAxisd dp(pose_plus.rotation * pose.rotation.transpose());
      const Eigen::AngleAxisd dm(pose_minus.rotation * pose.rotation.transpose());
      j_rotation.col(i) = (dp.angle() * dp.axis() - dm.angle() * dm.axis()) / (2 * kStep);
    }
    j_centre.col(i) = (pose_plus.Inverse().translation - pose_minus.Inverse().translation) /
                      (2 * kStep);
  }
  constexpr double kDegPerRad = 180.0 / 3.14159265358979323846;
  const Eigen::Matrix3d c_rotation = j_rotation * c.topLeftCorner<3, 3>() * j_rotation.transpose();
  u.rotation_deg = std::sqrt(std::max(0.0, c_rotation.trace())) * kDegPerRad;
  u.translation_mm = 1e3 * std::sqrt(std::max(0.0, c.bottomRightCorner<3, 3>().trace()));
  u.centre_mm = 1e3 * std::sqrt(std::max(0.0, (j_centre * c * j_centre.transpose()).trace()));
  return u;
}

void AddRayUncertainty(const RigSolveOptions& options,
                       const std::vector<Observation>& observations, RigSolveResult* result) {
  VolumeBox box;
  std::string box_name = "volume";
  if (options.volume) {
    box = *options.volume;
  } else {
    box_name = "boards";
    box.min_m = Eigen::Vector3d::Constant(INFINITY);
    box.max_m = Eigen::Vector3d::Constant(-INFINITY);
    for (const Observation& o : observations) {
      if (!o.active || !std::isfinite(result->rt_world_from_board[o.time][0])) continue;
      const Eigen::Vector3d p = Pose::FromRt(result->rt_world_from_board[o.time]) * o.p_board;
      box.min_m = box.min_m.cwiseMin(p);
      box.max_m = box.max_m.cwiseMax(p);
    }
  }
  for (size_t c = 0; c < result->stats.size(); ++c) {
    if (result->stats[c].covariance.size() == 0 || !box.min_m.allFinite()) continue;
    result->stats[c].ray_uncertainty =
        RayErrorInBox(result->rig.cameras[c], result->stats[c].covariance, box, box_name);
  }
}

}  // namespace internal

RayUncertainty RayErrorInBox(const CameraModel& camera, const Eigen::MatrixXd& covariance,
                             const VolumeBox& box, const std::string& name, int samples_per_axis) {
  const int n = static_cast<int>(camera.intrinsics.size());
  if (covariance.rows() != n + 6 || covariance.cols() != n + 6) {
    throw std::runtime_error(fmt::format("RayErrorInBox: camera '{}': covariance {} x {}, "
                                         "expected {} x {} (intrinsics, rt_cam_from_world)",
                                         camera.name, covariance.rows(), covariance.cols(), n + 6,
                                         n + 6));
  }
  if (samples_per_axis < 2) {
    throw std::runtime_error(
        fmt::format("RayErrorInBox: samples_per_axis = {}, expected >= 2", samples_per_axis));
  }
  RayUncertainty u;
  u.box = name;
  u.min_m = box.min_m;
  u.max_m = box.max_m;
  const Pose world_from_cam = camera.CamFromWorld().Inverse();
  const Eigen::Vector3d axis_world = world_from_cam.rotation.col(2);
  double sum = 0, worst = 0;
  const int s = samples_per_axis;
  for (int iz = 0; iz < s; ++iz) {
    for (int iy = 0; iy < s; ++iy) {
      for (int ix = 0; ix < s; ++ix) {
        const Eigen::Vector3d f(ix / (s - 1.0), iy / (s - 1.0), iz / (s - 1.0));
        const Eigen::Vector3d p =
            box.min_m + (box.max_m - box.min_m).cwiseProduct(f);
        Eigen::Vector2d pixel;
        if (!camera.Project(p, &pixel) || pixel.x() < -0.5 || pixel.y() < -0.5 ||
            pixel.x() > camera.width - 0.5 || pixel.y() > camera.height - 0.5) {
          continue;
        }
        Eigen::MatrixXd j_parameters;
        if (!internal::ProjectionJacobian(camera, p, &j_parameters)) continue;
        // The ray through `pixel` of the perturbed camera passes the point's plane across the ray
        // at p + B s, where project(p + B s) = pixel: J_p B s = -J_parameters d_parameters.
        const Eigen::Vector3d direction =
            camera.IsOrthographic() ? axis_world
                                    : Eigen::Vector3d((p - camera.CentreInWorld()).normalized());
        Eigen::Matrix<double, 3, 2> across;
        across.col(0) = direction.unitOrthogonal();
        across.col(1) = direction.cross(across.col(0));
        Eigen::Matrix2d j_across;
        constexpr double kStep_m = 1e-6;
        bool ok = true;
        for (int k = 0; k < 2 && ok; ++k) {
          Eigen::Vector2d qp, qm;
          ok = camera.Project(p + kStep_m * across.col(k), &qp) &&
               camera.Project(p - kStep_m * across.col(k), &qm);
          j_across.col(k) = (qp - qm) / (2 * kStep_m);
        }
        if (!ok || std::abs(j_across.determinant()) < 1e-30) continue;
        const Eigen::MatrixXd m = j_across.inverse() * j_parameters;  // metres per parameter
        const double sigma_m = internal::LargerSigma(m * covariance * m.transpose());
        sum += sigma_m;
        worst = std::max(worst, sigma_m);
        ++u.points;
      }
    }
  }
  if (u.points == 0) return u;
  u.mean_mm = 1e3 * sum / u.points;
  u.worst_mm = 1e3 * worst;
  if (box.voxel_size_m > 0) {
    u.voxel_size_m = box.voxel_size_m;
    u.mean_voxels = 1e-3 * u.mean_mm / box.voxel_size_m;
    u.worst_voxels = 1e-3 * u.worst_mm / box.voxel_size_m;
  }
  return u;
}

}  // namespace tomofluid::calib
