// Chessboard detection through mrgingham (Debian libmrgingham-dev), DetectBoard's path for
// BoardType::kChessboard.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <stdexcept>

#include <fmt/format.h>
#include <mrgingham/mrgingham.hh>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "calib_internal.hpp"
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

namespace {

// The cross window at mrgingham's corners (RefineChessboardCorners). mrgingham measures no blur:
// a nominal 1 px stands in (0.5 and 1.5 px moved the photographs' pooled homography residuals
// by <= 0.001 px, 2 px the rendered boards' error from 0.0141 to 0.0132 px; docs/BENCHMARKS.md,
// "The cross window at chessboard corners"). The patch is smoothed by min(1 px, 0.15 square)
// as at Kalibr's junctions (at most 0.5 px: 0.014 -> 0.023 px RMS on the renders; none: the
// LifeCam's board residual 0.513 -> 0.665 px).
constexpr double kNominalBlur_px = 1.0;
constexpr double kSmoothMax_px = 1.0;
constexpr double kSmoothPerSquare = 0.15;

// Each of mrgingham's N x N corners (row-major from the image's top) moved to the X-junction
// found by the cross window: the two strips run along the grid's lines through the corner, up
// to a blur's reach short of the next corners both ways (a chessboard's edges continue straight
// through every inner corner, so each strip holds 1.5 squares of edge, where a square window
// must stop at the next corners too, and holds the four quadrants' interiors, i.e. noise).
// The lines' directions come from the neighbouring corners. A corner keeps mrgingham's place
// where the window would leave the image or it would move by more than max(1 px, a quarter
// square): there the window cannot be trusted.
void RefineChessboardCorners(const cv::Mat& gray, int n,
                             std::vector<mrgingham::PointDouble>* points) {
  const std::vector<mrgingham::PointDouble> found = *points;
  auto at = [&](int r, int c) { return Eigen::Vector2d(found[r * n + c].x, found[r * n + c].y); };
  // The grid's step along a line: the mean of the steps to the neighbours on either side (the
  // one step at the board's edge).
  auto step = [](const Eigen::Vector2d& before, const Eigen::Vector2d& after, double span) {
    return Eigen::Vector2d((after - before) / span);
  };
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) {
      const Eigen::Vector2d p = at(r, c);
      Eigen::Matrix2d to_px;  // square offsets along (columns, rows) -> px
      to_px.col(0) = step(at(r, std::max(c - 1, 0)), at(r, std::min(c + 1, n - 1)),
                          std::min(c + 1, n - 1) - std::max(c - 1, 0));
      to_px.col(1) = step(at(std::max(r - 1, 0), c), at(std::min(r + 1, n - 1), c),
                          std::min(r + 1, n - 1) - std::max(r - 1, 0));
      const double square = std::min(to_px.col(0).norm(), to_px.col(1).norm());
      const double smooth = std::min(kSmoothMax_px, kSmoothPerSquare * square);
      // The next edges: a square away across each line and along it (the next corner).
      const auto [arm, across] =
          internal::CrossWindow(1.0, 1.0, std::hypot(kNominalBlur_px, smooth) / square);
      const Eigen::Matrix2d to_module = to_px.inverse();
      if (!to_module.allFinite()) continue;
      const double limit = std::max(1.0, 0.25 * square);
      const int reach = internal::CrossHalfWidth_px(to_module, arm, across) +
                        static_cast<int>(std::ceil(limit)) + 3;
      const int apron = static_cast<int>(std::ceil(3 * smooth));
      const int cx = static_cast<int>(std::lround(p.x()));
      const int cy = static_cast<int>(std::lround(p.y()));
      if (cx - reach < 0 || cy - reach < 0 || cx + reach >= gray.cols || cy + reach >= gray.rows) {
        continue;
      }
      cv::Rect box;
      const cv::Mat patch = internal::SmoothedPatch(gray, cx, cy, reach, apron, smooth, &box);
      Eigen::Vector2d q(p.x() - box.x, p.y() - box.y);
      if (!internal::CrossSubPix(patch, to_module, arm, across, &q)) continue;
      q += Eigen::Vector2d(box.x, box.y);
      if (!q.allFinite() || (q - p).norm() > limit) continue;
      (*points)[r * n + c].x = q.x();
      (*points)[r * n + c].y = q.y();
    }
  }
}

// opencv_fallback: cv::findChessboardCornersSB's N x N corners in mrgingham's order. OpenCV
// returns the grid in any of its 8 symmetries; the one kept has its first row running left to
// right and more horizontal than not, and of those its first corner nearest the image's
// top-left (the rule tools/bench/chessboard_reference.py labels OpenCV's corners with).
bool FindWithOpenCv(const cv::Mat& gray, int n, std::vector<mrgingham::PointDouble>* points) {
  std::vector<cv::Point2f> found;
  if (!cv::findChessboardCornersSB(gray, cv::Size(n, n), found,
                                   cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_EXHAUSTIVE |
                                       cv::CALIB_CB_ACCURACY) ||
      static_cast<int>(found.size()) != n * n)
    return false;
  // The grid as g(r, c) under each symmetry: rotate k quarter turns, then maybe transpose.
  auto at = [&](int k, bool transpose, int r, int c) {
    if (transpose) std::swap(r, c);
    for (int i = 0; i < k; ++i) {  // numpy's rot90: out[r][c] = in[c][n - 1 - r]
      const int rr = c, cc = n - 1 - r;
      r = rr, c = cc;
    }
    return found[r * n + c];
  };
  int best_k = -1;
  bool best_t = false;
  float best_sum = 0.0f;  // x + y of the kept symmetry's first corner
  for (int k = 0; k < 4; ++k) {
    for (bool t : {false, true}) {
      const cv::Point2f first = at(k, t, 0, 0), step = at(k, t, 0, 1) - first;
      if (!(step.x > 0 && std::abs(step.x) >= std::abs(step.y))) continue;
      if (best_k < 0 || first.x + first.y < best_sum)
        best_k = k, best_t = t, best_sum = first.x + first.y;
    }
  }
  if (best_k < 0) return false;
  points->clear();
  for (int r = 0; r < n; ++r)
    for (int c = 0; c < n; ++c) {
      const cv::Point2f p = at(best_k, best_t, r, c);
      points->push_back({p.x, p.y});
    }
  return true;
}

}  // namespace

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
  if (!found && options.opencv_fallback) found = FindWithOpenCv(gray, n, &points);

  if (found && options.cross_window) RefineChessboardCorners(gray, n, &points);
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
