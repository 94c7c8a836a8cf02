// What the 4-D x-step's density-consistency prior buys, with the true flow and with the
// estimated one (issue 3, the ablation's open question). A cloud of blobs turns about the
// vertical axis by 6 degrees per frame in front of 3 orthographic views (0/45/90; rendered
// finely, so no inverse crime), the case where neighbouring frames show the rig new angles.
// From per-frame SART + hull, `rounds` rounds of the TomoFluid x-step (PSART-TV, 10 sweeps, each
// frame started from 0.5 of itself and 0.5 of its warped neighbours, anchors toward the warped
// neighbours with weight cw: L1 as the paper's density consistency, or L2) are run with the
// neighbours warped either by the true rotation or by the 3-D TV-L1 flow estimated from the
// current volumes; the table gives the mean volume PSNR.
//
// Usage: bench_consistency_prior [frames=4] [step_deg=6] [rounds=3]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "recon_scenes.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/sart.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"
#include "tomofluid/recon/visual_hull.hpp"
#include "tomofluid/recon/volume_flow.hpp"

using namespace tomofluid::recon;
using namespace tomofluid::synth;

namespace {

Eigen::Vector3d Turned(const Eigen::Vector3d& p, double a) {
  return {std::cos(a) * p.x() + std::sin(a) * p.z(), p.y(), -std::sin(a) * p.x() + std::cos(a) * p.z()};
}

VectorVolume Negated(VectorVolume u) {
  for (float& f : u.data) f = -f;
  return u;
}

}  // namespace

int main(int argc, char** argv) {
  const int frames = argc > 1 ? std::atoi(argv[1]) : 4;
  const double step = (argc > 2 ? std::atof(argv[2]) : 6.0) * M_PI / 180.0;
  const int rounds = argc > 3 ? std::atoi(argv[3]) : 3;
  if (frames < 2) {
    std::fprintf(stderr, "bench_consistency_prior: needs 2 frames or more\n");
    return 2;
  }
  const Grid grid = Grid::Centred(24, 20, 24, 0.002);
  const auto cameras = OrthographicRing(grid, {0, 45, 90}, 1.0, true);
  const std::vector<Blob> blobs = RandomBlobs(grid, 5, 11);
  std::vector<Volume> truth;
  std::vector<std::vector<cv::Mat>> images;
  std::vector<std::vector<uint8_t>> hulls;
  for (int t = 0; t < frames; ++t) {
    std::vector<Blob> turned = blobs;
    for (Blob& b : turned) b.centre_m = Turned(b.centre_m, step * t);
    truth.push_back(BlobPhantom(grid, turned));
    images.push_back(testing::RenderFine(grid, cameras, truth.back()));
    std::vector<cv::Mat> silhouettes;
    for (const cv::Mat& im : images.back()) silhouettes.push_back(Silhouette(im, {}));
    hulls.push_back(VisualHull(grid, cameras, silhouettes));
  }
  // The true flow from frame t to t + 1 (voxels): x_t+1(p + u(p)) = x_t(p), p + u = R p.
  VectorVolume truth_flow(grid);
  for (int z = 0; z < grid.nz; ++z)
    for (int y = 0; y < grid.ny; ++y)
      for (int x = 0; x < grid.nx; ++x) {
        const Eigen::Vector3d p = grid.VoxelCentre(x, y, z);
        const Eigen::Vector3d d = (Turned(p, step) - p) / grid.voxel_size_m;
        for (int k = 0; k < 3; ++k) truth_flow.data[3 * grid.Index(x, y, z) + k] = float(d[k]);
      }
  auto mean_psnr = [&](const std::vector<Volume>& x) {
    double s = 0.0;
    for (int t = 0; t < frames; ++t) s += testing::VolumePsnr(x[t], truth[t]);
    return s / frames;
  };
  double warp = 0.0;
  for (int t = 0; t + 1 < frames; ++t)
    warp += testing::VolumePsnr(WarpByFlow(truth[t + 1], truth_flow), truth[t]);
  std::printf("true flow: the next frame's truth warped back scores %.2f dB\n", warp / (frames - 1));

  const Projector projector(grid, cameras);
  SartOptions sart;
  sart.iterations = 40;
  std::vector<Volume> initial;
  for (int t = 0; t < frames; ++t)
    initial.push_back(SolveSart(projector, images[t], sart, &hulls[t], nullptr));
  std::printf("per-frame SART + hull: %.3f dB\n\n%-10s %8s %10s\n", mean_psnr(initial), "flow",
              "cw", "PSNR dB");
  VolumeFlowOptions flow;
  flow.levels = 2;
  flow.warps = 2;
  flow.iterations = 20;
  PsartTvOptions xs;
  xs.relaxation = sart.relaxation;
  xs.iterations = 10;
  xs.min_relative_change = 0.0;
  for (bool l1 : {true, false})
  for (bool oracle : {true, false}) {
    for (double cw : {0.0, 0.001, 0.005, 0.02, 0.05}) {
      if (!l1 && cw == 0.0) continue;
      std::vector<Volume> x = initial;
      for (int round = 0; round < rounds; ++round) {
        std::vector<VectorVolume> u;
        for (int t = 0; t + 1 < frames; ++t)
          u.push_back(oracle ? truth_flow : ComputeVolumeFlow(x[t], x[t + 1], flow));
        const std::vector<Volume> prev = x;
        for (int t = 0; t < frames; ++t) {
          std::vector<Volume> neighbours;
          if (t + 1 < frames) neighbours.push_back(WarpByFlow(prev[t + 1], u[t]));
          if (t > 0) neighbours.push_back(WarpByFlow(prev[t - 1], Negated(u[t - 1])));
          Volume start = prev[t];
          for (std::size_t i = 0; i < start.data.size(); ++i) {
            float s = 0.5f * start.data[i];
            for (const Volume& n : neighbours) s += 0.5f / float(neighbours.size()) * n.data[i];
            start.data[i] = s;
          }
          std::vector<AnchorTerm> anchors;
          if (cw > 0.0)
            for (const Volume& n : neighbours) anchors.push_back({&n, cw, l1});
          x[t] = SolvePsartTv(projector, images[t], xs, &hulls[t], nullptr, &start, {}, anchors);
        }
      }
      std::printf("%-10s %4s %8.3f %10.3f\n", oracle ? "true" : "estimated", l1 ? "L1" : "L2", cw, mean_psnr(x));
    }
  }
  return 0;
}
