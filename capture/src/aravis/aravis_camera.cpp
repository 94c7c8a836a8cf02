// Aravis backend. Compiled only with TOMOFLUID_WITH_ARAVIS (the source glob picks this file up
// in every build).
#ifdef TOMOFLUID_WITH_ARAVIS

#include "aravis/aravis_camera.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <optional>
#include <stdexcept>

#include <arpa/inet.h>
#include <ifaddrs.h>
#include <net/if.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <arv.h>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace tomofluid::capture::aravis {
namespace {

// The GigE Vision control port: only used to ask the kernel which local address routes to a
// camera (a connected UDP socket sends nothing until written to).
constexpr uint16_t kGvcpPort = 3956;

std::string TakeError(GError*& error) {
  std::string msg = error && error->message ? error->message : "unknown error";
  g_clear_error(&error);
  return msg;
}

// Whether `text` is a dotted IPv4 address.
bool ParseIpv4(const std::string& text, in_addr* addr) {
  return ::inet_pton(AF_INET, text.c_str(), addr) == 1;
}

// The local IPv4 address the kernel would send from to reach `device` ("" if none).
std::string LocalAddressFor(const in_addr& device) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return {};
  sockaddr_in dst{};
  dst.sin_family = AF_INET;
  dst.sin_port = htons(kGvcpPort);
  dst.sin_addr = device;
  std::string out;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&dst), sizeof(dst)) == 0) {
    sockaddr_in src{};
    socklen_t len = sizeof(src);
    char buf[INET_ADDRSTRLEN] = {};
    if (::getsockname(fd, reinterpret_cast<sockaddr*>(&src), &len) == 0 &&
        ::inet_ntop(AF_INET, &src.sin_addr, buf, sizeof(buf)))
      out = buf;
  }
  ::close(fd);
  return out;
}

// The network interface whose IPv4 subnet holds `addr` ("" if none); loopback addresses map
// to the loopback interface.
std::string InterfaceFor(const std::string& addr_text) {
  in_addr addr{};
  if (!ParseIpv4(addr_text, &addr)) return {};
  ifaddrs* list = nullptr;
  if (::getifaddrs(&list) != 0) return {};
  std::string best;
  for (ifaddrs* i = list; i; i = i->ifa_next) {
    if (!i->ifa_addr || !i->ifa_netmask || i->ifa_addr->sa_family != AF_INET) continue;
    const uint32_t a = reinterpret_cast<sockaddr_in*>(i->ifa_addr)->sin_addr.s_addr;
    const uint32_t m = reinterpret_cast<sockaddr_in*>(i->ifa_netmask)->sin_addr.s_addr;
    if ((a & m) == (addr.s_addr & m)) {
      best = i->ifa_name;
      if (a == addr.s_addr) break;  // the exact address wins over a subnet match
    }
  }
  ::freeifaddrs(list);
  return best;
}

std::string SafeString(const char* s) { return s ? s : ""; }

const char* PixelFormatName(ArvPixelFormat f) {
  if (f == ARV_PIXEL_FORMAT_MONO_8) return "Mono8";
  if (f == ARV_PIXEL_FORMAT_MONO_10) return "Mono10";
  if (f == ARV_PIXEL_FORMAT_MONO_12) return "Mono12";
  if (f == ARV_PIXEL_FORMAT_MONO_14) return "Mono14";
  if (f == ARV_PIXEL_FORMAT_MONO_16) return "Mono16";
  return "";
}

// Bytes per pixel of an unpacked GenICam mono format; 0 for anything else.
int StoredBytesPerPixel(const std::string& pixel_format) {
  if (pixel_format == "Mono8") return 1;
  if (pixel_format == "Mono10" || pixel_format == "Mono12" || pixel_format == "Mono14" ||
      pixel_format == "Mono16")
    return 2;
  return 0;
}

BufferStatus ToStatus(ArvBufferStatus s) {
  switch (s) {
    case ARV_BUFFER_STATUS_SUCCESS: return BufferStatus::kOk;
    case ARV_BUFFER_STATUS_MISSING_PACKETS: return BufferStatus::kMissingPackets;
    case ARV_BUFFER_STATUS_TIMEOUT: return BufferStatus::kTimeout;
    case ARV_BUFFER_STATUS_WRONG_PACKET_ID: return BufferStatus::kWrongPacketId;
    case ARV_BUFFER_STATUS_SIZE_MISMATCH: return BufferStatus::kSizeMismatch;
    case ARV_BUFFER_STATUS_ABORTED: return BufferStatus::kAborted;
    default: return BufferStatus::kUnknown;
  }
}

// Relative comparison for float features the camera may round (exposure, gain, rate).
bool SameValue(double asked, double got) {
  return std::abs(asked - got) <= 1e-6 * std::max(1.0, std::abs(asked));
}

// A setting the camera refused, with Aravis's reason (the error is cleared).
SettingResult Refused(const std::string& name, const std::string& requested, GError*& error) {
  return {name, requested, "", SettingStatus::kInvalid, TakeError(error)};
}

// A float feature of ArvCamera's API (exposure, gain, frame rate): its name in
// CameraSettings and its accessors.
struct FloatFeature {
  const char* name;
  gboolean (*available)(ArvCamera*, GError**);
  void (*bounds)(ArvCamera*, double*, double*, GError**);
  void (*set)(ArvCamera*, double, GError**);
  double (*get)(ArvCamera*, GError**);
};
const FloatFeature kExposureFeature{"exposure_us", arv_camera_is_exposure_time_available,
                                    arv_camera_get_exposure_time_bounds,
                                    arv_camera_set_exposure_time, arv_camera_get_exposure_time};
const FloatFeature kGainFeature{"gain", arv_camera_is_gain_available, arv_camera_get_gain_bounds,
                                arv_camera_set_gain, arv_camera_get_gain};
const FloatFeature kFrameRateFeature{"frame_rate_hz", arv_camera_is_frame_rate_available,
                                     arv_camera_get_frame_rate_bounds, arv_camera_set_frame_rate,
                                     arv_camera_get_frame_rate};

// Aravis's device list is process-global; serialize our updates of it.
std::mutex& ListMutex() {
  static std::mutex m;
  return m;
}

class AravisCamera final : public Camera {
 public:
  AravisCamera(ArvCamera* camera, CameraDescription desc)
      : camera_(camera), desc_(std::move(desc)), is_gv_(arv_camera_is_gv_device(camera)) {
    // A camera that is unplugged or powered off stops answering its heartbeat; Aravis says so
    // with "control-lost" (from its heartbeat thread). Without it a vanished camera would only
    // show as a stream gone silent.
    if (ArvDevice* device = arv_camera_get_device(camera_))
      g_signal_connect(device, "control-lost", G_CALLBACK(&AravisCamera::OnControlLost), this);
  }

  ~AravisCamera() override {
    try {
      Stop();
    } catch (const std::exception& e) {
      spdlog::warn("{}", e.what());
    }
    if (ArvDevice* device = arv_camera_get_device(camera_))
      g_signal_handlers_disconnect_by_data(device, this);
    g_object_unref(camera_);
  }

  const CameraDescription& description() const override { return desc_; }
  uint64_t frame_id_period() const override { return is_gv_ ? 65535 : 0; }

  ConfigureResult Configure(const CameraSettings& s) override;
  void Start() override;
  void Stop() override;

  void SoftwareTrigger() override {
    GError* error = nullptr;
    arv_camera_software_trigger(camera_, &error);
    if (error) Fail("software trigger", error);
  }

  bool PopFrame(Frame* frame, int64_t timeout_us) override {
    if (!stream_) throw std::runtime_error(Who() + ": PopFrame before Start");
    ArvBuffer* b = arv_stream_timeout_pop_buffer(stream_, guint64(std::max<int64_t>(0, timeout_us)));
    if (!b) {
      if (control_lost_)
        throw std::runtime_error(
            Who() + ": connection lost (the camera stopped answering on its control channel)");
      return false;
    }
    *frame = Frame();
    frame->token = b;
    frame->status = ToStatus(arv_buffer_get_status(b));
    frame->frame_id = arv_buffer_get_frame_id(b);
    frame->device_timestamp_ns = arv_buffer_get_timestamp(b);
    frame->host_timestamp_ns = arv_buffer_get_system_timestamp(b);
    if (frame->status != BufferStatus::kOk) {
      // Aravis hides the geometry of a failed buffer (its image accessors demand success). The
      // pixel memory is ours (the pool) and holds what arrived; the holes hold an earlier
      // frame's pixels. Delivered with the configured geometry and its bad status, so the
      // recorder can write it flagged incomplete (or skip it) per frame, never as good.
      size_t size = 0;
      const void* data = arv_buffer_get_data(b, &size);
      const int bpp = StoredBytesPerPixel(configured_.pixel_format);
      if (data && bpp > 0 && configured_.width > 0 && configured_.height > 0) {
        frame->width = configured_.width;
        frame->height = configured_.height;
        frame->pixel_format = configured_.pixel_format;
        frame->bytes_per_pixel = bpp;
        frame->data = static_cast<const uint8_t*>(data);
        frame->size = size_t(configured_.width) * size_t(configured_.height) * size_t(bpp);
      }
    } else if (arv_buffer_get_payload_type(b) == ARV_BUFFER_PAYLOAD_TYPE_IMAGE) {
      const ArvPixelFormat f = arv_buffer_get_image_pixel_format(b);
      frame->width = arv_buffer_get_image_width(b);
      frame->height = arv_buffer_get_image_height(b);
      frame->pixel_format = PixelFormatName(f);
      frame->bytes_per_pixel = int((ARV_PIXEL_FORMAT_BIT_PER_PIXEL(f) + 7) / 8);
      size_t size = 0;
      frame->data = static_cast<const uint8_t*>(arv_buffer_get_image_data(b, &size));
      frame->size = size;
    } else {
      // A successful buffer that is not an image (chunk-only, JPEG...) is not ours to record.
      frame->status = BufferStatus::kUnknown;
    }
    return true;
  }

  void Requeue(Frame* frame) override {
    if (frame->token && stream_) arv_stream_push_buffer(stream_, static_cast<ArvBuffer*>(frame->token));
    frame->token = nullptr;
    frame->data = nullptr;
  }

  StreamCounters counters() const override {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    if (!stream_) return last_counters_;
    StreamCounters c;
    guint64 completed = 0, failures = 0, underruns = 0;
    arv_stream_get_statistics(stream_, &completed, &failures, &underruns);
    c.completed = completed;
    c.failed = failures;
    c.underruns = underruns;
    if (ARV_IS_GV_STREAM(stream_)) {
      guint64 resent = 0, missing = 0;
      arv_gv_stream_get_statistics(ARV_GV_STREAM(stream_), &resent, &missing);
      c.resent_packets = resent;
      c.missing_packets = missing;
    }
    return c;
  }

 private:
  std::string Who() const { return fmt::format("camera '{}'", desc_.id); }
  static void OnControlLost(ArvDevice*, gpointer self) {
    static_cast<AravisCamera*>(self)->control_lost_ = true;
  }
  [[noreturn]] void Fail(const std::string& what, GError*& error) const {
    throw std::runtime_error(fmt::format("{}: {}: {}", Who(), what, TakeError(error)));
  }

  // The steps of Configure, in the order the camera needs them; each adds its settings'
  // results to *result and fills its part of result->actual.
  void ConfigurePixelFormat(const CameraSettings& s, ConfigureResult* result);
  void ConfigureRegion(const CameraSettings& s, ConfigureResult* result);
  // Sets a float feature if asked (clamped to its bounds); the value it now holds, if any.
  std::optional<double> ConfigureFloat(const FloatFeature& f, const std::optional<double>& asked,
                                       ConfigureResult* result);
  void ConfigureTrigger(const CameraSettings& s, ConfigureResult* result);
  void ConfigurePacketSize(const CameraSettings& s, ConfigureResult* result);
  // What the camera allows for its region (px).
  struct RegionLimits {
    gint wmin = 0, wmax = 0, hmin = 0, hmax = 0;
    gint winc = 1, hinc = 1;
    gint sensor_w = 0, sensor_h = 0;
  };
  RegionLimits ReadRegionLimits();

  ArvCamera* camera_;
  CameraDescription desc_;
  bool is_gv_;
  ArvStream* stream_ = nullptr;
  uint8_t* pool_ = nullptr;  // one aligned block holding every buffer of the stream
  mutable std::mutex counters_mutex_;
  StreamCounters last_counters_;
  int num_buffers_ = 32;
  CameraSettings configured_;  // the last Configure's actual settings (geometry of the pool)
  std::atomic<bool> control_lost_{false};
};

ConfigureResult AravisCamera::Configure(const CameraSettings& s) {
  const std::string problem = s.Check();
  if (!problem.empty()) throw std::invalid_argument(fmt::format("{}: {}", Who(), problem));
  if (stream_) throw std::runtime_error(Who() + ": Configure while acquiring (call Stop first)");
  ConfigureResult result;
  GError* error = nullptr;
  arv_camera_set_acquisition_mode(camera_, ARV_ACQUISITION_MODE_CONTINUOUS, &error);
  if (error) spdlog::debug("{}: AcquisitionMode: {}", Who(), TakeError(error));

  // Pixel format first: it can change the width increment and the payload.
  ConfigurePixelFormat(s, &result);
  ConfigureRegion(s, &result);
  result.actual.exposure_us = ConfigureFloat(kExposureFeature, s.exposure_us, &result);
  result.actual.gain = ConfigureFloat(kGainFeature, s.gain, &result);
  result.actual.frame_rate_hz = ConfigureFloat(kFrameRateFeature, s.frame_rate_hz, &result);
  ConfigureTrigger(s, &result);
  ConfigurePacketSize(s, &result);

  result.actual.pixel_format = SafeString(arv_camera_get_pixel_format_as_string(camera_, &error));
  g_clear_error(&error);
  result.actual.num_buffers = s.num_buffers;
  num_buffers_ = s.num_buffers;
  configured_ = result.actual;
  return result;
}

void AravisCamera::ConfigurePixelFormat(const CameraSettings& s, ConfigureResult* result) {
  GError* error = nullptr;
  arv_camera_set_pixel_format_from_string(camera_, s.pixel_format.c_str(), &error);
  if (error) {
    result->Add(Refused("pixel_format", s.pixel_format, error));
    return;
  }
  const std::string got = SafeString(arv_camera_get_pixel_format_as_string(camera_, &error));
  if (error) Fail("read PixelFormat", error);
  result->Add({"pixel_format", s.pixel_format, got,
               got == s.pixel_format ? SettingStatus::kValid : SettingStatus::kAdjusted, ""});
}

AravisCamera::RegionLimits AravisCamera::ReadRegionLimits() {
  GError* error = nullptr;
  RegionLimits l;
  arv_camera_get_width_bounds(camera_, &l.wmin, &l.wmax, &error);
  if (!error) arv_camera_get_height_bounds(camera_, &l.hmin, &l.hmax, &error);
  if (error) Fail("read Width/Height bounds", error);
  l.winc = arv_camera_get_width_increment(camera_, &error);
  if (error) { TakeError(error); l.winc = 1; }
  l.hinc = arv_camera_get_height_increment(camera_, &error);
  if (error) { TakeError(error); l.hinc = 1; }
  l.winc = std::max(l.winc, 1);
  l.hinc = std::max(l.hinc, 1);
  arv_camera_get_sensor_size(camera_, &l.sensor_w, &l.sensor_h, &error);
  if (error) { TakeError(error); l.sensor_w = l.wmax; l.sensor_h = l.hmax; }
  return l;
}

// Region: clamp to the bounds and round to the increments ourselves, so the answer says why.
void AravisCamera::ConfigureRegion(const CameraSettings& s, ConfigureResult* result) {
  const RegionLimits l = ReadRegionLimits();
  const int ox = std::min(s.offset_x, std::max(0, l.sensor_w - l.wmin));
  const int oy = std::min(s.offset_y, std::max(0, l.sensor_h - l.hmin));
  int w = s.width > 0 ? s.width : l.sensor_w - ox;
  int h = s.height > 0 ? s.height : l.sensor_h - oy;
  w = std::clamp(w, l.wmin, std::min(l.wmax, std::max(l.wmin, l.sensor_w - ox)));
  h = std::clamp(h, l.hmin, std::min(l.hmax, std::max(l.hmin, l.sensor_h - oy)));
  w = l.wmin + (w - l.wmin) / l.winc * l.winc;
  h = l.hmin + (h - l.hmin) / l.hinc * l.hinc;
  GError* error = nullptr;
  arv_camera_set_region(camera_, ox, oy, w, h, &error);
  if (error) {
    result->Add(Refused("region",
                        fmt::format("{}x{}+{}+{}", s.width, s.height, s.offset_x, s.offset_y),
                        error));
  }
  gint gx = 0, gy = 0, gw = 0, gh = 0;
  arv_camera_get_region(camera_, &gx, &gy, &gw, &gh, &error);
  if (error) Fail("read region", error);
  auto region_item = [&](const char* name, int asked, int got, const std::string& why) {
    if (asked == 0) {  // "as large as allowed": report what that came to, as valid
      result->Add({name, "max", std::to_string(got), SettingStatus::kValid, ""});
      return;
    }
    result->Add({name, std::to_string(asked), std::to_string(got),
                 asked == got ? SettingStatus::kValid : SettingStatus::kAdjusted,
                 asked == got ? "" : why});
  };
  region_item("width", s.width, gw,
              fmt::format("bounds [{}, {}], increment {}, sensor {}", l.wmin, l.wmax, l.winc,
                          l.sensor_w));
  region_item("height", s.height, gh,
              fmt::format("bounds [{}, {}], increment {}, sensor {}", l.hmin, l.hmax, l.hinc,
                          l.sensor_h));
  result->Add({"offset_x", std::to_string(s.offset_x), std::to_string(gx),
               s.offset_x == gx ? SettingStatus::kValid : SettingStatus::kAdjusted, ""});
  result->Add({"offset_y", std::to_string(s.offset_y), std::to_string(gy),
               s.offset_y == gy ? SettingStatus::kValid : SettingStatus::kAdjusted, ""});
  result->actual.offset_x = gx;
  result->actual.offset_y = gy;
  result->actual.width = gw;
  result->actual.height = gh;
}

std::optional<double> AravisCamera::ConfigureFloat(const FloatFeature& f,
                                                   const std::optional<double>& asked,
                                                   ConfigureResult* result) {
  GError* error = nullptr;
  if (!asked) {  // not asked for: report what the camera holds, if it has the feature
    if (!f.available(camera_, &error) || error) {
      g_clear_error(&error);
      return std::nullopt;
    }
    const double v = f.get(camera_, &error);
    if (error) { g_clear_error(&error); return std::nullopt; }
    return v;
  }
  const std::string req = fmt::format("{}", *asked);
  if (!f.available(camera_, &error) || error) {
    if (!error) {
      result->Add({f.name, req, "", SettingStatus::kInvalid, "the camera has no such feature"});
      return std::nullopt;
    }
    result->Add(Refused(f.name, req, error));
    return std::nullopt;
  }
  double lo = 0, hi = 0;
  f.bounds(camera_, &lo, &hi, &error);
  double v = *asked;
  std::string why;
  if (!error && hi >= lo) {
    if (v < lo || v > hi) why = fmt::format("bounds [{}, {}]", lo, hi);
    v = std::clamp(v, lo, hi);
  }
  g_clear_error(&error);
  f.set(camera_, v, &error);
  if (error) {
    result->Add(Refused(f.name, req, error));
    return std::nullopt;
  }
  const double got = f.get(camera_, &error);
  if (error) Fail(fmt::format("read back {}", f.name), error);
  const bool same = SameValue(*asked, got);
  result->Add({f.name, req, fmt::format("{}", got),
               same ? SettingStatus::kValid : SettingStatus::kAdjusted,
               same ? "" : (why.empty() ? "rounded by the camera" : why)});
  return got;
}

void AravisCamera::ConfigureTrigger(const CameraSettings& s, ConfigureResult* result) {
  GError* error = nullptr;
  const char* mode = TriggerModeName(s.trigger);
  // Reports the outcome of the call that just set the trigger.
  auto report = [&](const std::string& asked) {
    if (error)
      result->Add(Refused("trigger", asked, error));
    else
      result->Add({"trigger", asked, asked, SettingStatus::kValid, ""});
  };
  if (s.trigger == TriggerMode::kSoftware) {
    const gboolean ok = arv_camera_is_software_trigger_supported(camera_, &error);
    if (error) {
      result->Add(Refused("trigger", mode, error));
    } else if (!ok) {
      result->Add({"trigger", mode, "", SettingStatus::kInvalid, "no software trigger"});
    } else {
      arv_camera_set_trigger(camera_, "Software", &error);
      report(mode);
    }
  } else if (s.trigger == TriggerMode::kHardware) {
    const std::string source = s.trigger_source.empty() ? "Line1" : s.trigger_source;
    // arv_camera_set_trigger sets TriggerSelector=FrameStart, TriggerMode=On and the source;
    // a camera without that line refuses it here rather than never delivering.
    arv_camera_set_trigger(camera_, source.c_str(), &error);
    report(fmt::format("hardware ({})", source));
    result->actual.trigger_source = source;
  } else {
    arv_camera_clear_triggers(camera_, &error);
    report(mode);
  }
  result->actual.trigger = s.trigger;
}

// GigE packet size: set when asked, else reported as the camera holds it.
void AravisCamera::ConfigurePacketSize(const CameraSettings& s, ConfigureResult* result) {
  GError* error = nullptr;
  if (s.packet_size <= 0) {
    if (is_gv_) {
      result->actual.packet_size = int(arv_camera_gv_get_packet_size(camera_, &error));
      g_clear_error(&error);
    }
    return;
  }
  const std::string req = std::to_string(s.packet_size);
  if (!is_gv_) {
    result->Add({"packet_size", req, "", SettingStatus::kInvalid, "not a GigE Vision camera"});
    return;
  }
  arv_camera_gv_set_packet_size(camera_, s.packet_size, &error);
  if (error) {
    result->Add(Refused("packet_size", req, error));
    return;
  }
  const int got = int(arv_camera_gv_get_packet_size(camera_, &error));
  if (error) Fail("read GevSCPSPacketSize", error);
  result->Add({"packet_size", req, std::to_string(got),
               got == s.packet_size ? SettingStatus::kValid : SettingStatus::kAdjusted,
               got == s.packet_size ? "" : "rounded by the camera"});
  result->actual.packet_size = got;
}

void AravisCamera::Start() {
  if (stream_) return;
  GError* error = nullptr;
  const guint payload = arv_camera_get_payload(camera_, &error);
  if (error) Fail("read PayloadSize", error);
  if (payload == 0) throw std::runtime_error(Who() + ": payload size is 0");
  ArvStream* stream = arv_camera_create_stream(camera_, nullptr, nullptr, &error);
  if (error || !stream) {
    if (stream) g_object_unref(stream);
    Fail("create stream", error);
  }
  // One preallocated block for the whole pool (page-aligned slices): no allocation while
  // streaming, and the memory is ours to size.
  const size_t slot = (size_t(payload) + 4095) / 4096 * 4096;
  pool_ = static_cast<uint8_t*>(std::aligned_alloc(4096, slot * size_t(num_buffers_)));
  if (!pool_) {
    g_object_unref(stream);
    throw std::runtime_error(fmt::format("{}: cannot allocate {} buffers of {} bytes", Who(),
                                         num_buffers_, payload));
  }
  // Touched now: otherwise Aravis's stream thread takes the page faults (64 per 256 KiB
  // buffer) while the first frames stream in.
  std::memset(pool_, 0, slot * size_t(num_buffers_));
  for (int i = 0; i < num_buffers_; ++i)
    arv_stream_push_buffer(stream, arv_buffer_new(payload, pool_ + size_t(i) * slot));
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    stream_ = stream;
  }
  arv_camera_start_acquisition(camera_, &error);
  if (error) {
    const std::string msg = TakeError(error);
    Stop();
    throw std::runtime_error(fmt::format("{}: start acquisition: {}", Who(), msg));
  }
}

void AravisCamera::Stop() {
  if (!stream_) return;
  GError* error = nullptr;
  arv_camera_stop_acquisition(camera_, &error);
  std::string stop_error;
  if (error) stop_error = TakeError(error);
  // Keep the final counters: they belong in the recording's report.
  const StreamCounters final_counters = counters();
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    last_counters_ = final_counters;
    // Unreferencing the stream stops its thread and frees the ArvBuffer objects it still holds
    // (the pixel memory is ours: arv_buffer_new with preallocated data never frees it).
    g_object_unref(stream_);
    stream_ = nullptr;
  }
  std::free(pool_);
  pool_ = nullptr;
  if (!stop_error.empty())
    throw std::runtime_error(fmt::format("{}: stop acquisition: {}", Who(), stop_error));
}

}  // namespace

std::vector<CameraDescription> ListAravisCameras(bool include_fake) {
  std::lock_guard<std::mutex> lock(ListMutex());
  if (include_fake) arv_enable_interface("Fake");
  arv_update_device_list();
  std::vector<CameraDescription> out;
  const unsigned n = arv_get_n_devices();
  for (unsigned i = 0; i < n; ++i) {
    CameraDescription d;
    d.id = SafeString(arv_get_device_id(i));
    d.protocol = SafeString(arv_get_device_protocol(i));
    d.vendor = SafeString(arv_get_device_vendor(i));
    d.model = SafeString(arv_get_device_model(i));
    d.serial = SafeString(arv_get_device_serial_nbr(i));
    d.address = SafeString(arv_get_device_address(i));
    if (d.protocol == "GigEVision") d.interface = InterfaceFor(d.address);
    if (d.protocol == "Fake") d.interface = "in-process";
    out.push_back(d);
  }
  return out;
}

std::unique_ptr<Camera> OpenAravisCamera(const std::string& id) {
  GError* error = nullptr;
  auto fail = [&](const std::string& what) -> std::runtime_error {
    return std::runtime_error(fmt::format("camera '{}': {}: {}", id, what, TakeError(error)));
  };
  CameraDescription desc;
  desc.id = id;
  ArvCamera* camera = nullptr;
  in_addr device_addr{};
  if (ParseIpv4(id, &device_addr)) {
    const std::string local = LocalAddressFor(device_addr);
    if (local.empty())
      throw std::runtime_error(fmt::format("camera '{}': no local address routes to it", id));
    GInetAddress* iface = g_inet_address_new_from_string(local.c_str());
    GInetAddress* dev = g_inet_address_new_from_string(id.c_str());
    ArvDevice* device = arv_gv_device_new(iface, dev, &error);
    g_object_unref(iface);
    g_object_unref(dev);
    if (error || !device) {
      if (device) g_object_unref(device);
      if (!error) throw std::runtime_error(fmt::format("camera '{}': no answer", id));
      throw fail(fmt::format("open GigE Vision device from {}", local));
    }
    camera = arv_camera_new_with_device(device, &error);
    g_object_unref(device);  // the camera holds its own reference
    if (error || !camera) {
      if (camera) g_object_unref(camera);
      throw fail("create camera");
    }
    desc.protocol = "GigEVision";
    desc.address = id;
    desc.interface = InterfaceFor(local);
  } else {
    {
      std::lock_guard<std::mutex> lock(ListMutex());
      if (id.rfind("Aravis-Fake", 0) == 0 || id.rfind("Fake", 0) == 0) arv_enable_interface("Fake");
      camera = arv_camera_new(id.c_str(), &error);
    }
    if (error || !camera) {
      if (camera) g_object_unref(camera);
      if (!error) throw std::runtime_error(fmt::format("camera '{}': not found", id));
      throw fail("open");
    }
    desc.protocol = arv_camera_is_gv_device(camera)   ? "GigEVision"
                    : arv_camera_is_uv_device(camera) ? "USB3Vision"
                                                      : "Fake";
  }
  desc.vendor = SafeString(arv_camera_get_vendor_name(camera, &error));
  g_clear_error(&error);
  desc.model = SafeString(arv_camera_get_model_name(camera, &error));
  g_clear_error(&error);
  desc.serial = SafeString(arv_camera_get_device_serial_number(camera, &error));
  g_clear_error(&error);
  return std::make_unique<AravisCamera>(camera, desc);
}

}  // namespace tomofluid::capture::aravis

#endif  // TOMOFLUID_WITH_ARAVIS
