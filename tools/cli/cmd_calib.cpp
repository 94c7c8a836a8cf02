// tomofluid calib: camera calibration from board images. `calib detect`: the corner detection
// stage of one camera, cached in mrcal's corners.vnl, with a pinhole seed. `calib solve`: the rig
// solve of several cameras (detection with the same cache, then calib/solve.hpp), writing
// rig.yaml, one .cameramodel per camera and calib-report.yaml.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <glob.h>
#include <optional>
#include <set>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "progress.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/detect.hpp"
#include "tomofluid/calib/detect_summary.hpp"
#include "tomofluid/calib/image_pairing.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/calib/side_bend.hpp"
#include "tomofluid/calib/solve.hpp"
#include "tomofluid/calib/solve_report.hpp"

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

// The detector's flags that `calib detect` and `calib solve` share.
void AddDetectFlags(CLI::App* cmd, calib::DetectOptions* options, bool* no_refine) {
  cmd->add_option("--decimate", options->quad_decimate,
                  "libapriltag quad_decimate (1: most accurate)")->capture_default_str();
  cmd->add_option("--edge-margin", options->edge_margin_px,
                  "drop tags with a corner closer than this to the image border, px (Kalibr grids: "
                  "only the corners whose refinement window leaves the image)")
      ->capture_default_str();
  cmd->add_flag("--no-refine", *no_refine,
                "keep the detector's corners (skip the sub-pixel refinement: tag sides and junctions, a chessboard's cross window)");
  cmd->add_flag_callback(
      "--no-completion", [options] { options->complete_board = false; },
      "report only the tags the detector decodes (skip board-guided completion: the board's "
      "missed tags looked for where the found ones put them, verified bit by bit)");
  cmd->add_flag("--curved-sides", options->curved_sides,
                "refinement: fit tag sides as parabolas (removes the bias that lens distortion "
                "leaves, at ~1.4x the corner noise). calib solve: the same as --sides curved");
}

// The images of one --camera NAME=PATH: PATH is a folder (its image files, sorted) or a quoted
// glob.
std::vector<std::string> CameraImages(const std::string& name, const std::string& path) {
  static const std::set<std::string> kImageExtensions = {".png", ".tif", ".tiff", ".jpg",
                                                         ".jpeg", ".bmp", ".pgm", ".pnm"};
  std::error_code error;
  if (!std::filesystem::is_directory(path, error)) {
    try {
      return ExpandGlob(path);
    } catch (const std::runtime_error&) {
      throw std::runtime_error(fmt::format(
          "--camera {}={}: not a folder, and no file matches it as a glob", name, path));
    }
  }
  std::vector<std::string> images;
  for (const auto& entry : std::filesystem::directory_iterator(path)) {
    std::string ext = entry.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (entry.is_regular_file() && kImageExtensions.count(ext)) images.push_back(entry.path().string());
  }
  if (images.empty()) {
    throw std::runtime_error(fmt::format("{}: no image files (expected .png, .tif, .jpg, .bmp or "
                                         ".pgm) for camera '{}'",
                                         path, name));
  }
  std::sort(images.begin(), images.end());
  return images;
}

// "NAME=VALUE" -> {NAME, VALUE}; throws naming the flag.
std::pair<std::string, std::string> SplitAssignment(const std::string& flag, const std::string& text) {
  const size_t eq = text.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == text.size()) {
    throw std::runtime_error(fmt::format("{} '{}': expected NAME=VALUE", flag, text));
  }
  return {text.substr(0, eq), text.substr(eq + 1)};
}

// The image size of a camera's detections (any image read fresh carries it), else of its first
// image.
void ImageSize(const std::vector<calib::ImageCorners>& detected, int* width, int* height) {
  for (const calib::ImageCorners& image : detected) {
    if (image.detection.width > 0) {
      *width = image.detection.width;
      *height = image.detection.height;
      return;
    }
  }
  const cv::Mat first = cv::imread(detected.front().filename, cv::IMREAD_UNCHANGED);
  if (first.empty()) throw std::runtime_error(fmt::format("{}: cannot read the image", detected.front().filename));
  *width = first.cols;
  *height = first.rows;
}

// The arguments of `calib solve`.
struct SolveArgs {
  std::string board, out = "calib", reference, loss = "cauchy", sides = "auto";
  std::vector<std::string> cameras, models;
  calib::DetectOptions detect;
  calib::RigSolveOptions solve;
  bool no_refine = false;
  int orthographic_radial = 0;
  std::vector<double> volume;
  double voxel_size_m = 0;
  std::string volume_from;
};

void AddSolveFlags(CLI::App* cmd, SolveArgs* args) {
  cmd->add_option("--board", args->board, "board file (configs/boards/*.yaml)")->required();
  cmd->add_option("--camera", args->cameras,
                  "NAME=PATH, once per camera: PATH is a folder of images or a quoted glob. Images "
                  "of different cameras with the same file name (without extension) were taken "
                  "at the same instant, e.g. cam0/frame007.png and cam1/frame007.png")
      ->required();
  cmd->add_option("--model", args->models,
                  "projection model to fit: orthographic (telecentric lenses), an mrcal lens model "
                  "(LENSMODEL_PINHOLE, LENSMODEL_STEREOGRAPHIC, LENSMODEL_OPENCV4/5/8/12, "
                  "LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=16_Ny=12_fov_x_deg=100...) or auto "
                  "(orthographic if a pinhole fit is degenerate, else the simplest of orthographic, "
                  "PINHOLE, OPENCV4, OPENCV8 not worse on held-out board poses; the report says "
                  "why); MODEL for every camera or NAME=MODEL for one, repeatable (default "
                  "LENSMODEL_OPENCV8)");
  cmd->add_option("--orthographic-radial", args->orthographic_radial,
                  "radial distortion terms of orthographic cameras: 0, 1 (k1) or 2 (k1, k2)")
      ->capture_default_str();
  cmd->add_option("--model-tolerance", args->solve.model_selection_tolerance,
                  "auto: a simpler model wins while its held-out RMS is within this fraction of "
                  "the best")
      ->capture_default_str();
  cmd->add_option("-o,--out", args->out, "output folder")->capture_default_str();
  cmd->add_option("--reference", args->reference,
                  "camera whose frame is the world (rt_cam_from_world = 0); default the first --camera");
  cmd->add_option("--loss", args->loss, "robust loss on each corner's residual: huber, cauchy or none")
      ->capture_default_str();
  cmd->add_option("--loss-scale", args->solve.loss_scale_px,
                  "robust loss scale of the first solve, px (huber: least squares below it)")
      ->capture_default_str();
  cmd->add_option("--loss-scale-sigmas", args->solve.loss_scale_sigmas,
                  "then each camera's loss scale is this many times its robust residual sigma, "
                  "and the rig is solved again (0: --loss-scale throughout)")
      ->capture_default_str();
  cmd->add_option("--outlier-k", args->solve.outlier_k,
                  "drop corners whose residual exceeds k x the camera's robust sigma, then re-solve "
                  "(0: keep all)")
      ->capture_default_str();
  cmd->add_option("--outlier-neighbours", args->solve.outlier_neighbours,
                  "keep a corner beyond the outlier limit that the homography of this many "
                  "corners nearest to it puts within the limit and within half its residual: the "
                  "model's misfit, not a wrong corner (0: drop on the residual alone)")
      ->capture_default_str();
  cmd->add_option("--outlier-rounds", args->solve.max_outlier_rounds,
                  "at most this many drop-and-re-solve rounds")->capture_default_str();
  cmd->add_option("--max-iterations", args->solve.max_iterations,
                  "Levenberg-Marquardt iterations per solve")->capture_default_str();
  cmd->add_option("--threads", args->solve.threads, "solver threads (0: all cores)")
      ->capture_default_str();
  cmd->add_option("--volume", args->volume,
                  "reconstruction box MIN_X,MIN_Y,MIN_Z,MAX_X,MAX_Y,MAX_Z in metres, in the "
                  "reference camera's frame (with --voxel-size): the report gives each camera's "
                  "ray error in its voxels and rig.yaml carries it. Without --volume or "
                  "--volume-from the ray error is given in mm over the box of the board corners")
      ->expected(6)
      ->delimiter(',');
  cmd->add_option("--voxel-size", args->voxel_size_m, "voxel size of --volume, metres");
  cmd->add_option("--volume-from", args->volume_from,
                  "take the reconstruction box and voxel size from this rig file's volume: key "
                  "(instead of --volume)");
  AddDetectFlags(cmd, &args->detect, &args->no_refine);
  cmd->add_option("--sides", args->sides,
                  "tag sides in the corner refinement: straight, curved (parabolas) or auto (a "
                  "first solve measures how much each camera's lens bends the sides; the cameras "
                  "where it pays are detected again with curved sides and the rig solved again; "
                  "the report says why)")
      ->check(CLI::IsMember({"auto", "straight", "curved"}))
      ->capture_default_str();
}

// The cameras of --camera NAME=PATH (their image PATHs into *paths) with the models of --model
// MODEL / NAME=MODEL; refuses a model the solve cannot fit before anything is detected.
std::vector<calib::RigCameraSpec> CameraSpecs(const SolveArgs& args, std::vector<std::string>* paths) {
  std::vector<calib::RigCameraSpec> specs;
  for (const std::string& text : args.cameras) {
    const auto [name, path] = SplitAssignment("--camera", text);
    for (const calib::RigCameraSpec& spec : specs) {
      if (spec.name == name) throw std::runtime_error(fmt::format("--camera {}: named twice", name));
    }
    specs.push_back({name, 0, 0, "LENSMODEL_OPENCV8", args.orthographic_radial});
    paths->push_back(path);
  }
  for (const std::string& text : args.models) {
    if (text.find('=') == std::string::npos) {
      for (calib::RigCameraSpec& spec : specs) spec.lensmodel = text;
      continue;
    }
    const auto [name, model] = SplitAssignment("--model", text);
    auto it = std::find_if(specs.begin(), specs.end(),
                           [&name = name](const calib::RigCameraSpec& s) { return s.name == name; });
    if (it == specs.end()) {
      throw std::runtime_error(fmt::format("--model {}: no --camera named '{}'", text, name));
    }
    it->lensmodel = model;
  }
  for (const calib::RigCameraSpec& spec : specs) {
    if (const std::string error = calib::CheckSolveModel(spec); !error.empty()) {
      throw std::runtime_error(error);
    }
  }
  return specs;
}

// --reference, --volume with --voxel-size, or --volume-from into args->solve.
void SetReferenceAndVolume(const std::vector<calib::RigCameraSpec>& specs, SolveArgs* args) {
  if (!args->reference.empty()) {
    auto it = std::find_if(specs.begin(), specs.end(),
                           [&](const calib::RigCameraSpec& s) { return s.name == args->reference; });
    if (it == specs.end()) {
      throw std::runtime_error(fmt::format("--reference {}: no --camera of that name", args->reference));
    }
    args->solve.reference_camera = static_cast<int>(it - specs.begin());
  }
  if (!args->volume.empty() && !args->volume_from.empty()) {
    throw std::runtime_error("--volume and --volume-from: give one of them");
  }
  if (!args->volume.empty()) {
    if (!(args->voxel_size_m > 0)) {
      throw std::runtime_error("--volume needs --voxel-size (metres, > 0)");
    }
    calib::VolumeBox box;
    box.min_m = Eigen::Vector3d(args->volume[0], args->volume[1], args->volume[2]);
    box.max_m = Eigen::Vector3d(args->volume[3], args->volume[4], args->volume[5]);
    box.voxel_size_m = args->voxel_size_m;
    if (const std::string error = box.Check(); !error.empty()) {
      throw std::runtime_error("--volume: " + error);
    }
    args->solve.volume = box;
  } else if (args->voxel_size_m != 0) {
    throw std::runtime_error("--voxel-size: given without --volume");
  }
  if (!args->volume_from.empty()) {
    const calib::Rig rig = calib::LoadRig(args->volume_from);
    if (!rig.volume) {
      throw std::runtime_error(
          fmt::format("{}: volume: missing (--volume-from needs a rig file with a volume box)",
                      args->volume_from));
    }
    args->solve.volume = rig.volume;
  }
}

// A camera's corner cache, OUT/NAME/corners.vnl.
std::string CornersVnl(const SolveArgs& args, const calib::RigCameraSpec& spec) {
  return args.out + "/" + spec.name + "/corners.vnl";
}

// Detection, cached per camera in OUT/NAME/corners.vnl, with curved sides for the cameras whose
// `curved` is set; sets each spec's imager size.
std::vector<std::vector<calib::ImageCorners>> DetectCameras(const calib::Board& board,
                                                            const SolveArgs& args,
                                                            const std::vector<std::string>& paths,
                                                            const std::vector<bool>& curved,
                                                            std::vector<calib::RigCameraSpec>* specs) {
  std::vector<std::vector<calib::ImageCorners>> detected(specs->size());
  for (size_t c = 0; c < specs->size(); ++c) {
    calib::RigCameraSpec& spec = (*specs)[c];
    const std::vector<std::string> images = CameraImages(spec.name, paths[c]);
    std::filesystem::create_directories(args.out + "/" + spec.name);
    ProgressLine progress("detect " + spec.name, "images");
    calib::DetectRunSummary summary;
    calib::DetectOptions options = args.detect;
    options.curved_sides = curved[c];
    detected[c] = calib::DetectImages(
        board, images, CornersVnl(args, spec), options,
        [&](int done, int total, const std::string&) { progress.Update(done, total); }, &summary);
    if (summary.with_board == 0) {
      throw std::runtime_error(fmt::format("{}: no board tag found in any of the {} images of camera '{}'",
                                           paths[c], summary.images, spec.name));
    }
    spdlog::info("calib solve: camera '{}': board in {} of {} images ({} cached), {} corners",
                 spec.name, summary.with_board, summary.images, summary.cached, summary.corners);
    ImageSize(detected[c], &spec.width, &spec.height);
  }
  return detected;
}

// --sides auto's first guess per camera: curved where the camera's cache holds curved-side
// corners of otherwise the same options (a re-run of a solve that chose them), else straight.
std::vector<bool> CachedSides(const calib::Board& board, const SolveArgs& args,
                              const std::vector<calib::RigCameraSpec>& specs) {
  calib::DetectOptions curved = args.detect;
  curved.curved_sides = true;
  std::vector<bool> sides(specs.size(), false);
  for (size_t c = 0; c < specs.size(); ++c) {
    std::string key;
    try {
      if (std::filesystem::exists(CornersVnl(args, specs[c]))) {
        calib::ReadCornersVnl(board, CornersVnl(args, specs[c]), &key);
      }
    } catch (const std::runtime_error&) {
      // DetectImages says why it does not reuse the file.
    }
    sides[c] = key == curved.CacheKey();
  }
  return sides;
}

// The notes of calib-report.yaml: the board, the world frame, each camera's model and why, its
// tag sides and why, and a solve that stopped before converging (also warned about).
std::vector<std::string> SolveNotes(const calib::Board& board,
                                    const std::vector<calib::RigCameraSpec>& specs,
                                    int reference_camera, const calib::RigSolveResult& result,
                                    const std::vector<std::string>& sides) {
  std::vector<std::string> notes;
  notes.push_back(fmt::format("board: {}", board.Summary()));
  notes.push_back(fmt::format("world frame: camera '{}'", specs[reference_camera].name));
  for (size_t c = 0; c < specs.size(); ++c) {
    notes.push_back(fmt::format("camera '{}': {} ({})", specs[c].name,
                                result.rig.cameras[c].lensmodel, result.model_reasons[c]));
    notes.push_back(fmt::format("camera '{}': {}", specs[c].name, sides[c]));
  }
  if (!result.converged) {
    notes.push_back("the last solve stopped before converging: " + result.ceres_summary);
    spdlog::warn("calib solve: the last solve stopped before converging: {}", result.ceres_summary);
  }
  return notes;
}

// Each camera's RMS, pose and ray uncertainty, then what was written.
void LogSolve(const std::vector<calib::RigCameraSpec>& specs, const calib::RigSolveResult& result,
              const std::string& out) {
  for (size_t c = 0; c < specs.size(); ++c) {
    const calib::CameraSolveStats& s = result.stats[c];
    spdlog::info("calib solve: camera '{}' ({}): RMS {:.4f} px over {} corners in {} views, {} dropped",
                 specs[c].name, result.rig.cameras[c].lensmodel, s.rms_px, s.corners, s.views,
                 s.dropped);
    const calib::RayUncertainty& ray = s.ray_uncertainty;
    spdlog::info("calib solve: camera '{}': 1 sigma rotation {:.4f} deg, translation {:.3f} mm; "
                 "rays in the {} box {:.4f} mm mean, {:.4f} mm worst{}",
                 specs[c].name, s.pose_uncertainty.rotation_deg,
                 s.pose_uncertainty.translation_mm, ray.box, ray.mean_mm, ray.worst_mm,
                 std::isfinite(ray.mean_voxels)
                     ? fmt::format(" ({:.3f} / {:.3f} voxels)", ray.mean_voxels, ray.worst_voxels)
                     : std::string());
  }
  spdlog::info("calib solve: wrote {}/rig.yaml, the .cameramodel files, calib-report.yaml and "
               "the plots (NAME-residuals.png, NAME-residual-histogram.png, NAME-coverage.png)",
               out);
}

void RegisterSolve(CLI::App& calib_cmd) {
  auto* cmd = calib_cmd.add_subcommand(
      "solve",
      "Calibrate a rig: detect the board in every camera's images (cached in OUT/NAME/corners.vnl), "
      "then solve all intrinsics, camera poses and board poses jointly; write OUT/rig.yaml, "
      "OUT/NAME.cameramodel, OUT/calib-report.yaml (residuals, outliers, the chosen models, the "
      "uncertainty of projections, poses and rays) and per camera the plots "
      "OUT/NAME-residuals.png (residual vectors over the imager), "
      "OUT/NAME-residual-histogram.png and OUT/NAME-coverage.png (where the board was seen)");
  auto args = std::make_shared<SolveArgs>();
  AddSolveFlags(cmd, args.get());
  cmd->callback([args] {
    const calib::Board board = calib::LoadBoard(args->board);
    args->detect.refine_corners = !args->no_refine;
    if (const std::string check = args->detect.Check(); !check.empty()) throw std::runtime_error(check);
    if (args->detect.curved_sides) {
      if (args->sides == "straight") throw std::runtime_error("--curved-sides and --sides straight: give one");
      args->sides = "curved";
    }
    const std::optional<calib::RobustLoss> loss = calib::RobustLossFromName(args->loss);
    if (!loss) {
      throw std::runtime_error(fmt::format("--loss '{}': expected huber, cauchy or none", args->loss));
    }
    args->solve.loss = *loss;
    std::vector<std::string> paths;
    std::vector<calib::RigCameraSpec> specs = CameraSpecs(*args, &paths);
    SetReferenceAndVolume(specs, args.get());
    if (const std::string check = args->solve.Check(); !check.empty()) throw std::runtime_error(check);

    // Instants: the image file names without extension.
    const bool auto_sides = args->sides == "auto" && args->detect.refine_corners && !board.IsChessboard();
    std::vector<bool> curved = auto_sides ? CachedSides(board, *args, specs)
                                          : std::vector<bool>(specs.size(), args->sides == "curved");
    calib::PairedViews paired =
        calib::PairImagesByName(DetectCameras(board, *args, paths, curved, &specs));
    spdlog::info("calib solve: solving {} cameras over {} instants", specs.size(),
                 paired.instants.size());
    calib::RigSolveResult result = calib::SolveRig(board, specs, paired.views, args->solve);
    std::vector<std::string> sides(specs.size(), args->detect.refine_corners
                                                     ? fmt::format("sides {} (--sides {})",
                                                                   args->sides, args->sides)
                                                     : std::string("sides not refined (--no-refine)"));
    if (board.IsChessboard()) sides.assign(specs.size(), "chessboard: no tag sides");
    if (auto_sides) {
      // The solved lenses say how much they bend the tag sides in each camera's views.
      const std::vector<calib::SideBend> bends = calib::MeasureSideBend(board, result, paired.views);
      bool again = false;
      for (size_t c = 0; c < specs.size(); ++c) {
        const bool pay = calib::CurvedSidesPay(bends[c], &sides[c]);
        sides[c] += " (--sides auto)";
        spdlog::info("calib solve: camera '{}': {}", specs[c].name, sides[c]);
        if (pay != curved[c]) again = true;
        curved[c] = pay;
      }
      if (again) {
        spdlog::info("calib solve: detecting again with the chosen sides, then solving again");
        paired = calib::PairImagesByName(DetectCameras(board, *args, paths, curved, &specs));
        result = calib::SolveRig(board, specs, paired.views, args->solve);
      }
    }
    const std::vector<std::string> notes =
        SolveNotes(board, specs, args->solve.reference_camera, result, sides);
    calib::SaveRigSolve(result, notes, args->out, /*plots=*/true);
    LogSolve(specs, result, args->out);
  });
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
  AddDetectFlags(cmd, &args->options, &args->no_refine);
  cmd->add_option("--threads", args->options.threads, "detector threads")->capture_default_str();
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
    const calib::DetectSeed seed = calib::SeedFromDetections(board, detected);
    if (seed.valid) {
      spdlog::info("calib detect: pinhole seed fx {:.1f} fy {:.1f} px from {} views (RMS {:.3f} px)",
                   seed.seed.fx, seed.seed.fy, seed.views, seed.seed.rms_reprojection_px);
    } else {
      spdlog::warn("calib detect: no pinhole seed: {}", seed.error);
    }
    calib::WriteDetectSummary(args->out + "/detect-summary.yaml", board, summary, seed);
    spdlog::info("calib detect: {} images ({} cached), board in {}, {} corners; wrote {}",
                 summary.images, summary.cached, summary.with_board, summary.corners, vnl);
    if (summary.with_board == 0) {
      throw std::runtime_error(fmt::format("{}: no board tag found in any of the {} images",
                                           args->images, summary.images));
    }
  });
  RegisterSolve(*calib_cmd);
}

}  // namespace tomofluid::cli
