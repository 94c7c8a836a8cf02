#include "tomofluid/recon/optical_flow.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

namespace tomofluid::recon {

namespace {

// Below this many pixels a sweep is tens of microseconds and an OpenMP fork/join per sweep costs
// more than it saves on shared cores; run serially (red-black keeps results identical anyway).
constexpr int kParallelMinPixels = 1 << 16;

// Bilinear sample of a single-channel CV_32F image at (x, y), coordinates clamped to the image
// (border replicated). Written out rather than cv::remap, whose bilinear path quantises the
// fractional position to 1/32 px.
inline float SampleBilinear(const cv::Mat& image, float x, float y) {
  const int w = image.cols, h = image.rows;
  x = std::min(std::max(x, 0.0f), float(w - 1));
  y = std::min(std::max(y, 0.0f), float(h - 1));
  const int x0 = std::min(int(x), std::max(w - 2, 0));
  const int y0 = std::min(int(y), std::max(h - 2, 0));
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const float fx = x - float(x0), fy = y - float(y0);
  const float* r0 = image.ptr<float>(y0);
  const float* r1 = image.ptr<float>(y1);
  const float top = r0[x0] + fx * (r0[x1] - r0[x0]);
  const float bottom = r1[x0] + fx * (r1[x1] - r1[x0]);
  return top + fy * (bottom - top);
}

void CheckImage(const cv::Mat& image, const char* name) {
  if (image.empty() || image.type() != CV_32FC1)
    throw std::invalid_argument(
        fmt::format("ComputeOpticalFlow: {} must be a non-empty single-channel CV_32F image", name));
  if (!cv::checkRange(image))
    throw std::invalid_argument(fmt::format("ComputeOpticalFlow: {} has a non-finite pixel", name));
}

cv::Mat Smooth(const cv::Mat& image, double sigma) {
  if (sigma <= 0.0) return image.clone();
  cv::Mat out;
  cv::GaussianBlur(image, out, cv::Size(0, 0), sigma, sigma, cv::BORDER_REPLICATE);
  return out;
}

// Central differences (forward/backward at the border), per pixel.
void Gradients(const cv::Mat& image, cv::Mat* gx, cv::Mat* gy) {
  const int w = image.cols, h = image.rows;
  *gx = cv::Mat::zeros(h, w, CV_32F);
  *gy = cv::Mat::zeros(h, w, CV_32F);
  for (int y = 0; y < h; ++y) {
    const float* r = image.ptr<float>(y);
    const float* up = image.ptr<float>(std::max(y - 1, 0));
    const float* down = image.ptr<float>(std::min(y + 1, h - 1));
    const float dy_span = float(std::min(y + 1, h - 1) - std::max(y - 1, 0));
    float* ox = gx->ptr<float>(y);
    float* oy = gy->ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      const int xl = std::max(x - 1, 0), xr = std::min(x + 1, w - 1);
      ox[x] = xr > xl ? (r[xr] - r[xl]) / float(xr - xl) : 0.0f;
      oy[x] = dy_span > 0.0f ? (down[x] - up[x]) / dy_span : 0.0f;
    }
  }
}

// Solves one pyramid level in place: flow (CV_32FC2) is the initial guess and the result.
void SolveLevel(const cv::Mat& i0, const cv::Mat& i1, const OpticalFlowOptions& o, cv::Mat* flow) {
  const int w = i0.cols, h = i0.rows;
  const bool parallel = w * h >= kParallelMinPixels;
  cv::Mat i0x, i0y, i1x, i1y;
  Gradients(i0, &i0x, &i0y);
  Gradients(i1, &i1x, &i1y);
  cv::Mat ix(h, w, CV_32F), iy(h, w, CV_32F), it(h, w, CV_32F), valid(h, w, CV_8U);
  cv::Mat du(h, w, CV_32F), dv(h, w, CV_32F), robust(h, w, CV_32F);
  const float ax = float(o.alpha * o.weight_x), ay = float(o.alpha * o.weight_y);
  const float eps2 = float(o.charbonnier_epsilon * o.charbonnier_epsilon);
  const float omega = float(o.sor_omega);

  for (int warp = 0; warp < o.warps; ++warp) {
    // Linearise I1(p + w + dw) - I0(p) ~= it + ix du + iy dv about the current flow.
#pragma omp parallel for schedule(static) if (parallel)
    for (int y = 0; y < h; ++y) {
      const cv::Vec2f* f = flow->ptr<cv::Vec2f>(y);
      for (int x = 0; x < w; ++x) {
        const float px = float(x) + f[x][0], py = float(y) + f[x][1];
        const bool inside = px >= 0.0f && px <= float(w - 1) && py >= 0.0f && py <= float(h - 1);
        valid.at<uint8_t>(y, x) = inside ? 1 : 0;
        // Average of both images' gradients (Sun, Roth & Black 2010): a better estimate of the
        // gradient at the linearisation point than either alone.
        ix.at<float>(y, x) = 0.5f * (SampleBilinear(i1x, px, py) + i0x.at<float>(y, x));
        iy.at<float>(y, x) = 0.5f * (SampleBilinear(i1y, px, py) + i0y.at<float>(y, x));
        it.at<float>(y, x) = SampleBilinear(i1, px, py) - i0.at<float>(y, x);
      }
    }
    du.setTo(0.0f);
    dv.setTo(0.0f);
    for (int irls = 0; irls < o.irls_iterations; ++irls) {
      // Lagged diffusivity: psi'(r^2) = 1 / (2 sqrt(r^2 + eps^2)) at the current increment.
#pragma omp parallel for schedule(static) if (parallel)
      for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
          const float r = it.at<float>(y, x) + ix.at<float>(y, x) * du.at<float>(y, x) +
                          iy.at<float>(y, x) * dv.at<float>(y, x);
          robust.at<float>(y, x) =
              valid.at<uint8_t>(y, x) ? 0.5f / std::sqrt(r * r + eps2) : 0.0f;
        }
      }
      for (int sweep = 0; sweep < o.sor_iterations; ++sweep) {
        for (int colour = 0; colour < 2; ++colour) {
#pragma omp parallel for schedule(static) if (parallel)
          for (int y = 0; y < h; ++y) {
            const cv::Vec2f* f = flow->ptr<cv::Vec2f>(y);
            const cv::Vec2f* f_up = y > 0 ? flow->ptr<cv::Vec2f>(y - 1) : nullptr;
            const cv::Vec2f* f_down = y + 1 < h ? flow->ptr<cv::Vec2f>(y + 1) : nullptr;
            float* du_r = du.ptr<float>(y);
            float* dv_r = dv.ptr<float>(y);
            const float* du_up = y > 0 ? du.ptr<float>(y - 1) : nullptr;
            const float* dv_up = y > 0 ? dv.ptr<float>(y - 1) : nullptr;
            const float* du_down = y + 1 < h ? du.ptr<float>(y + 1) : nullptr;
            const float* dv_down = y + 1 < h ? dv.ptr<float>(y + 1) : nullptr;
            const float* d_r = robust.ptr<float>(y);
            const float* ix_r = ix.ptr<float>(y);
            const float* iy_r = iy.ptr<float>(y);
            const float* it_r = it.ptr<float>(y);
            for (int x = (y + colour) & 1; x < w; x += 2) {
              // Neighbour sums of (w + dw) with their weights; a missing neighbour (image border)
              // drops its term (Neumann boundary).
              float a = 0.0f, su = 0.0f, sv = 0.0f;
              if (x > 0) {
                a += ax;
                su += ax * (f[x - 1][0] + du_r[x - 1]);
                sv += ax * (f[x - 1][1] + dv_r[x - 1]);
              }
              if (x + 1 < w) {
                a += ax;
                su += ax * (f[x + 1][0] + du_r[x + 1]);
                sv += ax * (f[x + 1][1] + dv_r[x + 1]);
              }
              if (f_up) {
                a += ay;
                su += ay * (f_up[x][0] + du_up[x]);
                sv += ay * (f_up[x][1] + dv_up[x]);
              }
              if (f_down) {
                a += ay;
                su += ay * (f_down[x][0] + du_down[x]);
                sv += ay * (f_down[x][1] + dv_down[x]);
              }
              // Euler-Lagrange at this pixel, 2x2 in (du, dv):
              //   (d ix^2 + a) du + d ix iy dv = su - a u - d ix it
              //   d ix iy du + (d iy^2 + a) dv = sv - a v - d iy it
              const float d = d_r[x], gx = ix_r[x], gy = iy_r[x];
              const float m11 = d * gx * gx + a, m22 = d * gy * gy + a, m12 = d * gx * gy;
              const float b1 = su - a * f[x][0] - d * gx * it_r[x];
              const float b2 = sv - a * f[x][1] - d * gy * it_r[x];
              const float det = m11 * m22 - m12 * m12;
              if (!(det > 0.0f)) continue;  // a == 0 and no data: nothing constrains the pixel
              const float du_new = (m22 * b1 - m12 * b2) / det;
              const float dv_new = (m11 * b2 - m12 * b1) / det;
              du_r[x] += omega * (du_new - du_r[x]);
              dv_r[x] += omega * (dv_new - dv_r[x]);
            }
          }
        }
      }
    }
#pragma omp parallel for schedule(static) if (parallel)
    for (int y = 0; y < h; ++y) {
      cv::Vec2f* f = flow->ptr<cv::Vec2f>(y);
      for (int x = 0; x < w; ++x) {
        f[x][0] += du.at<float>(y, x);
        f[x][1] += dv.at<float>(y, x);
      }
    }
  }
}

}  // namespace

std::string OpticalFlowOptions::Check() const {
  const auto bad = [](const char* field, auto value, const char* expected) {
    return fmt::format("OpticalFlowOptions::{} = {}, expected {}", field, value, expected);
  };
  if (pyramid_levels < 1) return bad("pyramid_levels", pyramid_levels, ">= 1");
  if (!(pyramid_scale > 0.0 && pyramid_scale < 1.0))
    return bad("pyramid_scale", pyramid_scale, "in (0, 1)");
  if (min_level_size_px < 2) return bad("min_level_size_px", min_level_size_px, ">= 2");
  if (!(alpha > 0.0 && std::isfinite(alpha))) return bad("alpha", alpha, "finite and > 0");
  if (!(weight_x >= 0.0 && std::isfinite(weight_x)))
    return bad("weight_x", weight_x, "finite and >= 0");
  if (!(weight_y >= 0.0 && std::isfinite(weight_y)))
    return bad("weight_y", weight_y, "finite and >= 0");
  if (!(weight_x + weight_y > 0.0))
    return bad("weight_x + weight_y", weight_x + weight_y, "> 0 (some smoothness is needed)");
  if (!(charbonnier_epsilon > 0.0 && std::isfinite(charbonnier_epsilon)))
    return bad("charbonnier_epsilon", charbonnier_epsilon, "finite and > 0");
  if (!(presmooth_sigma_px >= 0.0 && presmooth_sigma_px <= 10.0))
    return bad("presmooth_sigma_px", presmooth_sigma_px, "in [0, 10]");
  if (warps < 1) return bad("warps", warps, ">= 1");
  if (irls_iterations < 1) return bad("irls_iterations", irls_iterations, ">= 1");
  if (sor_iterations < 1) return bad("sor_iterations", sor_iterations, ">= 1");
  if (!(sor_omega > 0.0 && sor_omega < 2.0)) return bad("sor_omega", sor_omega, "in (0, 2)");
  return "";
}

cv::Mat ComputeOpticalFlow(const cv::Mat& image0, const cv::Mat& image1,
                           const OpticalFlowOptions& options) {
  if (const std::string error = options.Check(); !error.empty())
    throw std::invalid_argument(error);
  CheckImage(image0, "image0");
  CheckImage(image1, "image1");
  if (image0.size() != image1.size())
    throw std::invalid_argument(fmt::format("ComputeOpticalFlow: image sizes differ ({}x{} vs {}x{})",
                                            image0.cols, image0.rows, image1.cols, image1.rows));
  if (image0.cols < 2 || image0.rows < 2)
    throw std::invalid_argument(fmt::format("ComputeOpticalFlow: image is {}x{}, expected >= 2x2",
                                            image0.cols, image0.rows));
  double min0, max0, min1, max1;
  cv::minMaxLoc(image0, &min0, &max0);
  cv::minMaxLoc(image1, &min1, &max1);
  const double scale = std::max({std::abs(min0), std::abs(max0), std::abs(min1), std::abs(max1)});
  cv::Mat flow = cv::Mat::zeros(image0.size(), CV_32FC2);
  if (scale == 0.0) return flow;

  // Pyramid, finest first. Each level is the previous one blurred (sigma from the scale, as in
  // Sanchez et al., IPOL 2013: 0.6 sqrt(1/eta^2 - 1)) and resampled.
  std::vector<cv::Mat> p0{image0 * (1.0 / scale)}, p1{image1 * (1.0 / scale)};
  const double blur = 0.6 * std::sqrt(1.0 / (options.pyramid_scale * options.pyramid_scale) - 1.0);
  for (int level = 1; level < options.pyramid_levels; ++level) {
    const cv::Size size(int(std::lround(image0.cols * std::pow(options.pyramid_scale, level))),
                        int(std::lround(image0.rows * std::pow(options.pyramid_scale, level))));
    if (size.width < options.min_level_size_px || size.height < options.min_level_size_px) break;
    cv::Mat a, b;
    cv::resize(Smooth(p0.back(), blur), a, size, 0, 0, cv::INTER_LINEAR);
    cv::resize(Smooth(p1.back(), blur), b, size, 0, 0, cv::INTER_LINEAR);
    p0.push_back(a);
    p1.push_back(b);
  }

  for (int level = int(p0.size()) - 1; level >= 0; --level) {
    const cv::Size size = p0[level].size();
    if (level == int(p0.size()) - 1) {
      flow = cv::Mat::zeros(size, CV_32FC2);
    } else {
      cv::Mat up;
      cv::resize(flow, up, size, 0, 0, cv::INTER_LINEAR);
      const float sx = float(size.width) / float(flow.cols);
      const float sy = float(size.height) / float(flow.rows);
      up.forEach<cv::Vec2f>([sx, sy](cv::Vec2f& v, const int*) {
        v[0] *= sx;
        v[1] *= sy;
      });
      flow = up;
    }
    SolveLevel(Smooth(p0[level], options.presmooth_sigma_px),
               Smooth(p1[level], options.presmooth_sigma_px), options, &flow);
  }
  return flow;
}

cv::Mat WarpBackward(const cv::Mat& image, const cv::Mat& displacement) {
  if (image.empty() || image.type() != CV_32FC1)
    throw std::invalid_argument("WarpBackward: image must be a non-empty CV_32F image");
  if (displacement.type() != CV_32FC2)
    throw std::invalid_argument("WarpBackward: displacement must be CV_32FC2");
  cv::Mat out(displacement.size(), CV_32F);
  const bool parallel = out.rows * out.cols >= kParallelMinPixels;
#pragma omp parallel for schedule(static) if (parallel)
  for (int y = 0; y < out.rows; ++y) {
    const cv::Vec2f* d = displacement.ptr<cv::Vec2f>(y);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < out.cols; ++x) o[x] = SampleBilinear(image, float(x) + d[x][0], float(y) + d[x][1]);
  }
  return out;
}

double FlowEndpointError(const cv::Mat& flow, const cv::Mat& flow_truth, const cv::Mat& mask) {
  if (flow.type() != CV_32FC2 || flow_truth.type() != CV_32FC2 || flow.size() != flow_truth.size())
    throw std::invalid_argument("FlowEndpointError: flows must be CV_32FC2 of the same size");
  if (!mask.empty() && (mask.type() != CV_8U || mask.size() != flow.size()))
    throw std::invalid_argument("FlowEndpointError: mask must be CV_8U of the flow's size");
  double sum = 0.0;
  long count = 0;
  for (int y = 0; y < flow.rows; ++y) {
    for (int x = 0; x < flow.cols; ++x) {
      if (!mask.empty() && mask.at<uint8_t>(y, x) == 0) continue;
      const cv::Vec2f e = flow.at<cv::Vec2f>(y, x) - flow_truth.at<cv::Vec2f>(y, x);
      sum += std::hypot(double(e[0]), double(e[1]));
      ++count;
    }
  }
  return count ? sum / double(count) : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace tomofluid::recon
