#include "tomofluid/capture/recording_summary.hpp"

#include <algorithm>
#include <map>
#include <set>

#include <fmt/format.h>

namespace tomofluid::capture {

RecordingSummary SummarizeRecording(const RecordingReader& reader) {
  RecordingSummary s;
  s.dir = reader.dir();
  s.trigger_mode = reader.info().trigger_mode;
  s.frame_rate_hz = reader.info().frame_rate_hz;
  std::map<int64_t, std::vector<int64_t>> stamps_by_index;  // index -> timestamps of cameras
  std::set<int64_t> off_schedule;  // groups with a frame whose time does not confirm it
  for (int c = 0; c < reader.num_cameras(); ++c) {
    const RecordingCamera& rc = reader.info().cameras[c];
    const std::vector<FrameRecord>& frames = reader.frames(c);
    CameraSummary cs;
    cs.name = rc.name;
    cs.width = rc.width;
    cs.height = rc.height;
    cs.pixel_format = rc.pixel_format;
    cs.frames = int64_t(frames.size());
    double period_sum = 0.0;
    int64_t period_n = 0;
    for (size_t i = 0; i < frames.size(); ++i) {
      const FrameRecord& r = frames[i];
      if (r.flags & kFrameIncomplete) cs.flagged_incomplete++;
      if (r.flags & kFrameDropBefore) cs.flagged_drop_before++;
      if (r.flags & kFrameDuplicate) cs.flagged_duplicate++;
      if (r.flags & kFrameOffSchedule) {
        cs.flagged_off_schedule++;
        off_schedule.insert(r.frame_index);
      }
      stamps_by_index[r.frame_index].push_back(r.timestamp_ns);
      if (i > 0 && r.frame_index == frames[i - 1].frame_index + 1) {
        period_sum += double(r.timestamp_ns - frames[i - 1].timestamp_ns) * 1e-9;
        period_n++;
      }
    }
    if (!frames.empty()) {
      cs.first_index = frames.front().frame_index;
      cs.last_index = frames.back().frame_index;
      cs.missing = cs.last_index - cs.first_index + 1 - cs.frames;
    }
    cs.mean_period_s = period_n > 0 ? period_sum / double(period_n) : 0.0;
    s.cameras.push_back(cs);
  }
  std::vector<double> spreads_ms;
  for (const auto& [index, stamps] : stamps_by_index) {
    if (int(stamps.size()) < reader.num_cameras() || off_schedule.count(index)) {
      s.incomplete_groups++;
      continue;
    }
    s.complete_groups++;
    const auto [lo, hi] = std::minmax_element(stamps.begin(), stamps.end());
    spreads_ms.push_back(double(*hi - *lo) * 1e-6);
    if (s.frame_rate_hz > 0 && spreads_ms.back() > 0.5e3 / s.frame_rate_hz)
      s.groups_over_half_period++;
  }
  if (!spreads_ms.empty()) {
    std::sort(spreads_ms.begin(), spreads_ms.end());
    s.spread_median_ms = spreads_ms[spreads_ms.size() / 2];
    s.spread_max_ms = spreads_ms.back();
  }
  return s;
}

std::string RecordingSummary::Format() const {
  std::string out = fmt::format("{}: trigger {}, {} Hz nominal, {} camera(s)\n", dir,
                                trigger_mode, frame_rate_hz, cameras.size());
  for (const CameraSummary& c : cameras) {
    out += fmt::format(
        "  {}: {}x{} {}, {} frames (indices {}..{}), {} missing, flags: {} incomplete, {} "
        "drop-before, {} duplicate, {} off-schedule",
        c.name, c.width, c.height, c.pixel_format, c.frames, c.first_index, c.last_index,
        c.missing, c.flagged_incomplete, c.flagged_drop_before, c.flagged_duplicate,
        c.flagged_off_schedule);
    if (c.mean_period_s > 0)
      out += fmt::format(", {:.2f} fps from timestamps", 1.0 / c.mean_period_s);
    out += "\n";
  }
  out += fmt::format("  groups: {} complete, {} incomplete", complete_groups, incomplete_groups);
  if (cameras.size() > 1 && complete_groups > 0)
    out += fmt::format("; timestamp spread within groups: median {:.3f} ms, max {:.3f} ms, {} "
                       "over half a frame period",
                       spread_median_ms, spread_max_ms, groups_over_half_period);
  out += "\n";
  return out;
}

}  // namespace tomofluid::capture
