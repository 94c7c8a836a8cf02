// The 4-D solve (temporal.hpp): anchor terms of PSART-TV, the alternating x/u loop and
// warp-and-project, and TomoFluid against SART + hull on a small simulated plume.
#include <cmath>

#include <gtest/gtest.h>

#include "recon_scenes.hpp"
#include "test_helpers.hpp"
#include "tomofluid/synth/eval.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/synth/synth.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"
#include "tomofluid/recon/temporal.hpp"
#include "tomofluid/recon/visual_hull.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;  // the ground truth: phantoms, rigs, simulator
namespace {

using testing::RenderFine;
using testing::VolumePsnr;

bool AllFinite(const Volume& v) {
  for (float f : v.data)
    if (!std::isfinite(f)) return false;
  return true;
}

// A cloud of blobs that turns about the vertical axis by `step_deg` per frame: each frame
// shows the rig the cloud from new angles, the case where temporal coupling adds information.
struct TurningCloud {
  Grid grid = Grid::Centred(24, 20, 24, 0.002);
  std::vector<calib::CameraModel> cameras = OrthographicRing(grid, {0, 45, 90}, 1.0, true);
  std::vector<Volume> truth;
  std::vector<FrameData> frames;
  TurningCloud(int count, double step_deg) {
    const std::vector<Blob> blobs = RandomBlobs(grid, 5, 11);
    for (int t = 0; t < count; ++t) {
      const double a = step_deg * t * M_PI / 180.0;
      std::vector<Blob> turned = blobs;
      for (Blob& b : turned) {
        const Eigen::Vector3d c = b.centre_m;
        b.centre_m = Eigen::Vector3d(std::cos(a) * c.x() + std::sin(a) * c.z(), c.y(),
                                     -std::sin(a) * c.x() + std::cos(a) * c.z());
      }
      truth.push_back(BlobPhantom(grid, turned));
      FrameData f;
      f.images = RenderFine(grid, cameras, truth.back());
      std::vector<cv::Mat> silhouettes;
      for (const cv::Mat& im : f.images) silhouettes.push_back(Silhouette(im, {}));
      f.hull = VisualHull(grid, cameras, silhouettes);
      frames.push_back(std::move(f));
    }
  }
  std::vector<Volume> PerFrameSart(const Projector& projector, const SartOptions& options) const {
    std::vector<Volume> x;
    for (const FrameData& f : frames) x.push_back(SolveSart(projector, f.images, options, &f.hull, nullptr));
    return x;
  }
  double MeanPsnr(const std::vector<Volume>& x) const {
    double s = 0.0;
    for (std::size_t t = 0; t < x.size(); ++t) s += VolumePsnr(x[t], truth[t]);
    return s / double(x.size());
  }
};

TEST(Temporal, ASingleFrameIsLeftAsItIs) {
  const TurningCloud scene(1, 0.0);
  const Projector projector(scene.grid, scene.cameras);
  std::vector<Volume> x = scene.PerFrameSart(projector, {});
  const std::vector<float> before = x[0].data;
  TemporalReport report;
  std::vector<VectorVolume> flows;
  SolveTemporal(projector, scene.frames, {}, TemporalOptions{}, {}, &x, &flows, &report);
  EXPECT_EQ(report.stop_reason, "single_frame");
  EXPECT_EQ(x[0].data, before);
  EXPECT_TRUE(flows.empty());
}

// The frame average: (x_t + w x_t-1 + w x_t+1) / (1 + 2 w) inside, one neighbour at the ends,
// w 0 leaves the volumes as they are; after 0 rounds SolveTemporal applies it and reports it.
TEST(Temporal, FrameAverageWeighsTheNeighbours) {
  const Grid grid = Grid::Centred(4, 4, 4, 0.001);
  std::vector<Volume> x;
  for (float value : {1.0f, 4.0f, 16.0f}) x.push_back(Volume(grid, value));
  EXPECT_EQ(AverageNeighbours(x, 0.0)[1].data, x[1].data);
  const std::vector<Volume> a = AverageNeighbours(x, 0.5);
  EXPECT_FLOAT_EQ(a[0].data[5], (1.0f + 0.5f * 4.0f) / 1.5f);
  EXPECT_FLOAT_EQ(a[1].data[5], (4.0f + 0.5f * 1.0f + 0.5f * 16.0f) / 2.0f);
  EXPECT_FLOAT_EQ(a[2].data[63], (16.0f + 0.5f * 4.0f) / 1.5f);
  std::vector<Volume> other = x;
  other[2] = Volume(Grid::Centred(4, 4, 5, 0.001));
  EXPECT_THROW(AverageNeighbours(other, 0.5), std::invalid_argument);

  const TurningCloud scene(3, 0.0);
  const Projector projector(scene.grid, scene.cameras);
  std::vector<Volume> solved = scene.PerFrameSart(projector, {});
  const std::vector<Volume> expected = AverageNeighbours(solved, 0.25);
  TemporalOptions options;
  options.outer_iterations = 0;
  options.frame_average = 0.25;
  TemporalReport report;
  std::vector<VectorVolume> flows;
  SolveTemporal(projector, scene.frames, {}, options, {}, &solved, &flows, &report);
  EXPECT_EQ(report.stop_reason, "no_rounds");
  EXPECT_TRUE(report.outer.empty());
  EXPECT_EQ(report.frame_average, 0.25);
  EXPECT_FALSE(report.has_final);
  EXPECT_EQ(flows.size(), 2u);
  for (std::size_t t = 0; t < solved.size(); ++t) EXPECT_EQ(solved[t].data, expected[t].data);
  options.frame_average = -1.0;
  EXPECT_NE(options.Check(), "");
}

// An L2 anchor at the true volume pulls the 3-view solution toward it; an L1 anchor with an
// extreme weight (1e6) keeps everything finite and lands on its target inside the hull.
TEST(Temporal, AnchorTermsPullTowardTheirTarget) {
  const TurningCloud scene(1, 0.0);
  const Projector projector(scene.grid, scene.cameras);
  PsartTvOptions options;
  options.tv_weight = 0.0;
  options.iterations = 30;
  options.min_relative_change = 0.0;
  const FrameData& f = scene.frames[0];
  const Volume plain = SolvePsartTv(projector, f.images, options, &f.hull, nullptr);
  const Volume pulled =
      SolvePsartTv(projector, f.images, options, &f.hull, nullptr, nullptr, {}, {{&scene.truth[0], 1.0, false}});
  EXPECT_GT(VolumePsnr(pulled, scene.truth[0]), VolumePsnr(plain, scene.truth[0]) + 3.0);
  const Volume hard =
      SolvePsartTv(projector, f.images, options, &f.hull, nullptr, nullptr, {}, {{&scene.truth[0], 1e6, true}});
  ASSERT_TRUE(AllFinite(hard));
  EXPECT_GT(VolumePsnr(hard, scene.truth[0]), VolumePsnr(plain, scene.truth[0]));
  EXPECT_THROW(SolvePsartTv(projector, f.images, options, &f.hull, nullptr, nullptr, {},
                            {{&scene.truth[0], 0.0, true}}),
               std::invalid_argument);
}

// The 4-D solve of the turning-cloud tests: a small flow (2 levels, 2 warps x 20 iterations)
// and exactly three rounds of `method`.
VolumeFlowOptions SmallFlow() {
  VolumeFlowOptions flow;
  flow.levels = 2;
  flow.warps = 2;
  flow.iterations = 20;
  return flow;
}
TemporalOptions ThreeRounds(const char* method) {
  TemporalOptions options;
  options.enabled = true;
  options.method = *ParseTemporalMethod(method);
  options.outer_iterations = 3;
  options.min_relative_change = 0.0;
  return options;
}

// The turning cloud of 4 frames turning 6 degrees each, and its per-frame SART + hull (40 sweeps).
struct TurningCloudStart {
  TurningCloud scene{4, 6.0};
  Projector projector{scene.grid, scene.cameras};
  SolverOptions sart = [] {
    SolverOptions o;
    o.iterations = 40;
    return o;
  }();
  std::vector<Volume> initial = scene.PerFrameSart(projector, sart.Sart());
};

// On a cloud turning 6 degrees per frame, both temporal methods beat per-frame SART + hull,
// log one energy record per outer iteration, and return one flow per frame pair.
TEST(Temporal, BothMethodsBeatPerFrameSartOnATurningCloud) {
  const TurningCloudStart start;
  const double sart_psnr = start.scene.MeanPsnr(start.initial);
  RecordProperty("sart_psnr_db", std::to_string(sart_psnr));
  for (const char* method : {"warp_and_project", "tomofluid"}) {
    std::vector<Volume> x = start.initial;
    std::vector<VectorVolume> flows;
    TemporalReport report;
    SolveTemporal(start.projector, start.scene.frames, start.sart, ThreeRounds(method), SmallFlow(),
                  &x, &flows, &report);
    ASSERT_EQ(report.outer.size(), 3u) << method;
    EXPECT_EQ(flows.size(), 3u) << method;
    for (const Volume& v : x) ASSERT_TRUE(AllFinite(v)) << method;
    const double psnr = start.scene.MeanPsnr(x);
    RecordProperty(std::string(method) + "_psnr_db", std::to_string(psnr));
    EXPECT_GT(psnr, sart_psnr) << method << ": SART " << sart_psnr;
    for (const OuterIterationReport& it : report.outer) {
      EXPECT_TRUE(std::isfinite(it.consistency) && std::isfinite(it.total_variation)) << method;
      EXPECT_GT(it.flow_tv, 0.0) << method;
    }
  }
}

// Gauss-Seidel order (frame t - 1 as just updated) on the same cloud: better than Jacobi for
// both methods, at the same cost (measured: warp-and-project 31.50 -> 31.59 dB, TomoFluid
// 32.11 -> 32.39 dB; the bar is half the smaller gain).
TEST(Temporal, GaussSeidelOrderBeatsJacobiOnATurningCloud) {
  const TurningCloudStart start;
  for (const char* method : {"warp_and_project", "tomofluid"}) {
    double psnr[2];
    for (int gs = 0; gs < 2; ++gs) {
      TemporalOptions options = ThreeRounds(method);
      options.order = gs ? "gauss_seidel" : "jacobi";
      std::vector<Volume> x = start.initial;
      SolveTemporal(start.projector, start.scene.frames, start.sart, options, SmallFlow(), &x,
                    nullptr, nullptr);
      psnr[gs] = start.scene.MeanPsnr(x);
      RecordProperty(std::string(method) + "_" + options.order + "_psnr_db", std::to_string(psnr[gs]));
    }
    EXPECT_GT(psnr[1], psnr[0] + 0.05) << method;
  }
  TemporalOptions bad;
  bad.order = "red_black";
  EXPECT_FALSE(bad.Check().empty());
}

// Extremes: all-zero images stay all zero through both methods (the flow of empty volumes
// included), and an extreme consistency weight (1e6) keeps every volume finite.
TEST(Temporal, ZeroImagesAndExtremeWeightsStayFinite) {
  TurningCloud scene(3, 6.0);
  const Projector projector(scene.grid, scene.cameras);
  VolumeFlowOptions flow;
  flow.levels = 2;
  flow.iterations = 10;
  TurningCloud empty = scene;
  for (FrameData& f : empty.frames)
    for (cv::Mat& im : f.images) im.setTo(0.0f);
  for (const char* method : {"warp_and_project", "tomofluid"}) {
    TemporalOptions options;
    options.method = *ParseTemporalMethod(method);
    std::vector<Volume> x(3, Volume(scene.grid));
    SolveTemporal(projector, empty.frames, {}, options, flow, &x, nullptr, nullptr);
    for (const Volume& v : x)
      for (float f : v.data) ASSERT_EQ(f, 0.0f) << method;
  }
  TemporalOptions heavy;
  heavy.consistency_weight = 1e6;
  heavy.smoothness_weight = 1e6;
  std::vector<Volume> x = scene.PerFrameSart(projector, {});
  SolveTemporal(projector, scene.frames, {}, heavy, flow, &x, nullptr, nullptr);
  for (const Volume& v : x) EXPECT_TRUE(AllFinite(v));
}

// The bar: on a small simulated plume (8 frames of the 32x48x32 preset, 3 views at
// 0/45/90 deg), the balanced preset (TomoFluid) beats SART + hull (tools/bench/configs/sart.yaml)
// on the volume PSNR and on the projection PSNR at 25 deg, the hardest angle. Measured on this
// scene (2026-12-16 evening, split Bregman's CG operator fixed): +0.36 dB Avg. Vol. (32.49 against
// 32.13) and +0.47 dB at 25 deg (38.26 against 37.79); the bars are about half of the margins
// before the fix (+0.28 / +0.34 dB), kept.
constexpr double kPlumeVolumeMarginDb = 0.14;
constexpr double kPlume25DegMarginDb = 0.15;

TEST(Temporal, TomoFluidBeatsSartAndHullOnASmallPlume) {
  const tomofluid::testing::TempDir dir("tomofluid-temporal-plume");
  Synthesize(testing::SmallPlumeOptions(8), dir / "synth");
  auto run = [&](const std::string& config_path, const std::string& name) {
    ReconInputs in = testing::RunInputs(dir / "synth/rig.yaml", dir / "synth/recording",
                                        ReconConfig::Load(config_path));
    in.config_path = config_path;
    const ReconSummary summary = Reconstruct(in, dir / name);
    EvalOptions eval;
    eval.table_angles_deg = {25.0};
    return std::make_pair(summary, Evaluate(dir / "synth/truth", dir / name, eval, name).row);
  };
  const auto [sart_summary, sart] = run(std::string(TOMOFLUID_SOURCE_DIR) + "/tools/bench/configs/sart.yaml", "sart");
  const auto [tf_summary, tf] = run(std::string(TOMOFLUID_SOURCE_DIR) + "/configs/recon/balanced.yaml", "tomofluid");
  RecordProperty("sart_avg_vol_db", std::to_string(sart.avg_vol.psnr));
  RecordProperty("tomofluid_avg_vol_db", std::to_string(tf.avg_vol.psnr));
  RecordProperty("sart_25deg_db", std::to_string(sart.table[0].psnr));
  RecordProperty("tomofluid_25deg_db", std::to_string(tf.table[0].psnr));
  EXPECT_GT(tf.avg_vol.psnr, sart.avg_vol.psnr + kPlumeVolumeMarginDb);
  EXPECT_GT(tf.table[0].psnr, sart.table[0].psnr + kPlume25DegMarginDb);
  // The 4-D solve ran and logged its rounds; SART alone has no temporal record.
  EXPECT_FALSE(tf_summary.temporal.outer.empty());
  EXPECT_TRUE(sart_summary.temporal.outer.empty());
}

}  // namespace
}  // namespace tomofluid::recon
