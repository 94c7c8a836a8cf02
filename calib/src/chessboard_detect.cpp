// Chessboard detection through mrgingham (Debian libmrgingham-dev), DetectBoard's path for
// BoardType::kChessboard.
#include <cstdlib>
#include <memory>
#include <stdexcept>

#include <fmt/format.h>
#include <mrgingham/mrgingham.hh>
#include <opencv2/imgproc.hpp>

#include "tomofluid/calib/chessboard.hpp"

namespace tomofluid::calib {

std::string ChessboardDetectOptions::Check() const {
  if (blur_radius_px < 0) {
    return fmt::format("ChessboardDetectOptions::blur_radius_px = {}, expected >= 0",
                       blur_radius_px);
  }
  // mrgingham downsamples by 2^level; beyond 4 a 1024-px image is 64 px across.
  if (pyramid_level < -1 || pyramid_level > 4) {
    return fmt::format("ChessboardDetectOptions::pyramid_level = {}, expected -1 (search) or 0..4",
                       pyramid_level);
  }
  return {};
}

BoardDetection DetectChessboard(const Board& board, const cv::Mat& gray,
                                const ChessboardDetectOptions& options, double edge_margin_px) {
  if (!board.IsChessboard()) {
    throw std::runtime_error(fmt::format("DetectChessboard: {} is not a chessboard", board.Summary()));
  }
  if (const std::string error = board.Check(); !error.empty()) {
    throw std::runtime_error("board: " + error);
  }
  if (const std::string error = options.Check(); !error.empty()) throw std::runtime_error(error);
  if (gray.empty() || gray.type() != CV_8UC1) {
    throw std::runtime_error(fmt::format("image: {} x {} of type {} (expected 8-bit gray)",
                                         gray.cols, gray.rows, gray.type()));
  }
  // The `mrgingham` tool's preprocessing (mrgingham-from-image.cc, mrgingham >= 1.25), which
  // its library call leaves to the caller: normalise, CLAHE with clip limit 8, then a box blur.
  // (Debian's mrgingham 1.22 tool equalises the histogram instead of normalising: on the
  // chessboard photographs it finds the same LifeCam boards and 8 instead of 4 of the 25
  // upstream Raspberry Pi ones, one of them with a corner 8.8 px off; docs/BENCHMARKS.md,
  // "Chessboard photographs".)
  const int n = board.corner_cols;
  std::vector<mrgingham::PointDouble> points;
  const auto find = [&](bool clahe) {
    cv::Mat image;
    if (clahe) {
      cv::Mat stretched;
      cv::normalize(gray, stretched, 0, 255, cv::NORM_MINMAX);
      cv::Ptr<cv::CLAHE> equalise = cv::createCLAHE();
      equalise->setClipLimit(8);
      equalise->apply(stretched, image);
    } else {
      image = gray;
    }
    if (options.blur_radius_px > 0) {
      const int k = 1 + 2 * options.blur_radius_px;
      cv::Mat blurred;
      cv::blur(image, blurred, cv::Size(k, k));
      image = blurred;
    }
    points.clear();
    // mrgingham realloc()s the per-point refinement levels into this buffer; ours to free().
    signed char* levels = nullptr;
    const int level = mrgingham::find_chessboard_from_image_array(
        points, options.refine ? &levels : nullptr, n, image, options.pyramid_level);
    std::free(levels);
    return level >= 0 && static_cast<int>(points.size()) == n * n;
  };
  bool found = find(options.clahe);
  if (!found && options.clahe && options.retry_without_clahe) found = find(false);

  BoardDetection detection;
  detection.width = gray.cols;
  detection.height = gray.rows;
  if (!found) return detection;
  const double m = edge_margin_px;
  for (const mrgingham::PointDouble& p : points) {
    if (!(p.x >= m && p.y >= m && p.x <= gray.cols - 1 - m && p.y <= gray.rows - 1 - m)) {
      detection.dropped_at_edge = 1;
      return detection;
    }
  }
  // mrgingham's order: row r from the image's top, column c from its left. An upright board's
  // top row is its y = N - 1 row (board y points up the print).
  std::vector<TagCorner> corners(n * n);
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) {
      const int index = (n - 1 - r) * n + c;
      const mrgingham::PointDouble& p = points[r * n + c];
      corners[index] = {index, 0, Eigen::Vector2d(p.x, p.y)};
    }
  }
  for (const TagCorner& c : corners) detection.tag_ids.push_back(c.tag_id);
  detection.corners = std::move(corners);
  return detection;
}

}  // namespace tomofluid::calib
