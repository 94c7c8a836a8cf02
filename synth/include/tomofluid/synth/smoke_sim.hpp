// An incompressible, buoyant smoke simulator: the ground truth of the reconstruction tests,
// benchmarks and demo (the paper's synthetic plume, section 4.1: Mantaflow smoke, 100x150x100
// voxels, 100 frames).
//
// Method (per substep, in this order):
//   1. inflow density: inside the source cylinder, density = max(density, noisy target);
//   2. advection of density and of the face velocities by the (old) velocities averaged to the
//      cell centres: semi-Lagrangian with an Euler (optionally midpoint) back-trace and
//      trilinear sampling, by default MacCormack (second order) clamped to the sampled
//      stencil's min/max (Selle et al. 2008), as Mantaflow's advectSemiLagrange(order=2);
//   3. buoyancy: a_y = buoyancy * density on the y faces;
//   4. vorticity confinement (Fedkiw et al. 2001): f = epsilon * h * (N x omega);
//   5. inflow velocity: inside the source, the faces are set to the noisy inflow velocity;
//   6. pressure projection: a Poisson solve by conjugate gradients preconditioned with one
//      aggregation multigrid V-cycle (Galerkin coarse operators, red-black Gauss-Seidel), so the
//      face velocities end every substep discretely divergence-free to the solver's tolerance.
//
// Grid and frames. The simulation box is the Grid returned by grid(): nx x ny x nz voxels of
// edge voxel_size_m (h), centred on the world origin (x, z in [-n h / 2, n h / 2], y in
// [-ny h / 2, ny h / 2]); y is up and buoyant smoke rises along +y. Density lives at voxel
// centres in the Volume memory order (x fastest). Velocities live on a MAC (staggered) grid:
//   u (x component): (nx + 1) x ny x nz x faces, face (i, j, k) at local (i, j + .5, k + .5) h
//   v (y component): nx x (ny + 1) x nz y faces, face (i, j, k) at local (i + .5, j, k + .5) h
//   w (z component): nx x ny x (nz + 1) z faces, face (i, j, k) at local (i + .5, j + .5, k) h
// with local = world - grid().origin_m. Boundaries: the four sides and the bottom are solid walls
// (zero normal velocity, free slip); the top is open (pressure 0 outside), so smoke leaves there.
//
// Discrete divergence of a cell: div = (u[i+1] - u[i] + v[j+1] - v[j] + w[k+1] - w[k]) / h, 1/s.
// The projection solves A q = b with b = -h div(u*) (m/s) and A the 7-point graph Laplacian
// (walls: Neumann; top: Dirichlet through a ghost cell); the residual r = b - A q equals
// -h div(u) after the velocity update, so ||div u||_2 <= tol * ||div u*||_2 up to the float
// rounding of the stored face velocities (about 6 * 2^-24 * max|u| / h per cell).
//
// Determinism: the run is a pure function of the options. Every reduction is summed in a fixed
// order (per z slice, then serially), so results are bitwise identical for any OpenMP thread
// count. Random numbers come from std::mt19937(seed) through its raw 32-bit output (not the
// implementation-defined std distributions).
//
// Mass: semi-Lagrangian/MacCormack advection does not conserve mass exactly, and no correction
// is applied. A resolved blob (4 voxels per standard deviation) drifts by under 1 % over 15
// frames; features a voxel or two thin drift more (a 2-voxel blob: -6 %).
//
// Cost (measured, Release, 2 cores): Small() runs 40 frames in 1.3-1.6 s (serially, see
// threads); the default 100x150x100 runs 100 frames in ~110 s on 2 threads (0.4-0.5 s per frame
// while one substep suffices, 2-3.5 s per frame late on with 3 substeps), with 6-12 CG
// iterations per projection.
//
// Thread safety: a SmokeSimulator is not thread-safe; concurrent const calls are fine. It
// parallelizes internally with OpenMP; no exception leaves an OpenMP region.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include <Eigen/Core>

#include "tomofluid/recon/volume.hpp"

namespace tomofluid::synth {

using recon::Grid;
using recon::Volume;
using recon::VectorVolume;

struct SmokeSimOptions {
  // Voxels along x, y (up), z. The paper's plume is 100 x 150 x 100. At least 8 each, so the
  // source, the multigrid hierarchy and the one-sided differences at the walls have room.
  int nx = 100, ny = 150, nz = 100;
  // Voxel edge, metres. 1 mm makes the default box 0.10 x 0.15 x 0.10 m, a bench-top plume.
  double voxel_size_m = 1.0e-3;
  // Time between output frames, seconds. 10 ms (100 fps, a modest high-speed camera); over 100
  // frames (1 s) the default plume rises through most of the box and stays inside.
  double frame_dt_s = 0.01;
  // Minimum substeps per frame. More substeps are taken when needed to keep the CFL number
  // (voxels travelled per substep) at or below max_cfl.
  int substeps = 1;
  // Largest CFL number per substep, voxels; 0 turns the adaptive substepping off. The
  // semi-Lagrangian scheme is stable at any CFL, but back-traces longer than a few voxels skip
  // over the thin sheets of the plume.
  double max_cfl = 2.0;
  // Seed of the inflow noise (std::mt19937). Same seed -> bitwise identical run.
  uint32_t seed = 1;

  // Upward acceleration per unit density, m/s^2 (a_y = buoyancy * density). With density ~1 in
  // the source this is a warm-air plume (Boussinesq: g dT / T ~ 0.8 m/s^2 for dT ~ 25 K). Its
  // front rises at up to ~0.5 m/s; after 1 s (100 default frames, 40 Small() frames) it is at
  // 89 % of the box height on the default grid and 77 % on Small(), whose coarser voxels
  // diffuse the plume more (measured, seed 1; with 1.0 the default plume reaches the top).
  double buoyancy = 0.8;
  // Vorticity confinement strength epsilon (dimensionless, Fedkiw et al. 2001): restores the
  // small swirls that numerical diffusion of semi-Lagrangian advection removes; 0 turns it off.
  double vorticity_confinement = 0.3;
  // Second-order (MacCormack, clamped) advection of density and velocity; false: first-order
  // semi-Lagrangian, which diffuses more but costs half.
  bool maccormack = true;
  // Midpoint (RK2) back-traces instead of Euler ones. Euler traces under MacCormack are what
  // Mantaflow (the paper's simulator) does; RK2 follows curved paths better but makes a substep
  // about 1.5x dearer (measured on the default grid).
  bool rk2_trace = false;

  // Inflow: a vertical cylinder near the bottom centre that injects density and upward
  // velocity every substep, modulated by smooth seeded noise in space (x, z) and time.
  bool inflow = true;
  // Centre of the source cylinder: x and z in world metres (the box is centred on x = z = 0),
  // and its height above the floor of the box, m, so that the source stays near the floor
  // whatever the box height (e.g. when a caller changes ny). Default: 15 mm above the floor.
  double inflow_x_m = 0.0;
  double inflow_z_m = 0.0;
  double inflow_elevation_m = 0.015;
  // Radius of the cylinder, m. 14 mm = 0.14 of the box width, as in Mantaflow's plume example.
  double inflow_radius_m = 0.014;
  // Height of the cylinder along y, m (centred on its centre).
  double inflow_height_m = 0.006;
  // Density the source holds (units of the density field, e.g. optical depth per metre once a
  // renderer scales it): inside the source, density = max(density, inflow_density * (1 + a n)).
  double inflow_density = 1.0;
  // Upward velocity the source imposes, m/s (before the projection adjusts it).
  double inflow_velocity_m_per_s = 0.1;
  // Noise amplitude a (dimensionless, in [0, 1]): the density target is scaled by (1 + a n0),
  // the upward velocity by (1 + a n1), and a lateral velocity a (n2, n3) * inflow velocity is
  // added, where n0..n3 are independent smooth noises in [-1, 1].
  double inflow_noise_amplitude = 0.5;
  // Correlation length of the noise across the source, m (lattice spacing of the value noise;
  // the simulator uses at least 2 voxels, as a finer lattice would only alias).
  double inflow_noise_scale_m = 0.004;
  // Correlation time of the noise, s (a new random lattice every period, blended smoothly).
  double inflow_noise_period_s = 0.05;
  // Time after which the source stops, s; the default 1e30 means never.
  double inflow_duration_s = 1.0e30;

  // Relative residual ||b - A q||_2 / ||b||_2 at which the pressure solve stops. 1e-6 makes the
  // remaining divergence a millionth of what the projection removed.
  double pressure_tolerance = 1e-6;
  // Cap on conjugate-gradient iterations per projection. The multigrid preconditioner needs
  // 5-15 (warm-started from the previous substep's pressure), so reaching 200 means something
  // is wrong; it is reported in SmokeStepStats::pressure_converged, not thrown.
  int pressure_max_iterations = 200;

  // OpenMP threads for the simulator's loops. 0: automatic, i.e. OpenMP's default
  // (OMP_NUM_THREADS) for grids of at least 2^18 cells and 1 below. On small grids a loop is
  // tens of microseconds of work and each ends in a barrier, which costs a scheduler slice when
  // the cores are shared (measured at 32x48x32 on 2 busy cores: 3.2 s serial, 44 s with 2
  // threads for 40 frames). Results are bitwise the same for any thread count.
  int threads = 0;

  // Centre of the source cylinder in world metres (from inflow_x_m, inflow_z_m and
  // inflow_elevation_m above the floor at y = -ny * voxel_size_m / 2).
  Eigen::Vector3d InflowCentre() const;

  // Empty if valid, else the first violated constraint, e.g.
  // "SmokeSimOptions::nx = 0, expected >= 8".
  std::string Check() const;

  // Test and demo preset: 32 x 48 x 32 voxels over the same 0.10 x 0.15 x 0.10 m box
  // (h = 3.125 mm), 25 ms frames, so 40 frames show the same 1 s as 100 default frames; all
  // other fields as the defaults.
  static SmokeSimOptions Small();
};

// What one StepFrame (or Project) did. Pressure numbers cover all substeps of the frame.
struct SmokeStepStats {
  int frame = 0;                       // index of the frame just completed (1 after the first)
  double time_s = 0.0;                 // simulated time at the end of the frame
  int substeps = 0;                    // substeps taken (>= options.substeps)
  int pressure_iterations = 0;         // CG iterations, summed over the substeps
  int max_pressure_iterations = 0;     // CG iterations of the hardest substep
  double pressure_residual = 0.0;      // largest final relative residual over the substeps
  bool pressure_converged = true;      // every solve reached pressure_tolerance
  double divergence_before_rms_per_s = 0.0;  // RMS cell divergence before the last projection
  double max_divergence_per_s = 0.0;   // max |div| of the face velocities at the end, 1/s
  double rms_divergence_per_s = 0.0;   // RMS div at the end, 1/s
  double max_speed_m_per_s = 0.0;      // max |face velocity component| at the end
  double total_mass = 0.0;             // sum(density) * h^3 at the end
};

class SmokeSimulator {
 public:
  // Throws std::invalid_argument(options.Check()) if the options are invalid. Starts at rest
  // (zero density and velocity), frame 0, time 0.
  explicit SmokeSimulator(const SmokeSimOptions& options);
  ~SmokeSimulator();
  // Movable, not copyable. A moved-from simulator may only be destroyed or assigned to.
  SmokeSimulator(SmokeSimulator&&) noexcept;
  SmokeSimulator& operator=(SmokeSimulator&&) noexcept;
  SmokeSimulator(const SmokeSimulator&) = delete;
  SmokeSimulator& operator=(const SmokeSimulator&) = delete;

  const SmokeSimOptions& options() const;
  // nx x ny x nz voxels of voxel_size_m, centred on the world origin.
  Grid grid() const;
  int frame() const;      // frames completed
  double time_s() const;  // simulated time, s

  // Advances one frame (all substeps).
  SmokeStepStats StepFrame();

  // Density at voxel centres, >= 0, on grid().
  const Volume& density() const;
  // Velocity at voxel centres, m/s, on grid(): the average of each cell's two opposite faces.
  // (Averaging does not keep the discrete MAC divergence exactly zero at the centres.)
  VectorVolume Velocity() const;

  // Max |div| over the cells, 1/s, and the RMS, of the current face velocities. Right after a
  // projection, RmsDivergence() / SmokeStepStats::divergence_before_rms_per_s is the solver's
  // relative residual (up to float rounding of the faces), which is how the tests compare them.
  double MaxDivergence() const;
  double RmsDivergence() const;
  // sum(density) * h^3 (density units times m^3).
  double TotalMass() const;
  // Density-weighted mean position, world metres; zero if there is no density.
  Eigen::Vector3d DensityCentroid() const;

  // For tests and custom scenes. Setters replace the state; they do not project.
  // Throws std::invalid_argument if the grid differs from grid() or a value is negative/NaN.
  void SetDensity(const Volume& density);
  // From collocated velocities (grid()): each face gets the mean of its two cells; wall faces
  // get 0; the open top face gets its cell's value.
  void SetVelocity(const VectorVolume& velocity);
  // Each face gets the matching component of velocity_m_per_s(p_world_m) at its centre; wall
  // faces get 0. Called serially (no OpenMP), so the function may throw; the state is then
  // unspecified but valid.
  void SetVelocityFromFunction(
      const std::function<Eigen::Vector3d(const Eigen::Vector3d& p_world_m)>& velocity_m_per_s);
  // One pressure projection of the current face velocities, alone (no time advance). The
  // stats' frame/time/substeps are the current ones; substeps = 0.
  SmokeStepStats Project();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tomofluid::synth
