#include "tomofluid/synth/eval_pictures.hpp"

#include <algorithm>
#include <array>
#include <filesystem>

#include <fmt/format.h>

#include "tomofluid/recon/volume_sequence.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

namespace tomofluid::synth {

using namespace tomofluid::recon;

namespace {

double MaxOf(const cv::Mat& a, const cv::Mat& b) {
  double ma = 0.0, mb = 0.0;
  cv::minMaxLoc(a, nullptr, &ma);
  cv::minMaxLoc(b, nullptr, &mb);
  return std::max(ma, mb);
}

// The largest |value| over several difference images.
ColourScale DifferenceScaleOf(const std::vector<Panel>& panels, const std::string& quantity) {
  ColourScale scale{ColourMap::kDiverging, 0.0, 0.0, quantity};
  for (const Panel& p : panels) scale.max = std::max(scale.max, DifferenceScale(p.values, quantity).max);
  scale.min = -scale.max;
  return scale;
}

}  // namespace

Figure CompareImage(const Volume& truth, const Volume& recon, const Projector& renderer,
                    double angle_deg, int64_t frame) {
  // Both cut through the truth's centre of density, so the same voxels are compared.
  const std::array<int, 3> at = CentreOfDensity(truth);
  const std::vector<Panel> t = SlicePanels(truth, at), r = SlicePanels(recon, at);
  std::vector<Panel> d = t;
  double density_max = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    // A new matrix: d[i] shares t[i]'s pixels until then, and assigning an expression to a
    // Mat of the same size would write into them.
    d[i].values = cv::Mat(r[i].values - t[i].values);
    density_max = std::max(density_max, MaxOf(t[i].values, r[i].values));
  }
  const std::string view = fmt::format("projection at {:.1f} deg", angle_deg);
  const cv::Mat tp = renderer.Forward(truth, 0), rp = renderer.Forward(recon, 0);
  const cv::Mat dp = rp - tp;
  auto projection = [&](const cv::Mat& values) {
    return Panel{values, view, "", "", 0, 0, 0, 0, {}};
  };
  const ColourScale density{ColourMap::kInferno, 0.0, density_max, kDensityQuantity};
  const ColourScale depth{ColourMap::kInferno, 0.0, MaxOf(tp, rp), kViewQuantity};
  return ComposeFigure(
      fmt::format("frame {}: truth, reconstruction and their difference (slices through the truth's centre of density; {})", frame, view),
      {{"truth", {{t, density}, {{projection(tp)}, depth}}},
       {"reconstruction", {{r, density}, {{projection(rp)}, depth}}},
       {"reconstruction - truth",
        {{d, DifferenceScaleOf(d, kDensityQuantity)},
         {{projection(dp)}, DifferenceScale(dp, kViewQuantity)}}}});
}

double CompareAngleDeg(const EvalResult& result) {
  if (result.psnr_per_angle.empty() || result.angles_deg.empty()) return 0.0;
  const auto worst = std::min_element(result.psnr_per_angle.begin(), result.psnr_per_angle.end());
  return result.angles_deg[std::size_t(worst - result.psnr_per_angle.begin())];
}

cv::Mat PsnrImage(const EvalResult& result) {
  std::vector<double> frames, proj, vol, support;
  for (const EvalRow& row : result.per_frame) {
    frames.push_back(std::stod(row.name));
    proj.push_back(row.avg_proj.psnr);
    vol.push_back(row.avg_vol.psnr);
    support.push_back(row.vol_psnr_support);
  }
  return PlotLines(
      {fmt::format("{}: PSNR per frame against the truth", result.row.name), "frame", "PSNR (dB)",
       false, true},
      {{fmt::format("projections (mean over {} angles)", result.options.num_angles), frames, proj,
        SeriesColour(0, 3)},
       {"volume", frames, vol, SeriesColour(1, 3)},
       {"volume inside the truth's support", frames, support, SeriesColour(2, 3)}},
      1000, 480);
}

std::vector<std::string> WriteEvalPictures(const EvalResult& result, const std::string& truth_dir,
                                           const std::string& recon_dir, const std::string& out_dir) {
  const VolumeSequence truth = VolumeSequence::Load(truth_dir);
  const VolumeSequence recon = VolumeSequence::Load(recon_dir);
  const double angle_deg = CompareAngleDeg(result);
  const Projector renderer(truth.grid, OrthographicRing(truth.grid, {angle_deg}, 1.0, true),
                           result.options.render);
  std::filesystem::create_directories(out_dir + "/eval-png");
  std::vector<std::string> paths;
  for (const EvalRow& row : result.per_frame) {
    const int64_t f = std::stoll(row.name);
    const Volume t = truth.ReadDensity(truth_dir, f);
    const Volume r = ResampleOnto(recon.ReadDensity(recon_dir, f), truth.grid);
    paths.push_back(fmt::format("{}/eval-png/frame_{:06d}_compare.png", out_dir, f));
    WritePng(paths.back(), CompareImage(t, r, renderer, angle_deg, f).image);
  }
  paths.push_back(out_dir + "/eval-psnr.png");
  WritePng(paths.back(), PsnrImage(result));
  return paths;
}

}  // namespace tomofluid::synth
