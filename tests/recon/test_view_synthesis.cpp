// 2-D optical flow (known shifts, pyramid, anisotropic weights) and novel-view synthesis on
// rendered orthographic projections (eq. 4-6 against cross-dissolve, the mirror identity,
// the confidence weight, masks).
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "tomofluid/recon/metrics.hpp"
#include "tomofluid/recon/optical_flow.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"
#include "tomofluid/recon/view_synthesis.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;  // the ground truth: phantoms, rigs, simulator
namespace {

constexpr double kDeg = M_PI / 180.0;

// A smooth random image: a sum of Gaussian blobs (sigma 3-7 px by default), evaluated analytically at
// (x - shift_x(x, y), y - shift_y(x, y)), so a shifted copy has no interpolation error.
struct BlobImage {
  struct B {
    double x, y, sigma, amplitude;
  };
  std::vector<B> blobs;
  BlobImage(int width, int height, int count, unsigned seed, double min_sigma_px = 3.0,
            double max_sigma_px = 7.0) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> ux(0.0, width - 1.0), uy(0.0, height - 1.0),
        us(min_sigma_px, max_sigma_px), ua(0.3, 1.0);
    for (int i = 0; i < count; ++i) blobs.push_back({ux(rng), uy(rng), us(rng), ua(rng)});
  }
  double Value(double x, double y) const {
    double v = 0.0;
    for (const B& b : blobs)
      v += b.amplitude * std::exp(-((x - b.x) * (x - b.x) + (y - b.y) * (y - b.y)) /
                                  (2.0 * b.sigma * b.sigma));
    return v;
  }
  // image(p) = Value(p - d(p)): content displaced by d.
  template <typename Displacement>
  cv::Mat Render(int width, int height, Displacement d) const {
    cv::Mat out(height, width, CV_32F);
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        const cv::Vec2d dd = d(x, y);
        out.at<float>(y, x) = float(Value(x - dd[0], y - dd[1]));
      }
    return out;
  }
};

cv::Mat ConstantFlow(cv::Size size, double u, double v) {
  return cv::Mat(size, CV_32FC2, cv::Scalar(u, v));
}

// Pixels at least margin from the border: content near the border leaves the image.
cv::Mat InteriorMask(cv::Size size, int margin) {
  cv::Mat mask = cv::Mat::zeros(size, CV_8U);
  mask(cv::Rect(margin, margin, size.width - 2 * margin, size.height - 2 * margin)).setTo(255);
  return mask;
}

TEST(OpticalFlow, RecoversSubpixelShift) {
  const int w = 96, h = 80;
  const BlobImage scene(w, h, 40, 7);
  const cv::Vec2d shift(2.3, -1.2);
  const cv::Mat i0 = scene.Render(w, h, [](int, int) { return cv::Vec2d(0, 0); });
  const cv::Mat i1 = scene.Render(w, h, [&](int, int) { return shift; });
  const cv::Mat flow = ComputeOpticalFlow(i0, i1);
  // Noise-free, smooth images: the warped linearisation converges to the true shift; the error
  // left is the Charbonnier/smoothness bias near the border and the linear interpolation of the
  // warp (measured 0.036 px). 0.05 px is a typical sub-pixel flow accuracy target.
  constexpr double kMaxEndpointErrorPx = 0.05;
  const double epe = FlowEndpointError(flow, ConstantFlow(flow.size(), shift[0], shift[1]),
                                       InteriorMask(flow.size(), 6));
  std::printf("sub-pixel shift: EPE %.4f px\n", epe);
  EXPECT_LT(epe, kMaxEndpointErrorPx);
}

TEST(OpticalFlow, PyramidRecoversLargeShift) {
  const int w = 128, h = 96;
  const BlobImage scene(w, h, 80, 11, 2.0, 3.0);  // blobs much smaller than the shift
  const cv::Vec2d shift(12.0, 3.0);
  const cv::Mat i0 = scene.Render(w, h, [](int, int) { return cv::Vec2d(0, 0); });
  const cv::Mat i1 = scene.Render(w, h, [&](int, int) { return shift; });
  const cv::Mat truth = ConstantFlow(i0.size(), shift[0], shift[1]);
  const cv::Mat mask = InteriorMask(i0.size(), 16);  // 12 px of content leave the left border
  const double epe_pyramid = FlowEndpointError(ComputeOpticalFlow(i0, i1), truth, mask);
  OpticalFlowOptions single;
  single.pyramid_levels = 1;
  const double epe_single = FlowEndpointError(ComputeOpticalFlow(i0, i1, single), truth, mask);
  std::printf("12 px shift: EPE %.4f px with the pyramid, %.4f px with one level\n", epe_pyramid,
              epe_single);
  // 12 px is 4-6 blob sigmas: one level cannot linearise that far (measured 12.8 px off, 0.0006 px with the pyramid),
  // while the coarsest of the four levels sees a 1.5 px shift.
  constexpr double kMaxEndpointErrorPx = 0.1;
  constexpr double kSingleLevelMinErrorPx = 2.0;
  EXPECT_LT(epe_pyramid, kMaxEndpointErrorPx);
  EXPECT_GT(epe_single, kSingleLevelMinErrorPx);
}

// Mean |d/dx u| and |d/dy u| of the horizontal flow component over the interior.
void MeanDerivatives(const cv::Mat& flow, int margin, double* dx, double* dy) {
  double sx = 0.0, sy = 0.0;
  long n = 0;
  for (int y = margin; y + 1 < flow.rows - margin; ++y)
    for (int x = margin; x + 1 < flow.cols - margin; ++x) {
      const float u = flow.at<cv::Vec2f>(y, x)[0];
      sx += std::abs(flow.at<cv::Vec2f>(y, x + 1)[0] - u);
      sy += std::abs(flow.at<cv::Vec2f>(y + 1, x)[0] - u);
      ++n;
    }
  *dx = sx / n;
  *dy = sy / n;
}

TEST(OpticalFlow, AnisotropicWeightsSmoothTheirDirection) {
  // A horizontal displacement that varies as much along x as along y (amplitude 1.5 px over a
  // period of the image size): the heavier weight must flatten the flow along its own direction.
  const int w = 96, h = 96;
  const BlobImage scene(w, h, 60, 3);
  const auto d = [&](int x, int y) {
    return cv::Vec2d(2.0 + 1.5 * std::sin(2 * M_PI * x / w) + 1.5 * std::sin(2 * M_PI * y / h), 0);
  };
  const cv::Mat i0 = scene.Render(w, h, [](int, int) { return cv::Vec2d(0, 0); });
  const cv::Mat i1 = scene.Render(w, h, d);
  OpticalFlowOptions horizontal;  // the paper's: x 10, y 1
  OpticalFlowOptions vertical = horizontal;
  std::swap(vertical.weight_x, vertical.weight_y);
  // Stronger overall smoothing so that the prior, not the data, decides the difference.
  horizontal.alpha = vertical.alpha = 0.2;
  double hx, hy, vx, vy;
  MeanDerivatives(ComputeOpticalFlow(i0, i1, horizontal), 8, &hx, &hy);
  MeanDerivatives(ComputeOpticalFlow(i0, i1, vertical), 8, &vx, &vy);
  std::printf("mean |du/dx|, |du/dy|: x-weighted %.4f %.4f, y-weighted %.4f %.4f\n", hx, hy, vx,
              vy);
  EXPECT_LT(hx, vx);  // weight_x = 10 flattens the flow along rows...
  EXPECT_GT(hy, vy);  // ...and leaves it freer along columns, and the other way round.
  EXPECT_LT(hx / hy, vx / vy);
}

TEST(OpticalFlow, ZeroImagesAndBadInput) {
  const cv::Mat zero = cv::Mat::zeros(20, 30, CV_32F);
  const cv::Mat flow = ComputeOpticalFlow(zero, zero);
  EXPECT_EQ(cv::countNonZero(flow.reshape(1)), 0);
  OpticalFlowOptions bad;
  bad.pyramid_scale = 1.5;
  EXPECT_NE(bad.Check().find("pyramid_scale"), std::string::npos);
  EXPECT_THROW(ComputeOpticalFlow(zero, zero, bad), std::invalid_argument);
  EXPECT_THROW(ComputeOpticalFlow(zero, cv::Mat::zeros(21, 30, CV_32F)), std::invalid_argument);
  cv::Mat nan = zero.clone();
  nan.at<float>(3, 4) = std::nanf("");
  EXPECT_THROW(ComputeOpticalFlow(nan, zero), std::invalid_argument);
}

// A small smoke-like volume: off-axis Gaussian blobs of different sizes, rendered on an
// orthographic ring with the fine projector (step 0.25 voxel, 3x3 rays per pixel).
// A small smoke-like phantom: a wavy rising column of overlapping Gaussian puffs that leans and
// swirls about the axis and widens upwards (as a plume does), on a 40^3 grid.
std::vector<Blob> PlumeBlobs(const Grid& grid, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double h = grid.voxel_size_m;
  const double phase = 2.0 * M_PI * unit(rng);
  std::vector<Blob> blobs;
  for (int i = 0; i < 14; ++i) {
    const double t = i / 13.0;  // bottom to top
    const double r = h * (2.0 + 7.0 * t);
    const double a = phase + 3.0 * t + 0.4 * unit(rng);
    blobs.push_back({0.6 + 0.6 * unit(rng),
                     Eigen::Vector3d(r * std::cos(a), h * (-15.0 + 30.0 * t), r * std::sin(a)),
                     h * (2.5 + 2.0 * t + unit(rng))});
  }
  return blobs;
}

struct RenderedScene {
  Grid grid;
  Volume volume;
  explicit RenderedScene(unsigned seed = 5, bool plume = true) {
    grid.nx = grid.ny = grid.nz = 40;
    grid.voxel_size_m = 2.5e-3;
    grid.origin_m = -0.5 * grid.voxel_size_m * Eigen::Vector3d(40, 40, 40);
    volume = BlobPhantom(grid, plume ? PlumeBlobs(grid, seed) : RandomBlobs(grid, 8, seed));
  }
  std::vector<cv::Mat> Render(const std::vector<double>& angles_deg) const {
    const auto cameras = OrthographicRing(grid, angles_deg, 1.0, /*covers_diagonal=*/true);
    const Projector projector(grid, cameras, ProjectorOptions{0.25, 3});
    std::vector<cv::Mat> images;
    for (int v = 0; v < projector.num_views(); ++v) images.push_back(projector.Forward(volume, v));
    return images;
  }
};

double MaxOf(const cv::Mat& image) {
  double lo, hi;
  cv::minMaxLoc(image, &lo, &hi);
  return hi;
}

TEST(ViewSynth, MirrorIdentityOfTheProjector) {
  const RenderedScene scene;
  const std::vector<cv::Mat> views = scene.Render({0.0, 180.0, 30.0, 210.0});
  // The 180-degree rays are the 0-degree rays traversed backwards, sampled at the same points
  // (midpoints of equal steps of the clipped segment): only the summation order differs.
  // The rays are clipped to the box from opposite ends, so the sample positions differ by float
  // rounding (~1e-7 of the box) as well as the summation order; measured 2.4e-5 of the maximum.
  constexpr double kRelativeTolerance = 1e-4;
  for (int pair = 0; pair < 2; ++pair) {
    const cv::Mat& a = views[2 * pair];
    const cv::Mat& b = views[2 * pair + 1];
    double max_diff;
    cv::minMaxLoc(cv::abs(MirrorView(a) - b), nullptr, &max_diff);
    EXPECT_LE(max_diff, kRelativeTolerance * MaxOf(a)) << "pair " << pair;
  }
}

TEST(ViewSynth, FlowWarpingBeatsCrossDissolveAt22_5) {
  const RenderedScene scene;
  const std::vector<cv::Mat> views = scene.Render({0.0, 22.5, 45.0});
  const cv::Mat& truth = views[1];
  const double range = MaxOf(truth);
  const ViewTriple triple{0.0, 45.0 * kDeg, 22.5 * kDeg};
  const double psnr_flow = PsnrImage(SynthesizeView(views[0], views[2], triple).image, truth, range);
  const double psnr_dissolve = PsnrImage(CrossDissolve(views[0], views[2], 0.5), truth, range);
  ViewSynthesisOptions literal;  // the paper's eq. 4-5 as written
  literal.trajectory = ViewTrajectory::kLinear;
  literal.flow_inversion_iterations = 1;
  const double psnr_literal =
      PsnrImage(SynthesizeView(views[0], views[2], triple, literal).image, truth, range);
  std::printf("22.5 deg from 0/45: PSNR flow %.2f dB (literal eq. 4-5: %.2f), cross-dissolve %.2f dB\n",
              psnr_flow, psnr_literal, psnr_dissolve);
  // Measured on this scene: +1.95 dB (literal +1.93 dB) with the default alpha 0.05; half of it.
  constexpr double kMinGainDb = 1.0;
  EXPECT_GT(psnr_flow, psnr_dissolve + kMinGainDb);
  EXPECT_GT(psnr_literal, psnr_dissolve + kMinGainDb);
}

TEST(ViewSynth, NovelViewsOfThreeViewRigIncludingMirror) {
  const RenderedScene scene(9);
  const std::vector<double> captured_deg = {0.0, 45.0, 90.0};
  const std::vector<double> target_deg = {0.0, 22.5, 67.5, 135.0};
  const std::vector<cv::Mat> captured_images = scene.Render(captured_deg);
  const std::vector<cv::Mat> truth = scene.Render(target_deg);
  std::vector<CapturedView> captured;
  for (int c = 0; c < 3; ++c) captured.push_back({captured_deg[c] * kDeg, captured_images[c], {}});
  std::vector<double> targets;
  for (double t : target_deg) targets.push_back(t * kDeg);
  const ViewSynthesisOptions options;
  const std::vector<NovelView> novel = SynthesizeNovelViews(captured, targets, options);
  ASSERT_EQ(novel.size(), targets.size());

  // 0 degrees is captured: returned as is, confidence 1.
  EXPECT_TRUE(novel[0].captured);
  EXPECT_EQ(novel[0].confidence, 1.0);
  EXPECT_EQ(cv::countNonZero(novel[0].image != captured_images[0]), 0);
  // 135 degrees lies between 90 and 180 = mirrored 0: s = 0.5.
  EXPECT_FALSE(novel[3].captured);
  EXPECT_EQ(novel[3].view_i, 2);
  EXPECT_EQ(novel[3].view_k, 0);
  EXPECT_FALSE(novel[3].mirrored_i);
  EXPECT_TRUE(novel[3].mirrored_k);
  EXPECT_NEAR(novel[3].s, 0.5, 1e-12);

  VisualHullOptions hull;
  // Measured gains: +3.6 dB at 22.5, +0.7 dB at 67.5, +5.3 dB at 135 (the 90-degree gap to the
  // mirrored 0, where cross-dissolve doubles the image); the smallest, halved, bounds all.
  constexpr double kMinGainDb = 0.3;
  constexpr double kMinMaskIoU = 0.8;  // masks blur at the edges and the threshold is relative
  for (int t = 1; t < 4; ++t) {
    const NovelView& v = novel[t];
    const double range = MaxOf(truth[t]);
    const cv::Mat fi = v.mirrored_i ? MirrorView(captured_images[v.view_i]) : captured_images[v.view_i];
    const cv::Mat fk = v.mirrored_k ? MirrorView(captured_images[v.view_k]) : captured_images[v.view_k];
    const double psnr_flow = PsnrImage(v.image, truth[t], range);
    const double psnr_dissolve = PsnrImage(CrossDissolve(fi, fk, v.s), truth[t], range);
    const cv::Mat true_mask = Silhouette(truth[t], hull);
    const double iou = double(cv::countNonZero(true_mask & v.silhouette)) /
                       double(std::max(1, cv::countNonZero(true_mask | v.silhouette)));
    std::printf("%.1f deg: PSNR flow %.2f dB, dissolve %.2f dB, mask IoU %.3f, omega %.3f\n",
                target_deg[t], psnr_flow, psnr_dissolve, iou, v.confidence);
    EXPECT_GT(psnr_flow, psnr_dissolve + kMinGainDb) << target_deg[t];
    EXPECT_GT(iou, kMinMaskIoU) << target_deg[t];
    EXPECT_GT(v.confidence, 0.0);
    EXPECT_LT(v.confidence, 1.0);
  }
}

// One compact Gaussian puff 12 voxels off the axis: its projection only translates, the flow is
// its true motion, and the sinusoidal path puts it where the rotation does.
TEST(ViewSynth, SinusoidalPathExactForOneCompactBlob) {
  RenderedScene scene;
  scene.volume = BlobPhantom(scene.grid, {{1.0, Eigen::Vector3d(0.03, 0.0, 0.0), 0.006}});
  const std::vector<cv::Mat> views = scene.Render({0.0, 22.5, 45.0});
  const double range = MaxOf(views[1]);
  const ViewTriple triple{0.0, 45.0 * kDeg, 22.5 * kDeg};
  ViewSynthesisOptions sinusoidal;
  sinusoidal.trajectory = ViewTrajectory::kSinusoidal;
  const cv::Mat flow = ComputeOpticalFlow(views[0], views[2]);
  const double psnr_sin =
      PsnrImage(InterpolateView(views[0], views[2], flow, triple, sinusoidal).image, views[1], range);
  const double psnr_lin =
      PsnrImage(InterpolateView(views[0], views[2], flow, triple, {}).image, views[1], range);
  std::printf("one blob: PSNR sinusoidal %.2f dB, linear %.2f dB\n", psnr_sin, psnr_lin);
  // The linear path misplaces the puff by 12 (cos 22.5 - (1 + cos 45) / 2) = 0.84 px; measured
  // +10 dB for the exact path.
  constexpr double kMinGainDb = 5.0;
  EXPECT_GT(psnr_sin, psnr_lin + kMinGainDb);
}

TEST(ViewSynth, ConfidenceFallsWithDistanceToCapturedViews) {
  const std::vector<double> captured = {0.0, 45.0 * kDeg, 90.0 * kDeg};
  const double sigma = ViewSynthesisOptions().confidence_sigma_rad;
  for (double c : {0.0, 45.0, 90.0, 180.0, 225.0})  // captured and mirrored
    EXPECT_EQ(ConfidenceWeight(DistanceToCaptured(c * kDeg, captured), sigma), 1.0) << c;
  // Strictly decreasing from 0 up to the middle of the 0-45 gap, and inside (0, 1).
  double previous = 1.0;
  for (double a = 1.0; a <= 22.5; a += 1.0) {
    const double omega = ConfidenceWeight(DistanceToCaptured(a * kDeg, captured), sigma);
    EXPECT_LT(omega, previous) << a;
    EXPECT_GT(omega, 0.0) << a;
    previous = omega;
  }
  // Symmetric about the gap's middle; the mirror makes 135 (45 from 90 and from 180) the
  // farthest point of the (90, 180) gap.
  EXPECT_NEAR(DistanceToCaptured(30.0 * kDeg, captured), 15.0 * kDeg, 1e-12);
  EXPECT_NEAR(DistanceToCaptured(135.0 * kDeg, captured), 45.0 * kDeg, 1e-12);
  EXPECT_NEAR(DistanceToCaptured(135.0 * kDeg, captured, false), 45.0 * kDeg, 1e-12);
  EXPECT_NEAR(DistanceToCaptured(170.0 * kDeg, captured), 10.0 * kDeg, 1e-12);
  EXPECT_NEAR(DistanceToCaptured(170.0 * kDeg, captured, false), 80.0 * kDeg, 1e-12);
  EXPECT_NEAR(ConfidenceWeight(sigma, sigma), std::exp(-1.0), 1e-15);
}

TEST(ViewSynth, EvenlySpacedAnglesAndBadInput) {
  const std::vector<double> a = EvenlySpacedAnglesRad(180);
  ASSERT_EQ(a.size(), 180u);
  EXPECT_EQ(a[0], 0.0);
  EXPECT_NEAR(a[25], 25.0 * kDeg, 1e-12);
  EXPECT_LT(a.back(), M_PI);
  const cv::Mat img = cv::Mat::ones(16, 16, CV_32F);
  EXPECT_THROW(SynthesizeNovelViews({}, {0.1}), std::invalid_argument);
  EXPECT_THROW(SynthesizeNovelViews({{0.0, img, {}}, {0.5, cv::Mat::ones(8, 16, CV_32F), {}}}, {0.1}),
               std::invalid_argument);
  ViewSynthesisOptions bad;
  bad.mask_threshold = 1.0;
  EXPECT_NE(bad.Check().find("mask_threshold"), std::string::npos);
  EXPECT_THROW(CrossDissolve(img, img, 1.5), std::invalid_argument);
}

}  // namespace
}  // namespace tomofluid::recon
