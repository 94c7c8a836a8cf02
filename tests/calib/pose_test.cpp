// Pose: Rodrigues conversions (zero, tiny and near-pi angles), inverse and composition.
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tomofluid/calib/camera.hpp"

namespace tomofluid::calib {
namespace {

// Rotation matrices and vectors built from O(1) values in double carry a few ulps of rounding
// per operation; 1e-12 leaves a wide margin and still catches any formula error.
constexpr double kMatrixTolerance = 1e-12;
// rt -> R -> rt at angles well away from 0 and pi: the log map is well conditioned there.
constexpr double kRtTolerance = 1e-12;
// Tiny angles must keep their relative precision: an absolute 1e-12 check would pass a
// conversion that returned 0 for a 1e-12 rad rotation.
constexpr double kTinyRelativeTolerance = 1e-9;

Eigen::Vector3d RotationVector(const std::array<double, 6>& rt) { return {rt[0], rt[1], rt[2]}; }

std::array<double, 6> Rt(const Eigen::Vector3d& r, const Eigen::Vector3d& t) {
  return {r.x(), r.y(), r.z(), t.x(), t.y(), t.z()};
}

void ExpectRotationValid(const Eigen::Matrix3d& rotation) {
  EXPECT_LT((rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).norm(),
            kMatrixTolerance);
  EXPECT_NEAR(rotation.determinant(), 1.0, kMatrixTolerance);
}

TEST(Pose, ZeroRotationIsIdentity) {
  const Pose pose = Pose::FromRt({0, 0, 0, 1, 2, 3});
  EXPECT_EQ(pose.rotation, Eigen::Matrix3d::Identity());
  EXPECT_EQ(pose.translation, Eigen::Vector3d(1, 2, 3));
  const auto rt = pose.ToRt();
  for (int i = 0; i < 3; ++i) EXPECT_EQ(rt[i], 0.0);
  EXPECT_EQ(rt[3], 1.0);
  EXPECT_EQ(rt[5], 3.0);
}

TEST(Pose, QuarterTurnAboutZMapsXToY) {
  // mrcal's rt: rotation vector then translation, p_a = R p_b + t.
  const Pose a_from_b = Pose::FromRt({0, 0, M_PI / 2, 0.5, 0, 0});
  const Eigen::Vector3d p_a = a_from_b * Eigen::Vector3d(1, 0, 0);
  EXPECT_LT((p_a - Eigen::Vector3d(0.5, 1, 0)).norm(), kMatrixTolerance);
}

TEST(Pose, MatchesEigenAngleAxis) {
  // An independent implementation of the same exponential map.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(-2.0, 2.0);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector3d r(uniform(rng), uniform(rng), uniform(rng));
    const Pose pose = Pose::FromRt(Rt(r, Eigen::Vector3d::Zero()));
    const Eigen::Matrix3d reference =
        Eigen::AngleAxisd(r.norm(), r.normalized()).toRotationMatrix();
    EXPECT_LT((pose.rotation - reference).norm(), kMatrixTolerance) << "r = " << r.transpose();
    ExpectRotationValid(pose.rotation);
  }
}

TEST(Pose, RtRoundTripAtModerateAngles) {
  std::mt19937 rng(11);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> angle(0.01, M_PI - 0.01);
  for (int trial = 0; trial < 500; ++trial) {
    const Eigen::Vector3d axis =
        Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    const Eigen::Vector3d r = angle(rng) * axis;
    const Eigen::Vector3d t(normal(rng), normal(rng), normal(rng));
    const auto rt = Pose::FromRt(Rt(r, t)).ToRt();
    EXPECT_LT((RotationVector(rt) - r).norm(), kRtTolerance) << "r = " << r.transpose();
    for (int i = 0; i < 3; ++i) EXPECT_EQ(rt[3 + i], t[i]);
  }
}

TEST(Pose, RtRoundTripAtTinyAngles) {
  // Both sides of the small-angle switch (1e-6 rad) and far below it.
  const Eigen::Vector3d axis = Eigen::Vector3d(0.3, -0.8, 0.52).normalized();
  for (const double theta : {1e-300, 1e-20, 1e-12, 1e-9, 3e-7, 9.99e-7, 1e-6, 1.01e-6, 1e-5}) {
    const Eigen::Vector3d r = theta * axis;
    const Pose pose = Pose::FromRt(Rt(r, Eigen::Vector3d::Zero()));
    ExpectRotationValid(pose.rotation);
    // The antisymmetric part of R is exactly sin(theta)/theta [r]x, and sin(theta)/theta
    // differs from 1 by theta^2 / 6 < 2e-11 here: it must carry r to full relative precision.
    const Eigen::Matrix3d antisymmetric = 0.5 * (pose.rotation - pose.rotation.transpose());
    const Eigen::Vector3d vee(antisymmetric(2, 1), antisymmetric(0, 2), antisymmetric(1, 0));
    EXPECT_LE((vee - r).norm(), kTinyRelativeTolerance * theta) << "theta = " << theta;
    const Eigen::Vector3d back = RotationVector(pose.ToRt());
    EXPECT_LE((back - r).norm(), kTinyRelativeTolerance * theta) << "theta = " << theta;
  }
}

TEST(Pose, RtRoundTripNearPi) {
  // Near pi the trace-based formula loses the angle and the antisymmetric part loses the axis.
  const Eigen::Vector3d axis = Eigen::Vector3d(-0.2, 0.9, 0.4).normalized();
  for (const double gap : {1e-3, 1e-6, 1e-9, 1e-12}) {
    const Eigen::Vector3d r = (M_PI - gap) * axis;
    const auto rt = Pose::FromRt(Rt(r, Eigen::Vector3d::Zero())).ToRt();
    EXPECT_LT((RotationVector(rt) - r).norm(), kRtTolerance) << "pi - " << gap;
  }
  // Exactly pi: r and -r are the same rotation; the matrix must survive the round trip.
  for (const Eigen::Vector3d& a : {axis, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 0, -1)}) {
    const Pose pose = Pose::FromRt(Rt(M_PI * a, Eigen::Vector3d::Zero()));
    const auto rt = pose.ToRt();
    EXPECT_NEAR(RotationVector(rt).norm(), M_PI, kRtTolerance);
    EXPECT_LT((Pose::FromRt(rt).rotation - pose.rotation).norm(), kMatrixTolerance);
  }
}

TEST(Pose, InverseAndCompositionIdentities) {
  const Pose a_from_b = Pose::FromRt({0.3, -0.2, 1.1, 0.5, -1.0, 2.0});
  const Pose b_from_c = Pose::FromRt({-2.0, 0.4, 0.1, -0.3, 0.2, 0.7});
  const Eigen::Vector3d p_c(0.25, -1.5, 3.0);

  // Composition applies right to left: (a_from_b * b_from_c) * p_c = a_from_b * (b_from_c * p_c).
  const Pose a_from_c = a_from_b * b_from_c;
  EXPECT_LT((a_from_c * p_c - a_from_b * (b_from_c * p_c)).norm(), kMatrixTolerance);

  // Inverse undoes the pose, from either side.
  const Pose b_from_a = a_from_b.Inverse();
  EXPECT_LT((b_from_a * (a_from_b * p_c) - p_c).norm(), kMatrixTolerance);
  const Pose identity = a_from_b * b_from_a;
  EXPECT_LT((identity.rotation - Eigen::Matrix3d::Identity()).norm(), kMatrixTolerance);
  EXPECT_LT(identity.translation.norm(), kMatrixTolerance);

  // (a_from_b * b_from_c)^-1 = c_from_b * b_from_a.
  const Pose c_from_a = b_from_c.Inverse() * b_from_a;
  EXPECT_LT((a_from_c.Inverse().rotation - c_from_a.rotation).norm(), kMatrixTolerance);
  EXPECT_LT((a_from_c.Inverse().translation - c_from_a.translation).norm(), kMatrixTolerance);

  // Composition commutes with the rt conversion.
  const Pose again = Pose::FromRt(a_from_c.ToRt());
  EXPECT_LT((again.rotation - a_from_c.rotation).norm(), kMatrixTolerance);
  EXPECT_LT((again.translation - a_from_c.translation).norm(), kMatrixTolerance);
}

}  // namespace
}  // namespace tomofluid::calib
