#include "tomofluid/calib/solve_diagnostics.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <optional>
#include <set>

#include <fmt/format.h>

namespace tomofluid::calib {
namespace {

// The imager region (3 x 3) of a pixel, e.g. "top-left", "centre".
std::string Region(double x, double y, int width, int height) {
  static const char* kRows[3] = {"top", "middle", "bottom"};
  static const char* kCols[3] = {"left", "centre", "right"};
  const int col = std::clamp(static_cast<int>(3.0 * (x + 0.5) / width), 0, 2);
  const int row = std::clamp(static_cast<int>(3.0 * (y + 0.5) / height), 0, 2);
  if (row == 1 && col == 1) return "centre";
  if (row == 1) return std::string(kCols[col]) + " edge";
  if (col == 1) return std::string(kRows[row]) + " edge";
  return fmt::format("{}-{} corner", kRows[row], kCols[col]);
}

// One way of grouping corners (by image, tag, ...): the group holding most dropped corners, if
// they cluster there.
struct Cluster {
  std::string group;
  int dropped = 0;
  double share = 0;
};

template <typename Key>
std::optional<Cluster> FindCluster(const std::vector<Key>& dropped_keys, const std::vector<Key>& all_keys,
                                   const std::function<std::string(const Key&)>& name,
                                   const SolveDiagnosticsOptions& options) {
  if (dropped_keys.empty() || all_keys.empty()) return std::nullopt;
  std::map<Key, int> dropped, all;
  for (const Key& k : dropped_keys) ++dropped[k];
  for (const Key& k : all_keys) ++all[k];
  const auto best = std::max_element(dropped.begin(), dropped.end(),
                                     [](const auto& a, const auto& b) { return a.second < b.second; });
  const double share = static_cast<double>(best->second) / dropped_keys.size();
  const double share_of_all = static_cast<double>(all[best->first]) / all_keys.size();
  if (best->second < options.min_cluster || share < options.cluster_share ||
      share < 2.0 * share_of_all) {
    return std::nullopt;
  }
  return Cluster{name(best->first), best->second, share};
}

}  // namespace

std::vector<std::string> DiagnoseSolve(const Board& board, const std::vector<RigView>& views,
                                       const RigSolveResult& result,
                                       const SolveDiagnosticsOptions& options) {
  std::vector<std::string> warnings;
  const std::string spacing = TagSpacingMismatch(board, result.tag_spacing_fit);
  if (!spacing.empty()) warnings.push_back(spacing);

  for (size_t c = 0; c < result.rig.cameras.size() && c < result.stats.size(); ++c) {
    const CameraModel& camera = result.rig.cameras[c];
    const CameraSolveStats& stats = result.stats[c];
    const int width = std::max(camera.width, 1), height = std::max(camera.height, 1);
    // Every corner this camera contributed, and the dropped ones, under each grouping.
    std::vector<std::string> all_images, dropped_images, all_regions, dropped_regions;
    std::vector<int> all_tags, dropped_tags, all_kinds, dropped_kinds;
    std::vector<std::string> sparse_views;
    std::set<int> cells;
    for (const RigView& view : views) {
      if (view.camera != static_cast<int>(c)) continue;
      if (!view.corners.empty() && static_cast<int>(view.corners.size()) < options.min_view_corners) {
        sparse_views.push_back(fmt::format("{} ({})", view.image, view.corners.size()));
      }
      for (const TagCorner& corner : view.corners) {
        all_images.push_back(view.image);
        all_tags.push_back(corner.tag_id);
        all_kinds.push_back(corner.corner);
        all_regions.push_back(Region(corner.pixel.x(), corner.pixel.y(), width, height));
        const int cx = std::clamp(static_cast<int>(options.coverage_cells * (corner.pixel.x() + 0.5) / width),
                                  0, options.coverage_cells - 1);
        const int cy = std::clamp(static_cast<int>(options.coverage_cells * (corner.pixel.y() + 0.5) / height),
                                  0, options.coverage_cells - 1);
        cells.insert(cy * options.coverage_cells + cx);
      }
    }
    for (const DroppedCorner& d : result.dropped) {
      if (d.camera != static_cast<int>(c)) continue;
      dropped_images.push_back(d.image);
      dropped_tags.push_back(d.tag_id);
      dropped_kinds.push_back(d.corner);
      dropped_regions.push_back(Region(d.x_px, d.y_px, width, height));
    }
    const int total = stats.corners + stats.dropped;
    const int dropped = static_cast<int>(dropped_images.size());
    const auto image = FindCluster<std::string>(
        dropped_images, all_images, [](const std::string& s) { return "image " + s; }, options);
    const auto tag = FindCluster<int>(
        dropped_tags, all_tags, [](const int& t) { return fmt::format("tag {}", t); }, options);
    const auto kind = FindCluster<int>(
        dropped_kinds, all_kinds, [](const int& k) { return fmt::format("corner {} of the tags", k); },
        options);
    const auto region = FindCluster<std::string>(
        dropped_regions, all_regions, [](const std::string& r) { return "the imager's " + r; },
        options);
    const bool many = total > 0 && dropped > options.dropped_fraction * total;
    if (many || image || tag || kind || region) {
      std::string line = fmt::format(
          "camera '{}': {} of {} corners ({:.1f} %) dropped as outliers (its RMS {:.3f} px covers "
          "only the kept ones)",
          camera.name, dropped, total, 100.0 * dropped / std::max(total, 1), stats.rms_px);
      std::vector<std::string> causes;
      auto add = [&](const std::optional<Cluster>& cluster, const char* cause) {
        if (!cluster) return;
        line += fmt::format("; {:.0f} % of them in {}", 100.0 * cluster->share, cluster->group);
        causes.push_back(cause);
      };
      add(image, "that image is blurred, the board moved or bent, or it shows a second board");
      add(tag, "that tag is damaged, covered or misprinted");
      add(kind, "the detector biases one corner of every tag (a corner-refinement bug)");
      add(region, "the lens model does not fit that part of the imager (try more distortion terms) "
                  "or the image is blurred there");
      if (!spacing.empty()) {
        causes.insert(causes.begin(), "the board file does not match the print (tagSpacing, above)");
      }
      if (causes.empty()) {
        causes.push_back("spread over all images: the board file may not match the print, the "
                         "lens model may be too simple, or the detector's corners are biased");
      }
      line += ". Likely: " + causes[0];
      for (size_t i = 1; i < causes.size(); ++i) line += "; or " + causes[i];
      warnings.push_back(line);
    }
    std::vector<const DroppedCorner*> systematic;
    for (const DroppedCorner& k : result.systematic) {
      if (k.camera == static_cast<int>(c)) systematic.push_back(&k);
    }
    if (!systematic.empty()) {
      const DroppedCorner& worst = **std::max_element(
          systematic.begin(), systematic.end(), [](const DroppedCorner* a, const DroppedCorner* b) {
            return a->residual_px < b->residual_px;
          });
      warnings.push_back(fmt::format(
          "camera '{}': {} {} the lens model misses by more than the outlier limit but {} "
          "with the corners around {} (kept; worst {:.2f} px, {} tag {} corner {}, in the "
          "imager's {}): the model does not fit there; try more distortion terms (--model "
          "auto) or views that cover that part of the imager",
          camera.name, systematic.size(), systematic.size() == 1 ? "corner" : "corners",
          systematic.size() == 1 ? "agrees" : "agree", systematic.size() == 1 ? "it" : "them",
          worst.residual_px, worst.image, worst.tag_id, worst.corner,
          Region(worst.x_px, worst.y_px, width, height)));
    }
    if (!sparse_views.empty()) {
      std::string names;
      for (size_t i = 0; i < sparse_views.size() && i < 5; ++i) names += (i ? ", " : "") + sparse_views[i];
      if (sparse_views.size() > 5) names += fmt::format(", ... ({} in all)", sparse_views.size());
      warnings.push_back(fmt::format(
          "camera '{}': {} {} with fewer than {} corners: {}: each fixes its board pose poorly; "
          "show more of the board",
          camera.name, sparse_views.size(), sparse_views.size() == 1 ? "view" : "views",
          options.min_view_corners, names));
    }
    const double coverage =
        static_cast<double>(cells.size()) / (options.coverage_cells * options.coverage_cells);
    if (!all_images.empty() && coverage < options.min_coverage) {
      warnings.push_back(fmt::format(
          "camera '{}': the corners cover only {:.0f} % of the imager ({} of {} x {} cells): the "
          "lens model is extrapolated elsewhere; add views with the board near the imager's edges "
          "and corners",
          camera.name, 100.0 * coverage, cells.size(), options.coverage_cells, options.coverage_cells));
    }
  }
  return warnings;
}

}  // namespace tomofluid::calib
