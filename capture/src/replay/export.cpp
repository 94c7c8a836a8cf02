// Export of replay sources into the recording folder format (TIFF per frame + index.csv).
#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>

#include <fmt/format.h>

#include "tomofluid/capture/replay.hpp"

namespace tomofluid::capture {

std::string ExportOptions::Check() const {
  if (out_dir.empty()) return "ExportOptions::out_dir: empty (expected an output folder)";
  if (first < 0) return fmt::format("ExportOptions::first = {}, expected >= 0", first);
  if (last >= 0 && last <= first)
    return fmt::format("ExportOptions: frames {}:{} is an empty range (expected first < last)",
                       first, last);
  return {};
}

ExportResult ExportToRecording(std::vector<std::unique_ptr<FrameSource>> sources,
                               const ExportOptions& options) {
  if (const std::string p = options.Check(); !p.empty()) throw std::invalid_argument(p);
  if (sources.empty()) throw std::invalid_argument("ExportToRecording: no source");

  RecordingInfo info;
  const RecordingInfo* recorded = sources[0]->recording_info();
  info.frame_rate_hz = sources[0]->frame_rate_hz();
  info.trigger_mode = recorded ? recorded->trigger_mode : options.trigger_mode;
  info.quantity = recorded ? recorded->quantity : options.quantity;
  info.start_time_ns = recorded ? recorded->start_time_ns : 0;
  for (const auto& s : sources) {
    if (std::abs(s->frame_rate_hz() - info.frame_rate_hz) > 1e-9 * info.frame_rate_hz)
      throw std::invalid_argument(fmt::format("{}: frame rate {} Hz differs from {}'s {} Hz",
                                              s->description(), s->frame_rate_hz(),
                                              sources[0]->description(), info.frame_rate_hz));
    info.cameras.push_back(s->camera());
  }
  if (const std::string p = info.Check(); !p.empty())
    throw std::invalid_argument(fmt::format("{}/recording.yaml: {}", options.out_dir, p));

  // Choose the positions first, so that an empty range fails before any folder is created.
  std::vector<std::vector<int64_t>> positions(sources.size());
  int64_t total = 0;
  for (size_t c = 0; c < sources.size(); ++c) {
    const int64_t n = sources[c]->num_frames();
    for (int64_t p = 0; p < n; ++p) {
      const int64_t index = sources[c]->FrameIndexAt(p);
      if (index >= options.first && (options.last < 0 || index < options.last))
        positions[c].push_back(p);
    }
    total += int64_t(positions[c].size());
  }
  if (total == 0) {
    const FrameSource& s = *sources[0];
    const int64_t n = s.num_frames();
    throw std::invalid_argument(fmt::format(
        "{}: no frame in {}:{} (it has frame indices {}..{})", s.description(), options.first,
        options.last < 0 ? std::string() : std::to_string(options.last),
        n > 0 ? s.FrameIndexAt(0) : 0, n > 0 ? s.FrameIndexAt(n - 1) : -1));
  }

  RecordingWriter writer(options.out_dir, info);
  ExportResult result;
  result.frames_per_camera.assign(sources.size(), 0);
  for (size_t c = 0; c < sources.size(); ++c) {
    for (int64_t p : positions[c]) {
      const SourceFrame f = sources[c]->Read(p);
      FrameRecord r;
      r.frame_index = f.frame_index;
      r.timestamp_ns = f.timestamp_ns;
      r.flags = f.flags;
      writer.WriteFrame(int(c), r, f.image);
      ++result.frames_per_camera[c];
      ++result.frames_written;
      if (options.on_progress) options.on_progress(result.frames_written, total);
    }
  }
  return result;
}

}  // namespace tomofluid::capture
