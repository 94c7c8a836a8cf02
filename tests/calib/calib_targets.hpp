// Issue 4's accuracy targets for a solved rig, shared by the synthetic-corner tests
// (solve_test.cpp) and the rendered-image tests (rendered_rig_test.cpp).
#pragma once

#include <gtest/gtest.h>

#include "tomofluid/calib/camera.hpp"

namespace tomofluid::calib::test {

inline constexpr double kFocalRelTol = 5e-4;       // 0.05 %
inline constexpr double kPrincipalTol_px = 0.5;
inline constexpr double kRotationTol_deg = 0.02;
inline constexpr double kTranslationTol_m = 2e-4;  // 0.2 mm
inline constexpr double kRmsRelTol = 0.10;         // reprojection RMS within 10 % of the noise

// fx, fy within kFocalRelTol of the truth, cx, cy within kPrincipalTol_px (mrcal models).
inline void ExpectIntrinsicsWithinTargets(const CameraModel& truth, const CameraModel& solved) {
  EXPECT_NEAR(solved.intrinsics[0], truth.intrinsics[0], kFocalRelTol * truth.intrinsics[0]);
  EXPECT_NEAR(solved.intrinsics[1], truth.intrinsics[1], kFocalRelTol * truth.intrinsics[1]);
  EXPECT_NEAR(solved.intrinsics[2], truth.intrinsics[2], kPrincipalTol_px);
  EXPECT_NEAR(solved.intrinsics[3], truth.intrinsics[3], kPrincipalTol_px);
}

}  // namespace tomofluid::calib::test
