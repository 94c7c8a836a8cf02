// The calibration report's plots: PNG images drawn with OpenCV (no Python in the product path),
// written by SaveRigSolve(..., plots = true) and `tomofluid calib solve` beside
// calib-report.yaml. Per camera NAME:
//   NAME-residuals.png           every kept corner's residual (projected - observed) as an arrow
//                                at its observed pixel over the imager, scaled up so that the
//                                99th percentile residual is 30 plot pixels long, coloured from
//                                blue (0) to red (>= 3 RMS); dropped outliers as red crosses.
//   NAME-residual-histogram.png  the histogram of the kept residual coordinates (dx and dy) over
//                                +-4 RMS with the Gaussian of that RMS over it: detector noise
//                                looks Gaussian, a model that misses structure does not.
//   NAME-coverage.png            where the board's corners were seen over the imager (all corners,
//                                kept and dropped, coloured by board pose, each view's outline),
//                                with the cells of a 16 x 16 grid that hold no corner shaded: the
//                                lens model is extrapolated there.
// The imager plots are the imager scaled to 1000 pixels on its longer side inside a 40-pixel
// frame: (round(s w) + 80) x (round(s h) + 80), s = 1000 / max(w, h). The histogram is
// kHistogramPlotWidth x kHistogramPlotHeight.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib {

inline constexpr int kHistogramPlotWidth = 800;
inline constexpr int kHistogramPlotHeight = 500;
// Cells per imager side of the coverage grid.
inline constexpr int kCoverageGrid = 16;

// The plot images of one camera (index into result.rig.cameras), BGR, 8 bit.
cv::Mat PlotResiduals(const RigSolveResult& result, int camera);
cv::Mat PlotResidualHistogram(const RigSolveResult& result, int camera);
cv::Mat PlotCoverage(const RigSolveResult& result, int camera);

// The fraction of the kCoverageGrid x kCoverageGrid imager cells that hold at least one observed
// corner (kept or dropped) of `camera`.
double CoverageFraction(const RigSolveResult& result, int camera);

// Writes the three plots of every camera into `out_dir` (which must exist); returns their paths,
// camera by camera. Throws std::runtime_error naming the file that could not be written.
std::vector<std::string> WriteSolvePlots(const RigSolveResult& result, const std::string& out_dir);

}  // namespace tomofluid::calib
