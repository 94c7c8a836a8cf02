#include "tomofluid/calib/synthetic_views.hpp"

#include <cmath>
#include <random>
#include <stdexcept>

#include <fmt/format.h>

namespace tomofluid::calib {

std::string SyntheticCornerOptions::Check() const {
  if (!(noise_sigma_px >= 0) || !std::isfinite(noise_sigma_px)) {
    return fmt::format("SyntheticCornerOptions::noise_sigma_px = {}, expected >= 0", noise_sigma_px);
  }
  if (!(edge_margin_px >= 0)) {
    return fmt::format("SyntheticCornerOptions::edge_margin_px = {}, expected >= 0", edge_margin_px);
  }
  if (!(max_incidence_deg > 0 && max_incidence_deg <= 90)) {
    return fmt::format("SyntheticCornerOptions::max_incidence_deg = {}, expected in (0, 90]",
                       max_incidence_deg);
  }
  return {};
}

std::vector<RigView> SynthesizeCornerViews(const Board& board,
                                           const std::vector<CameraModel>& cameras,
                                           const std::vector<Pose>& world_from_board,
                                           const SyntheticCornerOptions& options) {
  if (const std::string error = options.Check(); !error.empty()) throw std::runtime_error(error);
  if (const std::string error = board.Check(); !error.empty()) throw std::runtime_error(error);
  for (const CameraModel& camera : cameras) {
    if (const std::string error = camera.Check(); !error.empty()) throw std::runtime_error(error);
  }
  constexpr double kPi = 3.14159265358979323846;
  const double min_cos_incidence = std::cos(options.max_incidence_deg * kPi / 180.0);
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> noise(0.0, options.noise_sigma_px);
  std::vector<RigView> views;
  for (size_t t = 0; t < world_from_board.size(); ++t) {
    const Pose& board_pose = world_from_board[t];
    const Eigen::Vector3d normal_world = board_pose.rotation.col(2);  // out of the print
    for (size_t c = 0; c < cameras.size(); ++c) {
      const CameraModel& camera = cameras[c];
      const Eigen::Vector3d centre = camera.CentreInWorld();
      const Eigen::Vector3d axis = camera.CamFromWorld().rotation.row(2).transpose();
      RigView view;
      view.camera = static_cast<int>(c);
      view.time = static_cast<int>(t);
      view.image = fmt::format("{}/{:03d}", camera.name, t);
      for (int id = board.first_id; id < board.first_id + board.NumTags(); ++id) {
        std::vector<TagCorner> tag;
        for (int k = 0; k < 4; ++k) {
          const Eigen::Vector3d p = board_pose * board.CornerPoint(id, k);
          // Telecentric cameras look along their axis everywhere.
          const Eigen::Vector3d to_camera =
              camera.IsOrthographic() ? Eigen::Vector3d(-axis) : Eigen::Vector3d((centre - p).normalized());
          if (normal_world.dot(to_camera) < min_cos_incidence) break;
          Eigen::Vector2d pixel;
          if (!camera.Project(p, &pixel)) break;
          const double m = options.edge_margin_px;
          if (pixel.x() < m || pixel.y() < m || pixel.x() > camera.width - 1 - m ||
              pixel.y() > camera.height - 1 - m) {
            break;
          }
          tag.push_back({id, k, pixel});
        }
        if (tag.size() != 4) continue;
        for (TagCorner& corner : tag) {
          corner.pixel += Eigen::Vector2d(noise(rng), noise(rng));
          view.corners.push_back(corner);
        }
      }
      if (!view.corners.empty()) views.push_back(std::move(view));
    }
  }
  return views;
}

}  // namespace tomofluid::calib
