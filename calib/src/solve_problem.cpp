// The rig solve's problem: camera specs and what their models need, the observations, the Ceres
// problem of one solve (reprojection costs, the robust loss, the distortion prior, the gauges
// and unobservable parameters held), and the residuals it leaves.
#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <thread>

#include <ceres/ceres.h>
#include <fmt/format.h>

#include "calib_internal.hpp"
#include "reprojection_cost.hpp"
#include "solve_internal.hpp"

namespace tomofluid::calib::internal {

namespace {

// 1 / Phi^-1(3/4): the median absolute deviation of a Gaussian is 0.6745 sigma.
constexpr double kMadToSigma = 1.4826;

// The robust loss `kind` at scale a = scale_px (nullptr for least squares); the caller owns it.
// Ceres' losses act on the squared norm s = |r|^2: Huber is least squares up to |r| = a, Cauchy
// weighs a corner by 1 / (1 + |r|^2 / a^2).
ceres::LossFunction* MakeLoss(RobustLoss kind, double scale_px) {
  const double a = scale_px;
  switch (kind) {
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

// The reprojection cost of one observation with `num_poses` pose blocks (reprojection_cost.hpp).
ceres::CostFunction* MakeCost(const ModelInfo& model, int num_poses, const Observation& o) {
  if (model.orthographic) {
    return MakeOrthographicReprojectionCost(model.num_intrinsics, num_poses, o.p_board,
                                                      o.pixel);
  }
  return MakeMrcalReprojectionCost(model.lensmodel, num_poses, o.p_board, o.pixel);
}

// Which blocks of the state a solve's corner residuals use.
struct UsedBlocks {
  std::vector<char> camera_pose;               // by camera: rt_cam_from_world
  std::set<std::pair<int, int>> single_board;  // rt_cam_from_board by (camera, time)
};

// One reprojection residual per corner of `used` whose view has enough corners for a pose,
// under its camera's loss (`losses`, by camera): through the camera pose and the world board
// pose when several of the solved cameras saw that board pose (and world_boards), else through
// the view's own rt_cam_from_board.
UsedBlocks AddCornerResiduals(const std::vector<ModelInfo>& models,
                              const std::vector<Observation>& used, bool world_boards,
                              const std::vector<ceres::LossFunction*>& losses, State* state,
                              ceres::Problem* problem) {
  const std::map<int, std::vector<int>> cameras_per_time = CamerasPerTime(used);
  UsedBlocks touched;
  touched.camera_pose.assign(models.size(), 0);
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
      touched.camera_pose[o.camera] = 1;
    } else {
      blocks.push_back(state->rt_cam_from_board.at({o.camera, o.time}).data());
      touched.single_board.insert({o.camera, o.time});
    }
    problem->AddResidualBlock(MakeCost(models[o.camera], static_cast<int>(blocks.size()) - 1, o),
                              losses[o.camera], blocks);
  }
  return touched;
}

// Per solved camera: the distortion prior (mrcal models with distortion terms), and the
// intrinsics held: an orthographic camera's principal point, and in a staged solve the terms
// from ModelInfo::staged_from on.
void AddPriorsAndHeldIntrinsics(const std::vector<ModelInfo>& models,
                                const std::vector<int>& cameras, bool staged,
                                const RigSolveOptions& options, State* state,
                                ceres::Problem* problem) {
  for (const int c : cameras) {
    if (!problem->HasParameterBlock(state->intrinsics[c].data())) continue;
    if (!models[c].orthographic && models[c].num_intrinsics > 4 &&
        options.distortion_prior_sigma > 0) {
      problem->AddResidualBlock(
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
    if (staged && models[c].staged_from >= 0) {
      for (int i = models[c].staged_from; i < models[c].num_intrinsics; ++i) held.push_back(i);
    }
    if (!held.empty()) {
      problem->SetManifold(state->intrinsics[c].data(),
                           new ceres::SubsetManifold(models[c].num_intrinsics, held));
    }
  }
}

// The gauge and the unobservable poses: the reference camera's pose is constant (it defines the
// world); an orthographic camera's or board pose's z translation is held; with
// stage.fix_intrinsics every solved camera's intrinsics are constant.
void HoldGauges(const std::vector<ModelInfo>& models, const std::vector<int>& cameras,
                const UsedBlocks& touched, bool fix_intrinsics, int reference_camera,
                State* state, ceres::Problem* problem) {
  for (const int c : cameras) {
    double* pose = state->rt_cam_from_world[c].data();
    if (!touched.camera_pose[c]) continue;
    if (c == reference_camera) {
      problem->SetParameterBlockConstant(pose);
    } else if (models[c].orthographic) {
      // A telecentric camera does not see depth along its axis: its z translation stays put.
      problem->SetManifold(pose, new ceres::SubsetManifold(6, {5}));
    }
  }
  for (const auto& key : touched.single_board) {
    if (models[key.first].orthographic) {
      problem->SetManifold(state->rt_cam_from_board.at(key).data(),
                           new ceres::SubsetManifold(6, {5}));
    }
  }

  if (fix_intrinsics) {
    for (const int c : cameras) {
      if (problem->HasParameterBlock(state->intrinsics[c].data())) {
        problem->SetParameterBlockConstant(state->intrinsics[c].data());
      }
    }
  }
}

// Levenberg-Marquardt on `problem` as the options say. Throws if Ceres gives no usable solution.
SolveOutcome RunSolver(const RigSolveOptions& options, ceres::Problem* problem) {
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
  ceres::Solve(solver_options, problem, &summary);
  SolveOutcome outcome;
  outcome.converged = summary.termination_type == ceres::CONVERGENCE;
  outcome.cost = summary.final_cost;
  outcome.summary = summary.BriefReport();
  if (!summary.IsSolutionUsable()) {
    throw std::runtime_error("the solver failed: " + summary.message);
  }
  return outcome;
}

}  // namespace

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
  const std::string error = ParseLensModel(spec.lensmodel, &info.lensmodel);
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

CameraModel CameraOf(const RigCameraSpec& spec, const std::vector<double>& intrinsics) {
  CameraModel camera;
  camera.name = spec.name;
  camera.width = spec.width;
  camera.height = spec.height;
  camera.lensmodel = spec.lensmodel;
  camera.intrinsics = intrinsics;
  return camera;
}

SolveOutcome SolveState(const std::vector<ModelInfo>& models, const std::vector<int>& cameras,
                        const std::vector<Observation>& observations, const Stage& stage,
                        int reference_camera, const RigSolveOptions& options, State* state) {
  std::vector<char> in_subset(models.size(), 0);
  for (const int c : cameras) in_subset[c] = 1;
  std::vector<Observation> used;
  for (const Observation& o : observations) {
    if (o.active && in_subset[o.camera]) used.push_back(o);
  }

  ceres::Problem::Options problem_options;
  // A camera's loss is shared by its residual blocks; the problem must not delete it once per
  // block.
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  std::vector<std::unique_ptr<ceres::LossFunction>> owned;
  std::vector<ceres::LossFunction*> losses;
  for (size_t c = 0; c < models.size(); ++c) {
    const double scale =
        c < state->loss_scale_px.size() ? state->loss_scale_px[c] : options.loss_scale_px;
    owned.emplace_back(MakeLoss(options.loss, scale));
    losses.push_back(owned.back().get());
  }
  const UsedBlocks touched =
      AddCornerResiduals(models, used, stage.world_boards, losses, state, &problem);
  if (problem.NumResidualBlocks() == 0) throw std::runtime_error("no corners to solve for");
  AddPriorsAndHeldIntrinsics(models, cameras, stage.staged, options, state, &problem);
  HoldGauges(models, cameras, touched, stage.fix_intrinsics, reference_camera, state, &problem);

  const SolveOutcome outcome = RunSolver(options, &problem);
  if (stage.camera_covariance) {
    *stage.camera_covariance = CameraCovariance(&problem, cameras, state);
  }
  if (stage.focal_distance_correlation) {
    *stage.focal_distance_correlation = FocalDistanceCorrelation(
        &problem, state->intrinsics[cameras.front()].data(), touched.single_board, state);
  }
  return outcome;
}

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

}  // namespace tomofluid::calib::internal
