#include "tomofluid/capture/frame_id.hpp"

namespace tomofluid::capture {

FrameIdTracker::Result FrameIdTracker::Next(uint64_t id) {
  Result r;
  if (period_ != 0 && (id == 0 || id > period_)) {
    r.kind = Result::kInvalid;
    return r;
  }
  if (!started_) {
    started_ = true;
    last_id_ = id;
    last_index_ = 0;
    r.index = 0;
    return r;
  }
  uint64_t delta;
  if (period_ == 0) {
    if (id <= last_id_) {
      r.kind = id == last_id_ ? Result::kDuplicate : Result::kStale;
      return r;
    }
    delta = id - last_id_;
  } else {
    // Ids live on a circle of `period` values (1..period): the forward distance from last_id_.
    delta = (id + period_ - last_id_) % period_;
    if (delta == 0) {
      r.kind = Result::kDuplicate;
      return r;
    }
    if (delta > period_ / 2) {
      r.kind = Result::kStale;
      return r;
    }
  }
  last_id_ = id;
  r.dropped_before = int64_t(delta) - 1;
  total_dropped_ += r.dropped_before;
  last_index_ += int64_t(delta);
  r.index = last_index_;
  return r;
}

}  // namespace tomofluid::capture
