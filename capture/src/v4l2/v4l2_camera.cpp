// V4L2 backend: mmap streaming behind the V4l2Device seam (tomofluid/capture/v4l2.hpp).
//
// The backend itself needs only the kernel's <linux/videodev2.h>, so it is compiled in every
// build (the scripted-device tests run without libv4l2); only SystemV4l2Device needs libv4l2.
#include "tomofluid/capture/v4l2.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/mman.h>
#include <unistd.h>

#ifdef TOMOFLUID_WITH_V4L2
#include <libv4l2.h>
#endif

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace tomofluid::capture::v4l2 {
namespace {

// V4L2 sequence numbers are 32-bit; frame ids are sequence + 1, so they run 1..2^32.
constexpr uint64_t kFrameIdPeriod = uint64_t(1) << 32;
// S_FMT with a size beyond any sensor: drivers must clamp to the nearest size they support,
// which is how "as large as the device allows" (width/height 0) is asked for.
constexpr uint32_t kLargestSize = 65535;

std::string FourccText(uint32_t f) {
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char c = char((f >> (8 * i)) & 0xff);
    s += (c >= 32 && c < 127) ? c : '?';
  }
  return s;
}

// The driver formats that give a GenICam pixel format, in order of preference.
std::vector<uint32_t> SourceFormats(const std::string& pixel_format) {
  if (pixel_format == "Mono8") return {V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_YUYV};
  if (pixel_format == "Mono10") return {V4L2_PIX_FMT_Y10};
  if (pixel_format == "Mono12") return {V4L2_PIX_FMT_Y12};
  if (pixel_format == "Mono16") return {V4L2_PIX_FMT_Y16};
  return {};
}

// Bytes per pixel in the driver's buffer (YUYV: 2, of which the first is luma).
int SourceBytesPerPixel(uint32_t fourcc) { return fourcc == V4L2_PIX_FMT_GREY ? 1 : 2; }
// Bytes per pixel delivered in Frame::data.
int OutputBytesPerPixel(uint32_t fourcc) {
  return fourcc == V4L2_PIX_FMT_GREY || fourcc == V4L2_PIX_FMT_YUYV ? 1 : 2;
}

int64_t ClockNs(clockid_t clock) {
  timespec ts{};
  clock_gettime(clock, &ts);
  return int64_t(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

bool SameValue(double asked, double got) {
  return std::abs(asked - got) <= 1e-6 * std::max(1.0, std::abs(asked));
}

// ioctl through the seam, retried on EINTR. Returns 0 or the errno value.
int Xioctl(V4l2Device& dev, int fd, unsigned long request, void* arg) {
  while (true) {
    if (dev.Ioctl(fd, request, arg) == 0) return 0;
    if (errno != EINTR) return errno;
  }
}

// "device vanished (...)" for ENODEV: what an unplugged USB camera answers to everything.
std::string ErrnoProblem(const std::string& what, int err) {
  if (err == ENODEV) return fmt::format("device vanished ({}: {})", what, std::strerror(err));
  return fmt::format("{}: {}", what, std::strerror(err));
}

uint32_t DeviceCaps(const v4l2_capability& cap) {
  return (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
}

std::string CapString(const uint8_t* s, size_t n) {
  const auto* c = reinterpret_cast<const char*>(s);
  return std::string(c, strnlen(c, n));
}

CameraDescription Describe(const std::string& path, const v4l2_capability& cap) {
  CameraDescription d;
  d.id = path;
  d.protocol = "V4L2";
  d.vendor = CapString(cap.driver, sizeof(cap.driver));
  d.model = CapString(cap.card, sizeof(cap.card));
  d.address = path;
  d.interface = CapString(cap.bus_info, sizeof(cap.bus_info));
  return d;
}

class V4l2Camera final : public Camera {
 public:
  V4l2Camera(std::unique_ptr<V4l2Device> dev, int fd, CameraDescription desc)
      : dev_(std::move(dev)), fd_(fd), desc_(std::move(desc)) {}

  ~V4l2Camera() override {
    try {
      Stop();
    } catch (const std::exception& e) {
      spdlog::warn("{}", e.what());
    }
    dev_->Close(fd_);
  }

  const CameraDescription& description() const override { return desc_; }
  uint64_t frame_id_period() const override { return kFrameIdPeriod; }
  ConfigureResult Configure(const CameraSettings& s) override;
  void Start() override;
  void Stop() override;
  void SoftwareTrigger() override {
    throw std::runtime_error(Who() + ": V4L2 devices free-run; there is no software trigger");
  }
  bool PopFrame(Frame* frame, int64_t timeout_us) override;
  void Requeue(Frame* frame) override;
  StreamCounters counters() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return counters_;
  }

 private:
  struct Buffer {
    uint32_t index = 0;
    void* start = nullptr;
    size_t length = 0;
    std::vector<uint8_t> converted;  // packed output when the driver's layout differs
    bool lent = false;
  };

  std::string Who() const { return fmt::format("camera '{}'", desc_.id); }
  [[noreturn]] void Fail(const std::string& what, int err) const {
    throw std::runtime_error(fmt::format("{}: {}", Who(), ErrnoProblem(what, err)));
  }
  bool NeedsConversion() const {
    return fourcc_ == V4L2_PIX_FMT_YUYV ||
           bytesperline_ != uint32_t(width_) * uint32_t(SourceBytesPerPixel(fourcc_));
  }
  // Bytes a complete frame occupies in the driver's buffer.
  size_t FrameBytesInBuffer() const {
    return size_t(bytesperline_) * size_t(height_ - 1) +
           size_t(width_) * size_t(SourceBytesPerPixel(fourcc_));
  }
  // Unmaps and frees the driver's buffers, ignoring errors (device gone, or unwinding a failure).
  void ReleaseBuffers();
  // The steps of Configure; each adds its settings' results to *result and fills its part of
  // result->actual.
  void ConfigureFormat(const CameraSettings& s, ConfigureResult* result);
  // The first candidate driver format the device takes (S_FMT) with its size; nullopt if none,
  // and *answers then says what each answered.
  std::optional<v4l2_format> NegotiateFormat(const CameraSettings& s,
                                             const std::vector<uint32_t>& candidates,
                                             std::string* answers);
  void ConfigureFrameRate(const CameraSettings& s, ConfigureResult* result);
  void ConfigureControls(const CameraSettings& s, ConfigureResult* result);
  // Sets an integer control to asked_value (in the setting's unit; `unit` is what one count of
  // the control is worth: exposure 100 µs, gain 1), clamped and rounded to its step; the value
  // it now holds, nullopt if refused.
  std::optional<double> SetControl(const char* name, uint32_t id, double asked_value,
                                   double unit, ConfigureResult* result);

  std::unique_ptr<V4l2Device> dev_;
  int fd_;
  CameraDescription desc_;
  // The negotiated format (Configure).
  uint32_t fourcc_ = 0;
  int width_ = 0, height_ = 0;
  uint32_t bytesperline_ = 0;
  std::string pixel_format_;
  int num_buffers_ = 32;
  // Streaming state (Start .. Stop), used by the popping thread only.
  std::vector<Buffer> buffers_;
  size_t lent_ = 0;  // buffers popped and not yet re-queued
  bool streaming_ = false;
  bool have_sequence_ = false;
  uint32_t last_sequence_ = 0;
  // Shared with counters() and Requeue's deferred error.
  mutable std::mutex mutex_;
  StreamCounters counters_;
  std::string pending_error_;
};

ConfigureResult V4l2Camera::Configure(const CameraSettings& s) {
  const std::string problem = s.Check();
  if (!problem.empty()) throw std::invalid_argument(fmt::format("{}: {}", Who(), problem));
  if (streaming_) throw std::runtime_error(Who() + ": Configure while acquiring (call Stop first)");
  ConfigureResult result;
  ConfigureFormat(s, &result);
  for (const auto& [name, value] : {std::pair<const char*, int>{"offset_x", s.offset_x},
                                    std::pair<const char*, int>{"offset_y", s.offset_y}}) {
    if (value != 0)
      result.Add({name, std::to_string(value), "0", SettingStatus::kInvalid,
                  "ROI offsets need the V4L2 selection API, which this backend does not use"});
    else
      result.Add({name, "0", "0", SettingStatus::kValid, ""});
  }
  ConfigureFrameRate(s, &result);
  ConfigureControls(s, &result);

  if (s.trigger != TriggerMode::kFreeRun)
    result.Add({"trigger", TriggerModeName(s.trigger), "free_run", SettingStatus::kInvalid,
                "V4L2 devices free-run; there is no software or hardware trigger"});
  else
    result.Add({"trigger", "free_run", "free_run", SettingStatus::kValid, ""});
  result.actual.trigger = TriggerMode::kFreeRun;
  if (s.packet_size > 0)
    result.Add({"packet_size", std::to_string(s.packet_size), "", SettingStatus::kInvalid,
                "not a GigE Vision camera"});
  result.actual.packet_size = 0;
  num_buffers_ = s.num_buffers;
  result.actual.num_buffers = s.num_buffers;
  return result;
}

std::optional<v4l2_format> V4l2Camera::NegotiateFormat(const CameraSettings& s,
                                                       const std::vector<uint32_t>& candidates,
                                                       std::string* answers) {
  for (uint32_t fourcc : candidates) {
    v4l2_format f{};
    f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    f.fmt.pix.width = s.width > 0 ? uint32_t(s.width) : kLargestSize;
    f.fmt.pix.height = s.height > 0 ? uint32_t(s.height) : kLargestSize;
    f.fmt.pix.pixelformat = fourcc;
    f.fmt.pix.field = V4L2_FIELD_NONE;
    const int err = Xioctl(*dev_, fd_, VIDIOC_S_FMT, &f);
    if (err == ENODEV || err == EBUSY) Fail("set format (VIDIOC_S_FMT)", err);
    if (err != 0) {
      *answers += fmt::format("{}{}: {}", answers->empty() ? "" : ", ", FourccText(fourcc),
                              std::strerror(err));
      continue;
    }
    if (f.fmt.pix.pixelformat == fourcc && f.fmt.pix.width > 0 && f.fmt.pix.height > 0) return f;
    *answers += fmt::format("{}{} -> {}", answers->empty() ? "" : ", ", FourccText(fourcc),
                            FourccText(f.fmt.pix.pixelformat));
  }
  return std::nullopt;
}

// Format and size in one S_FMT per candidate driver format.
void V4l2Camera::ConfigureFormat(const CameraSettings& s, ConfigureResult* result) {
  const std::vector<uint32_t> candidates = SourceFormats(s.pixel_format);
  std::string answers;
  const std::optional<v4l2_format> chosen = NegotiateFormat(s, candidates, &answers);
  if (!chosen) {
    std::string why = candidates.empty()
                          ? "the V4L2 backend records Mono8, Mono10, Mono12 or Mono16"
                          : fmt::format("the device offers none of the formats it maps from ({})",
                                        answers);
    result->Add({"pixel_format", s.pixel_format, "", SettingStatus::kInvalid, why});
    fourcc_ = 0;
    // Report the size the device holds now, so the caller sees something true.
    v4l2_format f{};
    f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    const int err = Xioctl(*dev_, fd_, VIDIOC_G_FMT, &f);
    if (err == ENODEV) Fail("read format (VIDIOC_G_FMT)", err);
    if (err == 0) {
      result->actual.width = int(f.fmt.pix.width);
      result->actual.height = int(f.fmt.pix.height);
    }
    return;
  }
  fourcc_ = chosen->fmt.pix.pixelformat;
  width_ = int(chosen->fmt.pix.width);
  height_ = int(chosen->fmt.pix.height);
  bytesperline_ = chosen->fmt.pix.bytesperline;
  if (bytesperline_ < uint32_t(width_) * uint32_t(SourceBytesPerPixel(fourcc_)))
    bytesperline_ = uint32_t(width_) * uint32_t(SourceBytesPerPixel(fourcc_));
  pixel_format_ = s.pixel_format;
  if (fourcc_ == V4L2_PIX_FMT_YUYV)
    spdlog::info("{}: no GREY format; recording the luma of YUYV as Mono8", Who());
  result->Add({"pixel_format", s.pixel_format, s.pixel_format, SettingStatus::kValid, ""});
  auto size_item = [&](const char* name, int asked, int got) {
    if (asked == 0) {
      result->Add({name, "max", std::to_string(got), SettingStatus::kValid, ""});
      return;
    }
    result->Add({name, std::to_string(asked), std::to_string(got),
                 asked == got ? SettingStatus::kValid : SettingStatus::kAdjusted,
                 asked == got ? "" : "the driver's nearest size"});
  };
  size_item("width", s.width, width_);
  size_item("height", s.height, height_);
  result->actual.width = width_;
  result->actual.height = height_;
  result->actual.pixel_format = pixel_format_;
}

// Frame rate: the frame interval, if the driver lets us set it.
void V4l2Camera::ConfigureFrameRate(const CameraSettings& s, ConfigureResult* result) {
  v4l2_streamparm p{};
  p.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  int err = Xioctl(*dev_, fd_, VIDIOC_G_PARM, &p);
  if (err == ENODEV) Fail("read stream parameters (VIDIOC_G_PARM)", err);
  const bool settable = err == 0 && (p.parm.capture.capability & V4L2_CAP_TIMEPERFRAME);
  auto rate_of = [](const v4l2_fract& t) -> std::optional<double> {
    if (t.numerator == 0 || t.denominator == 0) return std::nullopt;
    return double(t.denominator) / double(t.numerator);
  };
  if (!s.frame_rate_hz) {
    if (err == 0) result->actual.frame_rate_hz = rate_of(p.parm.capture.timeperframe);
    return;
  }
  const std::string req = fmt::format("{}", *s.frame_rate_hz);
  if (!settable) {
    result->Add({"frame_rate_hz", req, "", SettingStatus::kInvalid,
                 err ? ErrnoProblem("VIDIOC_G_PARM", err)
                     : "the driver does not let the frame interval be set"});
    return;
  }
  p.parm.capture.timeperframe.numerator = 1000;
  p.parm.capture.timeperframe.denominator =
      uint32_t(std::lround(std::min(*s.frame_rate_hz, 4.0e6) * 1000.0));
  err = Xioctl(*dev_, fd_, VIDIOC_S_PARM, &p);
  if (err == ENODEV) Fail("set frame interval (VIDIOC_S_PARM)", err);
  const std::optional<double> got = err == 0 ? rate_of(p.parm.capture.timeperframe)
                                             : std::nullopt;
  if (!got) {
    result->Add({"frame_rate_hz", req, "", SettingStatus::kInvalid,
                 err ? ErrnoProblem("VIDIOC_S_PARM", err) : "the driver returned no interval"});
    return;
  }
  const bool same = SameValue(*s.frame_rate_hz, *got);
  result->Add({"frame_rate_hz", req, fmt::format("{}", *got),
               same ? SettingStatus::kValid : SettingStatus::kAdjusted,
               same ? "" : "the driver's nearest frame interval"});
  result->actual.frame_rate_hz = *got;
}

// Exposure and gain, when asked for.
void V4l2Camera::ConfigureControls(const CameraSettings& s, ConfigureResult* result) {
  if (s.exposure_us) {
    // Manual exposure first, or the absolute exposure is ignored (or refused) by UVC cameras.
    v4l2_control c{};
    c.id = V4L2_CID_EXPOSURE_AUTO;
    c.value = V4L2_EXPOSURE_MANUAL;
    const int err = Xioctl(*dev_, fd_, VIDIOC_S_CTRL, &c);
    if (err != 0) spdlog::debug("{}: exposure_auto = manual: {}", Who(), std::strerror(err));
    result->actual.exposure_us = SetControl("exposure_us", V4L2_CID_EXPOSURE_ABSOLUTE,
                                            *s.exposure_us, 100.0, result);
  }
  if (s.gain) result->actual.gain = SetControl("gain", V4L2_CID_GAIN, *s.gain, 1.0, result);
}

std::optional<double> V4l2Camera::SetControl(const char* name, uint32_t id, double asked_value,
                                             double unit, ConfigureResult* result) {
  const std::string req = fmt::format("{}", asked_value);
  v4l2_queryctrl q{};
  q.id = id;
  int err = Xioctl(*dev_, fd_, VIDIOC_QUERYCTRL, &q);
  if (err == ENODEV) Fail(fmt::format("query control {}", name), err);
  if (err != 0 || (q.flags & V4L2_CTRL_FLAG_DISABLED)) {
    result->Add({name, req, "", SettingStatus::kInvalid, "the device has no such control"});
    return std::nullopt;
  }
  const double raw = asked_value / unit;
  int64_t v = std::llround(raw);
  std::string why;
  if (v < q.minimum || v > q.maximum)
    why = fmt::format("bounds [{}, {}]", double(q.minimum) * unit, double(q.maximum) * unit);
  v = std::clamp<int64_t>(v, q.minimum, q.maximum);
  if (q.step > 1) v = q.minimum + (v - q.minimum) / q.step * q.step;
  v4l2_control c{};
  c.id = id;
  c.value = int32_t(v);
  err = Xioctl(*dev_, fd_, VIDIOC_S_CTRL, &c);
  if (err == ENODEV) Fail(fmt::format("set control {}", name), err);
  if (err != 0) {
    result->Add({name, req, "", SettingStatus::kInvalid, ErrnoProblem("VIDIOC_S_CTRL", err)});
    return std::nullopt;
  }
  c = v4l2_control{};
  c.id = id;
  err = Xioctl(*dev_, fd_, VIDIOC_G_CTRL, &c);
  if (err != 0) Fail(fmt::format("read back control {}", name), err);
  const double got = double(c.value) * unit;
  const bool same = SameValue(asked_value, got);
  result->Add({name, req, fmt::format("{}", got),
               same ? SettingStatus::kValid : SettingStatus::kAdjusted,
               same ? ""
                    : (why.empty() ? fmt::format("the control's step is {}", double(q.step) * unit)
                                   : why)});
  return got;
}

void V4l2Camera::ReleaseBuffers() {
  for (Buffer& b : buffers_)
    if (b.start) dev_->Munmap(b.start, b.length);
  buffers_.clear();
  v4l2_requestbuffers req{};
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  req.count = 0;
  Xioctl(*dev_, fd_, VIDIOC_REQBUFS, &req);  // frees the driver's buffers; nothing to do if not
}

void V4l2Camera::Start() {
  if (streaming_) return;
  if (fourcc_ == 0) throw std::runtime_error(Who() + ": Start before a successful Configure");
  v4l2_requestbuffers req{};
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  req.count = uint32_t(num_buffers_);
  int err = Xioctl(*dev_, fd_, VIDIOC_REQBUFS, &req);
  if (err != 0) Fail("request buffers (VIDIOC_REQBUFS)", err);
  if (req.count < 2) {
    ReleaseBuffers();
    throw std::runtime_error(
        fmt::format("{}: the driver granted {} mmap buffer(s), need at least 2", Who(), req.count));
  }
  if (req.count != uint32_t(num_buffers_))
    spdlog::info("{}: asked {} buffers, the driver granted {}", Who(), num_buffers_, req.count);
  try {
    const size_t packed = size_t(width_) * size_t(height_) * size_t(OutputBytesPerPixel(fourcc_));
    for (uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      b.index = i;
      err = Xioctl(*dev_, fd_, VIDIOC_QUERYBUF, &b);
      if (err != 0) Fail(fmt::format("query buffer {} (VIDIOC_QUERYBUF)", i), err);
      if (b.length < FrameBytesInBuffer())
        throw std::runtime_error(fmt::format("{}: buffer {} holds {} bytes, a frame needs {}",
                                             Who(), i, b.length, FrameBytesInBuffer()));
      Buffer buf;
      buf.index = i;
      buf.length = b.length;
      buf.start = dev_->Mmap(b.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, b.m.offset);
      if (buf.start == MAP_FAILED) {
        buf.start = nullptr;
        Fail(fmt::format("map buffer {}", i), errno);
      }
      if (NeedsConversion()) buf.converted.assign(packed, 0);
      buffers_.push_back(std::move(buf));
    }
    for (const Buffer& buf : buffers_) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      b.index = buf.index;
      err = Xioctl(*dev_, fd_, VIDIOC_QBUF, &b);
      if (err != 0) Fail(fmt::format("queue buffer {} (VIDIOC_QBUF)", buf.index), err);
    }
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    err = Xioctl(*dev_, fd_, VIDIOC_STREAMON, &type);
    if (err != 0) Fail("start streaming (VIDIOC_STREAMON)", err);
  } catch (...) {
    ReleaseBuffers();
    throw;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    counters_ = StreamCounters();
    pending_error_.clear();
  }
  have_sequence_ = false;
  lent_ = 0;
  streaming_ = true;
}

void V4l2Camera::Stop() {
  if (!streaming_) return;
  streaming_ = false;
  v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  const int err = Xioctl(*dev_, fd_, VIDIOC_STREAMOFF, &type);
  ReleaseBuffers();
  // A vanished device has nothing left to stop; PopFrame already reported it.
  if (err != 0 && err != ENODEV) Fail("stop streaming (VIDIOC_STREAMOFF)", err);
}

bool V4l2Camera::PopFrame(Frame* frame, int64_t timeout_us) {
  if (!streaming_) throw std::runtime_error(Who() + ": PopFrame before Start");
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!pending_error_.empty()) throw std::runtime_error(pending_error_);
  }
  short revents = 0;
  const int timeout_ms = int(std::clamp<int64_t>((timeout_us + 999) / 1000, 0, 1 << 30));
  if (lent_ == buffers_.size()) {
    // Every buffer is with the caller: nothing can arrive, and videobuf2 drivers answer poll
    // with POLLERR when no buffer is queued, which must not read as a device error.
    std::this_thread::sleep_for(std::chrono::milliseconds(timeout_ms));
    return false;
  }
  const int r = dev_->Poll(fd_, POLLIN, &revents, timeout_ms);
  if (r < 0) {
    if (errno == EINTR) return false;
    Fail("poll", errno);
  }
  if (r == 0) return false;

  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  const int err = Xioctl(*dev_, fd_, VIDIOC_DQBUF, &b);
  if (err == EAGAIN) {
    // Readable but nothing to dequeue: a spurious wake-up, unless poll said the device failed.
    if (revents & (POLLERR | POLLHUP | POLLNVAL))
      throw std::runtime_error(fmt::format(
          "{}: the device reports an error (poll revents 0x{:x}) and delivers no buffer", Who(),
          unsigned(revents)));
    return false;
  }
  if (err == EIO) {
    // The spec's "internal error, e.g. signal loss": no buffer is handed out; counted, and the
    // stream goes on (the recorder gives up on a stream that stays silent).
    std::lock_guard<std::mutex> lock(mutex_);
    counters_.failed++;
    return false;
  }
  if (err != 0) Fail("dequeue buffer (VIDIOC_DQBUF)", err);
  if (b.index >= buffers_.size())
    throw std::runtime_error(fmt::format("{}: the driver dequeued buffer {} of {}", Who(), b.index,
                                         buffers_.size()));
  Buffer& buf = buffers_[b.index];
  if (!buf.lent) lent_++;
  buf.lent = true;

  // Sequence gaps: frames the driver could not deliver (no queued buffer, or hardware loss).
  // Some drivers do not reset the sequence at stream-on: the first frame only sets the origin.
  uint64_t gap = 0;
  if (have_sequence_) {
    const uint32_t delta = b.sequence - last_sequence_;  // modulo 2^32: wrap-aware
    if (delta >= 1 && delta < (1u << 31)) gap = delta - 1;
  }
  have_sequence_ = true;
  last_sequence_ = b.sequence;

  *frame = Frame();
  frame->token = &buf;
  frame->frame_id = uint64_t(b.sequence) + 1;
  frame->width = width_;
  frame->height = height_;
  frame->pixel_format = pixel_format_;
  frame->bytes_per_pixel = OutputBytesPerPixel(fourcc_);
  frame->size = size_t(width_) * size_t(height_) * size_t(frame->bytes_per_pixel);
  if (b.flags & V4L2_BUF_FLAG_ERROR)
    frame->status = BufferStatus::kDeviceError;
  else if (b.bytesused < FrameBytesInBuffer())
    frame->status = BufferStatus::kSizeMismatch;  // a short frame: the rest is stale memory
  else
    frame->status = BufferStatus::kOk;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    counters_.underruns += gap;
    if (frame->status == BufferStatus::kOk)
      counters_.completed++;
    else
      counters_.failed++;
  }

  const int64_t driver_ns = int64_t(b.timestamp.tv_sec) * 1000000000 +
                            int64_t(b.timestamp.tv_usec) * 1000;
  const int64_t realtime_now = ClockNs(CLOCK_REALTIME);
  frame->device_timestamp_ns = uint64_t(std::max<int64_t>(0, driver_ns));
  if ((b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC) {
    // The capture instant on the host's wall clock: comparable with other cameras' host stamps.
    const int64_t offset = realtime_now - ClockNs(CLOCK_MONOTONIC);
    frame->host_timestamp_ns = uint64_t(std::max<int64_t>(0, driver_ns + offset));
  } else {
    frame->host_timestamp_ns = uint64_t(realtime_now);
  }

  const auto* src = static_cast<const uint8_t*>(buf.start);
  if (!NeedsConversion()) {
    frame->data = src;
  } else {
    uint8_t* dst = buf.converted.data();
    const size_t out_row = size_t(width_) * size_t(frame->bytes_per_pixel);
    for (int y = 0; y < height_; ++y) {
      const uint8_t* row = src + size_t(y) * bytesperline_;
      uint8_t* out = dst + size_t(y) * out_row;
      if (fourcc_ == V4L2_PIX_FMT_YUYV) {
        for (int x = 0; x < width_; ++x) out[x] = row[2 * x];  // Y0 U Y1 V: luma every 2nd byte
      } else {
        std::memcpy(out, row, out_row);  // padded rows
      }
    }
    frame->data = dst;
  }
  return true;
}

void V4l2Camera::Requeue(Frame* frame) {
  auto* buf = static_cast<Buffer*>(frame->token);
  frame->token = nullptr;
  frame->data = nullptr;
  if (!buf || !streaming_ || !buf->lent) return;
  buf->lent = false;
  lent_--;
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  b.index = buf->index;
  const int err = Xioctl(*dev_, fd_, VIDIOC_QBUF, &b);
  if (err != 0) {
    // Requeue runs in destructors: keep the error for the next PopFrame instead of throwing.
    std::lock_guard<std::mutex> lock(mutex_);
    if (pending_error_.empty())
      pending_error_ = fmt::format("{}: {}", Who(),
                                   ErrnoProblem(fmt::format("re-queue buffer {} (VIDIOC_QBUF)",
                                                            buf->index),
                                                err));
  }
}

#ifdef TOMOFLUID_WITH_V4L2
class LibV4l2Device final : public V4l2Device {
 public:
  int Open(const std::string& path, int flags) override { return v4l2_open(path.c_str(), flags); }
  int Close(int fd) override { return v4l2_close(fd); }
  int Ioctl(int fd, unsigned long request, void* arg) override {
    return v4l2_ioctl(fd, request, arg);
  }
  void* Mmap(size_t length, int prot, int flags, int fd, int64_t offset) override {
    return v4l2_mmap(nullptr, length, prot, flags, fd, offset);
  }
  int Munmap(void* addr, size_t length) override { return v4l2_munmap(addr, length); }
  int Poll(int fd, short events, short* revents, int timeout_ms) override {
    pollfd p{fd, events, 0};
    const int r = ::poll(&p, 1, timeout_ms);
    *revents = p.revents;
    return r;
  }
};
#endif

}  // namespace

std::unique_ptr<V4l2Device> SystemV4l2Device() {
#ifdef TOMOFLUID_WITH_V4L2
  return std::make_unique<LibV4l2Device>();
#else
  throw std::runtime_error("V4L2: built without TOMOFLUID_WITH_V4L2 (libv4l2)");
#endif
}

std::vector<std::string> FindVideoDevices(const std::string& dir, bool any_file) {
  namespace fs = std::filesystem;
  std::vector<std::pair<long, std::string>> found;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() <= 5 || name.compare(0, 5, "video") != 0) continue;
    if (!std::all_of(name.begin() + 5, name.end(), [](char c) { return c >= '0' && c <= '9'; }))
      continue;
    std::error_code type_ec;
    if (!any_file && !it->is_character_file(type_ec)) continue;
    found.emplace_back(std::stol(name.substr(5)), it->path().string());
  }
  std::sort(found.begin(), found.end());
  std::vector<std::string> out;
  for (auto& f : found) out.push_back(std::move(f.second));
  return out;
}

std::vector<CameraDescription> ListV4l2Cameras(V4l2Device& device,
                                               const std::vector<std::string>& paths) {
  std::vector<CameraDescription> out;
  for (const std::string& path : paths) {
    const int fd = device.Open(path, O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
      spdlog::warn("V4L2: {}: cannot open ({})", path, std::strerror(errno));
      continue;
    }
    v4l2_capability cap{};
    const int err = Xioctl(device, fd, VIDIOC_QUERYCAP, &cap);
    device.Close(fd);
    if (err != 0) {
      spdlog::debug("V4L2: {}: VIDIOC_QUERYCAP: {}", path, std::strerror(err));
      continue;
    }
    const uint32_t caps = DeviceCaps(cap);
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE) || !(caps & V4L2_CAP_STREAMING)) continue;
    out.push_back(Describe(path, cap));
  }
  return out;
}

std::unique_ptr<Camera> OpenV4l2Camera(const std::string& path,
                                       std::unique_ptr<V4l2Device> device) {
  const int fd = device->Open(path, O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0)
    throw std::runtime_error(
        fmt::format("camera '{}': cannot open ({})", path, std::strerror(errno)));
  v4l2_capability cap{};
  const int err = Xioctl(*device, fd, VIDIOC_QUERYCAP, &cap);
  if (err != 0) {
    device->Close(fd);
    throw std::runtime_error(fmt::format(
        "camera '{}': not a V4L2 device (VIDIOC_QUERYCAP: {})", path, std::strerror(err)));
  }
  const uint32_t caps = DeviceCaps(cap);
  std::string problem;
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE))
    problem = fmt::format("not a video capture device (capabilities 0x{:08x})", caps);
  else if (!(caps & V4L2_CAP_STREAMING))
    problem = "the driver cannot stream (no V4L2_CAP_STREAMING)";
  if (!problem.empty()) {
    device->Close(fd);
    throw std::runtime_error(fmt::format("camera '{}': {}", path, problem));
  }
  return std::make_unique<V4l2Camera>(std::move(device), fd, Describe(path, cap));
}

}  // namespace tomofluid::capture::v4l2
