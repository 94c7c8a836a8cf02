// Pixel binning: a camera whose pixels are much finer than the voxels seen through them (a
// 1024 x 1024 camera on a 100-voxel box has ~5-7 pixels per voxel) gives the solve several rays
// per voxel footprint, which cost projector time and add almost no information at the voxel
// grid's resolution. Binning replaces b x b blocks of pixels by one pixel: the image by the
// blocks' means, the camera by one whose pixel (U, V) is the block centre
// (b U + (b - 1) / 2, b V + (b - 1) / 2) of the original. The solve then casts one ray through
// each block centre (ProjectorOptions::supersample sub-rays per binned pixel as usual).
//
// The block mean is the mean of the pixels' line integrals, so it is the binned camera's pixel
// value up to the variation of the line integral over the block, which the voxels' trilinear
// interpolant cannot resolve anyway when the block's rays stay within one voxel of each other.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

// The largest block size b whose rays are still at most one voxel apart everywhere in the grid's
// box seen by camera: floor of the smallest footprint, in pixels, of one voxel edge (across the
// line of sight, along the image rows and columns) over the box's corners and centre; at least 1.
// 1 for the one-pixel-per-voxel rigs of the paper's protocol.
int AutoPixelBinning(const Grid& grid, const calib::CameraModel& camera);

// The camera that sees b x b blocks of camera's pixels as one (floor(width / b) x
// floor(height / b) pixels: the last width % b columns and height % b rows are dropped). Exact
// for every model whose pixel is f * g(point) + c (intrinsics fx, fy, cx, cy first: every mrcal
// lens model, and the telecentric one): fx / b, fy / b, (cx - (b - 1) / 2) / b, likewise y.
// b = 1 returns camera. Throws std::invalid_argument if b < 1 or b exceeds the imager.
calib::CameraModel BinnedCamera(const calib::CameraModel& camera, int b);

// The b x b block means of image (CV_32F) on BinnedCamera's pixel grid; b = 1 returns image.
cv::Mat BinImage(const cv::Mat& image, int b);

// The blocks of image weighted by weights (both CV_32F, the data term's inverse noise
// variances, 0 for masked pixels): *binned_image the weighted block means, *binned_weights the
// blocks' summed weights (the inverse variance of the weighted mean, so weighted least squares on
// the blocks is weighted least squares on the pixels up to the variation within a block). A
// block without weight gets its plain mean and weight 0. b = 1 returns the inputs.
void BinWeighted(const cv::Mat& image, const cv::Mat& weights, int b, cv::Mat* binned_image,
                 cv::Mat* binned_weights);

// BinnedCamera of each camera with its block size binning[c].
std::vector<calib::CameraModel> BinnedCameras(const std::vector<calib::CameraModel>& cameras,
                                              const std::vector<int>& binning);

// The block size for each camera: `requested` (ProjectorOptions::pixel_binning) if > 0, else
// AutoPixelBinning's.
std::vector<int> PixelBinning(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
                              int requested);

}  // namespace tomofluid::recon
