// Figures of a solve that the real-photograph tests compare between two detectors' corners
// (chessboard_photos_test.cpp, real_photos_test.cpp).
#pragma once

#include <cmath>
#include <map>
#include <string>
#include <utility>

#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib::test {

// The solve through which two detectors' corners are compared: every corner kept, and one fixed
// loss for both (Huber at 1 px: least squares but for a few corners beyond 1 px), so that the
// RMS per image compares the corners. The default solve's loss follows each camera's residual
// spread (RigSolveOptions::loss_scale_sigmas), so it would weigh the two detectors' corners
// each by their own spread, and an image's RMS would no longer be what the fit minimised.
inline RigSolveOptions KeepEveryCornerAtOneLoss() {
  RigSolveOptions options;
  options.outlier_k = 0;
  options.loss = RobustLoss::kHuber;
  options.loss_scale_px = 1.0;
  options.loss_scale_sigmas = 0;
  return options;
}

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
