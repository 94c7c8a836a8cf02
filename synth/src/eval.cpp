#include "tomofluid/synth/eval.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "tomofluid/recon/metrics.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"
#include "tomofluid/recon/volume_sequence.hpp"

namespace tomofluid::synth {

using namespace tomofluid::recon;

std::string EvalOptions::Check() const {
  if (num_angles < 1 || num_angles > 3600)
    return fmt::format("EvalOptions::num_angles = {}, expected in [1, 3600]", num_angles);
  const double spacing = 180.0 / num_angles;
  for (double a : table_angles_deg) {
    const double k = a / spacing;
    if (!(a >= 0.0 && a < 180.0) || std::abs(k - std::round(k)) > 1e-9)
      return fmt::format("EvalOptions::table_angles_deg: {} is not one of the {} evaluation "
                         "angles (multiples of {} in [0, 180))", a, num_angles, spacing);
  }
  return render.Check();
}

namespace {

void Accumulate(MetricPair* sum, const MetricPair& v) {
  sum->psnr += v.psnr;
  sum->ssim += v.ssim;
}
MetricPair Scaled(const MetricPair& m, double s) { return {m.psnr * s, m.ssim * s}; }

}  // namespace

EvalResult Evaluate(const std::string& truth_dir, const std::string& recon_dir,
                    const EvalOptions& options, const std::string& name,
                    const std::function<void(int, int)>& progress) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  const VolumeSequence truth = VolumeSequence::Load(truth_dir);
  const VolumeSequence recon = VolumeSequence::Load(recon_dir);
  // Another grid over the same box (e.g. a coarser voxel size) is resampled onto the truth's;
  // a box that differs by more than one of its voxels is refused.
  const bool other_grid = !(truth.grid == recon.grid);
  const double box_tolerance_m = std::max(recon.grid.voxel_size_m, truth.grid.voxel_size_m);
  if (other_grid &&
      ((recon.grid.origin_m - truth.grid.origin_m).cwiseAbs().maxCoeff() > box_tolerance_m ||
       (recon.grid.MaxCorner() - truth.grid.MaxCorner()).cwiseAbs().maxCoeff() > box_tolerance_m))
    throw std::runtime_error(fmt::format(
        "{}/volumes.yaml: grid {}x{}x{} at {} m covers another box than the truth's {}x{}x{} at "
        "{} m ({}/volumes.yaml)", recon_dir, recon.grid.nx, recon.grid.ny, recon.grid.nz,
        recon.grid.voxel_size_m, truth.grid.nx, truth.grid.ny, truth.grid.nz,
        truth.grid.voxel_size_m, truth_dir));
  std::vector<int64_t> frames;
  for (int64_t f : recon.frames)
    if (std::find(truth.frames.begin(), truth.frames.end(), f) != truth.frames.end()) frames.push_back(f);
  if (frames.empty())
    throw std::runtime_error(fmt::format("{}: no frame in common with {}", recon_dir, truth_dir));

  EvalResult result;
  result.options = options;
  result.resampled = other_grid;
  for (int i = 0; i < options.num_angles; ++i) result.angles_deg.push_back(180.0 * i / options.num_angles);
  const Grid& grid = truth.grid;
  const Projector renderer(grid, OrthographicRing(grid, result.angles_deg, 1.0, true), options.render);
  const int n_views = renderer.num_views();
  std::vector<int> table_view;
  for (double a : options.table_angles_deg)
    table_view.push_back(int(std::lround(a * options.num_angles / 180.0)));

  // Data ranges: the truth's maxima over the whole sequence (all frames of the truth folder
  // that are evaluated), for projections and for volumes.
  double range_vol = 0.0, range_proj = 0.0;
  const int total_steps = 2 * int(frames.size());
  int step = 0;
  double bytes_per_frame = 0.0;
  for (int v = 0; v < n_views; ++v) bytes_per_frame += 4.0 * renderer.width(v) * renderer.height(v);
  // The first frames' truth projections that fit the budget are kept from this pass; the
  // others are rendered again in the next (the same images: the renderer is deterministic), so
  // that memory stays bounded whatever the length.
  const std::size_t cached = std::min<std::size_t>(
      frames.size(), std::size_t(std::max(0.0, options.cache_budget_bytes) / bytes_per_frame));
  std::vector<std::vector<cv::Mat>> truth_images(cached);
  auto render_all = [&](const Volume& vol) {
    std::vector<float> padded;
    renderer.Pad(vol, &padded);
    std::vector<cv::Mat> images(n_views);
    for (int v = 0; v < n_views; ++v) {
      images[v].create(renderer.height(v), renderer.width(v), CV_32F);
      renderer.ForwardPadded(padded, v, images[v].ptr<float>());
    }
    return images;
  };
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const Volume t = truth.ReadDensity(truth_dir, frames[k]);
    range_vol = std::max(range_vol, double(t.Max()));
    std::vector<cv::Mat> images = render_all(t);
    for (const cv::Mat& im : images) {
      double mx;
      cv::minMaxLoc(im, nullptr, &mx);
      range_proj = std::max(range_proj, mx);
    }
    if (k < cached) truth_images[k] = std::move(images);
    if (progress) progress(++step, total_steps);
  }
  if (!(range_vol > 0.0))
    throw std::runtime_error(truth_dir + ": the truth is zero everywhere (no data range)");

  const bool velocity = truth.has_velocity && recon.has_velocity;
  EvalRow& avg = result.row;
  avg.name = name;
  avg.table.assign(table_view.size(), {});
  result.psnr_per_angle.assign(n_views, 0.0);
  double epe_sum = 0.0;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const int64_t f = frames[k];
    const Volume t = truth.ReadDensity(truth_dir, f);
    const Volume r = ResampleOnto(recon.ReadDensity(recon_dir, f), truth.grid);
    EvalRow row;
    row.name = std::to_string(f);
    row.frames = 1;
    row.avg_vol = {PsnrVolume(r, t, range_vol), SsimVolume(r, t, range_vol)};
    row.vol_psnr_support = PsnrVolumeInSupport(r, t, range_vol);
    const std::vector<cv::Mat> ti = k < cached ? std::move(truth_images[k]) : render_all(t);
    const std::vector<cv::Mat> ri = render_all(r);
    std::vector<MetricPair> per_view(n_views);
#pragma omp parallel for schedule(dynamic)
    for (int v = 0; v < n_views; ++v)
      per_view[v] = {PsnrImage(ri[v], ti[v], range_proj), SsimImage(ri[v], ti[v], range_proj)};
    for (int v = 0; v < n_views; ++v) {
      Accumulate(&row.avg_proj, per_view[v]);
      result.psnr_per_angle[v] += per_view[v].psnr;
    }
    row.avg_proj = Scaled(row.avg_proj, 1.0 / n_views);
    for (std::size_t k = 0; k < table_view.size(); ++k) row.table.push_back(per_view[table_view[k]]);
    if (velocity) {
      row.velocity_epe_m_per_s =
          EndpointError(ResampleOnto(recon.ReadVelocity(recon_dir, f), truth.grid),
                        truth.ReadVelocity(truth_dir, f));
      epe_sum += row.velocity_epe_m_per_s;
    }
    for (std::size_t k = 0; k < table_view.size(); ++k) Accumulate(&avg.table[k], row.table[k]);
    Accumulate(&avg.avg_proj, row.avg_proj);
    Accumulate(&avg.avg_vol, row.avg_vol);
    avg.vol_psnr_support += row.vol_psnr_support;
    result.per_frame.push_back(row);
    if (progress) progress(++step, total_steps);
  }
  const double inv = 1.0 / double(frames.size());
  for (MetricPair& m : avg.table) m = Scaled(m, inv);
  avg.avg_proj = Scaled(avg.avg_proj, inv);
  avg.avg_vol = Scaled(avg.avg_vol, inv);
  avg.vol_psnr_support *= inv;
  for (double& p : result.psnr_per_angle) p *= inv;
  if (velocity) avg.velocity_epe_m_per_s = epe_sum * inv;
  avg.frames = int(frames.size());
  return result;
}

namespace {

void EmitRow(YAML::Emitter& out, const EvalRow& row, const std::vector<double>& angles) {
  out << YAML::BeginMap;
  out << YAML::Key << "name" << YAML::Value << row.name;
  out << YAML::Key << "frames" << YAML::Value << row.frames;
  out << YAML::Key << "projections" << YAML::Value << YAML::BeginSeq;
  for (std::size_t k = 0; k < row.table.size(); ++k)
    out << YAML::Flow << YAML::BeginMap << YAML::Key << "angle_deg" << YAML::Value << angles[k]
        << YAML::Key << "psnr_db" << YAML::Value << row.table[k].psnr << YAML::Key << "ssim"
        << YAML::Value << row.table[k].ssim << YAML::EndMap;
  out << YAML::EndSeq;
  out << YAML::Key << "avg_proj" << YAML::Value << YAML::Flow << YAML::BeginMap << YAML::Key
      << "psnr_db" << YAML::Value << row.avg_proj.psnr << YAML::Key << "ssim" << YAML::Value
      << row.avg_proj.ssim << YAML::EndMap;
  out << YAML::Key << "avg_vol" << YAML::Value << YAML::Flow << YAML::BeginMap << YAML::Key
      << "psnr_db" << YAML::Value << row.avg_vol.psnr << YAML::Key << "ssim" << YAML::Value
      << row.avg_vol.ssim << YAML::EndMap;
  out << YAML::Key << "vol_psnr_support_db" << YAML::Value << row.vol_psnr_support;
  if (std::isfinite(row.velocity_epe_m_per_s))
    out << YAML::Key << "velocity_epe_m_per_s" << YAML::Value << row.velocity_epe_m_per_s;
  out << YAML::EndMap;
}

}  // namespace

void WriteEval(const EvalResult& result, const std::string& out_dir) {
  std::filesystem::create_directories(out_dir);
  YAML::Emitter out;
  out.SetDoublePrecision(6);
  out << YAML::BeginMap;
  out << YAML::Key << "num_angles" << YAML::Value << result.options.num_angles;
  out << YAML::Key << "resampled_onto_truth_grid" << YAML::Value << result.resampled;
  out << YAML::Key << "average" << YAML::Value;
  EmitRow(out, result.row, result.options.table_angles_deg);
  out << YAML::Key << "psnr_per_angle_db" << YAML::Value << YAML::Flow << result.psnr_per_angle;
  out << YAML::Key << "per_frame" << YAML::Value << YAML::BeginSeq;
  for (const EvalRow& r : result.per_frame) EmitRow(out, r, result.options.table_angles_deg);
  out << YAML::EndSeq << YAML::EndMap;
  {
    std::ofstream f(out_dir + "/eval.yaml");
    f << out.c_str() << "\n";
    if (!f) throw std::runtime_error(out_dir + "/eval.yaml: write failed");
  }
  std::ofstream csv(out_dir + "/eval.csv");
  csv << "frame";
  for (double a : result.options.table_angles_deg) csv << fmt::format(",psnr_{0:g},ssim_{0:g}", a);
  csv << ",avg_proj_psnr,avg_proj_ssim,avg_vol_psnr,avg_vol_ssim,vol_psnr_support,velocity_epe\n";
  auto line = [&](const EvalRow& r) {
    csv << r.name;
    for (const MetricPair& m : r.table) csv << fmt::format(",{:.4f},{:.5f}", m.psnr, m.ssim);
    csv << fmt::format(",{:.4f},{:.5f},{:.4f},{:.5f},{:.4f},{}\n", r.avg_proj.psnr, r.avg_proj.ssim,
                       r.avg_vol.psnr, r.avg_vol.ssim, r.vol_psnr_support,
                       std::isfinite(r.velocity_epe_m_per_s) ? fmt::format("{:.6g}", r.velocity_epe_m_per_s) : "");
  };
  for (const EvalRow& r : result.per_frame) line(r);
  EvalRow avg = result.row;
  avg.name = "average";
  line(avg);
  if (!csv) throw std::runtime_error(out_dir + "/eval.csv: write failed");
}

std::string FormatTable(const std::vector<EvalRow>& rows, const std::vector<double>& angles) {
  std::string s = fmt::format("{:<12}", "Method");
  for (double a : angles) s += fmt::format(" {:>12}", fmt::format("{:02.0f}°", a));
  s += fmt::format(" {:>12} {:>12} {:>10} {:>12}\n", "Avg. Proj.", "Avg. Vol.", "Vol.supp", "EPE m/s");
  for (const EvalRow& r : rows) {
    s += fmt::format("{:<12}", r.name);
    for (const MetricPair& m : r.table) s += fmt::format(" {:>12}", fmt::format("{:.2f}/{:.3f}", m.psnr, m.ssim));
    s += fmt::format(" {:>12} {:>12} {:>10.2f} {:>12}\n",
                     fmt::format("{:.2f}/{:.3f}", r.avg_proj.psnr, r.avg_proj.ssim),
                     fmt::format("{:.2f}/{:.3f}", r.avg_vol.psnr, r.avg_vol.ssim), r.vol_psnr_support,
                     std::isfinite(r.velocity_epe_m_per_s) ? fmt::format("{:.4g}", r.velocity_epe_m_per_s) : "-");
  }
  return s;
}

}  // namespace tomofluid::synth
