// 3-D TV-L1 flow between density volumes (the u-problem): known rigid and rotational motions of
// blob phantoms, the divergence penalty, the still-air mask, the energy per warp, and degenerate
// inputs.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "tomofluid/recon/metrics.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/volume_flow.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;  // the ground truth: phantoms, rigs, simulator
namespace {

const Grid kGrid = Grid::Centred(40, 40, 40, 0.001);

// Blobs moved by the map p -> R (p - c) + c + t (world metres); the true flow in voxels at
// every voxel centre is that map minus the identity, divided by the voxel size.
struct Motion {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d Apply(const Eigen::Vector3d& p) const { return rotation * p + translation_m; }
};

std::vector<Blob> Moved(const std::vector<Blob>& blobs, const Motion& m) {
  std::vector<Blob> out = blobs;
  for (Blob& b : out) b.centre_m = m.Apply(b.centre_m);
  return out;
}

// Mean |u - u_true| (voxels) over the voxels where x0 > 10 % of its maximum.
double SupportEpeVoxels(const VectorVolume& u, const Volume& x0, const Motion& m) {
  const Grid& g = x0.grid;
  const float threshold = 0.1f * x0.Max();
  double sum = 0.0;
  int count = 0;
  for (int iz = 0; iz < g.nz; ++iz)
    for (int iy = 0; iy < g.ny; ++iy)
      for (int ix = 0; ix < g.nx; ++ix) {
        const std::size_t i = g.Index(ix, iy, iz);
        if (x0.data[i] <= threshold) continue;
        const Eigen::Vector3d p = g.origin_m + g.voxel_size_m * Eigen::Vector3d(ix + 0.5, iy + 0.5, iz + 0.5);
        const Eigen::Vector3d truth = (m.Apply(p) - p) / g.voxel_size_m;
        const Eigen::Vector3d est(u.data[3 * i], u.data[3 * i + 1], u.data[3 * i + 2]);
        sum += (est - truth).norm();
        ++count;
      }
  return sum / std::max(count, 1);
}

std::vector<Blob> Cloud(unsigned seed) {
  std::vector<Blob> blobs = RandomBlobs(kGrid, 8, seed);
  for (Blob& b : blobs) b.sigma_m = std::max(b.sigma_m, 0.003);  // >= 3 voxels: smooth enough
  return blobs;
}

// A turn of deg degrees about the world's vertical axis (through the grid centre, the origin).
Motion RotationAboutY(double deg) {
  Motion m;
  m.rotation = Eigen::AngleAxisd(deg * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return m;
}

// The cloud of `seed` (x0) and the same cloud moved by `motion` (x1).
struct MovedCloud {
  Motion motion;
  Volume x0, x1;
  MovedCloud(unsigned seed, const Motion& m) : motion(m) {
    const std::vector<Blob> blobs = Cloud(seed);
    x0 = BlobPhantom(kGrid, blobs);
    x1 = BlobPhantom(kGrid, Moved(blobs, m));
  }
};

TEST(VolumeFlow, RecoversARigidTranslation) {
  Motion shift;
  shift.translation_m = Eigen::Vector3d(1.6, -0.8, 2.3) * 1e-3;  // voxels: (1.6, -0.8, 2.3)
  const MovedCloud pair(3, shift);
  const Volume &x0 = pair.x0, &x1 = pair.x1;
  const Motion& m = pair.motion;
  VolumeFlowReport report;
  const VectorVolume u = ComputeVolumeFlow(x0, x1, {}, &report);
  const double epe = SupportEpeVoxels(u, x0, m);
  RecordProperty("epe_voxels", std::to_string(epe));
  // The bar is a tenth of the 2.9-voxel motion (measured: see the test's epe_voxels property).
  EXPECT_LT(epe, 0.29);
  EXPECT_GE(report.levels_used, 2);
  ASSERT_FALSE(report.data_term.empty());
  // The energy lambda * data + TV falls from warp to warp (measured 3811, 3604, 3537: the TV
  // term gives up more than the data term gains).
  const double lambda = VolumeFlowOptions{}.lambda;
  for (std::size_t k = 1; k < report.data_term.size(); ++k)
    EXPECT_LT(lambda * report.data_term[k] + report.tv_term[k],
              lambda * report.data_term[k - 1] + report.tv_term[k - 1]) << "warp " << k;
}

TEST(VolumeFlow, RecoversARotationAboutTheVerticalAxis) {
  const MovedCloud pair(5, RotationAboutY(4.0));
  const Volume &x0 = pair.x0, &x1 = pair.x1;
  const Motion& m = pair.motion;
  const VectorVolume u = ComputeVolumeFlow(x0, x1);
  const double epe = SupportEpeVoxels(u, x0, m);
  RecordProperty("epe_voxels", std::to_string(epe));
  // A 4-degree turn moves the blobs up to ~1.4 voxels; measured below; bar at 0.3 voxel.
  EXPECT_LT(epe, 0.3);
  // The warped x1 predicts x0 better than x1 itself.
  const Volume predicted = WarpByFlow(x1, u);
  double before = 0.0, after = 0.0;
  for (std::size_t i = 0; i < x0.data.size(); ++i) {
    before += std::pow(x1.data[i] - x0.data[i], 2);
    after += std::pow(predicted.data[i] - x0.data[i], 2);
  }
  EXPECT_LT(after, 0.1 * before);
}

// The u-step's coarse solve (temporal.flow_level): the flow solved on the grid halved and
// upsampled recovers the rigid translation within the full solve's bar, a tenth of the motion
// (measured 0.11 voxel against the full solve's 0.047; on the 4-degree turn of these small blobs,
// 1.5 voxels wide at half resolution, it was 0.48 against 0.24 and 0.67 for no motion: the
// finer level matters where the density has detail at the voxel scale). It names the level it
// solved, and a level past the pyramid's coarsest clamps to it.
TEST(VolumeFlow, CoarserFinestLevelIsUpsampledToTheGrid) {
  Motion shift;
  shift.translation_m = Eigen::Vector3d(1.6, -0.8, 2.3) * 1e-3;  // voxels: (1.6, -0.8, 2.3)
  const MovedCloud pair(3, shift);
  VolumeFlowReport full_report, half_report, clamped_report;
  const VectorVolume full = ComputeVolumeFlow(pair.x0, pair.x1, {}, &full_report);
  VolumeFlowOptions half;
  half.finest_level = 1;
  const VectorVolume coarse = ComputeVolumeFlow(pair.x0, pair.x1, half, &half_report);
  ASSERT_TRUE(coarse.grid == pair.x0.grid);
  EXPECT_EQ(full_report.finest_level, 0);
  EXPECT_EQ(half_report.finest_level, 1);
  EXPECT_FALSE(half_report.data_term.empty());  // the energies of the level it solved
  const double epe_full = SupportEpeVoxels(full, pair.x0, pair.motion);
  const double epe_half = SupportEpeVoxels(coarse, pair.x0, pair.motion);
  RecordProperty("epe_full_voxels", std::to_string(epe_full));
  RecordProperty("epe_half_voxels", std::to_string(epe_half));
  const double epe_zero = SupportEpeVoxels(VectorVolume(pair.x0.grid), pair.x0, pair.motion);
  RecordProperty("epe_zero_motion_voxels", std::to_string(epe_zero));
  EXPECT_LT(epe_half, 0.1 * epe_zero);
  EXPECT_LT(epe_full, epe_half);  // the finer level does add detail
  // Not the full solve: the finest level really is skipped.
  double differ = 0.0;
  for (std::size_t i = 0; i < full.data.size(); ++i) differ += std::abs(full.data[i] - coarse.data[i]);
  EXPECT_GT(differ, 0.0);
  VolumeFlowOptions past;
  past.finest_level = 15;
  const VectorVolume clamped = ComputeVolumeFlow(pair.x0, pair.x1, past, &clamped_report);
  EXPECT_EQ(clamped_report.finest_level, clamped_report.levels_used - 1);
  for (float c : clamped.data) ASSERT_TRUE(std::isfinite(c));
  VolumeFlowOptions bad;
  bad.finest_level = -1;
  EXPECT_THROW(ComputeVolumeFlow(pair.x0, pair.x1, bad), std::invalid_argument);
}

// A rotation is divergence-free: the penalty pushes the estimate's divergence down.
TEST(VolumeFlow, DivergencePenaltyLowersTheDivergence) {
  const MovedCloud pair(7, RotationAboutY(3.0));
  const Volume &x0 = pair.x0, &x1 = pair.x1;
  const Motion& m = pair.motion;
  VolumeFlowOptions options;
  const double free_div = MeanSquaredDivergence(ComputeVolumeFlow(x0, x1, options));
  // Measured mean (div u)^2: 0.0075 free; zeta 0.05, 0.2, 1, 5: 0.0059, 0.0035, 0.00082, 0.00011,
  // with the support EPE 0.195 -> 0.20-0.21 voxel (the flow outside the blobs, which the data
  // does not fix, carries most of the divergence).
  options.zeta = 1.0;
  VolumeFlowReport report;
  const VectorVolume u = ComputeVolumeFlow(x0, x1, options, &report);
  const double penalised_div = MeanSquaredDivergence(u);
  RecordProperty("div2_free", std::to_string(free_div));
  RecordProperty("div2_penalised", std::to_string(penalised_div));
  EXPECT_LT(penalised_div, 0.25 * free_div);
  EXPECT_LT(SupportEpeVoxels(u, x0, m), 0.3);
}

// Beyond 16 explicit sub-steps per iteration (zeta > 2.2) the penalty's remaining step is
// implicit (a CG solve), so a huge weight costs a bounded time instead of millions of sub-steps
// (zeta 1e6 took them 7.2 million per iteration before) and reaches the divergence-free limit.
// Measured on this pair (mean (div u)^2, support EPE in voxels, 2026-12-16): zeta 2.2 (all
// explicit) 3.17e-4 / 0.210, 2.3 (implicit rest) 3.01e-4 / 0.210, 3 2.22e-4, 5 1.25e-4,
// 100 1.27e-6, 1e6 5.6e-13 / 0.198: monotone and continuous across the switch.
TEST(VolumeFlow, HugeDivergenceWeightsTakeTheImplicitStep) {
  const MovedCloud pair(7, RotationAboutY(3.0));
  std::vector<double> div2;
  for (double zeta : {2.2, 2.3, 1e6}) {
    VolumeFlowOptions options;
    options.zeta = zeta;
    const VectorVolume u = ComputeVolumeFlow(pair.x0, pair.x1, options);
    for (float c : u.data) ASSERT_TRUE(std::isfinite(c)) << "zeta " << zeta;
    div2.push_back(MeanSquaredDivergence(u));
    char value[32];
    std::snprintf(value, sizeof value, "%.9g", div2.back());
    RecordProperty("div2_zeta_" + std::to_string(zeta), value);
    EXPECT_LT(SupportEpeVoxels(u, pair.x0, pair.motion), 0.3) << "zeta " << zeta;
  }
  EXPECT_LT(div2[1], div2[0]);
  EXPECT_GT(div2[1], 0.8 * div2[0]);  // no jump where the implicit step takes over
  EXPECT_LT(div2[2], 1e-9);
}

// The still air: voxels where both volumes are below 1 % of their peak.
std::vector<uint8_t> StillAir(const Volume& x0, const Volume& x1) {
  const float threshold = 0.01f * std::max(x0.Max(), x1.Max());
  std::vector<uint8_t> air(x0.data.size());
  for (std::size_t i = 0; i < air.size(); ++i) air[i] = x0.data[i] < threshold && x1.data[i] < threshold;
  return air;
}

// Where the density has no gradient TV alone carries the blobs' motion on into the empty space
// (measured: 1.6 voxels per frame there, as fast as the blobs); the mask stills it and leaves
// the flow inside the fluid exactly as it was.
TEST(VolumeFlow, StillMaskZeroesTheEmptySpaceOnly) {
  Motion shift;
  shift.translation_m = Eigen::Vector3d(1.2, 0.6, -0.9) * 1e-3;
  const MovedCloud pair(3, shift);
  VolumeFlowOptions options;
  const VectorVolume free_flow = ComputeVolumeFlow(pair.x0, pair.x1, options);
  options.still_below = 0.01;
  const VectorVolume masked = ComputeVolumeFlow(pair.x0, pair.x1, options);
  // Mean |u| in the still air, voxels per frame.
  const std::vector<uint8_t> air = StillAir(pair.x0, pair.x1);
  const VectorVolume zero(pair.x0.grid);
  const double air_free = EndpointError(free_flow, zero, &air);
  RecordProperty("air_speed_free", std::to_string(air_free));
  EXPECT_GT(air_free, 0.5);
  EXPECT_EQ(EndpointError(masked, zero, &air), 0.0);
  std::size_t kept = 0;
  for (std::size_t i = 0; i < air.size(); ++i) {
    if (air[i]) continue;
    ++kept;
    for (int a = 0; a < 3; ++a) ASSERT_EQ(masked.data[3 * i + a], free_flow.data[3 * i + a]) << i;
  }
  EXPECT_GT(kept, pair.x0.data.size() / 20);
  EXPECT_EQ(SupportEpeVoxels(masked, pair.x0, pair.motion), SupportEpeVoxels(free_flow, pair.x0, pair.motion));
  options.still_below = 1.5;
  EXPECT_FALSE(options.Check().empty());
}

// The projection removes the divergence up to the open top layer, at one Poisson solve.
TEST(VolumeFlow, ProjectionMakesTheFlowDivergenceFree) {
  const MovedCloud pair(7, RotationAboutY(3.0));
  const Volume &x0 = pair.x0, &x1 = pair.x1;
  const Motion& m = pair.motion;
  VolumeFlowOptions options;
  const double free_div = MeanSquaredDivergence(ComputeVolumeFlow(x0, x1, options));
  options.project_divergence_free = true;
  const VectorVolume u = ComputeVolumeFlow(x0, x1, options);
  const double projected_div = MeanSquaredDivergence(u, true);  // the open top keeps its flux
  RecordProperty("div2_projected", std::to_string(projected_div));
  RecordProperty("div2_projected_with_top", std::to_string(MeanSquaredDivergence(u)));
  RecordProperty("epe_voxels", std::to_string(SupportEpeVoxels(u, x0, m)));
  EXPECT_LT(projected_div, 1e-3 * free_div);
  EXPECT_LT(SupportEpeVoxels(u, x0, m), 0.3);
}

TEST(VolumeFlow, DegenerateInputsStayFinite) {
  const Volume zero(kGrid);
  const VectorVolume u = ComputeVolumeFlow(zero, zero);
  for (float v : u.data) ASSERT_EQ(v, 0.0f);
  // A one-voxel-thick slab and equal volumes: zero flow, no NaN.
  const Grid slab = Grid::Centred(24, 1, 24, 0.001);
  const Volume s = BlobPhantom(slab, {{1.0, Eigen::Vector3d::Zero(), 0.004}});
  const VectorVolume us = ComputeVolumeFlow(s, s);
  for (float v : us.data) ASSERT_TRUE(std::isfinite(v) && std::abs(v) < 1e-4f);
  Volume bad = s;
  bad.data[3] = NAN;
  EXPECT_THROW(ComputeVolumeFlow(s, bad), std::invalid_argument);
  EXPECT_THROW(ComputeVolumeFlow(s, zero), std::invalid_argument);
  VolumeFlowOptions options;
  options.lambda = 0.0;
  EXPECT_FALSE(options.Check().empty());
}

// WarpByFlow (SIMD rows, vectors and a tail) against the trilinear sample with clamped
// coordinates written out here, on grids whose rows are not a whole number of vectors, with
// flows that leave the grid; and on a grid one voxel wide (the scalar path).
TEST(VolumeFlow, WarpByFlowIsTheClampedTrilinearSample) {
  auto reference = [](const Volume& f, float x, float y, float z) {
    const Grid& g = f.grid;
    const int n[3] = {g.nx, g.ny, g.nz};
    const float q[3] = {x, y, z};
    int i[3];
    float w[3];
    for (int a = 0; a < 3; ++a) {
      const float c = std::clamp(q[a], 0.0f, float(n[a] - 1));
      i[a] = std::min(int(c), std::max(n[a] - 2, 0));
      w[a] = c - float(i[a]);
    }
    auto at = [&](int dx, int dy, int dz) {
      return double(f.data[g.Index(std::min(i[0] + dx, n[0] - 1), std::min(i[1] + dy, n[1] - 1),
                                   std::min(i[2] + dz, n[2] - 1))]);
    };
    double v = 0.0;
    for (int dz = 0; dz < 2; ++dz)
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx)
          v += (dx ? w[0] : 1.0 - w[0]) * (dy ? w[1] : 1.0 - w[1]) * (dz ? w[2] : 1.0 - w[2]) *
               at(dx, dy, dz);
    return v;
  };
  for (const Grid& g : {Grid::Centred(13, 7, 5, 0.001), Grid::Centred(1, 6, 4, 0.001)}) {
    Volume x(g);
    VectorVolume u(g);
    for (std::size_t i = 0; i < x.data.size(); ++i) {
      x.data[i] = float(std::sin(0.7 * double(i)) + 1.5);
      for (int a = 0; a < 3; ++a) u.data[3 * i + a] = float(4.0 * std::sin(1.3 * double(3 * i + a)));
    }
    const Volume w = WarpByFlow(x, u);
    for (int iz = 0; iz < g.nz; ++iz)
      for (int iy = 0; iy < g.ny; ++iy)
        for (int ix = 0; ix < g.nx; ++ix) {
          const std::size_t i = g.Index(ix, iy, iz);
          ASSERT_NEAR(w.data[i],
                      reference(x, ix + u.data[3 * i], iy + u.data[3 * i + 1], iz + u.data[3 * i + 2]),
                      1e-5)
              << g.nx << " wide, voxel " << ix << ", " << iy << ", " << iz;
        }
  }
}

}  // namespace
}  // namespace tomofluid::recon
