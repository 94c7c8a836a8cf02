// Helpers shared by the calib sources. Private to calib: nothing here is public API.
#pragma once

#include <optional>
#include <string>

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

// The shortest decimal text that reads back to exactly `value` (fmt's round-trip formatting),
// always with a '.' or an exponent ("2000.0", "0.1", "1e-20") so that YAML and Python both read
// it as a float. Non-finite values come out as "nan"/"inf"; callers reject those first.
std::string FormatDouble(double value);

}  // namespace tomofluid::calib::internal
