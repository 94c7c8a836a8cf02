// A folder of per-frame volumes, as written by `tomofluid synth` (truth/) and `tomofluid recon`
// (out/):
//   volumes.yaml                 grid, frame indices, whether velocity is present
//   density/frame_XXXXXX.npy     float32 (nz, ny, nx), see volume.hpp
//   velocity/frame_XXXXXX.npy    float32 (nz, ny, nx, 3), m/s, when velocity is present
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

struct VolumeSequence {
  Grid grid;
  std::vector<int64_t> frames;
  bool has_velocity = false;

  void Save(const std::string& dir) const;                // writes dir/volumes.yaml
  static VolumeSequence Load(const std::string& dir);      // one-line errors naming the file
  static std::string DensityPath(const std::string& dir, int64_t frame, const char* ext = "npy");
  static std::string VelocityPath(const std::string& dir, int64_t frame);
  Volume ReadDensity(const std::string& dir, int64_t frame) const;
  VectorVolume ReadVelocity(const std::string& dir, int64_t frame) const;
};

}  // namespace tomofluid::recon
