#include "tomofluid/recon/projector.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>
#include <omp.h>

#include "projector/projector_simd.hpp"

namespace tomofluid::recon {

std::string ProjectorOptions::Check() const {
  if (!(step_voxels > 0.0 && step_voxels <= 4.0))
    return fmt::format("ProjectorOptions::step_voxels = {}, expected in (0, 4]", step_voxels);
  if (supersample < 1 || supersample > 16)
    return fmt::format("ProjectorOptions::supersample = {}, expected in [1, 16]", supersample);
  if (pixel_binning < 0 || pixel_binning > 64)
    return fmt::format("ProjectorOptions::pixel_binning = {}, expected in [0, 64] (0: automatic)",
                       pixel_binning);
  return {};
}

namespace {

// Clips origin + t * dir against the box [lo, hi] (per axis). Returns false if it misses.
bool ClipRay(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& lo,
             const Eigen::Vector3d& hi, double t_lower, double* t0, double* t1) {
  double tmin = t_lower, tmax = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-15) {
      if (o[a] <= lo[a] || o[a] >= hi[a]) return false;
      continue;
    }
    double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    tmin = std::max(tmin, ta);
    tmax = std::min(tmax, tb);
  }
  if (!(tmax > tmin)) return false;
  *t0 = tmin;
  *t1 = tmax;
  return true;
}

// The trilinear stencil of one ray, shared by Forward (gather) and Backward (scatter) so that
// the two use bit-identical sample positions and weights. sz, sy: padded strides of z and y.
template <typename Record>
inline float IntegrateRay(const Record& r, const float* x, std::ptrdiff_t sz, std::ptrdiff_t sy) {
  float gx = r.start[0], gy = r.start[1], gz = r.start[2];
  float acc = 0.0f;
  for (int i = 0; i < r.n; ++i) {
    // Coordinates stay >= 0.5 inside the padded box, so truncation is floor.
    const int ix = int(gx), iy = int(gy), iz = int(gz);
    const float fx = gx - ix, fy = gy - iy, fz = gz - iz;
    const float* c = x + ix + sz * iz + sy * iy;
    const float c00 = c[0] + fx * (c[1] - c[0]);
    const float c01 = c[sz] + fx * (c[sz + 1] - c[sz]);
    const float c10 = c[sy] + fx * (c[sy + 1] - c[sy]);
    const float c11 = c[sy + sz] + fx * (c[sy + sz + 1] - c[sy + sz]);
    const float c0 = c00 + fz * (c01 - c00);  // y = iy
    const float c1 = c10 + fz * (c11 - c10);  // y = iy + 1
    acc += c0 + fy * (c1 - c0);
    gx += r.step[0];
    gy += r.step[1];
    gz += r.step[2];
  }
  return acc;
}

// Rays that stay on one plane of voxel centres (y fixed at an integer padded coordinate: every
// horizontal ray of a rig whose image rows line up with the voxel rows, as on an orthographic
// ring about y) need only the bilinear stencil in x and z: half the loads. With fy = 0 the
// trilinear formula reduces to exactly this, so results do not depend on which kernel ran.
template <typename Record>
inline bool IsPlanar(const Record& r) {
  return r.step[1] == 0.0f && r.start[1] == float(int(r.start[1]));
}

template <typename Record>
inline float IntegrateRayPlanar(const Record& r, const float* x, std::ptrdiff_t sz,
                                std::ptrdiff_t sy) {
  const float* plane = x + sy * int(r.start[1]);
  float gx = r.start[0], gz = r.start[2];
  float acc = 0.0f;
  for (int i = 0; i < r.n; ++i) {
    const int ix = int(gx), iz = int(gz);
    const float fx = gx - ix, fz = gz - iz;
    const float* c = plane + ix + sz * iz;
    const float c0 = c[0] + fx * (c[1] - c[0]);
    const float c1 = c[sz] + fx * (c[sz + 1] - c[sz]);
    acc += c0 + fz * (c1 - c0);
    gx += r.step[0];
    gz += r.step[2];
  }
  return acc;
}

// One sample of a planar ray's scatter at (gx, gz) on plane.
inline void ScatterSamplePlanar(float gx, float gz, float w, float* plane, std::ptrdiff_t sz) {
  const int ix = int(gx), iz = int(gz);
  const float fx = gx - ix, fz = gz - iz;
  float* c = plane + ix + sz * iz;
  const float w1 = w * fz, w0 = w - w1;
  c[0] += w0 - w0 * fx;
  c[1] += w0 * fx;
  c[sz] += w1 - w1 * fx;
  c[sz + 1] += w1 * fx;
}

template <typename Record>
inline void ScatterRayPlanar(const Record& r, float w, float* out, std::ptrdiff_t sz,
                             std::ptrdiff_t sy) {
  float* plane = out + sy * int(r.start[1]);
  float gx = r.start[0], gz = r.start[2];
  for (int i = 0; i < r.n; ++i) {
    ScatterSamplePlanar(gx, gz, w, plane, sz);
    gx += r.step[0];
    gz += r.step[2];
  }
}

// Two planar rays scattered sample by sample in turn: the read-modify-writes of consecutive
// samples of one ray hit neighbouring cells and wait on each other; interleaving a second ray
// gives the core independent work in between. Each ray's samples keep their order.
template <typename Record>
inline void ScatterTwoRaysPlanar(const Record& a, float wa, const Record& b, float wb, float* out,
                                 std::ptrdiff_t sz, std::ptrdiff_t sy) {
  float* plane_a = out + sy * int(a.start[1]);
  float* plane_b = out + sy * int(b.start[1]);
  float ax = a.start[0], az = a.start[2], bx = b.start[0], bz = b.start[2];
  const int n = std::min(a.n, b.n);
  for (int i = 0; i < n; ++i) {
    ScatterSamplePlanar(ax, az, wa, plane_a, sz);
    ScatterSamplePlanar(bx, bz, wb, plane_b, sz);
    ax += a.step[0];
    az += a.step[2];
    bx += b.step[0];
    bz += b.step[2];
  }
  for (int i = n; i < a.n; ++i, ax += a.step[0], az += a.step[2])
    ScatterSamplePlanar(ax, az, wa, plane_a, sz);
  for (int i = n; i < b.n; ++i, bx += b.step[0], bz += b.step[2])
    ScatterSamplePlanar(bx, bz, wb, plane_b, sz);
}

// Adds w times the stencil weights of every sample of ray r into out (the adjoint of
// IntegrateRay: the same positions, the same weights).
template <typename Record>
inline void ScatterRay(const Record& r, float w, float* out, std::ptrdiff_t sz, std::ptrdiff_t sy) {
  float gx = r.start[0], gy = r.start[1], gz = r.start[2];
  for (int i = 0; i < r.n; ++i) {
    const int ix = int(gx), iy = int(gy), iz = int(gz);
    const float fx = gx - ix, fy = gy - iy, fz = gz - iz;
    float* c = out + ix + sz * iz + sy * iy;
    const float w1 = w * fy, w0 = w - w1;
    const float w01 = w0 * fz, w00 = w0 - w01, w11 = w1 * fz, w10 = w1 - w11;
    c[0] += w00 - w00 * fx;
    c[1] += w00 * fx;
    c[sz] += w01 - w01 * fx;
    c[sz + 1] += w01 * fx;
    c[sy] += w10 - w10 * fx;
    c[sy + 1] += w10 * fx;
    c[sy + sz] += w11 - w11 * fx;
    c[sy + sz + 1] += w11 * fx;
    gx += r.step[0];
    gy += r.step[1];
    gz += r.step[2];
  }
}

// One pixel: the mean over its sub-rays (their dt_m carries the 1/sub factor), and its adjoint.
template <typename Record>
inline float IntegratePixel(const Record* rays, int sub, const float* x, std::ptrdiff_t sz,
                            std::ptrdiff_t sy) {
  float pixel = 0.0f;
  for (int k = 0; k < sub; ++k) {
    const Record& r = rays[k];
    pixel += (IsPlanar(r) ? IntegrateRayPlanar(r, x, sz, sy) : IntegrateRay(r, x, sz, sy)) * r.dt_m;
  }
  return pixel;
}

template <typename Record>
inline void ScatterPixel(const Record* rays, int sub, float value, float* out, std::ptrdiff_t sz,
                         std::ptrdiff_t sy) {
  for (int k = 0; k < sub; ++k) {
    const Record& r = rays[k];
    const float w = value * r.dt_m;
    if (w == 0.0f) continue;
    if (IsPlanar(r))
      ScatterRayPlanar(r, w, out, sz, sy);
    else
      ScatterRay(r, w, out, sz, sy);
  }
}

// The padded index range [lo, hi) that ray r's stencils touch (the padded index grows with each
// coordinate, so the corners of the ray's bounding box bound it). n_p: padded sizes.
template <typename Record>
void TouchedRange(const Record& r, const int n_p[3], std::ptrdiff_t sz, std::ptrdiff_t sy,
                  std::size_t* lo, std::size_t* hi) {
  int mn[3], mx[3];
  for (int c = 0; c < 3; ++c) {
    const float a = r.start[c], b = r.start[c] + r.step[c] * float(r.n - 1);
    mn[c] = std::max(0, int(std::floor(std::min(a, b))) - 1);
    mx[c] = std::min(n_p[c] - 1, int(std::floor(std::max(a, b))) + 2);
  }
  if (IsPlanar(r)) mn[1] = mx[1] = int(r.start[1]);  // touches its own plane only
  *lo = std::min(*lo, std::size_t(mn[0] + sz * mn[2] + sy * mn[1]));
  *hi = std::max(*hi, std::size_t(mx[0] + sz * mx[2] + sy * mx[1]) + 1);
}

// Back-projection in parallel without atomics: thread t of nt scatters its share of the rays
// (scatter(t, nt, out), out indexed like the padded volume) after range(t, nt, &lo, &hi) has
// bounded the padded range its stencils touch. When the threads' ranges do not overlap (planar
// rays, one plane per image row, rows split between threads) they scatter straight into the
// output. Otherwise each uses a scratch buffer over its range that lives as long as the OpenMP
// thread does (so repeated calls, as in SART sweeps, do not fault in fresh pages each time), and
// the buffers are summed into the output, each thread taking a share of the range.
template <typename Range, typename Scatter>
void ScatterInParallel(int num_threads, std::vector<float>* padded, Range range, Scatter scatter) {
  std::vector<std::size_t> lo(num_threads), hi(num_threads);
  std::vector<const float*> buffers(num_threads, nullptr);
#pragma omp parallel num_threads(num_threads)
  {
    // The runtime may grant fewer threads than asked; partition by the team actually running.
    const int t = omp_get_thread_num();
    const int nt = omp_get_num_threads();
    std::size_t b_lo = padded->size(), b_hi = 0;
    range(t, nt, &b_lo, &b_hi);
    if (b_hi <= b_lo) b_lo = b_hi = 0;
    lo[t] = b_lo;
    hi[t] = b_hi;
#pragma omp barrier
    bool disjoint = true;
    for (int i = 0; i < nt && disjoint; ++i)
      for (int j = i + 1; j < nt && disjoint; ++j)
        if (lo[i] < hi[j] && lo[j] < hi[i]) disjoint = false;
    static thread_local std::vector<float> scratch;
    if (!disjoint) {
      scratch.assign(b_hi - b_lo, 0.0f);
      buffers[t] = scratch.data();
    }
    scatter(t, nt, disjoint ? padded->data() : scratch.data() - b_lo);
#pragma omp barrier
    std::size_t all_lo = padded->size(), all_hi = 0;
    for (int j = 0; j < nt; ++j)
      if (hi[j] > lo[j]) {
        all_lo = std::min(all_lo, lo[j]);
        all_hi = std::max(all_hi, hi[j]);
      }
    if (!disjoint && all_hi > all_lo) {
      const std::size_t span = all_hi - all_lo;
      const std::size_t r0 = all_lo + span * t / nt;
      const std::size_t r1 = all_lo + span * (t + 1) / nt;
      float* dst = padded->data();
      for (int j = 0; j < nt; ++j) {
        const std::size_t a = std::max(r0, lo[j]), b = std::min(r1, hi[j]);
        const float* src = buffers[j] - lo[j];
        for (std::size_t i = a; i < b; ++i) dst[i] += src[i];
      }
    }
  }
}

}  // namespace

// Internal padded layout: one zero layer on every side, and y slowest:
//   padded index(px, py, pz) = px + nx_p * (pz + nz_p * py),  p = grid index + 1.
// y slowest makes the rays of a block of image rows (which run across a band of heights on a
// tomography rig rotating about y) touch one contiguous stretch of memory, which keeps the
// per-thread back-projection buffers small.
Projector::Projector(const Grid& grid, const std::vector<calib::CameraModel>& cameras,
                     const ProjectorOptions& options)
    : grid_(grid), options_(options) {
  if (const std::string e = grid.Check(); !e.empty()) throw std::invalid_argument(e);
  if (const std::string e = options.Check(); !e.empty()) throw std::invalid_argument(e);
  nx_p_ = grid.nx + 2;
  ny_p_ = grid.ny + 2;
  nz_p_ = grid.nz + 2;
  const double h = grid.voxel_size_m;
  // Box in padded grid coordinates (voxel centre of grid index i sits at i + 1).
  const Eigen::Vector3d lo(0.5, 0.5, 0.5);
  const Eigen::Vector3d hi(grid.nx + 0.5, grid.ny + 0.5, grid.nz + 0.5);
  const int s = options.supersample;
  const double max_step_m = options.step_voxels * h;

  views_.reserve(cameras.size());
  for (const calib::CameraModel& camera : cameras) {
    const calib::RayBundle bundle = calib::ComputeRays(camera, s);
    View view;
    view.width = camera.width;
    view.height = camera.height;
    view.supersample = s;
    const int sub = s * s;
    view.rays.resize(std::size_t(view.width) * view.height * sub);
    const float inv_sub = 1.0f / float(sub);
    int64_t total = 0;
#pragma omp parallel for reduction(+ : total) schedule(static)
    for (int v = 0; v < view.height; ++v) {
      for (int u = 0; u < view.width; ++u) {
        for (int b = 0; b < s; ++b) {
          for (int a = 0; a < s; ++a) {
            const std::size_t src = std::size_t(v * s + b) * (view.width * s) + (u * s + a);
            RayRecord& r = view.rays[(std::size_t(v) * view.width + u) * sub + b * s + a];
            r = RayRecord{{0, 0, 0}, {0, 0, 0}, 0.0f, 0};
            const Eigen::Vector3d o_world(bundle.origin[3 * src], bundle.origin[3 * src + 1],
                                          bundle.origin[3 * src + 2]);
            const Eigen::Vector3d d_world(bundle.direction[3 * src],
                                          bundle.direction[3 * src + 1],
                                          bundle.direction[3 * src + 2]);
            if (!o_world.allFinite() || !d_world.allFinite()) continue;
            // Padded grid coordinates: g = (p - origin) / h + 0.5; t stays in metres.
            const Eigen::Vector3d o = (o_world - grid.origin_m) / h + Eigen::Vector3d::Constant(0.5);
            const Eigen::Vector3d d = d_world / h;
            const double t_lower = bundle.orthographic ? -std::numeric_limits<double>::infinity() : 0.0;
            double t0, t1;
            if (!ClipRay(o, d, lo, hi, t_lower, &t0, &t1)) continue;
            const double length_m = t1 - t0;
            const int n = std::max(1, int(std::ceil(length_m / max_step_m - 1e-9)));
            const double dt = length_m / n;
            const Eigen::Vector3d start = o + (t0 + 0.5 * dt) * d;
            const Eigen::Vector3d step = dt * d;
            for (int c = 0; c < 3; ++c) {
              r.start[c] = float(start[c]);
              r.step[c] = float(step[c]);
            }
            // A ray that drifts less than 1e-4 voxel in y over its length, within 1e-4 voxel of
            // a plane of voxel centres, is put exactly on that plane (the planar kernel).
            const double y_round = std::round(start[1]);
            if (std::abs(step[1]) * n < 1e-4 && std::abs(start[1] - y_round) < 1e-4) {
              r.start[1] = float(y_round);
              r.step[1] = 0.0f;
            }
            r.dt_m = float(dt) * inv_sub;
            r.n = n;
            total += n;
          }
        }
      }
    }
    view.total_samples = total;
    views_.push_back(std::move(view));
  }
  plane_separable_ = BuildPlaneLists();
  BuildBundles();
}

bool Projector::BuildPlaneLists() {
  std::vector<std::vector<int32_t>> plane_of(views_.size());
  for (std::size_t v = 0; v < views_.size(); ++v) {
    const View& vw = views_[v];
    const int sub = vw.supersample * vw.supersample;
    const int num_pixels = vw.width * vw.height;
    plane_of[v].assign(num_pixels, -1);
    for (int p = 0; p < num_pixels; ++p) {
      for (int k = 0; k < sub; ++k) {
        const RayRecord& r = vw.rays[std::size_t(p) * sub + k];
        if (r.n == 0) continue;
        if (!IsPlanar(r)) return false;
        const int py = int(r.start[1]);
        if (py < 1 || py > grid_.ny) return false;
        if (plane_of[v][p] >= 0 && plane_of[v][p] != py) return false;
        plane_of[v][p] = py;
      }
    }
  }
  for (std::size_t v = 0; v < views_.size(); ++v) {
    View& vw = views_[v];
    vw.plane_offsets.assign(ny_p_ + 1, 0);
    for (const int32_t py : plane_of[v])
      if (py >= 0) ++vw.plane_offsets[py + 1];
    for (int py = 0; py < ny_p_; ++py) vw.plane_offsets[py + 1] += vw.plane_offsets[py];
    vw.plane_pixels.resize(vw.plane_offsets[ny_p_]);
    std::vector<int32_t> fill(vw.plane_offsets.begin(), vw.plane_offsets.end() - 1);
    for (int32_t p = 0; p < int32_t(plane_of[v].size()); ++p)
      if (plane_of[v][p] >= 0) vw.plane_pixels[fill[plane_of[v][p]]++] = p;
  }
  return true;
}

Projector::PixelList Projector::PlanePixels(int view, int py) const {
  const View& vw = views_.at(view);
  if (!plane_separable_ || py < 0 || py >= ny_p_)
    throw std::invalid_argument(fmt::format("Projector::PlanePixels: plane {} of view {} "
                                            "(separable: {})", py, view, plane_separable_));
  const int32_t* base = vw.plane_pixels.data();
  return {base + vw.plane_offsets[py], base + vw.plane_offsets[py + 1]};
}

void Projector::BuildBundles() {
  const std::ptrdiff_t sz = nx_p_, sy = std::ptrdiff_t(nx_p_) * nz_p_;
  const int n_p[3] = {nx_p_, ny_p_, nz_p_};
  for (View& vw : views_) {
    const int sub = vw.supersample * vw.supersample;
    // The chunks, each a list of rays (indices into vw.rays) that meet the box.
    std::vector<std::vector<int32_t>> chunks;
    if (plane_separable_) {
      for (int py = 0; py < ny_p_; ++py) {
        chunks.emplace_back();
        for (int32_t k = vw.plane_offsets[py]; k < vw.plane_offsets[py + 1]; ++k)
          if (vw.rays[vw.plane_pixels[k]].n > 0) chunks.back().push_back(vw.plane_pixels[k]);
      }
    } else {
      constexpr std::size_t kChunkRays = 1024;
      const int num_pixels = vw.width * vw.height;
      chunks.emplace_back();
      for (int p = 0; p < num_pixels; ++p) {
        if (chunks.back().size() >= kChunkRays) chunks.emplace_back();
        for (int k = 0; k < sub; ++k)
          if (vw.rays[std::size_t(p) * sub + k].n > 0) chunks.back().push_back(p * sub + k);
      }
    }
    vw.bundles.clear();
    vw.chunk_offsets.assign(1, 0);
    vw.chunk_lo.clear();
    vw.chunk_hi.clear();
    vw.chunk_samples.clear();
    for (const std::vector<int32_t>& rays : chunks) {
      // The chunk's rays in blocks of kBundleLanes * kSpacing; lane j of bundle b of a block is
      // its ray j * kSpacing + b % kSpacing. The lanes of a bundle are rays kSpacing apart, so
      // they share few voxels, and the bundles of a block cover a compact patch of the image
      // (rays of similar length, whose voxels stay in cache from one bundle to the next).
      // Measured against lanes far apart (ray j * B + b of the chunk) and neighbouring rays.
      // Spacing 4 where the rays are not plane-separable (a perspective ring's pixels are finer
      // than the voxels, so rays 2 apart still share voxels): back-projection 2.4x the scalar
      // reference against 1.9-2.2x with spacing 2 (bench_projector --cpu-time, 3 views).
      const std::size_t kSpacing = plane_separable_ ? 2 : 4;
      const std::size_t kBlock = kBundleLanes * kSpacing;
      const std::size_t count = rays.size();
      const std::size_t num_bundles = (count + kBlock - 1) / kBlock * kSpacing;
      std::size_t lo = PaddedSize(), hi = 0;
      int64_t samples = 0;
      for (std::size_t b = 0; b < num_bundles; ++b) {
        RayBundle bundle{};
        bundle.planar = 1;
        for (int j = 0; j < kBundleLanes; ++j) {
          bundle.pixel[j] = -1;
          const std::size_t i = (b / kSpacing) * kBlock + j * kSpacing + b % kSpacing;
          if (i >= count) continue;
          const RayRecord& r = vw.rays[rays[i]];
          bundle.sx[j] = r.start[0], bundle.sy[j] = r.start[1], bundle.sz[j] = r.start[2];
          bundle.dx[j] = r.step[0], bundle.dy[j] = r.step[1], bundle.dz[j] = r.step[2];
          bundle.dt[j] = r.dt_m;
          bundle.n[j] = r.n;
          bundle.pixel[j] = rays[i] / sub;
          bundle.max_n = std::max(bundle.max_n, r.n);
          if (!IsPlanar(r)) bundle.planar = 0;
          TouchedRange(r, n_p, sz, sy, &lo, &hi);
          samples += r.n;
        }
        vw.bundles.push_back(bundle);
      }
      if (hi <= lo) lo = hi = 0;
      vw.chunk_offsets.push_back(int32_t(vw.bundles.size()));
      vw.chunk_lo.push_back(lo);
      vw.chunk_hi.push_back(hi);
      vw.chunk_samples.push_back(samples);
    }
    BuildStacks(&vw);
  }
}

void Projector::BuildStacks(View* vw) const {
  vw->stacks.clear();
  if (!plane_separable_ || vw->supersample != 1) return;
  // Plane by plane, each pixel's ray joins the open stack of its image column (u) if that
  // stack ends on the plane before and has the same x/z geometry, bit for bit; else it opens a
  // new one. Bit equality, not the camera kind, decides: any view whose columns share their
  // geometry across planes gets stacks.
  auto same = [](const RayRecord& a, const RayStack& s) {
    return std::memcmp(&a.start[0], &s.sx, 4) == 0 && std::memcmp(&a.start[2], &s.sz, 4) == 0 &&
           std::memcmp(&a.step[0], &s.dx, 4) == 0 && std::memcmp(&a.step[2], &s.dz, 4) == 0 &&
           std::memcmp(&a.dt_m, &s.dt, 4) == 0 && a.n == s.n;
  };
  std::vector<int32_t> open(vw->width, -1);  // per image column: its open stack, or -1
  int64_t lane_steps = 0;
  for (int py = 0; py < ny_p_; ++py)
    for (int32_t k = vw->plane_offsets[py]; k < vw->plane_offsets[py + 1]; ++k) {
      const int32_t p = vw->plane_pixels[k];
      const RayRecord& r = vw->rays[p];
      if (r.n == 0) continue;
      int32_t& o = open[p % vw->width];
      if (o >= 0) {
        RayStack& s = vw->stacks[o];
        if (s.py0 + s.count == py && s.count < kStackLanes && same(r, s)) {
          s.pixel[s.count++] = p;
          continue;
        }
      }
      RayStack s{};
      s.sx = r.start[0], s.sz = r.start[2], s.dx = r.step[0], s.dz = r.step[2], s.dt = r.dt_m;
      s.n = r.n, s.py0 = py, s.count = 1;
      std::fill(s.pixel, s.pixel + kStackLanes, -1);
      s.pixel[0] = p;
      o = int32_t(vw->stacks.size());
      vw->stacks.push_back(s);
      lane_steps += int64_t(kStackLanes) * r.n;
    }
  // Keep them only where they waste fewer lanes than the bundles do.
  int64_t bundle_steps = 0;
  for (const RayBundle& b : vw->bundles) bundle_steps += int64_t(b.max_n) * kBundleLanes;
  if (lane_steps > bundle_steps) vw->stacks.clear();
}

Projector Projector::TrimmedTo(const std::vector<float>& free_padded) const {
  if (free_padded.size() != PaddedSize())
    throw std::invalid_argument(fmt::format("Projector::TrimmedTo: mask of {} entries, expected {}",
                                            free_padded.size(), PaddedSize()));
  Projector out = *this;
  const std::ptrdiff_t sz = nx_p_, sy = std::ptrdiff_t(nx_p_) * nz_p_;
  const float* f = free_padded.data();
  for (View& vw : out.views_) {
    int64_t total = 0;
#pragma omp parallel for reduction(+ : total) schedule(dynamic, 256)
    for (std::size_t k = 0; k < vw.rays.size(); ++k) {
      RayRecord& r = vw.rays[k];
      const bool planar = IsPlanar(r);
      int first = -1, last = -1;
      float gx = r.start[0], gy = r.start[1], gz = r.start[2];
      for (int i = 0; i < r.n; ++i, gx += r.step[0], gy += r.step[1], gz += r.step[2]) {
        const float* c = f + int(gx) + sz * int(gz) + sy * int(gy);
        bool touches = c[0] != 0.0f || c[1] != 0.0f || c[sz] != 0.0f || c[sz + 1] != 0.0f;
        if (!planar)
          touches = touches || c[sy] != 0.0f || c[sy + 1] != 0.0f || c[sy + sz] != 0.0f ||
                    c[sy + sz + 1] != 0.0f;
        if (!touches) continue;
        if (first < 0) first = i;
        last = i;
      }
      if (first < 0) {
        r.n = 0;
        continue;
      }
      for (int c = 0; c < 3; ++c) r.start[c] += float(first) * r.step[c];
      if (planar) r.start[1] = std::round(r.start[1]);  // stays exactly on its plane
      r.n = last - first + 1;
      total += r.n;
    }
    vw.total_samples = total;
  }
  out.BuildBundles();
  return out;
}

std::string Projector::KernelName() const {
  return options_.simd ? simd::TargetName() : "scalar reference";
}

bool Projector::UsesStacks(int view) const {
  return options_.simd && !views_.at(view).stacks.empty() && simd::HasForwardStacks();
}

double Projector::LaneUtilization(int view) const {
  const View& vw = views_.at(view);
  int64_t steps = 0;
  for (const RayBundle& b : vw.bundles) steps += int64_t(b.max_n) * kBundleLanes;
  return steps > 0 ? double(vw.total_samples) / double(steps) : 1.0;
}

void Projector::ForwardPlane(const float* padded, int view, int py, float* image) const {
  const View& vw = views_.at(view);
  const PixelList list = PlanePixels(view, py);
  for (const int32_t* p = list.begin; p != list.end; ++p) image[*p] = 0.0f;
  const std::ptrdiff_t sz = nx_p_, sy = std::ptrdiff_t(nx_p_) * nz_p_;
  if (options_.simd) {
    const int32_t b0 = vw.chunk_offsets[py], b1 = vw.chunk_offsets[py + 1];
    simd::ForwardBundles(vw.bundles.data() + b0, b1 - b0, padded, sz, sy, image);
    return;
  }
  for (const int32_t* p = list.begin; p != list.end; ++p)
    image[*p] = IntegratePixel(&vw.rays[*p], 1, padded, sz, sy);
}

void Projector::BackwardPlane(const float* image, int view, int py, float* padded) const {
  const View& vw = views_.at(view);
  const PixelList list = PlanePixels(view, py);
  const std::ptrdiff_t sz = nx_p_, sy = std::ptrdiff_t(nx_p_) * nz_p_;
  if (options_.simd) {
    const int32_t b0 = vw.chunk_offsets[py], b1 = vw.chunk_offsets[py + 1];
    simd::BackwardBundles(vw.bundles.data() + b0, b1 - b0, image, sz, sy, padded);
    return;
  }
  // Scalar reference: two rays scattered in turn (the same sums per ray, in another order).
  const std::ptrdiff_t count = list.end - list.begin;
  std::ptrdiff_t k = 0;
  for (; k + 1 < count; k += 2) {
    const int32_t pa = list.begin[k], pb = list.begin[k + 1];
    const RayRecord& a = vw.rays[pa];
    const RayRecord& b = vw.rays[pb];
    const float wa = image[pa] * a.dt_m, wb = image[pb] * b.dt_m;
    if (IsPlanar(a) && IsPlanar(b) && wa != 0.0f && wb != 0.0f) {
      ScatterTwoRaysPlanar(a, wa, b, wb, padded, sz, sy);
    } else {
      if (image[pa] != 0.0f) ScatterPixel(&a, 1, image[pa], padded, sz, sy);
      if (image[pb] != 0.0f) ScatterPixel(&b, 1, image[pb], padded, sz, sy);
    }
  }
  for (; k < count; ++k)
    if (image[list.begin[k]] != 0.0f)
      ScatterPixel(&vw.rays[list.begin[k]], 1, image[list.begin[k]], padded, sz, sy);
}

void Projector::Pad(const Volume& volume, std::vector<float>* padded) const {
  if (!(volume.grid == grid_)) throw std::invalid_argument("Projector::Pad: grid mismatch");
  padded->assign(PaddedSize(), 0.0f);
  for (int iz = 0; iz < grid_.nz; ++iz)
    for (int iy = 0; iy < grid_.ny; ++iy) {
      const float* src = &volume.data[grid_.Index(0, iy, iz)];
      float* dst = padded->data() + 1 + std::size_t(nx_p_) * ((iz + 1) + std::size_t(nz_p_) * (iy + 1));
      std::copy(src, src + grid_.nx, dst);
    }
}

void Projector::Unpad(const std::vector<float>& padded, Volume* volume) const {
  if (!(volume->grid == grid_) || volume->data.size() != grid_.size()) *volume = Volume(grid_);
  for (int iz = 0; iz < grid_.nz; ++iz)
    for (int iy = 0; iy < grid_.ny; ++iy) {
      const float* src = padded.data() + 1 + std::size_t(nx_p_) * ((iz + 1) + std::size_t(nz_p_) * (iy + 1));
      std::copy(src, src + grid_.nx, &volume->data[grid_.Index(0, iy, iz)]);
    }
}

void Projector::ForwardPadded(const std::vector<float>& padded, int view, float* image) const {
  const View& vw = views_.at(view);
  const int sub = vw.supersample * vw.supersample;
  const std::ptrdiff_t sz = nx_p_, sy = std::ptrdiff_t(nx_p_) * nz_p_;
  const float* x = padded.data();
  const int num_pixels = vw.width * vw.height;
  if (!options_.simd) {
#pragma omp parallel for schedule(dynamic, 64)
    for (int p = 0; p < num_pixels; ++p)
      image[p] = IntegratePixel(&vw.rays[std::size_t(p) * sub], sub, x, sz, sy);
    return;
  }
  // Pixels whose rays all miss the box are in no bundle; every chunk holds whole pixels.
  std::fill(image, image + num_pixels, 0.0f);
  if (UsesStacks(view)) {
    constexpr std::size_t kStacksPerTask = 32;
    const std::size_t count = vw.stacks.size();
    const int num_tasks = int((count + kStacksPerTask - 1) / kStacksPerTask);
#pragma omp parallel for schedule(dynamic, 1)
    for (int t = 0; t < num_tasks; ++t) {
      const std::size_t s0 = std::size_t(t) * kStacksPerTask;
      simd::ForwardStacks(vw.stacks.data() + s0, std::min(kStacksPerTask, count - s0), x, sz, sy,
                          image);
    }
    return;
  }
  const int num_chunks = int(vw.chunk_offsets.size()) - 1;
#pragma omp parallel for schedule(dynamic, 1)
  for (int c = 0; c < num_chunks; ++c) {
    const int32_t b0 = vw.chunk_offsets[c], b1 = vw.chunk_offsets[c + 1];
    simd::ForwardBundles(vw.bundles.data() + b0, b1 - b0, x, sz, sy, image);
  }
}

void Projector::BackwardPadded(const float* image, int view, std::vector<float>* padded) const {
  const View& vw = views_.at(view);
  if (padded->size() != PaddedSize()) throw std::invalid_argument("BackwardPadded: size");
  if (!options_.simd) {
    BackwardPaddedScalar(vw, image, padded);
    return;
  }
  const std::ptrdiff_t sz = nx_p_, sy = std::ptrdiff_t(nx_p_) * nz_p_;
  const int num_chunks = int(vw.chunk_offsets.size()) - 1;
  // Thread t takes the chunks [first[t], first[t + 1]), about equal shares of the samples.
  const int num_threads = std::max(1, std::min(omp_get_max_threads(), num_chunks));
  std::vector<int64_t> cumulative(num_chunks + 1, 0);
  for (int c = 0; c < num_chunks; ++c) cumulative[c + 1] = cumulative[c] + vw.chunk_samples[c];
  auto first_chunk = [&](int t, int nt) {
    const int64_t target = cumulative[num_chunks] * t / nt;
    return int(std::lower_bound(cumulative.begin(), cumulative.end(), target) - cumulative.begin());
  };
  ScatterInParallel(
      num_threads, padded,
      [&](int t, int nt, std::size_t* lo, std::size_t* hi) {
        for (int c = first_chunk(t, nt); c < first_chunk(t + 1, nt); ++c)
          if (vw.chunk_hi[c] > vw.chunk_lo[c]) {
            *lo = std::min(*lo, vw.chunk_lo[c]);
            *hi = std::max(*hi, vw.chunk_hi[c]);
          }
      },
      [&](int t, int nt, float* out) {
        const int32_t b0 = vw.chunk_offsets[first_chunk(t, nt)];
        const int32_t b1 = vw.chunk_offsets[first_chunk(t + 1, nt)];
        simd::BackwardBundles(vw.bundles.data() + b0, b1 - b0, image, sz, sy, out);
      });
}

void Projector::BackwardPaddedScalar(const View& vw, const float* image,
                                     std::vector<float>* padded) const {
  const int sub = vw.supersample * vw.supersample;
  const std::ptrdiff_t sz = nx_p_, sy = std::ptrdiff_t(nx_p_) * nz_p_;
  const int n_p[3] = {nx_p_, ny_p_, nz_p_};
  const int num_pixels = vw.width * vw.height;
  const int num_threads = std::max(1, std::min(omp_get_max_threads(), num_pixels));
  // Each thread scatters a contiguous block of pixels.
  auto pixel_range = [&](int t, int nt, int* p0, int* p1) {
    *p0 = int(int64_t(num_pixels) * t / nt);
    *p1 = int(int64_t(num_pixels) * (t + 1) / nt);
  };
  ScatterInParallel(
      num_threads, padded,
      [&](int t, int nt, std::size_t* lo, std::size_t* hi) {
        int p0, p1;
        pixel_range(t, nt, &p0, &p1);
        for (int p = p0; p < p1; ++p)
          for (int k = 0; k < sub; ++k) {
            const RayRecord& r = vw.rays[std::size_t(p) * sub + k];
            if (r.n > 0 && image[p] != 0.0f) TouchedRange(r, n_p, sz, sy, lo, hi);
          }
      },
      [&](int t, int nt, float* out) {
        int p0, p1;
        pixel_range(t, nt, &p0, &p1);
        for (int p = p0; p < p1; ++p)
          if (image[p] != 0.0f)
            ScatterPixel(&vw.rays[std::size_t(p) * sub], sub, image[p], out, sz, sy);
      });
}

cv::Mat Projector::Forward(const Volume& volume, int view) const {
  std::vector<float> padded;
  Pad(volume, &padded);
  cv::Mat image(height(view), width(view), CV_32F);
  ForwardPadded(padded, view, image.ptr<float>());
  return image;
}

void Projector::Backward(const cv::Mat& image, int view, Volume* volume, bool accumulate) const {
  if (image.type() != CV_32F || image.rows != height(view) || image.cols != width(view))
    throw std::invalid_argument(fmt::format(
        "Projector::Backward: image {}x{} type {}, expected {}x{} CV_32F", image.cols,
        image.rows, image.type(), width(view), height(view)));
  std::vector<float> padded(PaddedSize(), 0.0f);
  if (accumulate) Pad(*volume, &padded);
  const cv::Mat contiguous = image.isContinuous() ? image : image.clone();
  BackwardPadded(contiguous.ptr<float>(), view, &padded);
  Unpad(padded, volume);
}

}  // namespace tomofluid::recon
