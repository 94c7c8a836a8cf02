// The rendered tank rig of issue 4 as one scene that the accuracy tests
// (tests/calib/rendered_rig_test.cpp) and the calibration benchmark
// (tools/bench/bench_calib_compare.cpp) both use, so that their numbers are about the same
// images; plus the run of Debian's mrcal-calibrate-cameras on that scene's corners.
// Header-only, no GoogleTest: the benchmarks include it too.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/detect.hpp"
#include "tomofluid/calib/rendered_rig.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/calib/rig_compare.hpp"

namespace tomofluid::calib::test {

// The scene: our 7 x 5 grid of 25 mm tags (0.35 x 0.25 m, larger than a camera's ~0.5 m field
// at the tank only by its tilt: boards are often cut by the image edges) waved through the tank
// in kTankScenePoses poses, rendered through the three true OPENCV8 cameras with supersampling
// 2, blur 0.7 px and noise sigma 2 gray levels, detected with libapriltag at quad_decimate 2
// plus our corner refinement with curved sides (decimation up to 2 loses no tag and, refined,
// no accuracy: docs/calibration.md; it halves the detection time; straight sides leave a
// corner bias under this lens: DetectOptions::curved_sides).
inline constexpr int kTankScenePoses = 24;
inline constexpr uint64_t kTankSceneSeed = 7;

inline Board TankSceneBoard() {
  Board board;
  board.tag_cols = 7, board.tag_rows = 5, board.tag_size_m = 0.025;
  return board;
}

inline BoardRenderOptions TankSceneRender() {
  BoardRenderOptions render;
  render.supersample = 2;
  render.blur_sigma_px = 0.7;
  render.noise_sigma = 2.0;
  render.seed = 1000;
  return render;
}

inline DetectOptions TankSceneDetect(bool curved_sides = true) {
  DetectOptions detect;
  detect.quad_decimate = 2.0;
  detect.refine_corners = true;
  detect.curved_sides = curved_sides;
  return detect;
}

// The reconstruction volume: a 0.2 m cube at the tank centre (where the boards were waved).
inline RigCompareOptions TankVolume() {
  RigCompareOptions options;
  options.volume_min = TankCentre() - Eigen::Vector3d::Constant(0.1);
  options.volume_max = TankCentre() + Eigen::Vector3d::Constant(0.1);
  return options;
}

struct TankScene {
  Board board;
  std::vector<CameraModel> truth;
  std::vector<RenderedRigView> rendered;
  DetectedRig detected;
  double render_s = 0, detect_s = 0;  // wall time
};

inline double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Renders and detects the scene; detection runs `detect_threads` images at a time. With
// `distorted` false the cameras' distortion terms are 0 (the same OPENCV8 model, no distortion):
// the control for how much of the corner error comes from the lens (docs/calibration.md).
inline TankScene MakeTankScene(int poses = kTankScenePoses, int detect_threads = 2,
                               bool distorted = true, bool curved_sides = true) {
  TankScene scene;
  scene.board = TankSceneBoard();
  scene.truth = TankRigCameras();
  if (!distorted) {
    for (CameraModel& camera : scene.truth) {
      std::fill(camera.intrinsics.begin() + 4, camera.intrinsics.end(), 0.0);
    }
  }
  auto start = std::chrono::steady_clock::now();
  scene.rendered = RenderRigViews(scene.board, scene.truth,
                                  WaveBoardThroughTank(scene.board, poses, kTankSceneSeed),
                                  TankSceneRender());
  scene.render_s = SecondsSince(start);
  start = std::chrono::steady_clock::now();
  scene.detected =
      DetectRigViews(scene.board, scene.rendered, TankSceneDetect(curved_sides), detect_threads);
  scene.detect_s = SecondsSince(start);
  return scene;
}

// The path of mrcal-calibrate-cameras (Debian package mrcal) on PATH, or empty if absent.
inline std::string FindMrcalCalibrateCameras() {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path != nullptr ? path : "");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const std::filesystem::path tool = std::filesystem::path(dir) / "mrcal-calibrate-cameras";
    if (!dir.empty() && std::filesystem::exists(tool)) return tool.string();
  }
  return {};
}

struct MrcalRun {
  std::vector<CameraModel> cameras;  // camera-<i>.cameramodel as our reader reads them
  double wall_s = 0;
  std::string log;  // the tool's output
};

// Runs `tool` (mrcal-calibrate-cameras) in `dir` on the scene's detected corners: writes
// dir/corners.vnl (every rendered view, missing corners "nan nan -"), then
//   mrcal-calibrate-cameras --corners-cache corners.vnl --lensmodel MODEL --focal F
//     --imagersize W H --object-spacing tagSize --object-width-n 2*tagCols
//     --object-height-n 2*tagRows --outdir mrcal 'cam0/*.png' 'cam1/*.png' ...
// (the images need not exist: mrcal matches the cache's file names against the globs and takes
// the frame number from the part of the name that varies). F is the true mean focal length
// rounded to 50 px, a seed as a user would give it. Throws std::runtime_error with the tool's
// last output line if it fails.
inline MrcalRun RunMrcalCalibrateCameras(const std::string& tool, const TankScene& scene,
                                         const std::string& lensmodel, const std::string& dir) {
  namespace fs = std::filesystem;
  fs::create_directories(dir);
  // mrcal strips the longest prefix and suffix common to a camera's file names and reads the
  // rest as the frame number: if every frame of a camera ended in the same digit, that digit
  // would be cut off and frames of different cameras would be mismatched.
  for (size_t c = 0; c < scene.truth.size(); ++c) {
    std::set<int> last_digits;
    for (const RigView& v : scene.detected.views) {
      if (v.camera == static_cast<int>(c)) last_digits.insert(v.time % 10);
    }
    if (last_digits.size() < 2) {
      throw std::runtime_error(fmt::format("camera '{}': too few frames for mrcal's frame numbers",
                                           scene.truth[c].name));
    }
  }
  std::vector<ImageCorners> images;
  for (size_t i = 0; i < scene.rendered.size(); ++i) {
    images.push_back({scene.rendered[i].image, scene.detected.detections[i]});
  }
  WriteCornersVnl(scene.board, images, dir + "/corners.vnl");
  double focal = 0;
  for (const CameraModel& c : scene.truth) focal += c.intrinsics[0] / scene.truth.size();
  std::string command = fmt::format(
      "cd '{}' && '{}' --corners-cache corners.vnl --lensmodel {} --focal {:.0f} "
      "--imagersize {} {} --object-spacing {} --object-width-n {} --object-height-n {} "
      "--outdir mrcal",
      dir, tool, lensmodel, 50.0 * std::round(focal / 50.0), scene.truth[0].width,
      scene.truth[0].height, scene.board.tag_size_m, scene.board.GridWidth(),
      scene.board.GridHeight());
  for (const CameraModel& c : scene.truth) command += fmt::format(" '{}/*.png'", c.name);
  command += " > mrcal.log 2>&1";
  fs::create_directories(dir + "/mrcal");
  MrcalRun run;
  const auto start = std::chrono::steady_clock::now();
  const int status = std::system(command.c_str());
  run.wall_s = SecondsSince(start);
  std::ifstream log(dir + "/mrcal.log");
  std::stringstream text;
  text << log.rdbuf();
  run.log = text.str();
  if (status != 0) {
    std::string last = run.log;
    while (!last.empty() && last.back() == '\n') last.pop_back();
    last = last.substr(last.rfind('\n') == std::string::npos ? 0 : last.rfind('\n') + 1);
    throw std::runtime_error(fmt::format("{} failed (status {}): {}", tool, status, last));
  }
  for (size_t c = 0; c < scene.truth.size(); ++c) {
    CameraModel model = LoadCameraModel(fmt::format("{}/mrcal/camera-{}.cameramodel", dir, c));
    model.name = scene.truth[c].name;
    run.cameras.push_back(std::move(model));
  }
  return run;
}

}  // namespace tomofluid::calib::test
