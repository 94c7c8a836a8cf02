// Board detection: time per 1024 x 1024 image and corner accuracy against exact ground truth,
// per libapriltag quad_decimate setting, with and without our corner refinement; and Kalibr's
// AprilGrid through OpenCV aruco. Scenes: 7 board poses (fronto-parallel to 50 deg, two partly
// out of view) through a pinhole and an OPENCV8 camera, blur 0.7 px, noise sigma 2 gray levels.
// Usage: bench_board_detect [repeats=3]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <vector>

#include "calib_test_models.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/board_render.hpp"
#include "tomofluid/calib/detect.hpp"

using namespace tomofluid::calib;

namespace {

struct Scene {
  double tilt_x, tilt_y;
  Eigen::Vector3d centre;
};
const Scene kScenes[] = {
    {0, 0, {0.0, 0.0, 0.6}},      {30, 0, {0.02, -0.01, 0.6}},     {0, 45, {-0.03, 0.02, 0.65}},
    {-35, 25, {0.0, 0.03, 0.55}}, {10, -50, {0.05, 0.0, 0.6}},     {5, 15, {0.21, 0.12, 0.6}},
    {-15, -10, {-0.2, -0.05, 0.55}},
};

struct Image {
  cv::Mat gray;
  std::map<std::pair<int, int>, Eigen::Vector2d> truth;
};

void Run(const Board& board, const std::vector<Image>& images, const char* label,
         const DetectOptions& options, int repeats) {
  double sum_sq = 0;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  int corners = 0, tags = 0;
  std::vector<double> times_ms;
  for (const Image& image : images) {
    BoardDetection detection;
    for (int r = 0; r < repeats; ++r) {
      const auto start = std::chrono::steady_clock::now();
      detection = DetectBoard(board, image.gray, options);
      times_ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
    }
    tags += static_cast<int>(detection.tag_ids.size());
    for (const TagCorner& c : detection.corners) {
      const auto t = image.truth.find({c.tag_id, c.corner});
      if (t == image.truth.end()) continue;
      const Eigen::Vector2d e = c.pixel - t->second;
      sum += e;
      sum_sq += e.squaredNorm();
      ++corners;
    }
  }
  std::sort(times_ms.begin(), times_ms.end());
  std::printf("| %-26s | %8.1f | %5d | %6d | %+.4f, %+.4f | %.4f |\n", label,
              times_ms[times_ms.size() / 2], tags, corners, sum.x() / corners, sum.y() / corners,
              std::sqrt(sum_sq / corners));
}

}  // namespace

int main(int argc, char** argv) {
  const int repeats = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  Board ours;
  ours.tag_cols = 7, ours.tag_rows = 5, ours.tag_size_m = 0.025;
  Board kalibr;
  kalibr.type = BoardType::kAprilGrid;
  kalibr.tag_cols = 6, kalibr.tag_rows = 4, kalibr.tag_size_m = 0.035, kalibr.tag_spacing = 0.3;
  BoardRenderOptions render;
  render.blur_sigma_px = 0.7;
  render.noise_sigma = 2.0;
  std::printf("| %-26s | %8s | %5s | %6s | %-16s | %-6s |\n", "detector", "ms/image", "tags",
              "corners", "bias x, y (px)", "RMS px");
  std::printf("|---|---:|---:|---:|---|---:|\n");
  for (const Board* board : {&ours, &kalibr}) {
    std::vector<Image> images;
    int seed = 1;
    for (bool distorted : {false, true}) {
      const CameraModel camera = test::BoardCamera(distorted);
      const RayBundle rays = ComputeRays(camera, 1);
      for (const Scene& s : kScenes) {
        render.seed = seed++;
        const RenderedBoard r = RenderBoard(*board, camera, rays,
                                            BoardFacingCamera(*board, s.tilt_x, s.tilt_y, s.centre), render);
        Image image{r.image, {}};
        for (const TagCorner& c : r.corners) image.truth[{c.tag_id, c.corner}] = c.pixel;
        images.push_back(std::move(image));
      }
    }
    if (board->type == BoardType::kAprilTagGrid) {
      for (double decimate : {1.0, 1.5, 2.0, 3.0, 4.0}) {
        for (bool refine : {false, true}) {
          DetectOptions options;
          options.quad_decimate = decimate;
          options.refine_corners = refine;
          char label[64];
          std::snprintf(label, sizeof(label), "libapriltag decimate %.1f%s", decimate,
                        refine ? " + refine" : "");
          Run(*board, images, label, options, repeats);
        }
      }
    } else {
      for (bool subpix : {false, true}) {
        for (bool refine : {false, true}) {
          DetectOptions options;
          options.aruco_subpix = subpix;
          options.refine_corners = refine;
          char label[64];
          std::snprintf(label, sizeof(label), "aruco%s%s", subpix ? " subpix" : "",
                        refine ? " + refine" : "");
          Run(*board, images, label, options, repeats);
        }
      }
    }
  }
  return 0;
}
