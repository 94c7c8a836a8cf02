#include "tomofluid/recon/volume.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

namespace tomofluid::recon {

std::string Grid::Check() const {
  if (nx <= 0 || ny <= 0 || nz <= 0)
    return fmt::format("grid: dimensions {}x{}x{}, expected all > 0", nx, ny, nz);
  if (!(voxel_size_m > 0.0) || !std::isfinite(voxel_size_m))
    return fmt::format("grid: voxel_size_m = {}, expected a finite value > 0", voxel_size_m);
  if (!origin_m.allFinite()) return "grid: origin_m is not finite";
  return {};
}

Grid Grid::Centred(int nx, int ny, int nz, double voxel_size_m) {
  Grid g;
  g.nx = nx;
  g.ny = ny;
  g.nz = nz;
  g.voxel_size_m = voxel_size_m;
  g.origin_m = -0.5 * voxel_size_m * Eigen::Vector3d(nx, ny, nz);
  return g;
}

Grid Grid::FromBox(const calib::VolumeBox& box) {
  Grid g;
  g.voxel_size_m = box.voxel_size_m;
  g.origin_m = box.min_m;
  const Eigen::Vector3d extent = (box.max_m - box.min_m) / box.voxel_size_m;
  g.nx = std::max(1, int(std::lround(extent.x())));
  g.ny = std::max(1, int(std::lround(extent.y())));
  g.nz = std::max(1, int(std::lround(extent.z())));
  return g;
}

calib::VolumeBox Grid::ToBox() const {
  calib::VolumeBox box;
  box.min_m = origin_m;
  box.max_m = MaxCorner();
  box.voxel_size_m = voxel_size_m;
  return box;
}

float Volume::Max() const {
  return data.empty() ? 0.0f : *std::max_element(data.begin(), data.end());
}

}  // namespace tomofluid::recon
