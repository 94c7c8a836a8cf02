// What `tomofluid calib detect` reports about one camera's detections: detect-summary.yaml, with
// the pinhole seed (init.hpp) that the rig solve's first stage would start from, so that a user
// sees before any solve whether the views fix a focal length.
#pragma once

#include <string>
#include <vector>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/detect.hpp"
#include "tomofluid/calib/init.hpp"

namespace tomofluid::calib {

// The pinhole seed of one camera's detections, or why there is none.
struct DetectSeed {
  int width = 0, height = 0;  // the imager, pixels; 0 where no image size is known
  int views = 0;              // images with >= 8 corners: the seed's views
  bool valid = false;         // `seed` holds the seed; else `error` says why there is none
  PinholeSeed seed;
  std::string error;  // e.g. "no image size known", or SeedPinhole's reason
};

// SeedPinhole over the images of `detected` with >= 8 corners. The imager size is the first such
// image's detection's (images read fresh carry it), else that image's as read from its file
// (every view came from the cache). SeedPinhole's std::runtime_error becomes `error`.
DetectSeed SeedFromDetections(const Board& board, const std::vector<ImageCorners>& detected);

// Writes detect-summary.yaml: the board, the image, cache, board and corner counts of `summary`,
// and `seed` as `pinhole_seed:` (null with the reason if there is none). Throws
// std::runtime_error naming the file if it cannot be written.
void WriteDetectSummary(const std::string& path, const Board& board,
                        const DetectRunSummary& summary, const DetectSeed& seed);

}  // namespace tomofluid::calib
