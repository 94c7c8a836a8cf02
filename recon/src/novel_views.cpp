#include "tomofluid/recon/novel_views.hpp"

#include <cmath>
#include <stdexcept>

#include <Eigen/Dense>
#include <fmt/format.h>

namespace tomofluid::recon {

namespace {
constexpr double kTwoPi = 2.0 * M_PI;
constexpr double kDirectionTolerance = 1e-6;
constexpr double kAxisTolerancePx = 0.25;
}  // namespace

OrthographicRingGeometry DetectOrthographicRing(const std::vector<calib::CameraModel>& cameras) {
  OrthographicRingGeometry ring;
  auto fail = [&](std::string why) {
    ring.why_not = std::move(why);
    return ring;
  };
  if (cameras.empty()) return fail("no cameras");
  const calib::CameraModel& c0 = cameras[0];
  for (const calib::CameraModel& c : cameras) {
    if (c.lensmodel != calib::kOrthographic)
      return fail(fmt::format("camera '{}' is {}, not orthographic", c.name, c.lensmodel));
    if (c.width != c0.width || c.height != c0.height || c.intrinsics != c0.intrinsics)
      return fail(fmt::format("camera '{}' has other imager size or intrinsics than '{}'", c.name,
                              c0.name));
    if (std::abs(c.intrinsics[2] - 0.5 * (c.width - 1)) > 1e-9)
      return fail(fmt::format("camera '{}': cx = {} is not the centre column {}", c.name,
                              c.intrinsics[2], 0.5 * (c.width - 1)));
    const calib::Pose pose = calib::Pose::FromRt(c.rt_cam_from_world);
    const Eigen::Vector3d z = pose.rotation.row(2), y = pose.rotation.row(1);
    if (std::abs(z.y()) > kDirectionTolerance)
      return fail(fmt::format("camera '{}' does not look horizontally", c.name));
    if ((y - Eigen::Vector3d(0, -1, 0)).norm() > kDirectionTolerance)
      return fail(fmt::format("camera '{}': image rows do not run down the world y axis", c.name));
    double phi = std::atan2(z.x(), z.z());
    if (phi < 0) phi += kTwoPi;
    ring.angles_rad.push_back(phi);
  }
  // Axis (a_x, a_z): camera x of the axis is row0 . a + t_x = 0 for every camera.
  Eigen::MatrixXd a(cameras.size(), 2);
  Eigen::VectorXd b(cameras.size());
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    const calib::Pose pose = calib::Pose::FromRt(cameras[i].rt_cam_from_world);
    a(i, 0) = pose.rotation(0, 0);
    a(i, 1) = pose.rotation(0, 2);
    b(i) = -pose.translation.x();
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
  if (cameras.size() < 2 || svd.singularValues()(1) < 1e-3)
    return fail("the cameras' angles do not fix the rotation axis (need two views not 0 or 180 "
                "degrees apart)");
  const Eigen::Vector2d axis = svd.solve(b);
  ring.axis_x_m = axis.x();
  ring.axis_z_m = axis.y();
  ring.axis_error_px = ((a * axis - b).cwiseAbs() * c0.intrinsics[0]).maxCoeff();
  if (ring.axis_error_px > kAxisTolerancePx)
    return fail(fmt::format("no vertical axis images on every camera's centre column (off by "
                            "{:.2f} px)", ring.axis_error_px));
  ring.valid = true;
  return ring;
}

calib::CameraModel RingCamera(const std::vector<calib::CameraModel>& cameras,
                              const OrthographicRingGeometry& ring, double angle_rad) {
  if (!ring.valid || cameras.empty())
    throw std::invalid_argument("RingCamera: not an orthographic ring: " + ring.why_not);
  // The camera turned by Q = R_y(delta) about the axis point a: p_cam = R (Q^T (p - a) + a) + t.
  const double delta = angle_rad - ring.angles_rad[0];
  Eigen::Matrix3d q;
  q << std::cos(delta), 0, std::sin(delta), 0, 1, 0, -std::sin(delta), 0, std::cos(delta);
  const Eigen::Vector3d axis_point(ring.axis_x_m, 0.0, ring.axis_z_m);
  const calib::Pose pose = calib::Pose::FromRt(cameras[0].rt_cam_from_world);
  calib::Pose turned;
  turned.rotation = pose.rotation * q.transpose();
  turned.translation = pose.rotation * (axis_point - q.transpose() * axis_point) + pose.translation;
  calib::CameraModel out = cameras[0];
  out.name = fmt::format("novel_{:.2f}", angle_rad * 180.0 / M_PI);
  out.rt_cam_from_world = turned.ToRt();
  return out;
}

std::string NovelViewOptions::Check() const {
  if (count < 1 || count > 3600)
    return fmt::format("novel_views.count = {}, expected in [1, 3600]", count);
  if (!(weight >= 0.0 && weight <= 1e6))
    return fmt::format("novel_views.weight = {}, expected in [0, 1e6]", weight);
  return synthesis.Check();
}

NovelViewSet MakeNovelViews(const std::vector<calib::CameraModel>& cameras,
                            const OrthographicRingGeometry& ring,
                            const std::vector<cv::Mat>& images,
                            const std::vector<cv::Mat>& silhouettes,
                            const NovelViewOptions& options) {
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  if (!ring.valid) throw std::invalid_argument("novel views: " + ring.why_not);
  if (images.size() != cameras.size() || silhouettes.size() != cameras.size())
    throw std::invalid_argument("MakeNovelViews: one image and one silhouette per camera");
  std::vector<CapturedView> captured;
  for (std::size_t i = 0; i < cameras.size(); ++i)
    captured.push_back({ring.angles_rad[i], images[i], silhouettes[i]});
  std::vector<double> targets;
  for (int k = 0; k < options.count; ++k) targets.push_back(M_PI * k / options.count);
  NovelViewSet set;
  for (NovelView& v : SynthesizeNovelViews(captured, targets, options.synthesis)) {
    if (v.captured) continue;
    set.cameras.push_back(RingCamera(cameras, ring, v.angle_rad));
    set.angles_rad.push_back(v.angle_rad);
    set.weights.push_back(options.weight * v.confidence);
    set.images.push_back(std::move(v.image));
    set.silhouettes.push_back(std::move(v.silhouette));
  }
  return set;
}

}  // namespace tomofluid::recon
