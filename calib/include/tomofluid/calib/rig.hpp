// The rig file (rig.yaml) and mrcal .cameramodel files. Schema: docs/formats.md.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "tomofluid/calib/camera.hpp"

namespace tomofluid::calib {

// The reconstruction volume: an axis-aligned box in world coordinates and a voxel size.
struct VolumeBox {
  Eigen::Vector3d min_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d max_m = Eigen::Vector3d::Zero();
  double voxel_size_m = 0.0;
  std::string Check() const;  // empty if valid
};

struct Rig {
  std::vector<CameraModel> cameras;
  std::optional<VolumeBox> volume;
};

// Reads rig.yaml. Every error names the file and key:
//   "rig.yaml: cameras[2].imagersize: missing (expected [width, height])".
// Unknown keys are rejected. A camera given as `cameramodel: file.cameramodel` is read from that
// file (relative to the rig file's folder); `name` may accompany it, else the camera is named
// after the file (cam1.cameramodel -> cam1). Camera names must be unique.
Rig LoadRig(const std::string& path);
// Writes rig.yaml; cameras are written inline (full precision), never as references. Throws
// std::runtime_error, writing nothing, for a rig LoadRig would reject (no cameras, an invalid
// camera, repeated names, an invalid volume) or if the file cannot be written.
void SaveRig(const Rig& rig, const std::string& path);

// mrcal .cameramodel (a Python-literal dict: lensmodel, intrinsics, extrinsics = rt_cam_ref,
// imagersize). Reading goes through libmrcal's parser. Writing is our own, at full precision
// (mrcal's C writer prints 6 decimals and loses small distortion terms). Orthographic cameras
// have no mrcal equivalent: SaveCameraModel throws for them. LoadCameraModel names the camera
// after the file (dir/cam1.cameramodel -> cam1). Both throw std::runtime_error naming the file.
CameraModel LoadCameraModel(const std::string& path);
void SaveCameraModel(const CameraModel& camera, const std::string& path);

}  // namespace tomofluid::calib
