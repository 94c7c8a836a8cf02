#include "tomofluid/capture/capture_config.hpp"

#include <limits>
#include <set>

#include <fmt/format.h>

#include "yaml_reader.hpp"

namespace tomofluid::capture {
namespace {

using detail::YamlReader;

constexpr const char* kRecordingKeys[] = {
    "trigger",     "trigger_rate_hz", "frames",          "seconds",
    "ring_slots",  "ring_seconds",    "ring_max_mb",     "timestamps",
    "skip_incomplete", "group_timeout_ms", "stall_timeout_ms", "storage"};
constexpr const char* kCameraKeys[] = {
    "id",     "name",        "pixel_format", "offset_x",      "offset_y",
    "width",  "height",      "exposure_us",  "gain",          "frame_rate_hz",
    "trigger_source", "packet_size", "buffers"};

template <size_t N>
std::vector<std::string> Keys(const char* const (&keys)[N]) {
  return std::vector<std::string>(keys, keys + N);
}

void ReadRecording(const YamlReader& r, const YAML::Node& m, CaptureConfig* c) {
  const std::string k = "recording.";
  if (!m.IsMap()) r.Fail("recording", "not a map (expected trigger, frames or seconds, ...)");
  r.CheckKeys(m, k, Keys(kRecordingKeys));
  RecorderOptions& o = c->recorder;
  const std::string trigger = r.Scalar<std::string>(
      r.Required(m, k, "trigger", "software, free_run or hardware"), k + "trigger", "a string");
  const auto mode = ParseTriggerMode(trigger);
  if (!mode) r.Fail(k + "trigger", fmt::format("'{}' (expected software, free_run or hardware)", trigger));
  o.trigger = *mode;
  r.Optional(m, k, "trigger_rate_hz", "a rate in Hz", &o.trigger_rate_hz);
  const bool have_frames = r.Optional(m, k, "frames", "an integer number of frame groups", &o.frames);
  const bool have_seconds = r.Optional(m, k, "seconds", "a duration in s", &o.duration_s);
  if (have_frames && have_seconds)
    r.Fail(k + "seconds", "given with recording.frames (expected one of them: the length of the "
                          "recording in frame groups or in seconds)");
  if (have_seconds) o.frames = RecorderOptions::kUnlimitedFrames;
  r.Optional(m, k, "ring_slots", "an integer (0 = from ring_seconds)", &o.ring_slots);
  r.Optional(m, k, "ring_seconds", "a duration in s", &o.ring_seconds);
  double ring_max_mb = double(o.ring_max_bytes) / double(1 << 20);
  if (r.Optional(m, k, "ring_max_mb", "a size in MiB", &ring_max_mb)) {
    if (!(ring_max_mb > 0.0) || ring_max_mb > 1e6)
      r.Fail(k + "ring_max_mb", fmt::format("{} (expected a size in MiB in (0, 1e6])", ring_max_mb));
    o.ring_max_bytes = size_t(ring_max_mb * double(1 << 20));
  }
  r.Optional(m, k, "timestamps", "host or device", &o.timestamp_source);
  bool skip = !o.write_incomplete;
  r.Optional(m, k, "skip_incomplete", "true or false", &skip);
  o.write_incomplete = !skip;
  r.Optional(m, k, "group_timeout_ms", "an integer in ms", &o.group_timeout_ms);
  r.Optional(m, k, "stall_timeout_ms", "an integer in ms", &o.stall_timeout_ms);
  std::string storage;
  if (r.Optional(m, k, "storage", "raw or tiff", &storage)) {
    const auto parsed = ParseFrameStorage(storage);
    if (!parsed) r.Fail(k + "storage", fmt::format("'{}' (expected raw or tiff)", storage));
    o.storage = *parsed;
  }
}

CaptureCameraConfig ReadCamera(const YamlReader& r, const YAML::Node& m, const std::string& k,
                               TriggerMode trigger) {
  r.CheckKeys(m, k, Keys(kCameraKeys));
  CaptureCameraConfig c;
  c.id = r.Scalar<std::string>(r.Required(m, k, "id", "a camera id as `tomofluid capture list` shows it"),
                               k + "id", "a string");
  r.Optional(m, k, "name", "a folder name", &c.name);
  CameraSettings& s = c.settings;
  s.pixel_format = r.Scalar<std::string>(
      r.Required(m, k, "pixel_format", "a GenICam pixel format, e.g. Mono8"), k + "pixel_format",
      "a string");
  r.Optional(m, k, "offset_x", "an integer in pixels", &s.offset_x);
  r.Optional(m, k, "offset_y", "an integer in pixels", &s.offset_y);
  r.Optional(m, k, "width", "an integer in pixels (0 = sensor)", &s.width);
  r.Optional(m, k, "height", "an integer in pixels (0 = sensor)", &s.height);
  double v = 0.0;
  if (r.Optional(m, k, "exposure_us", "a number in us", &v)) s.exposure_us = v;
  if (r.Optional(m, k, "gain", "a number in the camera's gain unit", &v)) s.gain = v;
  if (r.Optional(m, k, "frame_rate_hz", "a rate in Hz", &v)) s.frame_rate_hz = v;
  r.Optional(m, k, "trigger_source", "a GenICam TriggerSource, e.g. Line1", &s.trigger_source);
  r.Optional(m, k, "packet_size", "an integer in bytes (0 = negotiated)", &s.packet_size);
  r.Optional(m, k, "buffers", "an integer number of buffers", &s.num_buffers);
  s.trigger = trigger;
  return c;
}

}  // namespace

std::string CaptureConfig::Check() const {
  if (cameras.empty()) return "cameras: empty (expected at least one camera)";
  std::set<std::string> ids, names;
  for (size_t i = 0; i < cameras.size(); ++i) {
    const CaptureCameraConfig& c = cameras[i];
    const std::string k = fmt::format("cameras[{}].", i);
    if (c.id.empty()) return k + "id: empty (expected a camera id)";
    if (!ids.insert(c.id).second) return fmt::format("{}id: '{}' is listed twice", k, c.id);
    if (!c.name.empty() && !names.insert(c.name).second)
      return fmt::format("{}name: '{}' is used twice (expected unique folder names)", k, c.name);
    const CameraSettings& s = c.settings;
    if (s.offset_x < 0) return fmt::format("{}offset_x = {}, expected >= 0", k, s.offset_x);
    if (s.offset_y < 0) return fmt::format("{}offset_y = {}, expected >= 0", k, s.offset_y);
    if (s.width < 0) return fmt::format("{}width = {}, expected >= 0 (0 = sensor)", k, s.width);
    if (s.height < 0) return fmt::format("{}height = {}, expected >= 0 (0 = sensor)", k, s.height);
    if (s.exposure_us && !(*s.exposure_us > 0.0))
      return fmt::format("{}exposure_us = {}, expected > 0", k, *s.exposure_us);
    if (s.frame_rate_hz && !(*s.frame_rate_hz > 0.0))
      return fmt::format("{}frame_rate_hz = {}, expected > 0", k, *s.frame_rate_hz);
    if (s.packet_size < 0)
      return fmt::format("{}packet_size = {}, expected >= 0 (0 = negotiated)", k, s.packet_size);
    if (s.num_buffers < 2) return fmt::format("{}buffers = {}, expected >= 2", k, s.num_buffers);
    if (s.pixel_format.empty()) return k + "pixel_format: empty (expected e.g. Mono8)";
  }
  const RecorderOptions& o = recorder;
  if (o.frames < 1) return fmt::format("recording.frames = {}, expected >= 1", o.frames);
  if (!(o.duration_s >= 0.0))
    return fmt::format("recording.seconds = {}, expected > 0", o.duration_s);
  if (!(o.trigger_rate_hz >= 0.0))
    return fmt::format("recording.trigger_rate_hz = {}, expected >= 0 (0 = as fast as delivered)",
                       o.trigger_rate_hz);
  if (o.ring_slots < 0 || o.ring_slots == 1)
    return fmt::format("recording.ring_slots = {}, expected 0 (from ring_seconds) or >= 2",
                       o.ring_slots);
  if (!(o.ring_seconds > 0.0))
    return fmt::format("recording.ring_seconds = {}, expected > 0", o.ring_seconds);
  if (o.timestamp_source != "host" && o.timestamp_source != "device")
    return fmt::format("recording.timestamps = '{}', expected host or device", o.timestamp_source);
  if (o.group_timeout_ms < 1)
    return fmt::format("recording.group_timeout_ms = {}, expected >= 1", o.group_timeout_ms);
  if (o.stall_timeout_ms < 1)
    return fmt::format("recording.stall_timeout_ms = {}, expected >= 1", o.stall_timeout_ms);
  return {};
}

CaptureConfig CaptureConfig::FromYaml(const YAML::Node& root, const std::string& source) {
  const YamlReader r(source);
  if (!root.IsMap()) r.Fail("", "not a YAML map (expected the keys recording and cameras)");
  r.CheckKeys(root, "", {"recording", "cameras"});
  CaptureConfig c;
  ReadRecording(r, r.Required(root, "", "recording", "a map with at least trigger"), &c);
  const YAML::Node cams = r.Required(root, "", "cameras", "a list of cameras");
  if (!cams.IsSequence() || cams.size() == 0)
    r.Fail("cameras", "not a list of cameras (expected at least one `- id: ...` entry)");
  for (size_t i = 0; i < cams.size(); ++i) {
    const std::string k = fmt::format("cameras[{}]", i);
    if (!cams[i].IsMap()) r.Fail(k, "not a map (expected a camera with id and pixel_format)");
    c.cameras.push_back(ReadCamera(r, cams[i], k + ".", c.recorder.trigger));
  }
  if (const std::string p = c.Check(); !p.empty()) r.Fail("", p);
  return c;
}

CaptureConfig LoadCaptureConfig(const std::string& path) {
  const YamlReader r(path);
  return CaptureConfig::FromYaml(r.LoadFile(" (expected a capture rig file, e.g. "
                                            "configs/capture/fake_gige.yaml)"),
                                 path);
}

}  // namespace tomofluid::capture
