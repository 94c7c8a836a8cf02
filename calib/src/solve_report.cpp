#include "tomofluid/calib/solve_report.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>

#include "calib_internal.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/calib/solve_plots.hpp"

namespace tomofluid::calib {

void WriteCalibReport(const RigSolveResult& result, const std::vector<std::string>& notes,
                      const std::string& path, const std::vector<std::string>& plots) {
  using internal::FormatDouble;
  // YAML's NaN is .nan ("nan" would read back as a string).
  auto Fixed = [](double value, int digits) {
    return std::isfinite(value) ? fmt::format("{:.{}f}", value, digits) : std::string(".nan");
  };
  auto quote = [](const std::string& text) {
    std::string out = "\"";
    for (const char ch : text) {
      if (ch == '"' || ch == '\\') out += '\\';
      out += ch;
    }
    return out + "\"";
  };
  std::string out =
      "# TomoFluid calibration report (docs/calibration.md). Pixels in mrcal's convention;\n"
      "# rms_px is per residual coordinate: sqrt(sum(dx^2 + dy^2) / (2 corners)).\n";
  out += fmt::format("converged: {}\n", result.converged ? "true" : "false");
  out += fmt::format("outlier_rounds: {}\n", result.outlier_rounds);
  out += fmt::format("final_cost: {}\n", FormatDouble(result.final_cost));
  out += fmt::format("ceres: {}\n", quote(result.ceres_summary));
  int board_poses = 0;
  for (const auto& rt : result.rt_world_from_board) board_poses += std::isfinite(rt[0]) ? 1 : 0;
  out += fmt::format("board_poses: {}\n", board_poses);
  const TagSpacingFit& fit = result.tag_spacing_fit;
  out += "tag_spacing_fit:   # tagSpacing from the images alone (docs/calibration.md)\n";
  out += fmt::format("  tag_spacing: {}\n  standard_error: {}\n  tag_pairs: {}\n  images: {}\n",
                     Fixed(fit.tag_spacing, 4), Fixed(fit.StandardError(), 4), fit.tag_pairs,
                     fit.images);
  out += "warnings:   # what the data says is wrong (docs/calibration.md)\n";
  for (const std::string& warning : result.warnings) out += "  - " + quote(warning) + "\n";
  out += "cameras:\n";
  for (size_t c = 0; c < result.rig.cameras.size(); ++c) {
    const CameraModel& camera = result.rig.cameras[c];
    const CameraSolveStats& s = result.stats[c];
    out += fmt::format("  - name: {}\n", quote(camera.name));
    out += fmt::format("    model: {}\n", camera.lensmodel);
    if (c < result.model_reasons.size()) {
      out += fmt::format("    model_reason: {}\n", quote(result.model_reasons[c]));
    }
    out += fmt::format("    imagersize: [{}, {}]\n", camera.width, camera.height);
    out += fmt::format("    views: {}\n", s.views);
    out += fmt::format("    corners: {}\n", s.corners);
    out += fmt::format("    corners_dropped: {}\n", s.dropped);
    out += fmt::format("    rms_px: {:.5f}\n", s.rms_px);
    out += fmt::format("    robust_sigma_px: {:.5f}\n", s.robust_sigma_px);
    if (std::isfinite(s.loss_scale_px)) {
      out += fmt::format("    loss_scale_px: {:.5f}   # the robust loss's scale, --loss-scale-sigmas\n",
                         s.loss_scale_px);
    }
    const ProjectionUncertainty& pu = s.uncertainty;
    out += "    projection_uncertainty:   # 1 sigma px, 9 x 9 pixels, points range_m along rays\n";
    out += fmt::format("      range_m: {}\n", Fixed(pu.range_m, 4));
    out += fmt::format("      centre_px: {}   # intrinsics only: a point in the camera frame\n",
                       Fixed(pu.centre_px, 5));
    out += fmt::format("      mean_px: {}\n      worst_px: {}\n", Fixed(pu.mean_px, 5),
                       Fixed(pu.worst_px, 5));
    out += fmt::format("      world_centre_px: {}   # intrinsics and pose: a point in the world\n",
                       Fixed(pu.world_centre_px, 5));
    out += fmt::format("      world_mean_px: {}\n      world_worst_px: {}\n",
                       Fixed(pu.world_mean_px, 5), Fixed(pu.world_worst_px, 5));
    const PoseUncertainty& po = s.pose_uncertainty;
    out += fmt::format(
        "    pose_uncertainty:   # 1 sigma (RMS length) relative to the reference camera\n"
        "      rotation_deg: {}\n      translation_mm: {}\n      centre_mm: {}\n",
        Fixed(po.rotation_deg, 6), Fixed(po.translation_mm, 5), Fixed(po.centre_mm, 5));
    const RayUncertainty& ray = s.ray_uncertainty;
    out += "    ray_uncertainty:   # 1 sigma ray displacement across the ray, points of box\n";
    out += fmt::format("      box: {}\n", ray.box.empty() ? "null" : ray.box);
    out += fmt::format("      min_m: [{}, {}, {}]\n      max_m: [{}, {}, {}]\n",
                       Fixed(ray.min_m.x(), 5), Fixed(ray.min_m.y(), 5), Fixed(ray.min_m.z(), 5),
                       Fixed(ray.max_m.x(), 5), Fixed(ray.max_m.y(), 5), Fixed(ray.max_m.z(), 5));
    out += fmt::format("      points: {}\n      mean_mm: {}\n      worst_mm: {}\n", ray.points,
                       Fixed(ray.mean_mm, 5), Fixed(ray.worst_mm, 5));
    out += fmt::format("      voxel_size_m: {}\n      mean_voxels: {}\n      worst_voxels: {}\n",
                       Fixed(ray.voxel_size_m, 6), Fixed(ray.mean_voxels, 4),
                       Fixed(ray.worst_voxels, 4));
    out += "    worst_residuals:   # image, tag, corner, dx, dy, |r| (px)\n";
    for (const CornerResidual& r : s.worst) {
      out += fmt::format("      - {{image: {}, tag: {}, corner: {}, dx_px: {:.4f}, dy_px: {:.4f}, "
                         "norm_px: {:.4f}}}\n",
                         quote(r.image), r.tag_id, r.corner, r.dx_px, r.dy_px, r.norm_px());
    }
  }
  auto corner_list = [&](const char* heading, const std::vector<DroppedCorner>& list) {
    out += fmt::format(heading, list.size());
    for (const DroppedCorner& d : list) {
      out += fmt::format("  - {{camera: {}, image: {}, tag: {}, corner: {}, residual_px: {:.4f}, "
                         "round: {}}}\n",
                         quote(result.rig.cameras[d.camera].name), quote(d.image), d.tag_id,
                         d.corner, d.residual_px, d.round);
    }
  };
  corner_list("dropped:   # {} corners, by the outlier rounds\n", result.dropped);
  if (!result.systematic.empty()) {
    corner_list("kept_systematic:   # {} corners beyond the outlier limit that agree with the "
                "corners around them (the model's misfit, kept)\n",
                result.systematic);
  }
  if (!plots.empty()) {
    out += "plots:   # PNG files beside this report (docs/calibration.md)\n";
    for (const std::string& plot : plots) out += "  - " + quote(plot) + "\n";
  }
  if (!notes.empty()) {
    out += "notes:\n";
    for (const std::string& note : notes) out += "  - " + quote(note) + "\n";
  }
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  file << out;
  file.close();
  if (!file) throw std::runtime_error(fmt::format("{}: cannot write", path));
}

std::vector<std::string> SaveRigSolve(const RigSolveResult& result,
                                      const std::vector<std::string>& notes,
                                      const std::string& out_dir, bool plots) {
  std::error_code error;
  std::filesystem::create_directories(out_dir, error);
  if (error) throw std::runtime_error(fmt::format("{}: cannot create ({})", out_dir, error.message()));
  const std::filesystem::path dir(out_dir);
  std::vector<std::string> written;
  written.push_back((dir / "rig.yaml").string());
  SaveRig(result.rig, written.back());
  for (const CameraModel& camera : result.rig.cameras) {
    if (camera.IsOrthographic()) continue;
    written.push_back((dir / (camera.name + ".cameramodel")).string());
    SaveCameraModel(camera, written.back());
  }
  std::vector<std::string> plot_names;
  if (plots) {
    for (const std::string& plot : WriteSolvePlots(result, out_dir)) {
      written.push_back(plot);
      plot_names.push_back(std::filesystem::path(plot).filename().string());
    }
  }
  written.push_back((dir / "calib-report.yaml").string());
  WriteCalibReport(result, notes, written.back(), plot_names);
  return written;
}

}  // namespace tomofluid::calib
