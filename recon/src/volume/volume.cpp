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

namespace {

// Calls f(target index, source indices[8], weights[8]) for every target voxel inside the
// source's box; the others are left at 0.
template <typename F>
void ForEachTrilinear(const Grid& source, const Grid& target, F&& f) {
  const Eigen::Vector3d lo = source.origin_m, hi = source.MaxCorner();
  const int n[3] = {source.nx, source.ny, source.nz};
#pragma omp parallel for schedule(static)
  for (int iz = 0; iz < target.nz; ++iz)
    for (int iy = 0; iy < target.ny; ++iy)
      for (int ix = 0; ix < target.nx; ++ix) {
        const Eigen::Vector3d p = target.VoxelCentre(ix, iy, iz);
        if ((p.array() < lo.array()).any() || (p.array() > hi.array()).any()) continue;
        // Continuous source index of p, voxel centres at integers.
        const Eigen::Vector3d c = (p - lo) / source.voxel_size_m - Eigen::Vector3d::Constant(0.5);
        int i0[3], i1[3];
        double w1[3];
        for (int a = 0; a < 3; ++a) {
          const double q = std::clamp(c[a], 0.0, double(n[a] - 1));
          i0[a] = std::min(int(q), n[a] - 1);
          i1[a] = std::min(i0[a] + 1, n[a] - 1);
          w1[a] = q - i0[a];
        }
        std::size_t idx[8];
        double w[8];
        for (int k = 0; k < 8; ++k) {
          const int jx = k & 1 ? i1[0] : i0[0], jy = k & 2 ? i1[1] : i0[1],
                    jz = k & 4 ? i1[2] : i0[2];
          idx[k] = source.Index(jx, jy, jz);
          w[k] = (k & 1 ? w1[0] : 1.0 - w1[0]) * (k & 2 ? w1[1] : 1.0 - w1[1]) *
                 (k & 4 ? w1[2] : 1.0 - w1[2]);
        }
        f(target.Index(ix, iy, iz), idx, w);
      }
}

}  // namespace

Volume ResampleOnto(Volume source, const Grid& target) {
  if (source.grid == target) return source;
  Volume out(target);
  ForEachTrilinear(source.grid, target, [&](std::size_t t, const std::size_t* idx,
                                            const double* w) {
    double v = 0.0;
    for (int k = 0; k < 8; ++k) v += w[k] * source.data[idx[k]];
    out.data[t] = float(v);
  });
  return out;
}

VectorVolume ResampleOnto(VectorVolume source, const Grid& target) {
  if (source.grid == target) return source;
  VectorVolume out(target);
  ForEachTrilinear(source.grid, target, [&](std::size_t t, const std::size_t* idx,
                                            const double* w) {
    for (int c = 0; c < 3; ++c) {
      double v = 0.0;
      for (int k = 0; k < 8; ++k) v += w[k] * source.data[3 * idx[k] + c];
      out.data[3 * t + c] = float(v);
    }
  });
  return out;
}

}  // namespace tomofluid::recon
