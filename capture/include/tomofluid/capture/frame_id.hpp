// Turning a camera's wrapping frame ids into monotonic frame indices, with drop and duplicate
// detection. Pure logic, no I/O: unit-tested on synthetic id sequences.
#pragma once

#include <cstdint>

namespace tomofluid::capture {

// Tracks one camera's frame ids. Ids run 1..period and wrap back to 1 (GigE Vision 1.x block
// ids: period 65535, 0 invalid); period 0 means 64-bit ids that never wrap (0 still invalid
// for GigE, but accepted: USB3 Vision and the in-process fake count from 0).
//
// Some drivers do not reset the id at stream start, so indices are relative to the first id
// seen: the first frame gets index 0. A forward jump larger than half the period is not
// plausible as a drop and is reported as stale (a late or repeated old frame).
// Not thread-safe; one tracker per camera stream.
class FrameIdTracker {
 public:
  explicit FrameIdTracker(uint64_t period = 65535) : period_(period) {}

  struct Result {
    enum Kind {
      kNext,       // a new frame: `index` is valid, `dropped_before` frames were lost before it
      kDuplicate,  // the same id as the previous frame
      kStale,      // an id from the past (or an implausible jump): not placed
      kInvalid,    // id 0 on a wrapping (GigE) stream, or an id above the period
    };
    Kind kind = kNext;
    int64_t index = -1;
    int64_t dropped_before = 0;
  };

  Result Next(uint64_t id);
  int64_t last_index() const { return last_index_; }  // -1 before the first frame
  int64_t total_dropped() const { return total_dropped_; }

 private:
  uint64_t period_;
  bool started_ = false;
  uint64_t last_id_ = 0;
  int64_t last_index_ = -1;
  int64_t total_dropped_ = 0;
};

}  // namespace tomofluid::capture
