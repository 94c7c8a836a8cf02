// View interpolation alone (issue 3, experiment "View interpolation alone"): on a simulated
// plume (synth::SmokeSimulator, stepped `frames` frames), the projections at 5, 15, 22.5, 25 and
// 35 degrees are synthesized from those at 0 and 45 degrees (flow-based warping, eq. 4-6) and
// compared with the ground-truth projections (fine projector: step 0.25 voxel, 3x3 rays per
// pixel) by PSNR and SSIM, against plain cross-dissolve; then variants of the method at 22.5.
// Data range: the maximum of the ground-truth projections of the frame (DESIGN.md "Metrics").
// Times: the flow once per pair (shared by every view between the two), the warp+blend per view.
//
// Usage: bench_view_interpolation [frames=40] [small=0]
//   small=1: SmokeSimOptions::Small() (32x48x32) instead of the paper's 100x150x100.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "tomofluid/recon/metrics.hpp"
#include "tomofluid/recon/optical_flow.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/synth/smoke_sim.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"
#include "tomofluid/recon/view_synthesis.hpp"

using namespace tomofluid::recon;
using namespace tomofluid::synth;
using Clock = std::chrono::steady_clock;
constexpr double kDeg = M_PI / 180.0;

namespace {
double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}
}  // namespace

int main(int argc, char** argv) {
  const int frames = argc > 1 ? std::atoi(argv[1]) : 40;
  const bool small = argc > 2 && std::atoi(argv[2]) != 0;
  const SmokeSimOptions sim_options = small ? SmokeSimOptions::Small() : SmokeSimOptions();
  SmokeSimulator sim(sim_options);
  const auto t_sim0 = Clock::now();
  for (int f = 0; f < frames; ++f) sim.StepFrame();
  const auto t_sim1 = Clock::now();
  const Grid grid = sim.grid();

  const std::vector<double> angles_deg = {0.0, 45.0, 5.0, 15.0, 22.5, 25.0, 35.0};
  const auto cameras = OrthographicRing(grid, angles_deg, 1.0, /*covers_diagonal=*/true);
  const Projector projector(grid, cameras, ProjectorOptions{0.25, 3});
  std::vector<cv::Mat> views;
  double range = 0.0;
  for (int v = 0; v < projector.num_views(); ++v) {
    views.push_back(projector.Forward(sim.density(), v));
    double lo, hi;
    cv::minMaxLoc(views.back(), &lo, &hi);
    range = std::max(range, hi);
  }
  std::printf("plume: %dx%dx%d voxels, %d frames (simulated in %.1f s), images %dx%d px, "
              "data range %.4g\n",
              grid.nx, grid.ny, grid.nz, frames,
              std::chrono::duration<double>(t_sim1 - t_sim0).count(), views[0].cols,
              views[0].rows, range);

  const ViewSynthesisOptions options;
  const auto t0 = Clock::now();
  const cv::Mat flow = ComputeOpticalFlow(views[0], views[1], options.flow);
  const double flow_ms = Ms(t0, Clock::now());
  std::printf("flow 0 -> 45 deg (paper weights x 10, y 1, up to %d levels): %.1f ms\n\n",
              options.flow.pyramid_levels, flow_ms);
  std::printf("%6s %10s %10s %10s %10s %9s %9s\n", "angle", "PSNR flow", "PSNR xdis", "SSIM flow",
              "SSIM xdis", "warp ms", "xdis ms");
  for (std::size_t v = 2; v < views.size(); ++v) {
    const double s = angles_deg[v] / 45.0;
    const auto a = Clock::now();
    const ViewTriple triple{0.0, 45.0 * kDeg, angles_deg[v] * kDeg};
    const InterpolatedView iv = InterpolateView(views[0], views[1], flow, triple, options);
    const auto b = Clock::now();
    const cv::Mat xd = CrossDissolve(views[0], views[1], s);
    const auto c = Clock::now();
    std::printf("%6.1f %10.2f %10.2f %10.4f %10.4f %9.2f %9.3f\n", angles_deg[v],
                PsnrImage(iv.image, views[v], range), PsnrImage(xd, views[v], range),
                SsimImage(iv.image, views[v], range), SsimImage(xd, views[v], range), Ms(a, b),
                Ms(b, c));
  }

  // Variants at 22.5 degrees (view 4): what each choice buys.
  struct Variant {
    std::string name;
    ViewSynthesisOptions options;
  };
  std::vector<Variant> variants;
  variants.push_back({"paper (x 10, y 1)", options});
  Variant iso{"isotropic (x 1, y 1)", options};
  iso.options.flow.weight_x = 1.0;
  variants.push_back(iso);
  Variant swapped{"swapped (x 1, y 10)", options};
  swapped.options.flow.weight_x = 1.0;
  swapped.options.flow.weight_y = 10.0;
  variants.push_back(swapped);
  Variant sinusoidal{"sinusoidal path", options};
  sinusoidal.options.trajectory = ViewTrajectory::kSinusoidal;
  variants.push_back(sinusoidal);
  Variant literal{"literal eq. 4-5 (v at y)", options};
  literal.options.flow_inversion_iterations = 1;
  variants.push_back(literal);
  Variant one_level{"one pyramid level", options};
  one_level.options.flow.pyramid_levels = 1;
  variants.push_back(one_level);
  for (double alpha : {0.005, 0.2}) {
    Variant v{"alpha " + std::to_string(alpha).substr(0, 5), options};
    v.options.flow.alpha = alpha;
    variants.push_back(v);
  }
  std::printf("\nvariants at 22.5 deg (cross-dissolve: PSNR %.2f dB, SSIM %.4f)\n",
              PsnrImage(CrossDissolve(views[0], views[1], 0.5), views[4], range),
              SsimImage(CrossDissolve(views[0], views[1], 0.5), views[4], range));
  std::printf("%-28s %10s %10s %12s\n", "variant", "PSNR", "SSIM", "ms per view");
  for (const Variant& v : variants) {
    const auto a = Clock::now();
    const InterpolatedView iv =
        SynthesizeView(views[0], views[1], {0.0, 45.0 * kDeg, 22.5 * kDeg}, v.options);
    const double ms = Ms(a, Clock::now());
    std::printf("%-28s %10.2f %10.4f %12.1f\n", v.name.c_str(), PsnrImage(iv.image, views[4], range),
                SsimImage(iv.image, views[4], range), ms);
  }
  return 0;
}
