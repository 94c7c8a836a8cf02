#include "tomofluid/calib/solve.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <numeric>
#include <set>
#include <stdexcept>
#include <thread>

#include <ceres/ceres.h>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <Eigen/SVD>

#include "calib_internal.hpp"
#include "mrcal_c.hpp"
#include "reprojection_cost.hpp"
#include "tomofluid/calib/init.hpp"
#include "tomofluid/calib/solve_plots.hpp"

namespace tomofluid::calib {

namespace {

using Rt = std::array<double, 6>;

// Corners a board view needs to give a board pose (6 unknowns; PnP needs 4 points).
constexpr size_t kMinCornersForPose = 4;
// Corners a view needs to enter the homography seed (SeedPinhole's own limit).
constexpr size_t kMinCornersForSeed = 8;
constexpr int kWorstPerCamera = 10;
// 1 / Phi^-1(3/4): the median absolute deviation of a Gaussian is 0.6745 sigma.
constexpr double kMadToSigma = 1.4826;

double AngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

std::string NameList(const std::vector<RigCameraSpec>& cameras, const std::vector<int>& indices) {
  std::string text = "{";
  for (size_t i = 0; i < indices.size(); ++i) text += (i ? ", " : "") + cameras[indices[i]].name;
  return text + "}";
}

// What the solve needs to know about a camera's projection model.
struct ModelInfo {
  bool orthographic = false;
  mrcal_lensmodel_t lensmodel{};
  int num_intrinsics = 4;
  int min_views = 2;  // board views with >= kMinCornersForSeed corners the model needs
  // Intrinsics from this index on are held at 0 in the first stage (-1: none). The rich models
  // are first solved as their simpler prefix (OPENCV5/8/12 as OPENCV4: k1, k2, p1, p2; the
  // splined model as its stereographic core), then freed: started from a pinhole seed, the
  // rational OPENCV8 terms measurably often settled in a basin with the focal length 0.1-0.2 %
  // off (issue 4's unidentifiable coefficients); mrcal's docs advise the same staging.
  int staged_from = -1;
};

// Parses and vets a camera spec. Throws with "camera 'x': ..." for what the solve cannot fit.
ModelInfo ParseSpec(const RigCameraSpec& spec) {
  auto fail = [&spec](const std::string& message) {
    throw std::runtime_error(fmt::format("camera '{}': {}", spec.name, message));
  };
  if (spec.name.empty()) throw std::runtime_error("a camera has an empty name");
  if (spec.width <= 0 || spec.height <= 0) {
    fail(fmt::format("imagersize [{}, {}] (expected both > 0)", spec.width, spec.height));
  }
  ModelInfo info;
  if (spec.orthographic_radial_terms < 0 || spec.orthographic_radial_terms > 2) {
    fail(fmt::format("orthographic_radial_terms = {} (expected 0, 1 or 2)",
                     spec.orthographic_radial_terms));
  }
  if (spec.lensmodel == kOrthographic) {
    info.orthographic = true;
    info.num_intrinsics = 4 + spec.orthographic_radial_terms;
    info.min_views = 1;
    // The distortion is solved after the magnification, like the mrcal models' extra terms.
    if (spec.orthographic_radial_terms > 0) info.staged_from = 4;
    return info;
  }
  const std::string error = internal::ParseLensModel(spec.lensmodel, &info.lensmodel);
  if (!error.empty()) fail("model: " + error);
  switch (info.lensmodel.type) {
    case MRCAL_LENSMODEL_PINHOLE:
    case MRCAL_LENSMODEL_STEREOGRAPHIC:
      info.min_views = 2;
      break;
    case MRCAL_LENSMODEL_OPENCV5:
    case MRCAL_LENSMODEL_OPENCV8:
    case MRCAL_LENSMODEL_OPENCV12:
      info.staged_from = 8;
      [[fallthrough]];
    case MRCAL_LENSMODEL_OPENCV4:
      // Distortion wants views that fill different parts of the imager; two tilted views fix
      // the focal lengths only.
      info.min_views = 3;
      break;
    case MRCAL_LENSMODEL_SPLINED_STEREOGRAPHIC:
      info.staged_from = 4;
      info.min_views = 3;
      break;
    default:
      fail(fmt::format("model: {} is not supported by the rig solve (expected orthographic, "
                       "LENSMODEL_PINHOLE, LENSMODEL_STEREOGRAPHIC, LENSMODEL_OPENCV4/5/8/12 or "
                       "LENSMODEL_SPLINED_STEREOGRAPHIC_...)",
                       spec.lensmodel));
  }
  info.num_intrinsics = mrcal_lensmodel_num_params(&info.lensmodel);
  return info;
}

// One corner of one view, flattened.
struct Observation {
  int camera = 0;
  int time = 0;
  int view = 0;  // index into the views
  int tag_id = 0;
  int corner = 0;
  Eigen::Vector3d p_board;
  Eigen::Vector2d pixel;
  bool active = true;
};

// The unknowns of the solve. Board poses seen by two or more cameras live in the world frame;
// a board pose seen by one camera only is that camera's rt_cam_from_board (it ties nothing
// together, and so it needs no camera pose, which keeps single-camera rigs and the per-camera
// pre-solve in one code path).
struct State {
  std::vector<std::vector<double>> intrinsics;
  std::vector<Rt> rt_cam_from_world;
  std::map<int, Rt> rt_world_from_board;             // by time
  std::map<std::pair<int, int>, Rt> rt_cam_from_board;  // by (camera, time)
};

// Which cameras saw which board pose (time), over active observations with enough corners.
std::map<int, std::vector<int>> CamerasPerTime(const std::vector<Observation>& observations) {
  std::map<std::pair<int, int>, size_t> count;
  for (const Observation& o : observations) {
    if (o.active) ++count[{o.time, o.camera}];
  }
  std::map<int, std::vector<int>> cameras;
  for (const auto& [key, n] : count) {
    if (n >= kMinCornersForPose) cameras[key.first].push_back(key.second);
  }
  return cameras;
}

ceres::LossFunction* MakeLoss(const RigSolveOptions& options) {
  // Ceres' losses act on the squared norm s = |r|^2; their scale is in s units.
  const double a = options.loss_scale_px;
  switch (options.loss) {
    case RobustLoss::kHuber:
      return new ceres::HuberLoss(a);
    case RobustLoss::kCauchy:
      return new ceres::CauchyLoss(a);
    case RobustLoss::kNone:
      break;
  }
  return nullptr;
}

// A weak prior on the distortion coefficients (intrinsics 4...), each residual
// coefficient / sigma. Without it the rational OPENCV8 terms ran off along their degenerate
// valley (k1 = 6430 against a true -0.12, k4 alike: (1 + k1 r^2) / (1 + k4 r^2) ~ k1 / k4 away
// from the centre), which rescales the focal length by 0.15 % while every projection moves by
// < 0.1 px. At sigma = 1 a true coefficient of ~0.1 costs what a 0.1 px residual of one corner
// of thousands costs: no measurable bias.
class DistortionPrior final : public ceres::CostFunction {
 public:
  DistortionPrior(int num_intrinsics, double sigma) : n_(num_intrinsics), sigma_(sigma) {
    set_num_residuals(n_ - 4);
    mutable_parameter_block_sizes()->push_back(n_);
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    for (int i = 4; i < n_; ++i) residuals[i - 4] = parameters[0][i] / sigma_;
    if (jacobians && jacobians[0]) {
      std::fill(jacobians[0], jacobians[0] + (n_ - 4) * n_, 0.0);
      for (int i = 4; i < n_; ++i) jacobians[0][(i - 4) * n_ + i] = 1.0 / sigma_;
    }
    return true;
  }

 private:
  int n_;
  double sigma_;
};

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

struct SolveOutcome {
  bool converged = false;
  double cost = 0;
  std::string summary;
};

// One Ceres solve over the active observations of `cameras` (a subset for the per-camera
// pre-solves). `world_boards`: whether board poses seen by several of these cameras use the
// world frame (false: every view gets its own rt_cam_from_board, the pre-solve).
CornerRef RefOf(const Observation& o, const std::vector<RigView>& views) {
  return {o.camera, o.time, views[o.view].image, o.tag_id, o.corner, o.pixel.x(), o.pixel.y()};
}

// The reprojection cost of one observation with `num_poses` pose blocks (reprojection_cost.hpp).
ceres::CostFunction* MakeCost(const ModelInfo& model, int num_poses, const Observation& o) {
  if (model.orthographic) {
    return internal::MakeOrthographicReprojectionCost(model.num_intrinsics, num_poses, o.p_board,
                                                      o.pixel);
  }
  return internal::MakeMrcalReprojectionCost(model.lensmodel, num_poses, o.p_board, o.pixel);
}

// A camera of `spec` with `intrinsics` at rt_cam_from_world = 0.
CameraModel CameraOf(const RigCameraSpec& spec, const std::vector<double>& intrinsics) {
  CameraModel camera;
  camera.name = spec.name;
  camera.width = spec.width;
  camera.height = spec.height;
  camera.lensmodel = spec.lensmodel;
  camera.intrinsics = intrinsics;
  return camera;
}

// How one solve treats the unknowns.
struct Stage {
  // Board poses seen by several of the solved cameras live in the world frame (false: every
  // view gets its own rt_cam_from_board, for the per-camera solves).
  bool world_boards = true;
  // Rich models solved as their simpler prefix (ModelInfo::staged_from).
  bool staged = false;
  // Intrinsics held constant (board poses only: the held-out views of cross-validation).
  bool fix_intrinsics = false;
  // If set (a single camera, world_boards false): FocalDistanceCorrelation at the solution.
  double* focal_distance_correlation = nullptr;
  // If set: each solved camera's covariance of [intrinsics, rt_cam_from_world] (ambient, unit
  // residual variance) from ceres::Covariance at the solution (CameraCovariance); empty
  // matrices where it could not be computed.
  std::vector<Eigen::MatrixXd>* camera_covariance = nullptr;
};

SolveOutcome SolveState(const std::vector<ModelInfo>& models, const std::vector<int>& cameras,
                        const std::vector<Observation>& observations, const Stage& stage,
                        int reference_camera, const RigSolveOptions& options, State* state) {
  const bool world_boards = stage.world_boards;
  std::vector<char> in_subset(models.size(), 0);
  for (const int c : cameras) in_subset[c] = 1;
  std::vector<Observation> used;
  for (const Observation& o : observations) {
    if (o.active && in_subset[o.camera]) used.push_back(o);
  }
  const std::map<int, std::vector<int>> cameras_per_time = CamerasPerTime(used);

  ceres::Problem::Options problem_options;
  // The loss is shared by every residual block; the problem must not delete it once per block.
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  std::unique_ptr<ceres::LossFunction> loss(MakeLoss(options));

  std::vector<char> camera_pose_used(models.size(), 0);
  std::set<std::pair<int, int>> single_used;
  std::set<int> world_used;
  for (const Observation& o : used) {
    const auto it = cameras_per_time.find(o.time);
    if (it == cameras_per_time.end() ||
        std::find(it->second.begin(), it->second.end(), o.camera) == it->second.end()) {
      continue;  // a view with too few corners for a pose
    }
    const bool in_world = world_boards && it->second.size() >= 2;
    double* intrinsics = state->intrinsics[o.camera].data();
    std::vector<double*> blocks = {intrinsics};
    if (in_world) {
      blocks.push_back(state->rt_cam_from_world[o.camera].data());
      blocks.push_back(state->rt_world_from_board.at(o.time).data());
      camera_pose_used[o.camera] = 1;
      world_used.insert(o.time);
    } else {
      blocks.push_back(state->rt_cam_from_board.at({o.camera, o.time}).data());
      single_used.insert({o.camera, o.time});
    }
    problem.AddResidualBlock(MakeCost(models[o.camera], static_cast<int>(blocks.size()) - 1, o),
                             loss.get(), blocks);
  }
  if (problem.NumResidualBlocks() == 0) throw std::runtime_error("no corners to solve for");

  // Gauges and unobservable parameters.
  for (const int c : cameras) {
    if (!problem.HasParameterBlock(state->intrinsics[c].data())) continue;
    if (!models[c].orthographic && models[c].num_intrinsics > 4 &&
        options.distortion_prior_sigma > 0) {
      problem.AddResidualBlock(
          new DistortionPrior(models[c].num_intrinsics, options.distortion_prior_sigma), nullptr,
          state->intrinsics[c].data());
    }
    std::vector<int> held;
    if (models[c].orthographic) {
      // The principal point of a telecentric camera is indistinguishable from a sideways shift of
      // the camera (u = s x + cx): keep it at the seed, the imager centre. (With radial
      // distortion the camera's x, y translation then places the distortion centre.)
      held = {2, 3};
    }
    if (stage.staged && models[c].staged_from >= 0) {
      for (int i = models[c].staged_from; i < models[c].num_intrinsics; ++i) held.push_back(i);
    }
    if (!held.empty()) {
      problem.SetManifold(state->intrinsics[c].data(),
                          new ceres::SubsetManifold(models[c].num_intrinsics, held));
    }
  }
  for (const int c : cameras) {
    double* pose = state->rt_cam_from_world[c].data();
    if (!camera_pose_used[c]) continue;
    if (c == reference_camera) {
      problem.SetParameterBlockConstant(pose);
    } else if (models[c].orthographic) {
      // A telecentric camera does not see depth along its axis: its z translation stays put.
      problem.SetManifold(pose, new ceres::SubsetManifold(6, {5}));
    }
  }
  for (const auto& key : single_used) {
    if (models[key.first].orthographic) {
      problem.SetManifold(state->rt_cam_from_board.at(key).data(),
                          new ceres::SubsetManifold(6, {5}));
    }
  }

  if (stage.fix_intrinsics) {
    for (const int c : cameras) {
      if (problem.HasParameterBlock(state->intrinsics[c].data())) {
        problem.SetParameterBlockConstant(state->intrinsics[c].data());
      }
    }
  }

  ceres::Solver::Options solver_options;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.num_threads =
      options.threads > 0 ? options.threads
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  solver_options.linear_solver_type =
      ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE) ? ceres::SPARSE_SCHUR
                                                                            : ceres::DENSE_SCHUR;
  // Stop at a relative cost change of 1e-8: Ceres' default 1e-6 can stop while the camera
  // poses still move by ~0.01 deg on a 3-camera rig, while tighter tolerances let the rational
  // OPENCV8 models crawl for hundreds of iterations along their flat valley (numerator and
  // denominator coefficients trading with no change in projection: issue 4's k1 = -4.4).
  solver_options.function_tolerance = 1e-8;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  SolveOutcome outcome;
  outcome.converged = summary.termination_type == ceres::CONVERGENCE;
  outcome.cost = summary.final_cost;
  outcome.summary = summary.BriefReport();
  if (!summary.IsSolutionUsable()) {
    throw std::runtime_error("the solver failed: " + summary.message);
  }
  if (stage.camera_covariance) {
    *stage.camera_covariance = CameraCovariance(&problem, cameras, state);
  }
  if (stage.focal_distance_correlation) {
    *stage.focal_distance_correlation = FocalDistanceCorrelation(
        &problem, state->intrinsics[cameras.front()].data(), single_used, state);
  }
  return outcome;
}

// Residual (projected - observed) of one observation under `state`, or NaN when the board pose is
// not part of the state.
Eigen::Vector2d Residual(const std::vector<ModelInfo>& models, const State& state,
                         const std::map<int, std::vector<int>>& cameras_per_time, bool world_boards,
                         const Observation& o) {
  const auto it = cameras_per_time.find(o.time);
  const bool in_world = world_boards && it != cameras_per_time.end() && it->second.size() >= 2;
  std::vector<const double*> blocks = {state.intrinsics[o.camera].data()};
  if (in_world) {
    blocks.push_back(state.rt_cam_from_world[o.camera].data());
    blocks.push_back(state.rt_world_from_board.at(o.time).data());
  } else {
    const auto single = state.rt_cam_from_board.find({o.camera, o.time});
    if (single == state.rt_cam_from_board.end()) return Eigen::Vector2d::Constant(NAN);
    blocks.push_back(single->second.data());
  }
  std::unique_ptr<ceres::CostFunction> cost(
      MakeCost(models[o.camera], static_cast<int>(blocks.size()) - 1, o));
  Eigen::Vector2d r;
  if (!cost->Evaluate(blocks.data(), r.data(), nullptr)) return Eigen::Vector2d::Constant(NAN);
  return r;
}

// ---------------------------------------------------------------------------------------------
// Seeds

// Board views of one camera with their times, for the seeds.
struct CameraViews {
  std::vector<int> times;
  std::vector<BoardView> views;
};

CameraViews ViewsOfCamera(const std::vector<Observation>& observations, int camera) {
  std::map<int, BoardView> by_time;
  for (const Observation& o : observations) {
    if (o.camera != camera || !o.active) continue;
    BoardView& view = by_time[o.time];
    view.board_points.push_back(o.p_board);
    view.pixels.push_back(o.pixel);
  }
  CameraViews out;
  for (auto& [time, view] : by_time) {
    if (view.pixels.size() < kMinCornersForPose) continue;
    out.times.push_back(time);
    out.views.push_back(std::move(view));
  }
  return out;
}

// A telecentric camera sees a planar board through an affine map, pixel = A (x, y) + b with
// A = s P, P the top-left 2 x 2 of rt_cam_from_board's rotation (for equal pixels per metre on
// both axes). P's larger singular value is 1, so s = sigma_max(A); the rotation's third column
// follows up to the sign of its tilt, which no telecentric view of a plane can tell (the Necker
// ambiguity). `flip` picks the sign. Translation: x, y from b; z = 0 (unobservable).
Rt AffineBoardPose(const Eigen::Matrix2d& a, const Eigen::Vector2d& b, double scale,
                   const Eigen::Vector2d& principal, bool flip) {
  const Eigen::Matrix2d p = a / scale;
  // z = (r1z, r2z): I - P P^T = z z^T.
  const Eigen::Matrix2d m = Eigen::Matrix2d::Identity() - p * p.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(m);
  const double lambda = std::max(0.0, eig.eigenvalues()(1));
  Eigen::Vector2d z = std::sqrt(lambda) * eig.eigenvectors().col(1);
  if (flip) z = -z;
  Eigen::Matrix3d r;
  r.row(0) << p(0, 0), p(0, 1), z(0);
  r.row(1) << p(1, 0), p(1, 1), z(1);
  r.row(2) = r.row(0).cross(r.row(1));
  // Nearest rotation (noise leaves the rows slightly off orthonormal).
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d u = svd.matrixU();
  if ((u * svd.matrixV().transpose()).determinant() < 0) u.col(2) = -u.col(2);
  Pose pose;
  pose.rotation = u * svd.matrixV().transpose();
  pose.translation = Eigen::Vector3d((b.x() - principal.x()) / scale,
                                     (b.y() - principal.y()) / scale, 0.0);
  return pose.ToRt();
}

// Least-squares affine map of one view: pixel = A (x, y) + b.
void FitAffine(const BoardView& view, Eigen::Matrix2d* a, Eigen::Vector2d* b) {
  Eigen::MatrixXd design(view.pixels.size(), 3);
  Eigen::MatrixXd rhs(view.pixels.size(), 2);
  for (size_t i = 0; i < view.pixels.size(); ++i) {
    design.row(i) << view.board_points[i].x(), view.board_points[i].y(), 1.0;
    rhs.row(i) = view.pixels[i].transpose();
  }
  const Eigen::MatrixXd x = design.colPivHouseholderQr().solve(rhs);  // 3 x 2
  *a = x.topRows(2).transpose();
  *b = x.row(2).transpose();
}

// Seeds one camera: intrinsics and the rt_cam_from_board of each of its views. `flip_alternative`
// receives, for telecentric cameras, the other tilt sign of each view (empty otherwise).
void SeedCamera(const RigCameraSpec& spec, const ModelInfo& model, const CameraViews& cv,
                std::vector<double>* intrinsics, std::vector<Rt>* rt_cam_from_board,
                std::vector<Rt>* flip_alternative) {
  const Eigen::Vector2d centre((spec.width - 1) / 2.0, (spec.height - 1) / 2.0);
  rt_cam_from_board->clear();
  flip_alternative->clear();
  if (model.orthographic) {
    std::vector<double> scales;
    std::vector<Eigen::Matrix2d> as;
    std::vector<Eigen::Vector2d> bs;
    for (const BoardView& view : cv.views) {
      Eigen::Matrix2d a;
      Eigen::Vector2d b;
      FitAffine(view, &a, &b);
      as.push_back(a);
      bs.push_back(b);
      scales.push_back(Eigen::JacobiSVD<Eigen::Matrix2d>(a).singularValues()(0));
    }
    std::vector<double> sorted = scales;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double scale = sorted[sorted.size() / 2];
    *intrinsics = {scale, scale, centre.x(), centre.y()};
    intrinsics->resize(model.num_intrinsics, 0.0);  // no radial distortion to start
    for (size_t i = 0; i < as.size(); ++i) {
      rt_cam_from_board->push_back(AffineBoardPose(as[i], bs[i], scale, centre, false));
      flip_alternative->push_back(AffineBoardPose(as[i], bs[i], scale, centre, true));
    }
    return;
  }
  std::vector<BoardView> seed_views;
  for (const BoardView& view : cv.views) {
    if (view.pixels.size() >= kMinCornersForSeed) seed_views.push_back(view);
  }
  PinholeSeed seed;
  try {
    seed = SeedPinhole(seed_views, spec.width, spec.height);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(fmt::format("camera '{}': {}", spec.name, e.what()));
  }
  intrinsics->assign(model.num_intrinsics, 0.0);
  (*intrinsics)[0] = seed.fx;
  (*intrinsics)[1] = seed.fy;
  (*intrinsics)[2] = seed.cx;
  (*intrinsics)[3] = seed.cy;
  // Zero distortion is the pinhole for the OpenCV models and the stereographic core for the
  // splined ones (which match a pinhole of the same focal length near the centre).
  const CameraModel camera = CameraOf(spec, *intrinsics);
  for (const BoardView& view : cv.views) {
    rt_cam_from_board->push_back(EstimateBoardPose(camera, view));
  }
}

// The pose among `candidates` closest to all others (a medoid: one wrong view, or the wrong tilt
// sign of a telecentric view, cannot drag it).
Pose Medoid(const std::vector<Pose>& candidates) {
  // 1 rad of rotation weighs like 0.1 m of translation (a rig spans ~1 m).
  constexpr double kMetresPerRadian = 0.1;
  size_t best = 0;
  double best_sum = INFINITY;
  for (size_t i = 0; i < candidates.size(); ++i) {
    double sum = 0;
    for (size_t j = 0; j < candidates.size(); ++j) {
      sum += AngleBetween(candidates[i].rotation, candidates[j].rotation) * kMetresPerRadian +
             (candidates[i].translation - candidates[j].translation).norm();
    }
    if (sum < best_sum) {
      best_sum = sum;
      best = i;
    }
  }
  return candidates[best];
}

// Robust spread of residual coordinates: 1.4826 x median |component|.
double RobustSigma(const std::vector<Eigen::Vector2d>& residuals) {
  std::vector<double> values;
  for (const Eigen::Vector2d& r : residuals) {
    values.push_back(std::abs(r.x()));
    values.push_back(std::abs(r.y()));
  }
  if (values.empty()) return 0.0;
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return kMadToSigma * values[values.size() / 2];
}

// ---------------------------------------------------------------------------------------------
// --model auto

// A pinhole fit whose focal length and board distances correlate beyond this is degenerate: the
// data cannot tell a longer lens further away from a shorter one closer (issue 4 measured > 0.99
// for f ~ 20 000 px at 6 m, with a 20 % wrong focal length at the same RMS).
constexpr double kDegenerateCorrelation = 0.99;
constexpr int kCrossValidationFolds = 5;
constexpr size_t kMinViewsForAuto = 4;

// The candidates of --model auto, simplest first.
const char* const kAutoCandidates[] = {kOrthographic, "LENSMODEL_PINHOLE", "LENSMODEL_OPENCV4",
                                       "LENSMODEL_OPENCV8"};

struct ModelChoice {
  std::string model;
  std::string reason;
};

// One camera alone with `spec`'s model, fitted to the active observations (camera index 0): seed,
// the staged solve, then the full model. Returns the state; `correlation` as Stage's.
State FitAlone(const RigCameraSpec& spec, const ModelInfo& model,
               const std::vector<Observation>& observations, const RigSolveOptions& options,
               double* correlation) {
  State state;
  state.intrinsics.resize(1);
  state.rt_cam_from_world.assign(1, Rt{0, 0, 0, 0, 0, 0});
  const CameraViews cv = ViewsOfCamera(observations, 0);
  std::vector<Rt> poses, alternatives;
  SeedCamera(spec, model, cv, &state.intrinsics[0], &poses, &alternatives);
  for (size_t i = 0; i < poses.size(); ++i) state.rt_cam_from_board[{0, cv.times[i]}] = poses[i];
  const std::vector<ModelInfo> models = {model};
  if (model.staged_from >= 0) SolveState(models, {0}, observations, {false, true}, 0, options, &state);
  Stage full{false, false};
  full.focal_distance_correlation = correlation;
  SolveState(models, {0}, observations, full, 0, options, &state);
  return state;
}

// Held-out reprojection RMS of `spec`'s model over `folds` folds of the camera's board poses:
// the intrinsics are fitted without the fold's views, then only those views' board poses are
// fitted with the intrinsics fixed. Residuals beyond outlier_k robust sigmas are left out, so an
// outlier weighs alike on every model.
double CrossValidatedRms(const RigCameraSpec& spec, const std::vector<Observation>& observations,
                         const std::vector<int>& times, const RigSolveOptions& options) {
  const ModelInfo model = ParseSpec(spec);
  const std::vector<ModelInfo> models = {model};
  const int folds = std::min<int>(kCrossValidationFolds, static_cast<int>(times.size()));
  std::vector<Eigen::Vector2d> residuals;
  for (int fold = 0; fold < folds; ++fold) {
    std::set<int> held_out;
    for (size_t i = fold; i < times.size(); i += folds) held_out.insert(times[i]);
    std::vector<Observation> train = observations, test = observations;
    for (Observation& o : train) o.active = o.active && !held_out.count(o.time);
    for (Observation& o : test) o.active = o.active && held_out.count(o.time);
    State state = FitAlone(spec, model, train, options, nullptr);
    // Seed the held-out poses through the fitted camera.
    const CameraViews test_views = ViewsOfCamera(test, 0);
    const CameraModel camera = CameraOf(spec, state.intrinsics[0]);
    for (size_t i = 0; i < test_views.times.size(); ++i) {
      Rt pose;
      if (model.orthographic) {
        Eigen::Matrix2d a;
        Eigen::Vector2d b;
        FitAffine(test_views.views[i], &a, &b);
        pose = AffineBoardPose(a, b, camera.intrinsics[0],
                               Eigen::Vector2d(camera.intrinsics[2], camera.intrinsics[3]), false);
      } else {
        pose = EstimateBoardPose(camera, test_views.views[i]);
      }
      state.rt_cam_from_board[{0, test_views.times[i]}] = pose;
    }
    SolveState(models, {0}, test, {false, false, true}, 0, options, &state);
    const std::map<int, std::vector<int>> per_time = CamerasPerTime(test);
    for (const Observation& o : test) {
      if (!o.active) continue;
      const Eigen::Vector2d r = Residual(models, state, per_time, false, o);
      if (r.allFinite()) residuals.push_back(r);
    }
  }
  const double sigma = RobustSigma(residuals);
  double sum_sq = 0;
  size_t n = 0;
  for (const Eigen::Vector2d& r : residuals) {
    if (options.outlier_k > 0 && r.norm() > options.outlier_k * sigma) continue;
    sum_sq += r.squaredNorm();
    ++n;
  }
  return n ? std::sqrt(sum_sq / (2.0 * n)) : INFINITY;
}

// --model auto for one camera: orthographic if a pinhole fit is degenerate, else the simplest
// candidate whose cross-validated RMS is within model_selection_tolerance of the best.
ModelChoice ChooseModel(const RigCameraSpec& spec, const std::vector<Observation>& observations,
                        const RigSolveOptions& options) {
  std::vector<int> times;
  for (const auto& [time, cams] : CamerasPerTime(observations)) times.push_back(time);
  if (times.size() < kMinViewsForAuto) {
    throw std::runtime_error(fmt::format(
        "camera '{}': {} board view(s) (--model auto needs >= {} to cross-validate)", spec.name,
        times.size(), kMinViewsForAuto));
  }
  RigCameraSpec pinhole = spec;
  pinhole.lensmodel = "LENSMODEL_PINHOLE";
  double correlation = NAN;  // NaN (no covariance) does not count as degenerate
  FitAlone(pinhole, ParseSpec(pinhole), observations, options, &correlation);
  if (correlation > kDegenerateCorrelation) {
    return {kOrthographic,
            fmt::format("auto: orthographic, because the pinhole fit is degenerate (focal length "
                        "and board distance correlate {:.4f} > {}: a telecentric or long lens)",
                        correlation, kDegenerateCorrelation)};
  }
  std::vector<std::pair<std::string, double>> scores;
  double best = INFINITY;
  for (const char* candidate : kAutoCandidates) {
    RigCameraSpec s = spec;
    s.lensmodel = candidate;
    double rms = INFINITY;
    try {
      rms = CrossValidatedRms(s, observations, times, options);
    } catch (const std::runtime_error& e) {
      spdlog::debug("model selection: camera '{}': {} failed: {}", spec.name, candidate, e.what());
    }
    scores.push_back({candidate, rms});
    best = std::min(best, rms);
  }
  if (!std::isfinite(best)) {
    throw std::runtime_error(
        fmt::format("camera '{}': --model auto: no candidate model could be fitted", spec.name));
  }
  std::string table;
  for (const auto& [name, rms] : scores) {
    table += fmt::format("{}{} {:.4f} px", table.empty() ? "" : ", ", name, rms);
  }
  for (const auto& [name, rms] : scores) {
    if (rms <= best * (1.0 + options.model_selection_tolerance)) {
      return {name, fmt::format("auto: {}, the simplest model within {:.0f} % of the best "
                                "held-out RMS ({}-fold cross-validation over board poses: {}); "
                                "pinhole focal/distance correlation {:.4f}",
                                name, 100 * options.model_selection_tolerance,
                                std::min<int>(kCrossValidationFolds, times.size()), table,
                                correlation)};
    }
  }
  return {scores.back().first, "auto: fallback"};  // unreachable: best is in scores
}

}  // namespace

std::string CheckSolveModel(const RigCameraSpec& spec) {
  RigCameraSpec probe = spec;
  probe.width = probe.height = 1;
  if (probe.lensmodel == kAutoModel) probe.lensmodel = kOrthographic;
  try {
    ParseSpec(probe);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return {};
}

double CornerResidual::norm_px() const { return std::hypot(dx_px, dy_px); }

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
        if (!ProjectionJacobian(camera, p, &j_parameters)) continue;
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
        const double sigma_m = LargerSigma(m * covariance * m.transpose());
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

std::string RigSolveOptions::Check() const {
  if (reference_camera < 0) {
    return fmt::format("RigSolveOptions::reference_camera = {}, expected >= 0", reference_camera);
  }
  if (!(loss_scale_px > 0) || !std::isfinite(loss_scale_px)) {
    return fmt::format("RigSolveOptions::loss_scale_px = {}, expected > 0", loss_scale_px);
  }
  if (!(outlier_k >= 0) || !std::isfinite(outlier_k)) {
    return fmt::format("RigSolveOptions::outlier_k = {}, expected >= 0 (0: no rejection)",
                       outlier_k);
  }
  if (outlier_k > 0 && outlier_k < 2) {
    return fmt::format(
        "RigSolveOptions::outlier_k = {}, expected 0 or >= 2 (below 2 sigma good corners go)",
        outlier_k);
  }
  if (!(model_selection_tolerance >= 0) || !std::isfinite(model_selection_tolerance)) {
    return fmt::format("RigSolveOptions::model_selection_tolerance = {}, expected >= 0",
                       model_selection_tolerance);
  }
  if (max_outlier_rounds < 0) {
    return fmt::format("RigSolveOptions::max_outlier_rounds = {}, expected >= 0",
                       max_outlier_rounds);
  }
  if (max_iterations < 1) {
    return fmt::format("RigSolveOptions::max_iterations = {}, expected >= 1", max_iterations);
  }
  if (!(distortion_prior_sigma >= 0) || !std::isfinite(distortion_prior_sigma)) {
    return fmt::format("RigSolveOptions::distortion_prior_sigma = {}, expected >= 0 (0: off)",
                       distortion_prior_sigma);
  }
  if (threads < 0) return fmt::format("RigSolveOptions::threads = {}, expected >= 0", threads);
  if (volume) {
    if (const std::string error = volume->Check(); !error.empty()) {
      return "RigSolveOptions::volume: " + error;
    }
  }
  return {};
}

std::vector<std::vector<int>> CameraIslands(int num_cameras, const std::vector<RigView>& views,
                                            int reference_camera) {
  std::map<int, std::set<int>> cameras_per_time;
  for (const RigView& view : views) {
    if (view.corners.size() >= kMinCornersForPose && view.camera >= 0 && view.camera < num_cameras) {
      cameras_per_time[view.time].insert(view.camera);
    }
  }
  // Union-find over cameras.
  std::vector<int> parent(num_cameras);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&parent](int c) {
    while (parent[c] != c) c = parent[c] = parent[parent[c]];
    return c;
  };
  for (const auto& [time, cameras] : cameras_per_time) {
    for (const int c : cameras) parent[find(c)] = find(*cameras.begin());
  }
  std::map<int, std::vector<int>> groups;
  for (int c = 0; c < num_cameras; ++c) groups[find(c)].push_back(c);
  std::vector<std::vector<int>> islands;
  if (reference_camera >= 0 && reference_camera < num_cameras) {
    islands.push_back(groups[find(reference_camera)]);
    groups.erase(find(reference_camera));
  }
  for (auto& [root, members] : groups) islands.push_back(std::move(members));
  return islands;
}

RigSolveResult SolveRig(const Board& board, const std::vector<RigCameraSpec>& requested,
                        const std::vector<RigView>& views, const RigSolveOptions& options) {
  // The cameras as solved: --model auto's choice replaces "auto".
  std::vector<RigCameraSpec> cameras = requested;
  if (const std::string error = options.Check(); !error.empty()) throw std::runtime_error(error);
  if (const std::string error = board.Check(); !error.empty()) throw std::runtime_error(error);
  const int num_cameras = static_cast<int>(cameras.size());
  if (num_cameras == 0) throw std::runtime_error("no cameras to solve for");
  if (options.reference_camera >= num_cameras) {
    throw std::runtime_error(fmt::format("RigSolveOptions::reference_camera = {}, expected < {}",
                                         options.reference_camera, num_cameras));
  }
  for (int c = 0; c < num_cameras; ++c) {
    if (cameras[c].lensmodel != kAutoModel) ParseSpec(cameras[c]);
    for (int d = 0; d < c; ++d) {
      if (cameras[d].name == cameras[c].name) {
        throw std::runtime_error(fmt::format("camera '{}': the name is used twice", cameras[c].name));
      }
    }
  }

  // Flatten the corners; check the views.
  std::vector<Observation> observations;
  std::map<std::pair<int, int>, int> view_of;  // (camera, time) -> view index
  for (size_t v = 0; v < views.size(); ++v) {
    const RigView& view = views[v];
    if (view.camera < 0 || view.camera >= num_cameras) {
      throw std::runtime_error(fmt::format("{}: camera index {} (expected 0 to {})", view.image,
                                           view.camera, num_cameras - 1));
    }
    if (view.time < 0) {
      throw std::runtime_error(fmt::format("{}: time {} (expected >= 0)", view.image, view.time));
    }
    const auto [it, inserted] = view_of.insert({{view.camera, view.time}, static_cast<int>(v)});
    if (!inserted && !view.corners.empty() && !views[it->second].corners.empty()) {
      throw std::runtime_error(fmt::format(
          "{} and {}: camera '{}' has two views at time {} (expected one image per camera per "
          "instant)",
          views[it->second].image, view.image, cameras[view.camera].name, view.time));
    }
    if (!inserted && views[it->second].corners.empty()) it->second = static_cast<int>(v);
    for (const TagCorner& corner : view.corners) {
      if (!board.HasTag(corner.tag_id) || corner.corner < 0 || corner.corner > 3) {
        throw std::runtime_error(fmt::format("{}: tag {} corner {} is not on the board ({})",
                                             view.image, corner.tag_id, corner.corner,
                                             board.Summary()));
      }
      if (!corner.pixel.allFinite()) continue;
      Observation o;
      o.camera = view.camera;
      o.time = view.time;
      o.view = static_cast<int>(v);
      o.tag_id = corner.tag_id;
      o.corner = corner.corner;
      o.p_board = board.CornerPoint(corner.tag_id, corner.corner);
      o.pixel = corner.pixel;
      observations.push_back(o);
    }
  }

  // Models: as requested, or chosen.
  RigSolveResult result;
  std::vector<ModelInfo> models;
  for (int c = 0; c < num_cameras; ++c) {
    if (cameras[c].lensmodel == kAutoModel) {
      std::vector<Observation> own;
      for (const Observation& o : observations) {
        if (o.camera != c) continue;
        own.push_back(o);
        own.back().camera = 0;
      }
      RigCameraSpec probe = cameras[c];
      probe.lensmodel = kOrthographic;
      ParseSpec(probe);  // name and imager checks before the fits
      const ModelChoice choice = ChooseModel(cameras[c], own, options);
      cameras[c].lensmodel = choice.model;
      result.model_reasons.push_back(choice.reason);
      spdlog::info("rig solve: camera '{}': {}", cameras[c].name, choice.reason);
    } else {
      result.model_reasons.push_back("as requested");
    }
    models.push_back(ParseSpec(cameras[c]));
  }

  // Enough views for each model?
  std::vector<CameraViews> camera_views(num_cameras);
  for (int c = 0; c < num_cameras; ++c) {
    camera_views[c] = ViewsOfCamera(observations, c);
    int seed_views = 0;
    for (const BoardView& view : camera_views[c].views) {
      seed_views += view.pixels.size() >= kMinCornersForSeed ? 1 : 0;
    }
    const int needed = models[c].min_views;
    if (seed_views < needed) {
      throw std::runtime_error(fmt::format(
          "camera '{}': {} board view(s) with >= {} corners ({} needs >= {})", cameras[c].name,
          seed_views, kMinCornersForSeed, cameras[c].lensmodel, needed));
    }
  }

  // Connected?
  const std::vector<std::vector<int>> islands =
      CameraIslands(num_cameras, views, options.reference_camera);
  if (islands.size() > 1) {
    std::string others;
    for (size_t i = 1; i < islands.size(); ++i) {
      others += (i > 1 ? ", " : "") + NameList(cameras, islands[i]);
    }
    throw std::runtime_error(fmt::format("cameras {} share no board pose with {}", others,
                                         NameList(cameras, islands[0])));
  }

  // 1. Each camera alone: seed, then solve its intrinsics with its own board poses.
  State state;
  state.intrinsics.resize(num_cameras);
  state.rt_cam_from_world.assign(num_cameras, Rt{0, 0, 0, 0, 0, 0});
  std::map<std::pair<int, int>, Rt> flipped;  // telecentric views: the other tilt sign
  for (int c = 0; c < num_cameras; ++c) {
    std::vector<Rt> poses, alternatives;
    SeedCamera(cameras[c], models[c], camera_views[c], &state.intrinsics[c], &poses,
               &alternatives);
    for (size_t i = 0; i < poses.size(); ++i) {
      state.rt_cam_from_board[{c, camera_views[c].times[i]}] = poses[i];
      if (!alternatives.empty()) flipped[{c, camera_views[c].times[i]}] = alternatives[i];
    }
    const SolveOutcome alone = SolveState(models, {c}, observations, {false, true},
                                          options.reference_camera, options, &state);
    spdlog::debug("rig solve: camera '{}' alone: {}", cameras[c].name, alone.summary);
  }

  // 2. Camera poses through the camera graph: a maximum spanning tree (edge weight = board poses
  // two cameras share) grown from the reference camera, each camera placed from the medoid of
  // the poses its shared views give.
  const std::map<int, std::vector<int>> cameras_per_time = CamerasPerTime(observations);
  std::vector<char> placed(num_cameras, 0);
  placed[options.reference_camera] = 1;
  for (int step = 1; step < num_cameras; ++step) {
    int best_new = -1, best_from = -1, best_shared = 0;
    for (int from = 0; from < num_cameras; ++from) {
      if (!placed[from]) continue;
      for (int to = 0; to < num_cameras; ++to) {
        if (placed[to]) continue;
        int shared = 0;
        for (const auto& [time, cams] : cameras_per_time) {
          const bool has_from = std::find(cams.begin(), cams.end(), from) != cams.end();
          const bool has_to = std::find(cams.begin(), cams.end(), to) != cams.end();
          shared += has_from && has_to ? 1 : 0;
        }
        if (shared > best_shared) {
          best_shared = shared;
          best_new = to;
          best_from = from;
        }
      }
    }
    // Connectivity was checked above.
    assert(best_new >= 0);
    const Pose from_from_world = Pose::FromRt(state.rt_cam_from_world[best_from]);
    std::vector<Pose> candidates;
    for (const auto& [time, cams] : cameras_per_time) {
      if (std::find(cams.begin(), cams.end(), best_from) == cams.end() ||
          std::find(cams.begin(), cams.end(), best_new) == cams.end()) {
        continue;
      }
      const Pose board_from_world =
          Pose::FromRt(state.rt_cam_from_board.at({best_from, time})).Inverse() * from_from_world;
      candidates.push_back(Pose::FromRt(state.rt_cam_from_board.at({best_new, time})) *
                           board_from_world);
      if (flipped.count({best_new, time})) {
        candidates.push_back(Pose::FromRt(flipped.at({best_new, time})) * board_from_world);
      }
    }
    state.rt_cam_from_world[best_new] = Medoid(candidates).ToRt();
    placed[best_new] = 1;
  }
  // Board poses seen by several cameras move into the world frame, from the camera that saw most
  // of the board (preferring perspective cameras, whose board poses have no tilt ambiguity).
  for (const auto& [time, cams] : cameras_per_time) {
    if (cams.size() < 2) continue;
    int best = -1;
    double best_score = -1;
    for (const int c : cams) {
      size_t corners = 0;
      for (const Observation& o : observations) corners += (o.camera == c && o.time == time);
      const double score = static_cast<double>(corners) + (models[c].orthographic ? 0 : 1e6);
      if (score > best_score) {
        best_score = score;
        best = c;
      }
    }
    state.rt_world_from_board[time] =
        (Pose::FromRt(state.rt_cam_from_world[best]).Inverse() *
         Pose::FromRt(state.rt_cam_from_board.at({best, time})))
            .ToRt();
  }

  // 3. Jointly, with outlier rounds.
  std::vector<int> all(num_cameras);
  std::iota(all.begin(), all.end(), 0);
  SolveOutcome outcome;
  const bool any_staged = std::any_of(models.begin(), models.end(),
                                      [](const ModelInfo& m) { return m.staged_from >= 0; });
  if (any_staged) {
    outcome = SolveState(models, all, observations, {true, true}, options.reference_camera,
                         options, &state);
    spdlog::debug("rig solve: simpler models first: {}", outcome.summary);
  }
  for (int round = 0;; ++round) {
    outcome = SolveState(models, all, observations, {true, false}, options.reference_camera,
                         options, &state);
    spdlog::debug("rig solve: round {}: {}", round, outcome.summary);
    if (options.outlier_k <= 0 || round >= options.max_outlier_rounds) break;
    const std::map<int, std::vector<int>> per_time = CamerasPerTime(observations);
    std::vector<std::vector<Eigen::Vector2d>> per_camera(num_cameras);
    std::vector<Eigen::Vector2d> residuals(observations.size(), Eigen::Vector2d::Constant(NAN));
    for (size_t i = 0; i < observations.size(); ++i) {
      if (!observations[i].active) continue;
      residuals[i] = Residual(models, state, per_time, true, observations[i]);
      if (residuals[i].allFinite()) per_camera[observations[i].camera].push_back(residuals[i]);
    }
    std::vector<double> sigma(num_cameras);
    for (int c = 0; c < num_cameras; ++c) sigma[c] = RobustSigma(per_camera[c]);
    int dropped = 0;
    for (size_t i = 0; i < observations.size(); ++i) {
      Observation& o = observations[i];
      if (!o.active || !residuals[i].allFinite()) continue;
      const double norm = residuals[i].norm();
      if (norm > options.outlier_k * sigma[o.camera]) {
        o.active = false;
        ++dropped;
        result.dropped.push_back({RefOf(o, views), norm, round + 1});
      }
    }
    if (dropped == 0) break;
    ++result.outlier_rounds;
    spdlog::debug("rig solve: round {} dropped {} corners", round + 1, dropped);
  }

  // Uncertainty: the covariance at the final solution, scaled by the residual variance per
  // coordinate (the pooled RMS^2: Ceres assumes unit-variance residuals).
  std::vector<Eigen::MatrixXd> covariance;
  {
    Stage last{true, false};
    last.camera_covariance = &covariance;
    SolveState(models, all, observations, last, options.reference_camera, options, &state);
  }

  // Results.
  result.converged = outcome.converged;
  result.final_cost = outcome.cost;
  result.ceres_summary = outcome.summary;
  result.stats.resize(num_cameras);
  const std::map<int, std::vector<int>> per_time = CamerasPerTime(observations);
  std::vector<std::vector<Eigen::Vector2d>> per_camera(num_cameras);
  std::vector<std::set<int>> times_used(num_cameras);
  for (const Observation& o : observations) {
    if (!o.active) continue;
    const Eigen::Vector2d r = Residual(models, state, per_time, true, o);
    if (!r.allFinite()) continue;
    per_camera[o.camera].push_back(r);
    times_used[o.camera].insert(o.time);
    result.residuals.push_back({RefOf(o, views), r.x(), r.y()});
  }
  for (const DroppedCorner& d : result.dropped) ++result.stats[d.camera].dropped;
  // The residual variance per coordinate, pooled over all kept corners.
  double variance = 0;
  for (const CornerResidual& r : result.residuals) {
    variance += 0.5 * (r.dx_px * r.dx_px + r.dy_px * r.dy_px);
  }
  if (!result.residuals.empty()) variance /= static_cast<double>(result.residuals.size());
  for (int c = 0; c < num_cameras; ++c) {
    CameraSolveStats& s = result.stats[c];
    s.views = static_cast<int>(times_used[c].size());
    s.corners = static_cast<int>(per_camera[c].size());
    double sum_sq = 0;
    for (const Eigen::Vector2d& r : per_camera[c]) sum_sq += r.squaredNorm();
    s.rms_px = s.corners ? std::sqrt(sum_sq / (2.0 * s.corners)) : 0.0;
    s.robust_sigma_px = RobustSigma(per_camera[c]);
    for (const CornerResidual& r : result.residuals) {
      if (r.camera == c) s.worst.push_back(r);
    }
    std::sort(s.worst.begin(), s.worst.end(),
              [](const CornerResidual& a, const CornerResidual& b) { return a.norm_px() > b.norm_px(); });
    if (s.worst.size() > kWorstPerCamera) s.worst.resize(kWorstPerCamera);

    CameraModel camera = CameraOf(cameras[c], state.intrinsics[c]);
    camera.rt_cam_from_world = state.rt_cam_from_world[c];
    if (c < static_cast<int>(covariance.size()) && covariance[c].size() > 0) {
      s.covariance = covariance[c] * variance;
      // At the median distance of this camera's board poses.
      std::vector<double> ranges;
      const Pose cam_from_world = Pose::FromRt(state.rt_cam_from_world[c]);
      for (const int time : times_used[c]) {
        const auto single = state.rt_cam_from_board.find({c, time});
        const auto it = per_time.find(time);
        const bool in_world = it != per_time.end() && it->second.size() >= 2;
        const Pose cam_from_board =
            in_world ? cam_from_world * Pose::FromRt(state.rt_world_from_board.at(time))
                     : Pose::FromRt(single->second);
        ranges.push_back(cam_from_board.translation.norm());
      }
      std::sort(ranges.begin(), ranges.end());
      if (!ranges.empty()) {
        s.uncertainty = GridUncertainty(camera, s.covariance, ranges[ranges.size() / 2]);
      }
      s.pose_uncertainty = PoseSigmas(camera, s.covariance);
    }
    result.rig.cameras.push_back(camera);
  }
  // Every board pose in the world frame.
  int max_time = -1;
  for (const RigView& view : views) max_time = std::max(max_time, view.time);
  result.rt_world_from_board.assign(max_time + 1, Rt{NAN, NAN, NAN, NAN, NAN, NAN});
  for (const auto& [time, rt] : state.rt_world_from_board) result.rt_world_from_board[time] = rt;
  for (const auto& [key, rt] : state.rt_cam_from_board) {
    const auto it = per_time.find(key.second);
    if (it != per_time.end() && it->second.size() >= 2) continue;
    result.rt_world_from_board[key.second] =
        (Pose::FromRt(state.rt_cam_from_world[key.first]).Inverse() * Pose::FromRt(rt)).ToRt();
  }

  // The rays' error: in the reconstruction volume, else in the box of the board corners seen
  // (where the calibration has data).
  result.rig.volume = options.volume;
  VolumeBox box;
  std::string box_name = "volume";
  if (options.volume) {
    box = *options.volume;
  } else {
    box_name = "boards";
    box.min_m = Eigen::Vector3d::Constant(INFINITY);
    box.max_m = Eigen::Vector3d::Constant(-INFINITY);
    for (const Observation& o : observations) {
      if (!o.active || !std::isfinite(result.rt_world_from_board[o.time][0])) continue;
      const Eigen::Vector3d p = Pose::FromRt(result.rt_world_from_board[o.time]) * o.p_board;
      box.min_m = box.min_m.cwiseMin(p);
      box.max_m = box.max_m.cwiseMax(p);
    }
  }
  for (int c = 0; c < num_cameras; ++c) {
    if (result.stats[c].covariance.size() == 0 || !box.min_m.allFinite()) continue;
    result.stats[c].ray_uncertainty =
        RayErrorInBox(result.rig.cameras[c], result.stats[c].covariance, box, box_name);
  }
  return result;
}

// ---------------------------------------------------------------------------------------------
// calib-report.yaml

void WriteCalibReport(const RigSolveResult& result, const std::vector<std::string>& notes,
                      const std::string& path, const std::vector<std::string>& plots) {
  using internal::FormatDouble;
  // YAML's NaN is .nan ("nan" would read back as a string).
  auto Fixed = [](double value, int digits) {
    return std::isfinite(value) ? fmt::format("{:.{}f}", value, digits) : std::string(".nan");
  };
  auto quote = [](const std::string& text) {
    std::string out = "\"";
    for (const char ch : text) {
      if (ch == '"' || ch == '\\') out += '\\';
      out += ch;
    }
    return out + "\"";
  };
  std::string out =
      "# TomoFluid calibration report (docs/calibration.md). Pixels in mrcal's convention;\n"
      "# rms_px is per residual coordinate: sqrt(sum(dx^2 + dy^2) / (2 corners)).\n";
  out += fmt::format("converged: {}\n", result.converged ? "true" : "false");
  out += fmt::format("outlier_rounds: {}\n", result.outlier_rounds);
  out += fmt::format("final_cost: {}\n", FormatDouble(result.final_cost));
  out += fmt::format("ceres: {}\n", quote(result.ceres_summary));
  int board_poses = 0;
  for (const auto& rt : result.rt_world_from_board) board_poses += std::isfinite(rt[0]) ? 1 : 0;
  out += fmt::format("board_poses: {}\n", board_poses);
  out += "cameras:\n";
  for (size_t c = 0; c < result.rig.cameras.size(); ++c) {
    const CameraModel& camera = result.rig.cameras[c];
    const CameraSolveStats& s = result.stats[c];
    out += fmt::format("  - name: {}\n", quote(camera.name));
    out += fmt::format("    model: {}\n", camera.lensmodel);
    if (c < result.model_reasons.size()) {
      out += fmt::format("    model_reason: {}\n", quote(result.model_reasons[c]));
    }
    out += fmt::format("    imagersize: [{}, {}]\n", camera.width, camera.height);
    out += fmt::format("    views: {}\n", s.views);
    out += fmt::format("    corners: {}\n", s.corners);
    out += fmt::format("    corners_dropped: {}\n", s.dropped);
    out += fmt::format("    rms_px: {:.5f}\n", s.rms_px);
    out += fmt::format("    robust_sigma_px: {:.5f}\n", s.robust_sigma_px);
    const ProjectionUncertainty& pu = s.uncertainty;
    out += "    projection_uncertainty:   # 1 sigma px, 9 x 9 pixels, points range_m along rays\n";
    out += fmt::format("      range_m: {}\n", Fixed(pu.range_m, 4));
    out += fmt::format("      centre_px: {}   # intrinsics only: a point in the camera frame\n",
                       Fixed(pu.centre_px, 5));
    out += fmt::format("      mean_px: {}\n      worst_px: {}\n", Fixed(pu.mean_px, 5),
                       Fixed(pu.worst_px, 5));
    out += fmt::format("      world_centre_px: {}   # intrinsics and pose: a point in the world\n",
                       Fixed(pu.world_centre_px, 5));
    out += fmt::format("      world_mean_px: {}\n      world_worst_px: {}\n",
                       Fixed(pu.world_mean_px, 5), Fixed(pu.world_worst_px, 5));
    const PoseUncertainty& po = s.pose_uncertainty;
    out += fmt::format(
        "    pose_uncertainty:   # 1 sigma (RMS length) relative to the reference camera\n"
        "      rotation_deg: {}\n      translation_mm: {}\n      centre_mm: {}\n",
        Fixed(po.rotation_deg, 6), Fixed(po.translation_mm, 5), Fixed(po.centre_mm, 5));
    const RayUncertainty& ray = s.ray_uncertainty;
    out += "    ray_uncertainty:   # 1 sigma ray displacement across the ray, points of box\n";
    out += fmt::format("      box: {}\n", ray.box.empty() ? "null" : ray.box);
    out += fmt::format("      min_m: [{}, {}, {}]\n      max_m: [{}, {}, {}]\n",
                       Fixed(ray.min_m.x(), 5), Fixed(ray.min_m.y(), 5), Fixed(ray.min_m.z(), 5),
                       Fixed(ray.max_m.x(), 5), Fixed(ray.max_m.y(), 5), Fixed(ray.max_m.z(), 5));
    out += fmt::format("      points: {}\n      mean_mm: {}\n      worst_mm: {}\n", ray.points,
                       Fixed(ray.mean_mm, 5), Fixed(ray.worst_mm, 5));
    out += fmt::format("      voxel_size_m: {}\n      mean_voxels: {}\n      worst_voxels: {}\n",
                       Fixed(ray.voxel_size_m, 6), Fixed(ray.mean_voxels, 4),
                       Fixed(ray.worst_voxels, 4));
    out += "    worst_residuals:   # image, tag, corner, dx, dy, |r| (px)\n";
    for (const CornerResidual& r : s.worst) {
      out += fmt::format("      - {{image: {}, tag: {}, corner: {}, dx_px: {:.4f}, dy_px: {:.4f}, "
                         "norm_px: {:.4f}}}\n",
                         quote(r.image), r.tag_id, r.corner, r.dx_px, r.dy_px, r.norm_px());
    }
  }
  out += fmt::format("dropped:   # {} corners, by the outlier rounds\n", result.dropped.size());
  for (const DroppedCorner& d : result.dropped) {
    out += fmt::format("  - {{camera: {}, image: {}, tag: {}, corner: {}, residual_px: {:.4f}, "
                       "round: {}}}\n",
                       quote(result.rig.cameras[d.camera].name), quote(d.image), d.tag_id,
                       d.corner, d.residual_px, d.round);
  }
  if (!plots.empty()) {
    out += "plots:   # PNG files beside this report (docs/calibration.md)\n";
    for (const std::string& plot : plots) out += "  - " + quote(plot) + "\n";
  }
  if (!notes.empty()) {
    out += "notes:\n";
    for (const std::string& note : notes) out += "  - " + quote(note) + "\n";
  }
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  file << out;
  file.close();
  if (!file) throw std::runtime_error(fmt::format("{}: cannot write", path));
}

std::vector<std::string> SaveRigSolve(const RigSolveResult& result,
                                      const std::vector<std::string>& notes,
                                      const std::string& out_dir, bool plots) {
  std::error_code error;
  std::filesystem::create_directories(out_dir, error);
  if (error) throw std::runtime_error(fmt::format("{}: cannot create ({})", out_dir, error.message()));
  const std::filesystem::path dir(out_dir);
  std::vector<std::string> written;
  written.push_back((dir / "rig.yaml").string());
  SaveRig(result.rig, written.back());
  for (const CameraModel& camera : result.rig.cameras) {
    if (camera.IsOrthographic()) continue;
    written.push_back((dir / (camera.name + ".cameramodel")).string());
    SaveCameraModel(camera, written.back());
  }
  std::vector<std::string> plot_names;
  if (plots) {
    for (const std::string& plot : WriteSolvePlots(result, out_dir)) {
      written.push_back(plot);
      plot_names.push_back(std::filesystem::path(plot).filename().string());
    }
  }
  written.push_back((dir / "calib-report.yaml").string());
  WriteCalibReport(result, notes, written.back(), plot_names);
  return written;
}

}  // namespace tomofluid::calib
