// The first stage of the rig solve: per-camera intrinsics from board homographies (Zhang's
// method) and board poses by PnP, with no user hints. Seeds for the joint solve, not results.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/camera.hpp"
#include "tomofluid/calib/detect.hpp"

namespace tomofluid::calib {

// One board seen in one image: board points (board frame, metres) and their pixels (mrcal's
// convention), in matching order.
struct BoardView {
  std::vector<Eigen::Vector3d> board_points;
  std::vector<Eigen::Vector2d> pixels;
};
BoardView MakeBoardView(const Board& board, const BoardDetection& detection);

struct PinholeSeed {
  double fx = 0, fy = 0, cx = 0, cy = 0;  // pixels
  // rt_cam_from_board of every view (mrcal's layout: rotation vector, then translation, m).
  std::vector<std::array<double, 6>> rt_cam_from_board;
  double rms_reprojection_px = 0;  // of the pinhole seed over all views
};

// Focal lengths from the homographies of >= 2 tilted views (Zhang's constraints with the
// principal point fixed at the imager centre, as mrcal seeds: with few views a free principal
// point is poorly determined and drags the focal lengths), then each board pose by PnP
// (cv::solvePnP, IPPE for planar boards). Lens distortion is ignored: on a distorted lens the
// focal length is the seed's weakest number. Throws std::runtime_error with the reason: fewer
// than 2 views with >= 8 points, or views too close to fronto-parallel to fix the focal length.
PinholeSeed SeedPinhole(const std::vector<BoardView>& views, int width, int height);

// rt_cam_from_board of one view through any camera model: the pixels are unprojected into
// normalized coordinates by the model (so distortion is handled exactly), then solved by PnP.
// Throws std::runtime_error for an orthographic camera, fewer than 4 points or a failed solve.
std::array<double, 6> EstimateBoardPose(const CameraModel& camera, const BoardView& view);

}  // namespace tomofluid::calib
