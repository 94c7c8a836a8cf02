// SolveRig: the input checks, the stages of the solve in order (seeds, the joint solve with its
// outlier rounds, the covariance), and the per-camera results. The parts live beside it
// (solve_internal.hpp).
#include "tomofluid/calib/solve.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <set>
#include <stdexcept>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "solve_internal.hpp"
#include "tomofluid/calib/board_fit.hpp"
#include "tomofluid/calib/solve_diagnostics.hpp"

namespace tomofluid::calib {

namespace {

using internal::CameraOf;
using internal::CamerasPerTime;
using internal::CameraViews;
using internal::kMinCornersForPose;
using internal::kMinCornersForSeed;
using internal::ModelInfo;
using internal::Observation;
using internal::ParseSpec;
using internal::Residual;
using internal::RobustSigma;
using internal::Rt;
using internal::SolveOutcome;
using internal::SolveState;
using internal::Stage;
using internal::State;

constexpr int kWorstPerCamera = 10;

std::string NameList(const std::vector<RigCameraSpec>& cameras, const std::vector<int>& indices) {
  std::string text = "{";
  for (size_t i = 0; i < indices.size(); ++i) text += (i ? ", " : "") + cameras[indices[i]].name;
  return text + "}";
}

CornerRef RefOf(const Observation& o, const std::vector<RigView>& views) {
  return {o.camera, o.time, views[o.view].image, o.tag_id, o.corner, o.pixel.x(), o.pixel.y()};
}

// What SolveRig checks before it looks at a corner: the options and the board are valid, the
// reference camera is one of the cameras, every model but "auto" is one the solve can fit, and
// no camera name is used twice.
void CheckSolveInputs(const Board& board, const std::vector<RigCameraSpec>& cameras,
                      const RigSolveOptions& options) {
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
}

// Every corner with a finite pixel, flattened. Throws for a view of a camera that does not exist
// or at a negative time, for two views with corners of one camera at one time, and for a corner
// that is not on the board.
std::vector<Observation> FlattenViews(const Board& board, const std::vector<RigCameraSpec>& cameras,
                                      const std::vector<RigView>& views) {
  const int num_cameras = static_cast<int>(cameras.size());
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
  return observations;
}

// Every camera's model: as requested, or --model auto's choice, which replaces "auto" in
// *cameras. *reasons gets one line per camera ("as requested", or why auto chose the model).
std::vector<ModelInfo> ChooseModels(const std::vector<Observation>& observations,
                                    const RigSolveOptions& options,
                                    std::vector<RigCameraSpec>* cameras,
                                    std::vector<std::string>* reasons) {
  const int num_cameras = static_cast<int>(cameras->size());
  std::vector<ModelInfo> models;
  for (int c = 0; c < num_cameras; ++c) {
    RigCameraSpec& spec = (*cameras)[c];
    if (spec.lensmodel == kAutoModel) {
      std::vector<Observation> own;
      for (const Observation& o : observations) {
        if (o.camera != c) continue;
        own.push_back(o);
        own.back().camera = 0;
      }
      RigCameraSpec probe = spec;
      probe.lensmodel = kOrthographic;
      ParseSpec(probe);  // name and imager checks before the fits
      const internal::ModelChoice choice = internal::ChooseModel(spec, own, options);
      spec.lensmodel = choice.model;
      reasons->push_back(choice.reason);
      spdlog::info("rig solve: camera '{}': {}", spec.name, choice.reason);
    } else {
      reasons->push_back("as requested");
    }
    models.push_back(ParseSpec(spec));
  }
  return models;
}

// Each camera's board views, checked against what its model needs: ModelInfo::min_views views
// with >= kMinCornersForSeed corners, else it throws naming the camera.
std::vector<CameraViews> ViewsForModels(const std::vector<RigCameraSpec>& cameras,
                                        const std::vector<ModelInfo>& models,
                                        const std::vector<Observation>& observations) {
  const int num_cameras = static_cast<int>(cameras.size());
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
  return camera_views;
}

// Throws naming the cameras that share no board pose, directly or through other cameras, with the
// reference camera: their poses could not be related.
void CheckConnected(const std::vector<RigCameraSpec>& cameras, const std::vector<RigView>& views,
                    int reference_camera) {
  const std::vector<std::vector<int>> islands =
      CameraIslands(static_cast<int>(cameras.size()), views, reference_camera);
  if (islands.size() > 1) {
    std::string others;
    for (size_t i = 1; i < islands.size(); ++i) {
      others += (i > 1 ? ", " : "") + NameList(cameras, islands[i]);
    }
    throw std::runtime_error(fmt::format("cameras {} share no board pose with {}", others,
                                         NameList(cameras, islands[0])));
  }
}

// Corner i against the corners around it in its image: its pixel minus where the homography
// (board plane -> pixel) of the `count` corners nearest to it on the board (same camera and
// time, itself left out) puts it. Over a few tags a lens is nearly projective, so this is small
// for a corner the lens model misfits (a model extrapolated to the imager's edge) and large for
// a wrong corner. NaN with fewer than `count` such corners or no homography.
Eigen::Vector2d LocalHomographyResidual(const std::vector<Observation>& corners, size_t i,
                                        int count) {
  const Observation& o = corners[i];
  std::vector<std::pair<double, size_t>> near;
  for (size_t j = 0; j < corners.size(); ++j) {
    const Observation& p = corners[j];
    if (j == i || p.camera != o.camera || p.time != o.time || !p.active) continue;
    near.push_back({(p.p_board - o.p_board).head<2>().squaredNorm(), j});
  }
  if (static_cast<int>(near.size()) < count) return Eigen::Vector2d::Constant(NAN);
  std::partial_sort(near.begin(), near.begin() + count, near.end());
  std::vector<Eigen::Vector2d> plane, pixels;
  for (int k = 0; k < count; ++k) {
    plane.push_back(corners[near[k].second].p_board.head<2>());
    pixels.push_back(corners[near[k].second].pixel);
  }
  const std::optional<Eigen::Matrix3d> h = FitHomography(plane, pixels);
  if (!h) return Eigen::Vector2d::Constant(NAN);
  return o.pixel - (*h * o.p_board.head<2>().homogeneous()).hnormalized();
}

// Each camera's robust residual sigma (RobustSigma) over its active corners under `state`; the
// residuals, by observation (NaN for inactive ones), into *residuals if given.
std::vector<double> CameraSigmas(const std::vector<ModelInfo>& models, const State& state,
                                 const std::vector<Observation>& corners,
                                 std::vector<Eigen::Vector2d>* residuals = nullptr) {
  const std::map<int, std::vector<int>> per_time = CamerasPerTime(corners);
  std::vector<std::vector<Eigen::Vector2d>> per_camera(models.size());
  std::vector<Eigen::Vector2d> r(corners.size(), Eigen::Vector2d::Constant(NAN));
  for (size_t i = 0; i < corners.size(); ++i) {
    if (!corners[i].active) continue;
    r[i] = Residual(models, state, per_time, true, corners[i]);
    if (r[i].allFinite()) per_camera[corners[i].camera].push_back(r[i]);
  }
  std::vector<double> sigma(models.size());
  for (size_t c = 0; c < models.size(); ++c) sigma[c] = RobustSigma(per_camera[c]);
  if (residuals) *residuals = std::move(r);
  return sigma;
}

// With RigSolveOptions::loss_scale_sigmas: each camera's loss scale from its residual spread
// under `state` (kept at options.loss_scale_px for a camera without a spread to measure).
void ScaleLossToResiduals(const std::vector<ModelInfo>& models,
                          const std::vector<Observation>& corners, const RigSolveOptions& options,
                          State* state) {
  const std::vector<double> sigma = CameraSigmas(models, *state, corners);
  state->loss_scale_px.assign(models.size(), options.loss_scale_px);
  for (size_t c = 0; c < models.size(); ++c) {
    if (sigma[c] > 0 && std::isfinite(sigma[c])) {
      state->loss_scale_px[c] = options.loss_scale_sigmas * sigma[c];
    }
  }
}

// Recomputes the residuals after a solve, and drops the active corners whose residual exceeds
// outlier_k times their camera's robust sigma (into result->dropped, as `round`), unless they
// agree with the corners around them in the image (LocalHomographyResidual within outlier_k
// sigma and within half the residual): then the residual is mostly the model's misfit there,
// not a wrong corner, and the corner is kept (into result->systematic). Returns how many it
// dropped.
int DropOutliers(const std::vector<ModelInfo>& models, const State& state,
                 const std::vector<RigView>& views, const RigSolveOptions& options, int round,
                 std::vector<Observation>* observations, RigSolveResult* result) {
  std::vector<Observation>& corners = *observations;
  std::vector<Eigen::Vector2d> residuals;
  const std::vector<double> sigma = CameraSigmas(models, state, corners, &residuals);
  std::vector<size_t> candidates;
  for (size_t i = 0; i < corners.size(); ++i) {
    const Observation& o = corners[i];
    if (o.active && residuals[i].allFinite() &&
        residuals[i].norm() > options.outlier_k * sigma[o.camera]) {
      candidates.push_back(i);
    }
  }
  // Decide on the residuals as they were, before this round drops any; `systematic` is the
  // latest round's (that of the final solve unless max_outlier_rounds cut the rounds short).
  result->systematic.clear();
  std::vector<bool> drop(candidates.size(), true);
  for (size_t n = 0; n < candidates.size(); ++n) {
    const size_t i = candidates[n];
    const Eigen::Vector2d local =
        options.outlier_neighbours > 0
            ? LocalHomographyResidual(corners, i, options.outlier_neighbours)
            : Eigen::Vector2d::Constant(NAN);
    const double limit = options.outlier_k * sigma[corners[i].camera];
    // Most of the residual must be the neighbourhood's: a corner whose own bias nears the
    // limit (a tag at a grazing angle) is not excused by sitting just inside it locally.
    if (local.allFinite() && local.norm() <= std::min(limit, 0.5 * residuals[i].norm())) {
      drop[n] = false;
      result->systematic.push_back({RefOf(corners[i], views), residuals[i].norm(), round});
    }
  }
  int dropped = 0;
  for (size_t n = 0; n < candidates.size(); ++n) {
    if (!drop[n]) continue;
    Observation& o = corners[candidates[n]];
    o.active = false;
    ++dropped;
    result->dropped.push_back({RefOf(o, views), residuals[candidates[n]].norm(), round});
  }
  return dropped;
}

// Stage 3 of SolveRig: all cameras jointly (the rich models as their simpler prefix first), then
// rounds of outlier rejection (DropOutliers) and re-solves until none is dropped or
// max_outlier_rounds is reached. Returns the last solve's outcome; result->outlier_rounds counts
// the rounds that dropped corners.
SolveOutcome SolveWithOutlierRounds(const std::vector<ModelInfo>& models,
                                    const std::vector<RigView>& views,
                                    const RigSolveOptions& options,
                                    std::vector<Observation>* observations, State* state,
                                    RigSolveResult* result) {
  std::vector<int> all(models.size());
  std::iota(all.begin(), all.end(), 0);
  SolveOutcome outcome;
  const bool any_staged = std::any_of(models.begin(), models.end(),
                                      [](const ModelInfo& m) { return m.staged_from >= 0; });
  if (any_staged) {
    outcome = SolveState(models, all, *observations, {true, true}, options.reference_camera,
                         options, state);
    spdlog::debug("rig solve: simpler models first: {}", outcome.summary);
  }
  const bool scaled = options.loss_scale_sigmas > 0 && options.loss != RobustLoss::kNone;
  for (int round = 0;; ++round) {
    // After a round's drops, the loss follows the spread of the corners kept.
    if (scaled && round > 0) ScaleLossToResiduals(models, *observations, options, state);
    outcome = SolveState(models, all, *observations, {true, false}, options.reference_camera,
                         options, state);
    spdlog::debug("rig solve: round {}: {}", round, outcome.summary);
    if (scaled && round == 0) {
      // The first solve ran at loss_scale_px: solve again at the scale of its residuals.
      ScaleLossToResiduals(models, *observations, options, state);
      outcome = SolveState(models, all, *observations, {true, false}, options.reference_camera,
                           options, state);
      spdlog::debug("rig solve: round 0 at the residuals' scale: {}", outcome.summary);
    }
    if (options.outlier_k <= 0 || round >= options.max_outlier_rounds) break;
    const int dropped =
        DropOutliers(models, *state, views, options, round + 1, observations, result);
    if (dropped == 0) break;
    ++result->outlier_rounds;
    spdlog::debug("rig solve: round {} dropped {} corners", round + 1, dropped);
  }
  return outcome;
}

// Each camera's covariance of [intrinsics, rt_cam_from_world] at the final solution, for
// unit-variance residuals: one more solve from it that asks Ceres for the covariance.
std::vector<Eigen::MatrixXd> FinalCovariance(const std::vector<ModelInfo>& models,
                                             const std::vector<Observation>& observations,
                                             const RigSolveOptions& options, State* state) {
  std::vector<int> all(models.size());
  std::iota(all.begin(), all.end(), 0);
  std::vector<Eigen::MatrixXd> covariance;
  Stage last{true, false};
  last.camera_covariance = &covariance;
  SolveState(models, all, observations, last, options.reference_camera, options, state);
  return covariance;
}

// The kept corners' residuals after the final solve, per camera, and the board poses each camera
// kept corners of.
struct KeptResiduals {
  std::vector<std::vector<Eigen::Vector2d>> per_camera;
  std::vector<std::set<int>> times_used;
};

// Every active corner's residual under `state` (result->residuals, in observation order).
KeptResiduals CollectResiduals(const std::vector<ModelInfo>& models, const State& state,
                               const std::map<int, std::vector<int>>& per_time,
                               const std::vector<Observation>& observations,
                               const std::vector<RigView>& views, RigSolveResult* result) {
  const int num_cameras = static_cast<int>(models.size());
  KeptResiduals kept;
  kept.per_camera.resize(num_cameras);
  kept.times_used.resize(num_cameras);
  for (const Observation& o : observations) {
    if (!o.active) continue;
    const Eigen::Vector2d r = Residual(models, state, per_time, true, o);
    if (!r.allFinite()) continue;
    kept.per_camera[o.camera].push_back(r);
    kept.times_used[o.camera].insert(o.time);
    result->residuals.push_back({RefOf(o, views), r.x(), r.y()});
  }
  return kept;
}

// The residual variance per coordinate, pooled over all kept corners (0 if none).
double PooledVariance(const std::vector<CornerResidual>& residuals) {
  double variance = 0;
  for (const CornerResidual& r : residuals) {
    variance += 0.5 * (r.dx_px * r.dx_px + r.dy_px * r.dy_px);
  }
  if (!residuals.empty()) variance /= static_cast<double>(residuals.size());
  return variance;
}

// Camera c's views, corners, RMS, robust sigma and worst residuals (CameraSolveStats; `dropped`
// is counted by the caller).
void SetResidualStats(int c, const KeptResiduals& kept,
                      const std::vector<CornerResidual>& residuals, CameraSolveStats* s) {
  s->views = static_cast<int>(kept.times_used[c].size());
  s->corners = static_cast<int>(kept.per_camera[c].size());
  double sum_sq = 0;
  for (const Eigen::Vector2d& r : kept.per_camera[c]) sum_sq += r.squaredNorm();
  s->rms_px = s->corners ? std::sqrt(sum_sq / (2.0 * s->corners)) : 0.0;
  s->robust_sigma_px = RobustSigma(kept.per_camera[c]);
  for (const CornerResidual& r : residuals) {
    if (r.camera == c) s->worst.push_back(r);
  }
  std::sort(s->worst.begin(), s->worst.end(),
            [](const CornerResidual& a, const CornerResidual& b) { return a.norm_px() > b.norm_px(); });
  if (s->worst.size() > kWorstPerCamera) s->worst.resize(kWorstPerCamera);
}

// The distances of camera c's board poses `times` from it, ascending.
std::vector<double> BoardRanges_m(int c, const std::set<int>& times, const State& state,
                                  const std::map<int, std::vector<int>>& per_time) {
  std::vector<double> ranges;
  const Pose cam_from_world = Pose::FromRt(state.rt_cam_from_world[c]);
  for (const int time : times) {
    const auto single = state.rt_cam_from_board.find({c, time});
    const auto it = per_time.find(time);
    const bool in_world = it != per_time.end() && it->second.size() >= 2;
    const Pose cam_from_board =
        in_world ? cam_from_world * Pose::FromRt(state.rt_world_from_board.at(time))
                 : Pose::FromRt(single->second);
    ranges.push_back(cam_from_board.translation.norm());
  }
  std::sort(ranges.begin(), ranges.end());
  return ranges;
}

// Every board pose in the world frame, by time up to the views' largest (NaN where no camera
// saw it).
std::vector<Rt> WorldBoardPoses(const std::vector<RigView>& views, const State& state,
                                const std::map<int, std::vector<int>>& per_time) {
  std::vector<Rt> rt_world_from_board;
  int max_time = -1;
  for (const RigView& view : views) max_time = std::max(max_time, view.time);
  rt_world_from_board.assign(max_time + 1, Rt{NAN, NAN, NAN, NAN, NAN, NAN});
  for (const auto& [time, rt] : state.rt_world_from_board) rt_world_from_board[time] = rt;
  for (const auto& [key, rt] : state.rt_cam_from_board) {
    const auto it = per_time.find(key.second);
    if (it != per_time.end() && it->second.size() >= 2) continue;
    rt_world_from_board[key.second] =
        (Pose::FromRt(state.rt_cam_from_world[key.first]).Inverse() * Pose::FromRt(rt)).ToRt();
  }
  return rt_world_from_board;
}

// The solved rig and its per-camera statistics from the final state: residuals, RMS, the
// covariance scaled by the residual variance per coordinate (the pooled RMS^2: Ceres assumes
// unit-variance residuals) with the projection and pose uncertainty it gives, and every board
// pose in the world frame.
void CollectResults(const std::vector<RigCameraSpec>& cameras, const std::vector<ModelInfo>& models,
                    const std::vector<RigView>& views, const std::vector<Observation>& observations,
                    const State& state, const std::vector<Eigen::MatrixXd>& covariance,
                    RigSolveResult* result) {
  const int num_cameras = static_cast<int>(cameras.size());
  result->stats.resize(num_cameras);
  const std::map<int, std::vector<int>> per_time = CamerasPerTime(observations);
  const KeptResiduals kept = CollectResiduals(models, state, per_time, observations, views, result);
  for (const DroppedCorner& d : result->dropped) ++result->stats[d.camera].dropped;
  const double variance = PooledVariance(result->residuals);
  for (int c = 0; c < num_cameras; ++c) {
    CameraSolveStats& s = result->stats[c];
    SetResidualStats(c, kept, result->residuals, &s);
    if (c < static_cast<int>(state.loss_scale_px.size())) s.loss_scale_px = state.loss_scale_px[c];
    CameraModel camera = CameraOf(cameras[c], state.intrinsics[c]);
    camera.rt_cam_from_world = state.rt_cam_from_world[c];
    if (c < static_cast<int>(covariance.size()) && covariance[c].size() > 0) {
      s.covariance = covariance[c] * variance;
      // At the median distance of this camera's board poses.
      const std::vector<double> ranges = BoardRanges_m(c, kept.times_used[c], state, per_time);
      if (!ranges.empty()) {
        s.uncertainty = internal::GridUncertainty(camera, s.covariance, ranges[ranges.size() / 2]);
      }
      s.pose_uncertainty = internal::PoseSigmas(camera, s.covariance);
    }
    result->rig.cameras.push_back(camera);
  }
  result->rt_world_from_board = WorldBoardPoses(views, state, per_time);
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

std::optional<RobustLoss> RobustLossFromName(const std::string& name) {
  if (name == "huber") return RobustLoss::kHuber;
  if (name == "cauchy") return RobustLoss::kCauchy;
  if (name == "none") return RobustLoss::kNone;
  return std::nullopt;
}

std::string RigSolveOptions::Check() const {
  if (reference_camera < 0) {
    return fmt::format("RigSolveOptions::reference_camera = {}, expected >= 0", reference_camera);
  }
  if (!(loss_scale_px > 0) || !std::isfinite(loss_scale_px)) {
    return fmt::format("RigSolveOptions::loss_scale_px = {}, expected > 0", loss_scale_px);
  }
  if (!(loss_scale_sigmas >= 0) || !std::isfinite(loss_scale_sigmas)) {
    return fmt::format("RigSolveOptions::loss_scale_sigmas = {}, expected >= 0 (0: off)",
                       loss_scale_sigmas);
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
  if (outlier_neighbours < 0) {
    return fmt::format("RigSolveOptions::outlier_neighbours = {}, expected >= 0 (0: off)",
                       outlier_neighbours);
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
  CheckSolveInputs(board, requested, options);
  // The cameras as solved: --model auto's choice replaces "auto".
  std::vector<RigCameraSpec> cameras = requested;
  std::vector<Observation> observations = FlattenViews(board, cameras, views);
  RigSolveResult result;
  const std::vector<ModelInfo> models =
      ChooseModels(observations, options, &cameras, &result.model_reasons);
  const std::vector<CameraViews> camera_views = ViewsForModels(cameras, models, observations);
  CheckConnected(cameras, views, options.reference_camera);

  // 1. Each camera alone: seed, then solve its intrinsics with its own board poses.
  State state;
  const std::map<std::pair<int, int>, Rt> flipped = internal::SeedCamerasAlone(
      cameras, models, camera_views, observations, options, &state);
  // 2. Camera poses through the camera graph, then the shared board poses in the world frame.
  const std::map<int, std::vector<int>> cameras_per_time = CamerasPerTime(observations);
  internal::PlaceCameras(cameras_per_time, flipped, options.reference_camera, &state);
  internal::BoardPosesIntoWorld(models, observations, cameras_per_time, &state);
  // 3. Jointly, with outlier rounds.
  const SolveOutcome outcome =
      SolveWithOutlierRounds(models, views, options, &observations, &state, &result);
  // Uncertainty: the covariance at the final solution.
  const std::vector<Eigen::MatrixXd> covariance =
      FinalCovariance(models, observations, options, &state);

  // Results.
  result.converged = outcome.converged;
  result.final_cost = outcome.cost;
  result.ceres_summary = outcome.summary;
  CollectResults(cameras, models, views, observations, state, covariance, &result);
  // The rays' error: in the reconstruction volume, else in the box of the board corners seen
  // (where the calibration has data).
  result.rig.volume = options.volume;
  internal::AddRayUncertainty(options, observations, &result);
  // What the data says about the board and the images (issue 13: a solve that dropped 40 % of
  // the corners reported only the RMS of the rest).
  std::vector<std::vector<TagCorner>> corners_per_view;
  for (const RigView& view : views) corners_per_view.push_back(view.corners);
  result.tag_spacing_fit = FitTagSpacing(board, corners_per_view);
  result.warnings = DiagnoseSolve(board, views, result);
  for (const std::string& warning : result.warnings) spdlog::warn("rig solve: {}", warning);
  return result;
}

}  // namespace tomofluid::calib
