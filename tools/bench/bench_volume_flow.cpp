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
//                warps, iterations, project (0/1); default: the balanced preset's flow
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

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
    else if (key == "project") o.project_divergence_free = value != 0.0;
    else throw std::invalid_argument("variant key '" + key + "' is unknown");
  }
  if (const std::string e = o.Check(); !e.empty()) throw std::invalid_argument(e);
  return o;
}

}  // namespace

int main(int argc, char** argv) {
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
    struct Truth {
      std::vector<float> velocity;  // (nz, ny, nx, 3), m/s
      std::vector<uint8_t> region;  // 2: plume (> 10 % of the peak), 1: its fringe (> 1 %), 0: air
    };
    std::vector<Truth> truth(pairs);
    double zero_all = 0.0, zero[3] = {0, 0, 0};
    for (int k = 0; k < pairs; ++k) {
      const VectorVolume v = truth_seq.ReadVelocity(truth_dir, frames[k]);
      const Volume rho = truth_seq.ReadDensity(truth_dir, frames[k]);
      truth[k].velocity.assign(v.data.begin(), v.data.end());
      float peak = 0.0f;
      for (float r : rho.data) peak = std::max(peak, r);
      truth[k].region.resize(rho.data.size());
      double sa = 0.0, sum[3] = {0, 0, 0};
      std::size_t count[3] = {0, 0, 0};
      for (std::size_t i = 0; i < rho.data.size(); ++i) {
        truth[k].region[i] = rho.data[i] > 0.1f * peak ? 2 : rho.data[i] > 0.01f * peak ? 1 : 0;
        const double s = std::sqrt(double(v.data[3 * i]) * v.data[3 * i] + double(v.data[3 * i + 1]) * v.data[3 * i + 1] +
                                   double(v.data[3 * i + 2]) * v.data[3 * i + 2]);
        sa += s;
        sum[truth[k].region[i]] += s;
        ++count[truth[k].region[i]];
      }
      zero_all += sa / double(rho.data.size()) / pairs;
      for (int r = 0; r < 3; ++r) zero[r] += sum[r] / double(std::max<std::size_t>(count[r], 1)) / pairs;
    }
    std::printf("%d pairs of %s, EPE in m/s\n", pairs, volumes_dir.c_str());
    std::printf("%-34s %10s %10s %10s %10s %8s\n", "variant", "EPE all", "plume", "fringe", "air", "s/pair");
    std::printf("%-34s %10.6f %10.6f %10.6f %10.6f\n", "zero motion", zero_all, zero[2], zero[1], zero[0]);
    for (const std::string& variant : variants) {
      const VolumeFlowOptions options = ParseVariant(variant);
      double all = 0.0, region[3] = {0, 0, 0}, seconds = 0.0;
      for (int k = 0; k < pairs; ++k) {
        const auto t0 = std::chrono::steady_clock::now();
        const VectorVolume u = ComputeVolumeFlow(x[k], x[k + 1], options);
        seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        double sum[3] = {0, 0, 0};
        std::size_t count[3] = {0, 0, 0};
        for (std::size_t i = 0; i < truth[k].region.size(); ++i) {
          double e2 = 0.0;
          for (int a = 0; a < 3; ++a) {
            const double d = to_ms * u.data[3 * i + a] - truth[k].velocity[3 * i + a];
            e2 += d * d;
          }
          sum[truth[k].region[i]] += std::sqrt(e2);
          ++count[truth[k].region[i]];
        }
        all += (sum[0] + sum[1] + sum[2]) / double(truth[k].region.size()) / pairs;
        for (int r = 0; r < 3; ++r) region[r] += sum[r] / double(std::max<std::size_t>(count[r], 1)) / pairs;
      }
      std::printf("%-34s %10.6f %10.6f %10.6f %10.6f %8.2f\n", variant.c_str(), all, region[2],
                  region[1], region[0], seconds / pairs);
      std::fflush(stdout);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_volume_flow: %s\n", e.what());
    return 1;
  }
  return 0;
}
