// Internal: the forward difference with a Neumann end and its negative adjoint, along one axis,
// shared by the TV of PSART-TV and split-Bregman TV (padded layout) and the 3-D flow (plain
// layout).
//   f: values, i: index of the voxel, stride: index step along the axis, c: the voxel's
//   coordinate along it (0-based over the n voxels of the grid).
#pragma once

#include <cmath>
#include <cstddef>

#include "tomofluid/recon/volume.hpp"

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

// The padded layout of Projector (one zero layer around the grid, x fastest, y slowest) and
// forward differences on the grid's voxels with a Neumann boundary (no difference across the
// last voxel of an axis).
struct PaddedGrid {
  int nx, ny, nz;
  std::ptrdiff_t sz, sy;
  explicit PaddedGrid(const Grid& g)
      : nx(g.nx), ny(g.ny), nz(g.nz), sz(g.nx + 2), sy(std::ptrdiff_t(g.nx + 2) * (g.nz + 2)) {}
  template <typename F>  // f(py, pz, px, padded index) over the grid's voxels, planes in parallel
  void ForEachVoxel(F&& f) const {
#pragma omp parallel for schedule(static)
    for (int py = 1; py <= ny; ++py)
      for (int pz = 1; pz <= nz; ++pz)
        for (int px = 1; px <= nx; ++px) f(py, pz, px, px + sz * pz + sy * py);
  }
  // Padded coordinates p run 1..n, so the 0-based coordinate is p - 1.
  void Gradient(const float* x, int py, int pz, int px, std::ptrdiff_t i, float g[3]) const {
    g[0] = detail::ForwardDifference(x, i, 1, px - 1, nx);
    g[1] = detail::ForwardDifference(x, i, sy, py - 1, ny);
    g[2] = detail::ForwardDifference(x, i, sz, pz - 1, nz);
  }
  // -(adjoint of Gradient): the discrete divergence of p = (p0, p1, p2).
  float Divergence(const float* const p[3], int py, int pz, int px, std::ptrdiff_t i) const {
    return detail::BackwardDivergence(p[0], i, 1, px - 1, nx) +
           detail::BackwardDivergence(p[1], i, sy, py - 1, ny) +
           detail::BackwardDivergence(p[2], i, sz, pz - 1, nz);
  }
  // TV(x) = sum over the grid's voxels of |Gradient x|.
  double TotalVariation(const float* x) const {
    double tv = 0.0;
#pragma omp parallel for reduction(+ : tv) schedule(static)
    for (int py = 1; py <= ny; ++py)
      for (int pz = 1; pz <= nz; ++pz)
        for (int px = 1; px <= nx; ++px) {
          float g[3];
          Gradient(x, py, pz, px, px + sz * pz + sy * py, g);
          tv += std::sqrt(double(g[0]) * g[0] + double(g[1]) * g[1] + double(g[2]) * g[2]);
        }
    return tv;
  }
};

}  // namespace tomofluid::recon::detail
