// Figures of a solve that the real-photograph tests compare between two detectors' corners
// (chessboard_photos_test.cpp, real_photos_test.cpp).
#pragma once

#include <cmath>
#include <map>
#include <string>
#include <utility>

#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib::test {

// Each image's RMS residual norm over the corners the solve kept.
inline std::map<std::string, double> ImageRms(const RigSolveResult& solve) {
  std::map<std::string, std::pair<double, int>> sums;
  for (const CornerResidual& r : solve.residuals) {
    auto& [sum2, n] = sums[r.image];
    sum2 += r.dx_px * r.dx_px + r.dy_px * r.dy_px;
    ++n;
  }
  std::map<std::string, double> rms;
  for (const auto& [image, s] : sums) rms[image] = std::sqrt(s.first / s.second);
  return rms;
}

}  // namespace tomofluid::calib::test
