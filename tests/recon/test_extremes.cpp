// Numerical stability at the extremes: two views, tiny grids, saturated and dark intensity
// images, NaN-free outputs.
#include <cmath>

#include <gtest/gtest.h>

#include "test_helpers.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/recon/sart.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;  // the ground truth: phantoms, rigs, simulator
namespace {

Grid CentredGrid(int nx, int ny, int nz, double h) {
  Grid g;
  g.nx = nx, g.ny = ny, g.nz = nz;
  g.voxel_size_m = h;
  g.origin_m = -0.5 * h * Eigen::Vector3d(nx, ny, nz);
  return g;
}

bool AllFinite(const Volume& v) {
  for (float x : v.data)
    if (!std::isfinite(x)) return false;
  return true;
}

TEST(Extremes, TwoViewsReduceTheResidualAndStayFinite) {
  const Grid grid = CentredGrid(24, 32, 24, 1e-3);
  const Volume truth = BlobPhantom(grid, RandomBlobs(grid, 3, 21));
  const auto cameras = OrthographicRing(grid, {0, 90});
  const Projector projector(grid, cameras);
  std::vector<cv::Mat> images;
  for (int v = 0; v < 2; ++v) images.push_back(projector.Forward(truth, v));
  SolveReport report;
  const Volume estimate = SolveSart(projector, images, {}, nullptr, &report);
  EXPECT_TRUE(AllFinite(estimate));
  EXPECT_LT(report.residual.back(), 0.05 * report.residual.front());
}

// Micrometre voxels and kilometre-scale boxes: the projector works in voxel units internally,
// so the relative error of a uniform volume's projection does not depend on the scale.
TEST(Extremes, TinyAndHugeVoxelSizes) {
  for (double h : {1e-7, 1e-3, 10.0}) {
    const Grid grid = CentredGrid(16, 16, 16, h);
    const auto cameras = OrthographicRing(grid, {0});
    const Projector projector(grid, cameras);
    const cv::Mat image = projector.Forward(Volume(grid, 1.0f), 0);
    // The central ray crosses 16 voxels of density 1 (1/m): its line integral is 16 h.
    EXPECT_NEAR(image.at<float>(8, 8) / (16 * h), 1.0, 1e-5) << "h = " << h;
  }
}

TEST(Extremes, SingleVoxelGrid) {
  const Grid grid = CentredGrid(1, 1, 1, 1e-3);
  const auto cameras = OrthographicRing(grid, {0, 45, 90}, 4.0);
  const Projector projector(grid, cameras);
  std::vector<cv::Mat> images;
  for (int v = 0; v < 3; ++v) images.push_back(projector.Forward(Volume(grid, 2.0f), v));
  const Volume estimate = SolveSart(projector, images, {}, nullptr, nullptr);
  EXPECT_TRUE(AllFinite(estimate));
  // One unknown and consistent data: the solution is the density itself, 2. SART's error
  // shrinks by a constant factor per sweep and it stops once a sweep changes the volume by less
  // than min_relative_change (1e-4): what is left of the error is of that order (measured
  // 4e-6).
  const double kSartStopTolerance = SartOptions{}.min_relative_change;
  EXPECT_NEAR(estimate.data[0], 2.0, 2.0 * kSartStopTolerance);
}

// Absorption images: pixels at or below the dark level (no light reached the sensor) and above
// the flat level (saturated) must give finite, non-negative optical depths.
TEST(Extremes, DarkAndSaturatedIntensityPixels) {
  testing::TempDir dir("extreme");
  const Grid grid = CentredGrid(8, 8, 8, 1e-3);
  const auto cameras = OrthographicRing(grid, {0});
  capture::RecordingInfo info;
  info.frame_rate_hz = 100;
  info.quantity = "intensity";
  capture::RecordingCamera rc;
  rc.name = cameras[0].name;
  rc.width = cameras[0].width;
  rc.height = cameras[0].height;
  rc.pixel_format = "Mono16";
  rc.bit_depth = 12;
  info.cameras.push_back(rc);
  {
    capture::RecordingWriter writer(dir.path() + "/rec", info);
    cv::Mat image(rc.height, rc.width, CV_16U, cv::Scalar(4000));
    image.at<uint16_t>(0, 0) = 0;      // below dark
    image.at<uint16_t>(1, 1) = 100;    // exactly dark
    image.at<uint16_t>(2, 2) = 4095;   // saturated, above flat
    capture::FrameRecord record;
    writer.WriteFrame(0, record, image);
  }
  const capture::RecordingReader reader(dir.path() + "/rec");
  InputOptions input;
  input.dark_level = 100;
  input.flat_level = 4000;
  const auto taus = LoadOpticalDepth(reader, cameras, input, 0);
  const cv::Mat& tau = taus[0];
  for (int r = 0; r < tau.rows; ++r)
    for (int c = 0; c < tau.cols; ++c) {
      ASSERT_TRUE(std::isfinite(tau.at<float>(r, c)));
      ASSERT_GE(tau.at<float>(r, c), 0.0f);
    }
  EXPECT_NEAR(tau.at<float>(0, 0), -std::log(input.min_transmission), 1e-4);
  EXPECT_EQ(tau.at<float>(2, 2), 0.0f);
  EXPECT_EQ(tau.at<float>(3, 3), 0.0f);  // flat level: no attenuation
}

TEST(Extremes, OptionChecksRejectOutOfRangeWeights) {
  SartOptions o;
  o.relaxation = 2.5;
  EXPECT_NE(o.Check().find("relaxation"), std::string::npos);
  o = SartOptions{};
  o.iterations = 0;
  EXPECT_NE(o.Check().find("iterations"), std::string::npos);
  ProjectorOptions p;
  p.step_voxels = 0.0;
  EXPECT_NE(p.Check().find("step_voxels"), std::string::npos);
}

}  // namespace
}  // namespace tomofluid::recon
