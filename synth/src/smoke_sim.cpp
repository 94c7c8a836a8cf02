#include "tomofluid/synth/smoke_sim.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <stdexcept>
#include <utility>
#include <vector>

#include <fmt/format.h>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "tomofluid/recon/poisson_multigrid.hpp"

namespace tomofluid::synth {

using namespace tomofluid::recon;
namespace {

// Substeps per frame never exceed this, even if the velocity blows up: a runaway simulation
// then shows as a large max_speed in the stats instead of a hang.
constexpr int kMaxSubsteps = 64;
// With options.threads = 0, grids smaller than this run serially (see SmokeSimOptions::threads).
constexpr std::size_t kAutoParallelCells = std::size_t(1) << 18;

bool Finite(double v) { return std::isfinite(v); }

// A field on a regular lattice whose node (i, j, k) sits at local position (i + o) voxels:
// o = 0.5 along an axis for cell centres, 0 for the normal axis of a face grid.
struct Field {
  int sx = 0, sy = 0, sz = 0;
  float ox = 0.5f, oy = 0.5f, oz = 0.5f;
  std::vector<float> data;

  Field() = default;
  Field(int sx_, int sy_, int sz_, float ox_, float oy_, float oz_)
      : sx(sx_), sy(sy_), sz(sz_), ox(ox_), oy(oy_), oz(oz_),
        data(std::size_t(sx_) * sy_ * sz_, 0.0f) {}
  std::size_t Index(int i, int j, int k) const {
    return std::size_t(i) + std::size_t(sx) * (std::size_t(j) + std::size_t(sy) * std::size_t(k));
  }
  float& at(int i, int j, int k) { return data[Index(i, j, k)]; }
  float at(int i, int j, int k) const { return data[Index(i, j, k)]; }
};

// Trilinear stencil of a lattice at a local position (voxels); positions outside are clamped
// to the lattice (constant extrapolation: walls and the open top see their boundary values).
struct Stencil {
  std::size_t base;  // index of the (i0, j0, k0) corner
  std::size_t dy, dz;
  float tx, ty, tz;
};

inline Stencil MakeStencil(const Field& f, float x, float y, float z) {
  auto axis = [](float p, float o, int n, int& i0, float& t) {
    float g = p - o;
    if (!(g > 0.0f)) g = 0.0f;  // also maps NaN to the lattice, so indices stay valid
    if (g > float(n - 1)) g = float(n - 1);
    i0 = std::min(int(g), n - 2);
    t = g - float(i0);
  };
  int i, j, k;
  Stencil s;
  axis(x, f.ox, f.sx, i, s.tx);
  axis(y, f.oy, f.sy, j, s.ty);
  axis(z, f.oz, f.sz, k, s.tz);
  s.base = f.Index(i, j, k);
  s.dy = std::size_t(f.sx);
  s.dz = std::size_t(f.sx) * std::size_t(f.sy);
  return s;
}

// Weighted form, exact at t = 0 and t = 1 (so a trace that ends on a node returns its value).
inline float Lerp(float a, float b, float t) { return (1.0f - t) * a + t * b; }

inline float Sample(const float* d, const Stencil& s) {
  const float* p = d + s.base;
  const float c00 = Lerp(p[0], p[1], s.tx);
  const float c10 = Lerp(p[s.dy], p[s.dy + 1], s.tx);
  const float c01 = Lerp(p[s.dz], p[s.dz + 1], s.tx);
  const float c11 = Lerp(p[s.dy + s.dz], p[s.dy + s.dz + 1], s.tx);
  return Lerp(Lerp(c00, c10, s.ty), Lerp(c01, c11, s.ty), s.tz);
}

inline float SampleMinMax(const float* d, const Stencil& s, float& lo, float& hi) {
  const float* p = d + s.base;
  const float v[8] = {p[0],    p[1],        p[s.dy],        p[s.dy + 1],
                      p[s.dz], p[s.dz + 1], p[s.dy + s.dz], p[s.dy + s.dz + 1]};
  lo = hi = v[0];
  for (int n = 1; n < 8; ++n) lo = std::min(lo, v[n]), hi = std::max(hi, v[n]);
  const float c00 = Lerp(v[0], v[1], s.tx);
  const float c10 = Lerp(v[2], v[3], s.tx);
  const float c01 = Lerp(v[4], v[5], s.tx);
  const float c11 = Lerp(v[6], v[7], s.tx);
  return Lerp(Lerp(c00, c10, s.ty), Lerp(c01, c11, s.ty), s.tz);
}

// The velocity that moves particles in the advection: the MAC faces averaged to the cell
// centres (in voxels per second, 3 floats per cell interleaved), sampled trilinearly. Like
// Mantaflow's getCentered(); one stencil over 8 contiguous triples is cheaper than three
// staggered stencils, and the averaging changes the paths by O(h^2) only.
struct CentreVelocity {
  const float* data;
  int nx, ny, nz;

  void operator()(float x, float y, float z, float& vx, float& vy, float& vz) const {
    auto axis = [](float p, int n, int& i0, float& t) {
      float g = p - 0.5f;
      if (!(g > 0.0f)) g = 0.0f;  // also maps NaN into the lattice
      if (g > float(n - 1)) g = float(n - 1);
      i0 = std::min(int(g), n - 2);
      t = g - float(i0);
    };
    int i, j, k;
    float tx, ty, tz;
    axis(x, nx, i, tx);
    axis(y, ny, j, ty);
    axis(z, nz, k, tz);
    const std::size_t dy = 3 * std::size_t(nx), dz = dy * std::size_t(ny);
    const float* p =
        data + 3 * (std::size_t(i) + std::size_t(nx) * (std::size_t(j) + std::size_t(ny) * k));
    float out[3];
    for (int c = 0; c < 3; ++c) {
      const float c00 = Lerp(p[c], p[3 + c], tx);
      const float c10 = Lerp(p[dy + c], p[dy + 3 + c], tx);
      const float c01 = Lerp(p[dz + c], p[dz + 3 + c], tx);
      const float c11 = Lerp(p[dy + dz + c], p[dy + dz + 3 + c], tx);
      out[c] = Lerp(Lerp(c00, c10, ty), Lerp(c01, c11, ty), tz);
    }
    vx = out[0], vy = out[1], vz = out[2];
  }
};

// Moves (x, y, z) (voxels) to where a particle that arrives there after dt seconds started
// (dt > 0: the semi-Lagrangian back-trace), or for dt < 0 to where a particle starting there is
// after |dt|. (vx0, vy0, vz0) is the velocity at the start point. kRk2: midpoint rule, else
// Euler.
template <bool kRk2>
inline void Trace(const CentreVelocity& vel, float& x, float& y, float& z, float dt, float vx0,
                  float vy0, float vz0) {
  if (!kRk2) {
    x -= dt * vx0, y -= dt * vy0, z -= dt * vz0;
    return;
  }
  float vx, vy, vz;
  vel(x - 0.5f * dt * vx0, y - 0.5f * dt * vy0, z - 0.5f * dt * vz0, vx, vy, vz);
  x -= dt * vx, y -= dt * vy, z -= dt * vz;
}

// Smooth value noise over the source plane (x, z) and time, 4 independent channels in [-1, 1].
// Lattice values come from one std::mt19937 stream (raw 32-bit outputs, so the sequence is the
// same with every standard library), one (n x n x 4) slice per noise period, drawn in time
// order; between slices and between lattice nodes the values are blended with smoothstep.
class InflowNoise {
 public:
  static constexpr int kChannels = 4;

  InflowNoise() = default;
  InflowNoise(uint32_t seed, double centre_x_m, double centre_z_m, double radius_m,
              double scale_m, double period_s)
      : engine_(seed), scale_m_(scale_m), period_s_(period_s) {
    const double half = radius_m + 2.0 * scale_m;
    x0_m_ = centre_x_m - half;
    z0_m_ = centre_z_m - half;
    n_ = int(std::ceil(2.0 * half / scale_m)) + 2;
    slices_[0] = Draw();
    slices_[1] = Draw();
  }

  // Moves the pair of slices so that t_s lies between them (t only increases in a run).
  void Advance(double t_s) {
    const long long key = (long long)(std::floor(t_s / period_s_));
    while (key_ < key) {
      slices_[0] = std::move(slices_[1]);
      slices_[1] = Draw();
      ++key_;
    }
    blend_ = float(Smooth(t_s / period_s_ - double(key_)));
  }

  // Channels at (x, z) world metres for the time given to the last Advance.
  std::array<float, kChannels> At(double x_m, double z_m) const {
    const double gx = std::clamp((x_m - x0_m_) / scale_m_, 0.0, double(n_ - 1) - 1e-9);
    const double gz = std::clamp((z_m - z0_m_) / scale_m_, 0.0, double(n_ - 1) - 1e-9);
    const int i = std::min(int(gx), n_ - 2), k = std::min(int(gz), n_ - 2);
    const float tx = float(Smooth(gx - i)), tz = float(Smooth(gz - k));
    std::array<float, kChannels> out{};
    for (int c = 0; c < kChannels; ++c) {
      float v[2];
      for (int s = 0; s < 2; ++s) {
        const auto& d = slices_[s];
        auto node = [&](int a, int b) { return d[std::size_t((a + n_ * b) * kChannels + c)]; };
        v[s] = Lerp(Lerp(node(i, k), node(i + 1, k), tx),
                    Lerp(node(i, k + 1), node(i + 1, k + 1), tx), tz);
      }
      out[std::size_t(c)] = Lerp(v[0], v[1], blend_);
    }
    return out;
  }

 private:
  static double Smooth(double t) { return t * t * (3.0 - 2.0 * t); }
  std::vector<float> Draw() {
    std::vector<float> d(std::size_t(n_) * n_ * kChannels);
    // Top 24 bits of each output, mapped to [-1, 1).
    for (float& v : d) v = float(double(engine_() >> 8) * (2.0 / 16777216.0) - 1.0);
    return d;
  }

  std::mt19937 engine_;
  double scale_m_ = 1.0, period_s_ = 1.0, x0_m_ = 0.0, z0_m_ = 0.0;
  int n_ = 2;
  long long key_ = 0;
  float blend_ = 0.0f;
  std::array<std::vector<float>, 2> slices_;
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// Options

std::string SmokeSimOptions::Check() const {
  auto bad = [](const char* name, auto value, const char* expected) {
    return fmt::format("SmokeSimOptions::{} = {}, expected {}", name, value, expected);
  };
  if (nx < 8) return bad("nx", nx, ">= 8");
  if (ny < 8) return bad("ny", ny, ">= 8");
  if (nz < 8) return bad("nz", nz, ">= 8");
  if (double(nx) * ny * nz > double(1 << 30))
    return fmt::format("SmokeSimOptions::nx * ny * nz = {}, expected <= 2^30",
                       double(nx) * ny * nz);
  if (!(voxel_size_m > 0.0) || !Finite(voxel_size_m))
    return bad("voxel_size_m", voxel_size_m, "a finite value > 0");
  if (!(frame_dt_s > 0.0) || !Finite(frame_dt_s))
    return bad("frame_dt_s", frame_dt_s, "a finite value > 0");
  if (substeps < 1 || substeps > kMaxSubsteps)
    return bad("substeps", substeps, fmt::format("in [1, {}]", kMaxSubsteps).c_str());
  if (!(max_cfl >= 0.0) || !Finite(max_cfl)) return bad("max_cfl", max_cfl, ">= 0 (0: off)");
  if (!Finite(buoyancy)) return bad("buoyancy", buoyancy, "a finite value");
  if (!(vorticity_confinement >= 0.0) || !Finite(vorticity_confinement))
    return bad("vorticity_confinement", vorticity_confinement, "a finite value >= 0");
  if (threads < 0) return bad("threads", threads, ">= 0 (0: automatic)");
  if (!(pressure_tolerance > 0.0 && pressure_tolerance < 1.0))
    return bad("pressure_tolerance", pressure_tolerance, "in (0, 1)");
  if (pressure_max_iterations < 1)
    return bad("pressure_max_iterations", pressure_max_iterations, ">= 1");
  if (!inflow) return {};
  if (!Finite(inflow_x_m)) return bad("inflow_x_m", inflow_x_m, "a finite value");
  if (!Finite(inflow_z_m)) return bad("inflow_z_m", inflow_z_m, "a finite value");
  if (!Finite(inflow_elevation_m))
    return bad("inflow_elevation_m", inflow_elevation_m, "a finite value");
  if (!(inflow_radius_m > 0.0) || !Finite(inflow_radius_m))
    return bad("inflow_radius_m", inflow_radius_m, "a finite value > 0");
  if (!(inflow_height_m > 0.0) || !Finite(inflow_height_m))
    return bad("inflow_height_m", inflow_height_m, "a finite value > 0");
  if (!(inflow_density >= 0.0) || !Finite(inflow_density))
    return bad("inflow_density", inflow_density, "a finite value >= 0");
  if (!Finite(inflow_velocity_m_per_s))
    return bad("inflow_velocity_m_per_s", inflow_velocity_m_per_s, "a finite value");
  if (!(inflow_noise_amplitude >= 0.0 && inflow_noise_amplitude <= 1.0))
    return bad("inflow_noise_amplitude", inflow_noise_amplitude, "in [0, 1]");
  if (!(inflow_noise_scale_m > 0.0) || !Finite(inflow_noise_scale_m))
    return bad("inflow_noise_scale_m", inflow_noise_scale_m, "a finite value > 0");
  if (!(inflow_noise_period_s > 0.0) || !Finite(inflow_noise_period_s))
    return bad("inflow_noise_period_s", inflow_noise_period_s, "a finite value > 0");
  if (!(inflow_duration_s >= 0.0)) return bad("inflow_duration_s", inflow_duration_s, ">= 0");
  // The source must sit inside the box with a voxel of fluid between it and every wall, or the
  // walls would cut its velocity.
  const double h = voxel_size_m;
  const Eigen::Vector3d half = 0.5 * h * Eigen::Vector3d(nx, ny, nz);
  const Eigen::Vector3d c = InflowCentre();
  if (std::abs(c.x()) + inflow_radius_m > half.x() - h ||
      std::abs(c.z()) + inflow_radius_m > half.z() - h ||
      std::abs(c.y()) + 0.5 * inflow_height_m > half.y() - h)
    return fmt::format(
        "SmokeSimOptions::inflow_x_m = {}, inflow_z_m = {}, inflow_elevation_m = {}, "
        "inflow_radius_m = {}, inflow_height_m = {}: the source [{}, {}] x [{}, {}] x [{}, {}] m "
        "leaves the box [{}, {}] x [{}, {}] x [{}, {}] m (expected at least one voxel, {} m, "
        "inside every wall)",
        inflow_x_m, inflow_z_m, inflow_elevation_m, inflow_radius_m, inflow_height_m,
        c.x() - inflow_radius_m, c.x() + inflow_radius_m, c.y() - 0.5 * inflow_height_m,
        c.y() + 0.5 * inflow_height_m, c.z() - inflow_radius_m, c.z() + inflow_radius_m,
        -half.x(), half.x(), -half.y(), half.y(), -half.z(), half.z(), h);
  return {};
}

Eigen::Vector3d SmokeSimOptions::InflowCentre() const {
  return Eigen::Vector3d(inflow_x_m, -0.5 * ny * voxel_size_m + inflow_elevation_m, inflow_z_m);
}

SmokeSimOptions SmokeSimOptions::Small() {
  SmokeSimOptions o;
  o.nx = 32, o.ny = 48, o.nz = 32;
  o.voxel_size_m = 0.10 / 32;
  o.frame_dt_s = 0.025;
  return o;
}

// ---------------------------------------------------------------------------------------------
// Simulator state

struct SmokeSimulator::Impl {
  SmokeSimOptions opt;
  Grid grid;
  int nx, ny, nz;
  double h;
  int threads = 1;  // OpenMP threads of every loop (1: serial)
  Volume density;
  Field u, v, w;  // MAC face velocities, m/s
  // Advection buffers.
  Field density_new, u_new, v_new, w_new;
  std::vector<float> hat, lo, hi, node_velocity, trace_velocity;
  // Vorticity-confinement buffers (3 floats per cell, interleaved xyz; 1 for |omega|).
  std::vector<float> centre_velocity, omega, omega_norm, force;
  // Pressure.
  PoissonMultigrid poisson;
  std::vector<double> rhs, q;
  double q_dt = 0.0;  // substep dt that the warm-start q belongs to
  Eigen::Vector3d source_centre = Eigen::Vector3d::Zero();  // world m
  InflowNoise noise;
  int frame = 0;
  double time = 0.0;

  explicit Impl(const SmokeSimOptions& o);
  void Substep(double dt, SmokeStepStats& stats);
  void Advect(double dt);
  template <bool kRk2>
  void AdvectField(const Field& src, Field& dst, const CentreVelocity& vel, float dt);
  void ApplyWalls();
  void AddBuoyancy(double dt);
  void AddVorticityConfinement(double dt);
  void ApplyInflowDensity();
  void ApplyInflowVelocity();
  PoissonMultigrid::Result ProjectVelocity(double dt, double* div_before_rms);
  // Max |div| (1/s) and sum of div^2 over the cells.
  std::pair<double, double> Divergence() const;
  double MaxSpeed() const;
  double Mass() const;
  double SourceCoverage(const Eigen::Vector3d& p_world) const;
};

SmokeSimulator::Impl::Impl(const SmokeSimOptions& o) : opt(o) {
  nx = o.nx, ny = o.ny, nz = o.nz;
  h = o.voxel_size_m;
  grid = Grid::Centred(nx, ny, nz, h);
#ifdef _OPENMP
  threads = o.threads > 0 ? o.threads
                          : (grid.size() >= kAutoParallelCells ? omp_get_max_threads() : 1);
#else
  threads = 1;
#endif
  density = Volume(grid, 0.0f);
  u = Field(nx + 1, ny, nz, 0.0f, 0.5f, 0.5f);
  v = Field(nx, ny + 1, nz, 0.5f, 0.0f, 0.5f);
  w = Field(nx, ny, nz + 1, 0.5f, 0.5f, 0.0f);
  density_new = Field(nx, ny, nz, 0.5f, 0.5f, 0.5f);
  u_new = u, v_new = v, w_new = w;
  const std::size_t largest = std::max({u.data.size(), v.data.size(), w.data.size()});
  hat.assign(largest, 0.0f), lo.assign(largest, 0.0f), hi.assign(largest, 0.0f);
  if (o.maccormack) node_velocity.assign(3 * largest, 0.0f);
  trace_velocity.assign(3 * grid.size(), 0.0f);
  const std::size_t cells = grid.size();
  centre_velocity.assign(3 * cells, 0.0f), omega.assign(3 * cells, 0.0f);
  omega_norm.assign(cells, 0.0f), force.assign(3 * cells, 0.0f);
  poisson = PoissonMultigrid(nx, ny, nz, threads);
  rhs.assign(poisson.padded_size(), 0.0);
  q.assign(poisson.padded_size(), 0.0);
  source_centre = o.InflowCentre();
  // A lattice finer than 2 voxels would only alias.
  if (o.inflow)
    noise = InflowNoise(o.seed, source_centre.x(), source_centre.z(), o.inflow_radius_m,
                        std::max(o.inflow_noise_scale_m, 2.0 * h), o.inflow_noise_period_s);
}

// Fraction of a voxel-sized neighbourhood of p inside the source cylinder, in [0, 1]: a one-voxel
// linear ramp across the rim, so the source does not show the voxel staircase.
double SmokeSimulator::Impl::SourceCoverage(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d d = p - source_centre;
  const double r = std::hypot(d.x(), d.z());
  const double cr = std::clamp((opt.inflow_radius_m - r) / h + 0.5, 0.0, 1.0);
  const double cy = std::clamp((0.5 * opt.inflow_height_m - std::abs(d.y())) / h + 0.5, 0.0, 1.0);
  return cr * cy;
}

template <bool kRk2>
void SmokeSimulator::Impl::AdvectField(const Field& src, Field& dst, const CentreVelocity& vel,
                                       float dt) {
  const int sx = src.sx, sy = src.sy, sz = src.sz;
  const float* s = src.data.data();
  float* out = dst.data.data();
  if (!opt.maccormack) {
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (int k = 0; k < sz; ++k)
      for (int j = 0; j < sy; ++j)
        for (int i = 0; i < sx; ++i) {
          float x = float(i) + src.ox, y = float(j) + src.oy, z = float(k) + src.oz;
          float vx, vy, vz;
          vel(x, y, z, vx, vy, vz);
          Trace<kRk2>(vel, x, y, z, dt, vx, vy, vz);
          out[src.Index(i, j, k)] = Sample(s, MakeStencil(src, x, y, z));
        }
    return;
  }
  // MacCormack: phi^ = SL(phi, dt); phi^^ = SL(phi^, -dt); phi' = phi^ + (phi - phi^^) / 2,
  // clamped to the min/max of the stencil phi^ was sampled from (keeps density >= 0 and avoids
  // the overshoots that make unclamped MacCormack unstable).
  // Both traces start from the node, so its velocity is sampled once and kept.
  float* ph = hat.data();
  float* ph_min = lo.data();
  float* ph_max = hi.data();
  float* nv = node_velocity.data();
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < sz; ++k)
    for (int j = 0; j < sy; ++j)
      for (int i = 0; i < sx; ++i) {
        float x = float(i) + src.ox, y = float(j) + src.oy, z = float(k) + src.oz;
        const std::size_t n = src.Index(i, j, k);
        float* v0 = nv + 3 * n;
        vel(x, y, z, v0[0], v0[1], v0[2]);
        Trace<kRk2>(vel, x, y, z, dt, v0[0], v0[1], v0[2]);
        ph[n] = SampleMinMax(s, MakeStencil(src, x, y, z), ph_min[n], ph_max[n]);
      }
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < sz; ++k)
    for (int j = 0; j < sy; ++j)
      for (int i = 0; i < sx; ++i) {
        float x = float(i) + src.ox, y = float(j) + src.oy, z = float(k) + src.oz;
        const std::size_t n = src.Index(i, j, k);
        const float* v0 = nv + 3 * n;
        Trace<kRk2>(vel, x, y, z, -dt, v0[0], v0[1], v0[2]);
        const float back = Sample(ph, MakeStencil(src, x, y, z));
        const float corrected = ph[n] + 0.5f * (s[n] - back);
        out[n] = std::min(std::max(corrected, ph_min[n]), ph_max[n]);
      }
}

void SmokeSimulator::Impl::Advect(double dt) {
  float* tv = trace_velocity.data();
  const float inv_h = float(1.0 / h);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const std::size_t c = grid.Index(i, j, k);
        tv[3 * c + 0] = 0.5f * inv_h * (u.at(i, j, k) + u.at(i + 1, j, k));
        tv[3 * c + 1] = 0.5f * inv_h * (v.at(i, j, k) + v.at(i, j + 1, k));
        tv[3 * c + 2] = 0.5f * inv_h * (w.at(i, j, k) + w.at(i, j, k + 1));
      }
  const CentreVelocity vel{tv, nx, ny, nz};
  auto advect = [&](const Field& src, Field& dst) {
    if (opt.rk2_trace)
      AdvectField<true>(src, dst, vel, float(dt));
    else
      AdvectField<false>(src, dst, vel, float(dt));
  };
  // Density: the Volume's storage is the same lattice as a centred Field (borrowed, no copy).
  Field d;
  d.sx = nx, d.sy = ny, d.sz = nz;
  d.data.swap(density.data);
  advect(d, density_new);
  d.data.swap(density.data);
  density.data.swap(density_new.data);
  // Velocity advects itself: read the old faces (through tv), write new ones, then swap.
  advect(u, u_new);
  advect(v, v_new);
  advect(w, w_new);
  u.data.swap(u_new.data);
  v.data.swap(v_new.data);
  w.data.swap(w_new.data);
}

void SmokeSimulator::Impl::ApplyWalls() {
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j) u.at(0, j, k) = 0.0f, u.at(nx, j, k) = 0.0f;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int i = 0; i < nx; ++i) v.at(i, 0, k) = 0.0f;  // bottom; the top (j = ny) is open
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) w.at(i, j, 0) = 0.0f, w.at(i, j, nz) = 0.0f;
}

void SmokeSimulator::Impl::AddBuoyancy(double dt) {
  if (opt.buoyancy == 0.0) return;
  const float a = float(dt * opt.buoyancy);
  const float* d = density.data.data();
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 1; j <= ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const float below = d[grid.Index(i, j - 1, k)];
        const float above = j < ny ? d[grid.Index(i, j, k)] : below;
        v.at(i, j, k) += a * 0.5f * (below + above);
      }
}

void SmokeSimulator::Impl::AddVorticityConfinement(double dt) {
  if (opt.vorticity_confinement == 0.0) return;
  float* cv = centre_velocity.data();
  float* om = omega.data();
  float* on = omega_norm.data();
  float* f = force.data();
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const std::size_t c = grid.Index(i, j, k);
        cv[3 * c + 0] = 0.5f * (u.at(i, j, k) + u.at(i + 1, j, k));
        cv[3 * c + 1] = 0.5f * (v.at(i, j, k) + v.at(i, j + 1, k));
        cv[3 * c + 2] = 0.5f * (w.at(i, j, k) + w.at(i, j, k + 1));
      }
  // Central differences, one-sided at the walls. d(a, comp, axis) at cell (i, j, k).
  const float inv_h = float(1.0 / h);
  auto lim = [](int i, int n, int& lo_i, int& hi_i) {
    lo_i = std::max(i - 1, 0), hi_i = std::min(i + 1, n - 1);
  };
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        int i0, i1, j0, j1, k0, k1;
        lim(i, nx, i0, i1), lim(j, ny, j0, j1), lim(k, nz, k0, k1);
        const float sx = inv_h / float(i1 - i0), sy = inv_h / float(j1 - j0),
                    sz = inv_h / float(k1 - k0);
        auto at = [&](int a, int b, int cc, int comp) {
          return cv[3 * grid.Index(a, b, cc) + comp];
        };
        const float dwdy = (at(i, j1, k, 2) - at(i, j0, k, 2)) * sy;
        const float dvdz = (at(i, j, k1, 1) - at(i, j, k0, 1)) * sz;
        const float dudz = (at(i, j, k1, 0) - at(i, j, k0, 0)) * sz;
        const float dwdx = (at(i1, j, k, 2) - at(i0, j, k, 2)) * sx;
        const float dvdx = (at(i1, j, k, 1) - at(i0, j, k, 1)) * sx;
        const float dudy = (at(i, j1, k, 0) - at(i, j0, k, 0)) * sy;
        const std::size_t c = grid.Index(i, j, k);
        om[3 * c + 0] = dwdy - dvdz;
        om[3 * c + 1] = dudz - dwdx;
        om[3 * c + 2] = dvdx - dudy;
        on[c] = std::sqrt(om[3 * c] * om[3 * c] + om[3 * c + 1] * om[3 * c + 1] +
                          om[3 * c + 2] * om[3 * c + 2]);
      }
  const float eps_h = float(opt.vorticity_confinement * h);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        int i0, i1, j0, j1, k0, k1;
        lim(i, nx, i0, i1), lim(j, ny, j0, j1), lim(k, nz, k0, k1);
        float gx = (on[grid.Index(i1, j, k)] - on[grid.Index(i0, j, k)]) / float(i1 - i0);
        float gy = (on[grid.Index(i, j1, k)] - on[grid.Index(i, j0, k)]) / float(j1 - j0);
        float gz = (on[grid.Index(i, j, k1)] - on[grid.Index(i, j, k0)]) / float(k1 - k0);
        const float gn = std::sqrt(gx * gx + gy * gy + gz * gz);
        const std::size_t c = grid.Index(i, j, k);
        // gn is in (1/s per voxel); below 1e-6 of that the direction N is round-off: no force.
        if (gn < 1e-6f) {
          f[3 * c] = f[3 * c + 1] = f[3 * c + 2] = 0.0f;
          continue;
        }
        gx /= gn, gy /= gn, gz /= gn;
        const float ox = om[3 * c], oy = om[3 * c + 1], oz = om[3 * c + 2];
        f[3 * c + 0] = eps_h * (gy * oz - gz * oy);
        f[3 * c + 1] = eps_h * (gz * ox - gx * oz);
        f[3 * c + 2] = eps_h * (gx * oy - gy * ox);
      }
  const float fdt = float(dt);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j) {
      for (int i = 1; i < nx; ++i)
        u.at(i, j, k) += fdt * 0.5f * (f[3 * grid.Index(i - 1, j, k)] + f[3 * grid.Index(i, j, k)]);
    }
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 1; j <= ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const float below = f[3 * grid.Index(i, j - 1, k) + 1];
        const float above = j < ny ? f[3 * grid.Index(i, j, k) + 1] : below;
        v.at(i, j, k) += fdt * 0.5f * (below + above);
      }
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 1; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        w.at(i, j, k) +=
            fdt * 0.5f * (f[3 * grid.Index(i, j, k - 1) + 2] + f[3 * grid.Index(i, j, k) + 2]);
}

void SmokeSimulator::Impl::ApplyInflowDensity() {
  const float a = float(opt.inflow_noise_amplitude);
  const float target = float(opt.inflow_density);
  // Only the cells of the source's bounding box (plus the one-voxel rim) are visited; serial,
  // the source is a few thousand cells.
  const Eigen::Vector3d ext(opt.inflow_radius_m + h, 0.5 * opt.inflow_height_m + h,
                            opt.inflow_radius_m + h);
  const Eigen::Vector3d lo_v = (source_centre - ext - grid.origin_m) / h;
  const Eigen::Vector3d hi_v = (source_centre + ext - grid.origin_m) / h;
  for (int k = std::max(0, int(lo_v.z())); k <= std::min(nz - 1, int(hi_v.z())); ++k)
    for (int j = std::max(0, int(lo_v.y())); j <= std::min(ny - 1, int(hi_v.y())); ++j)
      for (int i = std::max(0, int(lo_v.x())); i <= std::min(nx - 1, int(hi_v.x())); ++i) {
        const Eigen::Vector3d p = grid.VoxelCentre(i, j, k);
        const double cov = SourceCoverage(p);
        if (cov <= 0.0) continue;
        const auto n = noise.At(p.x(), p.z());
        const float value = float(cov) * target * std::max(0.0f, 1.0f + a * n[0]);
        float& d = density.at(i, j, k);
        d = std::max(d, value);
      }
}

void SmokeSimulator::Impl::ApplyInflowVelocity() {
  const double a = opt.inflow_noise_amplitude;
  const double vel = opt.inflow_velocity_m_per_s;
  const Eigen::Vector3d ext(opt.inflow_radius_m + h, 0.5 * opt.inflow_height_m + h,
                            opt.inflow_radius_m + h);
  const Eigen::Vector3d lo_v = (source_centre - ext - grid.origin_m) / h;
  const Eigen::Vector3d hi_v = (source_centre + ext - grid.origin_m) / h;
  // Face (i, j, k) of field f has its centre at origin + h * (i + ox, j + oy, k + oz).
  auto visit = [&](Field& f, int comp) {
    for (int k = std::max(0, int(lo_v.z())); k <= std::min(f.sz - 1, int(hi_v.z()) + 1); ++k)
      for (int j = std::max(0, int(lo_v.y())); j <= std::min(f.sy - 1, int(hi_v.y()) + 1); ++j)
        for (int i = std::max(0, int(lo_v.x())); i <= std::min(f.sx - 1, int(hi_v.x()) + 1); ++i) {
          const Eigen::Vector3d p =
              grid.origin_m + h * Eigen::Vector3d(i + f.ox, j + f.oy, k + f.oz);
          const double cov = SourceCoverage(p);
          if (cov <= 0.0) continue;
          const auto n = noise.At(p.x(), p.z());
          const double target = comp == 1 ? vel * (1.0 + a * n[1])
                                           : vel * a * n[comp == 0 ? 2 : 3];
          float& value = f.at(i, j, k);
          value = float(value + cov * (target - value));
        }
  };
  visit(u, 0);
  visit(v, 1);
  visit(w, 2);
}

PoissonMultigrid::Result SmokeSimulator::Impl::ProjectVelocity(
    double dt, double* div_before_rms) {
  const int ny_ = ny;
  double* b = rhs.data();
  // b = -(net outflow of the cell), m/s: A q = b makes the corrected faces divergence-free.
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny_; ++j)
      for (int i = 0; i < nx; ++i)
        b[poisson.Index(i, j, k)] = -(double(u.at(i + 1, j, k)) - u.at(i, j, k) +
                                      double(v.at(i, j + 1, k)) - v.at(i, j, k) +
                                      double(w.at(i, j, k + 1)) - w.at(i, j, k));
  if (div_before_rms) {
    std::vector<double> slice(std::size_t(nz), 0.0);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (int k = 0; k < nz; ++k) {
      double s = 0.0;
      for (int j = 0; j < ny_; ++j)
        for (int i = 0; i < nx; ++i) s += b[poisson.Index(i, j, k)] * b[poisson.Index(i, j, k)];
      slice[std::size_t(k)] = s;
    }
    double s = 0.0;
    for (double x : slice) s += x;
    *div_before_rms = std::sqrt(s / double(grid.size())) / h;
  }
  // Warm start: q = dt p / h scales with the substep length.
  if (dt > 0.0 && q_dt > 0.0 && dt != q_dt) {
    const double scale = dt / q_dt;
    for (double& x : q) x *= scale;
  }
  if (dt > 0.0) q_dt = dt;
  const auto result =
      poisson.Solve(rhs, q, opt.pressure_tolerance, opt.pressure_max_iterations);
  const double* qp = q.data();
  // Faces between cells (and the open top, whose ghost q is 0) get -(q_hi - q_lo).
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny_; ++j) {
      for (int i = 1; i < nx; ++i)
        u.at(i, j, k) -= float(qp[poisson.Index(i, j, k)] - qp[poisson.Index(i - 1, j, k)]);
      for (int i = 0; i < nx; ++i) {
        if (j > 0)
          v.at(i, j, k) -= float(qp[poisson.Index(i, j, k)] - qp[poisson.Index(i, j - 1, k)]);
        if (k > 0)
          w.at(i, j, k) -= float(qp[poisson.Index(i, j, k)] - qp[poisson.Index(i, j, k - 1)]);
      }
    }
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k)
    for (int i = 0; i < nx; ++i) v.at(i, ny_, k) += float(qp[poisson.Index(i, ny_ - 1, k)]);
  return result;
}

std::pair<double, double> SmokeSimulator::Impl::Divergence() const {
  std::vector<double> mx(std::size_t(nz), 0.0), sq(std::size_t(nz), 0.0);
  const double inv_h = 1.0 / h;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k) {
    double m = 0.0, s = 0.0;
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const double d = (double(u.at(i + 1, j, k)) - u.at(i, j, k) + double(v.at(i, j + 1, k)) -
                          v.at(i, j, k) + double(w.at(i, j, k + 1)) - w.at(i, j, k)) *
                         inv_h;
        m = std::max(m, std::abs(d));
        s += d * d;
      }
    mx[std::size_t(k)] = m, sq[std::size_t(k)] = s;
  }
  double m = 0.0, s = 0.0;
  for (int k = 0; k < nz; ++k) m = std::max(m, mx[std::size_t(k)]), s += sq[std::size_t(k)];
  return {m, s};
}

double SmokeSimulator::Impl::MaxSpeed() const {
  double m = 0.0;
  for (const Field* f : {&u, &v, &w})
    for (float x : f->data) m = std::max(m, double(std::abs(x)));
  return m;
}

double SmokeSimulator::Impl::Mass() const {
  std::vector<double> slice(std::size_t(nz), 0.0);
  const std::size_t per_slice = std::size_t(nx) * ny;
  const float* d = density.data.data();
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < nz; ++k) {
    double s = 0.0;
    const float* p = d + per_slice * std::size_t(k);
    for (std::size_t n = 0; n < per_slice; ++n) s += p[n];
    slice[std::size_t(k)] = s;
  }
  double s = 0.0;
  for (double x : slice) s += x;
  return s * h * h * h;
}

void SmokeSimulator::Impl::Substep(double dt, SmokeStepStats& stats) {
  const bool source = opt.inflow && time < opt.inflow_duration_s;
  if (source) {
    noise.Advance(time);
    ApplyInflowDensity();
  }
  Advect(dt);
  ApplyWalls();
  AddBuoyancy(dt);
  AddVorticityConfinement(dt);
  if (source) ApplyInflowVelocity();
  ApplyWalls();
  const auto r = ProjectVelocity(dt, &stats.divergence_before_rms_per_s);
  stats.pressure_iterations += r.iterations;
  stats.max_pressure_iterations = std::max(stats.max_pressure_iterations, r.iterations);
  stats.pressure_residual = std::max(stats.pressure_residual, r.relative_residual);
  stats.pressure_converged = stats.pressure_converged && r.converged;
  time += dt;
}

// ---------------------------------------------------------------------------------------------
// Public API

SmokeSimulator::SmokeSimulator(const SmokeSimOptions& options) {
  const std::string error = options.Check();
  if (!error.empty()) throw std::invalid_argument(error);
  impl_ = std::make_unique<Impl>(options);
}
SmokeSimulator::~SmokeSimulator() = default;
SmokeSimulator::SmokeSimulator(SmokeSimulator&&) noexcept = default;
SmokeSimulator& SmokeSimulator::operator=(SmokeSimulator&&) noexcept = default;

const SmokeSimOptions& SmokeSimulator::options() const { return impl_->opt; }
Grid SmokeSimulator::grid() const { return impl_->grid; }
int SmokeSimulator::frame() const { return impl_->frame; }
double SmokeSimulator::time_s() const { return impl_->time; }
const Volume& SmokeSimulator::density() const { return impl_->density; }

SmokeStepStats SmokeSimulator::StepFrame() {
  Impl& s = *impl_;
  const SmokeSimOptions& o = s.opt;
  int n = o.substeps;
  if (o.max_cfl > 0.0) {
    double speed = s.MaxSpeed();
    if (o.inflow && s.time < o.inflow_duration_s)
      speed = std::max(speed,
                       std::abs(o.inflow_velocity_m_per_s) * (1.0 + o.inflow_noise_amplitude));
    const double cfl = speed * o.frame_dt_s / s.h;
    if (std::isfinite(cfl))
      n = std::max(n, int(std::min(std::ceil(cfl / o.max_cfl), double(kMaxSubsteps))));
    else
      n = kMaxSubsteps;
  }
  SmokeStepStats stats;
  stats.substeps = n;
  const double dt = o.frame_dt_s / n;
  const double start = s.time;
  for (int step = 0; step < n; ++step) {
    s.Substep(dt, stats);
    // Re-derive the time from the frame start, so round-off does not accumulate over substeps.
    s.time = start + dt * (step + 1);
  }
  ++s.frame;
  s.time = o.frame_dt_s * s.frame;
  const auto div = s.Divergence();
  stats.frame = s.frame;
  stats.time_s = s.time;
  stats.max_divergence_per_s = div.first;
  stats.rms_divergence_per_s = std::sqrt(div.second / double(s.grid.size()));
  stats.max_speed_m_per_s = s.MaxSpeed();
  stats.total_mass = s.Mass();
  return stats;
}

VectorVolume SmokeSimulator::Velocity() const {
  const Impl& s = *impl_;
  const int threads = s.threads;
  VectorVolume out(s.grid);
  float* d = out.data.data();
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (int k = 0; k < s.nz; ++k)
    for (int j = 0; j < s.ny; ++j)
      for (int i = 0; i < s.nx; ++i) {
        const std::size_t c = s.grid.Index(i, j, k);
        d[3 * c + 0] = 0.5f * (s.u.at(i, j, k) + s.u.at(i + 1, j, k));
        d[3 * c + 1] = 0.5f * (s.v.at(i, j, k) + s.v.at(i, j + 1, k));
        d[3 * c + 2] = 0.5f * (s.w.at(i, j, k) + s.w.at(i, j, k + 1));
      }
  return out;
}

double SmokeSimulator::MaxDivergence() const { return impl_->Divergence().first; }
double SmokeSimulator::RmsDivergence() const {
  return std::sqrt(impl_->Divergence().second / double(impl_->grid.size()));
}
double SmokeSimulator::TotalMass() const { return impl_->Mass(); }

Eigen::Vector3d SmokeSimulator::DensityCentroid() const {
  const Impl& s = *impl_;
  double m = 0.0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int k = 0; k < s.nz; ++k)
    for (int j = 0; j < s.ny; ++j)
      for (int i = 0; i < s.nx; ++i) {
        const double d = s.density.at(i, j, k);
        if (d == 0.0) continue;
        m += d;
        sum += d * s.grid.VoxelCentre(i, j, k);
      }
  return m > 0.0 ? Eigen::Vector3d(sum / m) : Eigen::Vector3d::Zero();
}

void SmokeSimulator::SetDensity(const Volume& density) {
  Impl& s = *impl_;
  if (!(density.grid == s.grid) || density.data.size() != s.grid.size())
    throw std::invalid_argument(fmt::format(
        "SmokeSimulator::SetDensity: grid {}x{}x{} (h {} m), expected the simulator's {}x{}x{} "
        "(h {} m, origin at the centred box)",
        density.grid.nx, density.grid.ny, density.grid.nz, density.grid.voxel_size_m, s.nx, s.ny,
        s.nz, s.h));
  for (std::size_t n = 0; n < density.data.size(); ++n)
    if (!(density.data[n] >= 0.0f) || !std::isfinite(density.data[n]))
      throw std::invalid_argument(fmt::format(
          "SmokeSimulator::SetDensity: value {} at index {}, expected finite and >= 0",
          density.data[n], n));
  s.density.data = density.data;
}

void SmokeSimulator::SetVelocity(const VectorVolume& velocity) {
  Impl& s = *impl_;
  if (!(velocity.grid == s.grid) || velocity.data.size() != 3 * s.grid.size())
    throw std::invalid_argument(fmt::format(
        "SmokeSimulator::SetVelocity: grid {}x{}x{}, expected the simulator's grid {}x{}x{}",
        velocity.grid.nx, velocity.grid.ny, velocity.grid.nz, s.nx, s.ny, s.nz));
  for (std::size_t n = 0; n < velocity.data.size(); ++n)
    if (!std::isfinite(velocity.data[n]))
      throw std::invalid_argument(fmt::format(
          "SmokeSimulator::SetVelocity: value {} at index {}, expected finite", velocity.data[n],
          n));
  const float* d = velocity.data.data();
  auto c = [&](int i, int j, int k, int comp) { return d[3 * s.grid.Index(i, j, k) + comp]; };
  for (int k = 0; k < s.nz; ++k)
    for (int j = 0; j < s.ny; ++j)
      for (int i = 0; i <= s.nx; ++i)
        s.u.at(i, j, k) = (i == 0 || i == s.nx) ? 0.0f : 0.5f * (c(i - 1, j, k, 0) + c(i, j, k, 0));
  for (int k = 0; k < s.nz; ++k)
    for (int j = 0; j <= s.ny; ++j)
      for (int i = 0; i < s.nx; ++i)
        s.v.at(i, j, k) = j == 0       ? 0.0f
                          : j == s.ny ? c(i, j - 1, k, 1)
                                      : 0.5f * (c(i, j - 1, k, 1) + c(i, j, k, 1));
  for (int k = 0; k <= s.nz; ++k)
    for (int j = 0; j < s.ny; ++j)
      for (int i = 0; i < s.nx; ++i)
        s.w.at(i, j, k) = (k == 0 || k == s.nz) ? 0.0f : 0.5f * (c(i, j, k - 1, 2) + c(i, j, k, 2));
}

void SmokeSimulator::SetVelocityFromFunction(
    const std::function<Eigen::Vector3d(const Eigen::Vector3d& p_world_m)>& velocity_m_per_s) {
  Impl& s = *impl_;
  auto fill = [&](Field& f, int comp) {
    for (int k = 0; k < f.sz; ++k)
      for (int j = 0; j < f.sy; ++j)
        for (int i = 0; i < f.sx; ++i) {
          const Eigen::Vector3d p =
              s.grid.origin_m + s.h * Eigen::Vector3d(i + f.ox, j + f.oy, k + f.oz);
          f.at(i, j, k) = float(velocity_m_per_s(p)[comp]);
        }
  };
  fill(s.u, 0);
  fill(s.v, 1);
  fill(s.w, 2);
  s.ApplyWalls();
}

SmokeStepStats SmokeSimulator::Project() {
  Impl& s = *impl_;
  SmokeStepStats stats;
  const auto r = s.ProjectVelocity(0.0, &stats.divergence_before_rms_per_s);
  stats.frame = s.frame;
  stats.time_s = s.time;
  stats.substeps = 0;
  stats.pressure_iterations = stats.max_pressure_iterations = r.iterations;
  stats.pressure_residual = r.relative_residual;
  stats.pressure_converged = r.converged;
  const auto div = s.Divergence();
  stats.max_divergence_per_s = div.first;
  stats.rms_divergence_per_s = std::sqrt(div.second / double(s.grid.size()));
  stats.max_speed_m_per_s = s.MaxSpeed();
  stats.total_mass = s.Mass();
  return stats;
}

}  // namespace tomofluid::synth
