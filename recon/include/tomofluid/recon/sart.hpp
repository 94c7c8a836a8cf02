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
  // "sart" (ordered by view), "sirt" (simultaneous; slower to converge, the plain baseline) or
  // "psart_tv" (SART with total-variation regularisation, SolvePsartTv) or "split_bregman_tv"
  // (Goldstein and Osher's split Bregman for the same energy, the Getreuer baseline,
  // SolveSplitBregmanTv).
  std::string method = "sart";
  // psart_tv and split_bregman_tv. tv_weight: alpha of alpha * TV(x), as a fraction of the data's density
  // scale (the largest mean density along a ray, max b / (A 1)), so one value suits any units.
  // Measured on a ball + box from 3 noisy views with the hull: 0.003-0.01 gave +2.2 dB over
  // SART (tests/recon/test_projector.cpp, PsartTv); the smooth simulated plume gains less.
  double tv_weight = 0.005;
  // psart_tv only. How softly each sweep fits the data, as a fraction of the mean ray length
  // through the free voxels (gamma below): 0 is plain SART's exact fit, larger trusts the
  // regularised point more (noisy data). Measured: 0.05 and 0.5 lowered the volume PSNR by 0.7
  // and 5 dB after 40 sweeps on the test above (the data fit lags), hence 0 by default.
  double tv_softness = 0.0;
  // split_bregman_tv only: the splitting penalty lambda as a multiple of the mean column sum
  // (the scale of A^T W A), and the conjugate-gradient steps on the x-subproblem per Bregman
  // iteration (iterations counts Bregman iterations). Measured on the noisy ball + box of the
  // tests (tests/recon/test_projector.cpp): penalty 0.1 with 2-3 CG steps and tv_weight 0.002
  // gave +2.7 dB over SART; more CG steps fit the noise (10 steps: -6 dB), and a penalty of 10
  // lagged behind after 30 iterations.
  double bregman_penalty = 0.1;
  int bregman_cg_iterations = 3;
  // When the projector is plane-separable (Projector::plane_separable), run each sweep plane
  // by plane, every plane through all views while it sits in cache, instead of one pass over
  // the whole volume per view. The same arithmetic in the same order per voxel: results agree
  // to float rounding. false forces the whole-volume passes (for comparisons).
  bool plane_by_plane = true;
  // Per projector view, the weight of its term in the fit (multiplies its update; a novel view's
  // confidence omega_j). Empty: every view 1. Otherwise one finite value >= 0 per view.
  std::vector<double> view_weights;
  std::string Check() const;
};

struct SolveReport {
  std::vector<double> residual;         // per sweep: ||b - A x|| / ||b|| over all views
  std::vector<double> relative_change;  // per sweep
  std::vector<double> total_variation;  // per sweep, psart_tv only: sum |grad x| (voxel units)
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

// A pull of the density toward a fixed target volume: the x-problem's temporal terms with the
// neighbouring frames held fixed (temporal.hpp). L1: weight * |x - target|_1, the weight a
// fraction of the data's density scale as tv_weight is; L2: weight * |x - target|^2, the weight
// dimensionless (weight 1 pulls as hard as the unit-weight data term of one voxel's column).
struct AnchorTerm {
  const Volume* target = nullptr;  // on the projector's grid, finite
  double weight = 0.0;             // > 0
  bool l1 = true;
};

// Total-variation regularised reconstruction: the x-problem's spatial part (paper 3.1.6),
//   min_x  data(x) + alpha * TV(x)   subject to x >= 0 and x = 0 outside the free voxels,
// TV(x) = sum over voxels of |grad x| (isotropic, forward differences, Neumann boundary).
// Chambolle-Pock on the TV term (dual p, |p| <= alpha per voxel, sigma * tau * 12 <= 1) whose
// primal step, the prox of the data term, is one proximal SART (PSART) sweep started at
// z = x + tau div p over the stacked system [A, gamma I] (x, r) = b with a per-ray accumulator
// r kept across iterations: for each view, e = b - A x - gamma r, t = e / (A 1 + gamma),
// x += relaxation D^-1 A^T t (D the column sums), r += relaxation t, then the clamp. A sweep to
// convergence from (z, r = 0) is the prox  argmin_x |x - z|_D^2 + |A x - b|^2 / gamma.
// gamma = tv_softness * (mean of A 1 over the rays that meet free voxels). Then
// x_bar = 2 x_new - x. Per sweep the report logs the residual |b - A x| / |b|, the relative
// change and TV(x). SolveSart dispatches here for method "psart_tv".
// anchors: further terms of the energy, each with its own dual in the same Chambolle-Pock
// iteration (K = I; the dual steps are split so that sigma_TV * 12 + sum sigma_k <= 1 with
// tau = 1: half the budget to the TV dual, half shared by the anchors). tv_weight 0 with
// anchors given solves data + anchors alone.
Volume SolvePsartTv(const Projector& projector, const std::vector<cv::Mat>& images,
                    const SartOptions& options, const std::vector<uint8_t>* free_mask,
                    SolveReport* report, const Volume* initial = nullptr,
                    const SweepCallback& on_sweep = {},
                    const std::vector<AnchorTerm>& anchors = {});

// TV-regularised reconstruction by split Bregman (Goldstein and Osher 2009; Getreuer's
// formulation), the paper's "Getreuer" baseline:
//   min_x  1/2 sum_v |b_v - A_v x|^2_W + alpha c TV(x),  W = 1 / (A_v 1), c = mean column sum,
// with d = grad x split off: per Bregman iteration, `bregman_cg_iterations` conjugate-gradient
// steps on (A^T W A + lambda grad^T grad) x = A^T W b + lambda grad^T (d - e) restricted to the
// free voxels (warm-started), then x >= 0 (clamp), d = shrink(grad x + e, alpha c / lambda)
// (isotropic), e += grad x - d. lambda = bregman_penalty * c; alpha as in psart_tv.
Volume SolveSplitBregmanTv(const Projector& projector, const std::vector<cv::Mat>& images,
                           const SartOptions& options, const std::vector<uint8_t>* free_mask,
                           SolveReport* report, const Volume* initial = nullptr,
                           const SweepCallback& on_sweep = {});

}  // namespace tomofluid::recon
