// The calibration report's PNG plots (calib/solve_plots.hpp): written by SaveRigSolve beside
// calib-report.yaml and named in it; they decode, have the documented size and show what they
// claim (arrows where corners were, a histogram peaked at zero, shaded cells where no corner was).
#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <yaml-cpp/yaml.h>

#include "rig_scene.hpp"
#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/calib/solve.hpp"
#include "tomofluid/calib/solve_plots.hpp"
#include "tomofluid/calib/solve_report.hpp"
#include "tomofluid/calib/synthetic_views.hpp"

namespace tomofluid::calib {
namespace {

using testing::RunCommand;
using testing::TempDir;

bool IsWhite(const cv::Vec3b& p) { return p[0] == 255 && p[1] == 255 && p[2] == 255; }

// Pixels that are not the white background.
int Inked(const cv::Mat& image) {
  int count = 0;
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) count += IsWhite(image.at<cv::Vec3b>(y, x)) ? 0 : 1;
  }
  return count;
}

TEST(SolvePlots, WrittenNamedDecodedSizedAndNotBlank) {
  const Board board = test::Grid();
  const std::vector<CameraModel> truth = test::TwoCameraRig();
  SyntheticCornerOptions synth;
  synth.noise_sigma_px = 0.04;
  std::vector<RigView> views =
      SynthesizeCornerViews(board, truth, test::BoardPoses(board, 10), synth);
  views[0].corners[5].pixel.x() += 4.0;  // one outlier for the red cross
  const RigSolveResult result = SolveRig(board, test::Specs(truth), views);
  ASSERT_EQ(result.dropped.size(), 1u);

  TempDir dir("solve_plots");
  const std::vector<std::string> written = SaveRigSolve(result, {}, dir.path(), true);
  // rig.yaml, 2 .cameramodel, 3 plots per camera, calib-report.yaml.
  ASSERT_EQ(written.size(), 10u);
  const YAML::Node report = YAML::LoadFile(dir / "calib-report.yaml");
  ASSERT_TRUE(report["plots"].IsSequence());
  EXPECT_EQ(report["plots"].size(), 6u);
  for (const CameraModel& camera : truth) {
    SCOPED_TRACE(camera.name);
    for (const std::string suffix :
         {"-residuals.png", "-residual-histogram.png", "-coverage.png"}) {
      const std::string name = camera.name + suffix;
      bool listed = false;
      for (const YAML::Node& plot : report["plots"]) listed |= plot.as<std::string>() == name;
      EXPECT_TRUE(listed) << name;
      const cv::Mat image = cv::imread(dir / name, cv::IMREAD_COLOR);
      ASSERT_FALSE(image.empty()) << name;
      // 1024 x 1024 imager: 1000 x 1000 inside a 40 px frame.
      const cv::Size expected = suffix == std::string("-residual-histogram.png")
                                    ? cv::Size(kHistogramPlotWidth, kHistogramPlotHeight)
                                    : cv::Size(1080, 1080);
      EXPECT_EQ(image.size(), expected) << name;
      // More than the frame and the title: at least 1 % of the pixels carry ink.
      EXPECT_GT(Inked(image), image.total() / 100) << name;
    }
  }

  // Where camera 0 saw a corner, its plots have ink; the outlier's red cross is there.
  const cv::Mat residuals = PlotResiduals(result, 0), coverage = PlotCoverage(result, 0);
  int checked = 0;
  for (const CornerResidual& r : result.residuals) {
    if (r.camera != 0 || ++checked > 50) continue;
    const cv::Point at(40 + static_cast<int>(std::lround((r.x_px + 0.5) * 1000.0 / 1024 - 0.5)),
                       40 + static_cast<int>(std::lround((r.y_px + 0.5) * 1000.0 / 1024 - 0.5)));
    EXPECT_FALSE(IsWhite(residuals.at<cv::Vec3b>(at))) << r.image << " tag " << r.tag_id;
    EXPECT_FALSE(IsWhite(coverage.at<cv::Vec3b>(at))) << r.image << " tag " << r.tag_id;
  }
  const DroppedCorner& outlier = result.dropped[0];
  const cv::Vec3b cross = residuals.at<cv::Vec3b>(
      40 + static_cast<int>(std::lround((outlier.y_px + 0.5) * 1000.0 / 1024 - 0.5)),
      40 + static_cast<int>(std::lround((outlier.x_px + 0.5) * 1000.0 / 1024 - 0.5)));
  EXPECT_GT(cross[2], 150);  // red (BGR)
  EXPECT_LT(cross[0], 100);

  // The boards never reach the imager's top-left corner cell: it is shaded, and coverage < 1.
  const double fraction = CoverageFraction(result, 0);
  EXPECT_GT(fraction, 0.2);
  EXPECT_LT(fraction, 1.0);
  int shaded_cells = 0;
  for (int j = 0; j < kCoverageGrid; ++j) {
    for (int i = 0; i < kCoverageGrid; ++i) {
      const cv::Vec3b centre =
          coverage.at<cv::Vec3b>(40 + (2 * j + 1) * 1000 / (2 * kCoverageGrid),
                                 40 + (2 * i + 1) * 1000 / (2 * kCoverageGrid));
      shaded_cells += centre == cv::Vec3b(225, 225, 250) ? 1 : 0;
    }
  }
  // A cell centre may carry a dot or an outline even when the cell is empty... never the reverse.
  EXPECT_LE(shaded_cells, std::lround((1 - fraction) * kCoverageGrid * kCoverageGrid));
  EXPECT_GT(shaded_cells, 0);

  // The histogram of Gaussian residuals peaks in its middle bar: ink just above the axis there,
  // none at the far ends' tops.
  const cv::Mat histogram = PlotResidualHistogram(result, 0);
  const int middle = (60 + kHistogramPlotWidth - 20) / 2;
  EXPECT_FALSE(IsWhite(histogram.at<cv::Vec3b>(kHistogramPlotHeight - 55, middle)));
  EXPECT_TRUE(IsWhite(histogram.at<cv::Vec3b>(60, 70)));
}

// `tomofluid calib solve` on rendered images of the two-camera rig with --volume: the plots are
// written beside the report and named in it, rig.yaml carries the volume, and the report gives
// the rays' error in its voxels.
TEST(SolvePlots, CalibSolveWritesThePlotsAndTheRayErrorInVoxels) {
  TempDir dir("solve_plots_cli");
  const std::vector<CameraModel> cameras = test::TwoCameraRig();
  const std::string board_file =
      std::string(TOMOFLUID_SOURCE_DIR) + "/configs/boards/apriltag_grid_7x5_25mm.yaml";
  const Board board = LoadBoard(board_file);
  test::RenderViews(board, cameras, test::BoardPoses(board, 6), dir.path());
  const std::string out = dir / "out";
  const testing::CommandResult run = RunCommand(fmt::format(
      "{} calib solve --board {} --camera cam0={} --camera cam1={} --model LENSMODEL_OPENCV4 "
      "--volume -0.05,-0.05,0.55,0.05,0.05,0.65 --voxel-size 0.0005 --out {} 2>&1",
      TOMOFLUID_CLI, board_file, dir / "cam0", dir / "cam1", out));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const Rig rig = LoadRig(out + "/rig.yaml");
  ASSERT_TRUE(rig.volume.has_value());
  EXPECT_EQ(rig.volume->voxel_size_m, 0.0005);
  EXPECT_EQ(rig.volume->min_m, Eigen::Vector3d(-0.05, -0.05, 0.55));
  const YAML::Node report = YAML::LoadFile(out + "/calib-report.yaml");
  ASSERT_EQ(report["plots"].size(), 6u);
  for (const YAML::Node& plot : report["plots"]) {
    const cv::Mat image = cv::imread(out + "/" + plot.as<std::string>(), cv::IMREAD_COLOR);
    EXPECT_FALSE(image.empty()) << plot.as<std::string>();
    EXPECT_GT(Inked(image), image.total() / 100) << plot.as<std::string>();
  }
  for (int c = 0; c < 2; ++c) {
    const YAML::Node ray = report["cameras"][c]["ray_uncertainty"];
    EXPECT_EQ(ray["box"].as<std::string>(), "volume");
    // 0.5 mm voxels: the millimetres doubled.
    EXPECT_NEAR(ray["mean_voxels"].as<double>(), 2 * ray["mean_mm"].as<double>(),
                1e-3 * ray["mean_voxels"].as<double>() + 1e-4);
    EXPECT_GT(ray["mean_voxels"].as<double>(), 0.0);
  }
  EXPECT_GT(report["cameras"][1]["pose_uncertainty"]["rotation_deg"].as<double>(), 0.0);
}

// Bad volume flags are refused before any image is read, in one line naming the flag.
TEST(SolvePlots, BadVolumeFlagsAreOneLineErrors) {
  TempDir dir("solve_volume_flags");
  const std::string solve = fmt::format(
      "{} calib solve --board {}/configs/boards/apriltag_grid_7x5_25mm.yaml --camera cam0={} "
      "--out {} ",
      TOMOFLUID_CLI, TOMOFLUID_SOURCE_DIR, dir.path(), dir / "out");
  testing::ExpectOneLineError(RunCommand(solve + "--volume 0,0,0,1,1,1 2>&1"),
                              "--volume needs --voxel-size");
  testing::ExpectOneLineError(RunCommand(solve + "--voxel-size 0.001 2>&1"),
                              "--voxel-size: given without --volume");
  testing::ExpectOneLineError(
      RunCommand(solve + "--volume 0,0,0,1,1,-1 --voxel-size 0.001 2>&1"),
      "--volume: max_m.z = -1 is not above min_m.z = 0");
  testing::ExpectOneLineError(
      RunCommand(solve + "--volume-from " + (dir / "missing.yaml") + " 2>&1"), "missing.yaml");
  // A rig file without a volume box.
  Rig rig;
  rig.cameras = test::TwoCameraRig();
  SaveRig(rig, dir / "rig.yaml");
  testing::ExpectOneLineError(RunCommand(solve + "--volume-from " + (dir / "rig.yaml") + " 2>&1"),
                              "rig.yaml: volume: missing");
}

// The lines of `command`'s help whose option has no description. CLI11 puts an option's
// description at column kColumn, or on the next line (indented that far) when the name and type
// are wider. *options counts the option lines.
std::vector<std::string> UndescribedOptions(const std::string& help, int* options) {
  std::vector<std::string> lines, undescribed;
  std::istringstream stream(help);
  for (std::string line; std::getline(stream, line);) lines.push_back(line);
  constexpr size_t kColumn = 30;
  *options = 0;
  for (size_t i = 0; i < lines.size(); ++i) {
    const std::string& line = lines[i];
    const size_t start = line.find_first_not_of(' ');
    if (start == std::string::npos || start >= kColumn || line[start] != '-') continue;
    ++*options;
    const bool same_line = line.size() > kColumn && line[kColumn - 1] == ' ' &&
                           line.find_first_not_of(' ', kColumn) != std::string::npos;
    const bool next_line = i + 1 < lines.size() &&
                           lines[i + 1].find_first_not_of(' ') == kColumn;
    if (!same_line && !next_line) undescribed.push_back(line);
  }
  return undescribed;
}

// `calib solve --help` names the plots and the volume flags; it and `calib detect --help`
// describe every flag.
TEST(SolvePlots, HelpNamesThePlotsAndDocumentsEveryFlag) {
  const std::string cli = TOMOFLUID_CLI;
  const testing::CommandResult solve = RunCommand(cli + " calib solve --help");
  ASSERT_EQ(solve.exit_code, 0) << solve.output;
  for (const char* expected : {"NAME-residuals.png", "NAME-residual-histogram.png",
                               "NAME-coverage.png", "--volume", "--voxel-size", "--volume-from"}) {
    EXPECT_NE(solve.output.find(expected), std::string::npos) << expected;
  }
  int options = 0;
  EXPECT_EQ(UndescribedOptions(solve.output, &options), std::vector<std::string>{});
  EXPECT_GE(options, 20);
  const testing::CommandResult detect = RunCommand(cli + " calib detect --help");
  ASSERT_EQ(detect.exit_code, 0) << detect.output;
  EXPECT_EQ(UndescribedOptions(detect.output, &options), std::vector<std::string>{});
  EXPECT_GE(options, 6);
  // The check itself: a bare option line fails it.
  EXPECT_EQ(UndescribedOptions("Options:\n  --foo TEXT\n  --bar TEXT                  bar\n",
                               &options),
            std::vector<std::string>{"  --foo TEXT"});
}

}  // namespace
}  // namespace tomofluid::calib
