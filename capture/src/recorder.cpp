#include "tomofluid/capture/recorder.hpp"

#include <algorithm>
#include <cassert>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <mutex>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <opencv2/core.hpp>

#include "tomofluid/capture/frame_grouper.hpp"
#include "tomofluid/capture/frame_id.hpp"
#include "tomofluid/capture/recording.hpp"

namespace tomofluid::capture {
namespace {

using Clock = std::chrono::steady_clock;

// The writer's wake-ups (CameraState::write_batch): a batch is the frames of this long, and
// the writer looks at least this often.
constexpr double kWriterWakeSeconds = 0.02;
constexpr auto kWriterPoll = std::chrono::milliseconds(20);

int64_t RealtimeNs() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return int64_t(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

// How a camera pixel format is stored: Mono8 as Mono8; unpacked 10..16-bit as Mono16 with its
// significant bits. Packed formats would need unpacking first and are refused.
bool StorageFormat(const std::string& pixel_format, std::string* stored, int* bit_depth,
                   int* bytes_per_pixel) {
  if (pixel_format == "Mono8") {
    *stored = "Mono8";
    *bit_depth = 8;
    *bytes_per_pixel = 1;
    return true;
  }
  for (int bits : {10, 12, 14, 16})
    if (pixel_format == fmt::format("Mono{}", bits)) {
      *stored = "Mono16";
      *bit_depth = bits;
      *bytes_per_pixel = 2;
      return true;
    }
  return false;
}

}  // namespace

std::string RecorderOptions::Check() const {
  if (out_dir.empty()) return "RecorderOptions::out_dir: empty";
  if (frames < 1) return fmt::format("RecorderOptions::frames = {}, expected >= 1", frames);
  if (!(duration_s >= 0.0) || !std::isfinite(duration_s))
    return fmt::format("RecorderOptions::duration_s = {}, expected >= 0 (0 = no limit)", duration_s);
  if (!(trigger_rate_hz >= 0.0) || !std::isfinite(trigger_rate_hz))
    return fmt::format("RecorderOptions::trigger_rate_hz = {}, expected >= 0", trigger_rate_hz);
  if (group_timeout_ms < 1)
    return fmt::format("RecorderOptions::group_timeout_ms = {}, expected >= 1", group_timeout_ms);
  if (stall_timeout_ms < 1)
    return fmt::format("RecorderOptions::stall_timeout_ms = {}, expected >= 1", stall_timeout_ms);
  if (ring_slots < 0 || (ring_slots > 0 && ring_slots < 2))
    return fmt::format("RecorderOptions::ring_slots = {}, expected 0 (auto) or >= 2", ring_slots);
  if (!(ring_seconds > 0.0))
    return fmt::format("RecorderOptions::ring_seconds = {}, expected > 0", ring_seconds);
  if (timestamp_source != "host" && timestamp_source != "device")
    return fmt::format("RecorderOptions::timestamp_source = '{}', expected host or device",
                       timestamp_source);
  if (!(stats_interval_s > 0.0))
    return fmt::format("RecorderOptions::stats_interval_s = {}, expected > 0", stats_interval_s);
  return {};
}

std::string RecorderStats::StatusLine() const {
  std::string out;
  for (const CameraRecordStats& c : cameras) {
    if (!out.empty()) out += " | ";
    out += fmt::format("{} {:.1f} fps {:.1f} MB/s ring {}/{} written {} drops {} incomplete {}",
                       c.name, c.fps, c.mb_per_s, c.ring_fill, c.ring_capacity, c.frames_written,
                       c.dropped, c.frames_incomplete);
  }
  return out;
}

struct Recorder::CameraState {
  int index = 0;
  Camera* camera = nullptr;
  CameraSettings settings;
  std::string name;
  int cv_type = CV_8UC1;
  int bytes_per_pixel = 1;
  size_t frame_bytes = 0;

  struct Slot {
    // kRawAlignment-aligned, the writer's raw_stride bytes (or frame_bytes for image files):
    // the raw container writes the slot itself, with O_DIRECT, no copy.
    std::unique_ptr<uint8_t, void (*)(void*)> data{nullptr, &std::free};
    FrameRecord record;
    // The gap before it is a re-match to a later group (no frame was lost): no drop flag.
    bool regrouped = false;
  };
  // The ring: slots_[head_ .. head_+count_) hold frames waiting for the writer.
  std::vector<Slot> slots;
  std::mutex mutex;
  std::condition_variable not_empty;
  // The grab thread wakes the writer once this many frames wait (frames of about
  // kWriterWakeSeconds), not for each one: fewer context switches on cores the camera's
  // sender may share (512x512 at 250 fps over loopback: 4.0 a frame, was 5.6). The writer also
  // looks every kWriterPoll, so a slow camera's frames never wait longer than that.
  int write_batch = 1;
  int head = 0;
  int count = 0;
  bool grab_done = false;  // no more frames will enter the ring

  FrameIdTracker tracker;
  // Added to the tracker's index gives the frame group (one camera, software trigger).
  int64_t group_offset = 0;
  // Under `mutex`: whether the camera's groups are decided (time matching: it has joined);
  // frames waiting for the FrameGrouper's decision, with their pixels in held_data
  // (kAlignFrames + 1 buffers preallocated for time matching).
  bool aligned = false;
  std::deque<HeldFrame> held;
  std::vector<std::vector<uint8_t>> held_data;
  std::vector<int> free_buffers;  // of held_data
  std::atomic<int64_t> last_index{-1};  // highest frame index placed (written or not)
  std::atomic<bool> writer_done{false};
  std::atomic<bool> grab_finished{false};

  // Stats, under `mutex`.
  CameraRecordStats stats;
  int64_t last_written_index = -1;
  int64_t prev_written = 0;
  int64_t prev_bytes = 0;
};

Recorder::Recorder(std::vector<Camera*> cameras, std::vector<CameraSettings> settings,
                   RecorderOptions options)
    : options_(std::move(options)) {
  const std::string problem = options_.Check();
  if (!problem.empty()) throw std::invalid_argument(problem);
  if (cameras.empty()) throw std::invalid_argument("Recorder: no cameras");
  if (settings.size() != cameras.size())
    throw std::invalid_argument(fmt::format("Recorder: {} cameras but {} settings",
                                            cameras.size(), settings.size()));
  if (!options_.camera_names.empty() && options_.camera_names.size() != cameras.size())
    throw std::invalid_argument(fmt::format("Recorder: {} cameras but {} camera_names",
                                            cameras.size(), options_.camera_names.size()));
  for (size_t i = 0; i < cameras.size(); ++i) {
    auto cam = std::make_unique<CameraState>();
    cam->index = int(i);
    cam->camera = cameras[i];
    cam->settings = settings[i];
    cam->name = options_.camera_names.empty() ? fmt::format("cam{}", i) : options_.camera_names[i];
    cam->tracker = FrameIdTracker(cameras[i]->frame_id_period());
    std::string stored;
    int bit_depth = 0;
    if (!StorageFormat(cam->settings.pixel_format, &stored, &bit_depth, &cam->bytes_per_pixel))
      throw std::runtime_error(fmt::format(
          "camera '{}': pixel format '{}' cannot be recorded (expected Mono8, Mono10, Mono12, "
          "Mono14 or Mono16)",
          cameras[i]->description().id, cam->settings.pixel_format));
    cam->cv_type = cam->bytes_per_pixel == 1 ? CV_8UC1 : CV_16UC1;
    if (cam->settings.width <= 0 || cam->settings.height <= 0)
      throw std::invalid_argument(fmt::format("camera '{}': size {}x{} (configure it first)",
                                              cameras[i]->description().id, cam->settings.width,
                                              cam->settings.height));
    cam->frame_bytes =
        size_t(cam->settings.width) * size_t(cam->settings.height) * size_t(cam->bytes_per_pixel);
    cam->stats.name = cam->name;
    cam->stats.id = cameras[i]->description().id;
    cams_.push_back(std::move(cam));
  }
}

Recorder::~Recorder() = default;

void Recorder::SetError(CameraState* cam, const std::string& message) {
  {
    std::lock_guard<std::mutex> lock(error_mutex_);
    if (first_error_.empty()) first_error_ = message;
  }
  if (cam) {
    std::lock_guard<std::mutex> lock(cam->mutex);
    if (cam->stats.error.empty()) cam->stats.error = message;
  }
  abort_ = true;
  for (auto& c : cams_) c->not_empty.notify_all();
}

bool Recorder::MatchByTime() const {
  return cams_.size() > 1 && options_.trigger != TriggerMode::kSoftware && group_period_ns_ > 0.0;
}

int64_t Recorder::GroupOffsetCandidate(int64_t index) const {
  if (cams_.size() == 1) return -index;
  // Software trigger: the frame answers the group being fired (the trigger thread fires group
  // g+1 only after every camera delivered g or timed out).
  if (options_.trigger == TriggerMode::kSoftware) return group_firing_.load() - index;
  // Free run / hardware with no known frame rate: every camera's first frame is group 0.
  return -index;
}

void Recorder::SetGroupOffset(CameraState& cam, int64_t offset, int64_t first_group) {
  cam.aligned = true;
  cam.group_offset = offset;
  cam.stats.first_group = std::max<int64_t>(0, first_group);
  // A late camera's first group is where it joined, not a drop: the groups before it are
  // incomplete in the recording (it has no frame there), nothing is misaligned.
  cam.last_written_index = std::max<int64_t>(-1, first_group - 1);
}

bool Recorder::PlaceDecided(CameraState& cam, std::unique_lock<std::mutex>& lock,
                            const std::vector<GroupDecision>& decisions, int64_t regroups) {
  cam.stats.regroups = regroups;
  for (const GroupDecision& d : decisions) {
    HeldFrame& h = cam.held.front();
    assert(h.index == d.index);
    if (!cam.aligned) {
      SetGroupOffset(cam, d.group - d.index, d.group);
      if (d.group > 0)
        spdlog::info("camera '{}' joined the recording at group {} (matched on its first {} "
                     "frames' timestamps)",
                     cam.camera->description().id, d.group, kAlignFrames);
    }
    h.offset = d.group - d.index;
    h.regrouped = d.moved_later;
    h.off_schedule = d.off_schedule;
    if (PlaceOldestHeld(cam, lock)) return true;
  }
  return false;
}

bool Recorder::PlaceFrame(CameraState& cam, std::unique_lock<std::mutex>& lock,
                          const HeldFrame& h, const uint8_t* data) {
  const int64_t group = h.index + h.offset;
  if (group < 0) {  // before group 0 (this camera delivered before the first group's time)
    cam.stats.before_start++;
    return false;
  }
  if (group <= cam.last_index) {
    // Moved to an earlier group (this camera ran faster than the reference): its group
    // already has this camera's frame.
    cam.stats.unmatched++;
    return false;
  }
  cam.stats.dropped += h.dropped_before;
  const int64_t limit = frames_limit_;
  if (group >= limit) {  // free run: the camera is past the last frame we want
    cam.last_index = group;
    return true;
  }
  cam.stats.last_frame_id = h.frame_id;
  if (h.bad) cam.stats.frames_incomplete++;
  if (!h.size_ok || (h.bad && !options_.write_incomplete)) {
    if (!h.bad) cam.stats.frames_incomplete++;  // a "good" buffer of the wrong shape
    cam.stats.incomplete_skipped++;
  } else if (cam.count == int(cam.slots.size())) {
    cam.stats.ring_overflows++;
    cam.stats.dropped++;
  } else {
    CameraState::Slot& slot = cam.slots[(cam.head + cam.count) % int(cam.slots.size())];
    lock.unlock();  // the copy needs no lock: the writer never touches slots past count
    std::memcpy(slot.data.get(), data, cam.frame_bytes);
    slot.record = FrameRecord();
    slot.record.frame_index = group;
    slot.record.timestamp_ns =
        int64_t(options_.timestamp_source == "device" ? h.device_ns : h.host_ns);
    slot.record.flags = (h.bad ? kFrameIncomplete : kFrameOk) |
                        (h.off_schedule ? kFrameOffSchedule : kFrameOk);
    slot.regrouped = h.regrouped;
    lock.lock();
    if (h.off_schedule) cam.stats.off_schedule++;
    cam.count++;
    cam.stats.ring_high_water = std::max(cam.stats.ring_high_water, cam.count);
    if (cam.count >= cam.write_batch) cam.not_empty.notify_one();
  }
  lock.unlock();
  cam.last_index = group;
  {
    std::lock_guard<std::mutex> plock(progress_mutex_);
  }
  progress_.notify_all();
  lock.lock();
  return group == limit - 1;
}

void Recorder::HoldFrame(CameraState& cam, HeldFrame h, const uint8_t* data) {
  h.buffer = cam.free_buffers.back();
  cam.free_buffers.pop_back();
  if (h.size_ok) std::memcpy(cam.held_data[size_t(h.buffer)].data(), data, cam.frame_bytes);
  cam.held.push_back(h);
}

bool Recorder::PlaceOldestHeld(CameraState& cam, std::unique_lock<std::mutex>& lock) {
  const HeldFrame h = cam.held.front();
  cam.held.pop_front();
  const bool stop = PlaceFrame(cam, lock, h, cam.held_data[size_t(h.buffer)].data());
  cam.free_buffers.push_back(h.buffer);
  return stop;
}

void Recorder::GrabLoop(CameraState& cam) {
  const bool software = options_.trigger == TriggerMode::kSoftware;
  bool reached_end = false;  // time matching: a frame past the last group was placed
  auto last_frame_time = Clock::now();
  try {
    while (!abort_ && !stop_requested_) {
      Frame f;
      if (!cam.camera->PopFrame(&f, 100000)) {
        const auto idle = Clock::now() - last_frame_time;
        // Software trigger: the trigger thread decides when a group is late; we only give up
        // once it has fired everything and a full group timeout has passed.
        if (software) {
          if (groups_triggered_ >= frames_limit_ &&
              idle > std::chrono::milliseconds(options_.group_timeout_ms))
            break;
        } else if (idle > std::chrono::milliseconds(options_.stall_timeout_ms)) {
          throw std::runtime_error(fmt::format(
              "camera '{}': no frame for {} ms (the stream stalled: camera disconnected, "
              "powered off or no longer triggered?)",
              cam.camera->description().id, options_.stall_timeout_ms));
        }
        continue;
      }
      last_frame_time = Clock::now();
      // The backend's buffer goes back to its pool on every path out of this iteration.
      struct Requeuer {
        Camera* camera;
        Frame* frame;
        ~Requeuer() { camera->Requeue(frame); }
      } requeuer{cam.camera, &f};

      const FrameIdTracker::Result r = cam.tracker.Next(f.frame_id);
      std::unique_lock<std::mutex> lock(cam.mutex);
      cam.stats.frames_received++;
      if (r.kind != FrameIdTracker::Result::kNext) {
        cam.stats.duplicates++;
        continue;
      }
      if (r.index == 0) cam.stats.first_frame_id = f.frame_id;
      HeldFrame h;
      h.index = r.index;
      h.frame_id = f.frame_id;
      h.host_ns = f.host_timestamp_ns;
      h.device_ns = f.device_timestamp_ns;
      h.dropped_before = r.dropped_before;
      h.bad = f.status != BufferStatus::kOk;
      h.size_ok = f.data && f.width == cam.settings.width && f.height == cam.settings.height &&
                  f.bytes_per_pixel == cam.bytes_per_pixel && f.size >= cam.frame_bytes;
      if (!MatchByTime()) {  // one camera, software trigger, or no frame rate known
        if (!cam.aligned) {
          const int64_t offset = GroupOffsetCandidate(r.index);
          SetGroupOffset(cam, offset, r.index + offset);
        }
        h.offset = cam.group_offset;
        if (PlaceFrame(cam, lock, h, f.data)) break;
        continue;
      }
      // Free run / hardware: the FrameGrouper decides each frame's group from the camera's
      // schedule (frame_grouper.hpp); it holds kAlignFrames frames undecided (a joining camera,
      // a schedule shift being confirmed), so the frames wait here with their pixels.
      HoldFrame(cam, h, f.data);
      lock.unlock();
      std::vector<GroupDecision> decided;
      int64_t regroups = 0;
      {
        std::lock_guard<std::mutex> group_lock(group_mutex_);
        decided = grouper_->Add(cam.index, r.index, int64_t(f.host_timestamp_ns));
        regroups = grouper_->regroups(cam.index);
      }
      lock.lock();
      if (PlaceDecided(cam, lock, decided, regroups)) {
        reached_end = true;
        break;
      }
    }
  } catch (const std::exception& e) {
    SetError(&cam, e.what());
  }
  // Frames held for matching when the recording ended are placed with what was matched
  // (unless the camera is past its last group: then the rest is later still).
  if (grouper_ && !reached_end) {
    std::vector<GroupDecision> decided;
    int64_t regroups = 0;
    {
      std::lock_guard<std::mutex> group_lock(group_mutex_);
      decided = grouper_->Flush(cam.index);
      regroups = grouper_->regroups(cam.index);
    }
    std::unique_lock<std::mutex> lock(cam.mutex);
    PlaceDecided(cam, lock, decided, regroups);
  }
  // Free run: stop this camera now rather than when every camera is done, or its stream keeps
  // filling buffers nobody pops and counts underruns that are not losses. (Software trigger:
  // the trigger thread may still address it; Run() stops it after joining that thread.)
  if (!software) {
    try {
      cam.camera->Stop();
    } catch (const std::exception& e) {
      SetError(&cam, e.what());
    }
  }
  {
    std::lock_guard<std::mutex> lock(cam.mutex);
    cam.grab_done = true;
  }
  cam.not_empty.notify_all();
  cam.grab_finished = true;
  progress_.notify_all();
}

void Recorder::WriteLoop(CameraState& cam) {
  // Frames waiting in the ring are written as one durability group (RecordingWriter::
  // WriteFrames: two flushes per group instead of three per frame), so a writer that falls
  // behind catches up in larger groups rather than losing frames to a full ring. Bounded so the
  // index trails the images by little.
  constexpr int kMaxGroup = 32;
  const bool raw = writer_->storage() == FrameStorage::kRawContainer;
  std::vector<FrameRecord> records;
  std::vector<cv::Mat> images;
  std::vector<const uint8_t*> blocks;
  try {
    while (true) {
      std::unique_lock<std::mutex> lock(cam.mutex);
      // On an error elsewhere (a camera gone, another camera's disk error) the grab thread stops
      // and this writer still drains the ring: frames that reached the host are kept. Only this
      // writer's own failure (it throws) ends it early.
      cam.not_empty.wait_for(lock, kWriterPoll,
                             [&] { return cam.count >= cam.write_batch || cam.grab_done; });
      if (cam.count == 0) {
        if (cam.grab_done) break;
        continue;
      }
      const int n = std::min(cam.count, kMaxGroup);
      records.clear();
      images.clear();
      blocks.clear();
      int64_t previous = cam.last_written_index;
      for (int i = 0; i < n; ++i) {
        CameraState::Slot& slot = cam.slots[(cam.head + i) % int(cam.slots.size())];
        // A gap in the written indices is a frame lost anywhere upstream (transport, no backend
        // buffer, full ring, skipped incomplete buffer).
        if (slot.record.frame_index != previous + 1 && !slot.regrouped)
          slot.record.flags |= kFrameDropBefore;
        previous = slot.record.frame_index;
        records.push_back(slot.record);
        if (raw)
          blocks.push_back(slot.data.get());
        else
          images.emplace_back(cam.settings.height, cam.settings.width, cam.cv_type,
                              slot.data.get());
      }
      lock.unlock();  // the grab thread only fills slots past head + count
      size_t committed = 0;
      std::exception_ptr failure;
      try {
        committed = raw ? writer_->WriteRawFrames(cam.index, records, blocks)
                        : writer_->WriteFrames(cam.index, records, images);
      } catch (...) {
        failure = std::current_exception();
        const int64_t last = writer_->last_frame_index(cam.index);
        while (committed < records.size() && records[committed].frame_index <= last) ++committed;
      }
      const int64_t indexed = writer_->frames_committed(cam.index);
      lock.lock();
      if (committed > 0) cam.last_written_index = records[committed - 1].frame_index;
      // What is in index.csv (the raw container commits every 100 ms or so).
      cam.stats.frames_written = indexed;
      cam.stats.bytes_written = indexed * int64_t(cam.frame_bytes);
      cam.head = (cam.head + int(committed)) % int(cam.slots.size());
      cam.count -= int(committed);
      lock.unlock();
      if (failure) std::rethrow_exception(failure);
    }
    writer_->Commit(cam.index);
  } catch (const std::exception& e) {
    SetError(&cam, fmt::format("camera '{}': {}", cam.name, e.what()));
  }
  {
    std::lock_guard<std::mutex> lock(cam.mutex);
    cam.stats.frames_written = writer_->frames_committed(cam.index);
    cam.stats.bytes_written = cam.stats.frames_written * int64_t(cam.frame_bytes);
  }
  cam.writer_done = true;
}

void Recorder::TriggerLoop() {
  const auto period = options_.trigger_rate_hz > 0
                          ? std::chrono::nanoseconds(int64_t(1e9 / options_.trigger_rate_hz))
                          : std::chrono::nanoseconds(0);
  auto next_fire = Clock::now();
  for (int64_t g = 0; g < frames_limit_ && !abort_ && !stop_requested_; ++g) {
    if (period.count() > 0) {
      std::this_thread::sleep_until(next_fire);
      next_fire += period;
    }
    if (duration_reached_) {  // the recording ends with the groups fired so far
      frames_limit_ = g;
      break;
    }
    group_firing_ = g;
    for (auto& cam : cams_) {
      if (cam->grab_finished) continue;
      try {
        cam->camera->SoftwareTrigger();
      } catch (const std::exception& e) {
        SetError(cam.get(), e.what());
        return;
      }
    }
    groups_triggered_ = g + 1;
    // Wait (bounded) until every camera has placed a frame of this group.
    const auto deadline = Clock::now() + std::chrono::milliseconds(options_.group_timeout_ms);
    std::unique_lock<std::mutex> lock(progress_mutex_);
    const bool all = progress_.wait_until(lock, deadline, [&] {
      if (abort_ || stop_requested_) return true;
      for (auto& cam : cams_)
        if (cam->last_index < g && !cam->grab_finished) return false;
      return true;
    });
    lock.unlock();
    if (!all) {
      for (auto& cam : cams_)
        if (cam->last_index < g && !cam->grab_finished) {
          std::lock_guard<std::mutex> clock(cam->mutex);
          cam->stats.trigger_timeouts++;
        }
    }
  }
  groups_triggered_ = frames_limit_.load();  // let grab threads time out even after an early stop
}

RecorderStats Recorder::Snapshot(double interval_s) {
  RecorderStats s;
  s.elapsed_s = double(RealtimeNs() - start_ns_) * 1e-9;
  s.groups_triggered = groups_triggered_;
  for (auto& cam : cams_) {
    CameraRecordStats c;
    {
      std::lock_guard<std::mutex> lock(cam->mutex);
      cam->stats.ring_fill = cam->count;
      cam->stats.ring_capacity = int(cam->slots.size());
      if (interval_s > 0) {
        cam->stats.fps = double(cam->stats.frames_written - cam->prev_written) / interval_s;
        cam->stats.mb_per_s = double(cam->stats.bytes_written - cam->prev_bytes) / interval_s * 1e-6;
        cam->prev_written = cam->stats.frames_written;
        cam->prev_bytes = cam->stats.bytes_written;
      }
      c = cam->stats;
    }
    c.stream = cam->camera->counters();
    s.cameras.push_back(c);
  }
  {
    std::lock_guard<std::mutex> lock(error_mutex_);
    s.error = first_error_;
  }
  return s;
}

double Recorder::GroupRate() const {
  double rate = 0.0;
  if (options_.trigger == TriggerMode::kSoftware && options_.trigger_rate_hz > 0)
    rate = options_.trigger_rate_hz;
  else if (options_.trigger == TriggerMode::kHardware && options_.trigger_rate_hz > 0)
    rate = options_.trigger_rate_hz;  // the trigger box's rate, as the caller knows it
  else if (options_.trigger == TriggerMode::kFreeRun && cams_[0]->settings.frame_rate_hz)
    rate = *cams_[0]->settings.frame_rate_hz;
  if (!(rate > 0)) rate = options_.nominal_frame_rate_hz;
  if (!(rate > 0) && cams_[0]->settings.frame_rate_hz) rate = *cams_[0]->settings.frame_rate_hz;
  return rate;
}

RecordingInfo Recorder::PlanRecording() {
  RecordingInfo info;
  info.trigger_mode = TriggerModeName(options_.trigger);
  double rate = GroupRate();
  // Free run / hardware: the period that late cameras' first frames are matched with (none
  // when no rate is known).
  group_period_ns_ = rate > 0 ? 1e9 / rate : 0.0;
  if (MatchByTime()) {
    FrameGrouperOptions go;
    go.period_ns = group_period_ns_;
    go.confirm_frames = kAlignFrames;
    grouper_ = std::make_unique<FrameGrouper>(int(cams_.size()), go);
  }
  if (cams_.size() > 1 && options_.trigger != TriggerMode::kSoftware && !(rate > 0))
    spdlog::warn("no frame rate known: every camera's first frame is put in group 0, not matched "
                 "by time (set frame_rate_hz, or the trigger rate, to align cameras that start at "
                 "different times)");
  if (!(rate > 0)) rate = 1.0;  // unknown: recording.yaml needs a positive value
  info.frame_rate_hz = rate;
  frames_limit_ = options_.frames;
  info.quantity = "intensity";
  start_ns_ = RealtimeNs();
  info.start_time_ns = start_ns_;
  for (auto& cam : cams_) {
    RecordingCamera rc;
    rc.name = cam->name;
    rc.width = cam->settings.width;
    rc.height = cam->settings.height;
    int bytes = 0;
    StorageFormat(cam->settings.pixel_format, &rc.pixel_format, &rc.bit_depth, &bytes);
    const CameraDescription& d = cam->camera->description();
    rc.notes = fmt::format("id {}; {} {} {} serial {}; camera pixel format {}; timestamp_ns: {}",
                           d.id, d.protocol, d.vendor, d.model, d.serial,
                           cam->settings.pixel_format,
                           options_.timestamp_source == "host"
                               ? "host CLOCK_REALTIME at buffer completion"
                               : "device clock");
    info.cameras.push_back(rc);
  }
  return info;
}

void Recorder::AllocateRing(CameraState& cam) {
  double fps = 100.0;
  // Software / hardware trigger: the camera's free-run rate says nothing about the group rate.
  if (options_.trigger != TriggerMode::kFreeRun) {
    if (options_.trigger_rate_hz > 0)
      fps = options_.trigger_rate_hz;
    else if (options_.nominal_frame_rate_hz > 0)
      fps = options_.nominal_frame_rate_hz;
  } else if (cam.settings.frame_rate_hz && *cam.settings.frame_rate_hz > 0) {
    fps = *cam.settings.frame_rate_hz;
  }
  int slots = options_.ring_slots > 0 ? options_.ring_slots
                                      : std::max(16, int(std::ceil(options_.ring_seconds * fps)));
  if (options_.ring_slots == 0) {
    const size_t fit = std::max<size_t>(4, options_.ring_max_bytes / cam.frame_bytes);
    slots = int(std::min<size_t>(size_t(slots), fit));
  }
  cam.slots.resize(size_t(slots));
  const size_t slot_bytes =
      options_.storage == FrameStorage::kRawContainer
          ? writer_->raw_stride(cam.index)
          : (cam.frame_bytes + kRawAlignment - 1) / kRawAlignment * kRawAlignment;
  for (auto& slot : cam.slots) {
    slot.data.reset(static_cast<uint8_t*>(std::aligned_alloc(kRawAlignment, slot_bytes)));
    if (!slot.data) throw std::bad_alloc();
    std::memset(slot.data.get(), 0, slot_bytes);  // touch: no page faults later; zero padding
  }
  cam.stats.ring_capacity = slots;
  cam.write_batch = std::clamp(int(kWriterWakeSeconds * fps), 1, std::max(1, slots / 4));
  if (MatchByTime()) {
    cam.held_data.assign(kAlignFrames + 1, std::vector<uint8_t>(cam.frame_bytes));
    for (int b = 0; b <= kAlignFrames; ++b) cam.free_buffers.push_back(b);
  }
}

void Recorder::StartCameras() {
  size_t started = 0;
  try {
    for (; started < cams_.size(); ++started) cams_[started]->camera->Start();
  } catch (...) {
    for (size_t i = 0; i < started; ++i) {
      try {
        cams_[i]->camera->Stop();
      } catch (const std::exception& e) {
        spdlog::warn("{}", e.what());
      }
    }
    throw;
  }
}

void Recorder::EndAtDuration() {
  duration_reached_ = true;
  if (options_.trigger == TriggerMode::kSoftware) return;  // the trigger thread stops firing
  // End on a common group: every camera records up to the highest group any reached.
  int64_t highest = -1;
  for (auto& cam : cams_) highest = std::max<int64_t>(highest, cam->last_index);
  if (highest < 0)
    stop_requested_ = true;  // nothing arrived at all
  else
    frames_limit_ = std::min<int64_t>(frames_limit_, highest + 1);
}

void Recorder::Supervise() {
  const auto started_at = Clock::now();
  auto last_stats = started_at;
  while (true) {
    bool all_done = true;
    for (auto& cam : cams_) all_done = all_done && cam->writer_done && cam->grab_finished;
    if (all_done) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (options_.duration_s > 0 && !duration_reached_ &&
        std::chrono::duration<double>(Clock::now() - started_at).count() >= options_.duration_s)
      EndAtDuration();
    const double since = std::chrono::duration<double>(Clock::now() - last_stats).count();
    if (since >= options_.stats_interval_s) {
      last_stats = Clock::now();
      const RecorderStats s = Snapshot(since);
      if (options_.on_stats) options_.on_stats(s);
    }
  }
}

RecorderStats Recorder::Run() {
  // The recording first: refusing an existing one must happen before a camera starts.
  writer_ = std::make_unique<RecordingWriter>(options_.out_dir, PlanRecording(), options_.storage);
  // Preallocate every ring before any camera starts.
  for (auto& cam : cams_) AllocateRing(*cam);
  StartCameras();

  std::vector<std::thread> threads;
  for (auto& cam : cams_) threads.emplace_back([this, c = cam.get()] { WriteLoop(*c); });
  for (auto& cam : cams_) threads.emplace_back([this, c = cam.get()] { GrabLoop(*c); });
  std::thread trigger;
  if (options_.trigger == TriggerMode::kSoftware) trigger = std::thread([this] { TriggerLoop(); });
  Supervise();
  if (trigger.joinable()) {
    groups_triggered_ = frames_limit_.load();
    stop_requested_ = true;  // every camera is done: stop firing
    progress_.notify_all();
    trigger.join();
  }
  for (auto& t : threads) t.join();
  for (auto& cam : cams_) {
    try {
      cam->camera->Stop();
    } catch (const std::exception& e) {
      SetError(cam.get(), e.what());
    }
  }
  RecorderStats s = Snapshot(0.0);
  // Over the whole run for the final report.
  for (CameraRecordStats& c : s.cameras) {
    c.fps = s.elapsed_s > 0 ? double(c.frames_written) / s.elapsed_s : 0.0;
    c.mb_per_s = s.elapsed_s > 0 ? double(c.bytes_written) / s.elapsed_s * 1e-6 : 0.0;
  }
  s.finished = true;
  if (options_.on_stats) options_.on_stats(s);
  return s;
}

}  // namespace tomofluid::capture
