#include "tomofluid/recon/pictures.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace tomofluid::recon {

cv::Mat ToColour(const cv::Mat& image, float max_value) {
  cv::Mat scaled;
  image.convertTo(scaled, CV_8U, max_value > 0 ? 255.0 / max_value : 0.0);
  cv::Mat colour;
  cv::applyColorMap(scaled, colour, cv::COLORMAP_INFERNO);
  return colour;
}

cv::Mat SlicesImage(const Volume& volume, float max_value) {
  const Grid& g = volume.grid;
  // Row 0 of each picture is the top (largest y), as a camera would show it.
  cv::Mat xy(g.ny, g.nx, CV_32F), zy(g.ny, g.nz, CV_32F), xz(g.nz, g.nx, CV_32F);
  for (int iy = 0; iy < g.ny; ++iy)
    for (int ix = 0; ix < g.nx; ++ix) xy.at<float>(g.ny - 1 - iy, ix) = volume.at(ix, iy, g.nz / 2);
  for (int iy = 0; iy < g.ny; ++iy)
    for (int iz = 0; iz < g.nz; ++iz) zy.at<float>(g.ny - 1 - iy, iz) = volume.at(g.nx / 2, iy, iz);
  for (int iz = 0; iz < g.nz; ++iz)
    for (int ix = 0; ix < g.nx; ++ix) xz.at<float>(iz, ix) = volume.at(ix, g.ny / 2, iz);
  cv::Mat pad = cv::Mat::zeros(g.ny, g.nx + g.nz + g.nx + 8, CV_32F);
  xy.copyTo(pad(cv::Rect(0, 0, g.nx, g.ny)));
  zy.copyTo(pad(cv::Rect(g.nx + 4, 0, g.nz, g.ny)));
  xz.copyTo(pad(cv::Rect(g.nx + g.nz + 8, 0, g.nx, std::min(g.nz, g.ny))));
  return ToColour(pad, max_value);
}

cv::Mat ViewsImage(const std::vector<cv::Mat>& measured, const std::vector<cv::Mat>& reprojected) {
  double max_value = 0.0;
  for (const cv::Mat& m : measured) {
    double mx;
    cv::minMaxLoc(m, nullptr, &mx);
    max_value = std::max(max_value, mx);
  }
  std::vector<cv::Mat> top, bottom;
  for (std::size_t i = 0; i < measured.size(); ++i) {
    top.push_back(ToColour(measured[i], float(max_value)));
    bottom.push_back(ToColour(reprojected[i], float(max_value)));
  }
  // Views may differ in size: pad every tile to the largest.
  int w = 0, h = 0;
  for (const cv::Mat& m : top) w = std::max(w, m.cols), h = std::max(h, m.rows);
  auto row = [&](std::vector<cv::Mat>& tiles) {
    for (cv::Mat& t : tiles)
      cv::copyMakeBorder(t, t, 0, h - t.rows, 0, w - t.cols + 4, cv::BORDER_CONSTANT, 0);
    cv::Mat out;
    cv::hconcat(tiles, out);
    return out;
  };
  cv::Mat out;
  cv::vconcat(std::vector<cv::Mat>{row(top), row(bottom)}, out);
  return out;
}

// One arrow per `step` voxels, length scaled so the fastest arrow spans 2 steps.
cv::Mat VelocityImage(const Volume& density, const VectorVolume& velocity) {
  const Grid& g = density.grid;
  const int scale = std::max(1, (600 + g.ny - 1) / std::max(g.ny, 1));
  const int iz = g.nz / 2;
  cv::Mat slice(g.ny, g.nx, CV_32F);
  for (int iy = 0; iy < g.ny; ++iy)
    for (int ix = 0; ix < g.nx; ++ix) slice.at<float>(g.ny - 1 - iy, ix) = density.at(ix, iy, iz);
  double max_density = 0.0;
  cv::minMaxLoc(slice, nullptr, &max_density);
  cv::Mat grey;
  slice.convertTo(grey, CV_8U, max_density > 0 ? 200.0 / max_density : 0.0);
  cv::Mat out;
  cv::resize(grey, out, cv::Size(), scale, scale, cv::INTER_NEAREST);
  cv::cvtColor(out, out, cv::COLOR_GRAY2BGR);
  const int step = std::max(1, std::max(g.nx, g.ny) / 25);
  double max_speed = 0.0;
  for (int iy = 0; iy < g.ny; iy += step)
    for (int ix = 0; ix < g.nx; ix += step) {
      const std::size_t i = 3 * g.Index(ix, iy, iz);
      max_speed = std::max(max_speed, double(std::hypot(velocity.data[i], velocity.data[i + 1])));
    }
  if (max_speed <= 0.0) return out;
  const double length = 2.0 * step * scale / max_speed;
  for (int iy = step / 2; iy < g.ny; iy += step)
    for (int ix = step / 2; ix < g.nx; ix += step) {
      const std::size_t i = 3 * g.Index(ix, iy, iz);
      const cv::Point2d from((ix + 0.5) * scale, (g.ny - 1 - iy + 0.5) * scale);
      const cv::Point2d to = from + cv::Point2d(length * velocity.data[i], -length * velocity.data[i + 1]);
      cv::arrowedLine(out, from, to, cv::Scalar(0, 160, 255), 1, cv::LINE_AA, 0, 0.3);
    }
  return out;
}

// Small volumes give pictures of a few dozen pixels: nearest neighbour keeps voxels visible as
// blocks.
void WritePng(const std::string& path, const cv::Mat& image) {
  cv::Mat out = image;
  const int factor = (300 + image.rows - 1) / std::max(image.rows, 1);
  if (factor > 1) cv::resize(image, out, cv::Size(), factor, factor, cv::INTER_NEAREST);
  if (!cv::imwrite(path, out)) throw std::runtime_error(path + ": write failed");
}

}  // namespace tomofluid::recon
