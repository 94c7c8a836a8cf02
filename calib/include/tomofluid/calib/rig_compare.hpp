// A solved rig against the true one, by what tomography needs: how far points of the
// reconstruction volume land from their true pixels when projected through the recovered
// cameras, after one rigid alignment of the recovered world frame onto the true one (a
// reconstruction does not care where its world frame sits, only that all cameras agree on it).
// Then the usual per-camera numbers: focal length, principal point, pose relative to the
// reference camera. Used by the accuracy tests and the calibration benchmark.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "tomofluid/calib/camera.hpp"

namespace tomofluid::calib {

struct RigCompareOptions {
  // The reconstruction volume, an axis-aligned box in the true world frame (metres), sampled by
  // points_per_axis^3 points on a regular grid (corners included). Points a true camera cannot
  // see (outside its imager, behind it) count for no camera that cannot see them.
  Eigen::Vector3d volume_min = Eigen::Vector3d::Constant(-0.1);
  Eigen::Vector3d volume_max = Eigen::Vector3d::Constant(0.1);
  int points_per_axis = 11;
  // The camera both worlds are anchored to for the relative poses (rotation_deg,
  // translation_m below): usually the solve's reference camera.
  int reference_camera = 0;
  // Empty if valid, else e.g. "RigCompareOptions::points_per_axis = 1, expected >= 2".
  std::string Check() const;
};

struct CameraComparison {
  // RMS over the volume points this camera sees of |q_recovered - q_true| (the 2-D distance,
  // pixels), after the alignment.
  double volume_rms_px = 0;
  double volume_max_px = 0;
  int points = 0;                  // volume points in the true camera's view
  // max over x, y of |f - f_true| / f_true, and |c - c_true| (2-D distance, pixels); NaN where
  // one model is orthographic and the other is not (pixels per metre are not a focal length).
  double focal_rel_error = 0;
  double principal_error_px = 0;
  // cam_from_reference against the truth's: the rotation angle between them, and the distance
  // between their translations. No alignment: both worlds are anchored to the reference.
  double rotation_deg = 0;
  double translation_m = 0;
};

struct RigComparison {
  std::vector<CameraComparison> cameras;
  double volume_rms_px = 0;  // over every camera's points together
  // The alignment: the rigid transform that minimizes the sum of squared pixel differences of
  // all cameras' volume points (Levenberg-Marquardt from the identity; p_recovered =
  // recovered_from_true * p_true).
  std::array<double, 6> rt_recovered_from_true{0, 0, 0, 0, 0, 0};
};

// Compares `recovered` with `truth`, camera by camera (same order and imager sizes; any models).
// Throws std::runtime_error for invalid
// options, a camera count or imager size mismatch, or no volume point seen by any camera.
RigComparison CompareRigs(const std::vector<CameraModel>& truth,
                          const std::vector<CameraModel>& recovered,
                          const RigCompareOptions& options = {});

}  // namespace tomofluid::calib
