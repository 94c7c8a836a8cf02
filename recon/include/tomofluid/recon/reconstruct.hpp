// `tomofluid recon`: a rig, a recording and a config in; per-frame volumes, report and
// pictures out (the folder's layout: recon_output.hpp, docs/formats.md). Reconstruct drives
// the stages of recon/src/pipeline/stages.hpp: inputs, views, hull, per-frame solve, the 4-D
// solve, velocity.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/rig.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/recon/config.hpp"
#include "tomofluid/recon/input.hpp"
#include "tomofluid/recon/sart.hpp"
#include "tomofluid/recon/temporal.hpp"
#include "tomofluid/recon/volume.hpp"
#include "tomofluid/recon/volume_flow.hpp"
#include "tomofluid/recon/weight_choice.hpp"

namespace tomofluid::recon {

struct ReconInputs {
  calib::Rig rig;
  std::string rig_path;
  std::string recording_dir;
  ReconConfig config;
  std::string config_path;  // "" = built-in defaults
  // Frames to reconstruct: [first_frame, first_frame + max_frames) of the complete groups.
  int64_t first_frame = 0;
  int64_t max_frames = -1;  // -1: all
  // An output folder that holds an earlier run is refused, unless `resume` (finish it: only the
  // frames or windows that its progress/ records lack are redone) or `overwrite` (replace it).
  bool resume = false;
  bool overwrite = false;
};

// Times are wall seconds (`_s`).
struct FrameReport {
  int64_t frame_index = 0;
  SolveReport solve;
  double hull_fraction = 1.0;  // fraction of voxels inside the visual hull
  double total_s = 0.0;        // the whole frame: load, hull, solve, write
  double load_s = 0.0;
  double hull_s = 0.0;
  int novel_views = 0;         // novel views solved on (0: none)
  double novel_views_s = 0.0;  // their flow and synthesis
  // The flow from this frame to the next (velocity: enabled), energies per finest-level warp.
  VolumeFlowReport flow;
  double velocity_s = 0.0;  // the flow from this frame to the next (the last frame: 0)
  double write_s = 0.0;     // volumes and pictures (the solve's time: solve.solve_s)
};

// One window of a 4-D solve in windows: the frames it keeps, those it solved, its rounds.
struct WindowReport {
  int64_t first_frame = 0, last_frame = 0;    // kept (the interior), frame indices, inclusive
  int64_t solved_first = 0, solved_last = 0;  // solved (the interior and its halo), inclusive
  TemporalReport temporal;
  double solve_s = 0.0;
};

struct ReconSummary {
  Grid grid;
  std::vector<FrameReport> frames;
  TemporalReport temporal;            // the 4-D solve (temporal: enabled) in one window, per round
  std::vector<WindowReport> windows;  // the 4-D solve in several windows (then temporal is empty)
  int window_frames = 0;              // frames per window of the 4-D solve (0: no 4-D solve)
  double temporal_s = 0.0;  // the 4-D solve's wall time (frames[]: the first per-frame solves)
  double total_s = 0.0;
  double memory_estimate_mb = 0.0;  // EstimateReconMemory for the run, MB (1e6 bytes)
  std::string projector_kernel;     // Projector::KernelName: the instruction set that ran
  int concurrent_frames = 1;        // per-frame solves run at once (sequence.concurrent_frames)
  int threads_per_frame = 1;        // the OpenMP threads of each
  std::vector<int> pixel_binning;   // per rig camera: pixels per side of one ray's block (1: none)
  InputReport input;                // the input conversion: bad pixels, noise model, weighting
  // solver.tv_weight auto: the choice and its evidence (config.solver.tv_weight is then the
  // chosen value for every solve of the run).
  std::optional<WeightChoice> weight_choice;
  std::optional<ProjectorChoice> projector_choice;  // projector.compare_coarse
  std::optional<TemporalChoice> temporal_choice;  // temporal.outer_iterations auto
};

// Called after every frame (done, total) and after every sweep inside a frame.
struct ReconProgress {
  std::function<void(int done, int total)> on_frame;
  SweepCallback on_sweep;
};

// What a reconstruction will hold in memory at its peak, estimated before any work from the
// grid, the cameras (plus the novel views the config asks for) and the config, in bytes.
struct MemoryEstimate {
  double projector_rays = 0.0;  // 32 bytes per ray, all views
  double solver = 0.0;          // padded volumes of the solver, per-view column sums included
  double velocity = 0.0;        // the flow's fields at the finest level, plus two volumes
  double images = 0.0;          // one frame group's images, captured and novel
  double temporal = 0.0;        // the 4-D solve's frames (its window's, in windows), flows, x-step
  double total() const { return projector_rays + solver + velocity + images + temporal; }
  std::string Summary() const;  // "1234 MB (projector rays 12 MB, solver ..., ...)"
};
// frames: the run's length; with temporal.window_frames the 4-D solve holds only a window.
// cameras: the rig's, counted as the solve sees them (binned by config.projector.pixel_binning).
MemoryEstimate EstimateReconMemory(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
                                   const ReconConfig& config, int frames = 1);
// MemAvailable of /proc/meminfo in bytes, or 0 if unknown.
double AvailableMemoryBytes();
// The process's peak resident set (VmHWM of /proc/self/status) in bytes, or 0 if unknown.
double PeakResidentBytes();

// The recording's images of one frame group, in rig camera order, as optical depth (CV_32F):
// InputConverter (input.hpp) made for this one frame. Errors (missing camera, wrong size, NaN)
// name the file.
std::vector<cv::Mat> LoadOpticalDepth(const capture::RecordingReader& recording,
                                      const std::vector<calib::CameraModel>& cameras,
                                      const InputOptions& input, int64_t frame_index);

ReconSummary Reconstruct(const ReconInputs& inputs, const std::string& out_dir,
                         const ReconProgress& progress = {});

}  // namespace tomofluid::recon
