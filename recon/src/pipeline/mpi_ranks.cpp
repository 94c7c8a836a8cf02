// The one file that calls MPI (tomofluid/recon/ranks.hpp, pipeline/mpi_ranks.hpp). Built with
// TOMOFLUID_WITH_MPI=1 where CMake found MPI; otherwise every function is the one-rank case.
#include "pipeline/mpi_ranks.hpp"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <deque>
#include <stdexcept>
#include <string>
#include <thread>

#include <fmt/format.h>

#include "tomofluid/recon/ranks.hpp"

#if TOMOFLUID_WITH_MPI
#include <mpi.h>
#endif

namespace tomofluid::recon {

namespace {

// srun's tasks in this job step (srun sets it for each task; an sbatch script alone does not).
int SlurmStepTasks() {
  const char* v = std::getenv("SLURM_STEP_NUM_TASKS");
  return v ? std::atoi(v) : 0;
}

// The number of processes a launcher says it started with this one (0: none named): Open MPI's
// mpirun, then PMIx (srun --mpi=pmix, and Open MPI's mpirun too), then PMI-1/2 (srun
// --mpi=pmi2, MPICH). PMIx names no size in the environment: srun's task count, else 2 for
// "several, MPI tells how many".
int LauncherSize() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"})
    if (const char* v = std::getenv(name)) return std::atoi(v);
  if (std::getenv("PMIX_RANK")) return SlurmStepTasks() > 0 ? SlurmStepTasks() : 2;
  return 0;
}

Ranks ranks;
bool started = false;

[[noreturn]] void ThrowUnconnected(int processes) {
  throw std::runtime_error(fmt::format(
      "tomofluid was started as one of {} processes (mpirun or srun), but {}: each would write "
      "the whole output; run it alone, or {}",
      processes,
      MpiBuiltIn() ? "they did not start MPI together" : "this build has no MPI",
      MpiBuiltIn() ? "under srun name the MPI plugin (srun --mpi=pmix)"
                   : "build with MPI (libopenmpi-dev, TOMOFLUID_WITH_MPI=ON)"));
}

}  // namespace

const Ranks* StartedRanks() { return started ? &ranks : nullptr; }

#if TOMOFLUID_WITH_MPI

bool MpiBuiltIn() { return true; }

namespace {

// A sleep between polls of a pending MPI operation: the waits are for windows of seconds.
constexpr auto kPoll = std::chrono::milliseconds(20);

void Complete(MPI_Request* request) {
  for (int done = 0;;) {
    MPI_Test(request, &done, MPI_STATUS_IGNORE);
    if (done) return;
    std::this_thread::sleep_for(kPoll);
  }
}

// Notices on their way: MPI needs each one's buffer until its send completes.
struct Pending {
  int64_t value;
  MPI_Request request;
};
std::deque<Pending> sends;

void CompleteSends() {
  for (Pending& p : sends) Complete(&p.request);
  sends.clear();
}

constexpr int kNoticeTag = 1501;
bool stopped = false;  // MPI_Finalize or MPI_Abort called

}  // namespace

const Ranks& StartRanks() {
  if (started || stopped) return ranks;
  const int launched = LauncherSize();
  if (launched == 0 && SlurmStepTasks() > 1) ThrowUnconnected(SlurmStepTasks());
  if (launched == 0) return ranks;
  int provided = 0;
  // Only the main thread calls MPI; OpenMP's threads compute between the calls.
  MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
  started = true;
  MPI_Comm_rank(MPI_COMM_WORLD, &ranks.rank);
  MPI_Comm_size(MPI_COMM_WORLD, &ranks.size);
  MPI_Comm local;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &local);
  MPI_Comm_size(local, &ranks.local_size);
  MPI_Comm_free(&local);
  const int slurm = SlurmStepTasks();
  if (ranks.size == 1 && (launched > 1 || slurm > 1)) ThrowUnconnected(std::max(launched, slurm));
  return ranks;
}

void StopRanks(bool failed) {
  if (!started || stopped) return;
  stopped = true;
  if (failed && ranks.size > 1) MPI_Abort(MPI_COMM_WORLD, 1);
  CompleteSends();
  MPI_Request barrier;
  MPI_Ibarrier(MPI_COMM_WORLD, &barrier);
  Complete(&barrier);
  MPI_Finalize();
}

namespace pipeline {

void Barrier() {
  if (!started || stopped) return;
  CompleteSends();
  MPI_Request barrier;
  MPI_Ibarrier(MPI_COMM_WORLD, &barrier);
  Complete(&barrier);
}

void Notify(int to, int64_t value) {
  if (!started || stopped) return;
  sends.push_back({value, MPI_REQUEST_NULL});
  Pending& p = sends.back();
  MPI_Isend(&p.value, 1, MPI_INT64_T, to, kNoticeTag, MPI_COMM_WORLD, &p.request);
}

int64_t WaitForNotice(int from) {
  if (!started || stopped)
    throw std::logic_error("WaitForNotice: one rank, no other to wait for");
  int64_t value = 0;
  MPI_Request request;
  MPI_Irecv(&value, 1, MPI_INT64_T, from, kNoticeTag, MPI_COMM_WORLD, &request);
  Complete(&request);
  return value;
}

int64_t MinOverRanks(int64_t value) {
  if (!started || stopped) return value;
  int64_t min = value;
  MPI_Request request;
  MPI_Iallreduce(&value, &min, 1, MPI_INT64_T, MPI_MIN, MPI_COMM_WORLD, &request);
  Complete(&request);
  return min;
}

}  // namespace pipeline

#else  // one rank

bool MpiBuiltIn() { return false; }

const Ranks& StartRanks() {
  if (started) return ranks;
  const int launched = std::max(LauncherSize(), SlurmStepTasks());
  if (launched > 1) ThrowUnconnected(launched);
  started = true;
  return ranks;
}

void StopRanks(bool) {}

namespace pipeline {

void Barrier() {}
void Notify(int, int64_t) {}
int64_t WaitForNotice(int) {
  throw std::logic_error("WaitForNotice: one rank, no other to wait for");
}
int64_t MinOverRanks(int64_t value) { return value; }

}  // namespace pipeline

#endif

}  // namespace tomofluid::recon
