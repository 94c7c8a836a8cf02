// Algebraic reconstruction on a Projector: SART (ordered by view), SIRT (all views at once,
// the plain baseline), and the two TV-regularised solvers; Solve() picks one by SolverMethod.
//
//   SART, for each view v in turn:
//     x <- P( x + relaxation * (A_v^T W_v (b_v - A_v x)) / (A_v^T 1) ),  W_v = 1 / (A_v 1)
//   SIRT: the same update with all views summed in one step.
//   MART (multiplicative ART, the classic of tomographic PIV), for each view v in turn:
//     x <- x * exp( relaxation * (A_v^T log(b_v / A_v x)) / (A_v^T 1) )
//   from a uniform start inside the free voxels; on consistent views its limit is the volume of
//   least cross-entropy to that start (with two views of a plane, the product of their profiles).
// P clamps to x >= 0 (optional) and to the free voxels (the visual hull, when given); the row
// and column sums are those of A restricted to the free voxels, so fixed voxels stay zero and
// do not distort the normalisation.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

// The reconstruction methods (config key solver.method). The names are spelt out only where
// YAML is read and written (SolverMethodName, ParseSolverMethod).
enum class SolverMethod {
  kSart,            // "sart": SART, ordered by view (SolveSart)
  kSirt,            // "sirt": simultaneous; slower to converge, the plain baseline (SolveSirt)
  kPsartTv,         // "psart_tv": SART with total-variation regularisation (SolvePsartTv)
  kSplitBregmanTv,  // "split_bregman_tv": Goldstein and Osher's split Bregman for the same
                    // energy, the Getreuer baseline (SolveSplitBregmanTv)
  kMart,            // "mart": multiplicative ART, ordered by view (SolveMart)
};
const char* SolverMethodName(SolverMethod method);
// "sart", "sirt", "psart_tv", "split_bregman_tv" or "mart"; nullopt for anything else.
std::optional<SolverMethod> ParseSolverMethod(const std::string& name);

// What the sweep loop of every method shares.
struct SweepOptions {
  // Upper bound on sweeps over all views (split Bregman: Bregman iterations).
  int iterations = 40;
  // Stop when ||x_k - x_{k-1}|| / ||x_k|| falls below this (0 disables the test).
  double min_relative_change = 1e-4;
  // Keep densities >= 0 (density cannot be negative): SART clamps after every view update,
  // split Bregman splits the constraint off.
  bool nonnegative = true;
  // Per projector view, the weight of its term in the fit (multiplies its update; a novel view's
  // confidence omega_j). Empty: every view 1. Otherwise one finite value >= 0 per view. The
  // mean column sum c that the TV and anchor weights are fractions of counts each view's rays at
  // its weight (a view of weight 0 changes nothing). When the largest exceeds 1, all are
  // divided by it, and the TV and anchor weights with them (the same minimiser; steps above the
  // relaxation's would diverge).
  std::vector<double> view_weights;
  // Per projector view, a weight per pixel of its image (CV_32F, the view's size, values in
  // [0, 1]): the data term's weighted least squares, 1 / each pixel's noise variance scaled so
  // the best-measured pixel has 1 (InputConverter, input.hpp). 0 leaves the pixel out of the fit
  // altogether (a bad pixel): out of the row and column sums too. Empty, or an empty Mat for a
  // view (novel views): every pixel 1. Multiplies the view weight.
  std::vector<cv::Mat> pixel_weights;
  // Empty if valid, else e.g. "SartOptions::iterations = 0, expected in [1, 100000]", the field
  // named after `owner`.
  std::string Check(const char* owner) const;
};

// SART (SolveSart) and SIRT (SolveSirt, the same options); MART (SolveMart) takes SART's.
struct SartOptions : SweepOptions {
  // Relaxation in (0, 2); below 1 trades speed for stability on noisy, sparse views.
  double relaxation = 0.5;
  // When the projector is plane-separable (Projector::plane_separable), run each sweep plane
  // by plane, every plane through all views while it sits in cache, instead of one pass over
  // the whole volume per view. The same arithmetic in the same order per voxel: results agree
  // to float rounding. false forces the whole-volume passes (for comparisons).
  bool plane_by_plane = true;
  std::string Check() const;
};
// Not derived from SartOptions, so that SIRT's options cannot be passed to SolveSart.
struct SirtOptions : SweepOptions {
  double relaxation = 0.5;      // as SartOptions::relaxation
  bool plane_by_plane = true;   // as SartOptions::plane_by_plane
  std::string Check() const;
};

// PSART-TV (SolvePsartTv; EvaluateTvEnergy).
struct PsartTvOptions : SweepOptions {
  // The relaxation of its SART sweeps, in (0, 2).
  double relaxation = 0.5;
  // alpha of alpha * TV(x), as a fraction of the data's density scale (the largest mean density
  // along a ray, max b / (A 1)) times the mean column sum (TvEnergy), so one value suits any
  // units. Measured on a ball + box from 3 noisy views with the hull
  // (tests/recon/test_projector.cpp): 0.005 gave PSART-TV +2.5 dB over SART after 40 sweeps
  // (29.12 against 26.58 dB; 0.002 gave split Bregman 29.73); the smooth simulated plume gains
  // less.
  double tv_weight = 0.005;
  // Softens the SART row weights to 1 / (A 1 + gamma), gamma this fraction of the mean ray
  // length through the free voxels: short (grazing) rays then pull less. 0: SART's.
  double tv_softness = 0.0;
  std::string Check() const;
};

// Split-Bregman TV (SolveSplitBregmanTv): iterations counts Bregman iterations.
struct SplitBregmanTvOptions : SweepOptions {
  // As PsartTvOptions::tv_weight (the same energy, with gamma = 0).
  double tv_weight = 0.005;
  // The splitting penalty lambda as a multiple of the mean column sum (the scale of A^T W A),
  // and the conjugate-gradient steps on the x-subproblem per Bregman iteration. The iteration
  // converges to the energy's minimiser for any penalty and any number of CG steps (3 and 20
  // end within 0.1 % of each other); the penalty sets how fast. Measured after 30 iterations at
  // tv_weight 0.002: on the noisy ball + box of the tests, penalty 0.01 gave 29.73 dB against
  // 29.56 at 0.1 and 26.50 at 0.003; on frame 0 of the simulated plume 29.41 against 29.34 at
  // 0.1 and 29.39 at 0.003.
  double bregman_penalty = 0.01;
  int bregman_cg_iterations = 3;
  std::string Check() const;
};

// A config's solver section (config key `solver`): the method, and the values of every
// method's options. One set of values serves all methods (a key the method does not use keeps
// its value, so that changing solver.method alone keeps e.g. tv_weight); the methods' option
// structs are cut from it (Sart(), PsartTv(), ...) and Solve() dispatches on the method.
struct SolverOptions {
  SolverMethod method = SolverMethod::kSart;
  int iterations = 40;
  // `iterations: auto` (TV methods): the pipeline chooses the iteration count in [1, iterations]
  // from the data with the TV weight (weight_choice.hpp, early stopping by held-back pixels);
  // iterations is then the bound, and the fallback where no choice can be made.
  bool iterations_auto = false;
  double relaxation = 0.5;
  double min_relative_change = 1e-4;
  bool nonnegative = true;
  bool plane_by_plane = true;
  double tv_weight = 0.005;
  // `tv_weight: auto`: the pipeline chooses tv_weight from the data (weight_choice.hpp) before
  // the solves; tv_weight is then the fallback, kept where no choice can be made.
  bool tv_weight_auto = false;
  // On a rig of two cameras the pipeline sets tv_weight to this (0: tv_weight as it is), and with
  // tv_weight auto it is the fallback. The fewer the views, the more of the volume the prior must
  // fill (docs/reconstruction.md, "Two views: a weight of their own"; best: 0.008).
  double tv_weight_two_views = 0.0;
  double tv_softness = 0.0;
  double bregman_penalty = 0.01;
  int bregman_cg_iterations = 3;
  std::vector<double> view_weights;  // SweepOptions::view_weights; set by code, not by YAML
  std::vector<cv::Mat> pixel_weights;  // SweepOptions::pixel_weights; set by code (the input)

  SartOptions Sart() const;
  SirtOptions Sirt() const;
  PsartTvOptions PsartTv() const;
  SplitBregmanTvOptions SplitBregmanTv() const;
  // Every method's Check(): the values must suit any method they may be switched to.
  std::string Check() const;
};

// The terms of the energy that PSART-TV minimises (EvaluateTvEnergy below).
struct TvEnergy {
  double data = 0.0, tv = 0.0, anchors = 0.0;
  // EvaluateTvEnergy only: the data term per projector view (they sum to data), and the weight
  // in the energy of an L1 and of an L2 anchor of weight 1 (d c and c, times the view weights'
  // scale; alpha is tv_weight * l1_unit).
  std::vector<double> data_per_view;
  double l1_unit = 0.0, l2_unit = 0.0;
  double Total() const { return data + tv + anchors; }
};

struct SolveReport {
  std::vector<double> residual;         // per sweep: ||b - A x|| / ||b|| over all views
  std::vector<double> relative_change;  // per sweep
  std::vector<double> total_variation;  // per sweep, psart_tv only: sum |grad x| (voxel units)
  TvEnergy energy;                      // psart_tv only: of the result (EvaluateTvEnergy)
  int iterations = 0;
  std::string stop_reason;  // "iterations", "relative_change" or "zero_data"
  double solve_s = 0.0;  // wall time
  bool plane_by_plane = false;  // whether the sweeps ran plane by plane
};

// Called after each sweep with (sweep index from 0, sweeps at most); for progress lines.
using SweepCallback = std::function<void(int, int)>;
// Called by the TV solvers after each iteration with (iteration index from 0, the iterate on
// the projector's grid, as the solve would return it if it stopped there): weight_choice scores
// its held-back pixels there, one solve giving every iteration count.
using IterateCallback = std::function<void(int, const Volume&)>;

// images[v]: the measured image of projector view v (CV_32F, projector size, finite).
// free_mask: per voxel (grid order), nonzero where the density may be nonzero; nullptr = all.
// initial: the starting volume, nullptr = zeros.
Volume SolveSart(const Projector& projector, const std::vector<cv::Mat>& images,
                 const SartOptions& options, const std::vector<uint8_t>* free_mask,
                 SolveReport* report, const Volume* initial = nullptr,
                 const SweepCallback& on_sweep = {});
Volume SolveSirt(const Projector& projector, const std::vector<cv::Mat>& images,
                 const SirtOptions& options, const std::vector<uint8_t>* free_mask,
                 SolveReport* report, const Volume* initial = nullptr,
                 const SweepCallback& on_sweep = {});
// MART (above): options as SART's, nonnegative moot (a product of positive factors stays
// positive). initial: the start, floored at a thousandth of the uniform start's density inside
// the free voxels (a zero would stay zero); nullptr = that uniform start, the density whose
// projections have the views' positive total. Rays whose b or A x are at or below a millionth
// of the largest b count at that floor, so an empty ray drives its voxels toward 0 without a
// log of 0; views with no positive pixel give zero. Noise-free views: noisy optical depth is
// negative where the noise outweighs the fluid, and MART fits that noise as it fits the data.
Volume SolveMart(const Projector& projector, const std::vector<cv::Mat>& images,
                 const SartOptions& options, const std::vector<uint8_t>* free_mask,
                 SolveReport* report, const Volume* initial = nullptr,
                 const SweepCallback& on_sweep = {});
// The method options.method names, with its options cut from `options`; arguments as above.
// on_iterate reaches the TV methods (SolvePsartTv, SolveSplitBregmanTv, below); SART and SIRT
// do not call it.
Volume Solve(const Projector& projector, const std::vector<cv::Mat>& images,
             const SolverOptions& options, const std::vector<uint8_t>* free_mask,
             SolveReport* report, const Volume* initial = nullptr,
             const SweepCallback& on_sweep = {}, const IterateCallback& on_iterate = {});

// A pull of the density toward a fixed target volume: the x-problem's temporal terms with the
// neighbouring frames held fixed (temporal.hpp). In the energy (EvaluateTvEnergy) an L1 anchor is
// weight * d * c * |x - target|_1 and an L2 anchor weight * c * |x - target|^2, with d the data's
// density scale and c the mean column sum: the weight is a fraction, as tv_weight is.
struct AnchorTerm {
  const Volume* target = nullptr;  // on the projector's grid, finite
  double weight = 0.0;             // > 0
  bool l1 = true;
};

// The energy of the x-problem's spatial part (paper 3.1.6) that PSART-TV minimises,
//   E(x) = 1/2 sum_v |b_v - A_v x|^2_(M_v) + alpha TV(x) + anchors,  x >= 0, x = 0 off the free
// voxels, with M_v = w_v / (A_v 1 + gamma) per ray (the SART row weights, w_v the view weight,
// gamma = tv_softness * the mean ray length through the free voxels), alpha = tv_weight * d * c
// (d the density scale max b / (A 1) and c the mean column sum over the free voxels, each view's
// rays counted at w_v, none of a view of weight 0) and TV(x) the
// sum over voxels of |grad x| (isotropic, forward differences, Neumann boundary). Split-Bregman
// TV minimises the same energy with gamma = 0 and no anchors.
TvEnergy EvaluateTvEnergy(const Projector& projector, const std::vector<cv::Mat>& images,
                          const PsartTvOptions& options, const std::vector<uint8_t>* free_mask,
                          const Volume& x, const std::vector<AnchorTerm>& anchors = {});

// Total-variation regularised reconstruction: TvEnergy minimised by Chambolle-Pock with the
// regularisers in the dual (p for the TV, |p| <= alpha per voxel; one dual per anchor) and the
// data term by proximal SART (PSART): per iteration, z = x - S K^T y (K = [grad; I; ...; I]),
// then one SART sweep from z, for each view e = b - A x, x += S_v A_v^T M_v e and the clamp
// (the data term's gradient step, view by view), then x_bar = 2 x_new - x. S_v is SART's
// relaxation / (column sum of view v) and S the mean of the S_v over the views: the priors step
// in the metric the data steps in (a Euclidean prior step weighs them by each voxel's column sum
// and minimises no energy). The dual steps keep max(S) * (sigma_TV * 12 + sum sigma_k) <= 1 with
// half the budget to the TV and half shared by the anchors (primal_dual.hpp). Per sweep the
// report logs the residual |b - A x| / |b|, the relative change and TV(x). Solve() dispatches
// here for SolverMethod::kPsartTv. tv_weight 0 with anchors given solves data + anchors alone; with
// neither it is SART.
Volume SolvePsartTv(const Projector& projector, const std::vector<cv::Mat>& images,
                    const PsartTvOptions& options, const std::vector<uint8_t>* free_mask,
                    SolveReport* report, const Volume* initial = nullptr,
                    const SweepCallback& on_sweep = {},
                    const std::vector<AnchorTerm>& anchors = {},
                    const IterateCallback& on_iterate = {});

// TV-regularised reconstruction by split Bregman (Goldstein and Osher 2009; Getreuer's
// formulation), the paper's "Getreuer" baseline:
//   min_x  1/2 sum_v |b_v - A_v x|^2_W + alpha c TV(x),  W = 1 / (A_v 1), c = mean column sum,
// with d = grad x split off, and w = x >= 0 when `nonnegative`: per Bregman iteration,
// `bregman_cg_iterations` conjugate-gradient steps on
//   (A^T W A + lambda grad^T grad + mu I) x = A^T W b + lambda grad^T (d - e) + mu (w - f)
// restricted to the free voxels (warm-started), then w = max(x + f, 0), f += x - w,
// d = shrink(grad x + e, alpha c / lambda) (isotropic), e += grad x - d; the result is w.
// lambda = mu = bregman_penalty * c; alpha as in psart_tv. It converges to the minimiser for
// any penalty and number of CG steps (tests/recon/test_primal_dual.cpp).
Volume SolveSplitBregmanTv(const Projector& projector, const std::vector<cv::Mat>& images,
                           const SplitBregmanTvOptions& options,
                           const std::vector<uint8_t>* free_mask,
                           SolveReport* report, const Volume* initial = nullptr,
                           const SweepCallback& on_sweep = {},
                           const IterateCallback& on_iterate = {});

}  // namespace tomofluid::recon
