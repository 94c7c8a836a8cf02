// CameraModel: projection conventions, unproject/project round trips for every supported model,
// validation, and ComputeRays.
#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "calib_test_models.hpp"
#include "tomofluid/calib/camera.hpp"

namespace tomofluid::calib {
namespace {

using test::OpenCv8;
using test::Orthographic;
using test::OrthographicRadial;
using test::Pinhole;
using test::Splined;

// mrcal's unprojection is an iterative solve that converges far below this (its own tests use
// ~1e-6 px); analytic models (pinhole, stereographic, orthographic) do far better still.
constexpr double kRoundTripTolerance_px = 1e-6;
// Closed-form checks of the conventions: double arithmetic on O(1000) px values.
constexpr double kAnalyticTolerance_px = 1e-9;
// RayBundle stores floats: ~6e-8 relative error in direction and in origins of ~1 m. At f = 600
// px and ~1 m range that is ~1e-4 px; allow 10x.
constexpr double kFloatRayTolerance_px = 1e-3;

// Pixels on a regular grid over the whole imager, corners and edges included.
std::vector<Eigen::Vector2d> PixelGrid(const CameraModel& camera, int steps_x, int steps_y) {
  std::vector<Eigen::Vector2d> pixels;
  for (int j = 0; j <= steps_y; ++j) {
    for (int i = 0; i <= steps_x; ++i) {
      pixels.emplace_back((camera.width - 1) * double(i) / steps_x,
                          (camera.height - 1) * double(j) / steps_y);
    }
  }
  return pixels;
}

// ---------------------------------------------------------------------------------------------
// Conventions, checked against closed forms

TEST(CameraModel, PinholeConventions) {
  // A camera at world (0.2, -0.1, -1.0) with no rotation: rt_cam_from_world translation is
  // -centre. A point 2 m in front, 0.1 m right and 0.05 m down (camera y is down).
  CameraModel camera = Pinhole();
  camera.rt_cam_from_world = {0, 0, 0, -0.2, 0.1, 1.0};
  const Eigen::Vector3d centre(0.2, -0.1, -1.0);
  EXPECT_LT((camera.CentreInWorld() - centre).norm(), 1e-15);

  Eigen::Vector2d pixel;
  ASSERT_TRUE(camera.Project(centre + Eigen::Vector3d(0.1, 0.05, 2.0), &pixel));
  const auto& k = camera.intrinsics;
  EXPECT_NEAR(pixel.x(), k[0] * 0.1 / 2.0 + k[2], kAnalyticTolerance_px);
  EXPECT_NEAR(pixel.y(), k[1] * 0.05 / 2.0 + k[3], kAnalyticTolerance_px);

  // The optical axis images at the principal point.
  ASSERT_TRUE(camera.Project(centre + Eigen::Vector3d(0, 0, 5.0), &pixel));
  EXPECT_NEAR(pixel.x(), k[2], kAnalyticTolerance_px);
  EXPECT_NEAR(pixel.y(), k[3], kAnalyticTolerance_px);
}

TEST(CameraModel, OrthographicConventions) {
  CameraModel camera = Orthographic();
  camera.rt_cam_from_world = {0, 0, 0, 0.01, 0.02, 0.5};
  Eigen::Vector2d pixel;
  // Depth does not matter to a telecentric camera, even behind its z = 0 plane.
  for (const double z : {-3.0, 0.0, 0.7}) {
    ASSERT_TRUE(camera.Project(Eigen::Vector3d(0.004, -0.003, z), &pixel));
    EXPECT_NEAR(pixel.x(), 2000.0 * (0.004 + 0.01) + 79.5, kAnalyticTolerance_px);
    EXPECT_NEAR(pixel.y(), 2010.0 * (-0.003 + 0.02) + 119.5, kAnalyticTolerance_px);
  }
}

TEST(CameraModel, ProjectRejectsPointsBehindPinholeCamera) {
  const CameraModel camera = Pinhole();
  const Pose world_from_cam = camera.CamFromWorld().Inverse();
  Eigen::Vector2d pixel(-7, -7);
  EXPECT_FALSE(camera.Project(world_from_cam * Eigen::Vector3d(0.1, 0.1, -1.0), &pixel));
  EXPECT_FALSE(camera.Project(world_from_cam * Eigen::Vector3d(0.1, 0.1, 0.0), &pixel));
  EXPECT_FALSE(camera.Project(camera.CentreInWorld(), &pixel));
  EXPECT_EQ(pixel, Eigen::Vector2d(-7, -7)) << "a failed Project must leave the pixel untouched";
}

TEST(CameraModel, SplinedProjectRejectsPointsOutsideItsKnots) {
  // 80 deg off-axis is outside the 100 deg (+-50 deg) the knots span; 10 deg is inside.
  const CameraModel camera = Splined();
  const Pose world_from_cam = camera.CamFromWorld().Inverse();
  Eigen::Vector2d pixel;
  const double far = 80.0 * M_PI / 180.0, near = 10.0 * M_PI / 180.0;
  EXPECT_FALSE(camera.Project(world_from_cam * Eigen::Vector3d(std::sin(far), 0, std::cos(far)),
                              &pixel));
  EXPECT_TRUE(camera.Project(world_from_cam * Eigen::Vector3d(std::sin(near), 0, std::cos(near)),
                             &pixel));
}

TEST(CameraModel, ProjectManyMatchesProject) {
  for (const CameraModel& camera : {OpenCv8(), Orthographic(), OrthographicRadial(), Splined()}) {
    const Pose world_from_cam = camera.CamFromWorld().Inverse();
    std::vector<Eigen::Vector3d> points_cam = {
        {0.1, -0.2, 1.5}, {0.0, 0.0, 0.3}, {-0.4, 0.3, 2.0},  // in view
        {0.1, 0.1, -1.0},                                      // behind
        {0.0, 0.0, 0.0},                                       // the centre
        {NAN, 0.0, 1.0}};                                      // not a point
    std::vector<double> p_world;
    for (const auto& p : points_cam) {
      const Eigen::Vector3d w = world_from_cam * p;
      p_world.insert(p_world.end(), {w.x(), w.y(), w.z()});
    }
    const int n = static_cast<int>(points_cam.size());
    std::vector<double> pixels(2 * n, -1.0);
    camera.ProjectMany(p_world.data(), n, pixels.data());
    for (int i = 0; i < n; ++i) {
      Eigen::Vector2d pixel;
      const bool ok = camera.Project(Eigen::Vector3d(&p_world[3 * i]), &pixel);
      SCOPED_TRACE(camera.name + " point " + std::to_string(i));
      if (ok) {
        EXPECT_NEAR(pixels[2 * i], pixel.x(), kAnalyticTolerance_px);
        EXPECT_NEAR(pixels[2 * i + 1], pixel.y(), kAnalyticTolerance_px);
      } else {
        EXPECT_TRUE(std::isnan(pixels[2 * i]) && std::isnan(pixels[2 * i + 1]));
      }
    }
    // The in-view points project everywhere; the NaN point nowhere.
    for (int i = 0; i < 3; ++i) EXPECT_FALSE(std::isnan(pixels[2 * i])) << camera.name;
    EXPECT_TRUE(std::isnan(pixels[2 * 5]));
  }
}

// ---------------------------------------------------------------------------------------------
// Unproject then project, over the imager, for every supported model

struct ModelCase {
  const char* label;
  CameraModel (*make)();
};

class LensModelRoundTrip : public ::testing::TestWithParam<ModelCase> {};

TEST_P(LensModelRoundTrip, UnprojectThenProjectReturnsThePixel) {
  const CameraModel camera = GetParam().make();
  ASSERT_EQ(camera.Check(), "");
  // The full imager, corners included: each model here is monotonic out to its corners (the
  // OpenCV8 barrel distortion folds over only at radius ~1.42 in normalized coordinates, well
  // outside the ~0.82 the corners reach), so no pixel needs to be left out.
  for (const Eigen::Vector2d& pixel : PixelGrid(camera, 16, 12)) {
    const Ray ray = camera.Unproject(pixel);
    EXPECT_NEAR(ray.direction.norm(), 1.0, 1e-12);
    // Points along the ray, near and far, all image at the pixel.
    for (const double t : {0.05, 1.0, 30.0}) {
      Eigen::Vector2d back;
      ASSERT_TRUE(camera.Project(ray.origin + t * ray.direction, &back))
          << "pixel " << pixel.transpose() << " t " << t;
      EXPECT_LT((back - pixel).norm(), kRoundTripTolerance_px)
          << "pixel " << pixel.transpose() << " t " << t;
    }
    if (!camera.IsOrthographic()) {
      EXPECT_LT((ray.origin - camera.CentreInWorld()).norm(), 1e-14);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    AllModels, LensModelRoundTrip,
    ::testing::Values(ModelCase{"Pinhole", [] { return Pinhole(); }},
                      ModelCase{"OpenCv4", test::OpenCv4}, ModelCase{"OpenCv5", test::OpenCv5},
                      ModelCase{"OpenCv8", [] { return OpenCv8(); }},
                      ModelCase{"OpenCv12", test::OpenCv12},
                      ModelCase{"Stereographic", test::Stereographic},
                      ModelCase{"Splined", [] { return Splined(); }},
                      ModelCase{"Orthographic", Orthographic}),
    [](const ::testing::TestParamInfo<ModelCase>& info) { return std::string(info.param.label); });

TEST(CameraModel, OrthographicRaysAreParallelAndStartOnTheCameraPlane) {
  const CameraModel camera = Orthographic();
  const Pose cam_from_world = camera.CamFromWorld();
  const Ray a = camera.Unproject({0, 0});
  const Ray b = camera.Unproject({159, 239});
  EXPECT_LT((a.direction - b.direction).norm(), 1e-15);
  EXPECT_NEAR((cam_from_world * a.origin).z(), 0.0, 1e-15);
  // 159 px across at 2000 px/m is 79.5 mm.
  EXPECT_NEAR((cam_from_world * b.origin - cam_from_world * a.origin).x(), 159.0 / 2000.0, 1e-15);
}

// ---------------------------------------------------------------------------------------------
// Validation

TEST(CameraModel, CheckNamesTheProblem) {
  CameraModel camera = Pinhole();
  camera.name = "cam0";
  EXPECT_EQ(camera.Check(), "");

  camera.intrinsics.push_back(0.1);
  EXPECT_EQ(camera.Check(),
            "camera 'cam0': intrinsics: 5 values (expected 4 for LENSMODEL_PINHOLE)");

  camera = Pinhole();
  camera.intrinsics[2] = NAN;
  EXPECT_NE(camera.Check().find("intrinsics[2]: nan (expected a finite number)"),
            std::string::npos)
      << camera.Check();

  camera = Pinhole();
  camera.width = 0;
  EXPECT_NE(camera.Check().find("imagersize"), std::string::npos);

  camera = Pinhole();
  camera.lensmodel = "LENSMODEL_FISHEYE";
  EXPECT_NE(camera.Check().find("model: 'LENSMODEL_FISHEYE' is not a lens model"),
            std::string::npos)
      << camera.Check();

  camera = Pinhole();
  camera.rt_cam_from_world[4] = INFINITY;
  EXPECT_NE(camera.Check().find("rt_cam_from_world[4]"), std::string::npos);

  camera = Orthographic();
  camera.intrinsics[1] = 0.0;
  EXPECT_NE(camera.Check().find("intrinsics[1]: 0"), std::string::npos);
}

TEST(CameraModel, CheckRejectsSplineConfigurationsThatWouldAbortMrcal) {
  // libmrcal assert()s on these; Check() must catch them before any mrcal call does.
  for (const char* name : {"LENSMODEL_SPLINED_STEREOGRAPHIC_order=4_Nx=16_Ny=12_fov_x_deg=100",
                           "LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=3_Ny=12_fov_x_deg=100",
                           "LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=16_Ny=12_fov_x_deg=0",
                           "LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=16_Ny=12",
                           "LENSMODEL_SPLINED_STEREOGRAPHIC"}) {
    CameraModel camera = Splined();
    camera.lensmodel = name;
    const std::string error = camera.Check();
    EXPECT_NE(error.find("model: "), std::string::npos) << name << ": " << error;
    Eigen::Vector2d pixel;
    EXPECT_THROW(camera.Project(Eigen::Vector3d(0, 0, 1), &pixel), std::runtime_error);
  }
  CameraModel cahvore = Pinhole();
  cahvore.lensmodel = "LENSMODEL_CAHVORE_linearity=0.00";
  EXPECT_NE(cahvore.Check().find("not supported"), std::string::npos) << cahvore.Check();
}

TEST(CameraModel, InvalidModelThrowsRatherThanReadingOutOfBounds) {
  CameraModel camera = OpenCv8();
  camera.intrinsics.resize(4);  // mrcal would read 8 more doubles past the end
  Eigen::Vector2d pixel;
  EXPECT_THROW(camera.Project(Eigen::Vector3d(0, 0, 2), &pixel), std::runtime_error);
  EXPECT_THROW(camera.Unproject({10, 10}), std::runtime_error);
  EXPECT_THROW(ComputeRays(camera), std::runtime_error);
  EXPECT_THROW(ComputeRays(OpenCv8(), 0), std::runtime_error);
}

// ---------------------------------------------------------------------------------------------
// ComputeRays

// Projects every ray of `bundle` (a point `range_m` along it) and compares with the sub-pixel
// position the layout promises: ((U + 0.5) / s - 0.5, (V + 0.5) / s - 0.5).
void ExpectRaysHitTheirPixels(const CameraModel& camera, const RayBundle& bundle, int s,
                              double range_m) {
  ASSERT_EQ(bundle.width, camera.width * s);
  ASSERT_EQ(bundle.height, camera.height * s);
  const size_t count = static_cast<size_t>(bundle.width) * bundle.height;
  ASSERT_EQ(bundle.origin.size(), 3 * count);
  ASSERT_EQ(bundle.direction.size(), 3 * count);
  std::vector<double> points(3 * count);
  for (size_t i = 0; i < 3 * count; ++i) {
    points[i] = double(bundle.origin[i]) + range_m * double(bundle.direction[i]);
  }
  std::vector<double> pixels(2 * count);
  camera.ProjectMany(points.data(), static_cast<int>(count), pixels.data());
  double worst_px = 0.0;
  for (int v = 0; v < bundle.height; ++v) {
    for (int u = 0; u < bundle.width; ++u) {
      const size_t i = static_cast<size_t>(v) * bundle.width + u;
      const Eigen::Vector3d d(bundle.direction[3 * i], bundle.direction[3 * i + 1],
                              bundle.direction[3 * i + 2]);
      EXPECT_NEAR(d.norm(), 1.0, 1e-6);  // float normalisation
      const Eigen::Vector2d expected((u + 0.5) / s - 0.5, (v + 0.5) / s - 0.5);
      const Eigen::Vector2d got(pixels[2 * i], pixels[2 * i + 1]);
      worst_px = std::max(worst_px, (got - expected).norm());
      if (!((got - expected).norm() < kFloatRayTolerance_px)) {
        ADD_FAILURE() << camera.name << ": sub-pixel (" << u << ", " << v << ") s=" << s
                      << " projects to " << got.transpose() << ", expected "
                      << expected.transpose();
        return;
      }
    }
  }
  ::testing::Test::RecordProperty(camera.name + "_worst_px", std::to_string(worst_px));
}

TEST(ComputeRays, EveryRayProjectsOntoItsPixel) {
  // Small imagers keep the test fast; the models are the same as above, scaled.
  for (const CameraModel& camera :
       {OpenCv8(64, 48), Splined(64, 48), Orthographic(), OrthographicRadial()}) {
    const RayBundle bundle = ComputeRays(camera);
    EXPECT_EQ(bundle.orthographic, camera.IsOrthographic());
    ExpectRaysHitTheirPixels(camera, bundle, 1, 1.0);
  }
}

TEST(ComputeRays, SupersampleLayout) {
  for (const CameraModel& camera : {OpenCv8(32, 24), Orthographic()}) {
    const RayBundle coarse = ComputeRays(camera, 1);
    const RayBundle fine = ComputeRays(camera, 3);
    ExpectRaysHitTheirPixels(camera, fine, 3, 1.0);
    // With s = 3, sub-pixel (3u + 1, 3v + 1) is the centre of pixel (u, v): the same ray.
    for (int v = 0; v < camera.height; v += 5) {
      for (int u = 0; u < camera.width; u += 5) {
        const size_t i = static_cast<size_t>(v) * coarse.width + u;
        const size_t j = static_cast<size_t>(3 * v + 1) * fine.width + (3 * u + 1);
        for (int k = 0; k < 3; ++k) {
          EXPECT_NEAR(coarse.direction[3 * i + k], fine.direction[3 * j + k], 1e-6);
          EXPECT_NEAR(coarse.origin[3 * i + k], fine.origin[3 * j + k], 1e-6);
        }
      }
    }
  }
}

TEST(ComputeRays, PixelsBeyondADistortionFoldGetNanRays) {
  // r_distorted = r (1 - 0.5 r^2) peaks at 0.544 (r = 0.816): pixels farther than 0.544 * 60 =
  // 32.6 px from the centre have no preimage. The corners (39.3 px) are beyond, the centre and
  // the middle of the left edge (31.5 px) are not.
  CameraModel camera;
  camera.name = "folded";
  camera.width = 64;
  camera.height = 48;
  camera.lensmodel = "LENSMODEL_OPENCV4";
  camera.intrinsics = {60.0, 60.0, 31.5, 23.5, -0.5, 0.0, 0.0, 0.0};
  EXPECT_THROW(camera.Unproject({0, 0}), std::runtime_error);
  const RayBundle rays = ComputeRays(camera);
  auto direction = [&rays](int u, int v) {
    return Eigen::Vector3f(&rays.direction[3 * (static_cast<size_t>(v) * rays.width + u)]);
  };
  auto origin = [&rays](int u, int v) {
    return Eigen::Vector3f(&rays.origin[3 * (static_cast<size_t>(v) * rays.width + u)]);
  };
  EXPECT_TRUE(direction(0, 0).array().isNaN().all());
  EXPECT_TRUE(origin(0, 0).array().isNaN().all());
  EXPECT_TRUE(direction(63, 47).array().isNaN().all());
  for (const auto& [u, v] : {std::pair{31, 23}, std::pair{0, 23}}) {
    ASSERT_TRUE(direction(u, v).allFinite()) << u << ", " << v;
    Eigen::Vector2d pixel;
    ASSERT_TRUE(camera.Project((origin(u, v) + direction(u, v)).cast<double>(), &pixel));
    EXPECT_LT((pixel - Eigen::Vector2d(u, v)).norm(), kFloatRayTolerance_px);
  }
}

TEST(ComputeRays, PerspectiveRaysStartAtTheCentreOrthographicOnesShareADirection) {
  const CameraModel pinhole = Pinhole(40, 30);
  const RayBundle rays = ComputeRays(pinhole);
  const Eigen::Vector3f centre = pinhole.CentreInWorld().cast<float>();
  for (size_t i = 0; i < rays.origin.size() / 3; ++i) {
    ASSERT_EQ(Eigen::Vector3f(&rays.origin[3 * i]), centre);
  }
  const CameraModel ortho = Orthographic();
  const RayBundle parallel = ComputeRays(ortho);
  const Eigen::Vector3f axis = ortho.Unproject({0, 0}).direction.cast<float>();
  for (size_t i = 0; i < parallel.direction.size() / 3; ++i) {
    ASSERT_EQ(Eigen::Vector3f(&parallel.direction[3 * i]), axis);
  }
}

}  // namespace
}  // namespace tomofluid::calib
