// Chessboards in real photographs (tests/data/chessboard-photos, issue 13): what real data shows
// without ground truth, as real_photos_test.cpp does for the AprilGrids. Two cameras, two
// boards: a Microsoft LifeCam HD-3000 (1280 x 720) looking at a 10 x 10 chessboard shown on a
// phone, and a Raspberry Pi camera (640 x 480) looking at a printed 7 x 7 one. Per image, our
// corners (DetectBoard: mrgingham through DetectChessboard) against an independent detector's,
// OpenCV's findChessboardCornersSB, stored beside each image
// (tools/bench/chessboard_reference.py). Measured:
//  - where each finds the board;
//  - corner-by-corner agreement where both do;
//  - the planar-homography residual, over the whole board and locally (each 4 x 4 block of
//    corners, where the lenses' distortion is nearly projective);
//  - a full solve of each camera (LENSMODEL_OPENCV4) on either set of corners: its residual,
//    and the corners its outlier rejection drops; and `tomofluid calib solve` on one camera's
//    folder as a user runs it.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "solve_checks.hpp"
#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/board_fit.hpp"
#include "tomofluid/calib/chessboard.hpp"
#include "tomofluid/calib/detect.hpp"
#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib {
namespace {

using testing::RunCommand;
using testing::TempDir;

const std::string kDir = std::string(TOMOFLUID_SOURCE_DIR) + "/tests/data/chessboard-photos";

struct Photo {
  std::string file;  // under the camera's folder
  // Whether we find the board today (a floor against regressions, also where the reference
  // does not: lifecam img12).
  bool found_now;
};

struct Camera {
  std::string name;  // the folder, and the board file NAME.yaml beside it
  std::vector<Photo> photos;
};

std::vector<Camera> Cameras() {
  return {{"lifecam-1280",
           {{"img0.png", true}, {"img2.png", true}, {"img4.png", true}, {"img6.png", true},
            {"img8.png", true}, {"img10.png", true}, {"img12.png", true}}},
          {"picam-640",
           {{"img1.jpg", true}, {"img3.jpg", true}, {"img5.jpg", true}, {"img7.jpg", true},
            {"img9.jpg", true}, {"img11.jpg", true}, {"img13.jpg", true}, {"img15.jpg", true},
            {"img17.jpg", true}, {"img19.jpg", true}, {"img21.jpg", true}, {"img23.jpg", true},
            {"img25.jpg", true}}}};
}

Board BoardOf(const Camera& camera) { return LoadBoard(kDir + "/" + camera.name + ".yaml"); }

// IMAGE.opencv.txt: `index x_px y_px` rows, none where OpenCV found no board.
std::vector<TagCorner> ReadReference(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path << ": cannot open";
  std::vector<TagCorner> corners;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream row(line);
    TagCorner c;
    c.corner = 0;
    row >> c.tag_id >> c.pixel.x() >> c.pixel.y();
    if (row) corners.push_back(c);
  }
  return corners;
}

// Each 4 x 4 block of inner corners against its own homography: the RMS of the residual norms
// over all blocks (each corner counted in every block it is in).
double LocalHomographyRms_px(const Board& board, const std::vector<TagCorner>& corners) {
  const int n = board.corner_cols, k = 4;
  if (static_cast<int>(corners.size()) != n * n) return NAN;
  std::vector<const TagCorner*> by_index(n * n, nullptr);
  for (const TagCorner& c : corners) by_index[c.tag_id] = &c;
  double sum = 0;
  int count = 0;
  for (int y0 = 0; y0 + k <= n; ++y0) {
    for (int x0 = 0; x0 + k <= n; ++x0) {
      std::vector<TagCorner> block;
      for (int y = y0; y < y0 + k; ++y) {
        for (int x = x0; x < x0 + k; ++x) block.push_back(*by_index[y * n + x]);
      }
      Eigen::Matrix3d pixel_from_board;
      const double rms = HomographyRms_px(board, block, &pixel_from_board);
      if (!std::isfinite(rms)) return NAN;
      sum += rms * rms * block.size();
      count += static_cast<int>(block.size());
    }
  }
  return std::sqrt(sum / count);
}

struct Agreement {
  int corners = 0;
  double rms_px = NAN, max_px = NAN;
};
Agreement Compare(const std::vector<TagCorner>& a, const std::vector<TagCorner>& b) {
  std::map<int, Eigen::Vector2d> in_a;
  for (const TagCorner& c : a) in_a[c.tag_id] = c.pixel;
  Agreement out;
  double sum = 0, worst = 0;
  for (const TagCorner& c : b) {
    const auto it = in_a.find(c.tag_id);
    if (it == in_a.end()) continue;
    const double d = (c.pixel - it->second).norm();
    sum += d * d;
    worst = std::max(worst, d);
    ++out.corners;
  }
  if (out.corners) out.rms_px = std::sqrt(sum / out.corners), out.max_px = worst;
  return out;
}

struct Measured {
  std::string camera, file;
  bool found_now = false;
  bool ours_found = false, clahe_found = false, reference_found = false;
  double global_ours = NAN, global_reference = NAN, local_ours = NAN, local_reference = NAN;
  Agreement agreement;
  std::vector<TagCorner> ours, reference;
};

const std::vector<Measured>& AllMeasured() {
  static const std::vector<Measured> all = [] {
    std::vector<Measured> out;
    for (const Camera& camera : Cameras()) {
      const Board board = BoardOf(camera);
      for (const Photo& photo : camera.photos) {
        Measured m;
        m.camera = camera.name;
        m.file = photo.file;
        m.found_now = photo.found_now;
        const std::string path = kDir + "/" + camera.name + "/" + photo.file;
        const cv::Mat gray = cv::imread(path, cv::IMREAD_GRAYSCALE);
        EXPECT_FALSE(gray.empty()) << path << ": cannot read";
        if (gray.empty()) continue;
        m.ours = DetectBoard(board, gray).corners;
        ChessboardDetectOptions clahe_only;  // mrgingham alone, with CLAHE
        clahe_only.retry_without_clahe = false;
        clahe_only.opencv_fallback = false;
        m.clahe_found = !DetectChessboard(board, gray, clahe_only, DetectOptions{}.edge_margin_px)
                             .corners.empty();
        m.reference = ReadReference(path + ".opencv.txt");
        m.ours_found = !m.ours.empty();
        m.reference_found = !m.reference.empty();
        if (m.reference_found) {
          EXPECT_EQ(m.reference.size(), size_t(board.NumCorners())) << path;
        }
        m.global_ours = HomographyRms_px(board, m.ours);
        m.global_reference = HomographyRms_px(board, m.reference);
        m.local_ours = LocalHomographyRms_px(board, m.ours);
        m.local_reference = LocalHomographyRms_px(board, m.reference);
        m.agreement = Compare(m.reference, m.ours);
        out.push_back(m);
      }
    }
    std::printf("found: o = ours (mrgingham; CLAHE first), c = mrgingham with CLAHE only, r = "
                "OpenCV findChessboardCornersSB (stored); px\n");
    std::printf("%-26s %7s %22s %22s %18s\n", "image", "o/c/r", "board H rms o/r",
                "local H rms o/r", "ours-ref rms/max");
    for (const Measured& m : out) {
      std::printf("%-26s %d/%d/%d   %9.3f/%9.3f   %9.3f/%9.3f   %7.3f/%7.3f\n",
                  (m.camera + "/" + m.file).c_str(), int(m.ours_found), int(m.clahe_found),
                  int(m.reference_found), m.global_ours, m.global_reference, m.local_ours,
                  m.local_reference, m.agreement.rms_px, m.agreement.max_px);
    }
    return out;
  }();
  return all;
}

// Levels reached on the vendored images (docs/BENCHMARKS.md, "Chessboard photographs"), each
// with a margin for the two detectors' noise.
// ours - reference, corner by corner: 0.29-0.39 px RMS per image on the Pi camera, 0.61-0.92 px
// on the LifeCam, 0.568 px over all 19 (mrgingham's own corners: 0.24-0.62, 0.408 over 18). The
// two disagree by more than either's local residual (ours 0.06-0.32 px, the reference's
// 0.16-0.47): the scenes (a phone screen's pixels under the LifeCam, JPEG at 640 x 480) leave
// corners that each detector places its own way. Since the cross window
// (ChessboardDetectOptions::cross_window) the LifeCam's corners differ from the reference's by
// a shift per image of 0.33-0.52 px (the mean of ours - reference), which no homography
// residual can arbitrate (a shift is a homography); the Pi camera's mean shift fell from
// 0.07-0.27 to 0.02-0.15 px.
constexpr double kAgreementRms_px = 1.0;
constexpr double kAgreementPooledRms_px = 0.6;
// A corner labelled with the wrong board point is a pitch (> 30 px here) off. Measured worst
// 3.36 px: lifecam-1280/img0's corner under a glare spot on the phone screen, where mrgingham's
// corner is the one off (its local residual 0.44 px against the reference's 0.19); the next
// worst 1.62 px.
constexpr double kAgreementMax_px = 4.0;
// Homography residuals pooled over each camera's images that both found, ours / reference:
// measured 0.405 / 0.732 (LifeCam / Pi camera) locally, 0.894 / 0.864 over the board (with
// mrgingham's own corners: 0.865 / 1.034 and 0.937 / 1.037).
constexpr double kLocalResidualRatio = 0.85;
constexpr double kGlobalResidualRatio = 0.95;
// The full solve's RMS over every corner (no outlier rejection) on the images both found, ours
// / reference, LENSMODEL_OPENCV4: measured 0.898 / 0.827 (mrgingham's own corners 0.933 /
// 1.042).
constexpr double kSolveResidualRatio = 0.95;
// Image by image the full solve's residual measures the corners only where the model fits the
// lens. OPENCV4 does not fit the LifeCam at the imager's edges: 7.0 px at img0's top-left
// corner, where the two detectors agree within 0.6 px; there the misfit decides (img0 ours
// 1.172x the reference's, every other image 0.57-0.95x, the Pi camera's 0.71-0.95x). The
// image-by-image criterion is asserted with a splined model, kSplined, which does fit: image by
// image ours / reference 0.44-0.74 (LifeCam), 0.65-0.84 (Pi camera).
constexpr const char* kSplined = "LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=10_Ny=6_fov_x_deg=80";
constexpr double kSolveImageResidualRatio = 1.0;
// The model fits where its pooled residual norm is within this factor of the corners' own local
// homography residual (lens-free; each 4 x 4 block's homography takes 8 of its 32 coordinates,
// so noise alone leaves 0.87 of it): with kSplined measured 1.82 (LifeCam) and 1.07 (Pi
// camera), with OPENCV4 5.47 and 1.36.
constexpr double kFitsTheLensFactor = 2.0;
// Issue 13: the solve drops at most 1 % of real corners, unless the independent detector's
// corners are dropped too; then at most 1 % more of ours than of its.
constexpr double kMaxDroppedFraction = 0.01;

TEST(ChessboardPhotos, FoundWhereTheIndependentDetectorFindsIt) {
  int ours = 0, reference = 0, clahe = 0;
  for (const Measured& m : AllMeasured()) {
    SCOPED_TRACE(m.camera + "/" + m.file);
    if (m.found_now) {
      EXPECT_TRUE(m.ours_found) << "board lost";
    }
    // The CLAHE retry only adds: a board found with CLAHE is still found.
    if (m.clahe_found) {
      EXPECT_TRUE(m.ours_found);
    }
    // Issue 13: found wherever the independent detector finds it (lifecam img10 through the
    // OpenCV fallback, ChessboardDetectOptions::opencv_fallback).
    if (m.reference_found) {
      EXPECT_TRUE(m.ours_found) << "the reference finds the board, we do not";
    }
    ours += m.ours_found, reference += m.reference_found, clahe += m.clahe_found;
  }
  std::printf("boards found: ours %d, mrgingham with CLAHE only %d, reference %d of %zu images\n",
              ours, clahe, reference, AllMeasured().size());
  EXPECT_GT(ours, clahe) << "the retry without CLAHE finds the Raspberry Pi camera's boards";
}

TEST(ChessboardPhotos, CornersAgreeWithIndependentDetector) {
  int compared = 0, corners = 0;
  double sum_sq = 0;
  for (const Measured& m : AllMeasured()) {
    SCOPED_TRACE(m.camera + "/" + m.file);
    if (!m.ours_found || !m.reference_found) continue;
    ASSERT_EQ(m.agreement.corners, static_cast<int>(m.ours.size()));
    EXPECT_LT(m.agreement.rms_px, kAgreementRms_px);
    EXPECT_LT(m.agreement.max_px, kAgreementMax_px);
    sum_sq += m.agreement.rms_px * m.agreement.rms_px * m.agreement.corners;
    corners += m.agreement.corners;
    ++compared;
  }
  const double pooled = std::sqrt(sum_sq / std::max(1, corners));
  std::printf("ours - reference over %d images, %d corners: RMS %.3f px (< %.2f)\n", compared,
              corners, pooled, kAgreementPooledRms_px);
  EXPECT_LT(pooled, kAgreementPooledRms_px);
  EXPECT_GE(compared, 15);
}

TEST(ChessboardPhotos, HomographyResidualAgainstIndependentDetector) {
  for (const Camera& camera : Cameras()) {
    SCOPED_TRACE(camera.name);
    double local_ours = 0, local_reference = 0, global_ours = 0, global_reference = 0;
    int images = 0;
    for (const Measured& m : AllMeasured()) {
      if (m.camera != camera.name || !m.ours_found || !m.reference_found) continue;
      local_ours += m.local_ours * m.local_ours, local_reference += m.local_reference * m.local_reference;
      global_ours += m.global_ours * m.global_ours, global_reference += m.global_reference * m.global_reference;
      ++images;
      // Image by image, locally (where the lens is nearly projective): measured ratios
      // 0.30-0.84 on all 18 images.
      EXPECT_LE(m.local_ours, m.local_reference) << m.file;
    }
    ASSERT_GT(images, 0);
    local_ours = std::sqrt(local_ours / images), local_reference = std::sqrt(local_reference / images);
    global_ours = std::sqrt(global_ours / images), global_reference = std::sqrt(global_reference / images);
    std::printf("%-13s %2d images: local H RMS ours %.3f, reference %.3f (ratio %.3f, <= %.2f); "
                "board H RMS ours %.3f, reference %.3f (ratio %.3f, <= %.2f)\n",
                camera.name.c_str(), images, local_ours, local_reference, local_ours / local_reference,
                kLocalResidualRatio, global_ours, global_reference, global_ours / global_reference,
                kGlobalResidualRatio);
    EXPECT_LE(local_ours, kLocalResidualRatio * local_reference);
    EXPECT_LE(global_ours, kGlobalResidualRatio * global_reference);
  }
}

// One camera's views: every image whose corners `pick` gives (empty: not used).
RigSolveResult SolveCamera(const Camera& camera, bool reference, bool common_only,
                           const RigSolveOptions& options,
                           const std::string& model = "LENSMODEL_OPENCV4") {
  RigCameraSpec spec;
  spec.name = camera.name;
  spec.lensmodel = model;
  std::vector<RigView> views;
  int time = 0;
  for (const Measured& m : AllMeasured()) {
    if (m.camera != camera.name) continue;
    ++time;
    if (common_only && !(m.ours_found && m.reference_found)) continue;
    const std::vector<TagCorner>& corners = reference ? m.reference : m.ours;
    if (corners.empty()) continue;
    const cv::Mat gray = cv::imread(kDir + "/" + camera.name + "/" + m.file, cv::IMREAD_GRAYSCALE);
    spec.width = gray.cols, spec.height = gray.rows;
    views.push_back({0, time, m.file, corners});
  }
  return SolveRig(BoardOf(camera), {spec}, views, options);
}

TEST(ChessboardPhotos, FullSolveResidualAndDroppedCorners) {
  for (const Camera& camera : Cameras()) {
    SCOPED_TRACE(camera.name);
    const RigSolveOptions keep_all = test::KeepEveryCornerAtOneLoss();
    const RigSolveResult ours = SolveCamera(camera, false, true, keep_all);
    const RigSolveResult reference = SolveCamera(camera, true, true, keep_all);
    const RigSolveResult ours_default = SolveCamera(camera, false, false, {});
    const RigSolveResult reference_default = SolveCamera(camera, true, false, {});
    const CameraSolveStats& o = ours.stats[0];
    const CameraSolveStats& r = reference.stats[0];
    const CameraSolveStats& od = ours_default.stats[0];
    const CameraSolveStats& rd = reference_default.stats[0];
    std::printf("%-13s OPENCV4 on the %d views both found, every corner kept: RMS ours %.4f px, "
                "reference %.4f px (ratio %.3f, <= %.2f)\n",
                camera.name.c_str(), o.views, o.rms_px, r.rms_px, o.rms_px / r.rms_px,
                kSolveResidualRatio);
    std::printf("%-13s default solve on every view found: ours %d views, %d corners kept, %d "
                "dropped, RMS %.4f px; reference %d views, %d kept, %d dropped, RMS %.4f px\n",
                camera.name.c_str(), od.views, od.corners, od.dropped, od.rms_px, rd.views,
                rd.corners, rd.dropped, rd.rms_px);
    EXPECT_EQ(o.views, r.views);
    EXPECT_LE(o.rms_px, kSolveResidualRatio * r.rms_px);
    // Image by image (issue 13's criterion on distorting lenses: the full solve's residual),
    // with a model that fits the lens; OPENCV4's printed beside it.
    const RigSolveResult ours_splined = SolveCamera(camera, false, true, keep_all, kSplined);
    const RigSolveResult reference_splined = SolveCamera(camera, true, true, keep_all, kSplined);
    double local2 = 0;
    int images = 0;
    for (const Measured& m : AllMeasured()) {
      if (m.camera != camera.name || !m.ours_found || !m.reference_found) continue;
      local2 += m.local_ours * m.local_ours, ++images;
    }
    const double local = std::sqrt(local2 / images);
    // rms_px is per coordinate, the homography residuals are norms.
    const double splined_norm = std::sqrt(2.0) * ours_splined.stats[0].rms_px;
    std::printf("%-13s pooled RMS norm ours: OPENCV4 %.4f px, splined %.4f px; local homography "
                "%.4f px (splined / local %.2f, <= %.1f)\n",
                camera.name.c_str(), std::sqrt(2.0) * o.rms_px, splined_norm, local,
                splined_norm / local, kFitsTheLensFactor);
    EXPECT_LE(splined_norm, kFitsTheLensFactor * local);
    const std::map<std::string, double> per_ours = test::ImageRms(ours_splined);
    const std::map<std::string, double> per_reference = test::ImageRms(reference_splined);
    const std::map<std::string, double> per_ours4 = test::ImageRms(ours);
    const std::map<std::string, double> per_reference4 = test::ImageRms(reference);
    for (const auto& [image, rms] : per_ours) {
      const double rms_reference = per_reference.at(image);
      std::printf("%-13s %-10s full-solve RMS ours / reference: splined %.4f / %.4f px (ratio "
                  "%.3f, <= %.1f); OPENCV4 %.4f / %.4f px (ratio %.3f)\n",
                  camera.name.c_str(), image.c_str(), rms, rms_reference, rms / rms_reference,
                  kSolveImageResidualRatio, per_ours4.at(image), per_reference4.at(image),
                  per_ours4.at(image) / per_reference4.at(image));
      EXPECT_LE(rms, kSolveImageResidualRatio * rms_reference) << image;
    }
    const double dropped = double(od.dropped) / (od.corners + od.dropped);
    const double dropped_reference = double(rd.dropped) / (rd.corners + rd.dropped);
    EXPECT_LE(dropped, std::max(kMaxDroppedFraction, dropped_reference + kMaxDroppedFraction));
  }
}

// As a user runs it: `tomofluid calib solve` on the Raspberry Pi camera's folder (its board
// file beside it), detection included.
TEST(ChessboardPhotos, CalibSolveCliDropsAtMostOnePercent) {
  TempDir dir("chessboard_photos");
  const std::string out = dir / "out";
  const auto run = RunCommand(fmt::format(
      "{} calib solve --board {}/picam-640.yaml --camera picam={}/picam-640 --model "
      "LENSMODEL_OPENCV4 --out {} 2>&1",
      TOMOFLUID_CLI, kDir, kDir, out));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const std::string report = testing::ReadText(out + "/calib-report.yaml");
  const auto field = [&](const std::string& key) {
    const size_t at = report.find("    " + key + ": ");
    EXPECT_NE(at, std::string::npos) << key << "\n" << report;
    return at == std::string::npos ? -1.0 : std::stod(report.substr(at + key.size() + 6));
  };
  const double views = field("views"), kept = field("corners"), dropped = field("corners_dropped");
  const double rms = field("rms_px");
  std::printf("tomofluid calib solve, picam-640: %.0f views, %.0f corners kept, %.0f dropped "
              "(%.2f %%), RMS %.4f px\n",
              views, kept, dropped, 100 * dropped / (kept + dropped), rms);
  EXPECT_EQ(views, 13);
  EXPECT_LE(dropped, kMaxDroppedFraction * (kept + dropped));
}

}  // namespace
}  // namespace tomofluid::calib
