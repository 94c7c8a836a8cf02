// The alternating x/u optimisation over a frame sequence, and warp-and-project (temporal.hpp).
#include "tomofluid/recon/temporal.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "numerics/finite_differences.hpp"

namespace tomofluid::recon {

const char* TemporalMethodName(TemporalMethod method) {
  return method == TemporalMethod::kTomofluid ? "tomofluid" : "warp_and_project";
}

std::optional<TemporalMethod> ParseTemporalMethod(const std::string& name) {
  for (TemporalMethod m : {TemporalMethod::kTomofluid, TemporalMethod::kWarpAndProject})
    if (name == TemporalMethodName(m)) return m;
  return std::nullopt;
}

std::string TemporalOptions::Check() const {
  if (outer_iterations < 0 || outer_iterations > 100)
    return fmt::format("temporal.outer_iterations = {}, expected 0..100", outer_iterations);
  if (!(frame_average >= 0.0 && frame_average <= 100.0))
    return fmt::format("temporal.frame_average = {}, expected in [0, 100]", frame_average);
  if (sweeps < 1 || sweeps > 10000) return fmt::format("temporal.sweeps = {}, expected 1..10000", sweeps);
  if (!(consistency_weight >= 0.0 && consistency_weight <= 1e6))
    return fmt::format("temporal.consistency_weight = {}, expected in [0, 1e6]", consistency_weight);
  if (!(smoothness_weight >= 0.0 && smoothness_weight <= 1e6))
    return fmt::format("temporal.smoothness_weight = {}, expected in [0, 1e6]", smoothness_weight);
  if (order != "jacobi" && order != "gauss_seidel")
    return fmt::format("temporal.order = '{}', expected jacobi or gauss_seidel", order);
  if (flow_level < 0 || flow_level > 15)
    return fmt::format("temporal.flow_level = {}, expected in [0, 15]", flow_level);
  if (!(warp_blend >= 0.0 && warp_blend <= 1.0))
    return fmt::format("temporal.warp_blend = {}, expected in [0, 1]", warp_blend);
  if (!(min_relative_change >= 0.0 && min_relative_change < 1.0))
    return fmt::format("temporal.min_relative_change = {}, expected in [0, 1)", min_relative_change);
  if (window_frames < 0)
    return fmt::format("temporal.window_frames = {}, expected >= 1, or 0 (the memory budget "
                       "chooses)", window_frames);
  // A window's last frame needs the next frame for its velocity and its consistency term.
  if (halo_frames != -1 && (halo_frames < 1 || halo_frames > 1000))
    return fmt::format("temporal.halo_frames = {}, expected 1..1000, or -1 (outer_iterations + 1)",
                       halo_frames);
  return {};
}

namespace {

double TotalVariation(const Volume& v) {
  const Grid& g = v.grid;
  const std::ptrdiff_t sy = g.nx, sz = std::ptrdiff_t(g.nx) * g.ny;
  double tv = 0.0;
#pragma omp parallel for reduction(+ : tv) schedule(static)
  for (int iz = 0; iz < g.nz; ++iz)
    for (int iy = 0; iy < g.ny; ++iy)
      for (int ix = 0; ix < g.nx; ++ix) {
        const std::ptrdiff_t i = std::ptrdiff_t(g.Index(ix, iy, iz));
        const double dx = detail::ForwardDifference(v.data.data(), i, 1, ix, g.nx);
        const double dy = detail::ForwardDifference(v.data.data(), i, sy, iy, g.ny);
        const double dz = detail::ForwardDifference(v.data.data(), i, sz, iz, g.nz);
        tv += std::sqrt(dx * dx + dy * dy + dz * dz);
      }
  return tv;
}

VectorVolume Negated(const VectorVolume& u) {
  VectorVolume n = u;
  for (float& c : n.data) c = -c;
  return n;
}

// sum |a - b|_1 and sum |a - b|^2.
void Differences(const Volume& a, const Volume& b, double* l1, double* l2) {
  double s1 = 0.0, s2 = 0.0;
#pragma omp parallel for reduction(+ : s1, s2) schedule(static)
  for (std::size_t i = 0; i < a.data.size(); ++i) {
    const double d = double(a.data[i]) - b.data[i];
    s1 += std::abs(d);
    s2 += d * d;
  }
  *l1 += s1;
  *l2 += s2;
}

// The flows between consecutive frames, with their energies added to rep.
std::vector<VectorVolume> FlowStep(const std::vector<Volume>& x, const VolumeFlowOptions& flow,
                                   OuterIterationReport* rep) {
  std::vector<VectorVolume> u(x.size() - 1);
  for (std::size_t t = 0; t + 1 < x.size(); ++t) {
    VolumeFlowReport fr;
    u[t] = ComputeVolumeFlow(x[t], x[t + 1], flow, rep ? &fr : nullptr);
    if (rep && !fr.data_term.empty()) {
      rep->flow_data += fr.data_term.back();
      rep->flow_tv += fr.tv_term.back();
      rep->flow_divergence += fr.divergence_term.back();
    }
  }
  return u;
}

// sum_c TV(u_c): the isotropic TV of each component (forward differences, Neumann), summed.
double FlowTotalVariation(const VectorVolume& u) {
  Volume c(u.grid);
  double tv = 0.0;
  for (int a = 0; a < 3; ++a) {
    for (std::size_t i = 0; i < c.data.size(); ++i) c.data[i] = u.data[3 * i + a];
    tv += TotalVariation(c);
  }
  return tv;
}

// The common peak |x| of each consecutive pair (the u-step's normalisation).
std::vector<double> PairPeaks(const std::vector<Volume>& x) {
  std::vector<double> peak(x.size()), pairs;
  for (std::size_t t = 0; t < x.size(); ++t)
    for (float v : x[t].data) peak[t] = std::max(peak[t], double(std::abs(v)));
  for (std::size_t t = 0; t + 1 < x.size(); ++t) pairs.push_back(std::max(peak[t], peak[t + 1]));
  return pairs;
}

// The terms that a u-step changes: the consistency and the flow's own, of pair t.
void AddPairTerms(const std::vector<Volume>& x, const VectorVolume& u, std::size_t t,
                  const JointEnergyWeights& w, JointEnergy* e) {
  if (w.delta[t] > 0.0) {
    double l1 = 0.0, unused = 0.0;
    Differences(WarpByFlow(x[t + 1], u), x[t], &l1, &unused);
    e->consistency += w.delta[t] * l1;
  }
  if (w.gamma[t] > 0.0) e->flow_tv += w.gamma[t] * FlowTotalVariation(u);
  if (w.zeta[t] > 0.0)
    e->flow_divergence += w.zeta[t] * MeanSquaredDivergence(u) * double(u.grid.size());
}

// The joint energy with the x terms taken from `with_x` and the pair terms recomputed for u.
double TotalWithFlows(const JointEnergy& with_x, const std::vector<Volume>& x,
                      const std::vector<VectorVolume>& u, const JointEnergyWeights& w) {
  JointEnergy e;
  e.data = with_x.data, e.novel = with_x.novel, e.tv = with_x.tv;
  e.temporal_l2 = with_x.temporal_l2;
  for (std::size_t t = 0; t < u.size(); ++t) AddPairTerms(x, u[t], t, w, &e);
  return e.Total();
}

}  // namespace

std::vector<Volume> AverageNeighbours(const std::vector<Volume>& x, double w) {
  for (const Volume& v : x)
    if (!(v.grid == x.front().grid))
      throw std::invalid_argument("AverageNeighbours: the volumes are not on one grid");
  std::vector<Volume> out = x;
  if (!(w > 0.0)) return out;
  const float wf = float(w);
  for (std::size_t t = 0; t < x.size(); ++t) {
    const Volume* before = t > 0 ? &x[t - 1] : nullptr;
    const Volume* after = t + 1 < x.size() ? &x[t + 1] : nullptr;
    const float scale = 1.0f / (1.0f + wf * float(int(before != nullptr) + int(after != nullptr)));
    float* o = out[t].data.data();
    const std::size_t n = out[t].data.size();
#pragma omp parallel for schedule(static)
    for (std::ptrdiff_t i = 0; i < std::ptrdiff_t(n); ++i) {
      float s = o[i];
      if (before) s += wf * before->data[i];
      if (after) s += wf * after->data[i];
      o[i] = s * scale;
    }
  }
  return out;
}

JointEnergy EvaluateJointEnergy(const Projector& projector, const std::vector<FrameData>& frames,
                                const SolverOptions& sart, const TemporalOptions& options,
                                const VolumeFlowOptions& flow, const std::vector<Volume>& x,
                                const std::vector<VectorVolume>& u,
                                const std::vector<double>& peaks, JointEnergyWeights* weights) {
  const std::size_t T = frames.size();
  if (x.size() != T || u.size() + 1 != T || peaks.size() + 1 != T)
    throw std::invalid_argument("EvaluateJointEnergy: T frames, T volumes, T - 1 flows and peaks");
  JointEnergyWeights w;
  JointEnergy e;
  const PsartTvOptions psart = sart.PsartTv();
  for (std::size_t t = 0; t < T; ++t) {
    PsartTvOptions frame_options = psart;
    frame_options.pixel_weights = frames[t].pixel_weights;
    const TvEnergy f = EvaluateTvEnergy(projector, frames[t].images, frame_options,
                                        frames[t].hull.empty() ? nullptr : &frames[t].hull, x[t]);
    const std::size_t captured =
        frames[t].captured_views < 0 ? f.data_per_view.size() : std::size_t(frames[t].captured_views);
    for (std::size_t v = 0; v < f.data_per_view.size(); ++v)
      (v < captured ? e.data : e.novel) += f.data_per_view[v];
    e.tv += f.tv;
    w.alpha.push_back(psart.tv_weight * f.l1_unit);
    if (t + 1 == T) break;
    w.delta.push_back(options.consistency_weight * f.l1_unit);
    w.beta.push_back(options.smoothness_weight * f.l2_unit);
    w.gamma.push_back(flow.lambda > 0.0 ? w.delta.back() * peaks[t] / flow.lambda : 0.0);
    w.zeta.push_back(w.gamma.back() * flow.zeta);
  }
  for (std::size_t t = 0; t + 1 < T; ++t) {
    if (w.beta[t] > 0.0) {
      double unused = 0.0, l2 = 0.0;
      Differences(x[t + 1], x[t], &unused, &l2);
      e.temporal_l2 += w.beta[t] * l2;
    }
    AddPairTerms(x, u[t], t, w, &e);
  }
  if (weights) *weights = std::move(w);
  return e;
}

void SolveTemporal(const Projector& projector, const std::vector<FrameData>& frames,
                   const SolverOptions& sart, const TemporalOptions& options,
                   const VolumeFlowOptions& flow, std::vector<Volume>* x,
                   std::vector<VectorVolume>* flows_out, TemporalReport* report,
                   const RoundCallback& on_round) {
  using Clock = std::chrono::steady_clock;
  for (const std::string& e : {options.Check(), sart.Check(), flow.Check()})
    if (!e.empty()) throw std::invalid_argument(e);
  if (!x || x->size() != frames.size())
    throw std::invalid_argument("SolveTemporal: one initial volume per frame is needed");
  for (const Volume& v : *x)
    if (!(v.grid == projector.grid()))
      throw std::invalid_argument("SolveTemporal: an initial volume is not on the projector's grid");
  TemporalReport local;
  TemporalReport& rep = report ? *report : local;
  rep = TemporalReport{};
  const std::size_t T = frames.size();
  if (T < 2) {
    rep.stop_reason = "single_frame";
    if (flows_out) flows_out->clear();
    return;
  }
  auto seconds_since = [](Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
  };
  SolverOptions xs = sart;
  xs.iterations = options.sweeps;
  xs.min_relative_change = 0.0;  // a fixed number of sweeps per outer iteration
  const bool tomofluid = options.method == TemporalMethod::kTomofluid;
  // The tomofluid x-step is PSART-TV; warp-and-project takes the config's method, with
  // PSART-TV's TV left out (its x-step is the plain reconstruction).
  if (tomofluid) xs.method = SolverMethod::kPsartTv;
  else if (xs.method == SolverMethod::kPsartTv) xs.method = SolverMethod::kSart;
  const PsartTvOptions psart_tv = xs.PsartTv();
  // The still-air mask (still_below) acts on the written velocity only: inside the loop the
  // warps carry the flow TV spread into the empty voxels, which the two-view and 100-frame
  // tables show the density prefers (masked u-steps cost it 0.01-0.02 dB).
  VolumeFlowOptions step_flow = flow;
  step_flow.still_below = 0.0;
  step_flow.finest_level = options.flow_level;
  const bool gauss_seidel = options.order == "gauss_seidel";
  // The joint energy (JointEnergy): its pair peaks from the first volumes, held for the solve.
  const std::vector<double> peaks = PairPeaks(*x);
  JointEnergy last;        // of the current volumes (their x terms) with the last flows
  double last_total = 0.0;
  rep.energy_fell = true;
  auto fell = [&](double total) {
    if (!(total < last_total)) rep.energy_fell = false;
    last_total = total;
  };
  rep.stop_reason = "iterations";
  for (int k = 0; k < options.outer_iterations; ++k) {
    OuterIterationReport it;
    auto t0 = Clock::now();
    const std::vector<VectorVolume> u = FlowStep(*x, step_flow, &it);
    it.flow_s = seconds_since(t0);
    t0 = Clock::now();
    if (!options.joint_energy) {
      rep.energy_fell = false;
    } else if (k == 0) {
      rep.energy_initial = EvaluateJointEnergy(projector, frames, xs, options, step_flow, *x, u,
                                               peaks, &rep.energy_weights);
      last = rep.energy_initial;
      last_total = last.Total();
      it.joint_after_flow = last_total;
    } else {
      it.joint_after_flow = TotalWithFlows(last, *x, u, rep.energy_weights);
      fell(it.joint_after_flow);
    }
    it.energy_s = seconds_since(t0);
    t0 = Clock::now();
    // Every frame's targets come from the previous iterate (Jacobi order), or frame t - 1's
    // from this round's (Gauss-Seidel).
    const std::vector<Volume> prev = *x;
    double change2 = 0.0, norm2 = 0.0, residual_sum = 0.0;
    for (std::size_t t = 0; t < T; ++t) {
      const Volume* before = t > 0 ? (gauss_seidel ? &(*x)[t - 1] : &prev[t - 1]) : nullptr;
      Volume ahead, behind;  // x_t+1 warped back to frame t, x_t-1 carried forward to it
      if (t + 1 < T) ahead = WarpByFlow(prev[t + 1], u[t]);
      if (before) behind = WarpByFlow(*before, Negated(u[t - 1]));
      const std::vector<uint8_t>* hull = frames[t].hull.empty() ? nullptr : &frames[t].hull;
      // The start: x_t blended with the mean of its warped neighbours.
      Volume start = prev[t];
      if (options.warp_blend > 0.0) {
        const int n = int(!ahead.data.empty()) + int(!behind.data.empty());
        const float keep = 1.0f - float(options.warp_blend), w = float(options.warp_blend) / float(n);
        for (std::size_t i = 0; i < start.data.size(); ++i) {
          float s = keep * start.data[i];
          if (!ahead.data.empty()) s += w * ahead.data[i];
          if (!behind.data.empty()) s += w * behind.data[i];
          start.data[i] = s;
        }
      }
      SolveReport sr;
      Volume next;
      if (tomofluid) {
        std::vector<AnchorTerm> anchors;
        for (const Volume* target : {t + 1 < T ? &ahead : nullptr, t > 0 ? &behind : nullptr})
          if (target && options.consistency_weight > 0.0)
            anchors.push_back({target, options.consistency_weight, true});
        for (const Volume* target : {t + 1 < T ? &prev[t + 1] : nullptr, before})
          if (target && options.smoothness_weight > 0.0)
            anchors.push_back({target, options.smoothness_weight, false});
        PsartTvOptions frame_options = psart_tv;
        frame_options.pixel_weights = frames[t].pixel_weights;
        next = SolvePsartTv(projector, frames[t].images, frame_options, hull, &sr, &start, {},
                            anchors);
        it.x_energy.data += sr.energy.data;
        it.x_energy.tv += sr.energy.tv;
        it.x_energy.anchors += sr.energy.anchors;
      } else {
        SolverOptions frame_options = xs;
        frame_options.pixel_weights = frames[t].pixel_weights;
        next = Solve(projector, frames[t].images, frame_options, hull, &sr, &start);
      }
      if (!sr.residual.empty()) residual_sum += sr.residual.back();
      double l1 = 0.0;
      Differences(next, prev[t], &l1, &change2);
      for (float v : next.data) norm2 += double(v) * v;
      (*x)[t] = std::move(next);
    }
    it.x_step_s = seconds_since(t0);
    if (options.joint_energy) {
      t0 = Clock::now();
      it.joint = EvaluateJointEnergy(projector, frames, xs, options, step_flow, *x, u, peaks);
      last = it.joint;
      fell(it.joint.Total());
      it.energy_s += seconds_since(t0);
    }
    it.relative_change = norm2 > 0.0 ? std::sqrt(change2 / norm2) : 0.0;
    it.data_residual = residual_sum / double(T);
    for (std::size_t t = 0; t < T; ++t) it.total_variation += TotalVariation((*x)[t]);
    for (std::size_t t = 0; t + 1 < T; ++t) {
      double unused = 0.0;
      Differences(WarpByFlow((*x)[t + 1], u[t]), (*x)[t], &it.consistency, &unused);
      Differences((*x)[t + 1], (*x)[t], &unused, &it.temporal_l2);
    }
    // The joint energy's part only where it was evaluated (temporal.joint_energy).
    const std::string energy =
        options.joint_energy
            ? fmt::format(", joint energy {:.6g} -> {:.6g} (u-step) -> {:.6g} (x-step)",
                          k == 0 ? rep.energy_initial.Total() : rep.outer.back().joint.Total(),
                          it.joint_after_flow, it.joint.Total())
            : std::string();
    const std::string energy_s =
        options.joint_energy ? fmt::format(", {:.1f} s energy", it.energy_s) : std::string();
    spdlog::info(
        "recon: temporal {} iteration {}: residual {:.4g}, TV {:.4g}, consistency {:.4g}, "
        "change {:.3g}{} ({:.1f} s flow, {:.1f} s x-step{})",
        TemporalMethodName(options.method), k + 1, it.data_residual, it.total_variation,
        it.consistency, it.relative_change, energy, it.flow_s, it.x_step_s, energy_s);
    rep.outer.push_back(it);
    if (on_round) on_round(k + 1, *x);
    if (options.min_relative_change > 0.0 && it.relative_change < options.min_relative_change) {
      rep.stop_reason = "relative_change";
      break;
    }
  }
  if (options.outer_iterations == 0) {
    rep.stop_reason = "no_rounds";
    rep.energy_fell = false;  // no half-step to fall
  }
  // The average is no step of eq. 11's descent (energy_fell covers the rounds only).
  const bool averaged = options.frame_average > 0.0;
  if (averaged) *x = AverageNeighbours(*x, options.frame_average);
  rep.frame_average = options.frame_average;
  if (!flows_out) return;
  *flows_out = FlowStep(*x, flow, nullptr);
  if (!options.joint_energy || rep.outer.empty()) return;
  if (averaged) {  // the x terms of the averaged volumes
    rep.energy_final =
        EvaluateJointEnergy(projector, frames, xs, options, step_flow, *x, *flows_out, peaks);
  } else {
    rep.energy_final = last;
    JointEnergy& e = rep.energy_final;
    e.consistency = e.flow_tv = e.flow_divergence = 0.0;
    for (std::size_t t = 0; t + 1 < T; ++t)
      AddPairTerms(*x, (*flows_out)[t], t, rep.energy_weights, &rep.energy_final);
  }
  rep.has_final = true;  // not in energy_fell: the written flows' still-air mask is no u-step
}

}  // namespace tomofluid::recon
