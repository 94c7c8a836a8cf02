#include "tomofluid/recon/view_synthesis.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

namespace tomofluid::recon {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;

double WrapTwoPi(double a) {
  double r = std::fmod(a, kTwoPi);
  if (r < 0.0) r += kTwoPi;
  return r;
}

// Distance on the circle, in [0, pi].
double CircularDistance(double a, double b) {
  const double d = WrapTwoPi(a - b);
  return std::min(d, kTwoPi - d);
}

float SampleFlowComponent(const cv::Mat& flow, float x, float y, int c) {
  const int w = flow.cols, h = flow.rows;
  x = std::min(std::max(x, 0.0f), float(w - 1));
  y = std::min(std::max(y, 0.0f), float(h - 1));
  const int x0 = std::min(int(x), std::max(w - 2, 0)), y0 = std::min(int(y), std::max(h - 2, 0));
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const float fx = x - float(x0), fy = y - float(y0);
  const cv::Vec2f* r0 = flow.ptr<cv::Vec2f>(y0);
  const cv::Vec2f* r1 = flow.ptr<cv::Vec2f>(y1);
  const float top = r0[x0][c] + fx * (r0[x1][c] - r0[x0][c]);
  const float bottom = r1[x0][c] + fx * (r1[x1][c] - r1[x0][c]);
  return top + fy * (bottom - top);
}

// An entry on the circle of available views: a captured view, possibly mirrored.
struct Entry {
  double angle_rad;  // in [0, 2 pi)
  int view;
  bool mirrored;
};

}  // namespace

std::string ViewSynthesisOptions::Check() const {
  if (const std::string e = flow.Check(); !e.empty()) return "ViewSynthesisOptions::flow: " + e;
  if (flow_inversion_iterations < 1)
    return fmt::format("ViewSynthesisOptions::flow_inversion_iterations = {}, expected >= 1",
                       flow_inversion_iterations);
  if (!(confidence_sigma_rad > 0.0 && std::isfinite(confidence_sigma_rad)))
    return fmt::format("ViewSynthesisOptions::confidence_sigma_rad = {}, expected finite and > 0",
                       confidence_sigma_rad);
  if (const std::string e = silhouette.Check(); !e.empty())
    return "ViewSynthesisOptions::silhouette: " + e;
  if (!(mask_threshold > 0.0 && mask_threshold < 1.0))
    return fmt::format("ViewSynthesisOptions::mask_threshold = {}, expected in (0, 1)",
                       mask_threshold);
  if (!(same_angle_tolerance_rad >= 0.0 && same_angle_tolerance_rad < 0.1))
    return fmt::format("ViewSynthesisOptions::same_angle_tolerance_rad = {}, expected in [0, 0.1)",
                       same_angle_tolerance_rad);
  return "";
}

cv::Mat MirrorView(const cv::Mat& image) {
  cv::Mat out;
  cv::flip(image, out, 1);
  return out;
}

cv::Mat CrossDissolve(const cv::Mat& f_i, const cv::Mat& f_k, double s) {
  if (f_i.type() != CV_32FC1 || f_k.type() != CV_32FC1 || f_i.size() != f_k.size())
    throw std::invalid_argument("CrossDissolve: images must be CV_32F of the same size");
  if (!(s >= 0.0 && s <= 1.0))
    throw std::invalid_argument(fmt::format("CrossDissolve: s = {}, expected in [0, 1]", s));
  cv::Mat out;
  cv::addWeighted(f_i, 1.0 - s, f_k, s, 0.0, out);
  return out;
}

TargetCorrespondence ComputeTargetCorrespondence(const cv::Mat& flow_i_to_k, const ViewTriple& views,
                                                 const ViewSynthesisOptions& options) {
  if (flow_i_to_k.type() != CV_32FC2 || flow_i_to_k.empty())
    throw std::invalid_argument("ComputeTargetCorrespondence: flow must be a non-empty CV_32FC2");
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  const double gap = views.phi_k_rad - views.phi_i_rad;
  const double s = views.s();
  if (!(gap > 0.0 && gap < kTwoPi) || !(s >= 0.0 && s <= 1.0))
    throw std::invalid_argument(fmt::format(
        "ComputeTargetCorrespondence: angles i {}, k {}, j {} rad: expected phi_i < phi_k < "
        "phi_i + 2 pi and phi_j in [phi_i, phi_k]",
        views.phi_i_rad, views.phi_k_rad, views.phi_j_rad));
  // D_x(x) = radial * (x - c) + along * v_x(x), D_y(x) = s v_y(x).
  double radial = 0.0, along = s;
  constexpr double kMaxSinusoidalGapRad = 170.0 * M_PI / 180.0;  // sin(gap) -> 0 beyond
  if (options.trajectory == ViewTrajectory::kSinusoidal && gap < kMaxSinusoidalGapRad) {
    const double a = std::sin(views.phi_k_rad - views.phi_j_rad) / std::sin(gap);
    const double b = std::sin(views.phi_j_rad - views.phi_i_rad) / std::sin(gap);
    radial = a + b - 1.0;
    along = b;
  }
  const float c = 0.5f * float(flow_i_to_k.cols - 1);
  const float rf = float(radial), af = float(along), sf = float(s);
  const int m = options.flow_inversion_iterations;
  TargetCorrespondence out;
  out.position_i.create(flow_i_to_k.size(), CV_32FC2);
  out.position_k.create(flow_i_to_k.size(), CV_32FC2);
  for (int y = 0; y < flow_i_to_k.rows; ++y) {
    cv::Vec2f* pi = out.position_i.ptr<cv::Vec2f>(y);
    cv::Vec2f* pk = out.position_k.ptr<cv::Vec2f>(y);
    for (int x = 0; x < flow_i_to_k.cols; ++x) {
      // Fixed point x_i = y - D(x_i), from x_i = y; v is the flow at the previous estimate.
      float px = float(x), py = float(y), vx = 0.0f, vy = 0.0f;
      for (int it = 0; it < m; ++it) {
        vx = SampleFlowComponent(flow_i_to_k, px, py, 0);
        vy = SampleFlowComponent(flow_i_to_k, px, py, 1);
        const float dx = rf * (px - c) + af * vx, dy = sf * vy;
        px = float(x) - dx;
        py = float(y) - dy;
      }
      pi[x] = cv::Vec2f(px, py);
      pk[x] = cv::Vec2f(px + vx, py + vy);
    }
  }
  return out;
}

namespace {
cv::Mat SampleAtPositions(const cv::Mat& image, const cv::Mat& positions) {
  cv::Mat displacement(positions.size(), CV_32FC2);
  for (int y = 0; y < positions.rows; ++y) {
    const cv::Vec2f* p = positions.ptr<cv::Vec2f>(y);
    cv::Vec2f* d = displacement.ptr<cv::Vec2f>(y);
    for (int x = 0; x < positions.cols; ++x) d[x] = cv::Vec2f(p[x][0] - float(x), p[x][1] - float(y));
  }
  return WarpBackward(image, displacement);
}
}  // namespace

InterpolatedView InterpolateView(const cv::Mat& f_i, const cv::Mat& f_k, const cv::Mat& flow_i_to_k,
                                 const ViewTriple& views, const ViewSynthesisOptions& options,
                                 const cv::Mat& silhouette_i, const cv::Mat& silhouette_k) {
  if (f_i.type() != CV_32FC1 || f_k.type() != CV_32FC1 || f_i.size() != f_k.size() ||
      flow_i_to_k.size() != f_i.size())
    throw std::invalid_argument(
        "InterpolateView: images must be CV_32F of one size, the flow CV_32FC2 of that size");
  if (silhouette_i.empty() != silhouette_k.empty())
    throw std::invalid_argument("InterpolateView: give both silhouettes or neither");
  const TargetCorrespondence corr = ComputeTargetCorrespondence(flow_i_to_k, views, options);
  const double s = views.s();
  InterpolatedView out;
  out.image = CrossDissolve(SampleAtPositions(f_i, corr.position_i),
                            SampleAtPositions(f_k, corr.position_k), s);
  if (!silhouette_i.empty()) {
    if (silhouette_i.type() != CV_8UC1 || silhouette_k.type() != CV_8UC1 ||
        silhouette_i.size() != f_i.size() || silhouette_k.size() != f_i.size())
      throw std::invalid_argument("InterpolateView: silhouettes must be CV_8U of the image size");
    cv::Mat mi, mk;
    silhouette_i.convertTo(mi, CV_32F, 1.0 / 255.0);
    silhouette_k.convertTo(mk, CV_32F, 1.0 / 255.0);
    const cv::Mat blend = CrossDissolve(SampleAtPositions(mi, corr.position_i),
                                        SampleAtPositions(mk, corr.position_k), s);
    out.silhouette = blend > options.mask_threshold;  // CV_8U, 0 or 255
  }
  return out;
}

InterpolatedView SynthesizeView(const cv::Mat& f_i, const cv::Mat& f_k, const ViewTriple& views,
                                const ViewSynthesisOptions& options, const cv::Mat& silhouette_i,
                                const cv::Mat& silhouette_k) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  const cv::Mat flow = ComputeOpticalFlow(f_i, f_k, options.flow);
  return InterpolateView(f_i, f_k, flow, views, options, silhouette_i, silhouette_k);
}

double ConfidenceWeight(double distance_rad, double sigma_rad) {
  if (!(distance_rad >= 0.0) || !(sigma_rad > 0.0))
    throw std::invalid_argument(fmt::format(
        "ConfidenceWeight: distance_rad = {}, sigma_rad = {}, expected >= 0 and > 0",
        distance_rad, sigma_rad));
  const double r = distance_rad / sigma_rad;
  return std::exp(-r * r);
}

double DistanceToCaptured(double angle_rad, const std::vector<double>& captured_angles_rad,
                          bool use_mirror_symmetry) {
  if (captured_angles_rad.empty())
    throw std::invalid_argument("DistanceToCaptured: no captured angles");
  double best = M_PI;
  for (double a : captured_angles_rad) {
    best = std::min(best, CircularDistance(angle_rad, a));
    if (use_mirror_symmetry) best = std::min(best, CircularDistance(angle_rad, a + M_PI));
  }
  return best;
}

std::vector<double> EvenlySpacedAnglesRad(int count) {
  if (count < 1)
    throw std::invalid_argument(fmt::format("EvenlySpacedAnglesRad: count = {}, expected >= 1", count));
  std::vector<double> out(count);
  for (int k = 0; k < count; ++k) out[k] = M_PI * k / count;
  return out;
}

std::vector<NovelView> SynthesizeNovelViews(const std::vector<CapturedView>& captured,
                                            const std::vector<double>& target_angles_rad,
                                            const ViewSynthesisOptions& options) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  if (captured.empty()) throw std::invalid_argument("SynthesizeNovelViews: no captured views");
  const cv::Size size = captured[0].image.size();
  std::vector<cv::Mat> silhouettes(captured.size());
  std::vector<double> captured_angles;
  for (std::size_t c = 0; c < captured.size(); ++c) {
    const CapturedView& v = captured[c];
    if (v.image.type() != CV_32FC1 || v.image.size() != size || v.image.empty())
      throw std::invalid_argument(fmt::format(
          "SynthesizeNovelViews: captured[{}].image is not CV_32F of the size of captured[0] "
          "({}x{})", c, size.width, size.height));
    if (!std::isfinite(v.angle_rad))
      throw std::invalid_argument(fmt::format("SynthesizeNovelViews: captured[{}].angle_rad = {}", c,
                                              v.angle_rad));
    if (v.silhouette.empty()) {
      silhouettes[c] = Silhouette(v.image, options.silhouette);
    } else {
      if (v.silhouette.type() != CV_8UC1 || v.silhouette.size() != size)
        throw std::invalid_argument(fmt::format(
            "SynthesizeNovelViews: captured[{}].silhouette must be CV_8U of the image size", c));
      silhouettes[c] = v.silhouette;
    }
    captured_angles.push_back(v.angle_rad);
  }

  // The circle of available views: originals first, so that a mirrored copy that coincides with
  // an original (e.g. captured 0 and 180 degrees) is dropped in favour of the real image.
  std::vector<Entry> entries;
  const auto add = [&](double angle, int view, bool mirrored) {
    const double a = WrapTwoPi(angle);
    for (const Entry& e : entries)
      if (CircularDistance(e.angle_rad, a) <= options.same_angle_tolerance_rad) return;
    entries.push_back({a, view, mirrored});
  };
  for (std::size_t c = 0; c < captured.size(); ++c) add(captured[c].angle_rad, int(c), false);
  if (options.use_mirror_symmetry)
    for (std::size_t c = 0; c < captured.size(); ++c)
      add(captured[c].angle_rad + M_PI, int(c), true);
  if (entries.size() < 2)
    throw std::invalid_argument(
        "SynthesizeNovelViews: need at least two distinct view angles on the circle");
  std::sort(entries.begin(), entries.end(),
            [](const Entry& a, const Entry& b) { return a.angle_rad < b.angle_rad; });

  const auto image_of = [&](const Entry& e) {
    return e.mirrored ? MirrorView(captured[e.view].image) : captured[e.view].image;
  };
  const auto mask_of = [&](const Entry& e) {
    return e.mirrored ? MirrorView(silhouettes[e.view]) : silhouettes[e.view];
  };

  std::map<int, cv::Mat> flows;  // by the index of the pair's first entry (entry e -> e + 1)
  std::vector<NovelView> out;
  out.reserve(target_angles_rad.size());
  for (double target : target_angles_rad) {
    if (!std::isfinite(target))
      throw std::invalid_argument(fmt::format("SynthesizeNovelViews: target angle {}", target));
    const double t = WrapTwoPi(target);
    NovelView nv;
    nv.angle_rad = target;
    nv.confidence = ConfidenceWeight(
        DistanceToCaptured(target, captured_angles, options.use_mirror_symmetry),
        options.confidence_sigma_rad);
    // The pair (e, e + 1 mod n) whose arc holds t.
    const int n = int(entries.size());
    int coincide = -1;
    for (int e = 0; e < n; ++e)
      if (CircularDistance(entries[e].angle_rad, t) <= options.same_angle_tolerance_rad) coincide = e;
    if (coincide >= 0) {
      const Entry& e = entries[coincide];
      nv.image = image_of(e).clone();
      nv.silhouette = mask_of(e).clone();
      nv.confidence = 1.0;
      nv.captured = true;
      nv.view_i = nv.view_k = e.view;
      nv.mirrored_i = nv.mirrored_k = e.mirrored;
      out.push_back(std::move(nv));
      continue;
    }
    int first = n - 1;  // t before the first entry or after the last: the wrap-around arc
    for (int e = 0; e + 1 < n; ++e)
      if (entries[e].angle_rad < t && t < entries[e + 1].angle_rad) first = e;
    const Entry& ei = entries[first];
    const Entry& ek = entries[(first + 1) % n];
    ViewTriple triple;
    triple.phi_i_rad = ei.angle_rad;
    triple.phi_k_rad = ei.angle_rad + WrapTwoPi(ek.angle_rad - ei.angle_rad);
    triple.phi_j_rad = ei.angle_rad + WrapTwoPi(t - ei.angle_rad);
    const cv::Mat fi = image_of(ei), fk = image_of(ek);
    auto it = flows.find(first);
    if (it == flows.end()) it = flows.emplace(first, ComputeOpticalFlow(fi, fk, options.flow)).first;
    InterpolatedView iv =
        InterpolateView(fi, fk, it->second, triple, options, mask_of(ei), mask_of(ek));
    nv.image = std::move(iv.image);
    nv.silhouette = std::move(iv.silhouette);
    nv.view_i = ei.view;
    nv.view_k = ek.view;
    nv.mirrored_i = ei.mirrored;
    nv.mirrored_k = ek.mirrored;
    nv.s = triple.s();
    out.push_back(std::move(nv));
  }
  return out;
}

}  // namespace tomofluid::recon
