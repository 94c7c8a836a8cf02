#include "tomofluid/calib/camera.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "calib_internal.hpp"
#include "mrcal_c.hpp"

namespace tomofluid::calib {

// ---------------------------------------------------------------------------------------------
// Pose

namespace {

// Below this rotation angle (rad) the Rodrigues coefficients come from their Taylor series. The
// series is truncated after the theta^2 term, so its error is ~theta^4 / 120 < 1e-26 here; the
// closed forms would divide 0 by 0 at theta = 0.
constexpr double kSmallAngle_rad = 1e-6;

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(),  //
      v.z(), 0, -v.x(),   //
      -v.y(), v.x(), 0;
  return m;
}

}  // namespace

Pose Pose::FromRt(const std::array<double, 6>& rt) {
  const Eigen::Vector3d r(rt[0], rt[1], rt[2]);
  const double theta = r.norm();
  // R = I + a [r]x + b [r]x^2 with a = sin(theta) / theta, b = (1 - cos(theta)) / theta^2.
  double a, b;
  if (theta < kSmallAngle_rad) {
    const double theta2 = theta * theta;
    a = 1.0 - theta2 / 6.0;
    b = 0.5 - theta2 / 24.0;
  } else {
    a = std::sin(theta) / theta;
    // 1 - cos(theta) = 2 sin^2(theta / 2) avoids the cancellation of 1 - cos at small angles.
    const double s = std::sin(0.5 * theta) / theta;
    b = 2.0 * s * s;
  }
  const Eigen::Matrix3d k = Skew(r);
  Pose pose;
  pose.rotation = Eigen::Matrix3d::Identity() + a * k + b * (k * k);
  pose.translation = Eigen::Vector3d(rt[3], rt[4], rt[5]);
  return pose;
}

std::array<double, 6> Pose::ToRt() const {
  // Through a unit quaternion: Eigen builds it with Shepperd's method (largest-pivot branch), which
  // stays accurate near theta = pi where the trace formula acos((tr R - 1) / 2) loses all digits
  // and the axis from the antisymmetric part vanishes.
  Eigen::Quaterniond q(rotation);
  q.normalize();
  if (q.w() < 0) q.coeffs() = -q.coeffs();  // the same rotation, with theta in [0, pi]
  const Eigen::Vector3d v = q.vec();        // sin(theta / 2) * axis
  const double n = v.norm();
  // theta = 2 atan2(n, w); r = axis * theta = v * (theta / n), which is 0 / 0 at n = 0. Below
  // the small angle use the series theta / n = (2 / w) (1 - n^2 / (3 w^2)); its truncation
  // error, ~n^4 / 5 relative, is < 1e-25 there.
  const double w = q.w();
  const double scale = n < 0.5 * kSmallAngle_rad ? (2.0 / w) * (1.0 - n * n / (3.0 * w * w))
                                                  : 2.0 * std::atan2(n, w) / n;
  const Eigen::Vector3d r = scale * v;
  return {r.x(), r.y(), r.z(), translation.x(), translation.y(), translation.z()};
}

Pose Pose::Inverse() const {
  Pose inverse;
  inverse.rotation = rotation.transpose();
  inverse.translation = -(inverse.rotation * translation);
  return inverse;
}

Pose Pose::operator*(const Pose& other) const {
  Pose a_from_c;
  a_from_c.rotation = rotation * other.rotation;
  a_from_c.translation = rotation * other.translation + translation;
  return a_from_c;
}

// ---------------------------------------------------------------------------------------------
// Validation

namespace internal {

std::string ParseLensModel(const std::string& name, mrcal_lensmodel_t* lensmodel) {
  static const char* kExpected =
      "expected orthographic or an mrcal lens model name such as LENSMODEL_OPENCV8";
  if (name.empty()) return fmt::format("empty ({})", kExpected);
  if (mrcal_lensmodel_type_from_name(name.c_str()) < 0) {
    return fmt::format("'{}' is not a lens model ({})", name, kExpected);
  }
  if (!mrcal_lensmodel_from_name(lensmodel, name.c_str())) {
    // A known model whose configuration is missing or unreadable. The unconfigured name shows
    // the fields with "..." placeholders.
    mrcal_lensmodel_t type_only{};
    type_only.type = mrcal_lensmodel_type_from_name(name.c_str());
    return fmt::format("'{}': missing or unreadable configuration (expected {})", name,
                       mrcal_lensmodel_name_unconfigured(&type_only));
  }
  if (!mrcal_lensmodel_metadata(lensmodel).has_gradients) {
    // mrcal_unproject() needs the gradients; today only CAHVORE lacks them.
    return fmt::format("'{}': not supported (expected a model that mrcal can unproject)", name);
  }
  if (lensmodel->type == MRCAL_LENSMODEL_SPLINED_STEREOGRAPHIC) {
    const auto& config = lensmodel->LENSMODEL_SPLINED_STEREOGRAPHIC__config;
    if (config.order != 2 && config.order != 3) {
      return fmt::format("'{}': order={} (expected 2 or 3)", name, config.order);
    }
    // A spline of order k needs k + 1 knots per patch; mrcal aborts with fewer.
    if (config.Nx < config.order + 1 || config.Ny < config.order + 1) {
      return fmt::format("'{}': Nx={} Ny={} (expected both >= {} for order={})", name, config.Nx,
                         config.Ny, config.order + 1, config.order);
    }
    // The knot spacing divides by tan(fov_x / 4): 0 gives infinite spacing, 360 a pole.
    if (config.fov_x_deg == 0 || config.fov_x_deg >= 360) {
      return fmt::format("'{}': fov_x_deg={} (expected 1 to 359)", name, config.fov_x_deg);
    }
  }
  return {};
}

std::optional<FieldError> CheckCameraFields(const CameraModel& camera) {
  if (camera.width <= 0 || camera.height <= 0) {
    return FieldError{"imagersize",
                      fmt::format("[{}, {}] (expected [width, height], both > 0)", camera.width,
                                  camera.height)};
  }
  size_t num_params = 4;
  bool has_core = true;  // intrinsics start with fx, fy, cx, cy (or the orthographic analogue)
  if (camera.IsOrthographic()) {
    // 4 to 6: the optional radial terms k1, k2.
    if (camera.intrinsics.size() < 4 || camera.intrinsics.size() > 6) {
      return FieldError{"intrinsics",
                        fmt::format("{} values (expected 4 to 6 for orthographic: px_per_m_x, "
                                    "px_per_m_y, cx, cy, then optional k1, k2)",
                                    camera.intrinsics.size())};
    }
    num_params = camera.intrinsics.size();
  } else {
    mrcal_lensmodel_t lensmodel;
    std::string error = ParseLensModel(camera.lensmodel, &lensmodel);
    if (!error.empty()) return FieldError{"model", std::move(error)};
    num_params = static_cast<size_t>(mrcal_lensmodel_num_params(&lensmodel));
    has_core = mrcal_lensmodel_metadata(&lensmodel).has_core;
  }
  if (camera.intrinsics.size() != num_params) {
    return FieldError{"intrinsics", fmt::format("{} values (expected {} for {})",
                                                camera.intrinsics.size(), num_params,
                                                camera.lensmodel)};
  }
  for (size_t i = 0; i < camera.intrinsics.size(); ++i) {
    if (!std::isfinite(camera.intrinsics[i])) {
      return FieldError{fmt::format("intrinsics[{}]", i),
                        fmt::format("{} (expected a finite number)", camera.intrinsics[i])};
    }
  }
  // Both the orthographic model and mrcal's unprojection divide by the focal terms.
  if (has_core) {
    for (size_t i = 0; i < 2; ++i) {
      if (camera.intrinsics[i] == 0.0) {
        return FieldError{fmt::format("intrinsics[{}]", i),
                          camera.IsOrthographic() ? "0 (expected non-zero pixels per metre)"
                                                  : "0 (expected a non-zero focal length)"};
      }
    }
  }
  for (size_t i = 0; i < camera.rt_cam_from_world.size(); ++i) {
    if (!std::isfinite(camera.rt_cam_from_world[i])) {
      return FieldError{fmt::format("rt_cam_from_world[{}]", i),
                        fmt::format("{} (expected a finite number)", camera.rt_cam_from_world[i])};
    }
  }
  return std::nullopt;
}

double OrthographicRadialFactor(double rho2, const std::vector<double>& intrinsics) {
  const double k1 = intrinsics.size() > 4 ? intrinsics[4] : 0.0;
  const double k2 = intrinsics.size() > 5 ? intrinsics[5] : 0.0;
  return 1.0 + rho2 * (k1 + rho2 * k2);
}

Eigen::Vector2d UndistortOrthographic(const Eigen::Vector2d& pixel,
                                      const std::vector<double>& intrinsics) {
  const Eigen::Vector2d d((pixel.x() - intrinsics[2]) / intrinsics[0],
                          (pixel.y() - intrinsics[3]) / intrinsics[1]);
  if (intrinsics.size() <= 4) return d;
  // |d| = rho g(rho^2): Newton on f(rho) = rho (1 + k1 rho^2 + k2 rho^4) - |d| from rho = |d|.
  const double k1 = intrinsics[4];
  const double k2 = intrinsics.size() > 5 ? intrinsics[5] : 0.0;
  const double target = d.norm();
  if (target == 0.0) return d;
  double rho = target;
  for (int iteration = 0; iteration < 50; ++iteration) {
    const double r2 = rho * rho;
    const double f = rho * (1.0 + r2 * (k1 + r2 * k2)) - target;
    const double df = 1.0 + r2 * (3.0 * k1 + 5.0 * r2 * k2);
    // Past the fold of the polynomial (df <= 0) the distortion has no inverse.
    if (!(df > 0)) return Eigen::Vector2d::Constant(NAN);
    const double step = f / df;
    rho -= step;
    if (std::abs(step) <= 1e-15 * std::max(1.0, rho)) break;
  }
  const double r2 = rho * rho;
  if (!(rho >= 0) || !(1.0 + r2 * (3.0 * k1 + 5.0 * r2 * k2) > 0)) {
    return Eigen::Vector2d::Constant(NAN);
  }
  return d * (rho / target);
}

std::string FormatDouble(double value) {
  std::string text = fmt::format("{}", value);
  if (std::isfinite(value) && text.find_first_of(".eE") == std::string::npos) text += ".0";
  return text;
}

}  // namespace internal

std::string CameraModel::Check() const {
  const auto error = internal::CheckCameraFields(*this);
  if (!error) return {};
  return fmt::format("camera '{}': {}: {}", name, error->key, error->message);
}

// ---------------------------------------------------------------------------------------------
// Projection

namespace {

// A CameraModel checked and parsed once, for a batch of projections or unprojections. Borrows
// `camera` for its lifetime. Read-only after construction, so threads may share one.
class PreparedCamera {
 public:
  explicit PreparedCamera(const CameraModel& camera)
      : camera_(camera), cam_from_world_(camera.CamFromWorld()) {
    // Check() before any mrcal call: a wrong intrinsics count would make mrcal read out of
    // bounds, and a bad spline configuration makes it abort.
    const std::string error = camera.Check();
    if (!error.empty()) throw std::runtime_error(error);
    world_from_cam_ = cam_from_world_.Inverse();
    if (camera.IsOrthographic()) return;
    internal::ParseLensModel(camera.lensmodel, &lensmodel_);
    can_project_behind_camera_ = mrcal_lensmodel_metadata(&lensmodel_).can_project_behind_camera;
    if (lensmodel_.type == MRCAL_LENSMODEL_SPLINED_STEREOGRAPHIC) {
      // Outside its knot grid a splined model extrapolates a polynomial that soon flies off (see
      // mrcal_project()); those pixels are not imaged, so treat the region as the domain.
      const auto& config = lensmodel_.LENSMODEL_SPLINED_STEREOGRAPHIC__config;
      std::vector<double> ux(config.Nx), uy(config.Ny);
      mrcal_knots_for_splined_models(ux.data(), uy.data(), &lensmodel_);
      spline_u_max_ = {ux.back(), uy.back()};  // knots are symmetric about 0
      has_spline_domain_ = true;
    }
  }

  const Pose& cam_from_world() const { return cam_from_world_; }
  const Pose& world_from_cam() const { return world_from_cam_; }
  const mrcal_lensmodel_t& lensmodel() const { return lensmodel_; }

  // Whether a camera-frame point lies where the lens model is defined (perspective only).
  bool InDomain(const Eigen::Vector3d& p_cam) const {
    if (!p_cam.allFinite()) return false;
    const double norm = p_cam.norm();
    if (norm == 0.0) return false;  // the centre of projection has no direction
    if (!can_project_behind_camera_ && p_cam.z() <= 0.0) return false;
    if (has_spline_domain_) {
      // The spline is a function of the stereographic projection u = 2 tan(th / 2) * p_xy / |p_xy|
      // = 2 p_xy / (|p| + z), undefined straight behind the camera (|p| + z = 0).
      const double denominator = norm + p_cam.z();
      if (denominator <= 0.0) return false;
      const double ux = 2.0 * p_cam.x() / denominator;
      const double uy = 2.0 * p_cam.y() / denominator;
      if (std::abs(ux) > spline_u_max_[0] || std::abs(uy) > spline_u_max_[1]) return false;
    }
    return true;
  }

  // Camera-frame point -> pixel, orthographic model.
  Eigen::Vector2d ProjectOrthographic(const Eigen::Vector3d& p_cam) const {
    const std::vector<double>& k = camera_.intrinsics;
    const double g = internal::OrthographicRadialFactor(
        p_cam.x() * p_cam.x() + p_cam.y() * p_cam.y(), k);
    return {k[0] * p_cam.x() * g + k[2], k[1] * p_cam.y() * g + k[3]};
  }

  // Unprojects n pixels into camera-frame unit vectors (NaN where mrcal could not unproject).
  void UnprojectPerspective(const mrcal_point2_t* q, int n, mrcal_point3_t* v) const {
    if (!mrcal_unproject(v, q, n, &lensmodel_, camera_.intrinsics.data())) {
      // Only for models Check() rejects; keep the contract (NaN = failed) anyway.
      std::fill(v, v + n, mrcal_point3_t{{NAN, NAN, NAN}});
      return;
    }
    for (int i = 0; i < n; ++i) {
      Eigen::Map<Eigen::Vector3d> d(v[i].xyz);
      const double norm = d.norm();
      // mrcal marks a failed unprojection with NaN; a zero vector would be just as unusable.
      if (!std::isfinite(norm) || norm == 0.0) {
        d.setConstant(NAN);
      } else {
        d /= norm;
      }
    }
  }

 private:
  const CameraModel& camera_;
  Pose cam_from_world_;
  Pose world_from_cam_;
  mrcal_lensmodel_t lensmodel_{};
  bool can_project_behind_camera_ = false;
  bool has_spline_domain_ = false;
  std::array<double, 2> spline_u_max_{0, 0};
};

}  // namespace

bool CameraModel::Project(const Eigen::Vector3d& p_world, Eigen::Vector2d* pixel) const {
  const PreparedCamera prepared(*this);
  const Eigen::Vector3d p_cam = prepared.cam_from_world() * p_world;
  if (IsOrthographic()) {
    if (!p_cam.allFinite()) return false;
    *pixel = prepared.ProjectOrthographic(p_cam);
    return true;
  }
  if (!prepared.InDomain(p_cam)) return false;
  const mrcal_point3_t p{{p_cam.x(), p_cam.y(), p_cam.z()}};
  mrcal_point2_t q;
  if (!mrcal_project(&q, nullptr, nullptr, &p, 1, &prepared.lensmodel(), intrinsics.data())) {
    return false;
  }
  if (!std::isfinite(q.x) || !std::isfinite(q.y)) return false;
  *pixel = {q.x, q.y};
  return true;
}

void CameraModel::ProjectMany(const double* p_world, int n, double* pixels) const {
  if (n <= 0) return;
  const PreparedCamera prepared(*this);
  const Pose& cam_from_world = prepared.cam_from_world();
  if (IsOrthographic()) {
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d p_cam = cam_from_world * Eigen::Vector3d(p_world + 3 * i);
      const Eigen::Vector2d q =
          p_cam.allFinite() ? prepared.ProjectOrthographic(p_cam) : Eigen::Vector2d(NAN, NAN);
      pixels[2 * i] = q.x();
      pixels[2 * i + 1] = q.y();
    }
    return;
  }
  // One mrcal_project() call for the whole batch, then blank out what is not imaged.
  std::vector<mrcal_point3_t> p_cam(n);
  std::vector<char> valid(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p = cam_from_world * Eigen::Vector3d(p_world + 3 * i);
    valid[i] = prepared.InDomain(p);
    // A harmless stand-in keeps mrcal away from NaN and the singular directions.
    p_cam[i] = valid[i] ? mrcal_point3_t{{p.x(), p.y(), p.z()}} : mrcal_point3_t{{0, 0, 1}};
  }
  auto* q = reinterpret_cast<mrcal_point2_t*>(pixels);  // two packed doubles, like mrcal's type
  static_assert(sizeof(mrcal_point2_t) == 2 * sizeof(double));
  const bool ok = mrcal_project(q, nullptr, nullptr, p_cam.data(), n, &prepared.lensmodel(),
                                intrinsics.data());
  for (int i = 0; i < n; ++i) {
    if (!ok || !valid[i] || !std::isfinite(q[i].x) || !std::isfinite(q[i].y)) {
      pixels[2 * i] = NAN;
      pixels[2 * i + 1] = NAN;
    }
  }
}

Ray CameraModel::Unproject(const Eigen::Vector2d& pixel) const {
  const PreparedCamera prepared(*this);
  const Pose& world_from_cam = prepared.world_from_cam();
  if (!pixel.allFinite()) {
    throw std::runtime_error(fmt::format("camera '{}': cannot unproject pixel ({}, {})", name,
                                         pixel.x(), pixel.y()));
  }
  Ray ray;
  if (IsOrthographic()) {
    const Eigen::Vector2d xy = internal::UndistortOrthographic(pixel, intrinsics);
    if (!xy.allFinite()) {
      throw std::runtime_error(fmt::format("camera '{}': the orthographic distortion cannot be "
                                           "inverted at pixel ({}, {})",
                                           name, pixel.x(), pixel.y()));
    }
    const Eigen::Vector3d origin_cam(xy.x(), xy.y(), 0.0);
    ray.origin = world_from_cam * origin_cam;
    ray.direction = world_from_cam.rotation.col(2);  // camera +z in world
    return ray;
  }
  const mrcal_point2_t q{{pixel.x(), pixel.y()}};
  mrcal_point3_t v;
  prepared.UnprojectPerspective(&q, 1, &v);
  const Eigen::Vector3d direction_cam(v.x, v.y, v.z);
  if (!direction_cam.allFinite()) {
    throw std::runtime_error(fmt::format("camera '{}': {} cannot unproject pixel ({}, {})", name,
                                         lensmodel, pixel.x(), pixel.y()));
  }
  ray.origin = world_from_cam.translation;
  ray.direction = (world_from_cam.rotation * direction_cam).normalized();
  return ray;
}

Eigen::Vector3d CameraModel::CentreInWorld() const {
  // The camera frame's origin in world: -R^T t. For orthographic cameras this is the point on
  // the ray plane (z_cam = 0) that the optical axis passes through.
  const Pose cam_from_world = CamFromWorld();
  return -(cam_from_world.rotation.transpose() * cam_from_world.translation);
}

// ---------------------------------------------------------------------------------------------
// Ray bundles

RayBundle ComputeRays(const CameraModel& camera, int supersample) {
  if (supersample < 1) {
    throw std::runtime_error(fmt::format("camera '{}': supersample = {} (expected >= 1)",
                                         camera.name, supersample));
  }
  const PreparedCamera prepared(camera);
  const Pose& world_from_cam = prepared.world_from_cam();

  RayBundle bundle;
  bundle.width = camera.width * supersample;
  bundle.height = camera.height * supersample;
  bundle.orthographic = camera.IsOrthographic();
  const size_t count = static_cast<size_t>(bundle.width) * bundle.height;
  bundle.origin.resize(3 * count);
  bundle.direction.resize(3 * count);

  // Sub-pixel (U, V) of the sub-grid sits at pixel coordinate ((U + 0.5) / s - 0.5, ...): the s
  // samples of a pixel are centred on it, and s = 1 gives the pixel centres themselves.
  const double s = supersample;
  auto pixel_coordinate = [s](int index) { return (index + 0.5) / s - 0.5; };

  const Eigen::Vector3d centre = world_from_cam.translation;
  auto store = [&bundle](size_t i, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
    for (int k = 0; k < 3; ++k) {
      bundle.origin[3 * i + k] = static_cast<float>(origin[k]);
      bundle.direction[3 * i + k] = static_cast<float>(dir[k]);
    }
  };

  if (bundle.orthographic) {
    const Eigen::Vector3d direction = world_from_cam.rotation.col(2);
    const Eigen::Vector3d nan = Eigen::Vector3d::Constant(NAN);
    for (int v = 0; v < bundle.height; ++v) {
      for (int u = 0; u < bundle.width; ++u) {
        const Eigen::Vector2d xy = internal::UndistortOrthographic(
            Eigen::Vector2d(pixel_coordinate(u), pixel_coordinate(v)), camera.intrinsics);
        const size_t i = static_cast<size_t>(v) * bundle.width + u;
        if (!xy.allFinite()) {
          store(i, nan, nan);
          continue;
        }
        store(i, world_from_cam * Eigen::Vector3d(xy.x(), xy.y(), 0.0), direction);
      }
    }
    return bundle;
  }

  // mrcal_unproject() is an iterative solve per pixel (except for pinhole and stereographic), so
  // rows are shared out over plain threads; calib does not link OpenMP. Each thread unprojects
  // whole rows in one batched call. A pixel mrcal cannot unproject (beyond the fold of a strong
  // distortion polynomial, say) gets a NaN ray that the projector skips, rather than failing the
  // whole camera; the count is logged. Exceptions must not escape a thread: they are recorded and
  // rethrown after the join.
  const int num_threads = static_cast<int>(
      std::clamp<unsigned>(std::thread::hardware_concurrency(), 1u,
                           static_cast<unsigned>(bundle.height)));
  std::vector<std::string> errors(num_threads);
  std::vector<size_t> failed(num_threads, 0);
  auto work = [&](int thread_index) {
    std::vector<mrcal_point2_t> q(bundle.width);
    std::vector<mrcal_point3_t> d(bundle.width);
    const Eigen::Vector3d nan = Eigen::Vector3d::Constant(NAN);
    for (int v = thread_index; v < bundle.height; v += num_threads) {
      for (int u = 0; u < bundle.width; ++u) q[u] = {{pixel_coordinate(u), pixel_coordinate(v)}};
      prepared.UnprojectPerspective(q.data(), bundle.width, d.data());
      for (int u = 0; u < bundle.width; ++u) {
        const size_t i = static_cast<size_t>(v) * bundle.width + u;
        const Eigen::Vector3d direction_cam(d[u].x, d[u].y, d[u].z);
        if (!direction_cam.allFinite()) {
          ++failed[thread_index];
          store(i, nan, nan);
          continue;
        }
        store(i, centre, (world_from_cam.rotation * direction_cam).normalized());
      }
    }
  };
  auto guarded_work = [&](int thread_index) {
    try {
      work(thread_index);
    } catch (const std::exception& e) {  // e.g. bad_alloc; must not reach std::terminate
      errors[thread_index] = e.what();
    }
  };
  std::vector<std::thread> threads;
  threads.reserve(num_threads - 1);
  for (int t = 1; t < num_threads; ++t) threads.emplace_back(guarded_work, t);
  guarded_work(0);
  for (std::thread& thread : threads) thread.join();
  for (const std::string& error : errors) {
    if (!error.empty()) throw std::runtime_error(error);
  }
  size_t total_failed = 0;
  for (const size_t n : failed) total_failed += n;
  if (total_failed > 0) {
    spdlog::warn("camera '{}': {} cannot unproject {} of {} pixel rays; they are NaN", camera.name,
                 camera.lensmodel, total_failed, count);
  }
  return bundle;
}

}  // namespace tomofluid::calib
