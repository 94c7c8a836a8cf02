#include "tomofluid/recon/novel_views.hpp"

#include <cmath>
#include <stdexcept>

#include <Eigen/Dense>
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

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

VirtualOrthographicRig MakeVirtualOrthographicRig(const std::vector<calib::CameraModel>& cameras,
                                                  const Grid& grid) {
  if (cameras.size() < 2)
    throw std::invalid_argument("virtual orthographic views: need two cameras or more");
  const Eigen::Vector3d centre = 0.5 * (grid.origin_m + grid.MaxCorner());
  const double extent_x = grid.nx * grid.voxel_size_m, extent_z = grid.nz * grid.voxel_size_m;
  // One pixel per voxel; the width covers the box's diagonal in x/z (any angle), odd sizes put
  // the axis on a pixel centre.
  const int width =
      2 * int(std::ceil(0.5 * std::hypot(extent_x, extent_z) / grid.voxel_size_m)) + 1;
  const int height = grid.ny;
  const double f = 1.0 / grid.voxel_size_m;
  VirtualOrthographicRig rig;
  for (const calib::CameraModel& c : cameras) {
    const Eigen::Vector3d optical_axis = c.CamFromWorld().rotation.row(2).transpose();
    if (std::abs(optical_axis.y()) > std::sin(30.0 * M_PI / 180.0))
      throw std::invalid_argument(fmt::format(
          "virtual orthographic views: camera '{}' looks {:.1f} degrees off the horizontal "
          "(at most 30)", c.name, std::asin(std::abs(optical_axis.y())) * 180.0 / M_PI));
    Eigen::Vector3d d = centre - c.CentreInWorld();
    if (c.IsOrthographic()) d = optical_axis;
    d.y() = 0.0;
    if (d.norm() < 1e-9)
      throw std::invalid_argument(fmt::format(
          "virtual orthographic views: camera '{}' sits on the rotation axis", c.name));
    d.normalize();
    Eigen::Matrix3d r;
    r.row(2) = d.transpose();
    r.row(1) = Eigen::RowVector3d(0, -1, 0);
    r.row(0) = r.row(1).cross(r.row(2));
    calib::Pose pose;
    pose.rotation = r;
    // The axis point (centre) maps to camera x = y = 0, the box in front of the camera.
    pose.translation =
        -r * centre + Eigen::Vector3d(0, 0, grid.voxel_size_m * (grid.nx + grid.ny + grid.nz));
    calib::CameraModel v;
    v.name = "virtual_" + c.name;
    v.lensmodel = calib::kOrthographic;
    v.width = width;
    v.height = height;
    v.intrinsics = {f, f, 0.5 * (width - 1), 0.5 * (height - 1)};
    v.rt_cam_from_world = pose.ToRt();
    cv::Mat map(height, width, CV_32FC2), scale(height, width, CV_32F, cv::Scalar(0));
    const Eigen::Vector3d eye = c.CentreInWorld();
    for (int row = 0; row < height; ++row)
      for (int col = 0; col < width; ++col) {
        const Eigen::Vector3d q =
            centre + r.transpose() * Eigen::Vector3d((col - v.intrinsics[2]) / f,
                                                     (row - v.intrinsics[3]) / f, 0.0);
        Eigen::Vector2d px;
        cv::Vec2f& m = map.at<cv::Vec2f>(row, col);
        m = cv::Vec2f(-1.0f, -1.0f);
        if (!c.Project(q, &px) || !(px.x() >= 0.0 && px.y() >= 0.0 && px.x() <= c.width - 1 &&
                                    px.y() <= c.height - 1))
          continue;
        m = cv::Vec2f(float(px.x()), float(px.y()));
        const Eigen::Vector3d ray = c.IsOrthographic() ? optical_axis : (q - eye).normalized();
        const double cosine = std::abs(ray.dot(d));
        scale.at<float>(row, col) = float(cosine);
        rig.max_obliquity_deg =
            std::max(rig.max_obliquity_deg, std::acos(std::min(cosine, 1.0)) * 180.0 / M_PI);
      }
    rig.cameras.push_back(std::move(v));
    rig.maps.push_back(map);
    rig.path_scale.push_back(scale);
  }
  rig.ring = DetectOrthographicRing(rig.cameras);
  if (!rig.ring.valid)
    throw std::invalid_argument("virtual orthographic views: " + rig.ring.why_not);
  return rig;
}

cv::Mat ToVirtualView(const VirtualOrthographicRig& rig, int camera, const cv::Mat& image) {
  if (camera < 0 || camera >= int(rig.maps.size()))
    throw std::invalid_argument(fmt::format("ToVirtualView: no camera {}", camera));
  if (image.type() != CV_32FC1 || image.empty())
    throw std::invalid_argument("ToVirtualView: the image must be a non-empty CV_32F image");
  cv::Mat out;
  cv::remap(image, out, rig.maps[camera], cv::noArray(), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
            cv::Scalar(0));
  return out.mul(rig.path_scale[camera]);
}

std::string NovelViewOptions::Check() const {
  if (count < 1 || count > 3600)
    return fmt::format("novel_views.count = {}, expected in [1, 3600]", count);
  if (!(weight >= 0.0 && weight <= 1e6))
    return fmt::format("novel_views.weight = {}, expected in [0, 1e6]", weight);
  // The two synthesis fields a config sets are named by their YAML keys; the sigma is given in
  // degrees there.
  if (synthesis.flow.pyramid_levels < 1)
    return fmt::format("novel_views.flow_levels = {}, expected >= 1",
                       synthesis.flow.pyramid_levels);
  const double sigma_deg = synthesis.confidence_sigma_rad * 180.0 / M_PI;
  if (!(sigma_deg > 0.0 && std::isfinite(sigma_deg)))
    return fmt::format("novel_views.confidence_sigma_deg = {}, expected finite and > 0",
                       sigma_deg);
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
