// Split-Bregman TV reconstruction, the Getreuer baseline (see SolveSplitBregmanTv in sart.hpp).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "numerics/conjugate_gradient.hpp"
#include "numerics/finite_differences.hpp"
#include "solvers/sart_system.hpp"
#include "tomofluid/recon/sart.hpp"

namespace tomofluid::recon {

namespace {

using Field = std::vector<float>;

// ray *= W_v, the data term's weight of each ray of view v (inv_row: the view's weight over the
// ray's row sum, 0 on rays that miss the free voxels).
void WeighRays(const detail::SartSystem& sys, int v, Field* ray) {
  const float* wv = sys.inv_row[v].data();
  for (std::size_t i = 0; i < ray->size(); ++i) (*ray)[i] *= wv[i];
}

// A^T W b, the data's part of every right-hand side. ray: per view, scratch of the view's size.
Field DataRhs(const Projector& projector, const detail::SartSystem& sys,
              std::vector<Field>* ray) {
  Field rhs_data(sys.np, 0.0f);
  for (int v = 0; v < projector.num_views(); ++v) {
    Field& r = (*ray)[v];
    const float* b = sys.data[v].ptr<float>();
    r.assign(b, b + r.size());
    WeighRays(sys, v, &r);
    projector.BackwardPadded(r.data(), v, &rhs_data);
  }
  return rhs_data;
}

// The squared residual of `result` (b - A result over every view).
double SquaredResidual(const Projector& projector, const detail::SartSystem& sys,
                       const Field& result, std::vector<Field>* ray) {
  double res2 = 0.0;
  for (int v = 0; v < projector.num_views(); ++v) {
    Field& r = (*ray)[v];
    projector.ForwardPadded(result, v, r.data());
    const float* b = sys.data[v].ptr<float>();
    for (std::size_t i = 0; i < r.size(); ++i) res2 += double(b[i] - r[i]) * (b[i] - r[i]);
  }
  return res2;
}

}  // namespace

Volume SolveSplitBregmanTv(const Projector& full_projector, const std::vector<cv::Mat>& images,
                           const SplitBregmanTvOptions& options,
                           const std::vector<uint8_t>* free_mask, SolveReport* report,
                           const Volume* initial, const SweepCallback& on_sweep,
                           const IterateCallback& on_iterate) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  const auto t_start = std::chrono::steady_clock::now();
  // Split Bregman takes no SART steps: the relaxation (of step_scale, unused here) is moot.
  const detail::SartSystem sys = detail::BuildSartSystem(
      full_projector, images, free_mask, options, 1.0, false, "SolveSplitBregmanTv");
  const detail::SolveProjector solve_projector(full_projector, sys, free_mask != nullptr);
  const Projector& projector = solve_projector.get();
  const Grid& grid = projector.grid();
  const int num_views = projector.num_views();
  const std::size_t np = sys.np;
  Field x = detail::InitialPadded(projector, sys, initial);
  SolveReport local;
  SolveReport& rep = report ? *report : local;
  rep = SolveReport{};
  if (sys.data_norm2 == 0.0 || sys.free_voxels == 0.0) {
    rep.stop_reason = "zero_data";
    return Volume(grid);
  }
  // alpha = threshold * lambda = tv_weight * density scale * column scale * weight_scale: the
  // column scale counts each view at its weight, and weight_scale divides those weights by their
  // largest where it is above 1, so lambda follows the data term's curvature.
  const float lambda = float(options.bregman_penalty * sys.column_scale * sys.weight_scale);
  const float threshold =
      float(options.tv_weight * sys.density_scale / options.bregman_penalty);
  // x >= 0 is split off too (w = x, w >= 0, with its own scaled multiplier f), at the penalty mu.
  // Clamping x after the inexact x-solve instead is no step of the splitting: on the noisy ball +
  // box of the tests it settled 0.1 % higher in energy (636.98 against 636.15, 100 iterations).
  const float mu = options.nonnegative ? lambda : 0.0f;
  const Field& free = sys.free_padded;
  const detail::PaddedGrid pg(grid);
  std::vector<Field> ray(num_views);
  for (int v = 0; v < num_views; ++v) ray[v].resize(sys.inv_row[v].size());

  // Every per-voxel pass runs over the free voxels and their neighbours only (VoxelDomain):
  // x, w, f, d, e, rhs and CG's vectors stay zero outside, where the regularisers' stencils then
  // read zeros, as the whole grid's passes would.
  const detail::VoxelDomain dom(pg, free);
  using Edges = detail::PaddedGrid::Edges;
  // out = P (A^T W A + lambda grad^T grad + mu I) P in, with grad^T = -div: the data term view
  // by view, then the regularisers and the restriction to the free voxels in one pass, from in's
  // stencil. Outside the domain out is not read (the back-projection leaves sums there).
  auto apply = [&](const Field& in, Field* out) {
    float* o = out->data();
    dom.ForEachRange([&](std::ptrdiff_t b, std::ptrdiff_t e) { std::fill(o + b, o + e, 0.0f); });
    for (int v = 0; v < num_views; ++v) {
      projector.ForwardPadded(in, v, ray[v].data());
      WeighRays(sys, v, &ray[v]);
      projector.BackwardPadded(ray[v].data(), v, out);
    }
    const float* xi = in.data();
    dom.ForEachVoxelSimd([&](std::ptrdiff_t i, const Edges& edges) {
      o[i] = (o[i] - lambda * pg.DivGrad(xi, i, edges) + mu * xi[i]) * free[i];
    });
  };
  // A^T W b, fixed.
  const Field rhs_data = DataRhs(projector, sys, &ray);
  Field d0(np, 0.0f), d1(np, 0.0f), d2(np, 0.0f), e0(np, 0.0f), e1(np, 0.0f), e2(np, 0.0f);
  float* const d[3] = {d0.data(), d1.data(), d2.data()};
  float* const e[3] = {e0.data(), e1.data(), e2.data()};
  Field rhs(np, 0.0f), x_old(np, 0.0f), w, f;
  if (options.nonnegative) {
    w = x;
    for (float& value : w) value = std::max(value, 0.0f);
    f.assign(np, 0.0f);
  }
  // The iterate reported (and returned) is the nonnegative one.
  const Field& result = options.nonnegative ? w : x;
  detail::CgScratch cg;
  rep.stop_reason = "iterations";
  for (int it = 0; it < options.iterations; ++it) {
    // rhs = A^T W b + lambda grad^T (d - e) + mu (w - f) = A^T W b - lambda div (d - e) + ...
    dom.ForEachVoxelSimd([&](std::ptrdiff_t i, const Edges& edges) {
      auto axis = [&](int c, std::ptrdiff_t s, bool lo, bool hi) {  // BackwardDivergence of d - e
        return (hi ? d[c][i] - e[c][i] : 0.0f) - (lo ? d[c][i - s] - e[c][i - s] : 0.0f);
      };
      const float div = axis(0, 1, edges.x_lo, edges.x_hi) + axis(1, pg.sy, edges.y_lo, edges.y_hi) +
                        axis(2, pg.sz, edges.z_lo, edges.z_hi);
      const float split = mu > 0.0f ? mu * (w[i] - f[i]) : 0.0f;
      rhs[i] = (rhs_data[i] - lambda * div + split) * free[i];
    });
    if (!options.nonnegative) dom.ForEachIndex([&](std::size_t i) { x_old[i] = x[i]; });
    detail::ConjugateGradient(dom, apply, rhs, &x, options.bregman_cg_iterations, 0.0, &cg);
    // w = max(x + f, 0), f += x - w; and the change of the iterate reported.
    double change2 = 0.0, norm2 = 0.0;
    const std::vector<detail::VoxelDomain::Run>& runs = dom.runs();
#pragma omp parallel for reduction(+ : change2, norm2) schedule(static)
    for (int c = 0; c < dom.chunks(); ++c)
      for (std::size_t k = dom.ChunkBegin(c); k < dom.ChunkBegin(c + 1); ++k)
        for (std::ptrdiff_t i = runs[k].row + runs[k].x_begin; i < runs[k].row + runs[k].x_end;
             ++i) {
          if (options.nonnegative) {
            const float wi = std::max(x[i] + f[i], 0.0f) * free[i];
            f[i] += x[i] - wi;
            x_old[i] = w[i];
            w[i] = wi;
          }
          change2 += double(result[i] - x_old[i]) * (result[i] - x_old[i]);
          norm2 += double(result[i]) * result[i];
        }
    // d = shrink(grad x + e, threshold), e += grad x - d (isotropic shrinkage); and TV(result),
    // run by run in the same pass.
    const float* xs = x.data();
    double tv = 0.0;
#pragma omp parallel for reduction(+ : tv) schedule(static)
    for (int c = 0; c < dom.chunks(); ++c)
      for (std::size_t k = dom.ChunkBegin(c); k < dom.ChunkBegin(c + 1); ++k) {
        dom.RunSimd(runs[k], [&](std::ptrdiff_t i, const Edges& edges) {
          float g[3], s[3], s2 = 0.0f;
          pg.Gradient(xs, i, edges, g);
          for (int a = 0; a < 3; ++a) {
            s[a] = g[a] + e[a][i];
            s2 += s[a] * s[a];
          }
          const float norm = std::sqrt(s2);
          const float shrink =
              norm > threshold ? (norm - threshold) / std::max(norm, threshold) : 0.0f;
          for (int a = 0; a < 3; ++a) {
            d[a][i] = s[a] * shrink;
            e[a][i] = s[a] - d[a][i];
          }
        });
        pg.AddRowTotalVariation(result.data(), runs[k].py, runs[k].pz, runs[k].x_begin,
                                runs[k].x_end, &tv);
      }
    const double res2 = SquaredResidual(projector, sys, result, &ray);
    rep.total_variation.push_back(tv);
    if (on_iterate) {
      Volume at(grid);
      projector.Unpad(result, &at);
      on_iterate(it, at);
    }
    if (detail::RecordSweep(it, res2, change2, norm2, sys, options, on_sweep, &rep)) break;
  }
  return detail::FinishSolve(projector, result, t_start, &rep);
}

}  // namespace tomofluid::recon
