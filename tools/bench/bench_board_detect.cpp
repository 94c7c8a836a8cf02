// Board detection: time per 1024 x 1024 image and corner accuracy against exact ground truth,
// per libapriltag quad_decimate setting, with and without our corner refinement; and Kalibr's
// AprilGrid through OpenCV aruco. Scenes: 7 board poses (fronto-parallel to 50 deg, two partly
// out of view) through a pinhole and an OPENCV8 camera, blur 0.7 px, noise sigma 2 gray levels.
// Usage: bench_board_detect [repeats=3]
//
// Issue 13: bench_board_detect realistic [megapixels=2] [views=4] [out_dir|""] [only]
// Corner accuracy per imaging condition (blur, JPEG, tilt, uneven light, monitor grid; both
// layouts; tests/calib/realistic_boards.hpp's scenes): each refiner against the detector's own
// corners. With out_dir, every image is written there as PNG with truth.csv (image, tag, corner,
// x, y) and ours.csv (the same for every method), for tools/bench/board_detect_peers.py to run
// the Python peers (aprilgrid, pupil-apriltags) on the same images. `only`: just the
// conditions whose name contains one of its '|'-separated parts (a part ending in '$' must end
// the name: "blur 3.0 JPEG 85$" is that condition alone). Then [layout] ("kalibr", "ours" or
// "" for both) and [method] (one method's name, e.g. "X-junction + completion", the default):
// fewer columns, for quick accuracy runs. Then [noise]: "clean" renders without sensor noise
// and JPEG (the model's own error, apart from noise).
//
// bench_board_detect realistic-replay OUT_DIR [only]: the default DetectBoard on the images a
// `realistic` run wrote to OUT_DIR, per condition and layout (RMS / bias / outward px), and
// every matched corner's error to OUT_DIR/replay.csv: the same images, none rendered again.
//
// bench_board_detect aruco-params OUT_DIR: OpenCV aruco's parameters on the Kalibr images of
// such a run (tags found once, per condition and parameter set).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <string>
#include <map>
#include <vector>

#include <opencv2/aruco.hpp>
#include <opencv2/imgcodecs.hpp>

#include "calib_test_models.hpp"
#include "realistic_boards.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/board_render.hpp"
#include "tomofluid/calib/detect.hpp"
#include <fmt/format.h>

using namespace tomofluid::calib;

namespace {

struct Scene {
  double tilt_x, tilt_y;
  Eigen::Vector3d centre;
};
const Scene kScenes[] = {
    {0, 0, {0.0, 0.0, 0.6}},      {30, 0, {0.02, -0.01, 0.6}},     {0, 45, {-0.03, 0.02, 0.65}},
    {-35, 25, {0.0, 0.03, 0.55}}, {10, -50, {0.05, 0.0, 0.6}},     {5, 15, {0.21, 0.12, 0.6}},
    {-15, -10, {-0.2, -0.05, 0.55}},
};

struct Image {
  cv::Mat gray;
  std::map<std::pair<int, int>, Eigen::Vector2d> truth;
};

void Run(const Board& board, const std::vector<Image>& images, const char* label,
         const DetectOptions& options, int repeats) {
  double sum_sq = 0;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  int corners = 0, tags = 0;
  std::vector<double> times_ms;
  for (const Image& image : images) {
    BoardDetection detection;
    for (int r = 0; r < repeats; ++r) {
      const auto start = std::chrono::steady_clock::now();
      detection = DetectBoard(board, image.gray, options);
      times_ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
    }
    tags += static_cast<int>(detection.tag_ids.size());
    for (const TagCorner& c : detection.corners) {
      const auto t = image.truth.find({c.tag_id, c.corner});
      if (t == image.truth.end()) continue;
      const Eigen::Vector2d e = c.pixel - t->second;
      sum += e;
      sum_sq += e.squaredNorm();
      ++corners;
    }
  }
  std::sort(times_ms.begin(), times_ms.end());
  std::printf("| %-26s | %8.1f | %5d | %6d | %+.4f, %+.4f | %.4f |\n", label,
              times_ms[times_ms.size() / 2], tags, corners, sum.x() / corners, sum.y() / corners,
              std::sqrt(sum_sq / corners));
}

// The issue-13 conditions: blur alone, JPEG at two blurs, tilts, 4:1 light, a monitor grid.
std::vector<test::RealisticCondition> Conditions() {
  std::vector<test::RealisticCondition> all;
  for (double blur : {0.5, 1.0, 1.5, 2.0, 3.0, 4.0}) {
    all.push_back({"blur " + fmt::format("{:.1f}", blur), blur, 0, 20.0, 1.0, 0});
  }
  for (double blur : {1.5, 3.0}) {
    for (int q : {95, 85, 60}) {
      all.push_back({fmt::format("blur {:.1f} JPEG {}", blur, q), blur, q, 20.0, 1.0, 0});
    }
  }
  for (double tilt : {45.0, 60.0, 70.0}) {
    all.push_back({fmt::format("blur 1.5 JPEG 85 tilt {:.0f}", tilt), 1.5, 85, tilt, 1.0, 0});
  }
  all.push_back({"blur 3.0 JPEG 85 tilt 60", 3.0, 85, 60.0, 1.0, 0});
  all.push_back({"blur 3.0 JPEG 85 light 4:1", 3.0, 85, 20.0, 4.0, 0});
  all.push_back({"blur 1.5 JPEG 85 monitor", 1.5, 85, 20.0, 1.0, 4});
  all.push_back({"blur 3.0 JPEG 85 monitor", 3.0, 85, 20.0, 1.0, 4});
  all.push_back({"blur 3.0 JPEG 85 all", 3.0, 85, 60.0, 4.0, 4});
  // A phone's tone curve (BoardRenderOptions::tone_gamma): what real photographs showed.
  for (double blur : {1.5, 3.0}) {
    test::RealisticCondition c{fmt::format("blur {:.1f} JPEG 85 gamma 1.5", blur), blur, 85, 20.0, 1.0, 0};
    c.tone_gamma = 1.5;
    all.push_back(c);
  }
  return all;
}

// Whether `only` (bench_board_detect realistic's argument) selects the condition `name`.
bool Selected(const std::string& name, const std::string& only) {
  if (only.empty()) return true;
  std::stringstream parts(only);
  std::string part;
  while (std::getline(parts, part, '|')) {
    if (part.empty()) continue;
    if (part.back() == '$') {
      part.pop_back();
      if (name.size() >= part.size() && name.compare(name.size() - part.size(), part.size(), part) == 0) {
        return true;
      }
    } else if (name.find(part) != std::string::npos) {
      return true;
    }
  }
  return false;
}

int Realistic(double megapixels, int views, const std::string& out_dir, const std::string& only,
              const std::string& layout, const std::string& method, bool clean) {
  const int width = 4 * static_cast<int>(std::lround(std::sqrt(megapixels * 1e6 / 12.0)));
  const int height = 3 * width / 4;
  const CameraModel camera = test::RealisticCamera(width, height);
  const RayBundle rays = ComputeRays(camera, 1);
  std::ofstream truth_csv, ours_csv;
  if (!out_dir.empty()) {
    std::filesystem::create_directories(out_dir);
    truth_csv.open(out_dir + "/truth.csv");
    ours_csv.open(out_dir + "/ours.csv");
    truth_csv << "image,layout,condition,tag,corner,x,y\n";
    ours_csv << "image,method,tag,corner,x,y\n";
  }
  std::printf("camera %d x %d (%.1f MP), %d views per condition, %s\n\n", width, height,
              width * height / 1e6, views, clean ? "no noise, no JPEG" : "noise 1.5 + shot (gain 10)");
  struct Method {
    const char* name;
    bool refine;
    CornerRefiner refiner;
    bool complete;  // DetectOptions::complete_board
  };
  // The default first; the other refiners on the detector's tags alone, as before completion.
  const Method methods[] = {{"X-junction + completion", true, CornerRefiner::kXJunction, true},
                            {"X-junction", true, CornerRefiner::kXJunction, false},
                            {"edge fit", true, CornerRefiner::kEdgeFit, false},
                            {"edge balance", true, CornerRefiner::kEdgeBalance, false},
                            {"cornerSubPix", true, CornerRefiner::kCornerSubPix, false},
                            {"detector", false, CornerRefiner::kEdgeFit, false}};
  std::vector<Method> chosen;
  for (const Method& m : methods) {
    if (method.empty() || method == m.name) chosen.push_back(m);
  }
  if (chosen.empty()) {
    std::fprintf(stderr, "no method named \"%s\"\n", method.c_str());
    return 1;
  }
  int image_index = 0;
  for (const Board& board : {test::RealisticKalibrBoard(), test::RealisticOurBoard()}) {
    const bool kalibr = board.type == BoardType::kAprilGrid;
    if (!layout.empty() && layout != (kalibr ? "kalibr" : "ours")) continue;
    std::printf("%s (detector: %s)\n\n", board.Summary().c_str(),
                kalibr ? "OpenCV aruco + CORNER_REFINE_SUBPIX" : "libapriltag");
    std::printf("| condition | corners | ");
    for (const Method& m : chosen) std::printf("%s found: RMS / bias / outward px | ", m.name);
    std::printf("\n|---|---:|");
    for (size_t i = 0; i < chosen.size(); ++i) std::printf("---|");
    std::printf("\n");
    for (const test::RealisticCondition& condition : Conditions()) {
      if (!Selected(condition.name, only)) continue;
      std::vector<test::CornerErrors> errors(chosen.size());
      long truth_corners = 0;
      const std::vector<Pose> poses = test::RealisticPoses(board, camera, condition.tilt_deg, views);
      for (size_t v = 0; v < poses.size(); ++v) {
        BoardRenderOptions render = test::RealisticRenderOptions(condition, 100 + v);
        if (clean) render.noise_sigma = 0, render.shot_noise_gain = 0, render.jpeg_quality = 0;
        const RenderedBoard r = RenderBoard(board, camera, rays, poses[v], render);
        truth_corners += static_cast<long>(r.corners.size());
        const std::string name = fmt::format("img{:04d}.png", image_index++);
        if (!out_dir.empty()) {
          cv::imwrite(out_dir + "/" + name, r.image);
          for (const TagCorner& c : r.corners) {
            truth_csv << fmt::format("{},{},{},{},{},{:.6f},{:.6f}\n", name,
                                     kalibr ? "aprilgrid" : "apriltag_grid", condition.name,
                                     c.tag_id, c.corner, c.pixel.x(), c.pixel.y());
          }
        }
        for (size_t m = 0; m < chosen.size(); ++m) {
          DetectOptions options;
          options.refine_corners = chosen[m].refine;
          options.corner_refiner = chosen[m].refiner;
          options.complete_board = chosen[m].complete;
          const BoardDetection detection = DetectBoard(board, r.image, options);
          test::AddErrors(detection, r.corners, &errors[m]);
          if (!out_dir.empty()) {
            for (const TagCorner& c : detection.corners) {
              ours_csv << fmt::format("{},{},{},{},{:.6f},{:.6f}\n", name, chosen[m].name,
                                      c.tag_id, c.corner, c.pixel.x(), c.pixel.y());
            }
          }
        }
      }
      std::printf("| %s | %ld / %ld | ", condition.name.c_str(), errors[0].corners, truth_corners);
      for (const test::CornerErrors& e : errors) {
        std::printf("%ld: %.4f / %.4f / %+.4f%s | ", e.corners, e.Rms(), e.Bias().norm(), e.OutwardBias(),
                    e.wrong ? fmt::format(" ({} off)", e.wrong).c_str() : "");
      }
      std::printf("\n");
      std::fflush(stdout);
    }
    std::printf("\n");
  }
  return 0;
}

// Issue 13: OpenCV aruco's own parameters on the Kalibr images a `realistic` run wrote to
// out_dir (truth.csv): tags in view and tags found once (a tag found twice is dropped by
// DetectBoard), per condition and parameter set. Measures whether tuning aruco would recover
// the tags it loses (docs/BENCHMARKS.md, "Board-guided completion").
int ArucoParameters(const std::string& out_dir) {
  std::ifstream truth_csv(out_dir + "/truth.csv");
  if (!truth_csv) {
    std::fprintf(stderr, "%s/truth.csv: cannot open\n", out_dir.c_str());
    return 1;
  }
  std::string line;
  std::getline(truth_csv, line);  // header
  std::map<std::string, std::set<int>> in_view;  // image -> tags
  std::map<std::string, std::string> condition_of;
  std::vector<std::string> conditions;
  while (std::getline(truth_csv, line)) {
    std::stringstream fields(line);
    std::string image, layout, condition, tag;
    std::getline(fields, image, ',');
    std::getline(fields, layout, ',');
    std::getline(fields, condition, ',');
    std::getline(fields, tag, ',');
    if (layout != "aprilgrid") continue;
    in_view[image].insert(std::stoi(tag));
    if (std::find(conditions.begin(), conditions.end(), condition) == conditions.end()) {
      conditions.push_back(condition);
    }
    condition_of[image] = condition;
  }
  struct Variant {
    const char* name;
    std::function<void(cv::aruco::DetectorParameters*)> set;
  };
  const std::vector<Variant> variants = {
      {"default", [](cv::aruco::DetectorParameters*) {}},
      {"windows 3..93 step 10",
       [](cv::aruco::DetectorParameters* p) {
         p->adaptiveThreshWinSizeMax = 93;
         p->adaptiveThreshWinSizeStep = 10;
       }},
      {"adaptiveThreshConstant 15", [](cv::aruco::DetectorParameters* p) { p->adaptiveThreshConstant = 15; }},
      {"minMarkerDistanceRate 0.001", [](cv::aruco::DetectorParameters* p) { p->minMarkerDistanceRate = 0.001; }},
      {"polygonalApproxAccuracyRate 0.1",
       [](cv::aruco::DetectorParameters* p) { p->polygonalApproxAccuracyRate = 0.1; }},
      {"errorCorrectionRate 0.9", [](cv::aruco::DetectorParameters* p) { p->errorCorrectionRate = 0.9; }},
  };
  const cv::Ptr<cv::aruco::Dictionary> dictionary =
      cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
  std::printf("| condition | tags in view |");
  for (const Variant& v : variants) std::printf(" %s |", v.name);
  std::printf("\n|---|---:|");
  for (size_t i = 0; i < variants.size(); ++i) std::printf("---:|");
  std::printf("\n");
  for (const std::string& condition : conditions) {
    long tags = 0;
    for (const auto& [image, ids] : in_view) tags += condition_of[image] == condition ? long(ids.size()) : 0;
    std::printf("| %s | %ld |", condition.c_str(), tags);
    for (const Variant& v : variants) {
      cv::Ptr<cv::aruco::DetectorParameters> parameters = cv::aruco::DetectorParameters::create();
      parameters->markerBorderBits = 2;  // as DetectBoard
      v.set(parameters.get());
      long once = 0, repeated = 0, false_tags = 0;
      for (const auto& [image, ids] : in_view) {
        if (condition_of[image] != condition) continue;
        const cv::Mat gray = cv::imread(out_dir + "/" + image, cv::IMREAD_GRAYSCALE);
        std::vector<std::vector<cv::Point2f>> corners;
        std::vector<int> found;
        cv::aruco::detectMarkers(gray, dictionary, corners, found, parameters);
        std::map<int, int> count;
        for (const int id : found) ++count[id];
        for (const auto& [id, n] : count) {
          if (!ids.count(id)) false_tags += n;
          else if (n == 1) ++once;
          else repeated += n;
        }
      }
      std::printf(" %ld%s%s |", once, repeated ? fmt::format(" ({} repeated)", repeated).c_str() : "",
                  false_tags ? fmt::format(" ({} false)", false_tags).c_str() : "");
    }
    std::printf("\n");
    std::fflush(stdout);
  }
  return 0;
}

// Issue 13: the default DetectBoard again on the images a `realistic` run wrote to out_dir
// (truth.csv), per condition and layout, with every matched corner's error in
// out_dir/replay.csv (image, layout, condition, tag, corner, true x, y, error x, y).
int RealisticReplay(const std::string& out_dir, const std::string& only) {
  std::ifstream truth_csv(out_dir + "/truth.csv");
  if (!truth_csv) {
    std::fprintf(stderr, "%s/truth.csv: cannot open\n", out_dir.c_str());
    return 1;
  }
  struct ImageTruth {
    std::string layout, condition;
    std::vector<TagCorner> corners;
  };
  std::map<std::string, ImageTruth> images;
  std::vector<std::pair<std::string, std::string>> order;  // (layout, condition) as written
  std::string line;
  std::getline(truth_csv, line);  // header
  while (std::getline(truth_csv, line)) {
    std::stringstream fields(line);
    std::string image, layout, condition, tag, corner, x, y;
    std::getline(fields, image, ',');
    std::getline(fields, layout, ',');
    std::getline(fields, condition, ',');
    std::getline(fields, tag, ',');
    std::getline(fields, corner, ',');
    std::getline(fields, x, ',');
    std::getline(fields, y, ',');
    ImageTruth& t = images[image];
    t.layout = layout, t.condition = condition;
    TagCorner c;
    c.tag_id = std::stoi(tag);
    c.corner = std::stoi(corner);
    c.pixel = Eigen::Vector2d(std::stod(x), std::stod(y));
    t.corners.push_back(c);
    if (std::find(order.begin(), order.end(), std::pair(layout, condition)) == order.end()) {
      order.emplace_back(layout, condition);
    }
  }
  std::ofstream replay_csv(out_dir + "/replay.csv");
  replay_csv << "image,layout,condition,tag,corner,x,y,ex,ey\n";
  std::printf("| layout | condition | corners (off) | RMS / bias / outward px |\n|---|---|---:|---|\n");
  for (const auto& [layout, condition] : order) {
    if (!Selected(condition, only)) continue;
    const Board board = layout == "aprilgrid" ? test::RealisticKalibrBoard() : test::RealisticOurBoard();
    test::CornerErrors errors;
    for (const auto& [name, t] : images) {
      if (t.layout != layout || t.condition != condition) continue;
      const cv::Mat gray = cv::imread(out_dir + "/" + name, cv::IMREAD_GRAYSCALE);
      const BoardDetection detection = DetectBoard(board, gray, DetectOptions{});
      test::AddErrors(detection, t.corners, &errors);
      std::map<std::pair<int, int>, Eigen::Vector2d> truth;
      for (const TagCorner& c : t.corners) truth[{c.tag_id, c.corner}] = c.pixel;
      for (const TagCorner& c : detection.corners) {
        const auto it = truth.find({c.tag_id, c.corner});
        if (it == truth.end()) continue;
        const Eigen::Vector2d e = c.pixel - it->second;
        replay_csv << fmt::format("{},{},{},{},{},{:.6f},{:.6f},{:.6f},{:.6f}\n", name, layout,
                                  condition, c.tag_id, c.corner, it->second.x(), it->second.y(),
                                  e.x(), e.y());
      }
    }
    std::printf("| %s | %s | %ld (%ld) | %.4f / %.4f / %+.4f |\n", layout.c_str(), condition.c_str(),
                errors.corners, errors.wrong, errors.Rms(), errors.Bias().norm(), errors.OutwardBias());
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 2 && std::strcmp(argv[1], "aruco-params") == 0) return ArucoParameters(argv[2]);
  if (argc > 2 && std::strcmp(argv[1], "realistic-replay") == 0) {
    return RealisticReplay(argv[2], argc > 3 ? argv[3] : "");
  }
  if (argc > 1 && std::strcmp(argv[1], "realistic") == 0) {
    return Realistic(argc > 2 ? std::atof(argv[2]) : 2.0, argc > 3 ? std::atoi(argv[3]) : 4,
                     argc > 4 ? argv[4] : "", argc > 5 ? argv[5] : "", argc > 6 ? argv[6] : "",
                     argc > 7 ? argv[7] : "", argc > 8 && std::strcmp(argv[8], "clean") == 0);
  }
  const int repeats = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  Board ours;
  ours.tag_cols = 7, ours.tag_rows = 5, ours.tag_size_m = 0.025;
  Board kalibr;
  kalibr.type = BoardType::kAprilGrid;
  kalibr.tag_cols = 6, kalibr.tag_rows = 4, kalibr.tag_size_m = 0.035, kalibr.tag_spacing = 0.3;
  BoardRenderOptions render;
  render.blur_sigma_px = 0.7;
  render.noise_sigma = 2.0;
  std::printf("| %-26s | %8s | %5s | %6s | %-16s | %-6s |\n", "detector", "ms/image", "tags",
              "corners", "bias x, y (px)", "RMS px");
  std::printf("|---|---:|---:|---:|---|---:|\n");
  for (const Board* board : {&ours, &kalibr}) {
    std::vector<Image> images;
    int seed = 1;
    for (bool distorted : {false, true}) {
      const CameraModel camera = test::BoardCamera(distorted);
      const RayBundle rays = ComputeRays(camera, 1);
      for (const Scene& s : kScenes) {
        render.seed = seed++;
        const RenderedBoard r = RenderBoard(*board, camera, rays,
                                            BoardFacingCamera(*board, s.tilt_x, s.tilt_y, s.centre), render);
        Image image{r.image, {}};
        for (const TagCorner& c : r.corners) image.truth[{c.tag_id, c.corner}] = c.pixel;
        images.push_back(std::move(image));
      }
    }
    if (board->type == BoardType::kAprilTagGrid) {
      for (double decimate : {1.0, 1.5, 2.0, 3.0, 4.0}) {
        for (bool refine : {false, true}) {
          DetectOptions options;
          options.quad_decimate = decimate;
          options.refine_corners = refine;
          char label[64];
          std::snprintf(label, sizeof(label), "libapriltag decimate %.1f%s", decimate,
                        refine ? " + refine" : "");
          Run(*board, images, label, options, repeats);
        }
      }
    } else {
      for (bool subpix : {false, true}) {
        for (bool refine : {false, true}) {
          DetectOptions options;
          options.aruco_subpix = subpix;
          options.refine_corners = refine;
          char label[64];
          std::snprintf(label, sizeof(label), "aruco%s%s", subpix ? " subpix" : "",
                        refine ? " + refine" : "");
          Run(*board, images, label, options, repeats);
        }
      }
    }
  }
  return 0;
}
