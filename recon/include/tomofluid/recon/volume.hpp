// Density (and velocity) volumes on an axis-aligned grid. See docs/conventions.md.
//
// Memory order, used everywhere: x fastest, then y, then z:
//   index(ix, iy, iz) = ix + nx * (iy + ny * iz).
// As a NumPy array this is shape (nz, ny, nx) in C order. y is up.
// Voxel (ix, iy, iz) has its centre at origin_m + voxel_size_m * (ix + 0.5, iy + 0.5, iz + 0.5),
// so the grid covers [origin_m, origin_m + voxel_size_m * (nx, ny, nz)].
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "tomofluid/calib/rig.hpp"

namespace tomofluid::recon {

struct Grid {
  int nx = 0, ny = 0, nz = 0;
  double voxel_size_m = 0.0;
  Eigen::Vector3d origin_m = Eigen::Vector3d::Zero();  // min corner of the box

  std::size_t size() const { return std::size_t(nx) * ny * nz; }
  std::size_t Index(int ix, int iy, int iz) const {
    return std::size_t(ix) + std::size_t(nx) * (std::size_t(iy) + std::size_t(ny) * iz);
  }
  Eigen::Vector3d VoxelCentre(int ix, int iy, int iz) const {
    return origin_m + voxel_size_m * Eigen::Vector3d(ix + 0.5, iy + 0.5, iz + 0.5);
  }
  Eigen::Vector3d MaxCorner() const {
    return origin_m + voxel_size_m * Eigen::Vector3d(nx, ny, nz);
  }
  bool operator==(const Grid& o) const {
    return nx == o.nx && ny == o.ny && nz == o.nz && voxel_size_m == o.voxel_size_m &&
           origin_m == o.origin_m;
  }
  std::string Check() const;  // empty if valid
  // The grid that covers box with its voxel size (dimensions rounded to the nearest voxel).
  static Grid FromBox(const calib::VolumeBox& box);
  // nx x ny x nz voxels of side voxel_size_m, centred on the world origin.
  static Grid Centred(int nx, int ny, int nz, double voxel_size_m);
  calib::VolumeBox ToBox() const;
};

// A scalar field on a grid (density: optical depth per metre, or any linear quantity).
struct Volume {
  Grid grid;
  std::vector<float> data;

  Volume() = default;
  explicit Volume(const Grid& g, float value = 0.0f) : grid(g), data(g.size(), value) {}
  float& at(int ix, int iy, int iz) { return data[grid.Index(ix, iy, iz)]; }
  float at(int ix, int iy, int iz) const { return data[grid.Index(ix, iy, iz)]; }
  float Max() const;
};

// A velocity field on a grid, m/s, collocated with the voxel centres, 3 components per voxel
// interleaved: data[3 * index + c], c = 0 (x), 1 (y), 2 (z).
struct VectorVolume {
  Grid grid;
  std::vector<float> data;

  VectorVolume() = default;
  explicit VectorVolume(const Grid& g) : grid(g), data(3 * g.size(), 0.0f) {}
};

// The field sampled at the voxel centres of `target` (world coordinates), trilinearly between
// the source's voxel centres (clamped to them at its border half-voxel), 0 outside the source's
// box: how a reconstruction on a coarser (or other) grid is compared with the truth's. A source
// already on `target` is returned as it is (moved, not copied).
Volume ResampleOnto(Volume source, const Grid& target);
VectorVolume ResampleOnto(VectorVolume source, const Grid& target);

}  // namespace tomofluid::recon
