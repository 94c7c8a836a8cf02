#include "board_completion.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <utility>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace tomofluid::calib::internal {

namespace {

// Verification limits. tag36h11 codes differ in at least 11 of their 36 bits, so a reading
// within 2 bit errors of the expected code is at least 9 from any other tag's.
constexpr int kMaxDataErrors = 2;
// Border modules read white: none expected; one allows a speck of dust or a JPEG block.
constexpr int kMaxBorderErrors = 1;
// The ring outside the square: on the outer tags of a board it may lie beyond the print (a
// monitor's bezel, the table); the data and the border decide.
constexpr double kMaxRingErrorFraction = 0.25;
// The data modules' contrast against the ring-to-border contrast: blur of ~0.4 module (sigma)
// keeps single modules at ~0.5 of it; a uniform patch (a tag covered) reads ~0.
constexpr double kMinContrast = 0.25;
// How far a completed tag's corners may move when refined a second time.
constexpr double kMaxRefinerDrift_px = 0.05;
// Gray levels between the ring's white and the border's black (8 bit), as the refiners ask.
constexpr double kMinLevels = 20.0;

struct Grid {
  int col = 0, row = 0;
};
Grid GridOf(const Board& board, int id) {
  const int i = id - board.first_id;
  return {i % board.tag_cols, i / board.tag_cols};
}

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace

namespace {

// A tag's modules as seen through the homography of its four corners (Board's corner order):
// the m x m modules of the print row by row from its top-left, and the ring of modules just
// outside it (4 m), each the mean over 3 x 3 points of its central half. Empty where a sample
// falls outside the image.
struct ModuleSamples {
  std::vector<double> grid, ring;
};
ModuleSamples SampleModules(const cv::Mat& gray, int m, const Eigen::Vector2d corner[4]) {
  // The tag's print, u to the right and v up in [0, 1]^2, corners 0..3 at (0,0) (1,0) (1,1)
  // (0,1), to pixels.
  const std::vector<cv::Point2f> unit = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  std::vector<cv::Point2f> pixel;
  for (int k = 0; k < 4; ++k) pixel.emplace_back(float(corner[k].x()), float(corner[k].y()));
  const cv::Matx33d h = cv::getPerspectiveTransform(unit, pixel);
  // The module at (column c, row r) from the print's top-left (r, c may lie outside [0, m) for
  // the ring).
  auto module = [&](int c, int r) {
    double sum = 0;
    for (int j = -1; j <= 1; ++j) {
      for (int i = -1; i <= 1; ++i) {
        const double u = (c + 0.5 + 0.25 * i) / m, v = 1.0 - (r + 0.5 + 0.25 * j) / m;
        const cv::Vec3d p = h * cv::Vec3d(u, v, 1.0);
        sum += Sample(gray, p[0] / p[2], p[1] / p[2]);
      }
    }
    return sum / 9.0;
  };
  ModuleSamples samples;
  for (int r = 0; r < m; ++r) {
    for (int c = 0; c < m; ++c) {
      samples.grid.push_back(module(c, r));
      if (!std::isfinite(samples.grid.back())) return {};
    }
  }
  for (int k = 0; k < m; ++k) {
    for (const double value : {module(-1, k), module(m, k), module(k, -1), module(k, m)}) {
      if (!std::isfinite(value)) return {};
      samples.ring.push_back(value);
    }
  }
  return samples;
}

// What `samples` read against a tag's print (Board::TagModules) with `border` modules of black
// border.
TagReading Compare(const ModuleSamples& samples, const std::vector<uint8_t>& printed, int m,
                   int border) {
  TagReading reading;
  if (samples.grid.empty()) return reading;
  std::vector<double> data_white, data_black, border_values;
  std::vector<std::pair<double, bool>> data;  // value, printed white
  for (int r = 0; r < m; ++r) {
    for (int c = 0; c < m; ++c) {
      const double value = samples.grid[r * m + c];
      const bool in_border = r < border || c < border || r >= m - border || c >= m - border;
      if (in_border) {
        border_values.push_back(value);
      } else {
        data.push_back({value, printed[r * m + c] != 0});
        (printed[r * m + c] ? data_white : data_black).push_back(value);
      }
    }
  }
  if (data_white.empty() || data_black.empty()) return reading;  // no code has either
  double mean_white = 0, mean_black = 0;
  for (const double v : data_white) mean_white += v / data_white.size();
  for (const double v : data_black) mean_black += v / data_black.size();
  const double levels = Median(samples.ring) - Median(border_values);
  if (!(levels >= kMinLevels)) return reading;
  reading.readable = true;
  reading.contrast = (mean_white - mean_black) / levels;
  const double threshold = 0.5 * (mean_white + mean_black);
  for (const auto& [value, white] : data) reading.data_errors += (value > threshold) != white;
  for (const double v : border_values) reading.border_errors += v > threshold;
  for (const double v : samples.ring) reading.ring_errors += v < threshold;
  return reading;
}

int BorderModules(const Board& board) { return board.type == BoardType::kAprilGrid ? 2 : 1; }

}  // namespace

TagReading ReadTag(const cv::Mat& gray, const Board& board, const TagDetection& tag) {
  const int m = board.ModulesPerTag();
  return Compare(SampleModules(gray, m, tag.corner), board.TagModules(tag.id), m,
                 BorderModules(board));
}

bool DecodeQuad(const cv::Mat& gray, const Board& board, const Eigen::Vector2d quad[4],
                const std::set<int>& skip, TagDetection* tag) {
  const int m = board.ModulesPerTag();
  // The prints of the ids still open, made once for the 8 corner orders.
  std::vector<std::pair<int, std::vector<uint8_t>>> prints;
  for (int id = board.first_id; id < board.first_id + board.NumTags(); ++id) {
    if (!skip.count(id)) prints.emplace_back(id, board.TagModules(id));
  }
  for (int mirror = 0; mirror < 2; ++mirror) {
    for (int shift = 0; shift < 4; ++shift) {
      TagDetection candidate;
      for (int k = 0; k < 4; ++k) {
        candidate.corner[k] = quad[mirror ? (4 + shift - k) % 4 : (shift + k) % 4];
      }
      const ModuleSamples samples = SampleModules(gray, m, candidate.corner);
      if (samples.grid.empty()) return false;
      for (const auto& [id, printed] : prints) {
        if (Verified(Compare(samples, printed, m, BorderModules(board)), board)) {
          candidate.id = id;
          *tag = candidate;
          return true;
        }
      }
    }
  }
  return false;
}

bool Verified(const TagReading& reading, const Board& board) {
  const int ring_modules = 4 * board.ModulesPerTag();
  return reading.readable && reading.contrast >= kMinContrast &&
         reading.data_errors <= kMaxDataErrors && reading.border_errors <= kMaxBorderErrors &&
         reading.ring_errors <= kMaxRingErrorFraction * ring_modules;
}

int CompleteBoard(const Board& board, const cv::Mat& gray, const DetectOptions& options,
                  const std::set<int>& excluded, std::vector<TagDetection>* tags) {
  if (board.IsChessboard()) return 0;
  const TagLayout layout = TagLayoutOf(board);
  std::map<int, TagDetection> found;
  for (const TagDetection& t : *tags) found[t.id] = t;
  const double margin = options.edge_margin_px;
  int added = 0;
  for (bool grew = true; grew;) {
    grew = false;
    for (int id = board.first_id; id < board.first_id + board.NumTags(); ++id) {
      if (found.count(id) || excluded.count(id)) continue;
      const Grid g = GridOf(board, id);
      // The found tags within 1 tag (8 neighbours), else within 2.
      std::vector<int> near;
      for (int reach = 1; reach <= 2 && near.size() < 2; ++reach) {
        near.clear();
        for (const auto& [other, t] : found) {
          const Grid o = GridOf(board, other);
          if (std::max(std::abs(o.col - g.col), std::abs(o.row - g.row)) <= reach) near.push_back(other);
        }
      }
      if (near.size() < 2) continue;
      std::vector<cv::Point2d> board_points, pixels;
      for (const int other : near) {
        for (int k = 0; k < 4; ++k) {
          const Eigen::Vector3d p = board.CornerPoint(other, k);
          board_points.emplace_back(p.x(), p.y());
          pixels.emplace_back(found[other].corner[k].x(), found[other].corner[k].y());
        }
      }
      const cv::Mat h = cv::findHomography(board_points, pixels, 0);
      if (h.empty()) continue;
      TagDetection tag;
      tag.id = id;
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector3d p = board.CornerPoint(id, k);
        const cv::Mat q = h * (cv::Mat_<double>(3, 1) << p.x(), p.y(), 1.0);
        tag.corner[k] = Eigen::Vector2d(q.at<double>(0) / q.at<double>(2), q.at<double>(1) / q.at<double>(2));
      }
      if (!InsideMargin(gray, tag, margin) || !Verified(ReadTag(gray, board, tag), board)) continue;
      const std::vector<uint8_t> modules = board.TagModules(id);
      if (!RefineTagCornersWith(gray, layout, options.corner_refiner, options.curved_sides, &tag,
                                &modules)) {
        continue;
      }
      if (!InsideMargin(gray, tag, margin) || !Verified(ReadTag(gray, board, tag), board)) continue;
      // A refined corner is a fixed point of the refiner: refined again it stays. Where the
      // refiner was misled (measured: strongly skewed tags at 70 deg tilt, whose corners it put
      // 1-3 px off) it moves on (0.14-0.85 px measured; every completed tag of the real
      // photographs: < 0.001 px).
      TagDetection again = tag;
      if (!RefineTagCornersWith(gray, layout, options.corner_refiner, options.curved_sides, &again,
                                &modules)) {
        continue;
      }
      bool stable = true;
      for (int k = 0; k < 4; ++k) stable = stable && (again.corner[k] - tag.corner[k]).norm() <= kMaxRefinerDrift_px;
      if (!stable) continue;
      found[id] = tag;
      tags->push_back(tag);
      ++added;
      grew = true;
    }
  }
  return added;
}

}  // namespace tomofluid::calib::internal
