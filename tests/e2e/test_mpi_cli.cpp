// `mpirun -np N tomofluid recon` on localhost: the windows of the 4-D solve spread over the
// ranks give the volumes of one process, bit for bit; a rank killed with SIGKILL mid-run leaves
// its windows unrecorded, and `--resume` (on another number of ranks) finishes the run with the
// same volumes. Skipped (77) in a build without MPI.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include <yaml-cpp/yaml.h>

#include "recon_runs.hpp"
#include "test_helpers.hpp"

namespace {

using tomofluid::testing::kMpirun;
using tomofluid::testing::RunCommand;
namespace fs = std::filesystem;

const std::string kCli = TOMOFLUID_CLI;
// Root in CI containers; oversubscribed, since the CI machine has 2 cores for 3 ranks; no
// binding, so that each rank's OpenMP threads are those of the single-process run.
const std::string kMpiFlags = " --oversubscribe --allow-run-as-root --bind-to none ";
constexpr int kFrames = 8;
// Lightened balanced preset, every round run, in windows of two frames (halo 3): four windows,
// on three ranks one round and a second turn for rank 0. Warm start makes the frames' own
// solves one chain through the recording, which the ranks must pass on to each other.
const std::string kSettings =
    " --set output.png=false --set output.vdb=false --set velocity.enabled=true"
    " --set solver.iterations=6 --set solver.warm_start=true --set temporal.sweeps=3"
    " --set temporal.min_relative_change=0 --set velocity.levels=2 --set velocity.iterations=6"
    " --set temporal.window_frames=2";

class MpiCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (kMpirun.empty()) return;
    dir_ = new tomofluid::testing::TempDir("tomofluid-mpi-cli");
    ASSERT_EQ(RunCommand(kCli + " -q synth --small --frames " + std::to_string(kFrames) +
                         " --skip 12 --out " + (*dir_ / "synth")).exit_code, 0);
    const auto one = RunCommand(Recon(1, "one"));
    ASSERT_EQ(one.exit_code, 0) << one.output;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    if (kMpirun.empty()) GTEST_SKIP() << "this build has no MPI (TOMOFLUID_WITH_MPI)";
  }

  // `mpirun -np ranks tomofluid recon ... --out dir/name` and `extra` arguments.
  static std::string Recon(int ranks, const std::string& name, const std::string& extra = "") {
    // One OpenMP thread a rank: three ranks on two cores (the volumes do not depend on it).
    return "OMP_NUM_THREADS=1 " + kMpirun + kMpiFlags + "-np " + std::to_string(ranks) + " " + kCli + " -q recon --rig " +
           (*dir_ / "synth/rig.yaml") + " --recording " + (*dir_ / "synth/recording") +
           kSettings + " --out " + (*dir_ / name) + extra;
  }
  static void ExpectSameVolumes(const std::string& name) {
    tomofluid::testing::ExpectSameVolumes(*dir_ / "one", *dir_ / name, kFrames, true, name);
    // One report, with every frame and window, written by the first rank.
    const YAML::Node report = YAML::LoadFile(*dir_ / (name + "/report.yaml"));
    EXPECT_EQ(report["frames"].size(), std::size_t(kFrames));
    EXPECT_EQ(report["temporal"]["windows"].size(), 4u);
    // The frames the windows shared are removed once their windows were recorded.
    tomofluid::testing::ExpectNoSharedSolvesLeft(*dir_ / name);
  }

  static tomofluid::testing::TempDir* dir_;
};
tomofluid::testing::TempDir* MpiCli::dir_ = nullptr;

TEST_F(MpiCli, ThreeRanksEqualOne) {
  const auto three = RunCommand(Recon(3, "three"));
  ASSERT_EQ(three.exit_code, 0) << three.output;
  ExpectSameVolumes("three");
}

TEST_F(MpiCli, ARankKilledThenResumedEqualsAnUninterruptedRun) {
  // Start three ranks; once window 0 (rank 0's) is recorded, SIGKILL rank 1, found among
  // mpirun's children by its environment. mpirun then stops the others. The wait polls the
  // progress folder (at most 10 minutes) and stops early if mpirun ended.
  const std::string killed = *dir_ / "killed";
  const std::string script =
      Recon(3, "killed") + " & pid=$!; n=0; until [ -f " + killed +
      "/progress/unit_000000.yaml ] || ! kill -0 $pid 2>/dev/null || [ $n -ge 3000 ]; do "
      "sleep 0.2; n=$((n+1)); done; for p in $(ps -o pid= --ppid $pid); do "
      "if tr '\\0' '\\n' < /proc/$p/environ 2>/dev/null | grep -qx OMPI_COMM_WORLD_RANK=1; then "
      "kill -9 $p; echo killed rank 1; fi; done; wait $pid; echo mpirun exit $?; exit 0";
  const auto run = RunCommand(script);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  ASSERT_TRUE(fs::exists(killed + "/progress/unit_000000.yaml")) << run.output;
  // Rank 1 waits for rank 0's last window, so it lives when window 0 is recorded; only a
  // poll that slept through the whole run would miss it, and then there is nothing to resume.
  if (run.output.find("killed rank 1") == std::string::npos)
    GTEST_SKIP() << "the run ended before the poll saw window 0 recorded: " << run.output;
  EXPECT_FALSE(fs::exists(killed + "/report.yaml")) << "the killed run wrote its report";

  const auto refused = RunCommand(Recon(2, "killed"));
  EXPECT_NE(refused.exit_code, 0);
  EXPECT_NE(refused.output.find(killed + ": holds an earlier reconstruction"), std::string::npos)
      << refused.output;
  // Resumed on two ranks: the windows are dealt out anew; what was recorded is not redone.
  const auto resumed = RunCommand(Recon(2, "killed", " --resume"));
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  ExpectSameVolumes("killed");
}

// srun without an MPI plugin starts N copies that do not know of each other: each would write
// the whole output, so recon refuses (in builds with and without MPI) before reading anything.
TEST(MpiLaunch, TasksThatCannotTalkAreRefused) {
  const auto r = RunCommand("SLURM_STEP_NUM_TASKS=3 " + kCli +
                            " recon --rig none.yaml --recording none --out none");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("tomofluid was started as one of 3 processes (mpirun or srun)"),
            std::string::npos) << r.output;
}

}  // namespace
