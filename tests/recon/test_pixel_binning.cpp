// Pixel binning: the binned camera sees each block's centre, the block means are the binned
// images, the automatic block size keeps rays at most one voxel apart, and the projector on the
// binned camera reproduces the block means of the full-resolution projections.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "tomofluid/recon/pixel_binning.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

namespace tomofluid::recon {
namespace {

using namespace tomofluid::synth;

Grid TestGrid() { return Grid::Centred(40, 50, 36, 0.002); }

// A distorted ring of fine cameras: ~4-6 pixels per voxel edge across the box.
std::vector<calib::CameraModel> FineRing(const Grid& grid, const std::vector<double>& angles) {
  PerspectiveRingOptions o;
  o.width = 301;
  o.height = 333;
  return PerspectiveRing(grid, angles, o);
}

// Projection round trips are ~1e-12 px; mrcal's iterative distortion adds ~1e-9.
constexpr double kPixelTolerance = 1e-6;

void ExpectBlockCentres(const Grid& grid, const calib::CameraModel& camera, int b) {
  const calib::CameraModel binned = BinnedCamera(camera, b);
  EXPECT_EQ(binned.width, camera.width / b);
  EXPECT_EQ(binned.height, camera.height / b);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const Eigen::Vector3d lo = grid.origin_m, hi = grid.MaxCorner();
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector3d p(lo.x() + unit(rng) * (hi.x() - lo.x()),
                            lo.y() + unit(rng) * (hi.y() - lo.y()),
                            lo.z() + unit(rng) * (hi.z() - lo.z()));
    Eigen::Vector2d q, q_binned;
    ASSERT_TRUE(camera.Project(p, &q));
    ASSERT_TRUE(binned.Project(p, &q_binned));
    // Binned pixel U covers pixels b U .. b U + b - 1: its centre is b U + (b - 1) / 2.
    EXPECT_NEAR(q.x(), b * q_binned.x() + 0.5 * (b - 1), kPixelTolerance) << camera.lensmodel;
    EXPECT_NEAR(q.y(), b * q_binned.y() + 0.5 * (b - 1), kPixelTolerance) << camera.lensmodel;
  }
}

TEST(PixelBinning, BinnedCameraSeesTheBlockCentres) {
  const Grid grid = TestGrid();
  for (int b : {2, 3, 5}) {
    ExpectBlockCentres(grid, FineRing(grid, {30})[0], b);
    ExpectBlockCentres(grid, OrthographicRing(grid, {30}, 4.0)[0], b);
  }
  const calib::CameraModel camera = FineRing(grid, {0})[0];
  EXPECT_EQ(BinnedCamera(camera, 1).intrinsics, camera.intrinsics);
  EXPECT_THROW(BinnedCamera(camera, 0), std::invalid_argument);
  EXPECT_THROW(BinnedCamera(camera, camera.width + 1), std::invalid_argument);
}

TEST(PixelBinning, BinImageTakesBlockMeans) {
  cv::Mat image(7, 8, CV_32F);
  for (int v = 0; v < image.rows; ++v)
    for (int u = 0; u < image.cols; ++u) image.at<float>(v, u) = float(10 * v + u);
  const cv::Mat binned = BinImage(image, 3);
  ASSERT_EQ(binned.rows, 2);  // the 7th row and the 7th and 8th columns are dropped
  ASSERT_EQ(binned.cols, 2);
  // Block (U, V) holds 10 (3V + r) + 3U + c, r, c in 0..2: mean 10 (3V + 1) + 3U + 1.
  for (int v = 0; v < 2; ++v)
    for (int u = 0; u < 2; ++u)
      EXPECT_FLOAT_EQ(binned.at<float>(v, u), float(10 * (3 * v + 1) + 3 * u + 1));
  EXPECT_EQ(cv::norm(BinImage(image, 1), image, cv::NORM_INF), 0.0);
}

TEST(PixelBinning, AutomaticBlockKeepsRaysWithinOneVoxel) {
  const Grid grid = TestGrid();
  // One pixel per voxel at the box centre (the paper's protocol): no binning.
  for (const calib::CameraModel& cam : PerspectiveRing(grid, {0, 45, 90}))
    EXPECT_EQ(AutoPixelBinning(grid, cam), 1);
  for (const calib::CameraModel& cam : OrthographicRing(grid, {0, 45}, 1.0))
    EXPECT_EQ(AutoPixelBinning(grid, cam), 1);
  for (const calib::CameraModel& cam : OrthographicRing(grid, {0, 45}, 3.5))
    EXPECT_EQ(AutoPixelBinning(grid, cam), 3);
  for (const calib::CameraModel& cam : FineRing(grid, {0, 45, 90})) {
    const int b = AutoPixelBinning(grid, cam);
    EXPECT_GE(b, 3);
    // The binned camera has between one and two pixels per voxel at its coarsest: the largest
    // block whose rays stay within a voxel of each other.
    EXPECT_EQ(AutoPixelBinning(grid, BinnedCamera(cam, b)), 1);
    EXPECT_EQ(PixelBinning(grid, {cam}, 0), std::vector<int>{b});
    EXPECT_EQ(PixelBinning(grid, {cam}, 2), std::vector<int>{2});
  }
}

// The binned camera's ray through a block centre against the mean of the block's rays, on a
// smooth phantom (blobs of >= 3 voxels' width): they differ by the curvature of the line
// integral across the block, measured at 0.04-0.06 % RMS of the peak here (blocks of 3 and 4
// pixels). A block centre off by half a binned pixel (the error that BinnedCamera's offset
// avoids) gives 0.9-1.1 %; the bound sits at 5x the measured error.
constexpr double kBinnedModelTolerance = 0.003;

double RelativeRms(const cv::Mat& a, const cv::Mat& b) {
  double peak = 0.0;
  cv::minMaxLoc(b, nullptr, &peak);
  return cv::norm(a, b, cv::NORM_L2) / std::sqrt(double(a.total())) / peak;
}

TEST(PixelBinning, BinnedProjectionIsTheBlockMean) {
  const Grid grid = TestGrid();
  const Volume phantom = BlobPhantom(grid, RandomBlobs(grid, 6, 11));
  const std::vector<calib::CameraModel> cameras = FineRing(grid, {0, 60});
  const Projector full(grid, cameras);
  for (int view = 0; view < 2; ++view) {
    const int b = AutoPixelBinning(grid, cameras[view]);
    const cv::Mat means = BinImage(full.Forward(phantom, view), b);
    calib::CameraModel binned = BinnedCamera(cameras[view], b);
    const cv::Mat model = Projector(grid, {binned}).Forward(phantom, 0);
    const double error = RelativeRms(model, means);
    EXPECT_LT(error, kBinnedModelTolerance) << "view " << view << " block " << b;
    binned.intrinsics[2] += 0.5;  // the block's corner, not its centre
    const double shifted = RelativeRms(Projector(grid, {binned}).Forward(phantom, 0), means);
    EXPECT_GT(shifted, kBinnedModelTolerance) << "view " << view;
  }
}

}  // namespace
}  // namespace tomofluid::recon
