// Internal: the forward difference with a Neumann end and its negative adjoint, along one axis,
// shared by the TV of PSART-TV (padded layout) and the 3-D flow (plain layout).
//   f: values, i: index of the voxel, stride: index step along the axis, c: the voxel's
//   coordinate along it (0-based over the n voxels of the grid).
#pragma once

#include <cstddef>

namespace tomofluid::recon::detail {

// f[c + 1] - f[c], and 0 at the last voxel (no difference across the boundary).
inline float ForwardDifference(const float* f, std::ptrdiff_t i, std::ptrdiff_t stride, int c,
                               int n) {
  return c + 1 < n ? f[i + stride] - f[i] : 0.0f;
}

// -(ForwardDifference)^T p: p[c] - p[c - 1] with the Neumann ends (the backward-difference
// divergence along the axis).
inline float BackwardDivergence(const float* p, std::ptrdiff_t i, std::ptrdiff_t stride, int c,
                                int n) {
  float v = c + 1 < n ? p[i] : 0.0f;
  if (c > 0) v -= p[i - stride];
  return v;
}

}  // namespace tomofluid::recon::detail
