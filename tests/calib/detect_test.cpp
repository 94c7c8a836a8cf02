// Detection against exact ground truth: boards rendered through known cameras (pinhole and
// OPENCV8, 1024 x 1024, tilted boards, some partly out of view, blur and noise) and detected;
// corner bias and RMS against the true projections, every fully visible tag found with its id.
// Then the AprilTag project's photographs with its reference detections, and the corners.vnl
// cache.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/board_render.hpp"
#include "tomofluid/calib/detect.hpp"

namespace tomofluid::calib {
namespace {

using testing::ErrorOf;
using testing::TempDir;

// A 1024 x 1024 camera with a ~48 deg field of view, looking along world +z from the origin
// (the tank ~0.6 m away).
CameraModel TankPinhole() {
  CameraModel camera;
  camera.name = "pinhole";
  camera.width = 1024;
  camera.height = 1024;
  camera.lensmodel = "LENSMODEL_PINHOLE";
  camera.intrinsics = {1150.0, 1152.5, 511.3, 512.6};
  return camera;
}

// The same imager behind a lens with moderate barrel distortion (~25 px at the corners),
// monotonic over the imager.
CameraModel TankOpenCv8() {
  CameraModel camera = TankPinhole();
  camera.name = "opencv8";
  camera.lensmodel = "LENSMODEL_OPENCV8";
  camera.intrinsics.insert(camera.intrinsics.end(),
                           {-0.12, 0.08, 3e-4, -2e-4, -0.01, 0.02, 0.01, 0.002});
  return camera;
}

Board OurGrid() {
  Board board;
  board.type = BoardType::kAprilTagGrid;
  board.tag_cols = 7;
  board.tag_rows = 5;
  board.tag_size_m = 0.025;
  return board;
}

Board KalibrGrid() {
  Board board;
  board.type = BoardType::kAprilGrid;
  board.tag_cols = 6;
  board.tag_rows = 4;
  board.tag_size_m = 0.035;
  board.tag_spacing = 0.3;
  board.first_id = 10;
  return board;
}

Pose BoardPose(const Board& board, double tilt_x_deg, double tilt_y_deg, const Eigen::Vector3d& centre) {
  return BoardFacingCamera(board, tilt_x_deg, tilt_y_deg, centre);
}

struct Scene {
  double tilt_x_deg, tilt_y_deg;
  Eigen::Vector3d centre;
};

// Fronto-parallel, tilted up to 50 deg, and two boards partly out of view.
const Scene kScenes[] = {
    {0, 0, {0.0, 0.0, 0.6}},        {30, 0, {0.02, -0.01, 0.6}},
    {0, 45, {-0.03, 0.02, 0.65}},   {-35, 25, {0.0, 0.03, 0.55}},
    {10, -50, {0.05, 0.0, 0.6}},    {5, 15, {0.21, 0.12, 0.6}},
    {-15, -10, {-0.2, -0.05, 0.55}},
};

struct ErrorStats {
  int corners = 0;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  double sum_sq = 0, max = 0;
  void Add(const Eigen::Vector2d& e) {
    ++corners;
    sum += e;
    sum_sq += e.squaredNorm();
    max = std::max(max, e.norm());
  }
  Eigen::Vector2d Bias() const { return sum / corners; }
  double Rms() const { return std::sqrt(sum_sq / corners); }
};

// Renders every scene for one camera and board, detects with each of `detects`, and compares
// with the truth (one ErrorStats per DetectOptions).
std::vector<ErrorStats> RunScenes(const Board& board, const CameraModel& camera,
                                  const BoardRenderOptions& render,
                                  const std::vector<DetectOptions>& detects,
                                  double must_find_tilt_deg) {
  const RayBundle rays = ComputeRays(camera, 1);
  std::vector<ErrorStats> all_stats(detects.size());
  int seed = 0;
  for (const Scene& scene : kScenes) {
    BoardRenderOptions options = render;
    options.seed = 1000 + seed++;
    const RenderedBoard rendered = RenderBoard(
        board, camera, rays, BoardPose(board, scene.tilt_x_deg, scene.tilt_y_deg, scene.centre), options);
    for (size_t which = 0; which < detects.size(); ++which) {
    const DetectOptions& detect = detects[which];
    ErrorStats& stats = all_stats[which];
    const BoardDetection detection = DetectBoard(board, rendered.image, detect);
    std::map<std::pair<int, int>, Eigen::Vector2d> truth;
    std::map<int, int> inside;  // tag -> corners well inside the imager
    // Tags whose corners are all this far inside must be found: the edge margin plus room for
    // the tag's own white margin (2 modules at most ~12 px here).
    const double must_find_margin_px = detect.edge_margin_px + 12.0;
    for (const TagCorner& c : rendered.corners) {
      truth[{c.tag_id, c.corner}] = c.pixel;
      const Eigen::Vector2d& q = c.pixel;
      if (q.x() >= must_find_margin_px && q.y() >= must_find_margin_px &&
          q.x() <= camera.width - 1 - must_find_margin_px && q.y() <= camera.height - 1 - must_find_margin_px) {
        ++inside[c.tag_id];
      }
    }
    const bool must_find = std::max(std::abs(scene.tilt_x_deg), std::abs(scene.tilt_y_deg)) <= must_find_tilt_deg;
    for (const auto& [id, n] : inside) {
      if (must_find && n == 4 && std::find(detection.tag_ids.begin(), detection.tag_ids.end(), id) ==
                        detection.tag_ids.end()) {
        ADD_FAILURE() << camera.name << " " << board.Summary() << ": tag " << id
                      << " missed in scene " << seed - 1;
      }
    }
    for (const TagCorner& c : detection.corners) {
      const auto t = truth.find({c.tag_id, c.corner});
      // Every accepted tag lies inside the imager: all its corners have a truth.
      if (t == truth.end() || (c.pixel - t->second).norm() > 1.0) {
        ADD_FAILURE() << camera.name << ": tag " << c.tag_id << " corner " << c.corner
                      << " is not where that corner is";
        continue;
      }
      stats.Add(c.pixel - t->second);
    }
    }
  }
  return all_stats;
}

void Report(const char* label, const ErrorStats& s) {
  std::printf("%-32s corners %5d  bias (%+.4f, %+.4f) px  RMS %.4f px  max %.4f px\n", label,
              s.corners, s.Bias().x(), s.Bias().y(), s.Rms(), s.max);
}

// Noise of a real, well-exposed machine-vision image (sigma 2 of 255) and a slightly soft lens.
BoardRenderOptions RealisticRender() {
  BoardRenderOptions options;
  options.supersample = 2;
  options.blur_sigma_px = 0.7;
  options.noise_sigma = 2.0;
  return options;
}

// Tolerances from the measured runs (docs/calibration.md, "Detection accuracy"): over the four
// camera/board cases the refined corners measured |bias| <= 0.0016 px and RMS 0.017-0.034 px
// (the detectors alone: RMS 0.047-0.127 px). The bounds leave room for other seeds and stay
// inside the targets (bias < 0.02 px, RMS < 0.1 px at sigma = 2); a convention slip
// (0.5 px) or a corner-order error fails them by far.
constexpr double kMaxBias_px = 0.01;
constexpr double kMaxRms_px = 0.06;

DetectOptions Unrefined() {
  DetectOptions options;
  options.refine_corners = false;
  return options;
}

// The refinement must prove itself against the truth (issue 4: plain cornerSubPix made
// AprilTag corners worse): on the same images, the refined RMS must beat the detector's own.
// Tags fully inside the imager in a scene tilted up to must_find_tilt_deg must all be found.
void CheckBoard(const Board& board, const char* label, int min_corners, double must_find_tilt_deg) {
  for (const CameraModel& camera : {TankPinhole(), TankOpenCv8()}) {
    const std::vector<ErrorStats> s = RunScenes(board, camera, RealisticRender(),
                                                {DetectOptions{}, Unrefined()}, must_find_tilt_deg);
    Report((std::string(label) + " " + camera.name + " refined").c_str(), s[0]);
    Report((std::string(label) + " " + camera.name + " detector").c_str(), s[1]);
    EXPECT_GT(s[0].corners, min_corners);
    EXPECT_LT(s[0].Bias().norm(), kMaxBias_px);
    EXPECT_LT(s[0].Rms(), kMaxRms_px);
    EXPECT_LT(s[0].Rms(), s[1].Rms());
  }
}

// libapriltag finds every tag in every scene (up to 50 deg).
TEST(Detect, OurGridOnRenderedImages) { CheckBoard(OurGrid(), "apriltag_grid", 800, 90.0); }

// aruco misses some tags of boards tilted by 45-50 deg (measured: up to 6 of 24 per image; the
// corner squares, touching the tags at points, merge with them under blur), so completeness is
// required up to 35 deg.
TEST(Detect, KalibrGridOnRenderedImages) { CheckBoard(KalibrGrid(), "aprilgrid", 450, 35.0); }

// A tag cut by the image border decodes with corners far off (issue 4): it must be dropped.
TEST(Detect, TagsAtTheImageEdgeAreDropped) {
  const Board board = OurGrid();
  const CameraModel camera = TankPinhole();
  const RenderedBoard rendered =
      RenderBoard(board, camera, BoardPose(board, 0, 0, {0.103, 0.0, 0.6}), RealisticRender());
  const BoardDetection detection = DetectBoard(board, rendered.image);
  DetectOptions no_margin;
  no_margin.edge_margin_px = 0;
  const BoardDetection all = DetectBoard(board, rendered.image, no_margin);
  // This pose puts the right column of tags 1-4 px from the right edge (measured: 5 dropped).
  EXPECT_GT(detection.dropped_at_edge, 0);
  EXPECT_EQ(all.tag_ids.size(), detection.tag_ids.size() + detection.dropped_at_edge);
  for (const TagCorner& c : detection.corners) {
    EXPECT_GE(c.pixel.x(), 4.0);
    EXPECT_LE(c.pixel.x(), camera.width - 1 - 4.0);
  }
  std::map<std::pair<int, int>, Eigen::Vector2d> truth;
  for (const TagCorner& c : rendered.corners) truth[{c.tag_id, c.corner}] = c.pixel;
  double worst_cut = 0;
  for (const TagCorner& c : all.corners) {
    if (std::count(detection.tag_ids.begin(), detection.tag_ids.end(), c.tag_id)) continue;
    const auto t = truth.find({c.tag_id, c.corner});
    if (t != truth.end()) worst_cut = std::max(worst_cut, (c.pixel - t->second).norm());
  }
  std::printf("tags cut by the edge: %d dropped; worst visible corner of theirs %.3f px off\n",
              detection.dropped_at_edge, worst_cut);
}

// Kalibr grids with the X-junction refiner: a tag with a corner within the edge margin keeps the
// corners whose junction window lies inside the image, each at its junction, and gives up the
// others; a tag cut by the border reports no corner off its truth. The right column of tags is
// swept from just inside the image to cut by it (its outer corners ~5 px inside to ~8 px
// outside; measured: 5 tags kept with 2 corners each, 0.023 px RMS against the truth), tilted
// a little so that the corners reach the border one by one.
TEST(Detect, KalibrTagsAtTheImageEdgeKeepTheirRefinableCorners) {
  const Board board = KalibrGrid();
  const CameraModel camera = TankPinhole();
  const RayBundle rays = ComputeRays(camera, 1);
  int kept_tags = 0, kept_corners = 0, seed = 0;
  double worst = 0, sum_sq = 0;
  for (double x = 0.1245; x <= 0.1306; x += 0.0015) {
    BoardRenderOptions render = RealisticRender();
    render.seed = 500 + seed++;
    const RenderedBoard rendered =
        RenderBoard(board, camera, rays, BoardPose(board, 4, 8, {x, 0.0, 0.6}), render);
    std::map<std::pair<int, int>, Eigen::Vector2d> truth;
    for (const TagCorner& c : rendered.corners) truth[{c.tag_id, c.corner}] = c.pixel;
    const BoardDetection detection = DetectBoard(board, rendered.image);
    kept_tags += detection.kept_at_edge;
    std::map<int, int> corners_of;
    for (const TagCorner& c : detection.corners) ++corners_of[c.tag_id];
    for (const TagCorner& c : detection.corners) {
      const auto t = truth.find({c.tag_id, c.corner});
      ASSERT_NE(t, truth.end()) << "tag " << c.tag_id << " corner " << c.corner
                                << " reported where the image does not show it (x = " << x << ")";
      const double e = (c.pixel - t->second).norm();
      worst = std::max(worst, e);
      if (corners_of[c.tag_id] < 4) {
        // A corner kept at the edge: inside the image by more than the margin, at its junction.
        EXPECT_GE(c.pixel.x(), DetectOptions{}.edge_margin_px);
        EXPECT_LE(c.pixel.x(), camera.width - 1 - DetectOptions{}.edge_margin_px);
        EXPECT_LT(e, 0.15) << "tag " << c.tag_id << " corner " << c.corner << " (x = " << x << ")";
        sum_sq += e * e;
        ++kept_corners;
      }
    }
  }
  std::printf("Kalibr tags at the right edge: %d kept with %d corners (RMS %.4f px against the "
              "truth); worst corner of all %.3f px\n",
              kept_tags, kept_corners, std::sqrt(sum_sq / std::max(1, kept_corners)), worst);
  EXPECT_GT(kept_tags, 0);
  EXPECT_LT(worst, 0.5);
}

// ---------------------------------------------------------------------------------------------
// The AprilTag project's photographs and its reference detections (quad_decimate = 1,
// refine_edges off; its pixel convention: subtract 0.5).

struct Reference {
  int id;
  Eigen::Vector2d corner[4];
};

std::vector<Reference> ReadReference(const std::string& path) {
  std::ifstream in(path);
  std::vector<Reference> tags;
  std::string line;
  while (std::getline(in, line)) {
    Reference r;
    if (std::sscanf(line.c_str(), "%d, (%lf %lf), (%lf %lf), (%lf %lf), (%lf %lf)", &r.id,
                    &r.corner[0].x(), &r.corner[0].y(), &r.corner[1].x(), &r.corner[1].y(),
                    &r.corner[2].x(), &r.corner[2].y(), &r.corner[3].x(), &r.corner[3].y()) == 9) {
      for (auto& c : r.corner) c -= Eigen::Vector2d(0.5, 0.5);
      tags.push_back(r);
    }
  }
  return tags;
}

// The reference is the same detector's output (not ground truth), so the corners should agree
// to well within the 0.5 px the issue asks; the worst measured is printed.
constexpr double kReferenceTolerance_px = 0.5;

TEST(Detect, AprilTagReferencePhotographs) {
  // Vendored in tests/data (CC BY-SA 2.0 photographs, see its README), so CI always runs this.
  const std::string dir = std::string(TOMOFLUID_SOURCE_DIR) + "/tests/data/apriltag-test";
  const char* names[] = {"33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c",
                         "34139872896_defdb2f8d9_c"};
  for (const char* name : names) {
    const cv::Mat gray = cv::imread(dir + "/" + name + ".jpg", cv::IMREAD_GRAYSCALE);
    if (gray.empty()) GTEST_SKIP() << dir << ": reference photographs not available";
    const std::vector<Reference> reference = ReadReference(dir + "/" + name + ".txt");
    ASSERT_FALSE(reference.empty()) << name;
    DetectOptions options;
    options.quad_decimate = 1.0;
    options.refine_edges = false;
    const std::vector<TagDetection> found = DetectAprilTags(gray, options);
    double worst = 0;
    for (const Reference& r : reference) {
      // Several tags share an id (the cubes all carry tag 0): match by the nearest centre.
      const TagDetection* best = nullptr;
      double best_distance = 1e9;
      const Eigen::Vector2d centre = 0.25 * (r.corner[0] + r.corner[1] + r.corner[2] + r.corner[3]);
      for (const TagDetection& t : found) {
        if (t.id != r.id) continue;
        const double d = (0.25 * (t.corner[0] + t.corner[1] + t.corner[2] + t.corner[3]) - centre).norm();
        if (d < best_distance) best_distance = d, best = &t;
      }
      ASSERT_NE(best, nullptr) << name << ": reference tag " << r.id << " not found";
      for (int k = 0; k < 4; ++k) {
        const double e = (best->corner[k] - r.corner[k]).norm();
        worst = std::max(worst, e);
        EXPECT_LT(e, kReferenceTolerance_px) << name << " tag " << r.id << " corner " << k;
      }
    }
    // The refinement on the same photographs: how far it moves the detector's corners (there
    // is no truth to say which is right; the rendered tests measure that).
    double shift_sum = 0;
    int refined = 0, shifted_corners = 0;
    for (TagDetection tag : found) {
      const TagDetection before = tag;
      if (!RefineTagCorners(gray, 8, 1, &tag)) continue;
      ++refined;
      for (int k = 0; k < 4; ++k, ++shifted_corners) shift_sum += (tag.corner[k] - before.corner[k]).norm();
    }
    std::printf("%s: %zu reference tags found, worst corner difference %.4f px; refinement "
                "applied to %d of %zu tags, mean corner shift %.3f px\n",
                name, reference.size(), worst, refined, found.size(),
                shifted_corners ? shift_sum / shifted_corners : 0.0);
  }
}

// ---------------------------------------------------------------------------------------------
// corners.vnl

TEST(CornersVnl, RoundTripAndMrcalForm) {
  TempDir dir("vnl");
  const Board board = OurGrid();
  const RenderedBoard rendered =
      RenderBoard(board, TankPinhole(), BoardPose(board, 0, 20, {0.15, 0.0, 0.6}), RealisticRender());
  std::vector<ImageCorners> images = {{"cam0/a.png", DetectBoard(board, rendered.image)},
                                      {"cam0/b.png", {}}};
  ASSERT_FALSE(images[0].detection.corners.empty());
  ASSERT_LT(images[0].detection.tag_ids.size(), size_t(board.NumTags()));  // partial board
  WriteCornersVnl(board, images, dir / "corners.vnl");

  // mrcal's form: the legend, NumCorners rows per image, "nan nan -" for unseen corners, one
  // "- - -" row for an image without a board.
  std::ifstream in(dir / "corners.vnl");
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "# filename x y level");
  int rows_a = 0, missing_a = 0, rows_b = 0;
  while (std::getline(in, line)) {
    if (line.rfind("cam0/a.png ", 0) == 0) {
      ++rows_a;
      missing_a += line == "cam0/a.png nan nan -";
    }
    if (line.rfind("cam0/b.png ", 0) == 0) {
      ++rows_b;
      EXPECT_EQ(line, "cam0/b.png - - -");
    }
  }
  EXPECT_EQ(rows_a, board.NumCorners());
  EXPECT_EQ(missing_a, board.NumCorners() - static_cast<int>(images[0].detection.corners.size()));
  EXPECT_EQ(rows_b, 1);

  const std::vector<ImageCorners> back = ReadCornersVnl(board, dir / "corners.vnl");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].detection.tag_ids, images[0].detection.tag_ids);
  ASSERT_EQ(back[0].detection.corners.size(), images[0].detection.corners.size());
  for (size_t i = 0; i < back[0].detection.corners.size(); ++i) {
    const TagCorner &a = back[0].detection.corners[i], &b = images[0].detection.corners[i];
    EXPECT_EQ(a.tag_id, b.tag_id);
    EXPECT_EQ(a.corner, b.corner);
    EXPECT_EQ(a.pixel, b.pixel);  // bit-exact
  }
  EXPECT_TRUE(back[1].detection.corners.empty());

  // Another board's file is refused, naming the file.
  Board other = board;
  other.first_id = 5;
  EXPECT_NE(ErrorOf([&] { ReadCornersVnl(other, dir / "corners.vnl"); }).find(dir / "corners.vnl: line 2: written for board"),
            std::string::npos);
}

// Board-guided completion changes the corners found, so it is part of the cache key; without
// refinement there is no completion (it places the corners with the refiner).
TEST(CornersVnl, CacheKeyRecordsCompletion) {
  DetectOptions without;
  without.complete_board = false;
  EXPECT_NE(DetectOptions{}.CacheKey(), without.CacheKey());
  EXPECT_NE(DetectOptions{}.CacheKey().find("complete 1"), std::string::npos);
  DetectOptions unrefined;
  unrefined.refine_corners = false;
  EXPECT_NE(unrefined.CacheKey().find("complete 0"), std::string::npos);
}

// A cache written by an older detector (its key without the revision, as chessboard caches
// were before the CLAHE retry) is detected again, not reused.
TEST(CornersVnl, CacheOfAnOlderDetectorRevisionIsDetectedAgain) {
  const std::string key = DetectOptions{}.CacheKey();
  ASSERT_EQ(key.rfind("rev ", 0), 0u) << key;
  TempDir dir("vnl-rev");
  const Board board = OurGrid();
  const std::vector<std::string> paths = {dir / "img0.png"};
  ASSERT_TRUE(cv::imwrite(paths[0], RenderBoard(board, TankPinhole(),
                                                BoardPose(board, 10.0, -5.0, {0.0, 0.0, 0.6}),
                                                RealisticRender())
                                        .image));
  DetectRunSummary first, again;
  DetectImages(board, paths, dir / "corners.vnl", {}, {}, &first);
  // The same file as an older build wrote it: the key without its revision.
  std::string text = testing::ReadText(dir / "corners.vnl");
  const std::string revision = key.substr(0, key.find(' ', 4) + 1);  // "rev N "
  ASSERT_NE(text.find(revision), std::string::npos);
  text.erase(text.find(revision), revision.size());
  testing::WriteText(dir / "corners.vnl", text);
  DetectImages(board, paths, dir / "corners.vnl", {}, {}, &again);
  EXPECT_EQ(first.cached, 0);
  EXPECT_EQ(again.cached, 0);
  EXPECT_EQ(again.corners, first.corners);
}

// DetectImages reuses the cache: a second run reads no image (here: the images are gone).
TEST(CornersVnl, DetectImagesReusesTheCache) {
  TempDir dir("vnl");
  const Board board = OurGrid();
  std::vector<std::string> paths;
  for (int i = 0; i < 2; ++i) {
    const RenderedBoard rendered = RenderBoard(
        board, TankPinhole(), BoardPose(board, 10.0 * i, -5.0, {0.0, 0.0, 0.6}), RealisticRender());
    paths.push_back(dir / ("img" + std::to_string(i) + ".png"));
    ASSERT_TRUE(cv::imwrite(paths.back(), rendered.image));
  }
  DetectRunSummary first, second;
  const auto detected = DetectImages(board, paths, dir / "corners.vnl", {}, {}, &first);
  EXPECT_EQ(first.cached, 0);
  EXPECT_EQ(first.with_board, 2);
  std::string key;
  ReadCornersVnl(board, dir / "corners.vnl", &key);
  EXPECT_EQ(key, DetectOptions{}.CacheKey());
  // Corners found with other options are not reused: curved sides detect every image again,
  // and the default options after them again too.
  DetectOptions curved;
  curved.curved_sides = true;
  DetectRunSummary other;
  DetectImages(board, paths, dir / "corners.vnl", curved, {}, &other);
  EXPECT_EQ(other.cached, 0);
  ReadCornersVnl(board, dir / "corners.vnl", &key);
  EXPECT_EQ(key, curved.CacheKey());
  DetectImages(board, paths, dir / "corners.vnl", {}, {}, &other);
  EXPECT_EQ(other.cached, 0);
  for (const std::string& p : paths) std::remove(p.c_str());
  const auto cached = DetectImages(board, paths, dir / "corners.vnl", {}, {}, &second);
  EXPECT_EQ(second.cached, 2);
  EXPECT_EQ(second.corners, first.corners);
  ASSERT_EQ(cached.size(), detected.size());
  EXPECT_EQ(cached[1].detection.corners.back().pixel, detected[1].detection.corners.back().pixel);

  // A new, unreadable image: one error naming it, the cached images kept in the file.
  paths.push_back(dir / "broken.png");
  testing::WriteText(paths.back(), "not a png");
  EXPECT_EQ(ErrorOf([&] { DetectImages(board, paths, dir / "corners.vnl", {}, {}, nullptr); }),
            paths.back() + ": cannot read the image");
  EXPECT_EQ(ReadCornersVnl(board, dir / "corners.vnl").size(), 2u);
}

// `tomofluid calib detect`: corners.vnl and a summary; the re-run reuses them; images without
// any tag give a one-line error and a non-zero exit.
TEST(CornersVnl, CliDetect) {
  TempDir dir("vnl");
  const std::string board_file =
      std::string(TOMOFLUID_SOURCE_DIR) + "/configs/boards/apriltag_grid_7x5_25mm.yaml";
  const Board board = LoadBoard(board_file);
  for (int i = 0; i < 2; ++i) {
    const RenderedBoard rendered = RenderBoard(
        board, TankPinhole(), BoardPose(board, -10.0 * i, 15.0, {0.0, 0.0, 0.62}), RealisticRender());
    ASSERT_TRUE(cv::imwrite(dir / ("cam0_" + std::to_string(i) + ".png"), rendered.image));
  }
  const std::string command = std::string(TOMOFLUID_CLI) + " calib detect --board " + board_file +
                              " --images '" + (dir / "cam0_*.png") + "' --out " + (dir / "out");
  const auto first = testing::RunCommand(command);
  ASSERT_EQ(first.exit_code, 0) << first.output;
  EXPECT_EQ(ReadCornersVnl(board, dir / "out/corners.vnl").size(), 2u);
  const auto second = testing::RunCommand(command);
  ASSERT_EQ(second.exit_code, 0) << second.output;
  const std::string summary = testing::ReadText(dir / "out/detect-summary.yaml");
  EXPECT_NE(summary.find("cached_images: 2"), std::string::npos) << summary;
  EXPECT_NE(summary.find("images_with_board: 2"), std::string::npos) << summary;
  // Two views tilted by 15-18 deg: a usable seed (measured fx 1153.6, 0.3 % off; 2 % bound).
  const size_t fx_at = summary.find("  fx: ");
  ASSERT_NE(fx_at, std::string::npos) << summary;
  const double fx = std::stod(summary.substr(fx_at + 6));
  std::printf("calib detect pinhole seed from 2 views: fx %.3f (true 1150)\n", fx);
  EXPECT_NEAR(fx, 1150.0, 0.02 * 1150.0) << summary;

  ASSERT_TRUE(cv::imwrite(dir / "empty.png", cv::Mat(64, 64, CV_8UC1, cv::Scalar(128))));
  const auto none = testing::RunCommand(std::string(TOMOFLUID_CLI) + " calib detect --board " +
                                        board_file + " --images '" + (dir / "empty.png") +
                                        "' --out " + (dir / "out2"));
  EXPECT_NE(none.exit_code, 0);
  EXPECT_NE(none.output.find("no board tag found in any of the 1 images"), std::string::npos)
      << none.output;
}

}  // namespace
}  // namespace tomofluid::calib
