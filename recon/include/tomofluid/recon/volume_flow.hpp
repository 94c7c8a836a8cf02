// Dense 3-D flow between two density volumes: the u-problem of the paper (section 3.1.6),
//   min_u  sum_c TV(u_c)  +  lambda * sum_p |x1(p + u(p)) - x0(p)|  +  zeta * sum_p (div u)^2,
// TV(u_c) = sum_p |grad u_c(p)| (isotropic, forward differences, Neumann boundary) for each of
// the three components, so lambda plays the paper's delta / gamma (density consistency against
// spatial smoothness of the flow) and zeta its divergence weight (incompressible flows only).
//
// Convention: u in voxels per frame, u(p) = (u_x, u_y, u_z) at voxel p of x0, and x1(p + u(p))
// ~= x0(p): the content at p in frame 0 is at p + u(p) in frame 1. A VectorVolume stores it
// interleaved (nz, ny, nx, 3). Densities are divided by their common maximum first, so lambda
// does not depend on the volumes' units.
//
// Solver: Zach, Pock and Bischof's duality-based TV-L1 (2007), in 3-D, coarse to fine. Each
// level (halved by 2x2x2 averaging; at most `levels`, none below min_level_size voxels per
// side) is warped `warps` times: the data term is linearised about the current flow
// (x1 sampled trilinearly at p + u0, its gradient by central differences), then `iterations`
// times: (1) v = u + the closed-form thresholding step of lambda * theta |rho(v)|; (2) u = the
// ROF denoising of v with weight theta, by one step of Chambolle's dual projection per
// component (p_c <- (p_c + tau/theta grad u_c) / (1 + tau/theta |grad u_c|), u_c = v_c +
// theta div p_c, tau = 1/12 satisfies the 3-D step condition tau <= 1/12); (3) with zeta > 0,
// a step on theta zeta |div u|^2: explicit sub-steps u += eta grad div u, eta <= 1/12 keeping
// them stable (|grad div| <= 12), at most 16 of them (zeta <= 2.2 at theta 0.3); a larger
// zeta takes the 16 and then the implicit (proximal) step for the rest, one conjugate-gradient
// solve of a shifted Poisson problem, so its cost stays bounded and zeta -> infinity reaches
// the divergence-free limit. The median filter of the 2-D literature is left out.
// Afterwards, optionally: the projection onto divergence-free fields, then the still-air mask
// (still_below).
//
// Thread safety: pure function; OpenMP inside.
#pragma once

#include <string>

#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

struct VolumeFlowOptions {
  double lambda = 30.0;       // data weight against the flow's TV
  double theta = 0.3;         // coupling of u and v (small: close to the true TV-L1 energy)
  double zeta = 0.0;          // divergence penalty (0: off; for incompressible flows)
  // Where both volumes are below this fraction of their common peak the result is set to 0
  // (0: off). There the density has no gradient, the data term says nothing, and TV alone
  // carries the fluid's motion on into still air (PIV software masks such vectors likewise).
  // Applied after the solve, so the flow inside the fluid is exactly that without the mask.
  double still_below = 0.0;
  int levels = 4;             // pyramid levels including the finest
  int min_level_size = 8;     // no level with a side below this many voxels
  int warps = 3;              // re-linearisations per level
  int iterations = 30;        // TV-L1 iterations per warp
  // The finest pyramid level solved (0: the full grid; 1: the grid halved, ...; at most the
  // coarsest level built): the flow there is upsampled trilinearly to the full grid and the
  // finer levels are not solved, for 8 (64, ...) times less work on them where the motion is
  // smoother than the voxels (the 4-D solve's u-step: temporal.flow_level). The energies of a
  // report are then those of that level.
  int finest_level = 0;
  // Make the final flow divergence-free by a projection: u <- u - grad q with
  // grad^T grad q = grad^T u (the same forward-difference gradient), q solved by the smoke
  // simulator's multigrid-preconditioned CG with q = 0 above the top face (flow may leave
  // through the top, as a plume does) and no flux through the other five. For incompressible
  // flows; an alternative to zeta that costs one Poisson solve. The top layer keeps the
  // divergence of the flow through the top (tests: mean (div u)^2 below it < 1e-6, with it
  // 6.8e-4, against 7.5e-3 unprojected).
  bool project_divergence_free = false;
  std::string Check() const;  // empty if valid
};

struct VolumeFlowReport {
  int levels_used = 0;
  int finest_level = 0;  // the finest level solved (VolumeFlowOptions::finest_level, clamped)
  // Per warp of the finest level solved: the energy terms at the end of the warp (on the
  // normalised volumes, on that level's grid):
  // sum |rho| (linearised data term), sum of TV, sum (div u)^2.
  std::vector<double> data_term, tv_term, divergence_term;
};

// Flow from x0 to x1 (same grid, finite values). Throws std::invalid_argument on mismatch.
VectorVolume ComputeVolumeFlow(const Volume& x0, const Volume& x1,
                               const VolumeFlowOptions& options = {},
                               VolumeFlowReport* report = nullptr);

// x1 sampled at p + u(p) (trilinear, clamped to the grid): x0 predicted from x1 by the flow.
Volume WarpByFlow(const Volume& x1, const VectorVolume& flow_voxels);

// Mean of (div u)^2 over the grid (or all but its top layer, iy = ny - 1), u in voxels; div is
// the backward difference with Neumann ends, the negative adjoint of the gradient used above.
double MeanSquaredDivergence(const VectorVolume& flow_voxels, bool exclude_top_layer = false);

}  // namespace tomofluid::recon
