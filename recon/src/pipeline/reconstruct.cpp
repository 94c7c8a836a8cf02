// The driver of `tomofluid recon` over the stages of pipeline/stages.hpp: inputs, then per
// frame views -> hull -> solve, then the 4-D solve over all frames, the velocity, and the
// writer (recon_output.hpp). The memory estimate and LoadOpticalDepth live here too.
#include "tomofluid/recon/reconstruct.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <optional>
#include <stdexcept>

#include <fmt/format.h>
#include <omp.h>
#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include "pipeline/mpi_ranks.hpp"
#include "pipeline/progress.hpp"
#include "pipeline/stages.hpp"
#include "tomofluid/recon/input.hpp"
#include "tomofluid/recon/pixel_binning.hpp"
#include "tomofluid/recon/ranks.hpp"
#include "tomofluid/recon/recon_output.hpp"
#include "tomofluid/recon/volume_flow.hpp"
#include "tomofluid/recon/volume_sequence.hpp"

namespace tomofluid::recon {

std::vector<cv::Mat> LoadOpticalDepth(const capture::RecordingReader& recording,
                                      const std::vector<calib::CameraModel>& cameras,
                                      const InputOptions& input, int64_t frame_index) {
  InputConverter converter(recording, cameras, input);
  return converter.Load(recording, frame_index).optical_depth;
}

std::string MemoryEstimate::Summary() const {
  auto mb = [](double bytes) { return fmt::format("{:.0f} MB", bytes / 1e6); };
  return fmt::format("{} (projector rays {}, solver {}, velocity {}, images {}, 4-D solve {})",
                     mb(total()), mb(projector_rays), mb(solver), mb(velocity), mb(images),
                     mb(temporal));
}

MemoryEstimate EstimateReconMemory(const Grid& grid,
                                   const std::vector<calib::CameraModel>& rig_cameras,
                                   const ReconConfig& config, int frames) {
  MemoryEstimate m;
  // The solve sees the binned cameras (the full-size images are binned one at a time).
  const std::vector<calib::CameraModel> cameras = BinnedCameras(
      rig_cameras, PixelBinning(grid, rig_cameras, config.projector.pixel_binning));
  const double sub = double(config.projector.supersample) * config.projector.supersample;
  double pixels = 0.0;
  for (const calib::CameraModel& c : cameras) pixels += double(c.width) * c.height;
  // Novel views share the captured imager size (an orthographic ring), or the virtual views'
  // (perspective rigs: the box's x/z diagonal by its height, one pixel per voxel); take the
  // larger.
  const int novel = config.novel_views.enabled ? config.novel_views.count : 0;
  if (!cameras.empty())
    pixels += novel * std::max(double(cameras[0].width) * cameras[0].height,
                               (std::hypot(grid.nx, grid.nz) + 2.0) * grid.ny);
  const double views = double(cameras.size() + novel);
  // Per ray: its 32-byte record and its lane of a SIMD bundle (36 bytes, over the ~80 % of
  // lanes that are used: 45). Projectors: the captured-only one and the one with the novel
  // views, and the solve's copy trimmed to the hull (Projector::TrimmedTo).
  // Frames solved at once (sequence.concurrent_frames) each hold their own trimmed projector,
  // images, solver volumes and flow.
  const double at_once = std::max(1, config.sequence.concurrent_frames);
  const double bytes_per_ray = 32.0 + 45.0;
  const double projectors =
      (novel > 0 ? 2.0 : 1.0) + (config.use_visual_hull ? 1.0 : 0.0) * at_once;
  m.projector_rays = bytes_per_ray * pixels * sub * projectors;
  m.images = 4.0 * pixels * 4.0 * at_once;  // images, residuals, row sums, weights
  const double padded = double(grid.nx + 2) * (grid.ny + 2) * (grid.nz + 2) * 4.0;
  const bool tv = config.solver.method == SolverMethod::kPsartTv || config.temporal.enabled;
  const bool bregman = config.solver.method == SolverMethod::kSplitBregmanTv;
  // x, x_prev, update, free, one column-sum volume per view; PSART-TV adds p (3), x_bar, x_old
  // and its metric and dual steps (3); split Bregman adds d, e, the gradient (3 each) and 6 CG
  // vectors.
  m.solver = padded * (4.0 + (config.solver.method == SolverMethod::kSirt ? 2.0 : views) +
                       (tv ? 8.0 : 0.0) + (bregman ? 15.0 : 0.0));
  // The volumes kept for warm start / velocity and the output copy.
  m.solver += 3.0 * double(grid.size()) * 4.0;
  m.solver *= at_once;
  // The flow: u, v, u0, g (3 each), p (9), x0, x1, x1w, div: ~25 fields, and the pyramid (1/7).
  if (config.velocity || config.temporal.enabled)
    m.velocity = 25.0 * double(grid.size()) * 4.0 * 8.0 / 7.0 * at_once;
  // The 4-D solve keeps per frame: the volume, its previous iterate, the hull (1 byte), the
  // flow to the next frame (3 floats) and the images; its x-step adds two warped targets, and
  // per anchor a padded target and dual (4).
  // In windows (temporal.window_frames), it holds one window and its halo, and the first
  // solves of the frames that the next window shares.
  if (config.temporal.enabled && frames > 1) {
    const int window = config.temporal.window_frames;
    const bool windowed = window > 0 && window < frames;
    const int halo = config.temporal.Halo();
    const double held = windowed ? std::min(frames, window + 2 * halo) : frames;
    const double shared = windowed ? std::min(frames, 2 * halo) : 0;
    m.temporal = held * (double(grid.size()) * (4.0 + 4.0 + 1.0 + 12.0) + 4.0 * pixels);
    m.temporal += shared * double(grid.size()) * 4.0;
    m.temporal += 2.0 * double(grid.size()) * 4.0 + 8.0 * padded;
  }
  return m;
}

namespace {

// The value in kB of `key` ("MemAvailable:") in a /proc file of "key value kB" lines, in bytes;
// 0 if absent.
double ProcKilobytes(const char* path, const std::string& key) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line))
    if (line.compare(0, key.size(), key) == 0)
      return std::atof(line.c_str() + key.size()) * 1024.0;
  return 0.0;
}

}  // namespace

double AvailableMemoryBytes() { return ProcKilobytes("/proc/meminfo", "MemAvailable:"); }

double PeakResidentBytes() { return ProcKilobytes("/proc/self/status", "VmHWM:"); }

namespace {

using namespace pipeline;

// What a resumed run must share with the run it finishes: the config as used, the inputs, the
// frames and the windows (the units of frames are in the config).
std::string RunPlan(const ReconInputs& in, const std::vector<int64_t>& frames, RunSwitches on,
                    int window_frames) {
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::BeginMap;
  out << YAML::Key << "rig" << YAML::Value << in.rig_path;
  out << YAML::Key << "recording" << YAML::Value << in.recording_dir;
  out << YAML::Key << "frames" << YAML::Value << YAML::Flow << frames;
  out << YAML::Key << "velocity" << YAML::Value << on.velocity;
  out << YAML::Key << "temporal" << YAML::Value << on.temporal;
  out << YAML::Key << "window_frames" << YAML::Value << window_frames;
  // The solves at once do not change the volumes: a resume may choose another number.
  YAML::Node config = in.config.ToYaml();
  config["sequence"].remove("concurrent_frames");
  out << YAML::Key << "config" << YAML::Value << config;
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

// What the driver's two paths share: the run's frames, its solver, writer, progress records
// and summary.
struct Run {
  const ReconInputs& in;
  const capture::RecordingReader& recording;
  const std::vector<int64_t>& frames;
  const RunSwitches on;
  FrameSolver& solver;
  ViewStage& views;
  const ReconWriter& writer;
  RunProgress& records;
  const FrameClock& clock;
  const ReconProgress& progress;
  ReconSummary& summary;

  void Progress(std::size_t k) const {
    if (progress.on_frame) progress.on_frame(int(k + 1), int(frames.size()));
  }
  // The flow from frame a to frame b (indices; voxels) as frame `as`'s velocity, in m/s.
  void WriteVelocity(const VectorVolume& flow, std::size_t a, std::size_t b, std::size_t as,
                     const Volume& density_as) const {
    const double interval_s = clock.IntervalSeconds(frames[a], frames[b]);
    writer.WriteVelocity(frames[as], density_as,
                         ToMetresPerSecond(flow, summary.grid.voxel_size_m, interval_s));
  }
};

// Without the 4-D solve: the frames in units of sequence.unit_frames (PlanUnits), dealt out to
// the ranks round robin (those without a record: a resumed run redoes only these). A unit's
// frames are solved `concurrency.frames` at a time and written as each batch ends; with
// velocity, the flows of the batch's pairs follow (as many at once), and the unit solves the
// frame after its last as well, for the last pair. So a unit needs nothing of another, and
// every frame is solved from the same inputs wherever and whenever it is (without warm start a
// solve starts from zero), so that the volumes are those of one process, bit for bit. Only one
// batch, the frame before it and their flows are held: memory does not grow with the length.
// With warm_start the solves are one chain through the recording, on the first rank alone: each
// unit records the own solve of its last frame, where a resumed run's chain goes on.
void SolveInUnits(Run& run, const Ranks& ranks, const Concurrency& concurrency) {
  const std::size_t T = run.frames.size();
  const bool chain = run.in.config.warm_start;
  const std::vector<Window> units =
      PlanUnits(T, std::size_t(run.in.config.sequence.unit_frames), run.on.velocity);
  std::vector<int> owner(units.size(), -1);  // the rank that solves each unit in this run
  int to_do = 0;
  for (std::size_t i = 0; i < units.size(); ++i)
    if (!run.records.Recorded(i)) owner[i] = chain ? 0 : to_do++ % ranks.size;
  if (chain && ranks.size > 1 && ranks.rank == 1)
    spdlog::warn("recon: with solver.warm_start the per-frame solves are one chain through the "
                 "recording: the first rank solves them all, the other {} wait",
                 ranks.size - 1);
  const Grid& grid = run.summary.grid;
  bool resumed_chain = false;
  for (std::size_t i = 0; i < units.size(); ++i) {
    if (owner[i] != ranks.rank) continue;
    const Window& u = units[i];
    if (chain && !resumed_chain && u.first > 0)  // the chain's last recorded link
      run.solver.Resume(run.records.FirstSolve(run.frames[u.first - 1], grid));
    resumed_chain = true;
    std::vector<FrameReport> reports(u.last - u.first);
    Volume before;    // the density of the frame before the batch (velocity)
    Volume last_own;  // of the unit's last frame (the chain's link)
    for (std::size_t s = u.first; s < u.end; s += std::size_t(concurrency.frames)) {
      const std::size_t e = std::min(u.end, s + std::size_t(concurrency.frames));
      std::vector<FrameResult> batch(e - s);
      RunConcurrently(batch.size(), concurrency,
                      [&](std::size_t j) { batch[j] = run.solver.Solve(run.frames[s + j]); });
      auto density = [&](std::size_t k) -> const Volume& {
        return k >= s ? batch[k - s].density : before;
      };
      for (std::size_t k = s; k < std::min(e, u.last); ++k) {
        FrameResult& r = batch[k - s];
        const auto t_write = std::chrono::steady_clock::now();
        run.writer.WriteDensity(run.frames[k], r.density, r.captured, run.views.captured());
        run.writer.WriteInputs(run.frames[k], r.captured, r.data.hull, r.density.grid);
        r.report.write_s = SecondsSince(t_write);
        reports[k - u.first] = r.report;
        if (chain && k + 1 == u.last) last_own = r.density;
        run.Progress(k);
      }
      if (run.on.velocity) {
        // The pairs (k - 1, k) that end in this batch: frame k - 1's velocity (the last frame's
        // is the last pair's).
        const std::size_t p0 = std::max(s, u.first + 1);
        const std::size_t pairs = e > p0 ? e - p0 : 0;
        std::vector<VectorVolume> flows(pairs);
        std::vector<VolumeFlowReport> energies(pairs);
        std::vector<double> seconds(pairs);
        RunConcurrently(pairs, concurrency, [&](std::size_t j) {
          const auto t_flow = std::chrono::steady_clock::now();
          const std::size_t k = p0 + j;
          flows[j] = ComputeVolumeFlow(density(k - 1), density(k), run.in.config.flow,
                                       &energies[j]);
          seconds[j] = SecondsSince(t_flow);
        });
        for (std::size_t j = 0; j < pairs; ++j) {
          const std::size_t k = p0 + j;
          run.WriteVelocity(flows[j], k - 1, k, k - 1, density(k - 1));
          if (k + 1 == T) run.WriteVelocity(flows[j], k - 1, k, k, density(k));
          FrameReport& r = reports[k - 1 - u.first];
          r.flow = energies[j];
          r.velocity_s = seconds[j];
        }
      }
      before = std::move(batch.back().density);
    }
    for (FrameReport& r : reports) r.total_s += r.write_s + r.velocity_s;
    std::vector<std::pair<int64_t, const Volume*>> kept;
    if (chain) kept.emplace_back(run.frames[u.last - 1], &last_own);
    run.records.Record(i, reports, nullptr, kept);
    // The frame after the unit was solved for its pair: the chain goes on from the unit's last.
    if (chain && u.end > u.last) run.solver.Resume(std::move(last_own));
    run.summary.frames.insert(run.summary.frames.end(), reports.begin(), reports.end());
  }
}

// The 4-D solve in windows of `window` frames (all frames: one window), dealt out to the ranks
// round robin (those without a record: a resumed run redoes only these).
//
// Each window's frames are solved on their own first, in frame order, then together; its
// interior frames are written. Windows depend on each other through their first solves alone:
// the 4-D solve of each starts from its frames' own solves, never from another window's result,
// so they can run in any order, at once, on any rank (in Jacobi and in Gauss-Seidel order, which
// act inside a window). What a window shares with the one before it, the own solves of its
// first 2 x halo frames, it takes from that window: from memory when the same process solved it
// just before, else from progress/shared_W/ once the rank that solves it says they are written
// (WaitForNotice), or, when that window is recorded already, from there at once. So every frame
// is solved on its own once, and with warm_start each starts from the solve of the frame before
// it, as in one process: the results are the same on any number of ranks, bit for bit. With
// warm_start the own solves are a chain through the whole recording, so the ranks take their
// turns at them (the 4-D solves, most of the time, run side by side); without it a window
// solves its own frames first and then waits, if at all, for the 2 x halo shared ones.
void SolveInWindows(Run& run, std::size_t window, const Ranks& ranks,
                    const Concurrency& concurrency) {
  const std::size_t T = run.frames.size();
  const std::vector<Window> windows =
      PlanWindows(T, window, std::size_t(run.in.config.temporal.Halo()));
  std::vector<int> owner(windows.size(), -1);  // the rank that solves each window in this run
  int to_do = 0;
  for (std::size_t i = 0; i < windows.size(); ++i)
    if (!run.records.Recorded(i)) owner[i] = to_do++ % ranks.size;
  std::vector<FrameResult> held;  // frames [held_begin, held_begin + held.size())
  std::size_t held_begin = 0;
  bool held_for_next = false;  // held has the frames the next window shares, as first solves
  for (std::size_t i = 0; i < windows.size(); ++i) {
    if (owner[i] != ranks.rank) {
      held_for_next = false;
      continue;
    }
    const Window& w = windows[i];
    std::vector<FrameReport> reports;  // the frames this window solves on their own
    // Without warm start (concurrency.frames > 1 only then) several at once.
    auto solve_own = [&](std::size_t from, std::vector<FrameResult>* into) {
      const std::size_t n = w.end > from ? w.end - from : 0;
      std::vector<FrameResult> solved(n);
      RunConcurrently(n, concurrency,
                      [&](std::size_t j) { solved[j] = run.solver.Solve(run.frames[from + j]); });
      for (std::size_t j = 0; j < n; ++j) {
        into->push_back(std::move(solved[j]));
        reports.push_back(into->back().report);
        run.Progress(from + j);
      }
    };
    if (held_for_next) {
      solve_own(held_begin + held.size(), &held);
    } else {
      held.clear();
      held_begin = w.begin;
      const std::size_t shared_end = i > 0 ? windows[i - 1].end : w.begin;
      // Without warm start the own solves do not depend on each other: this window's own
      // frames first, while the rank before may still be at the shared ones.
      const bool chain = run.in.config.warm_start;
      std::vector<FrameResult> own;
      if (!chain) solve_own(shared_end, &own);
      if (i > 0) {
        if (owner[i - 1] >= 0 && WaitForNotice(owner[i - 1]) != int64_t(i))
          throw std::logic_error("SolveInWindows: a notice for another window");
        for (std::size_t k = w.begin; k < shared_end; ++k) {
          held.push_back(LoadFrame(run.views, run.recording, run.frames[k], run.in.config));
          held.back().density = run.records.ReadShared(i, run.frames[k], run.summary.grid);
        }
        if (!held.empty()) run.solver.Resume(held.back().density);
      }
      if (chain) solve_own(shared_end, &held);
      for (FrameResult& f : own) held.push_back(std::move(f));
    }
    held.erase(held.begin(), held.begin() + (w.begin - held_begin));
    held_begin = w.begin;
    // The next window's shared frames: for its rank, and for a resume if this one dies.
    const bool next_to_do = i + 1 < windows.size() && owner[i + 1] >= 0;
    const std::size_t shared = i + 1 < windows.size() ? windows[i + 1].begin : w.end;
    held_for_next = next_to_do && owner[i + 1] == ranks.rank;
    std::vector<Volume> first_solves;
    if (next_to_do) {
      for (std::size_t k = shared; k < w.end; ++k) {
        run.records.WriteShared(i + 1, run.frames[k], held[k - w.begin].density);
        if (held_for_next) first_solves.push_back(held[k - w.begin].density);
      }
      if (!held_for_next) Notify(owner[i + 1], int64_t(i + 1));
    }

    std::vector<VectorVolume> flows;
    WindowReport report{run.frames[w.first], run.frames[w.last - 1], run.frames[w.begin],
                        run.frames[w.end - 1], {}, 0.0};
    report.solve_s = SolveSequence(run.views.solve(), run.in.config, &held,
                                   run.on.velocity ? &flows : nullptr, &report.temporal);
    for (std::size_t k = w.first; k < w.last; ++k) {
      const FrameResult& f = held[k - w.begin];
      run.writer.WriteDensity(run.frames[k], f.density, f.captured, run.views.captured());
      run.writer.WriteInputs(run.frames[k], f.captured, f.data.hull, f.density.grid);
      if (!run.on.velocity) continue;
      const std::size_t pair = std::min(k, T - 2);  // the last frame: the last pair
      run.WriteVelocity(flows[pair - w.begin], pair, pair + 1, k, f.density);
    }
    run.records.Record(i, reports, &report, {});
    run.records.RemoveShared(i);
    if (held_for_next)
      for (std::size_t k = shared; k < w.end; ++k)
        held[k - w.begin].density = std::move(first_solves[k - shared]);
    run.summary.frames.insert(run.summary.frames.end(), reports.begin(), reports.end());
    run.summary.temporal_s += report.solve_s;
    run.summary.windows.push_back(std::move(report));
  }
}

}  // namespace

ReconSummary Reconstruct(const ReconInputs& given, const std::string& out_dir,
                         const ReconProgress& progress) {
  const auto t_start = std::chrono::steady_clock::now();
  // The run's own copy: solver.tv_weight auto is replaced by the chosen weight below.
  ReconInputs in = given;
  // temporal.outer_iterations auto: its bound stands in for the rounds until the choice (the
  // windows' halo, the memory plan).
  if (in.config.temporal.outer_iterations_auto && in.config.weight_choice.max_rounds > 0)
    in.config.temporal.outer_iterations = in.config.weight_choice.max_rounds;
  // Two orthographic cameras: the TV weight of their own (with tv_weight auto, the fallback), in
  // the per-frame solves and the 4-D solve's x-step alike. With the iterations chosen alone, the
  // choice takes it only where the held-back pixels sit beyond the noise (ChooseSolveSettings'
  // gate).
  const bool two_view_weight = TwoViewWeightApplies(in.rig) &&
                               in.config.solver.tv_weight_two_views > 0.0 &&
                               in.config.solver.tv_weight != in.config.solver.tv_weight_two_views;
  const bool two_view_gated = two_view_weight && GatedTwoViewWeight(in.config, in.rig) > 0.0;
  if (two_view_weight && !two_view_gated)
    in.config.solver.tv_weight = in.config.solver.tv_weight_two_views;
  const Ranks& ranks = StartRanks();
  const bool first_rank = ranks.rank == 0;
  const ReconConfig& cfg = in.config;
  ReconSummary summary;
  summary.grid = CheckInputs(in);
  const Grid& grid = summary.grid;
  const capture::RecordingReader recording(in.recording_dir);
  const std::vector<int64_t> frames = SelectFrames(in, recording);
  const Concurrency wished = PlanConcurrency(grid, cfg, frames.size(), omp_get_max_threads());
  MemoryPlan memory =
      PlanMemory(in, grid, int(frames.size()), ranks.local_size, wished.frames);
  // Every rank solves windows of one size: the smallest that some rank's memory chose.
  memory.window_frames = int(MinOverRanks(memory.window_frames));
  const Concurrency concurrency{memory.concurrent_frames,
                                std::max(1, omp_get_max_threads() / memory.concurrent_frames)};
  summary.concurrent_frames = concurrency.frames;
  summary.threads_per_frame = concurrency.threads;
  if (concurrency.frames > 1)
    spdlog::info("recon: {} per-frame solves at once, {} thread(s) each (sequence."
                 "concurrent_frames {})", concurrency.frames, concurrency.threads,
                 cfg.sequence.concurrent_frames);
  summary.memory_estimate_mb = memory.estimate_mb;
  if (first_rank) CheckFrameFiles(in.rig, recording, frames);
  spdlog::info("recon: {} frame(s), {} camera(s), grid {}x{}x{} at {} mm{}", frames.size(),
               in.rig.cameras.size(), grid.nx, grid.ny, grid.nz, grid.voxel_size_m * 1e3,
               ranks.size > 1 ? fmt::format(", rank {} of {}", ranks.rank, ranks.size) : "");
  if (two_view_gated)
    spdlog::info("recon: two orthographic cameras: solver.tv_weight {} where the held-back pixels "
                 "sit beyond the noise (solver.tv_weight_two_views), else {}",
                 cfg.solver.tv_weight_two_views, cfg.solver.tv_weight);
  else if (two_view_weight)
    spdlog::info("recon: two orthographic cameras: solver.tv_weight {}{} "
                 "(solver.tv_weight_two_views)",
                 cfg.solver.tv_weight, cfg.solver.tv_weight_auto ? " where none is chosen" : "");
  RunSwitches on = DecideSwitches(cfg, frames.size());
  // The first rank creates the folder (or refuses an earlier run, or replaces it); the others
  // read its records once it did, and all have read them before any rank records a window.
  const std::string plan = RunPlan(in, frames, on, memory.window_frames);
  std::optional<RunProgress> records;
  if (first_rank) records.emplace(out_dir, plan, in.resume, in.overwrite);
  std::optional<ReconWriter> writer;
  if (first_rank) writer.emplace(out_dir, cfg.output, on.velocity, in.rig.cameras);
  Barrier();
  if (!first_rank) records.emplace(out_dir, RunProgress::Follower{});
  if (!first_rank) writer.emplace(out_dir, cfg.output, on.velocity, in.rig.cameras);
  Barrier();
  if (first_rank) {  // the others report what they solve
    summary.frames = records->frames();
    summary.windows = records->windows();
    for (const WindowReport& w : summary.windows) summary.temporal_s += w.solve_s;
  }
  const FrameClock clock(recording);
  ViewStage views(in, grid);
  views.Prime(recording, frames.front());
  if (cfg.solver.tv_weight_auto || cfg.solver.iterations_auto)
    summary.weight_choice = ChooseWeights(views, recording, frames, cfg);
  std::optional<WeightChoice> not_taken;  // the other projector's choice, where compared
  if (cfg.projector.compare_coarse)
    summary.projector_choice = CompareCoarseProjector(
        views, recording, frames, &in.config,
        summary.weight_choice ? &*summary.weight_choice : nullptr, &not_taken);
  const bool choose_rounds =
      on.temporal && (cfg.temporal.outer_iterations_auto || cfg.temporal.frame_average_auto ||
                      cfg.temporal.sweeps_auto || cfg.temporal.consistency_weight_auto);
  // With the rounds chosen, the projectors' chosen end states decide between them.
  if (choose_rounds && not_taken)
    summary.temporal_choice =
        ChooseRoundsAndProjector(views, recording, frames, &in.config, &*summary.projector_choice,
                                 &*summary.weight_choice, &*not_taken);
  if (summary.weight_choice) {
    in.config.solver.tv_weight = summary.weight_choice->chosen;
    in.config.solver.iterations = summary.weight_choice->chosen_iterations;
    in.config.solver.tv_weight_auto = false;
    in.config.solver.iterations_auto = false;
  }
  if (choose_rounds) {
    if (!summary.temporal_choice)
      summary.temporal_choice = ChooseRounds(views, recording, frames, cfg);
    const int rounds = summary.temporal_choice->chosen_rounds;
    const double average = summary.temporal_choice->chosen_average;
    in.config.temporal.outer_iterations_auto = false;
    in.config.temporal.frame_average_auto = false;
    in.config.temporal.sweeps_auto = false;
    in.config.temporal.outer_iterations = rounds;
    in.config.temporal.frame_average = average;
    in.config.temporal.sweeps = summary.temporal_choice->chosen_sweeps;
    in.config.temporal.consistency_weight_auto = false;
    in.config.temporal.consistency_weight = summary.temporal_choice->chosen_consistency;
    if (rounds == 0 && average == 0.0) {  // the per-frame volumes as they are, frame by frame
      in.config.temporal.enabled = false;
      on.temporal = false;
    }
  }
  summary.projector_kernel = views.solve().KernelName();
  summary.pixel_binning = views.binning();
  // Concurrent solves report their sweeps one at a time.
  std::mutex sweep_lock;
  SweepCallback on_sweep = progress.on_sweep;
  if (on_sweep && concurrency.frames > 1)
    on_sweep = [&sweep_lock, inner = progress.on_sweep](int sweep, int sweeps) {
      const std::lock_guard<std::mutex> lock(sweep_lock);
      inner(sweep, sweeps);
    };
  FrameSolver solver(views, recording, cfg, on_sweep);
  Run run{in, recording, frames, on, solver, views, *writer, *records, clock, progress, summary};
  if (on.temporal) {
    summary.window_frames = memory.window_frames;
    SolveInWindows(run, std::size_t(memory.window_frames), ranks, concurrency);
  } else {
    SolveInUnits(run, ranks, concurrency);
  }
  // The first rank writes what covers the whole run, once every unit is recorded.
  Barrier();
  summary.total_s = SecondsSince(t_start);
  if (!first_rank) return summary;  // its frames and windows only
  records->Reload();
  summary.frames = records->frames();
  if (on.temporal) {
    summary.windows = records->windows();
    summary.temporal_s = 0.0;
    for (const WindowReport& w : summary.windows) summary.temporal_s += w.solve_s;
    if (summary.windows.size() == 1) {  // the whole sequence in one window
      summary.temporal = std::move(summary.windows.front().temporal);
      summary.windows.clear();
    }
  }
  VolumeSequence sequence;
  sequence.grid = grid;
  sequence.frames = frames;
  sequence.has_velocity = on.velocity;
  writer->WriteSequence(sequence);
  summary.total_s = SecondsSince(t_start);
  if (const InputReport* input = views.input_report()) summary.input = *input;
  writer->WriteReport(in, summary);
  return summary;
}

}  // namespace tomofluid::recon
