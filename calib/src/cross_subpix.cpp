// The cross window at an X-junction (CrossSubPix): Kalibr AprilGrid junctions (detect.cpp) and
// chessboard corners (chessboard_detect.cpp).
#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "calib_internal.hpp"

namespace tomofluid::calib::internal {

namespace {

constexpr double kCrossTaper_modules = 0.25;  // the weights' linear fall at the strips' ends
// The cross's strips end this many blur widths (of the patch: image blur and smoothing) short
// of the pattern's next edges across and along them, at least 0.25 module; and reach at most
// kCrossAcrossBlurs blur widths across their line (the edge's profile and no more: on sharp
// photographs of a monitor the wider strip picked up the screen's texture).
constexpr double kCrossClearBlurs = 2.0;
constexpr double kCrossAcrossBlurs = 3.5;

// Bilinear sample of a CV_32F image at (x, y); the caller keeps (x, y) at least 1 px inside.
double Bilinear(const cv::Mat& m, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const double fx = x - x0, fy = y - y0;
  const float* r0 = m.ptr<float>(y0);
  const float* r1 = m.ptr<float>(y0 + 1);
  return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
}

}  // namespace

std::pair<double, double> CrossWindow(double across_room, double along_room, double blur_modules) {
  const double clear = std::max(0.25, kCrossClearBlurs * blur_modules);
  const double across = std::min(across_room - clear, kCrossAcrossBlurs * blur_modules);
  return {along_room - clear, across};
}

cv::Mat SmoothedPatch(const cv::Mat& gray, int cx, int cy, int reach, int apron, double smooth,
                      cv::Rect* box) {
  const int half = reach + apron;
  *box = cv::Rect(cx - half, cy - half, 2 * half + 1, 2 * half + 1) &
         cv::Rect(0, 0, gray.cols, gray.rows);
  cv::Mat patch;
  gray(*box).convertTo(patch, CV_32F);
  cv::GaussianBlur(patch, patch, cv::Size(0, 0), smooth, smooth, cv::BORDER_REPLICATE);
  return patch;
}

// The cross window's half-width in patch px (its bounding square's).
int CrossHalfWidth_px(const Eigen::Matrix2d& to_module, double arm, double across) {
  const Eigen::Matrix2d to_px = to_module.inverse();
  double r = 0;
  for (const Eigen::Vector2d& e : {Eigen::Vector2d(arm, across), Eigen::Vector2d(arm, -across),
                                   Eigen::Vector2d(across, arm), Eigen::Vector2d(-across, arm)}) {
    r = std::max(r, (to_px * e).cwiseAbs().maxCoeff());
  }
  return static_cast<int>(std::ceil(r));
}

// The X-junction at q (in/out, patch px) from the two lines through it: each strip of a cross
// window (along the line, `arm` modules each way; across it, `across` modules each side) places
// its line by the centroid across the line of the squared gradient's component along the line's
// normal, iterated with the window centred on q (cv::cornerSubPix's condition, sum w g g^T
// (q - p) = 0, with each strip's gradient projected on its normal). The tag's side and the gap
// square's side are collinear, so a strip runs up to the next junction (3 modules along at
// tagSpacing 0.3) where cornerSubPix's square window must stop at the data bits (2 modules in)
// both ways; the projection keeps the edges across a strip (the gap square's far side) out of
// it. The cross is point-symmetric about q, as the junction's pattern is within it, so that a
// tone curve moves no junction. to_module: patch px offsets -> module offsets along the two
// sides. False if the window leaves the patch or holds no gradient.
bool CrossSubPix(const cv::Mat& patch, const Eigen::Matrix2d& to_module, double arm, double across,
                 Eigen::Vector2d* q) {
  if (!(arm > 0 && across > 0)) return false;
  const Eigen::Matrix2d to_px = to_module.inverse();
  const int R = CrossHalfWidth_px(to_module, arm, across);
  struct Sample {
    double dx, dy, u, v, wu, wv;  // wu: the strip along u (the line v = 0); wv: along v
  };
  std::vector<Sample> samples;
  auto ramp = [](double t) { return std::clamp(t / kCrossTaper_modules, 0.0, 1.0); };
  for (int j = -R; j <= R; ++j) {
    for (int i = -R; i <= R; ++i) {
      const Eigen::Vector2d m = to_module * Eigen::Vector2d(i, j);
      const double wu = ramp(arm - std::abs(m.x())) * ramp(across - std::abs(m.y()));
      const double wv = ramp(across - std::abs(m.x())) * ramp(arm - std::abs(m.y()));
      if (wu > 0 || wv > 0) samples.push_back({double(i), double(j), m.x(), m.y(), wu, wv});
    }
  }
  cv::Mat gx(patch.size(), CV_32F, cv::Scalar(0)), gy(patch.size(), CV_32F, cv::Scalar(0));
  for (int y = 1; y + 1 < patch.rows; ++y) {
    const float* row = patch.ptr<float>(y);
    const float* up = patch.ptr<float>(y - 1);
    const float* down = patch.ptr<float>(y + 1);
    float* ox = gx.ptr<float>(y);
    float* oy = gy.ptr<float>(y);
    for (int x = 1; x + 1 < patch.cols; ++x) {
      ox[x] = 0.5f * (row[x + 1] - row[x - 1]);
      oy[x] = 0.5f * (down[x] - up[x]);
    }
  }
  const Eigen::Matrix2d to_module_gradient = to_px.transpose();  // d/d px -> d/d module
  Eigen::Vector2d p = *q;
  // The noise's gradient pulls each step towards the window's centre: more, smaller steps than
  // cornerSubPix takes.
  for (int iteration = 0; iteration < 100; ++iteration) {
    if (!(p.x() - R >= 1 && p.y() - R >= 1 && p.x() + R + 2 < patch.cols && p.y() + R + 2 < patch.rows)) {
      return false;
    }
    double su = 0, sv = 0, su_u = 0, sv_v = 0;
    for (const Sample& s : samples) {
      const double x = p.x() + s.dx, y = p.y() + s.dy;
      const Eigen::Vector2d g = to_module_gradient * Eigen::Vector2d(Bilinear(gx, x, y), Bilinear(gy, x, y));
      const double gu2 = s.wv * g.x() * g.x(), gv2 = s.wu * g.y() * g.y();
      su += gu2, su_u += gu2 * s.u;
      sv += gv2, sv_v += gv2 * s.v;
    }
    if (!(su > 0 && sv > 0)) return false;
    const Eigen::Vector2d step = to_px * Eigen::Vector2d(su_u / su, sv_v / sv);
    p += step;
    if (!p.allFinite()) return false;
    if (step.norm() < 1e-5) break;
  }
  *q = p;
  return true;
}

}  // namespace tomofluid::calib::internal
