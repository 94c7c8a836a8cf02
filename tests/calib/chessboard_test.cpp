// Chessboards through mrgingham (issue 13): the board file (Kalibr's checkerboard keys, square
// grids only), the geometry, mrgingham's corners on rendered chessboards against the exact
// truth (RMS, bias, every corner labelled with its own board point), the labelling's documented
// limit (a board rolled by 180 deg), and the corners.vnl cache.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "calib_test_models.hpp"
#include "realistic_boards.hpp"
#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/chessboard.hpp"
#include "tomofluid/calib/detect.hpp"

namespace tomofluid::calib {
namespace {

using testing::ErrorOf;
using testing::TempDir;

// Issue 4's corner targets, the AprilTag path's (rendered_rig_test.cpp): the same for chessboards.
constexpr double kCornerBiasTol_px = 0.02;
constexpr double kCornerRmsTol_px = 0.1;
constexpr double kCrossWindowRms_px = 0.03;
// A corner labelled with the wrong board point is a grid pitch (> 20 px here) off its truth;
// any labelling error shows far above this.
constexpr double kLabelTol_px = 1.0;

Board TenByTen() {
  Board board;
  board.type = BoardType::kChessboard;
  board.corner_cols = board.corner_rows = 10;
  board.square_size_m = 0.02;
  return board;
}

std::string WriteFile(const TempDir& dir, const std::string& name, const std::string& text) {
  const std::string path = dir / name;
  std::ofstream(path) << text;
  return path;
}

TEST(Chessboard, BoardFileHasKalibrCheckerboardKeysAndRoundTrips) {
  const Board board =
      LoadBoard(std::string(TOMOFLUID_SOURCE_DIR) + "/configs/boards/chessboard_10x10_20mm.yaml");
  EXPECT_EQ(board.type, BoardType::kChessboard);
  EXPECT_EQ(board.corner_cols, 10);
  EXPECT_EQ(board.corner_rows, 10);
  EXPECT_EQ(board.square_size_m, 0.02);
  EXPECT_EQ(board.Summary(), "chessboard 10x10 squareSize=0.02");

  TempDir dir("chessboard_file");
  SaveBoard(board, dir / "saved.yaml");
  const Board back = LoadBoard(dir / "saved.yaml");
  EXPECT_EQ(back.Summary(), board.Summary());

  // Kalibr's own spelling of the type, as its checkerboard target files have it.
  const Board kalibr = LoadBoard(WriteFile(dir, "kalibr.yaml",
                                           "target_type: 'checkerboard'\ntargetCols: 7\n"
                                           "targetRows: 7\nrowSpacingMeters: 0.03\n"
                                           "colSpacingMeters: 0.03\n"));
  EXPECT_EQ(kalibr.Summary(), "chessboard 7x7 squareSize=0.03");
}

TEST(Chessboard, BoardFileRejectsWhatMrginghamCannotFindInOneLineNamingTheFile) {
  TempDir dir("chessboard_reject");
  const auto error_of = [&](const std::string& name, const std::string& text) {
    const std::string path = WriteFile(dir, name, text);
    const std::string error = ErrorOf([&] { LoadBoard(path); });
    EXPECT_NE(error.find(path), std::string::npos) << error;
    EXPECT_EQ(error.find('\n'), std::string::npos) << error;
    return error;
  };
  // OpenCV's classic 9 x 6 board: not square.
  const std::string non_square = error_of(
      "nine_by_six.yaml", "target_type: chessboard\ntargetCols: 9\ntargetRows: 6\n"
                          "rowSpacingMeters: 0.025\ncolSpacingMeters: 0.025\n");
  EXPECT_NE(non_square.find("targetRows: 6 with targetCols = 9"), std::string::npos) << non_square;
  EXPECT_NE(non_square.find("square N x N"), std::string::npos) << non_square;
  const std::string rectangles = error_of(
      "rectangles.yaml", "target_type: chessboard\ntargetCols: 8\ntargetRows: 8\n"
                         "rowSpacingMeters: 0.025\ncolSpacingMeters: 0.03\n");
  EXPECT_NE(rectangles.find("colSpacingMeters"), std::string::npos) << rectangles;
  const std::string tiny = error_of("tiny.yaml", "target_type: chessboard\ntargetCols: 2\n"
                                                 "targetRows: 2\nrowSpacingMeters: 0.02\n"
                                                 "colSpacingMeters: 0.02\n");
  EXPECT_NE(tiny.find(">= 3"), std::string::npos) << tiny;
  const std::string size = error_of("size.yaml", "target_type: chessboard\ntargetCols: 5\n"
                                                 "targetRows: 5\nrowSpacingMeters: -0.02\n"
                                                 "colSpacingMeters: -0.02\n");
  EXPECT_NE(size.find("rowSpacingMeters"), std::string::npos) << size;
  // A tag key on a chessboard is unknown.
  const std::string unknown = error_of("unknown.yaml", "target_type: chessboard\ntargetCols: 5\n"
                                                       "targetRows: 5\nrowSpacingMeters: 0.02\n"
                                                       "colSpacingMeters: 0.02\ntagSize: 0.02\n");
  EXPECT_NE(unknown.find("tagSize"), std::string::npos) << unknown;
}

TEST(Chessboard, GeometryAndPattern) {
  const Board board = TenByTen();
  EXPECT_EQ(board.Check(), "");
  EXPECT_EQ(board.NumTags(), 0);
  EXPECT_EQ(board.NumCorners(), 100);
  EXPECT_EQ(board.GridWidth(), 10);
  EXPECT_TRUE(board.HasTag(0));
  EXPECT_TRUE(board.HasTag(99));
  EXPECT_FALSE(board.HasTag(100));
  for (int index = 0; index < board.NumCorners(); ++index) {
    int id = -1, corner = -1;
    board.CornerOfIndex(index, &id, &corner);
    ASSERT_EQ(id, index);
    ASSERT_EQ(corner, 0);
    ASSERT_EQ(board.CornerIndex(id, corner), index);
  }
  EXPECT_TRUE(board.CornerPoint(0, 0).isApprox(Eigen::Vector3d::Zero()));
  EXPECT_TRUE(board.CornerPoint(13, 0).isApprox(Eigen::Vector3d(0.06, 0.02, 0)));
  // Every inner corner is an X-junction: black on one diagonal, white on the other; the
  // bottom-left square (left of and below corner 0) is black.
  const BoardPattern pattern(board);
  constexpr double d = 0.005;
  for (int index = 0; index < board.NumCorners(); ++index) {
    const Eigen::Vector3d p = board.CornerPoint(index, 0);
    const double lower_left = pattern.Reflectance(p.x() - d, p.y() - d);
    ASSERT_EQ(pattern.Reflectance(p.x() + d, p.y() + d), lower_left) << index;
    ASSERT_EQ(pattern.Reflectance(p.x() + d, p.y() - d), 1 - lower_left) << index;
    ASSERT_EQ(pattern.Reflectance(p.x() - d, p.y() + d), 1 - lower_left) << index;
  }
  EXPECT_EQ(pattern.Reflectance(-d, -d), 0.0);
  EXPECT_EQ(pattern.BlackRects().size(), 61u);  // of 11 x 11 squares
  // White paper beyond the outer squares, nothing beyond the extent.
  EXPECT_EQ(pattern.Reflectance(-0.02 - d, 0.1), 1.0);
  EXPECT_EQ(pattern.Reflectance(-0.04 - d, 0.1), -1.0);
}

// A chessboard of 10 x 10 inner corners (0.26 m with its margin) 0.6 m in front of a 1024 x 1024
// camera, like the AprilTag tests' boards; blur 0.7 px, noise sigma 2 gray levels.
struct View {
  double tilt_x_deg, tilt_y_deg;
  Eigen::Vector3d centre;
};
const View kViews[] = {
    {0, 0, {0.0, 0.0, 0.6}},        {25, 0, {0.05, -0.03, 0.6}},   {0, 35, {-0.06, 0.02, 0.65}},
    {-30, 20, {0.08, 0.07, 0.7}},   {20, -40, {-0.09, -0.08, 0.55}}, {45, 10, {0.0, 0.1, 0.6}},
    {-15, -55, {0.1, -0.05, 0.7}},  {10, 60, {-0.02, 0.0, 0.65}},
};

BoardRenderOptions TestRender(uint64_t seed) {
  BoardRenderOptions render;
  render.supersample = 2;
  render.blur_sigma_px = 0.7;
  render.noise_sigma = 2.0;
  render.seed = seed;
  return render;
}

TEST(Chessboard, MrginghamFindsRenderedBoardsWithIssueCornerAccuracy) {
  const Board board = TenByTen();
  const auto start = std::chrono::steady_clock::now();
  for (bool distorted : {false, true}) {
    const CameraModel camera = test::BoardCamera(distorted);
    SCOPED_TRACE(camera.name);
    const RayBundle rays = ComputeRays(camera, 1);
    long corners = 0, levels_found = 0;
    double sum_sq = 0, max_px = 0;
    Eigen::Vector2d bias = Eigen::Vector2d::Zero();
    int seed = 1;
    for (const View& v : kViews) {
      const Pose world_from_board = BoardFacingCamera(board, v.tilt_x_deg, v.tilt_y_deg, v.centre);
      const RenderedBoard rendered =
          RenderChessboard(board, camera, rays, world_from_board, TestRender(seed++));
      ASSERT_EQ(rendered.corners.size(), 100u) << "the whole board is in view";
      const BoardDetection detection = DetectBoard(board, rendered.image);
      ASSERT_EQ(detection.corners.size(), 100u)
          << "tilt " << v.tilt_x_deg << " / " << v.tilt_y_deg << " deg: board not found";
      ++levels_found;
      for (size_t i = 0; i < detection.corners.size(); ++i) {
        const TagCorner& c = detection.corners[i];
        ASSERT_EQ(c.tag_id, rendered.corners[i].tag_id);  // both in index order
        const Eigen::Vector2d e = c.pixel - rendered.corners[i].pixel;
        ASSERT_LT(e.norm(), kLabelTol_px) << "corner " << c.tag_id << " labelled wrongly";
        bias += e;
        sum_sq += e.squaredNorm();
        max_px = std::max(max_px, e.norm());
        ++corners;
      }
    }
    bias /= static_cast<double>(corners);
    const double rms_px = std::sqrt(sum_sq / (2.0 * corners));
    std::printf("%s: %ld views, %ld corners, bias %+.4f %+.4f px, RMS %.4f px, max %.3f px\n",
                camera.name.c_str(), levels_found, corners, bias.x(), bias.y(), rms_px, max_px);
    EXPECT_LT(std::abs(bias.x()), kCornerBiasTol_px);
    EXPECT_LT(std::abs(bias.y()), kCornerBiasTol_px);
    EXPECT_LT(rms_px, kCornerRmsTol_px);
    // With the cross window (ChessboardDetectOptions::cross_window) well inside it: measured
    // 0.0144 / 0.0141 px (mrgingham's own corners: 0.0802 / 0.0788).
    EXPECT_LT(rms_px, kCrossWindowRms_px);
  }
  std::printf("rendered and detected in %.1f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
}

// The table of docs/BENCHMARKS.md ("Chessboards through mrgingham"): mrgingham's corners with
// and without the tool's preprocessing, on the same rendered views (OPENCV8 camera), printed.
// Asserted: the default finds every board (without the blur, mrgingham misses some) and every
// variant labels every corner it reports right; the accuracy is measured, not required (the
// default's targets are checked above).
TEST(Chessboard, PreprocessingVariantsMeasured) {
  const Board board = TenByTen();
  const CameraModel camera = test::BoardCamera(true);
  const RayBundle rays = ComputeRays(camera, 1);
  std::vector<RenderedBoard> views;
  int seed = 1;
  for (const View& v : kViews) {
    views.push_back(RenderChessboard(board, camera, rays,
                                     BoardFacingCamera(board, v.tilt_x_deg, v.tilt_y_deg, v.centre),
                                     TestRender(seed++)));
  }
  struct Variant {
    const char* name;
    ChessboardDetectOptions options;
  };
  std::vector<Variant> variants(5);
  variants[0].name = "default (CLAHE, blur radius 1; without CLAHE where that finds none; the cross window)";
  variants[1].name = "no CLAHE";
  variants[1].options.clahe = false;
  variants[2].name = "CLAHE, no blur";
  variants[2].options.blur_radius_px = 0;
  variants[2].options.retry_without_clahe = false;
  variants[3].name = "no CLAHE, no blur";
  variants[3].options.clahe = false;
  variants[3].options.blur_radius_px = 0;
  variants[4].name = "default preprocessing, mrgingham's corners (no cross window)";
  variants[4].options.cross_window = false;
  std::vector<double> rms(variants.size());
  for (const Variant& variant : variants) {
    long corners = 0;
    int found = 0;
    double sum_sq = 0, max_px = 0;
    Eigen::Vector2d bias = Eigen::Vector2d::Zero();
    const auto start = std::chrono::steady_clock::now();
    for (const RenderedBoard& r : views) {
      const BoardDetection d = DetectChessboard(board, r.image, variant.options);
      if (d.corners.empty()) continue;
      ASSERT_EQ(d.corners.size(), 100u) << variant.name;
      ++found;
      for (size_t i = 0; i < d.corners.size(); ++i) {
        const Eigen::Vector2d e = d.corners[i].pixel - r.corners[i].pixel;
        ASSERT_LT(e.norm(), kLabelTol_px) << variant.name;
        bias += e;
        sum_sq += e.squaredNorm();
        max_px = std::max(max_px, e.norm());
        ++corners;
      }
    }
    const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / views.size();
    if (&variant == &variants[0]) {
      EXPECT_EQ(found, static_cast<int>(views.size()));
    }
    bias /= static_cast<double>(std::max(1L, corners));
    rms[&variant - variants.data()] = std::sqrt(sum_sq / (2.0 * std::max(1L, corners)));
    std::printf("| %s | %d of %zu | %+.4f, %+.4f | %.4f | %.3f | %.0f |\n", variant.name, found,
                views.size(), bias.x(), bias.y(), rms[&variant - variants.data()], max_px, ms);
  }
  // The cross window at mrgingham's corners: measured 0.0141 against 0.0788 px RMS.
  EXPECT_LT(rms[0], 0.5 * rms[4]);
}

// Issue 13's realistic renders with a chessboard (tests/calib/realistic_boards.hpp: the
// phone-like 1632 x 1224 camera, sensor noise, the conditions' blur, JPEG, tilt, light and
// tone curve; the 10 x 10 board ~65 % of the image height, squares ~70 px): RMS of the error
// norm and |mean bias| of the cross window's corners within the issue's targets (<= 0.05 px at
// blur 1.5, <= 0.1 px at blur 3 with JPEG 85, bias < 0.02 px), and below mrgingham's own.
TEST(Chessboard, RealisticRendersMeetTheIssueTargets) {
  const Board board = TenByTen();
  const CameraModel camera = test::RealisticCamera(1632, 1224);
  const RayBundle rays = ComputeRays(camera, 1);
  const std::vector<test::RealisticCondition> conditions = {
      {"blur 1.5 JPEG 85", 1.5, 85},
      {"blur 3 JPEG 85", 3.0, 85},
      {"blur 1.5 JPEG 85 tilt 60", 1.5, 85, 60.0},
      {"blur 1.5 JPEG 85 tilt 70", 1.5, 85, 70.0},
      {"blur 3 JPEG 85 tilt 60", 3.0, 85, 60.0},
      {"blur 3 JPEG 85 light 4:1", 3.0, 85, 20.0, 4.0},
      {"blur 1.5 JPEG 85 tone_gamma 2.2", 1.5, 85, 20.0, 1.0, 0, 2.2},
  };
  ChessboardDetectOptions mrgingham_only;
  mrgingham_only.cross_window = false;
  uint64_t seed = 40;
  for (const test::RealisticCondition& condition : conditions) {
    SCOPED_TRACE(condition.name);
    test::CornerErrors cross, own;
    for (const Pose& pose : test::RealisticPoses(board, camera, condition.tilt_deg, 2)) {
      const RenderedBoard r = RenderChessboard(board, camera, rays, pose,
                                               test::RealisticRenderOptions(condition, seed++));
      ASSERT_EQ(r.corners.size(), 100u);
      const BoardDetection d = DetectChessboard(board, r.image);
      ASSERT_EQ(d.corners.size(), 100u) << "board not found";
      test::AddErrors(d, r.corners, &cross);
      test::AddErrors(DetectChessboard(board, r.image, mrgingham_only), r.corners, &own);
    }
    std::printf("%-32s cross window: RMS %.4f px, |bias| %.4f px, max %.3f px (%ld corners, %ld "
                "off); mrgingham's: RMS %.4f px\n",
                condition.name.c_str(), cross.Rms(), cross.Bias().norm(), cross.max, cross.corners,
                cross.wrong, own.Rms());
    EXPECT_EQ(cross.wrong, 0);
    EXPECT_LT(cross.Rms(), condition.blur_sigma_px > 2 ? 0.1 : 0.05);
    EXPECT_LT(cross.Bias().norm(), 0.02);
    EXPECT_LT(cross.Rms(), own.Rms());
  }
}

// The documented limit: mrgingham labels from the image's top-left, so a board rolled by 180 deg
// in the image gets every corner's label point-mirrored (index k -> N^2 - 1 - k), and a board
// rolled by 90 deg one rotated by a quarter turn. Nothing in a square chessboard tells them
// apart; the user keeps the board upright (docs/calibration.md, "Chessboards").
TEST(Chessboard, RolledBoardGetsTheRotatedLabels) {
  const Board board = TenByTen();
  const CameraModel camera = test::BoardCamera(false);
  Pose world_from_board = BoardFacingCamera(board, 10, 15, {0.0, 0.0, 0.6});
  const Eigen::Vector4d e = board.Extent_m();
  const Eigen::Vector3d centre_board(0.5 * (e[0] + e[1]), 0.5 * (e[2] + e[3]), 0);
  const Eigen::Vector3d centre_world = world_from_board * centre_board;
  // Roll about the board's own normal through its centre.
  world_from_board.rotation =
      world_from_board.rotation * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  world_from_board.translation = centre_world - world_from_board.rotation * centre_board;
  const RenderedBoard rendered =
      RenderChessboard(board, camera, ComputeRays(camera, 1), world_from_board, TestRender(5));
  ASSERT_EQ(rendered.corners.size(), 100u);
  const BoardDetection detection = DetectBoard(board, rendered.image);
  ASSERT_EQ(detection.corners.size(), 100u);
  for (const TagCorner& c : detection.corners) {
    const Eigen::Vector2d truth = rendered.corners[99 - c.tag_id].pixel;
    ASSERT_LT((c.pixel - truth).norm(), kLabelTol_px) << c.tag_id;
  }
}

TEST(Chessboard, NoBoardOrACutBoardGivesNoCorners) {
  const Board board = TenByTen();
  const CameraModel camera = test::BoardCamera(false);
  const RayBundle rays = ComputeRays(camera, 1);
  // Half the board out of the image: mrgingham reports whole grids only.
  const RenderedBoard cut = RenderChessboard(
      board, camera, rays, BoardFacingCamera(board, 0, 0, {0.2, 0.0, 0.6}), TestRender(3));
  ASSERT_GT(cut.corners.size(), 20u);
  ASSERT_LT(cut.corners.size(), 100u);
  EXPECT_TRUE(DetectBoard(board, cut.image).corners.empty());
  EXPECT_TRUE(DetectBoard(board, cv::Mat(480, 640, CV_8UC1, cv::Scalar(128))).corners.empty());
  // A 5 x 5 board is not found as a 10 x 10 one: gridn is the board file's.
  Board small = board;
  small.corner_cols = small.corner_rows = 5;
  const RenderedBoard five = RenderChessboard(
      small, camera, rays, BoardFacingCamera(small, 0, 0, {0.0, 0.0, 0.5}), TestRender(4));
  EXPECT_TRUE(DetectBoard(board, five.image).corners.empty());
  EXPECT_EQ(DetectBoard(small, five.image).corners.size(), 25u);
}

TEST(Chessboard, CornersVnlHasOneRowPerInnerCornerInBoardOrder) {
  const Board board = TenByTen();
  const CameraModel camera = test::BoardCamera(true);
  const RenderedBoard rendered =
      RenderChessboard(board, camera, ComputeRays(camera, 1),
                       BoardFacingCamera(board, 20, 10, {0.0, 0.0, 0.6}), TestRender(9));
  std::vector<ImageCorners> images = {{"cam0/000.png", DetectBoard(board, rendered.image)},
                                      {"cam0/001.png", BoardDetection{}}};
  ASSERT_EQ(images[0].detection.corners.size(), 100u);
  TempDir dir("chessboard_vnl");
  WriteCornersVnl(board, images, dir / "corners.vnl");
  std::ifstream file(dir / "corners.vnl");
  std::string line;
  std::vector<std::string> rows;
  while (std::getline(file, line)) rows.push_back(line);
  ASSERT_EQ(rows.size(), 2u + 100u + 1u);
  EXPECT_EQ(rows[0], "# filename x y level");
  EXPECT_EQ(rows[1], "## board: chessboard 10x10 squareSize=0.02");
  // Row 2 + i is board point i (bottom-left first, x fastest), at level 0.
  for (int i : {0, 9, 10, 99}) {
    std::istringstream fields(rows[2 + i]);
    std::string name, level;
    double x = 0, y = 0;
    fields >> name >> x >> y >> level;
    EXPECT_EQ(name, "cam0/000.png");
    EXPECT_EQ(level, "0");
    EXPECT_LT((Eigen::Vector2d(x, y) - rendered.corners[i].pixel).norm(), kLabelTol_px) << i;
  }
  EXPECT_EQ(rows.back(), "cam0/001.png - - -");
  const std::vector<ImageCorners> back = ReadCornersVnl(board, dir / "corners.vnl");
  ASSERT_EQ(back.size(), 2u);
  ASSERT_EQ(back[0].detection.corners.size(), 100u);
  for (size_t i = 0; i < 100; ++i) {
    EXPECT_EQ(back[0].detection.corners[i].tag_id, images[0].detection.corners[i].tag_id);
    EXPECT_EQ(back[0].detection.corners[i].pixel, images[0].detection.corners[i].pixel);
  }
  EXPECT_TRUE(back[1].detection.corners.empty());
}

}  // namespace
}  // namespace tomofluid::calib
