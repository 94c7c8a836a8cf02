// What a solve's data says is wrong with the board or the images, as one warning line each:
// many corners dropped as outliers (and where they cluster, with the likely cause), a board file
// whose tagSpacing the images contradict, views with few corners, an imager the corners do not
// cover. SolveRig fills RigSolveResult::warnings with it. docs/calibration.md, "Warnings the
// solve gives".
#pragma once

#include <string>
#include <vector>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib {

struct SolveDiagnosticsOptions {
  // A camera with more than this fraction of its corners dropped as outliers gets a warning.
  // 0.03: with 5-sigma rejection Gaussian detector noise drops ~4e-6 of the corners, and the
  // grazing-angle biases of issue 4 ~1 %; more says the model, the detector or the board is off.
  double dropped_fraction = 0.03;
  // The dropped corners cluster in one image, tag, corner kind (0..3) or imager region (3 x 3)
  // when at least min_cluster of them and this share of them fall there, and the share is at
  // least twice that group's share of all corners.
  double cluster_share = 0.5;
  int min_cluster = 5;
  // Views with fewer corners than this (but some) are named: their board pose is poorly fixed.
  int min_view_corners = 16;
  // The imager is divided into coverage_cells x coverage_cells cells; a camera whose corners
  // touch fewer than min_coverage of them gets a warning (the lens model is extrapolated there).
  int coverage_cells = 10;
  double min_coverage = 0.4;
};

// The warnings for a finished solve of `views` (SolveRig's input) on `board`. Uses the result's
// cameras (imager size, name), stats, dropped corners, the corners kept as the model's
// systematic misfit (RigSolveResult::systematic) and tag_spacing_fit.
std::vector<std::string> DiagnoseSolve(const Board& board, const std::vector<RigView>& views,
                                       const RigSolveResult& result,
                                       const SolveDiagnosticsOptions& options = {});

}  // namespace tomofluid::calib
