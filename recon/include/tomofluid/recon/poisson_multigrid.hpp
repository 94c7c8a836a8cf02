// The pressure Poisson solver (multigrid-preconditioned CG): the smoke simulator's pressure
// projection and the velocity's implicit divergence step (volume_flow.cpp).
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

namespace tomofluid::recon {

// Solves A q = b on an nx x ny x nz cell grid, where A is the 7-point graph Laplacian with unit
// face weights: (A q)_c = sum over the face neighbours n of (q_c - q_n), plus q_c for each cell
// on the +y (top) side, whose ghost neighbour is held at q = 0 (Dirichlet, an open top). The
// other five sides are Neumann (solid walls: no term). A is symmetric positive definite.
//
// Vectors use a padded layout with one ghost layer: Index(i, j, k) =
// (i + 1) + (nx + 2) * ((j + 1) + (ny + 2) * (k + 1)); ghosts must hold 0 and stay 0.
//
// Preconditioner: one V-cycle of unsmoothed-aggregation multigrid. Each coarse level merges
// 2 x 2 x 2 cells (1 at the odd end of a dimension) and its operator is the exact Galerkin product
// P^T A P, which for a graph Laplacian is again a graph Laplacian (the face weights of the
// merged faces add up), so odd sizes such as 75 or 25 need no special case. Smoother: red-black
// Gauss-Seidel, red->black before and black->red after the coarse correction, and R = P^T, so
// the V-cycle is a symmetric operator; the coarse correction is over-weighted (the classic fix
// for piecewise-constant prolongation); the coarsest level (<= 512 cells) is solved by dense
// Cholesky. The V-cycle runs in float (CG itself in double); CG uses the flexible
// (Polak-Ribiere) beta, which tolerates the small nonlinearity that float rounding gives the
// preconditioner.
//
// Reductions are summed per z slice and then serially, so results do not depend on the number
// of OpenMP threads. Nothing here throws inside an OpenMP region (no allocation there).
class PoissonMultigrid {
 public:
  PoissonMultigrid() = default;
  // threads: OpenMP threads for the loops (1: serial).
  PoissonMultigrid(int nx, int ny, int nz, int threads);

  int nx() const { return levels_.front().nx; }
  int ny() const { return levels_.front().ny; }
  int nz() const { return levels_.front().nz; }
  std::size_t padded_size() const { return levels_.front().padded_size(); }
  std::size_t Index(int i, int j, int k) const { return levels_.front().Index(i, j, k); }
  int num_levels() const { return int(levels_.size()); }

  struct Result {
    int iterations = 0;
    double relative_residual = 0.0;  // true ||b - A q||_2 / ||b||_2 at exit (0 if b = 0)
    bool converged = true;
  };
  // q: initial guess on entry (warm start), solution on exit. b and q padded, ghosts 0.
  Result Solve(const std::vector<double>& b, std::vector<double>& q, double tolerance,
               int max_iterations);
  // y = A x (padded vectors).
  void Apply(const std::vector<double>& x, std::vector<double>& y) const;
  // One application of the preconditioner, z = M^-1 r (exposed for tests).
  void Precondition(const std::vector<double>& r, std::vector<double>& z);

 private:
  struct Level {
    int nx = 0, ny = 0, nz = 0;
    std::size_t sy = 0, sz = 0;  // padded strides of y and z
    std::size_t padded_size() const { return sz * std::size_t(nz + 2); }
    std::size_t Index(int i, int j, int k) const {
      return std::size_t(i + 1) + sy * std::size_t(j + 1) + sz * std::size_t(k + 1);
    }
    bool unit_weights = false;     // all interior weights 1 (the fine level): kernels skip them
    // Weight of the face to the +x / +y / +z neighbour (0 at that boundary and on ghosts).
    std::vector<float> wx, wy, wz;
    std::vector<float> dirichlet;  // Dirichlet part of the diagonal (for coarsening)
    std::vector<float> diag;       // diagonal of A (small integers, exact; 0 on ghosts)
    std::vector<float> inv_diag;   // 1 / diag (0 on ghosts), for the smoother
    // V-cycle vectors, in float: the preconditioner needs ~3 digits, and float halves the
    // memory traffic of the smoother, the solver's hot loop.
    std::vector<float> x, b, r;
  };

  // One V-cycle from this level down: levels_[level].x = M^-1 levels_[level].b.
  void Vcycle(int level);
  // y = A x on the fine level, or y = b - A x when b is not null (double, for CG).
  void ApplyLevel(const Level& L, const double* b, const double* x, double* y) const;

  int threads_ = 1;
  std::vector<Level> levels_;
  Eigen::LLT<Eigen::MatrixXd> coarse_llt_;
  Eigen::VectorXd coarse_rhs_;
  std::vector<double> r_, z_, p_, ap_;
  std::vector<double> partial_, partial2_;  // per-slice partial sums
};

}  // namespace tomofluid::recon
