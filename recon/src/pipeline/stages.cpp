#include "stages.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <thread>

#include <omp.h>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include "tomofluid/recon/pixel_binning.hpp"
#include "tomofluid/recon/visual_hull.hpp"

namespace tomofluid::recon::pipeline {

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// --- inputs ------------------------------------------------------------------------------------

Grid CheckInputs(const ReconInputs& in) {
  const ReconConfig& cfg = in.config;
  if (const std::string e = cfg.Check(); !e.empty()) throw std::invalid_argument(e);
  if (in.rig.cameras.empty()) throw std::runtime_error(in.rig_path + ": cameras: empty list");
  if (!cfg.volume && !in.rig.volume)
    throw std::runtime_error(fmt::format(
        "{}: volume: missing, and the recon config sets none (expected min_m, max_m, voxel_size_m)",
        in.rig_path));
  const Grid grid = Grid::FromBox(cfg.volume ? *cfg.volume : *in.rig.volume);
  if (const std::string e = grid.Check(); !e.empty())
    throw std::runtime_error(in.rig_path + ": volume: " + e);
  return grid;
}

std::vector<int64_t> SelectFrames(const ReconInputs& in, const capture::RecordingReader& recording) {
  // The flat's and the dark's frames (input.flat_frames, input.dark_frames) are no fluid.
  const InputOptions& input = in.config.input;
  const auto calibration = [&](int64_t f) {
    for (const std::vector<int64_t>* range : {&input.flat_frames, &input.dark_frames})
      if (!range->empty() && f >= (*range)[0] && f <= (*range)[1]) return true;
    return false;
  };
  std::vector<int64_t> selected;
  for (int64_t f : recording.CompleteFrameIndices())
    if (f >= in.first_frame && !calibration(f) &&
        (in.max_frames < 0 || int64_t(selected.size()) < in.max_frames))
      selected.push_back(f);
  if (selected.empty())
    throw std::runtime_error(fmt::format("{}: no complete frame group from frame {}",
                                         in.recording_dir, in.first_frame));
  return selected;
}

MemoryPlan PlanMemory(const ReconInputs& in, const Grid& grid, int frames, int processes_here,
                      int concurrent_frames) {
  const ReconConfig& cfg = in.config;
  const double budget = cfg.memory_budget_mb > 0.0 ? cfg.memory_budget_mb * 1e6
                                                   : AvailableMemoryBytes() / processes_here;
  ReconConfig planned = cfg;
  const int asked = cfg.temporal.window_frames;
  planned.temporal.window_frames = asked > 0 ? std::min(asked, frames) : frames;
  planned.sequence.concurrent_frames = concurrent_frames;
  MemoryEstimate memory = EstimateReconMemory(grid, in.rig.cameras, planned, frames);
  while (budget > 0.0 && memory.total() > budget && planned.sequence.concurrent_frames > 1) {
    planned.sequence.concurrent_frames /= 2;
    memory = EstimateReconMemory(grid, in.rig.cameras, planned, frames);
  }
  if (budget > 0.0 && memory.total() > budget && cfg.temporal.enabled && asked == 0) {
    // The most frames per window that fit (the estimate grows with the window).
    for (int w = planned.temporal.window_frames - 1; w >= 1; --w) {
      planned.temporal.window_frames = w;
      memory = EstimateReconMemory(grid, in.rig.cameras, planned, frames);
      if (memory.total() <= budget) {
        spdlog::info("recon: the 4-D solve runs in windows of {} frame(s), {} more solved on "
                     "either side, to fit the {:.0f} MB budget", w, cfg.temporal.Halo(),
                     budget / 1e6);
        break;
      }
    }
  }
  if (budget > 0.0 && memory.total() > budget)
    throw std::runtime_error(fmt::format(
        "{}: this reconstruction needs an estimated {}, over the {:.0f} MB {} (a coarser "
        "voxel_size_m, a smaller volume or fewer views would fit)",
        in.config_path.empty() ? in.rig_path : in.config_path, memory.Summary(), budget / 1e6,
        cfg.memory_budget_mb > 0.0          ? "memory_budget_mb"
        : processes_here > 1 ? fmt::format("share of {} ranks in what the system has available",
                                           processes_here)
                             : std::string("the system has available")));
  spdlog::info("recon: estimated memory {}", memory.Summary());
  return {memory.total() / 1e6, planned.temporal.window_frames,
          std::max(1, planned.sequence.concurrent_frames)};
}

void CheckFrameFiles(const calib::Rig& rig, const capture::RecordingReader& recording,
                     const std::vector<int64_t>& frames) {
  for (const calib::CameraModel& cam : rig.cameras) {
    const int c = recording.CameraIndex(cam.name);
    if (c < 0)
      throw std::runtime_error(fmt::format("{}/recording.yaml: no camera '{}' (the rig has it)",
                                           recording.dir(), cam.name));
    for (const capture::FrameRecord& record : recording.frames(c)) {
      if (!std::binary_search(frames.begin(), frames.end(), record.frame_index)) continue;
      const std::string path = recording.FramePath(c, record);
      if (!std::filesystem::exists(path))
        throw std::runtime_error(
            fmt::format("{}: missing (listed in the index of camera '{}')", path, cam.name));
    }
  }
}

RunSwitches DecideSwitches(const ReconConfig& cfg, std::size_t frames) {
  RunSwitches on{cfg.velocity, cfg.temporal.enabled};
  if (on.velocity && frames < 2) {
    spdlog::warn("recon: velocity off: it needs two frames or more, {} selected", frames);
    on.velocity = false;
  }
  if (on.velocity && !cfg.output.npy) {
    spdlog::warn("recon: velocity off: it is written as .npy and output.npy is false");
    on.velocity = false;
  }
  if (on.temporal && frames < 2) {
    spdlog::warn("recon: temporal terms off: they need two frames or more, {} selected", frames);
    on.temporal = false;
  }
  return on;
}

// --- views -------------------------------------------------------------------------------------

namespace {
bool AnyBinned(const std::vector<int>& binning) {
  return std::any_of(binning.begin(), binning.end(), [](int b) { return b > 1; });
}
}  // namespace

ViewStage::ViewStage(const ReconInputs& in, const Grid& grid)
    : in_(in),
      binning_(PixelBinning(grid, in.rig.cameras, in.config.projector.pixel_binning)),
      cameras_(BinnedCameras(in.rig.cameras, binning_)),
      captured_(grid, cameras_, in.config.projector),
      novel_(in.config.novel_views.enabled),
      novel_in_fit_(novel_ && (in.config.novel_views.weight > 0.0 ||
                               in.config.novel_views.reprojection_hull)) {
  if (AnyBinned(binning_))
    spdlog::info("recon: pixels binned {} per side (projector.pixel_binning {}), cameras {}x{}",
                 fmt::join(binning_, "/"), in.config.projector.pixel_binning, cameras_[0].width,
                 cameras_[0].height);
  if (!novel_) return;
  ring_ = DetectOrthographicRing(cameras_);
  if (ring_.valid) return;
  try {
    virtual_rig_ = MakeVirtualOrthographicRig(cameras_, grid);
    spdlog::info("recon: novel views from virtual orthographic views ({}; captured rays up to "
                 "{:.1f} degrees from them)", ring_.why_not, virtual_rig_->max_obliquity_deg);
    ring_ = virtual_rig_->ring;
  } catch (const std::invalid_argument& e) {
    spdlog::warn("recon: novel views off: {}; {}", ring_.why_not, e.what());
    novel_ = novel_in_fit_ = false;
  }
}

bool ViewStage::UseProjector(const ProjectorOptions& options) {
  if (novel_in_fit_) return false;
  captured_ = Projector(captured_.grid(), cameras_, options);
  return true;
}

void ViewStage::Prime(const capture::RecordingReader& recording, int64_t frame) {
  FrameReport unused;
  Load(recording, frame, &unused);
}

FrameViews ViewStage::Load(const capture::RecordingReader& recording, int64_t frame,
                           FrameReport* report) {
  const std::lock_guard<std::mutex> lock(load_);
  const ReconConfig& cfg = in_.config;
  const auto t0 = std::chrono::steady_clock::now();
  FrameViews views;
  if (!input_) input_.emplace(recording, in_.rig.cameras, cfg.input);
  InputFrame input = input_->Load(recording, frame);
  const std::vector<cv::Mat>& full = input.optical_depth;
  for (std::size_t c = 0; c < full.size(); ++c) {
    if (input.weights.empty()) {
      views.captured.push_back(BinImage(full[c], binning_[c]));
    } else {
      cv::Mat image, weights;
      BinWeighted(full[c], input.weights[c], binning_[c], &image, &weights);
      views.captured.push_back(image);
      views.pixel_weights.push_back(weights);
    }
  }
  report->load_s = SecondsSince(t0);
  views.solve_images = views.captured;
  // The hull from the full-resolution silhouettes: binned ones, dilated by dilate_px binned
  // pixels, carve a looser hull (measured on the 1024² rig of docs/BENCHMARKS.md, blocks of 4-5
  // pixels: 1.74 % of the volume against 1.54 %, and 0.22 dB lower Avg. Proj. PSNR with fast).
  views.hull_cameras = in_.rig.cameras;
  if (cfg.use_visual_hull || novel_)
    for (std::size_t c = 0; c < full.size(); ++c)
      views.hull_silhouettes.push_back(Silhouette(
          input.tau_sigma.empty()
              ? full[c]
              : NoiseGatedView(full[c], input.tau_sigma[c], cfg.visual_hull.noise_sigmas),
          cfg.visual_hull));
  if (novel_) AddNovelViews(&views, report);
  return views;
}

void ViewStage::AddNovelViews(FrameViews* views, FrameReport* report) {
  const ReconConfig& cfg = in_.config;
  const auto t0 = std::chrono::steady_clock::now();
  NovelViewSet novel;
  if (virtual_rig_) {
    std::vector<cv::Mat> virtual_images, virtual_silhouettes;
    for (std::size_t c = 0; c < views->captured.size(); ++c) {
      virtual_images.push_back(ToVirtualView(*virtual_rig_, int(c), views->captured[c]));
      virtual_silhouettes.push_back(Silhouette(virtual_images.back(), cfg.visual_hull));
    }
    novel = MakeNovelViews(virtual_rig_->cameras, ring_, virtual_images, virtual_silhouettes,
                           cfg.novel_views);
  } else {
    // The ring's own images are the binned ones, and so must be their silhouettes.
    std::vector<cv::Mat> binned_silhouettes;
    if (AnyBinned(binning_))
      for (const cv::Mat& im : views->captured)
        binned_silhouettes.push_back(Silhouette(im, cfg.visual_hull));
    novel = MakeNovelViews(cameras_, ring_, views->captured,
                           binned_silhouettes.empty() ? views->hull_silhouettes : binned_silhouettes,
                           cfg.novel_views);
  }
  if (!novel_logged_) {
    spdlog::info("recon: {} novel view(s) between the captured ones{}", novel.cameras.size(),
                 novel_in_fit_ ? "" : ", their silhouettes only (novel_views.weight 0)");
    novel_logged_ = true;
  }
  if (novel_in_fit_) {
    if (!all_) {
      std::vector<calib::CameraModel> all = cameras_;
      all.insert(all.end(), novel.cameras.begin(), novel.cameras.end());
      all_.emplace(captured_.grid(), all, cfg.projector);
    }
    views->view_weights.assign(views->captured.size(), 1.0);
    views->view_weights.insert(views->view_weights.end(), novel.weights.begin(),
                               novel.weights.end());
    views->solve_images.insert(views->solve_images.end(), novel.images.begin(),
                               novel.images.end());
    if (!views->pixel_weights.empty()) views->pixel_weights.resize(views->solve_images.size());
  }
  if (cfg.novel_views.carve_hull) {
    views->hull_cameras.insert(views->hull_cameras.end(), novel.cameras.begin(), novel.cameras.end());
    views->hull_silhouettes.insert(views->hull_silhouettes.end(), novel.silhouettes.begin(),
                                   novel.silhouettes.end());
  }
  views->novel_cameras = novel.cameras;
  views->novel_silhouettes = novel.silhouettes;
  report->novel_views = int(novel.cameras.size());
  report->novel_views_s = SecondsSince(t0);
}

// --- masks / hull ------------------------------------------------------------------------------

std::vector<uint8_t> CarveHull(const Grid& grid, const FrameViews& views, const ReconConfig& cfg,
                               FrameReport* report) {
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<uint8_t> hull;
  if (cfg.use_visual_hull) {
    hull = VisualHull(grid, views.hull_cameras, views.hull_silhouettes);
    std::size_t inside = 0;
    for (uint8_t h : hull) inside += h;
    report->hull_fraction = double(inside) / double(hull.size());
  }
  report->hull_s = SecondsSince(t0);
  return hull;
}

// --- per-frame solve ---------------------------------------------------------------------------

FrameResult LoadFrame(ViewStage& stage, const capture::RecordingReader& recording, int64_t frame,
                      const ReconConfig& cfg) {
  FrameResult r;
  r.report.frame_index = frame;
  FrameViews views = stage.Load(recording, frame, &r.report);
  r.data.hull = CarveHull(stage.solve().grid(), views, cfg, &r.report);
  r.data.captured_views = int(views.captured.size());  // the joint energy's data/novel split
  r.captured = std::move(views.captured);
  r.data.images = std::move(views.solve_images);
  r.data.pixel_weights = std::move(views.pixel_weights);
  r.view_weights = std::move(views.view_weights);
  r.novel_cameras = std::move(views.novel_cameras);
  r.novel_silhouettes = std::move(views.novel_silhouettes);
  return r;
}

FrameResult SolveFrame(ViewStage& stage, const capture::RecordingReader& recording, int64_t frame,
                       const ReconConfig& cfg, const Volume* init, const SweepCallback& on_sweep) {
  const auto t0 = std::chrono::steady_clock::now();
  FrameResult r = LoadFrame(stage, recording, frame, cfg);
  SolverOptions solver = cfg.solver;
  if (!r.view_weights.empty()) solver.view_weights = r.view_weights;
  solver.pixel_weights = r.data.pixel_weights;
  r.density = Solve(stage.solve(), r.data.images, solver,
                    cfg.use_visual_hull ? &r.data.hull : nullptr, &r.report.solve, init, on_sweep);
  r.report.total_s = SecondsSince(t0);
  return r;
}

FrameResult FrameSolver::Solve(int64_t frame) {
  const Volume* init = config_.warm_start && !previous_.data.empty() ? &previous_ : nullptr;
  FrameResult r = SolveFrame(views_, recording_, frame, config_, init, on_sweep_);
  if (config_.warm_start) previous_ = r.density;
  return r;
}

Concurrency PlanConcurrency(const Grid& grid, const ReconConfig& config, std::size_t frames,
                            int threads) {
  threads = std::max(1, threads);
  int at_once = config.sequence.concurrent_frames;
  if (at_once == 0) {
    const int per_frame =
        std::clamp(int(std::ceil(double(grid.size()) / kVoxelsPerThread)), 1, threads);
    at_once = threads / per_frame;
  }
  if (config.warm_start) at_once = 1;
  at_once = std::clamp(at_once, 1, int(std::max<std::size_t>(frames, 1)));
  return {at_once, std::max(1, threads / at_once)};
}

void RunConcurrently(std::size_t n, const Concurrency& c,
                     const std::function<void(std::size_t)>& task) {
  if (c.frames <= 1 || n <= 1) {
    for (std::size_t i = 0; i < n; ++i) task(i);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::atomic<bool> failed{false};
  std::exception_ptr first_error;
  std::mutex error_lock;
  auto work = [&] {
    // Each thread's own OpenMP teams (libgomp keeps the thread count per thread).
    omp_set_num_threads(c.threads);
    for (std::size_t i; !failed && (i = next++) < n;) {
      try {
        task(i);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(error_lock);
        if (!first_error) first_error = std::current_exception();
        failed = true;
      }
    }
  };
  std::vector<std::thread> workers;
  const std::size_t count = std::min<std::size_t>(std::size_t(c.frames), n);
  for (std::size_t t = 0; t < count; ++t) workers.emplace_back(work);
  for (std::thread& w : workers) w.join();
  if (first_error) std::rethrow_exception(first_error);
}

// --- weights the data chooses ------------------------------------------------------------------

namespace {

// Frames loaded as the per-frame solves load them, as the choices see them, with the solver
// settings and the frames' view weights.
struct ChoiceFrames {
  std::vector<FrameResult> loaded;
  std::vector<WeightChoiceFrame> frames;
  SolverOptions solver;
};

ChoiceFrames LoadChoiceFrames(ViewStage& stage, const capture::RecordingReader& recording,
                              const std::vector<int64_t>& which, const ReconConfig& cfg) {
  ChoiceFrames c;
  for (int64_t frame : which) c.loaded.push_back(LoadFrame(stage, recording, frame, cfg));
  for (const FrameResult& f : c.loaded)
    c.frames.push_back({&f.data.images, &f.data.pixel_weights,
                        cfg.use_visual_hull ? &f.data.hull : nullptr, f.data.captured_views,
                        f.report.frame_index});
  c.solver = cfg.solver;
  if (!c.loaded.empty() && !c.loaded.front().view_weights.empty())
    c.solver.view_weights = c.loaded.front().view_weights;
  return c;
}

// The per-frame choice's frames: weight_choice.frames of `frames`, spread evenly.
std::vector<int64_t> PerFrameChoiceFrames(const std::vector<int64_t>& frames,
                                          const ReconConfig& cfg) {
  const std::size_t n = std::min<std::size_t>(std::size_t(cfg.weight_choice.frames), frames.size());
  std::vector<int64_t> which;
  for (std::size_t k = 0; k < n; ++k)
    which.push_back(frames[(2 * k + 1) * frames.size() / (2 * n)]);
  return which;
}

// projector.compare_coarse's other projector: one ray per pixel at one-voxel steps, the rest of
// `p` as it is.
ProjectorOptions CoarseOf(ProjectorOptions p) {
  p.supersample = 1;
  p.step_voxels = 1.0;
  return p;
}

// ChooseSolveSettings on frames already loaded, on the stage's solve projector.
WeightChoice ChooseWeightsOn(const ViewStage& stage, const ChoiceFrames& c,
                             const ReconConfig& cfg) {
  return ChooseSolveSettings(stage.solve(), c.frames, c.solver, cfg.weight_choice,
                             cfg.solver.tv_weight_auto, cfg.solver.iterations_auto,
                             GatedTwoViewWeight(cfg, stage.rig()));
}

}  // namespace

bool TwoViewWeightApplies(const calib::Rig& rig) {
  return rig.cameras.size() == 2 &&
         std::all_of(rig.cameras.begin(), rig.cameras.end(),
                     [](const calib::CameraModel& c) { return c.IsOrthographic(); });
}

double GatedTwoViewWeight(const ReconConfig& config, const calib::Rig& rig) {
  return TwoViewWeightApplies(rig) && config.solver.iterations_auto &&
                 !config.solver.tv_weight_auto
             ? config.solver.tv_weight_two_views
             : 0.0;
}

WeightChoice ChooseWeights(ViewStage& stage, const capture::RecordingReader& recording,
                           const std::vector<int64_t>& frames, const ReconConfig& cfg) {
  return ChooseWeightsOn(
      stage, LoadChoiceFrames(stage, recording, PerFrameChoiceFrames(frames, cfg), cfg), cfg);
}

ProjectorChoice CompareCoarseProjector(ViewStage& stage, const capture::RecordingReader& recording,
                                       const std::vector<int64_t>& frames, ReconConfig* cfg,
                                       WeightChoice* fine,
                                       std::optional<WeightChoice>* not_taken) {
  ProjectorChoice c;
  c.fine_supersample = cfg->projector.supersample;
  c.fine_step_voxels = cfg->projector.step_voxels;
  const ProjectorOptions coarse = CoarseOf(cfg->projector);
  if (cfg->projector.supersample == 1 && cfg->projector.step_voxels == 1.0)
    c.reason = "the projector is the coarse one";
  else if (!fine)
    c.reason = "no per-frame choice (solver.iterations and solver.tv_weight are not auto)";
  else if (!fine->ran)
    c.reason = "the per-frame choice did not run (" + fine->reason + ")";
  std::optional<Projector> finer;
  if (c.reason.empty()) {
    finer = stage.solve();
    if (!stage.UseProjector(coarse)) c.reason = "novel views (their projector is kept)";
  }
  if (!c.reason.empty()) {
    spdlog::info("recon: projector.compare_coarse: not compared: {}", c.reason);
    return c;
  }
  const auto t0 = std::chrono::steady_clock::now();
  ReconConfig with_coarse = *cfg;
  with_coarse.projector = coarse;
  const ChoiceFrames loaded =
      LoadChoiceFrames(stage, recording, PerFrameChoiceFrames(frames, with_coarse), with_coarse);
  WeightChoice other = ChooseWeightsOn(stage, loaded, with_coarse);
  // The coarse winner's held-back pixels predicted through the finer projector, as the finer
  // winner's are: each projector's own prediction also carries its own sampling error, which is
  // no error of the volume (docs/reconstruction.md, "A finer projector only where it predicts
  // better").
  const std::vector<HeldOutTerm> through_finer = WinnerHeldOutTermsThrough(
      stage.solve(), *finer, loaded.frames, loaded.solver, cfg->weight_choice, other);
  c.seconds = SecondsSince(t0);
  c.ran = true;
  c.fine_score = ScorePerPixel(*fine);
  c.coarse_score = ScorePerPixel(other);
  const PairedGain own = PairedHeldOutGain(*fine, other);
  c.own_gain = own.gain;
  c.own_gain_se = own.se;
  const PairedGain g = PairedHeldOutGain(WinnerTerms(*fine), through_finer);
  c.paired_pixels = g.pixels;
  c.gain = g.gain;
  c.gain_se = g.se;
  c.coarse_chosen = !(g.gain > g.se);
  c.per_frame_coarse = c.coarse_chosen;
  spdlog::info("recon: projector.compare_coarse: held-back residual per pixel {:.5g} with "
               "supersample {}, step {} against {:.5g} with one ray per pixel at one-voxel steps; "
               "on the {} pixels both held back, each volume predicted through the finer "
               "projector, the finer one's is lower by {:.4g} (standard error {:.4g}; each "
               "through its own: {:.4g}, {:.4g}): the {} projector", c.fine_score,
               c.fine_supersample, c.fine_step_voxels, c.coarse_score, g.pixels, g.gain, g.se,
               own.gain, own.se, c.coarse_chosen ? "coarse" : "finer");
  if (c.coarse_chosen) {
    cfg->projector = coarse;
    std::swap(*fine, other);
  } else {
    stage.UseProjector(cfg->projector);
  }
  if (not_taken) *not_taken = std::move(other);
  return c;
}

TemporalChoice ChooseRounds(ViewStage& stage, const capture::RecordingReader& recording,
                            const std::vector<int64_t>& frames, const ReconConfig& cfg,
                            const Projector* score_with) {
  const std::size_t n = std::min(std::max<std::size_t>(std::size_t(cfg.weight_choice.frames), 2),
                                 frames.size());
  const std::size_t first = (frames.size() - n) / 2;
  const ChoiceFrames c = LoadChoiceFrames(
      stage, recording, std::vector<int64_t>(frames.begin() + first, frames.begin() + first + n),
      cfg);
  return ChooseTemporalRounds(stage.solve(), c.frames, c.solver, cfg.temporal, cfg.flow,
                              cfg.weight_choice, score_with);
}

TemporalChoice ChooseRoundsAndProjector(ViewStage& stage, const capture::RecordingReader& recording,
                                        const std::vector<int64_t>& frames, ReconConfig* cfg,
                                        ProjectorChoice* choice, WeightChoice* kept,
                                        WeightChoice* not_taken) {
  ProjectorOptions fine = cfg->projector;
  fine.supersample = choice->fine_supersample;
  fine.step_voxels = choice->fine_step_voxels;
  const ProjectorOptions coarse = CoarseOf(fine);
  // Each projector with the weights its own per-frame choice chose.
  auto config = [&](const ProjectorOptions& projector, const WeightChoice& w) {
    ReconConfig c = *cfg;
    c.projector = projector;
    c.solver.tv_weight = w.chosen;
    c.solver.iterations = w.chosen_iterations;
    c.solver.tv_weight_auto = false;
    c.solver.iterations_auto = false;
    return c;
  };
  const bool was_coarse = choice->coarse_chosen;
  const ReconConfig with_fine = config(fine, was_coarse ? *not_taken : *kept);
  const ReconConfig with_coarse = config(coarse, was_coarse ? *kept : *not_taken);
  // The projector kept so far is on the stage; the other one's rounds are the extra cost. The
  // stage ends on the coarse projector, and goes back to the finer one only where that wins.
  const auto t0 = std::chrono::steady_clock::now();
  if (was_coarse) stage.UseProjector(fine);
  TemporalChoice on_fine = ChooseRounds(stage, recording, frames, with_fine);
  const Projector finer = stage.solve();
  stage.UseProjector(coarse);
  TemporalChoice on_coarse = ChooseRounds(stage, recording, frames, with_coarse, &finer);
  choice->end_state_seconds = was_coarse ? on_fine.seconds : on_coarse.seconds;
  if (!on_fine.ran || !on_coarse.ran) {  // as without the rounds: the per-frame comparison
    spdlog::info("recon: projector.compare_coarse: the end states not compared (the rounds' "
                 "choice did not run); the per-frame comparison's {} projector",
                 was_coarse ? "coarse" : "finer");
    if (!was_coarse) stage.UseProjector(fine);
    return was_coarse ? on_coarse : on_fine;
  }
  const PairedGain g = PairedHeldOutGain(on_fine.chosen_terms, on_coarse.chosen_terms);
  choice->end_states_compared = true;
  choice->fine_rounds = on_fine.chosen_rounds;
  choice->coarse_rounds = on_coarse.chosen_rounds;
  choice->fine_sweeps = on_fine.chosen_sweeps;
  choice->coarse_sweeps = on_coarse.chosen_sweeps;
  choice->fine_average = on_fine.chosen_average;
  choice->coarse_average = on_coarse.chosen_average;
  choice->end_state_pixels = g.pixels;
  choice->end_state_gain = g.gain;
  choice->end_state_gain_se = g.se;
  choice->coarse_chosen = !(g.gain > g.se);
  spdlog::info("recon: projector.compare_coarse: end states ({} round(s) of {} sweeps, average "
               "{:g} with the finer projector; {} of {}, average {:g} with the coarse one): on "
               "the {} pixels both held back, through the finer projector, the finer one's "
               "residual is lower by {:.4g} (standard error {:.4g}; per frame it was {}): the {} "
               "projector ({:.1f} s)", on_fine.chosen_rounds, on_fine.chosen_sweeps,
               on_fine.chosen_average, on_coarse.chosen_rounds, on_coarse.chosen_sweeps,
               on_coarse.chosen_average, g.pixels, g.gain, g.se,
               was_coarse ? "coarse" : "finer", choice->coarse_chosen ? "coarse" : "finer",
               SecondsSince(t0));
  if (choice->coarse_chosen != was_coarse) std::swap(*kept, *not_taken);
  cfg->projector = choice->coarse_chosen ? coarse : fine;
  if (!choice->coarse_chosen) stage.UseProjector(fine);
  return choice->coarse_chosen ? on_coarse : on_fine;
}

// --- 4-D solve ---------------------------------------------------------------------------------

void ApplyReprojectionHull(const Projector& projector, const ReconConfig& cfg, FrameResult* f) {
  const std::size_t before = f->data.hull.empty()
                                 ? f->density.data.size()
                                 : std::size_t(std::count(f->data.hull.begin(), f->data.hull.end(), 1));
  f->data.hull = ReprojectionHull(projector, f->density, f->data.captured_views, f->novel_cameras,
                                  f->novel_silhouettes, f->data.hull, cfg.visual_hull);
  const std::size_t after = std::size_t(std::count(f->data.hull.begin(), f->data.hull.end(), 1));
  for (std::size_t i = 0; i < f->density.data.size(); ++i)
    if (!f->data.hull[i]) f->density.data[i] = 0.0f;  // the x-step's start inside the new hull
  spdlog::info("recon: frame {}: the reprojection-consistency hull keeps {} of {} voxels",
               f->report.frame_index, after, before);
}

double SolveSequence(const Projector& projector, const ReconConfig& cfg,
                     std::vector<FrameResult>* frames, std::vector<VectorVolume>* flows,
                     TemporalReport* report) {
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<FrameData> data;
  std::vector<Volume> x;
  for (FrameResult& f : *frames) {
    if (cfg.novel_views.reprojection_hull && !f.novel_cameras.empty())
      ApplyReprojectionHull(projector, cfg, &f);
    data.push_back(std::move(f.data));
    x.push_back(std::move(f.density));
  }
  SolverOptions solver = cfg.solver;
  if (!frames->back().view_weights.empty()) solver.view_weights = frames->back().view_weights;
  SolveTemporal(projector, data, solver, cfg.temporal, cfg.flow, &x, flows, report);
  for (std::size_t k = 0; k < frames->size(); ++k) {
    (*frames)[k].data = std::move(data[k]);
    (*frames)[k].density = std::move(x[k]);
  }
  return SecondsSince(t0);
}

std::vector<Window> PlanWindows(std::size_t frames, std::size_t window, std::size_t halo) {
  if (window >= frames) return {{0, frames, 0, frames}};
  std::vector<Window> windows;
  for (std::size_t first = 0; first < frames; first += window) {
    Window w;
    w.first = first;
    w.last = std::min(frames, first + window);
    w.begin = first > halo ? first - halo : 0;
    w.end = std::min(frames, w.last + halo);
    windows.push_back(w);
  }
  return windows;
}

std::vector<Window> PlanUnits(std::size_t frames, std::size_t unit, bool pairs) {
  unit = std::max<std::size_t>(unit, 1);
  std::vector<Window> units;
  for (std::size_t first = 0; first < frames; first += unit)
    units.push_back({first, std::min(frames, first + unit), first, 0});
  if (pairs && units.size() > 1 && units.back().last - units.back().first == 1) {
    units.pop_back();
    units.back().last = frames;
  }
  for (Window& u : units) u.end = pairs ? std::min(frames, u.last + 1) : u.last;
  return units;
}

// --- velocity ----------------------------------------------------------------------------------

FrameClock::FrameClock(const capture::RecordingReader& recording)
    : frame_rate_hz_(recording.info().frame_rate_hz), dir_(recording.dir()) {
  for (const capture::FrameRecord& r : recording.frames(0)) time_ns_[r.frame_index] = r.timestamp_ns;
}

double FrameClock::IntervalSeconds(int64_t a, int64_t b) const {
  auto time_of = [&](int64_t f) {
    const auto it = time_ns_.find(f);
    return it == time_ns_.end() ? int64_t(0) : it->second;
  };
  const double dt = 1e-9 * double(time_of(b) - time_of(a));
  if (dt > 0.0) return dt;
  if (frame_rate_hz_ > 0.0) return double(b - a) / frame_rate_hz_;
  throw std::runtime_error(fmt::format(
      "{}: frames {} and {} share a timestamp and recording.yaml has no frame_rate_hz: the "
      "velocity needs the time between frames", dir_, a, b));
}

VectorVolume ToMetresPerSecond(const VectorVolume& flow_voxels, double voxel_size_m,
                               double interval_s) {
  VectorVolume v = flow_voxels;
  const float scale = float(voxel_size_m / interval_s);
  for (float& c : v.data) c *= scale;
  return v;
}

}  // namespace tomofluid::recon::pipeline
