// --model auto: which projection model a camera gets. A degenerate pinhole fit (focal length
// and board distance inseparable) means a telecentric or long lens; otherwise each candidate is
// scored on held-out board poses and the simplest close to the best wins.
#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "solve_internal.hpp"

namespace tomofluid::calib::internal {

namespace {

// A pinhole fit whose focal length and board distances correlate beyond this is degenerate: the
// data cannot tell a longer lens further away from a shorter one closer (issue 4 measured > 0.99
// for f ~ 20 000 px at 6 m, with a 20 % wrong focal length at the same RMS).
constexpr double kDegenerateCorrelation = 0.99;
constexpr int kCrossValidationFolds = 5;
constexpr size_t kMinViewsForAuto = 4;

// The candidates of --model auto, simplest first.
const char* const kAutoCandidates[] = {kOrthographic, "LENSMODEL_PINHOLE", "LENSMODEL_OPENCV4",
                                       "LENSMODEL_OPENCV8"};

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

}  // namespace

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

}  // namespace tomofluid::calib::internal
