// `tomofluid calib solve` end to end on rendered board images with exact ground truth: render,
// detect (through the CLI's cache), solve, write rig.yaml / .cameramodel / calib-report.yaml, read
// them back as `tomofluid recon` and mrcal do. Plus its one-line errors for bad input.
#include <cmath>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "calib_test_models.hpp"
#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/board_render.hpp"
#include "tomofluid/calib/rig.hpp"

namespace tomofluid::calib {
namespace {

namespace fs = std::filesystem;
using testing::ExpectOneLineError;
using testing::RunCommand;
using testing::TempDir;

constexpr double kPi = 3.14159265358979323846;

const std::string& BoardFile() {
  static const std::string path =
      std::string(TOMOFLUID_SOURCE_DIR) + "/configs/boards/apriltag_grid_7x5_25mm.yaml";
  return path;
}

std::string Solve(const std::string& extra) {
  return std::string(TOMOFLUID_CLI) + " calib solve --board " + BoardFile() + " " + extra;
}

// Two small cameras 40 deg apart looking at a point 0.55 m in front of camera 0; OPENCV4 lenses
// with mild barrel distortion. Small images keep the test fast (rendering and detection
// dominate).
std::vector<CameraModel> TwoCameras() {
  std::vector<CameraModel> cameras;
  const Eigen::Vector3d target(0.0, 0.0, 0.55);
  for (int i = 0; i < 2; ++i) {
    CameraModel camera;
    camera.name = fmt::format("cam{}", i);
    camera.width = 640;
    camera.height = 512;
    camera.lensmodel = "LENSMODEL_OPENCV4";
    camera.intrinsics = {760.0 + 5 * i, 761.5 + 5 * i, 319.2 + i, 256.3 - i, -0.08, 0.05, 2e-4, -1e-4};
    camera.rt_cam_from_world = test::RingCameraPose(40.0 * i, target, 0.55);
    cameras.push_back(camera);
  }
  return cameras;
}

// Rendered once for every test of the suite: cam0/NNN.png and cam1/NNN.png, 7 board poses facing
// between the cameras and tilted, some cut by the image edges.
class CalibSolveCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<TempDir>("calib_solve");
    const Board board = LoadBoard(BoardFile());
    cameras_ = TwoCameras();
    BoardRenderOptions render;
    render.blur_sigma_px = 0.7;
    render.noise_sigma = 2.0;
    const struct {
      double tilt_x, facing;
      Eigen::Vector3d centre;
    } poses[] = {{25, 5, {0.0, 0.0, 0.55}},     {-30, 35, {0.03, 0.02, 0.57}},
                 {15, 20, {-0.04, -0.03, 0.52}}, {-10, 45, {0.05, 0.0, 0.6}},
                 {35, 25, {0.0, 0.04, 0.55}},    {-25, 10, {-0.02, -0.02, 0.5}},
                 {10, 30, {0.06, -0.04, 0.58}}};
    for (size_t c = 0; c < cameras_.size(); ++c) {
      fs::create_directories(*dir_ / cameras_[c].name);
      const RayBundle rays = ComputeRays(cameras_[c], 1);
      for (size_t t = 0; t < std::size(poses); ++t) {
        render.seed = 100 * c + t;
        const Pose world_from_board =
            BoardFacingCamera(board, poses[t].tilt_x, poses[t].facing, poses[t].centre);
        const RenderedBoard r = RenderBoard(board, cameras_[c], rays, world_from_board, render);
        cv::imwrite(fmt::format("{}/{}/{:03d}.png", dir_->path(), cameras_[c].name, t), r.image);
      }
    }
  }
  static void TearDownTestSuite() { dir_.reset(); }

  static std::unique_ptr<TempDir> dir_;
  static std::vector<CameraModel> cameras_;
};
std::unique_ptr<TempDir> CalibSolveCli::dir_;
std::vector<CameraModel> CalibSolveCli::cameras_;

// One test for everything that needs the rendered images: each CTest test is its own process,
// and rendering is most of the cost.
TEST_F(CalibSolveCli, RenderedRigEndToEnd) {
  const std::string out = *dir_ / "out";
  const auto run = RunCommand(Solve(fmt::format("--camera cam0={} --camera cam1={} --model "
                                                "LENSMODEL_OPENCV4 --out {}",
                                                *dir_ / "cam0", *dir_ / "cam1", out)));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  // What `tomofluid recon` reads.
  const Rig rig = LoadRig(out + "/rig.yaml");
  ASSERT_EQ(rig.cameras.size(), 2u);
  const Pose world_from_cam0 = cameras_[0].CamFromWorld().Inverse();
  for (size_t c = 0; c < 2; ++c) {
    const CameraModel& truth = cameras_[c];
    const CameraModel& solved = rig.cameras[c];
    SCOPED_TRACE(truth.name);
    EXPECT_EQ(solved.name, truth.name);
    EXPECT_EQ(solved.lensmodel, "LENSMODEL_OPENCV4");
    const Pose true_cam_from_cam0 = truth.CamFromWorld() * world_from_cam0;
    const Pose s = solved.CamFromWorld();
    const double angle_deg =
        Eigen::AngleAxisd(true_cam_from_cam0.rotation.transpose() * s.rotation).angle() * 180 / kPi;
    const double shift_mm = (true_cam_from_cam0.translation - s.translation).norm() * 1e3;
    std::printf("%s: fx %.3f fy %.3f (true %.1f %.1f), cx %.3f cy %.3f (true %.1f %.1f), "
                "rotation %.4f deg, translation %.3f mm\n",
                truth.name.c_str(), solved.intrinsics[0], solved.intrinsics[1], truth.intrinsics[0],
                truth.intrinsics[1], solved.intrinsics[2], solved.intrinsics[3], truth.intrinsics[2],
                truth.intrinsics[3], angle_deg, shift_mm);
    // Seven rendered views per camera with ~0.03 px corners: looser than the synthetic-corner
    // targets (24 poses, 3 cameras), tight enough to catch a pixel-convention or pose slip
    // (0.5 px is 0.07 % of f; a swapped pose direction is degrees off).
    EXPECT_NEAR(solved.intrinsics[0], truth.intrinsics[0], 1e-3 * truth.intrinsics[0]);
    EXPECT_NEAR(solved.intrinsics[1], truth.intrinsics[1], 1e-3 * truth.intrinsics[1]);
    EXPECT_NEAR(solved.intrinsics[2], truth.intrinsics[2], 1.0);
    EXPECT_NEAR(solved.intrinsics[3], truth.intrinsics[3], 1.0);
    EXPECT_LT(angle_deg, 0.05);
    EXPECT_LT(shift_mm, 0.5);
    // The .cameramodel says the same, to the bit.
    const CameraModel model = LoadCameraModel(fmt::format("{}/{}.cameramodel", out, truth.name));
    EXPECT_EQ(model.intrinsics, solved.intrinsics);
    EXPECT_EQ(model.rt_cam_from_world, solved.rt_cam_from_world);
  }
  const std::string report = testing::ReadText(out + "/calib-report.yaml");
  EXPECT_NE(report.find("rms_px: "), std::string::npos) << report;
  EXPECT_NE(report.find("model: LENSMODEL_OPENCV4"), std::string::npos) << report;
  // --sides auto measured how much each lens bends the tag sides and says what it chose.
  for (const std::string camera : {"cam0", "cam1"}) {
    const size_t at = report.find("camera '" + camera + "': sides ");
    ASSERT_NE(at, std::string::npos) << report;
    const std::string line = report.substr(at, report.find('\n', at) - at);
    std::printf("%s\n", line.c_str());
    EXPECT_NE(line.find("px RMS"), std::string::npos) << line;
    EXPECT_NE(line.find("(--sides auto)"), std::string::npos) << line;
  }
  // The detections were cached where the help says.
  EXPECT_TRUE(fs::exists(out + "/cam0/corners.vnl"));

  // mrcal's own Python reads our .cameramodel (skipped where python3-mrcal is absent).
  const auto probe = RunCommand("/usr/bin/python3 -c 'import mrcal' 2>&1");
  if (probe.exit_code == 0) {
    const auto read = RunCommand(fmt::format(
        "/usr/bin/python3 -c \"import mrcal; m = mrcal.cameramodel('{}/cam1.cameramodel'); "
        "print(repr(m.intrinsics()[1][0]))\"",
        out));
    ASSERT_EQ(read.exit_code, 0) << read.output;
    EXPECT_EQ(std::stod(read.output), rig.cameras[1].intrinsics[0]) << read.output;
  }

  // Bad input that needs detections (the rendered images): cameras without a shared instant,
  // too few views for the model. One-line errors.
  // cam1's images renamed: no instant in common with cam0.
  const std::string renamed = *dir_ / "renamed";
  fs::create_directories(renamed);
  for (const auto& entry : fs::directory_iterator(*dir_ / "cam1")) {
    fs::copy_file(entry.path(), renamed + "/late" + entry.path().filename().string());
  }
  ExpectOneLineError(RunCommand(Solve(fmt::format("--camera cam0={} --camera cam1={} --out {}",
                                                  *dir_ / "cam0", renamed, *dir_ / "out_renamed"))),
                     "cameras {cam1} share no board pose with {cam0}");
  // Two views cannot fix OPENCV4's distortion.
  const std::string two = *dir_ / "two";
  fs::create_directories(two);
  for (const char* name : {"000.png", "001.png"}) fs::copy_file(fs::path(*dir_ / "cam1") / name, two + "/" + name);
  ExpectOneLineError(
      RunCommand(Solve(fmt::format("--camera cam0={} --camera cam1={} --model LENSMODEL_OPENCV4 --out {}",
                                   *dir_ / "cam0", two, *dir_ / "out_two"))),
      "camera 'cam1': 2 board view(s) with >= 8 corners (LENSMODEL_OPENCV4 needs >= 3)");
}

// Bad input that needs no rendered images: the error comes before any camera with tags is
// detected (an unreadable image, images without tags, a lens model that does not exist).
TEST(CalibSolveCliErrors, BadInputIsOneLineError) {
  TempDir dir("calib_solve_errors");
  // An image that is not one.
  const std::string broken = dir / "broken";
  fs::create_directories(broken);
  testing::WriteText(broken + "/000.png", "not a png");
  ExpectOneLineError(RunCommand(Solve(fmt::format("--camera cam0={} --out {}", broken,
                                                  dir / "out_broken"))),
                     broken + "/000.png");
  // No tag in any image of a camera.
  const std::string blank = dir / "blank";
  fs::create_directories(blank);
  cv::imwrite(blank + "/000.png", cv::Mat(128, 128, CV_8UC1, cv::Scalar(128)));
  ExpectOneLineError(RunCommand(Solve(fmt::format("--camera cam0={} --out {}", blank,
                                                  dir / "out_blank"))),
                     blank + ": no board tag found in any of the 1 images of camera 'cam0'");
  // A model that does not exist: refused before any detection.
  ExpectOneLineError(RunCommand(Solve(fmt::format("--camera cam0={} --model LENSMODEL_FOO --out {}",
                                                  blank, dir / "out_foo"))),
                     "LENSMODEL_FOO");
}

TEST(CalibSolveCliErrors, HelpDocumentsEveryFlag) {
  const auto help = RunCommand(std::string(TOMOFLUID_CLI) + " calib solve --help");
  EXPECT_EQ(help.exit_code, 0);
  for (const char* flag : {"--board", "--camera", "--model", "--out", "--reference", "--loss",
                           "--loss-scale", "--loss-scale-sigmas", "--outlier-k", "--outlier-neighbours",
                           "--outlier-rounds", "--max-iterations", "--threads", "--decimate", "--model-tolerance", "--orthographic-radial",
                           "--edge-margin", "--no-refine", "--no-completion", "--curved-sides"}) {
    EXPECT_NE(help.output.find(flag), std::string::npos) << flag << "\n" << help.output;
  }
}

}  // namespace
}  // namespace tomofluid::calib
