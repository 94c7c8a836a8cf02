#include "reprojection_cost.hpp"

#include <cassert>
#include <cmath>

#include <ceres/rotation.h>

namespace tomofluid::calib::internal {
namespace {

// p_out = R(rt[0..2]) p_in + rt[3..5], for doubles and dual numbers alike.
template <typename T>
void ApplyRt(const T* rt, const T* p_in, T* p_out) {
  ceres::AngleAxisRotatePoint(rt, p_in, p_out);
  for (int i = 0; i < 3; ++i) p_out[i] += rt[3 + i];
}

// p_cam from the pose blocks (outer first) and the board point.
template <typename T>
void BoardToCamera(const T* const* poses, int num_poses, const Eigen::Vector3d& p_board, T* p_cam) {
  T p[3] = {T(p_board.x()), T(p_board.y()), T(p_board.z())};
  for (int k = num_poses - 1; k >= 0; --k) {
    T q[3];
    ApplyRt(poses[k], p, q);
    for (int i = 0; i < 3; ++i) p[i] = q[i];
  }
  for (int i = 0; i < 3; ++i) p_cam[i] = p[i];
}

class MrcalReprojectionCost final : public ceres::CostFunction {
 public:
  MrcalReprojectionCost(const mrcal_lensmodel_t& lensmodel, int num_poses,
                        const Eigen::Vector3d& p_board, const Eigen::Vector2d& observed_px)
      : lensmodel_(lensmodel), num_poses_(num_poses), p_board_(p_board), observed_(observed_px) {
    set_num_residuals(2);
    mutable_parameter_block_sizes()->push_back(mrcal_lensmodel_num_params(&lensmodel_));
    for (int k = 0; k < num_poses_; ++k) mutable_parameter_block_sizes()->push_back(6);
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    // 12 derivative slots: 6 per pose block (at most two).
    using Jet = ceres::Jet<double, 12>;
    Jet rt[2][6];
    const Jet* poses[2] = {rt[0], rt[1]};
    for (int k = 0; k < num_poses_; ++k) {
      for (int j = 0; j < 6; ++j) rt[k][j] = Jet(parameters[1 + k][j], 6 * k + j);
    }
    Jet p_cam[3];
    BoardToCamera(poses, num_poses_, p_board_, p_cam);

    bool need_dp = false;
    if (jacobians) {
      for (int k = 0; k < num_poses_; ++k) need_dp = need_dp || jacobians[1 + k] != nullptr;
    }
    const mrcal_point3_t p{{p_cam[0].a, p_cam[1].a, p_cam[2].a}};
    mrcal_point2_t q;
    mrcal_point3_t dq_dp[2];
    // mrcal writes dq/dintrinsics densely as (N points, 2, Nintrinsics): for one point that is
    // Ceres' row-major 2 x Nintrinsics block, so it goes straight into the Jacobian.
    double* dq_dintrinsics = jacobians ? jacobians[0] : nullptr;
    if (!mrcal_project(&q, need_dp ? dq_dp : nullptr, dq_dintrinsics, &p, 1, &lensmodel_,
                       parameters[0])) {
      return false;
    }
    if (!std::isfinite(q.x) || !std::isfinite(q.y)) return false;
    residuals[0] = q.x - observed_.x();
    residuals[1] = q.y - observed_.y();
    if (!need_dp) return true;
    for (int k = 0; k < num_poses_; ++k) {
      if (!jacobians[1 + k]) continue;
      Eigen::Map<Eigen::Matrix<double, 2, 6, Eigen::RowMajor>> j(jacobians[1 + k]);
      for (int r = 0; r < 2; ++r) {
        for (int c = 0; c < 6; ++c) {
          double sum = 0;
          for (int i = 0; i < 3; ++i) sum += dq_dp[r].xyz[i] * p_cam[i].v[6 * k + c];
          j(r, c) = sum;
        }
      }
    }
    return true;
  }

 private:
  mrcal_lensmodel_t lensmodel_;
  int num_poses_;
  Eigen::Vector3d p_board_;
  Eigen::Vector2d observed_;
};

// kIntrinsics = 4 + the radial terms (0 to 2).
template <int kIntrinsics>
struct OrthographicResidual {
  Eigen::Vector3d p_board;
  Eigen::Vector2d observed;

  template <typename T>
  bool Project(const T* k, const T* p_cam, T* residual) const {
    T g(1.0);
    if constexpr (kIntrinsics > 4) {
      const T rho2 = p_cam[0] * p_cam[0] + p_cam[1] * p_cam[1];
      T poly = k[4];
      if constexpr (kIntrinsics > 5) poly += k[5] * rho2;
      g += rho2 * poly;
    }
    residual[0] = k[0] * p_cam[0] * g + k[2] - T(observed.x());
    residual[1] = k[1] * p_cam[1] * g + k[3] - T(observed.y());
    return true;
  }
  template <typename T>
  bool operator()(const T* k, const T* rt_cam_from_board, T* residual) const {
    const T* poses[1] = {rt_cam_from_board};
    T p_cam[3];
    BoardToCamera(poses, 1, p_board, p_cam);
    return Project(k, p_cam, residual);
  }
  template <typename T>
  bool operator()(const T* k, const T* rt_cam_from_world, const T* rt_world_from_board,
                  T* residual) const {
    const T* poses[2] = {rt_cam_from_world, rt_world_from_board};
    T p_cam[3];
    BoardToCamera(poses, 2, p_board, p_cam);
    return Project(k, p_cam, residual);
  }
};

template <int kIntrinsics>
ceres::CostFunction* MakeOrthographic(int num_poses, const Eigen::Vector3d& p_board,
                                      const Eigen::Vector2d& observed_px) {
  using Residual = OrthographicResidual<kIntrinsics>;
  auto* residual = new Residual{p_board, observed_px};
  if (num_poses == 1) return new ceres::AutoDiffCostFunction<Residual, 2, kIntrinsics, 6>(residual);
  return new ceres::AutoDiffCostFunction<Residual, 2, kIntrinsics, 6, 6>(residual);
}

}  // namespace

ceres::CostFunction* MakeMrcalReprojectionCost(const mrcal_lensmodel_t& lensmodel, int num_poses,
                                               const Eigen::Vector3d& p_board,
                                               const Eigen::Vector2d& observed_px) {
  return new MrcalReprojectionCost(lensmodel, num_poses, p_board, observed_px);
}

ceres::CostFunction* MakeOrthographicReprojectionCost(int num_intrinsics, int num_poses,
                                                      const Eigen::Vector3d& p_board,
                                                      const Eigen::Vector2d& observed_px) {
  switch (num_intrinsics) {
    case 4:
      return MakeOrthographic<4>(num_poses, p_board, observed_px);
    case 5:
      return MakeOrthographic<5>(num_poses, p_board, observed_px);
    default:
      assert(num_intrinsics == 6);
      return MakeOrthographic<6>(num_poses, p_board, observed_px);
  }
}

}  // namespace tomofluid::calib::internal
