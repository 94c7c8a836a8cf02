// The recording header of the tests' 12-bit Mono16 intensity recordings (issue 14's camera
// model), one camera entry per rig camera at the rig camera's size.
#pragma once

#include <vector>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/capture/recording.hpp"

namespace tomofluid::testing {

inline capture::RecordingInfo IntensityRecordingInfo(const std::vector<calib::CameraModel>& cameras) {
  capture::RecordingInfo info;
  info.frame_rate_hz = 100;
  info.quantity = "intensity";
  for (const calib::CameraModel& cam : cameras) {
    capture::RecordingCamera rc;
    rc.name = cam.name;
    rc.width = cam.width;
    rc.height = cam.height;
    rc.pixel_format = "Mono16";
    rc.bit_depth = 12;
    info.cameras.push_back(rc);
  }
  return info;
}

}  // namespace tomofluid::testing
