#include "tomofluid/recon/visual_hull.hpp"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

namespace tomofluid::recon {

std::string VisualHullOptions::Check() const {
  if (!(threshold_fraction >= 0.0 && threshold_fraction < 1.0))
    return fmt::format("VisualHullOptions::threshold_fraction = {}, expected in [0, 1)",
                       threshold_fraction);
  if (dilate_px < 0 || dilate_px > 50)
    return fmt::format("VisualHullOptions::dilate_px = {}, expected in [0, 50]", dilate_px);
  if (!(noise_sigmas >= 0.0 && noise_sigmas <= 100.0))
    return fmt::format("VisualHullOptions::noise_sigmas = {}, expected in [0, 100]",
                       noise_sigmas);
  return {};
}

cv::Mat Silhouette(const cv::Mat& image, const VisualHullOptions& options) {
  CV_Assert(image.type() == CV_32F);
  double max_value = 0.0;
  cv::minMaxLoc(image, nullptr, &max_value);
  cv::Mat mask = image > float(options.threshold_fraction * std::max(max_value, 0.0));
  if (max_value <= 0.0) mask.setTo(0);  // an empty (all-zero) view: no silhouette at all
  if (options.dilate_px > 0) {
    const int k = 2 * options.dilate_px + 1;
    cv::dilate(mask, mask, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k)));
  }
  return mask;
}

std::vector<uint8_t> VisualHull(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
                                const std::vector<cv::Mat>& silhouettes) {
  if (cameras.size() != silhouettes.size())
    throw std::invalid_argument(fmt::format("VisualHull: {} cameras but {} silhouettes",
                                            cameras.size(), silhouettes.size()));
  std::vector<uint8_t> hull(grid.size(), 1);
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    const calib::CameraModel& cam = cameras[c];
    const cv::Mat& sil = silhouettes[c];
    if (sil.type() != CV_8U || sil.cols != cam.width || sil.rows != cam.height)
      throw std::invalid_argument(fmt::format("VisualHull: silhouette {} is {}x{}, expected {}x{}",
                                              c, sil.cols, sil.rows, cam.width, cam.height));
    // ProjectMany throws for an invalid model; check here so nothing is thrown inside the
    // OpenMP region below.
    if (const std::string e = cam.Check(); !e.empty()) throw std::invalid_argument(e);
    // Project one x-row of voxel centres at a time (mrcal projects in batches).
#pragma omp parallel for collapse(2) schedule(static)
    for (int iz = 0; iz < grid.nz; ++iz) {
      for (int iy = 0; iy < grid.ny; ++iy) {
        std::vector<double> points(3 * grid.nx), pixels(2 * grid.nx);
        for (int ix = 0; ix < grid.nx; ++ix) {
          const Eigen::Vector3d p = grid.VoxelCentre(ix, iy, iz);
          points[3 * ix] = p.x();
          points[3 * ix + 1] = p.y();
          points[3 * ix + 2] = p.z();
        }
        cam.ProjectMany(points.data(), grid.nx, pixels.data());
        for (int ix = 0; ix < grid.nx; ++ix) {
          const double u = pixels[2 * ix], v = pixels[2 * ix + 1];
          if (!std::isfinite(u) || !std::isfinite(v)) continue;
          const int iu = int(std::lround(u)), iv = int(std::lround(v));
          if (iu < 0 || iv < 0 || iu >= cam.width || iv >= cam.height) continue;
          if (sil.at<uint8_t>(iv, iu) == 0) hull[grid.Index(ix, iy, iz)] = 0;
        }
      }
    }
  }
  return hull;
}

std::vector<uint8_t> ReprojectionHull(const Projector& projector, const Volume& x,
                                      int first_novel_view,
                                      const std::vector<calib::CameraModel>& novel_cameras,
                                      const std::vector<cv::Mat>& novel_masks,
                                      const std::vector<uint8_t>& hull,
                                      const VisualHullOptions& options) {
  const Grid& grid = projector.grid();
  if (novel_cameras.size() != novel_masks.size() || first_novel_view < 0 ||
      first_novel_view + int(novel_cameras.size()) > projector.num_views() ||
      !(x.grid == grid) || (!hull.empty() && hull.size() != grid.size()))
    throw std::invalid_argument(fmt::format(
        "ReprojectionHull: {} novel cameras, {} masks, views {}.. of {}, or a volume or hull off "
        "the projector's grid", novel_cameras.size(), novel_masks.size(), first_novel_view,
        projector.num_views()));
  std::vector<cv::Mat> combined;
  for (std::size_t j = 0; j < novel_cameras.size(); ++j) {
    const cv::Mat render = projector.Forward(x, first_novel_view + int(j));
    const cv::Mat& mask = novel_masks[j];
    if (mask.type() != CV_8U || mask.size() != render.size())
      throw std::invalid_argument(fmt::format("ReprojectionHull: mask {} is {}x{}, expected {}x{}",
                                              j, mask.cols, mask.rows, render.cols, render.rows));
    combined.push_back(Silhouette(render, options) & mask);
  }
  std::vector<uint8_t> carved = VisualHull(grid, novel_cameras, combined);
  if (!hull.empty())
    for (std::size_t i = 0; i < carved.size(); ++i) carved[i] = carved[i] && hull[i];
  return carved;
}

}  // namespace tomofluid::recon
