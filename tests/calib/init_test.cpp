// The rig solve's first stage: focal lengths from homographies and board poses by PnP, on
// rendered boards with known cameras and poses.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "calib_test_models.hpp"
#include "test_checks.hpp"
#include "tomofluid/calib/board_render.hpp"
#include "tomofluid/calib/detect.hpp"
#include "tomofluid/calib/init.hpp"

namespace tomofluid::calib {
namespace {

using testing::ErrorOf;

Board OurGrid() {
  Board board;
  board.tag_cols = 7, board.tag_rows = 5, board.tag_size_m = 0.025;
  return board;
}

struct Views {
  std::vector<BoardView> views;
  std::vector<Pose> cam_from_board;  // truth (camera at the world origin)
};

Views RenderViews(const Board& board, const CameraModel& camera) {
  const RayBundle rays = ComputeRays(camera, 1);
  BoardRenderOptions render;
  render.blur_sigma_px = 0.7;
  render.noise_sigma = 2.0;
  const struct {
    double tx, ty;
    Eigen::Vector3d centre;
  } scenes[] = {{30, 0, {0.02, -0.01, 0.6}}, {0, 40, {-0.03, 0.02, 0.65}}, {-35, 25, {0.0, 0.03, 0.55}},
                {20, -30, {0.05, 0.0, 0.6}}};
  Views out;
  for (const auto& s : scenes) {
    const Pose world_from_board = BoardFacingCamera(board, s.tx, s.ty, s.centre);
    const RenderedBoard r = RenderBoard(board, camera, rays, world_from_board, render);
    out.views.push_back(MakeBoardView(board, DetectBoard(board, r.image)));
    out.cam_from_board.push_back(camera.CamFromWorld() * world_from_board);
  }
  return out;
}

double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180.0 / 3.14159265358979323846;
}

TEST(Init, PinholeSeedFromHomographies) {
  const CameraModel camera = test::BoardCamera(false);
  const Views v = RenderViews(OurGrid(), camera);
  const PinholeSeed seed = SeedPinhole(v.views, camera.width, camera.height);
  std::printf("pinhole seed: fx %.2f fy %.2f (true 1150, 1152.5), reprojection RMS %.3f px\n",
              seed.fx, seed.fy, seed.rms_reprojection_px);
  // The principal point is assumed at the centre (0.2 and 1.1 px off here); measured: fx, fy
  // within 0.003 % and 0.011 %, reprojection RMS 0.034 px. Bounds: 0.1 % and 0.2 px, loose
  // enough for a seed, tight enough to catch a wrong constraint or scaling.
  EXPECT_NEAR(seed.fx, 1150.0, 0.001 * 1150.0);
  EXPECT_NEAR(seed.fy, 1152.5, 0.001 * 1152.5);
  EXPECT_LT(seed.rms_reprojection_px, 0.2);
  ASSERT_EQ(seed.rt_cam_from_board.size(), v.views.size());
  for (size_t i = 0; i < v.views.size(); ++i) {
    const Pose p = Pose::FromRt(seed.rt_cam_from_board[i]);
    EXPECT_LT(AngleDeg(p.rotation, v.cam_from_board[i].rotation), 0.1) << i;
    EXPECT_LT((p.translation - v.cam_from_board[i].translation).norm(), 0.001) << i;  // 1 mm
  }
}

// With the true lens model, PnP through the model's unprojection recovers each pose closely:
// ~0.03 px corner noise on a 300 mm board at 0.6 m. Measured: <= 0.003 deg, <= 0.027 mm.
TEST(Init, BoardPoseThroughTheLensModel) {
  const CameraModel camera = test::BoardCamera(true);
  const Views v = RenderViews(OurGrid(), camera);
  for (size_t i = 0; i < v.views.size(); ++i) {
    const Pose p = Pose::FromRt(EstimateBoardPose(camera, v.views[i]));
    const double angle = AngleDeg(p.rotation, v.cam_from_board[i].rotation);
    const double shift = (p.translation - v.cam_from_board[i].translation).norm();
    std::printf("view %zu: rotation error %.4f deg, translation error %.3f mm\n", i, angle, shift * 1e3);
    EXPECT_LT(angle, 0.05) << i;
    EXPECT_LT(shift, 0.0005) << i;
  }
}

TEST(Init, ErrorsSayWhy) {
  EXPECT_EQ(ErrorOf([] { SeedPinhole({}, 1024, 1024); }),
            "0 board view(s) with >= 8 corners (expected >= 2 to initialise the focal length)");
  CameraModel ortho = test::BoardCamera(false);
  ortho.lensmodel = kOrthographic;
  EXPECT_NE(ErrorOf([&] { EstimateBoardPose(ortho, BoardView{}); }).find("orthographic"),
            std::string::npos);
}

}  // namespace
}  // namespace tomofluid::calib
