// Camera models: imager size + projection model + pose. See docs/conventions.md.
//
// Frames: world is the rig's reference frame (y up for a tomography rig); the camera frame is
// mrcal's (x right, y down, z forward). rt_cam_from_world is mrcal's 6-vector: a rotation
// vector (rad) then a translation (m); it maps world points into the camera frame.
// Pixels: mrcal's convention, the centre of the top-left pixel is (0, 0); row 0 is the top.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace tomofluid::calib {

// A rigid transform a_from_b: p_a = rotation * p_b + translation.
struct Pose {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  static Pose FromRt(const std::array<double, 6>& rt);
  std::array<double, 6> ToRt() const;
  Pose Inverse() const;
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return rotation * p + translation; }
  Pose operator*(const Pose& other) const;  // (a_from_b * b_from_c) = a_from_c
};

// A ray in world coordinates: points origin + t * direction (|direction| = 1).
// Perspective rays start at the camera centre and are valid for t >= 0; orthographic rays start
// on the camera's z = 0 plane and are valid for every t (the projector clips them to the volume).
struct Ray {
  Eigen::Vector3d origin;
  Eigen::Vector3d direction;
};

// Name of the telecentric model; every other name is an mrcal lens model.
inline constexpr const char* kOrthographic = "orthographic";

class CameraModel {
 public:
  std::string name;
  int width = 0;   // imager size, pixels
  int height = 0;
  // "orthographic" or an mrcal lens model name (e.g. "LENSMODEL_OPENCV8",
  // "LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=16_Ny=12_fov_x_deg=100").
  std::string lensmodel = kOrthographic;
  // orthographic: [px_per_m_x, px_per_m_y, cx_px, cy_px], optionally followed by radial
  // distortion k1 (m^-2) and k2 (m^-4): with rho^2 = x_cam^2 + y_cam^2 (metres on the object),
  // g = 1 + k1 rho^2 + k2 rho^4, u = px_per_m_x * x_cam * g + cx (v alike).
  // mrcal models: mrcal's intrinsics vector (fx, fy, cx, cy, distortion...).
  std::vector<double> intrinsics;
  std::array<double, 6> rt_cam_from_world{0, 0, 0, 0, 0, 0};

  bool IsOrthographic() const { return lensmodel == kOrthographic; }
  // Empty if valid, else e.g. "camera 'cam0': intrinsics: 5 values, LENSMODEL_PINHOLE needs 4".
  std::string Check() const;

  Pose CamFromWorld() const { return Pose::FromRt(rt_cam_from_world); }

  // World point -> pixel. Returns false (pixel untouched) if the point cannot be imaged:
  // behind a perspective camera, or outside the lens model's domain (a splined model's knot
  // grid). Does not check bounds. Project, ProjectMany, Unproject and ComputeRays throw
  // std::runtime_error with Check()'s message if the model is invalid. Each call re-checks the
  // model (~0.5 us): for many points use ProjectMany. All are safe to call from many threads.
  bool Project(const Eigen::Vector3d& p_world, Eigen::Vector2d* pixel) const;
  // Batch form: N world points (3N doubles) -> N pixels (2N doubles); invalid ones are NaN.
  void ProjectMany(const double* p_world, int n, double* pixels) const;
  // Pixel -> world ray. Throws std::runtime_error if the lens model cannot unproject it.
  Ray Unproject(const Eigen::Vector2d& pixel) const;
  // Camera centre in world (perspective). For an orthographic camera: the origin of its frame,
  // the point of the z_cam = 0 ray plane where x_cam = y_cam = 0.
  Eigen::Vector3d CentreInWorld() const;
};

// Cached rays of every pixel of one camera, row-major (index = v * width + u), as float
// arrays for the projector's inner loop. Perspective: origin = the camera centre for all pixels.
struct RayBundle {
  int width = 0;
  int height = 0;
  bool orthographic = true;
  std::vector<float> origin;     // 3 per pixel, world metres
  std::vector<float> direction;  // 3 per pixel, unit, world
};

// Computes the ray of every pixel centre, or of a regular sub-grid of supersample x supersample
// points per pixel when supersample > 1 (then width/height are the sub-grid's, index = sub-pixel).
// Sub-pixel (U, V) lies at pixel coordinate ((U + 0.5) / s - 0.5, (V + 0.5) / s - 0.5), s =
// supersample: the s x s samples are centred on their pixel; s = 1 gives the pixel centres.
// Unprojection of all pixels runs in parallel (mrcal_unproject is iterative and slow).
// A pixel the lens model cannot unproject (e.g. beyond the fold of a strong distortion
// polynomial) gets NaN origin and direction, and a warning is logged. Throws std::runtime_error
// if supersample < 1 or the model is invalid.
RayBundle ComputeRays(const CameraModel& camera, int supersample = 1);

}  // namespace tomofluid::calib
