// Resumable runs: `out/progress/` records each finished unit of work (sequence.unit_frames
// frames without the 4-D solve, a window with it) once its files are written, so that `recon --resume` after a crash,
// a kill or a power loss redoes only the units that are not recorded, and ends with the output
// of an uninterrupted run.
//   progress/run.yaml               the run's plan (config, frames, window); a resume must match
//   progress/unit_XXXXXX.yaml       record k: its frames' reports (and window k's), written
//                                   atomically after the unit's files
//   progress/first_solve_XXXXXX.npy without the 4-D solve and with warm start: the last
//                                   recorded frame's own solve, where the chain goes on
//   progress/shared_WWWWWW/frame_XXXXXX.npy
//                                   the per-frame solves of the frames that window W shares with
//                                   window W - 1, written by W - 1's rank, removed once W is
//                                   recorded
// Units are recorded in any order (MPI ranks finish them so): a resume redoes every unit
// without a record. With warm start, frame-by-frame units are one chain, recorded in order.
// Several ranks share one folder: the first creates it (and refuses or replaces an earlier
// run), the others follow; each rank records its own windows. Not thread safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon::pipeline {

class RunProgress {
 public:
  // out_dir holding an earlier run (its report.yaml or progress/) is refused, naming the
  // folder, unless `resume` (then its plan must equal `plan`, and its units are loaded) or
  // `overwrite` (then its outputs are removed first). A fresh run records `plan`.
  RunProgress(std::string out_dir, const std::string& plan, bool resume, bool overwrite);
  // A rank other than the first, once the first has constructed its RunProgress: reads the
  // records.
  struct Follower {};
  RunProgress(std::string out_dir, Follower);

  // The units recorded without a gap from the first, and whether unit k is recorded.
  std::size_t units_done() const { return units_done_; }
  bool Recorded(std::size_t unit) const {
    return unit < recorded_.size() && recorded_[unit];
  }
  // Reads the records again (what the other ranks recorded meanwhile).
  void Reload();
  // The reports of the recorded units: frames in order (the last record of a frame wins), and
  // windows.
  const std::vector<FrameReport>& frames() const { return frames_; }
  const std::vector<WindowReport>& windows() const { return windows_; }
  // The kept per-frame solve of `frame` from the last recorded unit (frame-by-frame runs).
  // Throws naming the file.
  Volume FirstSolve(int64_t frame, const Grid& grid) const;

  // Records unit `unit`: the frames' reports, the window's (nullptr: none), and the per-frame
  // solves the next unit needs (frame-by-frame runs with warm start).
  void Record(std::size_t unit, const std::vector<FrameReport>& frames, const WindowReport* window,
              const std::vector<std::pair<int64_t, const Volume*>>& first_solves);

  // The per-frame solve of `frame` that window `window` shares with the window before it:
  // written atomically, read back (throws naming the file), removed with the window's others.
  void WriteShared(std::size_t window, int64_t frame, const Volume& volume) const;
  Volume ReadShared(std::size_t window, int64_t frame, const Grid& grid) const;
  void RemoveShared(std::size_t window) const;

 private:
  std::string Path(const char* kind, std::size_t n, const char* ext) const;
  std::string SharedDir(std::size_t window) const;

  std::string dir_;  // out_dir/progress
  std::size_t units_done_ = 0;
  std::vector<bool> recorded_;  // per unit
  std::vector<FrameReport> frames_;
  std::vector<WindowReport> windows_;
  std::vector<int64_t> kept_first_solves_;
};

}  // namespace tomofluid::recon::pipeline
