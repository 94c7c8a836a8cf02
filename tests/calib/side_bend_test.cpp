// calib::MeasureSideBend and CurvedSidesPay: how much a solved lens bends the tag sides, which
// `calib solve --sides auto` chooses the corner refinement's sides by.
#include <gtest/gtest.h>

#include "rig_scene.hpp"
#include "tomofluid/calib/side_bend.hpp"

namespace tomofluid::calib {
namespace {

// A solve result holding `cameras` and the board poses, with every tag whose four corners
// project into a camera's imager as that camera's view of the pose.
struct Scene {
  RigSolveResult result;
  std::vector<RigView> views;
};

Scene MakeScene(const Board& board, const std::vector<CameraModel>& cameras,
                const std::vector<Pose>& world_from_board) {
  Scene scene;
  scene.result.rig.cameras = cameras;
  for (size_t t = 0; t < world_from_board.size(); ++t) {
    scene.result.rt_world_from_board.push_back(world_from_board[t].ToRt());
    for (size_t c = 0; c < cameras.size(); ++c) {
      RigView view{static_cast<int>(c), static_cast<int>(t), "", {}};
      for (int tag = 0; tag < board.NumTags(); ++tag) {
        std::vector<TagCorner> corners;
        for (int k = 0; k < 4; ++k) {
          Eigen::Vector2d q;
          if (cameras[c].Project(world_from_board[t] * board.CornerPoint(tag, k), &q) &&
              q.x() >= 0 && q.y() >= 0 && q.x() < cameras[c].width && q.y() < cameras[c].height) {
            corners.push_back({tag, k, q});
          }
        }
        if (corners.size() == 4) view.corners.insert(view.corners.end(), corners.begin(), corners.end());
      }
      scene.views.push_back(view);
    }
  }
  return scene;
}

CameraModel Scaled(CameraModel camera, double distortion_scale) {
  for (size_t i = 4; i < camera.intrinsics.size(); ++i) camera.intrinsics[i] *= distortion_scale;
  return camera;
}

TEST(SideBend, ZeroForPinholeGrowingWithDistortion) {
  const Board board = test::Grid();
  const CameraModel distorted = test::BoardCamera(true);
  const std::vector<CameraModel> cameras = {test::BoardCamera(false), distorted,
                                            Scaled(distorted, 2.0)};
  const Scene scene = MakeScene(board, cameras, test::BoardPoses(board, 6));
  const std::vector<SideBend> bends = MeasureSideBend(board, scene.result, scene.views);
  ASSERT_EQ(bends.size(), 3u);
  for (const SideBend& b : bends) {
    std::printf("bend %.6f px RMS, %.6f max over %ld sides\n", b.rms_px, b.max_px, b.sides);
    EXPECT_GT(b.sides, 4 * 6 * 10);  // most of the 35 tags in each of the 6 views
  }
  // A pinhole images a straight side as a straight segment.
  EXPECT_LT(bends[0].max_px, 1e-9);
  // Moderate distortion (k1 -0.12 at f 1150 px) bends 48 px sides by about a hundredth of a
  // pixel RMS (measured 0.010, 0.043 at most); the bend is linear in small distortion terms.
  EXPECT_GT(bends[1].rms_px, 0.005);
  EXPECT_LT(bends[1].rms_px, 0.2);
  EXPECT_GE(bends[1].max_px, bends[1].rms_px);
  EXPECT_NEAR(bends[2].rms_px / bends[1].rms_px, 2.0, 0.15);
  std::string reason;
  EXPECT_FALSE(CurvedSidesPay(bends[0], &reason));
  EXPECT_NE(reason.find("sides straight: the lens bends them by 0.0000 px RMS"), std::string::npos)
      << reason;
  EXPECT_TRUE(CurvedSidesPay(bends[1], &reason));
  EXPECT_EQ(reason.rfind("sides curved: ", 0), 0u) << reason;
}

TEST(SideBend, OnlyFullySeenTagsOfPosedBoardsCount) {
  const Board board = test::Grid();
  const std::vector<CameraModel> cameras = {test::BoardCamera(true)};
  Scene scene = MakeScene(board, cameras, test::BoardPoses(board, 2));
  const long all = MeasureSideBend(board, scene.result, scene.views)[0].sides;
  // A tag with three corners has no side to measure... (drop one corner of the first view)
  scene.views[0].corners.erase(scene.views[0].corners.begin());
  EXPECT_EQ(MeasureSideBend(board, scene.result, scene.views)[0].sides, all - 4);
  // ...nor a board pose no camera solved (NaN).
  scene.result.rt_world_from_board[1].fill(NAN);
  const long first_only = MeasureSideBend(board, scene.result, scene.views)[0].sides;
  EXPECT_EQ(first_only, static_cast<long>(scene.views[0].corners.size() / 4) * 4);
  // No tags at all: nothing measured, and straight sides.
  scene.views.clear();
  const SideBend none = MeasureSideBend(board, scene.result, scene.views)[0];
  EXPECT_EQ(none.sides, 0);
  std::string reason;
  EXPECT_FALSE(CurvedSidesPay(none, &reason));
  EXPECT_NE(reason.find("no fully seen tag"), std::string::npos) << reason;
}

}  // namespace
}  // namespace tomofluid::calib
