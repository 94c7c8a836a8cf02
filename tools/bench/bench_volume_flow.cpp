// The u-problem alone (issue 3: which flow settings the velocity column calls for). The 3-D
// TV-L1 flow between consecutive density volumes of a reconstruction (or of the truth itself),
// for each variant of VolumeFlowOptions given on the command line, against the simulator's
// velocity: mean endpoint error in m/s over all voxels and over the plume (truth density > 10 %
// of its maximum), as tools/bench/velocity_epe.py measures it, and over the plume's fringe
// (1-10 %) and the air (below 1 %), beside zero motion.
//
// Usage: bench_volume_flow SYNTH_DIR VOLUMES_DIR [pairs=4] [VARIANT...]
//   SYNTH_DIR    the output of `tomofluid synth` (truth/ and recording/recording.yaml)
//   VOLUMES_DIR  densities on the truth's grid: a reconstruction's output directory (the
//                `tomofluid recon --out`), or SYNTH_DIR/truth for the flow's own limit
//   pairs        the first N frame pairs (0-1, 1-2, ...)
//   VARIANT      comma-separated KEY=VALUE over lambda, zeta, still (still_below), levels,
//                warps, iterations, project (0/1), finest (finest_level: 1 solves the
//                grid halved, as the 4-D solve's u-step does with temporal.flow_level 1);
//                default: the balanced preset's flow (on the full grid)
//
//        bench_volume_flow --grid NX NY NZ [iterations=40]
//   CPU time of the TV-L1 iterations alone, in ns per voxel per iteration (one level, one warp,
//   the best of a few runs) on two smooth synthetic volumes of that size: a grid that fits in
//   cache (e.g. 100 12 12) against the protocol's 100 150 100 shows what memory costs.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "tomofluid/recon/metrics.hpp"
#include "tomofluid/recon/volume_flow.hpp"
#include "tomofluid/recon/volume_sequence.hpp"

using namespace tomofluid::recon;

namespace {

VolumeFlowOptions ParseVariant(const std::string& text) {
  VolumeFlowOptions o;  // the balanced preset's flow settings
  o.warps = 2;
  o.iterations = 20;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (item.empty() || item == "default") continue;
    const auto eq = item.find('=');
    if (eq == std::string::npos) throw std::invalid_argument("variant item '" + item + "': expected KEY=VALUE");
    const std::string key = item.substr(0, eq);
    const double value = std::stod(item.substr(eq + 1));
    if (key == "lambda") o.lambda = value;
    else if (key == "zeta") o.zeta = value;
    else if (key == "still") o.still_below = value;
    else if (key == "levels") o.levels = int(value);
    else if (key == "warps") o.warps = int(value);
    else if (key == "iterations") o.iterations = int(value);
    else if (key == "finest") o.finest_level = int(value);
    else if (key == "project") o.project_divergence_free = value != 0.0;
    else throw std::invalid_argument("variant key '" + key + "' is unknown");
  }
  if (const std::string e = o.Check(); !e.empty()) throw std::invalid_argument(e);
  return o;
}

}  // namespace

double CpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

int GridMode(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: bench_volume_flow --grid NX NY NZ [iterations=40]\n");
    return 2;
  }
  Grid g;
  g.nx = std::atoi(argv[2]), g.ny = std::atoi(argv[3]), g.nz = std::atoi(argv[4]);
  g.voxel_size_m = 1e-3;
  const int iterations = argc > 5 ? std::atoi(argv[5]) : 40;
  if (g.nx < 2 || g.ny < 2 || g.nz < 2 || iterations < 1) {
    std::fprintf(stderr, "bench_volume_flow: --grid wants sides >= 2 and iterations >= 1\n");
    return 2;
  }
  // A blob over a ripple, and the same moved 1.5 voxels along x.
  Volume a(g), b(g);
  for (int z = 0; z < g.nz; ++z)
    for (int y = 0; y < g.ny; ++y)
      for (int x = 0; x < g.nx; ++x) {
        auto f = [&](double shift) {
          const double dx = x - g.nx / 2.0 - shift, dy = y - g.ny / 2.0, dz = z - g.nz / 2.0;
          return float(std::exp(-(dx * dx + dy * dy + dz * dz) / (0.05 * g.nx * g.nx)) +
                       0.1 * std::sin(0.3 * x + 0.2 * y + 0.1 * z));
        };
        a.data[g.Index(x, y, z)] = f(0.0);
        b.data[g.Index(x, y, z)] = f(1.5);
      }
  VolumeFlowOptions o;
  o.levels = 1;
  o.warps = 1;
  o.iterations = iterations;
  const int runs = std::max(3, int(1e8 / (double(g.size()) * iterations)));
  double best = 1e30;
  for (int r = 0; r < runs; ++r) {
    const double t0 = CpuSeconds();
    const VectorVolume u = ComputeVolumeFlow(a, b, o);
    best = std::min(best, CpuSeconds() - t0);
  }
  std::printf("%dx%dx%d, %d iterations: %.2f ns per voxel per iteration (CPU time, best of %d)\n",
              g.nx, g.ny, g.nz, iterations, best / (double(g.size()) * iterations) * 1e9, runs);
  return 0;
}

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]) == "--grid") return GridMode(argc, argv);
  if (argc < 3) {
    std::fprintf(stderr, "usage: bench_volume_flow SYNTH_DIR VOLUMES_DIR [pairs=4] [VARIANT...]\n");
    return 2;
  }
  try {
    const std::string synth = argv[1], volumes_dir = argv[2], truth_dir = synth + "/truth";
    const int pairs = argc > 3 ? std::atoi(argv[3]) : 4;
    std::vector<std::string> variants;
    for (int i = 4; i < argc; ++i) variants.push_back(argv[i]);
    if (variants.empty()) variants.push_back("default");
    const VolumeSequence truth_seq = VolumeSequence::Load(truth_dir);
    const VolumeSequence seq = VolumeSequence::Load(volumes_dir);
    const std::vector<int64_t>& frames = seq.frames;
    const double rate = YAML::LoadFile(synth + "/recording/recording.yaml")["frame_rate_hz"].as<double>();
    if (pairs < 1 || pairs + 1 > int(frames.size()))
      throw std::invalid_argument(fmt::format("pairs = {}: {} has {} frames", pairs, volumes_dir, frames.size()));
    if (!(seq.grid == truth_seq.grid))
      throw std::invalid_argument(volumes_dir + ": not on the truth's grid");
    std::vector<Volume> x;
    for (int k = 0; k <= pairs; ++k) x.push_back(seq.ReadDensity(volumes_dir, frames[k]));
    const double to_ms = seq.grid.voxel_size_m * rate;  // voxels per frame -> m/s
    // Per pair: the truth's velocity (m/s) and its regions, plume (> 10 % of the peak), fringe
    // (1-10 %) and air (below 1 %), as EndpointError masks.
    struct Truth {
      VectorVolume velocity;
      std::array<std::vector<uint8_t>, 3> region;  // plume, fringe, air
    };
    // The mean EPE over the pairs of `estimate(k)`: over all voxels, then each region.
    auto mean_epe = [&](const std::vector<Truth>& truth, auto&& estimate) {
      std::array<double, 4> e{};
      for (int k = 0; k < pairs; ++k) {
        const VectorVolume est = estimate(k);
        e[0] += EndpointError(est, truth[k].velocity) / pairs;
        for (int r = 0; r < 3; ++r) e[r + 1] += EndpointError(est, truth[k].velocity, &truth[k].region[r]) / pairs;
      }
      return e;
    };
    std::vector<Truth> truth(pairs);
    for (int k = 0; k < pairs; ++k) {
      truth[k].velocity = truth_seq.ReadVelocity(truth_dir, frames[k]);
      const Volume rho = truth_seq.ReadDensity(truth_dir, frames[k]);
      const float peak = rho.Max();
      for (auto& m : truth[k].region) m.resize(rho.data.size());
      for (std::size_t i = 0; i < rho.data.size(); ++i) {
        const int r = rho.data[i] > 0.1f * peak ? 0 : rho.data[i] > 0.01f * peak ? 1 : 2;
        truth[k].region[r][i] = 1;
      }
    }
    const VectorVolume zero_motion(seq.grid);
    const auto zero = mean_epe(truth, [&](int) { return zero_motion; });
    std::printf("%d pairs of %s, EPE in m/s\n", pairs, volumes_dir.c_str());
    std::printf("%-34s %10s %10s %10s %10s %8s\n", "variant", "EPE all", "plume", "fringe", "air", "s/pair");
    std::printf("%-34s %10.6f %10.6f %10.6f %10.6f\n", "zero motion", zero[0], zero[1], zero[2], zero[3]);
    for (const std::string& variant : variants) {
      const VolumeFlowOptions options = ParseVariant(variant);
      double seconds = 0.0;
      const auto e = mean_epe(truth, [&](int k) {
        const auto t0 = std::chrono::steady_clock::now();
        VectorVolume u = ComputeVolumeFlow(x[k], x[k + 1], options);
        seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        for (float& c : u.data) c = float(c * to_ms);
        return u;
      });
      std::printf("%-34s %10.6f %10.6f %10.6f %10.6f %8.2f\n", variant.c_str(), e[0], e[1], e[2], e[3],
                  seconds / pairs);
      std::fflush(stdout);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_volume_flow: %s\n", e.what());
    return 1;
  }
  return 0;
}
