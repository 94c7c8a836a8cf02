// The CLI end to end: synth -> recon -> eval on a small plume, and bad input giving one-line
// errors that name the file and a non-zero exit.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <yaml-cpp/yaml.h>

#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "volume_checks.hpp"
#include "tomofluid/recon/metrics.hpp"
#include "tomofluid/recon/volume_io.hpp"
#include "tomofluid/recon/volume_sequence.hpp"

namespace tomofluid {
namespace {

using testing::ExpectOneLineError;
using testing::RunCommand;
using testing::TempDir;

const std::string kCli = TOMOFLUID_CLI;

// One synthetic data set shared by the tests of this file (the simulation takes seconds).
class CliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    data_ = new TempDir("cli");
    const auto r = RunCommand(kCli + " -q synth --small --frames 3 --skip 12 --out " + data_->path() + "/synth");
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  static void TearDownTestSuite() {
    delete data_;
    data_ = nullptr;
  }
  static std::string Synth() { return data_->path() + "/synth"; }
  // A private copy of the synthetic data set, to damage.
  static std::string CopyOfSynth(const TempDir& dir) {
    std::filesystem::copy(Synth(), dir.path() + "/synth", std::filesystem::copy_options::recursive);
    return dir.path() + "/synth";
  }
  static TempDir* data_;
};
TempDir* CliTest::data_ = nullptr;


TEST_F(CliTest, EveryCommandHasHelp) {
  for (const char* sub : {"synth", "recon", "eval", "render", "demo"}) {
    const auto r = RunCommand(kCli + " " + sub + " --help");
    EXPECT_EQ(r.exit_code, 0) << sub;
    EXPECT_NE(r.output.find("Usage"), std::string::npos) << r.output;
  }
}

TEST_F(CliTest, SynthReconEvalPipeline) {
  TempDir out("cli-recon");
  const std::string recon = out.path() + "/recon";
  auto r = RunCommand(kCli + " -q recon --rig " + Synth() + "/rig.yaml --recording " + Synth() +
                      "/recording --config " + TOMOFLUID_SOURCE_DIR "/configs/recon/fast.yaml --out " + recon);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* f : {"report.yaml", "volumes.yaml", "density/frame_000000.npy",
                        "density/frame_000000.vdb", "png/frame_000000_slices.png",
                        "png/frame_000002_views.png"})
    EXPECT_TRUE(std::filesystem::exists(recon + "/" + f)) << f;
  r = RunCommand(kCli + " eval --truth " + Synth() + "/truth --recon " + recon + " --name fast");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("Avg. Proj."), std::string::npos) << r.output;
  EXPECT_TRUE(std::filesystem::exists(recon + "/eval.csv"));
  r = RunCommand(kCli + " -q render --volumes " + recon + " --frame 1 --angles 0,30 --out " + out.path() + "/render");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(std::filesystem::exists(out.path() + "/render/frame_000001_angle_030.0.png"));
}

// Velocity from the reconstructed volumes: written per frame (npy, the vdb's velocity grid,
// arrows), and closer to the simulator's than no motion at all inside the plume.
TEST_F(CliTest, ReconWithVelocity) {
  TempDir out("cli-velocity");
  const std::string recon = out.path() + "/recon", config = out.path() + "/velocity.yaml";
  std::ofstream(config) << "solver: {iterations: 20}\nvelocity: {enabled: true, zeta: 1.0}\n";
  auto r = RunCommand(kCli + " -q recon --rig " + Synth() + "/rig.yaml --recording " + Synth() +
                      "/recording --config " + config + " --out " + recon);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* f : {"velocity/frame_000000.npy", "velocity/frame_000002.npy",
                        "png/frame_000001_velocity.png"})
    EXPECT_TRUE(std::filesystem::exists(recon + "/" + f)) << f;
  const recon::VolumeSequence truth = recon::VolumeSequence::Load(Synth() + "/truth");
  const recon::VolumeSequence est = recon::VolumeSequence::Load(recon);
  ASSERT_TRUE(est.has_velocity);
  const recon::Volume density = truth.ReadDensity(Synth() + "/truth", 0);
  std::vector<uint8_t> plume(density.data.size());
  for (std::size_t i = 0; i < plume.size(); ++i) plume[i] = density.data[i] > 0.1f * density.Max();
  const recon::VectorVolume v_true = truth.ReadVelocity(Synth() + "/truth", 0);
  const recon::VectorVolume v_est = est.ReadVelocity(recon, 0);
  const double epe = recon::EndpointError(v_est, v_true, &plume);
  const double still = recon::EndpointError(recon::VectorVolume(v_true.grid), v_true, &plume);
  RecordProperty("epe_m_per_s", std::to_string(epe));
  RecordProperty("zero_motion_epe_m_per_s", std::to_string(still));
  EXPECT_LT(epe, 0.85 * still);  // measured 0.072 against 0.093 m/s (0.77x)
  // The preset's still_below (0.1): no velocity where both frames are nearly empty, the flow
  // left as it is where there is fluid.
  const recon::Volume d0 = est.ReadDensity(recon, 0), d1 = est.ReadDensity(recon, 1);
  const float peak = std::max(d0.Max(), d1.Max());
  std::size_t still_voxels = 0, moving_voxels = 0;
  for (std::size_t i = 0; i < d0.data.size(); ++i) {
    const float m = std::max(d0.data[i], d1.data[i]);
    const bool moves = v_est.data[3 * i] != 0.0f || v_est.data[3 * i + 1] != 0.0f || v_est.data[3 * i + 2] != 0.0f;
    if (m < 0.09f * peak) {
      ++still_voxels;
      ASSERT_FALSE(moves) << "voxel " << i;
    } else if (m > 0.11f * peak) {
      moving_voxels += moves;
    }
  }
  EXPECT_GT(still_voxels, d0.data.size() / 2);
  EXPECT_GT(moving_voxels, 0u);
  const recon::VectorVolume from_vdb = recon::ReadVdbVelocity(recon + "/density/frame_000000.vdb", v_est.grid);
  double max_diff = 0.0;
  for (std::size_t i = 0; i < v_est.data.size(); ++i)
    max_diff = std::max(max_diff, double(std::abs(from_vdb.data[i] - v_est.data[i])));
  EXPECT_LE(max_diff, 1e-6);
  // The 4-D solve (on by default) logs its terms per round; the last round's total variation is
  // that of the volumes it wrote. Recomputed here from the .npy files by its definition (the
  // sum over voxels of the length of the forward-difference gradient, 0 past the last voxel of
  // an axis), not by the library's function: a report of other volumes (the round's start, the
  // per-frame solve's) or a writer of other volumes fails it. (Reporting the round's start
  // volumes, tried: off by 3e-4 relative, 300 times the tolerance.)
  const YAML::Node rounds = YAML::LoadFile(recon + "/report.yaml")["temporal"]["outer_iterations"];
  ASSERT_TRUE(rounds.IsSequence() && rounds.size() > 0);
  for (const YAML::Node& round : rounds) {
    EXPECT_GT(round["energy_data"].as<double>(), 0.0);
    EXPECT_GT(round["energy_tv"].as<double>(), 0.0);
    EXPECT_GT(round["energy_anchors"].as<double>(), 0.0);  // the density consistency of the preset
  }
  double written_tv = 0.0;
  ASSERT_EQ(est.frames.size(), 3u);
  for (const int64_t frame : est.frames) {
    const recon::Volume d = est.ReadDensity(recon, frame);
    written_tv += testing::IsotropicTv(d.grid, d.data);
  }
  // The library takes the differences in float (each rounded by at most 6e-8 relative) and sums
  // in another order (OpenMP reduction); the report keeps a double's 17 digits.
  constexpr double kFloatDifferenceTolerance = 1e-6;
  const double reported_tv = rounds[rounds.size() - 1]["total_variation"].as<double>();
  EXPECT_NEAR(reported_tv, written_tv, kFloatDifferenceTolerance * written_tv);
}

// A reconstruction on a coarser grid (--set volume...) is evaluated against the truth after
// resampling onto its grid; a reconstruction over another box is refused by eval.
TEST_F(CliTest, EvalResamplesACoarserReconstruction) {
  TempDir out("cli-coarse");
  auto recon = [&](const std::string& dir, const std::string& box) {
    return RunCommand(kCli + " -q recon --rig " + Synth() + "/rig.yaml --recording " + Synth() +
                      "/recording --config " TOMOFLUID_SOURCE_DIR "/configs/recon/fast.yaml" +
                      " --frames 1 --set volume.voxel_size_m=0.00625 " + box + " --out " + dir);
  };
  const std::string coarse = out.path() + "/coarse", shifted = out.path() + "/shifted";
  auto r = recon(coarse,
                 "--set volume.min_m=[-0.05,-0.075,-0.05] --set volume.max_m=[0.05,0.075,0.05]");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = RunCommand(kCli + " eval --truth " + Synth() + "/truth --recon " + coarse + " --name coarse");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("resampled onto the truth's grid"), std::string::npos) << r.output;
  std::ifstream eval_yaml(coarse + "/eval.yaml");
  std::stringstream text;
  text << eval_yaml.rdbuf();
  EXPECT_NE(text.str().find("resampled_onto_truth_grid: true"), std::string::npos) << text.str();
  r = recon(shifted,
            "--set volume.min_m=[-0.03,-0.075,-0.05] --set volume.max_m=[0.07,0.075,0.05]");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ExpectOneLineError(RunCommand(kCli + " eval --truth " + Synth() + "/truth --recon " + shifted),
                     "covers another box");
}

// Novel views on a perspective rig: made between virtual orthographic views (the log says so)
// and used in the solve (report.yaml counts them per frame).
TEST_F(CliTest, NovelViewsOnAPerspectiveRig) {
  TempDir out("cli-perspective");
  const std::string synth = out.path() + "/synth", recon = out.path() + "/recon";
  auto r = RunCommand(kCli + " -q synth --small --rig perspective --frames 1 --skip 12 --out " +
                      synth);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = RunCommand(kCli + " recon --rig " + synth + "/rig.yaml --recording " + synth +
                 "/recording --config " TOMOFLUID_SOURCE_DIR "/configs/recon/fast.yaml" +
                 " --set novel_views.enabled=true --set novel_views.count=8 --out " + recon);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("novel views from virtual orthographic views"), std::string::npos)
      << r.output;
  std::ifstream report(recon + "/report.yaml");
  std::stringstream text;
  text << report.rdbuf();
  EXPECT_NE(text.str().find("novel_views: 5"), std::string::npos) << text.str();
}

// A perspective rig with several pixels per voxel: recon bins the pixels by itself (the block
// size in report.yaml), with novel views through the binned cameras, and the volume it gets is
// as good as one ray per pixel gives. The bound: measured -0.08 dB Avg. Vol. PSNR with blocks of
// 4-5 pixels on the 1024² rig of docs/BENCHMARKS.md (fast preset); this small plume's 3 views
// are noisier, so 0.5 dB.
constexpr double kBinningPsnrLossDb = 0.5;

TEST_F(CliTest, FineCamerasAreBinned) {
  TempDir out("cli-binning");
  const std::string synth = out.path() + "/synth";
  auto r = RunCommand(kCli + " -q synth --small --rig perspective --imagersize 160,224 --frames 1 "
                      "--skip 12 --out " + synth);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  double psnr[2] = {0.0, 0.0};
  for (int run = 0; run < 2; ++run) {
    const std::string recon = out.path() + (run == 0 ? "/auto" : "/unbinned");
    r = RunCommand(kCli + " recon --rig " + synth + "/rig.yaml --recording " + synth +
                   "/recording --config " TOMOFLUID_SOURCE_DIR "/configs/recon/fast.yaml" +
                   " --set output.vdb=false --set novel_views.enabled=true" +
                   (run == 0 ? "" : " --set projector.pixel_binning=1") + " --out " + recon);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const YAML::Node binning = YAML::LoadFile(recon + "/report.yaml")["pixel_binning"];
    ASSERT_EQ(binning.size(), 3u);
    for (const YAML::Node& b : binning) {
      if (run == 0) EXPECT_GE(b.as<int>(), 2);
      else EXPECT_EQ(b.as<int>(), 1);
    }
    r = RunCommand(kCli + " -q eval --truth " + synth + "/truth --recon " + recon);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    psnr[run] = YAML::LoadFile(recon + "/eval.yaml")["average"]["avg_vol"]["psnr_db"].as<double>();
  }
  EXPECT_GT(psnr[0], psnr[1] - kBinningPsnrLossDb) << "binned " << psnr[0] << " dB, unbinned "
                                                    << psnr[1] << " dB";
}

// A reconstruction that cannot fit is refused before any work, with the estimate.
TEST_F(CliTest, OverMemoryBudgetFailsUpFront) {
  TempDir out("cli-memory");
  const std::string config = out.path() + "/budget.yaml";
  std::ofstream(config) << "memory_budget_mb: 0.5\n";
  const auto r = RunCommand(kCli + " recon --rig " + Synth() + "/rig.yaml --recording " + Synth() +
                            "/recording --config " + config + " --out " + out.path() + "/recon");
  ExpectOneLineError(r, "budget.yaml");
  EXPECT_NE(r.output.find("needs an estimated"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(out.path() + "/recon/density"));
}

TEST_F(CliTest, MalformedRigYaml) {
  TempDir dir("cli-bad");
  const std::string rig = dir.path() + "/rig.yaml";
  std::ofstream(rig) << "cameras:\n  - name: cam0\n    imagersize: [10, 20\n";
  ExpectOneLineError(RunCommand(kCli + " recon --rig " + rig + " --recording " + Synth() + "/recording"),
                     "rig.yaml");
}

TEST_F(CliTest, MalformedAndInvalidConfig) {
  TempDir dir("cli-bad");
  const std::string cfg = dir.path() + "/cfg.yaml";
  std::ofstream(cfg) << "solver: {iterations: 10, relaxation: 3.5}\n";
  const std::string base = kCli + " recon --rig " + Synth() + "/rig.yaml --recording " + Synth() +
                           "/recording --out " + dir.path() + "/out --config " + cfg;
  ExpectOneLineError(RunCommand(base), "relaxation");
  std::ofstream(cfg) << "solver: {iterations: 10, relaxatoin: 0.5}\n";
  ExpectOneLineError(RunCommand(base), "solver.relaxatoin");
  std::ofstream(cfg) << "solver: [iterations\n";
  ExpectOneLineError(RunCommand(base), "cfg.yaml");
}

TEST_F(CliTest, MissingFrame) {
  TempDir dir("cli-bad");
  const std::string synth = CopyOfSynth(dir);
  std::filesystem::remove(synth + "/recording/cam1/frame_000001.tiff");
  ExpectOneLineError(RunCommand(kCli + " recon --rig " + synth + "/rig.yaml --recording " + synth +
                                "/recording --out " + dir.path() + "/out"),
                     "frame_000001.tiff");
}

TEST_F(CliTest, NanPixel) {
  TempDir dir("cli-bad");
  const std::string synth = CopyOfSynth(dir);
  const std::string frame = synth + "/recording/cam2/frame_000002.tiff";
  cv::Mat image = cv::imread(frame, cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(image.empty());
  image.at<float>(7, 5) = std::numeric_limits<float>::quiet_NaN();
  ASSERT_TRUE(cv::imwrite(frame, image));
  ExpectOneLineError(RunCommand(kCli + " recon --rig " + synth + "/rig.yaml --recording " + synth +
                                "/recording --out " + dir.path() + "/out"),
                     "frame_000002.tiff");
}

TEST_F(CliTest, MismatchedImageSize) {
  TempDir dir("cli-bad");
  const std::string synth = CopyOfSynth(dir);
  // Make the rig's cam0 one pixel wider than its recorded images.
  std::ifstream in(synth + "/rig.yaml");
  std::stringstream text;
  text << in.rdbuf();
  std::string rig = text.str();
  const std::size_t at = rig.find("imagersize:");
  ASSERT_NE(at, std::string::npos);
  const std::size_t open = rig.find('[', at), comma = rig.find(',', at);
  const int width = std::stoi(rig.substr(open + 1, comma - open - 1));
  rig.replace(open + 1, comma - open - 1, std::to_string(width + 1));
  std::ofstream(synth + "/rig.yaml") << rig;
  ExpectOneLineError(RunCommand(kCli + " recon --rig " + synth + "/rig.yaml --recording " + synth +
                                "/recording --out " + dir.path() + "/out"),
                     "cam0");
}

TEST_F(CliTest, MissingRecording) {
  TempDir dir("cli-bad");
  ExpectOneLineError(RunCommand(kCli + " recon --rig " + Synth() + "/rig.yaml --recording " +
                                dir.path() + "/nothing --out " + dir.path() + "/out"),
                     "nothing");
}

// The pictures of a run: recon's convergence plot, and eval's truth-beside-reconstruction
// comparisons (one per frame, into --out) and PSNR plot, all readable PNGs of a legible size.
TEST_F(CliTest, ReconAndEvalWritePictures) {
  TempDir out("cli-pictures");
  const std::string recon = out.path() + "/recon", eval = out.path() + "/eval";
  auto r = RunCommand(kCli + " -q recon --rig " + Synth() + "/rig.yaml --recording " + Synth() +
                      "/recording --config " + TOMOFLUID_SOURCE_DIR "/configs/recon/fast.yaml --out " + recon);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::filesystem::create_directories(eval);
  r = RunCommand(kCli + " -q eval --truth " + Synth() + "/truth --recon " + recon + " --angles 18 --table-angles 0,10 --out " + eval);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string pictures[] = {recon + "/png/convergence.png", recon + "/png/frame_000001_slices.png",
                                  eval + "/eval-png/frame_000000_compare.png",
                                  eval + "/eval-png/frame_000002_compare.png", eval + "/eval-psnr.png"};
  for (const std::string& path : pictures) {
    const cv::Mat image = cv::imread(path);
    ASSERT_FALSE(image.empty()) << path;
    EXPECT_GE(image.rows, 300) << path;
  }
  // The comparison has three rows of panels at least 300 pixels high each.
  EXPECT_GE(cv::imread(eval + "/eval-png/frame_000000_compare.png").rows, 3 * 300);
  EXPECT_FALSE(std::filesystem::exists(eval + "/eval-png/frame_000003_compare.png"));
}

}  // namespace
}  // namespace tomofluid
