// PSNR / SSIM / support mask / endpoint error against hand values, brute-force references and,
// where /usr/bin/python3 has numpy and scipy, an independent NumPy implementation of
// skimage.metrics.structural_similarity's algorithm.
#include "tomofluid/recon/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>
#include <omp.h>

#include "test_helpers.hpp"

namespace tomofluid::recon {
namespace {

using tomofluid::testing::RunCommand;
using tomofluid::testing::TempDir;

// The implementation filters separably in double, the references sum 11^2 or 11^3 products
// directly: both round at ~1e-16 per term, so 1e-10 leaves a wide margin while still catching a
// wrong tap, border or constant (those move SSIM by >1e-4).
constexpr double kBruteForceTol = 1e-10;
// scipy filters in float64 too, but in its own order and with its own kernel rounding.
constexpr double kScipyTol = 1e-9;

Grid MakeGrid(int nx, int ny, int nz) {
  Grid g;
  g.nx = nx;
  g.ny = ny;
  g.nz = nz;
  g.voxel_size_m = 0.01;
  return g;
}

cv::Mat RandomImage(int width, int height, uint32_t seed, float lo = 0.0f, float hi = 1.0f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  cv::Mat m(height, width, CV_32FC1);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) m.at<float>(y, x) = u(rng);
  return m;
}

// A smooth blob plus noise: local structure at the window's scale, not just white noise.
cv::Mat Blob(int width, int height, uint32_t seed, float noise) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0.0f, noise);
  cv::Mat m(height, width, CV_32FC1);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const double dx = (x - 0.45 * width) / (0.25 * width), dy = (y - 0.5 * height) / (0.3 * height);
      m.at<float>(y, x) = float(2.0 * std::exp(-dx * dx - dy * dy)) + n(rng);
    }
  return m;
}

Volume RandomVolume(const Grid& g, uint32_t seed, float lo = 0.0f, float hi = 1.0f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  Volume v(g);
  for (float& x : v.data) x = u(rng);
  return v;
}

// Normalised 1-D Gaussian weights of scipy.ndimage (sigma 1.5, truncate 3.5 → radius 5).
std::vector<double> Weights1d() {
  std::vector<double> w(11);
  double s = 0;
  for (int k = -5; k <= 5; ++k) s += w[k + 5] = std::exp(-k * k / (2 * 1.5 * 1.5));
  for (double& v : w) v /= s;
  return w;
}

double SsimPoint(double mx, double my, double mxx, double myy, double mxy) {
  const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
  const double vx = mxx - mx * mx, vy = myy - my * my, vxy = mxy - mx * my;
  return (2 * mx * my + c1) * (2 * vxy + c2) / ((mx * mx + my * my + c1) * (vx + vy + c2));
}

// Direct per-pixel weighted sums over the full 11x11 window, valid pixels only.
double BruteForceSsim2d(const cv::Mat& a, const cv::Mat& b, double range) {
  const std::vector<double> w = Weights1d();
  double total = 0;
  int count = 0;
  for (int y = 5; y + 5 < a.rows; ++y)
    for (int x = 5; x + 5 < a.cols; ++x) {
      double mx = 0, my = 0, mxx = 0, myy = 0, mxy = 0;
      for (int j = -5; j <= 5; ++j)
        for (int i = -5; i <= 5; ++i) {
          const double wij = w[i + 5] * w[j + 5];
          const double va = a.at<float>(y + j, x + i) / range, vb = b.at<float>(y + j, x + i) / range;
          mx += wij * va;
          my += wij * vb;
          mxx += wij * va * va;
          myy += wij * vb * vb;
          mxy += wij * va * vb;
        }
      total += SsimPoint(mx, my, mxx, myy, mxy);
      ++count;
    }
  return total / count;
}

double BruteForceSsim3d(const Volume& a, const Volume& b, double range) {
  const std::vector<double> w = Weights1d();
  const Grid& g = a.grid;
  double total = 0;
  int count = 0;
  for (int z = 5; z + 5 < g.nz; ++z)
    for (int y = 5; y + 5 < g.ny; ++y)
      for (int x = 5; x + 5 < g.nx; ++x) {
        double mx = 0, my = 0, mxx = 0, myy = 0, mxy = 0;
        for (int k = -5; k <= 5; ++k)
          for (int j = -5; j <= 5; ++j)
            for (int i = -5; i <= 5; ++i) {
              const double wijk = w[i + 5] * w[j + 5] * w[k + 5];
              const double va = a.at(x + i, y + j, z + k) / range;
              const double vb = b.at(x + i, y + j, z + k) / range;
              mx += wijk * va;
              my += wijk * vb;
              mxx += wijk * va * va;
              myy += wijk * vb * vb;
              mxy += wijk * va * vb;
            }
        total += SsimPoint(mx, my, mxx, myy, mxy);
        ++count;
      }
  return total / count;
}

template <typename F>
void ExpectInvalidArgumentContaining(F f, const std::vector<std::string>& needles) {
  try {
    f();
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    for (const std::string& n : needles)
      EXPECT_NE(std::string(e.what()).find(n), std::string::npos) << e.what() << " lacks " << n;
  }
}

TEST(Metrics, IdenticalInputsGiveSsimOneAndPsnrInfinity) {
  const cv::Mat a = Blob(40, 30, 1, 0.1f);
  EXPECT_EQ(SsimImage(a, a, 2.0), 1.0);
  EXPECT_EQ(PsnrImage(a, a, 2.0), std::numeric_limits<double>::infinity());
  const Volume v = RandomVolume(MakeGrid(12, 13, 14), 2);
  EXPECT_EQ(SsimVolume(v, v, 1.0), 1.0);
  EXPECT_EQ(PsnrVolume(v, v, 1.0), std::numeric_limits<double>::infinity());
}

TEST(Metrics, PsnrOfAKnownMse) {
  // Values on a 1/64 lattice and a 1/16 error: every float difference is exact.
  cv::Mat truth(20, 30, CV_32FC1), estimate(20, 30, CV_32FC1);
  for (int y = 0; y < 20; ++y)
    for (int x = 0; x < 30; ++x) {
      truth.at<float>(y, x) = float((x * 7 + y * 3) % 64) / 64.0f;
      estimate.at<float>(y, x) = truth.at<float>(y, x) + ((x + y) % 2 ? 0.0625f : -0.0625f);
    }
  const double range = 2.0;  // normalised error 1/32 everywhere: MSE = 1/1024
  EXPECT_NEAR(PsnrImage(estimate, truth, range), 10.0 * std::log10(1024.0), 1e-12);
  EXPECT_NEAR(Psnr(estimate.ptr<float>(), truth.ptr<float>(), estimate.total(), range),
              30.10299956639812, 1e-12);
  // A region of interest (not continuous in memory) reads the same values.
  const cv::Rect roi(3, 2, 20, 15);
  EXPECT_NEAR(PsnrImage(estimate(roi), truth(roi), range), 10.0 * std::log10(1024.0), 1e-12);
}

TEST(Metrics, SsimOfConstantImagesMatchesTheHandFormula) {
  // Constant images have zero variance: SSIM = (2 a b + C1) / (a^2 + b^2 + C1) on a/R, b/R,
  // whatever the window; pairs include an offset (b = a + c) and a scale (b = s a).
  const double c1 = 0.01 * 0.01;
  const double range = 1.2;
  for (const auto& [a, b] : std::vector<std::pair<double, double>>{
           {0.3, 0.6}, {0.3, 0.35}, {0.5, 0.5}, {0.0, 0.1}, {0.4, 1.2}, {0.0, 0.0}}) {
    const cv::Mat x(16, 15, CV_32FC1, cv::Scalar(a)), y(16, 15, CV_32FC1, cv::Scalar(b));
    const double an = float(a) / range, bn = float(b) / range;
    const double expected = (2 * an * bn + c1) / (an * an + bn * bn + c1);
    EXPECT_NEAR(SsimImage(x, y, range), expected, 1e-12) << a << " vs " << b;
  }
}

TEST(Metrics, Ssim2dMatchesBruteForce) {
  const cv::Mat truth = Blob(37, 29, 3, 0.05f);
  const cv::Mat estimate = truth * 0.8 + RandomImage(37, 29, 4, -0.2f, 0.2f);
  const double got = SsimImage(estimate, truth, 2.0);
  EXPECT_NEAR(got, BruteForceSsim2d(estimate, truth, 2.0), kBruteForceTol);
  EXPECT_GT(got, 0.2);  // a real comparison, not a degenerate 0 or 1
  EXPECT_LT(got, 0.95);
  EXPECT_NEAR(SsimImage(truth, estimate, 2.0), got, 1e-14) << "SSIM is symmetric";
  // Scaling both images and the data range together changes nothing.
  EXPECT_NEAR(SsimImage(estimate * 4.0, truth * 4.0, 8.0), got, 1e-12);
  // An ROI of a larger image (rows not contiguous).
  const cv::Mat big_t = Blob(60, 50, 5, 0.05f), big_e = RandomImage(60, 50, 6);
  const cv::Rect roi(7, 9, 33, 21);
  EXPECT_NEAR(SsimImage(big_e(roi), big_t(roi), 1.0),
              BruteForceSsim2d(big_e(roi).clone(), big_t(roi).clone(), 1.0), kBruteForceTol);
  // The smallest image with one valid window.
  const cv::Mat s_t = RandomImage(11, 11, 7), s_e = RandomImage(11, 11, 8);
  EXPECT_NEAR(SsimImage(s_e, s_t, 1.0), BruteForceSsim2d(s_e, s_t, 1.0), kBruteForceTol);
}

TEST(Metrics, Ssim3dMatchesBruteForce) {
  const Grid g = MakeGrid(14, 12, 13);
  const Volume truth = RandomVolume(g, 9);
  Volume estimate = truth;
  std::mt19937 rng(10);
  std::normal_distribution<float> n(0.0f, 0.15f);
  for (float& v : estimate.data) v = 0.7f * v + n(rng);
  const double got = SsimVolume(estimate, truth, 1.5);
  EXPECT_NEAR(got, BruteForceSsim3d(estimate, truth, 1.5), kBruteForceTol);
  EXPECT_GT(got, 0.1);
  EXPECT_LT(got, 0.95);
}

TEST(Metrics, Ssim3dOfZReplicatedVolumesEqualsThe2dSsimOfTheSlice) {
  // Constant along z, the z-Gaussian (weights summing to 1) is the identity, so every output
  // slice's SSIM map is the 2-D map of the slice.
  const cv::Mat t = Blob(24, 19, 11, 0.05f), e = RandomImage(24, 19, 12, 0.0f, 2.0f);
  const Grid g = MakeGrid(24, 19, 16);
  Volume vt(g), ve(g);
  for (int z = 0; z < g.nz; ++z)
    for (int y = 0; y < g.ny; ++y)
      for (int x = 0; x < g.nx; ++x) {
        vt.at(x, y, z) = t.at<float>(y, x);
        ve.at(x, y, z) = e.at<float>(y, x);
      }
  EXPECT_NEAR(SsimVolume(ve, vt, 2.0), SsimImage(e, t, 2.0), 1e-12);
}

TEST(Metrics, Ssim3dDoesNotDependOnTheThreadCount) {
  const Grid g = MakeGrid(20, 18, 40);
  const Volume a = RandomVolume(g, 13), b = RandomVolume(g, 14);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const double one = SsimVolume(a, b, 1.0);
  omp_set_num_threads(std::max(3, threads));
  const double many = SsimVolume(a, b, 1.0);
  omp_set_num_threads(threads);
  EXPECT_EQ(one, many);
}

// Writes a float32 array as raw little-endian bytes for numpy.fromfile.
void WriteRaw(const std::string& path, const float* data, size_t n) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(data), std::streamsize(n * sizeof(float)));
}

TEST(Metrics, SsimMatchesScipyReferenceWhenAvailable) {
  if (RunCommand("/usr/bin/python3 -c 'import numpy, scipy.ndimage'").exit_code != 0)
    GTEST_SKIP() << "/usr/bin/python3 lacks numpy or scipy: no independent SSIM reference";
  TempDir tmp("ssim");
  // skimage.metrics.structural_similarity (0.19+) with gaussian_weights=True, sigma=1.5,
  // use_sample_covariance=False, data_range=1: gaussian_filter(truncate=3.5, mode='reflect')
  // of x, y, xx, yy, xy, the SSIM map, crop (win_size - 1) // 2 = 5 per side, mean.
  const std::string script = tmp / "ssim.py";
  std::ofstream(script) << R"(import sys, numpy as np
from scipy.ndimage import gaussian_filter
shape = tuple(int(s) for s in sys.argv[3].split(','))
r = float(sys.argv[4])
x = np.fromfile(sys.argv[1], '<f4').astype(np.float64).reshape(shape) / r
y = np.fromfile(sys.argv[2], '<f4').astype(np.float64).reshape(shape) / r
f = lambda a: gaussian_filter(a, sigma=1.5, truncate=3.5, mode='reflect')
ux, uy, uxx, uyy, uxy = f(x), f(y), f(x * x), f(y * y), f(x * y)
vx, vy, vxy = uxx - ux * ux, uyy - uy * uy, uxy - ux * uy
c1, c2 = 0.01 ** 2, 0.03 ** 2
s = (2 * ux * uy + c1) * (2 * vxy + c2) / ((ux ** 2 + uy ** 2 + c1) * (vx + vy + c2))
print(repr(s[tuple(slice(5, -5) for _ in shape)].mean()))
)";
  auto scipy_ssim = [&](const float* a, const float* b, size_t n, const std::string& shape,
                        double range) {
    WriteRaw(tmp / "a.bin", a, n);
    WriteRaw(tmp / "b.bin", b, n);
    const auto res = RunCommand("/usr/bin/python3 " + script + " " + (tmp / "a.bin") + " " +
                                (tmp / "b.bin") + " " + shape + " " + std::to_string(range));
    EXPECT_EQ(res.exit_code, 0) << res.output;
    return std::stod(res.output);
  };
  const cv::Mat t = Blob(45, 33, 15, 0.05f), e = RandomImage(45, 33, 16, 0.0f, 2.0f);
  EXPECT_NEAR(SsimImage(e, t, 2.5), scipy_ssim(e.ptr<float>(), t.ptr<float>(), e.total(),
                                               "33,45", 2.5),
              kScipyTol);
  const Grid g = MakeGrid(17, 15, 13);
  const Volume vt = RandomVolume(g, 17), ve = RandomVolume(g, 18, -0.5f, 1.0f);
  EXPECT_NEAR(SsimVolume(ve, vt, 1.0),
              scipy_ssim(ve.data.data(), vt.data.data(), g.size(), "13,15,17", 1.0), kScipyTol);
}

TEST(Metrics, MismatchedOrTooSmallInputsThrowNamingSizes) {
  const cv::Mat a(20, 30, CV_32FC1, cv::Scalar(0)), b(21, 30, CV_32FC1, cv::Scalar(0));
  ExpectInvalidArgumentContaining([&] { SsimImage(a, b, 1.0); }, {"30x20", "30x21"});
  ExpectInvalidArgumentContaining([&] { PsnrImage(a, b, 1.0); }, {"30x20", "30x21"});
  ExpectInvalidArgumentContaining([&] { PsnrImage(a, a, 0.0); }, {"data_range = 0"});
  const cv::Mat c(10, 30, CV_32FC1, cv::Scalar(0));
  ExpectInvalidArgumentContaining([&] { SsimImage(c, c, 1.0); }, {"11-sample"});
  const cv::Mat d(20, 30, CV_8UC1, cv::Scalar(0));
  EXPECT_THROW(SsimImage(d, d, 1.0), std::invalid_argument);

  const Volume v1(MakeGrid(12, 12, 12)), v2(MakeGrid(12, 13, 12));
  ExpectInvalidArgumentContaining([&] { SsimVolume(v1, v2, 1.0); }, {"12x12x12", "12x13x12"});
  ExpectInvalidArgumentContaining([&] { PsnrVolume(v1, v2, 1.0); }, {"12x12x12", "12x13x12"});
  const Volume thin(MakeGrid(12, 12, 4));
  ExpectInvalidArgumentContaining([&] { SsimVolume(thin, thin, 1.0); }, {"12x12x4"});
  const VectorVolume u1(MakeGrid(3, 4, 5)), u2(MakeGrid(3, 4, 6));
  ExpectInvalidArgumentContaining([&] { EndpointError(u1, u2); }, {"3x4x5", "3x4x6"});
}

TEST(Metrics, SupportMaskIsThresholdDilatedByACube) {
  const Grid g = MakeGrid(11, 12, 13);
  Volume truth(g, 0.0f);
  // threshold_fraction 0.25 of range 2: a threshold of exactly 0.5 (the 1 % default is not
  // representable, and a float 0.1f is above a double 0.1).
  const double range = 2.0, fraction = 0.25;
  truth.at(5, 6, 7) = 0.75f;  // above
  truth.at(0, 0, 0) = 2.0f;   // above, in a corner: the cube is clipped
  truth.at(9, 2, 2) = 0.5f;   // exactly at the threshold: not support (strictly greater)
  const std::vector<uint8_t> mask = SupportMask(truth, range, fraction);
  ASSERT_EQ(mask.size(), g.size());
  size_t count = 0;
  for (int z = 0; z < g.nz; ++z)
    for (int y = 0; y < g.ny; ++y)
      for (int x = 0; x < g.nx; ++x) {
        const auto near = [&](int cx, int cy, int cz) {
          return std::abs(x - cx) <= 2 && std::abs(y - cy) <= 2 && std::abs(z - cz) <= 2;
        };
        const bool expected = near(5, 6, 7) || near(0, 0, 0);
        EXPECT_EQ(mask[g.Index(x, y, z)], expected ? 1 : 0) << x << "," << y << "," << z;
        count += mask[g.Index(x, y, z)];
      }
  EXPECT_EQ(count, 125u + 27u);  // a full 5^3 cube and a corner's 3^3
  // No dilation: the thresholded voxels alone.
  const std::vector<uint8_t> bare = SupportMask(truth, range, fraction, 0);
  EXPECT_EQ(std::count(bare.begin(), bare.end(), 1), 2);
  // The default 1 % threshold (0.02 here) lets the third voxel in; dilation 1 is a 3^3 cube.
  const std::vector<uint8_t> low = SupportMask(truth, range, 0.01, 1);
  EXPECT_EQ(low[g.Index(10, 3, 3)], 1);
  EXPECT_EQ(low[g.Index(7, 2, 2)], 0);
}

TEST(Metrics, MaskedPsnrCountsOnlyTheMask) {
  const Grid g = MakeGrid(8, 8, 8);
  Volume truth(g, 0.0f), estimate(g, 0.0f);
  std::vector<uint8_t> mask(g.size(), 0);
  for (int z = 2; z < 4; ++z)
    for (int y = 0; y < 8; ++y)
      for (int x = 0; x < 8; ++x) {
        mask[g.Index(x, y, z)] = 1;
        truth.at(x, y, z) = 1.0f;
        estimate.at(x, y, z) = 1.0f + ((x + y) % 2 ? 0.125f : -0.125f);
      }
  estimate.at(0, 0, 7) = 5.0f;  // a large error outside the mask
  EXPECT_NEAR(PsnrVolumeMasked(estimate, truth, mask, 1.0), 10.0 * std::log10(64.0), 1e-12);
  EXPECT_LT(PsnrVolume(estimate, truth, 1.0), PsnrVolumeMasked(estimate, truth, mask, 1.0));
  EXPECT_TRUE(std::isnan(PsnrVolumeMasked(estimate, truth, std::vector<uint8_t>(g.size()), 1.0)));
  EXPECT_THROW(PsnrVolumeMasked(estimate, truth, std::vector<uint8_t>(3), 1.0),
               std::invalid_argument);
  // The support of this truth (1.0 > 1 % of the range) dilated by 2 covers z = 0..5, where the
  // estimate's only errors are the checkerboard: same value.
  EXPECT_NEAR(PsnrVolumeInSupport(estimate, truth, 1.0), 10.0 * std::log10(64.0 * 6.0 / 2.0),
              1e-12);
}

TEST(Metrics, EndpointErrorIsTheMeanVectorNorm) {
  const Grid g = MakeGrid(4, 3, 2);
  VectorVolume truth(g), estimate(g);
  for (size_t i = 0; i < g.size(); ++i) {
    truth.data[3 * i + 0] = 1.0f;
    truth.data[3 * i + 2] = -2.0f;
    estimate.data[3 * i + 0] = 1.0f + (i % 2 ? 3.0f : 0.0f);  // odd voxels: error (3, 4, 0)
    estimate.data[3 * i + 1] = i % 2 ? 4.0f : 0.0f;
    estimate.data[3 * i + 2] = -2.0f;
  }
  EXPECT_NEAR(EndpointError(estimate, truth), 2.5, 1e-12);
  std::vector<uint8_t> odd(g.size(), 0);
  for (size_t i = 1; i < g.size(); i += 2) odd[i] = 1;
  EXPECT_NEAR(EndpointError(estimate, truth, &odd), 5.0, 1e-12);
  EXPECT_EQ(EndpointError(truth, truth), 0.0);
  const std::vector<uint8_t> none(g.size(), 0);
  EXPECT_TRUE(std::isnan(EndpointError(estimate, truth, &none)));
}

// Resampling onto another grid over the same box (how eval compares a coarser reconstruction):
// trilinear interpolation reproduces a linear field exactly between the source's voxel centres,
// the same grid is returned unchanged, and voxels outside the source's box are 0.
TEST(Resample, LinearFieldsAreReproducedAndOutsideIsZero) {
  const Grid coarse = Grid::Centred(10, 15, 10, 0.002), fine = Grid::Centred(20, 30, 20, 0.001);
  auto linear = [](const Eigen::Vector3d& p) {
    return 3.0 + 100.0 * p.x() - 40.0 * p.y() + 7.0 * p.z();
  };
  Volume source(coarse);
  VectorVolume flow(coarse);
  for (int iz = 0; iz < coarse.nz; ++iz)
    for (int iy = 0; iy < coarse.ny; ++iy)
      for (int ix = 0; ix < coarse.nx; ++ix) {
        const std::size_t i = coarse.Index(ix, iy, iz);
        source.data[i] = float(linear(coarse.VoxelCentre(ix, iy, iz)));
        for (int c = 0; c < 3; ++c) flow.data[3 * i + c] = float((c + 1) * source.data[i]);
      }
  const Volume out = ResampleOnto(source, fine);
  const VectorVolume out_flow = ResampleOnto(flow, fine);
  ASSERT_TRUE(out.grid == fine);
  // Inside the hull of the source's voxel centres (half a coarse voxel from the box faces).
  const Eigen::Vector3d lo = coarse.VoxelCentre(0, 0, 0),
                        hi = coarse.VoxelCentre(coarse.nx - 1, coarse.ny - 1, coarse.nz - 1);
  int inside = 0;
  for (int iz = 0; iz < fine.nz; ++iz)
    for (int iy = 0; iy < fine.ny; ++iy)
      for (int ix = 0; ix < fine.nx; ++ix) {
        const Eigen::Vector3d p = fine.VoxelCentre(ix, iy, iz);
        if ((p.array() < lo.array()).any() || (p.array() > hi.array()).any()) continue;
        ++inside;
        const std::size_t i = fine.Index(ix, iy, iz);
        ASSERT_NEAR(out.data[i], linear(p), 1e-4) << ix << " " << iy << " " << iz;
        for (int c = 0; c < 3; ++c)
          ASSERT_NEAR(out_flow.data[3 * i + c], (c + 1) * out.data[i], 1e-3);
      }
  EXPECT_EQ(inside, 18 * 28 * 18);
  // The same grid: unchanged. A target that extends past the source's box: 0 there.
  EXPECT_EQ(ResampleOnto(source, coarse).data, source.data);
  const Volume wide = ResampleOnto(source, Grid::Centred(30, 46, 30, 0.001));
  EXPECT_EQ(wide.at(0, 0, 0), 0.0f);
  EXPECT_EQ(wide.at(29, 45, 29), 0.0f);
  EXPECT_NEAR(wide.at(15, 23, 15), ResampleOnto(source, fine).at(10, 15, 10), 1e-5);
}

}  // namespace
}  // namespace tomofluid::recon
