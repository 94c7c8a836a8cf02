// `tomofluid recon --resume` after the process was killed with SIGKILL part-way through a
// windowed 4-D solve: the resumed output equals an uninterrupted run's, bit for bit.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "recon_runs.hpp"
#include "test_helpers.hpp"

namespace {

using tomofluid::testing::RunCommand;

const std::string kCli = TOMOFLUID_CLI;
constexpr int kFrames = 6;
// Lightened balanced preset, every round run, in windows of two frames: three units of work.
const std::string kSettings =
    " --set output.png=false --set output.vdb=false --set velocity.enabled=true"
    " --set solver.iterations=6 --set temporal.sweeps=3 --set temporal.min_relative_change=0"
    " --set velocity.levels=2 --set velocity.iterations=6 --set temporal.window_frames=2";

TEST(ResumeCli, AKilledRunResumedEqualsAnUninterruptedOne) {
  const tomofluid::testing::TempDir dir("tomofluid-resume-cli");
  const std::string synth = dir / "synth";
  ASSERT_EQ(RunCommand(kCli + " -q synth --small --frames " + std::to_string(kFrames) +
                       " --skip 12 --out " + synth).exit_code, 0);
  const std::string inputs =
      " -q recon --rig " + synth + "/rig.yaml --recording " + synth + "/recording" + kSettings;
  ASSERT_EQ(RunCommand(kCli + inputs + " --out " + (dir / "whole")).exit_code, 0);

  // Start the run, wait (at most 10 minutes) until its first window is recorded, then SIGKILL
  // it: it dies inside the second window (or, on a very fast machine, after it finished, which
  // the resume must handle as well).
  const std::string killed = dir / "killed";
  const std::string script = kCli + inputs + " --out " + killed + " & pid=$!; n=0; " +
                             "until [ -f " + killed + "/progress/unit_000000.yaml ] || " +
                             "[ $n -ge 3000 ]; do sleep 0.2; n=$((n+1)); done; kill -9 $pid; " +
                             "wait $pid; exit 0";
  ASSERT_EQ(RunCommand(script).exit_code, 0);
  ASSERT_TRUE(std::filesystem::exists(killed + "/progress/unit_000000.yaml"));

  const auto refused = RunCommand(kCli + inputs + " --out " + killed);
  EXPECT_NE(refused.exit_code, 0);
  EXPECT_NE(refused.output.find(killed + ": holds an earlier reconstruction"), std::string::npos)
      << refused.output;
  // A kill between a window's record and the removal of the solves it shared with the window
  // before it leaves those behind (here: for window 0, recorded).
  const std::string left = killed + "/progress/shared_000000";
  std::filesystem::create_directories(left);
  std::filesystem::copy_file(killed + "/progress/unit_000000.yaml", left + "/frame_000000.npy");
  const auto resumed = RunCommand(kCli + inputs + " --out " + killed + " --resume");
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  tomofluid::testing::ExpectSameVolumes(dir / "whole", killed, kFrames, true, "resumed");
  // The resume removed them, as it does every recorded window's.
  tomofluid::testing::ExpectNoSharedSolvesLeft(killed);
}

}  // namespace
