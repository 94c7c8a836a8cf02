// Frame-by-frame runs (the fast preset, velocity on) of `tomofluid recon` as real processes:
// per-frame solves run several at once give the bytes of one at a time; a run killed with
// SIGKILL and resumed gives those of an uninterrupted run and redoes only the units without a
// record; `mpirun -np 3` gives those of `-np 1` (skipped without MPI). And `tomofluid eval`,
// which reads one frame at a time, gives the same figures whatever it keeps between its passes.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <utility>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "recon_runs.hpp"
#include "test_helpers.hpp"
#include "tomofluid/capture/file_text.hpp"

namespace {

using tomofluid::testing::kMpirun;
using tomofluid::testing::RunCommand;
namespace recon = tomofluid::recon;
namespace fs = std::filesystem;

const std::string kCli = TOMOFLUID_CLI;
constexpr int kFrames = 10;
// The fast preset with velocity (lightened), in units of three frames: [0, 3), [3, 6) and
// [6, 10) (a last unit of one frame joins the one before), each also solving the frame after it
// for its last pair.
const std::string kSettings =
    " --config " TOMOFLUID_SOURCE_DIR "/configs/recon/fast.yaml --set output.png=false"
    " --set output.vdb=false --set velocity.enabled=true --set velocity.levels=2"
    " --set velocity.iterations=6 --set sequence.unit_frames=3";

class FramesCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new tomofluid::testing::TempDir("tomofluid-frames-cli");
    ASSERT_EQ(RunCommand(kCli + " -q synth --small --frames " + std::to_string(kFrames) +
                         " --skip 12 --out " + (*dir_ / "synth")).exit_code, 0);
    // The reference: one solve at a time, on two threads.
    const auto one = RunCommand(Recon("one", " --set sequence.concurrent_frames=1", 2));
    ASSERT_EQ(one.exit_code, 0) << one.output;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }

  static std::string Inputs() {
    return " -q recon --rig " + (*dir_ / "synth/rig.yaml") + " --recording " +
           (*dir_ / "synth/recording") + kSettings;
  }
  // `tomofluid recon ... --out dir/name` with `extra` arguments on `threads` OpenMP threads.
  static std::string Recon(const std::string& name, const std::string& extra, int threads) {
    return "OMP_NUM_THREADS=" + std::to_string(threads) + " " + kCli + Inputs() + " --out " +
           (*dir_ / name) + extra;
  }
  static void ExpectSameVolumes(const std::string& name) {
    tomofluid::testing::ExpectSameVolumes(*dir_ / "one", *dir_ / name, kFrames, true, name);
    const YAML::Node report = YAML::LoadFile(*dir_ / (name + "/report.yaml"));
    ASSERT_EQ(report["frames"].size(), std::size_t(kFrames));
    for (int f = 0; f < kFrames; ++f) {
      EXPECT_EQ(report["frames"][f]["frame"].as<int>(), f) << name;
      // Every frame's velocity energies, the last frame's aside (its velocity is the last pair's).
      EXPECT_EQ(bool(report["frames"][f]["velocity_energy"]), f + 1 < kFrames) << name << " " << f;
    }
  }

  static tomofluid::testing::TempDir* dir_;
};
tomofluid::testing::TempDir* FramesCli::dir_ = nullptr;

TEST_F(FramesCli, SolvesAtOnceEqualOneAtATime) {
  // Two at once on one thread each (what sequence.concurrent_frames 0 chooses for this grid on
  // two threads), and three at once on two threads (more solves than cores).
  for (const auto& [name, extra] : {std::pair<std::string, std::string>{"two", " --set sequence.concurrent_frames=2"},
                                    {"three", " --set sequence.concurrent_frames=3"}}) {
    const auto run = RunCommand(Recon(name, extra, 2));
    ASSERT_EQ(run.exit_code, 0) << run.output;
    const YAML::Node report = YAML::LoadFile(*dir_ / (name + "/report.yaml"));
    EXPECT_EQ(report["concurrent_frames"].as<int>(), name == "two" ? 2 : 3);
    EXPECT_EQ(report["threads_per_frame"].as<int>(), 1);
    ExpectSameVolumes(name);
  }
}

TEST_F(FramesCli, AKilledRunResumedEqualsAnUninterruptedOneAndRedoesOnlyItsUnits) {
  // One solve at a time on one thread, so that the run lasts; SIGKILL once unit 0 is recorded
  // (the poll stops after 10 minutes, or when the run ended).
  const std::string killed = *dir_ / "killed";
  const std::string script = Recon("killed", " --set sequence.concurrent_frames=1", 1) +
                             " & pid=$!; n=0; until [ -f " + killed +
                             "/progress/unit_000000.yaml ] || ! kill -0 $pid 2>/dev/null || "
                             "[ $n -ge 3000 ]; do sleep 0.1; n=$((n+1)); done; kill -9 $pid "
                             "&& echo killed; wait $pid; exit 0";
  const auto run = RunCommand(script);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  ASSERT_TRUE(fs::exists(killed + "/progress/unit_000000.yaml")) << run.output;
  if (fs::exists(killed + "/progress/unit_000002.yaml"))
    GTEST_SKIP() << "the run had recorded every unit before the kill: nothing to resume";
  EXPECT_FALSE(fs::exists(killed + "/report.yaml"));
  // Unit 0's files are not written again: the resume starts from the units without a record.
  const std::string frame0 = recon::VolumeSequence::DensityPath(killed, 0);
  const std::string frame0_bytes = tomofluid::capture::detail::ReadFileText(frame0);
  fs::last_write_time(frame0, fs::file_time_type::clock::now() - std::chrono::hours(1));
  const auto stamp = fs::last_write_time(frame0);

  const auto refused = RunCommand(Recon("killed", "", 2));
  EXPECT_NE(refused.exit_code, 0);
  EXPECT_NE(refused.output.find(killed + ": holds an earlier reconstruction"), std::string::npos)
      << refused.output;
  // Resumed with another number of solves at once: the volumes do not depend on it.
  const auto resumed = RunCommand(Recon("killed", " --resume --set sequence.concurrent_frames=2", 2));
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_EQ(fs::last_write_time(frame0), stamp) << "unit 0 was solved again";
  ExpectSameVolumes("killed");
}

TEST_F(FramesCli, ThreeRanksEqualOne) {
  if (kMpirun.empty()) GTEST_SKIP() << "this build has no MPI (TOMOFLUID_WITH_MPI)";
  // Root in CI containers; oversubscribed (2 cores for 3 ranks); one OpenMP thread a rank.
  auto mpirun = [](int ranks, const std::string& name) {
    return "OMP_NUM_THREADS=1 " + kMpirun + " --oversubscribe --allow-run-as-root --bind-to none -np " +
           std::to_string(ranks) + " " + kCli + Inputs() + " --out " + (*dir_ / name);
  };
  const auto one = RunCommand(mpirun(1, "np1"));
  ASSERT_EQ(one.exit_code, 0) << one.output;
  ExpectSameVolumes("np1");
  const auto three = RunCommand(mpirun(3, "np3"));
  ASSERT_EQ(three.exit_code, 0) << three.output;
  ExpectSameVolumes("np3");
  // Each rank recorded its own unit; the first wrote the one report.
  for (int u = 0; u < 3; ++u)
    EXPECT_TRUE(fs::exists(*dir_ / fmt::format("np3/progress/unit_{:06d}.yaml", u))) << u;
}

TEST_F(FramesCli, EvalGivesTheSameFiguresWhateverItKeeps) {
  // Every frame's truth projections kept between the two passes (eval before it streamed),
  // none (each rendered again), and the first few.
  std::string reference;
  for (const char* cache_mb : {"2000", "0", "1"}) {
    const std::string out = *dir_ / (std::string("eval-") + cache_mb);
    const auto run = RunCommand(kCli + " -q eval --truth " + (*dir_ / "synth/truth") +
                                " --recon " + (*dir_ / "one") + " --out " + out +
                                " --angles 36 --cache-mb " + cache_mb);
    ASSERT_EQ(run.exit_code, 0) << run.output;
    const std::string figures = tomofluid::capture::detail::ReadFileText(out + "/eval.yaml") +
                                tomofluid::capture::detail::ReadFileText(out + "/eval.csv");
    EXPECT_EQ(YAML::LoadFile(out + "/eval.yaml")["per_frame"].size(), std::size_t(kFrames));
    if (reference.empty()) reference = figures;
    EXPECT_EQ(figures, reference) << "--cache-mb " << cache_mb;
  }
}

}  // namespace
