// Visual hull from the silhouettes of the captured views.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

struct VisualHullOptions {
  // A pixel belongs to the silhouette when its value exceeds this fraction of its image's
  // maximum. Low enough to keep faint plume edges, above the noise floor of real cameras.
  double threshold_fraction = 0.02;
  // Silhouettes are dilated by this many pixels before carving, so voxels whose footprint
  // straddles the silhouette edge (a voxel covers ~1 px) are kept.
  int dilate_px = 1;
  // Views with a noise model (intensity recordings): the silhouette is cut from the view smoothed
  // by a 1-pixel Gaussian and kept where it exceeds this many sigmas of the smoothed noise
  // (NoiseGatedView, input.hpp), before threshold_fraction. 0: every positive smoothed pixel.
  double noise_sigmas = 3.0;
  std::string Check() const;
};

// Silhouette (CV_8U, 0 or 255) of one image: thresholded, then dilated.
cv::Mat Silhouette(const cv::Mat& image, const VisualHullOptions& options);

// Per-voxel mask (grid memory order), 1 inside the hull. A voxel is carved when its centre
// projects into some view's imager onto a background pixel of that view's silhouette; a voxel
// outside a view's field of view is not constrained by it.
std::vector<uint8_t> VisualHull(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
                                const std::vector<cv::Mat>& silhouettes);

// The reprojection-consistency hull of the paper (section 3.1.4): the volume x (a first TV
// reconstruction, on the projector's grid) rendered through the projector's views
// first_novel_view, first_novel_view + 1, ... (the novel views, `novel_cameras` in that order),
// each render's Silhouette (options) intersected with the interpolated view's silhouette
// (novel_masks, CV_8U, 0 or 255), and `hull` carved by those masks (VisualHull through
// novel_cameras). The result lies inside `hull` (empty hull: every voxel free). Throws
// std::invalid_argument on mismatched sizes.
std::vector<uint8_t> ReprojectionHull(const Projector& projector, const Volume& x,
                                      int first_novel_view,
                                      const std::vector<calib::CameraModel>& novel_cameras,
                                      const std::vector<cv::Mat>& novel_masks,
                                      const std::vector<uint8_t>& hull,
                                      const VisualHullOptions& options);

}  // namespace tomofluid::recon
