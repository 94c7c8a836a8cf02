#include "tomofluid/calib/detect.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>

#include <Eigen/Eigenvalues>
#include <fmt/format.h>
#include <opencv2/aruco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

extern "C" {
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
}

#include "board_completion.hpp"
#include "calib_internal.hpp"
#include "tomofluid/calib/chessboard.hpp"

namespace tomofluid::calib {

std::string DetectOptions::Check() const {
  if (!(quad_decimate >= 1.0)) {
    return fmt::format("DetectOptions::quad_decimate = {}, expected >= 1", quad_decimate);
  }
  if (!(quad_sigma >= 0.0)) {
    return fmt::format("DetectOptions::quad_sigma = {}, expected >= 0", quad_sigma);
  }
  if (threads < 1) return fmt::format("DetectOptions::threads = {}, expected >= 1", threads);
  if (!(edge_margin_px >= 0.0)) {
    return fmt::format("DetectOptions::edge_margin_px = {}, expected >= 0", edge_margin_px);
  }
  return {};
}

// The detectors' revision, first in every cache key: raise it whenever a change to the code
// (any layout's detector or refiner, mrgingham's retries) moves the corners found with the
// same options, so that a corners.vnl written before is detected again instead of reused.
// 2: the chessboard path's retry without CLAHE (before it, chessboard keys had no revision).
// 3: Kalibr X-junctions in a cross window from 1 px of blur on.
// 4: chessboard corners refined by the cross window.
// 5: the edge fit past apriltag_grid's L-corners (wedges, parallelogram modules).
// 6: chessboards mrgingham misses found by OpenCV's findChessboardCornersSB.
constexpr int kDetectorRevision = 6;

std::string DetectOptions::CacheKey() const {
  static const char* const kRefiners[] = {"edge_fit", "edge_balance", "corner_subpix",
                                          "x_junction"};
  return fmt::format("rev {} decimate {} refine_edges {} quad_sigma {} edge_margin {} refine {} "
                     "sides {} aruco_subpix {} complete {}",
                     kDetectorRevision, quad_decimate, int(refine_edges), quad_sigma, edge_margin_px,
                     refine_corners ? kRefiners[static_cast<int>(corner_refiner)] : "none",
                     curved_sides ? "curved" : "straight", int(aruco_subpix),
                     int(complete_board && refine_corners) ? "1 quads" : "0");
}

namespace {

using RawTag = TagDetection;

void CheckImage(const cv::Mat& gray) {
  if (gray.empty() || gray.type() != CV_8UC1) {
    throw std::runtime_error(fmt::format("image: {} x {} of type {} (expected 8-bit gray)",
                                         gray.cols, gray.rows, gray.type()));
  }
}

std::vector<RawTag> DetectAprilTag(const cv::Mat& gray, const DetectOptions& options) {
  // A family per detector: apriltag_detector_add_family() stores its decode table in the
  // family, so one family must not serve two detectors (libapriltag's own warning).
  std::unique_ptr<apriltag_family_t, void (*)(apriltag_family_t*)> family(tag36h11_create(),
                                                                          &tag36h11_destroy);
  std::unique_ptr<apriltag_detector_t, void (*)(apriltag_detector_t*)> detector(
      apriltag_detector_create(), &apriltag_detector_destroy);
  apriltag_detector_add_family(detector.get(), family.get());
  detector->quad_decimate = static_cast<float>(options.quad_decimate);
  detector->quad_sigma = static_cast<float>(options.quad_sigma);
  detector->refine_edges = options.refine_edges;
  detector->nthreads = options.threads;
  image_u8_t image{gray.cols, gray.rows, static_cast<int32_t>(gray.step[0]),
                   const_cast<uint8_t*>(gray.ptr<uint8_t>(0))};
  zarray_t* found = apriltag_detector_detect(detector.get(), &image);
  std::vector<RawTag> tags;
  for (int i = 0; i < zarray_size(found); ++i) {
    apriltag_detection_t* det;
    zarray_get(found, i, &det);
    RawTag tag;
    tag.id = det->id;
    for (int k = 0; k < 4; ++k) {
      // libapriltag's pixel i covers [i, i + 1); mrcal's pixel i is centred on i: -0.5. Its
      // corners p[0..3] wrap bottom-left, bottom-right, top-right, top-left of the printed tag
      // (checked on rendered boards by the tests), our corner order.
      tag.corner[k] = Eigen::Vector2d(det->p[k][0] - 0.5, det->p[k][1] - 0.5);
    }
    tags.push_back(tag);
  }
  apriltag_detections_destroy(found);
  return tags;
}

// `rejected`, if given: the quadrilaterals aruco found but could not decode, as it returns them.
std::vector<RawTag> DetectAruco(const cv::Mat& gray, const DetectOptions& options,
                                std::vector<std::vector<cv::Point2f>>* rejected = nullptr) {
  const cv::Ptr<cv::aruco::Dictionary> dictionary =
      cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
  cv::Ptr<cv::aruco::DetectorParameters> parameters = cv::aruco::DetectorParameters::create();
  // Kalibr's tags have a 2-module black border.
  parameters->markerBorderBits = 2;
  parameters->cornerRefinementMethod =
      options.aruco_subpix ? cv::aruco::CORNER_REFINE_SUBPIX : cv::aruco::CORNER_REFINE_NONE;
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  std::vector<std::vector<cv::Point2f>> unused;
  cv::aruco::detectMarkers(gray, dictionary, corners, ids, parameters,
                           rejected != nullptr ? *rejected : unused);
  std::vector<RawTag> tags;
  for (size_t i = 0; i < ids.size(); ++i) {
    RawTag tag;
    tag.id = ids[i];
    // aruco's corners: top-left, top-right, bottom-right, bottom-left of its own canonical
    // marker, already in the pixel-centre convention. OpenCV's DICT_APRILTAG_36h11 draws each
    // tag rotated by 180 deg against libapriltag's apriltag_to_image (which our boards print;
    // board_test checks both), so its top-left is our bottom-right corner (1), and so on.
    static const int kOurs[4] = {1, 0, 3, 2};
    for (int k = 0; k < 4; ++k) {
      tag.corner[kOurs[k]] = Eigen::Vector2d(corners[i][k].x, corners[i][k].y);
    }
    tags.push_back(tag);
  }
  return tags;
}

// DetectAruco, and with board-guided completion the quadrilaterals aruco found but could not
// decode, read as the board's tags (internal::DecodeQuad): at a blur of 4 px aruco decodes no
// Kalibr tag, on the full image or halved, and its rejected quads hold most of them.
std::vector<RawTag> DetectArucoAndDecodeQuads(const Board& board, const cv::Mat& gray,
                                              const DetectOptions& options) {
  std::vector<std::vector<cv::Point2f>> rejected;
  std::vector<RawTag> tags = DetectAruco(gray, options, &rejected);
  if (!options.complete_board || !options.refine_corners) return tags;
  std::set<int> found;
  for (const RawTag& tag : tags) found.insert(tag.id);
  for (const std::vector<cv::Point2f>& quad : rejected) {
    if (int(found.size()) >= board.NumTags()) break;
    if (quad.size() != 4) continue;
    Eigen::Vector2d corners[4];
    for (int k = 0; k < 4; ++k) corners[k] = Eigen::Vector2d(quad[k].x, quad[k].y);
    RawTag tag;
    if (!internal::DecodeQuad(gray, board, corners, found, &tag)) continue;
    found.insert(tag.id);
    tags.push_back(tag);
  }
  return tags;
}

}  // namespace

namespace internal {

double Sample(const cv::Mat& gray, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= gray.cols || y0 + 1 >= gray.rows) return NAN;
  const double fx = x - x0, fy = y - y0;
  const uint8_t* r0 = gray.ptr<uint8_t>(y0);
  const uint8_t* r1 = gray.ptr<uint8_t>(y0 + 1);
  return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
}

bool InsideMargin(const cv::Mat& gray, const TagDetection& tag, double margin_px) {
  for (const Eigen::Vector2d& c : tag.corner) {
    if (!(c.x() >= margin_px && c.y() >= margin_px && c.x() <= gray.cols - 1 - margin_px &&
          c.y() <= gray.rows - 1 - margin_px)) {
      return false;
    }
  }
  return true;
}

}  // namespace internal

namespace {

using internal::Sample;

// A line n . p = d (|n| = 1) fitted to points by total least squares, with one round of
// rejecting points more than 3 robust sigmas off. False if fewer than 6 points remain.
bool FitLine(std::vector<Eigen::Vector2d> points, Eigen::Vector2d* normal, double* offset) {
  for (int round = 0; round < 2; ++round) {
    if (points.size() < 6) return false;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const auto& p : points) mean += p;
    mean /= points.size();
    Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
    for (const auto& p : points) scatter += (p - mean) * (p - mean).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(scatter);
    *normal = eigen.eigenvectors().col(0);  // smallest eigenvalue: across the line
    *offset = normal->dot(mean);
    if (round == 1) break;
    std::vector<double> residual;
    for (const auto& p : points) residual.push_back(std::abs(normal->dot(p) - *offset));
    std::vector<double> sorted = residual;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double limit = std::max(3.0 * 1.4826 * sorted[sorted.size() / 2], 0.05);
    std::vector<Eigen::Vector2d> kept;
    for (size_t i = 0; i < points.size(); ++i)
      if (residual[i] <= limit) kept.push_back(points[i]);
    points.swap(kept);
  }
  return true;
}

// A tag side bent across its line (normal . p = offset): at arc position s along the line
// (from `origin`, a point of the line, along the tangent) the side lies w(s) = bend[0] + bend[1]
// s + bend[2] s^2 off the line, along the normal.
struct SideCurve {
  Eigen::Vector2d normal, origin;
  double offset = 0;
  Eigen::Vector3d bend = Eigen::Vector3d::Zero();
  Eigen::Vector2d Tangent() const { return Eigen::Vector2d(-normal.y(), normal.x()); }
  // The side's tangent line at the point of the curve nearest to x (by arc position).
  void TangentLineAt(const Eigen::Vector2d& x, Eigen::Vector2d* n, double* o) const {
    const double s = (x - origin).dot(Tangent());
    const double w = bend[0] + s * (bend[1] + s * bend[2]);
    const Eigen::Vector2d point = origin + s * Tangent() + w * normal;
    *n = (normal - (bend[1] + 2 * s * bend[2]) * Tangent()).normalized();
    *o = n->dot(point);
  }
};

// Least-squares parabola w(s) through the crossings within FitLine's inlier limit of the line,
// s measured from the crossings' centre (so that bend[0..2] are well conditioned).
SideCurve FitSideCurve(const std::vector<Eigen::Vector2d>& crossings, const Eigen::Vector2d& normal,
                       double offset) {
  SideCurve curve;
  curve.normal = normal;
  curve.offset = offset;
  std::vector<double> residual;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& c : crossings) {
    residual.push_back(std::abs(normal.dot(c) - offset));
    mean += c / static_cast<double>(crossings.size());
  }
  curve.origin = mean - (normal.dot(mean) - offset) * normal;  // on the line
  std::vector<double> sorted = residual;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double limit = std::max(3.0 * 1.4826 * sorted[sorted.size() / 2], 0.05);
  Eigen::Matrix3d normal_equations = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < crossings.size(); ++i) {
    if (residual[i] > limit) continue;
    const double s = (crossings[i] - curve.origin).dot(curve.Tangent());
    const Eigen::Vector3d basis(1.0, s, s * s);
    normal_equations += basis * basis.transpose();
    rhs += basis * (normal.dot(crossings[i]) - offset);
  }
  curve.bend = normal_equations.ldlt().solve(rhs);
  if (!curve.bend.allFinite()) curve.bend.setZero();  // too few points: stay straight
  return curve;
}

}  // namespace

bool RefineTagCorners(const cv::Mat& gray, int modules_per_tag, int border_modules,
                      TagDetection* tag, bool curved_sides) {
  const Eigen::Vector2d centre =
      0.25 * (tag->corner[0] + tag->corner[1] + tag->corner[2] + tag->corner[3]);
  Eigen::Vector2d normal[4];
  double offset[4];
  SideCurve curve[4];
  // Module size across the sides: from the shortest side (foreshortening shrinks modules).
  double shortest = 1e300;
  for (int k = 0; k < 4; ++k) shortest = std::min(shortest, (tag->corner[(k + 1) % 4] - tag->corner[k]).norm());
  const double module_px = shortest / modules_per_tag;
  // The profile reaches from the middle of the black border (half its width inwards) as far
  // into the white, at most 3 px. Its end values give the black and white levels (medians over
  // the side, so noise hardly moves them): a level error moves the edge by that error times the
  // reach, and levels taken deeper inside a 1-module border pick up the blur of the white data
  // bits (measured: edges moved by 0.2 px at 0.7 px blur). Too small a tag is left alone.
  const double reach = std::min(3.0, 0.5 * module_px * border_modules);
  if (reach < 1.0) return false;
  const double step = 0.25;  // px between samples along a profile
  const int half = static_cast<int>(reach / step);
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d a = tag->corner[k], b = tag->corner[(k + 1) % 4];
    const double length = (b - a).norm();
    const Eigen::Vector2d t = (b - a) / length;
    Eigen::Vector2d n(-t.y(), t.x());
    if (n.dot(a - centre) < 0) n = -n;  // outwards
    // Profiles across the side, skipping its ends: near a corner the other side's edge (and an
    // AprilGrid's corner square) bends them.
    std::vector<std::vector<double>> profiles;
    std::vector<Eigen::Vector2d> foot;
    std::vector<double> blacks, whites;
    for (double s = 0.15 * length; s <= 0.85 * length; s += 0.5) {
      const Eigen::Vector2d p = a + s * t;
      std::vector<double> profile(2 * half + 1);
      bool ok = true;
      for (int i = -half; i <= half && ok; ++i) {
        profile[i + half] = Sample(gray, p.x() + i * step * n.x(), p.y() + i * step * n.y());
        ok = std::isfinite(profile[i + half]);
      }
      if (!ok) continue;
      blacks.push_back(profile.front());
      whites.push_back(profile.back());
      profiles.push_back(std::move(profile));
      foot.push_back(p);
    }
    if (profiles.size() < 6) return false;
    auto median = [](std::vector<double> v) {
      std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
      return v[v.size() / 2];
    };
    const double black = median(blacks), white = median(whites);
    if (!(white - black > 20.0)) return false;  // no contrast
    std::vector<Eigen::Vector2d> crossings;
    for (size_t j = 0; j < profiles.size(); ++j) {
      const std::vector<double>& profile = profiles[j];
      // The edge where the white area balances: for a step blurred by any symmetric kernel
      // (and box-averaged by the pixels), the integral of (I - black) / (white - black) over
      // [-reach, reach] is reach - edge. A mid-level crossing on linearly interpolated pixels
      // instead errs by up to 0.09 px on sharp edges (measured).
      double integral = 0.0;
      for (int i = 0; i < 2 * half; ++i) {
        integral += 0.5 * step * ((profile[i] - black) + (profile[i + 1] - black)) / (white - black);
      }
      const double edge = half * step - integral;
      if (std::abs(edge) < half * step) crossings.push_back(foot[j] + edge * n);
    }
    if (!FitLine(crossings, &normal[k], &offset[k])) return false;
    if (curved_sides) curve[k] = FitSideCurve(crossings, normal[k], offset[k]);
  }
  Eigen::Vector2d refined[4];
  for (int k = 0; k < 4; ++k) {
    // Corner k joins side k - 1 (from corner k - 1 to k) and side k (from k to k + 1).
    const int prev = (k + 3) % 4;
    Eigen::Matrix2d m;
    m << normal[prev].transpose(), normal[k].transpose();
    if (std::abs(m.determinant()) < 1e-3) return false;
    refined[k] = m.inverse() * Eigen::Vector2d(offset[prev], offset[k]);
    // Curved sides: from the lines' intersection, intersect the sides' tangent lines there;
    // the bends are ~0.01 px, so a few rounds converge far below the noise.
    for (int round = 0; curved_sides && round < 3; ++round) {
      Eigen::Matrix2d tangents;
      Eigen::Vector2d n_prev, n_k;
      double o_prev = 0, o_k = 0;
      curve[prev].TangentLineAt(refined[k], &n_prev, &o_prev);
      curve[k].TangentLineAt(refined[k], &n_k, &o_k);
      tangents << n_prev.transpose(), n_k.transpose();
      if (std::abs(tangents.determinant()) < 1e-3) return false;
      refined[k] = tangents.inverse() * Eigen::Vector2d(o_prev, o_k);
    }
    if ((refined[k] - tag->corner[k]).norm() > 1.5) return false;
  }
  for (int k = 0; k < 4; ++k) tag->corner[k] = refined[k];
  return true;
}

TagLayout TagLayoutOf(const Board& board) {
  TagLayout layout;
  layout.modules_per_tag = board.ModulesPerTag();
  if (board.type == BoardType::kAprilGrid) {
    layout.border_modules = 2;
    layout.white_modules = board.tag_spacing * board.ModulesPerTag();
    layout.x_junctions = true;
  } else {
    layout.border_modules = 1;
    layout.white_modules = 0.5 * board.tag_spacing * board.ModulesPerTag();  // board margin
  }
  return layout;
}

namespace {

// One side of a tag's black square as a blurred edge: in a frame with origin `origin` and unit
// tangent t along the side (outward normal n), the edge lies at d = e0 + e1 u + e2 u^2 across
// it, u = (s - mid) / half the side's sampled length.
struct EdgeSide {
  Eigen::Vector2d origin, t, n;
  double mid = 0, half = 1;
  double e[3] = {0, 0, 0};
  double sigma_px = 0;
  Eigen::Vector2d Point(double s) const {
    const double u = (s - mid) / half;
    return origin + s * t + (e[0] + u * (e[1] + u * e[2])) * n;
  }
  Eigen::Vector2d Derivative(double s) const {
    const double u = (s - mid) / half;
    return t + ((e[1] + 2 * u * e[2]) / half) * n;
  }
};

// The standard bivariate normal at one correlation rho (|rho| <= 0.9): P(X < h, Y < k) by
// Sheppard's formula Phi(h) Phi(k) + 1/(2 pi) int_0^asin(rho) exp(-(h^2 + k^2 - 2 h k sin t) /
// (2 cos^2 t)) dt, 6-point Gauss-Legendre (within 5e-7 of the exact value for |rho| <= 0.9),
// and its partial derivatives phi(h) Phi((k - rho h) / sqrt(1 - rho^2)) and the mirror.
class BivariateNormal {
 public:
  explicit BivariateNormal(double rho = 0) : rho_(rho), root_(std::sqrt(1 - rho * rho)) {
    static const std::array<std::pair<double, double>, kNodes> nodes = [] {
      // Legendre nodes on [-1, 1] and weights, by Newton's method from Chebyshev's guess.
      std::array<std::pair<double, double>, kNodes> result{};
      for (int i = 0; i < kNodes; ++i) {
        double x = std::cos(M_PI * (i + 0.75) / (kNodes + 0.5)), dp = 1;
        for (int it = 0; it < 100; ++it) {
          double p0 = 1, p1 = x;
          for (int j = 2; j <= kNodes; ++j) {
            const double p2 = ((2 * j - 1) * x * p1 - (j - 1) * p0) / j;
            p0 = p1, p1 = p2;
          }
          dp = kNodes * (x * p1 - p0) / (x * x - 1);
          const double dx = p1 / dp;
          x -= dx;
          if (std::abs(dx) < 1e-15) break;
        }
        result[i] = {x, 2 / ((1 - x * x) * dp * dp)};
      }
      return result;
    }();
    const double half = 0.5 * std::asin(rho);
    for (int i = 0; i < kNodes; ++i) {
      const double sn = std::sin(half * (1 + nodes[i].first));
      sin_[i] = sn;
      inv_[i] = 0.5 / (1 - sn * sn);
      weight_[i] = nodes[i].second * half / (2 * M_PI);
    }
  }
  double rho() const { return rho_; }
  // cdf_h, cdf_k: Phi(h), Phi(k); pdf_h, pdf_k: phi(h), phi(k), needed only with d_h.
  double Cdf(double h, double k, double cdf_h, double cdf_k, double pdf_h, double pdf_k,
             double* d_h, double* d_k) const {
    const double hh = h * h + k * k, hk = 2 * h * k;
    double sum = 0;
    for (int i = 0; i < kNodes; ++i) sum += weight_[i] * std::exp(-(hh - hk * sin_[i]) * inv_[i]);
    if (d_h) {
      constexpr double kInvSqrt2 = 0.70710678118654752440;
      *d_h = pdf_h * 0.5 * std::erfc(-(k - rho_ * h) / root_ * kInvSqrt2);
      *d_k = pdf_k * 0.5 * std::erfc(-(h - rho_ * k) / root_ * kInvSqrt2);
    }
    return cdf_h * cdf_k + sum;
  }

 private:
  static constexpr int kNodes = 6;
  double rho_, root_;
  double sin_[kNodes], inv_[kNodes], weight_[kNodes];
};

// Fits the blurred-edge model to the pixels of the band |d| within [-d_in, d_out] and s in
// [s0, s1] of the frame (origin a, tangent t). The model of a pixel at (s, d):
//   I = (black(u) + (white(u) - black(u)) Phi((d - e(u)) / sigma)) (1 + g d),
// black and white linear in u, g a light gradient across the side; Phi the normal CDF (the
// pixel's box adds 1/12 px^2 to the blur, folded into sigma). A symmetric blur of a straight
// step gives exactly this, so the edge comes out where it is whatever the blur; the band stays
// clear of the tag's data bits and of the next black area (2 sigma away) where it can.
// Levenberg-Marquardt from e = 0, sigma = sigma0. False if it does not converge to a
// sensible edge.
// Rows of the tag's data modules along one side, in a side's frame: white_runs are the row's
// white modules, each placed on its own (perspective slants a row's depth along the side).
// One white module of such a row: its ends along the side at its middle depth d_mid (px, the
// side's frame, negative inside), their slants ds/dd (perspective shears the rows' module
// boundaries off the side's normal), and its depth inside the edge at its middle.
struct WhiteModule {
  double s_begin = 0, s_end = 0;
  double slant_begin = 0, slant_end = 0;
  double d_mid = 0;
  double begin_px = 0, end_px = 0;
  // The bivariate normals of the standardised distances across the side and across each
  // boundary: correlation slant / sqrt(1 + slant^2) (0 where the boundary is along the side's
  // normal). With FitEdge's exact_modules the module is the blurred parallelogram they bound.
  BivariateNormal begin_normal, end_normal;
};
struct InnerRow {
  std::vector<WhiteModule> white_runs;
};
using InnerModules = std::vector<InnerRow>;  // empty: not modelled

// The neighbouring sides' fitted edges (RefineEdgeFit's previous round), for a band that runs
// up to and past the L-corners: there the black square is the wedge between the side and its
// neighbour, blurred (the bivariate normal of the two standardised distances, correlated by
// the product of the two outward normals). A neighbour's normal within 0.9 of the side's
// (a corner sharper than 25 deg or flatter than 155 deg) is clamped to 0.9 in the model.
struct Neighbours {
  const EdgeSide* side[2] = {nullptr, nullptr};
};

bool FitEdge(const cv::Mat& gray, const Eigen::Vector2d& a, const Eigen::Vector2d& t,
             double s0, double s1, double d_in, double d_out, double sigma0, bool curved,
             const InnerModules& inner, EdgeSide* side, const Neighbours* neighbours = nullptr,
             bool exact_modules = false) {
  const Eigen::Vector2d n(-t.y(), t.x());
  BivariateNormal wedge[2];
  if (neighbours) {
    for (int i = 0; i < 2; ++i) {
      if (neighbours->side[i]) wedge[i] = BivariateNormal(std::clamp(n.dot(neighbours->side[i]->n), -0.9, 0.9));
    }
  }
  side->origin = a;
  side->t = t;
  side->n = n;
  side->mid = 0.5 * (s0 + s1);
  side->half = 0.5 * (s1 - s0);
  // The band's pixels (centres inside it).
  struct Px {
    double u, s, d, value;
    // The outward distance (px) from the neighbouring side the pixel lies farthest out of, and
    // which neighbour (Neighbours::side); 1e300: no neighbour within 8 blur widths.
    double d_neighbour = 1e300;
    int neighbour = 0;
  };
  std::vector<Px> pixels;
  double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
  for (double s : {s0, s1}) {
    for (double d : {-d_in, d_out}) {
      const Eigen::Vector2d p = a + s * t + d * n;
      xmin = std::min(xmin, p.x()), xmax = std::max(xmax, p.x());
      ymin = std::min(ymin, p.y()), ymax = std::max(ymax, p.y());
    }
  }
  const int x0 = static_cast<int>(std::ceil(xmin)), x1 = static_cast<int>(std::floor(xmax));
  const int y0 = static_cast<int>(std::ceil(ymin)), y1 = static_cast<int>(std::floor(ymax));
  if (x0 < 0 || y0 < 0 || x1 >= gray.cols || y1 >= gray.rows) return false;
  for (int y = y0; y <= y1; ++y) {
    const uint8_t* row = gray.ptr<uint8_t>(y);
    for (int x = x0; x <= x1; ++x) {
      const Eigen::Vector2d q = Eigen::Vector2d(x, y) - a;
      const double s = q.dot(t), d = q.dot(n);
      if (s < s0 || s > s1 || d < -d_in || d > d_out) continue;
      Px px{(s - side->mid) / side->half, s, d, static_cast<double>(row[x])};
      if (neighbours) {
        // The neighbour the pixel lies farthest out of (the other is many blur widths away).
        double farthest = -1e300;
        for (const EdgeSide* other : neighbours->side) {
          if (!other) continue;
          const Eigen::Vector2d r = Eigen::Vector2d(x, y) - other->origin;
          const double uo = (r.dot(other->t) - other->mid) / other->half;
          const double dn = r.dot(other->n) - (other->e[0] + uo * (other->e[1] + uo * other->e[2]));
          if (dn > farthest) farthest = dn, px.neighbour = int(other == neighbours->side[1]);
        }
        if (farthest > -8 * sigma0) px.d_neighbour = farthest;
      }
      pixels.push_back(px);
    }
  }
  if (pixels.size() < 40) return false;
  // Start levels: the means of the band's inner and outer thirds.
  double black = 0, white = 0;
  int nb = 0, nw = 0;
  for (const Px& p : pixels) {
    if (p.d < -d_in / 3) black += p.value, ++nb;
    if (p.d > d_out / 3) white += p.value, ++nw;
  }
  if (nb < 5 || nw < 5) return false;
  black /= nb, white /= nw;
  if (!(white - black > 10.0)) return false;
  constexpr int kParams = 9;  // e0, e1, e2, log sigma, b0, b1, w0, w1, g
  using Vector = Eigen::Matrix<double, kParams, 1>;
  using Matrix = Eigen::Matrix<double, kParams, kParams>;
  Vector x;
  x << 0, 0, 0, std::log(sigma0), black, 0, white, 0, 0;
  constexpr double kInvSqrt2 = 0.70710678118654752440, kInvSqrt2Pi = 0.39894228040143267794;
  auto evaluate = [&](const Vector& x, Matrix* jtj, Vector* jtr) {
    double cost = 0;
    if (jtj) jtj->setZero(), jtr->setZero();
    const double sigma = std::exp(x[3]);
    for (const Px& p : pixels) {
      const double edge = x[0] + p.u * (x[1] + p.u * x[2]);
      const double z = (p.d - edge) / sigma;
      const double cdf = 0.5 * std::erfc(-z * kInvSqrt2);
      const double pdf = kInvSqrt2Pi * std::exp(-0.5 * z * z);
      const double b = x[4] + x[5] * p.u, w = x[6] + x[7] * p.u, gain = 1 + x[8] * p.d;
      // The white data modules beyond the border: per module a blurred band across the side
      // (at its depth) times its blurred extent between its two slanted boundaries.
      double white_share = cdf, dshare_de = -pdf / sigma, dshare_dlogsigma = -pdf * z;
      if (p.d_neighbour < 1e299) {
        // Near an L-corner: white outside the wedge of the two sides.
        const double h1 = -z, h2 = -p.d_neighbour / sigma;
        if (h2 < -8) {
          white_share = 1, dshare_de = 0, dshare_dlogsigma = 0;
        } else if (h2 < 8) {
          double d1 = 0, d2 = 0;
          const double c2 = 0.5 * std::erfc(-h2 * kInvSqrt2);
          const double p2 = jtj ? kInvSqrt2Pi * std::exp(-0.5 * h2 * h2) : 0.0;
          white_share = 1 - wedge[p.neighbour].Cdf(h1, h2, 1 - cdf, c2, pdf, p2, jtj ? &d1 : nullptr, &d2);
          dshare_de = -d1 / sigma;
          dshare_dlogsigma = d1 * h1 + d2 * h2;
        }
      }
      for (const InnerRow& row : inner) {
        for (const WhiteModule& w : row.white_runs) {
          // Distances to the module's two boundaries, across them.
          const double za = (p.s - w.s_begin - w.slant_begin * (p.d - w.d_mid)) /
                            (sigma * std::sqrt(1 + w.slant_begin * w.slant_begin));
          const double zb = (p.s - w.s_end - w.slant_end * (p.d - w.d_mid)) /
                            (sigma * std::sqrt(1 + w.slant_end * w.slant_end));
          if (za < -6 || zb > 6) continue;
          const double qb = -(p.d - edge + w.begin_px) / sigma, qe = -(p.d - edge + w.end_px) / sigma;
          if (qb < -6 || qe > 6) continue;
          if (exact_modules && (std::abs(w.begin_normal.rho()) > 0.02 || std::abs(w.end_normal.rho()) > 0.02)) {
            // The module as the blurred parallelogram between its depths and its two slanted
            // boundaries: P(qe < U <= qb, V_begin <= za) - P(qe < U <= qb, V_end <= zb), U and
            // V correlated by the boundary's slant off the side's normal.
            const double arg[4] = {qb, qe, za, zb};
            double cdf_of[4], pdf_of[4];
            for (int i = 0; i < 4; ++i) {
              cdf_of[i] = 0.5 * std::erfc(-arg[i] * kInvSqrt2);
              pdf_of[i] = jtj ? kInvSqrt2Pi * std::exp(-0.5 * arg[i] * arg[i]) : 0.0;
            }
            double share = 0, d_e = 0, d_logsigma = 0;
            for (int term = 0; term < 4; ++term) {
              const int ix = term & 1, iy = 2 + (term >> 1);
              const double x = arg[ix], y = arg[iy];
              const double sign = (ix ? -1.0 : 1.0) * ((term & 2) ? -1.0 : 1.0);
              if (y < -6 || x < -6) continue;
              double dx = 0, dy = 0, f;
              if (y > 6) {
                f = cdf_of[ix], dx = pdf_of[ix];
              } else if (x > 6) {
                f = cdf_of[iy], dy = pdf_of[iy];
              } else {
                const BivariateNormal& normal = term & 2 ? w.end_normal : w.begin_normal;
                f = normal.Cdf(x, y, cdf_of[ix], cdf_of[iy], pdf_of[ix], pdf_of[iy], jtj ? &dx : nullptr, &dy);
              }
              share += sign * f;
              d_e += sign * dx / sigma;
              d_logsigma -= sign * (dx * x + dy * y);
            }
            white_share += share;
            dshare_de += d_e;
            dshare_dlogsigma += d_logsigma;
            continue;
          }
          const double runs = 0.5 * (std::erfc(-za * kInvSqrt2) - std::erfc(-zb * kInvSqrt2));
          const double runs_dlogsigma =
              kInvSqrt2Pi * (-za * std::exp(-0.5 * za * za) + zb * std::exp(-0.5 * zb * zb));
          const double pb = kInvSqrt2Pi * std::exp(-0.5 * qb * qb), pe = kInvSqrt2Pi * std::exp(-0.5 * qe * qe);
          const double across = 0.5 * (std::erfc(-qb * kInvSqrt2) - std::erfc(-qe * kInvSqrt2));
          white_share += across * runs;
          dshare_de += (pb - pe) / sigma * runs;
          dshare_dlogsigma += (-qb * pb + qe * pe) * runs + across * runs_dlogsigma;
        }
      }
      const double base = b + (w - b) * white_share;
      const double r = p.value - base * gain;
      cost += r * r;
      if (!jtj) continue;
      Vector j;
      const double de = (w - b) * dshare_de * gain;
      const double dlogsigma = (w - b) * dshare_dlogsigma * gain;
      j << de, de * p.u, de * p.u * p.u, dlogsigma, (1 - white_share) * gain,
          (1 - white_share) * p.u * gain, white_share * gain, white_share * p.u * gain, base * p.d;
      if (!curved) j[2] = 0;
      jtj->selfadjointView<Eigen::Lower>().rankUpdate(j);
      *jtr += j * r;
    }
    if (jtj) *jtj = jtj->selfadjointView<Eigen::Lower>();
    return cost;
  };
  double lambda = 1e-3;
  Matrix jtj;
  Vector jtr;
  double cost = evaluate(x, &jtj, &jtr);
  bool converged = false;
  for (int iteration = 0; iteration < 50 && !converged; ++iteration) {
    Matrix a_matrix = jtj;
    for (int i = 0; i < kParams; ++i) a_matrix(i, i) += lambda * jtj(i, i) + 1e-12;
    if (!curved) a_matrix(2, 2) = 1.0;
    const Vector step = a_matrix.ldlt().solve(jtr);
    if (!step.allFinite()) return false;
    const Vector trial = x + step;
    // The trial's normal equations come with its cost (the same sum either way): most steps
    // are taken, and a taken step needs no second pass over the band.
    Matrix trial_jtj;
    Vector trial_jtr;
    const double trial_cost = evaluate(trial, &trial_jtj, &trial_jtr);
    if (trial_cost < cost) {
      // Converged once the edge moves by less than 1e-5 px.
      converged = std::abs(step[0]) < 1e-5 && std::abs(step[1]) < 1e-5 && std::abs(step[2]) < 1e-5;
      x = trial;
      cost = trial_cost;
      jtj = trial_jtj;
      jtr = trial_jtr;
      lambda = std::max(lambda * 0.3, 1e-7);
    } else {
      lambda *= 10;
      if (lambda > 1e6) converged = true;  // no downhill step left: a minimum
    }
  }
  const double sigma = std::exp(x[3]);
  // A sensible edge: inside the band, a blur inside it, still contrast. Below 0.25 px (the
  // pixel box alone is 0.29 px wide) the edge is sharper than the model can say where it is
  // within its pixel (measured: 0.28 px off on a rasterised print).
  if (!(std::abs(x[0]) < 0.5 * std::min(d_in, d_out) + 1.0) || !(sigma > 0.25) ||
      !(sigma < 0.5 * (d_in + d_out)) || !(x[6] - x[4] > 5.0)) {
    return false;
  }
  for (int i = 0; i < 3; ++i) side->e[i] = x[i];
  side->sigma_px = sigma;
  return true;
}

// Where two fitted sides meet (Newton from the intersection of their tangents at mid-side);
// false if they are nearly parallel.
bool MeetSides(const EdgeSide& first, const EdgeSide& second, Eigen::Vector2d* corner) {
  Eigen::Matrix2d m;
  m << first.n.transpose(), second.n.transpose();
  if (std::abs(m.determinant()) < 1e-3) return false;
  Eigen::Vector2d p = m.inverse() * Eigen::Vector2d(first.n.dot(first.Point(first.mid)),
                                                    second.n.dot(second.Point(second.mid)));
  double s1 = (p - first.origin).dot(first.t), s2 = (p - second.origin).dot(second.t);
  for (int round = 0; round < 10; ++round) {
    const Eigen::Vector2d f = first.Point(s1) - second.Point(s2);
    Eigen::Matrix2d j;
    j << first.Derivative(s1), -second.Derivative(s2);
    if (std::abs(j.determinant()) < 1e-6) return false;
    const Eigen::Vector2d step = j.inverse() * f;
    s1 -= step[0];
    s2 -= step[1];
    if (step.norm() < 1e-9) break;
  }
  *corner = 0.5 * (first.Point(s1) + second.Point(s2));
  return corner->allFinite();
}

// The first `rows` data rows along side k (from corner k to k + 1) of a tag whose printed
// modules are `modules` (Board::TagModules), through the homography from the corners: how far
// inside the edge each begins and ends (at mid-side) and its white runs along the side, in the
// side's frame (origin, t, n outward).
InnerModules InnerModulesOf(const std::vector<uint8_t>& modules, const TagLayout& layout,
                            const cv::Matx33d& image_from_tag, int k, const Eigen::Vector2d& origin,
                            const Eigen::Vector2d& t, const Eigen::Vector2d& n, int rows) {
  const int m = layout.modules_per_tag, b = layout.border_modules;
  // Corners in the tag's module frame (x right, y down as printed): 0 bottom-left, 1
  // bottom-right, 2 top-right, 3 top-left; per side the module at step j along it, depth i.
  const Eigen::Vector2d corner[4] = {{0, double(m)}, {double(m), double(m)}, {double(m), 0}, {0, 0}};
  auto module_at = [&](int j, int i) {
    switch (k) {
      case 0: return modules[(m - 1 - i) * m + j];
      case 1: return modules[(m - 1 - j) * m + (m - 1 - i)];
      case 2: return modules[i * m + (m - 1 - j)];
      default: return modules[j * m + i];
    }
  };
  auto image = [&](const Eigen::Vector2d& q) {
    const cv::Vec3d h = image_from_tag * cv::Vec3d(q.x(), q.y(), 1.0);
    return Eigen::Vector2d(h[0] / h[2], h[1] / h[2]);
  };
  const Eigen::Vector2d a = corner[k], e = corner[(k + 1) % 4];
  const Eigen::Vector2d inward = (0.5 * (corner[(k + 2) % 4] + corner[(k + 3) % 4]) - 0.5 * (a + e)) / m;
  InnerModules inner;
  for (int r = 0; r < rows && b + r < m - b; ++r) {
    InnerRow row;
    const int depth = b + r;
    for (int j = 0; j < m; ++j) {
      if (!module_at(j, depth)) continue;
      // The module's stretch along the side, at its own depth (perspective narrows rows), and
      // its depth at its own place along the side (perspective slants the rows).
      WhiteModule w;
      const Eigen::Vector2d foot = a + (e - a) * ((j + 0.5) / m);
      // A boundary of the module (at j / m along the side) in the side's frame: s at the
      // module's middle depth and ds/dd between its outer and inner ends.
      auto boundary = [&](int at, double* s_mid, double* slant) {
        const Eigen::Vector2d base = a + (e - a) * (double(at) / m);
        const Eigen::Vector2d p0 = image(base + depth * inward) - origin;
        const Eigen::Vector2d p1 = image(base + (depth + 1) * inward) - origin;
        const Eigen::Vector2d pm = image(base + (depth + 0.5) * inward) - origin;
        *s_mid = pm.dot(t) - (pm.dot(n) - w.d_mid) * (p1 - p0).dot(t) / (p1 - p0).dot(n);
        *slant = (p1 - p0).dot(t) / (p1 - p0).dot(n);
      };
      w.d_mid = (image(foot + (depth + 0.5) * inward) - origin).dot(n);
      boundary(j, &w.s_begin, &w.slant_begin);
      boundary(j + 1, &w.s_end, &w.slant_end);
      if (w.s_begin > w.s_end) std::swap(w.s_begin, w.s_end), std::swap(w.slant_begin, w.slant_end);
      w.begin_normal = BivariateNormal(w.slant_begin / std::sqrt(1 + w.slant_begin * w.slant_begin));
      w.end_normal = BivariateNormal(w.slant_end / std::sqrt(1 + w.slant_end * w.slant_end));
      w.begin_px = -(image(foot + depth * inward) - origin).dot(n);
      w.end_px = -(image(foot + (depth + 1) * inward) - origin).dot(n);
      row.white_runs.push_back(w);
    }
    inner.push_back(std::move(row));
  }
  return inner;
}

// Moves each side of the quad onto the outer edge of the black square: the mean profile across
// the side's middle, from 1.5 modules inside to 2 outside, and the dark-to-bright step (going
// outwards) of steepest rise. OpenCV aruco returns some Kalibr tags with a quad one module
// inside the outer square (blur merges the square with the gap squares at its corners; measured
// on renders at blur 1-1.5 px: corners 6-10 px inside, as on the issue's phone photographs),
// which no refiner that starts at the quad can recover. False if a side has no such step.
bool SnapSidesToOuterEdge(const cv::Mat& gray, double module_px, Eigen::Vector2d corner[4]) {
  const Eigen::Vector2d centre = 0.25 * (corner[0] + corner[1] + corner[2] + corner[3]);
  Eigen::Vector2d normal[4];
  double offset[4];
  const double step = 0.5;
  const int lo = -static_cast<int>(1.5 * module_px / step), hi = static_cast<int>(2.0 * module_px / step);
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d a = corner[k], b = corner[(k + 1) % 4];
    const double length = (b - a).norm();
    const Eigen::Vector2d t = (b - a) / length;
    Eigen::Vector2d n(-t.y(), t.x());
    if (n.dot(a - centre) < 0) n = -n;
    std::vector<double> profile(hi - lo + 1, 0.0);
    int samples = 0;
    for (double s = 0.3 * length; s <= 0.7 * length; s += 1.0) {
      std::vector<double> one(profile.size());
      bool ok = true;
      for (int i = lo; i <= hi && ok; ++i) {
        const Eigen::Vector2d p = a + s * t + i * step * n;
        one[i - lo] = Sample(gray, p.x(), p.y());
        ok = std::isfinite(one[i - lo]);
      }
      if (!ok) continue;
      for (size_t i = 0; i < one.size(); ++i) profile[i] += one[i];
      ++samples;
    }
    if (samples < 3) return false;
    int best = -1;
    double best_rise = 0;
    for (size_t i = 1; i + 1 < profile.size(); ++i) {
      const double rise = profile[i + 1] - profile[i - 1];
      if (rise > best_rise) best_rise = rise, best = static_cast<int>(i);
    }
    if (best < 0) return false;
    const double shift = (best + lo) * step;
    normal[k] = n;
    offset[k] = n.dot(a) + shift;
  }
  Eigen::Vector2d snapped[4];
  for (int k = 0; k < 4; ++k) {
    const int prev = (k + 3) % 4;
    Eigen::Matrix2d m;
    m << normal[prev].transpose(), normal[k].transpose();
    if (std::abs(m.determinant()) < 1e-3) return false;
    snapped[k] = m.inverse() * Eigen::Vector2d(offset[prev], offset[k]);
  }
  for (int k = 0; k < 4; ++k) corner[k] = snapped[k];
  return true;
}

// How far each side's band stays from the corners, in blur widths (RefineEdgeFit): 1.5 at the
// L-corners of our apriltag_grid, 3 where Kalibr's corner squares touch the tag's corners
// (their blur reaches into the band: with 1.5 the Kalibr renders at tilt 70 deg, blur 1.5 px,
// JPEG 85 measured 0.139 px RMS, with 3 0.123; the X-junction stage refines these corners).
constexpr double kEdgeFitCornerClearSigmas = 1.5;
constexpr double kEdgeFitJunctionClearSigmas = 3.0;
// apriltag_grid from the second round on (2026-12-22, fifth session): each side's band runs to
// 3 blur widths past the L-corners, modelled there as the blurred wedge of the side and its
// neighbour, with 3 rows of data modules as blurred parallelograms. Noise-free renders (4
// views, blur 1.5 px, tilt 60 / 70 deg): 0.051 / 0.116 px RMS before, 0.006 / 0.009 after
// (docs/BENCHMARKS.md, "Corners on realistic renders", the fifth-session update).
constexpr int kEdgeFitRounds = 3;
constexpr double kEdgeFitPastCornerSigmas = 3.0;
constexpr int kEdgeFitCornerRows = 3;

bool RefineEdgeFit(const cv::Mat& gray, const TagLayout& layout, const std::vector<uint8_t>* modules,
                   bool curved_sides, TagDetection* tag, double* blur_px = nullptr) {
  const Eigen::Vector2d centre =
      0.25 * (tag->corner[0] + tag->corner[1] + tag->corner[2] + tag->corner[3]);
  double shortest = 1e300;
  for (int k = 0; k < 4; ++k) {
    shortest = std::min(shortest, (tag->corner[(k + 1) % 4] - tag->corner[k]).norm());
  }
  const double module_px = shortest / layout.modules_per_tag;
  const double border_px = module_px * layout.border_modules;
  const double white_px = module_px * layout.white_modules;
  if (border_px < 1.5 || shortest < 12) return false;
  Eigen::Vector2d corner[4];
  for (int k = 0; k < 4; ++k) corner[k] = tag->corner[k];
  if (!SnapSidesToOuterEdge(gray, module_px, corner)) return false;
  EdgeSide sides[4];
  // Rounds: the band follows the fitted sides and blur. The first round guesses a blur of 1.5
  // px; the detector's corners may be off by a few pixels under strong blur.
  double sigma[4] = {1.5, 1.5, 1.5, 1.5};
  double corner_error_px = 2.0;
  EdgeSide previous[4];
  for (int round = 0; round < kEdgeFitRounds; ++round) {
    // After the first round on apriltag_grid: bands up to and past the L-corners, with the
    // neighbours' sides of the round before and the data modules as parallelograms.
    const bool wedge = !layout.x_junctions && round > 0;
    if (wedge) std::copy(sides, sides + 4, previous);
    cv::Matx33d image_from_tag;
    if (modules) {
      const double m = layout.modules_per_tag;
      const cv::Point2f from[4] = {{0.f, float(m)}, {float(m), float(m)}, {float(m), 0.f}, {0.f, 0.f}};
      cv::Point2f to[4];
      for (int k = 0; k < 4; ++k) to[k] = cv::Point2f(float(corner[k].x()), float(corner[k].y()));
      image_from_tag = cv::Matx33d(cv::getPerspectiveTransform(from, to));
    }
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d a = corner[k], b = corner[(k + 1) % 4];
      const double length = (b - a).norm();
      Eigen::Vector2d t = (b - a) / length;
      Eigen::Vector2d n(-t.y(), t.x());
      // The model's normal must point out of the tag (black inside): where rot90(t) points in,
      // walk the side the other way (MeetSides needs only the sides' points, not their
      // direction).
      Eigen::Vector2d origin = a;
      if (n.dot(a - centre) < 0) {
        origin = b;
        t = -t;
        n = -n;
      }
      const double sg = sigma[k];
      // Across: into the border and the white as far as they stay 2 blur widths clear of the
      // data bits and the next black area, at most 4 blur widths (+2 px) where the levels are
      // reached; at least 70 % of them (2 px) when the blur is wider than that.
      // With two rows of data modules modelled, the band reaches one module into them (two,
      // less 2 blur widths, clear of the third row).
      InnerModules inner;
      if (modules) {
        inner = InnerModulesOf(*modules, layout, image_from_tag, k, origin, t, n,
                               layout.x_junctions ? 2 : kEdgeFitCornerRows);
      }
      const double clear_in = modules ? std::max(border_px + module_px, border_px + 2 * module_px - 2 * sg) : border_px - 2 * sg;
      const double d_in = std::max(std::min(clear_in, 4 * sg + 2), std::min(0.7 * border_px, 2.0));
      const double d_out = std::max(std::min(white_px - 2 * sg, 4 * sg + 2), std::min(0.7 * white_px, 2.0));
      // Keep 1.5 blur widths (3 at Kalibr's junctions; plus the corners' uncertainty) away from
      // the corners, where the perpendicular side (and Kalibr's corner squares) bend the
      // profile, or a tenth of the side. Steep views' short sides need the length: on
      // apriltag_grid renders at tilt 60 deg, blur 1.5 px (no noise) 3 blur widths measured
      // 0.047 px RMS, 2 0.036, 1.5 0.031, 1 0.030, 0.5 0.033; at tilt 20 the tenth decides
      // (blur 1.5 px) or 3 -> 1.5 widths measured 0.023 -> 0.020 px (blur 3 px). Keeping clear
      // of acute corners' perpendicular side (d_in cot(angle) more) measured worse (0.063 px).
      const double clear_sigmas =
          layout.x_junctions ? kEdgeFitJunctionClearSigmas : kEdgeFitCornerClearSigmas;
      double end = std::max(0.1 * length, clear_sigmas * sg + corner_error_px + 1.0);
      Neighbours neighbours;
      if (wedge) {
        neighbours.side[0] = &previous[(k + 3) % 4];
        neighbours.side[1] = &previous[(k + 1) % 4];
        const double rho_max = std::max(std::abs(n.dot(previous[(k + 3) % 4].n)), std::abs(n.dot(previous[(k + 1) % 4].n)));
        if (rho_max < 0.9) end = -std::max(0.0, std::min(kEdgeFitPastCornerSigmas * sg, white_px - 2 * sg));
      }
      if (length - 2 * end < 6.0) return false;
      if (!FitEdge(gray, origin, t, end, length - end, d_in, d_out, sg,
                   curved_sides && round == kEdgeFitRounds - 1, inner, &sides[k],
                   wedge ? &neighbours : nullptr, wedge)) {
        return false;
      }
      sigma[k] = std::clamp(sides[k].sigma_px, 0.3, 0.5 * shortest / 3);
    }
    Eigen::Vector2d refined[4];
    for (int k = 0; k < 4; ++k) {
      if (!MeetSides(sides[(k + 3) % 4], sides[k], &refined[k])) return false;
    }
    double moved = 0;
    for (int k = 0; k < 4; ++k) {
      moved = std::max(moved, (refined[k] - corner[k]).norm());
      corner[k] = refined[k];
    }
    corner_error_px = std::min(2.0, moved + 0.5);
  }
  // Up to 1.5 modules per side (the snap's reach) along both sides: 2.2 modules.
  const double limit = std::max(1.5, 2.2 * module_px);
  for (int k = 0; k < 4; ++k) {
    if ((corner[k] - tag->corner[k]).norm() > limit) return false;
  }
  for (int k = 0; k < 4; ++k) tag->corner[k] = corner[k];
  if (blur_px) *blur_px = 0.25 * (sigma[0] + sigma[1] + sigma[2] + sigma[3]);
  return true;
}

bool RefineCornerSubPix(const cv::Mat& gray, const TagLayout& layout, TagDetection* tag) {
  double shortest = 1e300;
  for (int k = 0; k < 4; ++k) {
    shortest = std::min(shortest, (tag->corner[(k + 1) % 4] - tag->corner[k]).norm());
  }
  const double module_px = shortest / layout.modules_per_tag;
  const int half = std::clamp(static_cast<int>(std::lround(1.5 * module_px)), 2, 15);
  std::vector<cv::Point2f> points;
  for (const Eigen::Vector2d& c : tag->corner) points.emplace_back(c.x(), c.y());
  for (const cv::Point2f& p : points) {
    if (p.x < half + 1 || p.y < half + 1 || p.x > gray.cols - half - 2 || p.y > gray.rows - half - 2) {
      return false;
    }
  }
  cv::cornerSubPix(gray, points, cv::Size(half, half), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 1e-4));
  const double limit = std::max(1.5, 0.5 * module_px);
  Eigen::Vector2d refined[4];
  for (int k = 0; k < 4; ++k) {
    refined[k] = Eigen::Vector2d(points[k].x, points[k].y);
    if (!refined[k].allFinite() || (refined[k] - tag->corner[k]).norm() > limit) return false;
  }
  for (int k = 0; k < 4; ++k) tag->corner[k] = refined[k];
  return true;
}

// RefineXJunctions' Gaussian pre-smoothing: min(1 px, 0.15 module). Point-symmetric, so it
// cannot move a junction; it spreads a sharp edge's gradient over more than one pixel, where
// cornerSubPix's bilinear samples otherwise lock to the pixel grid (measured, issue 13: Kalibr
// renders at blur 0.5 px 0.059 -> 0.033 px RMS; the real photographs' local homography
// residual 4-14 % lower). Capped at 0.15 module so that steep views (modules of 4-5 px) keep
// their window.
constexpr double kXJunctionSmoothMax_px = 1.0;
constexpr double kXJunctionSmoothPerModule = 0.15;
// The window's half-width cap (px): 5-30 px left the photographs' residual within 0.002 px.
constexpr int kXJunctionWindowMax_px = 12;
// Steep views: a tag whose longest side exceeds its shortest by this factor is refined in its
// own frame (RefineXJunctionsRectified), where the window's cap is counted in resampled px
// (about a module of the longest side each): on the Kalibr renders at blur 1.5 px, JPEG 85
// (bench_board_detect realistic 2 2 "" tilt, 2026-12-22) the RMS went 0.048 / 0.065 / 0.067 px
// in the image frame -> 0.047 / 0.058 / 0.068 rectified with the cap 12 -> 0.045 / 0.053 /
// 0.058 with 20 at tilts 45 / 60 / 70 deg (212, 144 and 52 corners), and 0.116 -> 0.092 px at
// blur 3 px, tilt 60 (8 corners).
// Bicubic resampling and half or double the smoothing measured worse. The factor 1.3 was not
// tuned; the real photographs' corners do not change with it.
constexpr double kXJunctionRectifyAbove = 1.3;
constexpr int kXJunctionRectifiedWindowMax_px = 20;

// The cross window (CrossSubPix) from this blur of the edge fit on (px, the sides' mean sigma);
// below it cv::cornerSubPix's square window, which the sharp real photographs favour (issue 13,
// docs/calibration.md).
constexpr double kXJunctionCrossMinBlur_px = 1.0;
bool UseCrossWindow(double blur_px) { return blur_px >= kXJunctionCrossMinBlur_px; }

// The cross window's arm and across (modules) at a Kalibr junction, for a patch blurred by
// blur_modules: across its lines lie the data bits (border_modules in) and the gap square's far
// side (white_modules); along them the next junction (white_modules away).
std::pair<double, double> CrossWindow(const TagLayout& layout, double blur_modules) {
  return internal::CrossWindow(std::min<double>(layout.border_modules, layout.white_modules),
                               layout.white_modules, blur_modules);
}

// RefineXJunctions in the tag's own frame: the patch around each corner is resampled through
// the homography of the tag's four corners onto a square grid of `s` px per module (s: the
// longest side's module), so that a steep view's foreshortened direction keeps a window of
// clear_modules modules where the image-space window shrank to the shortest side's modules.
// shortest, longest: the tag's shortest and longest side, px. `inside`: as RefineXJunctions.
bool RefineXJunctionsRectified(const cv::Mat& gray, const TagLayout& layout, double shortest,
                               double longest, TagDetection* tag, bool* inside, double blur_px) {
  const int n = layout.modules_per_tag;
  const double module_short = shortest / n, s = longest / n;
  const double clear_modules = std::min<double>(layout.border_modules, layout.white_modules) - 0.25;
  const double smooth = std::min(kXJunctionSmoothMax_px, kXJunctionSmoothPerModule * s);
  const int square_half = std::clamp(static_cast<int>(std::floor(clear_modules * s - 2 * smooth)), 2,
                                     kXJunctionRectifiedWindowMax_px);
  const bool cross = UseCrossWindow(blur_px);
  // The blur in the foreshortened direction, modules of the patch.
  const auto [arm, across] = CrossWindow(layout, std::hypot(blur_px / module_short, smooth / s));
  const int cross_half = static_cast<int>(std::ceil(arm * s));
  const double limit = std::max(1.0, 0.25 * module_short);
  const int apron = static_cast<int>(std::ceil(3 * smooth));
  const cv::Point2f unit[4] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  cv::Point2f image_corner[4];
  for (int k = 0; k < 4; ++k) {
    image_corner[k] = cv::Point2f(float(tag->corner[k].x()), float(tag->corner[k].y()));
  }
  const cv::Matx33d H = cv::getPerspectiveTransform(unit, image_corner);
  const double scale = 1.0 / (n * s);  // patch px -> the tag's unit square
  Eigen::Vector2d refined[4];
  for (int k = 0; k < 4; ++k) {
    // The cross window first; where its patch leaves the image, the square one.
    for (int attempt = cross ? 0 : 1; attempt < 2; ++attempt) {
      const bool use_cross = attempt == 0;
      const int half = use_cross ? cross_half : square_half;
      const int reach = half + static_cast<int>(std::ceil(limit * s / module_short)) + 3;
      const int size = 2 * (reach + apron) + 1, c = reach + apron;
      const cv::Matx33d A(scale, 0, unit[k].x - c * scale, 0, scale, unit[k].y - c * scale, 0, 0, 1);
      const cv::Matx33d M = H * A;  // patch px -> image px
      // The patch's footprint in the image, converted to float once.
      double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
      for (const cv::Point2d q : {cv::Point2d(0, 0), cv::Point2d(size - 1, 0),
                                  cv::Point2d(0, size - 1), cv::Point2d(size - 1, size - 1)}) {
        const cv::Vec3d p = M * cv::Vec3d(q.x, q.y, 1);
        if (!(p[2] > 0)) return false;
        x0 = std::min(x0, p[0] / p[2]), x1 = std::max(x1, p[0] / p[2]);
        y0 = std::min(y0, p[1] / p[2]), y1 = std::max(y1, p[1] / p[2]);
      }
      const int bx0 = int(std::floor(x0)) - 2, by0 = int(std::floor(y0)) - 2;
      const int bx1 = int(std::ceil(x1)) + 2, by1 = int(std::ceil(y1)) + 2;
      if (bx0 < 0 || by0 < 0 || bx1 >= gray.cols || by1 >= gray.rows) {
        if (use_cross) continue;
        if (!inside) return false;
        inside[k] = false;
        refined[k] = tag->corner[k];
        break;
      }
      if (inside) inside[k] = true;
      cv::Mat region, patch;
      gray(cv::Rect(bx0, by0, bx1 - bx0 + 1, by1 - by0 + 1)).convertTo(region, CV_32F);
      const cv::Matx33d shift(1, 0, -bx0, 0, 1, -by0, 0, 0, 1);
      cv::warpPerspective(region, patch, shift * M, cv::Size(size, size),
                          cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REPLICATE);
      cv::GaussianBlur(patch, patch, cv::Size(0, 0), smooth, smooth, cv::BORDER_REPLICATE);
      Eigen::Vector2d q(c, c);
      if (use_cross) {
        if (!internal::CrossSubPix(patch, Eigen::Matrix2d::Identity() / s, arm, across, &q)) return false;
      } else {
        std::vector<cv::Point2f> point = {cv::Point2f(float(c), float(c))};
        cv::cornerSubPix(patch, point, cv::Size(half, half), cv::Size(-1, -1),
                         cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 1e-4));
        q = Eigen::Vector2d(point[0].x, point[0].y);
      }
      const cv::Vec3d p = M * cv::Vec3d(q.x(), q.y(), 1);
      refined[k] = Eigen::Vector2d(p[0] / p[2], p[1] / p[2]);
      if (!refined[k].allFinite() || (refined[k] - tag->corner[k]).norm() > limit) return false;
      break;
    }
  }
  for (int k = 0; k < 4; ++k) tag->corner[k] = refined[k];
  return true;
}

// The X-junction of each corner (kXJunction), from corners already within a fraction of a
// pixel, on a patch smoothed by `smooth` px. blur_px (the edge fit's blur; 0: unknown) from
// kXJunctionCrossMinBlur_px on: CrossSubPix's cross window along the two lines through the
// junction; below it, or where the cross leaves the image, cv::cornerSubPix in a square window
// (half-width w) that holds only the junction's four quadrants: the tag's black border
// (border_modules deep) and the gap square (white_modules wide) in two, the white gaps in the
// other two, so it ends a blur's reach (0.25 module, plus 2 smoothing widths) short of the data
// bits and of the next tags: w = min(border, gap) - 0.25 module - 2 smooth (~1.5 modules on
// Kalibr's grid at tagSpacing 0.3), at most kXJunctionWindowMax_px. False (corners unchanged)
// if a window leaves the image or a corner moves by more than max(1 px, 0.25 module): a
// junction the edge fit placed that badly is not one the window can be trusted with. With
// `inside` (4 flags), a corner whose window leaves the image is instead left unchanged and
// flagged false (the others true), and the others are refined (DetectBoard's tags at the
// image border).
bool RefineXJunctions(const cv::Mat& gray, const TagLayout& layout, TagDetection* tag,
                      bool* inside = nullptr, double blur_px = 0) {
  double shortest = 1e300, longest = 0;
  for (int k = 0; k < 4; ++k) {
    const double side = (tag->corner[(k + 1) % 4] - tag->corner[k]).norm();
    shortest = std::min(shortest, side), longest = std::max(longest, side);
  }
  if (longest > kXJunctionRectifyAbove * shortest) {
    return RefineXJunctionsRectified(gray, layout, shortest, longest, tag, inside, blur_px);
  }
  const double module_px = shortest / layout.modules_per_tag;
  const double clear_modules = std::min<double>(layout.border_modules, layout.white_modules) - 0.25;
  const double smooth = std::min(kXJunctionSmoothMax_px, kXJunctionSmoothPerModule * module_px);
  const int square_half = std::clamp(
      static_cast<int>(std::floor(clear_modules * module_px - 2 * smooth)), 2, kXJunctionWindowMax_px);
  const bool cross = UseCrossWindow(blur_px);
  const auto [arm, across] = CrossWindow(layout, std::hypot(blur_px, smooth) / module_px);
  // The tag's homography (unit square -> image) and, per corner, image px -> module offsets
  // along its two sides, and the cross window's half-width in px.
  const cv::Point2f unit[4] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  cv::Point2f image_corner[4];
  for (int k = 0; k < 4; ++k) {
    image_corner[k] = cv::Point2f(float(tag->corner[k].x()), float(tag->corner[k].y()));
  }
  const cv::Matx33d H = cv::getPerspectiveTransform(unit, image_corner);
  Eigen::Matrix2d to_module[4];
  int cross_half = 0;
  for (int k = 0; k < 4; ++k) {
    const double x = unit[k].x, y = unit[k].y;
    const double w = H(2, 0) * x + H(2, 1) * y + H(2, 2);
    const double u = (H(0, 0) * x + H(0, 1) * y + H(0, 2)) / w;
    const double v = (H(1, 0) * x + H(1, 1) * y + H(1, 2)) / w;
    Eigen::Matrix2d J;  // d image / d unit square at the corner
    J << (H(0, 0) - u * H(2, 0)) / w, (H(0, 1) - u * H(2, 1)) / w, (H(1, 0) - v * H(2, 0)) / w,
        (H(1, 1) - v * H(2, 1)) / w;
    to_module[k] = layout.modules_per_tag * J.inverse();
    cross_half = std::max(cross_half, internal::CrossHalfWidth_px(to_module[k], arm, across));
  }
  const double limit = std::max(1.0, 0.25 * module_px);
  const int apron = static_cast<int>(std::ceil(3 * smooth));
  Eigen::Vector2d refined[4];
  for (int k = 0; k < 4; ++k) {
    const int cx = static_cast<int>(std::lround(tag->corner[k].x()));
    const int cy = static_cast<int>(std::lround(tag->corner[k].y()));
    // The cross window first; where it and its travel leave the image, the square one.
    for (int attempt = cross ? 0 : 1; attempt < 2; ++attempt) {
      const bool use_cross = attempt == 0;
      const int half = use_cross ? cross_half : square_half;
      const int reach = half + static_cast<int>(std::ceil(limit)) + 3;  // the window's travel
      // The window and its travel inside the image; the smoothing's apron where there is one.
      if (cx - reach < 0 || cy - reach < 0 || cx + reach >= gray.cols || cy + reach >= gray.rows) {
        if (use_cross) continue;
        if (!inside) return false;
        inside[k] = false;
        refined[k] = tag->corner[k];
        break;
      }
      if (inside) inside[k] = true;
      cv::Rect box;
      const cv::Mat patch = internal::SmoothedPatch(gray, cx, cy, reach, apron, smooth, &box);
      Eigen::Vector2d q(tag->corner[k].x() - box.x, tag->corner[k].y() - box.y);
      if (use_cross) {
        if (!internal::CrossSubPix(patch, to_module[k], arm, across, &q)) return false;
      } else {
        std::vector<cv::Point2f> point = {cv::Point2f(float(q.x()), float(q.y()))};
        cv::cornerSubPix(patch, point, cv::Size(half, half), cv::Size(-1, -1),
                         cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 1e-4));
        q = Eigen::Vector2d(point[0].x, point[0].y);
      }
      refined[k] = q + Eigen::Vector2d(box.x, box.y);
      if (!refined[k].allFinite() || (refined[k] - tag->corner[k]).norm() > limit) return false;
      break;
    }
  }
  for (int k = 0; k < 4; ++k) tag->corner[k] = refined[k];
  return true;
}

}  // namespace

bool RefineTagCornersWith(const cv::Mat& gray, const TagLayout& layout, CornerRefiner refiner,
                          bool curved_sides, TagDetection* tag,
                          const std::vector<uint8_t>* modules) {
  if (modules && modules->size() != size_t(layout.modules_per_tag * layout.modules_per_tag)) {
    modules = nullptr;
  }
  switch (refiner) {
    case CornerRefiner::kEdgeFit:
      // A perfectly sharp edge (a rasterised print: no pixel between black and white) leaves
      // the blur width undetermined and the fit refuses; the edge balance is exact there
      // (Board.CliPagesDecodeBack: 0.0025 px).
      return RefineEdgeFit(gray, layout, modules, curved_sides, tag) ||
             RefineTagCorners(gray, layout.modules_per_tag, layout.border_modules, tag, curved_sides);
    case CornerRefiner::kCornerSubPix:
      return RefineCornerSubPix(gray, layout, tag);
    case CornerRefiner::kXJunction: {
      double blur_px = 0;
      const bool fitted = RefineEdgeFit(gray, layout, modules, curved_sides, tag, &blur_px) ||
                          RefineTagCorners(gray, layout.modules_per_tag, layout.border_modules,
                                           tag, curved_sides);
      if (!layout.x_junctions) return fitted;
      return RefineXJunctions(gray, layout, tag, nullptr, blur_px) || fitted;
    }
    case CornerRefiner::kEdgeBalance:
      return RefineTagCorners(gray, layout.modules_per_tag, layout.border_modules, tag, curved_sides);
  }
  return false;
}

namespace {

// DetectBoard's tags at the image border (Kalibr grids, kXJunction): at least this many of
// their corners must refine, else the tag is dropped as before.
constexpr int kMinCornersAtEdge = 2;
// A refined corner refined again moves by at most this (board completion's fixed-point check).
constexpr double kMaxEdgeDrift_px = 0.05;

// A tag with a corner within DetectOptions::edge_margin_px of the image border, on a board with
// X-junctions and the kXJunction refiner: refined as kXJunction refines (the edge fit, then
// cornerSubPix at each X-junction), except that a corner whose junction window leaves the image
// is given up (kept[k] = false) instead of the whole tag. The edge fit alone is what kXJunction
// falls back to when a window leaves the image, and it is biased on real photographs (issue
// 13): no corner is kept that was not placed at its junction. A cut tag's corners at the border
// (the quad's corners on the cut, up to 16 px wrong, issue 4) have no window inside the image
// and are given up; each corner kept must be a fixed point of the junction refinement (an
// X-junction, not a blurred edge's end) and at least kMinCornersAtEdge must be kept. False: the
// tag is dropped.
bool RefineTagAtEdge(const cv::Mat& gray, const TagLayout& layout,
                     const std::vector<uint8_t>& modules, bool curved_sides, TagDetection* tag,
                     bool kept[4]) {
  for (const Eigen::Vector2d& c : tag->corner) {
    if (!(c.x() >= 0 && c.y() >= 0 && c.x() <= gray.cols - 1 && c.y() <= gray.rows - 1)) {
      return false;
    }
  }
  TagDetection refined = *tag;
  double blur_px = 0;
  const bool printed = modules.size() == size_t(layout.modules_per_tag * layout.modules_per_tag);
  if (!RefineEdgeFit(gray, layout, printed ? &modules : nullptr, curved_sides, &refined, &blur_px)) {
    RefineTagCorners(gray, layout.modules_per_tag, layout.border_modules, &refined, curved_sides);
  }
  if (!RefineXJunctions(gray, layout, &refined, kept, blur_px)) return false;
  TagDetection again = refined;
  bool kept_again[4];
  if (!RefineXJunctions(gray, layout, &again, kept_again, blur_px)) return false;
  int n = 0;
  for (int k = 0; k < 4; ++k) {
    if (!kept[k]) continue;
    if (!kept_again[k] || (again.corner[k] - refined.corner[k]).norm() > kMaxEdgeDrift_px) {
      return false;
    }
    ++n;
  }
  if (n < kMinCornersAtEdge) return false;
  *tag = refined;
  return true;
}

}  // namespace

std::vector<TagDetection> DetectAprilTags(const cv::Mat& gray, const DetectOptions& options) {
  const std::string error = options.Check();
  if (!error.empty()) throw std::runtime_error(error);
  CheckImage(gray);
  return DetectAprilTag(gray, options);
}

BoardDetection DetectBoard(const Board& board, const cv::Mat& gray, const DetectOptions& options) {
  const std::string error = options.Check();
  if (!error.empty()) throw std::runtime_error(error);
  const std::string board_error = board.Check();
  if (!board_error.empty()) throw std::runtime_error("board: " + board_error);
  CheckImage(gray);
  if (board.IsChessboard()) {
    ChessboardDetectOptions chessboard;
    chessboard.cross_window = options.refine_corners;
    return DetectChessboard(board, gray, chessboard, options.edge_margin_px);
  }
  const std::vector<RawTag> raw = board.type == BoardType::kAprilGrid
                                      ? DetectArucoAndDecodeQuads(board, gray, options)
                                      : DetectAprilTag(gray, options);
  BoardDetection detection;
  detection.width = gray.cols;
  detection.height = gray.rows;
  std::map<int, int> count;
  for (const RawTag& tag : raw) ++count[tag.id];
  std::vector<TagDetection> accepted;
  std::set<int> untrusted;  // ids seen twice (or dropped at the edge): not to be completed
  const TagLayout layout = TagLayoutOf(board);
  const bool refine_at_edge = options.refine_corners && layout.x_junctions &&
                              options.corner_refiner == CornerRefiner::kXJunction;
  std::vector<TagDetection> at_edge;  // RefineTagAtEdge's, with their corners kept
  std::map<int, std::array<bool, 4>> kept_at_edge;
  for (const RawTag& tag : raw) {
    // A tag seen twice is a second board or a false decode: neither copy can be trusted.
    if (!board.HasTag(tag.id) || count[tag.id] > 1) {
      ++detection.dropped_other;
      untrusted.insert(tag.id);
      continue;
    }
    if (!internal::InsideMargin(gray, tag, options.edge_margin_px)) {
      // Not completed either way: completion predicts it at the same place.
      untrusted.insert(tag.id);
      TagDetection refined = tag;
      std::array<bool, 4> kept{};
      if (refine_at_edge && RefineTagAtEdge(gray, layout, board.TagModules(tag.id),
                                            options.curved_sides, &refined, kept.data())) {
        at_edge.push_back(refined);
        kept_at_edge[tag.id] = kept;
        ++detection.kept_at_edge;
      } else {
        ++detection.dropped_at_edge;
      }
      continue;
    }
    accepted.push_back(tag);
  }
  for (TagDetection& tag : accepted) {
    if (options.refine_corners) {
      const std::vector<uint8_t> modules = board.TagModules(tag.id);
      RefineTagCornersWith(gray, layout, options.corner_refiner, options.curved_sides, &tag,
                           &modules);
    }
  }
  if (options.complete_board && options.refine_corners) {
    detection.completed = internal::CompleteBoard(board, gray, options, untrusted, &accepted);
  }
  accepted.insert(accepted.end(), at_edge.begin(), at_edge.end());
  std::sort(accepted.begin(), accepted.end(),
            [](const TagDetection& a, const TagDetection& b) { return a.id < b.id; });
  for (const TagDetection& tag : accepted) {
    detection.tag_ids.push_back(tag.id);
    const auto edge = kept_at_edge.find(tag.id);
    for (int k = 0; k < 4; ++k) {
      if (edge != kept_at_edge.end() && !edge->second[k]) continue;
      detection.corners.push_back({tag.id, k, tag.corner[k]});
    }
  }
  return detection;
}

// ---------------------------------------------------------------------------------------------
// corners.vnl

namespace {

constexpr const char* kBoardComment = "## board: ";
constexpr const char* kDetectorComment = "## detector: ";

}  // namespace

void WriteCornersVnl(const Board& board, const std::vector<ImageCorners>& images,
                     const std::string& path, const std::string& detector) {
  std::ostringstream out;
  out << "# filename x y level\n" << kBoardComment << board.Summary() << "\n";
  if (!detector.empty()) out << kDetectorComment << detector << "\n";
  for (const ImageCorners& image : images) {
    if (image.detection.corners.empty()) {
      out << image.filename << " - - -\n";
      continue;
    }
    std::vector<const TagCorner*> by_index(board.NumCorners(), nullptr);
    for (const TagCorner& c : image.detection.corners) {
      by_index[board.CornerIndex(c.tag_id, c.corner)] = &c;
    }
    for (const TagCorner* c : by_index) {
      if (c == nullptr) {
        out << image.filename << " nan nan -\n";
      } else {
        // Round-trip precision: the cache must give back what the detector said.
        out << image.filename << ' ' << internal::FormatDouble(c->pixel.x()) << ' '
            << internal::FormatDouble(c->pixel.y()) << " 0\n";
      }
    }
  }
  // Write to a temporary name and rename, so that an interrupted run leaves the old cache.
  const std::string temporary = path + ".tmp";
  {
    std::ofstream file(temporary, std::ios::binary | std::ios::trunc);
    if (!file) throw std::runtime_error(fmt::format("{}: cannot open for writing", temporary));
    file << out.str();
    file.close();
    if (!file) throw std::runtime_error(fmt::format("{}: cannot write", temporary));
  }
  std::error_code ec;
  std::filesystem::rename(temporary, path, ec);
  if (ec) throw std::runtime_error(fmt::format("{}: cannot write ({})", path, ec.message()));
}

std::vector<ImageCorners> ReadCornersVnl(const Board& board, const std::string& path,
                                         std::string* detector) {
  if (detector) detector->clear();
  std::ifstream file(path, std::ios::binary);
  if (!file) throw std::runtime_error(fmt::format("{}: cannot open", path));
  std::string line;
  int line_number = 0;
  bool legend = false, board_seen = false;
  std::vector<ImageCorners> images;
  std::map<std::string, size_t> index_of;
  std::map<std::string, int> rows_of;
  auto fail = [&](const std::string& what) {
    throw std::runtime_error(fmt::format("{}: line {}: {}", path, line_number, what));
  };
  while (std::getline(file, line)) {
    ++line_number;
    if (line.empty()) continue;
    if (line.rfind(kBoardComment, 0) == 0) {
      const std::string summary = line.substr(std::string(kBoardComment).size());
      if (summary != board.Summary()) {
        fail(fmt::format("written for board '{}' (expected '{}')", summary, board.Summary()));
      }
      board_seen = true;
      continue;
    }
    if (line.rfind(kDetectorComment, 0) == 0) {
      if (detector) *detector = line.substr(std::string(kDetectorComment).size());
      continue;
    }
    if (line[0] == '#') {
      if (!legend && line.rfind("##", 0) != 0) {
        if (line != "# filename x y level") fail(fmt::format("legend '{}' (expected '# filename x y level')", line));
        legend = true;
      }
      continue;
    }
    if (!legend || !board_seen) fail("no '# filename x y level' legend and board comment before the rows");
    std::istringstream fields(line);
    std::string name, xs, ys, level, extra;
    if (!(fields >> name >> xs >> ys >> level) || (fields >> extra)) {
      fail(fmt::format("'{}' (expected: filename x y level)", line));
    }
    if (!index_of.count(name)) {
      index_of[name] = images.size();
      images.push_back({name, {}});
    }
    ImageCorners& image = images[index_of[name]];
    const int row = rows_of[name]++;
    if (xs == "-" && ys == "-") {
      if (row != 0) fail(fmt::format("'{}': '- - -' after corner rows of the same image", name));
      rows_of[name] = board.NumCorners();  // an empty board counts as complete
      continue;
    }
    if (row >= board.NumCorners()) {
      fail(fmt::format("'{}': more than the board's {} corner rows", name, board.NumCorners()));
    }
    if (level == "-") continue;  // a corner not seen
    double x, y;
    try {
      size_t nx, ny;
      x = std::stod(xs, &nx);
      y = std::stod(ys, &ny);
      if (nx != xs.size() || ny != ys.size() || !std::isfinite(x) || !std::isfinite(y)) throw 0;
    } catch (...) {
      fail(fmt::format("'{}' (expected finite pixel coordinates, or level '-')", line));
    }
    int tag_id, corner;
    board.CornerOfIndex(row, &tag_id, &corner);
    image.detection.corners.push_back({tag_id, corner, Eigen::Vector2d(x, y)});
  }
  for (ImageCorners& image : images) {
    if (rows_of[image.filename] != board.NumCorners()) {
      throw std::runtime_error(fmt::format("{}: '{}': {} corner rows (expected {})", path,
                                           image.filename, rows_of[image.filename],
                                           board.NumCorners()));
    }
    // Back to DetectBoard's order: by tag, corners 0..3; only complete tags are kept by it.
    auto& corners = image.detection.corners;
    std::sort(corners.begin(), corners.end(), [](const TagCorner& a, const TagCorner& b) {
      return a.tag_id != b.tag_id ? a.tag_id < b.tag_id : a.corner < b.corner;
    });
    for (const TagCorner& c : corners) {
      if (image.detection.tag_ids.empty() || image.detection.tag_ids.back() != c.tag_id) {
        image.detection.tag_ids.push_back(c.tag_id);
      }
    }
  }
  return images;
}

std::vector<ImageCorners> DetectImages(
    const Board& board, const std::vector<std::string>& image_paths, const std::string& corners_vnl,
    const DetectOptions& options,
    const std::function<void(int, int, const std::string&)>& progress, DetectRunSummary* summary) {
  std::map<std::string, BoardDetection> cache;
  const std::string detector = options.CacheKey();
  if (std::filesystem::exists(corners_vnl)) {
    try {
      std::string cached_detector;
      std::vector<ImageCorners> cached = ReadCornersVnl(board, corners_vnl, &cached_detector);
      if (cached_detector == detector) {
        for (ImageCorners& image : cached) cache[image.filename] = std::move(image.detection);
      } else {
        spdlog::info("{}: detected with other options ('{}', now '{}'): detecting again",
                     corners_vnl, cached_detector.empty() ? "not recorded" : cached_detector,
                     detector);
      }
    } catch (const std::runtime_error& e) {
      spdlog::warn("not reusing the cached corners: {}", e.what());
      cache.clear();
    }
  }
  DetectRunSummary local;
  std::vector<ImageCorners> result;
  for (const std::string& path : image_paths) {
    ImageCorners image{path, {}};
    const auto cached = cache.find(path);
    if (cached != cache.end()) {
      image.detection = cached->second;
      ++local.cached;
    } else {
      const cv::Mat gray = cv::imread(path, cv::IMREAD_GRAYSCALE);
      if (gray.empty()) {
        // Keep what was found so far (and the old cache's other images) for the re-run.
        for (const auto& [name, detection] : cache) {
          if (std::none_of(result.begin(), result.end(),
                           [&](const ImageCorners& r) { return r.filename == name; })) {
            result.push_back({name, detection});
          }
        }
        WriteCornersVnl(board, result, corners_vnl, detector);
        throw std::runtime_error(fmt::format("{}: cannot read the image", path));
      }
      image.detection = DetectBoard(board, gray, options);
      local.dropped_at_edge += image.detection.dropped_at_edge;
    }
    ++local.images;
    if (!image.detection.corners.empty()) ++local.with_board;
    local.corners += static_cast<long>(image.detection.corners.size());
    result.push_back(std::move(image));
    if (progress) progress(local.images, static_cast<int>(image_paths.size()), path);
  }
  WriteCornersVnl(board, result, corners_vnl, detector);
  if (summary) *summary = local;
  return result;
}

}  // namespace tomofluid::calib
