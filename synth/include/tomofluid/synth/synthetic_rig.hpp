// Synthetic rigs around a grid: what synth, the tests, the benchmarks and the demo share.
//
// Cameras sit on a circle about the world y axis (the rig's rotation axis, up), all looking at
// the grid centre. At angle phi the viewing direction (camera +z) in world is
// (sin phi, 0, cos phi); camera +y is world -y (image rows go down); camera +x = y × z.
#pragma once

#include <string>
#include <vector>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::synth {

using recon::Grid;

// rt_cam_from_world of a camera at angle_rad, centre at distance_m from the grid centre.
std::array<double, 6> RingPose(const Grid& grid, double angle_rad, double distance_m);

// Telecentric cameras, one per angle (degrees), pixels_per_voxel pixels per voxel size, the
// imager just covering the grid's footprint (its diagonal in x/z when covers_diagonal).
std::vector<calib::CameraModel> OrthographicRing(const Grid& grid,
                                                 const std::vector<double>& angles_deg,
                                                 double pixels_per_voxel = 1.0,
                                                 bool covers_diagonal = false);

struct PerspectiveRingOptions {
  std::string lensmodel = "LENSMODEL_OPENCV8";  // or LENSMODEL_PINHOLE
  // Centre distance in units of the grid's largest side; 3 gives a ~20° field of view.
  double distance_in_box_sizes = 3.0;
  // Imager size, pixels. 0, 0: from the grid (one pixel per voxel at the centre); else this
  // size, with the focal length scaled so that the box's silhouette still fits it (e.g. 1024 x
  // 1024: several pixels per voxel, as a real camera has).
  int width = 0, height = 0;
  // OPENCV8 distortion (k1, k2, p1, p2, k3, k4, k5, k6); mild barrel by default.
  std::vector<double> distortion = {-0.08, 0.02, 0.0005, -0.0003, 0.0, 0.0, 0.0, 0.0};
};
std::vector<calib::CameraModel> PerspectiveRing(const Grid& grid,
                                                const std::vector<double>& angles_deg,
                                                const PerspectiveRingOptions& options = {});

}  // namespace tomofluid::synth
