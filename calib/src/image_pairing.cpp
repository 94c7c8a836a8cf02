#include "tomofluid/calib/image_pairing.hpp"

#include <algorithm>
#include <filesystem>
#include <set>

namespace tomofluid::calib {

PairedViews PairImagesByName(const std::vector<std::vector<ImageCorners>>& detected) {
  std::set<std::string> stems;
  for (const std::vector<ImageCorners>& camera : detected) {
    for (const ImageCorners& image : camera) {
      stems.insert(std::filesystem::path(image.filename).stem().string());
    }
  }
  PairedViews out;
  out.instants.assign(stems.begin(), stems.end());
  for (size_t c = 0; c < detected.size(); ++c) {
    for (const ImageCorners& image : detected[c]) {
      if (image.detection.corners.empty()) continue;
      RigView view;
      view.camera = static_cast<int>(c);
      const std::string stem = std::filesystem::path(image.filename).stem().string();
      view.time = static_cast<int>(
          std::lower_bound(out.instants.begin(), out.instants.end(), stem) - out.instants.begin());
      view.image = image.filename;
      view.corners = image.detection.corners;
      out.views.push_back(std::move(view));
    }
  }
  return out;
}

}  // namespace tomofluid::calib
