// The Aravis (GigE Vision / USB3 Vision / in-process fake) backend. Private to the library; only
// compiled with TOMOFLUID_WITH_ARAVIS.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "tomofluid/capture/camera.hpp"

namespace tomofluid::capture::aravis {

std::vector<CameraDescription> ListAravisCameras(bool include_fake);
std::unique_ptr<Camera> OpenAravisCamera(const std::string& id);

}  // namespace tomofluid::capture::aravis
