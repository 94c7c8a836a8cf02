// What `tomofluid capture info` reports about a recording folder: frames per camera, gaps,
// flags, and the timestamp spread within frame groups (sync quality).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "tomofluid/capture/recording.hpp"

namespace tomofluid::capture {

struct CameraSummary {
  std::string name;
  int width = 0;
  int height = 0;
  std::string pixel_format;
  int64_t frames = 0;          // lines in index.csv
  int64_t first_index = -1;
  int64_t last_index = -1;
  int64_t missing = 0;         // indices absent between first and last (dropped frames)
  int64_t flagged_incomplete = 0;
  int64_t flagged_drop_before = 0;
  int64_t flagged_duplicate = 0;
  int64_t flagged_off_schedule = 0;  // kFrameOffSchedule: time does not confirm the group
  double mean_period_s = 0.0;  // from timestamps of consecutive indices; 0 if < 2 frames
};

struct RecordingSummary {
  std::string dir;
  std::string trigger_mode;
  double frame_rate_hz = 0.0;
  std::vector<CameraSummary> cameras;
  // Frame indices present in every camera, none flagged off schedule / the other indices.
  int64_t complete_groups = 0;
  int64_t incomplete_groups = 0;
  // Per complete group: max - min timestamp over the cameras (0 with one camera).
  double spread_median_ms = 0.0;
  double spread_max_ms = 0.0;
  // Complete groups whose spread exceeds half a frame period (1 / frame_rate_hz): frames that
  // are nearer another group's time than their own (free run), or timestamps delayed by a
  // stalled host or sender.
  int64_t groups_over_half_period = 0;
  // Human-readable report, several lines.
  std::string Format() const;
};

// Reads only the indices (no images). Throws what RecordingReader throws.
RecordingSummary SummarizeRecording(const RecordingReader& reader);

}  // namespace tomofluid::capture
