// Issue 13: corner refinement on realistic renders (tests/calib/realistic_boards.hpp: blur,
// JPEG, sensor noise, uneven light, a monitor grid, both layouts) against the renderer's exact
// corners. First the failure the issue found on phone photographs, reproduced (Kalibr spacing
// 0.3, blur 3 px, JPEG 85: the earlier refiner's corners are off by several tenths of a pixel),
// then the targets: RMS <= 0.05 px at blur <= 1.5 px, <= 0.1 px at blur 3 px with JPEG 85,
// |mean bias| < 0.02 px, for both layouts. Two 2 MP views per case keep the test short (the
// smaller 1.2 MP images left aruco one Kalibr tag at blur 3 px); the benchmark
// (docs/BENCHMARKS.md) runs the same scenes with more views, more conditions, 2-12 MP.
#include <cmath>
#include <cstdio>
#include <string>
#include <tuple>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "realistic_boards.hpp"
#include "tomofluid/calib/board_render.hpp"
#include "tomofluid/calib/detect.hpp"

namespace tomofluid::calib {
namespace {

using test::CornerErrors;
using test::RealisticCondition;

// Issue 13's targets.
constexpr double kRmsSharp_px = 0.05;    // blur sigma <= 1.5 px
constexpr double kRmsBlur3_px = 0.1;     // blur sigma 3 px with JPEG 85
constexpr double kMaxBias_px = 0.02;     // |mean (detected - true)|, and its outward part
constexpr double kToneCurveRms_px = 0.08;  // blur 1.5 px, JPEG 85, tone_gamma 1.5
constexpr double kBlur4Rms_px = 0.15;      // blur 4 px (no target in the issue; measured 0.10)
// Below this the earlier refiner counts as failing the case: it measured 0.29 px RMS
// (aprilgrid) and 0.30 px (apriltag_grid) there; a test that kept passing with it would not
// be testing the failure.
constexpr double kFailureRms_px = 0.15;

// Board-guided completion: of the corners in view, at blur 3 px (measured: 280 of 280; aruco
// alone 100).
constexpr double kCompletedFraction = 0.97;

constexpr int kWidth = 1632, kHeight = 1224;
constexpr int kViews = 2;

// Renders the condition's views and detects them with `options`.
CornerErrors Measure(const Board& board, const RealisticCondition& condition,
                     const DetectOptions& options) {
  const CameraModel camera = test::RealisticCamera(kWidth, kHeight);
  const RayBundle rays = ComputeRays(camera, 1);
  CornerErrors errors;
  const std::vector<Pose> poses = test::RealisticPoses(board, camera, condition.tilt_deg, kViews);
  for (size_t v = 0; v < poses.size(); ++v) {
    const RenderedBoard r =
        RenderBoard(board, camera, rays, poses[v], test::RealisticRenderOptions(condition, 7 + v));
    test::AddErrors(DetectBoard(board, r.image, options), r.corners, &errors);
  }
  std::printf("%-14s %-26s corners %4ld (%ld off)  bias (%+.4f, %+.4f) px  outward %+.4f px  "
              "RMS %.4f px  max %.4f px\n",
              board.type == BoardType::kAprilGrid ? "aprilgrid" : "apriltag_grid",
              condition.name.c_str(), errors.corners, errors.wrong, errors.Bias().x(),
              errors.Bias().y(), errors.OutwardBias(), errors.Rms(), errors.max);
  return errors;
}

// ours meets a target: RMS below rms_px, the mean bias and its outward part below kMaxBias_px,
// and no corner wrong (how many were found each test asserts itself).
void ExpectMeets(const CornerErrors& ours, double rms_px) {
  EXPECT_LT(ours.Rms(), rms_px);
  EXPECT_LT(ours.Bias().norm(), kMaxBias_px);
  EXPECT_LT(std::abs(ours.OutwardBias()), kMaxBias_px);
  EXPECT_EQ(ours.wrong, 0);
}

// Blur 3 px with JPEG 85 under a 4:1 light gradient and under a monitor's pixel grid, on
// `board`: at least 250 corners of 288 in view, within the blur-3 target.
void ExpectBlur3UnderUnevenLightAndMonitorMeetsTheTarget(const Board& board) {
  for (const auto& [name, light, monitor] :
       {std::tuple<const char*, double, int>{"blur 3.0 JPEG 85 light 4:1", 4.0, 0},
        std::tuple<const char*, double, int>{"blur 3.0 JPEG 85 monitor", 1.0, 4}}) {
    const RealisticCondition condition{name, 3.0, 85, 20.0, light, monitor};
    SCOPED_TRACE(condition.name);
    const CornerErrors ours = Measure(board, condition, DetectOptions{});
    EXPECT_GT(ours.corners, 250);  // of 288 in view
    ExpectMeets(ours, kRmsBlur3_px);
  }
}

// Another refiner on the detector's tags alone (as before board-guided completion): the earlier
// refiners are measured as they were the default.
DetectOptions With(CornerRefiner refiner) {
  DetectOptions options;
  options.corner_refiner = refiner;
  options.complete_board = false;
  return options;
}

// The failure of issue 13, reproduced: at Kalibr's spacing 0.3 with blur 3 px and JPEG 85, the
// earlier refiner reads its black and white levels inside the blur (its profiles reach 3 px)
// and its corners are far off; the default refiner meets the target on the same images.
TEST(RealisticRender, EarlierRefinerFailsAtBlur3Jpeg85AndTheDefaultMeetsTheTarget) {
  const RealisticCondition condition{"blur 3.0 JPEG 85", 3.0, 85, 20.0, 1.0, 0};
  for (const Board& board : {test::RealisticKalibrBoard(), test::RealisticOurBoard()}) {
    SCOPED_TRACE(board.Summary());
    const CornerErrors earlier = Measure(board, condition, With(CornerRefiner::kEdgeBalance));
    const CornerErrors ours = Measure(board, condition, DetectOptions{});
    EXPECT_GT(earlier.Rms(), kFailureRms_px);
    EXPECT_GT(ours.corners, 40);
    ExpectMeets(ours, kRmsBlur3_px);
  }
}

// The target on the sharper condition: blur 1.5 px with JPEG 85 (the benchmark adds blur 0.5-2
// px, JPEG 60-95, tilts, uneven light and a monitor grid).
TEST(RealisticRender, DefaultRefinerMeetsTheTargetAtBlur1p5Jpeg85) {
  const RealisticCondition condition{"blur 1.5 JPEG 85", 1.5, 85, 20.0, 1.0, 0};
  for (const Board& board : {test::RealisticKalibrBoard(), test::RealisticOurBoard()}) {
    SCOPED_TRACE(board.Summary());
    const CornerErrors ours = Measure(board, condition, DetectOptions{});
    EXPECT_GT(ours.corners, 100);
    ExpectMeets(ours, kRmsSharp_px);
  }
}

// What the renders missed and the real photographs showed (issue 13): a phone's tone curve.
// The optics blur the light and the camera stores it through a power law (tone_gamma 1.5 here,
// milder than sRGB's 2.2: a monitor's black and the lens's flare lift the dark end), so a
// blurred edge's half-way level moves into the black square and every tag shrinks. The edge
// fit's corners then lie inside the tags, as on the phone photographs
// (RealPhotos.*: 0.1-0.3 px); the X-junctions of Kalibr's grid stay where they are.
TEST(RealisticRender, ToneCurveMovesEdgesButNotXJunctions) {
  RealisticCondition condition{"blur 1.5 JPEG 85 gamma 1.5", 1.5, 85, 20.0, 1.0, 0};
  condition.tone_gamma = 1.5;
  const Board board = test::RealisticKalibrBoard();
  const CornerErrors edge_fit = Measure(board, condition, With(CornerRefiner::kEdgeFit));
  const CornerErrors ours = Measure(board, condition, DetectOptions{});
  EXPECT_LT(edge_fit.OutwardBias(), -0.3);  // measured -0.46 px: the tags shrink
  EXPECT_GT(edge_fit.Rms(), kFailureRms_px);
  EXPECT_GT(ours.corners, 100);
  // The lower contrast of the stored black (its light is 1/2.1 of the linear render's) costs
  // a little noise: measured 0.050 px.
  ExpectMeets(ours, kToneCurveRms_px);
}

// Board-guided completion (DetectOptions::complete_board) at blur 3 px with JPEG 85 on Kalibr's
// grid, where aruco alone finds about a third of the tags (docs/BENCHMARKS.md, "Board-guided
// completion"): close to every tag in view, the added ones within the corner targets too. Two
// tags are covered in the first view, one with white paper over its whole square, one painted
// black inside its border (a blank black square, the border intact): neither may be reported.
TEST(RealisticRender, BoardCompletionFindsMissedTagsAndNoCoveredOne) {
  const Board board = test::RealisticKalibrBoard();
  const RealisticCondition condition{"blur 3.0 JPEG 85", 3.0, 85, 20.0, 1.0, 0};
  const CameraModel camera = test::RealisticCamera(kWidth, kHeight);
  const RayBundle rays = ComputeRays(camera, 1);
  const std::vector<Pose> poses = test::RealisticPoses(board, camera, condition.tilt_deg, kViews);
  constexpr int kWhiteTag = 14, kBlackTag = 21;  // inner tags: their neighbours are found
  DetectOptions without;
  without.complete_board = false;
  CornerErrors aruco_only, ours;
  long truth_corners = 0;
  for (size_t v = 0; v < poses.size(); ++v) {
    RenderedBoard r =
        RenderBoard(board, camera, rays, poses[v], test::RealisticRenderOptions(condition, 7 + v));
    if (v == 0) {
      // The print's square of a tag at (u, v) in [0, 1]^2 (u right, v up) to pixels.
      auto square = [&](int id, double lo, double hi) {
        std::vector<cv::Point2f> unit = {{0, 0}, {1, 0}, {1, 1}, {0, 1}}, pixel(4);
        for (const TagCorner& c : r.corners) {
          if (c.tag_id == id) pixel[c.corner] = cv::Point2f(float(c.pixel.x()), float(c.pixel.y()));
        }
        const cv::Matx33f h = cv::getPerspectiveTransform(unit, pixel);
        std::vector<cv::Point> out;
        for (const cv::Point2f& u : {cv::Point2f(lo, lo), cv::Point2f(hi, lo), cv::Point2f(hi, hi),
                                     cv::Point2f(lo, hi)}) {
          const cv::Vec3f p = h * cv::Vec3f(u.x, u.y, 1.0f);
          out.emplace_back(int(std::lround(p[0] / p[2])), int(std::lround(p[1] / p[2])));
        }
        return out;
      };
      cv::fillConvexPoly(r.image, square(kWhiteTag, -0.05, 1.05), cv::Scalar(235));
      cv::fillConvexPoly(r.image, square(kBlackTag, 0.15, 0.85), cv::Scalar(20));
      std::vector<TagCorner> kept;
      for (const TagCorner& c : r.corners) {
        if (c.tag_id != kWhiteTag && c.tag_id != kBlackTag) kept.push_back(c);
      }
      r.corners = kept;
    }
    truth_corners += static_cast<long>(r.corners.size());
    test::AddErrors(DetectBoard(board, r.image, without), r.corners, &aruco_only);
    const BoardDetection detection = DetectBoard(board, r.image);
    for (const int id : detection.tag_ids) {
      if (v == 0) {
        EXPECT_TRUE(id != kWhiteTag && id != kBlackTag) << "covered tag " << id << " reported";
      }
    }
    test::AddErrors(detection, r.corners, &ours);
  }
  std::printf("blur 3 JPEG 85, Kalibr: corners %ld (aruco alone %ld) of %ld in view; RMS %.4f px, "
              "bias %.4f px, outward %+.4f px, %ld off\n",
              ours.corners, aruco_only.corners, truth_corners, ours.Rms(), ours.Bias().norm(),
              ours.OutwardBias(), ours.wrong);
  EXPECT_LT(aruco_only.corners, truth_corners / 2);  // the failure completion repairs
  EXPECT_GE(ours.corners, kCompletedFraction * truth_corners);
  ExpectMeets(ours, kRmsBlur3_px);
}

// Steep views (a board tilted by 60 deg: its tags foreshortened twofold): the X-junctions are
// refined in each tag's own frame, where the window keeps its modules in the foreshortened
// direction too, and (blur 1.5 px) in the cross window along the lines through the junction.
// Measured with cornerSubPix's square window 0.0547 px RMS over 288 corners (0.063 px refined
// in the image frame, before the tag frame); with the cross window (docs/calibration.md,
// "Corner refinement") 0.024 px, within issue 13's 0.05 px.
TEST(RealisticRender, SteepViewsAreRefinedInTheTagFrame) {
  const RealisticCondition condition{"blur 1.5 JPEG 85 tilt 60", 1.5, 85, 60.0, 1.0, 0};
  const CornerErrors ours = Measure(test::RealisticKalibrBoard(), condition, DetectOptions{});
  EXPECT_GT(ours.corners, 250);  // of 288 in view
  ExpectMeets(ours, kRmsSharp_px);
}

// Blur of 4 px on Kalibr's grid: OpenCV aruco decodes no tag (on the image halved neither), but
// it finds their quadrilaterals, and completion's module reading decodes most of them
// (DetectOptions::complete_board); the corners are then refined and completed as at any blur.
// Issue 13 sets no RMS target at 4 px; measured 0.10 px with cornerSubPix's square window
// (bench_board_detect, 256 of 288), 0.047 px over 260 on these 2 views with the cross window.
TEST(RealisticRender, UndecodedQuadsSeedTheBoardAtBlur4) {
  const Board board = test::RealisticKalibrBoard();
  const RealisticCondition condition{"blur 4.0", 4.0, 0, 20.0, 1.0, 0};
  DetectOptions without;
  without.complete_board = false;
  const CornerErrors aruco_only = Measure(board, condition, without);
  const CornerErrors ours = Measure(board, condition, DetectOptions{});
  EXPECT_EQ(aruco_only.corners, 0);  // the failure this repairs
  EXPECT_GT(ours.corners, 200);      // of 288 in view
  ExpectMeets(ours, kBlur4Rms_px);
}

// Steep views of our apriltag_grid (L-corners, the edge fit): perspective shears the rows of
// data modules beside each side off the side's normal and slants their depth along it, and a
// foreshortened side leaves few pixels between the corners. The edge fit models each white data
// module as a blurred parallelogram (its own depth, sheared boundaries) and, from its second
// round, runs each side's band past the L-corners, modelled there as the blurred wedge of the
// side and its neighbour. Measured on these scenes (2 views): tilt 60 0.045 -> 0.026 px RMS,
// tilt 70 0.032 px over 256 corners (tilt 45: 0.021 px); on the benchmark's 4 views
// (docs/BENCHMARKS.md, fifth-session update) tilt 60 0.057 -> 0.025 px, tilt 70 0.119 -> 0.028.
TEST(RealisticRender, SteepViewsOfOurGridMeetTheTarget) {
  for (const double tilt : {60.0, 70.0}) {
    const RealisticCondition condition{"blur 1.5 JPEG 85 tilt " + std::to_string(int(tilt)), 1.5, 85,
                                       tilt, 1.0, 0};
    SCOPED_TRACE(condition.name);
    const CornerErrors ours = Measure(test::RealisticOurBoard(), condition, DetectOptions{});
    EXPECT_GT(ours.corners, 240);  // measured 288 (tilt 60) and 256 (tilt 70) of 288
    ExpectMeets(ours, kRmsSharp_px);
  }
}

// Blur 3 px with JPEG 85 under a 4:1 light gradient and under a monitor's pixel grid, on our
// apriltag_grid: within the blur-3 target (the benchmark's 4 views: 0.066 and 0.063 px RMS;
// Kalibr's grid: KalibrAtBlur3WithUnevenLightOrMonitorMeetsTheTarget).
TEST(RealisticRender, OurGridAtBlur3WithUnevenLightOrMonitorMeetsTheTarget) {
  ExpectBlur3UnderUnevenLightAndMonitorMeetsTheTarget(test::RealisticOurBoard());
}

// The same on Kalibr's grid, where the X-junctions decide: cornerSubPix's square window (1.3
// modules) measured 0.124 px RMS with a mean bias of 0.022 px under the light gradient and
// 0.110 px under the monitor grid (the benchmark's 4 views, docs/BENCHMARKS.md); the cross
// window along the lines through each junction (docs/calibration.md, "Corner refinement": up
// to the next junction, 3 modules along, where the square stops at the data bits 2 modules in)
// uses about twice the edge and leaves the gap square's far sides out. Measured on these 2
// views: 0.051 px (mean bias 0.016 px) and 0.050 px.
TEST(RealisticRender, KalibrAtBlur3WithUnevenLightOrMonitorMeetsTheTarget) {
  ExpectBlur3UnderUnevenLightAndMonitorMeetsTheTarget(test::RealisticKalibrBoard());
}

// The renderer's nuisances do what their options say: the light falls by light_ratio across
// the image, JPEG changes the image, and every option is checked.
TEST(RealisticRender, RenderOptions) {
  const Board board = test::RealisticOurBoard();
  const CameraModel camera = test::RealisticCamera(320, 240);
  const Pose far_away = BoardFacingCamera(board, 0, 0, {0.0, 0.0, 50.0});  // background only
  BoardRenderOptions options;
  options.background_level = 200;
  options.light_ratio = 4.0;
  options.light_angle_deg = 0.0;  // left to right
  const cv::Mat lit = RenderBoard(board, camera, far_away, options).image;
  EXPECT_NEAR(lit.at<uint8_t>(120, 0), 200, 1);
  EXPECT_NEAR(lit.at<uint8_t>(120, 319), 50, 1);
  options.light_ratio = 1.0;
  const Pose near = BoardFacingCamera(board, 10, 5, {0.0, 0.0, 1.0});
  const cv::Mat plain = RenderBoard(board, camera, near, options).image;
  options.jpeg_quality = 60;
  const cv::Mat jpeg = RenderBoard(board, camera, near, options).image;
  EXPECT_GT(cv::norm(plain, jpeg, cv::NORM_L1), 0.0);
  options.jpeg_quality = 0;
  options.monitor_pixels_per_module = 4;
  const cv::Mat monitor = RenderBoard(board, camera, near, options).image;
  EXPECT_LT(cv::mean(monitor)[0], cv::mean(plain)[0]);  // the dark lines

  auto error_of = [](const BoardRenderOptions& o) { return o.Check(); };
  BoardRenderOptions bad;
  bad.light_ratio = 0.5;
  EXPECT_EQ(error_of(bad), "BoardRenderOptions::light_ratio = 0.5, expected >= 1");
  bad = {};
  bad.jpeg_quality = 101;
  EXPECT_EQ(error_of(bad), "BoardRenderOptions::jpeg_quality = 101, expected in [0, 100] (0: none)");
  bad = {};
  bad.monitor_line_fraction = 1.0;
  EXPECT_EQ(error_of(bad), "BoardRenderOptions::monitor_line_fraction = 1, expected in [0, 1)");
  bad = {};
  bad.shot_noise_gain = -1;
  EXPECT_EQ(error_of(bad), "BoardRenderOptions::shot_noise_gain = -1, expected >= 0");
  bad = {};
  bad.tone_gamma = 0;
  EXPECT_EQ(error_of(bad), "BoardRenderOptions::tone_gamma = 0, expected > 0 (1: linear)");
}

}  // namespace
}  // namespace tomofluid::calib
