#include "tomofluid/calib/board_render.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

namespace tomofluid::calib {

namespace {

using Polygon = std::vector<Eigen::Vector2d>;

// Signed area (shoelace).
double Area(const Polygon& polygon) {
  double twice = 0.0;
  for (size_t i = 0, n = polygon.size(); i < n; ++i) {
    const Eigen::Vector2d& a = polygon[i];
    const Eigen::Vector2d& b = polygon[(i + 1) % n];
    twice += a.x() * b.y() - b.x() * a.y();
  }
  return 0.5 * twice;
}

// The part of a convex or simple polygon inside the axis-aligned rectangle {x0, y0, x1, y1}
// (Sutherland-Hodgman, one pass per side).
Polygon Clip(Polygon polygon, const Eigen::Vector4d& rect) {
  for (int side = 0; side < 4 && !polygon.empty(); ++side) {
    const int axis = side % 2;               // 0: x, 1: y
    const double limit = rect[side];         // x0, y0, x1, y1
    const double sign = side < 2 ? 1.0 : -1.0;  // keep coordinate >= x0 / y0, <= x1 / y1
    Polygon out;
    for (size_t i = 0, n = polygon.size(); i < n; ++i) {
      const Eigen::Vector2d& a = polygon[i];
      const Eigen::Vector2d& b = polygon[(i + 1) % n];
      const double da = sign * (a[axis] - limit), db = sign * (b[axis] - limit);
      if (da >= 0) out.push_back(a);
      if ((da >= 0) != (db >= 0)) out.push_back(a + (b - a) * (da / (da - db)));
    }
    polygon.swap(out);
  }
  return polygon;
}

}  // namespace

std::string BoardRenderOptions::Check() const {
  if (supersample < 1) {
    return fmt::format("BoardRenderOptions::supersample = {}, expected >= 1", supersample);
  }
  for (const auto& [name, level] : {std::pair{"black_level", black_level},
                                    std::pair{"white_level", white_level},
                                    std::pair{"background_level", background_level}}) {
    if (!(level >= 0 && level <= 255)) {
      return fmt::format("BoardRenderOptions::{} = {}, expected in [0, 255]", name, level);
    }
  }
  if (!(blur_sigma_px >= 0)) {
    return fmt::format("BoardRenderOptions::blur_sigma_px = {}, expected >= 0", blur_sigma_px);
  }
  if (!(noise_sigma >= 0)) {
    return fmt::format("BoardRenderOptions::noise_sigma = {}, expected >= 0", noise_sigma);
  }
  return {};
}

Pose BoardFacingCamera(const Board& board, double tilt_x_deg, double tilt_y_deg,
                       const Eigen::Vector3d& centre_world) {
  constexpr double kPi = 3.14159265358979323846;
  const Eigen::Matrix3d facing = Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d tilt =
      (Eigen::AngleAxisd(tilt_y_deg * kPi / 180, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(tilt_x_deg * kPi / 180, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  Pose world_from_board;
  world_from_board.rotation = tilt * facing;
  const Eigen::Vector4d e = board.Extent_m();
  const Eigen::Vector3d centre_board(0.5 * (e[0] + e[1]), 0.5 * (e[2] + e[3]), 0.0);
  world_from_board.translation = centre_world - world_from_board.rotation * centre_board;
  return world_from_board;
}

RenderedBoard RenderBoard(const Board& board, const CameraModel& camera,
                          const Pose& world_from_board, const BoardRenderOptions& options) {
  const std::string error = options.Check();
  if (!error.empty()) throw std::runtime_error(error);
  return RenderBoard(board, camera, ComputeRays(camera, 1), world_from_board, options);
}

RenderedBoard RenderBoard(const Board& board, const CameraModel& camera, const RayBundle& rays,
                          const Pose& world_from_board, const BoardRenderOptions& options) {
  const std::string error = options.Check();
  if (!error.empty()) throw std::runtime_error(error);
  const std::string camera_error = camera.Check();
  if (!camera_error.empty()) throw std::runtime_error(camera_error);
  if (rays.width != camera.width || rays.height != camera.height) {
    throw std::runtime_error(fmt::format("camera '{}': rays of {} x {} pixels (expected {} x {})",
                                         camera.name, rays.width, rays.height, camera.width,
                                         camera.height));
  }
  const BoardPattern pattern(board);  // throws for an invalid board
  const Pose board_from_world = world_from_board.Inverse();
  const int w = camera.width, h = camera.height;

  // Board point (x, y) of every pixel centre's ray; NaN where the ray misses the plane or meets
  // the back of the print (the printed face looks along board +z).
  std::vector<Eigen::Vector2d> hit(static_cast<size_t>(w) * h);
  for (size_t i = 0; i < hit.size(); ++i) {
    const Eigen::Vector3d origin(rays.origin[3 * i], rays.origin[3 * i + 1], rays.origin[3 * i + 2]);
    const Eigen::Vector3d dir(rays.direction[3 * i], rays.direction[3 * i + 1],
                              rays.direction[3 * i + 2]);
    const Eigen::Vector3d o = board_from_world * origin;
    const Eigen::Vector3d d = board_from_world.rotation * dir;
    const double t = -o.z() / d.z();
    const bool front = d.z() < 0 && (rays.orthographic || t > 0);
    hit[i] = (front && std::isfinite(t)) ? Eigen::Vector2d(o.x() + t * d.x(), o.y() + t * d.y())
                                         : Eigen::Vector2d(NAN, NAN);
  }

  // Board point at any pixel coordinate: bilinear between the four pixel centres around it
  // (the last cell extrapolates at the imager's right and bottom edges).
  auto board_point = [&](double fu, double fv) {
    const int u0 = std::clamp(static_cast<int>(std::floor(fu)), 0, std::max(0, w - 2));
    const int v0 = std::clamp(static_cast<int>(std::floor(fv)), 0, std::max(0, h - 2));
    const int u1 = std::min(u0 + 1, w - 1), v1 = std::min(v0 + 1, h - 1);
    const double bu = fu - u0, bv = fv - v0;
    return Eigen::Vector2d((1 - bv) * ((1 - bu) * hit[v0 * w + u0] + bu * hit[v0 * w + u1]) +
                           bv * ((1 - bu) * hit[v1 * w + u0] + bu * hit[v1 * w + u1]));
  };
  const int s = options.supersample;
  const double black = options.black_level, white = options.white_level;
  const Eigen::Vector4d extent = board.Extent_m();
  const Eigen::Vector4d extent_rect(extent[0], extent[2], extent[1], extent[3]);
  cv::Mat image(h, w, CV_64F);
  // The level of pixel (u, v) if its whole footprint lies in one region (off the board, white,
  // or inside one black rectangle), else NaN. Exact, not an approximation: the footprint under
  // the piecewise bilinear pixel-to-board map lies in the convex hull of the board points of the
  // 3 x 3 pixel centres around it, so inside their bounding box, and every sub-pixel of a
  // uniform footprint would take that region's level anyway. Most pixels of a board image are
  // uniform; they skip the s x s clipping (measured: the tank rig of rendered_rig.hpp renders
  // 4.4x faster, same images). Pixels on the imager border, where board_point extrapolates,
  // always take the full path.
  auto UniformLevel = [&](int u, int v, std::vector<int>* near) {
    if (u == 0 || v == 0 || u == w - 1 || v == h - 1) return double(NAN);
    Eigen::Vector4d box(INFINITY, INFINITY, -INFINITY, -INFINITY);  // x0, y0, x1, y1
    for (int dv = -1; dv <= 1; ++dv) {
      for (int du = -1; du <= 1; ++du) {
        const Eigen::Vector2d& p = hit[(v + dv) * w + (u + du)];
        if (!p.allFinite()) return double(NAN);
        box = Eigen::Vector4d(std::min(box[0], p.x()), std::min(box[1], p.y()),
                              std::max(box[2], p.x()), std::max(box[3], p.y()));
      }
    }
    if (box[2] <= extent_rect[0] || box[0] >= extent_rect[2] || box[3] <= extent_rect[1] ||
        box[1] >= extent_rect[3]) {
      return options.background_level;
    }
    if (box[0] < extent_rect[0] || box[2] > extent_rect[2] || box[1] < extent_rect[1] ||
        box[3] > extent_rect[3]) {
      return double(NAN);  // across the board's edge
    }
    near->clear();
    pattern.BlackRectsNear(box[0], box[1], box[2], box[3], near);
    for (int i : *near) {
      const Eigen::Vector4d& r = pattern.BlackRects()[i];
      if (r[0] >= box[2] || r[2] <= box[0] || r[1] >= box[3] || r[3] <= box[1]) continue;
      const bool inside = r[0] <= box[0] && r[2] >= box[2] && r[1] <= box[1] && r[3] >= box[3];
      return inside ? black : double(NAN);
    }
    return white;
  };
  auto render_rows = [&](int first, int step) {
    std::vector<int> near;
    for (int v = first; v < h; v += step) {
      for (int u = 0; u < w; ++u) {
        const double level = UniformLevel(u, v, &near);
        if (!std::isnan(level)) {
          image.at<double>(v, u) = level;
          continue;
        }
        double sum = 0.0;
        // Each of the s x s sub-pixels is a quadrilateral on the board (its corners mapped
        // through the rays); its value is the exact area fraction of black, white and
        // background in it.
        for (int sv = 0; sv < s; ++sv) {
          for (int su = 0; su < s; ++su) {
            const double u0 = u - 0.5 + double(su) / s, u1 = u - 0.5 + double(su + 1) / s;
            const double v0 = v - 0.5 + double(sv) / s, v1 = v - 0.5 + double(sv + 1) / s;
            const Polygon quad = {board_point(u0, v0), board_point(u1, v0), board_point(u1, v1),
                                  board_point(u0, v1)};
            bool finite = true;
            for (const Eigen::Vector2d& p : quad) finite = finite && p.allFinite();
            const double area = finite ? std::abs(Area(quad)) : 0.0;
            if (!(area > 0)) {
              sum += options.background_level;
              continue;
            }
            const double on_board = std::abs(Area(Clip(quad, extent_rect)));
            double black_area = 0.0;
            Eigen::Vector4d box(quad[0].x(), quad[0].y(), quad[0].x(), quad[0].y());
            for (const Eigen::Vector2d& p : quad) {
              box = Eigen::Vector4d(std::min(box[0], p.x()), std::min(box[1], p.y()),
                                    std::max(box[2], p.x()), std::max(box[3], p.y()));
            }
            near.clear();
            pattern.BlackRectsNear(box[0], box[1], box[2], box[3], &near);
            for (int i : near) {
              const Eigen::Vector4d& r = pattern.BlackRects()[i];
              if (r[0] >= box[2] || r[2] <= box[0] || r[1] >= box[3] || r[3] <= box[1]) continue;
              black_area += std::abs(Area(Clip(quad, r)));
            }
            const double white_area = std::max(0.0, on_board - black_area);
            const double off_board = std::max(0.0, area - on_board);
            sum += (black * black_area + white * white_area + options.background_level * off_board) / area;
          }
        }
        image.at<double>(v, u) = sum / (s * s);
      }
    }
  };
  const int num_threads = static_cast<int>(
      std::clamp<unsigned>(std::thread::hardware_concurrency(), 1u, static_cast<unsigned>(h)));
  std::vector<std::thread> threads;
  for (int t = 1; t < num_threads; ++t) threads.emplace_back(render_rows, t, num_threads);
  render_rows(0, num_threads);  // nothing in render_rows throws
  for (std::thread& thread : threads) thread.join();

  if (options.blur_sigma_px > 0) {
    cv::GaussianBlur(image, image, cv::Size(0, 0), options.blur_sigma_px, options.blur_sigma_px,
                     cv::BORDER_REPLICATE);
  }
  if (options.noise_sigma > 0) {
    std::mt19937_64 generator(options.seed);
    std::normal_distribution<double> noise(0.0, options.noise_sigma);
    for (int v = 0; v < h; ++v) {
      double* row = image.ptr<double>(v);
      for (int u = 0; u < w; ++u) row[u] += noise(generator);
    }
  }
  RenderedBoard rendered;
  image.convertTo(rendered.image, CV_8U);  // rounds and saturates

  // The truth: each corner through the camera model itself, not through the rays.
  const Pose cam_from_board = camera.CamFromWorld() * world_from_board;
  for (int i = 0; i < board.NumTags(); ++i) {
    const int id = board.first_id + i;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d p_board = board.CornerPoint(id, k);
      const Eigen::Vector3d p_cam = cam_from_board * p_board;
      // The printed face must face the camera: the camera centre (or, orthographic, the -z_cam
      // direction) on the board's +z side.
      const Eigen::Vector3d normal_cam = cam_from_board.rotation.col(2);
      const bool faces = camera.IsOrthographic() ? normal_cam.z() < 0 : normal_cam.dot(p_cam) < 0;
      if (!faces) continue;
      Eigen::Vector2d pixel;
      if (!camera.Project(world_from_board * p_board, &pixel)) continue;
      if (pixel.x() < 0 || pixel.y() < 0 || pixel.x() > w - 1 || pixel.y() > h - 1) continue;
      rendered.corners.push_back({id, k, pixel});
    }
  }
  return rendered;
}

}  // namespace tomofluid::calib
