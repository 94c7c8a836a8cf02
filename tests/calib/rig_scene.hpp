// The two-camera scene of the uncertainty and plot tests: synthetic board views of a small rig
// around a tank, with a reconstruction volume.
#pragma once

#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "calib_test_models.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/board_render.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib::test {

inline const Eigen::Vector3d kTarget(0.0, 0.0, 0.6);

// Two 1024 x 1024 OPENCV4 cameras 45 deg apart on a ring about the world y axis, both looking at
// a point 0.6 m in front of camera 0 (world = camera 0's frame).
inline std::vector<CameraModel> TwoCameraRig() {
  std::vector<CameraModel> cameras;
  for (int i = 0; i < 2; ++i) {
    CameraModel camera = BoardCamera(false);
    camera.name = fmt::format("cam{}", i);
    camera.lensmodel = "LENSMODEL_OPENCV4";
    camera.intrinsics = {1150.0 + 9 * i, 1152.5 + 8 * i, 511.3 - i, 512.6 + 2 * i,
                         -0.11, 0.07, 2e-4, -3e-4};
    camera.rt_cam_from_world = RingCameraPose(45.0 * i, kTarget, 0.6);
    cameras.push_back(camera);
  }
  return cameras;
}

inline Board Grid() {
  Board board;
  board.tag_cols = 7, board.tag_rows = 5, board.tag_size_m = 0.025;
  return board;
}

// Board poses around the target facing directions between the two cameras, tilted.
inline std::vector<Pose> BoardPoses(const Board& board, int count) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> sideways(-0.1, 0.1), depth(-0.06, 0.06),
      facing(-15.0, 60.0), tilt(-30.0, 30.0);
  std::vector<Pose> poses;
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector3d centre =
        kTarget + Eigen::Vector3d(sideways(rng), sideways(rng), depth(rng));
    const double tilt_x = tilt(rng);
    poses.push_back(BoardFacingCamera(board, tilt_x, facing(rng), centre));
  }
  return poses;
}

// A 0.1 m cube of the tank around the target, 1 mm voxels.
inline VolumeBox TankVolume() {
  VolumeBox box;
  box.min_m = kTarget - Eigen::Vector3d::Constant(0.05);
  box.max_m = kTarget + Eigen::Vector3d::Constant(0.05);
  box.voxel_size_m = 1e-3;
  return box;
}

inline std::vector<RigCameraSpec> Specs(const std::vector<CameraModel>& cameras) {
  std::vector<RigCameraSpec> specs;
  for (const CameraModel& c : cameras) specs.push_back({c.name, c.width, c.height, c.lensmodel});
  return specs;
}

// Renders every camera's view of every pose as dir/<camera name>/<pose, 3 digits>.png, the
// layout `tomofluid calib solve --camera NAME=dir/NAME` reads. One sample per pixel (exact for
// an affine pixel-to-board map; enough for a solve) to keep tests fast; blur 0.7 px and noise
// 2 gray levels like the detection tests.
inline void RenderViews(const Board& board, const std::vector<CameraModel>& cameras,
                        const std::vector<Pose>& world_from_board, const std::string& dir) {
  BoardRenderOptions render;
  render.supersample = 1;
  render.blur_sigma_px = 0.7;
  render.noise_sigma = 2.0;
  for (size_t c = 0; c < cameras.size(); ++c) {
    std::filesystem::create_directories(dir + "/" + cameras[c].name);
    const RayBundle rays = ComputeRays(cameras[c], 1);
    for (size_t t = 0; t < world_from_board.size(); ++t) {
      render.seed = 1000 * c + t;
      const RenderedBoard r = RenderBoard(board, cameras[c], rays, world_from_board[t], render);
      cv::imwrite(fmt::format("{}/{}/{:03d}.png", dir, cameras[c].name, t), r.image);
    }
  }
}

}  // namespace tomofluid::calib::test
