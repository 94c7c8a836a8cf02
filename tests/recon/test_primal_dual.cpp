// The step conditions of the primal-dual sub-solvers, checked against the operator: the norm of
// the forward-difference gradient by power iteration, then tau * |Sigma^(1/2) K|^2 <= 1 for
// PSART-TV with 0-6 anchor terms and tau |grad|^2 <= 1 for the flow's Chambolle projection.
#include <gtest/gtest.h>

#include "tomofluid/recon/primal_dual.hpp"

namespace tomofluid::recon {
namespace {

TEST(PrimalDual, GradientNormIsBelowTheBoundTheStepsAssume) {
  // The norm squared of the 1-D Neumann difference on n points is 4 cos^2(pi / (2 n)); the 3-D
  // gradient's is the sum over its axes, so below 12, and 8 on a one-voxel-thick slab.
  auto exact = [](int nx, int ny, int nz) {
    double sum = 0.0;
    for (int n : {nx, ny, nz})
      if (n > 1) sum += 4.0 * std::pow(std::cos(M_PI / (2.0 * n)), 2);
    return sum;
  };
  for (const auto& [nx, ny, nz] : {std::tuple{40, 40, 40}, {7, 5, 3}, {1, 30, 30}, {24, 1, 2}}) {
    const Grid grid = Grid::Centred(nx, ny, nz, 0.001);
    const double norm2 = GradientNormSquared(grid, 400);
    const double truth = exact(nx, ny, nz);
    EXPECT_LE(norm2, truth * (1.0 + 1e-5)) << nx << "x" << ny << "x" << nz;
    EXPECT_GE(norm2, 0.99 * truth) << nx << "x" << ny << "x" << nz;  // the iteration converged
    EXPECT_LT(norm2, 12.0);
  }
  EXPECT_EQ(GradientNormSquared(Grid::Centred(1, 1, 1, 0.001)), 0.0);
}

TEST(PrimalDual, StepConditionsHoldForTheOperators) {
  const double norm2 = GradientNormSquared(Grid::Centred(32, 32, 32, 0.001), 400);
  ASSERT_GT(norm2, 11.9);
  // |Sigma^(1/2) K|^2 <= sigma_tv |grad|^2 + sum of the anchors' sigma (K = [grad; I; ...]).
  for (int anchors = 0; anchors <= 6; ++anchors) {
    const PrimalDualSteps s = PsartTvSteps(anchors);
    EXPECT_GT(s.sigma_tv, 0.0);
    EXPECT_EQ(s.sigma_anchor > 0.0, anchors > 0);
    const double bound = s.tau * (s.sigma_tv * 12.0 + anchors * s.sigma_anchor);
    EXPECT_LE(bound, 1.0 + 1e-12) << anchors << " anchors";
    EXPECT_LE(s.tau * (s.sigma_tv * norm2 + anchors * s.sigma_anchor), 1.0) << anchors;
    // Not needlessly small: the budget is used (the measured norm is within 1 % of 12).
    EXPECT_GE(bound, 0.999) << anchors << " anchors";
  }
  EXPECT_LE(kVolumeFlowDualStep * norm2, 1.0);
  EXPECT_LE(kDivergencePenaltyMaxStep * norm2, 1.0);  // |grad div| = |div grad| = |grad|^2
}

}  // namespace
}  // namespace tomofluid::recon
