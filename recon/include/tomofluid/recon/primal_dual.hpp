// The step sizes of the primal-dual (Chambolle-Pock) iterations of the x-problem and the operator
// norm they rest on, public so that tests check the step condition tau * |Sigma^(1/2) K|^2 <= 1
// against the operator itself rather than against the constant the solver assumes.
//
// PSART-TV (sart.hpp) stacks K = [grad; I; ...; I] (the TV term and one identity per anchor
// term), each block with its own dual step, and steps the primal in a diagonal metric S (SART's):
// with tau = max(S) the condition |Sigma^(1/2) K S^(1/2)|^2 <= 1 holds when
//   tau * (sigma_tv * |grad|^2 + anchors * sigma_anchor) <= 1,
// with |grad|^2 <= 12 for 3-D forward differences with a Neumann end (4 per axis). The solver
// sets these steps per voxel instead (PsartTvSteps at the local tau: for the TV rows of voxel i
// the largest mean of S over the pairs they difference, for its anchor rows S_i), which keeps
// the condition by the weighted Schur bound |Sigma^(1/2) K S^(1/2)|^2 <= max_j sum_i
// sigma_i |K_ij| sum_j' |K_ij'| S_j' (each voxel sits in at most 6 TV rows).
#pragma once

#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

struct PrimalDualSteps {
  double tau = 1.0;           // primal step (PSART-TV: the largest of its diagonal metric)
  double sigma_tv = 0.0;      // dual step of the TV block
  double sigma_anchor = 0.0;  // dual step of each anchor block (0 without anchors)
};

// The dual step of the 3-D flow's Chambolle projection per unit theta (volume_flow.hpp): tau with
// tau * |grad|^2 <= 1, and the largest explicit step of its divergence penalty (|grad div| <= 12).
constexpr double kVolumeFlowDualStep = 1.0 / 12.0;
constexpr double kDivergencePenaltyMaxStep = 1.0 / 12.0;

// PSART-TV's steps with `anchors` anchor terms and the largest primal step tau: without anchors
// sigma_tv = 1 / (12 tau); with them half the budget goes to the TV dual and half is shared by
// the anchors.
PrimalDualSteps PsartTvSteps(int anchors, double tau = 1.0);

// The largest eigenvalue of grad^T grad on `grid` (the forward differences of PSART-TV, Neumann
// boundary, on the grid's voxels), by `iterations` power iterations from a fixed start: a lower
// bound that approaches the true norm from below (< 12 on any grid).
double GradientNormSquared(const Grid& grid, int iterations = 200);

}  // namespace tomofluid::recon
