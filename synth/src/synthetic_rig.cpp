#include "tomofluid/synth/synthetic_rig.hpp"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace tomofluid::synth {

using namespace tomofluid::recon;

namespace {
constexpr double kDegToRad = M_PI / 180.0;

Eigen::Vector3d GridCentre(const Grid& grid) { return 0.5 * (grid.origin_m + grid.MaxCorner()); }
}  // namespace

std::array<double, 6> RingPose(const Grid& grid, double angle_rad, double distance_m) {
  const Eigen::Vector3d z_cam(std::sin(angle_rad), 0.0, std::cos(angle_rad));
  const Eigen::Vector3d y_cam(0.0, -1.0, 0.0);
  const Eigen::Vector3d x_cam = y_cam.cross(z_cam);
  calib::Pose cam_from_world;
  cam_from_world.rotation.row(0) = x_cam.transpose();
  cam_from_world.rotation.row(1) = y_cam.transpose();
  cam_from_world.rotation.row(2) = z_cam.transpose();
  const Eigen::Vector3d centre_world = GridCentre(grid) - distance_m * z_cam;
  cam_from_world.translation = -(cam_from_world.rotation * centre_world);
  return cam_from_world.ToRt();
}

std::vector<calib::CameraModel> OrthographicRing(const Grid& grid,
                                                 const std::vector<double>& angles_deg,
                                                 double pixels_per_voxel, bool covers_diagonal) {
  if (!(pixels_per_voxel > 0.0)) throw std::invalid_argument("OrthographicRing: pixels_per_voxel");
  const double px_per_m = pixels_per_voxel / grid.voxel_size_m;
  const double footprint = covers_diagonal ? std::hypot(grid.nx, grid.nz) : std::max(grid.nx, grid.nz);
  const int width = int(std::ceil(footprint * pixels_per_voxel));
  const int height = int(std::ceil(grid.ny * pixels_per_voxel));
  const double distance = 2.0 * grid.voxel_size_m * std::max({grid.nx, grid.ny, grid.nz});
  std::vector<calib::CameraModel> cameras;
  for (std::size_t i = 0; i < angles_deg.size(); ++i) {
    calib::CameraModel cam;
    cam.name = fmt::format("cam{}", i);
    cam.width = width;
    cam.height = height;
    cam.lensmodel = calib::kOrthographic;
    // Principal point at the imager centre (pixel centres at integers: centre = (w - 1) / 2).
    cam.intrinsics = {px_per_m, px_per_m, 0.5 * (width - 1), 0.5 * (height - 1)};
    cam.rt_cam_from_world = RingPose(grid, angles_deg[i] * kDegToRad, distance);
    cameras.push_back(cam);
  }
  return cameras;
}

std::vector<calib::CameraModel> PerspectiveRing(const Grid& grid,
                                                const std::vector<double>& angles_deg,
                                                const PerspectiveRingOptions& options) {
  const double side_m = grid.voxel_size_m * std::max({grid.nx, grid.ny, grid.nz});
  const double distance = options.distance_in_box_sizes * side_m;
  // Pixel pitch ~ one voxel at the grid centre; the imager covers the box's silhouette from the
  // nearest point with a margin, so rays of the near corners still land on the imager.
  // A given imager size scales the focal length so that the silhouette still fits it.
  if ((options.width > 0) != (options.height > 0) || options.width < 0 || options.height < 0)
    throw std::invalid_argument(fmt::format("PerspectiveRing: imager {}x{}, expected both > 0 "
                                            "or both 0", options.width, options.height));
  const double near = distance - 0.5 * std::hypot(grid.nx, grid.nz) * grid.voxel_size_m;
  const double half_w_m = 0.5 * std::hypot(grid.nx, grid.nz) * grid.voxel_size_m;
  const double half_h_m = 0.5 * grid.ny * grid.voxel_size_m;
  double focal_px = distance / grid.voxel_size_m;
  if (options.width > 0)
    focal_px *= std::min((options.width - 2) * near / (2.0 * focal_px * half_w_m),
                         (options.height - 2) * near / (2.0 * focal_px * half_h_m));
  const int width = options.width > 0 ? options.width
                                      : int(std::ceil(2.0 * focal_px * half_w_m / near)) + 2;
  const int height = options.height > 0 ? options.height
                                        : int(std::ceil(2.0 * focal_px * half_h_m / near)) + 2;
  std::vector<calib::CameraModel> cameras;
  for (std::size_t i = 0; i < angles_deg.size(); ++i) {
    calib::CameraModel cam;
    cam.name = fmt::format("cam{}", i);
    cam.width = width;
    cam.height = height;
    cam.lensmodel = options.lensmodel;
    cam.intrinsics = {focal_px, focal_px, 0.5 * (width - 1), 0.5 * (height - 1)};
    if (options.lensmodel == "LENSMODEL_OPENCV8") {
      if (options.distortion.size() != 8)
        throw std::invalid_argument("PerspectiveRing: OPENCV8 needs 8 distortion terms");
      cam.intrinsics.insert(cam.intrinsics.end(), options.distortion.begin(),
                            options.distortion.end());
    } else if (options.lensmodel != "LENSMODEL_PINHOLE") {
      throw std::invalid_argument("PerspectiveRing: lensmodel " + options.lensmodel +
                                  ", expected LENSMODEL_PINHOLE or LENSMODEL_OPENCV8");
    }
    cam.rt_cam_from_world = RingPose(grid, angles_deg[i] * kDegToRad, distance);
    cameras.push_back(cam);
  }
  return cameras;
}

}  // namespace tomofluid::synth
