// Helpers shared by the reconstruction tests: fine rendering (no inverse crime), volume PSNR,
// the small simulated plume and the inputs of a run on it.
#pragma once

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/rig.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/synth/synth.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"
#include "tomofluid/recon/visual_hull.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon::testing {

using namespace tomofluid::synth;  // the ground truth: phantoms, rigs, simulator

// Renders the truth more finely than the solver's projector (supersampled rays, quarter step)
// so the solver cannot profit from the inverse crime.
inline std::vector<cv::Mat> RenderFine(const Grid& grid,
                                       const std::vector<calib::CameraModel>& cameras,
                                       const Volume& truth) {
  const Projector fine(grid, cameras, {0.25, 3});
  std::vector<cv::Mat> images;
  for (int v = 0; v < fine.num_views(); ++v) images.push_back(fine.Forward(truth, v));
  return images;
}

// PSNR with the truth's maximum as the data range.
inline double VolumePsnr(const Volume& estimate, const Volume& truth) {
  const double range = truth.Max();
  double mse = 0.0;
  for (std::size_t i = 0; i < truth.data.size(); ++i) {
    const double d = (double(estimate.data[i]) - truth.data[i]) / range;
    mse += d * d;
  }
  return 10.0 * std::log10(truth.data.size() / mse);
}

// A piecewise-constant object (a ball and a box) seen from 3 views with 2 % noise, and its
// visual hull.
struct NoisyBallBox {
  Grid grid = Grid::Centred(32, 32, 32, 0.002);
  Volume truth;
  std::vector<calib::CameraModel> cameras = OrthographicRing(grid, {0, 45, 90}, 1.0, true);
  std::vector<cv::Mat> images;
  std::vector<uint8_t> hull;
  NoisyBallBox() {
    const Volume ball = BallPhantom(grid, Eigen::Vector3d(0.004, 0.002, -0.006), 0.018, 50.0);
    const Volume box = BoxPhantom(grid, Eigen::Vector3d(-0.02, -0.025, -0.01),
                                  Eigen::Vector3d(0.0, -0.005, 0.012), 30.0);
    truth = Volume(grid);
    for (std::size_t i = 0; i < truth.data.size(); ++i) truth.data[i] = ball.data[i] + box.data[i];
    images = RenderFine(grid, cameras, truth);
    std::mt19937 rng(7);
    for (cv::Mat& im : images) {
      double max_value;
      cv::minMaxLoc(im, nullptr, &max_value);
      std::normal_distribution<float> noise(0.0f, float(0.02 * max_value));
      for (int i = 0; i < int(im.total()); ++i) im.ptr<float>()[i] += noise(rng);
    }
    std::vector<cv::Mat> silhouettes;
    for (const cv::Mat& im : images) silhouettes.push_back(Silhouette(im, {}));
    hull = VisualHull(grid, cameras, silhouettes);
  }
};

// The small simulated plume (SmokeSimOptions::Small): `frames` frames after 16 of warm-up.
inline SynthOptions SmallPlumeOptions(int frames) {
  SynthOptions synth;
  synth.sim = SmokeSimOptions::Small();
  synth.frames = frames;
  synth.skip_frames = 16;
  return synth;
}

// The inputs of a reconstruction of `recording_dir` through the rig of `rig_path` with
// `config`, writing the .npy volumes only.
inline ReconInputs RunInputs(const std::string& rig_path, const std::string& recording_dir,
                             ReconConfig config) {
  ReconInputs in;
  in.rig_path = rig_path;
  in.rig = calib::LoadRig(rig_path);
  in.recording_dir = recording_dir;
  in.config = std::move(config);
  in.config.output = {true, false, false};
  return in;
}

}  // namespace tomofluid::recon::testing
