// `tomofluid eval`: a reconstruction against ground truth, with the metrics of DESIGN.md
// ("Metrics"): PSNR and SSIM of volumes and of projections at any angles, the paper's Table-1
// row, the volume PSNR inside the truth's support, and the velocity endpoint error.
//
// Projections for evaluation are rendered from both volumes with the same orthographic ring
// about y (angle 0 looks along +z, see synthetic_rig.hpp) and the same projector, so they
// compare the volumes, not two renderers. Data ranges are the truth's maxima over the whole
// sequence, one for projections and one for volumes.
#pragma once

#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "tomofluid/recon/projector.hpp"

namespace tomofluid::synth {

using recon::ProjectorOptions;

struct EvalOptions {
  // Columns of the Table-1 row, degrees (each must be one of the evaluation angles).
  std::vector<double> table_angles_deg = {5.0, 15.0, 25.0, 35.0};
  // Evaluation angles 0, 180/n, ..., (n-1) * 180/n degrees; the paper uses 180 (0°…179°).
  int num_angles = 180;
  // Renderer of the evaluation projections (both sides, so it compares volumes, not renderers).
  ProjectorOptions render{1.0, 1};
  // The first frames' truth projections that fit in this budget are kept from the data-range
  // pass, the others rendered again (same figures; eval then takes ~20 % more CPU time on the
  // small plume). Frames are read one at a time, so this bounds eval's memory whatever the
  // length: 1.55 MB per frame of the small plume (32x48x32) and ~15 MB of 100x150x100 at 180
  // angles.
  double cache_budget_bytes = 256e6;
  std::string Check() const;
};

struct MetricPair {
  double psnr = 0.0;
  double ssim = 0.0;
};

struct EvalRow {
  std::string name;
  std::vector<MetricPair> table;  // per table angle, averaged over frames
  MetricPair avg_proj;            // over all evaluation angles and frames
  MetricPair avg_vol;             // whole volume, averaged over frames
  double vol_psnr_support = 0.0;  // inside the truth's support
  double velocity_epe_m_per_s = std::numeric_limits<double>::quiet_NaN();  // NaN: no velocity
  int frames = 0;
};

struct EvalResult {
  EvalOptions options;
  EvalRow row;                      // averaged over frames
  std::vector<EvalRow> per_frame;   // name = frame index
  std::vector<double> angles_deg;   // evaluation angles
  std::vector<double> psnr_per_angle;  // averaged over frames, one per evaluation angle
  // True when the reconstruction's grid differs from the truth's (another voxel size over the
  // same box) and was resampled onto it (ResampleOnto, trilinear) before every metric.
  bool resampled = false;
};

// Frames present in both sequences are evaluated. A reconstruction on another grid over the
// same box (within one voxel) is resampled onto the truth's grid; another box is an error.
EvalResult Evaluate(const std::string& truth_dir, const std::string& recon_dir,
                    const EvalOptions& options, const std::string& name = "recon",
                    const std::function<void(int, int)>& progress = {});

// Writes eval.yaml and eval.csv (one line per frame plus the average) into out_dir.
void WriteEval(const EvalResult& result, const std::string& out_dir);
// The Table-1 style text table of one or more rows, with the paper's column headings.
std::string FormatTable(const std::vector<EvalRow>& rows, const std::vector<double>& table_angles_deg);

}  // namespace tomofluid::synth
