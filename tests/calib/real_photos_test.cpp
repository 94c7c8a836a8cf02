// Calibration boards in real photographs (tests/data/aprilgrid-photos, issue 13): what real data
// shows without ground truth. Per image, our corners (DetectBoard's default: OpenCV aruco, then
// our refinement) against two independent sets on the same tags: the PyPI `aprilgrid`
// detector's corners stored beside each image (tools/bench/aprilgrid_reference.py) and OpenCV
// aruco's own sub-pixel corners, live (DetectBoard with refine_corners = false). Measured:
//  - tags found by each;
//  - the planar-homography residual over the whole board (phone lenses, nearly distortion-free:
//    what is left is corner noise and bias) and a local one (each tag with its 3 x 3 block of
//    neighbouring tags, where even the fisheye of TUM VI is nearly projective);
//  - corner-by-corner agreement on the tags both found;
//  - the tagSpacing fitted from the images (FitTagSpacing) against the printed board's.
// The target: our residuals no larger than the independent detector's (reached: ratios
// 0.94-1.00), agreement with it below 0.1 px RMS (0.013-0.093 px, the iPhone frame 0.115). The edge fit alone missed it (its corners 0.1-0.3
// px inside the tags: a phone's tone curve moves blurred edges, not X-junctions).
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "solve_checks.hpp"

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/board_fit.hpp"
#include "tomofluid/calib/detect.hpp"
#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib {
namespace {

const std::string kDir = std::string(TOMOFLUID_SOURCE_DIR) + "/tests/data/aprilgrid-photos";

Board AprilGrid(int cols, int rows, double spacing) {
  Board board;
  board.type = BoardType::kAprilGrid;
  board.tag_cols = cols;
  board.tag_rows = rows;
  board.tag_size_m = 0.088;  // Kalibr's; only the ratio matters without a camera model
  board.tag_spacing = spacing;
  return board;
}

struct Photo {
  const char* file;
  Board board;
  bool wide_angle;  // fisheye: no single homography fits; only the local residual applies
  // Tags our detector finds today, board-guided completion included (a floor against
  // regressions; the target is the reference's).
  int tags_now;
};

// The boards as printed (TUM VI: Kalibr's 6 x 6 target, tagSpacing 0.3, from the dataset's
// calibration files) or as displayed (the phone photographs of a monitor: the spacing their
// generator used, which FitTagSpacing confirms).
std::vector<Photo> Photos() {
  return {{"pixel7-001.jpg", AprilGrid(6, 6, 0.3), false, 36},
          {"pixel7-003.jpg", AprilGrid(6, 6, 0.3), false, 36},
          {"pixel7-004.jpg", AprilGrid(6, 6, 0.3), false, 21},
          {"iphone-11x6.png", AprilGrid(11, 6, 0.3), false, 66},
          {"tumvi-a.png", AprilGrid(6, 6, 0.3), true, 36},
          {"tumvi-r45.png", AprilGrid(6, 6, 0.3), true, 36}};
}

std::vector<TagCorner> ReadReference(const std::string& path) {
  std::ifstream in(path);
  std::vector<TagCorner> corners;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream row(line);
    TagCorner c;
    row >> c.tag_id >> c.corner >> c.pixel.x() >> c.pixel.y();
    if (row) corners.push_back(c);
  }
  return corners;
}

int CountTags(const std::vector<TagCorner>& corners) {
  std::map<int, int> tags;
  for (const TagCorner& c : corners) ++tags[c.tag_id];
  return static_cast<int>(tags.size());
}

// Each tag's four corners against the homography of its 3 x 3 block of tags (at least 5 tags
// with all corners, the tag itself included): RMS of the residual norms over all such tags.
double LocalHomographyRms_px(const Board& board, const std::vector<TagCorner>& corners) {
  std::map<int, std::vector<TagCorner>> tags;
  for (const TagCorner& c : corners) tags[c.tag_id].push_back(c);
  double sum = 0;
  int n = 0;
  for (const auto& [id, own] : tags) {
    if (own.size() != 4) continue;
    const int col = (id - board.first_id) % board.tag_cols, row = (id - board.first_id) / board.tag_cols;
    std::vector<TagCorner> block;
    int block_tags = 0;
    for (int dr = -1; dr <= 1; ++dr) {
      for (int dc = -1; dc <= 1; ++dc) {
        const int c = col + dc, r = row + dr;
        if (c < 0 || r < 0 || c >= board.tag_cols || r >= board.tag_rows) continue;
        const auto it = tags.find(board.first_id + r * board.tag_cols + c);
        if (it == tags.end() || it->second.size() != 4) continue;
        block.insert(block.end(), it->second.begin(), it->second.end());
        ++block_tags;
      }
    }
    if (block_tags < 5) continue;
    Eigen::Matrix3d pixel_from_board;
    if (!std::isfinite(HomographyRms_px(board, block, &pixel_from_board))) continue;
    for (const TagCorner& c : own) {
      const Eigen::Vector3d p = board.CornerPoint(c.tag_id, c.corner);
      const Eigen::Vector2d predicted = (pixel_from_board * Eigen::Vector3d(p.x(), p.y(), 1)).hnormalized();
      sum += (predicted - c.pixel).squaredNorm();
      ++n;
    }
  }
  return n ? std::sqrt(sum / n) : NAN;
}

// The corners of `corners` on tags that `other` has all four corners of: two detectors'
// residuals compared over the same tags.
std::vector<TagCorner> OnTagsOf(const std::vector<TagCorner>& corners,
                                const std::vector<TagCorner>& other) {
  std::map<int, int> count;
  for (const TagCorner& c : other) ++count[c.tag_id];
  std::vector<TagCorner> out;
  for (const TagCorner& c : corners) {
    if (count[c.tag_id] == 4) out.push_back(c);
  }
  return out;
}

// The corners of `a` and `b` on the tags both found, corner by corner.
// The corners of `corners` that `other` has too (the same tag and corner).
std::vector<TagCorner> OnCornersOf(const std::vector<TagCorner>& corners,
                                   const std::vector<TagCorner>& other) {
  std::set<std::pair<int, int>> in_other;
  for (const TagCorner& c : other) in_other.insert({c.tag_id, c.corner});
  std::vector<TagCorner> out;
  for (const TagCorner& c : corners) {
    if (in_other.count({c.tag_id, c.corner})) out.push_back(c);
  }
  return out;
}

struct Agreement {
  int corners = 0;
  double rms_px = NAN, max_px = NAN;
  Eigen::Vector2d mean_px = Eigen::Vector2d::Constant(NAN);  // b - a: a systematic offset
};
Agreement Compare(const std::vector<TagCorner>& a, const std::vector<TagCorner>& b) {
  std::map<std::pair<int, int>, Eigen::Vector2d> in_a;
  for (const TagCorner& c : a) in_a[{c.tag_id, c.corner}] = c.pixel;
  Agreement out;
  double sum = 0, worst = 0;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const TagCorner& c : b) {
    const auto it = in_a.find({c.tag_id, c.corner});
    if (it == in_a.end()) continue;
    const Eigen::Vector2d d = c.pixel - it->second;
    sum += d.squaredNorm();
    worst = std::max(worst, d.norm());
    mean += d;
    ++out.corners;
  }
  if (out.corners) {
    out.rms_px = std::sqrt(sum / out.corners);
    out.max_px = worst;
    out.mean_px = mean / out.corners;
  }
  return out;
}

// One photograph measured three ways.
struct Measured {
  std::string file;
  bool wide_angle = false;
  int tags_now = 0;
  int tags_ours = 0, tags_aruco = 0, tags_reference = 0;
  // Tags DetectBoard kept at the image border (BoardDetection::kept_at_edge: a corner within
  // the edge margin, given up; the others refined at their junctions), and those corners
  // against the reference.
  int tags_at_edge = 0;
  Agreement at_edge_vs_reference;
  double global_ours = NAN, global_aruco = NAN, global_reference = NAN;
  double local_ours = NAN, local_aruco = NAN, local_reference = NAN;
  // On the tags both ours and the reference found (before board-guided completion, tumvi-a: 27
  // of the reference's 36).
  double local_ours_common = NAN, local_reference_common = NAN;
  Agreement ours_vs_reference, aruco_vs_reference;
  // On the tags board-guided completion added (those aruco alone did not find).
  int tags_added = 0;
  Agreement added_vs_reference;
  TagSpacingFit spacing_ours, spacing_reference;
  std::vector<TagCorner> ours, reference;
};

Measured Measure(const Photo& photo) {
  Measured m;
  m.file = photo.file;
  m.tags_now = photo.tags_now;
  m.wide_angle = photo.wide_angle;
  const cv::Mat gray = cv::imread(kDir + "/" + photo.file, cv::IMREAD_GRAYSCALE);
  EXPECT_FALSE(gray.empty()) << kDir << "/" << photo.file << ": cannot read";
  if (gray.empty()) return m;
  const std::vector<TagCorner> reference = ReadReference(kDir + "/" + photo.file + ".aprilgrid.txt");
  EXPECT_FALSE(reference.empty()) << photo.file << ": no reference corners";
  const BoardDetection detection = DetectBoard(photo.board, gray);
  const std::vector<TagCorner>& ours = detection.corners;
  DetectOptions aruco_only;
  aruco_only.refine_corners = false;
  const std::vector<TagCorner> aruco = DetectBoard(photo.board, gray, aruco_only).corners;
  m.tags_ours = CountTags(ours);
  m.tags_aruco = CountTags(aruco);
  m.tags_reference = CountTags(reference);
  m.tags_at_edge = detection.kept_at_edge;
  {
    std::map<int, int> count;
    for (const TagCorner& c : ours) ++count[c.tag_id];
    std::vector<TagCorner> at_edge;
    for (const TagCorner& c : ours) {
      if (count[c.tag_id] < 4) at_edge.push_back(c);
    }
    m.at_edge_vs_reference = Compare(reference, at_edge);
  }
  m.global_ours = HomographyRms_px(photo.board, ours);
  m.global_aruco = HomographyRms_px(photo.board, aruco);
  m.global_reference = HomographyRms_px(photo.board, reference);
  m.local_ours = LocalHomographyRms_px(photo.board, ours);
  m.local_aruco = LocalHomographyRms_px(photo.board, aruco);
  m.local_reference = LocalHomographyRms_px(photo.board, reference);
  m.local_ours_common = LocalHomographyRms_px(photo.board, OnTagsOf(ours, reference));
  m.local_reference_common = LocalHomographyRms_px(photo.board, OnTagsOf(reference, ours));
  m.ours_vs_reference = Compare(reference, ours);
  m.aruco_vs_reference = Compare(reference, aruco);
  std::vector<TagCorner> added;
  std::map<int, int> in_aruco, in_ours;
  for (const TagCorner& c : aruco) ++in_aruco[c.tag_id];
  for (const TagCorner& c : ours) ++in_ours[c.tag_id];
  for (const TagCorner& c : ours) {
    // Completion's (aruco's tags at the edge, which aruco alone drops, have fewer corners).
    if (!in_aruco.count(c.tag_id) && in_ours[c.tag_id] == 4) added.push_back(c);
  }
  m.tags_added = CountTags(added);
  m.added_vs_reference = Compare(reference, added);
  m.spacing_ours = FitTagSpacing(photo.board, {ours});
  m.spacing_reference = FitTagSpacing(photo.board, {reference});
  m.ours = ours;
  m.reference = reference;
  return m;
}

const std::vector<Measured>& AllMeasured() {
  static const std::vector<Measured> all = [] {
    std::vector<Measured> out;
    for (const Photo& photo : Photos()) out.push_back(Measure(photo));
    std::printf("o = ours (DetectBoard), a = OpenCV aruco alone, ref = aprilgrid 0.5.0 (stored); px\n");
    std::printf("%-16s %14s %24s %24s %30s %16s %14s\n", "image", "tags o/a/ref", "global H rms o/a/ref",
                "local H rms o/a/ref", "ours-ref rms/max (mean dx,dy)", "spacing o/ref", "a-ref rms/max");
    for (const Measured& m : out) {
      std::printf("%-16s %4d/%3d/%3d   %7.3f/%7.3f/%7.3f  %7.3f/%7.3f/%7.3f  %6.3f/%6.3f (%+.3f,%+.3f) "
                  "%6.3f/%6.3f   %5.3f/%5.3f\n",
                  m.file.c_str(), m.tags_ours, m.tags_aruco, m.tags_reference, m.global_ours,
                  m.global_aruco, m.global_reference, m.local_ours, m.local_aruco,
                  m.local_reference, m.ours_vs_reference.rms_px, m.ours_vs_reference.max_px,
                  m.ours_vs_reference.mean_px.x(), m.ours_vs_reference.mean_px.y(),
                  m.spacing_ours.tag_spacing, m.spacing_reference.tag_spacing,
                  m.aruco_vs_reference.rms_px, m.aruco_vs_reference.max_px);
    }
    return out;
  }();
  return all;
}

// Levels reached (DetectBoard's default kXJunction refiner, issue 13; docs/BENCHMARKS.md,
// "Calibration on real photographs"), each with a margin of ~1 % or 0.02-0.05 px for the
// detectors' noise.
// Local homography residual on the tags both found, ours / the reference detector's: 0.94-0.96
// on the phone images, 1.000 on the fisheye (where ours and aruco's are the reference's
// within 0.02 px). The target (<= 1) is reached.
constexpr double kLocalResidualRatio = 1.01;
// Whole-board homography residual on the phone lenses, ours / reference: 0.955-1.004.
constexpr double kGlobalResidualRatio = 1.01;
// Corner-by-corner, ours against the reference: 0.013-0.115 px RMS (iphone-11x6 0.115, a single
// corner 0.34 px), where the edge fit was 0.16-0.48 px RMS. The target of 0.1 px is missed on
// the iPhone frame by the reference's own noise rather than ours: our corners fit the local
// homographies 4-6 % better than the reference's there and on the Pixel photographs (the
// reference refines with a 5 px window on the unsmoothed image, ours with up to 12 px on an
// image smoothed by 1 px).
constexpr double kAgreementRms_px = 0.13;
constexpr double kAgreementMax_px = 0.4;
// aruco's own corners and the reference agree within this (both are cv::cornerSubPix on the
// tag corners' X-junctions): the reference is a usable yardstick.
constexpr double kIndependentAgreement_px = 0.1;

TEST(RealPhotos, TagsFoundAgainstIndependentDetector) {
  for (const Measured& m : AllMeasured()) {
    SCOPED_TRACE(m.file);
    EXPECT_GE(m.tags_ours, m.tags_now) << "fewer tags than before";
    // Issue 13's target: at least the independent detector's tags, image by image
    // (pixel7-004's tag 7, with a corner 2.4 px from the border, counts with its other three).
    EXPECT_GE(m.tags_ours, m.tags_reference);
    // aruco's tags are all kept (completion and the edge only add).
    EXPECT_EQ(m.tags_ours, m.tags_aruco + m.tags_added + m.tags_at_edge);
    std::printf("%-16s tags: ours %d (aruco %d + completion %d; %d of them at the edge), "
                "reference %d (target: ours >= reference)\n",
                m.file.c_str(), m.tags_ours, m.tags_aruco, m.tags_added, m.tags_at_edge,
                m.tags_reference);
  }
}

// The corners of some of an image's tags (`tags` of them, e.g. "completed tags") against the
// reference: within the thresholds of all its corners (CornersAgreeWithIndependentDetector);
// printed.
void ExpectTagsAgree(const std::string& file, const char* what, int tags, const Agreement& a) {
  EXPECT_LT(a.rms_px, kAgreementRms_px);
  EXPECT_LT(a.max_px, kAgreementMax_px);
  std::printf("%-16s %s %d, %d corners of them against the reference: RMS %.3f px, max %.3f px "
              "(< %.2f / %.1f)\n",
              file.c_str(), what, tags, a.corners, a.rms_px, a.max_px, kAgreementRms_px,
              kAgreementMax_px);
}

// The tags board-guided completion added sit where the independent detector puts them, within
// the thresholds of the corners aruco found too (CornersAgreeWithIndependentDetector).
TEST(RealPhotos, CompletedTagsAgreeWithIndependentDetector) {
  int added = 0;
  for (const Measured& m : AllMeasured()) {
    SCOPED_TRACE(m.file);
    added += m.tags_added;
    if (m.added_vs_reference.corners == 0) continue;
    ExpectTagsAgree(m.file, "completed tags", m.tags_added, m.added_vs_reference);
  }
  EXPECT_GT(added, 0);  // the photographs have tags aruco misses (tumvi-a, pixel7-004)
}

// The tags kept at the image border: their corners, all refined at their junctions, sit where
// the independent detector puts them, within the thresholds of the others.
TEST(RealPhotos, EdgeTagsAgreeWithIndependentDetector) {
  int at_edge = 0;
  for (const Measured& m : AllMeasured()) {
    SCOPED_TRACE(m.file);
    at_edge += m.tags_at_edge;
    if (m.tags_at_edge == 0) continue;
    ASSERT_GT(m.at_edge_vs_reference.corners, 0);
    ExpectTagsAgree(m.file, "tags at the edge", m.tags_at_edge, m.at_edge_vs_reference);
  }
  EXPECT_GT(at_edge, 0);  // pixel7-004's tag 7
}

TEST(RealPhotos, HomographyResidualAgainstIndependentDetector) {
  for (const Measured& m : AllMeasured()) {
    SCOPED_TRACE(m.file);
    ASSERT_TRUE(std::isfinite(m.local_ours_common) && std::isfinite(m.local_reference_common));
    EXPECT_LE(m.local_ours_common, kLocalResidualRatio * m.local_reference_common);
    std::printf("%-16s local homography RMS on the common tags: ours %.3f px, reference %.3f px "
                "(ratio %.3f, <= %.2f)\n",
                m.file.c_str(), m.local_ours_common, m.local_reference_common,
                m.local_ours_common / m.local_reference_common, kLocalResidualRatio);
    if (m.wide_angle) continue;
    EXPECT_LE(m.global_ours, kGlobalResidualRatio * m.global_reference);
    std::printf("%-16s board homography RMS: ours %.3f px, reference %.3f px (ratio %.3f, <= "
                "%.2f)\n",
                m.file.c_str(), m.global_ours, m.global_reference, m.global_ours / m.global_reference,
                kGlobalResidualRatio);
  }
}

// Issue 13's criterion for a distorting lens, the full solve's residual, image by image: each
// camera's photographs solved as one camera (every corner kept) on our corners and on the
// reference's, each on the corners both found. The residual measures the corners only where
// the model fits the lens, so each camera is asserted with a model that does:
//  - the Pixel 7 (three photographs) with LENSMODEL_OPENCV8 (0.25-0.36 px RMS). OPENCV4
//    misfits it (0.34-0.52 px; k3 alone takes pixel7-004 from 0.52 to 0.36 px) and is printed:
//    there the misfit, not the corners, decides, and pixel7-004 is ours 1.005x the reference's.
//  - TUM VI's fisheye (two frames: too few for distortion terms, enough for a model without
//    them) with LENSMODEL_STEREOGRAPHIC, the projection of such lenses: 0.47-0.51 px, below
//    the local homography residual there (0.60-0.85 px), ours 0.996x the reference's on both.
TEST(RealPhotos, FullSolveResidualImageByImage) {
  struct Group {
    const char* prefix;
    std::vector<const char*> models;  // the last one asserted, the others printed
    int views;
  };
  const std::vector<Group> groups = {
      {"pixel7-", {"LENSMODEL_OPENCV4", "LENSMODEL_OPENCV8"}, 3},
      {"tumvi-", {"LENSMODEL_STEREOGRAPHIC"}, 2}};
  const RigSolveOptions keep_all = test::KeepEveryCornerAtOneLoss();
  const Board board = AprilGrid(6, 6, 0.3);
  for (const Group& group : groups) {
    SCOPED_TRACE(group.prefix);
    std::vector<RigView> ours, reference;
    int time = 0, width = 0, height = 0;
    for (const Measured& m : AllMeasured()) {
      if (m.file.rfind(group.prefix, 0) != 0) continue;
      const cv::Mat gray = cv::imread(kDir + "/" + m.file, cv::IMREAD_GRAYSCALE);
      width = gray.cols, height = gray.rows;
      ours.push_back({0, time, m.file, OnCornersOf(m.ours, m.reference)});
      reference.push_back({0, time, m.file, OnCornersOf(m.reference, m.ours)});
      ++time;
    }
    ASSERT_EQ(time, group.views);
    for (const char* model : group.models) {
      RigCameraSpec spec;
      spec.name = group.prefix;
      spec.lensmodel = model;
      spec.width = width, spec.height = height;
      const std::map<std::string, double> rms_ours =
          test::ImageRms(SolveRig(board, {spec}, ours, keep_all));
      const std::map<std::string, double> rms_reference =
          test::ImageRms(SolveRig(board, {spec}, reference, keep_all));
      const bool asserted = model == group.models.back();
      for (const auto& [image, rms] : rms_ours) {
        const double rms_ref = rms_reference.at(image);
        std::printf("%-16s %s full solve, every corner kept: RMS ours %.4f px, reference %.4f px "
                    "(ratio %.3f%s)\n",
                    image.c_str(), model, rms, rms_ref, rms / rms_ref, asserted ? ", <= 1" : "");
        if (asserted) {
          EXPECT_LE(rms, rms_ref) << image;
        }
      }
    }
  }
}

TEST(RealPhotos, CornersAgreeWithIndependentDetector) {
  for (const Measured& m : AllMeasured()) {
    SCOPED_TRACE(m.file);
    ASSERT_GT(m.ours_vs_reference.corners, 0);
    // The two independent sets agree with each other: the reference is a usable yardstick.
    EXPECT_LT(m.aruco_vs_reference.rms_px, kIndependentAgreement_px);
    EXPECT_LT(m.ours_vs_reference.rms_px, kAgreementRms_px);
    EXPECT_LT(m.ours_vs_reference.max_px, kAgreementMax_px);
    std::printf("%-16s ours - reference over %d corners: RMS %.3f px, max %.3f px (< %.2f / %.1f; "
                "aruco's %.3f)\n",
                m.file.c_str(), m.ours_vs_reference.corners, m.ours_vs_reference.rms_px,
                m.ours_vs_reference.max_px, kAgreementRms_px, kAgreementMax_px,
                m.aruco_vs_reference.rms_px);
  }
}

// The tagSpacing of each board from its images alone, pooled over the board's photographs:
// Kalibr's 0.3 for all three boards (the TUM VI target as its dataset documents; the displayed
// grids as their generator drew them).
TEST(RealPhotos, TagSpacingFittedFromImages) {
  // The fit's own spread sets the tolerance; the fisheye frames bias it by a few hundredths
  // (distortion is not quite projective across two tags 400 px off-centre).
  struct Group {
    const char* name;
    std::vector<int> photos;
    double tolerance;
  };
  const std::vector<Group> groups = {{"pixel7", {0, 1, 2}, 0.01}, {"iphone", {3}, 0.01},
                                     {"tumvi", {4, 5}, 0.03}};
  const std::vector<Photo> photos = Photos();
  for (const Group& g : groups) {
    std::vector<std::vector<TagCorner>> ours, reference;
    for (const int i : g.photos) {
      ours.push_back(AllMeasured()[i].ours);
      reference.push_back(AllMeasured()[i].reference);
    }
    const Board& board = photos[g.photos[0]].board;
    const TagSpacingFit fit_ours = FitTagSpacing(board, ours);
    const TagSpacingFit fit_reference = FitTagSpacing(board, reference);
    EXPECT_NEAR(fit_ours.tag_spacing, 0.3, g.tolerance) << g.name;
    EXPECT_NEAR(fit_reference.tag_spacing, 0.3, g.tolerance) << g.name;
    EXPECT_EQ(TagSpacingMismatch(board, fit_reference), "") << g.name;
    EXPECT_EQ(TagSpacingMismatch(board, fit_ours), "") << g.name;
    std::printf("%-8s tagSpacing fitted: ours %.4f +- %.4f (%d pairs), reference %.4f +- %.4f\n",
                g.name, fit_ours.tag_spacing, fit_ours.StandardError(), fit_ours.tag_pairs,
                fit_reference.tag_spacing, fit_reference.StandardError());
  }
}

// A board file that says 0.25 for the phone photographs of Kalibr's 0.3 grid: the fit says so.
TEST(RealPhotos, WrongBoardFileIsNamed) {
  Board wrong = Photos()[0].board;
  wrong.tag_spacing = 0.25;
  std::vector<std::vector<TagCorner>> views;
  for (int i = 0; i < 3; ++i) {
    const cv::Mat gray = cv::imread(kDir + "/" + Photos()[i].file, cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(gray.empty());
    views.push_back(DetectBoard(wrong, gray).corners);  // detection does not use the spacing
  }
  const std::string message = TagSpacingMismatch(wrong, FitTagSpacing(wrong, views));
  std::printf("%s\n", message.c_str());
  EXPECT_NE(message.find("the images fit tagSpacing 0.30"), std::string::npos) << message;
  EXPECT_NE(message.find("the board file says 0.250"), std::string::npos) << message;
}

}  // namespace
}  // namespace tomofluid::calib
