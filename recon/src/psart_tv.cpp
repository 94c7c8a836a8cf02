// PSART inside Chambolle-Pock for TV-regularised reconstruction (see SolvePsartTv in sart.hpp).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

#include "finite_differences.hpp"
#include "sart_system.hpp"
#include "tomofluid/recon/sart.hpp"

namespace tomofluid::recon {

namespace {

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
};

double TotalVariation(const PaddedGrid& pg, const std::vector<float>& x) {
  double tv = 0.0;
#pragma omp parallel for reduction(+ : tv) schedule(static)
  for (int py = 1; py <= pg.ny; ++py)
    for (int pz = 1; pz <= pg.nz; ++pz)
      for (int px = 1; px <= pg.nx; ++px) {
        float g[3];
        pg.Gradient(x.data(), py, pz, px, px + pg.sz * pz + pg.sy * py, g);
        tv += std::sqrt(double(g[0]) * g[0] + double(g[1]) * g[1] + double(g[2]) * g[2]);
      }
  return tv;
}

}  // namespace

Volume SolvePsartTv(const Projector& projector, const std::vector<cv::Mat>& images,
                    const SartOptions& options, const std::vector<uint8_t>* free_mask,
                    SolveReport* report, const Volume* initial, const SweepCallback& on_sweep) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  const auto t_start = std::chrono::steady_clock::now();
  const Grid& grid = projector.grid();
  const int num_views = projector.num_views();
  const detail::SartSystem sys =
      detail::BuildSartSystem(projector, images, free_mask, options, "SolvePsartTv");
  const std::size_t np = sys.np;
  std::vector<float> x = detail::InitialPadded(projector, sys, initial);
  SolveReport local;
  SolveReport& rep = report ? *report : local;
  rep = SolveReport{};
  if (sys.data_norm2 == 0.0) {
    rep.stop_reason = "zero_data";
    return Volume(grid);
  }

  // gamma from the mean ray length through the free voxels; alpha from the density scale.
  double row_total = 0.0, density_scale = 0.0;
  int64_t rows = 0;
  for (int v = 0; v < num_views; ++v) {
    const float* b = sys.data[v].ptr<float>();
    for (std::size_t i = 0; i < sys.row_sum[v].size(); ++i)
      if (sys.inv_row[v][i] > 0.0f) {
        row_total += sys.row_sum[v][i];
        ++rows;
        density_scale = std::max(density_scale, double(b[i]) / sys.row_sum[v][i]);
      }
  }
  const float gamma = rows > 0 ? float(options.tv_softness * row_total / double(rows)) : 0.0f;
  const float alpha = float(options.tv_weight * density_scale);
  // Chambolle-Pock steps: |grad|^2 <= 12 for 3-D forward differences, so sigma tau 12 <= 1.
  const float tau = 1.0f, sigma = 1.0f / (12.0f * tau);
  const float relax = float(options.relaxation);
  std::vector<std::vector<float>> inv_soft(num_views), accumulator(num_views), ray(num_views);
  for (int v = 0; v < num_views; ++v) {
    inv_soft[v] = sys.row_sum[v];
    for (std::size_t i = 0; i < inv_soft[v].size(); ++i)
      inv_soft[v][i] = sys.inv_row[v][i] > 0.0f ? sys.weight[v] / (sys.row_sum[v][i] + gamma) : 0.0f;
    accumulator[v].assign(inv_soft[v].size(), 0.0f);
    ray[v].resize(inv_soft[v].size());
  }

  const PaddedGrid pg(grid);
  std::vector<float> p0(np, 0.0f), p1(np, 0.0f), p2(np, 0.0f);
  float* const p[3] = {p0.data(), p1.data(), p2.data()};
  const float* const pc[3] = {p0.data(), p1.data(), p2.data()};
  std::vector<float> x_bar = x, x_old(np), update(np, 0.0f);
  const std::vector<float>& free = sys.free_padded;
  rep.stop_reason = "iterations";
  for (int it = 0; it < options.iterations; ++it) {
    // Dual step: p <- project_{|p| <= alpha}(p + sigma grad x_bar).
    pg.ForEachVoxel([&](int py, int pz, int px, std::ptrdiff_t i) {
      float g[3];
      pg.Gradient(x_bar.data(), py, pz, px, i, g);
      const float q0 = p[0][i] + sigma * g[0], q1 = p[1][i] + sigma * g[1],
                  q2 = p[2][i] + sigma * g[2];
      const float norm = std::sqrt(q0 * q0 + q1 * q1 + q2 * q2);
      const float shrink = norm > alpha ? alpha / norm : 1.0f;
      p[0][i] = q0 * shrink;
      p[1][i] = q1 * shrink;
      p[2][i] = q2 * shrink;
    });
    // Primal step: z = x - tau grad^T p = x + tau div p, then one PSART sweep from z.
    x_old = x;
    pg.ForEachVoxel([&](int py, int pz, int px, std::ptrdiff_t i) {
      x[i] = (x_old[i] + tau * pg.Divergence(pc, py, pz, px, i)) * free[i];
    });
    double res2 = 0.0;
    for (int v = 0; v < num_views; ++v) {
      const std::size_t n = ray[v].size();
      float* t = ray[v].data();
      projector.ForwardPadded(x, v, t);
      const float* b = sys.data[v].ptr<float>();
      float* r = accumulator[v].data();
      const float* w = inv_soft[v].data();
      double view_res2 = 0.0;
#pragma omp parallel for reduction(+ : view_res2) schedule(static)
      for (std::size_t i = 0; i < n; ++i) {
        const float diff = b[i] - t[i];
        view_res2 += double(diff) * diff;
        t[i] = (diff - gamma * r[i]) * w[i];
        r[i] += relax * t[i];
      }
      res2 += view_res2;
      projector.BackwardPadded(t, v, &update);
      const float* scale = sys.step_scale[v].data();
      const bool clamp = options.nonnegative;
#pragma omp parallel for schedule(static)
      for (std::size_t i = 0; i < np; ++i) {
        float value = x[i] + scale[i] * update[i];
        update[i] = 0.0f;
        x[i] = clamp ? std::max(value, 0.0f) : value;
      }
    }
    double change2 = 0.0, norm2 = 0.0;
#pragma omp parallel for reduction(+ : change2, norm2) schedule(static)
    for (std::size_t i = 0; i < np; ++i) {
      const double d = double(x[i]) - x_old[i];
      change2 += d * d;
      norm2 += double(x[i]) * x[i];
      x_bar[i] = 2.0f * x[i] - x_old[i];
    }
    rep.total_variation.push_back(TotalVariation(pg, x));
    if (detail::RecordSweep(it, res2, change2, norm2, sys, options, on_sweep, &rep)) break;
  }
  return detail::FinishSolve(projector, x, t_start, &rep);
}

}  // namespace tomofluid::recon
