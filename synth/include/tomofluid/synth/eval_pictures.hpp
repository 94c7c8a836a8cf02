// Pictures of `tomofluid eval`: the truth beside the reconstruction, and PSNR per frame.
//   OUT/eval-png/frame_XXXXXX_compare.png  rows truth, reconstruction, reconstruction - truth;
//                                          columns the mid slices (xy, zy, xz) and the projection
//                                          at one evaluation angle
//   OUT/eval-psnr.png                      projection and volume PSNR (dB) per frame
// Truth and reconstruction share a colour scale (the larger maximum of the two, per frame);
// differences use the diverging map over a symmetric range, white where they agree.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/pictures.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/volume.hpp"
#include "tomofluid/synth/eval.hpp"

namespace tomofluid::synth {

// The comparison of one frame: truth and recon on the same grid, projected through view 0 of
// `renderer`, which looks from angle_deg on the evaluation ring (for the titles).
recon::Figure CompareImage(const recon::Volume& truth, const recon::Volume& recon,
                           const recon::Projector& renderer, double angle_deg, int64_t frame);

// The evaluation angle the comparison pictures show: the one of lowest frame-averaged
// projection PSNR (where the reconstruction is worst), or the first if no angle was scored.
double CompareAngleDeg(const EvalResult& result);

// Projection PSNR (mean over the evaluation angles), volume PSNR and volume PSNR inside the
// truth's support, dB, per evaluated frame.
cv::Mat PsnrImage(const EvalResult& result);

// Writes eval-png/frame_XXXXXX_compare.png for every frame of result (re-reading both volume
// folders; the reconstruction resampled onto the truth's grid as Evaluate does) and
// eval-psnr.png into out_dir; returns their paths. Throws std::runtime_error naming a file that
// cannot be read or written.
std::vector<std::string> WriteEvalPictures(const EvalResult& result, const std::string& truth_dir,
                                           const std::string& recon_dir, const std::string& out_dir);

}  // namespace tomofluid::synth
