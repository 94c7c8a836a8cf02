// Novel views in the solve: ring detection, cameras turned about the ring axis, and SART with
// weighted novel views and their silhouettes in the hull.
#include <cmath>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "recon_scenes.hpp"
#include "tomofluid/recon/novel_views.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/sart.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"
#include "tomofluid/recon/visual_hull.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;  // the ground truth: phantoms, rigs, simulator
namespace {

using testing::RenderFine;

constexpr double kDeg = M_PI / 180.0;
// Mean PSNR of the virtual orthographic views against the true orthographic projections, at 3
// and 12 box sizes from the centre (measured: see the test's properties; bars below that).
constexpr double kVirtualPsnrDb[2] = {40.0, 47.0};  // measured 42.6 and 49.8 dB

Grid TestGrid(int nx, int ny, int nz, double h = 0.002) { return Grid::Centred(nx, ny, nz, h); }

TEST(NovelViews, RingIsDetectedAndTurnedCamerasMatchTheRing) {
  Grid grid = TestGrid(20, 24, 20);
  grid.origin_m += Eigen::Vector3d(0.013, -0.004, -0.021);  // axis away from the world origin
  const auto ring_cameras = OrthographicRing(grid, {10, 55, 100}, 1.0, true);
  const OrthographicRingGeometry ring = DetectOrthographicRing(ring_cameras);
  ASSERT_TRUE(ring.valid) << ring.why_not;
  EXPECT_NEAR(ring.angles_rad[1], 55 * kDeg, 1e-12);
  const Eigen::Vector3d centre = grid.origin_m + 0.5 * grid.voxel_size_m * Eigen::Vector3d(20, 24, 20);
  EXPECT_NEAR(ring.axis_x_m, centre.x(), 1e-9);
  EXPECT_NEAR(ring.axis_z_m, centre.z(), 1e-9);
  EXPECT_LT(ring.axis_error_px, 1e-6);
  // Turning camera 0 to a captured angle gives that camera; to 160 degrees, the ring's own.
  const auto reference = OrthographicRing(grid, {160}, 1.0, true);
  for (const auto& [angle, expected] :
       {std::pair{100 * kDeg, ring_cameras[2]}, std::pair{160 * kDeg, reference[0]}}) {
    const calib::CameraModel turned = RingCamera(ring_cameras, ring, angle);
    // Same rays: project the grid corners and centre through both.
    const calib::Pose a = calib::Pose::FromRt(turned.rt_cam_from_world);
    const calib::Pose b = calib::Pose::FromRt(expected.rt_cam_from_world);
    for (const Eigen::Vector3d& p : {centre, grid.origin_m, grid.MaxCorner()}) {
      const Eigen::Vector3d pa = a * p, pb = b * p;
      EXPECT_NEAR(pa.x(), pb.x(), 1e-9);
      EXPECT_NEAR(pa.y(), pb.y(), 1e-9);
    }
    EXPECT_TRUE(Projector(grid, {turned}).plane_separable());
  }
}

TEST(NovelViews, NonRingRigsSayWhy) {
  const Grid grid = TestGrid(16, 16, 16);
  const OrthographicRingGeometry persp = DetectOrthographicRing(PerspectiveRing(grid, {0, 90}));
  EXPECT_FALSE(persp.valid);
  EXPECT_NE(persp.why_not.find("not orthographic"), std::string::npos) << persp.why_not;
  const OrthographicRingGeometry single = DetectOrthographicRing(OrthographicRing(grid, {0}));
  EXPECT_FALSE(single.valid);
  EXPECT_NE(single.why_not.find("axis"), std::string::npos) << single.why_not;
  auto tilted = OrthographicRing(grid, {0, 90});
  tilted[1].rt_cam_from_world[0] += 0.01;  // a small turn about the camera's x axis
  EXPECT_FALSE(DetectOrthographicRing(tilted).valid);
  EXPECT_THROW(MakeNovelViews(tilted, DetectOrthographicRing(tilted), {}, {}, {}),
               std::invalid_argument);
}

// A 0/45/90 ring with novel views every 15 degrees: the captured angles are skipped, every
// novel weight is in (0, 1), the novel silhouettes only shrink the hull, and SART on captured +
// weighted novel views runs to a finite, non-negative result that fits the captured views.
TEST(NovelViews, WeightedNovelViewsInTheSolve) {
  const Grid grid = TestGrid(32, 32, 32);
  const auto cameras = OrthographicRing(grid, {0, 45, 90}, 1.0, true);
  const Volume truth = BlobPhantom(grid, RandomBlobs(grid, 5, 41));
  const Projector fine(grid, cameras, {0.25, 3});
  std::vector<cv::Mat> images, silhouettes;
  for (int v = 0; v < 3; ++v) {
    images.push_back(fine.Forward(truth, v));
    silhouettes.push_back(Silhouette(images.back(), {}));
  }
  const OrthographicRingGeometry ring = DetectOrthographicRing(cameras);
  ASSERT_TRUE(ring.valid) << ring.why_not;
  NovelViewOptions options;
  options.enabled = true;
  options.count = 12;  // 0, 15, ..., 165: 0, 45, 90 captured, 9 novel
  const NovelViewSet novel = MakeNovelViews(cameras, ring, images, silhouettes, options);
  ASSERT_EQ(novel.cameras.size(), 9u);
  for (std::size_t j = 0; j < novel.weights.size(); ++j) {
    EXPECT_GT(novel.weights[j], 0.0);
    EXPECT_LT(novel.weights[j], 1.0);
    EXPECT_EQ(novel.images[j].size(), images[0].size());
  }
  std::vector<calib::CameraModel> all = cameras;
  all.insert(all.end(), novel.cameras.begin(), novel.cameras.end());
  std::vector<cv::Mat> all_silhouettes = silhouettes, all_images = images;
  all_silhouettes.insert(all_silhouettes.end(), novel.silhouettes.begin(), novel.silhouettes.end());
  all_images.insert(all_images.end(), novel.images.begin(), novel.images.end());
  const std::vector<uint8_t> hull3 = VisualHull(grid, cameras, silhouettes);
  const std::vector<uint8_t> hull12 = VisualHull(grid, all, all_silhouettes);
  std::size_t in3 = 0, in12 = 0, outside_but_kept = 0;
  for (std::size_t i = 0; i < hull3.size(); ++i) {
    in3 += hull3[i];
    in12 += hull12[i];
    outside_but_kept += hull12[i] && !hull3[i];
  }
  EXPECT_EQ(outside_but_kept, 0u);
  EXPECT_LT(in12, in3);

  const Projector projector(grid, all);
  SartOptions sart;
  sart.iterations = 20;
  sart.view_weights.assign(3, 1.0);
  sart.view_weights.insert(sart.view_weights.end(), novel.weights.begin(), novel.weights.end());
  SolveReport report;
  const Volume x = SolveSart(projector, all_images, sart, &hull12, &report);
  EXPECT_TRUE(report.plane_by_plane);
  for (float v : x.data) ASSERT_TRUE(std::isfinite(v) && v >= 0.0f);
  EXPECT_LT(report.residual.back(), 0.5 * report.residual.front());
  // Weights of the wrong count are refused up front.
  sart.view_weights.pop_back();
  EXPECT_THROW(SolveSart(projector, all_images, sart, &hull12, nullptr), std::invalid_argument);
}

// Perspective rigs: the captured images resampled onto virtual orthographic views match the
// true orthographic projections of the phantom through the virtual cameras (rendered finely),
// the virtual cameras form a ring at the captured cameras' angles, and a longer lens (smaller
// spread of the rays) matches better.
TEST(NovelViews, VirtualOrthographicViewsOfAPerspectiveRig) {
  const Grid grid = TestGrid(32, 40, 32);
  const Volume truth = BlobPhantom(grid, RandomBlobs(grid, 5, 43));
  double psnr_by_distance[2];
  const double distances[2] = {3.0, 12.0};
  for (int k = 0; k < 2; ++k) {
    PerspectiveRingOptions options;
    options.distance_in_box_sizes = distances[k];
    const auto cameras = PerspectiveRing(grid, {0, 45, 90}, options);
    ASSERT_FALSE(DetectOrthographicRing(cameras).valid);
    const VirtualOrthographicRig rig = MakeVirtualOrthographicRig(cameras, grid);
    ASSERT_EQ(rig.cameras.size(), 3u);
    ASSERT_TRUE(rig.ring.valid) << rig.ring.why_not;
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(rig.ring.angles_rad[c], c * 45.0 * kDeg, 1e-6);
    const std::vector<cv::Mat> captured = RenderFine(grid, cameras, truth);
    const std::vector<cv::Mat> ideal = RenderFine(grid, rig.cameras, truth);
    double psnr = 0.0;
    for (int c = 0; c < 3; ++c) {
      const cv::Mat v = ToVirtualView(rig, c, captured[c]);
      ASSERT_EQ(v.size(), ideal[c].size());
      double peak;
      cv::minMaxLoc(ideal[c], nullptr, &peak);
      psnr += cv::PSNR(v, ideal[c], peak) / 3.0;
    }
    psnr_by_distance[k] = psnr;
    RecordProperty(fmt::format("virtual_psnr_db_distance_{}", distances[k]), std::to_string(psnr));
    RecordProperty(fmt::format("max_obliquity_deg_distance_{}", distances[k]),
                   std::to_string(rig.max_obliquity_deg));
  }
  EXPECT_GT(psnr_by_distance[0], kVirtualPsnrDb[0]) << psnr_by_distance[0];
  EXPECT_GT(psnr_by_distance[1], kVirtualPsnrDb[1]) << psnr_by_distance[1];
  EXPECT_GT(psnr_by_distance[1], psnr_by_distance[0] + 3.0);
  // A camera looking down steeply cannot join a horizontal ring.
  auto steep = PerspectiveRing(grid, {0, 90});
  calib::Pose down = steep[1].CamFromWorld();
  down.rotation = Eigen::AngleAxisd(50.0 * kDeg, Eigen::Vector3d::UnitX()).toRotationMatrix() *
                  down.rotation;  // 50 degrees down
  steep[1].rt_cam_from_world = down.ToRt();
  EXPECT_THROW(MakeVirtualOrthographicRig(steep, grid), std::invalid_argument);
}

}  // namespace
}  // namespace tomofluid::recon
