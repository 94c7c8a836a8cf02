// The instruction sets among which the projector's SIMD kernels are compared, for benchmarks
// and tests (bench_projector, Projector.SimdMatchesScalarReference): Highway's dispatch is
// restricted to one at a time.
#pragma once

#include <cstdint>
#include <vector>

#include <hwy/targets.h>

namespace tomofluid::recon {

// Highway's AVX-512 (HWY_AVX3), AVX2 and SSE4 targets that this CPU supports, best first. Call
// it while the dispatch is not restricted (RestrictSimdTarget narrows hwy::SupportedTargets).
inline std::vector<int64_t> ComparedSimdTargets() {
  const int64_t supported = hwy::SupportedTargets();
  std::vector<int64_t> targets;
  for (const int64_t t : {int64_t(HWY_AVX3), int64_t(HWY_AVX2), int64_t(HWY_SSE4)})
    if (supported & t) targets.push_back(t);
  return targets;
}

// Restricts the dispatch of every SIMD kernel to target (one of ComparedSimdTargets(); the
// scalar fallback stays allowed, as Highway requires); 0: back to what the CPU has.
inline void RestrictSimdTarget(int64_t target) {
  hwy::SetSupportedTargetsForTest(target == 0 ? 0 : target | HWY_SCALAR);
}

}  // namespace tomofluid::recon
