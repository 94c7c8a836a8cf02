// The 4-D reconstruction of a frame sequence: the alternating x/u optimisation of the paper's
// Algorithm 1 (sections 3.1.5-3.1.6), and Zang et al.'s warp-and-project baseline.
//
// Both start from per-frame reconstructions (Algorithm 1, lines 1-5: SART or PSART-TV inside
// each frame's visual hull, done by the caller) and then repeat, until the volumes stop changing
// or outer_iterations is reached:
//   u-step: u_t = ComputeVolumeFlow(x_t, x_t+1) for every pair (volume_flow.hpp: TV-L1 flow,
//           gamma |grad u|_1 + delta |x_t+1(p + u) - x_t(p)|_1 + zeta (div u)^2, coarse to fine).
//   x-step, method "tomofluid", every frame from the previous iterate (Jacobi order; or frame
//     t - 1 as just updated, Gauss-Seidel, see TemporalOptions::order):
//     min_x  data_t(x) + alpha TV(x) + delta (|x - W(x_t+1, u_t)|_1 + |x - W(x_t-1, -u_t-1)|_1)
//            + beta (|x - x_t-1|^2 + |x - x_t+1|^2)      subject to the hull and x >= 0,
//     by `sweeps` iterations of PSART inside Chambolle-Pock (SolvePsartTv with anchor terms),
//     started, as warp-and-project is, from the blend below.
//     W(y, u)(p) = y(p + u(p)) samples y trilinearly: the density-consistency term
//     |x_t+1(p + u_t(p)) - x_t(p)| of eq. 9 without its linearisation, and its backward half
//     x_t(p + u_t-1) ~ x_t-1(p) approximated semi-Lagrangian as x_t(p) ~ x_t-1(p - u_t-1(p)),
//     so every temporal term is a pull toward a fixed target (the neighbours are held fixed).
//   x-step, method "warp_and_project" (the Zang et al. baseline as the issue defines it: SART
//     plus temporal warping with the estimated flow): x_t <- (1 - blend) x_t + blend * the mean
//     of the neighbours warped into frame t, then `sweeps` SART sweeps on frame t's own views.
// Per outer iteration the report logs the terms of the energy, so the loop can be judged, and
// the joint energy of eq. 11 that both steps are meant to lower (JointEnergy below).
//
// Thread safety: pure function over its arguments; OpenMP inside the solvers.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/sart.hpp"
#include "tomofluid/recon/volume.hpp"
#include "tomofluid/recon/volume_flow.hpp"

namespace tomofluid::recon {

// The 4-D solve's x-step (config key temporal.method; the names only at the YAML boundary).
enum class TemporalMethod {
  kTomofluid,       // "tomofluid": PSART-TV with the temporal anchors
  kWarpAndProject,  // "warp_and_project": the config's own solver from the warped start
};
const char* TemporalMethodName(TemporalMethod method);
// "tomofluid" or "warp_and_project"; nullopt for anything else.
std::optional<TemporalMethod> ParseTemporalMethod(const std::string& name);

struct TemporalOptions {
  bool enabled = false;
  TemporalMethod method = TemporalMethod::kTomofluid;
  int outer_iterations = 2;          // u-step + x-step rounds at most (0: none; see frame_average)
  // temporal.outer_iterations auto: the rounds (0: none) chosen on held-back pixels
  // (ChooseTemporalRounds, weight_choice.hpp) before the run; outer_iterations is then replaced.
  bool outer_iterations_auto = false;
  int sweeps = 10;                   // x-step iterations (PSART or SART sweeps) per frame
  // temporal.sweeps auto: the sweeps per round chosen with the rounds on held-back pixels from
  // WeightChoiceOptions::sweeps_candidates (ChooseTemporalRounds); sweeps is then replaced.
  // Photon-starved views favour few: each round's sweeps fit the noise again.
  bool sweeps_auto = false;
  // delta: weight of the L1 density consistency, as a fraction of the data's density scale times
  // the mean column sum (as PsartTvOptions::tv_weight; AnchorTerm); 0 switches the term off. Its
  // effect changes sign with the data: on the turning cloud of tests/recon/test_temporal.cpp 0.02
  // / 0.005 / 0.001 / 0 gave 30.69 / 31.51 / 32.11 / 32.29 dB (SART 30.83), while on the plume at
  // 300 photo-electrons balanced with 0.001 gains 0.46 / 0.33 dB Avg. Proj. / Avg. Vol. over 0.
  // It can be chosen (consistency_weight_auto); the presets keep 0.001, which was nowhere more
  // than 0.01 dB below the term off on the benchmark family (docs/reconstruction.md).
  double consistency_weight = 0.001;
  // temporal.consistency_weight auto: chosen with the rounds on held-back pixels
  // (ChooseTemporalRounds) from 0 (off, the reference) and
  // WeightChoiceOptions::consistency_candidates; a weight above 0 is kept only where it beats
  // the term switched off by more than the standard error. consistency_weight is then replaced.
  bool consistency_weight_auto = false;
  // beta: weight of the plain temporal smoothness |x_t - x_t+-1|^2 (no motion compensation:
  // it blurs moving fluid, so 0 by default); 0 switches the term off.
  double smoothness_weight = 0.0;
  // How much of the warped neighbours' mean replaces x_t before its x-step (both methods).
  double warp_blend = 0.5;
  // The u-step's flow solved down to this pyramid level only and upsampled to the grid
  // (VolumeFlowOptions::finest_level; 0: the full grid). The written velocity (the flows
  // returned after the rounds) is always solved on the full grid.
  int flow_level = 0;
  // Which iterate of the previous frame the x-step of frame t warps (targets and start):
  // "jacobi", the previous round's (every frame from the same iterate), or "gauss_seidel",
  // frame t - 1 as just updated in this round (the next frame is always the previous round's).
  // On the turning cloud (tools/bench/bench_consistency_prior) Gauss-Seidel gained 0.2 dB at
  // 3 and at 10 rounds, at no cost.
  std::string order = "jacobi";
  // Stop when sqrt(sum_t |x_t - x_t'|^2 / sum_t |x_t|^2) between outer iterations falls below.
  double min_relative_change = 1e-3;
  // Long recordings: the 4-D solve runs over windows of window_frames consecutive frames, each
  // solved together with halo_frames more on either side that are solved but not kept. The
  // temporal terms couple neighbouring frames only, and in Jacobi order a frame's round-k
  // iterate depends on frames at most k away, so a halo of outer_iterations + 1 frames gives
  // the interior frames (and the flow from the last one to the next frame) exactly as the
  // whole-sequence solve has them when every round runs; Gauss-Seidel order and an early stop
  // on min_relative_change (decided per window) make the seams approximate. Memory then holds
  // window_frames + 2 halo_frames frames, whatever the recording's length.
  // window_frames 0: the whole sequence when its memory estimate fits the budget
  // (memory_budget_mb), else the most frames that fit. halo_frames -1: outer_iterations + 1.
  int window_frames = 0;
  int halo_frames = -1;
  // Evaluate the joint energy (JointEnergy) after the first solves and after each half-step,
  // for report.yaml. It leaves the volumes as they are and costs a tenth of the 4-D solve, a
  // quarter with the u-step on the grid halved (flow_level 1: 2.2 of 8.3 s on 10 frames of the
  // Table-1 plume, 2-core Zen 1), for a forward and a back projection of each view per frame
  // more per round; false skips it.
  bool joint_energy = true;
  // After the rounds, each frame's volume is averaged with its neighbours' (AverageNeighbours):
  // x_t <- (x_t + w x_t-1 + w x_t+1) / (1 + 2 w), w = frame_average (one neighbour at the ends).
  // It takes the independent part of each frame's noise down where the fluid moves slowly
  // against the voxel (300 photo-electrons: +0.29 / +0.26 dB at w 0.5) and blurs it elsewhere
  // (noise-free: -0.43 dB), so the presets leave it to the held-back pixels
  // (frame_average_auto: ChooseTemporalRounds, weight_choice.hpp). 0: off.
  double frame_average = 0.0;
  bool frame_average_auto = false;
  // Frames a kept frame's result depends on, either side: the rounds' reach (see window_frames),
  // one more for the average.
  int Halo() const {
    return halo_frames >= 0 ? halo_frames
                            : outer_iterations + 1 + (frame_average > 0.0 || frame_average_auto);
  }
  std::string Check() const;  // empty if valid
};

// One frame group's inputs to the solve.
struct FrameData {
  std::vector<cv::Mat> images;  // per projector view, CV_32F
  std::vector<uint8_t> hull;    // free voxels (grid order); empty: every voxel is free
  // Per projector view, the data term's pixel weights (SweepOptions::pixel_weights); empty:
  // unweighted.
  std::vector<cv::Mat> pixel_weights;
  // How many of `images` are captured views (the rest: novel views, the L_novel term of the
  // joint energy); -1: all of them.
  int captured_views = -1;
};

// The frame average of TemporalOptions::frame_average: x_t' = (x_t + w sum of its neighbours
// x_t-1, x_t+1 (those that exist)) / (1 + w * their count). w 0: x as it is.
std::vector<Volume> AverageNeighbours(const std::vector<Volume>& x, double w);

// The joint energy of eq. 11 at one state (x_1..x_T, u_1..u_T-1), in the data's units, each
// term with its weight. The weights are those the two steps use, so that the x-step lowers the
// x terms and the u-step the u terms, fixed per frame (pair) for the whole solve:
//   data + novel = sum_t 1/2 sum_v |b_v - A_v x_t|^2_(M_v) (EvaluateTvEnergy: the SART row
//       weights M_v, the view weights omega_j in them), split into the captured and novel views;
//   tv           = sum_t alpha_t TV(x_t), alpha_t = tv_weight * d_t * c_t (sart.hpp, AnchorTerm);
//   consistency  = sum_t delta_t |W(x_t+1, u_t) - x_t|_1 over the whole grid (eq. 9 unlinearised,
//       W = WarpByFlow), delta_t = consistency_weight * d_t * c_t;
//   temporal_l2  = sum_t beta_t |x_t+1 - x_t|^2, beta_t = smoothness_weight * c_t;
//   flow_tv      = sum_t gamma_t sum_c TV(u_t,c), gamma_t = delta_t * m_t / lambda;
//   flow_divergence = sum_t gamma_t zeta |div u_t|^2 (only with zeta > 0),
// where d_t, c_t are frame t's density and column scales, and m_t the common peak of x_t and
// x_t+1 in the first per-frame solves: the u-step minimises TV(u) + lambda |rho| / m + zeta
// (div u)^2 on volumes divided by their peak m, i.e. this energy's u terms divided by
// gamma_t (m_t is held at its first value so that the energy is one function over the rounds).
// A pair's consistency and smoothness terms carry frame t's weights (the x-step of frame t has
// them exactly; that of frame t+1 its semi-Lagrangian stand-in, at its own weights).
struct JointEnergy {
  double data = 0.0, novel = 0.0, tv = 0.0, consistency = 0.0, temporal_l2 = 0.0;
  double flow_tv = 0.0, flow_divergence = 0.0;
  double Total() const {
    return data + novel + tv + consistency + temporal_l2 + flow_tv + flow_divergence;
  }
};
// The weights of JointEnergy's terms: alpha per frame, the rest per frame pair.
struct JointEnergyWeights {
  std::vector<double> alpha, delta, beta, gamma, zeta;
};

struct OuterIterationReport {
  // Sums over frames (or frame pairs) at the end of the iteration, densities in the data's
  // units: mean over frames of |b - A x| / |b|; sum TV(x_t) (voxel differences); sum of
  // |x_t+1(p + u_t) - x_t|_1 (density consistency); sum |x_t+1 - x_t|^2; of the u-step (at the
  // start of the iteration, normalised volumes, see VolumeFlowReport): the flow's data, TV and
  // divergence terms summed over pairs.
  double data_residual = 0.0, total_variation = 0.0, consistency = 0.0, temporal_l2 = 0.0;
  double flow_data = 0.0, flow_tv = 0.0, flow_divergence = 0.0;
  // method tomofluid: the x-step's energy (EvaluateTvEnergy: data, alpha TV and the anchors,
  // i.e. the weighted consistency and smoothness terms) summed over frames at the end of the
  // x-step; its anchors' targets are this iteration's warped neighbours, so it compares
  // between iterations only roughly.
  TvEnergy x_energy;
  double relative_change = 0.0;  // of the x-step, as in min_relative_change
  double flow_s = 0.0, x_step_s = 0.0;
  // The joint energy's total after this round's u-step (the previous volumes with the new
  // flows), and its terms after the x-step (the new volumes with those flows).
  double joint_after_flow = 0.0;
  JointEnergy joint;
  double energy_s = 0.0;  // wall time of the two evaluations
};

struct TemporalReport {
  std::vector<OuterIterationReport> outer;
  std::string stop_reason;  // "iterations", "relative_change", "single_frame" or "no_rounds"
  double frame_average = 0.0;  // TemporalOptions::frame_average as applied after the rounds
  // The joint energy of the first per-frame volumes with the first round's flows, and of the
  // final volumes with the flows recomputed on them (flows_out; has_final false without it).
  JointEnergyWeights energy_weights;
  JointEnergy energy_initial, energy_final;
  bool has_final = false;
  // Whether the total fell at every half-step: initial -> each round's u-step -> its x-step
  // (-> the final flows when has_final).
  bool energy_fell = false;
};

// The joint energy of (x, u) (JointEnergy), its weights from the data, hulls and options as
// SolveTemporal sets them (sart: as given to SolveTemporal; peaks: m_t per pair, see
// JointEnergy), written to *weights when non-null. u: T - 1 flows in voxels per frame.
JointEnergy EvaluateJointEnergy(const Projector& projector, const std::vector<FrameData>& frames,
                                const SolverOptions& sart, const TemporalOptions& options,
                                const VolumeFlowOptions& flow, const std::vector<Volume>& x,
                                const std::vector<VectorVolume>& u,
                                const std::vector<double>& peaks,
                                JointEnergyWeights* weights = nullptr);

// x: the per-frame volumes (initial reconstructions in, results out), one per frame of
// `frames`, on the projector's grid. sart: the solver options of the x-step (tv_weight is
// alpha; iterations is replaced by sweeps). flows_out (optional): the T - 1 flows (voxels per
// frame, u_t from x_t to x_t+1) recomputed on the final volumes. A single frame has no temporal
// terms: x is left as it is (stop_reason "single_frame").
// Called after each round's x-step with the round (1, 2, ...) and the volumes.
using RoundCallback = std::function<void(int round, const std::vector<Volume>& x)>;

void SolveTemporal(const Projector& projector, const std::vector<FrameData>& frames,
                   const SolverOptions& sart, const TemporalOptions& options,
                   const VolumeFlowOptions& flow, std::vector<Volume>* x,
                   std::vector<VectorVolume>* flows_out, TemporalReport* report,
                   const RoundCallback& on_round = {});

}  // namespace tomofluid::recon
