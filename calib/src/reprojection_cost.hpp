// Ceres cost functions of the rig solve: one board corner seen by one camera. Private to calib
// (the tests include it to check the Jacobians).
//
// Parameter blocks, in order: the camera's intrinsics, then one or two poses (mrcal rt, 6 each)
// that carry the board point into the camera frame, outer first:
//   2 poses: p_cam = cam_from_world * (world_from_board * p_board)
//   1 pose:  p_cam = cam_from_board * p_board   (a board pose seen by this camera only)
// The residual is the projected pixel minus the observed one (2 values, pixels).
#pragma once

#include <ceres/ceres.h>

#include <Eigen/Core>

#include "mrcal_c.hpp"

namespace tomofluid::calib::internal {

// Through mrcal_project() with its analytic gradients: dq/dintrinsics straight from mrcal (a
// dense 2 x N block, which is what Ceres wants), dq/dpose = dq/dp_cam (mrcal) times dp_cam/drt
// (forward-mode dual numbers through Ceres' rotation, exact). `lensmodel` must be a model mrcal
// has gradients for (not CAHVORE). Returns a new cost function owned by the caller.
ceres::CostFunction* MakeMrcalReprojectionCost(const mrcal_lensmodel_t& lensmodel, int num_poses,
                                               const Eigen::Vector3d& p_board,
                                               const Eigen::Vector2d& observed_px);

// The orthographic (telecentric) camera, intrinsics [px_per_m_x, px_per_m_y, cx, cy] plus 0 to
// 2 radial terms (num_intrinsics 4 to 6; CameraModel::intrinsics): u = px_per_m_x x_cam g + cx,
// v alike, g = 1 + k1 rho^2 + k2 rho^4 (z_cam is not seen). Autodiff.
ceres::CostFunction* MakeOrthographicReprojectionCost(int num_intrinsics, int num_poses,
                                                      const Eigen::Vector3d& p_board,
                                                      const Eigen::Vector2d& observed_px);

}  // namespace tomofluid::calib::internal
