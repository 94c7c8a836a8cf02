#include "tomofluid/synth/phantoms.hpp"

#include <algorithm>
#include <cmath>
#include <random>

namespace tomofluid::synth {

using namespace tomofluid::recon;

Volume BallPhantom(const Grid& grid, const Eigen::Vector3d& centre_m, double radius_m,
                   double density, int subsamples) {
  Volume vol(grid);
  const double h = grid.voxel_size_m;
  const double r2 = radius_m * radius_m;
  const double weight = density / (double(subsamples) * subsamples * subsamples);
#pragma omp parallel for collapse(2) schedule(static)
  for (int iz = 0; iz < grid.nz; ++iz)
    for (int iy = 0; iy < grid.ny; ++iy)
      for (int ix = 0; ix < grid.nx; ++ix) {
        const Eigen::Vector3d c = grid.VoxelCentre(ix, iy, iz);
        // Far from the surface a voxel is wholly in or out; only the shell needs subsamples.
        const double dist = (c - centre_m).norm();
        if (dist > radius_m + h) continue;
        if (dist < radius_m - h) {
          vol.at(ix, iy, iz) = float(density);
          continue;
        }
        double acc = 0.0;
        for (int a = 0; a < subsamples; ++a)
          for (int b = 0; b < subsamples; ++b)
            for (int k = 0; k < subsamples; ++k) {
              const Eigen::Vector3d p =
                  c + h * (Eigen::Vector3d(a + 0.5, b + 0.5, k + 0.5) / subsamples -
                           Eigen::Vector3d::Constant(0.5));
              if ((p - centre_m).squaredNorm() <= r2) acc += weight;
            }
        vol.at(ix, iy, iz) = float(acc);
      }
  return vol;
}

Volume BoxPhantom(const Grid& grid, const Eigen::Vector3d& min_m, const Eigen::Vector3d& max_m,
                  double density) {
  Volume vol(grid);
  const double h = grid.voxel_size_m;
  // Overlap of the voxel's extent with [lo, hi] along one axis, as a fraction of a voxel.
  auto overlap = [h](double centre, double lo, double hi) {
    const double a = std::max(centre - 0.5 * h, lo), b = std::min(centre + 0.5 * h, hi);
    return std::max(0.0, b - a) / h;
  };
  for (int iz = 0; iz < grid.nz; ++iz)
    for (int iy = 0; iy < grid.ny; ++iy)
      for (int ix = 0; ix < grid.nx; ++ix) {
        const Eigen::Vector3d c = grid.VoxelCentre(ix, iy, iz);
        vol.at(ix, iy, iz) = float(density * overlap(c.x(), min_m.x(), max_m.x()) *
                                   overlap(c.y(), min_m.y(), max_m.y()) *
                                   overlap(c.z(), min_m.z(), max_m.z()));
      }
  return vol;
}

Volume BlobPhantom(const Grid& grid, const std::vector<Blob>& blobs) {
  Volume vol(grid);
#pragma omp parallel for collapse(2) schedule(static)
  for (int iz = 0; iz < grid.nz; ++iz)
    for (int iy = 0; iy < grid.ny; ++iy)
      for (int ix = 0; ix < grid.nx; ++ix) {
        const Eigen::Vector3d c = grid.VoxelCentre(ix, iy, iz);
        double v = 0.0;
        for (const Blob& b : blobs)
          v += b.amplitude * std::exp(-0.5 * (c - b.centre_m).squaredNorm() / (b.sigma_m * b.sigma_m));
        vol.at(ix, iy, iz) = float(v);
      }
  return vol;
}

std::vector<Blob> RandomBlobs(const Grid& grid, int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const Eigen::Vector3d lo = grid.origin_m, extent = grid.MaxCorner() - grid.origin_m;
  const double side = extent.minCoeff();
  std::vector<Blob> blobs;
  for (int i = 0; i < count; ++i) {
    Blob b;
    b.amplitude = 0.5 + unit(rng);
    b.sigma_m = side * (0.04 + 0.06 * unit(rng));
    // Centres in the middle 50 % so blobs stay well inside the box.
    b.centre_m = lo + extent.cwiseProduct(Eigen::Vector3d(0.25 + 0.5 * unit(rng),
                                                          0.25 + 0.5 * unit(rng),
                                                          0.25 + 0.5 * unit(rng)));
    blobs.push_back(b);
  }
  return blobs;
}

double BallChord(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                 const Eigen::Vector3d& centre, double radius, double t_min) {
  const Eigen::Vector3d d = dir.normalized();
  const Eigen::Vector3d oc = origin - centre;
  const double b = oc.dot(d);
  const double c = oc.squaredNorm() - radius * radius;
  const double disc = b * b - c;
  if (disc <= 0.0) return 0.0;
  const double s = std::sqrt(disc);
  const double t0 = std::max(-b - s, t_min), t1 = -b + s;
  return std::max(0.0, t1 - t0);
}

}  // namespace tomofluid::synth
