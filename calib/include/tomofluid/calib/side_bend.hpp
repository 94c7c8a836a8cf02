// How much a solved lens bends the straight sides of the board's tags in each camera's images,
// and from that whether the corner refinement should fit the sides as parabolas
// (DetectOptions::curved_sides). `tomofluid calib solve --sides auto` (the default) measures it
// after a first solve and re-detects the cameras whose lens bends the sides (docs/calibration.md,
// "Curved sides").
#pragma once

#include <string>
#include <vector>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib {

// A tag side's bend in the image: the distance of the projected midpoint of the side from the
// chord through its projected ends. A pinhole projects a straight side to a straight segment,
// so this is the lens distortion's share alone (and 0 for an orthographic camera without
// radial terms).
struct SideBend {
  double rms_px = 0;   // RMS over every side of every fully seen tag in the camera's views
  double max_px = 0;
  long sides = 0;      // how many sides were measured (0: no fully seen tag in any view)
};

// The bend of each camera's tag sides (RigCameraSpec order) under the solved rig and board
// poses of `result`, over the tags each camera saw fully in `views`. Boards without tags
// (chessboards) give sides = 0.
std::vector<SideBend> MeasureSideBend(const Board& board, const RigSolveResult& result,
                                      const std::vector<RigView>& views);

// The bend above which curved sides pay: below it the parabola's extra corner noise costs more
// than the bias it removes. Measured on the rendered tank rig (bench_calib_compare,
// docs/BENCHMARKS.md "Tag sides chosen by the lens"): at its bend of 0.010-0.011 px RMS
// straight sides leave a volume RMS of 0.0075 px, curved ones 0.0017 px; without distortion
// straight 0.0005 px, curved 0.0029 px. With the straight fit's bias in proportion to the bend
// (0.71 px of volume RMS per px of bend) the two meet between 0.0023 and 0.0040 px of bend,
// depending on which of the two curved figures is the parabola's noise: 0.003 lies between.
inline constexpr double kCurvedSidesMinBendPx = 0.003;

// Whether a camera whose sides bend by `bend` should get curved sides, and one line saying why
// ("sides curved: the lens bends them by 0.0100 px RMS (0.0526 max) over 2404 sides, above
// 0.003 px").
bool CurvedSidesPay(const SideBend& bend, std::string* reason);

}  // namespace tomofluid::calib
