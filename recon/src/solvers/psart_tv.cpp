// PSART inside Chambolle-Pock for TV-regularised reconstruction (see SolvePsartTv in sart.hpp).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>

#include "numerics/finite_differences.hpp"
#include "solvers/sart_system.hpp"
#include "tomofluid/recon/primal_dual.hpp"
#include "tomofluid/recon/sart.hpp"

namespace tomofluid::recon {

PrimalDualSteps PsartTvSteps(int anchors, double tau) {
  PrimalDualSteps s;
  s.tau = tau;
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

namespace {

// The weights of the energy (sart.hpp, TvEnergy) in the data's units: each regulariser's
// fraction (tv_weight, an anchor's weight) times the mean column sum c over the free voxels, and
// the L1 terms also times the density scale; M_v = w_v / (A_v 1 + gamma) per ray.
struct TvTerms {
  double alpha = 0.0;  // of alpha * TV(x)
  std::vector<double> anchor_weight;
  std::vector<std::vector<float>> row_weight;  // M_v, 0 on rays that miss the free voxels
};

TvTerms WeighTerms(const detail::SartSystem& sys, const PsartTvOptions& options,
                   const std::vector<AnchorTerm>& anchors) {
  TvTerms t;
  t.alpha = options.tv_weight * sys.density_scale * sys.column_scale * sys.weight_scale;
  for (const AnchorTerm& a : anchors)
    t.anchor_weight.push_back(a.weight * sys.column_scale * sys.weight_scale *
                              (a.l1 ? sys.density_scale : 1.0));
  const double gamma =
      sys.rows > 0 ? options.tv_softness * sys.row_total / double(sys.rows) : 0.0;
  t.row_weight.resize(sys.row_sum.size());
  for (std::size_t v = 0; v < sys.row_sum.size(); ++v) {
    t.row_weight[v].resize(sys.row_sum[v].size());
    for (std::size_t i = 0; i < sys.row_sum[v].size(); ++i)
      t.row_weight[v][i] =
          sys.inv_row[v][i] > 0.0f
              ? float(sys.weight[v] * (sys.pixel_weight[v].empty() ? 1.0f : sys.pixel_weight[v][i]) /
                      (sys.row_sum[v][i] + gamma))
              : 0.0f;
  }
  return t;
}

void CheckAnchors(const Projector& projector, const std::vector<AnchorTerm>& anchors,
                  const char* caller) {
  for (const AnchorTerm& a : anchors)
    if (!a.target || !(a.target->grid == projector.grid()) || !(a.weight > 0.0) ||
        !std::isfinite(a.weight))
      throw std::invalid_argument(fmt::format(
          "{}: an anchor term needs a target on the projector's grid and a finite weight > 0",
          caller));
}

// The energy of the padded volume xp; targets: the anchors' targets in padded layout.
TvEnergy EnergyOf(const Projector& projector, const detail::SartSystem& sys, const TvTerms& terms,
                  const std::vector<float>& xp, const std::vector<const std::vector<float>*>& targets,
                  const std::vector<AnchorTerm>& anchors) {
  TvEnergy e;
  std::vector<float> ray;
  for (int v = 0; v < projector.num_views(); ++v) {
    ray.resize(terms.row_weight[v].size());
    projector.ForwardPadded(xp, v, ray.data());
    const float* b = sys.data[v].ptr<float>();
    const float* w = terms.row_weight[v].data();
    double sum = 0.0;
#pragma omp parallel for reduction(+ : sum) schedule(static)
    for (std::size_t i = 0; i < ray.size(); ++i) {
      const double r = double(b[i]) - ray[i];
      sum += w[i] * r * r;
    }
    e.data += 0.5 * sum;
    e.data_per_view.push_back(0.5 * sum);
  }
  e.tv = terms.alpha * detail::PaddedGrid(projector.grid()).TotalVariation(xp.data());
  for (std::size_t k = 0; k < anchors.size(); ++k) {
    const std::vector<float>& c = *targets[k];
    const bool l1 = anchors[k].l1;
    double sum = 0.0;
#pragma omp parallel for reduction(+ : sum) schedule(static)
    for (std::size_t i = 0; i < xp.size(); ++i) {
      const double d = (double(xp[i]) - c[i]) * sys.free_padded[i];
      sum += l1 ? std::abs(d) : d * d;
    }
    e.anchors += terms.anchor_weight[k] * sum;
  }
  return e;
}

}  // namespace

TvEnergy EvaluateTvEnergy(const Projector& projector, const std::vector<cv::Mat>& images,
                          const PsartTvOptions& options, const std::vector<uint8_t>* free_mask,
                          const Volume& x, const std::vector<AnchorTerm>& anchors) {
  CheckAnchors(projector, anchors, "EvaluateTvEnergy");
  const detail::SartSystem sys = detail::BuildSartSystem(
      projector, images, free_mask, options, options.relaxation, false, "EvaluateTvEnergy");
  std::vector<std::vector<float>> padded;
  for (const AnchorTerm& a : anchors) padded.push_back(detail::InitialPadded(projector, sys, a.target));
  std::vector<const std::vector<float>*> targets;
  for (const auto& t : padded) targets.push_back(&t);
  TvEnergy e = EnergyOf(projector, sys, WeighTerms(sys, options, anchors),
                        detail::InitialPadded(projector, sys, &x), targets, anchors);
  e.l2_unit = sys.column_scale * sys.weight_scale;
  e.l1_unit = e.l2_unit * sys.density_scale;
  return e;
}

namespace {

// The primal metric S and the dual steps. The SART sweep steps each voxel by relaxation / (its
// column sum) per view, so the regularisers' step K^T y is taken in the same metric (the mean
// over the views of the per-view steps); a Euclidean step there would weigh the priors by each
// voxel's column sum against the data, and the iteration would minimise no energy. The mean is
// over the views that step (weight above 0), so a view of weight 0 changes nothing. The dual
// steps are set per voxel from the metric around it (primal_dual.hpp), so that a voxel with a
// small column sum (seen by a sliver of a ray) does not slow every other voxel's dual.
struct LocalSteps {
  std::vector<float> metric, sigma, sigma_anchor;
};

LocalSteps StepsOf(const detail::SartSystem& sys, const detail::PaddedGrid& pg,
                     int num_anchors) {
  const std::size_t np = sys.np;
  LocalSteps st;
  std::vector<float>& metric = st.metric;
  metric.assign(np, 0.0f);
  int stepping = 0;
  for (std::size_t v = 0; v < sys.step_scale.size(); ++v) stepping += sys.weight[v] > 0.0f;
  for (std::size_t v = 0; v < sys.step_scale.size(); ++v) {
    if (!(sys.weight[v] > 0.0f)) continue;
    const std::vector<float>& s = sys.step_scale[v];
    for (std::size_t i = 0; i < np; ++i) metric[i] += s[i] / float(stepping);
  }
  st.sigma.assign(np, 0.0f);
  st.sigma_anchor.assign(num_anchors > 0 ? np : 0, 0.0f);
  pg.ForEachVoxel([&](int py, int pz, int px, std::ptrdiff_t i) {
    // tau of the TV rows at voxel i: the largest mean metric of the pairs they difference.
    float pair = 0.0f;
    if (px < pg.nx) pair = std::max(pair, metric[i] + metric[i + 1]);
    if (py < pg.ny) pair = std::max(pair, metric[i] + metric[i + pg.sy]);
    if (pz < pg.nz) pair = std::max(pair, metric[i] + metric[i + pg.sz]);
    if (pair > 0.0f) st.sigma[i] = float(PsartTvSteps(num_anchors, 0.5 * pair).sigma_tv);
    if (num_anchors > 0 && metric[i] > 0.0f)
      st.sigma_anchor[i] = float(PsartTvSteps(num_anchors, metric[i]).sigma_anchor);
  });
  return st;
}

// An anchor's target in padded layout, its dual variable and its weight in the data's units.
struct AnchorState {
  std::vector<float> target, dual;
  float weight;
  bool l1;
};

std::vector<AnchorState> AnchorStates(const Projector& projector, const detail::SartSystem& sys,
                                      const TvTerms& terms,
                                      const std::vector<AnchorTerm>& anchors) {
  std::vector<AnchorState> anchor(anchors.size());
  for (std::size_t k = 0; k < anchors.size(); ++k) {
    anchor[k].target = detail::InitialPadded(projector, sys, anchors[k].target);
    anchor[k].dual.assign(sys.np, 0.0f);
    anchor[k].l1 = anchors[k].l1;
    anchor[k].weight = float(terms.anchor_weight[k]);
  }
  return anchor;
}

// Anchors: q <- project_{|q| <= w}(q + s (x_bar - c)) for L1, the prox of the conjugate of
// w |. - c|^2 for L2: q <- (q + s (x_bar - c)) / (1 + s / (2 w)). Over the domain (s is 0
// outside the free voxels, where q stays 0).
void AnchorDualStep(const detail::VoxelDomain& dom, const std::vector<float>& sigma_anchor,
                    const std::vector<float>& x_bar, std::vector<AnchorState>* anchor) {
  for (AnchorState& a : *anchor) {
    const float w = a.weight;
    float* q = a.dual.data();
    const float* c = a.target.data();
    const bool l1 = a.l1;
    dom.ForEachIndex([&](std::size_t i) {
      const float s = sigma_anchor[i];
      const float v = q[i] + s * (x_bar[i] - c[i]);
      q[i] = l1 ? std::clamp(v, -w, w) : v / (1.0f + s / (2.0f * w));
    });
  }
}

// One SART sweep from x with the row weights M_v (the data term's gradient step, view by view,
// in the metric S); returns the squared residual. ray: per view, scratch of the view's size;
// update: zero on the domain, and left so (outside it, where step_scale is 0, the
// back-projection's sums are not read).
double DataSweep(const Projector& projector, const detail::SartSystem& sys, const TvTerms& terms,
                 const detail::VoxelDomain& dom, bool clamp, std::vector<std::vector<float>>* ray,
                 std::vector<float>* x, std::vector<float>* update) {
  double res2 = 0.0;
  for (int v = 0; v < projector.num_views(); ++v) {
    float* t = (*ray)[v].data();
    res2 += detail::WeightedResidual(projector, sys, v, *x, terms.row_weight[v].data(), t);
    projector.BackwardPadded(t, v, update);
    const float* scale = sys.step_scale[v].data();
    float* xv = x->data();
    float* upd = update->data();
    dom.ForEachIndex([&](std::size_t i) {
      const float value = xv[i] + scale[i] * upd[i];
      upd[i] = 0.0f;
      xv[i] = clamp ? std::max(value, 0.0f) : value;
    });
  }
  return res2;
}

}  // namespace

Volume SolvePsartTv(const Projector& full_projector, const std::vector<cv::Mat>& images,
                    const PsartTvOptions& options, const std::vector<uint8_t>* free_mask,
                    SolveReport* report, const Volume* initial, const SweepCallback& on_sweep,
                    const std::vector<AnchorTerm>& anchors, const IterateCallback& on_iterate) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  CheckAnchors(full_projector, anchors, "SolvePsartTv");
  const auto t_start = std::chrono::steady_clock::now();
  const detail::SartSystem sys = detail::BuildSartSystem(
      full_projector, images, free_mask, options, options.relaxation, false, "SolvePsartTv");
  const detail::SolveProjector solve_projector(full_projector, sys, free_mask != nullptr);
  const Projector& projector = solve_projector.get();
  const Grid& grid = projector.grid();
  const int num_views = projector.num_views();
  const std::size_t np = sys.np;
  std::vector<float> x = detail::InitialPadded(projector, sys, initial);
  SolveReport local;
  SolveReport& rep = report ? *report : local;
  rep = SolveReport{};
  if (sys.data_norm2 == 0.0) {
    rep.stop_reason = "zero_data";
    return Volume(grid);
  }
  const TvTerms terms = WeighTerms(sys, options, anchors);
  const float alpha = float(terms.alpha);
  const detail::PaddedGrid pg(grid);
  const LocalSteps steps = StepsOf(sys, pg, int(anchors.size()));
  const std::vector<float>& metric = steps.metric;
  const std::vector<float>& sigma = steps.sigma;
  std::vector<AnchorState> anchor = AnchorStates(projector, sys, terms, anchors);
  std::vector<std::vector<float>> ray(num_views);
  for (int v = 0; v < num_views; ++v) ray[v].resize(terms.row_weight[v].size());

  // Every per-voxel pass runs over the free voxels and their neighbours only (VoxelDomain):
  // x, x_bar, p and the anchors' duals stay zero outside (sigma and the metric are 0 there).
  const detail::VoxelDomain dom(pg, sys.free_padded);
  using Edges = detail::PaddedGrid::Edges;
  std::vector<float> p0(np, 0.0f), p1(np, 0.0f), p2(np, 0.0f);
  float* const p[3] = {p0.data(), p1.data(), p2.data()};
  const float* const pc[3] = {p0.data(), p1.data(), p2.data()};
  std::vector<float> x_bar = x, x_old(np, 0.0f), update(np, 0.0f);
  const std::vector<float>& free = sys.free_padded;
  rep.stop_reason = "iterations";
  for (int it = 0; it < options.iterations; ++it) {
    // Dual step: p <- project_{|p| <= alpha}(p + sigma grad x_bar).
    const float* xb = x_bar.data();
    dom.ForEachVoxelSimd([&](std::ptrdiff_t i, const Edges& edges) {
      float g[3];
      pg.Gradient(xb, i, edges, g);
      const float q0 = p[0][i] + sigma[i] * g[0], q1 = p[1][i] + sigma[i] * g[1],
                  q2 = p[2][i] + sigma[i] * g[2];
      const float norm = std::sqrt(q0 * q0 + q1 * q1 + q2 * q2);
      const float shrink = norm > alpha ? alpha / std::max(norm, alpha) : 1.0f;
      p[0][i] = q0 * shrink;
      p[1][i] = q1 * shrink;
      p[2][i] = q2 * shrink;
    });
    AnchorDualStep(dom, steps.sigma_anchor, x_bar, &anchor);
    // Primal step: z = x - S K^T y = x + S (div p - sum q), then one SART sweep from z: the
    // data term's gradient step, view by view, in the same metric.
    dom.ForEachVoxelSimd([&](std::ptrdiff_t i, const Edges& edges) {
      float kt = -pg.Divergence(pc, i, edges);
      for (const AnchorState& a : anchor) kt += a.dual[i];
      x_old[i] = x[i];
      x[i] = (x_old[i] - metric[i] * kt) * free[i];
    });
    const double res2 =
        DataSweep(projector, sys, terms, dom, options.nonnegative, &ray, &x, &update);
    double change2 = 0.0, norm2 = 0.0, tv = 0.0;
    const std::vector<detail::VoxelDomain::Run>& runs = dom.runs();
    // The change, x_bar = 2 x - x_old and TV(x), run by run in one pass.
#pragma omp parallel for reduction(+ : change2, norm2, tv) schedule(static)
    for (int c = 0; c < dom.chunks(); ++c)
      for (std::size_t k = dom.ChunkBegin(c); k < dom.ChunkBegin(c + 1); ++k) {
        const detail::VoxelDomain::Run& r = runs[k];
        for (std::ptrdiff_t i = r.row + r.x_begin; i < r.row + r.x_end; ++i) {
          const double d = double(x[i]) - x_old[i];
          change2 += d * d;
          norm2 += double(x[i]) * x[i];
          x_bar[i] = 2.0f * x[i] - x_old[i];
        }
        pg.AddRowTotalVariation(x.data(), r.py, r.pz, r.x_begin, r.x_end, &tv);
      }
    rep.total_variation.push_back(tv);
    if (on_iterate) {
      Volume at(grid);
      projector.Unpad(x, &at);
      on_iterate(it, at);
    }
    if (detail::RecordSweep(it, res2, change2, norm2, sys, options, on_sweep, &rep)) break;
  }
  std::vector<const std::vector<float>*> targets;
  for (const AnchorState& a : anchor) targets.push_back(&a.target);
  rep.energy = EnergyOf(projector, sys, terms, x, targets, anchors);
  return detail::FinishSolve(projector, x, t_start, &rep);
}

}  // namespace tomofluid::recon
