// The bend of the board's tag sides under a solved lens (side_bend.hpp).
#include "tomofluid/calib/side_bend.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include <fmt/format.h>

namespace tomofluid::calib {

std::vector<SideBend> MeasureSideBend(const Board& board, const RigSolveResult& result,
                                      const std::vector<RigView>& views) {
  std::vector<SideBend> bends(result.rig.cameras.size());
  std::vector<double> sum_sq(bends.size(), 0.0);
  if (board.IsChessboard()) return bends;
  for (const RigView& view : views) {
    if (view.camera < 0 || view.camera >= static_cast<int>(bends.size())) continue;
    if (view.time < 0 || view.time >= static_cast<int>(result.rt_world_from_board.size())) continue;
    const std::array<double, 6>& rt = result.rt_world_from_board[view.time];
    if (!std::isfinite(rt[0])) continue;
    const Pose world_from_board = Pose::FromRt(rt);
    const CameraModel& camera = result.rig.cameras[view.camera];
    std::map<int, int> corners_of_tag;
    for (const TagCorner& c : view.corners) ++corners_of_tag[c.tag_id];
    for (const auto& [tag, count] : corners_of_tag) {
      if (count != 4) continue;
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector3d a = world_from_board * board.CornerPoint(tag, k);
        const Eigen::Vector3d b = world_from_board * board.CornerPoint(tag, (k + 1) % 4);
        Eigen::Vector2d qa, qb, qm;
        if (!camera.Project(a, &qa) || !camera.Project(b, &qb) ||
            !camera.Project(0.5 * (a + b), &qm)) {
          continue;
        }
        const Eigen::Vector2d chord = qb - qa;
        const double length = chord.norm();
        if (!(length > 0)) continue;
        const Eigen::Vector2d d = qm - qa;
        const double bend = std::abs(chord.x() * d.y() - chord.y() * d.x()) / length;
        SideBend& s = bends[view.camera];
        sum_sq[view.camera] += bend * bend;
        s.max_px = std::max(s.max_px, bend);
        ++s.sides;
      }
    }
  }
  for (size_t c = 0; c < bends.size(); ++c) {
    if (bends[c].sides > 0) bends[c].rms_px = std::sqrt(sum_sq[c] / bends[c].sides);
  }
  return bends;
}

bool CurvedSidesPay(const SideBend& bend, std::string* reason) {
  const bool curved = bend.sides > 0 && bend.rms_px > kCurvedSidesMinBendPx;
  if (reason) {
    *reason = bend.sides == 0
                  ? std::string("sides straight: no fully seen tag to measure the lens's bend on")
                  : fmt::format("sides {}: the lens bends them by {:.4f} px RMS ({:.4f} max) over "
                                "{} sides, {} {} px",
                                curved ? "curved" : "straight", bend.rms_px, bend.max_px,
                                bend.sides, curved ? "above" : "not above", kCurvedSidesMinBendPx);
  }
  return curved;
}

}  // namespace tomofluid::calib
