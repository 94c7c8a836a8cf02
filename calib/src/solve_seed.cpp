// The rig solve's seeds: each camera alone (homographies or affine maps, then a solve of its own),
// the camera poses through the camera graph, and the shared board poses in the world frame.
// Starting points for the joint solve (solve.cpp), not results.
#include <algorithm>
#include <cassert>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "solve_internal.hpp"

namespace tomofluid::calib::internal {

namespace {

double AngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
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

}  // namespace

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

std::map<std::pair<int, int>, Rt> SeedCamerasAlone(const std::vector<RigCameraSpec>& cameras,
                                                    const std::vector<ModelInfo>& models,
                                                    const std::vector<CameraViews>& camera_views,
                                                    const std::vector<Observation>& observations,
                                                    const RigSolveOptions& options, State* state) {
  const int num_cameras = static_cast<int>(cameras.size());
  state->intrinsics.resize(num_cameras);
  state->rt_cam_from_world.assign(num_cameras, Rt{0, 0, 0, 0, 0, 0});
  std::map<std::pair<int, int>, Rt> flipped;  // telecentric views: the other tilt sign
  for (int c = 0; c < num_cameras; ++c) {
    std::vector<Rt> poses, alternatives;
    SeedCamera(cameras[c], models[c], camera_views[c], &state->intrinsics[c], &poses,
               &alternatives);
    for (size_t i = 0; i < poses.size(); ++i) {
      state->rt_cam_from_board[{c, camera_views[c].times[i]}] = poses[i];
      if (!alternatives.empty()) flipped[{c, camera_views[c].times[i]}] = alternatives[i];
    }
    const SolveOutcome alone = SolveState(models, {c}, observations, {false, true},
                                          options.reference_camera, options, state);
    spdlog::debug("rig solve: camera '{}' alone: {}", cameras[c].name, alone.summary);
  }
  return flipped;
}

void PlaceCameras(const std::map<int, std::vector<int>>& cameras_per_time,
                  const std::map<std::pair<int, int>, Rt>& flipped, int reference_camera,
                  State* state) {
  const int num_cameras = static_cast<int>(state->rt_cam_from_world.size());
  std::vector<char> placed(num_cameras, 0);
  placed[reference_camera] = 1;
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
    // SolveRig checked the connectivity first.
    assert(best_new >= 0);
    const Pose from_from_world = Pose::FromRt(state->rt_cam_from_world[best_from]);
    std::vector<Pose> candidates;
    for (const auto& [time, cams] : cameras_per_time) {
      if (std::find(cams.begin(), cams.end(), best_from) == cams.end() ||
          std::find(cams.begin(), cams.end(), best_new) == cams.end()) {
        continue;
      }
      const Pose board_from_world =
          Pose::FromRt(state->rt_cam_from_board.at({best_from, time})).Inverse() * from_from_world;
      candidates.push_back(Pose::FromRt(state->rt_cam_from_board.at({best_new, time})) *
                           board_from_world);
      if (flipped.count({best_new, time})) {
        candidates.push_back(Pose::FromRt(flipped.at({best_new, time})) * board_from_world);
      }
    }
    state->rt_cam_from_world[best_new] = Medoid(candidates).ToRt();
    placed[best_new] = 1;
  }
}

void BoardPosesIntoWorld(const std::vector<ModelInfo>& models,
                         const std::vector<Observation>& observations,
                         const std::map<int, std::vector<int>>& cameras_per_time, State* state) {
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
    state->rt_world_from_board[time] =
        (Pose::FromRt(state->rt_cam_from_world[best]).Inverse() *
         Pose::FromRt(state->rt_cam_from_board.at({best, time})))
            .ToRt();
  }
}

}  // namespace tomofluid::calib::internal
