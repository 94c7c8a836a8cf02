// The 3-D flow's row kernels (volume_flow_simd.hpp). Highway compiles this file once per target
// instruction set (foreach_target.h re-includes it); HWY_DYNAMIC_DISPATCH picks the best the CPU
// has. A row's full vectors, then its tail one lane at a time with the same code (a 1-lane tag).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "temporal/volume_flow_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep

#include <hwy/highway.h>

#include "temporal/volume_flow_simd.hpp"

HWY_BEFORE_NAMESPACE();
namespace tomofluid::recon::simd {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// Voxels [ix, ix + Lanes(d)) of FlowPrimal, with the divergences' x terms bx.
template <class D, class V = hn::Vec<D>>
HWY_INLINE void PrimalVoxels(D d, const FlowPrimalRow& a, int ix, const V bx[3]) {
  const V lt = hn::Set(d, a.lambda_theta), neg_lt = hn::Set(d, -a.lambda_theta);
  const V g0 = hn::LoadU(d, a.g[0] + ix), g1 = hn::LoadU(d, a.g[1] + ix),
          g2 = hn::LoadU(d, a.g[2] + ix);
  const V u0 = hn::LoadU(d, a.u[0] + ix), u1 = hn::LoadU(d, a.u[1] + ix),
          u2 = hn::LoadU(d, a.u[2] + ix);
  const V r = hn::LoadU(d, a.x1w + ix) - hn::LoadU(d, a.x0 + ix) +
              g0 * (u0 - hn::LoadU(d, a.u0[0] + ix)) + g1 * (u1 - hn::LoadU(d, a.u0[1] + ix)) +
              g2 * (u2 - hn::LoadU(d, a.u0[2] + ix));
  const V gg = g0 * g0 + g1 * g1 + g2 * g2;
  const auto below = hn::Lt(r, neg_lt * gg), above = hn::Gt(r, lt * gg);
  const auto mid = hn::Gt(gg, hn::Set(d, 1e-12f));
  const V safe_gg = hn::IfThenElse(mid, gg, hn::Set(d, 1.0f)), neg_r = hn::Neg(r);
  const V theta = hn::Set(d, a.theta);
  const V gv[3] = {g0, g1, g2}, uv[3] = {u0, u1, u2};
  for (int c = 0; c < 3; ++c) {
    const V step = hn::IfThenElse(
        below, lt * gv[c],
        hn::IfThenElse(above, neg_lt * gv[c],
                       hn::IfThenElse(mid, neg_r * gv[c] / safe_gg, hn::Zero(d))));
    const V v = uv[c] + step;
    const V div = bx[c] + (hn::LoadU(d, a.yh[c] + ix) - hn::LoadU(d, a.yl[c] + ix)) +
                  (hn::LoadU(d, a.zh[c] + ix) - hn::LoadU(d, a.zl[c] + ix));
    hn::StoreU(v + theta * div, d, a.u[c] + ix);
  }
}

void FlowPrimal(const FlowPrimalRow& a) {
  const hn::ScalableTag<float> d;
  const hn::CappedTag<float, 1> d1;
  using V1 = hn::Vec<decltype(d1)>;
  const int n = a.n;
  if (n == 1) {
    const V1 bx[3] = {hn::Zero(d1), hn::Zero(d1), hn::Zero(d1)};
    PrimalVoxels(d1, a, 0, bx);
    return;
  }
  {
    const V1 bx[3] = {hn::LoadU(d1, a.px[0]), hn::LoadU(d1, a.px[1]), hn::LoadU(d1, a.px[2])};
    PrimalVoxels(d1, a, 0, bx);
  }
  const int N = int(hn::Lanes(d));
  int ix = 1;
  for (; ix + N <= n - 1; ix += N) {
    hn::Vec<decltype(d)> bx[3];
    for (int c = 0; c < 3; ++c) bx[c] = hn::LoadU(d, a.px[c] + ix) - hn::LoadU(d, a.px[c] + ix - 1);
    PrimalVoxels(d, a, ix, bx);
  }
  for (; ix < n - 1; ++ix) {
    V1 bx[3];
    for (int c = 0; c < 3; ++c) bx[c] = hn::LoadU(d1, a.px[c] + ix) - hn::LoadU(d1, a.px[c] + ix - 1);
    PrimalVoxels(d1, a, ix, bx);
  }
  V1 bx[3];
  for (int c = 0; c < 3; ++c) bx[c] = hn::Zero(d1) - hn::LoadU(d1, a.px[c] + n - 2);
  PrimalVoxels(d1, a, n - 1, bx);
}

// Voxels [ix, ix + Lanes(d)) of FlowDual, with the x differences gx.
template <class D, class V = hn::Vec<D>>
HWY_INLINE void DualVoxels(D d, const FlowDualRow& a, int ix, V gx) {
  const V u = hn::LoadU(d, a.u + ix), tt = hn::Set(d, a.tt);
  const V gy = a.y_hi ? hn::LoadU(d, a.uy + ix) - u : hn::Zero(d);
  const V gz = a.z_hi ? hn::LoadU(d, a.uz + ix) - u : hn::Zero(d);
  const V denom = hn::Set(d, 1.0f) + tt * hn::Sqrt(gx * gx + gy * gy + gz * gz);
  const V g[3] = {gx, gy, gz};
  for (int k = 0; k < 3; ++k)
    hn::StoreU((hn::LoadU(d, a.p[k] + ix) + tt * g[k]) / denom, d, a.p[k] + ix);
}

void FlowDual(const FlowDualRow& a) {
  const hn::ScalableTag<float> d;
  const hn::CappedTag<float, 1> d1;
  const int n = a.n, N = int(hn::Lanes(d));
  int ix = 0;
  for (; ix + N <= n - 1; ix += N)
    DualVoxels(d, a, ix, hn::LoadU(d, a.u + ix + 1) - hn::LoadU(d, a.u + ix));
  for (; ix < n - 1; ++ix)
    DualVoxels(d1, a, ix, hn::LoadU(d1, a.u + ix + 1) - hn::LoadU(d1, a.u + ix));
  DualVoxels(d1, a, n - 1, hn::Zero(d1));
}

}  // namespace HWY_NAMESPACE
}  // namespace tomofluid::recon::simd
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace tomofluid::recon::simd {

HWY_EXPORT(FlowPrimal);
HWY_EXPORT(FlowDual);

void FlowPrimal(const FlowPrimalRow& row) { HWY_DYNAMIC_DISPATCH(FlowPrimal)(row); }
void FlowDual(const FlowDualRow& row) { HWY_DYNAMIC_DISPATCH(FlowDual)(row); }

}  // namespace tomofluid::recon::simd
#endif
