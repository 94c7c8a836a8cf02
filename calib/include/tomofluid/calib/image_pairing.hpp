// The rig solve's board views from the detections of several cameras: images of different
// cameras with the same file name without its extension were taken at the same instant (e.g.
// cam0/frame007.png and cam1/frame007.png), i.e. saw the board in the same pose.
#pragma once

#include <string>
#include <vector>

#include "tomofluid/calib/detect.hpp"
#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib {

struct PairedViews {
  // Every file name stem of every camera's images, sorted, each once: RigView::time indexes it.
  std::vector<std::string> instants;
  // One view per image with corners, camera by camera (RigView::camera indexes `detected`), in
  // each camera's image order.
  std::vector<RigView> views;
};

// Pairs the images of `detected` (one list per camera) by file name stem.
PairedViews PairImagesByName(const std::vector<std::vector<ImageCorners>>& detected);

}  // namespace tomofluid::calib
