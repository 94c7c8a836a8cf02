// Camera models shared by the calib tests: realistic parameters, awkward doubles, non-trivial
// poses, so that a convention slip (pose direction, pixel centre, intrinsics order) shows.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/calib/rendered_rig.hpp"  // RingCameraPose

namespace tomofluid::calib::test {

inline constexpr const char* kSplinedModel =
    "LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=16_Ny=12_fov_x_deg=100";

// A camera 1.2 m from the world origin, turned ~20 deg, looking roughly along world +z.
inline std::array<double, 6> SomePose() { return {0.05, -0.35, 0.02, 0.1, -0.03, 1.2}; }

// The 1024x1024 camera of the board-detection tests and benchmark: pinhole, or OPENCV8 with
// moderate distortion.
inline CameraModel BoardCamera(bool distorted) {
  CameraModel camera;
  camera.name = distorted ? "opencv8" : "pinhole";
  camera.width = camera.height = 1024;
  camera.lensmodel = distorted ? "LENSMODEL_OPENCV8" : "LENSMODEL_PINHOLE";
  camera.intrinsics = {1150.0, 1152.5, 511.3, 512.6};
  if (distorted) {
    camera.intrinsics.insert(camera.intrinsics.end(),
                             {-0.12, 0.08, 3e-4, -2e-4, -0.01, 0.02, 0.01, 0.002});
  }
  return camera;
}

inline CameraModel Pinhole(int width = 640, int height = 480) {
  CameraModel camera;
  camera.name = "pinhole";
  camera.width = width;
  camera.height = height;
  camera.lensmodel = "LENSMODEL_PINHOLE";
  camera.intrinsics = {600.0, 605.5, (width - 1) / 2.0 + 0.3, (height - 1) / 2.0 - 1.7};
  camera.rt_cam_from_world = SomePose();
  return camera;
}

// OpenCV's rational model with barrel distortion of a typical 4 mm lens on a 1/2" sensor:
// fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6. Monotonic over the whole imager.
inline CameraModel OpenCv8(int width = 640, int height = 480) {
  CameraModel camera = Pinhole(width, height);
  camera.name = "opencv8";
  camera.lensmodel = "LENSMODEL_OPENCV8";
  camera.intrinsics.insert(camera.intrinsics.end(),
                           {-0.3, 0.1, 0.001, -0.0005, -0.02, 0.05, 0.01, -0.005});
  return camera;
}

inline CameraModel OpenCv4() {
  CameraModel camera = Pinhole();
  camera.name = "opencv4";
  camera.lensmodel = "LENSMODEL_OPENCV4";
  camera.intrinsics.insert(camera.intrinsics.end(), {-0.2, 0.05, 0.0008, -0.0004});
  return camera;
}

inline CameraModel OpenCv5() {
  CameraModel camera = OpenCv4();
  camera.name = "opencv5";
  camera.lensmodel = "LENSMODEL_OPENCV5";
  camera.intrinsics.push_back(-0.01);
  return camera;
}

inline CameraModel OpenCv12() {
  CameraModel camera = OpenCv8();
  camera.name = "opencv12";
  camera.lensmodel = "LENSMODEL_OPENCV12";
  camera.intrinsics.insert(camera.intrinsics.end(), {1e-4, -2e-5, 3e-4, 1e-5});  // s1..s4
  return camera;
}

inline CameraModel Stereographic() {
  CameraModel camera = Pinhole();
  camera.name = "stereographic";
  camera.lensmodel = "LENSMODEL_STEREOGRAPHIC";
  camera.intrinsics = {440.0, 441.0, 319.8, 240.2};
  return camera;
}

// mrcal's rich model: stereographic core plus a smooth spline correction of a few pixels. With
// fx = 440 the 640 px imager spans about 80 deg, inside the 100 deg the knots cover.
inline CameraModel Splined(int width = 640, int height = 480) {
  CameraModel camera = Pinhole(width, height);
  camera.name = "splined";
  camera.lensmodel = kSplinedModel;
  const double scale = width / 640.0;
  camera.intrinsics = {440.0 * scale, 441.0 * scale, (width - 1) / 2.0 + 0.2,
                       (height - 1) / 2.0 - 0.4};
  const int nx = 16, ny = 12;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      // Control points are displacements in stereographic units (1 unit ~ fx pixels).
      const double x = (i - (nx - 1) / 2.0) / nx, y = (j - (ny - 1) / 2.0) / ny;
      camera.intrinsics.push_back(0.004 * std::sin(3.0 * x + 1.0) * std::cos(2.0 * y));
      camera.intrinsics.push_back(-0.003 * std::cos(2.5 * x) * std::sin(3.0 * y + 0.5));
    }
  }
  return camera;
}

// The rig tests' camera layout (library code: the rendered tank rig uses it too).
using ::tomofluid::calib::RingCameraPose;

// A telecentric camera: 2000 px/m (0.5 mm pixels on the object), looking along world +z after
// a 30 deg turn about the world y axis (the rig's rotation axis).
inline CameraModel Orthographic() {
  CameraModel camera;
  camera.name = "ortho";
  camera.width = 160;
  camera.height = 240;
  camera.lensmodel = kOrthographic;
  camera.intrinsics = {2000.0, 2010.0, 79.5, 119.5};
  camera.rt_cam_from_world = {0.0, 0.5235987755982988, 0.0, 0.001, -0.002, 0.5};
  return camera;
}

// The same with radial distortion: k1 = 2 m^-2, k2 = -40 m^-4 move the imager corners (rho ~
// 0.072 m on the object) by ~1 % (~1.5 px).
inline CameraModel OrthographicRadial() {
  CameraModel camera = Orthographic();
  camera.name = "ortho_radial";
  camera.intrinsics.insert(camera.intrinsics.end(), {2.0, -40.0});
  return camera;
}

}  // namespace tomofluid::calib::test
