#include "tomofluid/calib/init.hpp"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>

namespace tomofluid::calib {

BoardView MakeBoardView(const Board& board, const BoardDetection& detection) {
  BoardView view;
  for (const TagCorner& c : detection.corners) {
    view.board_points.push_back(board.CornerPoint(c.tag_id, c.corner));
    view.pixels.push_back(c.pixel);
  }
  return view;
}

namespace {

constexpr size_t kMinPoints = 8;

// Planar PnP in a camera with matrix k (no distortion): IPPE gives the planar solution
// directly; an iterative refinement polishes it.
std::array<double, 6> SolvePlanarPnp(const std::vector<Eigen::Vector3d>& board_points,
                                     const std::vector<cv::Point2d>& image_points, const cv::Matx33d& k) {
  std::vector<cv::Point3d> object;
  for (const Eigen::Vector3d& p : board_points) object.emplace_back(p.x(), p.y(), p.z());
  cv::Mat rvec, tvec;
  if (!cv::solvePnP(object, image_points, k, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_IPPE) ||
      !cv::solvePnP(object, image_points, k, cv::noArray(), rvec, tvec, true, cv::SOLVEPNP_ITERATIVE)) {
    throw std::runtime_error("PnP failed");
  }
  // OpenCV's rvec is a rotation vector mapping board into camera: mrcal's rt_cam_from_board.
  return {rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2),
          tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)};
}

}  // namespace

PinholeSeed SeedPinhole(const std::vector<BoardView>& views, int width, int height) {
  PinholeSeed seed;
  seed.cx = (width - 1) / 2.0;
  seed.cy = (height - 1) / 2.0;
  // Zhang's two constraints per homography H (board plane -> pixels, centred on the principal
  // point), with K = diag(fx, fy, 1) and B = K^-T K^-1 = diag(a, b, 1), a = 1/fx^2, b = 1/fy^2:
  //   h1' B h2 = 0   and   h1' B h1 = h2' B h2.
  std::vector<Eigen::Vector3d> rows;  // [coef_a, coef_b, constant]
  int used = 0;
  for (const BoardView& view : views) {
    if (view.pixels.size() < kMinPoints) continue;
    std::vector<cv::Point2d> plane, image;
    for (size_t i = 0; i < view.pixels.size(); ++i) {
      plane.emplace_back(view.board_points[i].x(), view.board_points[i].y());
      image.emplace_back(view.pixels[i].x() - seed.cx, view.pixels[i].y() - seed.cy);
    }
    const cv::Mat h = cv::findHomography(plane, image, 0);
    if (h.empty()) continue;
    // Scale-free: normalise so the constraints of every view weigh alike.
    cv::Mat hn = h / cv::norm(h);
    const Eigen::Vector3d h1(hn.at<double>(0, 0), hn.at<double>(1, 0), hn.at<double>(2, 0));
    const Eigen::Vector3d h2(hn.at<double>(0, 1), hn.at<double>(1, 1), hn.at<double>(2, 1));
    rows.emplace_back(h1.x() * h2.x(), h1.y() * h2.y(), h1.z() * h2.z());
    rows.emplace_back(h1.x() * h1.x() - h2.x() * h2.x(), h1.y() * h1.y() - h2.y() * h2.y(),
                      h1.z() * h1.z() - h2.z() * h2.z());
    ++used;
  }
  if (used < 2) {
    throw std::runtime_error(fmt::format(
        "{} board view(s) with >= {} corners (expected >= 2 to initialise the focal length)", used,
        kMinPoints));
  }
  Eigen::MatrixXd a(rows.size(), 2);
  Eigen::VectorXd rhs(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    // The constants are tiny against the coefficients (1/f^2 ~ 1e-6): scale the unknowns.
    a(i, 0) = rows[i].x() * 1e-6;
    a(i, 1) = rows[i].y() * 1e-6;
    rhs(i) = -rows[i].z();
  }
  const Eigen::Vector2d ab = a.colPivHouseholderQr().solve(rhs) * 1e-6;
  if (!(ab.x() > 0 && ab.y() > 0)) {
    throw std::runtime_error(
        "the board views are too close to fronto-parallel (or too few) to fix the focal length: "
        "tilt the board by 20-50 deg in some views");
  }
  seed.fx = 1.0 / std::sqrt(ab.x());
  seed.fy = 1.0 / std::sqrt(ab.y());
  const cv::Matx33d k(seed.fx, 0, seed.cx, 0, seed.fy, seed.cy, 0, 0, 1);
  double sum_sq = 0;
  size_t count = 0;
  for (const BoardView& view : views) {
    std::vector<cv::Point2d> image;
    for (const Eigen::Vector2d& p : view.pixels) image.emplace_back(p.x(), p.y());
    if (view.pixels.size() < 4) {
      seed.rt_cam_from_board.push_back({NAN, NAN, NAN, NAN, NAN, NAN});
      continue;
    }
    const std::array<double, 6> rt = SolvePlanarPnp(view.board_points, image, k);
    seed.rt_cam_from_board.push_back(rt);
    const Pose cam_from_board = Pose::FromRt(rt);
    for (size_t i = 0; i < view.pixels.size(); ++i) {
      const Eigen::Vector3d p = cam_from_board * view.board_points[i];
      const Eigen::Vector2d q(seed.fx * p.x() / p.z() + seed.cx, seed.fy * p.y() / p.z() + seed.cy);
      sum_sq += (q - view.pixels[i]).squaredNorm();
      ++count;
    }
  }
  seed.rms_reprojection_px = count ? std::sqrt(sum_sq / count) : 0.0;
  return seed;
}

std::array<double, 6> EstimateBoardPose(const CameraModel& camera, const BoardView& view) {
  if (camera.IsOrthographic()) {
    throw std::runtime_error(fmt::format(
        "camera '{}': orthographic (a board pose by PnP needs a perspective camera)", camera.name));
  }
  if (view.pixels.size() < 4) {
    throw std::runtime_error(fmt::format("camera '{}': {} corners (expected >= 4 for a board pose)",
                                         camera.name, view.pixels.size()));
  }
  // Normalised camera coordinates (x/z, y/z) of each pixel's ray, through the lens model.
  const Pose cam_from_world = camera.CamFromWorld();
  std::vector<cv::Point2d> normalised;
  for (const Eigen::Vector2d& pixel : view.pixels) {
    const Ray ray = camera.Unproject(pixel);
    const Eigen::Vector3d d = cam_from_world.rotation * ray.direction;
    if (!(d.z() > 0)) throw std::runtime_error(fmt::format("camera '{}': a corner's ray points backwards", camera.name));
    normalised.emplace_back(d.x() / d.z(), d.y() / d.z());
  }
  return SolvePlanarPnp(view.board_points, normalised, cv::Matx33d::eye());
}

}  // namespace tomofluid::calib
