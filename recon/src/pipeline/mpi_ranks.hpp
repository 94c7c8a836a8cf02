// What the ranks of a run (tomofluid/recon/ranks.hpp) say to each other while they solve the
// windows of one recording: small notices only. The volumes go through the output folder's
// progress/, which the ranks share (a cluster's shared file system), and which a resumed run
// needs anyway. With one rank these are no-ops.
//
// Every wait polls and sleeps between polls instead of spinning in MPI: ranks that wait for a
// neighbour (or at the end for the last window) leave the cores to the ranks that compute, which
// matters when there are more ranks than cores.
// Private to the recon library. Main thread only.
#pragma once

#include <cstdint>

namespace tomofluid::recon::pipeline {

// Returns when every rank has called it.
void Barrier();
// Tells rank `to` that `value` is ready (a window index). Returns at once; the notice is sent
// by the time of the next Barrier or StopRanks.
void Notify(int to, int64_t value);
// Waits for the next notice from rank `from`; returns its value. Notices from one rank arrive in
// the order it sent them.
int64_t WaitForNotice(int from);
// The smallest `value` over the ranks (each rank passes its own), on every rank.
int64_t MinOverRanks(int64_t value);

}  // namespace tomofluid::recon::pipeline
