#include "tomofluid/calib/detect_summary.hpp"

#include <fstream>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

namespace tomofluid::calib {

namespace {

// The views a seed needs: SeedPinhole's own limit.
constexpr size_t kMinCornersForSeed = 8;

}  // namespace

DetectSeed SeedFromDetections(const Board& board, const std::vector<ImageCorners>& detected) {
  DetectSeed out;
  std::vector<BoardView> views;
  int width = 0, height = 0;
  for (const ImageCorners& image : detected) {
    if (image.detection.corners.size() < kMinCornersForSeed) continue;
    views.push_back(MakeBoardView(board, image.detection));
    if (width == 0 && image.detection.width > 0) {
      width = image.detection.width;
      height = image.detection.height;
    }
    if (width == 0) {  // every view came from the cache: read one image for its size
      const cv::Mat first = cv::imread(image.filename, cv::IMREAD_UNCHANGED);
      width = first.cols;
      height = first.rows;
    }
  }
  out.width = width;
  out.height = height;
  out.views = static_cast<int>(views.size());
  try {
    if (width <= 0) throw std::runtime_error("no image size known");
    out.seed = SeedPinhole(views, width, height);
    out.valid = true;
  } catch (const std::runtime_error& e) {
    out.error = e.what();
  }
  return out;
}

void WriteDetectSummary(const std::string& path, const Board& board,
                        const DetectRunSummary& summary, const DetectSeed& seed) {
  std::string seed_yaml;
  if (seed.valid) {
    seed_yaml = fmt::format(
        "pinhole_seed:   # first stage of the rig solve: no distortion, principal point at the centre\n"
        "  imagersize: [{}, {}]\n  fx: {:.3f}\n  fy: {:.3f}\n  cx: {:.3f}\n  cy: {:.3f}\n"
        "  views: {}\n  rms_reprojection_px: {:.4f}\n",
        seed.width, seed.height, seed.seed.fx, seed.seed.fy, seed.seed.cx, seed.seed.cy,
        seed.views, seed.seed.rms_reprojection_px);
  } else {
    seed_yaml = fmt::format("pinhole_seed: null   # {}\n", seed.error);
  }
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << "board: \"" << board.Summary() << "\"\n"
      << "images: " << summary.images << "\n"
      << "cached_images: " << summary.cached << "   # reused from corners.vnl\n"
      << "images_with_board: " << summary.with_board << "\n"
      << "corners: " << summary.corners << "\n"
      << "tags_dropped_at_edge: " << summary.dropped_at_edge << "   # newly detected images only\n"
      << seed_yaml;
  out.close();
  if (!out) throw std::runtime_error(fmt::format("{}: cannot write", path));
}

}  // namespace tomofluid::calib
