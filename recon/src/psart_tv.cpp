// PSART inside Chambolle-Pock for TV-regularised reconstruction (see SolvePsartTv in sart.hpp).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>

#include "finite_differences.hpp"
#include "sart_system.hpp"
#include "tomofluid/recon/primal_dual.hpp"
#include "tomofluid/recon/sart.hpp"

namespace tomofluid::recon {

PrimalDualSteps PsartTvSteps(int anchors) {
  PrimalDualSteps s;
  s.tau = 1.0;
  s.sigma_tv = (anchors > 0 ? 0.5 : 1.0) / (12.0 * s.tau);
  s.sigma_anchor = anchors > 0 ? 0.5 / (anchors * s.tau) : 0.0;
  return s;
}

double GradientNormSquared(const Grid& grid, int iterations) {
  const detail::PaddedGrid pg(grid);
  const std::size_t np = std::size_t(grid.nx + 2) * (grid.ny + 2) * (grid.nz + 2);
  std::vector<float> x(np, 0.0f), p0(np, 0.0f), p1(np, 0.0f), p2(np, 0.0f);
  float* const p[3] = {p0.data(), p1.data(), p2.data()};
  const float* const pc[3] = {p0.data(), p1.data(), p2.data()};
  // A start with a component along every eigenvector: a deterministic pseudo-random field.
  uint32_t state = 12345u;
  for (int py = 1; py <= grid.ny; ++py)
    for (int pz = 1; pz <= grid.nz; ++pz)
      for (int px = 1; px <= grid.nx; ++px) {
        state = state * 1664525u + 1013904223u;
        x[px + pg.sz * pz + pg.sy * py] = float(state >> 8) / float(1u << 24) - 0.5f;
      }
  double eigenvalue = 0.0;
  for (int it = 0; it < iterations; ++it) {
    double norm2 = 0.0;
    for (float v : x) norm2 += double(v) * v;
    if (norm2 == 0.0) return 0.0;  // a 1x1x1 grid: grad is zero
    const float inv = float(1.0 / std::sqrt(norm2));
    for (float& v : x) v *= inv;
    pg.ForEachVoxel([&](int py, int pz, int px, std::ptrdiff_t i) {
      float g[3];
      pg.Gradient(x.data(), py, pz, px, i, g);
      p[0][i] = g[0], p[1][i] = g[1], p[2][i] = g[2];
    });
    // x <- grad^T grad x = -div(grad x); the Rayleigh quotient is |grad x|^2 for unit x.
    double rayleigh = 0.0;
    for (std::size_t i = 0; i < np; ++i)
      rayleigh += double(p0[i]) * p0[i] + double(p1[i]) * p1[i] + double(p2[i]) * p2[i];
    eigenvalue = rayleigh;
    pg.ForEachVoxel([&](int py, int pz, int px, std::ptrdiff_t i) {
      x[i] = -pg.Divergence(pc, py, pz, px, i);
    });
  }
  return eigenvalue;
}

Volume SolvePsartTv(const Projector& projector, const std::vector<cv::Mat>& images,
                    const SartOptions& options, const std::vector<uint8_t>* free_mask,
                    SolveReport* report, const Volume* initial, const SweepCallback& on_sweep,
                    const std::vector<AnchorTerm>& anchors) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  for (const AnchorTerm& a : anchors)
    if (!a.target || !(a.target->grid == projector.grid()) || !(a.weight > 0.0) ||
        !std::isfinite(a.weight))
      throw std::invalid_argument(
          "SolvePsartTv: an anchor term needs a target on the projector's grid and a finite "
          "weight > 0");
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
  const double density_scale = sys.density_scale;
  const float gamma = sys.rows > 0 ? float(options.tv_softness * sys.row_total / double(sys.rows)) : 0.0f;
  const float alpha = float(options.tv_weight * density_scale);
  // Chambolle-Pock steps: |grad|^2 <= 12 for 3-D forward differences and |I|^2 = 1, so with
  // tau = 1 the condition sigma * 12 + sum of the anchors' sigma_k <= 1 holds.
  const PrimalDualSteps steps = PsartTvSteps(int(anchors.size()));
  const float tau = float(steps.tau), sigma = float(steps.sigma_tv),
              sigma_anchor = float(steps.sigma_anchor);
  struct AnchorState {
    std::vector<float> target, dual;
    float weight;
    bool l1;
  };
  std::vector<AnchorState> anchor(anchors.size());
  for (std::size_t k = 0; k < anchors.size(); ++k) {
    anchor[k].target = detail::InitialPadded(projector, sys, anchors[k].target);
    anchor[k].dual.assign(np, 0.0f);
    anchor[k].l1 = anchors[k].l1;
    anchor[k].weight = float(anchors[k].l1 ? anchors[k].weight * density_scale : anchors[k].weight);
  }
  const float relax = float(options.relaxation);
  std::vector<std::vector<float>> inv_soft(num_views), accumulator(num_views), ray(num_views);
  for (int v = 0; v < num_views; ++v) {
    inv_soft[v] = sys.row_sum[v];
    for (std::size_t i = 0; i < inv_soft[v].size(); ++i)
      inv_soft[v][i] = sys.inv_row[v][i] > 0.0f ? sys.weight[v] / (sys.row_sum[v][i] + gamma) : 0.0f;
    accumulator[v].assign(inv_soft[v].size(), 0.0f);
    ray[v].resize(inv_soft[v].size());
  }

  const detail::PaddedGrid pg(grid);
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
    // Anchors: q <- project_{|q| <= w}(q + s (x_bar - c)) for L1, the prox of the conjugate of
    // w |. - c|^2 for L2: q <- (q + s (x_bar - c)) / (1 + s / (2 w)).
    for (AnchorState& a : anchor) {
      const float s = sigma_anchor, w = a.weight, l2_scale = 1.0f / (1.0f + s / (2.0f * w));
      float* q = a.dual.data();
      const float* c = a.target.data();
#pragma omp parallel for schedule(static)
      for (std::size_t i = 0; i < np; ++i) {
        const float v = q[i] + s * (x_bar[i] - c[i]);
        q[i] = a.l1 ? std::clamp(v, -w, w) : v * l2_scale;
      }
    }
    // Primal step: z = x - tau K^T y = x + tau (div p - sum q), then one PSART sweep from z.
    x_old = x;
    pg.ForEachVoxel([&](int py, int pz, int px, std::ptrdiff_t i) {
      float kt = -pg.Divergence(pc, py, pz, px, i);
      for (const AnchorState& a : anchor) kt += a.dual[i];
      x[i] = (x_old[i] - tau * kt) * free[i];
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
    rep.total_variation.push_back(pg.TotalVariation(x.data()));
    if (detail::RecordSweep(it, res2, change2, norm2, sys, options, on_sweep, &rep)) break;
  }
  return detail::FinishSolve(projector, x, t_start, &rep);
}

}  // namespace tomofluid::recon
