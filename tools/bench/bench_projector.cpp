// Projector throughput: ray samples per second, forward and back, 1 and 2 threads,
// orthographic and distorted perspective, on the paper's 100x150x100 grid with 3 and 180 views,
// for the scalar reference kernels and the SIMD kernels (the instruction set the dispatch picks)
// in the same run, with the ratio SIMD / scalar. Each instruction set this CPU has among AVX-512,
// AVX2 and SSE4 runs (Highway's dispatch restricted to it); each repeat runs every kernel once,
// in turn, and each kernel keeps its best time. A release binary picks the first of them.
// Usage: bench_projector [repeats=5] [--cpu-time] [--views3] [--fine]
//   --cpu-time: time by the process's CPU time instead of the wall clock (for a loaded machine;
//     then Msample/s is per thread, and the 2-thread rows measure the threading overhead);
//   --views3: only the 3-view rigs;
//   --fine: instead, the 3-view OPENCV8 rig at 1024 x 1024 px (issue 16), one ray per pixel
//     against one per block of AutoPixelBinning's size (pixel_binning.hpp), SIMD, 1 thread.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <omp.h>

#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/pixel_binning.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/simd_targets.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

using namespace tomofluid::recon;
using namespace tomofluid::synth;

int main(int argc, char** argv) {
  int repeats = 5;
  bool cpu_time = false, views3 = false, fine = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--cpu-time") cpu_time = true;
    else if (arg == "--views3") views3 = true;
    else if (arg == "--fine") fine = true;
    else repeats = std::atoi(argv[i]);
  }
  // Seconds now, by the wall clock or by the CPU time of the whole process.
  auto now = [cpu_time] {
    if (cpu_time) {
      timespec ts;
      clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
      return ts.tv_sec + 1e-9 * ts.tv_nsec;
    }
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
  };
  Grid grid;
  grid.nx = 100, grid.ny = 150, grid.nz = 100;
  grid.voxel_size_m = 1e-3;
  grid.origin_m = -0.5e-3 * Eigen::Vector3d(100, 150, 100);
  const Volume volume = BlobPhantom(grid, RandomBlobs(grid, 8, 1));
  // The padded volume: the same for every projector of this grid, so padded once (by the
  // first call below), outside every timed call.
  std::vector<float> padded;
  // One forward and one back projection of every view, seconds (added to *forward_s, *back_s
  // as a minimum: the best of the calls so far).
  auto time_once = [&](const Projector& projector, double* forward_s, double* back_s) {
    if (padded.empty()) projector.Pad(volume, &padded);
    std::vector<std::vector<float>> images(projector.num_views());
    for (int v = 0; v < projector.num_views(); ++v)
      images[v].resize(std::size_t(projector.width(v)) * projector.height(v));
    std::vector<float> back(projector.PaddedSize(), 0.0f);
    const double t0 = now();
    for (int v = 0; v < projector.num_views(); ++v)
      projector.ForwardPadded(padded, v, images[v].data());
    const double t1 = now();
    for (int v = 0; v < projector.num_views(); ++v)
      projector.BackwardPadded(images[v].data(), v, &back);
    const double t2 = now();
    *forward_s = std::min(*forward_s, t1 - t0);
    *back_s = std::min(*back_s, t2 - t1);
  };
  // Forward and back projection of every view, best of `repeats`, seconds.
  auto time_views = [&](const Projector& projector, double* forward_s, double* back_s) {
    *forward_s = *back_s = 1e30;
    for (int r = 0; r < repeats; ++r) time_once(projector, forward_s, back_s);
  };
  if (fine) {
    PerspectiveRingOptions o;
    o.width = o.height = 1024;
    const auto cameras = PerspectiveRing(grid, {0.0, 45.0, 90.0}, o);
    const std::vector<int> automatic = PixelBinning(grid, cameras, 0);
    std::printf("%-10s %-12s %10s %8s %8s %10s %10s\n", "binning", "imager", "rays", "samples",
                "kernel", "fwd ms", "back ms");
    omp_set_num_threads(1);
    for (const bool binned : {false, true}) {
      const std::vector<int> b = binned ? automatic : std::vector<int>(cameras.size(), 1);
      const Projector projector(grid, BinnedCameras(cameras, b));
      int64_t samples = 0, rays = 0;
      for (int v = 0; v < projector.num_views(); ++v) {
        samples += projector.SamplesPerView(v);
        rays += int64_t(projector.width(v)) * projector.height(v);
      }
      double forward_s, back_s;
      time_views(projector, &forward_s, &back_s);
      std::printf("%-10s %4dx%-7d %10lld %8.2e %8s %10.2f %10.2f\n",
                  binned ? fmt::format("{}/{}/{}", b[0], b[1], b[2]).c_str() : "1",
                  projector.width(0), projector.height(0), (long long)rays, double(samples),
                  projector.KernelName().c_str(), forward_s * 1e3, back_s * 1e3);
    }
    return 0;
  }
  const std::vector<int64_t> targets = ComparedSimdTargets();  // before any restriction
  std::printf("%-12s %5s %7s %8s %-16s %14s %14s %10s %10s %9s %9s\n", "camera", "views",
              "threads", "samples", "kernel", "fwd Msample/s", "back Msample/s", "fwd ms",
              "back ms", "fwd ratio", "back ratio");
  for (const char* kind : {"orthographic", "perspective"}) {
    for (int n_views : {3, 180}) {
      if (views3 && n_views != 3) continue;
      std::vector<double> angles;
      for (int i = 0; i < n_views; ++i) angles.push_back(n_views == 3 ? 45.0 * i : 180.0 * i / n_views);
      const auto cameras = std::string(kind) == "orthographic"
                               ? OrthographicRing(grid, angles, 1.0, true)
                               : PerspectiveRing(grid, angles);
      ProjectorOptions scalar_options;
      scalar_options.simd = false;
      const Projector scalar(grid, cameras, scalar_options);
      const Projector vector(grid, cameras);
      int64_t samples = 0;
      for (int v = 0; v < scalar.num_views(); ++v) samples += scalar.SamplesPerView(v);
      double use = 0.0;
      for (int v = 0; v < n_views; ++v) use += vector.LaneUtilization(v) / n_views;
      std::printf("# %s, %d views: %dx%d px, SIMD lane use %.3f\n", kind, n_views,
                  scalar.width(0), scalar.height(0), use);
      // 0: the scalar reference; then one instruction set at a time.
      std::vector<int64_t> kernels = {0};
      for (const int64_t t : targets) kernels.push_back(t);
      for (int threads : {1, 2}) {
        omp_set_num_threads(threads);
        // Each repeat runs every kernel once in turn, so a slow spell of this machine's clock
        // (a virtual machine's varies by tens of percent from one minute to the next) falls on
        // all of them alike; each keeps its best.
        std::vector<double> best_f(kernels.size(), 1e30), best_b(kernels.size(), 1e30);
        for (int r = 0; r < repeats; ++r)
          for (std::size_t k = 0; k < kernels.size(); ++k) {
            if (kernels[k] != 0) RestrictSimdTarget(kernels[k]);
            time_once(kernels[k] != 0 ? vector : scalar, &best_f[k], &best_b[k]);
          }
        for (std::size_t k = 0; k < kernels.size(); ++k) {
          if (kernels[k] != 0) RestrictSimdTarget(kernels[k]);
          const Projector& projector = kernels[k] != 0 ? vector : scalar;
          std::printf("%-12s %5d %7d %8.2e %-16s %14.1f %14.1f %10.2f %10.2f %9.2f %9.2f\n", kind,
                      n_views, threads, double(samples), projector.KernelName().c_str(),
                      samples / best_f[k] * 1e-6, samples / best_b[k] * 1e-6, best_f[k] * 1e3,
                      best_b[k] * 1e3, best_f[0] / best_f[k], best_b[0] / best_b[k]);
        }
      }
    }
  }
  RestrictSimdTarget(0);  // back to what the CPU has
  return 0;
}
