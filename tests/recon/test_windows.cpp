// The 4-D solve in windows (temporal.window_frames): bounded memory for long recordings, and
// with the default halo the same volumes and velocities as the whole-sequence solve.
#include <gtest/gtest.h>

#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "test_helpers.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/recon/config.hpp"
#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/recon/volume_io.hpp"
#include "tomofluid/recon/volume_sequence.hpp"
#include "tomofluid/synth/synth.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;  // the ground truth: phantoms, rigs, simulator
namespace {

constexpr int kFrames = 7;

// A small simulated plume (32x48x32, three orthographic views), made once for the whole file.
class Windows : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new tomofluid::testing::TempDir("tomofluid-windows");
    SynthOptions synth;
    synth.sim = SmokeSimOptions::Small();
    synth.frames = kFrames;
    synth.skip_frames = 12;
    Synthesize(synth, *dir_ / "synth");
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }

  // The balanced preset, lightened so the test is quick, with every round run (an early stop
  // on min_relative_change is decided per window, so only full rounds compare exactly), the
  // velocity on, and `overrides`.
  static ReconInputs Inputs(std::vector<std::string> overrides) {
    overrides.insert(overrides.begin(),
                     {"solver.iterations=6", "temporal.sweeps=3", "temporal.min_relative_change=0",
                      "velocity.enabled=true", "velocity.levels=2", "velocity.iterations=6"});
    ReconInputs in;
    in.rig_path = *dir_ / "synth/rig.yaml";
    in.rig = calib::LoadRig(in.rig_path);
    in.recording_dir = *dir_ / "synth/recording";
    in.config_path = std::string(TOMOFLUID_SOURCE_DIR) + "/configs/recon/balanced.yaml";
    in.config = ReconConfig::Load(in.config_path, overrides);
    in.config.output = {true, false, false};
    return in;
  }
  static ReconSummary Run(const std::string& name, std::vector<std::string> overrides) {
    return Reconstruct(Inputs(std::move(overrides)), *dir_ / name);
  }
  // A run that dies after its `frames`-th frame's own solve (a progress callback that throws,
  // as a crash would stop it: after some units of work are recorded, inside another), then is
  // resumed.
  static void CrashThenResume(const std::string& name, const std::vector<std::string>& overrides,
                              int frames) {
    ReconProgress crash;
    crash.on_frame = [frames](int done, int) {
      if (done == frames) throw std::runtime_error("simulated crash");
    };
    EXPECT_THROW(Reconstruct(Inputs(overrides), *dir_ / name, crash), std::runtime_error);
    // Something was recorded before the crash, so the resume starts part-way.
    EXPECT_TRUE(std::filesystem::exists(*dir_ / (name + "/progress/unit_000000.yaml")));
    ReconInputs again = Inputs(overrides);
    again.resume = true;
    Reconstruct(again, *dir_ / name);
  }
  static void ExpectSameOutput(const std::string& a, const std::string& b, bool velocity) {
    for (int f = 0; f < kFrames; ++f) {
      EXPECT_EQ(Density(a, f).data, Density(b, f).data) << b << ": density of frame " << f;
      if (velocity) {
        EXPECT_EQ(Velocity(a, f).data, Velocity(b, f).data) << b << ": velocity of frame " << f;
      }
    }
  }
  static Volume Density(const std::string& name, int frame) {
    return ReadNpy(VolumeSequence::DensityPath(*dir_ / name, frame));
  }
  static VectorVolume Velocity(const std::string& name, int frame) {
    return ReadNpyVector(VolumeSequence::VelocityPath(*dir_ / name, frame));
  }

  static tomofluid::testing::TempDir* dir_;
};
tomofluid::testing::TempDir* Windows::dir_ = nullptr;

// In Jacobi order a frame's round-k iterate depends on frames at most k away, so a halo of
// outer_iterations + 1 frames (the default) reproduces the whole-sequence solve exactly: the
// same arithmetic on the same numbers, so the comparison is bitwise. A halo of one frame cuts
// the coupling, and then the seams differ (which shows the windows are real).
TEST_F(Windows, DefaultHaloGivesTheWholeSequenceBitwise) {
  const ReconSummary whole = Run("whole", {});
  const ReconSummary windowed = Run("windowed", {"temporal.window_frames=2"});
  const ReconSummary thin = Run("thin", {"temporal.window_frames=2", "temporal.halo_frames=1"});
  EXPECT_TRUE(whole.windows.empty());
  EXPECT_EQ(whole.temporal.outer.size(), 2u);  // balanced: two rounds
  ASSERT_EQ(windowed.windows.size(), 4u);      // 7 frames: 2 + 2 + 2 + 1
  EXPECT_EQ(windowed.window_frames, 2);
  EXPECT_EQ(windowed.windows[1].first_frame, 2);
  EXPECT_EQ(windowed.windows[1].last_frame, 3);
  EXPECT_EQ(windowed.windows[1].solved_first, 0);  // halo 3, clipped at the start
  EXPECT_EQ(windowed.windows[1].solved_last, 6);
  EXPECT_TRUE(windowed.temporal.outer.empty());
  bool thin_differs = false;
  for (int f = 0; f < kFrames; ++f) {
    const Volume w = Density("whole", f);
    EXPECT_EQ(Density("windowed", f).data, w.data) << "density of frame " << f;
    EXPECT_EQ(Velocity("windowed", f).data, Velocity("whole", f).data) << "velocity of frame " << f;
    thin_differs = thin_differs || Density("thin", f).data != w.data;
  }
  EXPECT_TRUE(thin_differs);
  // report.yaml lists the windows with their rounds.
  const YAML::Node report = YAML::LoadFile(*dir_ / "windowed/report.yaml");
  ASSERT_TRUE(report["temporal"]["windows"].IsSequence());
  EXPECT_EQ(report["temporal"]["windows"].size(), 4u);
  EXPECT_EQ(report["temporal"]["windows"][3]["frames"][0].as<int>(), 6);
  EXPECT_EQ(report["temporal"]["windows"][3]["outer_iterations"].size(), 2u);
}

// The frame average after the rounds reaches one frame further: the default halo counts it, so
// the windows still give the whole sequence bitwise, volumes and velocities; and with no round
// at all the average alone runs in windows too.
TEST_F(Windows, FrameAverageKeepsTheWholeSequenceBitwise) {
  for (const std::string rounds : {"2", "0"}) {
    SCOPED_TRACE(rounds);
    const std::vector<std::string> set = {"temporal.outer_iterations=" + rounds,
                                          "temporal.frame_average=0.5"};
    std::vector<std::string> windowed = set;
    windowed.push_back("temporal.window_frames=2");
    const ReconSummary whole = Run("average-whole-" + rounds, set);
    const ReconSummary w = Run("average-windowed-" + rounds, windowed);
    EXPECT_EQ(whole.temporal.frame_average, 0.5);
    EXPECT_EQ(whole.temporal.outer.size(), std::size_t(std::stoi(rounds)));
    ASSERT_EQ(w.windows.size(), 4u);
    EXPECT_EQ(w.windows[0].solved_last, std::stoi(rounds) + 3);  // halo: rounds + 2
    ExpectSameOutput("average-whole-" + rounds, "average-windowed-" + rounds, true);
  }
}

// With window_frames 0 the memory budget chooses the window: the most frames whose estimate
// fits. A budget between the estimates of windows of 3 and 4 frames (a halo of one frame) gives
// 3.
TEST_F(Windows, TheMemoryBudgetChoosesTheWindow) {
  ReconConfig config = ReconConfig::Load(
      std::string(TOMOFLUID_SOURCE_DIR) + "/configs/recon/balanced.yaml",
      {"velocity.enabled=true", "temporal.halo_frames=1"});
  const calib::Rig rig = calib::LoadRig(*dir_ / "synth/rig.yaml");
  const Grid grid = Grid::FromBox(*rig.volume);
  auto estimate_mb = [&](int window) {
    config.temporal.window_frames = window;
    return EstimateReconMemory(grid, rig.cameras, config, kFrames).total() / 1e6;
  };
  const double three = estimate_mb(3), four = estimate_mb(4), all = estimate_mb(0);
  ASSERT_LT(three, four);
  ASSERT_LT(four, all);
  const double budget_mb = (three + four) / 2.0;
  const ReconSummary s =
      Run("budget", {"temporal.halo_frames=1", "memory_budget_mb=" + std::to_string(budget_mb)});
  ASSERT_EQ(s.frames.size(), std::size_t(kFrames));
  EXPECT_EQ(s.window_frames, 3);
  EXPECT_EQ(s.windows.size(), 3u);  // 3 + 3 + 1
  EXPECT_LE(s.memory_estimate_mb, budget_mb);
  for (int f = 0; f < kFrames; ++f)
    EXPECT_TRUE(std::filesystem::exists(VolumeSequence::DensityPath(*dir_ / "budget", f)));
}

// A run that dies part-way and is resumed writes what an uninterrupted run writes, bit for bit:
// recorded windows are not redone, the next one starts from the kept solves of the frames it
// shares. The same for frame-by-frame runs (no 4-D solve) with warm start and velocity, which
// go on from the last recorded frame's solve.
TEST_F(Windows, AResumedRunEqualsAnUninterruptedOne) {
  const std::vector<std::string> windowed = {"temporal.window_frames=2"};
  Run("windowed-whole", windowed);
  // Window 0 (frames 0-1, halo to frame 4) is recorded; the crash comes in window 1's solves.
  CrashThenResume("windowed-resumed", windowed, 6);
  ExpectSameOutput("windowed-whole", "windowed-resumed", true);
  const YAML::Node report = YAML::LoadFile(*dir_ / "windowed-resumed/report.yaml");
  EXPECT_EQ(report["frames"].size(), std::size_t(kFrames));
  EXPECT_EQ(report["temporal"]["windows"].size(), 4u);

  // Frame by frame in one unit, and in units of two frames: unit 0 (frames 0-1, and frame 2
  // for the pair) is recorded; the crash comes as unit 1 writes. Warm start: the resumed chain
  // goes on from frame 1's own solve.
  const std::vector<std::string> frame_by_frame = {"temporal.enabled=false", "solver.warm_start=true"};
  Run("frames-whole", frame_by_frame);
  std::vector<std::string> in_units = frame_by_frame;
  in_units.push_back("sequence.unit_frames=2");
  CrashThenResume("frames-resumed", in_units, 4);
  ExpectSameOutput("frames-whole", "frames-resumed", true);
}

// An output folder with an earlier run is refused, naming it, unless the run is resumed or
// overwritten; a resume with another config is refused, naming the plan it differs from.
TEST_F(Windows, AnEarlierRunIsRefusedResumedOrOverwritten) {
  const std::vector<std::string> quick = {"temporal.enabled=false", "velocity.enabled=false"};
  Run("again", quick);
  const std::string out = *dir_ / "again";
  try {
    Run("again", quick);
    FAIL() << "expected the second run to be refused";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()).rfind(out + ": holds an earlier reconstruction", 0), 0u)
        << e.what();
  }
  ReconInputs other = Inputs({"temporal.enabled=false", "velocity.enabled=false",
                              "solver.iterations=7"});
  other.resume = true;
  try {
    Reconstruct(other, out);
    FAIL() << "expected a resume with another config to be refused";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()).rfind(out + "/progress/run.yaml: the run there had another", 0),
              0u) << e.what();
  }
  other.resume = false;
  other.overwrite = true;
  const ReconSummary s = Reconstruct(other, out);
  EXPECT_EQ(s.frames.size(), std::size_t(kFrames));
  EXPECT_EQ(YAML::LoadFile(out + "/report.yaml")["config"]["solver"]["iterations"].as<int>(), 7);
}

TEST(WindowsConfig, AHaloOfNoFrameIsRefusedNamingTheKey) {
  try {
    ReconConfig::FromYamlText("temporal: {halo_frames: 0}\n", "w.yaml");
    FAIL() << "expected an error";
  } catch (const std::exception& e) {
    EXPECT_EQ(std::string(e.what()),
              "w.yaml: temporal.halo_frames: found 0 (expected 1..1000, or -1 (outer_iterations + 1))");
  }
  try {
    ReconConfig::FromYamlText("temporal: {window_frames: -2}\n", "w.yaml");
    FAIL() << "expected an error";
  } catch (const std::exception& e) {
    EXPECT_EQ(std::string(e.what()),
              "w.yaml: temporal.window_frames: found -2 (expected >= 1, or 0 (the memory budget "
              "chooses))");
  }
}

}  // namespace
}  // namespace tomofluid::recon
