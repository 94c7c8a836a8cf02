// Projector: adjoint identity, analytic line integrals; SART on well-posed and sparse cases.
#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "recon_scenes.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/sart.hpp"
#include "tomofluid/recon/simd_targets.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"
#include "tomofluid/recon/visual_hull.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;  // the ground truth: phantoms, rigs, simulator
namespace {

using testing::RenderFine;
using testing::VolumePsnr;
using testing::NoisyBallBox;

Grid TestGrid(int nx, int ny, int nz, double h = 0.002) { return Grid::Centred(nx, ny, nz, h); }

std::vector<calib::CameraModel> DistortedRing(const Grid& grid, const std::vector<double>& angles) {
  PerspectiveRingOptions o;
  o.lensmodel = "LENSMODEL_OPENCV8";
  o.distance_in_box_sizes = 2.5;
  return PerspectiveRing(grid, angles, o);
}

double Dot(const float* a, const float* b, std::size_t n) {
  double s = 0.0;
  for (std::size_t i = 0; i < n; ++i) s += double(a[i]) * b[i];
  return s;
}

// <A x, y> = <x, A^T y> for random x and y. Both sides are sums of ~1e6 float products
// accumulated per ray in float, so agreement is limited by float rounding (~1e-6 relative);
// 1e-4 is the bound.
constexpr double kAdjointTolerance = 1e-4;

void ExpectAdjoint(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
                   const ProjectorOptions& options) {
  const Projector projector(grid, cameras, options);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  Volume x(grid);
  for (float& v : x.data) v = unit(rng);
  for (int view = 0; view < projector.num_views(); ++view) {
    cv::Mat y(projector.height(view), projector.width(view), CV_32F);
    for (int r = 0; r < y.rows; ++r)
      for (int c = 0; c < y.cols; ++c) y.at<float>(r, c) = unit(rng);
    const cv::Mat ax = projector.Forward(x, view);
    Volume aty(grid);
    projector.Backward(y, view, &aty);
    const double lhs = Dot(ax.ptr<float>(), y.ptr<float>(), y.total());
    const double rhs = Dot(x.data.data(), aty.data.data(), x.data.size());
    ASSERT_GT(std::abs(lhs), 0.0);
    EXPECT_LT(std::abs(lhs - rhs) / std::abs(lhs), kAdjointTolerance) << "view " << view;
  }
}

TEST(Projector, AdjointIdentityOrthographic) {
  const Grid grid = TestGrid(24, 30, 20);
  ExpectAdjoint(grid, OrthographicRing(grid, {0, 33, 90, 137}, 1.3, true), {});
  ExpectAdjoint(grid, OrthographicRing(grid, {12}, 0.7), {0.37, 2});
}

TEST(Projector, AdjointIdentityDistortedPerspective) {
  const Grid grid = TestGrid(24, 30, 20);
  ExpectAdjoint(grid, DistortedRing(grid, {0, 51, 100}), {});
  ExpectAdjoint(grid, DistortedRing(grid, {200}), {0.5, 3});
}

TEST(Projector, AdjointIdentityScalarReference) {
  const Grid grid = TestGrid(24, 30, 20);
  ExpectAdjoint(grid, OrthographicRing(grid, {0, 33, 90}, 1.3, true), {1.0, 1, false});
  ExpectAdjoint(grid, DistortedRing(grid, {0, 100}), {0.5, 2, false});
}

// a and b (n values) agree to float rounding: max |a - b| < 1e-5 max |a|, and a is not all 0.
// Returns max |a|.
double ExpectAgreeToRounding(const float* a, const float* b, std::size_t n,
                             const std::string& what) {
  double max_value = 0.0, max_diff = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    max_value = std::max(max_value, double(std::abs(a[i])));
    max_diff = std::max(max_diff, double(std::abs(a[i] - b[i])));
  }
  EXPECT_GT(max_value, 0.0) << what;
  EXPECT_LT(max_diff, 1e-5 * max_value) << what;
  return max_value;
}

// The SIMD kernels and the scalar reference see the same samples: their images and
// back-projections agree to float rounding (sums in another order, fused multiply-adds), on
// planar rays, trilinear rays and sub-rays, and through the plane-by-plane entry points.
void ExpectSimdMatchesScalar(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
                             ProjectorOptions options) {
  options.simd = false;
  const Projector scalar(grid, cameras, options);
  options.simd = true;
  const Projector simd(grid, cameras, options);
  ASSERT_EQ(simd.plane_separable(), scalar.plane_separable());
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  Volume x(grid);
  for (float& v : x.data) v = unit(rng);
  std::vector<float> padded;
  simd.Pad(x, &padded);
  for (int view = 0; view < simd.num_views(); ++view) {
    const std::size_t num_pixels = std::size_t(simd.width(view)) * simd.height(view);
    std::vector<float> a(num_pixels), b(num_pixels), y(num_pixels);
    scalar.ForwardPadded(padded, view, a.data());
    simd.ForwardPadded(padded, view, b.data());
    const double forward_max = ExpectAgreeToRounding(a.data(), b.data(), num_pixels,
                                                     "forward, view " + std::to_string(view));
    for (std::size_t p = 0; p < num_pixels; ++p) {
      y[p] = unit(rng) - 0.3f;  // signed, with some exact zeros below
      if (p % 17 == 0) y[p] = 0.0f;
    }
    // Orthographic rings with one ray per pixel run the whole-view forward projection on stacks
    // of 8 planes where the instruction set has that kernel.
    const std::string target = simd.KernelName();
    if (simd.plane_separable() && options.supersample == 1 && (target == "AVX2" || target == "SSE4")) {
      EXPECT_TRUE(simd.UsesStacks(view)) << "view " << view;
    }
    EXPECT_FALSE(scalar.UsesStacks(view));
    std::vector<float> back_a(scalar.PaddedSize(), 0.0f), back_b(simd.PaddedSize(), 0.0f);
    scalar.BackwardPadded(y.data(), view, &back_a);
    simd.BackwardPadded(y.data(), view, &back_b);
    const double back_max = ExpectAgreeToRounding(back_a.data(), back_b.data(), back_a.size(),
                                                  "back, view " + std::to_string(view));
    if (!simd.plane_separable()) continue;
    // Plane by plane, both kernels, against the whole view.
    for (const Projector* p : {&scalar, &simd}) {
      std::vector<float> planes(num_pixels, -1.0f), back_planes(p->PaddedSize(), 0.0f);
      for (int py = 1; py <= grid.ny; ++py) {
        p->ForwardPlane(padded.data(), view, py, planes.data());
        p->BackwardPlane(y.data(), view, py, back_planes.data());
      }
      for (int py = 1; py <= grid.ny; ++py) {
        const Projector::PixelList list = p->PlanePixels(view, py);
        for (const int32_t* q = list.begin; q != list.end; ++q)
          EXPECT_NEAR(planes[*q], a[*q], 1e-5 * forward_max + 1e-5) << p->KernelName();
      }
      for (std::size_t i = 0; i < back_a.size(); ++i)
        ASSERT_NEAR(back_planes[i], back_a[i], 1e-5 * back_max) << p->KernelName() << " " << i;
    }
  }
}

// Every instruction set this CPU has among AVX-512, AVX2 and SSE4 in turn (Highway's dispatch
// restricted to it; their back-projections differ in lanes), then the dispatch's own pick.
TEST(Projector, SimdMatchesScalarReference) {
  const Grid grid = TestGrid(37, 23, 29);
  std::vector<int64_t> targets = ComparedSimdTargets();
  targets.push_back(0);
  int tested = 0;
  for (const int64_t target : targets) {
    RestrictSimdTarget(target);
    const std::string kernel = Projector(grid, DistortedRing(grid, {0})).KernelName();
    SCOPED_TRACE(kernel);
    EXPECT_FALSE(kernel.empty());
    ExpectSimdMatchesScalar(grid, OrthographicRing(grid, {0, 33, 90, 137}, 1.3, true), {});
    ExpectSimdMatchesScalar(grid, OrthographicRing(grid, {12}, 0.7), {0.37, 2});
    ExpectSimdMatchesScalar(grid, DistortedRing(grid, {0, 51}), {});
    ExpectSimdMatchesScalar(grid, DistortedRing(grid, {200}), {0.5, 3});
    ++tested;
  }
  RestrictSimdTarget(0);
  EXPECT_GE(tested, 2);
}

// A projector trimmed to a hull (TrimmedTo): the SIMD kernels (bundles, or stacks where a
// view's trimmed rays still share their geometry across planes) and the scalar reference see
// the same trimmed samples, on every instruction set.
TEST(Projector, TrimmedSimdMatchesScalarReference) {
  const Grid grid = TestGrid(37, 23, 29);
  const auto cameras = OrthographicRing(grid, {0, 33, 90}, 1.3, true);
  ProjectorOptions options;
  options.simd = false;
  const Projector full_scalar(grid, cameras, options);
  // The free voxels: a ball about the centre, of radius 9 voxels.
  Volume free(grid);
  for (int iz = 0; iz < grid.nz; ++iz)
    for (int iy = 0; iy < grid.ny; ++iy)
      for (int ix = 0; ix < grid.nx; ++ix) {
        const double dx = ix - 18, dy = iy - 11, dz = iz - 14;
        free.data[grid.Index(ix, iy, iz)] = dx * dx + dy * dy + dz * dz <= 81.0 ? 1.0f : 0.0f;
      }
  std::vector<float> free_padded, padded;
  full_scalar.Pad(free, &free_padded);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  Volume x(grid);
  for (float& v : x.data) v = unit(rng);
  full_scalar.Pad(x, &padded);
  const Projector scalar = full_scalar.TrimmedTo(free_padded);
  std::vector<int64_t> targets = ComparedSimdTargets();
  targets.push_back(0);
  for (const int64_t target : targets) {
    RestrictSimdTarget(target);
    options.simd = true;
    const Projector simd = Projector(grid, cameras, options).TrimmedTo(free_padded);
    SCOPED_TRACE(simd.KernelName());
    for (int view = 0; view < simd.num_views(); ++view) {
      ASSERT_EQ(simd.SamplesPerView(view), scalar.SamplesPerView(view));
      const std::size_t num_pixels = std::size_t(simd.width(view)) * simd.height(view);
      std::vector<float> a(num_pixels), b(num_pixels), y(num_pixels);
      scalar.ForwardPadded(padded, view, a.data());
      simd.ForwardPadded(padded, view, b.data());
      ExpectAgreeToRounding(a.data(), b.data(), num_pixels,
                            "forward, view " + std::to_string(view));
      for (std::size_t p = 0; p < num_pixels; ++p) y[p] = unit(rng);
      std::vector<float> back_a(scalar.PaddedSize(), 0.0f), back_b(simd.PaddedSize(), 0.0f);
      scalar.BackwardPadded(y.data(), view, &back_a);
      simd.BackwardPadded(y.data(), view, &back_b);
      ExpectAgreeToRounding(back_a.data(), back_b.data(), back_a.size(),
                            "back, view " + std::to_string(view));
    }
  }
  RestrictSimdTarget(0);
}

// Chord lengths of a partial-volume ball. Two discretization errors remain: the smoothing of
// voxelization plus trilinear interpolation (variance ~h^2/4 per axis) shortens a chord c(r) by
// about h^2/8 * |laplacian c|, which grows without bound towards the rim, and the staircase of
// the voxelized surface seen by oblique rays, measured at up to 0.21 h per ray at 45° (the
// mean over rays is 0.02 h at R = 14 h). So the test keeps rays within 0.5 R of the centre of
// a ball of R = 36 h, whose chords there are >= 62 h: both errors stay below the 0.5 %.
constexpr double kChordTolerance = 0.005;
constexpr double kChordRadiusFraction = 0.5;

void ExpectBallChords(const std::vector<calib::CameraModel>& cameras, const Grid& grid) {
  const double h = grid.voxel_size_m;
  const Eigen::Vector3d centre(0.6 * h, -1.3 * h, 0.4 * h);
  const double radius = 36 * h;
  const Volume ball = BallPhantom(grid, centre, radius, 1.0, 8);
  const Projector projector(grid, cameras);
  for (int view = 0; view < projector.num_views(); ++view) {
    const calib::CameraModel& cam = cameras[view];
    const cv::Mat image = projector.Forward(ball, view);
    int checked = 0;
    for (int v = 0; v < cam.height; ++v)
      for (int u = 0; u < cam.width; ++u) {
        const calib::Ray ray = cam.Unproject(Eigen::Vector2d(u, v));
        const Eigen::Vector3d oc = centre - ray.origin;
        const double miss = (oc - oc.dot(ray.direction) * ray.direction).norm();
        if (miss > kChordRadiusFraction * radius) continue;
        const double t_min = cam.IsOrthographic() ? -1e9 : 0.0;
        const double chord = BallChord(ray.origin, ray.direction, centre, radius, t_min);
        EXPECT_NEAR(image.at<float>(v, u), chord, kChordTolerance * chord)
            << cam.lensmodel << " view " << view << " pixel " << u << "," << v;
        ++checked;
      }
    EXPECT_GT(checked, 100);
  }
}

TEST(Projector, BallChordsOrthographic) {
  const Grid grid = TestGrid(80, 80, 80);
  ExpectBallChords(OrthographicRing(grid, {0, 30, 45, 77}, 1.0), grid);
}

TEST(Projector, BallChordsDistortedPerspective) {
  const Grid grid = TestGrid(80, 80, 80);
  ExpectBallChords(DistortedRing(grid, {0, 45, 110}), grid);
}

// A uniform box: the chord of a ray is its exact slab-clipped length. Rays whose entry and exit
// points lie at least 2 voxels from every edge of the box are compared (near an edge the
// partial-volume staircase dominates, as for the ball).
void ExpectBoxChords(const std::vector<calib::CameraModel>& cameras, const Grid& grid) {
  const double h = grid.voxel_size_m;
  const Eigen::Vector3d lo(-12.3 * h, -10 * h, -9.6 * h), hi(11.7 * h, 10 * h, 8.4 * h);
  const Volume box = BoxPhantom(grid, lo, hi, 1.0);
  const Projector projector(grid, cameras);
  for (int view = 0; view < projector.num_views(); ++view) {
    const calib::CameraModel& cam = cameras[view];
    const cv::Mat image = projector.Forward(box, view);
    int checked = 0;
    for (int v = 0; v < cam.height; ++v)
      for (int u = 0; u < cam.width; ++u) {
        const calib::Ray ray = cam.Unproject(Eigen::Vector2d(u, v));
        double t0 = -1e9, t1 = 1e9;
        for (int a = 0; a < 3; ++a) {
          if (std::abs(ray.direction[a]) < 1e-12) {
            if (ray.origin[a] <= lo[a] || ray.origin[a] >= hi[a]) t1 = t0;  // parallel, outside
            continue;
          }
          double ta = (lo[a] - ray.origin[a]) / ray.direction[a];
          double tb = (hi[a] - ray.origin[a]) / ray.direction[a];
          if (ta > tb) std::swap(ta, tb);
          t0 = std::max(t0, ta);
          t1 = std::min(t1, tb);
        }
        if (t1 <= t0) continue;
        // Distance of a point on the box surface to the nearest edge: the second smallest of
        // its distances to the six faces.
        auto edge_distance = [&](const Eigen::Vector3d& p) {
          std::vector<double> d;
          for (int a = 0; a < 3; ++a) {
            d.push_back(std::abs(p[a] - lo[a]));
            d.push_back(std::abs(p[a] - hi[a]));
          }
          std::sort(d.begin(), d.end());
          return d[1];
        };
        if (edge_distance(ray.origin + t0 * ray.direction) < 2 * h ||
            edge_distance(ray.origin + t1 * ray.direction) < 2 * h)
          continue;
        const double chord = t1 - t0;
        // Rays that clip a corner have chords of a few voxels, where the ~0.03 h error of the
        // faces' partial voxels alone exceeds 0.5 %.
        if (chord < 10 * h) continue;
        EXPECT_NEAR(image.at<float>(v, u), chord, kChordTolerance * chord)
            << cam.lensmodel << " view " << view << " pixel " << u << "," << v;
        ++checked;
      }
    EXPECT_GT(checked, 50);
  }
}

TEST(Projector, BoxChordsOrthographic) {
  const Grid grid = TestGrid(40, 40, 40);
  ExpectBoxChords(OrthographicRing(grid, {0, 20, 45}), grid);
}

TEST(Projector, BoxChordsDistortedPerspective) {
  const Grid grid = TestGrid(40, 40, 40);
  ExpectBoxChords(DistortedRing(grid, {0, 20, 45}), grid);
}

TEST(Projector, RaysMissingTheBoxGiveZero) {
  const Grid grid = TestGrid(10, 10, 10);
  auto cameras = OrthographicRing(grid, {0});
  cameras[0].width = 40;  // imager wider than the box: outer columns miss it
  cameras[0].intrinsics[2] = 19.5;
  const Projector projector(grid, cameras);
  const cv::Mat image = projector.Forward(Volume(grid, 1.0f), 0);
  EXPECT_EQ(image.at<float>(5, 0), 0.0f);
  // A ray that hits crosses the 10 voxels of density 1 (1/m): its line integral is 10 h
  // (float accumulation over 10 voxels: 1e-5 relative, as in test_extremes.cpp).
  constexpr double kLineIntegralTolerance = 1e-5;
  EXPECT_NEAR(image.at<float>(5, 20) / (10 * grid.voxel_size_m), 1.0, kLineIntegralTolerance);
}

// The bar for a well-posed case: 60 views of a smooth phantom reach 35 dB.
constexpr double kWellPosedPsnrDb = 35.0;
// PSART-TV over SART on the piecewise-constant test object: measured 26.58 -> 28.8-28.9 dB for
// tv_weight 0.003-0.01 (softness 0); the bar leaves room for platform rounding.
constexpr double kTvMarginDb = 1.0;
// MART over SART on two views of one Gaussian blob (Mart.TwoViewsOfOneBlobComeBackNearlyWhole):
// measured 53.8 dB against 36.7 (40 sweeps each at relaxation 1); the bar is well below the gap.
constexpr double kMartTwoViewMarginDb = 5.0;

TEST(Sart, WellPosedSixtyViewsReaches35dB) {
  const Grid grid = TestGrid(32, 32, 32);
  const Volume truth = BlobPhantom(grid, RandomBlobs(grid, 6, 3));
  std::vector<double> angles;
  for (int i = 0; i < 60; ++i) angles.push_back(3.0 * i);
  const auto cameras = OrthographicRing(grid, angles, 1.0, true);
  const auto images = RenderFine(grid, cameras, truth);
  const Projector projector(grid, cameras);
  SolverOptions options;
  options.iterations = 30;
  options.relaxation = 0.8;
  SolveReport report;
  const Volume estimate = Solve(projector, images, options, nullptr, &report);
  const double psnr = VolumePsnr(estimate, truth);
  RecordProperty("psnr_db", std::to_string(psnr));
  EXPECT_GE(psnr, kWellPosedPsnrDb);
  ASSERT_GE(report.residual.size(), 2u);
  EXPECT_LT(report.residual.back(), report.residual.front());
}

TEST(Sart, SirtBaselineConverges) {
  const Grid grid = TestGrid(24, 24, 24);
  const Volume truth = BlobPhantom(grid, RandomBlobs(grid, 4, 5));
  std::vector<double> angles;
  for (int i = 0; i < 30; ++i) angles.push_back(6.0 * i);
  const auto cameras = OrthographicRing(grid, angles, 1.0, true);
  const auto images = RenderFine(grid, cameras, truth);
  const Projector projector(grid, cameras);
  SolverOptions options;
  options.method = SolverMethod::kSirt;
  options.iterations = 200;
  options.relaxation = 1.5;
  options.min_relative_change = 0.0;
  SolveReport report;
  const Volume estimate = Solve(projector, images, options, nullptr, &report);
  EXPECT_GE(VolumePsnr(estimate, truth), 30.0);
  EXPECT_LT(report.residual.back(), 0.1 * report.residual.front());
}

// With 3 views the hull only removes voxels that no silhouette supports; on plume-like phantoms
// it must not increase the volume error (the requirement), for orthographic and
// distorted perspective rigs.
TEST(Sart, VisualHullNeverIncreasesErrorWithThreeViews) {
  const Grid grid = TestGrid(32, 40, 32);
  for (int rig = 0; rig < 2; ++rig) {
    const auto cameras = rig == 0 ? OrthographicRing(grid, {0, 45, 90}, 1.0, true)
                                  : DistortedRing(grid, {0, 45, 90});
    for (unsigned seed : {11u, 12u, 13u}) {
      const Volume truth = BlobPhantom(grid, RandomBlobs(grid, 5, seed));
      const auto images = RenderFine(grid, cameras, truth);
      const Projector projector(grid, cameras);
      SolverOptions options;
      options.iterations = 20;
      std::vector<cv::Mat> silhouettes;
      for (const cv::Mat& im : images) silhouettes.push_back(Silhouette(im, {}));
      const std::vector<uint8_t> hull = VisualHull(grid, cameras, silhouettes);
      const Volume plain = Solve(projector, images, options, nullptr, nullptr);
      const Volume hulled = Solve(projector, images, options, &hull, nullptr);
      EXPECT_GE(VolumePsnr(hulled, truth), VolumePsnr(plain, truth))
          << "rig " << rig << " seed " << seed;
    }
  }
}

// An orthographic ring about y with one pixel per voxel puts every ray on a plane of voxel
// centres; sub-rays, half-pixel rows or perspective rays do not.
TEST(Projector, PlaneSeparabilityIsDetected) {
  const Grid grid = TestGrid(20, 24, 20);
  const auto ring = OrthographicRing(grid, {0, 45, 90}, 1.0, true);
  EXPECT_TRUE(Projector(grid, ring).plane_separable());
  EXPECT_FALSE(Projector(grid, ring, {1.0, 2}).plane_separable());
  EXPECT_FALSE(Projector(grid, OrthographicRing(grid, {0, 45, 90}, 1.5, true)).plane_separable());
  EXPECT_FALSE(Projector(grid, DistortedRing(grid, {0, 90})).plane_separable());
  // Every pixel of a separable view is in exactly one plane, or misses the box.
  const Projector projector(grid, ring);
  for (int v = 0; v < projector.num_views(); ++v) {
    std::vector<int> count(std::size_t(projector.width(v)) * projector.height(v), 0);
    for (int py = 0; py < grid.ny + 2; ++py) {
      const Projector::PixelList list = projector.PlanePixels(v, py);
      if (py == 0 || py == grid.ny + 1) {
        EXPECT_EQ(list.begin, list.end);
      }
      for (const int32_t* p = list.begin; p != list.end; ++p) ++count[*p];
    }
    EXPECT_LE(*std::max_element(count.begin(), count.end()), 1);
    EXPECT_GT(std::count(count.begin(), count.end(), 1), 0);
  }
}

// Plane by plane and whole-volume passes run the same arithmetic: SART and SIRT, with and
// without the hull, agree to float rounding and stop at the same sweep.
TEST(Sart, PlaneByPlaneMatchesWholeVolumePasses) {
  const Grid grid = TestGrid(28, 36, 28);
  const auto cameras = OrthographicRing(grid, {0, 45, 90}, 1.0, true);
  const Volume truth = BlobPhantom(grid, RandomBlobs(grid, 5, 21));
  const auto images = RenderFine(grid, cameras, truth);
  const Projector projector(grid, cameras);
  ASSERT_TRUE(projector.plane_separable());
  std::vector<cv::Mat> silhouettes;
  for (const cv::Mat& im : images) silhouettes.push_back(Silhouette(im, {}));
  const std::vector<uint8_t> hull = VisualHull(grid, cameras, silhouettes);
  for (const std::string method : {"sart", "sirt", "mart"}) {
    for (const bool use_hull : {false, true}) {
      SolverOptions options;
      options.method = *ParseSolverMethod(method);
      options.iterations = 25;
      options.min_relative_change = 1e-3;
      SolveReport by_plane, whole;
      const Volume a = Solve(projector, images, options, use_hull ? &hull : nullptr, &by_plane);
      options.plane_by_plane = false;
      const Volume b = Solve(projector, images, options, use_hull ? &hull : nullptr, &whole);
      EXPECT_TRUE(by_plane.plane_by_plane);
      EXPECT_FALSE(whole.plane_by_plane);
      EXPECT_EQ(by_plane.iterations, whole.iterations) << method << " hull " << use_hull;
      double max_diff = 0.0;
      for (std::size_t i = 0; i < a.data.size(); ++i)
        max_diff = std::max(max_diff, double(std::abs(a.data[i] - b.data[i])));
      EXPECT_LE(max_diff, 1e-4 * truth.Max()) << method << " hull " << use_hull;
      ASSERT_EQ(by_plane.residual.size(), whole.residual.size());
      for (std::size_t k = 0; k < whole.residual.size(); ++k)
        EXPECT_NEAR(by_plane.residual[k], whole.residual[k], 1e-5 * whole.residual[0] + 1e-9);
    }
  }
}

// With no TV and an exact data fit (softness 0), PSART-TV's sweep is SART's: z = x, t = the
// SART correction, the accumulator unused.
TEST(PsartTv, WithoutRegularisationItIsSart) {
  const Grid grid = TestGrid(24, 28, 24);
  const auto cameras = OrthographicRing(grid, {0, 45, 90}, 1.0, true);
  const Volume truth = BlobPhantom(grid, RandomBlobs(grid, 4, 31));
  const auto images = RenderFine(grid, cameras, truth);
  const Projector projector(grid, cameras);
  SolverOptions options;
  options.iterations = 15;
  options.min_relative_change = 0.0;
  options.plane_by_plane = false;
  const Volume sart = Solve(projector, images, options, nullptr, nullptr);
  options.method = SolverMethod::kPsartTv;
  options.tv_weight = 0.0;
  options.tv_softness = 0.0;
  SolveReport report;
  const Volume tv = Solve(projector, images, options, nullptr, &report);
  double max_diff = 0.0;
  for (std::size_t i = 0; i < tv.data.size(); ++i)
    max_diff = std::max(max_diff, double(std::abs(tv.data[i] - sart.data[i])));
  EXPECT_LE(max_diff, 1e-5 * truth.Max());
  EXPECT_EQ(report.total_variation.size(), 15u);
}

// On the noisy ball + box, the TV prior lowers the total variation and the volume error
// against plain SART (both with the visual hull), and the residual falls.
TEST(PsartTv, BeatsSartOnAPiecewiseConstantObject) {
  const NoisyBallBox scene;
  const Projector projector(scene.grid, scene.cameras);
  SolverOptions options;
  options.iterations = 40;
  options.min_relative_change = 0.0;
  SolveReport sart_report, tv_report;
  const Volume sart = Solve(projector, scene.images, options, &scene.hull, &sart_report);
  options.method = SolverMethod::kPsartTv;
  options.tv_weight = 0.005;
  options.tv_softness = 0.0;
  const Volume tv = Solve(projector, scene.images, options, &scene.hull, &tv_report);
  const double sart_psnr = VolumePsnr(sart, scene.truth), tv_psnr = VolumePsnr(tv, scene.truth);
  RecordProperty("sart_psnr_db", std::to_string(sart_psnr));
  RecordProperty("tv_psnr_db", std::to_string(tv_psnr));
  EXPECT_GT(tv_psnr, sart_psnr + kTvMarginDb) << "SART " << sart_psnr << " TV " << tv_psnr;
  EXPECT_LT(tv_report.residual.back(), 0.5 * tv_report.residual.front());
  ASSERT_EQ(tv_report.total_variation.size(), 40u);
  // The iterate's TV settles: the last sweeps change it by under 1 %.
  EXPECT_NEAR(tv_report.total_variation[39], tv_report.total_variation[34],
              0.01 * tv_report.total_variation[39]);
}

// The Getreuer baseline (split Bregman) on the same scene: better than SART by the same
// margin, with the residual at the noise level and the TV falling.
TEST(SplitBregmanTv, BeatsSartOnAPiecewiseConstantObject) {
  const NoisyBallBox scene;
  const Projector projector(scene.grid, scene.cameras);
  SolverOptions options;
  options.iterations = 40;
  options.min_relative_change = 0.0;
  const Volume sart = Solve(projector, scene.images, options, &scene.hull, nullptr);
  options.method = SolverMethod::kSplitBregmanTv;
  options.iterations = 30;
  options.tv_weight = 0.002;  // measured best of 0.0005-0.005 here (penalty 0.01, 3 CG steps)
  SolveReport report;
  const Volume tv = Solve(projector, scene.images, options, &scene.hull, &report);
  const double sart_psnr = VolumePsnr(sart, scene.truth), tv_psnr = VolumePsnr(tv, scene.truth);
  RecordProperty("sart_psnr_db", std::to_string(sart_psnr));
  RecordProperty("split_bregman_psnr_db", std::to_string(tv_psnr));
  EXPECT_GT(tv_psnr, sart_psnr + kTvMarginDb) << "SART " << sart_psnr << " split Bregman " << tv_psnr;
  ASSERT_EQ(report.residual.size(), 30u);
  // The first CG steps already fit the data to the noise (2 %); the iterations then trade a
  // little of that fit for a lower TV.
  EXPECT_LT(report.residual.back(), 0.1);
  EXPECT_LT(report.total_variation.back(), report.total_variation.front());
}

// MART's limit on two orthographic views of a plane is the product of their profiles, which is
// a Gaussian blob itself; additive SART spreads each view's residual evenly along its rays and
// leaves a cross. One blob off the axis, from 0 and 90 degrees, rendered finely.
TEST(Mart, TwoViewsOfOneBlobComeBackNearlyWhole) {
  const Grid grid = TestGrid(32, 24, 32);
  // (the grid is centred on the world origin)
  const Volume truth = BlobPhantom(grid, {Blob{1.0, Eigen::Vector3d(0.006, 0.001, -0.004), 0.005}});
  const auto cameras = OrthographicRing(grid, {0, 90}, 1.0, true);
  const auto images = RenderFine(grid, cameras, truth);
  const Projector projector(grid, cameras);
  SolverOptions options;
  options.iterations = 40;
  options.relaxation = 1.0;
  options.min_relative_change = 0.0;
  const Volume sart = Solve(projector, images, options, nullptr, nullptr);
  options.method = SolverMethod::kMart;
  SolveReport report;
  const Volume mart = Solve(projector, images, options, nullptr, &report);
  const double sart_db = VolumePsnr(sart, truth), mart_db = VolumePsnr(mart, truth);
  RecordProperty("sart_db", std::to_string(sart_db));
  RecordProperty("mart_db", std::to_string(mart_db));
  EXPECT_GE(mart_db, sart_db + kMartTwoViewMarginDb);
  EXPECT_GE(*std::min_element(mart.data.begin(), mart.data.end()), 0.0f);
  EXPECT_LT(report.residual.back(), 0.1 * report.residual.front());
  // The mass is the views': a product of positive factors neither creates nor loses it.
  double mass = 0.0, truth_mass = 0.0;
  for (std::size_t i = 0; i < truth.data.size(); ++i)
    mass += mart.data[i], truth_mass += truth.data[i];
  EXPECT_NEAR(mass / truth_mass, 1.0, 0.01);
}

// A start of zeros would stay zero under MART's factors: a warm start is floored, so a voxel
// that the start left empty can still take the data's density.
TEST(Mart, AnEmptyWarmStartStillFillsIn) {
  const Grid grid = TestGrid(20, 16, 20);
  const Volume truth = BlobPhantom(grid, RandomBlobs(grid, 3, 7));
  const auto cameras = OrthographicRing(grid, {0, 45, 90}, 1.0, true);
  const auto images = RenderFine(grid, cameras, truth);
  const Projector projector(grid, cameras);
  SolverOptions options;
  options.method = SolverMethod::kMart;
  options.iterations = 30;
  const Volume cold = Solve(projector, images, options, nullptr, nullptr);
  const Volume zeros(grid);
  const Volume warm = Solve(projector, images, options, nullptr, nullptr, &zeros);
  EXPECT_GT(VolumePsnr(warm, truth), VolumePsnr(cold, truth) - 1.0);
}

// Views with no positive pixel (noisy optical depth of an empty frame, all below 0): no positive
// density fits them, and MART's logs must not turn that into NaN. One positive pixel among them
// still gives a finite volume.
TEST(Mart, NonPositiveViewsGiveZeroNotNaN) {
  const Grid grid = TestGrid(12, 10, 12);
  const auto cameras = OrthographicRing(grid, {0, 90}, 1.0, true);
  const Projector projector(grid, cameras);
  std::vector<cv::Mat> images(2, cv::Mat(cameras[0].height, cameras[0].width, CV_32F,
                                         cv::Scalar(-0.01f)));
  SolverOptions options;
  options.method = SolverMethod::kMart;
  options.iterations = 10;
  const Volume none = Solve(projector, images, options, nullptr, nullptr);
  for (float v : none.data) ASSERT_EQ(v, 0.0f);
  images[0] = images[0].clone();
  images[0].at<float>(5, 6) = 0.02f;
  const Volume one = Solve(projector, images, options, nullptr, nullptr);
  for (float v : one.data) ASSERT_TRUE(std::isfinite(v) && v >= 0.0f);
}

TEST(Sart, ZeroImagesGiveZeroVolume) {
  const Grid grid = TestGrid(16, 16, 16);
  const auto cameras = OrthographicRing(grid, {0, 90});
  const Projector projector(grid, cameras);
  std::vector<cv::Mat> images(2, cv::Mat::zeros(cameras[0].height, cameras[0].width, CV_32F));
  SolveReport report;
  const Volume estimate = Solve(projector, images, {}, nullptr, &report);
  EXPECT_EQ(estimate.Max(), 0.0f);
  EXPECT_EQ(report.stop_reason, "zero_data");
}

}  // namespace
}  // namespace tomofluid::recon
