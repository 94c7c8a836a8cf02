// Image and volume quality metrics, defined so that numbers compare with the paper's Table 1
// (DESIGN.md "Metrics").
//
// Normalisation: data_range is the ground truth's maximum over the whole sequence for that kind
// (projections or volumes); the caller computes it and passes the same value for every frame.
// Both estimate and truth are divided by it, so PSNR = 10 log10(1 / MSE) and SSIM uses
// C1 = (0.01)^2, C2 = (0.03)^2 on the normalised values.
//
// SSIM (Wang et al. 2004) with a Gaussian window, sigma = 1.5, K1 = 0.01, K2 = 0.03, population
// (not sample) covariances. The window is truncated at radius int(3.5 * sigma + 0.5) = 5
// (11 taps, normalised to sum 1), as scipy.ndimage.gaussian_filter(truncate=3.5) does. Borders:
// the SSIM map is averaged only over pixels whose whole window lies inside the image ("valid"
// region, 5 pixels cropped on each side). This equals
//   skimage.metrics.structural_similarity(x, y, gaussian_weights=True, sigma=1.5,
//                                         use_sample_covariance=False, data_range=1)
// on x / data_range, y / data_range exactly (up to rounding): skimage filters with reflect
// borders and then crops the same 5 pixels, whose windows never reach the border. Every axis
// must therefore be at least 11 long. 3-D SSIM uses the separable 3-D Gaussian and the same
// crop in z. Sums are accumulated in double.
//
// Non-finite inputs are not checked: a NaN in an estimate makes the metric NaN. Sizes that do
// not match, an invalid data_range (not finite or <= 0), or a too-small image throw
// std::invalid_argument naming both sizes / the value. Only the dimensions of volumes are
// compared (not voxel size or origin: a volume read from .npy carries neither).
//
// Thread safety: all functions are pure; SsimVolume and the volume PSNRs use OpenMP inside.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

inline constexpr double kSsimSigma = 1.5;
inline constexpr double kSsimK1 = 0.01;
inline constexpr double kSsimK2 = 0.03;
inline constexpr int kSsimRadius = 5;  // int(3.5 * 1.5 + 0.5): an 11-tap window

// PSNR in dB of n values: 10 log10(1 / mean(((estimate - truth) / data_range)^2)).
// Returns +infinity when the MSE is exactly 0 (no cap: average PSNRs over frames only where
// every frame differs, or report the infinite case separately).
double Psnr(const float* estimate, const float* truth, size_t n, double data_range);
// Images: single-channel CV_32F of equal size (need not be continuous).
double PsnrImage(const cv::Mat& estimate, const cv::Mat& truth, double data_range);
double SsimImage(const cv::Mat& estimate, const cv::Mat& truth, double data_range);

double PsnrVolume(const Volume& estimate, const Volume& truth, double data_range);
double SsimVolume(const Volume& estimate, const Volume& truth, double data_range);

// The ground truth's support: voxels with truth > threshold_fraction * data_range (strictly),
// dilated by a (2 d + 1)^3 cube, d = dilate_voxels (Chebyshev distance <= d; the same as d
// steps of 26-connected dilation), clipped at the grid's faces. One byte per voxel in the
// volume's memory order, 1 inside, 0 outside.
std::vector<uint8_t> SupportMask(const Volume& truth, double data_range,
                                 double threshold_fraction = 0.01, int dilate_voxels = 2);
// PSNR with the MSE taken over the voxels where mask != 0 (mask.size() == grid size).
// NaN if the mask is empty (e.g. a frame before the plume enters): the caller decides.
double PsnrVolumeMasked(const Volume& estimate, const Volume& truth,
                        const std::vector<uint8_t>& mask, double data_range);
// PsnrVolumeMasked(estimate, truth, SupportMask(truth, data_range), data_range).
double PsnrVolumeInSupport(const Volume& estimate, const Volume& truth, double data_range);

// Mean endpoint error in m/s: mean over voxels of |u_estimate - u_truth| (Euclidean norm of the
// 3-vector difference), over all voxels or, given a mask (borrowed for the call, one byte per
// voxel), those where mask != 0. NaN if the mask is empty.
double EndpointError(const VectorVolume& estimate, const VectorVolume& truth,
                     const std::vector<uint8_t>* mask = nullptr);

}  // namespace tomofluid::recon
