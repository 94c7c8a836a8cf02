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

// Improves x toward the solution of A x = rhs (A symmetric positive definite, applied by
// apply(v, &Av)) from its value on entry, by at most max_iterations steps, stopping early when
// |rhs - A x| <= relative_tolerance |rhs| (0: only at an exact zero residual) or when A stops
// looking positive definite (rounding). Returns the steps taken.
template <class Apply>
int ConjugateGradient(Apply&& apply, const std::vector<float>& rhs, std::vector<float>* x_io,
                      int max_iterations, double relative_tolerance = 0.0) {
  std::vector<float>& x = *x_io;
  const std::size_t n = x.size();
  std::vector<float> r(n), p, ap(n);
  apply(x, &ap);
  for (std::size_t i = 0; i < n; ++i) r[i] = rhs[i] - ap[i];
  p = r;
  const double stop2 =
      relative_tolerance > 0.0 ? relative_tolerance * relative_tolerance * Dot(rhs, rhs) : 0.0;
  double rr = Dot(r, r);
  int k = 0;
  for (; k < max_iterations && rr > stop2; ++k) {
    apply(p, &ap);
    const double pap = Dot(p, ap);
    if (!(pap > 0.0)) break;
    const float step = float(rr / pap);
    for (std::size_t i = 0; i < n; ++i) {
      x[i] += step * p[i];
      r[i] -= step * ap[i];
    }
    const double rr_new = Dot(r, r);
    const float beta = float(rr_new / rr);
    rr = rr_new;
    for (std::size_t i = 0; i < n; ++i) p[i] = r[i] + beta * p[i];
  }
  return k;
}

}  // namespace tomofluid::recon::detail
