// PNG pictures of volumes, views and velocities, shared by `tomofluid recon` (png/) and
// `tomofluid render`. Images are 8-bit BGR (OpenCV's order), row 0 at the top.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

// Colour-mapped 8-bit image (inferno) of a float image scaled to max_value (values above it
// saturate; max_value <= 0 gives black).
cv::Mat ToColour(const cv::Mat& image, float max_value);
// Mid slices (xy at the central z, zy at the central x, xz at the central y), each scaled to
// max_value, side by side; y up as a camera would show it.
cv::Mat SlicesImage(const Volume& volume, float max_value);
// Measured views on top, reprojections of the reconstruction below, one colour scale (the
// measured views' maximum). Views may differ in size: tiles are padded to the largest.
cv::Mat ViewsImage(const std::vector<cv::Mat>& measured, const std::vector<cv::Mat>& reprojected);
// The velocity on the central z slice (x right, y up) as arrows over the density slice.
cv::Mat VelocityImage(const Volume& density, const VectorVolume& velocity);
// Writes image as PNG, enlarged by an integer factor (nearest neighbour) to at least 300
// pixels high. Throws std::runtime_error naming the path when the write fails.
void WritePng(const std::string& path, const cv::Mat& image);

}  // namespace tomofluid::recon
