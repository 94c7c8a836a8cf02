// SIMD kernels of the projector over bundles of 16 rays, and the whole-view forward projection
// of plane-separable views over stacks of 8 rays (see projector.hpp). Highway compiles
// this file once per target instruction set (foreach_target.h re-includes it) and
// HWY_DYNAMIC_DISPATCH picks the best one the CPU supports at run time, so one Release binary
// uses AVX-512 or AVX2 where they exist and still runs on any x86-64.
//
// The sample positions are the scalar kernels' (start, then += step each sample), so both see
// the same samples; the sums differ only in rounding (fused multiply-adds, another order).
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "projector/projector_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep

#include <hwy/highway.h>

#include <cstring>

#include "projector/projector_simd.hpp"

HWY_BEFORE_NAMESPACE();
namespace tomofluid::recon::simd {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

using Bundle = Projector::RayBundle;
constexpr int kLanes = Projector::kBundleLanes;
// At most 16 lanes a vector, so a bundle is a whole number of vectors on every target.
using DF = hn::CappedTag<float, kLanes>;
using DI = hn::RebindToSigned<DF>;
// The back-projection's lanes: 8 with AVX-512 (16 measured 1.2-1.7x slower on AMD Zen 5: a
// 512-bit store forwards slowly to the narrow loads of the read-modify-writes that read it
// back), 4 on the other targets (on AMD Zen 1, which splits 256-bit operations in two, AVX2
// with 4 lanes ran the back-projection 1.07-1.19x faster than with 8; docs/BENCHMARKS.md).
#if HWY_TARGET <= HWY_AVX3
using BackDF = hn::CappedTag<float, 8>;
#else
using BackDF = hn::CappedTag<float, 4>;
#endif
using BackDI = hn::RebindToSigned<BackDF>;
// Samples whose stencils the trilinear back-projection computes before it scatters them (even
// samples first, then odd: see BackwardBundles).
constexpr int kScatterBlock = 4;
// Samples whose stencils the trilinear forward projection computes before it loads their voxels
// (x86 targets without AVX-512: see ForwardTrilinear).
constexpr int kLocateBlock = 8;

// The x86 targets whose pair loads and float-to-int conversions below use raw intrinsics (the
// ones this project measures and tests on AMD Zen 1; AVX-512 keeps Highway's generic ops).
#if HWY_ARCH_X86 && (HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_SSE4)
#define TOMOFLUID_PAIRS_X86 1
#else
#define TOMOFLUID_PAIRS_X86 0
#endif

#if TOMOFLUID_PAIRS_X86
// The 64-bit pairs at p0 and p1 as one 128-bit register (p0's in the low half).
HWY_INLINE __m128 PairsOf(const float* HWY_RESTRICT p0, const float* HWY_RESTRICT p1) {
  const __m128 lo = _mm_castsi128_ps(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p0)));
  return _mm_loadh_pi(lo, reinterpret_cast<const __m64*>(p1));
}
#endif

// Truncation to int of coordinates that are >= 0 and far below 2^31 (inside the padded box):
// the plain conversion instruction, without the fix-up for out-of-range inputs that
// hn::ConvertTo adds (5 instructions instead of 1 on x86).
template <class D>
HWY_INLINE hn::Vec<hn::RebindToSigned<D>> TruncateToInt(D d, hn::Vec<D> v) {
  (void)d;
#if TOMOFLUID_PAIRS_X86
  if constexpr (sizeof(v.raw) == 16) {
    return hn::Vec<hn::RebindToSigned<D>>{_mm_cvttps_epi32(v.raw)};
#if HWY_TARGET == HWY_AVX2
  } else if constexpr (sizeof(v.raw) == 32) {
    return hn::Vec<hn::RebindToSigned<D>>{_mm256_cvttps_epi32(v.raw)};
#endif
  } else {
    return hn::ConvertTo(hn::RebindToSigned<D>(), v);
  }
#else
  return hn::ConvertTo(hn::RebindToSigned<D>(), v);
#endif
}

// lo[k] = base[index[k]], hi[k] = base[index[k] + 1] for the lanes of d: the two x-neighbours
// of a stencil row, one 64-bit load a lane. On the CPUs measured (AMD Zen 5, Zen 1) scalar loads
// beat the hardware gathers of AVX2 and AVX-512 about twofold here, and pairs halve the loads.
// With 4 or 8 lanes on x86 the pairs go straight into registers in the order (0, 1 | 4, 5) and
// (2, 3 | 6, 7), so that one in-lane shuffle (shufps) per half splits them in lane order: no
// cross-lane permute (slow on Zen 1) and no round trip through memory.
template <class D>
HWY_INLINE void LoadPairs(D d, const float* HWY_RESTRICT base, const int32_t* HWY_RESTRICT index,
                          hn::Vec<D>& lo, hn::Vec<D>& hi) {
#if TOMOFLUID_PAIRS_X86
  if constexpr (sizeof(lo.raw) == 16) {
    const __m128 a = PairsOf(base + index[0], base + index[1]);
    const __m128 b = PairsOf(base + index[2], base + index[3]);
    lo = hn::Vec<D>{_mm_shuffle_ps(a, b, _MM_SHUFFLE(2, 0, 2, 0))};
    hi = hn::Vec<D>{_mm_shuffle_ps(a, b, _MM_SHUFFLE(3, 1, 3, 1))};
    return;
  }
#if HWY_TARGET == HWY_AVX2
  if constexpr (sizeof(lo.raw) == 32) {
    const __m256 a = _mm256_insertf128_ps(
        _mm256_castps128_ps256(PairsOf(base + index[0], base + index[1])),
        PairsOf(base + index[4], base + index[5]), 1);
    const __m256 b = _mm256_insertf128_ps(
        _mm256_castps128_ps256(PairsOf(base + index[2], base + index[3])),
        PairsOf(base + index[6], base + index[7]), 1);
    lo = hn::Vec<D>{_mm256_shuffle_ps(a, b, _MM_SHUFFLE(2, 0, 2, 0))};
    hi = hn::Vec<D>{_mm256_shuffle_ps(a, b, _MM_SHUFFLE(3, 1, 3, 1))};
    return;
  }
#endif
#endif
  HWY_ALIGN float pairs[2 * kLanes];
  for (std::size_t j = 0; j < hn::Lanes(d); ++j) std::memcpy(pairs + 2 * j, base + index[j], 8);
  hn::LoadInterleaved2(d, pairs, lo, hi);
}

// c[0] += w[0], c[1] += w[1] as one 64-bit read-modify-write.
HWY_INLINE void AddPair(float* HWY_RESTRICT c, const float* HWY_RESTRICT w) {
  const hn::CappedTag<float, 2> d2;
  hn::StoreU(hn::Add(hn::LoadU(d2, c), hn::LoadU(d2, w)), d2, c);
}

// The order in which the back-projection adds the lanes' stencils in: 0, N/2, 1, N/2 + 1, ...
// Neighbouring lanes hold neighbouring rays, which share voxels; with another lane's additions
// between them, one lane's read-modify-write does not wait for the store of the one before.
HWY_INLINE std::size_t Interleaved(std::size_t jj, std::size_t N) {
  return N < 2 ? jj : (jj >> 1) + (jj & 1) * (N >> 1);
}

// The largest of n[0 .. count).
inline int MaxOf(const int32_t* n, std::size_t count) {
  int m = 0;
  for (std::size_t j = 0; j < count; ++j) m = n[j] > m ? n[j] : m;
  return m;
}

// One group of lanes (a vector's worth) of a bundle, marching sample by sample.
// One group of lanes (a vector's worth) of a bundle, marching sample by sample, and the stencil
// of the current sample: its base index (zero in inactive lanes, a valid address) and its
// fractions. Forward and back locate samples with the same operations, so they see the same
// stencils.
template <class D>
struct RayLanes {
  using DIn = hn::RebindToSigned<D>;
  hn::Vec<D> gx, gy, gz, dx, dy, dz;
  hn::Vec<DIn> index;
  hn::Vec<D> fx, fy, fz;
  RayLanes(const Bundle& b, std::size_t g) {
    const D df;
    gx = hn::Load(df, b.sx + g), gy = hn::Load(df, b.sy + g), gz = hn::Load(df, b.sz + g);
    dx = hn::Load(df, b.dx + g), dy = hn::Load(df, b.dy + g), dz = hn::Load(df, b.dz + g);
  }
  // The trilinear stencil; sz, sy: the padded strides.
  void Locate(hn::Mask<DIn> active, hn::Vec<DIn> sz, hn::Vec<DIn> sy) {
    const D df;
    const auto ix = TruncateToInt(df, gx), iy = TruncateToInt(df, gy), iz = TruncateToInt(df, gz);
    fx = hn::Sub(gx, hn::ConvertTo(df, ix));
    fy = hn::Sub(gy, hn::ConvertTo(df, iy));
    fz = hn::Sub(gz, hn::ConvertTo(df, iz));
    index = hn::IfThenElseZero(active, hn::Add(ix, hn::Add(hn::Mul(iz, sz), hn::Mul(iy, sy))));
  }
  // The bilinear stencil of planar lanes; plane: the padded offset of their plane (fy unused).
  void LocatePlanar(hn::Mask<DIn> active, hn::Vec<DIn> sz, hn::Vec<DIn> plane) {
    const D df;
    const auto ix = TruncateToInt(df, gx), iz = TruncateToInt(df, gz);
    fx = hn::Sub(gx, hn::ConvertTo(df, ix));
    fz = hn::Sub(gz, hn::ConvertTo(df, iz));
    index = hn::IfThenElseZero(active, hn::Add(hn::Add(ix, hn::Mul(iz, sz)), plane));
  }
  hn::Vec<DIn> Plane(hn::Vec<DIn> sy) const { return hn::Mul(TruncateToInt(D(), gy), sy); }
  void Step() {
    gx = hn::Add(gx, dx);
    gy = hn::Add(gy, dy);
    gz = hn::Add(gz, dz);
  }
  void StepPlanar() {
    gx = hn::Add(gx, dx);
    gz = hn::Add(gz, dz);
  }
};

// The trilinear samples of the lanes of d at the stencils (base, fx, fy, fz).
template <class D>
HWY_INLINE hn::Vec<D> Trilinear(D d, const float* HWY_RESTRICT x, std::ptrdiff_t sz,
                                std::ptrdiff_t sy, const int32_t* HWY_RESTRICT base,
                                hn::Vec<D> fx, hn::Vec<D> fy, hn::Vec<D> fz) {
  hn::Vec<D> c000, c100, c001, c101, c010, c110, c011, c111;
  LoadPairs(d, x, base, c000, c100);
  LoadPairs(d, x + sz, base, c001, c101);
  LoadPairs(d, x + sy, base, c010, c110);
  LoadPairs(d, x + sy + sz, base, c011, c111);
  const auto c00 = hn::MulAdd(fx, hn::Sub(c100, c000), c000);
  const auto c01 = hn::MulAdd(fx, hn::Sub(c101, c001), c001);
  const auto c10 = hn::MulAdd(fx, hn::Sub(c110, c010), c010);
  const auto c11 = hn::MulAdd(fx, hn::Sub(c111, c011), c011);
  const auto c0 = hn::MulAdd(fz, hn::Sub(c01, c00), c00);
  const auto c1 = hn::MulAdd(fz, hn::Sub(c11, c10), c10);
  return hn::MulAdd(fy, hn::Sub(c1, c0), c0);
}

#if TOMOFLUID_PAIRS_X86
// The forward projection of trilinear lanes [g, g + 4) of bundle b into sums + g, on the x86
// targets without AVX-512, in 128-bit vectors (with AVX2's FMA), in blocks of kLocateBlock
// samples: the stencils (base index, fractions) of a block first, into a buffer, then their
// loads and interpolation. In one loop, each sample's loads wait on its index (conversions,
// multiplies, extractions) and its interpolation on the loads, one long chain of vector
// operations per sample, and on AMD Zen 1 the samples hardly overlapped: the 3-view perspective
// forward projection ran at 2.0-2.1x the scalar reference (AVX2, 8 lanes), 2.4x in blocks (8
// lanes) and 2.5-2.7x in blocks of 4 lanes, where 256-bit AVX2 spends a lane insert and twice
// the shuffle operations per pair load on a CPU that splits them in two (docs/BENCHMARKS.md).
using TriDF = hn::CappedTag<float, 4>;
HWY_INLINE void ForwardTrilinear(const Bundle& b, std::size_t g, const float* x,
                                 std::ptrdiff_t sz, std::ptrdiff_t sy, float* sums) {
  const TriDF df;
  const hn::RebindToSigned<TriDF> di;
  constexpr std::size_t N = 4;
  const int max_n = MaxOf(b.n + g, N);
  if (max_n == 0) {
    hn::Store(hn::Zero(df), df, sums + g);
    return;
  }
  const auto vsz = hn::Set(di, int32_t(sz)), vsy = hn::Set(di, int32_t(sy));
  const auto n = hn::Load(di, b.n + g);
  RayLanes<TriDF> r(b, g);
  auto acc = hn::Zero(df);
  HWY_ALIGN int32_t block_base[kLocateBlock * N];
  HWY_ALIGN float block_f[3 * kLocateBlock * N];
  for (int i0 = 0; i0 < max_n; i0 += kLocateBlock) {
    const int i1 = i0 + kLocateBlock < max_n ? i0 + kLocateBlock : max_n;
    for (int i = i0; i < i1; ++i) {
      r.Locate(hn::Lt(hn::Set(di, i), n), vsz, vsy);
      const std::size_t o = std::size_t(i - i0) * N;
      hn::Store(r.index, di, block_base + o);
      hn::Store(r.fx, df, block_f + 3 * o);
      hn::Store(r.fy, df, block_f + 3 * o + N);
      hn::Store(r.fz, df, block_f + 3 * o + 2 * N);
      r.Step();
    }
    for (int i = i0; i < i1; ++i) {
      const std::size_t o = std::size_t(i - i0) * N;
      const float* f = block_f + 3 * o;
      const auto value = Trilinear(df, x, sz, sy, block_base + o, hn::Load(df, f),
                                   hn::Load(df, f + N), hn::Load(df, f + 2 * N));
      const auto active = hn::Lt(hn::Set(di, i), n);
      acc = hn::IfThenElse(hn::RebindMask(df, active), hn::Add(acc, value), acc);
    }
  }
  hn::Store(hn::Mul(acc, hn::Load(df, b.dt + g)), df, sums + g);
}
#endif

void ForwardBundles(const Bundle* bundles, std::size_t count, const float* x, std::ptrdiff_t sz,
                    std::ptrdiff_t sy, float* image) {
  const DF df;
  const DI di;
  const std::size_t N = hn::Lanes(df);
  const auto vsz = hn::Set(di, int32_t(sz)), vsy = hn::Set(di, int32_t(sy));
  const float* x_z = x + sz;
  HWY_ALIGN float sums[kLanes];
  HWY_ALIGN int32_t idx[kLanes];
  for (std::size_t k = 0; k < count; ++k) {
    const Bundle& b = bundles[k];
#if TOMOFLUID_PAIRS_X86
    if (!b.planar) {
      for (std::size_t g = 0; g < std::size_t(kLanes); g += 4)
        ForwardTrilinear(b, g, x, sz, sy, sums);
      for (int j = 0; j < kLanes; ++j)
        if (b.pixel[j] >= 0) image[b.pixel[j]] += sums[j];
      continue;
    }
#endif
    for (std::size_t g = 0; g < std::size_t(kLanes); g += N) {
      const int max_n = MaxOf(b.n + g, N);
      if (max_n == 0) {
        hn::Store(hn::Zero(df), df, sums + g);
        continue;
      }
      const auto n = hn::Load(di, b.n + g);
      RayLanes<decltype(df)> r(b, g);
      auto acc = hn::Zero(df);
      if (b.planar) {
        // Every lane on a plane of voxel centres: the bilinear stencil in x and z.
        const auto plane = r.Plane(vsy);
        for (int i = 0; i < max_n; ++i) {
          const auto active = hn::Lt(hn::Set(di, i), n);
          r.LocatePlanar(active, vsz, plane);
          hn::Store(r.index, di, idx);
          hn::Vec<DF> c00, c10, c01, c11;
          LoadPairs(df, x, idx, c00, c10);
          LoadPairs(df, x_z, idx, c01, c11);
          const auto c0 = hn::MulAdd(r.fx, hn::Sub(c10, c00), c00);
          const auto c1 = hn::MulAdd(r.fx, hn::Sub(c11, c01), c01);
          const auto value = hn::MulAdd(r.fz, hn::Sub(c1, c0), c0);
          acc = hn::IfThenElse(hn::RebindMask(df, active), hn::Add(acc, value), acc);
          r.StepPlanar();
        }
      } else {
        // Trilinear lanes, AVX-512 and the other targets (AVX2 and SSE4: ForwardTrilinear).
        for (int i = 0; i < max_n; ++i) {
          const auto active = hn::Lt(hn::Set(di, i), n);
          r.Locate(active, vsz, vsy);
          hn::Store(r.index, di, idx);
          const auto value = Trilinear(df, x, sz, sy, idx, r.fx, r.fy, r.fz);
          acc = hn::IfThenElse(hn::RebindMask(df, active), hn::Add(acc, value), acc);
          r.Step();
        }
      }
      hn::Store(hn::Mul(acc, hn::Load(df, b.dt + g)), df, sums + g);
    }
    for (int j = 0; j < kLanes; ++j)
      if (b.pixel[j] >= 0) image[b.pixel[j]] += sums[j];
  }
}

// Stacks: the 8 lanes sample the same (x, z) positions on 8 planes, so the stencil (base index
// and bilinear weights) is computed once per sample for all of them, and no lane is ever idle
// (they have the same n). The x-pairs of the 8 planes stay interleaved: pair k of lane j times
// the weight pair of its row, (w0 - w0 fx, w0 fx) for row z and (w1 - w1 fx, w1 fx) for row
// z + 1 with w1 = fz, w0 = 1 - fz (the back-projection's weights for a unit value), summed per
// lane; the two floats of each lane's pair are added once, at the end of the ray.
using Stack = Projector::RayStack;
constexpr int kStackLanes = Projector::kStackLanes;

bool HasForwardStacks() { return TOMOFLUID_PAIRS_X86 != 0; }

#if TOMOFLUID_PAIRS_X86
// The weight pairs of one sample: lo = rows z (both halves), hi = row z + 1.
HWY_INLINE void StackWeights(float fx, float fz, __m128* w_z, __m128* w_z1) {
  const float w1 = fz, w0 = 1.0f - fz;
  const float a0 = w0 * fx, a1 = w1 * fx;
  const __m128 w = _mm_setr_ps(w0 - a0, a0, w1 - a1, a1);
  *w_z = _mm_movelh_ps(w, w);
  *w_z1 = _mm_movehl_ps(w, w);
}
#endif

void ForwardStacks(const Stack* stacks, std::size_t count, const float* x, std::ptrdiff_t sz,
                   std::ptrdiff_t sy, float* image) {
  for (std::size_t k = 0; k < count; ++k) {
    const Stack& st = stacks[k];
    // Lanes past count repeat the last used plane (valid addresses; their sums are dropped).
    const float* p[kStackLanes];
    for (int j = 0; j < kStackLanes; ++j)
      p[j] = x + sy * std::ptrdiff_t(st.py0 + (j < st.count ? j : st.count - 1));
    float gx = st.sx, gz = st.sz;
    HWY_ALIGN float sums[kStackLanes];
#if TOMOFLUID_PAIRS_X86
    // Lane pairs (0, 1), (2, 3), (4, 5), (6, 7) in 128-bit registers, one accumulator per row,
    // also with AVX2 (with its FMA): on AMD Zen 1, which splits 256-bit operations in two,
    // 256-bit registers of lanes (0-3) and (4-7) ran the orthographic forward projection at
    // 3.2-3.4x the scalar reference, 128-bit ones at 4.1-4.2x (docs/BENCHMARKS.md).
    __m128 acc[2][4];
    for (auto& row : acc)
      for (__m128& a : row) a = _mm_setzero_ps();
    for (int i = 0; i < st.n; ++i) {
      const int ix = int(gx), iz = int(gz);
      const float fx = gx - float(ix), fz = gz - float(iz);
      const std::ptrdiff_t o = ix + sz * iz, o1 = o + sz;
      __m128 wz, wz1;
      StackWeights(fx, fz, &wz, &wz1);
      for (int m = 0; m < 4; ++m) {
#if HWY_TARGET == HWY_AVX2
        acc[0][m] = _mm_fmadd_ps(PairsOf(p[2 * m] + o, p[2 * m + 1] + o), wz, acc[0][m]);
        acc[1][m] = _mm_fmadd_ps(PairsOf(p[2 * m] + o1, p[2 * m + 1] + o1), wz1, acc[1][m]);
#else
        acc[0][m] = _mm_add_ps(acc[0][m], _mm_mul_ps(PairsOf(p[2 * m] + o, p[2 * m + 1] + o), wz));
        acc[1][m] =
            _mm_add_ps(acc[1][m], _mm_mul_ps(PairsOf(p[2 * m] + o1, p[2 * m + 1] + o1), wz1));
#endif
      }
      gx += st.dx;
      gz += st.dz;
    }
    for (int m = 0; m < 4; m += 2) {
      const __m128 h = _mm_hadd_ps(_mm_add_ps(acc[0][m], acc[1][m]),
                                   _mm_add_ps(acc[0][m + 1], acc[1][m + 1]));
      _mm_store_ps(sums + 2 * m, h);
    }
#else
    // Never dispatched (HasForwardStacks() is false here); the same sums, lane by lane.
    for (int j = 0; j < kStackLanes; ++j) sums[j] = 0.0f;
    for (int i = 0; i < st.n; ++i) {
      const int ix = int(gx), iz = int(gz);
      const float fx = gx - float(ix), fz = gz - float(iz);
      const float w1 = fz, w0 = 1.0f - fz;
      const std::ptrdiff_t o = ix + sz * iz;
      for (int j = 0; j < kStackLanes; ++j) {
        const float* c = p[j] + o;
        sums[j] += (w0 - w0 * fx) * c[0] + w0 * fx * c[1] + (w1 - w1 * fx) * c[sz] +
                   w1 * fx * c[sz + 1];
      }
      gx += st.dx;
      gz += st.dz;
    }
#endif
    for (int j = 0; j < st.count; ++j) image[st.pixel[j]] += sums[j] * st.dt;
  }
}

void BackwardBundles(const Bundle* bundles, std::size_t count, const float* image,
                     std::ptrdiff_t sz, std::ptrdiff_t sy, float* out) {
  const BackDF df;
  const BackDI di;
  const std::size_t N = hn::Lanes(df);
  const auto vsz = hn::Set(di, int32_t(sz)), vsy = hn::Set(di, int32_t(sy));
  HWY_ALIGN float weight[kLanes];
  HWY_ALIGN int32_t n_used[kLanes];
  // One planar sample's stencil for each lane of a group: its base index, and the weights of
  // its 2 x-pairs, interleaved (pair k of lane j: w[k][2 j], w[k][2 j + 1]).
  HWY_ALIGN int32_t base[kLanes];
  HWY_ALIGN float w[2][2 * kLanes];
  for (std::size_t k = 0; k < count; ++k) {
    const Bundle& b = bundles[k];
    for (int j = 0; j < kLanes; ++j) {
      weight[j] = b.pixel[j] >= 0 ? image[b.pixel[j]] * b.dt[j] : 0.0f;
      n_used[j] = weight[j] != 0.0f ? b.n[j] : 0;
    }
    for (std::size_t g = 0; g < std::size_t(kLanes); g += N) {
      const int max_n = MaxOf(n_used + g, N);
      if (max_n == 0) continue;
      const auto n = hn::Load(di, n_used + g);
      const auto wv = hn::Load(df, weight + g);
      RayLanes<decltype(df)> r(b, g);
      if (b.planar) {
        const auto plane = r.Plane(vsy);
        for (int i = 0; i < max_n; ++i) {
          r.LocatePlanar(hn::Lt(hn::Set(di, i), n), vsz, plane);
          hn::Store(r.index, di, base);
          const auto w1 = hn::Mul(wv, r.fz), w0 = hn::Sub(wv, w1);
          const auto a0 = hn::Mul(w0, r.fx), a1 = hn::Mul(w1, r.fx);
          hn::StoreInterleaved2(hn::Sub(w0, a0), a0, df, w[0]);
          hn::StoreInterleaved2(hn::Sub(w1, a1), a1, df, w[1]);
          const int32_t* used = n_used + g;
          for (std::size_t jj = 0; jj < N; ++jj) {
            const std::size_t j = Interleaved(jj, N);
            if (i >= used[j]) continue;
            float* c = out + base[j];
            AddPair(c, w[0] + 2 * j);
            AddPair(c + sz, w[1] + 2 * j);
          }
          r.StepPlanar();
        }
      } else {
        // Blocks of kScatterBlock samples: their stencils first, then the scatter, even samples
        // before odd ones. A lane's consecutive samples, one voxel apart, share voxels, and the
        // pair one read-modify-write stores often overlaps by one float the pair the next
        // sample's loads (x and x + 1, then x + 1 and x + 2), which a store cannot forward: the
        // load waits until the store has reached the cache. Two samples apart they rarely
        // overlap. Measured on AMD Zen 1: the 3-view perspective back-projection 1.69-1.73x the
        // scalar reference in sample order, 2.38-2.45x so (docs/BENCHMARKS.md).
        HWY_ALIGN int32_t block_base[kScatterBlock * kLanes];
        HWY_ALIGN float block_w[kScatterBlock * 8 * kLanes];
        const int32_t* used = n_used + g;
        for (int i0 = 0; i0 < max_n; i0 += kScatterBlock) {
          const int i1 = i0 + kScatterBlock < max_n ? i0 + kScatterBlock : max_n;
          for (int i = i0; i < i1; ++i) {
            r.Locate(hn::Lt(hn::Set(di, i), n), vsz, vsy);
            hn::Store(r.index, di, block_base + (i - i0) * N);
            const auto fx = r.fx, fy = r.fy, fz = r.fz;
            const auto w1 = hn::Mul(wv, fy), w0 = hn::Sub(wv, w1);
            const auto w01 = hn::Mul(w0, fz), w00 = hn::Sub(w0, w01);
            const auto w11 = hn::Mul(w1, fz), w10 = hn::Sub(w1, w11);
            const auto a00 = hn::Mul(w00, fx), a01 = hn::Mul(w01, fx);
            const auto a10 = hn::Mul(w10, fx), a11 = hn::Mul(w11, fx);
            // The 4 x-pairs of every lane, pair k of lane j at wi[2 k N + 2 j].
            float* wi = block_w + std::size_t(i - i0) * 8 * N;
            hn::StoreInterleaved2(hn::Sub(w00, a00), a00, df, wi);
            hn::StoreInterleaved2(hn::Sub(w01, a01), a01, df, wi + 2 * N);
            hn::StoreInterleaved2(hn::Sub(w10, a10), a10, df, wi + 4 * N);
            hn::StoreInterleaved2(hn::Sub(w11, a11), a11, df, wi + 6 * N);
            r.Step();
          }
          for (int parity = 0; parity < 2; ++parity) {
            for (int i = i0 + parity; i < i1; i += 2) {
              const int32_t* bi = block_base + (i - i0) * N;
              const float* wi = block_w + std::size_t(i - i0) * 8 * N;
              for (std::size_t jj = 0; jj < N; ++jj) {
                const std::size_t j = Interleaved(jj, N);
                if (i >= used[j]) continue;
                float* c = out + bi[j];
                AddPair(c, wi + 2 * j);
                AddPair(c + sz, wi + 2 * N + 2 * j);
                AddPair(c + sy, wi + 4 * N + 2 * j);
                AddPair(c + sy + sz, wi + 6 * N + 2 * j);
              }
            }
          }
        }
      }
    }
  }
}

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

}  // namespace HWY_NAMESPACE
}  // namespace tomofluid::recon::simd
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace tomofluid::recon::simd {

HWY_EXPORT(ForwardBundles);
HWY_EXPORT(BackwardBundles);
HWY_EXPORT(ForwardStacks);
HWY_EXPORT(HasForwardStacks);
HWY_EXPORT(TargetName);

void ForwardBundles(const Projector::RayBundle* bundles, std::size_t count, const float* x,
                    std::ptrdiff_t sz, std::ptrdiff_t sy, float* image) {
  HWY_DYNAMIC_DISPATCH(ForwardBundles)(bundles, count, x, sz, sy, image);
}

void BackwardBundles(const Projector::RayBundle* bundles, std::size_t count, const float* image,
                     std::ptrdiff_t sz, std::ptrdiff_t sy, float* out) {
  HWY_DYNAMIC_DISPATCH(BackwardBundles)(bundles, count, image, sz, sy, out);
}

void ForwardStacks(const Projector::RayStack* stacks, std::size_t count, const float* x,
                   std::ptrdiff_t sz, std::ptrdiff_t sy, float* image) {
  HWY_DYNAMIC_DISPATCH(ForwardStacks)(stacks, count, x, sz, sy, image);
}

bool HasForwardStacks() { return HWY_DYNAMIC_DISPATCH(HasForwardStacks)(); }

const char* TargetName() { return HWY_DYNAMIC_DISPATCH(TargetName)(); }

}  // namespace tomofluid::recon::simd
#endif
