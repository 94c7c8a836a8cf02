#include "tomofluid/recon/poisson_multigrid.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace tomofluid::recon {
namespace {

// Red-black sweeps before and after the coarse correction on every level, and the
// over-weighting of the coarse correction. Piecewise-constant prolongation of a Laplacian gives
// too weak a coarse correction in the smooth modes; a weight below 2 keeps the V-cycle positive
// definite. Measured CG iterations on the first frames of the 100x150x100 plume:
//   sweeps 1: 48-52 (weight 1.8);  sweeps 2: 32-36 (1.5), 15-16 (1.8), 12-13 (1.95);
//   sweeps 3: 27-28 (1.5), 9-10 (1.8), 9 (1.9);  sweeps 4: 7-8 (1.9).
// 3 sweeps at 1.9 was the fastest in wall time (fewer, dearer iterations stop paying at 4).
constexpr int kSweeps = 3;
constexpr double kCoarseWeight = 1.9;
// Levels with at most this many cells are solved directly (dense Cholesky, built once).
constexpr std::size_t kCoarsestCells = 512;
// Below this many cells a loop runs on one thread: the fork/join would cost more than the work.
constexpr std::size_t kParallelCells = 16384;

// Weighted sum of the six face neighbours of padded cell c. On a level with unit weights (the
// fine level) the weights need not be read: a Neumann wall's coupling is 0, but so is the ghost
// value behind it, and the Dirichlet ghost above the top is 0 too.
template <bool kUnit, typename T>
inline T NeighbourSum(const float* wx, const float* wy, const float* wz, const T* x,
                      std::size_t c, std::size_t sy, std::size_t sz) {
  if (kUnit) return x[c + 1] + x[c - 1] + x[c + sy] + x[c - sy] + x[c + sz] + x[c - sz];
  return wx[c] * x[c + 1] + wx[c - 1] * x[c - 1] + wy[c] * x[c + sy] + wy[c - sy] * x[c - sy] +
         wz[c] * x[c + sz] + wz[c - sz] * x[c - sz];
}

// y = A x, or y = b - A x when b is given. T = double for CG, float inside the V-cycle.
template <bool kUnit, typename T>
void ApplyKernel(int threads, int nx, int ny, int nz, std::size_t sy, std::size_t sz,
                 const float* wx, const float* wy, const float* wz, const float* diag,
                 const T* b, const T* x, T* y) {
  const std::size_t cells = std::size_t(nx) * ny * nz;
#pragma omp parallel for schedule(static) num_threads(threads) \
    if (threads > 1 && cells > kParallelCells)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j) {
      const std::size_t row = std::size_t(1) + sy * std::size_t(j + 1) + sz * std::size_t(k + 1);
      for (int i = 0; i < nx; ++i) {
        const std::size_t c = row + std::size_t(i);
        const T ax = diag[c] * x[c] - NeighbourSum<kUnit>(wx, wy, wz, x, c, sy, sz);
        y[c] = b ? b[c] - ax : ax;
      }
    }
}

// One red (color 0) or black (1) Gauss-Seidel half-sweep; a cell's color is (i + j + k) & 1.
template <bool kUnit>
void SmoothKernel(int threads, int nx, int ny, int nz, std::size_t sy, std::size_t sz,
                  const float* wx, const float* wy, const float* wz, const float* inv_diag,
                  const float* b, float* x, int color) {
  const std::size_t cells = std::size_t(nx) * ny * nz;
#pragma omp parallel for schedule(static) num_threads(threads) \
    if (threads > 1 && cells > kParallelCells)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j) {
      const std::size_t row = std::size_t(1) + sy * std::size_t(j + 1) + sz * std::size_t(k + 1);
      for (int i = (j + k + color) & 1; i < nx; i += 2) {
        const std::size_t c = row + std::size_t(i);
        x[c] = (b[c] + NeighbourSum<kUnit>(wx, wy, wz, x, c, sy, sz)) * inv_diag[c];
      }
    }
}

}  // namespace

PoissonMultigrid::PoissonMultigrid(int nx, int ny, int nz, int threads)
    : threads_(std::max(1, threads)) {
  assert(nx >= 1 && ny >= 1 && nz >= 1);
  // Fine level: unit face weights, Dirichlet on the top layer.
  {
    Level L;
    L.nx = nx, L.ny = ny, L.nz = nz;
    L.sy = std::size_t(nx + 2);
    L.sz = L.sy * std::size_t(ny + 2);
    const std::size_t n = L.padded_size();
    L.wx.assign(n, 0.0f), L.wy.assign(n, 0.0f), L.wz.assign(n, 0.0f);
    L.dirichlet.assign(n, 0.0f);
    L.unit_weights = true;
    for (int k = 0; k < nz; ++k)
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          const std::size_t c = L.Index(i, j, k);
          L.wx[c] = i + 1 < nx ? 1.0f : 0.0f;
          L.wy[c] = j + 1 < ny ? 1.0f : 0.0f;
          L.wz[c] = k + 1 < nz ? 1.0f : 0.0f;
          L.dirichlet[c] = j + 1 == ny ? 1.0f : 0.0f;
        }
    levels_.push_back(std::move(L));
  }
  // Coarse levels by 2x2x2 aggregation, Galerkin weights.
  for (;;) {
    const Level& F = levels_.back();
    if (std::size_t(F.nx) * F.ny * F.nz <= kCoarsestCells) break;
    Level C;
    C.nx = (F.nx + 1) / 2, C.ny = (F.ny + 1) / 2, C.nz = (F.nz + 1) / 2;
    C.sy = std::size_t(C.nx + 2);
    C.sz = C.sy * std::size_t(C.ny + 2);
    const std::size_t n = C.padded_size();
    C.wx.assign(n, 0.0f), C.wy.assign(n, 0.0f), C.wz.assign(n, 0.0f);
    C.dirichlet.assign(n, 0.0f);
    for (int K = 0; K < C.nz; ++K)
      for (int J = 0; J < C.ny; ++J)
        for (int I = 0; I < C.nx; ++I) {
          float wx = 0, wy = 0, wz = 0, dir = 0;
          for (int k = 2 * K; k < std::min(2 * K + 2, F.nz); ++k)
            for (int j = 2 * J; j < std::min(2 * J + 2, F.ny); ++j)
              for (int i = 2 * I; i < std::min(2 * I + 2, F.nx); ++i) {
                const std::size_t f = F.Index(i, j, k);
                dir += F.dirichlet[f];
                // Only faces that leave the aggregate on its + side couple it to a neighbour;
                // the faces inside it cancel in P^T A P.
                if (i == 2 * I + 1 || i + 1 == F.nx) wx += F.wx[f];
                if (j == 2 * J + 1 || j + 1 == F.ny) wy += F.wy[f];
                if (k == 2 * K + 1 || k + 1 == F.nz) wz += F.wz[f];
              }
          const std::size_t c = C.Index(I, J, K);
          C.wx[c] = wx, C.wy[c] = wy, C.wz[c] = wz, C.dirichlet[c] = dir;
        }
    levels_.push_back(std::move(C));
  }
  for (Level& L : levels_) {
    const std::size_t n = L.padded_size();
    L.diag.assign(n, 0.0f), L.inv_diag.assign(n, 0.0f);
    L.x.assign(n, 0.0f), L.b.assign(n, 0.0f), L.r.assign(n, 0.0f);
    for (int k = 0; k < L.nz; ++k)
      for (int j = 0; j < L.ny; ++j)
        for (int i = 0; i < L.nx; ++i) {
          const std::size_t c = L.Index(i, j, k);
          // Sums of small integers: exact in float. d > 0: every cell has a face neighbour
          // (each fine dimension is >= 2) or a Dirichlet face.
          const double d = double(L.wx[c]) + L.wx[c - 1] + L.wy[c] + L.wy[c - L.sy] + L.wz[c] +
                           L.wz[c - L.sz] + L.dirichlet[c];
          L.diag[c] = float(d);
          L.inv_diag[c] = d > 0.0 ? float(1.0 / d) : 0.0f;
        }
  }
  // Dense coarsest operator.
  {
    const Level& L = levels_.back();
    const int n = L.nx * L.ny * L.nz;
    Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
    auto dense = [&](int i, int j, int k) { return i + L.nx * (j + L.ny * k); };
    for (int k = 0; k < L.nz; ++k)
      for (int j = 0; j < L.ny; ++j)
        for (int i = 0; i < L.nx; ++i) {
          const std::size_t c = L.Index(i, j, k);
          const int a = dense(i, j, k);
          A(a, a) = L.diag[c] > 0.0f ? double(L.diag[c]) : 1.0;
          if (i + 1 < L.nx) A(a, dense(i + 1, j, k)) = A(dense(i + 1, j, k), a) = -L.wx[c];
          if (j + 1 < L.ny) A(a, dense(i, j + 1, k)) = A(dense(i, j + 1, k), a) = -L.wy[c];
          if (k + 1 < L.nz) A(a, dense(i, j, k + 1)) = A(dense(i, j, k + 1), a) = -L.wz[c];
        }
    coarse_llt_.compute(A);
    coarse_rhs_.resize(n);
  }
  const std::size_t n0 = levels_.front().padded_size();
  r_.assign(n0, 0.0), z_.assign(n0, 0.0), p_.assign(n0, 0.0), ap_.assign(n0, 0.0);
  partial_.assign(std::size_t(nz), 0.0), partial2_.assign(std::size_t(nz), 0.0);
}

void PoissonMultigrid::ApplyLevel(const Level& L, const double* b, const double* x,
                                  double* y) const {
  (L.unit_weights ? ApplyKernel<true, double> : ApplyKernel<false, double>)(
      threads_, L.nx, L.ny, L.nz, L.sy, L.sz, L.wx.data(), L.wy.data(), L.wz.data(),
      L.diag.data(), b, x, y);
}

void PoissonMultigrid::Apply(const std::vector<double>& x, std::vector<double>& y) const {
  y.assign(levels_.front().padded_size(), 0.0);
  ApplyLevel(levels_.front(), nullptr, x.data(), y.data());
}

void PoissonMultigrid::Vcycle(int level) {
  Level& L = levels_[std::size_t(level)];
  if (level + 1 == int(levels_.size())) {
    for (int k = 0, a = 0; k < L.nz; ++k)
      for (int j = 0; j < L.ny; ++j)
        for (int i = 0; i < L.nx; ++i) coarse_rhs_[a++] = L.b[L.Index(i, j, k)];
    coarse_llt_.solveInPlace(coarse_rhs_);
    for (int k = 0, a = 0; k < L.nz; ++k)
      for (int j = 0; j < L.ny; ++j)
        for (int i = 0; i < L.nx; ++i) L.x[L.Index(i, j, k)] = float(coarse_rhs_[a++]);
    return;
  }
  auto smooth = [&](int color) {
    (L.unit_weights ? SmoothKernel<true> : SmoothKernel<false>)(
        threads_, L.nx, L.ny, L.nz, L.sy, L.sz, L.wx.data(), L.wy.data(), L.wz.data(),
        L.inv_diag.data(), L.b.data(), L.x.data(), color);
  };
  std::fill(L.x.begin(), L.x.end(), 0.0f);
  for (int s = 0; s < kSweeps; ++s) smooth(0), smooth(1);
  (L.unit_weights ? ApplyKernel<true, float> : ApplyKernel<false, float>)(
      threads_, L.nx, L.ny, L.nz, L.sy, L.sz, L.wx.data(), L.wy.data(), L.wz.data(),
      L.diag.data(), L.b.data(), L.x.data(), L.r.data());
  Level& C = levels_[std::size_t(level) + 1];
  {
    // Restriction R = P^T: a coarse cell gets the sum of its children's residuals.
    const std::size_t cells = std::size_t(C.nx) * C.ny * C.nz;
    const float* r = L.r.data();
    float* cb = C.b.data();
#pragma omp parallel for schedule(static) num_threads(threads_) \
    if (threads_ > 1 && cells > kParallelCells / 8)
    for (int K = 0; K < C.nz; ++K)
      for (int J = 0; J < C.ny; ++J)
        for (int I = 0; I < C.nx; ++I) {
          float sum = 0.0f;
          for (int k = 2 * K; k < std::min(2 * K + 2, L.nz); ++k)
            for (int j = 2 * J; j < std::min(2 * J + 2, L.ny); ++j)
              for (int i = 2 * I; i < std::min(2 * I + 2, L.nx); ++i) sum += r[L.Index(i, j, k)];
          cb[C.Index(I, J, K)] = sum;
        }
  }
  Vcycle(level + 1);
  {
    // Piecewise-constant prolongation P, over-weighted.
    const std::size_t cells = std::size_t(L.nx) * L.ny * L.nz;
    const float* cx = C.x.data();
    float* x = L.x.data();
    const float weight = float(kCoarseWeight);
#pragma omp parallel for schedule(static) num_threads(threads_) \
    if (threads_ > 1 && cells > kParallelCells)
    for (int k = 0; k < L.nz; ++k)
      for (int j = 0; j < L.ny; ++j) {
        const std::size_t row = L.Index(0, j, k);
        const std::size_t crow = C.Index(0, j / 2, k / 2);
        for (int i = 0; i < L.nx; ++i)
          x[row + std::size_t(i)] += weight * cx[crow + std::size_t(i / 2)];
      }
  }
  for (int s = 0; s < kSweeps; ++s) smooth(1), smooth(0);
}

void PoissonMultigrid::Precondition(const std::vector<double>& r, std::vector<double>& z) {
  Level& L = levels_.front();
  for (std::size_t c = 0; c < r.size(); ++c) L.b[c] = float(r[c]);
  Vcycle(0);
  z.resize(L.padded_size());
  for (std::size_t c = 0; c < z.size(); ++c) z[c] = L.x[c];
}

PoissonMultigrid::Result PoissonMultigrid::Solve(const std::vector<double>& b,
                                                 std::vector<double>& q, double tolerance,
                                                 int max_iterations) {
  Level& L = levels_.front();
  const int nz = L.nz;
  const std::size_t sz = L.sz;
  double* partial = partial_.data();
  double* partial2 = partial2_.data();
  // Sums per z slice (whole padded slices: ghosts are 0), then serially, in a fixed order:
  // the result does not depend on the number of threads.
  auto serial_sum = [nz](const double* p) {
    double s = 0.0;
    for (int k = 0; k < nz; ++k) s += p[k];
    return s;
  };
  const double* bp = b.data();
  double* qp = q.data();
  double* r = r_.data();
  double* z = z_.data();
  double* p = p_.data();
  double* ap = ap_.data();
  float* b0 = L.b.data();  // the V-cycle's right-hand side (float copy of r)
  const float* x0 = L.x.data();  // the V-cycle's result
  const int threads = threads_;
  auto norm2 = [&](const double* v) {
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (int k = 0; k < nz; ++k) {
      double s = 0.0;
      const std::size_t begin = sz * std::size_t(k + 1), end = begin + sz;
      for (std::size_t c = begin; c < end; ++c) s += v[c] * v[c];
      partial[k] = s;
    }
    return serial_sum(partial);
  };

  Result result;
  const double b_norm = std::sqrt(norm2(bp));
  if (!(b_norm > 0.0)) {
    std::fill(q.begin(), q.end(), 0.0);
    return result;
  }
  ApplyLevel(L, bp, qp, r);
  double rel = std::sqrt(norm2(r)) / b_norm;
  int it = 0;
  if (rel > tolerance) {
    for (std::size_t c = 0; c < r_.size(); ++c) b0[c] = float(r[c]);
    Vcycle(0);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (int k = 0; k < nz; ++k) {
      double s = 0.0;
      const std::size_t begin = sz * std::size_t(k + 1), end = begin + sz;
      for (std::size_t c = begin; c < end; ++c) {
        z[c] = x0[c];
        p[c] = z[c];
        s += r[c] * z[c];
      }
      partial[k] = s;
    }
    double rz = serial_sum(partial);
    while (it < max_iterations) {
      ++it;
      ApplyLevel(L, nullptr, p, ap);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
      for (int k = 0; k < nz; ++k) {
        double s = 0.0;
        const std::size_t begin = sz * std::size_t(k + 1), end = begin + sz;
        for (std::size_t c = begin; c < end; ++c) s += p[c] * ap[c];
        partial[k] = s;
      }
      const double pap = serial_sum(partial);
      if (!(pap > 0.0)) break;  // breakdown (only at round-off level): stop, report residual
      const double alpha = rz / pap;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
      for (int k = 0; k < nz; ++k) {
        double s = 0.0;
        const std::size_t begin = sz * std::size_t(k + 1), end = begin + sz;
        for (std::size_t c = begin; c < end; ++c) {
          qp[c] += alpha * p[c];
          r[c] -= alpha * ap[c];
          b0[c] = float(r[c]);
          s += r[c] * r[c];
        }
        partial[k] = s;
      }
      rel = std::sqrt(serial_sum(partial)) / b_norm;
      if (rel <= tolerance) break;
      Vcycle(0);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
      for (int k = 0; k < nz; ++k) {
        double s = 0.0, s2 = 0.0;
        const std::size_t begin = sz * std::size_t(k + 1), end = begin + sz;
        for (std::size_t c = begin; c < end; ++c) {
          z[c] = x0[c];
          s += r[c] * z[c];
          s2 += z[c] * ap[c];
        }
        partial[k] = s;
        partial2[k] = s2;
      }
      const double rz_new = serial_sum(partial);
      const double zap = serial_sum(partial2);
      // Flexible (Polak-Ribiere) beta = z_new . (r_new - r_old) / rz_old, with
      // r_new - r_old = -alpha A p.
      const double beta = (rz_new - alpha * zap) / rz;
      rz = rz_new;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
      for (int k = 0; k < nz; ++k) {
        const std::size_t begin = sz * std::size_t(k + 1), end = begin + sz;
        for (std::size_t c = begin; c < end; ++c) p[c] = z[c] + beta * p[c];
      }
    }
  }
  // Report the true residual, not the recurrence.
  ApplyLevel(L, bp, qp, r);
  result.iterations = it;
  result.relative_residual = std::sqrt(norm2(r)) / b_norm;
  result.converged = result.relative_residual <= tolerance;
  return result;
}

}  // namespace tomofluid::recon
