// Internal: the 3-D flow's per-voxel steps (volume_flow.cpp, SolveLevel) on one x row, as SIMD
// kernels (volume_flow_simd.cpp) compiled for every instruction set Highway targets and
// dispatched at run time. Every lane does the scalar formula's operations in its order, without
// fused multiply-adds (the file is compiled with -ffp-contract=off): the same floats on every
// CPU and as the scalar reference.
#pragma once

#include <cstddef>

namespace tomofluid::recon::simd {

// Steps (1) and (2a) of one TV-L1 iteration on a row of n voxels: the thresholding of
// rho = rho0 + g . u (rho0 = x1w - x0 - g . u0, the data term linearised at u0) from u
// (v = u + step; in the middle case step_c = (-rho / |g|^2) g_c, one division a voxel), then
// u_c = v_c + theta div p_c, in place.
// The divergence of dual c: its x term from px[c] (the row of p[c][0]; BackwardDivergence with
// Neumann ends), its y and z terms as yh[c] - yl[c] and zh[c] - zl[c] (the row itself, or zeros
// past the axis' last row; the row before, or zeros at the first).
struct FlowPrimalRow {
  int n;
  float lambda_theta, theta;
  const float* rho0;
  const float* g[3];
  const float* px[3];
  const float* yh[3];
  const float* yl[3];
  const float* zh[3];
  const float* zl[3];
  float* u[3];
};
void FlowPrimal(const FlowPrimalRow& row);

// Step (2b) on a row of n voxels for one component: p <- (p + tt grad u) (1 / (1 + tt |grad u|)),
// one division a voxel, with forward differences (0 across the last voxel of an axis). uy, uz: the rows after u's
// along y and z (read only where y_hi, z_hi).
struct FlowDualRow {
  int n;
  float tt;
  bool y_hi, z_hi;
  const float* u;
  const float* uy;
  const float* uz;
  float* p[3];
};
void FlowDual(const FlowDualRow& row);

// The linearisation of one warp on the x row (iy, iz) of an nx x ny x nz grid (nx >= 2):
// x1w = x1 at q = (ix, iy, iz) + u0, and g = its central differences
// 0.5 (x1(q + e_a) - x1(q - e_a)), every sample trilinear with coordinates clamped to the grid
// (volume_flow.cpp's Sample). x1: the whole field; u0, x1w, g: the row's.
struct FlowWarpRow {
  int nx, ny, nz, iy, iz;
  const float* x1;
  const float* u0[3];
  float* x1w;
  float* g[3];
};
void FlowWarp(const FlowWarpRow& row);

// WarpByFlow on the x row (iy, iz) of an nx x ny x nz grid (nx >= 2): out = x1 at
// (ix, iy, iz) + flow, trilinear with clamped coordinates (volume_flow.cpp's Sample). x1: the
// whole field; flow: the row's, interleaved (x, y, z per voxel); out: the row's.
struct SampleByFlowRow {
  int nx, ny, nz, iy, iz;
  const float* x1;
  const float* flow;
  float* out;
};
void SampleByFlow(const SampleByFlowRow& row);

// Upsample on a fine x row of n voxels: out_c = u_c at ((ix + 0.5) ratio_x - 0.5, y, z) divided by
// ratio_c, u_c on the coarse nx x ny x nz grid (nx >= 2), y and z the row's coarse coordinates.
struct UpsampleRow {
  int nx, ny, nz, n;
  float ratio[3];
  float y, z;
  const float* u[3];
  float* out[3];
};
void Upsample(const UpsampleRow& row);

}  // namespace tomofluid::recon::simd
