// Dense 2-D optical flow between two projection images, with separate smoothness weights for the
// horizontal and vertical derivatives of the flow (the paper's novel-view regularizer, section
// 3.1.3: "multi-scale", "different weight settings for the horizontal and vertical directions").
//
// Convention. The flow w = (u, v), in pixels, maps image0 onto image1:
//     image1(x + u(x, y), y + v(x, y)) ~= image0(x, y),
// x to the right (columns), y down (rows), pixel centres at integers (docs/conventions.md).
// It is stored as one CV_32FC2 image of image0's size, channel 0 = u, channel 1 = v.
//
// Energy (warped Horn-Schunck with a robust data term, Brox et al. 2004 without the gradient
// constancy term), minimised coarse to fine on an image pyramid:
//     E(w) = sum_p psi((I1(p + w(p)) - I0(p))^2)
//          + alpha * sum_p sum_{c in u, v} [ weight_x * (d/dx c)^2 + weight_y * (d/dy c)^2 ]
// where I0, I1 are the inputs divided by their common maximum (so alpha does not depend on the
// images' units), psi(s^2) = sqrt(s^2 + eps^2) is the Charbonnier penalty (a differentiable L1),
// and d/dx, d/dy are forward differences between neighbouring pixels (px / px, Neumann at the
// border). So weight_x multiplies the squared *horizontal* derivative of both flow components (how
// fast the flow changes along a row), weight_y the squared *vertical* derivative (along a column).
// The paper's setting is horizontal 10, vertical 1: on a rig that turns about the vertical axis,
// image content moves horizontally, and the displacement of a row changes smoothly along the row
// but may change quickly from one row (one height of the plume) to the next.
//
// Solver. For each pyramid level (coarsest first), `warps` times: warp image1 by the current flow
// (bilinear, cv::remap), linearise the data term about it, and solve for the increment with
// `irls_iterations` lagged-diffusivity (IRLS) updates of the Charbonnier weight, each followed by
// `sor_iterations` red-black SOR sweeps of the 2x2 per-pixel Euler-Lagrange system. Pixels whose
// warped position leaves image1 get no data term (the smoothness term fills them in). Red-black
// ordering makes the sweeps parallel over rows (OpenMP) and deterministic for any thread count.
//
// Cost: about (warps * irls_iterations * sor_iterations) * 4/3 pixel updates per finest-level
// pixel; ~100 ms for a 142 x 150 image with the defaults on a shared 2-core machine (measured by
// tools/bench/bench_view_interpolation; below 2^16 pixels the solver runs serially).
//
// Thread safety: pure functions. No exception leaves an OpenMP region.
#pragma once

#include <string>

#include <opencv2/core.hpp>

namespace tomofluid::recon {

struct OpticalFlowOptions {
  // Most pyramid levels including the finest (the paper: 8). Fewer are used when a level would
  // be smaller than min_level_size_px.
  int pyramid_levels = 8;
  // Size ratio between consecutive levels, in (0, 1). 0.5 halves each side per level.
  double pyramid_scale = 0.5;
  // No level is built whose width or height is below this many pixels: the flow of a tiny level
  // is dominated by its border.
  int min_level_size_px = 8;
  // Overall smoothness strength (on images scaled to a unit maximum). Larger: smoother flow.
  // Tuned on rendered plume-like projections (tests/recon/test_view_synthesis.cpp, alpha in
  // 0.005..0.2: 0.05 was best or within 0.7 dB of best on 5 scenes and on the simulated plume).
  double alpha = 0.05;
  // Relative weight of the squared horizontal (x) derivative of the flow (paper: 10).
  double weight_x = 10.0;
  // Relative weight of the squared vertical (y) derivative of the flow (paper: 1).
  double weight_y = 1.0;
  // Charbonnier epsilon, in units of the images' common maximum: residuals well below it are
  // penalised quadratically, those above like L1 (robust to occlusion and to the non-rigid
  // changes of a projection under rotation).
  double charbonnier_epsilon = 1e-3;
  // Gaussian pre-smoothing of every level before differentiation, pixels (0: none). Mild
  // smoothing makes the linearisation valid over a wider range.
  double presmooth_sigma_px = 0.7;
  // Re-linearisations (warps) per level.
  int warps = 5;
  // Lagged-diffusivity updates of the robust weight per warp.
  int irls_iterations = 3;
  // Red-black SOR sweeps per update.
  int sor_iterations = 15;
  // SOR relaxation factor in (0, 2).
  double sor_omega = 1.8;
  // Empty if valid, else the first violated constraint, e.g.
  // "OpticalFlowOptions::pyramid_scale = 1.5, expected in (0, 1)".
  std::string Check() const;
};

// Flow from image0 to image1 (see the convention above). Both single-channel CV_32F (any finite
// values, e.g. optical depths) of the same size, at least 2 x 2. Returns CV_32FC2 of that size;
// all zeros if both images are constant zero. Throws std::invalid_argument on bad options,
// types or sizes, or non-finite pixels.
cv::Mat ComputeOpticalFlow(const cv::Mat& image0, const cv::Mat& image1,
                           const OpticalFlowOptions& options = {});

// Backward warp: out(p) = image(p + displacement(p)), bilinear, border replicated. image is
// single-channel CV_32F; displacement CV_32FC2 of the output size (channel 0 = x, 1 = y).
cv::Mat WarpBackward(const cv::Mat& image, const cv::Mat& displacement);

// Mean endpoint error |w - w_truth| in pixels over the pixels where mask != 0 (all pixels if mask
// is empty; mask CV_8U of the flow's size). NaN if no pixel is selected.
double FlowEndpointError(const cv::Mat& flow, const cv::Mat& flow_truth,
                         const cv::Mat& mask = cv::Mat());

}  // namespace tomofluid::recon
