// Internal: conjugate gradients on float vectors (dot products in double), shared by the
// split-Bregman x-step and the flow's implicit divergence step.
#pragma once

#include <cstddef>
#include <vector>

namespace tomofluid::recon::detail {

inline double Dot(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0.0;
#pragma omp parallel for reduction(+ : s) schedule(static)
  for (std::size_t i = 0; i < a.size(); ++i) s += double(a[i]) * b[i];
  return s;
}

// The indices [0, n) as a CG domain: f(i) for each in parallel, and the sum of f(i) as Dot
// takes it (the same loop and schedule: the same value).
struct WholeRange {
  std::size_t n;
  template <typename F>
  void ForEachIndex(F&& f) const {
#pragma omp parallel for schedule(static)
    for (std::size_t i = 0; i < n; ++i) f(i);
  }
  template <typename F>
  double SumIndex(F&& f) const {
    double s = 0.0;
#pragma omp parallel for reduction(+ : s) schedule(static)
    for (std::size_t i = 0; i < n; ++i) s += f(i);
    return s;
  }
};

// CG's vectors, kept between calls (one allocation for a whole solve).
struct CgScratch {
  std::vector<float> r, p, ap;
};

// Improves x toward the solution of A x = rhs (A symmetric positive definite, applied by
// apply(v, &Av)) from its value on entry, by at most max_iterations steps, stopping early when
// |rhs - A x| <= relative_tolerance |rhs| (0: only at an exact zero residual) or when A stops
// looking positive definite (rounding). Returns the steps taken.
//
// The vectors' arithmetic runs over `domain`'s indices only (WholeRange, or a VoxelDomain):
// outside it x, rhs and the vectors that apply reads must stay zero, and apply's output is not
// read. One pass for the x and r updates and |r|^2, one for p.
template <class Domain, class Apply>
int ConjugateGradient(const Domain& domain, Apply&& apply, const std::vector<float>& rhs,
                      std::vector<float>* x_io, int max_iterations, double relative_tolerance,
                      CgScratch* scratch) {
  std::vector<float>& x = *x_io;
  const std::size_t n = x.size();
  std::vector<float>&r = scratch->r, &p = scratch->p, &ap = scratch->ap;
  for (std::vector<float>* v : {&r, &p, &ap})
    if (v->size() != n) v->assign(n, 0.0f);
  apply(x, &ap);
  double rr = domain.SumIndex([&](std::size_t i) {
    r[i] = rhs[i] - ap[i];
    p[i] = r[i];
    return double(r[i]) * r[i];
  });
  const double stop2 =
      relative_tolerance > 0.0
          ? relative_tolerance * relative_tolerance *
                domain.SumIndex([&](std::size_t i) { return double(rhs[i]) * rhs[i]; })
          : 0.0;
  int k = 0;
  for (; k < max_iterations && rr > stop2; ++k) {
    apply(p, &ap);
    const double pap = domain.SumIndex([&](std::size_t i) { return double(p[i]) * ap[i]; });
    if (!(pap > 0.0)) break;
    const float step = float(rr / pap);
    const double rr_new = domain.SumIndex([&](std::size_t i) {
      x[i] += step * p[i];
      r[i] -= step * ap[i];
      return double(r[i]) * r[i];
    });
    const float beta = float(rr_new / rr);
    rr = rr_new;
    if (k + 1 < max_iterations && rr > stop2)  // else p is not needed again
      domain.ForEachIndex([&](std::size_t i) { p[i] = r[i] + beta * p[i]; });
  }
  return k;
}

// The same over all of x's indices.
template <class Apply>
int ConjugateGradient(Apply&& apply, const std::vector<float>& rhs, std::vector<float>* x_io,
                      int max_iterations, double relative_tolerance = 0.0) {
  CgScratch scratch;
  return ConjugateGradient(WholeRange{x_io->size()}, apply, rhs, x_io, max_iterations,
                           relative_tolerance, &scratch);
}

}  // namespace tomofluid::recon::detail
