#include "tomofluid/calib/board_fit.hpp"

#include <algorithm>
#include <array>
#include <map>

#include <Eigen/Dense>
#include <fmt/format.h>
#include <opencv2/calib3d.hpp>

namespace tomofluid::calib {
namespace {

// The homography mapping src[k] to dst[k] exactly (h33 = 1), from 4 points.
bool Homography4(const Eigen::Vector2d src[4], const Eigen::Vector2d dst[4], Eigen::Matrix3d* h) {
  Eigen::Matrix<double, 8, 8> a;
  Eigen::Matrix<double, 8, 1> b;
  for (int k = 0; k < 4; ++k) {
    const double x = src[k].x(), y = src[k].y(), u = dst[k].x(), v = dst[k].y();
    a.row(2 * k) << x, y, 1, 0, 0, 0, -u * x, -u * y;
    a.row(2 * k + 1) << 0, 0, 0, x, y, 1, -v * x, -v * y;
    b(2 * k) = u;
    b(2 * k + 1) = v;
  }
  Eigen::FullPivLU<Eigen::Matrix<double, 8, 8>> lu(a);
  if (!lu.isInvertible()) return false;
  const Eigen::Matrix<double, 8, 1> p = lu.solve(b);
  *h << p(0), p(1), p(2), p(3), p(4), p(5), p(6), p(7), 1.0;
  return true;
}

Eigen::Vector2d Apply(const Eigen::Matrix3d& h, const Eigen::Vector2d& p) {
  const Eigen::Vector3d q = h * p.homogeneous();
  return q.hnormalized();
}

double Median(std::vector<double> values) {
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  return values[mid];
}

}  // namespace

double TagSpacingFit::StandardError() const {
  if (tag_pairs <= 0) return NAN;
  return 1.25 * spread / std::sqrt(static_cast<double>(tag_pairs));
}

TagSpacingFit FitTagSpacing(const Board& board, const std::vector<std::vector<TagCorner>>& views) {
  // Corner k of the unit square in the tag's own frame (board axes, units of tag size).
  const Eigen::Vector2d unit[4] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  TagSpacingFit fit;
  std::vector<double> pitches;  // 1 + spacing, one per pair
  for (const std::vector<TagCorner>& corners : views) {
    std::map<int, std::array<Eigen::Vector2d, 4>> tags;
    std::map<int, int> seen;
    for (const TagCorner& c : corners) {
      if (!board.HasTag(c.tag_id) || c.corner < 0 || c.corner > 3 || !c.pixel.allFinite()) continue;
      tags[c.tag_id][c.corner] = c.pixel;
      seen[c.tag_id] |= 1 << c.corner;
    }
    bool used = false;
    for (const auto& [id, pixels] : tags) {
      if (seen[id] != 15) continue;
      Eigen::Matrix3d pixel_from_tag;
      if (!Homography4(unit, pixels.data(), &pixel_from_tag)) continue;
      const Eigen::Matrix3d tag_from_pixel = pixel_from_tag.inverse();
      const int col = (id - board.first_id) % board.tag_cols, row = (id - board.first_id) / board.tag_cols;
      for (int drow = -1; drow <= 1; ++drow) {
        for (int dcol = -1; dcol <= 1; ++dcol) {
          // Each unordered pair once: the neighbour after this tag in id order.
          const int ncol = col + dcol, nrow = row + drow;
          if (ncol < 0 || ncol >= board.tag_cols || nrow < 0 || nrow >= board.tag_rows) continue;
          const int nid = board.first_id + nrow * board.tag_cols + ncol;
          if (nid <= id || seen.count(nid) == 0 || seen[nid] != 15) continue;
          const Eigen::Vector2d delta(dcol, drow);
          double numerator = 0;
          for (int k = 0; k < 4; ++k) {
            const Eigen::Vector2d m = Apply(tag_from_pixel, tags[nid][k]);
            numerator += delta.dot(m - unit[k]);
          }
          const double pitch = numerator / (4.0 * delta.squaredNorm());
          if (std::isfinite(pitch)) pitches.push_back(pitch), used = true;
        }
      }
    }
    fit.images += used ? 1 : 0;
  }
  fit.tag_pairs = static_cast<int>(pitches.size());
  if (pitches.empty()) return fit;
  const double median = Median(pitches);
  std::vector<double> deviations;
  for (const double p : pitches) deviations.push_back(std::abs(p - median));
  fit.tag_spacing = median - 1.0;
  fit.spread = 1.4826 * Median(deviations);
  return fit;
}

std::string TagSpacingMismatch(const Board& board, const TagSpacingFit& fit) {
  if (fit.tag_pairs < 4 || !std::isfinite(fit.tag_spacing)) return {};
  // 0.02: the corner biases of today's detector move the fit by up to 0.014 on real photographs
  // (0.307 and 0.286 for Kalibr's 0.3, docs/BENCHMARKS.md), while a wrong board file is off by
  // 0.05 or more (0.25 against 0.3).
  const double tolerance = std::max(0.02, 4.0 * fit.StandardError());
  if (std::abs(fit.tag_spacing - board.tag_spacing) <= tolerance) return {};
  return fmt::format(
      "the images fit tagSpacing {:.3f} (+-{:.4f}, {} tag pairs in {} images), the board file "
      "says {:.3f}: a board file that does not match the print puts every corner's board point "
      "in the wrong place; measure the print (the gap between two tags / a tag's black square) "
      "and fix tagSpacing",
      fit.tag_spacing, fit.StandardError(), fit.tag_pairs, fit.images, board.tag_spacing);
}

std::optional<Eigen::Matrix3d> FitHomography(const std::vector<Eigen::Vector2d>& plane,
                                             const std::vector<Eigen::Vector2d>& pixels) {
  if (plane.size() < 4 || plane.size() != pixels.size()) return std::nullopt;
  std::vector<cv::Point2d> from, to;
  for (size_t i = 0; i < plane.size(); ++i) {
    from.emplace_back(plane[i].x(), plane[i].y());
    to.emplace_back(pixels[i].x(), pixels[i].y());
  }
  // Method 0: least squares over all points (then Levenberg-Marquardt on the reprojection error),
  // no RANSAC: every corner counts, as in a solve.
  const cv::Mat h = cv::findHomography(from, to, 0);
  if (h.empty()) return std::nullopt;
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m(r, c) = h.at<double>(r, c);
  }
  return m;
}

double HomographyRms_px(const Board& board, const std::vector<TagCorner>& corners,
                        Eigen::Matrix3d* pixel_from_board) {
  std::vector<Eigen::Vector2d> board_xy, pixels;
  for (const TagCorner& c : corners) {
    if (!board.HasTag(c.tag_id) || !c.pixel.allFinite()) continue;
    board_xy.push_back(board.CornerPoint(c.tag_id, c.corner).head<2>());
    pixels.push_back(c.pixel);
  }
  const std::optional<Eigen::Matrix3d> m = FitHomography(board_xy, pixels);
  if (!m) return NAN;
  double sum = 0;
  for (size_t i = 0; i < board_xy.size(); ++i) {
    sum += (Apply(*m, board_xy[i]) - pixels[i]).squaredNorm();
  }
  if (pixel_from_board) *pixel_from_board = *m;
  return std::sqrt(sum / board_xy.size());
}

}  // namespace tomofluid::calib
