// The 3-D flow's row kernels (volume_flow_simd.hpp). Highway compiles this file once per target
// instruction set (foreach_target.h re-includes it); HWY_DYNAMIC_DISPATCH picks the best the CPU
// has. A row's full vectors, then its tail one lane at a time with the same code (a 1-lane tag).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "temporal/volume_flow_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep

#include <hwy/highway.h>

#include <cstdint>
#include <cstring>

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
  const V r = hn::LoadU(d, a.rho0 + ix) + (g0 * u0 + g1 * u1 + g2 * u2);
  const V gg = g0 * g0 + g1 * g1 + g2 * g2;
  const auto below = hn::Lt(r, neg_lt * gg), above = hn::Gt(r, lt * gg);
  const auto mid = hn::Gt(gg, hn::Set(d, 1e-12f));
  const V safe_gg = hn::IfThenElse(mid, gg, hn::Set(d, 1.0f));
  const V neg_r_gg = hn::Neg(r) / safe_gg;
  const V theta = hn::Set(d, a.theta);
  const V gv[3] = {g0, g1, g2}, uv[3] = {u0, u1, u2};
  for (int c = 0; c < 3; ++c) {
    const V step = hn::IfThenElse(
        below, lt * gv[c],
        hn::IfThenElse(above, neg_lt * gv[c],
                       hn::IfThenElse(mid, neg_r_gg * gv[c], hn::Zero(d))));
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
  const V inv = hn::Set(d, 1.0f) / (hn::Set(d, 1.0f) + tt * hn::Sqrt(gx * gx + gy * gy + gz * gz));
  const V g[3] = {gx, gy, gz};
  for (int k = 0; k < 3; ++k)
    hn::StoreU((hn::LoadU(d, a.p[k] + ix) + tt * g[k]) * inv, d, a.p[k] + ix);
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

// The trilinear sample of x1 at clamped coordinates (Sample in volume_flow.cpp): per axis the
// clamped coordinate's cell index and weight, then the cell's x pairs as 64-bit loads.
template <class D>
struct Axis {
  hn::Vec<hn::RebindToSigned<D>> i;
  hn::Vec<D> w;
};

template <class D>
HWY_INLINE Axis<D> Locate(D d, hn::Vec<D> q, int n) {
  const hn::RebindToSigned<D> di;
  const hn::Vec<D> lo = hn::Zero(d), hi = hn::Set(d, float(n - 1));
  const hn::Vec<D> c = hn::IfThenElse(hn::Lt(q, lo), lo, hn::IfThenElse(hn::Lt(hi, q), hi, q));
  Axis<D> a;
  a.i = hn::Min(hn::ConvertTo(di, c), hn::Set(di, n - 2 > 0 ? n - 2 : 0));
  a.w = c - hn::ConvertTo(d, a.i);
  return a;
}

template <class D, class V = hn::Vec<D>>
HWY_INLINE V Lerp(V a, V b, V t) {
  return a + t * (b - a);
}

// lo[j] = f[index[j] + offset], hi[j] = f[index[j] + offset + 1].
template <class D>
HWY_INLINE void Pairs(D d, const float* HWY_RESTRICT f, const int32_t* HWY_RESTRICT index,
                      std::ptrdiff_t offset, hn::Vec<D>& lo, hn::Vec<D>& hi) {
  HWY_ALIGN float pairs[2 * hn::MaxLanes(d)];
  for (std::size_t j = 0; j < hn::Lanes(d); ++j)
    std::memcpy(pairs + 2 * j, f + index[j] + offset, 8);
  hn::LoadInterleaved2(d, pairs, lo, hi);
}

// f (an nx x ny x nz field, nx >= 2) at the located coordinates.
template <class D, class V = hn::Vec<D>>
HWY_INLINE V TrilinearOf(D d, const float* HWY_RESTRICT f, int nx, int ny, int nz,
                         const Axis<D>& x, const Axis<D>& y, const Axis<D>& z) {
  const hn::RebindToSigned<D> di;
  const std::ptrdiff_t stride_y = nx, stride_z = std::ptrdiff_t(nx) * ny;
  const std::ptrdiff_t sy = ny > 1 ? stride_y : 0, sz = nz > 1 ? stride_z : 0;
  HWY_ALIGN int32_t index[hn::MaxLanes(di)];
  hn::Store(x.i + hn::Set(di, int32_t(stride_y)) * y.i + hn::Set(di, int32_t(stride_z)) * z.i, di,
            index);
  V p0, p1, p2, p3, p4, p5, p6, p7;
  Pairs(d, f, index, 0, p0, p1);
  Pairs(d, f, index, sy, p2, p3);
  Pairs(d, f, index, sz, p4, p5);
  Pairs(d, f, index, sz + sy, p6, p7);
  const V c00 = Lerp<D>(p0, p1, x.w), c10 = Lerp<D>(p2, p3, x.w);
  const V c01 = Lerp<D>(p4, p5, x.w), c11 = Lerp<D>(p6, p7, x.w);
  return Lerp<D>(Lerp<D>(c00, c10, y.w), Lerp<D>(c01, c11, y.w), z.w);
}

template <class D, class V = hn::Vec<D>>
HWY_INLINE V Trilinear(D d, const FlowWarpRow& a, const Axis<D>& x, const Axis<D>& y,
                       const Axis<D>& z) {
  return TrilinearOf(d, a.x1, a.nx, a.ny, a.nz, x, y, z);
}

// Lanes [ix, ix + Lanes(d)) of a row from u0 (rows of the lanes), into x1w and g.
template <class D, class V = hn::Vec<D>>
HWY_INLINE void WarpVoxels(D d, const FlowWarpRow& a, int ix, const float* u0x, const float* u0y,
                           const float* u0z, float* x1w, float* g0, float* g1, float* g2) {
  const V one = hn::Set(d, 1.0f), half = hn::Set(d, 0.5f);
  const V qx = hn::Iota(d, float(ix)) + hn::LoadU(d, u0x);
  const V qy = hn::Set(d, float(a.iy)) + hn::LoadU(d, u0y);
  const V qz = hn::Set(d, float(a.iz)) + hn::LoadU(d, u0z);
  const Axis<D> x = Locate(d, qx, a.nx), y = Locate(d, qy, a.ny), z = Locate(d, qz, a.nz);
  hn::StoreU(Trilinear(d, a, x, y, z), d, x1w);
  const Axis<D> xp = Locate(d, qx + one, a.nx), xm = Locate(d, qx - one, a.nx);
  hn::StoreU(half * (Trilinear(d, a, xp, y, z) - Trilinear(d, a, xm, y, z)), d, g0);
  const Axis<D> yp = Locate(d, qy + one, a.ny), ym = Locate(d, qy - one, a.ny);
  hn::StoreU(half * (Trilinear(d, a, x, yp, z) - Trilinear(d, a, x, ym, z)), d, g1);
  const Axis<D> zp = Locate(d, qz + one, a.nz), zm = Locate(d, qz - one, a.nz);
  hn::StoreU(half * (Trilinear(d, a, x, y, zp) - Trilinear(d, a, x, y, zm)), d, g2);
}

void FlowWarp(const FlowWarpRow& a) {
  const hn::ScalableTag<float> d;
  const int n = a.nx, N = int(hn::Lanes(d));
  int ix = 0;
  for (; ix + N <= n; ix += N)
    WarpVoxels(d, a, ix, a.u0[0] + ix, a.u0[1] + ix, a.u0[2] + ix, a.x1w + ix, a.g[0] + ix,
               a.g[1] + ix, a.g[2] + ix);
  if (ix == n) return;
  // The tail through whole vectors of copies (the lanes past the row sample clamped
  // positions and are dropped).
  const int k = n - ix;
  HWY_ALIGN float in[3][hn::MaxLanes(d)], out[4][hn::MaxLanes(d)];
  for (int c = 0; c < 3; ++c)
    for (int j = 0; j < N; ++j) in[c][j] = a.u0[c][ix + (j < k ? j : k - 1)];
  WarpVoxels(d, a, ix, in[0], in[1], in[2], out[0], out[1], out[2], out[3]);
  for (int j = 0; j < k; ++j) {
    a.x1w[ix + j] = out[0][j];
    for (int c = 0; c < 3; ++c) a.g[c][ix + j] = out[c + 1][j];
  }
}

// Lanes [ix, ix + Lanes(d)) of WarpByFlow's row: x1 at (ix + f_x, iy + f_y, iz + f_z), the flow
// interleaved (3 floats a voxel).
template <class D, class V = hn::Vec<D>>
HWY_INLINE void SampleVoxels(D d, const SampleByFlowRow& a, int ix, const float* flow,
                             float* out) {
  V fx, fy, fz;
  hn::LoadInterleaved3(d, flow, fx, fy, fz);
  const Axis<D> x = Locate(d, hn::Iota(d, float(ix)) + fx, a.nx);
  const Axis<D> y = Locate(d, hn::Set(d, float(a.iy)) + fy, a.ny);
  const Axis<D> z = Locate(d, hn::Set(d, float(a.iz)) + fz, a.nz);
  hn::StoreU(TrilinearOf(d, a.x1, a.nx, a.ny, a.nz, x, y, z), d, out);
}

void SampleByFlow(const SampleByFlowRow& a) {
  const hn::ScalableTag<float> d;
  const int n = a.nx, N = int(hn::Lanes(d));
  int ix = 0;
  for (; ix + N <= n; ix += N) SampleVoxels(d, a, ix, a.flow + 3 * std::ptrdiff_t(ix), a.out + ix);
  if (ix == n) return;
  // The tail through a whole vector of copies (the lanes past the row sample clamped
  // positions and are dropped).
  const int k = n - ix;
  HWY_ALIGN float in[3 * hn::MaxLanes(d)], out[hn::MaxLanes(d)];
  for (int j = 0; j < N; ++j)
    for (int c = 0; c < 3; ++c) in[3 * j + c] = a.flow[3 * std::ptrdiff_t(ix + (j < k ? j : k - 1)) + c];
  SampleVoxels(d, a, ix, in, out);
  for (int j = 0; j < k; ++j) a.out[ix + j] = out[j];
}

// Lanes [ix, ix + Lanes(d)) of Upsample's row.
template <class D, class V = hn::Vec<D>>
HWY_INLINE void UpsampleVoxels(D d, const UpsampleRow& a, int ix, float* out0, float* out1,
                               float* out2) {
  const V qx = (hn::Iota(d, float(ix)) + hn::Set(d, 0.5f)) * hn::Set(d, a.ratio[0]) -
               hn::Set(d, 0.5f);
  const Axis<D> x = Locate(d, qx, a.nx), y = Locate(d, hn::Set(d, a.y), a.ny),
                z = Locate(d, hn::Set(d, a.z), a.nz);
  float* out[3] = {out0, out1, out2};
  for (int c = 0; c < 3; ++c)
    hn::StoreU(TrilinearOf(d, a.u[c], a.nx, a.ny, a.nz, x, y, z) / hn::Set(d, a.ratio[c]), d,
               out[c]);
}

void Upsample(const UpsampleRow& a) {
  const hn::ScalableTag<float> d;
  const int n = a.n, N = int(hn::Lanes(d));
  int ix = 0;
  for (; ix + N <= n; ix += N) UpsampleVoxels(d, a, ix, a.out[0] + ix, a.out[1] + ix, a.out[2] + ix);
  if (ix == n) return;
  HWY_ALIGN float out[3][hn::MaxLanes(d)];  // lanes past the row: clamped samples, dropped
  UpsampleVoxels(d, a, ix, out[0], out[1], out[2]);
  for (int c = 0; c < 3; ++c)
    for (int j = 0; j < n - ix; ++j) a.out[c][ix + j] = out[c][j];
}

}  // namespace HWY_NAMESPACE
}  // namespace tomofluid::recon::simd
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace tomofluid::recon::simd {

HWY_EXPORT(FlowPrimal);
HWY_EXPORT(FlowDual);
HWY_EXPORT(FlowWarp);
HWY_EXPORT(SampleByFlow);
HWY_EXPORT(Upsample);

void FlowPrimal(const FlowPrimalRow& row) { HWY_DYNAMIC_DISPATCH(FlowPrimal)(row); }
void FlowDual(const FlowDualRow& row) { HWY_DYNAMIC_DISPATCH(FlowDual)(row); }
void FlowWarp(const FlowWarpRow& row) { HWY_DYNAMIC_DISPATCH(FlowWarp)(row); }
void SampleByFlow(const SampleByFlowRow& row) { HWY_DYNAMIC_DISPATCH(SampleByFlow)(row); }
void Upsample(const UpsampleRow& row) { HWY_DYNAMIC_DISPATCH(Upsample)(row); }

}  // namespace tomofluid::recon::simd
#endif
