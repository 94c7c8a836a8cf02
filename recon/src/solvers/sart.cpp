#include "tomofluid/recon/sart.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

#include "solvers/sart_system.hpp"

namespace tomofluid::recon {

const char* SolverMethodName(SolverMethod method) {
  switch (method) {
    case SolverMethod::kSart:
      return "sart";
    case SolverMethod::kSirt:
      return "sirt";
    case SolverMethod::kPsartTv:
      return "psart_tv";
    case SolverMethod::kSplitBregmanTv:
      return "split_bregman_tv";
    case SolverMethod::kMart:
      return "mart";
  }
  return "?";
}

std::optional<SolverMethod> ParseSolverMethod(const std::string& name) {
  for (SolverMethod m : {SolverMethod::kSart, SolverMethod::kSirt, SolverMethod::kPsartTv,
                         SolverMethod::kSplitBregmanTv, SolverMethod::kMart})
    if (name == SolverMethodName(m)) return m;
  return std::nullopt;
}

std::string SweepOptions::Check(const char* owner) const {
  if (iterations < 1 || iterations > 100000)
    return fmt::format("{}::iterations = {}, expected in [1, 100000]", owner, iterations);
  if (!(min_relative_change >= 0.0 && min_relative_change < 1.0))
    return fmt::format("{}::min_relative_change = {}, expected in [0, 1)", owner,
                       min_relative_change);
  for (std::size_t v = 0; v < view_weights.size(); ++v)
    if (!(view_weights[v] >= 0.0 && view_weights[v] <= 1e6))
      return fmt::format("{}::view_weights[{}] = {}, expected in [0, 1e6]", owner, v,
                         view_weights[v]);
  return {};
}

namespace {

std::string CheckRelaxation(const char* owner, double relaxation) {
  if (!(relaxation > 0.0 && relaxation < 2.0))
    return fmt::format("{}::relaxation = {}, expected in (0, 2)", owner, relaxation);
  return {};
}

std::string CheckTvWeight(const char* owner, double tv_weight) {
  if (!(tv_weight >= 0.0 && tv_weight <= 100.0))
    return fmt::format("{}::tv_weight = {}, expected in [0, 100]", owner, tv_weight);
  return {};
}

// The first non-empty message.
std::string FirstOf(std::initializer_list<std::string> messages) {
  for (const std::string& m : messages)
    if (!m.empty()) return m;
  return {};
}

}  // namespace

std::string SartOptions::Check() const {
  return FirstOf({SweepOptions::Check("SartOptions"), CheckRelaxation("SartOptions", relaxation)});
}

std::string SirtOptions::Check() const {
  return FirstOf({SweepOptions::Check("SirtOptions"), CheckRelaxation("SirtOptions", relaxation)});
}

std::string PsartTvOptions::Check() const {
  if (!(tv_softness >= 0.0 && tv_softness <= 1e6))
    return fmt::format("PsartTvOptions::tv_softness = {}, expected in [0, 1e6]", tv_softness);
  return FirstOf({SweepOptions::Check("PsartTvOptions"),
                  CheckRelaxation("PsartTvOptions", relaxation),
                  CheckTvWeight("PsartTvOptions", tv_weight)});
}

std::string SplitBregmanTvOptions::Check() const {
  if (!(bregman_penalty > 0.0 && bregman_penalty <= 1e6))
    return fmt::format("SplitBregmanTvOptions::bregman_penalty = {}, expected in (0, 1e6]",
                       bregman_penalty);
  if (bregman_cg_iterations < 1 || bregman_cg_iterations > 1000)
    return fmt::format("SplitBregmanTvOptions::bregman_cg_iterations = {}, expected in [1, 1000]",
                       bregman_cg_iterations);
  return FirstOf({SweepOptions::Check("SplitBregmanTvOptions"),
                  CheckTvWeight("SplitBregmanTvOptions", tv_weight)});
}

namespace {

SweepOptions SweepOf(const SolverOptions& o) {
  SweepOptions s;
  s.iterations = o.iterations;
  s.min_relative_change = o.min_relative_change;
  s.nonnegative = o.nonnegative;
  s.view_weights = o.view_weights;
  s.pixel_weights = o.pixel_weights;
  return s;
}

}  // namespace

SartOptions SolverOptions::Sart() const {
  SartOptions s;
  static_cast<SweepOptions&>(s) = SweepOf(*this);
  s.relaxation = relaxation;
  s.plane_by_plane = plane_by_plane;
  return s;
}

SirtOptions SolverOptions::Sirt() const {
  SirtOptions s;
  static_cast<SweepOptions&>(s) = SweepOf(*this);
  s.relaxation = relaxation;
  s.plane_by_plane = plane_by_plane;
  return s;
}

PsartTvOptions SolverOptions::PsartTv() const {
  PsartTvOptions s;
  static_cast<SweepOptions&>(s) = SweepOf(*this);
  s.relaxation = relaxation;
  s.tv_weight = tv_weight;
  s.tv_softness = tv_softness;
  return s;
}

SplitBregmanTvOptions SolverOptions::SplitBregmanTv() const {
  SplitBregmanTvOptions s;
  static_cast<SweepOptions&>(s) = SweepOf(*this);
  s.tv_weight = tv_weight;
  s.bregman_penalty = bregman_penalty;
  s.bregman_cg_iterations = bregman_cg_iterations;
  return s;
}

std::string SolverOptions::Check() const {
  // SIRT's options are SART's; PSART-TV and split Bregman add theirs.
  return FirstOf({Sart().Check(), PsartTv().Check(), SplitBregmanTv().Check(),
                  CheckTvWeight("SolverOptions (tv_weight_two_views)", tv_weight_two_views)});
}

namespace {

// Rows whose sum is below this fraction of the largest row sum are ignored: they graze the
// box corner, and dividing by their tiny length amplifies noise.
constexpr float kMinRowSumFraction = 1e-3f;

// 1 / x where x is above the floor, else 0.
void SafeReciprocal(std::vector<float>* values, float floor) {
  for (float& v : *values) v = v > floor ? 1.0f / v : 0.0f;
}

}  // namespace

namespace detail {

SartSystem BuildSartSystem(const Projector& projector, const std::vector<cv::Mat>& images,
                           const std::vector<uint8_t>* free_mask, const SweepOptions& options,
                           double relaxation, bool simultaneous, const char* caller) {
  const Grid& grid = projector.grid();
  const int num_views = projector.num_views();
  if (int(images.size()) != num_views)
    throw std::invalid_argument(fmt::format("{}: {} images for {} views", caller, images.size(),
                                            num_views));
  for (int v = 0; v < num_views; ++v) {
    const cv::Mat& im = images[v];
    if (im.type() != CV_32F || im.cols != projector.width(v) || im.rows != projector.height(v))
      throw std::invalid_argument(fmt::format("{}: image {} is {}x{}, expected {}x{} CV_32F",
                                              caller, v, im.cols, im.rows, projector.width(v),
                                              projector.height(v)));
  }
  if (free_mask && free_mask->size() != grid.size())
    throw std::invalid_argument(fmt::format("{}: free_mask size does not match the grid", caller));
  if (!options.view_weights.empty() && int(options.view_weights.size()) != num_views)
    throw std::invalid_argument(fmt::format("{}: {} view weights for {} views", caller,
                                            options.view_weights.size(), num_views));
  if (int(options.pixel_weights.size()) > num_views)
    throw std::invalid_argument(fmt::format("{}: pixel weights for {} views, the projector has {}",
                                            caller, options.pixel_weights.size(), num_views));
  for (std::size_t v = 0; v < options.pixel_weights.size(); ++v) {
    const cv::Mat& w = options.pixel_weights[v];
    if (!w.empty() && (w.type() != CV_32F || w.cols != projector.width(int(v)) ||
                       w.rows != projector.height(int(v))))
      throw std::invalid_argument(fmt::format("{}: pixel weights of view {} are {}x{}, expected "
                                              "{}x{} CV_32F", caller, v, w.cols, w.rows,
                                              projector.width(int(v)), projector.height(int(v))));
  }

  SartSystem sys;
  const std::size_t np = projector.PaddedSize();
  sys.np = np;
  // Free voxels in padded layout (the padding itself is never free).
  {
    Volume free(grid, 1.0f);
    if (free_mask)
      for (std::size_t i = 0; i < grid.size(); ++i) free.data[i] = (*free_mask)[i] ? 1.0f : 0.0f;
    projector.Pad(free, &sys.free_padded);
  }

  // Row sums W_v^-1 = A_v 1_free and column sums A_v^T 1 restricted to free voxels.
  sys.row_sum.resize(num_views);
  sys.inv_row.resize(num_views);
  sys.step_scale.resize(num_views);
  sys.data.resize(num_views);
  sys.pixel_weight.resize(num_views);
  for (int v = 0; v < num_views; ++v) {
    sys.data[v] = images[v].isContinuous() ? images[v] : images[v].clone();
    const std::size_t n = std::size_t(projector.width(v)) * projector.height(v);
    sys.row_sum[v].resize(n);
    projector.ForwardPadded(sys.free_padded, v, sys.row_sum[v].data());
    sys.inv_row[v] = sys.row_sum[v];
    const float max_row = *std::max_element(sys.inv_row[v].begin(), sys.inv_row[v].end());
    SafeReciprocal(&sys.inv_row[v], kMinRowSumFraction * max_row);
    if (std::size_t(v) < options.pixel_weights.size() && !options.pixel_weights[v].empty()) {
      // A pixel of weight 0 drops out of the column sums below too, as if it were not there.
      const cv::Mat w = options.pixel_weights[v].isContinuous() ? options.pixel_weights[v]
                                                                 : options.pixel_weights[v].clone();
      sys.pixel_weight[v].assign(w.ptr<float>(), w.ptr<float>() + n);
      for (std::size_t i = 0; i < n; ++i) sys.inv_row[v][i] *= std::clamp(sys.pixel_weight[v][i], 0.0f, 1.0f);
    }
    std::vector<float> ones(n, 1.0f);
    // Rays of a view with weight 0 still count as meeting the volume in SART's column sums.
    for (std::size_t i = 0; i < n; ++i) ones[i] = sys.inv_row[v][i] > 0.0f ? 1.0f : 0.0f;
    sys.step_scale[v].assign(np, 0.0f);
    projector.BackwardPadded(ones.data(), v, &sys.step_scale[v]);
    // The scales that the regularisers' weights are fractions of count each view at its weight,
    // so a view of weight 0 changes nothing (it had made them 4 times larger with 12 novel views
    // used for their silhouettes only; docs/reconstruction.md, "Reprojection consistency").
    const double view_weight = options.view_weights.empty() ? 1.0 : options.view_weights[v];
    const float* b = sys.data[v].ptr<float>();
    for (std::size_t i = 0; i < n; ++i) {
      sys.data_norm2 += double(b[i]) * b[i];
      if (sys.inv_row[v][i] > 0.0f && view_weight > 0.0) {
        ++sys.rows;
        sys.row_total += sys.row_sum[v][i];
        sys.weighted_row_total += view_weight * sys.row_sum[v][i];
        sys.density_scale = std::max(sys.density_scale, double(b[i]) / sys.row_sum[v][i]);
      }
    }
  }
  sys.weight.assign(num_views, 1.0f);
  if (!options.view_weights.empty()) {
    // A weight above 1 would take its view's step beyond the relaxation's stable range (the
    // solve diverged at 1e6): the weights are divided by the largest of them (and 1), and
    // weight_scale carries the factor to the regularisers' weights, so the energy keeps its
    // minimiser.
    const double largest =
        std::max(1.0, *std::max_element(options.view_weights.begin(), options.view_weights.end()));
    sys.weight_scale = 1.0 / largest;
    for (int v = 0; v < num_views; ++v) {
      sys.weight[v] = float(options.view_weights[v] / largest);
      for (float& w : sys.inv_row[v]) w *= sys.weight[v];
    }
  }
  if (simultaneous) {
    // SIRT normalises by the column sums of all views that step (weight above 0) together, so
    // a view of weight 0 changes nothing here either.
    std::vector<float> total(np, 0.0f);
    for (int v = 0; v < num_views; ++v)
      if (sys.weight[v] > 0.0f)
        for (std::size_t i = 0; i < np; ++i) total[i] += sys.step_scale[v][i];
    sys.step_scale = {std::move(total)};
  }
  for (float f : sys.free_padded) sys.free_voxels += f;
  sys.column_scale = sys.free_voxels > 0.0 ? sys.weighted_row_total / sys.free_voxels : 0.0;
  for (auto& s : sys.step_scale) {
    const float max_col = *std::max_element(s.begin(), s.end());
    // Column floor: voxels seen by a sliver of one ray only would take huge steps.
    SafeReciprocal(&s, kMinRowSumFraction * max_col);
    for (std::size_t i = 0; i < np; ++i) s[i] *= float(relaxation) * sys.free_padded[i];
  }
  return sys;
}

// View v's rays: r = A_v x, then each ray's value scatter(i, b_i, (A_v x)_i), into r (its size);
// returns the view's squared residual |b_v - A_v x|^2.
template <typename Scatter>
double ScatterRays(const Projector& projector, const SartSystem& sys, int v,
                   const std::vector<float>& x, float* r, const Scatter& scatter) {
  const std::size_t n = sys.inv_row[v].size();
  projector.ForwardPadded(x, v, r);
  const float* b = sys.data[v].ptr<float>();
  double view_res2 = 0.0;
#pragma omp parallel for reduction(+ : view_res2) schedule(static)
  for (std::size_t i = 0; i < n; ++i) {
    const float diff = b[i] - r[i];
    view_res2 += double(diff) * diff;
    r[i] = scatter(i, b[i], r[i]);
  }
  return view_res2;
}

double WeightedResidual(const Projector& projector, const SartSystem& sys, int v,
                        const std::vector<float>& x, const float* w, float* r) {
  return ScatterRays(projector, sys, v, x, r,
                     [w](std::size_t i, float b, float ax) { return (b - ax) * w[i]; });
}

std::vector<float> InitialPadded(const Projector& projector, const SartSystem& sys,
                                 const Volume* initial) {
  std::vector<float> x(sys.np, 0.0f);
  if (initial) {
    projector.Pad(*initial, &x);
    for (std::size_t i = 0; i < sys.np; ++i) x[i] *= sys.free_padded[i];
  }
  return x;
}

bool RecordSweep(int it, double res2, double change2, double norm2, const SartSystem& sys,
                 const SweepOptions& options, const SweepCallback& on_sweep, SolveReport* rep) {
  rep->residual.push_back(std::sqrt(res2 / sys.data_norm2));
  const double change = norm2 > 0.0 ? std::sqrt(change2 / norm2) : 0.0;
  rep->relative_change.push_back(change);
  rep->iterations = it + 1;
  if (on_sweep) on_sweep(it, options.iterations);
  if (options.min_relative_change > 0.0 && change < options.min_relative_change) {
    rep->stop_reason = "relative_change";
    return true;
  }
  return false;
}

Volume FinishSolve(const Projector& projector, const std::vector<float>& x,
                   std::chrono::steady_clock::time_point t_start, SolveReport* rep) {
  Volume out(projector.grid());
  projector.Unpad(x, &out);
  rep->solve_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return out;
}

}  // namespace detail

namespace {

// The sweep's kind: SART's additive steps (clamped at 0 or not), or MART's factors.
enum class Step { kAdd, kAddClamped, kMultiply };

// SART: x <- max(x + scale * update, 0); MART: x <- x exp(scale * update) (the exponent bounded,
// so one ray cannot take a voxel to 0 or infinity in one view). Over [0, count), clearing
// update for the next view.
inline void ApplyUpdate(Step step, const float* scale, float* xs, float* upd, std::size_t count) {
  for (std::size_t i = 0; i < count; ++i) {
    float value;
    if (step == Step::kMultiply)
      value = xs[i] * std::exp(std::clamp(scale[i] * upd[i], -20.0f, 20.0f));
    else
      value = xs[i] + scale[i] * upd[i];
    upd[i] = 0.0f;
    if (step == Step::kAddClamped) value = std::max(value, 0.0f);
    xs[i] = value;
  }
}

// What a ray's pixel scatters back: SART its weighted residual W (b - A x); MART the log of
// b / A x (each at least `floor`) times the pixel's weight (W times the row sum: its noise
// weight times its view's), 0 on rays that miss the free voxels.
struct RayStep {
  Step step;
  float floor;
  float operator()(const detail::SartSystem& sys, int v, std::size_t p, float b, float ax) const {
    const float w = sys.inv_row[v][p];
    if (step != Step::kMultiply) return (b - ax) * w;
    if (!(w > 0.0f)) return 0.0f;
    return w * sys.row_sum[v][p] * std::log(std::max(b, floor) / std::max(ax, floor));
  }
};

// Plane by plane, pixels whose rays miss the box are in no plane; their residual is b.
double UnseenResidual2(const Projector& projector, const detail::SartSystem& sys) {
  double unseen_res2 = 0.0;
  for (int v = 0; v < projector.num_views(); ++v) {
    const float* b = sys.data[v].ptr<float>();
    std::vector<uint8_t> seen(sys.inv_row[v].size(), 0);
    for (int py = 1; py <= projector.grid().ny; ++py) {
      const Projector::PixelList list = projector.PlanePixels(v, py);
      for (const int32_t* p = list.begin; p != list.end; ++p) seen[*p] = 1;
    }
    for (std::size_t i = 0; i < seen.size(); ++i)
      if (!seen[i]) unseen_res2 += double(b[i]) * b[i];
  }
  return unseen_res2;
}

// The squared residual, change and norm of one sweep, for RecordSweep.
struct SweepSums {
  double res2 = 0.0, change2 = 0.0, norm2 = 0.0;
};

// The SART/SIRT iterate, padded: x, the sweep's start x_prev, and the back-projected update
// (zero between views).
struct SartIterate {
  std::vector<float> x, x_prev, update;
};

// One sweep plane by plane: each plane is an independent 2-D problem, taken through every view
// of the sweep while its unknowns, update and scales stay in cache.
SweepSums SweepByPlane(const Projector& projector, const detail::SartSystem& sys,
                       bool simultaneous, const RayStep& ray, double unseen_res2,
                       SartIterate* state) {
  const int num_views = projector.num_views();
  const std::size_t plane_size = projector.PlaneSize();
  std::vector<float>& x = state->x;
  std::vector<float>& update = state->update;
  double res2 = unseen_res2, change2 = 0.0, norm2 = 0.0;
#pragma omp parallel reduction(+ : res2, change2, norm2)
  {
    // Per view pixel (only the plane's pixels are used): A x, then what its ray scatters.
    std::vector<float> values;
#pragma omp for schedule(dynamic, 1)
    for (int py = 1; py <= projector.grid().ny; ++py) {
      const std::size_t base = std::size_t(py) * plane_size;
      float* xs = x.data() + base;
      float* upd = update.data() + base;
      float* prev = state->x_prev.data() + base;
      std::copy(xs, xs + plane_size, prev);
      for (int v = 0; v < num_views; ++v) {
        const float* b = sys.data[v].ptr<float>();
        const Projector::PixelList list = projector.PlanePixels(v, py);
        values.resize(std::size_t(projector.width(v)) * projector.height(v));
        projector.ForwardPlane(x.data(), v, py, values.data());
        for (const int32_t* p = list.begin; p != list.end; ++p) {
          const float diff = b[*p] - values[*p];
          res2 += double(diff) * diff;
          values[*p] = ray(sys, v, std::size_t(*p), b[*p], values[*p]);
        }
        projector.BackwardPlane(values.data(), v, py, update.data());
        if (!simultaneous)
          ApplyUpdate(ray.step, sys.step_scale[v].data() + base, xs, upd, plane_size);
      }
      if (simultaneous) ApplyUpdate(ray.step, sys.step_scale[0].data() + base, xs, upd, plane_size);
      for (std::size_t i = 0; i < plane_size; ++i) {
        const double d = double(xs[i]) - prev[i];
        change2 += d * d;
        norm2 += double(xs[i]) * xs[i];
      }
    }
  }  // omp parallel
  return {res2, change2, norm2};
}

// What the rays of view v scatter back (RayStep), into r (its size); returns the view's squared
// residual.
double RaySteps(const Projector& projector, const detail::SartSystem& sys, int v,
                const std::vector<float>& x, const RayStep& ray, float* r) {
  return detail::ScatterRays(projector, sys, v, x, r, [&](std::size_t i, float b, float ax) {
    return ray(sys, v, i, b, ax);
  });
}

// MART's scales, from the rays that count (weight above 0, so a view of weight 0 changes
// neither): the uniform density whose projections have the views' positive total, and the floor
// of b and A x in the logs, a millionth of the largest b (at least the smallest normal float:
// views with no positive pixel give log(1) = 0, not NaN).
struct MartScales {
  float uniform = 0.0f, floor = 0.0f;
};

MartScales MartScalesOf(const detail::SartSystem& sys) {
  double data = 0.0, length = 0.0;
  float largest = 0.0f;
  for (std::size_t v = 0; v < sys.data.size(); ++v) {
    const float* b = sys.data[v].ptr<float>();
    for (std::size_t i = 0; i < sys.inv_row[v].size(); ++i)
      if (sys.inv_row[v][i] > 0.0f) {
        data += std::max(b[i], 0.0f);
        length += sys.row_sum[v][i];
        largest = std::max(largest, b[i]);
      }
  }
  return {length > 0.0 ? float(data / length) : 0.0f,
          std::max(1e-6f * largest, std::numeric_limits<float>::min())};
}

// MART's start on the free voxels: `initial` floored at a thousandth of the uniform density, or
// that density.
std::vector<float> MartStart(const Projector& projector, const detail::SartSystem& sys,
                             const Volume* initial, float uniform) {
  std::vector<float> x =
      initial ? detail::InitialPadded(projector, sys, initial) : std::vector<float>(sys.np);
  for (std::size_t i = 0; i < sys.np; ++i)
    x[i] = initial ? std::max(x[i], 1e-3f * uniform) * sys.free_padded[i]
                   : uniform * sys.free_padded[i];
  return x;
}

// One sweep as whole-volume passes, one per view (SART) or one for all views (SIRT).
// residual: per view, scratch of the view's size.
SweepSums SweepWholeVolume(const Projector& projector, const detail::SartSystem& sys,
                           bool simultaneous, const RayStep& ray, SartIterate* state,
                           std::vector<std::vector<float>>* residual) {
  const int num_views = projector.num_views();
  const std::size_t np = sys.np;
  std::vector<float>& x = state->x;
  std::vector<float>& x_prev = state->x_prev;
  std::vector<float>& update = state->update;
  double res2 = 0.0, change2 = 0.0, norm2 = 0.0;
  if (simultaneous) x_prev = x;
  for (int v = 0; v < num_views; ++v) {
    (*residual)[v].resize(sys.inv_row[v].size());
    float* r = (*residual)[v].data();
    res2 += RaySteps(projector, sys, v, x, ray, r);
    projector.BackwardPadded(r, v, &update);  // update is all zero here
    if (simultaneous) continue;
    // One pass over the volume per view: apply the update, clear it for the next view,
    // and (first view) keep the sweep's starting point or (last view) measure the change.
    const float* scale = sys.step_scale[v].data();
    const bool first = v == 0, last = v == num_views - 1;
#pragma omp parallel for reduction(+ : change2, norm2) schedule(static)
    for (std::size_t i = 0; i < np; ++i) {
      if (first) x_prev[i] = x[i];
      ApplyUpdate(ray.step, scale + i, &x[i], &update[i], 1);
      if (last) {
        const double d = double(x[i]) - x_prev[i];
        change2 += d * d;
        norm2 += double(x[i]) * x[i];
      }
    }
  }
  if (simultaneous) {
    const float* scale = sys.step_scale[0].data();
#pragma omp parallel for reduction(+ : change2, norm2) schedule(static)
    for (std::size_t i = 0; i < np; ++i) {
      ApplyUpdate(ray.step, scale + i, &x[i], &update[i], 1);
      const double d = double(x[i]) - x_prev[i];
      change2 += d * d;
      norm2 += double(x[i]) * x[i];
    }
  }
  return {res2, change2, norm2};
}

// SART, or SIRT when `simultaneous`, or MART when `multiplicative` (ordered by view).
Volume SolveAlgebraic(const Projector& full_projector, const std::vector<cv::Mat>& images,
                      const SweepOptions& options, double relaxation, bool plane_by_plane,
                      bool simultaneous, bool multiplicative,
                      const std::vector<uint8_t>* free_mask, SolveReport* report,
                      const Volume* initial, const SweepCallback& on_sweep, const char* caller) {
  const auto t_start = std::chrono::steady_clock::now();
  const detail::SartSystem sys = detail::BuildSartSystem(
      full_projector, images, free_mask, options, relaxation, simultaneous, caller);
  const detail::SolveProjector solve_projector(full_projector, sys, free_mask != nullptr);
  const Projector& projector = solve_projector.get();
  const MartScales mart = multiplicative ? MartScalesOf(sys) : MartScales{};
  SartIterate state;
  state.x = multiplicative ? MartStart(projector, sys, initial, mart.uniform)
                           : detail::InitialPadded(projector, sys, initial);
  SolveReport local;
  SolveReport& rep = report ? *report : local;
  rep = SolveReport{};
  if (sys.data_norm2 == 0.0) {
    rep.stop_reason = "zero_data";
    Volume out(projector.grid());
    return out;  // every view is empty: the non-negative least-squares solution is zero
  }

  state.x_prev.resize(sys.np);
  state.update.assign(sys.np, 0.0f);
  rep.stop_reason = "iterations";
  const bool by_plane = plane_by_plane && projector.plane_separable();
  rep.plane_by_plane = by_plane;
  const double unseen_res2 = by_plane ? UnseenResidual2(projector, sys) : 0.0;
  std::vector<std::vector<float>> residual(projector.num_views());
  const RayStep ray{multiplicative         ? Step::kMultiply
                    : options.nonnegative  ? Step::kAddClamped
                                           : Step::kAdd,
                    mart.floor};
  for (int it = 0; it < options.iterations; ++it) {
    const SweepSums sums =
        by_plane ? SweepByPlane(projector, sys, simultaneous, ray, unseen_res2, &state)
                 : SweepWholeVolume(projector, sys, simultaneous, ray, &state, &residual);
    if (detail::RecordSweep(it, sums.res2, sums.change2, sums.norm2, sys, options, on_sweep,
                            &rep))
      break;
  }
  return detail::FinishSolve(projector, state.x, t_start, &rep);
}

}  // namespace

Volume SolveSart(const Projector& projector, const std::vector<cv::Mat>& images,
                 const SartOptions& options, const std::vector<uint8_t>* free_mask,
                 SolveReport* report, const Volume* initial, const SweepCallback& on_sweep) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  return SolveAlgebraic(projector, images, options, options.relaxation, options.plane_by_plane,
                        /*simultaneous=*/false, /*multiplicative=*/false, free_mask, report,
                        initial, on_sweep, "SolveSart");
}

Volume SolveMart(const Projector& projector, const std::vector<cv::Mat>& images,
                 const SartOptions& options, const std::vector<uint8_t>* free_mask,
                 SolveReport* report, const Volume* initial, const SweepCallback& on_sweep) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  return SolveAlgebraic(projector, images, options, options.relaxation, options.plane_by_plane,
                        /*simultaneous=*/false, /*multiplicative=*/true, free_mask, report,
                        initial, on_sweep, "SolveMart");
}

Volume SolveSirt(const Projector& projector, const std::vector<cv::Mat>& images,
                 const SirtOptions& options, const std::vector<uint8_t>* free_mask,
                 SolveReport* report, const Volume* initial, const SweepCallback& on_sweep) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  return SolveAlgebraic(projector, images, options, options.relaxation, options.plane_by_plane,
                        /*simultaneous=*/true, /*multiplicative=*/false, free_mask, report,
                        initial, on_sweep, "SolveSirt");
}

Volume Solve(const Projector& projector, const std::vector<cv::Mat>& images,
             const SolverOptions& options, const std::vector<uint8_t>* free_mask,
             SolveReport* report, const Volume* initial, const SweepCallback& on_sweep,
             const IterateCallback& on_iterate) {
  switch (options.method) {
    case SolverMethod::kSart:
      return SolveSart(projector, images, options.Sart(), free_mask, report, initial, on_sweep);
    case SolverMethod::kSirt:
      return SolveSirt(projector, images, options.Sirt(), free_mask, report, initial, on_sweep);
    case SolverMethod::kMart:
      return SolveMart(projector, images, options.Sart(), free_mask, report, initial, on_sweep);
    case SolverMethod::kPsartTv:
      return SolvePsartTv(projector, images, options.PsartTv(), free_mask, report, initial,
                          on_sweep, {}, on_iterate);
    case SolverMethod::kSplitBregmanTv:
      return SolveSplitBregmanTv(projector, images, options.SplitBregmanTv(), free_mask, report,
                                 initial, on_sweep, on_iterate);
  }
  throw std::invalid_argument("Solve: unknown SolverMethod");
}

}  // namespace tomofluid::recon
