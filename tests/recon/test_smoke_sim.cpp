// Tests of the buoyant smoke simulator (recon/include/tomofluid/synth/smoke_sim.hpp): option
// checks, the pressure projection against the solver's own tolerance and an analytic gradient
// field, mass conservation, a rising plume, and reproducibility.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tomofluid/synth/smoke_sim.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;  // the ground truth: phantoms, rigs, simulator
namespace {

// A stored float face velocity is rounded to 2^-24 relative; a cell's divergence sums 6 faces,
// so rounding alone leaves up to 6 * 2^-24 * max|u| / h of divergence.
double FloatRoundingDivergence(double max_speed_m_per_s, double h_m) {
  return 6.0 * std::ldexp(1.0, -24) * max_speed_m_per_s / h_m;
}

// A quiet scene: no inflow, the given grid at 2 mm voxels.
SmokeSimOptions QuietOptions(int nx, int ny, int nz) {
  SmokeSimOptions o;
  o.nx = nx, o.ny = ny, o.nz = nz;
  o.voxel_size_m = 2.0e-3;
  o.frame_dt_s = 0.02;
  o.inflow = false;
  return o;
}

// A Gaussian blob of peak 1 and standard deviation sigma_m at centre_m (world metres).
Volume Blob(const Grid& grid, const Eigen::Vector3d& centre_m, double sigma_m) {
  Volume d(grid, 0.0f);
  for (int k = 0; k < grid.nz; ++k)
    for (int j = 0; j < grid.ny; ++j)
      for (int i = 0; i < grid.nx; ++i) {
        const double r2 = (grid.VoxelCentre(i, j, k) - centre_m).squaredNorm();
        d.at(i, j, k) = float(std::exp(-0.5 * r2 / (sigma_m * sigma_m)));
      }
  return d;
}

bool AllFiniteNonNegative(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x) && x >= 0.0f; });
}
bool AllFinite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

TEST(SmokeSimOptions, DefaultsAndPresetsAreValid) {
  EXPECT_EQ(SmokeSimOptions().Check(), "");
  EXPECT_EQ(SmokeSimOptions::Small().Check(), "");
  const SmokeSimOptions small = SmokeSimOptions::Small();
  EXPECT_EQ(small.nx, 32);
  EXPECT_EQ(small.ny, 48);
  EXPECT_EQ(small.nz, 32);
}

TEST(SmokeSimOptions, CheckNamesTheViolatedField) {
  SmokeSimOptions o;
  o.nx = 0;
  EXPECT_EQ(o.Check(), "SmokeSimOptions::nx = 0, expected >= 8");
  EXPECT_THROW(SmokeSimulator{o}, std::invalid_argument);

  o = SmokeSimOptions();
  o.pressure_tolerance = 0.0;
  EXPECT_NE(o.Check().find("SmokeSimOptions::pressure_tolerance = 0"), std::string::npos)
      << o.Check();
  o = SmokeSimOptions();
  o.frame_dt_s = std::nan("");
  EXPECT_NE(o.Check().find("SmokeSimOptions::frame_dt_s"), std::string::npos) << o.Check();
  o = SmokeSimOptions();
  o.threads = -1;
  EXPECT_EQ(o.Check(), "SmokeSimOptions::threads = -1, expected >= 0 (0: automatic)");
  o = SmokeSimOptions();
  o.inflow_noise_amplitude = 1.5;
  EXPECT_NE(o.Check().find("SmokeSimOptions::inflow_noise_amplitude = 1.5"), std::string::npos)
      << o.Check();

  // A source outside the box is an error only while the inflow is on.
  o = SmokeSimOptions();
  o.inflow_elevation_m = 0.002;  // the 6 mm tall source would poke through the floor
  EXPECT_NE(o.Check().find("SmokeSimOptions::inflow_x_m = 0, inflow_z_m = 0, "
                           "inflow_elevation_m = 0.002"),
            std::string::npos)
      << o.Check();
  EXPECT_NE(o.Check().find("leaves the box"), std::string::npos) << o.Check();
  o.inflow = false;
  EXPECT_EQ(o.Check(), "");
}

// The source is placed relative to the floor, so a box of another height stays valid (the CLI's
// synth --size keeps the box width and changes ny freely).
TEST(SmokeSimOptions, SourceFollowsTheFloor) {
  SmokeSimOptions o = SmokeSimOptions::Small();
  o.ny = 32;  // a 0.10 m cube
  EXPECT_EQ(o.Check(), "");
  EXPECT_NEAR(o.InflowCentre().y(), -0.05 + o.inflow_elevation_m, 1e-12);
  EXPECT_EQ(o.InflowCentre().x(), o.inflow_x_m);
  EXPECT_EQ(o.InflowCentre().z(), o.inflow_z_m);
}

TEST(SmokeSimulator, GridIsCentredOnTheWorldOrigin) {
  const SmokeSimulator sim(SmokeSimOptions::Small());
  const Grid g = sim.grid();
  EXPECT_EQ(g.nx, 32);
  EXPECT_EQ(g.ny, 48);
  EXPECT_EQ(g.nz, 32);
  EXPECT_DOUBLE_EQ(g.voxel_size_m, 0.10 / 32);
  EXPECT_NEAR(g.origin_m.x(), -0.05, 1e-15);
  EXPECT_NEAR(g.origin_m.y(), -0.075, 1e-15);
  EXPECT_NEAR(g.origin_m.z(), -0.05, 1e-15);
  EXPECT_NEAR((g.MaxCorner() + g.origin_m).norm(), 0.0, 1e-15);
  EXPECT_EQ(sim.density().grid, g);
  EXPECT_EQ(sim.Velocity().grid, g);
  EXPECT_EQ(sim.frame(), 0);
  EXPECT_EQ(sim.TotalMass(), 0.0);
}

TEST(SmokeSimulator, SettersRejectMismatchedOrInvalidFields) {
  SmokeSimulator sim(QuietOptions(12, 16, 10));
  Grid other = sim.grid();
  other.nx = 13;
  EXPECT_THROW(sim.SetDensity(Volume(other, 0.0f)), std::invalid_argument);
  EXPECT_THROW(sim.SetVelocity(VectorVolume(other)), std::invalid_argument);
  Volume negative(sim.grid(), 0.0f);
  negative.at(3, 4, 5) = -1.0f;
  EXPECT_THROW(sim.SetDensity(negative), std::invalid_argument);
  VectorVolume nan(sim.grid());
  nan.data[7] = std::nanf("");
  EXPECT_THROW(sim.SetVelocity(nan), std::invalid_argument);
}

// A random, strongly divergent field: the projection must reach the requested relative residual,
// and the divergence left must be what that residual implies. Odd sizes exercise the multigrid's
// one-cell aggregates.
TEST(SmokeSimulator, ProjectionReachesTheRequestedTolerance) {
  // Multigrid-preconditioned CG needs ~5-15 iterations here; 40 catches a broken
  // preconditioner long before the 200-iteration cap would.
  constexpr int kMaxExpectedIterations = 40;
  for (const double tolerance : {1e-3, 1e-6, 1e-9}) {
    SmokeSimOptions o = QuietOptions(21, 30, 17);
    o.pressure_tolerance = tolerance;
    SmokeSimulator sim(o);
    std::mt19937 rng(42);
    std::uniform_real_distribution<float> uniform(-0.1f, 0.1f);  // m/s
    VectorVolume vel(sim.grid());
    for (float& x : vel.data) x = uniform(rng);
    sim.SetVelocity(vel);
    const double div_before = sim.RmsDivergence();
    ASSERT_GT(div_before, 1.0);  // 1/s: a field far from divergence-free

    const SmokeStepStats s = sim.Project();
    SCOPED_TRACE(::testing::Message() << "tolerance " << tolerance << ": " << s.pressure_iterations
                                      << " iterations, residual " << s.pressure_residual);
    EXPECT_TRUE(s.pressure_converged);
    EXPECT_LE(s.pressure_residual, tolerance);
    EXPECT_GE(s.pressure_iterations, 1);
    EXPECT_LE(s.pressure_iterations, kMaxExpectedIterations);
    EXPECT_NEAR(s.divergence_before_rms_per_s, div_before, 1e-9 * div_before);

    // After the update, h div = -(b - A q) cell by cell, so the RMS divergence is the relative
    // residual times the RMS divergence before, plus float rounding of the faces.
    const double h = o.voxel_size_m;
    const double rounding = FloatRoundingDivergence(s.max_speed_m_per_s, h);
    EXPECT_LE(s.rms_divergence_per_s, s.pressure_residual * div_before * 1.001 + rounding);
    // max |div| <= ||div||_2 = sqrt(N) * RMS.
    const double cells = double(sim.grid().size());
    EXPECT_LE(s.max_divergence_per_s, tolerance * std::sqrt(cells) * div_before + rounding);
    EXPECT_DOUBLE_EQ(sim.MaxDivergence(), s.max_divergence_per_s);
  }
}

// A uniform upward velocity is the gradient of a linear potential that vanishes above the open
// top (the bottom is a wall), so the exact projection removes all of it. With residual r the
// error in q is e = -A^-1 r and the velocity left is its gradient, whose 2-norm is
// sqrt(e^T A e) <= ||r||_2 / sqrt(lambda_min(A)), lambda_min = 2 - 2 cos(pi / (2 ny + 1)) (the
// y factor: Neumann at the bottom, Dirichlet above the top; x and z contribute 0).
TEST(SmokeSimulator, ProjectionRemovesAGradientField) {
  const int nx = 16, ny = 24, nz = 12;
  SmokeSimOptions o = QuietOptions(nx, ny, nz);
  o.pressure_tolerance = 1e-8;  // tight, so the bound below is a sharp check
  SmokeSimulator sim(o);
  const double c = 0.2;  // m/s
  sim.SetVelocityFromFunction([c](const Eigen::Vector3d&) { return Eigen::Vector3d(0, c, 0); });
  const SmokeStepStats s = sim.Project();
  EXPECT_TRUE(s.pressure_converged);
  const double b_norm = c * std::sqrt(double(nx) * nz);  // b = -c in the bottom layer only
  const double lambda_min = 2.0 - 2.0 * std::cos(M_PI / (2.0 * ny + 1.0));
  // Float rounding of each corrected face, relative to c.
  const double rounding = 4.0 * std::ldexp(1.0, -24) * c;
  const double bound = s.pressure_residual * b_norm / std::sqrt(lambda_min) + rounding;
  EXPECT_LE(s.max_speed_m_per_s, bound) << "residual " << s.pressure_residual;
  EXPECT_LT(bound, 1e-5 * c);  // the bound itself is meaningful
}

// Every frame ends with a projection, so the stored faces carry the divergence the solver's
// residual allows: ||div||_2 <= residual * ||div before||_2 (+ rounding), and the residual is at
// most the tolerance.
TEST(SmokeSimulator, FramesEndDivergenceFree) {
  SmokeSimulator sim(SmokeSimOptions::Small());
  const double h = sim.grid().voxel_size_m;
  const double cells = double(sim.grid().size());
  const double tolerance = sim.options().pressure_tolerance;
  for (int f = 0; f < 12; ++f) {
    const SmokeStepStats s = sim.StepFrame();
    SCOPED_TRACE(::testing::Message() << "frame " << s.frame);
    EXPECT_EQ(s.frame, f + 1);
    EXPECT_DOUBLE_EQ(s.time_s, (f + 1) * sim.options().frame_dt_s);
    EXPECT_GE(s.substeps, 1);
    EXPECT_TRUE(s.pressure_converged);
    EXPECT_LE(s.pressure_residual, tolerance);
    const double rounding = FloatRoundingDivergence(s.max_speed_m_per_s, h);
    EXPECT_LE(s.rms_divergence_per_s,
              s.pressure_residual * s.divergence_before_rms_per_s * 1.001 + rounding);
    EXPECT_LE(s.max_divergence_per_s,
              tolerance * std::sqrt(cells) * s.divergence_before_rms_per_s + rounding);
    // In flow units: the net flux left in any cell is a tiny fraction of the fastest face flux.
    EXPECT_LT(s.max_divergence_per_s / (s.max_speed_m_per_s / h), 1e-4);
    EXPECT_DOUBLE_EQ(sim.MaxDivergence(), s.max_divergence_per_s);
  }
}

// With nothing moving and no force, every step is the identity: semi-Lagrangian traces end on
// the nodes they start from and sample them exactly.
TEST(SmokeSimulator, AtRestNothingMoves) {
  SmokeSimOptions o = QuietOptions(16, 20, 16);
  o.buoyancy = 0.0;
  SmokeSimulator sim(o);
  const Volume blob = Blob(sim.grid(), Eigen::Vector3d(0.0, 0.0, 0.0), 0.004);
  sim.SetDensity(blob);
  for (int f = 0; f < 3; ++f) sim.StepFrame();
  EXPECT_EQ(sim.density().data, blob.data);
  const VectorVolume vel = sim.Velocity();
  EXPECT_TRUE(std::all_of(vel.data.begin(), vel.data.end(), [](float x) { return x == 0.0f; }));
}

// No inflow, a buoyant blob away from the walls: it rises, and its mass is conserved up to the
// non-conservation of the advection (no global rescale is applied: the drift is reported, not
// hidden). Neither trilinear semi-Lagrangian sampling nor the MacCormack clamp conserves mass;
// the drift grows as the rising blob rolls up into sheets a few voxels thin.
TEST(SmokeSimulator, BuoyantBlobRisesAndKeepsItsMass) {
  // Measured on this scene: -0.1 % after 10 frames, -0.8 % after 15 (first-order
  // semi-Lagrangian: -2.0 %; the same blob at 2 voxels per sigma: -6.4 %). 3 % is about four
  // times the measured drift and still catches a lost or doubled blob or a leak through a wall.
  constexpr double kMassTolerance = 0.03;
  SmokeSimOptions o = QuietOptions(32, 48, 32);
  o.voxel_size_m = 1.5e-3;  // box 48 x 72 x 48 mm
  SmokeSimulator sim(o);
  const Eigen::Vector3d start(0.0, -0.015, 0.0);
  sim.SetDensity(Blob(sim.grid(), start, 0.006));
  const double mass0 = sim.TotalMass();
  ASSERT_GT(mass0, 0.0);
  double y_prev = sim.DensityCentroid().y();
  EXPECT_NEAR(y_prev, start.y(), 1e-4);
  for (int f = 0; f < 15; ++f) {
    const SmokeStepStats s = sim.StepFrame();
    const double y = sim.DensityCentroid().y();
    SCOPED_TRACE(::testing::Message() << "frame " << s.frame << ", mass " << s.total_mass
                                      << ", centroid y " << y);
    // The blob starts at rest: the first frame advects with zero velocity, buoyancy acts after.
    if (s.frame == 1)
      EXPECT_GE(y, y_prev);
    else
      EXPECT_GT(y, y_prev);
    y_prev = y;
    EXPECT_NEAR(s.total_mass, mass0, kMassTolerance * mass0);
    EXPECT_TRUE(AllFiniteNonNegative(sim.density().data));
  }
  // The blob stayed inside: its centroid is well below the open top of the box.
  EXPECT_LT(y_prev, 0.5 * o.ny * o.voxel_size_m - 0.015);
  EXPECT_GT(y_prev, start.y() + 0.004);  // it rose by more than 2.5 voxels (measured: 4.5)
}

// The default scene: a noisy source near the bottom feeds a plume that rises.
TEST(SmokeSimulator, PlumeRises) {
  SmokeSimulator sim(SmokeSimOptions::Small());
  std::vector<double> centroid_y, mass;
  for (int f = 1; f <= 24; ++f) {
    const SmokeStepStats s = sim.StepFrame();
    ASSERT_TRUE(AllFiniteNonNegative(sim.density().data)) << "frame " << f;
    ASSERT_TRUE(AllFinite(sim.Velocity().data)) << "frame " << f;
    if (f % 8 == 0) {
      centroid_y.push_back(sim.DensityCentroid().y());
      mass.push_back(s.total_mass);
    }
  }
  const double source_y = SmokeSimOptions::Small().InflowCentre().y();
  EXPECT_NEAR(source_y, -0.075 + 0.015, 1e-12);
  EXPECT_GT(centroid_y[0], source_y);
  EXPECT_GT(centroid_y[1], centroid_y[0]);
  EXPECT_GT(centroid_y[2], centroid_y[1]);
  EXPECT_GT(mass[1], mass[0]);  // the source keeps adding smoke
  EXPECT_GT(mass[2], mass[1]);
  // The source holds about inflow_density (times 1 +- the noise amplitude).
  const double max_density = sim.density().Max();
  const SmokeSimOptions& o = sim.options();
  EXPECT_GT(max_density, 0.5 * o.inflow_density);
  EXPECT_LE(max_density, o.inflow_density * (1.0 + o.inflow_noise_amplitude) * 1.0001);
}

// The non-default advection variants (midpoint traces; first-order semi-Lagrangian) run clean.
TEST(SmokeSimulator, AdvectionVariantsRunClean) {
  for (const bool rk2 : {true, false}) {
    SmokeSimOptions o = SmokeSimOptions::Small();
    o.rk2_trace = rk2;
    o.maccormack = !rk2;
    SmokeSimulator sim(o);
    SCOPED_TRACE(::testing::Message() << (rk2 ? "rk2 + MacCormack" : "Euler, first order"));
    for (int f = 0; f < 8; ++f) {
      const SmokeStepStats s = sim.StepFrame();
      EXPECT_TRUE(s.pressure_converged);
    }
    EXPECT_TRUE(AllFiniteNonNegative(sim.density().data));
    EXPECT_TRUE(AllFinite(sim.Velocity().data));
    EXPECT_GT(sim.DensityCentroid().y(), o.InflowCentre().y());
  }
}

double RelativeL1(const std::vector<float>& a, const std::vector<float>& b) {
  double diff = 0.0, norm = 0.0;
  for (std::size_t n = 0; n < a.size(); ++n) diff += std::abs(a[n] - b[n]), norm += std::abs(a[n]);
  return diff / norm;
}

TEST(SmokeSimulator, SameSeedSameRunOtherSeedOtherRun) {
  // Different seeds give different inflow noise from the first substep, and the flow amplifies
  // it; after 8 frames the densities differ by ~21 % (L1) and the velocities by ~13 %
  // (measured, seeds 7 and 8), so 5 % is a safe floor.
  constexpr double kMinSeedDifference = 0.05;
  SmokeSimOptions o = SmokeSimOptions::Small();
  o.nx = 24, o.ny = 36, o.nz = 24;  // the same box, coarser: keeps the five runs quick
  o.voxel_size_m = 0.10 / 24;
  o.seed = 7;
  auto run = [](const SmokeSimOptions& opt) {
    SmokeSimulator sim(opt);
    for (int f = 0; f < 8; ++f) sim.StepFrame();
    return std::make_pair(sim.density().data, sim.Velocity().data);
  };
  const auto a = run(o);
  const auto b = run(o);
  EXPECT_EQ(a.first, b.first);
  EXPECT_EQ(a.second, b.second);
  SmokeSimOptions other = o;
  other.seed = 8;
  const auto c = run(other);
  EXPECT_GT(RelativeL1(a.first, c.first), kMinSeedDifference);
  EXPECT_GT(RelativeL1(a.second, c.second), kMinSeedDifference);

  // Reductions are summed in a fixed order, so the thread count does not change a single bit
  // (this small grid runs serially by default; force 2 threads).
  SmokeSimOptions parallel = o;
  parallel.threads = 2;
  const auto p = run(parallel);
  EXPECT_EQ(a.first, p.first);
  EXPECT_EQ(a.second, p.second);
}

}  // namespace
}  // namespace tomofluid::recon
