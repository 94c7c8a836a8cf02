#include "tomofluid/recon/pixel_binning.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

namespace tomofluid::recon {

int AutoPixelBinning(const Grid& grid, const calib::CameraModel& camera) {
  const calib::Pose cam_from_world = camera.CamFromWorld();
  // The camera's x and y axes in the world: a voxel edge along them moves the pixel along the
  // image rows and columns, across the line of sight.
  const Eigen::Vector3d axes[2] = {cam_from_world.rotation.row(0).transpose(),
                                   cam_from_world.rotation.row(1).transpose()};
  const double h = grid.voxel_size_m;
  const Eigen::Vector3d lo = grid.origin_m, hi = grid.MaxCorner();
  std::vector<Eigen::Vector3d> points = {0.5 * (lo + hi)};
  for (int k = 0; k < 8; ++k)
    points.emplace_back(k & 1 ? hi.x() : lo.x(), k & 2 ? hi.y() : lo.y(), k & 4 ? hi.z() : lo.z());
  double footprint_px = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& p : points)
    for (const Eigen::Vector3d& axis : axes) {
      Eigen::Vector2d q0, q1;
      if (!camera.Project(p - 0.5 * h * axis, &q0) || !camera.Project(p + 0.5 * h * axis, &q1))
        continue;
      footprint_px = std::min(footprint_px, (q1 - q0).norm());
    }
  if (!std::isfinite(footprint_px)) return 1;
  const int b = int(std::floor(footprint_px + 1e-9));
  return std::clamp(b, 1, std::max(1, std::min(camera.width, camera.height)));
}

calib::CameraModel BinnedCamera(const calib::CameraModel& camera, int b) {
  if (b < 1 || b > camera.width || b > camera.height)
    throw std::invalid_argument(fmt::format("BinnedCamera: camera '{}' ({}x{}): block of {} "
                                            "pixels, expected 1 to the imager's smaller side",
                                            camera.name, camera.width, camera.height, b));
  if (b == 1) return camera;
  if (camera.intrinsics.size() < 4)
    throw std::invalid_argument(fmt::format("BinnedCamera: camera '{}': {} intrinsics, expected "
                                            "fx, fy, cx, cy first", camera.name,
                                            camera.intrinsics.size()));
  calib::CameraModel binned = camera;
  binned.width = camera.width / b;
  binned.height = camera.height / b;
  const double offset = 0.5 * (b - 1);  // the block centre of binned pixel 0
  binned.intrinsics[0] = camera.intrinsics[0] / b;
  binned.intrinsics[1] = camera.intrinsics[1] / b;
  binned.intrinsics[2] = (camera.intrinsics[2] - offset) / b;
  binned.intrinsics[3] = (camera.intrinsics[3] - offset) / b;
  return binned;
}

cv::Mat BinImage(const cv::Mat& image, int b) {
  if (image.type() != CV_32F)
    throw std::invalid_argument(fmt::format("BinImage: image type {}, expected CV_32F",
                                            image.type()));
  if (b < 1 || b > image.cols || b > image.rows)
    throw std::invalid_argument(fmt::format("BinImage: block of {} pixels on a {}x{} image", b,
                                            image.cols, image.rows));
  if (b == 1) return image;
  cv::Mat out(image.rows / b, image.cols / b, CV_32F);
  const float inv = 1.0f / float(b * b);
  for (int v = 0; v < out.rows; ++v) {
    float* dst = out.ptr<float>(v);
    std::fill(dst, dst + out.cols, 0.0f);
    for (int r = 0; r < b; ++r) {
      const float* src = image.ptr<float>(v * b + r);
      for (int u = 0; u < out.cols; ++u)
        for (int c = 0; c < b; ++c) dst[u] += src[u * b + c];
    }
    for (int u = 0; u < out.cols; ++u) dst[u] *= inv;
  }
  return out;
}

void BinWeighted(const cv::Mat& image, const cv::Mat& weights, int b, cv::Mat* binned_image,
                 cv::Mat* binned_weights) {
  if (weights.type() != CV_32F || weights.size() != image.size())
    throw std::invalid_argument(fmt::format("BinWeighted: weights {}x{} of type {} for a {}x{} image",
                                            weights.cols, weights.rows, weights.type(), image.cols,
                                            image.rows));
  const cv::Mat plain = BinImage(image, b);  // checks the image and b
  if (b == 1) {
    *binned_image = image;
    *binned_weights = weights;
    return;
  }
  cv::Mat out = plain.clone(), sum_w(plain.size(), CV_32F, cv::Scalar(0.0f));
  for (int v = 0; v < out.rows; ++v) {
    float* dst = out.ptr<float>(v);
    float* w_out = sum_w.ptr<float>(v);
    for (int u = 0; u < out.cols; ++u) {
      double wt = 0.0, wsum = 0.0;
      for (int r = 0; r < b; ++r) {
        const float* src = image.ptr<float>(v * b + r) + u * b;
        const float* w = weights.ptr<float>(v * b + r) + u * b;
        for (int c = 0; c < b; ++c) {
          wt += double(w[c]) * src[c];
          wsum += w[c];
        }
      }
      if (wsum > 0.0) dst[u] = float(wt / wsum);
      w_out[u] = float(wsum);
    }
  }
  *binned_image = out;
  *binned_weights = sum_w;
}

std::vector<calib::CameraModel> BinnedCameras(const std::vector<calib::CameraModel>& cameras,
                                              const std::vector<int>& binning) {
  if (binning.size() != cameras.size())
    throw std::invalid_argument(fmt::format("BinnedCameras: {} block sizes for {} cameras",
                                            binning.size(), cameras.size()));
  std::vector<calib::CameraModel> binned;
  for (std::size_t c = 0; c < cameras.size(); ++c)
    binned.push_back(BinnedCamera(cameras[c], binning[c]));
  return binned;
}

std::vector<int> PixelBinning(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
                              int requested) {
  std::vector<int> b;
  for (const calib::CameraModel& camera : cameras)
    b.push_back(requested > 0 ? requested : AutoPixelBinning(grid, camera));
  return b;
}

}  // namespace tomofluid::recon
