// The primal-dual sub-solvers: their step conditions checked against the operator (the norm of
// the forward-difference gradient by power iteration, then tau * |Sigma^(1/2) K|^2 <= 1 for
// PSART-TV with 0-6 anchor terms and tau |grad|^2 <= 1 for the flow's Chambolle projection), and
// split Bregman converging, and PSART-TV's energy falling to near the minimum split Bregman
// reaches.
#include <gtest/gtest.h>

#include "recon_scenes.hpp"
#include "tomofluid/recon/primal_dual.hpp"
#include "tomofluid/recon/sart.hpp"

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
    for (double tau : {1.0, 0.02, 3e-5}) {  // tau: the largest step of PSART-TV's metric
      const PrimalDualSteps s = PsartTvSteps(anchors, tau);
      EXPECT_EQ(s.tau, tau);
      EXPECT_GT(s.sigma_tv, 0.0);
      EXPECT_EQ(s.sigma_anchor > 0.0, anchors > 0);
      const double bound = s.tau * (s.sigma_tv * 12.0 + anchors * s.sigma_anchor);
      EXPECT_LE(bound, 1.0 + 1e-12) << anchors << " anchors";
      EXPECT_LE(s.tau * (s.sigma_tv * norm2 + anchors * s.sigma_anchor), 1.0) << anchors;
      // Not needlessly small: the budget is used (the measured norm is within 1 % of 12).
      EXPECT_GE(bound, 0.999) << anchors << " anchors";
    }
  }
  EXPECT_LE(kVolumeFlowDualStep * norm2, 1.0);
  EXPECT_LE(kDivergencePenaltyMaxStep * norm2, 1.0);  // |grad div| = |div grad| = |grad|^2
}

// PSART-TV's energy (TvEnergy) after k iterations, k = 1, 2, 4, ..., 2^(n-1) (each a fresh run
// from zero: the iteration is deterministic, so these are the iterates of one run).
std::vector<TvEnergy> PsartTvEnergies(const testing::NoisyBallBox& scene, PsartTvOptions options,
                                      const std::vector<AnchorTerm>& anchors, int n) {
  const Projector projector(scene.grid, scene.cameras);
  options.min_relative_change = 0.0;
  std::vector<TvEnergy> energies;
  for (int k = 1; k < (1 << n); k *= 2) {
    options.iterations = k;
    const Volume x =
        SolvePsartTv(projector, scene.images, options, &scene.hull, nullptr, nullptr, {}, anchors);
    energies.push_back(EvaluateTvEnergy(projector, scene.images, options, &scene.hull, x, anchors));
  }
  return energies;
}

void ExpectFalling(const std::vector<TvEnergy>& e, const std::string& what) {
  for (std::size_t k = 1; k < e.size(); ++k)
    EXPECT_LE(e[k].Total(), e[k - 1].Total() * (1.0 + 1e-6))
        << what << ": after " << (1 << k) << " iterations against " << (1 << (k - 1));
  EXPECT_LT(e.back().Total(), 0.75 * e.front().Total()) << what;  // and not by rounding alone
}

// Split Bregman (the Getreuer baseline and the presets' first solve) converges to the minimiser
// of the energy: on the noisy ball + box (3 views, the hull) 40 iterations with 3 and with 10
// CG steps per iteration, and 40 and 41 iterations, end at the same energy (measured 636.41,
// 636.40, 636.39). Until the evening of 2026-12-16 the CG operator left the back-projection's
// padding layer in its output, which the next forward projection read: the iterates cycled with
// period two (on frame 0 of the simulated plume, Avg. Proj. 38.42 dB after 30 iterations, 37.29
// after 31).
// PSART-TV's energy falls at every doubling of the iterations and ends above that minimum:
// SART's view-by-view steps are an incremental gradient, biased by the step (measured 3.8 %
// above at relaxation 0.5, 660.3; 9.9 % at relaxation 1, the 4-D x-step's, 699.2); the bars
// are 5 % and 12 %.
TEST(PrimalDual, SplitBregmanConvergesAndPsartTvEndsNearItsMinimum) {
  const testing::NoisyBallBox scene;
  const Projector projector(scene.grid, scene.cameras);
  PsartTvOptions options;
  options.tv_weight = 0.002;
  options.relaxation = 0.5;
  SplitBregmanTvOptions bregman;
  bregman.tv_weight = options.tv_weight;
  bregman.min_relative_change = 0.0;
  bregman.bregman_penalty = 0.1;  // the fastest to converge in energy here (the PSNR prefers 0.01)
  auto bregman_energy = [&](int iterations, int cg) {
    bregman.iterations = iterations;
    bregman.bregman_cg_iterations = cg;
    const Volume x = SolveSplitBregmanTv(projector, scene.images, bregman, &scene.hull, nullptr);
    return EvaluateTvEnergy(projector, scene.images, options, &scene.hull, x).Total();
  };
  const double minimum = bregman_energy(40, 3);
  const double more_cg = bregman_energy(40, 10), odd = bregman_energy(41, 3);
  RecordProperty("split_bregman_energy_10_cg", std::to_string(more_cg));
  RecordProperty("split_bregman_energy_41", std::to_string(odd));
  RecordProperty("split_bregman_energy", std::to_string(minimum));
  EXPECT_NEAR(more_cg, minimum, 1e-3 * minimum);
  EXPECT_NEAR(odd, minimum, 1e-4 * minimum);
  const std::vector<TvEnergy> psart = PsartTvEnergies(scene, options, {}, 8);
  ExpectFalling(psart, "relaxation 0.5");
  RecordProperty("psart_energy", std::to_string(psart.back().Total()));
  EXPECT_GE(psart.back().Total(), minimum * 0.999);  // the same energy: no term is missing
  EXPECT_LE(psart.back().Total(), minimum * 1.05);
  options.relaxation = 1.0;
  const std::vector<TvEnergy> fast = PsartTvEnergies(scene, options, {}, 8);
  ExpectFalling(fast, "relaxation 1");
  RecordProperty("psart_relaxation_1_energy", std::to_string(fast.back().Total()));
  EXPECT_LE(fast.back().Total(), minimum * 1.12);
}

// With the anchors of the 4-D x-step (L1 pulls toward a neighbour, here the truth moved by one
// voxel, and toward the truth; an L2 pull) the energy with its anchor terms falls too.
TEST(PrimalDual, PsartTvWithAnchorsLowersItsEnergy) {
  const testing::NoisyBallBox scene;
  const Grid& g = scene.grid;
  Volume moved(g);
  for (int z = 0; z < g.nz; ++z)
    for (int y = 0; y < g.ny; ++y)
      for (int x = 1; x < g.nx; ++x) moved.at(x, y, z) = scene.truth.at(x - 1, y, z);
  PsartTvOptions options;
  options.tv_weight = 0.002;
  for (double relaxation : {1.0, 0.5}) {
    options.relaxation = relaxation;
    const std::string what = "relaxation " + std::to_string(relaxation);
    const auto l1 = PsartTvEnergies(scene, options, {{&moved, 0.003, true}, {&scene.truth, 0.001, true}}, 8);
    ExpectFalling(l1, what + ", L1 anchors");
    EXPECT_GT(l1.back().anchors, 0.0);
    const auto l2 = PsartTvEnergies(scene, options, {{&moved, 0.01, false}, {&scene.truth, 0.001, true}}, 8);
    ExpectFalling(l2, what + ", L1 and L2 anchors");
  }
}

// The 4-D x-step takes 10 sweeps per frame and round, started from the frame's volume. That is
// enough even at a TV weight 25x the presets' (0.05) with an L1 anchor: from a noisy SART
// result, 10 iterations end within 7.3 % of the energy that 320 reach (measured 8769.7 against
// 8175.2, from 11445.7); the bar is twice that gap. (Starting the duals at the terms'
// subgradients at the start volume, not at zero, was tried: it overshoots, 21580 after 10.)
TEST(PrimalDual, FromAVolumeTenSweepsComeCloseEvenAtALargeWeight) {
  const testing::NoisyBallBox scene;
  const Projector projector(scene.grid, scene.cameras);
  SartOptions sart;
  sart.iterations = 10;
  sart.min_relative_change = 0.0;
  const Volume start = SolveSart(projector, scene.images, sart, &scene.hull, nullptr);
  PsartTvOptions options;
  options.iterations = sart.iterations;
  options.min_relative_change = sart.min_relative_change;
  options.tv_weight = 0.05;
  const std::vector<AnchorTerm> anchors = {{&scene.truth, 0.01, true}};
  auto energy_after = [&](int iterations) {
    options.iterations = iterations;
    const Volume x = SolvePsartTv(projector, scene.images, options, &scene.hull, nullptr, &start,
                                  {}, anchors);
    return EvaluateTvEnergy(projector, scene.images, options, &scene.hull, x, anchors).Total();
  };
  const double e0 = EvaluateTvEnergy(projector, scene.images, options, &scene.hull, start,
                                     anchors).Total();
  const double e10 = energy_after(10), e320 = energy_after(320);
  RecordProperty("energy_start", std::to_string(e0));
  RecordProperty("energy_10", std::to_string(e10));
  RecordProperty("energy_320", std::to_string(e320));
  EXPECT_LT(e10, e0);
  EXPECT_LT(e10, 1.15 * e320);
}

// The view-weight tests' solve: `method` at TV weight 0.001, 20 iterations, no early stop.
SolverOptions TwentyIterations(const std::string& method) {
  SolverOptions options;
  options.method = *ParseSolverMethod(method);
  options.tv_weight = 0.001;
  options.iterations = 20;
  options.min_relative_change = 0.0;
  return options;
}

// The largest |a - b| over the voxels.
double LargestDifference(const Volume& a, const Volume& b) {
  double diff = 0.0;
  for (std::size_t i = 0; i < a.data.size(); ++i)
    diff = std::max(diff, double(std::abs(a.data[i] - b.data[i])));
  return diff;
}

// View weights above 1 would take SART's steps past the relaxation's stable range (1e6 made the
// 4-D solve diverge), so the system divides every weight by the largest and the TV weight with
// them. The TV weight is a fraction of the data term's curvature, which counts each view at its
// weight, so view weights all c must give what weights 1 give at the same TV weight; and a weight
// of 1e6 on one view must stay bounded (a fit of that view, not a divergence).
TEST(PrimalDual, ViewWeightsAboveOneKeepTheMinimiserAndStayStable) {
  const testing::NoisyBallBox scene;
  const Projector projector(scene.grid, scene.cameras);
  for (const std::string method : {"psart_tv", "split_bregman_tv"}) {
    const SolverOptions unit = TwentyIterations(method);
    SolverOptions heavy = unit;
    heavy.view_weights = {4.0, 4.0, 4.0};  // the same relative weights: the same energy
    const Volume a = Solve(projector, scene.images, unit, &scene.hull, nullptr);
    const Volume b = Solve(projector, scene.images, heavy, &scene.hull, nullptr);
    EXPECT_LT(LargestDifference(a, b), 1e-4 * a.Max()) << method;
    SolverOptions one_view = unit;
    one_view.view_weights = {1e6, 1.0, 1.0};
    SolveReport report;
    const Volume c = Solve(projector, scene.images, one_view, &scene.hull, &report);
    for (float v : c.data) ASSERT_TRUE(std::isfinite(v)) << method;
    EXPECT_LT(c.Max(), 10.0f * scene.truth.Max()) << method;
    EXPECT_LT(report.residual.back(), 1.0) << method;
  }
}

// A view of weight 0 (a novel view kept for its silhouette only) changes nothing, in every
// method: the scales that the TV weight is a fraction of count each view at its weight (they had
// counted its rays in full, which made alpha 4.0 times larger with 12 such views beside 3
// captured ones), and SIRT's step leaves its column sums out (with them the volume differed by
// 7.7 here, against a bound of 0.0007).
TEST(PrimalDual, AViewOfWeightZeroChangesNothing) {
  const testing::NoisyBallBox scene;
  const Projector projector(scene.grid, scene.cameras);
  std::vector<calib::CameraModel> cameras = scene.cameras;
  cameras.push_back(scene.cameras[0]);
  const Projector with_extra(scene.grid, cameras);
  std::vector<cv::Mat> images = scene.images;
  images.push_back(cv::Mat(images[0].size(), CV_32F, cv::Scalar(10.0f)));  // far from the data
  for (const std::string method : {"sart", "sirt", "psart_tv", "split_bregman_tv", "mart"}) {
    const SolverOptions options = TwentyIterations(method);
    SolverOptions extra = options;
    extra.view_weights = {1.0, 1.0, 1.0, 0.0};
    const Volume a = Solve(projector, scene.images, options, &scene.hull, nullptr);
    const Volume b = Solve(with_extra, images, extra, &scene.hull, nullptr);
    EXPECT_LT(LargestDifference(a, b), 1e-5 * a.Max()) << method;
  }
}

}  // namespace
}  // namespace tomofluid::recon
