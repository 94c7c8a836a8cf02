#include "tomofluid/capture/capture_config.hpp"

#include <limits>
#include <set>

#include <fmt/format.h>

#include "tomofluid/base/yaml_reader.hpp"

namespace tomofluid::capture {
namespace {

using base::YamlMap;

const std::vector<std::string> kRecordingKeys = {
    "trigger",     "trigger_rate_hz", "frames",          "seconds",
    "ring_slots",  "ring_seconds",    "ring_max_mb",     "timestamps",
    "skip_incomplete", "group_timeout_ms", "stall_timeout_ms", "storage"};
const std::vector<std::string> kCameraKeys = {
    "id",     "name",        "pixel_format", "offset_x",      "offset_y",
    "width",  "height",      "exposure_us",  "gain",          "frame_rate_hz",
    "trigger_source", "packet_size", "buffers"};

void ReadRecording(YamlMap m, CaptureConfig* c) {
  m.Declare(kRecordingKeys);
  m.RejectUnknown();
  RecorderOptions& o = c->recorder;
  const std::string trigger = m.Required<std::string>("trigger", "software, free_run or hardware");
  const auto mode = ParseTriggerMode(trigger);
  if (!mode)
    m.Fail("trigger", fmt::format("found '{}'", trigger), "software, free_run or hardware");
  o.trigger = *mode;
  m.Read("trigger_rate_hz", &o.trigger_rate_hz, "a rate in Hz");
  const bool have_frames = m.Read("frames", &o.frames, "an integer number of frame groups");
  const bool have_seconds = m.Read("seconds", &o.duration_s, "a duration in s");
  if (have_frames && have_seconds)
    m.Fail("seconds", "given with recording.frames",
           "one of them: the length of the recording in frame groups or in seconds");
  if (have_seconds) o.frames = RecorderOptions::kUnlimitedFrames;
  m.Read("ring_slots", &o.ring_slots, "an integer (0 = from ring_seconds)");
  m.Read("ring_seconds", &o.ring_seconds, "a duration in s");
  double ring_max_mb = double(o.ring_max_bytes) / double(1 << 20);
  if (m.Read("ring_max_mb", &ring_max_mb, "a size in MiB")) {
    if (!(ring_max_mb > 0.0) || ring_max_mb > 1e6)
      m.Fail("ring_max_mb", fmt::format("found {}", ring_max_mb), "a size in MiB in (0, 1e6]");
    o.ring_max_bytes = size_t(ring_max_mb * double(1 << 20));
  }
  m.Read("timestamps", &o.timestamp_source, "host or device");
  bool skip = !o.write_incomplete;
  m.Read("skip_incomplete", &skip, "true or false");
  o.write_incomplete = !skip;
  m.Read("group_timeout_ms", &o.group_timeout_ms, "an integer in ms");
  m.Read("stall_timeout_ms", &o.stall_timeout_ms, "an integer in ms");
  std::string storage;
  if (m.Read("storage", &storage, "raw or tiff")) {
    const auto parsed = ParseFrameStorage(storage);
    if (!parsed) m.Fail("storage", fmt::format("found '{}'", storage), "raw or tiff");
    o.storage = *parsed;
  }
}

CaptureCameraConfig ReadCamera(YamlMap m, TriggerMode trigger) {
  m.Declare(kCameraKeys);
  m.RejectUnknown();
  CaptureCameraConfig c;
  c.id = m.Required<std::string>("id", "a camera id as `tomofluid capture list` shows it");
  m.Read("name", &c.name, "a folder name");
  CameraSettings& s = c.settings;
  s.pixel_format = m.Required<std::string>("pixel_format", "a GenICam pixel format, e.g. Mono8");
  m.Read("offset_x", &s.offset_x, "an integer in pixels");
  m.Read("offset_y", &s.offset_y, "an integer in pixels");
  m.Read("width", &s.width, "an integer in pixels (0 = sensor)");
  m.Read("height", &s.height, "an integer in pixels (0 = sensor)");
  double v = 0.0;
  if (m.Read("exposure_us", &v, "a number in us")) s.exposure_us = v;
  if (m.Read("gain", &v, "a number in the camera's gain unit")) s.gain = v;
  if (m.Read("frame_rate_hz", &v, "a rate in Hz")) s.frame_rate_hz = v;
  m.Read("trigger_source", &s.trigger_source, "a GenICam TriggerSource, e.g. Line1");
  m.Read("packet_size", &s.packet_size, "an integer in bytes (0 = negotiated)");
  m.Read("buffers", &s.num_buffers, "an integer number of buffers");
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
    if (!ids.insert(c.id).second)
      return fmt::format("{}id: '{}' is listed twice (expected unique ids)", k, c.id);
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
  YamlMap top(root, source, "", "a map with the keys recording and cameras",
              base::YamlRules::Lenient());
  top.Declare({"recording", "cameras"});
  top.RejectUnknown();
  CaptureConfig c;
  ReadRecording(top.Map("recording", "a map with at least trigger", /*required=*/true), &c);
  const base::YamlList cams = top.List("cameras", "a list of cameras");
  if (cams.size() == 0) cams.Fail("found an empty list", "at least one `- id: ...` entry");
  for (size_t i = 0; i < cams.size(); ++i)
    c.cameras.push_back(
        ReadCamera(cams.Map(i, "a camera with id and pixel_format"), c.recorder.trigger));
  if (const std::string p = c.Check(); !p.empty()) base::ThrowCheckError(source, "", p);
  return c;
}

CaptureConfig LoadCaptureConfig(const std::string& path) {
  return CaptureConfig::FromYaml(
      base::LoadYamlFile(path, "a capture rig file, e.g. configs/capture/fake_gige.yaml"), path);
}

}  // namespace tomofluid::capture
