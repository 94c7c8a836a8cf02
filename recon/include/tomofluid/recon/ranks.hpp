// The processes of one run: the ranks that mpirun or srun started (MPI), or this process
// alone. `Reconstruct` starts them and deals a run's windows out to them (docs/reconstruction.md,
// "Long recordings"); the other subcommands do not look for ranks.
//
// MPI is optional (TOMOFLUID_WITH_MPI, on where CMake finds it). Everything that calls MPI is in
// recon/src/pipeline/mpi_ranks.cpp; without MPI, or when no launcher started the process, there
// is one rank and nothing is initialised.
#pragma once

namespace tomofluid::recon {

struct Ranks {
  int rank = 0;        // this process, 0 .. size - 1
  int size = 1;        // processes of the run
  int local_size = 1;  // of them on this machine: they share its memory
};

// Starts MPI on the first call when the build has it and the environment names this process
// one of a launcher's (Open MPI's mpirun, srun with PMIx or PMI-2); otherwise one rank. Later
// calls return the same. Throws std::runtime_error when a launcher started several processes
// that cannot talk to each other (a build without MPI, or srun without an MPI plugin): each
// would write the whole output. Call from the main thread; MPI is then used from it alone.
const Ranks& StartRanks();

// What StartRanks returned; nullptr before it did (or when it threw).
const Ranks* StartedRanks();

// Ends what StartRanks started, once: after every rank arrived, MPI_Finalize; after a failure
// on this rank (`failed`), MPI_Abort, which stops the other ranks too, since they may be
// waiting for this one. No-op when MPI was not started.
void StopRanks(bool failed);

// Whether this build can run under MPI.
bool MpiBuiltIn();

}  // namespace tomofluid::recon
