// Analytic phantoms with known line integrals, for tests, benchmarks and examples.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "tomofluid/recon/volume.hpp"

namespace tomofluid::synth {

using recon::Grid;
using recon::Volume;

// A uniform ball of the given density, voxelized by partial volume (subsamples^3 points per
// voxel), so its voxel sum equals density * (4/3) pi r^3 to the subsampling accuracy.
Volume BallPhantom(const Grid& grid, const Eigen::Vector3d& centre_m, double radius_m,
                   double density = 1.0, int subsamples = 4);
// A uniform axis-aligned box [min_m, max_m], partial-volume voxelized exactly.
Volume BoxPhantom(const Grid& grid, const Eigen::Vector3d& min_m, const Eigen::Vector3d& max_m,
                  double density = 1.0);
// A sum of isotropic Gaussian blobs (smooth, like a diffuse plume): amplitude, centre, sigma.
struct Blob {
  double amplitude;
  Eigen::Vector3d centre_m;
  double sigma_m;
};
Volume BlobPhantom(const Grid& grid, const std::vector<Blob>& blobs);
// Random blobs inside the grid's central region, reproducible from seed.
std::vector<Blob> RandomBlobs(const Grid& grid, int count, unsigned seed);

// Exact chord length (m) of the ray origin + t * dir, t in t_range, through a ball.
double BallChord(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                 const Eigen::Vector3d& centre, double radius, double t_min);

}  // namespace tomofluid::synth
