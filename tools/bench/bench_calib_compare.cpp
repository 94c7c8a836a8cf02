// Calibration accuracy and wall time on the rendered tank rig (tests/calib/rendered_tank_scene.hpp:
// three OPENCV8 cameras at 0/45/90 deg, 1024 x 1024, board images rendered through the exact
// cameras with blur 0.7 px and noise sigma 2, detected by libapriltag + our refinement): ours
// (calib::SolveRig) against Debian's mrcal-calibrate-cameras (fed our corners as corners.vnl)
// and OpenCV (cv::calibrateCamera per camera, then cv::stereoCalibrate of each camera against
// camera 0 with the intrinsics fixed), for each lens model fitted to the same corners; the
// orthographic model is ours only. Accuracy against the truth (calib::CompareRigs): first the RMS
// pixel difference of 0.2 m tank-cube points projected through the recovered and the true
// cameras after one rigid alignment, then focal length, principal point, and each camera's
// pose relative to camera 0.
// With each of our OPENCV8 solves it prints how much the solved lens bends the tag sides
// (calib::MeasureSideBend, what `calib solve --sides auto` decides by).
// Usage: bench_calib_compare [poses=24] [our solver threads=1] [--no-distortion]
//        [--straight-sides] [--ours-opencv8]   (the last: only our OPENCV8 solve)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <unistd.h>  // getpid

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>

#include "rendered_tank_scene.hpp"
#include "tomofluid/calib/rig_compare.hpp"
#include "tomofluid/calib/side_bend.hpp"
#include "tomofluid/calib/solve.hpp"

using namespace tomofluid::calib;

namespace {

// OpenCV's flags and distortion-vector length for an mrcal lens model (mrcal's OPENCV models are
// OpenCV's, coefficient for coefficient).
struct OpenCvModel {
  int flags = 0;
  int coefficients = 0;  // mrcal's distortion terms
};
OpenCvModel OpenCvModelFor(const std::string& lensmodel) {
  if (lensmodel == "LENSMODEL_PINHOLE") {
    return {cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3 | cv::CALIB_ZERO_TANGENT_DIST,
            0};
  }
  if (lensmodel == "LENSMODEL_OPENCV4") return {cv::CALIB_FIX_K3, 4};
  if (lensmodel == "LENSMODEL_OPENCV8") return {cv::CALIB_RATIONAL_MODEL, 8};
  throw std::runtime_error("no OpenCV equivalent of " + lensmodel);
}

std::vector<cv::Point3f> ObjectPoints(const Board& board, const std::vector<TagCorner>& corners) {
  std::vector<cv::Point3f> points;
  for (const TagCorner& c : corners) {
    const Eigen::Vector3d p = board.CornerPoint(c.tag_id, c.corner);
    points.emplace_back(p.x(), p.y(), p.z());
  }
  return points;
}

std::vector<cv::Point2f> ImagePoints(const std::vector<TagCorner>& corners) {
  std::vector<cv::Point2f> points;
  for (const TagCorner& c : corners) points.emplace_back(c.pixel.x(), c.pixel.y());
  return points;
}

// OpenCV's calibration of the scene: per camera calibrateCamera on its views (>= 8 corners),
// then for every other camera stereoCalibrate against camera 0 on the corners both saw at the
// same instant, intrinsics fixed. World = camera 0.
std::vector<CameraModel> OpenCvCalibrate(const test::TankScene& scene,
                                         const std::string& lensmodel) {
  const OpenCvModel model = OpenCvModelFor(lensmodel);
  const int n = static_cast<int>(scene.truth.size());
  std::vector<cv::Mat> K(n), D(n);
  std::vector<CameraModel> out(n);
  const cv::Size size(scene.truth[0].width, scene.truth[0].height);
  for (int c = 0; c < n; ++c) {
    std::vector<std::vector<cv::Point3f>> object;
    std::vector<std::vector<cv::Point2f>> image;
    for (const RigView& v : scene.detected.views) {
      if (v.camera != c || v.corners.size() < 8) continue;
      object.push_back(ObjectPoints(scene.board, v.corners));
      image.push_back(ImagePoints(v.corners));
    }
    std::vector<cv::Mat> rvecs, tvecs;
    D[c] = cv::Mat::zeros(model.coefficients == 8 ? 8 : 5, 1, CV_64F);
    cv::calibrateCamera(object, image, size, K[c], D[c], rvecs, tvecs, model.flags,
                        cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100,
                                         1e-12));
    CameraModel& m = out[c];
    m.name = scene.truth[c].name;
    m.width = size.width;
    m.height = size.height;
    m.lensmodel = lensmodel;
    m.intrinsics = {K[c].at<double>(0, 0), K[c].at<double>(1, 1), K[c].at<double>(0, 2),
                    K[c].at<double>(1, 2)};
    for (int k = 0; k < model.coefficients; ++k) m.intrinsics.push_back(D[c].at<double>(k));
  }
  for (int c = 1; c < n; ++c) {
    std::vector<std::vector<cv::Point3f>> object;
    std::vector<std::vector<cv::Point2f>> image0, image_c;
    std::map<int, const RigView*> at0;
    for (const RigView& v : scene.detected.views) {
      if (v.camera == 0) at0[v.time] = &v;
    }
    for (const RigView& v : scene.detected.views) {
      if (v.camera != c || !at0.count(v.time)) continue;
      std::map<std::pair<int, int>, Eigen::Vector2d> seen0;
      for (const TagCorner& t : at0[v.time]->corners) seen0[{t.tag_id, t.corner}] = t.pixel;
      std::vector<TagCorner> both0, both_c;
      for (const TagCorner& t : v.corners) {
        const auto found = seen0.find({t.tag_id, t.corner});
        if (found == seen0.end()) continue;
        both0.push_back({t.tag_id, t.corner, found->second});
        both_c.push_back(t);
      }
      if (both_c.size() < 8) continue;
      object.push_back(ObjectPoints(scene.board, both_c));
      image0.push_back(ImagePoints(both0));
      image_c.push_back(ImagePoints(both_c));
    }
    cv::Mat R, T, E, F;
    cv::stereoCalibrate(object, image0, image_c, K[0], D[0], K[c], D[c], size, R, T, E, F,
                        cv::CALIB_FIX_INTRINSIC | model.flags,
                        cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100,
                                         1e-12));
    cv::Mat rvec;
    cv::Rodrigues(R, rvec);
    out[c].rt_cam_from_world = {rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2),
                                T.at<double>(0),    T.at<double>(1),    T.at<double>(2)};
  }
  return out;
}

// The largest over the cameras; NaN if any camera's is NaN (no focal length to compare).
double Worst(const RigComparison& cmp, double CameraComparison::*field) {
  double worst = 0;
  for (const CameraComparison& c : cmp.cameras) {
    if (std::isnan(c.*field)) return NAN;
    worst = std::max(worst, c.*field);
  }
  return worst;
}

void Row(const std::string& model, const std::string& tool, double wall_s,
         const RigComparison& cmp) {
  std::string per_camera;
  for (const CameraComparison& c : cmp.cameras) {
    per_camera += fmt::format("{}{:.3f}", per_camera.empty() ? "" : " / ", c.volume_rms_px);
  }
  const double focal = Worst(cmp, &CameraComparison::focal_rel_error);
  const double pp = Worst(cmp, &CameraComparison::principal_error_px);
  std::printf("| %s | %s | %.2f | %.4f | %s | %s | %s | %.4f | %.3f |\n", model.c_str(),
              tool.c_str(), wall_s, cmp.volume_rms_px, per_camera.c_str(),
              std::isnan(focal) ? "—" : fmt::format("{:.4f}", 100 * focal).c_str(),
              std::isnan(pp) ? "—" : fmt::format("{:.3f}", pp).c_str(),
              Worst(cmp, &CameraComparison::rotation_deg),
              1e3 * Worst(cmp, &CameraComparison::translation_m));
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  int poses = test::kTankScenePoses, threads = 1;
  bool distorted = true, curved_sides = true, ours_opencv8 = false;
  std::vector<int> positional;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--no-distortion") {
      distorted = false;
    } else if (std::string(argv[i]) == "--straight-sides") {
      curved_sides = false;
    } else if (std::string(argv[i]) == "--ours-opencv8") {
      ours_opencv8 = true;
    } else {
      positional.push_back(std::atoi(argv[i]));
    }
  }
  if (positional.size() > 0) poses = std::max(4, positional[0]);
  if (positional.size() > 1) threads = std::max(0, positional[1]);
  const test::TankScene scene = test::MakeTankScene(poses, 2, distorted, curved_sides);
  std::printf("%d board poses%s%s: %zu rendered views (%.1f s), %zu with tags, %ld corners "
              "(detected in %.1f s): bias %+.4f %+.4f px, RMS %.4f px against the truth\n\n",
              poses, distorted ? "" : ", distortion terms 0",
              curved_sides ? "" : ", straight-side refinement", scene.rendered.size(),
              scene.render_s,
              scene.detected.views.size(),
              scene.detected.accuracy.corners, scene.detect_s, scene.detected.accuracy.bias_px.x(),
              scene.detected.accuracy.bias_px.y(), scene.detected.accuracy.rms_px);
  const std::string mrcal_tool = test::FindMrcalCalibrateCameras();
  const std::string tmp =
      (std::filesystem::temp_directory_path() / fmt::format("bench_calib_compare_{}", getpid()))
          .string();

  std::printf("| model | tool | wall s | volume RMS px | per camera | focal max %% | pp max px | "
              "rotation max ° | translation max mm |\n");
  std::printf("|---|---|---:|---:|---|---:|---:|---:|---:|\n");
  RigSolveOptions options;
  options.threads = threads;
  std::vector<std::string> notes;
  for (const std::string model :
       {"LENSMODEL_PINHOLE", "LENSMODEL_OPENCV4", "LENSMODEL_OPENCV8", kOrthographic}) {
    if (ours_opencv8 && model != "LENSMODEL_OPENCV8") continue;
    std::vector<RigCameraSpec> specs;
    for (const CameraModel& c : scene.truth) specs.push_back({c.name, c.width, c.height, model});
    const std::string short_name = model.rfind("LENSMODEL_", 0) == 0 ? model.substr(10) : model;
    try {
      const auto start = std::chrono::steady_clock::now();
      const RigSolveResult ours = SolveRig(scene.board, specs, scene.detected.views, options);
      Row(short_name, "ours", test::SecondsSince(start),
          CompareRigs(scene.truth, ours.rig.cameras, test::TankVolume()));
      // The fit's RMS against the corner error actually present in the corners it kept.
      for (size_t c = 0; c < scene.truth.size(); ++c) {
        const CornerAccuracy noise = MeasureCornerAccuracy(
            scene.rendered, scene.detected.views, static_cast<int>(c), &ours.dropped);
        notes.push_back(fmt::format("{} ours {}: reprojection RMS {:.4f} px, corner error of the "
                                    "kept corners {:.4f} px ({:+.1f} %), {} dropped",
                                    short_name, scene.truth[c].name, ours.stats[c].rms_px,
                                    noise.rms_px, 100 * (ours.stats[c].rms_px / noise.rms_px - 1),
                                    ours.stats[c].dropped));
      }
      if (model == "LENSMODEL_OPENCV8") {
        const std::vector<SideBend> bends = MeasureSideBend(scene.board, ours, scene.detected.views);
        for (size_t c = 0; c < bends.size(); ++c) {
          std::string reason;
          CurvedSidesPay(bends[c], &reason);
          notes.push_back(fmt::format("OPENCV8 ours {}: {}", scene.truth[c].name, reason));
        }
      }
    } catch (const std::exception& e) {
      std::printf("| %s | ours | failed: %s |\n", short_name.c_str(), e.what());
    }
    if (model == kOrthographic || ours_opencv8) continue;
    if (!mrcal_tool.empty()) {
      try {
        const test::MrcalRun mrcal =
            test::RunMrcalCalibrateCameras(mrcal_tool, scene, model, tmp + "/" + short_name);
        Row(short_name, "mrcal-calibrate-cameras", mrcal.wall_s,
            CompareRigs(scene.truth, mrcal.cameras, test::TankVolume()));
      } catch (const std::exception& e) {
        std::printf("| %s | mrcal-calibrate-cameras | failed: %s |\n", short_name.c_str(),
                    e.what());
      }
    }
    const auto start = std::chrono::steady_clock::now();
    const std::vector<CameraModel> opencv = OpenCvCalibrate(scene, model);
    Row(short_name, "OpenCV calibrateCamera + stereoCalibrate", test::SecondsSince(start),
        CompareRigs(scene.truth, opencv, test::TankVolume()));
  }
  std::printf("\n");
  for (const std::string& note : notes) std::printf("%s\n", note.c_str());
  std::filesystem::remove_all(tmp);
  return 0;
}
