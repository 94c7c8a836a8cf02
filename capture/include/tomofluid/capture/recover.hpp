// `tomofluid capture recover`: makes a recording that was cut off (crash, kill -9, full disk,
// an interrupted copy) fully readable again, and says what it dropped.
//
// What the reader already copes with: a partial or zero-filled last line of index.csv is
// ignored with a warning. What it cannot: a frame listed in the index whose image is missing,
// cut short or corrupt (e.g. a copy that stopped mid-file) only fails when that frame is read,
// perhaps hours into a reconstruction. Recover therefore, per camera:
//   1. reads index.csv as the reader does (a damaged last line is dropped);
//   2. decodes every listed frame and drops those that are missing or unreadable (the next kept
//      frame gets kFrameDropBefore, so the gap stays visible);
//   3. rewrites index.csv atomically if anything changed, keeping the first original as
//      index.csv.orig; removes the writer's leftover hidden temporary files (.<name>.tmp);
//   4. reports image files that no index line lists (kept, not added: their timestamps are
//      unknown).
// A damaged line in the middle of index.csv, or a bad recording.yaml, is not guessed at: the
// reader's error (naming file and line) is thrown.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace tomofluid::capture {

struct RecoverOptions {
  bool dry_run = false;  // report only; change nothing
};

struct CameraRecovery {
  std::string name;
  int64_t frames_listed = 0;        // complete, parsable lines in index.csv
  int64_t frames_kept = 0;
  std::vector<std::string> dropped;  // "frame 7 (frame_000007.tiff): <why>"
  std::string damaged_last_line;     // a partial / damaged last index line that was removed
  std::vector<std::string> temp_files_removed;
  std::vector<std::string> unindexed_files;
  bool index_rewritten = false;      // (would be, with dry_run)
};

struct RecoveryReport {
  std::string dir;
  bool dry_run = false;
  std::vector<CameraRecovery> cameras;
  bool changed() const;  // anything dropped, trimmed or removed
  std::string Format() const;  // several lines, one paragraph per camera
};

// Throws std::runtime_error naming the file for what cannot be recovered (see above) or an I/O
// failure while rewriting.
RecoveryReport RecoverRecording(const std::string& dir, const RecoverOptions& options = {});

}  // namespace tomofluid::capture
