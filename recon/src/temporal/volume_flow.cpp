#include "tomofluid/recon/volume_flow.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <stdexcept>

#include <fmt/format.h>
#include <omp.h>

#include "numerics/conjugate_gradient.hpp"
#include "numerics/finite_differences.hpp"
#include "temporal/volume_flow_simd.hpp"
#include "tomofluid/recon/poisson_multigrid.hpp"
#include "tomofluid/recon/primal_dual.hpp"

namespace tomofluid::recon {

std::string VolumeFlowOptions::Check() const {
  if (!(lambda > 0.0 && lambda <= 1e6))
    return fmt::format("VolumeFlowOptions::lambda = {}, expected in (0, 1e6]", lambda);
  if (!(theta > 0.0 && theta <= 10.0))
    return fmt::format("VolumeFlowOptions::theta = {}, expected in (0, 10]", theta);
  if (!(zeta >= 0.0 && zeta <= 1e6))
    return fmt::format("VolumeFlowOptions::zeta = {}, expected in [0, 1e6]", zeta);
  if (!(still_below >= 0.0 && still_below <= 1.0))
    return fmt::format("VolumeFlowOptions::still_below = {}, expected in [0, 1]", still_below);
  if (levels < 1 || levels > 16)
    return fmt::format("VolumeFlowOptions::levels = {}, expected in [1, 16]", levels);
  if (min_level_size < 2)
    return fmt::format("VolumeFlowOptions::min_level_size = {}, expected >= 2", min_level_size);
  if (finest_level < 0 || finest_level > 15)
    return fmt::format("VolumeFlowOptions::finest_level = {}, expected in [0, 15]", finest_level);
  if (warps < 1 || iterations < 1)
    return fmt::format("VolumeFlowOptions: warps = {} and iterations = {} must be >= 1", warps,
                       iterations);
  return {};
}

namespace {

// Explicit sub-steps of the divergence penalty per iteration at most (see SolveLevel).
constexpr int kDivergenceMaxSubsteps = 16;

// One scalar field on an nx x ny x nz grid, x fastest (Grid::Index order).
struct Dims {
  int n[3];
  std::size_t size() const { return std::size_t(n[0]) * n[1] * n[2]; }
  std::ptrdiff_t stride(int a) const { return a == 0 ? 1 : a == 1 ? n[0] : std::ptrdiff_t(n[0]) * n[1]; }
};

using Field = std::vector<float>;

// f at (x, y, z) in voxel coordinates, trilinear, coordinates clamped to the grid.
float Sample(const Field& f, const Dims& d, float x, float y, float z) {
  const float c[3] = {std::clamp(x, 0.0f, float(d.n[0] - 1)), std::clamp(y, 0.0f, float(d.n[1] - 1)),
                      std::clamp(z, 0.0f, float(d.n[2] - 1))};
  int i[3];
  float w[3];
  for (int a = 0; a < 3; ++a) {
    i[a] = std::min(int(c[a]), std::max(d.n[a] - 2, 0));
    w[a] = c[a] - float(i[a]);
  }
  const std::ptrdiff_t sx = d.n[0] > 1 ? 1 : 0, sy = d.n[1] > 1 ? d.stride(1) : 0,
                       sz = d.n[2] > 1 ? d.stride(2) : 0;
  const float* p = f.data() + i[0] + d.stride(1) * i[1] + d.stride(2) * i[2];
  auto lerp = [](float a, float b, float t) { return a + t * (b - a); };
  const float c00 = lerp(p[0], p[sx], w[0]), c10 = lerp(p[sy], p[sy + sx], w[0]);
  const float c01 = lerp(p[sz], p[sz + sx], w[0]), c11 = lerp(p[sz + sy], p[sz + sy + sx], w[0]);
  return lerp(lerp(c00, c10, w[1]), lerp(c01, c11, w[1]), w[2]);
}

// Runs f(ix, iy, iz, index) over the grid, z slices in parallel.
template <typename F>
void ForEach(const Dims& d, F&& f) {
#pragma omp parallel for schedule(static)
  for (int iz = 0; iz < d.n[2]; ++iz)
    for (int iy = 0; iy < d.n[1]; ++iy)
      for (int ix = 0; ix < d.n[0]; ++ix)
        f(ix, iy, iz, std::size_t(ix) + std::size_t(d.n[0]) * (iy + std::size_t(d.n[1]) * iz));
}

// Forward difference along axis a at (coords, i), 0 at the last voxel (Neumann).
inline float ForwardDiff(const Field& f, const Dims& d, const int c[3], std::size_t i, int a) {
  return detail::ForwardDifference(f.data(), std::ptrdiff_t(i), d.stride(a), c[a], d.n[a]);
}
// -(adjoint of ForwardDiff) along a: the backward difference with Neumann ends.
inline float BackwardDiv(const Field& p, const Dims& d, const int c[3], std::size_t i, int a) {
  return detail::BackwardDivergence(p.data(), std::ptrdiff_t(i), d.stride(a), c[a], d.n[a]);
}

using Vec3Field = std::array<Field, 3>;

void DivergenceInto(const Vec3Field& u, const Dims& d, Field* div) {
  div->resize(d.size());
  ForEach(d, [&](int ix, int iy, int iz, std::size_t i) {
    const int c[3] = {ix, iy, iz};
    (*div)[i] = BackwardDiv(u[0], d, c, i, 0) + BackwardDiv(u[1], d, c, i, 1) +
                BackwardDiv(u[2], d, c, i, 2);
  });
}

Field Divergence(const Vec3Field& u, const Dims& d) {
  Field div;
  DivergenceInto(u, d, &div);
  return div;
}

// The divergence penalty's proximal (implicit) step, for weights too large for explicit
// sub-steps: u <- argmin_w 1/2 |w - u|^2 + s/2 |div w|^2, i.e. (I + s D^T D) u_new = u with
// D = Divergence (D^T = -grad). By the Woodbury identity u_new = u + grad q, where
// (I/s - div grad) q = div u: a shifted Neumann Poisson problem on the flow's own difference
// operators, solved by conjugate gradients warm-started from the previous call's q (the flow
// changes little between iterations). As s grows, div u_new = q / s -> 0: the projection onto
// divergence-free fields.
class DivergenceProx {
 public:
  DivergenceProx(const Dims& d, double s) : d_(d), inv_s_(1.0 / s), q_(d.size(), 0.0f) {
    for (auto& f : grad_q_) f.resize(d.size());
  }

  void Apply(Vec3Field* u) {
    detail::ConjugateGradient([this](const Field& q, Field* y) { Operator(q, y); },
                              Divergence(*u, d_), &q_, kMaxIterations, kTolerance);
    ForEach(d_, [&](int ix, int iy, int iz, std::size_t i) {
      const int co[3] = {ix, iy, iz};
      for (int a = 0; a < 3; ++a) (*u)[a][i] += ForwardDiff(q_, d_, co, i, a);
    });
  }

 private:
  static constexpr double kTolerance = 1e-4;  // relative residual
  static constexpr int kMaxIterations = 500;

  // y = q / s - div grad q (grad q in a buffer kept across the CG iterations).
  void Operator(const Field& q, Field* y) {
    Vec3Field& g = grad_q_;
    ForEach(d_, [&](int ix, int iy, int iz, std::size_t i) {
      const int co[3] = {ix, iy, iz};
      for (int a = 0; a < 3; ++a) g[a][i] = ForwardDiff(q, d_, co, i, a);
    });
    DivergenceInto(g, d_, y);
    const float inv_s = float(inv_s_);
#pragma omp parallel for schedule(static)
    for (std::size_t i = 0; i < q.size(); ++i) (*y)[i] = inv_s * q[i] - (*y)[i];
  }

  Dims d_;
  double inv_s_;
  Field q_;
  Vec3Field grad_q_;
};

// Halves each side (rounding up) by averaging the voxels of each 2x2x2 block.
Field Downsample(const Field& f, const Dims& d, Dims* out) {
  for (int a = 0; a < 3; ++a) out->n[a] = (d.n[a] + 1) / 2;
  Field g(out->size());
  ForEach(*out, [&](int ix, int iy, int iz, std::size_t i) {
    double sum = 0.0;
    int count = 0;
    for (int dz = 0; dz < 2; ++dz)
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) {
          const int x = 2 * ix + dx, y = 2 * iy + dy, z = 2 * iz + dz;
          if (x >= d.n[0] || y >= d.n[1] || z >= d.n[2]) continue;
          sum += f[std::size_t(x) + std::size_t(d.n[0]) * (y + std::size_t(d.n[1]) * z)];
          ++count;
        }
    g[i] = float(sum / count);
  });
  return g;
}

// The coarse flow on the fine grid: sampled at the fine voxel centres, scaled by the size ratio.
Vec3Field Upsample(const Vec3Field& u, const Dims& coarse, const Dims& fine) {
  Vec3Field out;
  float ratio[3];
  for (int a = 0; a < 3; ++a) {
    out[a].resize(fine.size());
    ratio[a] = float(coarse.n[a]) / float(fine.n[a]);
  }
  if (coarse.n[0] < 2) {  // simd::Upsample loads x pairs
    ForEach(fine, [&](int ix, int iy, int iz, std::size_t i) {
      const float x = (ix + 0.5f) * ratio[0] - 0.5f, y = (iy + 0.5f) * ratio[1] - 0.5f,
                  z = (iz + 0.5f) * ratio[2] - 0.5f;
      for (int a = 0; a < 3; ++a) out[a][i] = Sample(u[a], coarse, x, y, z) / ratio[a];
    });
    return out;
  }
#pragma omp parallel for schedule(static)
  for (int iz = 0; iz < fine.n[2]; ++iz)
    for (int iy = 0; iy < fine.n[1]; ++iy) {
      const std::size_t row = std::size_t(fine.n[0]) * (iy + std::size_t(fine.n[1]) * iz);
      simd::UpsampleRow a{coarse.n[0], coarse.n[1], coarse.n[2], fine.n[0],
                          {ratio[0], ratio[1], ratio[2]},
                          (iy + 0.5f) * ratio[1] - 0.5f, (iz + 0.5f) * ratio[2] - 0.5f,
                          {u[0].data(), u[1].data(), u[2].data()},
                          {out[0].data() + row, out[1].data() + row, out[2].data() + row}};
      simd::Upsample(a);
    }
  return out;
}

using DualField = std::array<Vec3Field, 3>;  // p[c][a]: dual of flow component c, axis a

// SolveLevel's steps (1) and (2a) on one x row (simd::FlowPrimal): the thresholding of rho
// (linearised at u0, with the gradient g of the warped x1w) from u, and u_c = v_c + theta div p_c
// for every component, u updated in place (each voxel reads only its own u). The divergence's y
// and z terms are hi - lo with hi the dual's own row (zeros at the axis' last row) and lo the
// row before (zeros at the first): BackwardDivergence's value exactly (x - 0 = x, 0 - x = -x).
void PrimalRow(const Dims& d, int iy, int iz, std::size_t row, float lambda_theta, float theta,
               const Field& rho0, const Vec3Field& g,
               const DualField& p, const float* zeros, Vec3Field* u_io) {
  const std::ptrdiff_t sy = d.stride(1), sz = d.stride(2);
  const bool y_hi = iy + 1 < d.n[1], y_lo = iy > 0, z_hi = iz + 1 < d.n[2], z_lo = iz > 0;
  simd::FlowPrimalRow a;
  a.n = d.n[0];
  a.lambda_theta = lambda_theta;
  a.theta = theta;
  a.rho0 = rho0.data() + row;
  for (int c = 0; c < 3; ++c) {
    a.u[c] = (*u_io)[c].data() + row;
    a.g[c] = g[c].data() + row;
    a.px[c] = p[c][0].data() + row;
    const float* py = p[c][1].data() + row;
    const float* pz = p[c][2].data() + row;
    a.yh[c] = y_hi ? py : zeros;
    a.yl[c] = y_lo ? py - sy : zeros;
    a.zh[c] = z_hi ? pz : zeros;
    a.zl[c] = z_lo ? pz - sz : zeros;
  }
  simd::FlowPrimal(a);
}

// SolveLevel's step (2b) on one x row (simd::FlowDual): the dual projection
// p_c <- (p_c + tt grad u_c) / (1 + tt |grad u_c|) of every component (forward differences, 0
// across the last voxel).
void DualRow(const Dims& d, int iy, int iz, std::size_t row, float tt, const Vec3Field& u,
             DualField* p_io) {
  simd::FlowDualRow a;
  a.n = d.n[0];
  a.tt = tt;
  a.y_hi = iy + 1 < d.n[1];
  a.z_hi = iz + 1 < d.n[2];
  for (int c = 0; c < 3; ++c) {
    a.u = u[c].data() + row;
    a.uy = a.y_hi ? a.u + d.stride(1) : a.u;  // read only when y_hi
    a.uz = a.z_hi ? a.u + d.stride(2) : a.u;
    for (int k = 0; k < 3; ++k) a.p[k] = (*p_io)[c][k].data() + row;
    simd::FlowDual(a);
  }
}

struct WarpEnergy {
  double data = 0.0, tv = 0.0, divergence = 0.0;
};

// TV-L1 on one level from the initial flow u (updated in place).
// per_warp: where to add the energy after each warp (nullptr: not measured).
void SolveLevel(const Field& x0, const Field& x1, const Dims& d, const VolumeFlowOptions& o,
                Vec3Field* u_io, std::vector<WarpEnergy>* per_warp) {
  Vec3Field& u = *u_io;
  const std::size_t n = d.size();
  const float lambda_theta = float(o.lambda * o.theta), theta = float(o.theta);
  const float tau = float(kVolumeFlowDualStep), tt = tau / theta;
  // The penalty's step 2 theta zeta: explicit, split into sub-steps of at most 1/12 (stable:
  // the operator grad div has norm <= 12), up to kDivergenceMaxSubsteps of them. Beyond that
  // (zeta > 2.2 at theta 0.3), where sub-steps would grow without bound, the full sub-steps
  // and then the implicit step for the rest: continuous in zeta, and the projection in the limit.
  const double penalty_step = 2.0 * o.theta * o.zeta;
  const int explicit_substeps =
      o.zeta > 0.0 ? int(std::ceil(penalty_step / kDivergencePenaltyMaxStep)) : 0;
  const int div_substeps = std::min(explicit_substeps, kDivergenceMaxSubsteps);
  const double explicit_step = std::min(penalty_step, div_substeps * kDivergencePenaltyMaxStep);
  const float div_step = div_substeps > 0 ? float(explicit_step / div_substeps) : 0.0f;
  std::optional<DivergenceProx> prox;
  if (explicit_substeps > kDivergenceMaxSubsteps) prox.emplace(d, penalty_step - explicit_step);
  DualField p;
  for (auto& pc : p)
    for (auto& pa : pc) pa.assign(n, 0.0f);
  Vec3Field g, u0;
  const Field zeros(std::size_t(d.n[0]), 0.0f);
  for (auto& f : g) f.resize(n);
  Field x1w(n);
  for (int w = 0; w < o.warps; ++w) {
    u0 = u;
    // x1 warped by u0 and its gradient there (central differences of trilinear samples).
    if (d.n[0] >= 2) {
#pragma omp parallel for schedule(static)
      for (int iz = 0; iz < d.n[2]; ++iz)
        for (int iy = 0; iy < d.n[1]; ++iy) {
          const std::size_t row = std::size_t(d.n[0]) * (iy + std::size_t(d.n[1]) * iz);
          simd::FlowWarpRow a{d.n[0], d.n[1], d.n[2], iy, iz, x1.data(),
                              {u0[0].data() + row, u0[1].data() + row, u0[2].data() + row},
                              x1w.data() + row,
                              {g[0].data() + row, g[1].data() + row, g[2].data() + row}};
          simd::FlowWarp(a);
        }
    } else {  // a grid one voxel wide along x (simd::FlowWarp loads x pairs)
      ForEach(d, [&](int ix, int iy, int iz, std::size_t i) {
        const float qx = ix + u0[0][i], qy = iy + u0[1][i], qz = iz + u0[2][i];
        x1w[i] = Sample(x1, d, qx, qy, qz);
        g[0][i] = 0.5f * (Sample(x1, d, qx + 1, qy, qz) - Sample(x1, d, qx - 1, qy, qz));
        g[1][i] = 0.5f * (Sample(x1, d, qx, qy + 1, qz) - Sample(x1, d, qx, qy - 1, qz));
        g[2][i] = 0.5f * (Sample(x1, d, qx, qy, qz + 1) - Sample(x1, d, qx, qy, qz - 1));
      });
    }
    // The data term linearised at u0, rho(u) = x1w - x0 + g . (u - u0), as rho0 + g . u with
    // rho0 = x1w - x0 - g . u0 in x1w's place: the primal step reads one field for five.
    Field& rho0 = x1w;
#pragma omp parallel for schedule(static)
    for (std::size_t i = 0; i < n; ++i)
      rho0[i] = (x1w[i] - x0[i]) - (g[0][i] * u0[0][i] + g[1][i] * u0[1][i] + g[2][i] * u0[2][i]);
    auto rho = [&](std::size_t i, const Vec3Field& f) {
      return rho0[i] + (g[0][i] * f[0][i] + g[1][i] * f[1][i] + g[2][i] * f[2][i]);
    };
    for (int it = 0; it < o.iterations; ++it) {
      // (1) + (2): the thresholding v = argmin 1/(2 theta) |v - u|^2 + lambda |rho(v)| is
      // pointwise and feeds only u_c = v_c + theta div p_c (the ROF primal step of each
      // component), so v is never stored (PrimalRow); then the dual projection of every
      // component from grad u_c (DualRow; one division by the denominator, then three
      // products). The textbook's seven passes (v, then u_c and p_c component by component)
      // in the same order, rounded differently only by that division and by rho0, in one sweep
      // over memory: slice z - 1's duals right after slice z's primal step, while both are in
      // cache. That order is exact: the primal step of slice z reads the old duals of slices z
      // and z - 1 only, and the duals of slice z - 1 read u of slices z - 1 and z only. Each
      // thread sweeps a block of slices and takes its last slice's duals after the others'
      // primal steps (the next block's first slice reads that slice's old duals).
#pragma omp parallel
      {
        const int threads = omp_get_num_threads(), t = omp_get_thread_num();
        const int per = d.n[2] / threads, extra = d.n[2] % threads;
        const int z0 = t * per + std::min(t, extra), z1 = z0 + per + (t < extra ? 1 : 0);
        auto slice = [&](int iz, auto&& row_step) {
          for (int iy = 0; iy < d.n[1]; ++iy)
            row_step(iy, iz, std::size_t(d.n[0]) * (iy + std::size_t(d.n[1]) * iz));
        };
        auto primal = [&](int iy, int iz, std::size_t row) {
          PrimalRow(d, iy, iz, row, lambda_theta, theta, rho0, g, p, zeros.data(), &u);
        };
        auto dual = [&](int iy, int iz, std::size_t row) { DualRow(d, iy, iz, row, tt, u, &p); };
        for (int iz = z0; iz < z1; ++iz) {
          slice(iz, primal);
          if (iz > z0) slice(iz - 1, dual);
        }
#pragma omp barrier
        if (z1 > z0) slice(z1 - 1, dual);
      }
      // (3) Divergence penalty: u += 2 eta zeta grad(div u), the rest by its implicit step.
      for (int k = 0; k < div_substeps; ++k) {
        const Field div = Divergence(u, d);
        ForEach(d, [&](int ix, int iy, int iz, std::size_t i) {
          const int co[3] = {ix, iy, iz};
          for (int a = 0; a < 3; ++a) u[a][i] += div_step * ForwardDiff(div, d, co, i, a);
        });
      }
      if (prox) prox->Apply(&u);
    }
    if (!per_warp) continue;  // the energies are reported for the finest level only
    const Field div = Divergence(u, d);
    double data = 0.0, tv = 0.0, dv = 0.0;
#pragma omp parallel for reduction(+ : data, tv, dv) schedule(static)
    for (int iz = 0; iz < d.n[2]; ++iz)
      for (int iy = 0; iy < d.n[1]; ++iy)
        for (int ix = 0; ix < d.n[0]; ++ix) {
          const std::size_t i = std::size_t(ix) + std::size_t(d.n[0]) * (iy + std::size_t(d.n[1]) * iz);
          const int co[3] = {ix, iy, iz};
          data += std::abs(rho(i, u));
          for (int c = 0; c < 3; ++c) {
            const float gx = ForwardDiff(u[c], d, co, i, 0), gy = ForwardDiff(u[c], d, co, i, 1),
                        gz = ForwardDiff(u[c], d, co, i, 2);
            tv += std::sqrt(double(gx) * gx + double(gy) * gy + double(gz) * gz);
          }
          dv += double(div[i]) * div[i];
        }
    per_warp->push_back(WarpEnergy{data, tv, dv});
  }
}

Dims DimsOf(const Grid& g) { return Dims{{g.nx, g.ny, g.nz}}; }

// u <- u - grad q, A q = grad^T u = -div u, A = grad^T grad (+ the Dirichlet top).
void ProjectDivergenceFree(const Dims& d, Vec3Field* u) {
  PoissonMultigrid solver(d.n[0], d.n[1], d.n[2], omp_get_max_threads());
  const Field div = Divergence(*u, d);
  std::vector<double> b(solver.padded_size(), 0.0), q(solver.padded_size(), 0.0);
  ForEach(d, [&](int ix, int iy, int iz, std::size_t i) { b[solver.Index(ix, iy, iz)] = -div[i]; });
  solver.Solve(b, q, 1e-6, 200);
  Field qf(d.size());
  ForEach(d, [&](int ix, int iy, int iz, std::size_t i) { qf[i] = float(q[solver.Index(ix, iy, iz)]); });
  ForEach(d, [&](int ix, int iy, int iz, std::size_t i) {
    const int co[3] = {ix, iy, iz};
    for (int a = 0; a < 3; ++a) (*u)[a][i] -= ForwardDiff(qf, d, co, i, a);
  });
}

}  // namespace

VectorVolume ComputeVolumeFlow(const Volume& x0, const Volume& x1, const VolumeFlowOptions& options,
                               VolumeFlowReport* report) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  if (!(x0.grid == x1.grid) || x0.data.size() != x0.grid.size() || x1.data.size() != x1.grid.size())
    throw std::invalid_argument("ComputeVolumeFlow: the two volumes are on different grids");
  float scale = 0.0f;
  for (const Volume* v : {&x0, &x1})
    for (float value : v->data) {
      if (!std::isfinite(value)) throw std::invalid_argument("ComputeVolumeFlow: non-finite density");
      scale = std::max(scale, std::abs(value));
    }
  // Pyramid, finest first.
  std::vector<Dims> dims = {DimsOf(x0.grid)};
  std::vector<Field> p0 = {x0.data}, p1 = {x1.data};
  if (scale > 0.0f)
    for (Field* f : {&p0[0], &p1[0]})
      for (float& value : *f) value /= scale;
  while (int(dims.size()) < options.levels) {
    const Dims& d = dims.back();
    if ((d.n[0] + 1) / 2 < options.min_level_size || (d.n[1] + 1) / 2 < options.min_level_size ||
        (d.n[2] + 1) / 2 < options.min_level_size)
      break;
    Dims coarse;
    Field c0 = Downsample(p0.back(), d, &coarse);
    Field c1 = Downsample(p1.back(), d, &coarse);
    dims.push_back(coarse);
    p0.push_back(std::move(c0));
    p1.push_back(std::move(c1));
  }
  VolumeFlowReport local;
  VolumeFlowReport& rep = report ? *report : local;
  rep = VolumeFlowReport{};
  rep.levels_used = int(dims.size());
  const int finest = std::min(options.finest_level, int(dims.size()) - 1);
  rep.finest_level = finest;
  Vec3Field u;
  for (auto& f : u) f.assign(dims.back().size(), 0.0f);
  for (int level = int(dims.size()) - 1; level >= 0; --level) {
    if (level + 1 < int(dims.size())) u = Upsample(u, dims[level + 1], dims[level]);
    if (level < finest) continue;  // upsampled only
    std::vector<WarpEnergy> per_warp;
    // The energies only for a report (the finest solved level's, after each warp).
    SolveLevel(p0[level], p1[level], dims[level], options, &u,
               level == finest && report ? &per_warp : nullptr);
    for (const WarpEnergy& e : per_warp) {
      rep.data_term.push_back(e.data);
      rep.tv_term.push_back(e.tv);
      rep.divergence_term.push_back(e.divergence);
    }
  }
  if (options.project_divergence_free) ProjectDivergenceFree(dims[0], &u);
  VectorVolume out(x0.grid);
  const float still = float(options.still_below);  // p0, p1 are divided by their common peak
  for (std::size_t i = 0; i < x0.grid.size(); ++i) {
    const bool empty = still > 0.0f && std::max(p0[0][i], p1[0][i]) < still;
    for (int a = 0; a < 3; ++a) out.data[3 * i + a] = empty ? 0.0f : u[a][i];
  }
  return out;
}

Volume WarpByFlow(const Volume& x1, const VectorVolume& flow) {
  if (!(x1.grid == flow.grid)) throw std::invalid_argument("WarpByFlow: grids differ");
  const Dims d = DimsOf(x1.grid);
  Volume out(x1.grid);
  if (d.n[0] < 2) {  // simd::SampleByFlow loads x pairs
    ForEach(d, [&](int ix, int iy, int iz, std::size_t i) {
      out.data[i] = Sample(x1.data, d, ix + flow.data[3 * i], iy + flow.data[3 * i + 1],
                           iz + flow.data[3 * i + 2]);
    });
    return out;
  }
#pragma omp parallel for schedule(static)
  for (int iz = 0; iz < d.n[2]; ++iz)
    for (int iy = 0; iy < d.n[1]; ++iy) {
      const std::size_t row = std::size_t(d.n[0]) * (iy + std::size_t(d.n[1]) * iz);
      simd::SampleByFlow({d.n[0], d.n[1], d.n[2], iy, iz, x1.data.data(),
                          flow.data.data() + 3 * row, out.data.data() + row});
    }
  return out;
}

double MeanSquaredDivergence(const VectorVolume& flow, bool exclude_top_layer) {
  const Dims d = DimsOf(flow.grid);
  Vec3Field u;
  for (int a = 0; a < 3; ++a) {
    u[a].resize(d.size());
    for (std::size_t i = 0; i < d.size(); ++i) u[a][i] = flow.data[3 * i + a];
  }
  const Field div = Divergence(u, d);
  double sum = 0.0;
  std::size_t count = 0;
  for (std::size_t i = 0; i < div.size(); ++i) {
    const int iy = int((i / std::size_t(d.n[0])) % std::size_t(d.n[1]));
    if (exclude_top_layer && iy == d.n[1] - 1) continue;
    sum += double(div[i]) * div[i];
    ++count;
  }
  return count > 0 ? sum / double(count) : 0.0;
}

}  // namespace tomofluid::recon
