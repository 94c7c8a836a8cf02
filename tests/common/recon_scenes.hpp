// Helpers shared by the reconstruction tests: fine rendering (no inverse crime) and volume PSNR.
#pragma once

#include <cmath>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon::testing {

// Renders the truth more finely than the solver's projector (supersampled rays, quarter step)
// so the solver cannot profit from the inverse crime.
inline std::vector<cv::Mat> RenderFine(const Grid& grid,
                                       const std::vector<calib::CameraModel>& cameras,
                                       const Volume& truth) {
  const Projector fine(grid, cameras, {0.25, 3});
  std::vector<cv::Mat> images;
  for (int v = 0; v < fine.num_views(); ++v) images.push_back(fine.Forward(truth, v));
  return images;
}

// PSNR with the truth's maximum as the data range.
inline double VolumePsnr(const Volume& estimate, const Volume& truth) {
  const double range = truth.Max();
  double mse = 0.0;
  for (std::size_t i = 0; i < truth.data.size(); ++i) {
    const double d = (double(estimate.data[i]) - truth.data[i]) / range;
    mse += d * d;
  }
  return 10.0 * std::log10(truth.data.size() / mse);
}

}  // namespace tomofluid::recon::testing
