// The projector's SIMD kernels over ray bundles (projector_simd.cpp), compiled for every
// instruction set Highway targets and dispatched at run time to the best the CPU has.
#pragma once

#include <cstddef>

#include "tomofluid/recon/projector.hpp"

namespace tomofluid::recon::simd {

// image[pixel] += dt * (sum of the trilinear samples of the ray), for every used lane of the
// bundles [bundles, bundles + count). x: the padded volume; sz, sy: its z and y strides.
void ForwardBundles(const Projector::RayBundle* bundles, std::size_t count, const float* x,
                    std::ptrdiff_t sz, std::ptrdiff_t sy, float* image);

// The adjoint: out += image[pixel] * dt * (the stencil weights of every sample of the ray).
void BackwardBundles(const Projector::RayBundle* bundles, std::size_t count, const float* image,
                     std::ptrdiff_t sz, std::ptrdiff_t sy, float* out);

// image[pixel] += dt * (sum of the bilinear samples of the ray), for every used lane of the
// stacks [stacks, stacks + count). Only where HasForwardStacks() (else the bundles' kernel).
void ForwardStacks(const Projector::RayStack* stacks, std::size_t count, const float* x,
                   std::ptrdiff_t sz, std::ptrdiff_t sy, float* image);
// Whether the instruction set the dispatch picks has a ForwardStacks kernel (AVX2, SSE4).
bool HasForwardStacks();

// The instruction set the dispatch picks on this CPU ("AVX3", "AVX2", "SSE4", ...).
const char* TargetName();

}  // namespace tomofluid::recon::simd
