// tomofluid synth --truth-from: another simulator's frames rendered for a rig, exactly as our own
// simulation's would be (SynthOptions::truth_from).
#include <cmath>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/volume_io.hpp"
#include "tomofluid/recon/volume_sequence.hpp"
#include "tomofluid/synth/synth.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

namespace tomofluid::synth {
namespace {

using recon::Grid;
using recon::Volume;
using recon::VolumeSequence;
using tomofluid::testing::TempDir;

// An "external" sequence: three frames of a moving Gaussian blob on a 20 x 24 x 16 grid, frame
// indices 5, 6, 7 (not starting at 0), no velocity.
VolumeSequence WriteExternal(const std::string& dir) {
  std::filesystem::create_directories(dir + "/density");
  VolumeSequence seq;
  seq.grid.nx = 20, seq.grid.ny = 24, seq.grid.nz = 16;
  seq.grid.voxel_size_m = 2e-3;
  seq.grid.origin_m = Eigen::Vector3d(-0.02, -0.024, -0.016);
  for (int64_t f = 5; f < 8; ++f) {
    Volume v(seq.grid);
    for (int z = 0; z < v.grid.nz; ++z)
      for (int y = 0; y < v.grid.ny; ++y)
        for (int x = 0; x < v.grid.nx; ++x) {
          const double dx = x - 8.0 - f * 0.5, dy = y - 12.0, dz = z - 8.0;
          v.at(x, y, z) = float(40.0 * std::exp(-(dx * dx + dy * dy + dz * dz) / 18.0));
        }
    recon::WriteNpy(VolumeSequence::DensityPath(dir, f), v);
    seq.frames.push_back(f);
  }
  seq.Save(dir);
  return seq;
}

TEST(SynthTruthFrom, RendersTheExternalFramesForTheRig) {
  TempDir dir("truth_from");
  const VolumeSequence external = WriteExternal(dir / "external");
  SynthOptions options;
  options.truth_from = dir / "external";
  options.skip_frames = 1;
  options.frames = 2;
  const SynthSummary summary = Synthesize(options, dir / "out");
  EXPECT_EQ(summary.grid.nx, 20);
  EXPECT_EQ(summary.grid.nz, 16);
  EXPECT_EQ(summary.frames, 2);
  // truth/: the external frames 6 and 7 as frames 0 and 1, bit for bit, without velocity.
  const VolumeSequence truth = VolumeSequence::Load(dir / "out/truth");
  ASSERT_EQ(truth.frames.size(), 2u);
  EXPECT_FALSE(truth.has_velocity);
  const capture::RecordingReader recording(dir / "out/recording");
  const recon::Projector renderer(summary.grid, summary.cameras, options.render);
  for (int i = 0; i < 2; ++i) {
    const Volume source = external.ReadDensity(dir / "external", 6 + i);
    const Volume copied = truth.ReadDensity(dir / "out/truth", i);
    EXPECT_EQ(copied.data, source.data);
    // The recording is the fine renderer's projection of that frame, in every view.
    for (int v = 0; v < renderer.num_views(); ++v) {
      const cv::Mat expected = renderer.Forward(source, v);
      const cv::Mat image = recording.ReadFrame(v, i);
      ASSERT_EQ(image.size(), expected.size());
      EXPECT_EQ(cv::norm(image, expected, cv::NORM_INF), 0.0) << "view " << v << ", frame " << i;
      EXPECT_GT(cv::norm(image, cv::NORM_INF), 0.1);
    }
  }
}

TEST(SynthTruthFrom, BadSourcesAreOneLineErrors) {
  TempDir dir("truth_from_bad");
  WriteExternal(dir / "external");
  SynthOptions options;
  options.truth_from = dir / "external";
  options.skip_frames = 2;
  options.frames = 2;
  EXPECT_EQ(tomofluid::testing::ErrorOf([&] { Synthesize(options, dir / "out"); }),
            (dir / "external") + "/volumes.yaml: 3 frames, fewer than --skip 2 + --frames 2");
  // A negative density is no extinction.
  Volume v = recon::ReadNpy(VolumeSequence::DensityPath(dir / "external", 5));
  v.data[7] = -1.0f;
  recon::WriteNpy(VolumeSequence::DensityPath(dir / "external", 5), v);
  options.skip_frames = 0;
  EXPECT_EQ(tomofluid::testing::ErrorOf([&] { Synthesize(options, dir / "out2"); }),
            VolumeSequence::DensityPath(dir / "external", 5) +
                ": density -1 (expected finite and >= 0)");
  options.truth_from = dir / "missing";
  EXPECT_NE(tomofluid::testing::ErrorOf([&] { Synthesize(options, dir / "out3"); }).find(dir / "missing"),
            std::string::npos);
}

}  // namespace
}  // namespace tomofluid::synth
