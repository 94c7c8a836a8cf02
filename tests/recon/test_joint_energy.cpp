// The joint energy of eq. 11 (temporal.hpp, JointEnergy) that the 4-D solve reports per round:
// each reported term against an evaluation written here from its definition, on the returned
// (and on the written) volumes and flows, and the energy's course over the rounds.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include "recon_scenes.hpp"
#include "test_helpers.hpp"
#include "volume_checks.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/recon/temporal.hpp"
#include "tomofluid/recon/visual_hull.hpp"
#include "tomofluid/recon/volume_io.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/synth/synth.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;
namespace {

using testing::RenderFine;

// The solver sums float products in double, in another order than here: terms agree to about
// 1e-6 relative; 1e-4 leaves room for the float rounding of the projections themselves.
constexpr double kSameTermRelative = 1e-4;
// The written velocities are m/s in float, turned back into voxels per frame here (another
// rounding, and trilinear samples at positions off by it): 1e-3.
constexpr double kWrittenTermRelative = 1e-3;

void ExpectNear(double reported, double independent, double relative, const char* what) {
  EXPECT_NEAR(reported, independent, relative * std::max(1e-12, std::abs(independent))) << what;
}

using tomofluid::testing::IsotropicTv;

double FlowTv(const VectorVolume& u) {
  double tv = 0.0;
  for (int c = 0; c < 3; ++c) tv += IsotropicTv(u.grid, u.data, 3, c);
  return tv;
}

double L1(const Volume& a, const Volume& b) {
  double s = 0.0;
  for (std::size_t i = 0; i < a.data.size(); ++i) s += std::abs(double(a.data[i]) - b.data[i]);
  return s;
}

double Peak(const Volume& v) {
  double m = 0.0;
  for (float f : v.data) m = std::max(m, double(std::abs(f)));
  return m;
}

// One frame's data term and scales from their definitions (sart.hpp, EvaluateTvEnergy): rays
// meeting the free voxels (row sum A_v 1_free above 1e-3 of the view's largest) with
// M = w_v / row sum; over those of views with w_v > 0, d = max b / row sum and c = the sum of
// w_v times their row sums / free voxels.
struct FrameTerms {
  double data = 0.0, novel = 0.0, d = 0.0, c = 0.0;
};
FrameTerms FrameTermsOf(const Projector& projector, const FrameData& f,
                        const std::vector<double>& view_weights, const Volume& x) {
  const Grid& grid = projector.grid();
  Volume free(grid, 0.0f);
  double free_voxels = 0.0;
  for (std::size_t i = 0; i < grid.size(); ++i) {
    free.data[i] = f.hull.empty() || f.hull[i] ? 1.0f : 0.0f;
    free_voxels += free.data[i];
  }
  FrameTerms t;
  double row_total = 0.0;
  for (int v = 0; v < projector.num_views(); ++v) {
    const cv::Mat rows = projector.Forward(free, v), ax = projector.Forward(x, v);
    double max_row = 0.0;
    for (int i = 0; i < int(rows.total()); ++i) max_row = std::max(max_row, double(rows.at<float>(i)));
    const double w = view_weights.empty() ? 1.0 : view_weights[v];
    double sum = 0.0;
    for (int i = 0; i < int(rows.total()); ++i) {
      const double r = rows.at<float>(i);
      if (!(r > 1e-3 * max_row)) continue;
      const double b = f.images[v].at<float>(i), e = b - ax.at<float>(i);
      sum += 0.5 * w / r * e * e;
      if (!(w > 0.0)) continue;
      row_total += w * r;
      t.d = std::max(t.d, b / r);
    }
    (f.captured_views < 0 || v < f.captured_views ? t.data : t.novel) += sum;
  }
  t.c = row_total / free_voxels;
  return t;
}

// The joint energy from its definition (temporal.hpp): peaks from the first volumes.
JointEnergy Independent(const Projector& projector, const std::vector<FrameData>& frames,
                        const std::vector<double>& view_weights, double tv_weight,
                        const TemporalOptions& options, const VolumeFlowOptions& flow,
                        const std::vector<Volume>& x, const std::vector<VectorVolume>& u,
                        const std::vector<Volume>& first) {
  JointEnergy e;
  for (std::size_t t = 0; t < x.size(); ++t) {
    const FrameTerms f = FrameTermsOf(projector, frames[t], view_weights, x[t]);
    e.data += f.data;
    e.novel += f.novel;
    e.tv += tv_weight * f.d * f.c * IsotropicTv(x[t].grid, x[t].data);
    if (t + 1 == x.size()) break;
    const double delta = options.consistency_weight * f.d * f.c;
    e.consistency += delta * L1(WarpByFlow(x[t + 1], u[t]), x[t]);
    const double m = std::max(Peak(first[t]), Peak(first[t + 1]));
    e.flow_tv += delta * m / flow.lambda * FlowTv(u[t]);
  }
  return e;
}

void ExpectSameTerms(const JointEnergy& reported, const JointEnergy& independent, double relative) {
  ExpectNear(reported.data, independent.data, relative, "data");
  ExpectNear(reported.novel, independent.novel, relative, "novel");
  ExpectNear(reported.tv, independent.tv, relative, "tv");
  ExpectNear(reported.consistency, independent.consistency, relative, "consistency");
  ExpectNear(reported.flow_tv, independent.flow_tv, relative, "flow_tv");
  EXPECT_EQ(reported.temporal_l2, 0.0);
  EXPECT_EQ(reported.flow_divergence, 0.0);
}

// Four frames of a drifting cloud of blobs, 3 captured views and 2 more at 22.5 and 67.5 deg
// that stand in for novel views (weight 0.5, so the split and the view weights are tested).
struct DriftingCloud {
  Grid grid = Grid::Centred(24, 20, 24, 0.002);
  std::vector<calib::CameraModel> cameras = OrthographicRing(grid, {0, 45, 90, 22.5, 67.5}, 1.0, true);
  std::vector<double> view_weights = {1.0, 1.0, 1.0, 0.5, 0.5};
  std::vector<FrameData> frames;
  DriftingCloud() {
    const std::vector<Blob> blobs = RandomBlobs(grid, 5, 7);
    for (int t = 0; t < 4; ++t) {
      std::vector<Blob> moved = blobs;
      for (Blob& b : moved) b.centre_m += Eigen::Vector3d(0.0015 * t, 0.002 * t, 0.0);
      FrameData f;
      f.images = RenderFine(grid, cameras, BlobPhantom(grid, moved));
      f.captured_views = 3;
      std::vector<cv::Mat> silhouettes;
      for (const cv::Mat& im : f.images) silhouettes.push_back(Silhouette(im, {}));
      f.hull = VisualHull(grid, cameras, silhouettes);
      frames.push_back(std::move(f));
    }
  }
};

TEST(JointEnergy, ReportedTermsMatchTheirDefinitionsAndFallOverTheRounds) {
  const DriftingCloud scene;
  const Projector projector(scene.grid, scene.cameras);
  SolverOptions sart;
  sart.iterations = 20;
  sart.view_weights = scene.view_weights;
  std::vector<Volume> x;
  for (const FrameData& f : scene.frames)
    x.push_back(SolveSart(projector, f.images, sart.Sart(), &f.hull, nullptr));
  const std::vector<Volume> first = x;
  TemporalOptions options;
  options.enabled = true;
  options.outer_iterations = 3;
  options.min_relative_change = 0.0;
  options.consistency_weight = 0.01;  // large enough that its term weighs in the total
  VolumeFlowOptions flow;
  flow.levels = 2;
  flow.warps = 2;
  flow.iterations = 20;
  TemporalReport report;
  std::vector<VectorVolume> flows;
  SolveTemporal(projector, scene.frames, sart, options, flow, &x, &flows, &report);
  ASSERT_EQ(report.outer.size(), 3u);
  ASSERT_TRUE(report.has_final);

  // The first per-frame volumes with the first round's flows (recomputed here).
  std::vector<VectorVolume> u0;
  for (std::size_t t = 0; t + 1 < first.size(); ++t)
    u0.push_back(ComputeVolumeFlow(first[t], first[t + 1], flow));
  ExpectSameTerms(report.energy_initial,
                  Independent(projector, scene.frames, scene.view_weights, sart.tv_weight, options,
                              flow, first, u0, first),
                  kSameTermRelative);
  // The final volumes with the returned flows.
  ExpectSameTerms(report.energy_final,
                  Independent(projector, scene.frames, scene.view_weights, sart.tv_weight, options,
                              flow, x, flows, first),
                  kSameTermRelative);
  EXPECT_GT(report.energy_initial.novel, 0.0);
  EXPECT_GT(report.energy_initial.consistency, 0.0);

  // Finite, and lower after every half-step: the rounds' u-steps and x-steps.
  double before = report.energy_initial.Total();
  ASSERT_TRUE(std::isfinite(before));
  for (std::size_t k = 0; k < report.outer.size(); ++k) {
    const OuterIterationReport& it = report.outer[k];
    ASSERT_TRUE(std::isfinite(it.joint.Total()));
    if (k > 0) {
      EXPECT_LT(it.joint_after_flow, before) << "u-step of round " << k + 1;
    }
    EXPECT_LT(it.joint.Total(), it.joint_after_flow) << "x-step of round " << k + 1;
    before = it.joint.Total();
  }
  EXPECT_TRUE(report.energy_fell);
}

// A few frames of the small simulated plume through the balanced preset with its x-step made a
// descent step: report.yaml holds the joint energy per round, its total falls at every
// half-step, and the final entry's volume and flow terms are those of the written density and
// velocity files. As the preset ships (relaxation 1.0, warp_blend 0.2) the x-step raises the
// energy (docs/reconstruction.md, "The joint energy"): measured on this scene, 14.581 -> 14.648
// in round 1 (PSART-TV's ordered-subsets fixed point at relaxation 1 is not the energy's
// minimiser: data + TV 13.41 against split Bregman's 13.31; the warped start is a jump, not a
// descent). At relaxation 0.25 without the warped start it fell in all 4 rounds.
TEST(JointEnergy, ReportYamlMatchesTheWrittenVolumesAndVelocities) {
  const tomofluid::testing::TempDir dir("tomofluid-joint-energy");
  Synthesize(testing::SmallPlumeOptions(4), dir / "synth");
  ReconInputs in = testing::RunInputs(
      dir / "synth/rig.yaml", dir / "synth/recording",
      ReconConfig::Load(std::string(TOMOFLUID_SOURCE_DIR) + "/configs/recon/balanced.yaml"));
  in.config.velocity = true;
  in.config.temporal.min_relative_change = 0.0;
  in.config.temporal.outer_iterations = 3;
  in.config.temporal.outer_iterations_auto = false;  // the preset's choice, here a fixed count
  // The sweeps too, at 10: with balanced's choice (2 a round since 2 is its reference) a later
  // round's u-step raised the energy by 5e-5 of it (14.7015 -> 14.7023): the flow's TV-L1 solve
  // lowers its own objective, not eq. 11's u-terms, and after a short x-step there is little for
  // it to gain.
  in.config.temporal.sweeps_auto = false;
  in.config.temporal.sweeps = 10;
  in.config.solver.relaxation = 0.25;  // the x-step's (the per-frame solve is split Bregman)
  in.config.temporal.warp_blend = 0.0;
  const ReconSummary summary = Reconstruct(in, dir / "out");
  ASSERT_EQ(summary.temporal.outer.size(), std::size_t(in.config.temporal.outer_iterations));

  const YAML::Node t = YAML::LoadFile(dir / "out/report.yaml")["temporal"];
  ASSERT_TRUE(t["joint_energy_initial"]) << "no joint energy in report.yaml";
  double before = t["joint_energy_initial"]["total"].as<double>();
  ASSERT_TRUE(std::isfinite(before));
  for (const YAML::Node& round : t["outer_iterations"]) {
    const double after_flow = round["joint_energy_after_flow"].as<double>();
    const double after_x = round["joint_energy"]["total"].as<double>();
    ASSERT_TRUE(std::isfinite(after_x));
    EXPECT_LE(after_flow, before);  // round 1's u-step is the initial entry's: equal
    EXPECT_LT(after_x, after_flow);
    before = after_x;
  }
  EXPECT_TRUE(t["joint_energy_fell"].as<bool>());

  // The final entry from the written files: alpha_t TV(x_t), delta_t |W(x_t+1, u_t) - x_t|_1 and
  // gamma_t TV(u_t) with the weights the report states, u_t the written m/s as voxels per frame.
  const YAML::Node w = t["joint_energy_weights"];
  const capture::RecordingReader recording(in.recording_dir);
  const std::vector<capture::FrameRecord>& records = recording.frames(0);
  const double voxel_m = summary.grid.voxel_size_m;
  std::vector<Volume> x;
  for (const capture::FrameRecord& r : records)
    x.push_back(ReadNpy(dir / ("out/density/" + fmt::format("frame_{:06d}.npy", r.frame_index)), summary.grid));
  ASSERT_EQ(x.size(), 4u);
  JointEnergy written;
  for (std::size_t k = 0; k < x.size(); ++k) {
    written.tv += w["alpha"][k].as<double>() * IsotropicTv(x[k].grid, x[k].data);
    if (k + 1 == x.size()) break;
    VectorVolume u = ReadNpyVector(
        dir / ("out/velocity/" + fmt::format("frame_{:06d}.npy", records[k].frame_index)), summary.grid);
    const double dt_s = 1e-9 * double(records[k + 1].timestamp_ns - records[k].timestamp_ns);
    for (float& c : u.data) c = float(c * dt_s / voxel_m);
    written.consistency += w["delta"][k].as<double>() * L1(WarpByFlow(x[k + 1], u), x[k]);
    written.flow_tv += w["gamma"][k].as<double>() * FlowTv(u);
  }
  const YAML::Node final_entry = t["joint_energy_final"];
  ExpectNear(final_entry["tv"].as<double>(), written.tv, kWrittenTermRelative, "tv");
  ExpectNear(final_entry["consistency"].as<double>(), written.consistency, kWrittenTermRelative,
             "consistency");
  ExpectNear(final_entry["flow_tv"].as<double>(), written.flow_tv, kWrittenTermRelative, "flow_tv");
}

}  // namespace
}  // namespace tomofluid::recon
