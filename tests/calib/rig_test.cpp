// rig.yaml: exact round trips, camera references, and one-line errors naming file and key.
#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "calib_test_models.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/rig.hpp"

namespace tomofluid::calib {
namespace {

using tomofluid::testing::TempDir;

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Doubles compared bit for bit: -0.0 != 0.0 and the last ulp counts.
::testing::AssertionResult SameBits(double a, double b) {
  uint64_t x, y;
  std::memcpy(&x, &a, sizeof(x));
  std::memcpy(&y, &b, sizeof(y));
  if (x == y) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << std::hexfloat << a << " != " << b;
}

void ExpectSameCamera(const CameraModel& a, const CameraModel& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
  EXPECT_EQ(a.lensmodel, b.lensmodel);
  ASSERT_EQ(a.intrinsics.size(), b.intrinsics.size()) << a.name;
  for (size_t i = 0; i < a.intrinsics.size(); ++i) {
    EXPECT_TRUE(SameBits(a.intrinsics[i], b.intrinsics[i])) << a.name << " intrinsics[" << i << "]";
  }
  for (size_t i = 0; i < 6; ++i) {
    EXPECT_TRUE(SameBits(a.rt_cam_from_world[i], b.rt_cam_from_world[i]))
        << a.name << " rt[" << i << "]";
  }
}

// A rig whose numbers have no short decimal form: any rounding in the writer shows.
Rig AwkwardRig() {
  Rig rig;
  CameraModel ortho = test::Orthographic();
  ortho.name = "cam0";
  ortho.intrinsics = {2000.0 / 3.0, 1999.9999999999998, 79.5, 0.1 + 0.2};
  ortho.rt_cam_from_world = {-0.0, 1e-17, 4.9406564584124654e-324, M_PI, -1.0 / 7.0, 0.5};
  CameraModel opencv = test::OpenCv8();
  opencv.name = "cam 1: left";  // needs quoting in YAML
  opencv.intrinsics[5] = 1.2345678901234567e-9;
  CameraModel splined = test::Splined();
  splined.name = "cam2";
  rig.cameras = {ortho, opencv, splined};
  rig.volume = VolumeBox{Eigen::Vector3d(-0.05, -0.075, -1.0 / 3.0),
                         Eigen::Vector3d(0.05, 0.075, 0.1 + 0.2), 0.001};
  return rig;
}

TEST(Rig, SaveThenLoadIsBitExact) {
  TempDir dir("rig");
  const Rig rig = AwkwardRig();
  SaveRig(rig, dir / "rig.yaml");
  const Rig back = LoadRig(dir / "rig.yaml");
  ASSERT_EQ(back.cameras.size(), rig.cameras.size());
  for (size_t i = 0; i < rig.cameras.size(); ++i) ExpectSameCamera(rig.cameras[i], back.cameras[i]);
  ASSERT_TRUE(back.volume.has_value());
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(SameBits(back.volume->min_m[i], rig.volume->min_m[i]));
    EXPECT_TRUE(SameBits(back.volume->max_m[i], rig.volume->max_m[i]));
  }
  EXPECT_TRUE(SameBits(back.volume->voxel_size_m, rig.volume->voxel_size_m));

  // Writing what was read gives the same text: the format is a fixed point.
  SaveRig(back, dir / "again.yaml");
  EXPECT_EQ(ReadText(dir / "rig.yaml"), ReadText(dir / "again.yaml"));
}

TEST(Rig, VolumeIsOptional) {
  TempDir dir("rig");
  Rig rig = AwkwardRig();
  rig.volume.reset();
  SaveRig(rig, dir / "rig.yaml");
  EXPECT_EQ(ReadText(dir / "rig.yaml").find("volume"), std::string::npos);
  EXPECT_FALSE(LoadRig(dir / "rig.yaml").volume.has_value());
}

TEST(Rig, ReadsTheDocumentedExampleWithACameraModelReference) {
  TempDir dir("rig");
  CameraModel cam1 = test::OpenCv8();
  SaveCameraModel(cam1, dir / "cam1.cameramodel");
  SaveCameraModel(cam1, dir / "cam2.cameramodel");
  // The schema as docs/formats.md shows it; the reference is relative to the rig's folder (the
  // test's working directory is elsewhere).
  WriteText(dir / "rig.yaml", R"(cameras:
  - name: cam0
    imagersize: [160, 240]
    model: orthographic            # or an mrcal lens model name, e.g. LENSMODEL_OPENCV8
    intrinsics: [2000.0, 2000.0, 79.5, 119.5]
    rt_cam_from_world: [0, 0, 0, 0, 0, 0.5]
  - name: cam1
    cameramodel: cam1.cameramodel  # alternative: mrcal file, path relative to the rig file
  - cameramodel: cam2.cameramodel
volume:                            # optional
  min_m: [-0.05, -0.075, -0.05]
  max_m: [0.05, 0.075, 0.05]
  voxel_size_m: 0.001
)");
  const Rig rig = LoadRig(dir / "rig.yaml");
  ASSERT_EQ(rig.cameras.size(), 3u);
  EXPECT_EQ(rig.cameras[0].name, "cam0");
  EXPECT_TRUE(rig.cameras[0].IsOrthographic());
  EXPECT_EQ(rig.cameras[0].width, 160);
  EXPECT_EQ(rig.cameras[0].height, 240);
  EXPECT_EQ(rig.cameras[0].rt_cam_from_world[5], 0.5);
  cam1.name = "cam1";
  ExpectSameCamera(rig.cameras[1], cam1);
  // Without a name, the camera is named after its file.
  EXPECT_EQ(rig.cameras[2].name, "cam2");
  ASSERT_TRUE(rig.volume.has_value());
  EXPECT_EQ(rig.volume->voxel_size_m, 0.001);
  EXPECT_EQ(rig.volume->min_m.y(), -0.075);
}

TEST(Rig, CameraModelReferencesKeepUniqueNames) {
  TempDir dir("rig");
  SaveCameraModel(test::Pinhole(), dir / "a.cameramodel");
  WriteText(dir / "rig.yaml", "cameras:\n  - cameramodel: a.cameramodel\n"
                              "  - cameramodel: a.cameramodel\n");
  try {
    LoadRig(dir / "rig.yaml");
    FAIL() << "expected a duplicate-name error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("cameras[1].name: 'a' repeats cameras[0].name"),
              std::string::npos)
        << e.what();
  }
}

// ---------------------------------------------------------------------------------------------
// Bad input: each case throws one line that names the file, the key, what was found.

struct BadRig {
  const char* label;
  std::string yaml;
  std::vector<std::string> expected;  // substrings of the message, after "<file>: "
};
void PrintTo(const BadRig& bad, std::ostream* os) { *os << bad.label; }

std::vector<BadRig> BadRigs() {
  const std::string good =
      "  - name: cam0\n"
      "    imagersize: [160, 240]\n"
      "    model: orthographic\n"
      "    intrinsics: [2000.0, 2000.0, 79.5, 119.5]\n"
      "    rt_cam_from_world: [0, 0, 0, 0, 0, 0.5]\n";
  // A valid one-camera rig with one edit.
  auto edit = [&good](const std::string& from, const std::string& to) {
    std::string text = "cameras:\n" + good;
    text.replace(text.find(from), from.size(), to);
    return text;
  };
  const std::string volume = "volume:\n  min_m: [0, 0.2, 0]\n  max_m: [1, 0.1, 1]\n";
  return {
      {"MalformedYaml", "cameras:\n  - name: cam0\n    imagersize: [160, 240\n",
       {"rig.yaml: line ", "(expected valid YAML)"}},
      {"MissingKey", edit("    imagersize: [160, 240]\n", ""),
       {"cameras[0].imagersize: missing (expected [width, height])"}},
      {"UnknownKey", edit("    model:", "    lens: x\n    model:"),
       {"cameras[0].lens: unknown key (expected one of: name,"}},
      {"ShortImagersize", edit("[160, 240]", "[160]"),
       {"cameras[0].imagersize: found a list of 1 (expected [width, height])"}},
      {"NanIntrinsic", edit("79.5, 119.5]", ".nan, 119.5]"),
       {"cameras[0].intrinsics[2]: found '.nan' (expected a finite number)"}},
      {"DuplicateNames", "cameras:\n" + good + good,
       {"cameras[1].name: 'cam0' repeats cameras[0].name (expected unique names)"}},
      {"BadLensModel", edit("orthographic", "LENSMODEL_FISHEYE"),
       {"cameras[0].model: 'LENSMODEL_FISHEYE' is not a lens model"}},
      {"BadSplineConfig",
       edit("orthographic", "LENSMODEL_SPLINED_STEREOGRAPHIC_order=5_Nx=16_Ny=12_fov_x_deg=100"),
       {"cameras[0].model: ", "order=5 (expected 2 or 3)"}},
      {"UnknownKeyAfterModel", edit("orthographic", "LENSMODEL_PINHOLE\n    intrinsics_typo: 1"),
       {"cameras[0].intrinsics_typo: unknown key"}},
      {"WrongIntrinsicsCount", edit("[2000.0, 2000.0, 79.5, 119.5]", "[2000.0, 2000.0, 79.5]"),
       {"cameras[0].intrinsics: 3 values (expected 4 to 6 for orthographic"}},
      {"WrongIntrinsicsCountForMrcalModel", edit("orthographic", "LENSMODEL_OPENCV8"),
       {"cameras[0].intrinsics: 4 values (expected 12 for LENSMODEL_OPENCV8)"}},
      {"QuotedNumber", edit("[2000.0, 2000.0", "[\"2000.0\", 2000.0"),
       {"cameras[0].intrinsics[0]: found the quoted string '2000.0' (expected a finite number)"}},
      {"WordForNumber", edit("[0, 0, 0, 0, 0, 0.5]", "[0, 0, 0, 0, 0, half]"),
       {"cameras[0].rt_cam_from_world[5]: found 'half' (expected a finite number)"}},
      {"ZeroHeight", edit("[160, 240]", "[160, 0]"),
       {"cameras[0].imagersize[1]: found '0' (expected a positive integer)"}},
      {"FractionalWidth", edit("[160, 240]", "[160.5, 240]"),
       {"cameras[0].imagersize[0]: found '160.5' (expected a positive integer)"}},
      {"ShortPose", edit("[0, 0, 0, 0, 0, 0.5]", "[0, 0, 0, 0, 0]"),
       {"cameras[0].rt_cam_from_world: found a list of 5 (expected [rx, ry, rz, tx, ty, tz])"}},
      {"DuplicateKey", edit("name: cam0", "name: cam0\n    name: cam1"),
       {"cameras[0].name: duplicate key"}},
      {"InvertedVolume", "cameras:\n" + good + volume + "  voxel_size_m: 0.01\n",
       {"volume.max_m.y: 0.1 is not above min_m.y = 0.2 (expected max_m > min_m on each axis)"}},
      {"VolumeMissingVoxelSize", "cameras:\n" + good + volume,
       {"volume.voxel_size_m: missing (expected a voxel edge length in metres)"}},
      {"UnknownTopLevelKey", "cameras:\n" + good + "extra: 1\n",
       {"extra: unknown key (expected one of: cameras, volume)"}},
      {"CameraNotAMap", "cameras:\n  - cam0\n", {"cameras[0]: found 'cam0' (expected a map"}},
      {"MissingCameraModelFile", "cameras:\n  - name: cam1\n    cameramodel: nope.cameramodel\n",
       {"cameras[0].cameramodel: ", "nope.cameramodel: cannot open (No such file or directory)"}},
      {"CameraModelWithIntrinsics",
       "cameras:\n  - name: cam1\n    cameramodel: x.cameramodel\n    intrinsics: []\n",
       {"cameras[0].intrinsics: unknown key (expected one of: name, cameramodel)"}},
      {"EmptyFile", "", {"document: found nothing (expected a map"}},
      {"NoCameras", "cameras: []\n",
       {"cameras: found a list of 0 (expected a list of at least one camera)"}},
  };
}

class BadRigFile : public ::testing::TestWithParam<BadRig> {};

TEST_P(BadRigFile, ThrowsOneLineNamingFileAndKey) {
  TempDir dir("badrig");
  const std::string path = dir / "rig.yaml";
  WriteText(path, GetParam().yaml);
  try {
    LoadRig(path);
    FAIL() << "LoadRig accepted:\n" << GetParam().yaml;
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    EXPECT_EQ(message.rfind(path + ": ", 0), 0u) << message;
    EXPECT_EQ(message.find('\n'), std::string::npos) << message;
    for (const std::string& part : GetParam().expected) {
      EXPECT_NE(message.find(part), std::string::npos)
          << "message: " << message << "\nexpected to contain: " << part;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Cases, BadRigFile, ::testing::ValuesIn(BadRigs()),
                         [](const ::testing::TestParamInfo<BadRig>& info) {
                           return std::string(info.param.label);
                         });

TEST(Rig, MalformedYamlReportsLineAndColumn) {
  TempDir dir("badrig");
  // Line 3 opens a flow list that line 4 never closes.
  WriteText(dir / "rig.yaml", "cameras:\n  - name: cam0\n    imagersize: [160, 240\n"
                              "    model: orthographic\n");
  try {
    LoadRig(dir / "rig.yaml");
    FAIL();
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find(dir / "rig.yaml" + ": line 4, column "), std::string::npos)
        << message;
    EXPECT_NE(message.find("(expected valid YAML)"), std::string::npos) << message;
  }
}

TEST(Rig, MissingFile) {
  TempDir dir("rig");
  try {
    LoadRig(dir / "absent.yaml");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()),
              dir / "absent.yaml" + ": cannot open (No such file or directory)");
  }
}

TEST(Rig, SaveRejectsWhatLoadWouldReject) {
  TempDir dir("rig");
  Rig rig = AwkwardRig();
  rig.cameras[1].name = rig.cameras[0].name;
  EXPECT_THROW(SaveRig(rig, dir / "rig.yaml"), std::runtime_error);
  rig = AwkwardRig();
  rig.cameras[2].intrinsics[7] = NAN;
  EXPECT_THROW(SaveRig(rig, dir / "rig.yaml"), std::runtime_error);
  rig = AwkwardRig();
  rig.volume->voxel_size_m = 0.0;
  EXPECT_THROW(SaveRig(rig, dir / "rig.yaml"), std::runtime_error);
  EXPECT_THROW(SaveRig(Rig{}, dir / "rig.yaml"), std::runtime_error);
  EXPECT_FALSE(std::ifstream(dir / "rig.yaml").good()) << "nothing may be written";
}

TEST(VolumeBox, Check) {
  VolumeBox volume{Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 1, 1), 0.01};
  EXPECT_EQ(volume.Check(), "");
  volume.max_m.z() = -1;
  EXPECT_NE(volume.Check().find("max_m.z"), std::string::npos) << volume.Check();
  volume.max_m.z() = 1;
  volume.voxel_size_m = -0.01;
  EXPECT_NE(volume.Check().find("voxel_size_m"), std::string::npos);
  volume.voxel_size_m = NAN;
  EXPECT_NE(volume.Check().find("voxel_size_m"), std::string::npos);
  volume.voxel_size_m = 0.01;
  volume.min_m.x() = -INFINITY;
  EXPECT_NE(volume.Check().find("min_m.x"), std::string::npos);
}

}  // namespace
}  // namespace tomofluid::calib
