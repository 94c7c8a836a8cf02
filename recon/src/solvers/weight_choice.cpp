#include "tomofluid/recon/weight_choice.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace tomofluid::recon {

std::string WeightChoiceOptions::Check() const {
  if (candidates.empty()) return "weight_choice.candidates: empty, expected TV weights > 0";
  for (double c : candidates)
    if (!(c > 0.0 && c <= 100.0))
      return fmt::format("weight_choice.candidates: {}, expected in (0, 100]", c);
  if (!(holdout_fraction > 0.0 && holdout_fraction <= 0.5))
    return fmt::format("weight_choice.holdout_fraction = {}, expected in (0, 0.5]",
                       holdout_fraction);
  if (block_px < 1 || block_px > 64)
    return fmt::format("weight_choice.block_px = {}, expected in [1, 64]", block_px);
  if (frames < 1 || frames > 1000)
    return fmt::format("weight_choice.frames = {}, expected in [1, 1000]", frames);
  if (max_iterations < 0 || max_iterations > 100000)
    return fmt::format("weight_choice.max_iterations = {}, expected in [0, 100000]",
                       max_iterations);
  if (!(smaller_within_noise >= 0.0 && smaller_within_noise < 1.0))
    return fmt::format("weight_choice.smaller_within_noise = {}, expected in [0, 1) (0: off)",
                       smaller_within_noise);
  if (patience < 0 || patience > 100000)
    return fmt::format("weight_choice.patience = {}, expected in [0, 100000]", patience);
  if (max_rounds < 0 || max_rounds > 1000)
    return fmt::format("weight_choice.max_rounds = {}, expected in [0, 1000]", max_rounds);
  for (double w : average_candidates)
    if (!(w > 0.0 && w <= 100.0))
      return fmt::format("weight_choice.average_candidates: {}, expected in (0, 100]", w);
  if (sweeps_candidates.empty())
    return "weight_choice.sweeps_candidates: empty, expected at least one count";
  for (int n : sweeps_candidates)
    if (n < 1 || n > 10000)
      return fmt::format("weight_choice.sweeps_candidates: {}, expected in [1, 10000]", n);
  for (double w : consistency_candidates)
    if (!(w > 0.0 && w <= 1e6))
      return fmt::format("weight_choice.consistency_candidates: {}, expected in (0, 1e6]", w);
  if (!(stop_within_noise >= 0.0 && stop_within_noise <= 1e6))
    return fmt::format("weight_choice.stop_within_noise = {}, expected in [0, 1e6]",
                       stop_within_noise);
  if (!(weight_within_noise >= 0.0 && weight_within_noise <= 1e6))
    return fmt::format("weight_choice.weight_within_noise = {}, expected in [0, 1e6]",
                       weight_within_noise);
  return {};
}

namespace {

// The candidate of the chosen weight, or nullptr (the choice kept its fallback untried).
const WeightCandidate* Winner(const WeightChoice& choice) {
  for (const WeightCandidate& k : choice.candidates)
    if (k.weight == choice.chosen) return &k;
  return nullptr;
}

// The one-standard-error rule of cross-validation: the other choice only where it lowers the
// reference's held-back score by more than the standard error of the paired difference. A gain
// within rounding of the score (a millionth), as between equal volumes averaged, is none.
bool BeyondItsError(double gain, double se, double reference_score) {
  return gain > se && gain > 1e-6 * reference_score;
}

// Every frame's held-back terms after iteration index `at` (frame_terms[frame][iteration]; a
// frame whose solve stopped sooner gives its last), in frame order.
std::vector<HeldOutTerm> TermsAt(
    const std::vector<std::vector<std::vector<HeldOutTerm>>>& frame_terms, std::size_t at) {
  std::vector<HeldOutTerm> all;
  for (const std::vector<std::vector<HeldOutTerm>>& terms : frame_terms) {
    if (terms.empty()) continue;
    const std::vector<HeldOutTerm>& t = terms[std::min(at, terms.size() - 1)];
    all.insert(all.end(), t.begin(), t.end());
  }
  return all;
}

}  // namespace

double ScorePerPixel(const WeightChoice& choice) {
  const WeightCandidate* w = Winner(choice);
  if (!choice.ran || choice.held_out_total <= 0 || !w)
    return std::numeric_limits<double>::infinity();
  return w->score / double(choice.held_out_total);
}

double SecondDifferenceNoiseSigma(const cv::Mat& image, const cv::Mat& where) {
  std::vector<float> d;
  for (int r = 0; r < image.rows; ++r) {
    const float* b = image.ptr<float>(r);
    const uint8_t* m = where.empty() ? nullptr : where.ptr<uint8_t>(r);
    for (int c = 1; c + 1 < image.cols; ++c)
      if (!m || (m[c - 1] && m[c] && m[c + 1]))
        d.push_back(std::abs(b[c - 1] - 2.0f * b[c] + b[c + 1]));
  }
  if (d.size() < 16) return 0.0;
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  // A second difference of white noise has variance 6 sigma^2; 1.4826 median |.| is its rms.
  return 1.4826 * double(d[d.size() / 2]) / std::sqrt(6.0);
}

namespace {

// A fixed pseudo-random number in [0, 1) per (view, pixel, salt): the same pixels are held back
// for every candidate and on every run; salt 0 (every frame alike) or the frame's own.
double PixelDraw(int view, std::size_t pixel, uint64_t salt) {
  uint64_t z = (uint64_t(view) << 40) ^ uint64_t(pixel) ^ 0x9e3779b97f4a7c15ull ^
               (salt * 0xd6e8feb86659fd93ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return double(z >> 11) * 0x1.0p-53;
}

// What one frame's solves share: the training weights (held-back pixels 0) and, per captured
// view, the held-back pixels and their score weights.
struct HeldOut {
  std::vector<cv::Mat> training;                // per solve view (empty Mat: all 1)
  std::vector<std::vector<int32_t>> pixels;     // per captured view
  std::vector<std::vector<int64_t>> keys;       // parallel to pixels: HeldOutKey, frame slot 0
  std::vector<std::vector<float>> score_weight;  // parallel to pixels
  std::vector<cv::Mat> seen;                    // per captured view, CV_8U: rays meet the hull
  std::vector<cv::Mat> inv_row;                 // per captured view: 1 / the ray's length there
  int64_t count = 0;
};

HeldOut HoldOut(const Projector& projector, const WeightChoiceFrame& f, double fraction,
                int block, uint64_t salt = 0) {
  const int views = projector.num_views();
  const int captured = f.captured_views > 0 ? std::min(f.captured_views, views) : views;
  const Grid& grid = projector.grid();
  Volume free(grid, 1.0f);
  if (f.hull && !f.hull->empty())
    for (std::size_t i = 0; i < grid.size(); ++i) free.data[i] = (*f.hull)[i] ? 1.0f : 0.0f;
  HeldOut h;
  // HeldOutKey's fields: views < 2^8, tiles < 2^28 per view.
  if (captured > 255)
    throw std::invalid_argument(fmt::format(
        "weight choice: {} captured views, at most 255 can be held back", captured));
  h.training.resize(views);
  h.pixels.resize(captured);
  h.keys.resize(captured);
  h.score_weight.resize(captured);
  for (int v = 0; v < views; ++v) {
    const bool given = f.pixel_weights && std::size_t(v) < f.pixel_weights->size() &&
                       !(*f.pixel_weights)[v].empty();
    if (given) h.training[v] = (*f.pixel_weights)[v].clone();
    if (v >= captured) continue;
    const cv::Mat rows = projector.Forward(free, v);  // ray length through the free voxels
    double max_row = 0.0;
    cv::minMaxLoc(rows, nullptr, &max_row);
    cv::Mat seen(rows.size(), CV_8U, cv::Scalar(0));
    cv::Mat inv_row(rows.size(), CV_32F, cv::Scalar(0.0f));
    if (!given) h.training[v] = cv::Mat(rows.size(), CV_32F, cv::Scalar(1.0f));
    float* w = h.training[v].ptr<float>();
    const float* r = rows.ptr<float>();
    const std::size_t tiles_x = std::size_t((rows.cols + block - 1) / block);
    if (tiles_x * std::size_t((rows.rows + block - 1) / block) >= (std::size_t(1) << 28))
      throw std::invalid_argument(fmt::format(
          "weight choice: view {} of {}x{} pixels has 2^28 tiles of {} pixels or more "
          "(weight_choice.block_px larger)", v, rows.cols, rows.rows, block));
    for (std::size_t p = 0; p < rows.total(); ++p) {
      // The solve's own floor for grazing rays (kMinRowSumFraction in sart.cpp).
      if (!(r[p] > 1e-3 * max_row) || w[p] <= 0.0f) continue;
      seen.data[p] = 1;
      inv_row.ptr<float>()[p] = 1.0f / r[p];
      const std::size_t row = p / std::size_t(rows.cols), col = p % std::size_t(rows.cols);
      const std::size_t tile = (row / block) * tiles_x + col / block;
      if (PixelDraw(v, tile, salt) >= fraction) continue;
      h.pixels[v].push_back(int32_t(p));
      h.keys[v].push_back(HeldOutKey(0, v, int64_t(tile), int((row % block) * block + col % block)));
      h.score_weight[v].push_back(std::min(w[p], 1.0f));
      w[p] = 0.0f;
    }
    h.seen.push_back(seen);
    h.inv_row.push_back(inv_row);
    h.count += int64_t(h.pixels[v].size());
  }
  return h;
}

// Calls f(p, w_p / (A 1)_p) for each pixel p of view v that the solve fitted (seen, not held
// back): SART's row weight times the pixel weight, as the solve weighs it.
template <typename F>
void ForEachFitted(const HeldOut& h, std::size_t v, F&& f) {
  const float* w = h.training[v].ptr<float>();
  const float* m = h.inv_row[v].ptr<float>();
  const uint8_t* seen = h.seen[v].ptr<uint8_t>();
  for (std::size_t p = 0; p < h.seen[v].total(); ++p)
    if (seen[p] && w[p] > 0.0f) f(p, std::min(w[p], 1.0f) * m[p]);
}

// Calls f(k, w_p (b_p - a_p)^2) for each held-back pixel p = h.pixels[v][k] of view v, in order
// (b: the view's image, a: its prediction): the terms of the held-back score.
template <typename F>
void ForEachHeldOut(const HeldOut& h, std::size_t v, const float* b, const float* a, F&& f) {
  for (std::size_t k = 0; k < h.pixels[v].size(); ++k) {
    const int32_t p = h.pixels[v][k];
    const double d = double(b[p]) - a[p];
    f(k, h.score_weight[v][k] * d * d);
  }
}

// The HeldOutKey of view v's k-th held-back pixel in frame slot `slot` (the fields are disjoint).
int64_t KeyOf(const HeldOut& h, int slot, std::size_t v, std::size_t k) {
  return HeldOutKey(slot, 0, 0, 0) | h.keys[v][k];
}

// The keys (HeldOutKey) of HeldOutTerms' terms for frame slot `slot`, in their order.
void HeldOutKeys(const HeldOut& h, int slot, std::vector<int64_t>* keys) {
  for (std::size_t v = 0; v < h.pixels.size(); ++v)
    for (std::size_t k = 0; k < h.pixels[v].size(); ++k) keys->push_back(KeyOf(h, slot, v, k));
}

// Each held-back pixel's term of Score, appended to *terms.
void HeldOutTerms(const Projector& projector, const WeightChoiceFrame& f, const HeldOut& h,
                  const Volume& x, std::vector<double>* terms) {
  for (std::size_t v = 0; v < h.pixels.size(); ++v) {
    if (h.pixels[v].empty()) continue;
    const cv::Mat pred = projector.Forward(x, int(v));
    ForEachHeldOut(h, v, (*f.images)[v].ptr<float>(), pred.ptr<float>(),
                   [&](std::size_t, double term) { terms->push_back(term); });
  }
}

// The held-back residual of x; in *training (when given) the data term's residual on the
// pixels that were fitted (the seen pixels not held back), weighted as the solve weighs them:
// w_p / (A 1)_p (SART's row weight times the pixel weight; view weights left out); and in
// *terms (when given) each held-back pixel's term, keyed by (frame_slot, view, pixel).
double Score(const Projector& projector, const WeightChoiceFrame& f, const HeldOut& h,
             const Volume& x, double* training = nullptr,
             std::vector<HeldOutTerm>* terms = nullptr, int frame_slot = 0) {
  double score = 0.0, fitted = 0.0;
  for (std::size_t v = 0; v < h.pixels.size(); ++v) {
    if (h.pixels[v].empty() && !training) continue;
    const cv::Mat pred = projector.Forward(x, int(v));
    const float* b = (*f.images)[v].ptr<float>();
    const float* a = pred.ptr<float>();
    ForEachHeldOut(h, v, b, a, [&](std::size_t k, double term) {
      score += term;
      if (terms) terms->push_back({KeyOf(h, frame_slot, v, k), term});
    });
    if (!training) continue;
    ForEachFitted(h, v, [&](std::size_t p, double weight) {
      const double d = double(b[p]) - a[p];
      fitted += weight * d * d;
    });
  }
  if (training) *training = fitted;
  return score;
}

// Each captured view's noise, SecondDifferenceNoiseSigma over its seen pixels (into *sigmas,
// when given), and the held-back pixels' noise floor: sum over them of w_p sigma_view^2.
double NoiseFloor(const WeightChoiceFrame& f, const HeldOut& h, std::vector<double>* sigmas) {
  double floor = 0.0;
  for (std::size_t v = 0; v < h.pixels.size(); ++v) {
    const double sigma = SecondDifferenceNoiseSigma((*f.images)[v], h.seen[v]);
    if (sigmas) sigmas->push_back(sigma);
    for (float w : h.score_weight[v]) floor += w * sigma * sigma;
  }
  return floor;
}

// The discrepancy principle's level on the fitted pixels: sum over them of
// w_p / (A 1)_p sigma_view^2 (sigma_view: SecondDifferenceNoiseSigma of the view over its seen
// pixels), the training residual's expected value at the exact volume.
double TrainingNoise(const HeldOut& h, const std::vector<double>& sigma) {
  double level = 0.0;
  for (std::size_t v = 0; v < h.seen.size() && v < sigma.size(); ++v) {
    ForEachFitted(h, v, [&](std::size_t, double weight) {
      level += weight * sigma[v] * sigma[v];
    });
  }
  return level;
}

}  // namespace

double PairedStandardError(const std::vector<double>& a, const std::vector<double>& b,
                           const std::vector<int64_t>& keys) {
  const std::size_t n = std::min({a.size(), b.size(), keys.size()});
  std::vector<std::pair<int64_t, double>> d(n);  // (tile, difference)
  for (std::size_t i = 0; i < n; ++i) d[i] = {HeldOutTile(keys[i]), a[i] - b[i]};
  std::sort(d.begin(), d.end(),
            [](const auto& x, const auto& y) { return x.first < y.first; });
  std::vector<double> sums;  // per tile
  for (std::size_t i = 0; i < n; ++i) {
    if (i == 0 || d[i].first != d[i - 1].first) sums.push_back(0.0);
    sums.back() += d[i].second;
  }
  const std::size_t m = sums.size();
  if (m < 2) return 0.0;
  double mean = 0.0;
  for (double x : sums) mean += x;
  mean /= double(m);
  double var = 0.0;
  for (double x : sums) var += (x - mean) * (x - mean);
  var /= double(m - 1);
  return std::sqrt(double(m) * var);
}

std::vector<HeldOutTerm> WinnerTerms(const WeightChoice& choice) {
  const WeightCandidate* w = Winner(choice);
  return w ? w->terms : std::vector<HeldOutTerm>{};
}

PairedGain PairedHeldOutGain(const WeightChoice& fine, const WeightChoice& coarse) {
  return PairedHeldOutGain(WinnerTerms(fine), WinnerTerms(coarse));
}

PairedGain PairedHeldOutGain(std::vector<HeldOutTerm> f, std::vector<HeldOutTerm> c) {
  const auto by_key = [](const HeldOutTerm& a, const HeldOutTerm& b) { return a.key < b.key; };
  std::sort(f.begin(), f.end(), by_key);
  std::sort(c.begin(), c.end(), by_key);
  std::vector<double> a, b;  // coarse, fine, on the pixels both held back
  std::vector<int64_t> keys;
  for (std::size_t i = 0, j = 0; i < f.size() && j < c.size();) {
    if (f[i].key < c[j].key) {
      ++i;
    } else if (c[j].key < f[i].key) {
      ++j;
    } else {
      keys.push_back(f[i].key);
      a.push_back(c[j++].term);
      b.push_back(f[i++].term);
    }
  }
  PairedGain g;
  g.pixels = int64_t(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) g.gain += a[i] - b[i];
  g.se = PairedStandardError(a, b, keys);
  return g;
}

std::vector<HeldOutTerm> WinnerHeldOutTermsThrough(const Projector& projector,
                                                   const Projector& score_with,
                                                   const std::vector<WeightChoiceFrame>& frames,
                                                   const SolverOptions& solver,
                                                   const WeightChoiceOptions& options,
                                                   const WeightChoice& choice) {
  std::vector<HeldOutTerm> terms;
  if (!choice.ran || score_with.num_views() != projector.num_views()) return terms;
  SolverOptions o = solver;
  o.tv_weight = choice.chosen;
  o.iterations = choice.chosen_iterations;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const HeldOut held = HoldOut(projector, frames[k], options.holdout_fraction, options.block_px);
    o.pixel_weights = held.training;
    const std::vector<uint8_t>* hull =
        frames[k].hull && !frames[k].hull->empty() ? frames[k].hull : nullptr;
    const Volume x = Solve(projector, *frames[k].images, o, hull, nullptr, nullptr, {}, {});
    Score(score_with, frames[k], held, x, nullptr, &terms, int(k));
  }
  return terms;
}

WeightChoice ChooseTvWeight(const Projector& projector,
                            const std::vector<WeightChoiceFrame>& frames,
                            const SolverOptions& solver, const WeightChoiceOptions& options) {
  return ChooseSolveSettings(projector, frames, solver, options, true, false);
}

std::size_t EarlyStopIndex(const std::vector<double>& scores, int patience,
                           double stop_within_noise, double noise_floor) {
  // Early stopping on the held-back score; a minimum far above the noise is the solve's own
  // transient or the model's limit, not the start of fitting the noise, so the patience does
  // not stop there.
  const double stop_below = stop_within_noise > 0.0 ? stop_within_noise * noise_floor
                                                    : std::numeric_limits<double>::infinity();
  std::size_t at = 0;
  for (std::size_t i = 1; i < scores.size(); ++i) {
    if (scores[i] < scores[at]) at = i;
    if (patience > 0 && i - at >= std::size_t(patience) && scores[at] <= stop_below) return at;
  }
  // A score that never came down near the noise: the noise is not what limits the fit, nothing
  // to stop early for, so the full count.
  if (patience > 0 && !scores.empty() && scores[at] > stop_below) return scores.size() - 1;
  return at;
}

std::size_t LaterMinimumIndex(
    const std::vector<double>& scores, std::size_t at,
    const std::vector<std::vector<std::vector<HeldOutTerm>>>& frame_terms) {
  // A later minimum that beats the early stop by more than the standard error over the tiles:
  // the rise the patience stopped at was a transient (split Bregman's held-back score need not
  // fall monotonically), not the fit turning to the noise.
  if (scores.empty()) return at;
  const std::size_t lowest =
      std::size_t(std::min_element(scores.begin(), scores.end()) - scores.begin());
  if (lowest <= at) return at;
  // the gain: the stop's terms less the later minimum's
  const PairedGain g = PairedHeldOutGain(TermsAt(frame_terms, lowest), TermsAt(frame_terms, at));
  return BeyondItsError(g.gain, g.se, scores[at]) ? lowest : at;
}

WeightChoice ChooseSolveSettings(const Projector& projector,
                                 const std::vector<WeightChoiceFrame>& frames,
                                 const SolverOptions& solver, const WeightChoiceOptions& options,
                                 bool choose_weight, bool choose_iterations,
                                 double beyond_noise_weight) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  if (!(beyond_noise_weight >= 0.0))
    throw std::invalid_argument(
        fmt::format("ChooseSolveSettings: beyond_noise_weight = {}, expected >= 0",
                    beyond_noise_weight));
  const auto t0 = std::chrono::steady_clock::now();
  WeightChoice choice;
  // The weight kept where the choice cannot take one.
  const double fallback_weight = solver.tv_weight;
  choice.fallback_weight = fallback_weight;
  choice.chosen = fallback_weight;
  // With the iterations alone: the two-camera weight where the held-back pixels cannot judge
  // (beyond the noise), and where nothing is chosen, as on a run without the choice.
  const bool gated = !choose_weight && beyond_noise_weight > 0.0 &&
                     beyond_noise_weight != solver.tv_weight;
  if (gated) {
    choice.beyond_noise_weight = beyond_noise_weight;
    choice.chosen = beyond_noise_weight;
  }
  // The iterations' bound (and the fallback of a TV solve): weight_choice.max_iterations, or
  // solver.iterations' number.
  const bool tv = solver.method == SolverMethod::kPsartTv ||
                  solver.method == SolverMethod::kSplitBregmanTv;
  const int max_iterations =
      choose_iterations && options.max_iterations > 0 ? options.max_iterations : solver.iterations;
  choice.chosen_iterations = tv ? max_iterations : solver.iterations;
  choice.iterations_chosen = choose_iterations;
  choice.parameter = choose_weight && choose_iterations ? "solver.tv_weight, solver.iterations"
                     : choose_iterations                ? "solver.iterations"
                                                        : "solver.tv_weight";
  choice.holdout_fraction = options.holdout_fraction;
  auto done = [&](std::string reason) {
    choice.reason = std::move(reason);
    choice.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!choice.ran)
      spdlog::warn("recon: {} auto: kept {} ({})", choice.parameter,
                   choose_iterations ? fmt::format("{}, {} iterations", choice.chosen,
                                                   choice.chosen_iterations)
                                     : fmt::format("{}", choice.chosen),
                   choice.reason);
    return choice;
  };
  if (!tv)
    return done(fmt::format("solver.method {} has no TV term", SolverMethodName(solver.method)));
  if (frames.empty()) return done("no frame to choose on");
  std::vector<HeldOut> held;
  for (const WeightChoiceFrame& f : frames) {
    if (!f.images || int(f.images->size()) != projector.num_views())
      throw std::invalid_argument("ChooseTvWeight: a frame without one image per projector view");
    held.push_back(HoldOut(projector, f, options.holdout_fraction, options.block_px));
    choice.frames.push_back(f.frame_index);
    std::vector<double> sigmas;  // per captured view
    choice.noise_floor += NoiseFloor(f, held.back(), &sigmas);
    if (held.size() == 1) choice.noise_sigma = sigmas;
    if (choose_iterations) choice.training_noise += TrainingNoise(held.back(), sigmas);
  }
  choice.held_out_pixels = held.front().count;
  for (const HeldOut& h : held) choice.held_out_total += h.count;
  for (const HeldOut& h : held)
    if (h.count == 0)
      return done("no pixel to hold back (the rays of no captured pixel meet the hull)");

  // Per frame, the held-back terms after each iteration of the candidate being evaluated.
  std::vector<std::vector<std::vector<HeldOutTerm>>> frame_terms(frames.size());
  auto evaluate = [&](double weight) {
    for (const WeightCandidate& c : choice.candidates)
      if (std::abs(c.weight - weight) <= 1e-12 * weight) return;
    SolverOptions o = solver;
    o.tv_weight = weight;
    o.iterations = max_iterations;
    WeightCandidate c;
    c.weight = weight;
    c.iterations = o.iterations;
    std::vector<double> fitted;  // the training residual after each iteration, summed
    if (choose_iterations) {
      c.scores.assign(std::size_t(max_iterations), 0.0);
      fitted.assign(std::size_t(max_iterations), 0.0);
    }
    for (std::size_t k = 0; k < frames.size(); ++k) {
      o.pixel_weights = held[k].training;
      const std::vector<uint8_t>* hull =
          frames[k].hull && !frames[k].hull->empty() ? frames[k].hull : nullptr;
      // The held-back and the training residual after each iteration, and the held-back terms.
      std::vector<double> after, train;
      std::vector<std::vector<HeldOutTerm>>& terms = frame_terms[k];
      terms.clear();
      auto score = [&](const Volume& x) {
        train.emplace_back();
        after.push_back(Score(projector, frames[k], held[k], x,
                              choose_iterations ? &train.back() : nullptr,
                              &terms.emplace_back(), int(k)));
      };
      IterateCallback on_iterate;
      if (choose_iterations) on_iterate = [&](int, const Volume& x) { score(x); };
      const Volume x = Solve(projector, *frames[k].images, o, hull, nullptr, nullptr, {},
                             on_iterate);
      if (!choose_iterations || after.empty()) score(x);  // (after.empty(): zero data)
      if (choose_iterations) {
        for (std::size_t i = 0; i < c.scores.size(); ++i) {
          c.scores[i] += after[std::min(i, after.size() - 1)];
          fitted[i] += train[std::min(i, train.size() - 1)];
        }
      } else {
        c.score += after.back();
      }
      ++choice.solves;
    }
    std::size_t at = 0;
    if (choose_iterations) {
      at = EarlyStopIndex(c.scores, options.patience, options.stop_within_noise,
                          choice.noise_floor);
      // With the weight fixed only: over a grid of weights, the smaller ones' later minima
      // would win the weight too, and at 300 photo-electrons that pair (0.0005, 22 iterations)
      // lost 0.75 / 0.83 dB to the patience's (docs/reconstruction.md, "When to stop").
      if (!choose_weight) {
        const std::size_t stopped = at;
        at = LaterMinimumIndex(c.scores, at, frame_terms);
        if (at != stopped) c.early_stop_iterations = int(stopped) + 1;
      }
      c.score = c.scores[at];
      c.iterations = int(at) + 1;
      // The discrepancy principle, recorded beside it: the first iteration whose training
      // residual is at most the noise level the images' second differences give.
      for (std::size_t i = 0; i < fitted.size() && c.discrepancy_iterations == 0; ++i)
        if (fitted[i] <= choice.training_noise) c.discrepancy_iterations = int(i) + 1;
      c.training_residual = std::move(fitted);
    }
    c.terms = TermsAt(frame_terms, at);
    choice.candidates.push_back(std::move(c));
  };
  auto best = [&] {
    return *std::min_element(choice.candidates.begin(), choice.candidates.end(),
                             [](const WeightCandidate& a, const WeightCandidate& b) {
                               return a.score < b.score;
                             });
  };
  // The gate (weight_within_noise), judged on the grid's least score: beyond the noise the
  // fallback is kept, unless (larger_beyond_noise) a larger weight beats it beyond its error.
  // The refinement can only lower that score, so the judgement is the same after it, and it is
  // not run where it could only move a weight the gate would not take (a quarter of the choice's
  // solves on the dense smoke): beyond the noise with the grid's winner at most the fallback.
  bool beyond_noise = false;
  if (!choose_weight) {
    evaluate(solver.tv_weight);
    // The gate on the config's weight: beyond the noise its residual is the model's error, which
    // the two-camera weight is for (docs/reconstruction.md, "Two views: a weight of their own").
    const bool judged = options.weight_within_noise > 0.0 && choice.noise_floor > 0.0;
    const bool within = judged && choice.candidates.front().score / choice.noise_floor <=
                                      options.weight_within_noise;
    beyond_noise = gated && judged && !within;
    if (beyond_noise) evaluate(beyond_noise_weight);
    // Within the noise the held-back pixels can judge the weight: a smaller one too
    // (smaller_within_noise), taken below where it beats the config's beyond the standard error.
    choice.smaller_tried =
        within && options.smaller_within_noise > 0.0 && choice.candidates.size() == 1;
    if (choice.smaller_tried) evaluate(solver.tv_weight * options.smaller_within_noise);
  } else {
    for (double c : options.candidates) evaluate(c);
    std::vector<double> grid = options.candidates;
    std::sort(grid.begin(), grid.end());
    beyond_noise = options.weight_within_noise > 0.0 && choice.noise_floor > 0.0 &&
                   best().score / choice.noise_floor > options.weight_within_noise;
    const bool above_fallback = options.larger_beyond_noise && best().weight > fallback_weight;
    if (options.refine && (!beyond_noise || above_fallback)) {
      // Past an edge winner one more step of the grid's ratio, then the geometric midpoints on
      // either side of the winner among all weights tried.
      const double w = best().weight;
      if (grid.size() > 1 && w == grid.back()) evaluate(w * grid.back() / grid[grid.size() - 2]);
      if (grid.size() > 1 && w == grid.front()) evaluate(w * grid.front() / grid[1]);
      const double b = best().weight;
      std::vector<double> tried;
      for (const WeightCandidate& c : choice.candidates) tried.push_back(c.weight);
      std::sort(tried.begin(), tried.end());
      const auto at = std::find(tried.begin(), tried.end(), b);
      if (at != tried.begin()) evaluate(std::sqrt(b * *(at - 1)));
      if (at + 1 != tried.end()) evaluate(std::sqrt(b * *(at + 1)));
    }
  }
  double lo = std::numeric_limits<double>::infinity(), hi = 0.0;
  for (const WeightCandidate& c : choice.candidates) {
    lo = std::min(lo, c.score);
    hi = std::max(hi, c.score);
    for (double s : c.scores) hi = std::max(hi, s);
  }
  if (!std::isfinite(hi) || !(hi - lo > 1e-9 * hi))
    return done(choose_weight ? "the held-back residual does not depend on the weight (e.g. "
                                "all-zero images)"
                              : "the held-back residual does not depend on the iterations (e.g. "
                                "all-zero images)");
  choice.ran = true;
  const WeightCandidate least = best();
  WeightCandidate winner = least;
  // A candidate's score over the least, paired pixel by pixel, and its standard error over the
  // held-back tiles.
  auto measure_excess = [&](WeightCandidate& c) {
    const PairedGain g = PairedHeldOutGain(least.terms, c.terms);
    c.excess = g.gain;
    c.excess_se = g.se;
  };
  if (choose_weight) {
    // The largest weight of those tried that the held-back tiles cannot tell from the least.
    choice.one_se_weight = least.weight;
    for (WeightCandidate& c : choice.candidates) {
      measure_excess(c);
      if (c.weight > choice.one_se_weight && !BeyondItsError(c.excess, c.excess_se, least.score))
        choice.one_se_weight = c.weight;
    }
    if (options.one_standard_error)
      for (const WeightCandidate& c : choice.candidates)
        if (c.weight == choice.one_se_weight) winner = c;
  }
  if (gated) {
    // Not the least score: the config's weight within the noise, the two-camera one beyond it.
    winner = choice.candidates[beyond_noise ? 1 : 0];
    choice.least_score_over_noise =
        choice.noise_floor > 0.0 ? choice.candidates.front().score / choice.noise_floor : 0.0;
    choice.weight_beyond_noise = beyond_noise;
    spdlog::info("recon: solver.iterations auto: the held-back residual at solver.tv_weight {} is "
                 "{:.3g} times the noise floor ({} weight_within_noise {}): two orthographic "
                 "cameras, the weight {}", solver.tv_weight, choice.least_score_over_noise,
                 beyond_noise ? "above" : "within", options.weight_within_noise, winner.weight);
  }
  if (choice.smaller_tried) {
    // The config's weight unless the smaller one's held-back terms beat it beyond their error.
    const WeightCandidate& config = choice.candidates.front();
    const WeightCandidate& smaller = choice.candidates.back();
    const PairedGain g = PairedHeldOutGain(smaller.terms, config.terms);  // config's - smaller's
    choice.smaller_gain = g.gain;
    choice.smaller_gain_se = g.se;
    choice.smaller_taken = BeyondItsError(g.gain, g.se, config.score);
    winner = choice.smaller_taken ? smaller : config;
    spdlog::info("recon: solver.iterations auto: the held-back residual at solver.tv_weight {} is "
                 "within the noise; {:.3g} {} it by {:.4g} (standard error {:.3g}): the weight {}",
                 config.weight, smaller.weight, g.gain > 0.0 ? "beats" : "trails",
                 std::abs(g.gain), g.se, winner.weight);
  }
  if (choose_weight && choice.noise_floor > 0.0) {
    choice.least_score_over_noise = least.score / choice.noise_floor;
    if (beyond_noise) {
      // The held-back score is the model's error more than the noise: the fallback weight. That
      // error favours the smaller weights, so a winner larger than the fallback is the data's
      // lower bound on the weight: it is taken where it beats the fallback beyond its error.
      choice.weight_beyond_noise = true;
      const std::size_t tried = choice.candidates.size();
      evaluate(fallback_weight);
      if (choice.candidates.size() > tried) measure_excess(choice.candidates.back());
      WeightCandidate fallback;
      for (const WeightCandidate& c : choice.candidates)
        if (std::abs(c.weight - fallback_weight) <= 1e-12 * fallback_weight) fallback = c;
      if (options.larger_beyond_noise && winner.weight > fallback.weight) {
        const PairedGain g = PairedHeldOutGain(winner.terms, fallback.terms);
        choice.over_fallback_gain = g.gain;
        choice.over_fallback_gain_se = g.se;
        choice.larger_than_fallback = BeyondItsError(g.gain, g.se, fallback.score);
      }
      if (!choice.larger_than_fallback) winner = fallback;
      spdlog::info("recon: solver.tv_weight auto: the least held-back residual, {:.4g}, is {:.3g} "
                   "times the noise floor (above weight_within_noise {}): {}",
                   least.score, choice.least_score_over_noise, options.weight_within_noise,
                   choice.larger_than_fallback
                       ? fmt::format("took {:.3g}, above the fallback {:.3g} by {:.4g} (standard "
                                     "error {:.3g})", winner.weight, fallback.weight,
                                     choice.over_fallback_gain, choice.over_fallback_gain_se)
                       : fmt::format("kept {}", winner.weight));
    }
  }
  choice.chosen = winner.weight;
  if (choose_iterations) choice.chosen_iterations = winner.iterations;
  std::string scores;
  for (const WeightCandidate& c : choice.candidates)
    scores += choose_iterations ? fmt::format(" {:.3g}@{}:{:.4g}", c.weight, c.iterations, c.score)
                                : fmt::format(" {:.3g}:{:.4g}", c.weight, c.score);
  spdlog::info("recon: {} auto: {:.4g}{} of{} (weight{}:held-back residual, {} pixels of {} "
               "frame(s), noise floor {:.4g})", choice.parameter, choice.chosen,
               choose_iterations ? fmt::format(", {} iterations", choice.chosen_iterations) : "",
               scores, choose_iterations ? "@iterations" : "", choice.held_out_pixels,
               frames.size(), choice.noise_floor);
  return done("");
}

namespace {

// One sweeps count's held-back scores: scores[k][j] after k rounds at average weight j, and each
// one's terms pixel by pixel.
struct ScoreTable {
  std::vector<std::vector<double>> scores;
  std::vector<std::vector<std::vector<double>>> terms;
  std::vector<std::vector<std::vector<double>>> through;  // the same terms through score_with
};

struct StatePick {
  std::size_t k = 0, j = 0;  // rounds, average weight
  double score = 0.0;
  double average_gain = 0.0, average_gain_se = 0.0;
};

// The least score, fewer rounds and then the smaller weight on a tie; with the rounds fixed
// (rounds_auto false), only the state after all of them. An average is kept only where it beats
// the best state without one by more than the standard error of that difference (the
// one-standard-error rule of cross-validation: the simpler model unless the data clearly favour
// the other).
StatePick PickState(const ScoreTable& t, const std::vector<int64_t>& keys, bool rounds_auto) {
  const std::size_t from = rounds_auto ? 0 : t.scores.size() - 1;
  std::size_t best_k = from, best_j = 0, plain_k = from;
  for (std::size_t k = from; k < t.scores.size(); ++k) {
    if (t.scores[k][0] < t.scores[plain_k][0]) plain_k = k;
    for (std::size_t j = 0; j < t.scores[k].size(); ++j)
      if (t.scores[k][j] < t.scores[best_k][best_j]) {
        best_k = k;
        best_j = j;
      }
  }
  StatePick p;
  if (best_j > 0) {
    p.average_gain = t.scores[plain_k][0] - t.scores[best_k][best_j];
    p.average_gain_se = PairedStandardError(t.terms[plain_k][0], t.terms[best_k][best_j], keys);
    if (!BeyondItsError(p.average_gain, p.average_gain_se, t.scores[plain_k][0])) {
      best_k = plain_k;
      best_j = 0;
    }
  }
  p.k = best_k;
  p.j = best_j;
  p.score = t.scores[best_k][best_j];
  return p;
}

// Of states picked on their tables, the first the reference: the index of least score, kept only
// where that state beats the reference's by more than the standard error of the paired
// difference (else 0). *gain and *se are that difference and its standard error (left as they
// were when the reference scored least).
std::size_t BeyondTheReference(const std::vector<const ScoreTable*>& tables,
                               const std::vector<StatePick>& picks,
                               const std::vector<int64_t>& keys, double* gain, double* se) {
  std::size_t best = 0;
  for (std::size_t i = 1; i < picks.size(); ++i)
    if (picks[i].score < picks[best].score) best = i;
  if (best == 0) return 0;
  const StatePick& a = picks.front();
  const StatePick& b = picks[best];
  *gain = a.score - b.score;
  *se = PairedStandardError(tables.front()->terms[a.k][a.j], tables[best]->terms[b.k][b.j], keys);
  return BeyondItsError(*gain, *se, a.score) ? best : 0;
}

}  // namespace

TemporalChoice ChooseTemporalRounds(const Projector& projector,
                                    const std::vector<WeightChoiceFrame>& frames,
                                    const SolverOptions& solver, const TemporalOptions& temporal,
                                    const VolumeFlowOptions& flow,
                                    const WeightChoiceOptions& options,
                                    const Projector* score_with) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  if (score_with && score_with->num_views() != projector.num_views())
    throw std::invalid_argument("ChooseTemporalRounds: score_with has other views");
  const auto t0 = std::chrono::steady_clock::now();
  TemporalChoice choice;
  choice.max_rounds = options.max_rounds > 0 && temporal.outer_iterations_auto
                          ? options.max_rounds
                          : temporal.outer_iterations;
  choice.average_chosen = temporal.frame_average_auto;
  choice.average_candidates = {temporal.frame_average_auto ? 0.0 : temporal.frame_average};
  if (temporal.frame_average_auto)
    choice.average_candidates.insert(choice.average_candidates.end(),
                                     options.average_candidates.begin(),
                                     options.average_candidates.end());
  choice.chosen_average = choice.average_candidates.front();
  choice.chosen_rounds = choice.max_rounds;
  choice.sweeps_chosen = temporal.sweeps_auto;
  choice.sweeps_candidates =
      temporal.sweeps_auto ? options.sweeps_candidates : std::vector<int>{temporal.sweeps};
  choice.chosen_sweeps = choice.sweeps_candidates.front();
  // The consistency weights: 0 (the term off) first; only the x-step of the tomofluid method has
  // the term, and only the rounds use it.
  choice.consistency_chosen = temporal.consistency_weight_auto;
  choice.consistency_candidates = {temporal.consistency_weight_auto ? 0.0
                                                                    : temporal.consistency_weight};
  if (temporal.consistency_weight_auto && temporal.method == TemporalMethod::kTomofluid &&
      choice.max_rounds > 0)
    choice.consistency_candidates.insert(choice.consistency_candidates.end(),
                                         options.consistency_candidates.begin(),
                                         options.consistency_candidates.end());
  choice.chosen_consistency = choice.consistency_candidates.front();
  auto done = [&](std::string reason) {
    choice.reason = std::move(reason);
    choice.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!choice.ran)
      spdlog::warn("recon: temporal.outer_iterations auto: kept {} ({})", choice.chosen_rounds,
                   choice.reason);
    return choice;
  };
  if (frames.size() < 2) return done("fewer than two frames to choose on");
  std::vector<HeldOut> held;
  std::vector<FrameData> data;
  std::vector<Volume> x;
  for (const WeightChoiceFrame& f : frames) {
    if (!f.images || int(f.images->size()) != projector.num_views())
      throw std::invalid_argument(
          "ChooseTemporalRounds: a frame without one image per projector view");
    held.push_back(HoldOut(projector, f, options.holdout_fraction, options.block_px,
                           options.holdout_by_frame ? uint64_t(f.frame_index) + 1 : 0));
    const HeldOut& h = held.back();
    if (h.count == 0)
      return done("no pixel to hold back (the rays of no captured pixel meet the hull)");
    choice.frames.push_back(f.frame_index);
    choice.noise_floor += NoiseFloor(f, h, nullptr);
    const bool has_hull = f.hull && !f.hull->empty();
    SolverOptions o = solver;
    o.pixel_weights = h.training;
    x.push_back(
        Solve(projector, *f.images, o, has_hull ? f.hull : nullptr, nullptr, nullptr, {}, {}));
    FrameData d;
    d.images = *f.images;
    if (has_hull) d.hull = *f.hull;
    d.pixel_weights = h.training;
    d.captured_views = f.captured_views > 0 ? f.captured_views : -1;
    data.push_back(std::move(d));
  }
  choice.held_out_pixels = held.front().count;
  std::vector<int64_t> keys;  // of every state's terms, in their order
  for (std::size_t k = 0; k < frames.size(); ++k) HeldOutKeys(held[k], int(k), &keys);
  // Each state's held-back score at every average weight, and its terms pixel by pixel (for the
  // standard error of a difference), one table per sweeps candidate; with score_with, the terms
  // through it too.
  auto score = [&](ScoreTable* table, const std::vector<Volume>& volumes) {
    std::vector<double> row;
    table->terms.emplace_back();
    table->through.emplace_back();
    for (double w : choice.average_candidates) {
      std::vector<Volume> averaged;  // weight 0: the volumes as they are, not copied
      if (w > 0.0) averaged = AverageNeighbours(volumes, w);
      const std::vector<Volume>& scored = w > 0.0 ? averaged : volumes;
      std::vector<double> t, u;
      for (std::size_t k = 0; k < frames.size(); ++k) {
        HeldOutTerms(projector, frames[k], held[k], scored[k], &t);
        if (score_with) HeldOutTerms(*score_with, frames[k], held[k], scored[k], &u);
      }
      row.push_back(std::accumulate(t.begin(), t.end(), 0.0));
      table->terms.back().push_back(std::move(t));
      table->through.back().push_back(std::move(u));
    }
    table->scores.push_back(std::move(row));
  };
  // The rounds from the per-frame volumes at one sweeps count and consistency weight, scored
  // after each; the volumes are copied for every run but the last, which takes them.
  ScoreTable first_solves;
  score(&first_solves, x);
  const std::size_t runs =
      choice.sweeps_candidates.size() + choice.consistency_candidates.size() - 1;
  std::size_t run = 0;
  auto rounds_of = [&](int sweeps, double consistency_weight) {
    ScoreTable table = first_solves;
    if (choice.max_rounds == 0) return table;
    TemporalOptions rounds = temporal;
    rounds.outer_iterations = choice.max_rounds;
    rounds.sweeps = sweeps;
    rounds.consistency_weight = consistency_weight;
    rounds.joint_energy = false;  // only the held-back score is wanted here
    rounds.frame_average = 0.0;   // scored at every weight
    std::vector<Volume> volumes = ++run < runs ? x : std::move(x);
    SolveTemporal(projector, data, solver, rounds, flow, &volumes, nullptr, nullptr,
                  [&](int, const std::vector<Volume>& v) { score(&table, v); });
    return table;
  };
  auto finite = [](const ScoreTable& table) {
    for (const std::vector<double>& row : table.scores)
      for (double score : row)
        if (!std::isfinite(score)) return false;
    return true;
  };
  const char* not_finite = "the held-back residual is not finite";
  std::vector<ScoreTable> tables;
  for (int sweeps : choice.sweeps_candidates) {
    tables.push_back(rounds_of(sweeps, choice.consistency_candidates.front()));
    if (!finite(tables.back())) return done(not_finite);
  }
  // Each count's state (rounds, average), then the count: another than the reference only where
  // its state beats the reference's by more than the standard error of the difference.
  std::vector<StatePick> picks;
  std::vector<const ScoreTable*> counts;
  for (const ScoreTable& table : tables) {
    picks.push_back(PickState(table, keys, temporal.outer_iterations_auto));
    counts.push_back(&table);
  }
  const std::size_t best_i =
      BeyondTheReference(counts, picks, keys, &choice.sweeps_gain, &choice.sweeps_gain_se);
  for (const ScoreTable& table : tables) {
    choice.sweeps_scores.emplace_back();
    for (const std::vector<double>& row : table.scores)
      choice.sweeps_scores.back().push_back(row[0]);
  }
  choice.chosen_sweeps = choice.sweeps_candidates[best_i];
  // Then each consistency weight above 0 at that count, its state picked as above, against the
  // term off (the count's state) by the same rule.
  std::vector<ScoreTable> weighted;  // per weight above 0
  for (std::size_t j = 1; j < choice.consistency_candidates.size(); ++j) {
    weighted.push_back(rounds_of(choice.chosen_sweeps, choice.consistency_candidates[j]));
    if (!finite(weighted.back())) return done(not_finite);
  }
  std::vector<const ScoreTable*> by_weight = {&tables[best_i]};
  std::vector<StatePick> weight_picks = {picks[best_i]};
  for (const ScoreTable& table : weighted) {
    by_weight.push_back(&table);
    weight_picks.push_back(PickState(table, keys, temporal.outer_iterations_auto));
  }
  for (const StatePick& p : weight_picks) choice.consistency_scores.push_back(p.score);
  const std::size_t best_j = BeyondTheReference(by_weight, weight_picks, keys,
                                                &choice.consistency_gain,
                                                &choice.consistency_gain_se);
  const ScoreTable* chosen_table = by_weight[best_j];
  const StatePick& pick = weight_picks[best_j];
  choice.chosen_consistency = choice.consistency_candidates[best_j];
  choice.average_scores = chosen_table->scores;
  for (const std::vector<double>& row : chosen_table->scores) choice.scores.push_back(row[0]);
  choice.average_gain = pick.average_gain;
  choice.average_gain_se = pick.average_gain_se;
  choice.ran = true;
  choice.chosen_rounds = int(pick.k);
  choice.chosen_average = choice.average_candidates[pick.j];
  const std::vector<double>& chosen =
      (score_with ? chosen_table->through : chosen_table->terms)[pick.k][pick.j];
  for (std::size_t i = 0; i < chosen.size(); ++i)
    choice.chosen_terms.push_back({keys[i], chosen[i]});
  std::string scores;
  for (std::size_t k = 0; k < choice.average_scores.size(); ++k) {
    scores += fmt::format(" {}:", k);
    for (std::size_t j = 0; j < choice.average_scores[k].size(); ++j)
      scores += fmt::format("{}{:.4g}", j ? "/" : "", choice.average_scores[k][j]);
  }
  std::string weights;
  for (double w : choice.average_candidates)
    weights += fmt::format("{}{:g}", weights.empty() ? "" : "/", w);
  std::string gain =
      choice.average_gain > 0.0
          ? fmt::format("; the average's gain {:.4g}, its standard error {:.4g}",
                        choice.average_gain, choice.average_gain_se)
          : std::string();
  if (choice.sweeps_chosen) {
    gain += "; without an average, after each round of";
    for (std::size_t i = 0; i < tables.size(); ++i) {
      gain += fmt::format("{} {} sweeps:", i ? "," : "", choice.sweeps_candidates[i]);
      for (double v : choice.sweeps_scores[i]) gain += fmt::format(" {:.4g}", v);
    }
    if (choice.sweeps_gain > 0.0)
      gain += fmt::format("; the other count's gain {:.4g}, its standard error {:.4g}",
                          choice.sweeps_gain, choice.sweeps_gain_se);
  }
  std::string consistency;
  if (choice.consistency_chosen) {
    consistency = fmt::format(", consistency weight {:g}", choice.chosen_consistency);
    gain += "; the chosen state's score at consistency weight";
    for (std::size_t j = 0; j < choice.consistency_scores.size(); ++j)
      gain += fmt::format(" {:g}:{:.4g}", choice.consistency_candidates[j],
                          choice.consistency_scores[j]);
    if (choice.consistency_gain > 0.0)
      gain += fmt::format("; the best weight's gain over 0 {:.4g}, its standard error {:.4g}",
                          choice.consistency_gain, choice.consistency_gain_se);
  }
  spdlog::info("recon: temporal.outer_iterations auto: {} round(s) of {} sweeps, frame average "
               "{:g}{} (rounds: held-back residual at frame average {},{}; {} pixels of {} "
               "frame(s), noise floor {:.4g}{}){}",
               choice.chosen_rounds, choice.chosen_sweeps, choice.chosen_average, consistency,
               weights, scores,
               choice.held_out_pixels, frames.size(), choice.noise_floor, gain,
               choice.chosen_rounds == 0 && choice.chosen_average == 0.0
                   ? "; the 4-D solve is off"
                   : "");
  return done("");
}

}  // namespace tomofluid::recon
