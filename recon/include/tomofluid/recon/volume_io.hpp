// Reconstruction output files: NumPy .npy (analysis) and OpenVDB .vdb (Blender, Houdini,
// ParaView). DESIGN.md "Reconstruction output".
//
// .npy: format version 1.0, dtype '<f4', C order. A Volume is written as shape (nz, ny, nx) —
// its memory order (x fastest) is exactly C order of that shape, so volume.at(x, y, z) is
// numpy's a[z, y, x]. A VectorVolume is (nz, ny, nx, 3), component 0 = x. A 2-D image is
// (rows, cols). .npy carries no voxel size or origin: a Volume read without a grid gets
// voxel_size_m = 1 and origin 0; with a grid, the shape is checked against it and the result
// carries that grid. Readers accept format versions 1.0, 2.0 and 3.0, dtype '<f4' or '<f8'
// (converted to float; values beyond float's range become +-inf), and C order only; every
// problem is one std::runtime_error line naming the file: bad magic, malformed header, wrong
// dtype or shape, truncated or trailing data.
//
// .vdb: a FloatGrid "density" (class GRID_FOG_VOLUME, background 0) and, when given, a Vec3SGrid
// "velocity" (m/s, world space, vector type VEC_CONTRAVARIANT_RELATIVE). Voxel (ix, iy, iz) of
// the Grid is VDB index coordinate (ix, iy, iz); the transform is linear with the voxel size
// and a translation, so transform.indexToWorld(ijk) is the voxel centre
// grid.VoxelCentre(ix, iy, iz) in metres. Voxels within a tolerance of 0 stay inactive (see
// VdbWriteOptions), which keeps empty space out of the file. Each grid carries metadata
// "tomofluid_dims" (Vec3i: nx, ny, nz) so ReadVdbGridInfo can rebuild the Grid.
//
// Writers write to a temporary file next to the target and rename it, so a crash never leaves a
// half-written file under the final name; failures throw std::runtime_error naming the file.
// Functions are thread-safe (OpenVDB is initialised once, on first use).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

// ---- NumPy .npy ----

// An n-dimensional float array as read from a .npy file, C order.
struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<float> data;
};

// Writes data (product(shape) floats, C order) as a version 1.0 '<f4' .npy.
void WriteNpyArray(const std::string& path, const std::vector<int64_t>& shape, const float* data);
NpyArray ReadNpyArray(const std::string& path);

void WriteNpy(const std::string& path, const Volume& volume);          // (nz, ny, nx)
void WriteNpy(const std::string& path, const VectorVolume& velocity);  // (nz, ny, nx, 3)
void WriteNpyImage(const std::string& path, const cv::Mat& image);     // CV_32FC1, (rows, cols)

// Shape (nz, ny, nx); the grid gets those dimensions, voxel_size_m 1 and origin 0.
Volume ReadNpy(const std::string& path);
// Shape must be (grid.nz, grid.ny, grid.nx); the volume carries `grid`.
Volume ReadNpy(const std::string& path, const Grid& grid);
VectorVolume ReadNpyVector(const std::string& path);  // (nz, ny, nx, 3)
VectorVolume ReadNpyVector(const std::string& path, const Grid& grid);
cv::Mat ReadNpyImage(const std::string& path);  // (rows, cols) -> CV_32FC1

// ---- OpenVDB .vdb ----

// False when built without OpenVDB (TOMOFLUID_WITH_OPENVDB): the Vdb functions then throw.
bool VdbAvailable();

struct VdbWriteOptions {
  // Density voxels with |value| <= density_inactive_fraction * max|density| are left inactive
  // (read back as the background 0). 1e-4 drops reconstruction noise in empty space while
  // keeping any visible detail of the plume; 0 keeps every non-zero voxel.
  double density_inactive_fraction = 1e-4;
  // Velocity voxels whose every component has |u_c| <= this (m/s) are left inactive.
  double velocity_inactive_m_per_s = 0.0;
  std::string Check() const;  // empty if valid
};

// Writes density (and velocity, borrowed for the call, if not null; it must be on a grid of
// the same dimensions, voxel size and origin).
void WriteVdb(const std::string& path, const Volume& density,
              const VectorVolume* velocity = nullptr, const VdbWriteOptions& options = {});
// The Grid a .vdb's "density" grid was written from (its transform and tomofluid_dims).
Grid ReadVdbGridInfo(const std::string& path);
// Reads grid "density" onto `grid`; throws naming the file if the grid is missing or its
// transform does not match grid's voxel size and origin.
Volume ReadVdbDensity(const std::string& path, const Grid& grid);
// Reads grid "velocity" onto `grid`, same checks.
VectorVolume ReadVdbVelocity(const std::string& path, const Grid& grid);

}  // namespace tomofluid::recon
