// mrcal .cameramodel files: our writer is exact, libmrcal's parser reads it, and mrcal's own
// Python tools read ours and write what we read (when /usr/bin/python3 has mrcal).
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "calib_test_models.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/rig.hpp"

namespace tomofluid::calib {
namespace {

using tomofluid::testing::RunCommand;
using tomofluid::testing::TempDir;

// mrcal lives in Debian's Python, not in whatever python3 comes first on PATH (e.g. pyenv).
constexpr const char* kSystemPython = "/usr/bin/python3";
// Projections computed by two implementations (mrcal's Python wrapper and our C++ call into
// libmrcal) from identical doubles; they agree to ~1e-12 px, 1e-6 px is the suite's pixel bar.
constexpr double kCrossProjectionTolerance_px = 1e-6;
// mrcal's Python writer prints %.10g: a relative rounding of at most 5e-11 per value.
constexpr double kPythonWriterRelativeTolerance = 1e-9;

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

void WriteText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

// Skips the test unless the system Python can import mrcal.
#define REQUIRE_PYTHON_MRCAL()                                                              \
  do {                                                                                      \
    const auto probe = RunCommand(std::string(kSystemPython) + " -c 'import mrcal'");       \
    if (probe.exit_code != 0) {                                                             \
      GTEST_SKIP() << kSystemPython << " cannot import mrcal (python3-mrcal not installed): " \
                   << probe.output;                                                         \
    }                                                                                       \
  } while (0)

// Runs a Python script with the system interpreter; returns the numbers it prints after a line
// "RESULT" (mrcal may print warnings before).
std::vector<double> RunPython(const TempDir& dir, const std::string& script) {
  const std::string path = dir / "script.py";
  WriteText(path, script);
  const auto result = RunCommand(std::string(kSystemPython) + " " + path);
  EXPECT_EQ(result.exit_code, 0) << result.output;
  const size_t start = result.output.find("RESULT\n");
  if (start == std::string::npos) {
    ADD_FAILURE() << "no RESULT in python output:\n" << result.output;
    return {};
  }
  std::istringstream in(result.output.substr(start + 7));
  std::vector<double> values;
  for (double value; in >> value;) values.push_back(value);
  return values;
}

// World points spread over the view of a camera with test::SomePose(), some far off-axis.
std::vector<Eigen::Vector3d> ViewPoints(const CameraModel& camera) {
  const Pose world_from_cam = camera.CamFromWorld().Inverse();
  std::vector<Eigen::Vector3d> points;
  for (const Eigen::Vector3d& p_cam :
       {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0.3, -0.2, 1.0), Eigen::Vector3d(-0.5, 0.35, 1.2),
        Eigen::Vector3d(0.01, 0.4, 0.7), Eigen::Vector3d(-2.0, -1.4, 3.5)}) {
    points.push_back(world_from_cam * p_cam);
  }
  return points;
}

std::string PythonList(const std::vector<Eigen::Vector3d>& points) {
  std::ostringstream out;
  out.precision(17);
  out << "[";
  for (const auto& p : points) out << "[" << p.x() << "," << p.y() << "," << p.z() << "],";
  return out.str() + "]";
}

TEST(CameraModelFile, OursWrittenThenReadIsBitExact) {
  TempDir dir("cameramodel");
  for (CameraModel camera : {test::OpenCv8(), test::Splined(), test::Pinhole(), test::OpenCv12()}) {
    // Values with no short decimal form; %.6f or %.10g would lose them.
    camera.intrinsics[0] = 1000.0 / 3.0;
    camera.intrinsics.back() = 1.2345678901234567e-13;
    camera.rt_cam_from_world[1] = -0.0;
    camera.rt_cam_from_world[3] = 0.1 + 0.2;
    const std::string path = dir / (camera.name + ".cameramodel");
    SaveCameraModel(camera, path);
    const CameraModel back = LoadCameraModel(path);
    EXPECT_EQ(back.name, camera.name) << "named after the file";
    EXPECT_EQ(back.lensmodel, camera.lensmodel);
    EXPECT_EQ(back.width, camera.width);
    EXPECT_EQ(back.height, camera.height);
    ASSERT_EQ(back.intrinsics.size(), camera.intrinsics.size());
    for (size_t i = 0; i < camera.intrinsics.size(); ++i) {
      EXPECT_TRUE(SameBits(back.intrinsics[i], camera.intrinsics[i]))
          << camera.name << " intrinsics[" << i << "]";
    }
    for (size_t i = 0; i < 6; ++i) {
      EXPECT_TRUE(SameBits(back.rt_cam_from_world[i], camera.rt_cam_from_world[i]))
          << camera.name << " rt[" << i << "]";
    }
  }
}

TEST(CameraModelFile, OrthographicCannotBeSaved) {
  TempDir dir("cameramodel");
  try {
    SaveCameraModel(test::Orthographic(), dir / "ortho.cameramodel");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("ortho.cameramodel: camera 'ortho' is orthographic"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(std::ifstream(dir / "ortho.cameramodel").good());
}

TEST(CameraModelFile, ReadErrorsNameTheFile) {
  TempDir dir("cameramodel");
  try {
    LoadCameraModel(dir / "absent.cameramodel");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()),
              dir / "absent.cameramodel" + ": cannot open (No such file or directory)");
  }
  WriteText(dir / "bad.cameramodel", "{ 'lensmodel': 'LENSMODEL_PINHOLE', 'intrinsics': [1,2] }");
  try {
    LoadCameraModel(dir / "bad.cameramodel");
    FAIL();
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    EXPECT_EQ(message.rfind(dir / "bad.cameramodel" + ": not a valid mrcal .cameramodel", 0), 0u)
        << message;
    EXPECT_EQ(message.find('\n'), std::string::npos);
  }
  // Parsed by libmrcal but unusable here: a spline configuration mrcal itself would abort on.
  WriteText(dir / "spline.cameramodel",
            "{ 'lensmodel': 'LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=2_Ny=2_fov_x_deg=100',"
            " 'intrinsics': [1,1,0,0, 0,0,0,0,0,0,0,0], 'extrinsics': [0,0,0,0,0,0],"
            " 'imagersize': [10, 10] }");
  try {
    LoadCameraModel(dir / "spline.cameramodel");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("spline.cameramodel: lensmodel: "), std::string::npos)
        << e.what();
  }
}

TEST(CameraModelFile, MrcalPythonReadsOursAndProjectsTheSame) {
  REQUIRE_PYTHON_MRCAL();
  TempDir dir("cameramodel");
  for (const CameraModel& camera : {test::OpenCv8(), test::Splined(), test::Stereographic()}) {
    SCOPED_TRACE(camera.lensmodel);
    const std::string path = dir / (camera.name + ".cameramodel");
    SaveCameraModel(camera, path);
    const auto points = ViewPoints(camera);
    // Python applies the extrinsics itself, so this checks rt_cam_ref = rt_cam_from_world too.
    const std::vector<double> q = RunPython(dir,
        "import mrcal, numpy as np\n"
        "m = mrcal.cameramodel('" + path + "')\n"
        "p = mrcal.transform_point_rt(m.extrinsics_rt_fromref(), np.array(" + PythonList(points) +
        "))\n"
        "q = mrcal.project(p, *m.intrinsics())\n"
        "print('RESULT')\n"
        "print(m.imagersize()[0], m.imagersize()[1])\n"
        "print(' '.join(repr(float(x)) for x in m.intrinsics()[1]))\n"
        "print(' '.join(repr(float(x)) for x in q.ravel()))\n");
    const size_t n_intrinsics = camera.intrinsics.size();
    ASSERT_EQ(q.size(), 2 + n_intrinsics + 2 * points.size());
    EXPECT_EQ(q[0], camera.width);
    EXPECT_EQ(q[1], camera.height);
    for (size_t i = 0; i < n_intrinsics; ++i) {
      EXPECT_TRUE(SameBits(q[2 + i], camera.intrinsics[i])) << "intrinsics[" << i << "]";
    }
    for (size_t i = 0; i < points.size(); ++i) {
      Eigen::Vector2d ours;
      ASSERT_TRUE(camera.Project(points[i], &ours)) << "point " << i;
      const double* theirs = &q[2 + n_intrinsics + 2 * i];
      EXPECT_NEAR(ours.x(), theirs[0], kCrossProjectionTolerance_px) << "point " << i;
      EXPECT_NEAR(ours.y(), theirs[1], kCrossProjectionTolerance_px) << "point " << i;
    }
  }
}

TEST(CameraModelFile, WeReadWhatMrcalPythonWrites) {
  REQUIRE_PYTHON_MRCAL();
  TempDir dir("cameramodel");
  const CameraModel reference = test::OpenCv8();
  const std::string path = dir / "python.cameramodel";
  std::ostringstream intrinsics, rt;
  intrinsics.precision(17);
  rt.precision(17);
  for (double value : reference.intrinsics) intrinsics << value << ",";
  for (double value : reference.rt_cam_from_world) rt << value << ",";
  const auto points = ViewPoints(reference);
  // Python writes (at %.10g), then projects with the model it reads back, so that both sides
  // project from the same rounded numbers.
  const std::vector<double> q = RunPython(dir,
      "import mrcal, numpy as np\n"
      "m = mrcal.cameramodel(intrinsics=('LENSMODEL_OPENCV8', np.array([" + intrinsics.str() +
      "])), imagersize=(640, 480), extrinsics_rt_fromref=np.array([" + rt.str() + "]))\n"
      "m.write('" + path + "')\n"
      "m = mrcal.cameramodel('" + path + "')\n"
      "p = mrcal.transform_point_rt(m.extrinsics_rt_fromref(), np.array(" + PythonList(points) +
      "))\n"
      "q = mrcal.project(p, *m.intrinsics())\n"
      "print('RESULT')\n"
      "print(' '.join(repr(float(x)) for x in q.ravel()))\n");
  ASSERT_EQ(q.size(), 2 * points.size());

  const CameraModel camera = LoadCameraModel(path);
  EXPECT_EQ(camera.lensmodel, "LENSMODEL_OPENCV8");
  EXPECT_EQ(camera.width, 640);
  EXPECT_EQ(camera.height, 480);
  ASSERT_EQ(camera.intrinsics.size(), reference.intrinsics.size());
  for (size_t i = 0; i < camera.intrinsics.size(); ++i) {
    EXPECT_NEAR(camera.intrinsics[i], reference.intrinsics[i],
                kPythonWriterRelativeTolerance * std::abs(reference.intrinsics[i]))
        << "intrinsics[" << i << "]";
  }
  for (size_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(camera.rt_cam_from_world[i], reference.rt_cam_from_world[i],
                kPythonWriterRelativeTolerance * std::abs(reference.rt_cam_from_world[i]));
  }
  for (size_t i = 0; i < points.size(); ++i) {
    Eigen::Vector2d ours;
    ASSERT_TRUE(camera.Project(points[i], &ours));
    EXPECT_NEAR(ours.x(), q[2 * i], kCrossProjectionTolerance_px) << "point " << i;
    EXPECT_NEAR(ours.y(), q[2 * i + 1], kCrossProjectionTolerance_px) << "point " << i;
  }
}

}  // namespace
}  // namespace tomofluid::calib
