#include "tomofluid/capture/camera.hpp"

#include <cmath>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>

#include "aravis/aravis_camera.hpp"
#include "tomofluid/capture/v4l2.hpp"

namespace tomofluid::capture {

const char* TriggerModeName(TriggerMode mode) {
  switch (mode) {
    case TriggerMode::kFreeRun: return "free_run";
    case TriggerMode::kSoftware: return "software";
    case TriggerMode::kHardware: return "hardware";
  }
  return "?";
}

std::optional<TriggerMode> ParseTriggerMode(const std::string& name) {
  if (name == "free_run") return TriggerMode::kFreeRun;
  if (name == "software") return TriggerMode::kSoftware;
  if (name == "hardware") return TriggerMode::kHardware;
  return std::nullopt;
}

std::string CameraSettings::Check() const {
  if (pixel_format.empty()) return "CameraSettings::pixel_format: empty (expected e.g. Mono8)";
  if (offset_x < 0 || offset_y < 0)
    return fmt::format("CameraSettings::offset = ({}, {}), expected >= 0", offset_x, offset_y);
  if (width < 0 || height < 0)
    return fmt::format("CameraSettings::width/height = {}x{}, expected >= 0 (0 = sensor)", width,
                       height);
  if (exposure_us && !(*exposure_us > 0.0))
    return fmt::format("CameraSettings::exposure_us = {}, expected > 0", *exposure_us);
  if (frame_rate_hz && !(*frame_rate_hz > 0.0))
    return fmt::format("CameraSettings::frame_rate_hz = {}, expected > 0", *frame_rate_hz);
  if (gain && !std::isfinite(*gain)) return "CameraSettings::gain: not finite";
  if (packet_size < 0)
    return fmt::format("CameraSettings::packet_size = {}, expected >= 0 (0 = keep)", packet_size);
  if (num_buffers < 2)
    return fmt::format("CameraSettings::num_buffers = {}, expected >= 2", num_buffers);
  return {};
}

const char* SettingStatusName(SettingStatus status) {
  switch (status) {
    case SettingStatus::kValid: return "valid";
    case SettingStatus::kAdjusted: return "adjusted";
    case SettingStatus::kInvalid: return "invalid";
  }
  return "?";
}

void ConfigureResult::Add(SettingResult setting) {
  if (setting.status == SettingStatus::kInvalid ||
      (setting.status == SettingStatus::kAdjusted && status == SettingStatus::kValid))
    status = setting.status;
  settings.push_back(std::move(setting));
}

std::string ConfigureResult::Summary() const {
  std::string out;
  for (const SettingResult& s : settings) {
    if (s.status == SettingStatus::kValid) continue;
    if (!out.empty()) out += "\n";
    if (s.status == SettingStatus::kAdjusted)
      out += fmt::format("{}: asked {}, got {}", s.name, s.requested, s.actual);
    else
      out += fmt::format("{}: asked {}, refused", s.name, s.requested);
    if (!s.message.empty()) out += fmt::format(" ({})", s.message);
  }
  return out;
}

const char* BufferStatusName(BufferStatus status) {
  switch (status) {
    case BufferStatus::kOk: return "ok";
    case BufferStatus::kMissingPackets: return "missing_packets";
    case BufferStatus::kTimeout: return "timeout";
    case BufferStatus::kWrongPacketId: return "wrong_packet_id";
    case BufferStatus::kSizeMismatch: return "size_mismatch";
    case BufferStatus::kAborted: return "aborted";
    case BufferStatus::kDeviceError: return "device_error";
    case BufferStatus::kUnknown: return "unknown";
  }
  return "?";
}

// A V4L2 device is named by its path; everything else goes to Aravis.
static bool IsV4l2Id(const std::string& id) { return id.rfind("/dev/", 0) == 0; }

bool HaveCameraBackend() {
#if defined(TOMOFLUID_WITH_ARAVIS) || defined(TOMOFLUID_WITH_V4L2)
  return true;
#else
  return false;
#endif
}

std::vector<CameraDescription> ListCameras(bool include_fake) {
  if (!HaveCameraBackend())
    throw std::runtime_error(
        "no camera backend: built without TOMOFLUID_WITH_ARAVIS and TOMOFLUID_WITH_V4L2");
  std::vector<CameraDescription> out;
#ifdef TOMOFLUID_WITH_ARAVIS
  out = aravis::ListAravisCameras(include_fake);
#else
  (void)include_fake;
#endif
#ifdef TOMOFLUID_WITH_V4L2
  const std::unique_ptr<v4l2::V4l2Device> dev = v4l2::SystemV4l2Device();
  for (CameraDescription& d : v4l2::ListV4l2Cameras(*dev, v4l2::FindVideoDevices()))
    out.push_back(std::move(d));
#endif
  return out;
}

std::unique_ptr<Camera> OpenCamera(const std::string& id) {
  if (IsV4l2Id(id)) {
#ifdef TOMOFLUID_WITH_V4L2
    return v4l2::OpenV4l2Camera(id, v4l2::SystemV4l2Device());
#else
    throw std::runtime_error(
        fmt::format("camera '{}': built without TOMOFLUID_WITH_V4L2 (libv4l2)", id));
#endif
  }
#ifdef TOMOFLUID_WITH_ARAVIS
  return aravis::OpenAravisCamera(id);
#else
  throw std::runtime_error(
      fmt::format("camera '{}': no Aravis backend (built without TOMOFLUID_WITH_ARAVIS)", id));
#endif
}

}  // namespace tomofluid::capture
