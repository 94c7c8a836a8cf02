// Resumable runs: `out/progress/` records each finished unit of work (some frames without the
// 4-D solve, a window with it) once its files are written, so that `recon --resume` after a crash,
// a kill or a power loss redoes only the units that are not recorded, and ends with the output
// of an uninterrupted run.
//   progress/run.yaml               the run's plan (config, frames, window); a resume must match
//   progress/unit_XXXXXX.yaml       record k: its frames' reports (and its window's), written
//                                   atomically after the unit's files
//   progress/first_solve_XXXXXX.npy the per-frame solves that the next window shares, kept only
//                                   for the last recorded window
// Private to the recon library. Not thread safe.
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

  std::size_t units_done() const { return units_done_; }
  // The reports of the recorded units: frames in order (the last record of a frame wins), and
  // windows.
  const std::vector<FrameReport>& frames() const { return frames_; }
  const std::vector<WindowReport>& windows() const { return windows_; }
  // The kept per-frame solve of `frame` from the last recorded window. Throws naming the file.
  Volume FirstSolve(int64_t frame, const Grid& grid) const;

  // Records unit `unit` (units_done() before the call): the frames' reports, the window's
  // (nullptr: none), and the per-frame solves the next unit needs.
  void Record(const std::vector<FrameReport>& frames, const WindowReport* window,
              const std::vector<std::pair<int64_t, const Volume*>>& first_solves);

 private:
  std::string Path(const char* kind, std::size_t n, const char* ext) const;

  std::string dir_;  // out_dir/progress
  std::size_t units_done_ = 0;
  std::vector<FrameReport> frames_;
  std::vector<WindowReport> windows_;
  std::vector<int64_t> kept_first_solves_;
};

}  // namespace tomofluid::recon::pipeline
