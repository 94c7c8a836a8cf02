// Projector throughput: ray samples per second, forward and back, 1 and 2 threads,
// orthographic and distorted perspective, on the paper's 100x150x100 grid with 3 and 180 views.
// Usage: bench_projector [repeats=5]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <omp.h>

#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

using namespace tomofluid::recon;
using namespace tomofluid::synth;

int main(int argc, char** argv) {
  const int repeats = argc > 1 ? std::atoi(argv[1]) : 5;
  Grid grid;
  grid.nx = 100, grid.ny = 150, grid.nz = 100;
  grid.voxel_size_m = 1e-3;
  grid.origin_m = -0.5e-3 * Eigen::Vector3d(100, 150, 100);
  const Volume volume = BlobPhantom(grid, RandomBlobs(grid, 8, 1));
  std::printf("%-12s %5s %7s %8s %14s %14s %10s %10s\n", "camera", "views", "threads", "samples",
              "fwd Msample/s", "back Msample/s", "fwd ms", "back ms");
  for (const char* kind : {"orthographic", "perspective"}) {
    for (int n_views : {3, 180}) {
      std::vector<double> angles;
      for (int i = 0; i < n_views; ++i) angles.push_back(n_views == 3 ? 45.0 * i : 180.0 * i / n_views);
      const auto cameras = std::string(kind) == "orthographic"
                               ? OrthographicRing(grid, angles, 1.0, true)
                               : PerspectiveRing(grid, angles);
      const Projector projector(grid, cameras);
      int64_t samples = 0;
      for (int v = 0; v < projector.num_views(); ++v) samples += projector.SamplesPerView(v);
      std::vector<float> padded;
      projector.Pad(volume, &padded);
      std::vector<std::vector<float>> images(n_views);
      for (int v = 0; v < n_views; ++v) images[v].resize(std::size_t(projector.width(v)) * projector.height(v));
      std::vector<float> back(projector.PaddedSize());
      for (int threads : {1, 2}) {
        omp_set_num_threads(threads);
        double best_f = 1e30, best_b = 1e30;
        for (int r = 0; r < repeats; ++r) {
          auto t0 = std::chrono::steady_clock::now();
          for (int v = 0; v < n_views; ++v) projector.ForwardPadded(padded, v, images[v].data());
          auto t1 = std::chrono::steady_clock::now();
          std::fill(back.begin(), back.end(), 0.0f);
          for (int v = 0; v < n_views; ++v) projector.BackwardPadded(images[v].data(), v, &back);
          auto t2 = std::chrono::steady_clock::now();
          best_f = std::min(best_f, std::chrono::duration<double>(t1 - t0).count());
          best_b = std::min(best_b, std::chrono::duration<double>(t2 - t1).count());
        }
        std::printf("%-12s %5d %7d %8.2e %14.1f %14.1f %10.2f %10.2f\n", kind, n_views, threads,
                    double(samples), samples / best_f * 1e-6, samples / best_b * 1e-6, best_f * 1e3,
                    best_b * 1e3);
      }
    }
  }
  return 0;
}
