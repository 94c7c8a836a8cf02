// The stages of `Reconstruct` (reconstruct.cpp is the driver over them):
//   inputs       CheckInputs, SelectFrames, PlanMemory, CheckFrameFiles, DecideSwitches
//   views        ViewStage: a frame group as optical depth, plus the novel views
//   masks/hull   CarveHull
//   per frame    SolveFrame: the three above, then the per-frame solve, into a FrameResult
//   4-D solve    SolveSequence: a second pass over the frame results
//   velocity     FrameClock and ToMetresPerSecond (the flows come from ComputeVolumeFlow or
//                the 4-D solve)
// Private to the recon library.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/recon/input.hpp"
#include "tomofluid/recon/novel_views.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/recon/temporal.hpp"
#include "tomofluid/recon/volume.hpp"
#include "tomofluid/recon/weight_choice.hpp"

namespace tomofluid::recon::pipeline {

// Wall seconds since t (the stages' and the driver's timings).
double SecondsSince(std::chrono::steady_clock::time_point t);

// --- inputs ------------------------------------------------------------------------------------

// The run's grid, after checking the config and the rig (one-line errors naming the file).
Grid CheckInputs(const ReconInputs& in);
// The complete frame groups of [first_frame, first_frame + max_frames), in order; throws if none.
std::vector<int64_t> SelectFrames(const ReconInputs& in, const capture::RecordingReader& recording);
// What a run will hold: its memory estimate, and the frames per window of its 4-D solve.
struct MemoryPlan {
  double estimate_mb = 0.0;
  int window_frames = 0;  // frames kept per window of the 4-D solve (the run's length: one)
  int concurrent_frames = 1;  // per-frame solves at once
};
// Refuses a run whose estimated memory is over the budget (memory_budget_mb, else what the
// system has available, shared by `processes_here` ranks of the run), naming the config. Over
// the budget, `concurrent_frames` solves at once are halved until they fit (or are 1); then, with
// temporal.window_frames 0 and a 4-D solve, the window is the most frames whose estimate fits.
MemoryPlan PlanMemory(const ReconInputs& in, const Grid& grid, int frames, int processes_here = 1,
                      int concurrent_frames = 1);
// Cheap checks before any work, so that a missing frame is reported in seconds rather than after
// hours of reconstruction: every camera of the rig is recorded, every selected frame's file
// exists. (Decoding errors and NaN pixels are caught when each frame loads.)
void CheckFrameFiles(const calib::Rig& rig, const capture::RecordingReader& recording,
                     const std::vector<int64_t>& frames);

// What the run does beyond the per-frame solves, once the frame count and outputs are known:
// the config's wishes less those that cannot run (with a warning saying why).
struct RunSwitches {
  bool velocity = false;
  bool temporal = false;
};
RunSwitches DecideSwitches(const ReconConfig& config, std::size_t frames);

// --- views -------------------------------------------------------------------------------------

// One frame group's views, as the solve and the hull see them.
struct FrameViews {
  std::vector<cv::Mat> captured;       // optical depth, rig camera order (CV_32F)
  // Per solve image, the data term's pixel weights (InputFrame::weights, then empty Mats for the
  // novel views); empty: unweighted.
  std::vector<cv::Mat> pixel_weights;
  std::vector<cv::Mat> solve_images;   // captured, then novel
  std::vector<double> view_weights;    // per solve image (empty: no novel views, the config's)
  std::vector<calib::CameraModel> hull_cameras;  // captured (+ novel with carve_hull)
  std::vector<cv::Mat> hull_silhouettes;         // one per hull camera (empty: no hull)
  // The novel views' cameras and interpolated silhouettes (empty: no novel views), for the
  // reprojection-consistency hull (novel_views.reprojection_hull).
  std::vector<calib::CameraModel> novel_cameras;
  std::vector<cv::Mat> novel_silhouettes;
};

// Loads frame groups and makes their novel views. The captured images are binned
// (ProjectorOptions::pixel_binning, pixel_binning.hpp) as they load, and every view and
// projector of the run sees the binned cameras (the hull is carved from the full-resolution
// silhouettes through the rig's cameras). Novel views need an orthographic ring: the
// captured cameras' own, or else (perspective rigs) one of virtual orthographic views
// resampled from the captured images. Rigs where neither works run without them, and say so.
class ViewStage {
 public:
  ViewStage(const ReconInputs& in, const Grid& grid);
  FrameViews Load(const capture::RecordingReader& recording, int64_t frame, FrameReport* report);
  // The captured views' projector (pictures, velocity) and the one the solves use (captured +
  // novel, made with the first frame's novel views: their angles do not change).
  const Projector& captured() const { return captured_; }
  const Projector& solve() const { return all_ ? *all_ : captured_; }
  // Pixels per side of each rig camera's blocks (1: unbinned).
  const std::vector<int>& binning() const { return binning_; }
  const calib::Rig& rig() const { return in_.rig; }
  // The input conversion's findings (nullptr before the first frame is loaded).
  const InputReport* input_report() const { return input_ ? &input_->report() : nullptr; }
  // Loads `frame` once, for what the first load fixes for the whole run: the input conversion's
  // noise model (intensity recordings) and the solve projector's novel views. Every process of
  // a run primes with the run's first frame, so that ranks, resumed runs and concurrent solves
  // see the conversion of one uninterrupted process.
  void Prime(const capture::RecordingReader& recording, int64_t frame);
  // Replaces the captured views' projector by one with `options` (the same binned cameras);
  // only without novel views in the fit (false then, and nothing changes).
  bool UseProjector(const ProjectorOptions& options);

 private:
  void AddNovelViews(FrameViews* views, FrameReport* report);

  const ReconInputs& in_;
  std::vector<int> binning_;
  std::vector<calib::CameraModel> cameras_;  // the rig's, binned
  Projector captured_;
  bool novel_ = false;
  // The novel views join the solve's views: with a weight above 0, or for the reprojection hull's
  // renders. Otherwise only their silhouettes are used (a view of weight 0 would change nothing).
  bool novel_in_fit_ = false;
  bool novel_logged_ = false;
  OrthographicRingGeometry ring_;
  std::optional<VirtualOrthographicRig> virtual_rig_;
  std::optional<Projector> all_;
  std::optional<InputConverter> input_;  // made with the first frame's recording
  std::mutex load_;  // Load is called by concurrent frame solves; the converter is not thread safe
};

// --- masks / hull ------------------------------------------------------------------------------

// The visual hull of the views' silhouettes (free voxels, grid order); empty when the config
// has no hull. Sets report->hull_fraction and hull_s.
std::vector<uint8_t> CarveHull(const Grid& grid, const FrameViews& views, const ReconConfig& config,
                               FrameReport* report);

// --- per-frame solve ---------------------------------------------------------------------------

// A frame after its own solve: what the 4-D solve and the writer need of it.
struct FrameResult {
  FrameReport report;
  std::vector<cv::Mat> captured;     // the captured views (pictures)
  FrameData data;                    // the views solved on and the hull (the 4-D solve)
  std::vector<double> view_weights;  // of data.images (empty: the config's)
  Volume density;
  std::vector<calib::CameraModel> novel_cameras;  // FrameViews' (reprojection hull)
  std::vector<cv::Mat> novel_silhouettes;
};

// Views and hull of one frame, not solved yet (density empty).
FrameResult LoadFrame(ViewStage& views, const capture::RecordingReader& recording, int64_t frame,
                      const ReconConfig& config);
// Views, hull and the per-frame solve of one frame, started from init (nullptr: zero).
FrameResult SolveFrame(ViewStage& views, const capture::RecordingReader& recording, int64_t frame,
                       const ReconConfig& config, const Volume* init, const SweepCallback& on_sweep);

// The per-frame solves of a run, called in frame order: with warm_start each starts from the
// previous frame's own solve. Without warm_start, Solve may be called from several threads at
// once (ViewStage::Load serialises the loads; on_sweep must be thread safe).
class FrameSolver {
 public:
  FrameSolver(ViewStage& views, const capture::RecordingReader& recording,
              const ReconConfig& config, SweepCallback on_sweep)
      : views_(views), recording_(recording), config_(config), on_sweep_(std::move(on_sweep)) {}
  FrameResult Solve(int64_t frame);
  // A resumed run: `previous` is the own solve of the frame before the next one to solve.
  void Resume(Volume previous) {
    if (config_.warm_start) previous_ = std::move(previous);
  }

 private:
  ViewStage& views_;
  const capture::RecordingReader& recording_;
  const ReconConfig& config_;
  SweepCallback on_sweep_;
  Volume previous_;  // the last frame's own solve (warm_start)
};

// Per-frame solves that run at once (threads of their own, each with `threads` OpenMP threads).
struct Concurrency {
  int frames = 1;
  int threads = 1;
};
// A frame of this many voxels or fewer fills one thread: its OpenMP loops do not scale beyond.
// Measured on the small plume (32x48x32, 49k voxels), docs/BENCHMARKS.md "Frames at once".
constexpr double kVoxelsPerThread = 262144.0;
// config.sequence.concurrent_frames (0: as many frames at once as the `threads` allow, each on
// ceil(voxels / kVoxelsPerThread) threads), at most `frames`; 1 with warm_start (the solves are
// a chain). threads: the OpenMP threads of the run.
Concurrency PlanConcurrency(const Grid& grid, const ReconConfig& config, std::size_t frames,
                            int threads);
// task(i) for every i in [0, n): with c.frames == 1 in order in this thread; else on c.frames
// threads that each take the next i and run with c.threads OpenMP threads. An exception of a
// task stops the others taking new ones and is rethrown here (the first one).
void RunConcurrently(std::size_t n, const Concurrency& c,
                     const std::function<void(std::size_t)>& task);

// --- weights the data chooses ------------------------------------------------------------------

// Whether solver.tv_weight_two_views applies: two orthographic cameras. A perspective camera's
// rays fan over a range of directions, so two of them see more of the volume's directions than
// two orthographic ones, and the larger weight lost there (docs/reconstruction.md, "Two views: a
// weight of their own").
bool TwoViewWeightApplies(const calib::Rig& rig);
// The two-camera weight that the per-frame choice takes only beyond the noise (ChooseSolveSettings'
// beyond_noise_weight): solver.tv_weight_two_views where it applies and only the iterations are
// chosen (tv_weight fixed); else 0, and the pipeline sets tv_weight itself.
double GatedTwoViewWeight(const ReconConfig& config, const calib::Rig& rig);

// solver.tv_weight and/or solver.iterations auto: ChooseSolveSettings (weight_choice.hpp) on
// weight_choice.frames of `frames` spread evenly over the run (the middle one for 1), loaded as
// the per-frame solves load them, on the solve projector with the frames' view weights. Every process of a run makes the same
// choice (the same frames, pixels and solves).
WeightChoice ChooseWeights(ViewStage& views, const capture::RecordingReader& recording,
                           const std::vector<int64_t>& frames, const ReconConfig& config);

// projector.compare_coarse (ProjectorChoice): after `fine`, the choice of ChooseWeights with the
// config's projector, the same choice with one ray per pixel at one-voxel steps; unless the
// config's winner predicts the pixels both held back better by more than the paired standard
// error (PairedHeldOutGain), both winners' volumes predicted through the config's projector
// (WinnerHeldOutTermsThrough), the stage and cfg->projector take the coarse one and *fine
// becomes its choice. Otherwise the stage keeps the config's projector. fine null (no per-frame choice):
// nothing compared, the reason said. not_taken (optional): the other projector's choice, when
// compared.
ProjectorChoice CompareCoarseProjector(ViewStage& stage, const capture::RecordingReader& recording,
                                       const std::vector<int64_t>& frames, ReconConfig* cfg,
                                       WeightChoice* fine,
                                       std::optional<WeightChoice>* not_taken = nullptr);

// temporal.outer_iterations auto: ChooseTemporalRounds (weight_choice.hpp) on
// weight_choice.frames consecutive frames (at least 2) at the middle of the run, loaded as the
// per-frame solves load them; `config`'s solver settings are the chosen ones. score_with: as
// ChooseTemporalRounds'.
TemporalChoice ChooseRounds(ViewStage& views, const capture::RecordingReader& recording,
                            const std::vector<int64_t>& frames, const ReconConfig& config,
                            const Projector* score_with = nullptr);

// The rounds' choice after CompareCoarseProjector compared the projectors (choice->ran), which
// decides between them now (ProjectorChoice, "end states"): ChooseRounds with each projector and
// its own per-frame choice (`kept`: the one CompareCoarseProjector kept, `not_taken`: the
// other's), the coarse state's held-back pixels predicted through the finer projector. The
// coarse projector unless the finer one's end state predicts them better by more than the
// paired standard error. The stage, cfg->projector and *kept take the winner (*kept swapped
// with *not_taken where the winner changed); returns the winner's rounds' choice.
TemporalChoice ChooseRoundsAndProjector(ViewStage& views, const capture::RecordingReader& recording,
                                        const std::vector<int64_t>& frames, ReconConfig* cfg,
                                        ProjectorChoice* choice, WeightChoice* kept,
                                        WeightChoice* not_taken);

// --- 4-D solve ---------------------------------------------------------------------------------

// The 4-D solve over the frames' first volumes (replaced by its result), on the solve
// projector, with the last frame's view weights. flows (optional): the T - 1 flows between
// consecutive frames, voxels. Returns the wall time in seconds.
// The reprojection-consistency hull (novel_views.reprojection_hull, ReprojectionHull) of a
// frame from its first volume: replaces f->data.hull and zeroes the density outside it (logged:
// the voxels kept).
void ApplyReprojectionHull(const Projector& projector, const ReconConfig& config, FrameResult* f);
double SolveSequence(const Projector& projector, const ReconConfig& config,
                     std::vector<FrameResult>* frames, std::vector<VectorVolume>* flows,
                     TemporalReport* report);

// One window of a 4-D solve in windows, as indices into the run's frames: it keeps
// [first, last) and solves [begin, end), the halo being the rest.
struct Window {
  std::size_t first = 0, last = 0, begin = 0, end = 0;
};
// Windows of `window` frames with `halo` more on either side (clipped to the run) covering
// `frames` frames; window >= frames: one window of all frames, no halo.
std::vector<Window> PlanWindows(std::size_t frames, std::size_t window, std::size_t halo);
// Without the 4-D solve: units of `unit` frames (kept [first, last)); with `pairs` (velocity)
// each also solves the frame after it (end = last + 1, the pair of its last frame), and a last
// unit of one frame is merged into the one before (its velocity is the last pair's).
std::vector<Window> PlanUnits(std::size_t frames, std::size_t unit, bool pairs);

// --- velocity ----------------------------------------------------------------------------------

// The time between frames of a recording: the first camera's timestamps, else the frame rate.
class FrameClock {
 public:
  explicit FrameClock(const capture::RecordingReader& recording);
  // Seconds from frame a to frame b; throws (naming the recording) if neither source knows.
  double IntervalSeconds(int64_t a, int64_t b) const;

 private:
  std::map<int64_t, int64_t> time_ns_;
  double frame_rate_hz_ = 0.0;
  std::string dir_;
};

// A flow in voxels per frame interval as m/s.
VectorVolume ToMetresPerSecond(const VectorVolume& flow_voxels, double voxel_size_m,
                               double interval_s);

}  // namespace tomofluid::recon::pipeline
