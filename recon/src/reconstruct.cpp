#include "tomofluid/recon/reconstruct.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include "tomofluid/recon/novel_views.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/visual_hull.hpp"
#include "tomofluid/recon/volume_flow.hpp"
#include "tomofluid/recon/volume_io.hpp"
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

cv::Mat ToColour(const cv::Mat& image, float max_value) {
  cv::Mat scaled;
  image.convertTo(scaled, CV_8U, max_value > 0 ? 255.0 / max_value : 0.0);
  cv::Mat colour;
  cv::applyColorMap(scaled, colour, cv::COLORMAP_INFERNO);
  return colour;
}

cv::Mat SlicesImage(const Volume& volume, float max_value) {
  const Grid& g = volume.grid;
  // Row 0 of each picture is the top (largest y), as a camera would show it.
  cv::Mat xy(g.ny, g.nx, CV_32F), zy(g.ny, g.nz, CV_32F), xz(g.nz, g.nx, CV_32F);
  for (int iy = 0; iy < g.ny; ++iy)
    for (int ix = 0; ix < g.nx; ++ix) xy.at<float>(g.ny - 1 - iy, ix) = volume.at(ix, iy, g.nz / 2);
  for (int iy = 0; iy < g.ny; ++iy)
    for (int iz = 0; iz < g.nz; ++iz) zy.at<float>(g.ny - 1 - iy, iz) = volume.at(g.nx / 2, iy, iz);
  for (int iz = 0; iz < g.nz; ++iz)
    for (int ix = 0; ix < g.nx; ++ix) xz.at<float>(iz, ix) = volume.at(ix, g.ny / 2, iz);
  cv::Mat pad = cv::Mat::zeros(g.ny, g.nx + g.nz + g.nx + 8, CV_32F);
  xy.copyTo(pad(cv::Rect(0, 0, g.nx, g.ny)));
  zy.copyTo(pad(cv::Rect(g.nx + 4, 0, g.nz, g.ny)));
  xz.copyTo(pad(cv::Rect(g.nx + g.nz + 8, 0, g.nx, std::min(g.nz, g.ny))));
  return ToColour(pad, max_value);
}

namespace {

// Measured views on top, reprojections of the reconstruction below, one colour scale.
cv::Mat ViewsImage(const std::vector<cv::Mat>& measured, const std::vector<cv::Mat>& reprojected) {
  double max_value = 0.0;
  for (const cv::Mat& m : measured) {
    double mx;
    cv::minMaxLoc(m, nullptr, &mx);
    max_value = std::max(max_value, mx);
  }
  std::vector<cv::Mat> top, bottom;
  for (std::size_t i = 0; i < measured.size(); ++i) {
    top.push_back(ToColour(measured[i], float(max_value)));
    bottom.push_back(ToColour(reprojected[i], float(max_value)));
  }
  // Views may differ in size: pad every tile to the largest.
  int w = 0, h = 0;
  for (const cv::Mat& m : top) w = std::max(w, m.cols), h = std::max(h, m.rows);
  auto row = [&](std::vector<cv::Mat>& tiles) {
    for (cv::Mat& t : tiles)
      cv::copyMakeBorder(t, t, 0, h - t.rows, 0, w - t.cols + 4, cv::BORDER_CONSTANT, 0);
    cv::Mat out;
    cv::hconcat(tiles, out);
    return out;
  };
  cv::Mat out;
  cv::vconcat(std::vector<cv::Mat>{row(top), row(bottom)}, out);
  return out;
}

// The velocity on the central z slice (x right, y up) as arrows over the density slice:
// one arrow per `step` voxels, length scaled so the fastest arrow spans 2 steps.
cv::Mat VelocityImage(const Volume& density, const VectorVolume& velocity) {
  const Grid& g = density.grid;
  const int scale = std::max(1, (600 + g.ny - 1) / std::max(g.ny, 1));
  const int iz = g.nz / 2;
  cv::Mat slice(g.ny, g.nx, CV_32F);
  for (int iy = 0; iy < g.ny; ++iy)
    for (int ix = 0; ix < g.nx; ++ix) slice.at<float>(g.ny - 1 - iy, ix) = density.at(ix, iy, iz);
  double max_density = 0.0;
  cv::minMaxLoc(slice, nullptr, &max_density);
  cv::Mat grey;
  slice.convertTo(grey, CV_8U, max_density > 0 ? 200.0 / max_density : 0.0);
  cv::Mat out;
  cv::resize(grey, out, cv::Size(), scale, scale, cv::INTER_NEAREST);
  cv::cvtColor(out, out, cv::COLOR_GRAY2BGR);
  const int step = std::max(1, std::max(g.nx, g.ny) / 25);
  double max_speed = 0.0;
  for (int iy = 0; iy < g.ny; iy += step)
    for (int ix = 0; ix < g.nx; ix += step) {
      const std::size_t i = 3 * g.Index(ix, iy, iz);
      max_speed = std::max(max_speed, double(std::hypot(velocity.data[i], velocity.data[i + 1])));
    }
  if (max_speed <= 0.0) return out;
  const double length = 2.0 * step * scale / max_speed;
  for (int iy = step / 2; iy < g.ny; iy += step)
    for (int ix = step / 2; ix < g.nx; ix += step) {
      const std::size_t i = 3 * g.Index(ix, iy, iz);
      const cv::Point2d from((ix + 0.5) * scale, (g.ny - 1 - iy + 0.5) * scale);
      const cv::Point2d to = from + cv::Point2d(length * velocity.data[i], -length * velocity.data[i + 1]);
      cv::arrowedLine(out, from, to, cv::Scalar(0, 160, 255), 1, cv::LINE_AA, 0, 0.3);
    }
  return out;
}

// Small volumes give pictures of a few dozen pixels: enlarge by an integer factor (nearest
// neighbour, so voxels stay visible as blocks) to at least 300 pixels high.
void WritePng(const std::string& path, const cv::Mat& image) {
  cv::Mat out = image;
  const int factor = (300 + image.rows - 1) / std::max(image.rows, 1);
  if (factor > 1) cv::resize(image, out, cv::Size(), factor, factor, cv::INTER_NEAREST);
  if (!cv::imwrite(path, out)) throw std::runtime_error(path + ": write failed");
}

}  // namespace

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
  const bool tv = config.sart.method == SolverMethod::kPsartTv || config.temporal.enabled;
  const bool bregman = config.sart.method == SolverMethod::kSplitBregmanTv;
  // x, x_prev, update, free, one column-sum volume per view; PSART-TV adds p (3), x_bar, x_old
  // and its metric and dual steps (3); split Bregman adds d, e, the gradient (3 each) and 6 CG
  // vectors.
  m.solver = padded * (4.0 + (config.sart.method == SolverMethod::kSirt ? 2.0 : views) +
                       (tv ? 8.0 : 0.0) + (bregman ? 15.0 : 0.0));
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

ReconSummary Reconstruct(const ReconInputs& in, const std::string& out_dir,
                         const ReconProgress& progress) {
  namespace fs = std::filesystem;
  const auto t_start = std::chrono::steady_clock::now();
  const ReconConfig& cfg = in.config;
  if (const std::string e = cfg.Check(); !e.empty()) throw std::invalid_argument(e);
  if (in.rig.cameras.empty()) throw std::runtime_error(in.rig_path + ": cameras: empty list");
  if (!cfg.volume && !in.rig.volume)
    throw std::runtime_error(fmt::format(
        "{}: volume: missing, and the recon config sets none (expected min_m, max_m, voxel_size_m)",
        in.rig_path));
  const Grid grid = Grid::FromBox(cfg.volume ? *cfg.volume : *in.rig.volume);
  if (const std::string e = grid.Check(); !e.empty()) throw std::runtime_error(in.rig_path + ": volume: " + e);

  const capture::RecordingReader recording(in.recording_dir);
  std::vector<int64_t> frames = recording.CompleteFrameIndices();
  ReconSummary summary;
  std::vector<int64_t> selected;
  for (int64_t f : frames)
    if (f >= in.first_frame && (in.max_frames < 0 || int64_t(selected.size()) < in.max_frames))
      selected.push_back(f);
  if (selected.empty())
    throw std::runtime_error(fmt::format("{}: no complete frame group from frame {}",
                                         in.recording_dir, in.first_frame));
  {
    const MemoryEstimate memory = EstimateReconMemory(grid, in.rig.cameras, cfg, int(selected.size()));
    const double budget = cfg.memory_budget_mb > 0.0 ? cfg.memory_budget_mb * 1e6 : AvailableMemoryBytes();
    if (budget > 0.0 && memory.total() > budget)
      throw std::runtime_error(fmt::format(
          "{}: this reconstruction needs an estimated {}, over the {:.0f} MB {} (a coarser "
          "voxel_size_m, a smaller volume or fewer views would fit)",
          in.config_path.empty() ? in.rig_path : in.config_path, memory.Summary(), budget / 1e6,
          cfg.memory_budget_mb > 0.0 ? "memory_budget_mb" : "the system has available"));
    spdlog::info("recon: estimated memory {}", memory.Summary());
    summary.memory_estimate_mb = memory.total() / 1e6;
  }
  // Cheap input checks before any work, so a missing frame is reported in seconds rather than
  // after hours of reconstruction: every camera of the rig is recorded, and every selected
  // frame's file exists. (Decoding errors and NaN pixels are caught when each frame loads.)
  for (const calib::CameraModel& cam : in.rig.cameras) {
    const int c = recording.CameraIndex(cam.name);
    if (c < 0)
      throw std::runtime_error(fmt::format("{}/recording.yaml: no camera '{}' (the rig has it)",
                                           recording.dir(), cam.name));
    for (const capture::FrameRecord& record : recording.frames(c)) {
      if (!std::binary_search(selected.begin(), selected.end(), record.frame_index)) continue;  // sorted
      const std::string path = recording.FramePath(c, record);
      if (!fs::exists(path))
        throw std::runtime_error(fmt::format("{}: missing (listed in the index of camera '{}')", path, cam.name));
    }
  }
  spdlog::info("recon: {} frame(s), {} camera(s), grid {}x{}x{} at {} mm", selected.size(),
               in.rig.cameras.size(), grid.nx, grid.ny, grid.nz, grid.voxel_size_m * 1e3);

  fs::create_directories(out_dir + "/density");
  if (cfg.output.png) fs::create_directories(out_dir + "/png");
  const Projector projector(grid, in.rig.cameras, cfg.projector);
  // Novel views need an orthographic ring: the captured cameras' own, or else (perspective
  // rigs) one of virtual orthographic views resampled from the captured images. Rigs where
  // neither works run without them, and say so.
  bool use_novel = cfg.novel_views.enabled;
  OrthographicRingGeometry ring;
  std::optional<VirtualOrthographicRig> virtual_rig;
  if (use_novel) {
    ring = DetectOrthographicRing(in.rig.cameras);
    if (!ring.valid) {
      try {
        virtual_rig = MakeVirtualOrthographicRig(in.rig.cameras, grid);
        spdlog::info("recon: novel views from virtual orthographic views ({}; captured rays up to "
                     "{:.1f} degrees from them)", ring.why_not, virtual_rig->max_obliquity_deg);
        ring = virtual_rig->ring;
      } catch (const std::invalid_argument& e) {
        spdlog::warn("recon: novel views off: {}; {}", ring.why_not, e.what());
        use_novel = false;
      }
    }
  }
  // The projector over captured + novel views, made with the first frame's novel views (their
  // angles do not change between frames).
  std::optional<Projector> projector_all;

  summary.grid = grid;
  VolumeSequence sequence;
  sequence.grid = grid;
  Volume previous;
  bool use_velocity = cfg.velocity;
  if (use_velocity && selected.size() < 2) {
    spdlog::warn("recon: velocity off: it needs two frames or more, {} selected", selected.size());
    use_velocity = false;
  }
  if (use_velocity && !cfg.output.npy) {
    spdlog::warn("recon: velocity off: it is written as .npy and output.npy is false");
    use_velocity = false;
  }
  if (use_velocity) fs::create_directories(out_dir + "/velocity");
  // Frame times for the velocity's m/s: the first camera's timestamps, else the frame rate.
  std::map<int64_t, int64_t> time_ns;
  for (const capture::FrameRecord& r : recording.frames(0)) time_ns[r.frame_index] = r.timestamp_ns;
  auto frame_interval_s = [&](int64_t a, int64_t b) {
    const double dt = 1e-9 * double(time_ns[b] - time_ns[a]);
    if (dt > 0.0) return dt;
    if (recording.info().frame_rate_hz > 0.0) return double(b - a) / recording.info().frame_rate_hz;
    throw std::runtime_error(fmt::format(
        "{}: frames {} and {} share a timestamp and recording.yaml has no frame_rate_hz: the "
        "velocity needs the time between frames", recording.dir(), a, b));
  };
  // Writes the flow from frame a to frame b (voxels) as frame `as`'s velocity in m/s.
  // With its density: the .vdb (grids density and velocity) and the arrow picture.
  auto write_velocity = [&](const VectorVolume& flow, int64_t a, int64_t b, int64_t as,
                            const Volume& density_as) {
    VectorVolume v = flow;
    const float scale = float(grid.voxel_size_m / frame_interval_s(a, b));
    for (float& c : v.data) c *= scale;
    WriteNpy(VolumeSequence::VelocityPath(out_dir, as), v);
    if (cfg.output.vdb) WriteVdb(VolumeSequence::DensityPath(out_dir, as, "vdb"), density_as, &v);
    if (cfg.output.png)
      WritePng(fmt::format("{}/png/frame_{:06d}_velocity.png", out_dir, as), VelocityImage(density_as, v));
  };
  // The 4-D solve keeps every frame's data and first volume, and writes after the loop.
  bool use_temporal = cfg.temporal.enabled;
  if (use_temporal && selected.size() < 2) {
    spdlog::warn("recon: temporal terms off: they need two frames or more, {} selected", selected.size());
    use_temporal = false;
  }
  std::vector<FrameData> temporal_data;
  std::vector<Volume> temporal_x;
  std::vector<std::vector<cv::Mat>> temporal_images;
  SolverOptions temporal_sart = cfg.sart;
  // Writes a frame's density: .npy, the .vdb unless it waits for the velocity, the pictures.
  auto write_density = [&](int64_t frame, const Volume& density, const std::vector<cv::Mat>& images) {
    if (cfg.output.npy) WriteNpy(VolumeSequence::DensityPath(out_dir, frame), density);
    if (cfg.output.vdb && !use_velocity)
      WriteVdb(VolumeSequence::DensityPath(out_dir, frame, "vdb"), density);
    if (cfg.output.png) {
      WritePng(fmt::format("{}/png/frame_{:06d}_slices.png", out_dir, frame),
               SlicesImage(density, density.Max()));
      std::vector<cv::Mat> reprojected;
      for (int v = 0; v < projector.num_views(); ++v) reprojected.push_back(projector.Forward(density, v));
      WritePng(fmt::format("{}/png/frame_{:06d}_views.png", out_dir, frame), ViewsImage(images, reprojected));
    }
  };
  const Projector* temporal_projector = &projector;
  VectorVolume last_flow;
  for (std::size_t k = 0; k < selected.size(); ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    const int64_t frame = selected[k];
    const std::vector<cv::Mat> images = LoadOpticalDepth(recording, in.rig.cameras, cfg.input, frame);
    FrameReport fr;
    fr.frame_index = frame;
    auto since = [](std::chrono::steady_clock::time_point t) {
      return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
    };
    fr.load_seconds = since(t0);
    std::vector<cv::Mat> silhouettes;
    if (cfg.use_visual_hull || use_novel)
      for (const cv::Mat& im : images) silhouettes.push_back(Silhouette(im, cfg.visual_hull));
    // Views to solve on: the captured ones, then the novel ones with weights omega_j.
    std::vector<calib::CameraModel> hull_cameras = in.rig.cameras;
    std::vector<cv::Mat> solve_images = images, hull_silhouettes = silhouettes;
    SolverOptions sart = cfg.sart;
    const Projector* solve_projector = &projector;
    if (use_novel) {
      const auto t_novel = std::chrono::steady_clock::now();
      NovelViewSet novel;
      if (virtual_rig) {
        std::vector<cv::Mat> virtual_images, virtual_silhouettes;
        for (std::size_t c = 0; c < images.size(); ++c) {
          virtual_images.push_back(ToVirtualView(*virtual_rig, int(c), images[c]));
          virtual_silhouettes.push_back(Silhouette(virtual_images.back(), cfg.visual_hull));
        }
        novel = MakeNovelViews(virtual_rig->cameras, ring, virtual_images, virtual_silhouettes,
                               cfg.novel_views);
      } else {
        novel = MakeNovelViews(in.rig.cameras, ring, images, silhouettes, cfg.novel_views);
      }
      if (!projector_all) {
        std::vector<calib::CameraModel> all = in.rig.cameras;
        all.insert(all.end(), novel.cameras.begin(), novel.cameras.end());
        projector_all.emplace(grid, all, cfg.projector);
        spdlog::info("recon: {} novel view(s) between the captured ones", novel.cameras.size());
      }
      sart.view_weights.assign(images.size(), 1.0);
      sart.view_weights.insert(sart.view_weights.end(), novel.weights.begin(), novel.weights.end());
      solve_images.insert(solve_images.end(), novel.images.begin(), novel.images.end());
      if (cfg.novel_views.carve_hull) {
        hull_cameras.insert(hull_cameras.end(), novel.cameras.begin(), novel.cameras.end());
        hull_silhouettes.insert(hull_silhouettes.end(), novel.silhouettes.begin(),
                                novel.silhouettes.end());
      }
      solve_projector = &*projector_all;
      fr.novel_views = int(novel.cameras.size());
      fr.novel_seconds = since(t_novel);
    }
    const auto t_hull = std::chrono::steady_clock::now();
    std::vector<uint8_t> hull;
    if (cfg.use_visual_hull) {
      hull = VisualHull(grid, hull_cameras, hull_silhouettes);
      std::size_t inside = 0;
      for (uint8_t h : hull) inside += h;
      fr.hull_fraction = double(inside) / double(hull.size());
    }
    fr.hull_seconds = since(t_hull);
    const Volume* init = cfg.warm_start && !previous.data.empty() ? &previous : nullptr;
    Volume density = Solve(*solve_projector, solve_images, sart,
                           cfg.use_visual_hull ? &hull : nullptr, &fr.solve, init,
                           progress.on_sweep);
    sequence.frames.push_back(frame);
    if (use_temporal) {
      if (cfg.warm_start) previous = density;
      temporal_data.push_back({solve_images, std::move(hull)});
      temporal_images.push_back(images);
      temporal_x.push_back(std::move(density));
      temporal_sart = sart;
      temporal_projector = solve_projector;
      fr.seconds = since(t0);
      summary.frames.push_back(fr);
      if (progress.on_frame) progress.on_frame(int(k + 1), int(selected.size()));
      continue;
    }
    const auto t_write = std::chrono::steady_clock::now();
    // With velocity, the .vdb waits for the flow to the next frame (write_velocity).
    write_density(frame, density, images);
    fr.write_seconds = since(t_write);
    if (use_velocity && k > 0) {
      // The flow from the previous frame to this one is the previous frame's velocity.
      const auto t_flow = std::chrono::steady_clock::now();
      last_flow = ComputeVolumeFlow(previous, density, cfg.flow, &summary.frames.back().flow);
      write_velocity(last_flow, selected[k - 1], frame, selected[k - 1], previous);
      if (k + 1 == selected.size()) write_velocity(last_flow, selected[k - 1], frame, frame, density);
      fr.flow_seconds = since(t_flow);
    }
    fr.seconds = since(t0);
    summary.frames.push_back(fr);
    if (cfg.warm_start || use_velocity) previous = std::move(density);
    if (progress.on_frame) progress.on_frame(int(k + 1), int(selected.size()));
  }
  if (use_temporal) {
    const auto t_temporal = std::chrono::steady_clock::now();
    std::vector<VectorVolume> flows;
    SolveTemporal(*temporal_projector, temporal_data, temporal_sart, cfg.temporal, cfg.flow,
                  &temporal_x, use_velocity ? &flows : nullptr, &summary.temporal);
    summary.temporal_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_temporal).count();
    for (std::size_t k = 0; k < selected.size(); ++k) {
      write_density(selected[k], temporal_x[k], temporal_images[k]);
      if (!use_velocity) continue;
      const std::size_t pair = std::min(k, flows.size() - 1);  // the last frame: the last pair
      write_velocity(flows[pair], selected[pair], selected[pair + 1], selected[k], temporal_x[k]);
    }
  }
  sequence.has_velocity = use_velocity;
  if (cfg.output.npy) sequence.Save(out_dir);
  summary.total_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();

  // report.yaml: what ran, on what, how it converged, how long it took.
  YAML::Emitter out;
  out.SetDoublePrecision(8);
  out << YAML::BeginMap;
  out << YAML::Key << "inputs" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "rig" << YAML::Value << in.rig_path;
  out << YAML::Key << "recording" << YAML::Value << in.recording_dir;
  out << YAML::Key << "config" << YAML::Value << (in.config_path.empty() ? "<defaults>" : in.config_path);
  out << YAML::EndMap;
  out << YAML::Key << "config" << YAML::Value << cfg.ToYaml();
  out << YAML::Key << "grid" << YAML::Value << YAML::Flow << YAML::BeginMap << YAML::Key << "nx"
      << YAML::Value << grid.nx << YAML::Key << "ny" << YAML::Value << grid.ny << YAML::Key << "nz"
      << YAML::Value << grid.nz << YAML::Key << "voxel_size_m" << YAML::Value << grid.voxel_size_m
      << YAML::EndMap;
  out << YAML::Key << "total_seconds" << YAML::Value << summary.total_seconds;
  out << YAML::Key << "seconds_per_frame" << YAML::Value << summary.total_seconds / summary.frames.size();
  out << YAML::Key << "memory_estimate_mb" << YAML::Value << summary.memory_estimate_mb;
  out << YAML::Key << "peak_resident_mb" << YAML::Value << PeakResidentBytes() / 1e6;
  if (!summary.temporal.outer.empty() || !summary.temporal.stop_reason.empty()) {
    out << YAML::Key << "temporal" << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "method" << YAML::Value << TemporalMethodName(cfg.temporal.method);
    out << YAML::Key << "seconds" << YAML::Value << summary.temporal_seconds;
    out << YAML::Key << "stop_reason" << YAML::Value << summary.temporal.stop_reason;
    out << YAML::Key << "outer_iterations" << YAML::Value << YAML::BeginSeq;
    for (const OuterIterationReport& it : summary.temporal.outer) {
      out << YAML::Flow << YAML::BeginMap;
      out << YAML::Key << "data_residual" << YAML::Value << it.data_residual;
      out << YAML::Key << "total_variation" << YAML::Value << it.total_variation;
      out << YAML::Key << "consistency" << YAML::Value << it.consistency;
      out << YAML::Key << "temporal_l2" << YAML::Value << it.temporal_l2;
      out << YAML::Key << "flow_data" << YAML::Value << it.flow_data;
      out << YAML::Key << "flow_tv" << YAML::Value << it.flow_tv;
      out << YAML::Key << "flow_divergence" << YAML::Value << it.flow_divergence;
      if (cfg.temporal.method == TemporalMethod::kTomofluid) {
        out << YAML::Key << "energy_data" << YAML::Value << it.x_energy.data;
        out << YAML::Key << "energy_tv" << YAML::Value << it.x_energy.tv;
        out << YAML::Key << "energy_anchors" << YAML::Value << it.x_energy.anchors;
        out << YAML::Key << "energy" << YAML::Value << it.x_energy.Total();
      }
      out << YAML::Key << "relative_change" << YAML::Value << it.relative_change;
      out << YAML::Key << "seconds_flow" << YAML::Value << it.seconds_flow;
      out << YAML::Key << "seconds_x" << YAML::Value << it.seconds_x;
      out << YAML::EndMap;
    }
    out << YAML::EndSeq << YAML::EndMap;
  }
  out << YAML::Key << "frames" << YAML::Value << YAML::BeginSeq;
  for (const FrameReport& fr : summary.frames) {
    out << YAML::BeginMap;
    out << YAML::Key << "frame" << YAML::Value << fr.frame_index;
    out << YAML::Key << "seconds" << YAML::Value << fr.seconds;
    out << YAML::Key << "seconds_load" << YAML::Value << fr.load_seconds;
    out << YAML::Key << "seconds_hull" << YAML::Value << fr.hull_seconds;
    if (fr.flow_seconds > 0.0) out << YAML::Key << "seconds_velocity" << YAML::Value << fr.flow_seconds;
    if (fr.novel_views > 0) {
      out << YAML::Key << "novel_views" << YAML::Value << fr.novel_views;
      out << YAML::Key << "seconds_novel_views" << YAML::Value << fr.novel_seconds;
    }
    out << YAML::Key << "seconds_solve" << YAML::Value << fr.solve.seconds;
    out << YAML::Key << "seconds_write" << YAML::Value << fr.write_seconds;
    out << YAML::Key << "iterations" << YAML::Value << fr.solve.iterations;
    out << YAML::Key << "stop_reason" << YAML::Value << fr.solve.stop_reason;
    out << YAML::Key << "plane_by_plane" << YAML::Value << fr.solve.plane_by_plane;
    out << YAML::Key << "hull_fraction" << YAML::Value << fr.hull_fraction;
    out << YAML::Key << "residual" << YAML::Value << YAML::Flow << fr.solve.residual;
    out << YAML::Key << "relative_change" << YAML::Value << YAML::Flow << fr.solve.relative_change;
    if (!fr.flow.data_term.empty()) {
      out << YAML::Key << "velocity_energy" << YAML::Value << YAML::BeginMap;
      out << YAML::Key << "data" << YAML::Value << YAML::Flow << fr.flow.data_term;
      out << YAML::Key << "tv" << YAML::Value << YAML::Flow << fr.flow.tv_term;
      out << YAML::Key << "divergence" << YAML::Value << YAML::Flow << fr.flow.divergence_term;
      out << YAML::EndMap;
    }
    if (!fr.solve.total_variation.empty())
      out << YAML::Key << "total_variation" << YAML::Value << YAML::Flow << fr.solve.total_variation;
    out << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
  std::ofstream report(out_dir + "/report.yaml");
  report << out.c_str() << "\n";
  if (!report) throw std::runtime_error(out_dir + "/report.yaml: write failed");
  return summary;
}

}  // namespace tomofluid::recon
