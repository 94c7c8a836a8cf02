// Helpers shared by the calib sources. Private to calib: nothing here is public API.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "mrcal_c.hpp"
#include "tomofluid/calib/camera.hpp"

namespace tomofluid::calib::internal {

// One problem with one field of a CameraModel. `key` is spelled as rig.yaml spells it (name,
// imagersize, model, intrinsics[3], rt_cam_from_world[5]) so that a file reader can prefix its
// own key path; `message` says what was found and what was expected.
struct FieldError {
  std::string key;
  std::string message;
};

// Parses an mrcal lens model name into *lensmodel and checks that TomoFluid can use it: mrcal
// must both project and unproject it (not CAHVORE), and a splined configuration must be one that
// mrcal accepts (it assert()s, i.e. aborts, on a bad order or too few knots). Returns an empty
// string on success, else the reason, e.g. "'LENSMODEL_FOO' is not a lens model (expected ...)".
std::string ParseLensModel(const std::string& name, mrcal_lensmodel_t* lensmodel);

// The first problem with `camera`'s fields, if any. CameraModel::Check() formats it.
std::optional<FieldError> CheckCameraFields(const CameraModel& camera);

// Orthographic radial distortion (CameraModel::intrinsics): g = 1 + k1 rho^2 + k2 rho^4 at
// rho^2 = x_cam^2 + y_cam^2 (metres); absent terms are 0.
double OrthographicRadialFactor(double rho2, const std::vector<double>& intrinsics);
// The camera-frame (x_cam, y_cam) in metres that an orthographic camera images at `pixel`: the
// inverse of u = px_per_m_x x g + cx by Newton's method on the radius. NaN beyond the fold of
// the distortion polynomial (where it has no inverse).
Eigen::Vector2d UndistortOrthographic(const Eigen::Vector2d& pixel,
                                      const std::vector<double>& intrinsics);

// The shortest decimal text that reads back to exactly `value` (fmt's round-trip formatting),
// always with a '.' or an exponent ("2000.0", "0.1", "1e-20") so that YAML and Python both read
// it as a float. Non-finite values come out as "nan"/"inf"; callers reject those first.
std::string FormatDouble(double value);

// The X-junction at *q (in/out, px of `patch`, a CV_32F image) from the two straight lines
// through it, by a cross window: one strip along each line, `arm` modules each way and
// `across` modules each side of it (cross_subpix.cpp says how). to_module: patch px offsets ->
// offsets along the two lines, in modules (a Kalibr tag's module, a chessboard's square). False
// if the window leaves the patch or holds no gradient.
bool CrossSubPix(const cv::Mat& patch, const Eigen::Matrix2d& to_module, double arm, double across,
                 Eigen::Vector2d* q);
// The square patch of `gray` within reach + apron px of (cx, cy), clipped to the image (*box:
// where it lies), as CV_32F smoothed by a Gaussian of sigma `smooth` px: the refiners' window
// (reach) and the smoothing's apron.
cv::Mat SmoothedPatch(const cv::Mat& gray, int cx, int cy, int reach, int apron, double smooth,
                      cv::Rect* box);
// The cross window's (arm, across), modules, for a patch blurred by blur_modules: along and
// across its lines the pattern's next edges lie along_room and across_room modules away.
std::pair<double, double> CrossWindow(double across_room, double along_room, double blur_modules);
// The cross window's half-width in patch px (its bounding square's).
int CrossHalfWidth_px(const Eigen::Matrix2d& to_module, double arm, double across);

}  // namespace tomofluid::calib::internal
