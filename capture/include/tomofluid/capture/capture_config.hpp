// A capture rig file (configs/capture/<rig>.yaml): the cameras of a recording, by id, with their
// settings, and the recording-wide trigger, length, ring and timestamp options that
// `tomofluid capture record --config` starts from (its flags override the file). Keys,
// defaults and units are documented in docs/formats.md ("Capture rig file") and in the
// example configs:
//
//   recording:
//     trigger: software           # required: software | free_run | hardware
//     trigger_rate_hz: 25.0       # software trigger: groups per second at most (0 = as fast)
//     frames: 100                 # or seconds: 10 (at most one of them; default frames: 100)
//     ring_seconds: 0.5           # ring per camera, in seconds of frames (or ring_slots: N)
//     ring_max_mb: 512
//     timestamps: host            # host | device
//     storage: raw                # raw (frames.raw container) | tiff (a TIFF per frame)
//     skip_incomplete: false
//     group_timeout_ms: 2000
//     stall_timeout_ms: 5000
//   cameras:                      # required, at least one
//     - id: 127.0.0.1             # required: what `tomofluid capture list` shows
//       name: cam0                # folder name (default cam<i>)
//       pixel_format: Mono8       # required
//       offset_x: 0               # ROI, sensor pixels (width/height 0 = the whole sensor)
//       offset_y: 0
//       width: 512
//       height: 512
//       exposure_us: 5000         # absent or null: keep the camera's
//       gain: 0.0                 # absent or null: keep the camera's
//       frame_rate_hz: 100.0      # free run: absent or null keeps the camera's
//       trigger_source: Line1     # hardware trigger input (default Line1)
//       packet_size: 0            # GigE Vision packet size, bytes (0 = negotiated)
//       buffers: 32               # backend buffers
//
// Every reader error is one line naming the file and the key:
//   "rig.yaml: cameras[1].exposure_us: found 'fast' (expected a number in us)",
//   "rig.yaml: recording.triger: unknown key (expected one of: trigger, ...)".
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "tomofluid/capture/camera.hpp"
#include "tomofluid/capture/recorder.hpp"

namespace tomofluid::capture {

struct CaptureCameraConfig {
  std::string id;    // OpenCamera's id
  std::string name;  // recording folder name; empty = cam<i>
  CameraSettings settings;  // settings.trigger is the recording's trigger
};

struct CaptureConfig {
  std::vector<CaptureCameraConfig> cameras;
  // The recorder's options; out_dir, camera_names and on_stats are left for the caller.
  // recorder.frames and recorder.duration_s carry `frames` / `seconds`.
  RecorderOptions recorder;
  // Empty if valid, else the first problem with its key, e.g.
  // "cameras[0].buffers = 1, expected >= 2" or "recording.frames = 0, expected >= 1".
  std::string Check() const;
  // Reads a parsed rig file; `source` names it in errors. Throws std::runtime_error.
  static CaptureConfig FromYaml(const YAML::Node& root, const std::string& source);
};

// Reads and checks a capture rig file. Throws std::runtime_error "<path>: <key>: <problem>".
CaptureConfig LoadCaptureConfig(const std::string& path);

}  // namespace tomofluid::capture
