// Internal: the normalised system that SART, SIRT and PSART-TV iterate on (sart.cpp).
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/sart.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon::detail {

struct SartSystem {
  std::size_t np = 0;                        // padded volume size
  std::vector<float> free_padded;            // 1 on free voxels, 0 elsewhere (padding included)
  std::vector<std::vector<float>> row_sum;   // per view and pixel: A_v 1_free
  std::vector<std::vector<float>> inv_row;   // weight / row_sum, 0 below the floor (grazing rays)
  std::vector<float> weight;                 // per view: view_weights * weight_scale, or 1
  // Per view and pixel: SweepOptions::pixel_weights (empty for a view: all 1). inv_row has it
  // multiplied in already.
  std::vector<std::vector<float>> pixel_weight;
  // 1 / the largest view weight when that exceeds 1 (else 1), for the SART steps' stability:
  // the regularisers' weights are multiplied by it too, so the whole energy is scaled and its
  // minimiser kept.
  double weight_scale = 1.0;
  // relaxation * free / (column sum): per view for SART, one for all views for SIRT.
  std::vector<std::vector<float>> step_scale;
  std::vector<cv::Mat> data;                 // the images, continuous CV_32F
  double data_norm2 = 0.0;                   // sum of squares of all pixels
  // Over the rays that meet free voxels, in views of weight above 0: their number, the sum of
  // their row sums (= the sum of the free voxels' column sums), that sum with each view's rays
  // at the view's weight (options.view_weights, before weight_scale), and the largest mean
  // density along one, max b / (A 1): the data's density scale that the regularisers' weights
  // are fractions of.
  int64_t rows = 0;
  double row_total = 0.0;
  double weighted_row_total = 0.0;
  double density_scale = 0.0;
  // The number of free voxels, and the mean weighted column sum over them (weighted_row_total /
  // free_voxels, 0 without free voxels): the scale of A^T W A that the TV solvers' weights are
  // multiples of. Times weight_scale it does not change when every view weight is scaled alike.
  double free_voxels = 0.0;
  double column_scale = 0.0;
};

// Checks images, mask and options.view_weights against the projector (std::invalid_argument
// naming `caller`), then computes the sums; step_scale with `relaxation`, for all views at once
// when `simultaneous` (SIRT).
SartSystem BuildSartSystem(const Projector& projector, const std::vector<cv::Mat>& images,
                           const std::vector<uint8_t>* free_mask, const SweepOptions& options,
                           double relaxation, bool simultaneous, const char* caller);

// The projector a masked solve iterates with: the full one trimmed to the free voxels
// (Projector::TrimmedTo) when a mask restricts them, else the full one itself. The system's sums
// are the full projector's (the trimmed samples touch no free voxel, so they are the same).
class SolveProjector {
 public:
  SolveProjector(const Projector& full, const SartSystem& sys, bool masked) : full_(full) {
    if (masked && sys.free_voxels > 0.0) trimmed_.emplace(full.TrimmedTo(sys.free_padded));
  }
  const Projector& get() const { return trimmed_ ? *trimmed_ : full_; }

 private:
  const Projector& full_;
  std::optional<Projector> trimmed_;
};

// The data step's residual of view v: r = w * (b_v - A_v x) per pixel (r of the view's size,
// w its row weights), and the sum of (b_v - A_v x)^2 returned.
double WeightedResidual(const Projector& projector, const SartSystem& sys, int v,
                        const std::vector<float>& x, const float* w, float* r);

// The starting point in padded layout: initial restricted to the free voxels, or zeros.
std::vector<float> InitialPadded(const Projector& projector, const SartSystem& sys,
                                 const Volume* initial);

// Logs sweep `it` (residual from the squared residual, relative change from the squared change
// and norm), calls on_sweep, and returns true when the relative-change test says stop (then
// stop_reason is set).
bool RecordSweep(int it, double res2, double change2, double norm2, const SartSystem& sys,
                 const SweepOptions& options, const SweepCallback& on_sweep, SolveReport* rep);

// The padded solution back on the grid, with the solve's wall time since t_start.
Volume FinishSolve(const Projector& projector, const std::vector<float>& x,
                   std::chrono::steady_clock::time_point t_start, SolveReport* rep);

}  // namespace tomofluid::recon::detail
