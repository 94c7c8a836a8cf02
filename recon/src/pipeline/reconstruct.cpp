// The driver of `tomofluid recon` over the stages of pipeline/stages.hpp: inputs, then per
// frame views -> hull -> solve, then the 4-D solve over all frames, the velocity, and the
// writer (recon_output.hpp). The memory estimate and LoadOpticalDepth live here too.
#include "tomofluid/recon/reconstruct.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "pipeline/stages.hpp"
#include "tomofluid/recon/recon_output.hpp"
#include "tomofluid/recon/volume_flow.hpp"
#include "tomofluid/recon/volume_sequence.hpp"

namespace tomofluid::recon {

std::vector<cv::Mat> LoadOpticalDepth(const capture::RecordingReader& recording,
                                      const std::vector<calib::CameraModel>& cameras,
                                      const InputOptions& input, int64_t frame_index) {
  const capture::RecordingInfo& info = recording.info();
  const bool intensity = info.quantity == "intensity";
  if (intensity && input.flat_level <= input.dark_level)
    throw std::runtime_error(fmt::format(
        "{}/recording.yaml: quantity: intensity needs input.flat_level > input.dark_level in the "
        "recon config (the light level with no fluid)",
        recording.dir()));
  std::vector<cv::Mat> images;
  for (const calib::CameraModel& cam : cameras) {
    const int c = recording.CameraIndex(cam.name);
    if (c < 0)
      throw std::runtime_error(fmt::format("{}/recording.yaml: no camera '{}' (the rig has it)",
                                           recording.dir(), cam.name));
    const capture::RecordingCamera& rc = info.cameras[c];
    if (rc.width != cam.width || rc.height != cam.height)
      throw std::runtime_error(fmt::format(
          "{}/recording.yaml: camera '{}' is {}x{}, but the rig's imagersize is {}x{}",
          recording.dir(), cam.name, rc.width, rc.height, cam.width, cam.height));
    cv::Mat raw = recording.ReadFrame(c, frame_index);
    cv::Mat value;
    raw.convertTo(value, CV_32F);
    if (intensity) {
      const float dark = float(input.dark_level), span = float(input.flat_level - input.dark_level);
      const float floor_t = float(input.min_transmission);
      value.forEach<float>([&](float& p, const int*) {
        const float t = std::max((p - dark) / span, floor_t);
        p = -std::log(std::min(t, 1.0f));
      });
    }
    images.push_back(value);
  }
  return images;
}

std::string MemoryEstimate::Summary() const {
  auto mb = [](double bytes) { return fmt::format("{:.0f} MB", bytes / 1e6); };
  return fmt::format("{} (projector rays {}, solver {}, velocity {}, images {}, 4-D solve {})",
                     mb(total()), mb(projector_rays), mb(solver), mb(velocity), mb(images),
                     mb(temporal));
}

MemoryEstimate EstimateReconMemory(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
                                   const ReconConfig& config, int frames) {
  MemoryEstimate m;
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
  m.projector_rays = 32.0 * pixels * sub * (novel > 0 ? 2.0 : 1.0);  // captured-only + all
  m.images = 4.0 * pixels * 4.0;  // images, residuals, row sums, weights
  const double padded = double(grid.nx + 2) * (grid.ny + 2) * (grid.nz + 2) * 4.0;
  const bool tv = config.sart.method == "psart_tv" || config.temporal.enabled;
  const bool bregman = config.sart.method == "split_bregman_tv";
  // x, x_prev, update, free, one column-sum volume per view; PSART-TV adds p (3), x_bar, x_old
  // and its metric and dual steps (3); split Bregman adds d, e, the gradient (3 each) and 6 CG
  // vectors.
  m.solver = padded * (4.0 + (config.sart.method == "sirt" ? 2.0 : views) + (tv ? 8.0 : 0.0) +
                       (bregman ? 15.0 : 0.0));
  // The volumes kept for warm start / velocity and the output copy.
  m.solver += 3.0 * double(grid.size()) * 4.0;
  // The flow: u, v, u0, g (3 each), p (9), x0, x1, x1w, div: ~25 fields, and the pyramid (1/7).
  if (config.velocity || config.temporal.enabled)
    m.velocity = 25.0 * double(grid.size()) * 4.0 * 8.0 / 7.0;
  // The 4-D solve keeps per frame: the volume, its previous iterate, the hull (1 byte), the
  // flow to the next frame (3 floats) and the images; its x-step adds two warped targets, and
  // per anchor a padded target and dual (4).
  if (config.temporal.enabled && frames > 1) {
    m.temporal = double(frames) * (double(grid.size()) * (4.0 + 4.0 + 1.0 + 12.0) + 4.0 * pixels);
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

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

ReconSummary Reconstruct(const ReconInputs& in, const std::string& out_dir,
                         const ReconProgress& progress) {
  using namespace pipeline;
  const auto t_start = std::chrono::steady_clock::now();
  const ReconConfig& cfg = in.config;
  ReconSummary summary;
  summary.grid = CheckInputs(in);
  const Grid& grid = summary.grid;
  const capture::RecordingReader recording(in.recording_dir);
  const std::vector<int64_t> frames = SelectFrames(in, recording);
  summary.memory_estimate_mb = CheckMemory(in, grid, int(frames.size()));
  CheckFrameFiles(in.rig, recording, frames);
  spdlog::info("recon: {} frame(s), {} camera(s), grid {}x{}x{} at {} mm", frames.size(),
               in.rig.cameras.size(), grid.nx, grid.ny, grid.nz, grid.voxel_size_m * 1e3);
  const RunSwitches on = DecideSwitches(cfg, frames.size());
  const ReconWriter writer(out_dir, cfg.output, on.velocity, in.rig.cameras);
  const FrameClock clock(recording);
  ViewStage views(in, grid);
  auto write_velocity = [&](const VectorVolume& flow, int64_t a, int64_t b, int64_t as,
                            const Volume& density_as) {
    writer.WriteVelocity(as, density_as,
                         ToMetresPerSecond(flow, grid.voxel_size_m, clock.IntervalSeconds(a, b)));
  };

  // Per frame: views, hull, solve. Without the 4-D solve each frame is written as it finishes
  // (and its velocity from the previous frame); with it, every frame is kept for the second
  // pass.
  std::vector<FrameResult> kept;
  Volume previous;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const Volume* init = cfg.warm_start && !previous.data.empty() ? &previous : nullptr;
    FrameResult r = SolveFrame(views, recording, frames[k], cfg, init, progress.on_sweep);
    if (on.temporal) {
      if (cfg.warm_start) previous = r.density;
      summary.frames.push_back(r.report);
      kept.push_back(std::move(r));
    } else {
      const auto t_write = std::chrono::steady_clock::now();
      writer.WriteDensity(frames[k], r.density, r.captured, views.captured());
      r.report.write_seconds = SecondsSince(t_write);
      if (on.velocity && k > 0) {
        // The flow from the previous frame to this one is the previous frame's velocity.
        const auto t_flow = std::chrono::steady_clock::now();
        const VectorVolume flow =
            ComputeVolumeFlow(previous, r.density, cfg.flow, &summary.frames.back().flow);
        write_velocity(flow, frames[k - 1], frames[k], frames[k - 1], previous);
        if (k + 1 == frames.size()) write_velocity(flow, frames[k - 1], frames[k], frames[k], r.density);
        r.report.flow_seconds = SecondsSince(t_flow);
      }
      r.report.seconds += r.report.write_seconds + r.report.flow_seconds;
      summary.frames.push_back(r.report);
      if (cfg.warm_start || on.velocity) previous = std::move(r.density);
    }
    if (progress.on_frame) progress.on_frame(int(k + 1), int(frames.size()));
  }

  // The 4-D solve: a second pass over the frame results, then every frame written.
  if (on.temporal) {
    std::vector<VectorVolume> flows;
    SolveSequence(views.solve(), cfg, &kept, on.velocity ? &flows : nullptr, &summary);
    for (std::size_t k = 0; k < frames.size(); ++k) {
      writer.WriteDensity(frames[k], kept[k].density, kept[k].captured, views.captured());
      if (!on.velocity) continue;
      const std::size_t pair = std::min(k, flows.size() - 1);  // the last frame: the last pair
      write_velocity(flows[pair], frames[pair], frames[pair + 1], frames[k], kept[k].density);
    }
  }

  VolumeSequence sequence;
  sequence.grid = grid;
  sequence.frames = frames;
  sequence.has_velocity = on.velocity;
  writer.WriteSequence(sequence);
  summary.total_seconds = SecondsSince(t_start);
  writer.WriteReport(in, summary);
  return summary;
}

}  // namespace tomofluid::recon
