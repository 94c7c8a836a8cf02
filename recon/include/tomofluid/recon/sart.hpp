// Algebraic reconstruction on a Projector: SART (ordered by view) and SIRT (all views at once,
// the plain baseline).
//
//   SART, for each view v in turn:
//     x <- P( x + relaxation * (A_v^T W_v (b_v - A_v x)) / (A_v^T 1) ),  W_v = 1 / (A_v 1)
//   SIRT: the same update with all views summed in one step.
// P clamps to x >= 0 (optional) and to the free voxels (the visual hull, when given); the row
// and column sums are those of A restricted to the free voxels, so fixed voxels stay zero and
// do not distort the normalisation.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

struct SartOptions {
  // Upper bound on sweeps over all views.
  int iterations = 40;
  // Relaxation in (0, 2); below 1 trades speed for stability on noisy, sparse views.
  double relaxation = 0.5;
  // Stop when ||x_k - x_{k-1}|| / ||x_k|| falls below this (0 disables the test).
  double min_relative_change = 1e-4;
  // Clamp densities to >= 0 after every view update (density cannot be negative).
  bool nonnegative = true;
  // "sart" (ordered by view) or "sirt" (simultaneous; slower to converge, the plain baseline).
  std::string method = "sart";
  // When the projector is plane-separable (Projector::plane_separable), run each sweep plane
  // by plane, every plane through all views while it sits in cache, instead of one pass over
  // the whole volume per view. The same arithmetic in the same order per voxel: results agree
  // to float rounding. false forces the whole-volume passes (for comparisons).
  bool plane_by_plane = true;
  std::string Check() const;
};

struct SolveReport {
  std::vector<double> residual;         // per sweep: ||b - A x|| / ||b|| over all views
  std::vector<double> relative_change;  // per sweep
  int iterations = 0;
  std::string stop_reason;  // "iterations", "relative_change" or "zero_data"
  double seconds = 0.0;
  bool plane_by_plane = false;  // whether the sweeps ran plane by plane
};

// Called after each sweep with (sweep index from 0, sweeps at most); for progress lines.
using SweepCallback = std::function<void(int, int)>;

// images[v]: the measured image of projector view v (CV_32F, projector size, finite).
// free_mask: per voxel (grid order), nonzero where the density may be nonzero; nullptr = all.
// initial: the starting volume, nullptr = zeros.
Volume SolveSart(const Projector& projector, const std::vector<cv::Mat>& images,
                 const SartOptions& options, const std::vector<uint8_t>* free_mask,
                 SolveReport* report, const Volume* initial = nullptr,
                 const SweepCallback& on_sweep = {});

}  // namespace tomofluid::recon
