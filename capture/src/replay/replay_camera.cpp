// ReplayCamera: a FrameSource delivered through the Camera interface, paced or not.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <stdexcept>
#include <thread>
#include <tuple>

#include <fmt/format.h>

#include "tomofluid/capture/replay.hpp"

namespace tomofluid::capture {
namespace {

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

uint64_t RealtimeNowNs() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return uint64_t(ts.tv_sec) * 1000000000ull + uint64_t(ts.tv_nsec);
}

SettingResult Result(const std::string& name, const std::string& requested,
                     const std::string& actual, SettingStatus status,
                     const std::string& message = {}) {
  SettingResult r;
  r.name = name;
  r.requested = requested;
  r.actual = actual;
  r.status = status;
  r.message = message;
  return r;
}

}  // namespace

std::string ReplayOptions::Check() const {
  if (!(speed > 0.0) || !std::isfinite(speed))
    return fmt::format("ReplayOptions::speed = {}, expected > 0 (1 = real time)", speed);
  if (first < 0) return fmt::format("ReplayOptions::first = {}, expected >= 0", first);
  return {};
}

ReplayCamera::ReplayCamera(std::unique_ptr<FrameSource> source, ReplayOptions options)
    : source_(std::move(source)), options_(options) {
  if (!source_) throw std::invalid_argument("ReplayCamera: no source");
  if (const std::string p = options_.Check(); !p.empty()) throw std::invalid_argument(p);
  const int64_t n = source_->num_frames();
  if (options_.first >= n)
    throw std::invalid_argument(fmt::format("{}: ReplayOptions::first = {}, but it has {} frames",
                                            source_->description(), options_.first, n));
  end_ = options_.count < 0 ? n : std::min(n, options_.first + options_.count);
  next_ = options_.first;
  description_.id = source_->description();
  description_.protocol = "Replay";
  description_.model = source_->camera().name;
  settings_ = NativeSettings();
  pace_hz_ = options_.as_fast_as_possible ? 0.0 : source_->frame_rate_hz() * options_.speed;
}

ReplayCamera::~ReplayCamera() { Stop(); }

CameraSettings ReplayCamera::NativeSettings() const {
  const RecordingCamera& c = source_->camera();
  CameraSettings s;
  if (c.pixel_format == "Mono16")
    s.pixel_format = c.bit_depth >= 10 ? fmt::format("Mono{}", c.bit_depth) : "Mono16";
  else
    s.pixel_format = c.pixel_format;
  s.width = c.width;
  s.height = c.height;
  s.frame_rate_hz = source_->frame_rate_hz();
  return s;
}

ConfigureResult ReplayCamera::Configure(const CameraSettings& wanted) {
  if (started_) throw std::runtime_error(fmt::format("camera '{}': Configure while started",
                                                     description_.id));
  ConfigureResult r;
  const CameraSettings native = NativeSettings();
  const auto add = [&](SettingResult s) { r.Add(std::move(s)); };
  const char* fixed = "a replay delivers the recorded images unchanged";
  add(Result("pixel_format", wanted.pixel_format, native.pixel_format,
             wanted.pixel_format == native.pixel_format ? SettingStatus::kValid
                                                        : SettingStatus::kInvalid,
             wanted.pixel_format == native.pixel_format ? "" : fixed));
  for (const auto& [name, asked, have] :
       {std::tuple<const char*, int, int>{"width", wanted.width, native.width},
        {"height", wanted.height, native.height}}) {
    const bool ok = asked == 0 || asked == have;
    add(Result(name, std::to_string(asked), std::to_string(have),
               ok ? SettingStatus::kValid : SettingStatus::kInvalid, ok ? "" : fixed));
  }
  if (wanted.offset_x != 0 || wanted.offset_y != 0)
    add(Result("offset", fmt::format("{},{}", wanted.offset_x, wanted.offset_y), "0,0",
               SettingStatus::kInvalid, fixed));
  if (wanted.exposure_us)
    add(Result("exposure_us", fmt::format("{}", *wanted.exposure_us), "", SettingStatus::kInvalid,
               fixed));
  if (wanted.gain)
    add(Result("gain", fmt::format("{}", *wanted.gain), "", SettingStatus::kInvalid, fixed));
  if (wanted.packet_size != 0)
    add(Result("packet_size", std::to_string(wanted.packet_size), "0", SettingStatus::kInvalid,
               "a replay has no network stream"));
  if (wanted.trigger == TriggerMode::kHardware)
    add(Result("trigger", "hardware", TriggerModeName(TriggerMode::kFreeRun),
               SettingStatus::kInvalid, "a replay has no trigger input"));
  if (const std::string p = wanted.Check(); !p.empty())
    add(Result("settings", "", "", SettingStatus::kInvalid, p));

  settings_ = native;
  settings_.trigger = wanted.trigger;
  settings_.num_buffers = std::max(2, wanted.num_buffers);
  if (wanted.frame_rate_hz && *wanted.frame_rate_hz > 0) {
    pace_hz_ = *wanted.frame_rate_hz;
    settings_.frame_rate_hz = wanted.frame_rate_hz;
    add(Result("frame_rate_hz", fmt::format("{}", *wanted.frame_rate_hz),
               fmt::format("{}", pace_hz_), SettingStatus::kValid));
  }
  r.actual = settings_;
  return r;
}

void ReplayCamera::Start() {
  if (started_) return;
  pool_.assign(size_t(std::max(2, settings_.num_buffers)), Buffer{});
  {
    std::lock_guard<std::mutex> lock(mutex_);
    triggers_ = 0;
  }
  delivered_ = 0;
  start_steady_ns_ = SteadyNowNs();
  started_ = true;
}

void ReplayCamera::Stop() {
  if (!started_) return;
  started_ = false;
  trigger_cv_.notify_all();
  pool_.clear();
}

void ReplayCamera::SoftwareTrigger() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++triggers_;
  }
  trigger_cv_.notify_all();
}

bool ReplayCamera::PopFrame(Frame* frame, int64_t timeout_us) {
  if (!started_)
    throw std::runtime_error(fmt::format("camera '{}': PopFrame before Start", description_.id));
  const auto timeout = std::chrono::microseconds(std::max<int64_t>(0, timeout_us));
  if (finished()) {
    // No end of stream in the Camera interface: behave as a camera that delivers nothing.
    std::unique_lock<std::mutex> lock(mutex_);
    trigger_cv_.wait_for(lock, timeout, [&] { return !started_; });
    return false;
  }
  Buffer* buffer = nullptr;
  for (Buffer& b : pool_)
    if (!b.lent) {
      buffer = &b;
      break;
    }
  if (!buffer) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++counters_.underruns;
    return false;
  }
  if (settings_.trigger == TriggerMode::kSoftware) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!trigger_cv_.wait_for(lock, timeout, [&] { return triggers_ > 0 || !started_; }) ||
        !started_)
      return false;
    --triggers_;
  } else if (pace_hz_ > 0) {
    const int64_t due =
        start_steady_ns_ + int64_t(std::llround(double(delivered_) * 1e9 / pace_hz_));
    const int64_t wait_ns = due - SteadyNowNs();
    if (wait_ns > int64_t(timeout.count()) * 1000) {
      std::this_thread::sleep_for(timeout);
      return false;
    }
    if (wait_ns > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait_ns));
  }
  buffer->frame = source_->Read(next_);
  const SourceFrame& s = buffer->frame;
  const bool incomplete = (s.flags & kFrameIncomplete) != 0;
  buffer->lent = true;
  ++next_;
  ++delivered_;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (incomplete) ++counters_.failed;
    else ++counters_.completed;
  }
  frame->frame_id = uint64_t(s.frame_index);
  frame->device_timestamp_ns = uint64_t(std::max<int64_t>(0, s.timestamp_ns));
  frame->host_timestamp_ns = RealtimeNowNs();
  frame->status = incomplete ? BufferStatus::kMissingPackets : BufferStatus::kOk;
  frame->width = s.image.cols;
  frame->height = s.image.rows;
  frame->pixel_format = settings_.pixel_format;
  frame->bytes_per_pixel = int(s.image.elemSize());
  frame->data = s.image.ptr<uint8_t>();
  frame->size = s.image.total() * s.image.elemSize();
  frame->token = buffer;
  return true;
}

void ReplayCamera::Requeue(Frame* frame) {
  if (!frame || !frame->token) return;
  auto* buffer = static_cast<Buffer*>(frame->token);
  buffer->lent = false;
  buffer->frame.image.release();
  frame->token = nullptr;
  frame->data = nullptr;
}

StreamCounters ReplayCamera::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counters_;
}

}  // namespace tomofluid::capture
