// tomofluid calib: camera calibration from board images. Today: `calib detect`, the corner
// detection stage, cached in mrcal's corners.vnl, and a pinhole seed per camera (the rig
// solve's first stage). One camera's images per call.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <glob.h>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "progress.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/detect.hpp"
#include "tomofluid/calib/init.hpp"

namespace tomofluid::cli {
namespace {

// Shell-style glob (the quotes in --images 'cam0/*.png' keep the shell from expanding it, so
// that one flag can take thousands of files); sorted.
std::vector<std::string> ExpandGlob(const std::string& pattern) {
  glob_t matches{};
  const int rc = ::glob(pattern.c_str(), 0, nullptr, &matches);
  std::vector<std::string> paths;
  if (rc == 0) {
    for (size_t i = 0; i < matches.gl_pathc; ++i) paths.emplace_back(matches.gl_pathv[i]);
  }
  globfree(&matches);
  if (paths.empty()) throw std::runtime_error(fmt::format("--images '{}': no file matches", pattern));
  std::sort(paths.begin(), paths.end());
  return paths;
}

}  // namespace

void RegisterCalib(CLI::App& app) {
  auto* calib_cmd = app.add_subcommand("calib", "Camera calibration from AprilTag board images");
  calib_cmd->require_subcommand(1);
  auto* cmd = calib_cmd->add_subcommand(
      "detect",
      "Detect board corners in images; write corners.vnl (mrcal's form) and a summary with a "
      "pinhole seed of the camera");
  struct Args {
    std::string board, images, out = "calib";
    calib::DetectOptions options;
    bool no_refine = false;
  };
  auto args = std::make_shared<Args>();
  cmd->add_option("--board", args->board, "board file (configs/boards/*.yaml)")->required();
  cmd->add_option("--images", args->images, "image glob, quoted (e.g. 'cam0/*.png')")->required();
  cmd->add_option("-o,--out", args->out,
                  "output folder: corners.vnl (reused on re-runs) and detect-summary.yaml")
      ->capture_default_str();
  cmd->add_option("--decimate", args->options.quad_decimate,
                  "libapriltag quad_decimate (1: most accurate)")->capture_default_str();
  cmd->add_option("--edge-margin", args->options.edge_margin_px,
                  "drop tags with a corner closer than this to the image border, px")
      ->capture_default_str();
  cmd->add_option("--threads", args->options.threads, "detector threads")->capture_default_str();
  cmd->add_flag("--no-refine", args->no_refine,
                "keep the detector's corners (skip the sub-pixel side refinement)");
  cmd->callback([args] {
    const calib::Board board = calib::LoadBoard(args->board);
    args->options.refine_corners = !args->no_refine;
    const std::string check = args->options.Check();
    if (!check.empty()) throw std::runtime_error(check);
    const std::vector<std::string> images = ExpandGlob(args->images);
    std::filesystem::create_directories(args->out);
    const std::string vnl = args->out + "/corners.vnl";
    ProgressLine progress("detect", "images");
    calib::DetectRunSummary summary;
    const std::vector<calib::ImageCorners> detected = calib::DetectImages(board, images, vnl, args->options,
                        [&](int done, int total, const std::string&) { progress.Update(done, total); },
                        &summary);
    // The rig solve's first stage, per camera: a pinhole seed from these views.
    std::vector<calib::BoardView> views;
    int width = 0, height = 0;
    for (const calib::ImageCorners& image : detected) {
      if (image.detection.corners.size() < 8) continue;
      views.push_back(calib::MakeBoardView(board, image.detection));
      if (width == 0 && image.detection.width > 0) {
        width = image.detection.width;
        height = image.detection.height;
      }
      if (width == 0) {  // every view came from the cache: read one image for its size
        const cv::Mat first = cv::imread(image.filename, cv::IMREAD_UNCHANGED);
        width = first.cols;
        height = first.rows;
      }
    }
    std::string seed_yaml;
    try {
      if (width <= 0) throw std::runtime_error("no image size known");
      const calib::PinholeSeed seed = calib::SeedPinhole(views, width, height);
      seed_yaml = fmt::format(
          "pinhole_seed:   # first stage of the rig solve: no distortion, principal point at the centre\n"
          "  imagersize: [{}, {}]\n  fx: {:.3f}\n  fy: {:.3f}\n  cx: {:.3f}\n  cy: {:.3f}\n"
          "  views: {}\n  rms_reprojection_px: {:.4f}\n",
          width, height, seed.fx, seed.fy, seed.cx, seed.cy, views.size(), seed.rms_reprojection_px);
      spdlog::info("calib detect: pinhole seed fx {:.1f} fy {:.1f} px from {} views (RMS {:.3f} px)",
                   seed.fx, seed.fy, views.size(), seed.rms_reprojection_px);
    } catch (const std::runtime_error& e) {
      seed_yaml = fmt::format("pinhole_seed: null   # {}\n", e.what());
      spdlog::warn("calib detect: no pinhole seed: {}", e.what());
    }
    const std::string summary_path = args->out + "/detect-summary.yaml";
    std::ofstream out(summary_path, std::ios::binary | std::ios::trunc);
    out << "board: \"" << board.Summary() << "\"\n"
        << "images: " << summary.images << "\n"
        << "cached_images: " << summary.cached << "   # reused from corners.vnl\n"
        << "images_with_board: " << summary.with_board << "\n"
        << "corners: " << summary.corners << "\n"
        << "tags_dropped_at_edge: " << summary.dropped_at_edge << "   # newly detected images only\n"
        << seed_yaml;
    out.close();
    if (!out) throw std::runtime_error(fmt::format("{}: cannot write", summary_path));
    spdlog::info("calib detect: {} images ({} cached), board in {}, {} corners; wrote {}",
                 summary.images, summary.cached, summary.with_board, summary.corners, vnl);
    if (summary.with_board == 0) {
      throw std::runtime_error(fmt::format("{}: no board tag found in any of the {} images",
                                           args->images, summary.images));
    }
  });
}

}  // namespace tomofluid::cli
