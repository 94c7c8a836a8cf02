// Internal: the forward difference with a Neumann end and its negative adjoint, along one axis,
// shared by the TV of PSART-TV and split-Bregman TV (padded layout) and the 3-D flow (plain
// layout).
//   f: values, i: index of the voxel, stride: index step along the axis, c: the voxel's
//   coordinate along it (0-based over the n voxels of the grid).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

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
  // Which neighbours a voxel has along each axis (lo: the one before, hi: the one after).
  struct Edges {
    bool x_lo, x_hi, y_lo, y_hi, z_lo, z_hi;
  };
  // ForwardDifference and BackwardDivergence by the flags of Edges (every neighbour read is in
  // the padded layout, so both sides of a select may be loaded): the same values.
  static float Fd(const float* x, std::ptrdiff_t i, std::ptrdiff_t stride, bool hi) {
    return hi ? x[i + stride] - x[i] : 0.0f;
  }
  static float Bd(const float* p, std::ptrdiff_t i, std::ptrdiff_t stride, bool lo, bool hi) {
    return (hi ? p[i] : 0.0f) - (lo ? p[i - stride] : 0.0f);  // x - 0 = x: BackwardDivergence
  }
  void Gradient(const float* x, std::ptrdiff_t i, const Edges& e, float g[3]) const {
    g[0] = Fd(x, i, 1, e.x_hi);
    g[1] = Fd(x, i, sy, e.y_hi);
    g[2] = Fd(x, i, sz, e.z_hi);
  }
  float Divergence(const float* const p[3], std::ptrdiff_t i, const Edges& e) const {
    return Bd(p[0], i, 1, e.x_lo, e.x_hi) + Bd(p[1], i, sy, e.y_lo, e.y_hi) +
           Bd(p[2], i, sz, e.z_lo, e.z_hi);
  }
  // Divergence(Gradient x) at voxel i from x alone (= -grad^T grad x), with the operations of
  // the two in turn: the same value, without storing the gradient.
  float DivGrad(const float* x, std::ptrdiff_t i, const Edges& e) const {
    auto axis = [&](std::ptrdiff_t s, bool lo, bool hi) {
      return (hi ? x[i + s] - x[i] : 0.0f) - (lo ? x[i] - x[i - s] : 0.0f);
    };
    return axis(1, e.x_lo, e.x_hi) + axis(sy, e.y_lo, e.y_hi) + axis(sz, e.z_lo, e.z_hi);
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
      for (int pz = 1; pz <= nz; ++pz) AddRowTotalVariation(x, py, pz, &tv);
    return tv;
  }
  // Adds the TV of row (py, pz) to *tv, voxel by voxel; of its voxels x_begin <= px < x_end.
  void AddRowTotalVariation(const float* x, int py, int pz, double* tv) const {
    AddRowTotalVariation(x, py, pz, 1, nx + 1, tv);
  }
  void AddRowTotalVariation(const float* x, int py, int pz, int x_begin, int x_end,
                            double* tv) const {
    for (int px = x_begin; px < x_end; ++px) {
      float g[3];
      Gradient(x, py, pz, px, px + sz * pz + sy * py, g);
      *tv += std::sqrt(double(g[0]) * g[0] + double(g[1]) * g[1] + double(g[2]) * g[2]);
    }
  }
};

// The voxels a masked solve can make nonzero: the free voxels (free_padded != 0) and their six
// neighbours, as runs along x rows (padded layout). A solver that keeps its fields zero outside
// runs its per-voxel passes over these runs only, and empty space costs nothing: every stencil
// it takes there (a gradient, a divergence of a field that is zero outside) reads zeros beyond
// the runs, so each voxel's value is the whole grid's pass's. Sums over the runs are the whole
// grid's sums without their zero terms (in another order: the same to rounding).
class VoxelDomain {
 public:
  struct Run {
    int py, pz, x_begin, x_end;  // voxels x_begin <= px < x_end of padded row (py, pz)
    std::ptrdiff_t row;          // padded index of (0, py, pz)
  };

  VoxelDomain(const PaddedGrid& pg, const std::vector<float>& free_padded) : pg_(pg) {
    const std::ptrdiff_t sz = pg.sz, sy = pg.sy;
    const float* f = free_padded.data();
    std::vector<uint8_t> in(std::size_t(pg.nx + 2));
    for (int py = 1; py <= pg.ny; ++py)
      for (int pz = 1; pz <= pg.nz; ++pz) {
        const std::ptrdiff_t row = sz * pz + sy * py;
        // A voxel is in when it or one of its six neighbours is free (the padding never is).
        for (int px = 1; px <= pg.nx; ++px) {
          const std::ptrdiff_t i = row + px;
          in[px] = f[i] != 0.0f || f[i - 1] != 0.0f || f[i + 1] != 0.0f || f[i - sz] != 0.0f ||
                   f[i + sz] != 0.0f || f[i - sy] != 0.0f || f[i + sy] != 0.0f;
        }
        for (int px = 1; px <= pg.nx;) {
          if (!in[px]) {
            ++px;
            continue;
          }
          const int begin = px;
          while (px <= pg.nx && in[px]) ++px;
          runs_.push_back(Run{py, pz, begin, px, row});
          voxels_ += std::size_t(px - begin);
        }
      }
    // Chunks of about equal voxel counts, so that a static schedule over them balances threads.
    const std::size_t per_chunk = std::max<std::size_t>(1, voxels_ / kChunks + 1);
    chunk_.push_back(0);
    std::size_t count = 0;
    for (std::size_t k = 0; k < runs_.size(); ++k) {
      count += std::size_t(runs_[k].x_end - runs_[k].x_begin);
      if (count >= per_chunk) {
        chunk_.push_back(k + 1);
        count = 0;
      }
    }
    if (chunk_.back() != runs_.size()) chunk_.push_back(runs_.size());
  }

  std::size_t voxels() const { return voxels_; }
  const std::vector<Run>& runs() const { return runs_; }

  // f(begin, end) over the runs' padded index ranges, in parallel.
  template <typename F>
  void ForEachRange(F&& f) const {
    const int chunks = int(chunk_.size()) - 1;
#pragma omp parallel for schedule(static)
    for (int c = 0; c < chunks; ++c)
      for (std::size_t k = chunk_[c]; k < chunk_[c + 1]; ++k)
        f(runs_[k].row + runs_[k].x_begin, runs_[k].row + runs_[k].x_end);
  }
  // The sum of f(begin, end, &sum) (each call adds its range's terms to sum), in parallel.
  template <typename F>
  double Sum(F&& f) const {
    const int chunks = int(chunk_.size()) - 1;
    double sum = 0.0;
#pragma omp parallel for reduction(+ : sum) schedule(static)
    for (int c = 0; c < chunks; ++c)
      for (std::size_t k = chunk_[c]; k < chunk_[c + 1]; ++k)
        f(runs_[k].row + runs_[k].x_begin, runs_[k].row + runs_[k].x_end, &sum);
    return sum;
  }
  // f(i) for each voxel's padded index i, in parallel; and the sum of f(i) (a CG domain).
  template <typename F>
  void ForEachIndex(F&& f) const {
    ForEachRange([&](std::ptrdiff_t begin, std::ptrdiff_t end) {
#pragma omp simd
      for (std::ptrdiff_t i = begin; i < end; ++i) f(std::size_t(i));
    });
  }
  template <typename F>
  double SumIndex(F&& f) const {
    return Sum([&](std::ptrdiff_t begin, std::ptrdiff_t end, double* sum) {
      for (std::ptrdiff_t i = begin; i < end; ++i) *sum += f(std::size_t(i));
    });
  }
  // f(padded index, PaddedGrid::Edges) over the voxels, in parallel: a run's first and last
  // voxels apart where they end the grid's row, its interior in a SIMD loop where the x flags
  // are constants (true) and the y and z flags the row's, so that f's branches on them fold
  // away. f must touch only voxel i's outputs (the interior runs as SIMD lanes).
  template <typename F>
  void ForEachVoxelSimd(F&& f) const {
    const int chunks = int(chunk_.size()) - 1;
#pragma omp parallel for schedule(static)
    for (int c = 0; c < chunks; ++c)
      for (std::size_t k = chunk_[c]; k < chunk_[c + 1]; ++k) RunSimd(runs_[k], f);
  }
  // The same for run k alone, in this thread.
  template <typename F>
  void RunSimd(const Run& r, F&& f) const {
    const bool y_lo = r.py > 1, y_hi = r.py < pg_.ny, z_lo = r.pz > 1, z_hi = r.pz < pg_.nz;
    int begin = r.x_begin, end = r.x_end;
    if (begin == 1) {
      f(r.row + 1, PaddedGrid::Edges{false, pg_.nx > 1, y_lo, y_hi, z_lo, z_hi});
      ++begin;
    }
    const bool last = end == pg_.nx + 1 && begin < end;
    if (last) --end;
#pragma omp simd
    for (int px = begin; px < end; ++px)
      f(r.row + px, PaddedGrid::Edges{true, true, y_lo, y_hi, z_lo, z_hi});
    if (last) f(r.row + end, PaddedGrid::Edges{true, false, y_lo, y_hi, z_lo, z_hi});
  }
  // Chunks of runs for a caller's own parallel loop: runs [ChunkBegin(c), ChunkBegin(c + 1)).
  int chunks() const { return int(chunk_.size()) - 1; }
  std::size_t ChunkBegin(int c) const { return chunk_[std::size_t(c)]; }

 private:
  static constexpr std::size_t kChunks = 64;
  PaddedGrid pg_;
  std::vector<Run> runs_;
  std::vector<std::size_t> chunk_;
  std::size_t voxels_ = 0;
};

}  // namespace tomofluid::recon::detail
