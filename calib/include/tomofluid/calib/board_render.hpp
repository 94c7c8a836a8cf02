// Synthetic images of a calibration board seen by a camera, with exact ground truth: the
// renderer that the detection tests, the benchmarks and (later) the rig-solve tests share.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/camera.hpp"

namespace tomofluid::calib {

struct BoardRenderOptions {
  // Sub-pixels per pixel side. Each sub-pixel's footprint on the board (a quadrilateral through
  // the rays of its corners) gets the exact area fraction of black, white and background, so
  // even 1 is exact for an affine pixel-to-board map; 2 follows the perspective and lens
  // curvature within a pixel.
  int supersample = 2;
  // Gray levels (0..255) of the print's black and white and of the scene behind the board.
  double black_level = 30.0;
  double white_level = 220.0;
  double background_level = 90.0;
  // Gaussian blur of the optics, pixels (0: none).
  double blur_sigma_px = 0.0;
  // Additive Gaussian noise, gray levels (0: none), from a generator seeded with `seed`.
  double noise_sigma = 0.0;
  uint64_t seed = 1;
  // Empty if valid, else e.g. "BoardRenderOptions::supersample = 0, expected >= 1".
  std::string Check() const;
};

struct RenderedBoard {
  cv::Mat image;  // CV_8UC1, camera.width x camera.height
  // The true projection (CameraModel::Project) of every corner that lands inside the imager,
  // [0, width - 1] x [0, height - 1], in front of a camera that sees the printed face.
  std::vector<TagCorner> corners;
};

// A board pose for synthetic scenes, world_from_board, for a camera at the world origin looking
// along +z (rt_cam_from_world = 0): the print faces the camera (board +z towards -z_world),
// upright in the image, turned by tilt_x_deg about the board's x axis and then tilt_y_deg about
// the world y axis, the centre of its Extent_m() at `centre_world` (metres).
Pose BoardFacingCamera(const Board& board, double tilt_x_deg, double tilt_y_deg,
                       const Eigen::Vector3d& centre_world);

// Renders `board` at pose world_from_board seen by `camera` (any lens model) by inverse mapping:
// the camera's pixel-centre rays (ComputeRays, mrcal's unprojection) meet the board plane, the
// board point of any sub-pixel corner is interpolated bilinearly between them (the
// pixel-to-board map is smooth: its curvature over one pixel moves a point by ~1e-5 px for the
// lenses of the tests), and each sub-pixel takes the exact area coverage of the pattern's black
// rectangles in its footprint. The back of the board renders as background. Throws
// std::runtime_error for invalid options, board or camera.
RenderedBoard RenderBoard(const Board& board, const CameraModel& camera,
                          const Pose& world_from_board,
                          const BoardRenderOptions& options = {});
// The same with the camera's pixel-centre rays computed once (ComputeRays(camera, 1)), for
// many poses of one camera; `rays` must be that camera's.
RenderedBoard RenderBoard(const Board& board, const CameraModel& camera, const RayBundle& rays,
                          const Pose& world_from_board, const BoardRenderOptions& options = {});

}  // namespace tomofluid::calib
