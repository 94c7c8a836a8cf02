// Real input (issue 14): intensity recordings with per-pixel flat fields and dark frames, bad
// pixels found, masked and reported, and the noise-weighted data term. The photon-limited
// scene is the synth's camera model at 300 photo-electrons in the brightest flat pixel.
#include <algorithm>
#include <cmath>
#include <random>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <yaml-cpp/yaml.h>

#include "intensity_recording.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/recon/input.hpp"
#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/recon/volume_io.hpp"
#include "tomofluid/recon/volume_sequence.hpp"
#include "tomofluid/synth/synth.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

namespace tomofluid::recon {
namespace {

using tomofluid::testing::RunCommand;
using tomofluid::testing::TempDir;

const std::string kCli = TOMOFLUID_CLI;
const std::string kSource = TOMOFLUID_SOURCE_DIR;

// A one-camera Mono16 intensity recording of one frame.
void WriteIntensityRecording(const std::string& dir, const calib::CameraModel& cam,
                             const cv::Mat& frame) {
  capture::RecordingWriter writer(dir, tomofluid::testing::IntensityRecordingInfo({cam}));
  writer.WriteFrame(0, capture::FrameRecord{}, frame);
}

// tau = -ln((I - D) / (F - D)) per pixel, on hand-made flat and dark images.
TEST(Input, PerPixelFlatAndDarkConvertExactly) {
  TempDir dir("input_exact");
  const Grid grid = Grid::Centred(6, 4, 6, 1e-3);
  const calib::CameraModel cam = synth::OrthographicRing(grid, {0})[0];
  cv::Mat frame(cam.height, cam.width, CV_16U), flat(cam.height, cam.width, CV_32F),
      dark(cam.height, cam.width, CV_32F);
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      dark.at<float>(y, x) = 90.0f + 3.0f * x + 2.0f * y;       // offset + a gradient
      flat.at<float>(y, x) = 2000.0f + 150.0f * x - 40.0f * y;  // a vignette-like slope
      frame.at<uint16_t>(y, x) = uint16_t(400 + 97 * x + 13 * y);
    }
  WriteIntensityRecording(dir / "rec", cam, frame);
  cv::imwrite(dir / "rec/flat.tiff", flat);
  cv::imwrite(dir / "rec/dark.tiff", dark);
  InputOptions input;
  input.flat_field = "flat.tiff";  // relative to the recording folder
  input.dark_frame = dir / "rec/dark.tiff";  // absolute
  input.weighting = "off";
  const capture::RecordingReader reader(dir / "rec");
  InputConverter converter(reader, {cam}, input);
  const InputFrame f = converter.Load(reader, 0);
  ASSERT_EQ(f.optical_depth.size(), 1u);
  EXPECT_TRUE(f.weights.empty());  // unweighted, nothing masked
  EXPECT_EQ(converter.report().Bad(), 0);
  // float arithmetic on counts of order 1e3: relative rounding ~1e-7 of the transmission.
  constexpr double kTauTolerance = 1e-5;
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const double i = frame.at<uint16_t>(y, x), d = dark.at<float>(y, x), fl = flat.at<float>(y, x);
      EXPECT_NEAR(f.optical_depth[0].at<float>(y, x), -std::log((i - d) / (fl - d)), kTauTolerance)
          << "pixel (" << x << ", " << y << ")";
    }
}

// Scalar levels keep working, and every pixel is finite whatever its value.
TEST(Input, ScalarLevelsClampToFiniteOpticalDepth) {
  TempDir dir("input_levels");
  const Grid grid = Grid::Centred(4, 4, 4, 1e-3);
  const calib::CameraModel cam = synth::OrthographicRing(grid, {0})[0];
  cv::Mat frame(cam.height, cam.width, CV_16U, cv::Scalar(3000));
  frame.at<uint16_t>(0, 0) = 0;     // below dark
  frame.at<uint16_t>(0, 1) = 3900;  // above flat: transmission > 1
  WriteIntensityRecording(dir / "rec", cam, frame);
  InputOptions input;
  input.dark_level = 100;
  input.flat_level = 3100;
  input.max_transmission = 1.5;
  input.weighting = "off";
  const capture::RecordingReader reader(dir / "rec");
  const cv::Mat tau = InputConverter(reader, {cam}, input).Load(reader, 0).optical_depth[0];
  EXPECT_NEAR(tau.at<float>(0, 0), -std::log(input.min_transmission), 1e-4);
  EXPECT_NEAR(tau.at<float>(0, 1), -std::log(3800.0 / 3000.0), 1e-5);  // below 1.5: kept
  EXPECT_NEAR(tau.at<float>(1, 1), -std::log(2900.0 / 3000.0), 1e-5);
}

// The noise model fitted to a vignetted flat-lit image of known gain and read noise, with an
// absorbing disc of sharp structure in its middle that the fit must not take for noise.
TEST(Input, NoiseModelEstimatedFromOneImage) {
  std::mt19937 rng(3);
  constexpr double kGain = 0.5, kRead = 6.0;
  cv::Mat j(200, 200, CV_32F), response(200, 200, CV_32F);
  for (int y = 0; y < j.rows; ++y)
    for (int x = 0; x < j.cols; ++x) {
      const double r2 = (std::pow(x - 100.0, 2) + std::pow(y - 100.0, 2)) / 20000.0;
      const double flat = 2000.0 * (1.0 - 0.5 * r2);  // vignetted: 1000..2000 counts
      // Stripes of optical depth 0..1 every other pixel inside the disc.
      const double tau = r2 < 0.1 ? 0.5 * (1 + ((x / 2) % 2 ? 1 : -1)) : 0.0;
      std::poisson_distribution<long> shot(flat * std::exp(-tau) / kGain);
      std::normal_distribution<double> read(0.0, kRead);
      response.at<float>(y, x) = float(flat);
      j.at<float>(y, x) = float(kGain * double(shot(rng)) + read(rng));
    }
  double gain = 0.0, read_var = 0.0;
  ASSERT_TRUE(EstimateNoiseModel(j, response, cv::Mat(), &gain, &read_var));
  // ~34000 background samples in 16 bins: each bin's robust (MAD) variance is good to ~5 %,
  // which over a 2x range of levels leaves the slope good to ~15 % and the intercept (36 beside
  // shot variances of 500..1000) loose. The stripes, had they leaked in, would add variances of
  // order 1e5.
  EXPECT_NEAR(gain, kGain, 0.15 * kGain);
  EXPECT_LT(read_var, 200.0);
  EXPECT_NEAR(read_var + gain * 1500.0, kRead * kRead + kGain * 1500.0, 0.05 * 786.0);
}

// The hull's noise gate (visual_hull.noise_sigmas): a disc of optical depth 0.1 on noise-free
// background with sigma 0.05 everywhere. Smoothed, the disc's inside stays 0.1; at 3 sigmas the
// gate is 3 x 0.282 x 0.05 = 0.042, so it passes, at 10 sigmas (0.141) it does not, and the
// background (0) never does. 0 sigmas keeps every positive smoothed pixel, the blurred rim too.
TEST(Input, NoiseGateCutsBelowItsSigmas) {
  cv::Mat tau(32, 32, CV_32F, cv::Scalar(0.0f));
  cv::circle(tau, {16, 16}, 8, cv::Scalar(0.1), cv::FILLED);
  const cv::Mat sigma(32, 32, CV_32F, cv::Scalar(0.05f));
  const auto kept = [&](double sigmas) {
    return cv::countNonZero(NoiseGatedView(tau, sigma, sigmas));
  };
  const int disc = cv::countNonZero(tau);
  EXPECT_GT(kept(3.0), disc * 3 / 4);
  EXPECT_GT(kept(0.0), disc);  // the rim the blur spreads past the disc
  EXPECT_EQ(kept(10.0), 0);
  const cv::Mat at3 = NoiseGatedView(tau, sigma, 3.0);
  EXPECT_NEAR(at3.at<float>(16, 16), 0.1f, 1e-6f);
  EXPECT_EQ(at3.at<float>(0, 0), 0.0f);
}

// The photon transfer: per-pixel variances over N frames of a vignetted flat (each the sample
// variance of N draws, a scaled chi-square) give the gain as the slope against the level and,
// with dark frames, the read noise as their variance.
TEST(Input, PhotonTransferFitsGainAndReadNoise) {
  std::mt19937 rng(11);
  constexpr double kGain = 0.3, kReadVar = 0.9 * 0.9 + 1.0 / 12.0;
  constexpr int kFrames = 16;
  std::chi_squared_distribution<double> chi2(kFrames - 1);
  cv::Mat flat_var(120, 160, CV_32F), dark_var(120, 160, CV_32F), response(120, 160, CV_32F);
  cv::Mat bad = cv::Mat::zeros(120, 160, CV_8U);
  for (int y = 0; y < response.rows; ++y)
    for (int x = 0; x < response.cols; ++x) {
      const double r2 = (std::pow(x - 80.0, 2) + std::pow(y - 60.0, 2)) / 10000.0;
      const double level = 90.0 * (1.0 - 0.35 * r2);  // 300 e- at the centre, 0.3 counts/e-
      response.at<float>(y, x) = float(level);
      flat_var.at<float>(y, x) = float((kReadVar + kGain * level) * chi2(rng) / (kFrames - 1));
      dark_var.at<float>(y, x) = float(kReadVar * chi2(rng) / (kFrames - 1));
    }
  // A pixel with a variance far out (a missed hot pixel) is trimmed, a masked one left out.
  flat_var.at<float>(10, 10) = dark_var.at<float>(10, 10) = 1e5f;
  flat_var.at<float>(20, 20) = 1e6f;
  bad.at<uint8_t>(20, 20) = 1;
  double gain = 0.0, read_var = 0.0;
  ASSERT_TRUE(PhotonTransfer(flat_var, response, dark_var, bad, &gain, &read_var));
  // 19200 pixels, each variance good to sqrt(2 / 15) = 37 %: the mean of 1200 per bin to 1 %,
  // the slope over 16 bins to about 1 %.
  EXPECT_NEAR(gain, kGain, 0.03 * kGain);
  EXPECT_NEAR(read_var, kReadVar, 0.03 * kReadVar);
  // Without dark frames the line's intercept is loose beside shot variances of 18..27 counts^2;
  // the slope and the variance at a mid level hold.
  ASSERT_TRUE(PhotonTransfer(flat_var, response, cv::Mat(), bad, &gain, &read_var));
  EXPECT_NEAR(gain, kGain, 0.1 * kGain);
  EXPECT_NEAR(read_var + gain * 75.0, kReadVar + kGain * 75.0, 0.03 * (kReadVar + kGain * 75.0));
}

// --- the photon-limited plume ------------------------------------------------------------------

constexpr int kBadPerKind = 8;
constexpr int kCalibrationFrames = 16;

// The synth's small plume through the camera model at 300 photo-electrons, bad pixels planted.
class PhotonLimited : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    data_ = new TempDir("photon300");
    synth::SynthOptions o;
    o.sim = synth::SmokeSimOptions::Small();
    o.frames = 2;
    o.skip_frames = 24;
    o.sensor.photons = 300;
    o.sensor.hot_pixels = o.sensor.dead_pixels = o.sensor.saturated_pixels = kBadPerKind;
    o.sensor.calibration_recordings = true;  // flat_frames/, dark_frames/; the images their means
    o.sensor.calibration_frames = kCalibrationFrames;
    o.noise_seed = 5;
    synth::Synthesize(o, data_->path());
  }
  static void TearDownTestSuite() {
    delete data_;
    data_ = nullptr;
  }
  static std::string Path(const std::string& name) { return data_->path() + "/" + name; }
  static Volume Truth() { return VolumeSequence::Load(Path("truth")).ReadDensity(Path("truth"), 0); }

  // The reconstruction of frame 0 with a config's overrides (on balanced.yaml).
  static Volume Reconstruct(const std::string& config, std::vector<std::string> overrides,
                            const std::string& out, ReconSummary* summary) {
    const std::string base_path = kSource + "/configs/recon/balanced.yaml";
    const ReconConfig base = ReconConfig::Load(base_path);
    overrides.insert(overrides.end(), {"input.flat_field=flat_field/{camera}.tiff",
                                       "input.dark_frame=dark_frame/{camera}.tiff",
                                       "input.max_transmission=1.5", "output.vdb=false",
                                       "output.png=false"});
    ReconInputs in;
    in.rig_path = Path("rig.yaml");
    in.rig = calib::LoadRig(in.rig_path);
    in.recording_dir = Path("recording");
    in.config_path = kSource + "/configs/recon/" + config + ".yaml";
    in.config = ReconConfig::Load(in.config_path, overrides, &base);
    in.overwrite = true;
    *summary = recon::Reconstruct(in, out);
    return VolumeSequence::Load(out).ReadDensity(out, 0);
  }

  // Per planted bad pixel whose ray crosses the plume: the streak ratio, the error of the
  // volume's line integral along the pixel's ray, |A_p (x - truth)|, over the rms of the same
  // for the good pixels around it (1: no worse than the rays beside it). A streak
  // is density put along one ray: its line integral is what it changes.
  static std::vector<double> StreakRatios(const Volume& estimate, const Volume& truth) {
    const YAML::Node planted = YAML::LoadFile(Path("truth/bad_pixels.yaml"));
    const calib::Rig rig = calib::LoadRig(Path("rig.yaml"));
    const Projector projector(truth.grid, rig.cameras, {});
    Volume error(truth.grid);
    for (std::size_t i = 0; i < error.data.size(); ++i)
      error.data[i] = estimate.data[i] - truth.data[i];
    std::vector<double> ratios;
    for (int v = 0; v < projector.num_views(); ++v) {
      const cv::Mat seen = projector.Forward(truth, v);
      const cv::Mat off = projector.Forward(error, v);
      double peak = 0.0;
      cv::minMaxLoc(seen, nullptr, &peak);
      EXPECT_GT(peak, 0.0) << "the truth is not in the rig's view";
      std::vector<cv::Point> bad;
      for (const char* kind : {"hot", "dead", "saturated"})
        for (const auto& p : planted[rig.cameras[v].name][kind])
          bad.emplace_back(p[0].as<int>(), p[1].as<int>());
      auto is_bad = [&](cv::Point q) { return std::find(bad.begin(), bad.end(), q) != bad.end(); };
      for (const cv::Point& p : bad) {
        // Rays through the plume only: off it the hull leaves no voxel to streak.
        if (seen.at<float>(p) < kOnPlume * peak) continue;
        // The rms of the same error over the good pixels of its 7x7 neighbourhood, floored at
        // 1 % of the peak line integral (an exact fit beside a ray would make any error a
        // streak).
        double sum2 = 0.0;
        int n = 0;
        for (int dy = -3; dy <= 3; ++dy)
          for (int dx = -3; dx <= 3; ++dx) {
            const cv::Point q = p + cv::Point(dx, dy);
            if ((dx == 0 && dy == 0) || q.x < 0 || q.y < 0 || q.x >= seen.cols ||
                q.y >= seen.rows || is_bad(q))
              continue;
            sum2 += double(off.at<float>(q)) * off.at<float>(q);
            ++n;
          }
        if (n == 0) continue;
        ratios.push_back(std::abs(off.at<float>(p)) / std::max(std::sqrt(sum2 / n), 0.01 * peak));
      }
    }
    return ratios;
  }

  // A ray is on the plume where the truth's line integral is above this fraction of its peak.
  static constexpr double kOnPlume = 0.02;
  static TempDir* data_;
};
TempDir* PhotonLimited::data_ = nullptr;

// A streak: the error of a bad pixel's line integral more than this many times the rms of its
// neighbours' (for Gaussian errors a 4-sigma outlier, 1 in 16000; unmasked dead pixels reach
// 20-250).
constexpr double kStreakRatio = 4.0;

// At 300 photons every method gives finite output, the planted bad pixels are all found and
// reported, and none of them leaves a streak.
TEST_F(PhotonLimited, EveryMethodFiniteBadPixelsReportedNoStreak) {
  const Volume truth = Truth();
  const std::vector<std::pair<std::string, std::vector<std::string>>> rows = {
      {"balanced", {"temporal.sweeps=4", "temporal.outer_iterations=2"}},  // split Bregman + 4-D
      {"fast", {}},
      {"balanced", {"solver.method=sart", "temporal.enabled=false"}},
      {"balanced", {"solver.method=sirt", "temporal.enabled=false"}},
      {"balanced", {"solver.method=psart_tv", "temporal.enabled=false"}},
      {"balanced", {"solver.method=split_bregman_tv", "temporal.enabled=false"}},
  };
  int streak_checked = 0;
  for (std::size_t k = 0; k < rows.size(); ++k) {
    const auto& [config, overrides] = rows[k];
    std::string name = config;
    for (const std::string& o : overrides) name += " " + o;
    SCOPED_TRACE(name);
    ReconSummary summary;
    const std::string out = Path("recon" + std::to_string(k));
    const Volume x = Reconstruct(config, overrides, out, &summary);
    for (float v : x.data) ASSERT_TRUE(std::isfinite(v));
    // Every planted bad pixel found, none more.
    ASSERT_EQ(summary.input.cameras.size(), 3u);
    EXPECT_TRUE(summary.input.weighted);
    for (const CameraInputReport& c : summary.input.cameras) {
      EXPECT_EQ(c.hot, kBadPerKind) << c.camera;
      EXPECT_EQ(c.dead, kBadPerKind) << c.camera;
      EXPECT_EQ(c.saturated, kBadPerKind) << c.camera;
      EXPECT_EQ(c.noise_model, "estimated") << c.camera;
    }
    const YAML::Node report = YAML::LoadFile(out + "/report.yaml");
    EXPECT_EQ(report["bad_pixels"]["total"].as<int>(), 3 * 3 * kBadPerKind);
    EXPECT_EQ(report["bad_pixels"]["cam0"]["dead"].as<int>(), kBadPerKind);
    const std::vector<double> ratios = StreakRatios(x, truth);
    streak_checked = int(ratios.size());
    for (double r : ratios) EXPECT_LT(r, kStreakRatio);

  }
  // Enough bad pixels on the plume's rays for the check to mean something.
  EXPECT_GE(streak_checked, 4);
}

// output.inputs writes the optical depth the solve fitted and its hull (what
// tools/bench/astra_table.py --inputs hands to ASTRA): the images are LoadOpticalDepth's for
// the same input options, bad pixels filled; the hull is 0/1 and the volume is 0 outside it.
TEST_F(PhotonLimited, OutputInputsAreTheSolvedOpticalDepthAndHull) {
  ReconSummary summary;
  const std::string out = Path("recon-inputs");
  const Volume x = Reconstruct("fast", {"output.inputs=true"}, out, &summary);
  const ReconConfig base = ReconConfig::Load(kSource + "/configs/recon/balanced.yaml");
  const ReconConfig cfg = ReconConfig::Load(
      kSource + "/configs/recon/fast.yaml",
      {"input.flat_field=flat_field/{camera}.tiff", "input.dark_frame=dark_frame/{camera}.tiff",
       "input.max_transmission=1.5"},
      &base);
  const calib::Rig rig = calib::LoadRig(Path("rig.yaml"));
  const capture::RecordingReader recording(Path("recording"));
  const std::vector<cv::Mat> tau = LoadOpticalDepth(recording, rig.cameras, cfg.input, 0);
  ASSERT_EQ(tau.size(), rig.cameras.size());
  for (std::size_t c = 0; c < tau.size(); ++c) {
    const cv::Mat written =
        ReadNpyImage(out + "/inputs/" + rig.cameras[c].name + "/frame_000000.npy");
    ASSERT_EQ(written.size(), tau[c].size()) << rig.cameras[c].name;
    EXPECT_EQ(cv::norm(written, tau[c], cv::NORM_INF), 0.0) << rig.cameras[c].name;
  }
  const Volume hull = ReadNpy(out + "/inputs/hull/frame_000000.npy", x.grid);
  std::size_t inside = 0;
  for (std::size_t i = 0; i < hull.data.size(); ++i) {
    ASSERT_TRUE(hull.data[i] == 0.0f || hull.data[i] == 1.0f) << i;
    inside += hull.data[i] == 1.0f;
    if (hull.data[i] == 0.0f) {
      ASSERT_EQ(x.data[i], 0.0f) << i;
    }
  }
  EXPECT_GT(inside, 0u);
  EXPECT_LT(inside, hull.data.size());
  EXPECT_NEAR(double(inside) / double(hull.data.size()), summary.frames.at(0).hull_fraction, 1e-9);
}

// The streak check is not vacuous: with the bad pixels used as if good, SART streaks.
TEST_F(PhotonLimited, UnmaskedBadPixelsStreak) {
  const Volume truth = Truth();
  ReconSummary summary;
  const Volume x = Reconstruct(
      "balanced", {"solver.method=sart", "temporal.enabled=false", "input.mask_bad_pixels=false"},
      Path("recon-unmasked"), &summary);
  EXPECT_EQ(summary.input.Bad(), 0);  // none looked for
  const std::vector<double> ratios = StreakRatios(x, truth);
  ASSERT_FALSE(ratios.empty());
  EXPECT_GT(*std::max_element(ratios.begin(), ratios.end()), kStreakRatio);
}

// A flat field that is missing or not an image: one line naming the file, non-zero exit.
TEST_F(PhotonLimited, BadFlatFieldFileIsOneLineError) {
  const std::string recon = kCli + " -q recon --overwrite --rig " + Path("rig.yaml") +
                            " --recording " + Path("recording") + " --out " + Path("recon-bad") +
                            " --set input.dark_frame=dark_frame/{camera}.tiff";
  {
    const auto r = RunCommand(recon + " --set 'input.flat_field=nowhere/{camera}.tiff' 2>&1");
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.output.find(Path("recording") + "/nowhere/cam0.tiff: missing (input.flat_field"),
              std::string::npos)
        << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  }
  {
    std::ofstream(Path("recording/flat_field/broken.tiff")) << "not a TIFF\n";
    const auto r = RunCommand(recon + " --set 'input.flat_field=flat_field/broken.tiff' 2>&1");
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.output.find("flat_field/broken.tiff: not a readable image"), std::string::npos)
        << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  }
}

// The flat and dark as the recordings of their frames: the same optical depth as from their
// mean images, the same bad pixels, and the noise model by photon transfer, which recovers the
// camera model's gain and read noise (the estimate from one image reads them far less well).
TEST_F(PhotonLimited, FlatAndDarkFromRecordedFrames) {
  const calib::Rig rig = calib::LoadRig(Path("rig.yaml"));
  const capture::RecordingReader reader(Path("recording"));
  InputOptions images, frames;
  images.flat_field = "flat_field/{camera}.tiff";
  images.dark_frame = "dark_frame/{camera}.tiff";
  frames.flat_field = "flat_frames";
  frames.dark_frame = Path("recording/dark_frames");  // absolute
  images.max_transmission = frames.max_transmission = 1.5;
  InputConverter from_images(reader, rig.cameras, images), from_frames(reader, rig.cameras, frames);
  const InputFrame a = from_images.Load(reader, 0), b = from_frames.Load(reader, 0);
  const synth::SensorOptions sensor;  // the camera model's defaults: 0.3 counts/e-, 3 e- read
  const double read_counts = std::sqrt(std::pow(sensor.gain_counts_per_e * sensor.read_noise_e, 2) +
                                       1.0 / 12.0);  // with the quantisation
  for (std::size_t k = 0; k < rig.cameras.size(); ++k) {
    const CameraInputReport& ra = from_images.report().cameras[k];
    const CameraInputReport& rb = from_frames.report().cameras[k];
    EXPECT_EQ(rb.flat_frames, kCalibrationFrames);
    EXPECT_EQ(rb.dark_frames, kCalibrationFrames);
    EXPECT_EQ(ra.flat_frames, 0);
    EXPECT_EQ(from_frames.report().flat_source, "recording");
    EXPECT_EQ(from_images.report().flat_source, "images");
    EXPECT_EQ(rb.hot, kBadPerKind);
    EXPECT_EQ(rb.dead, kBadPerKind);
    EXPECT_EQ(rb.saturated, ra.saturated);
    EXPECT_EQ(rb.noise_model, "photon_transfer");
    EXPECT_EQ(ra.noise_model, "estimated");
    // The small plume's cameras have about 2400 pixels: 16 frames give each bin's mean variance
    // to about 6 %, the fitted slope to about 2 %.
    EXPECT_NEAR(rb.gain_counts_per_e, sensor.gain_counts_per_e, 0.05 * sensor.gain_counts_per_e)
        << rb.camera;
    EXPECT_NEAR(rb.read_noise_counts, read_counts, 0.1 * read_counts) << rb.camera;
    // The images are the frames' means (synth): the same optical depth. The float means differ
    // by rounding only.
    double worst = 0.0;
    for (int y = 0; y < a.optical_depth[k].rows; ++y)
      for (int x = 0; x < a.optical_depth[k].cols; ++x)
        worst = std::max(worst, double(std::abs(a.optical_depth[k].at<float>(y, x) -
                                                b.optical_depth[k].at<float>(y, x))));
    EXPECT_LT(worst, 1e-4) << rb.camera;
    ASSERT_FALSE(b.weights.empty());
    for (float w : cv::Mat_<float>(b.weights[k])) ASSERT_TRUE(std::isfinite(w) && w >= 0.0f);
  }
}

// The flat and dark as frames of the recording itself, before the fluid's: the same optical
// depth as from their own recordings, and those frames are not reconstructed.
TEST_F(PhotonLimited, FlatAndDarkAsFramesOfTheRecording) {
  const calib::Rig rig = calib::LoadRig(Path("rig.yaml"));
  const capture::RecordingReader fluid(Path("recording")), flats(Path("recording/flat_frames")),
      darks(Path("recording/dark_frames"));
  {
    // Frames 0-15 the flat, 16-31 the dark, 32 and 33 the fluid.
    capture::RecordingWriter writer(Path("combined"), fluid.info());
    int64_t index = 0;
    for (const capture::RecordingReader* rec : {&flats, &darks, &fluid})
      for (const int64_t f : rec->CompleteFrameIndices()) {
        for (int c = 0; c < rec->num_cameras(); ++c) {
          capture::FrameRecord record;
          record.frame_index = index;
          writer.WriteFrame(c, record, rec->ReadFrame(c, f));
        }
        ++index;
      }
  }
  const capture::RecordingReader combined(Path("combined"));
  InputOptions separate, within;
  separate.flat_field = Path("recording/flat_frames");
  separate.dark_frame = Path("recording/dark_frames");
  within.flat_frames = {0, kCalibrationFrames - 1};
  within.dark_frames = {kCalibrationFrames, 2 * kCalibrationFrames - 1};
  separate.max_transmission = within.max_transmission = 1.5;
  InputConverter a(fluid, rig.cameras, separate), b(combined, rig.cameras, within);
  const InputFrame fa = a.Load(fluid, 0), fb = b.Load(combined, 2 * kCalibrationFrames);
  EXPECT_EQ(b.report().flat_source, "frames");
  EXPECT_EQ(b.report().dark_source, "frames");
  EXPECT_EQ(a.report().flat_source, "recording");
  for (std::size_t k = 0; k < rig.cameras.size(); ++k) {
    EXPECT_EQ(b.report().cameras[k].noise_model, "photon_transfer");
    EXPECT_EQ(b.report().cameras[k].flat_frames, kCalibrationFrames);
    EXPECT_EQ(cv::norm(fa.optical_depth[k], fb.optical_depth[k], cv::NORM_INF), 0.0)
        << rig.cameras[k].name;
  }
  // The recon reconstructs the two fluid frames only.
  const auto r = RunCommand(kCli + " -q recon --overwrite --rig " + Path("rig.yaml") +
                            " --recording " + Path("combined") + " --config " + kSource +
                            "/configs/recon/fast.yaml --out " + Path("recon-combined") +
                            " --set 'input.flat_frames=[0, 15]' --set 'input.dark_frames=[16, 31]'"
                            " --set output.png=false --set output.vdb=false 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const VolumeSequence written = VolumeSequence::Load(Path("recon-combined"));
  EXPECT_EQ(written.frames, (std::vector<int64_t>{32, 33}));
  // A range with no frames of a camera: one line naming the recording.
  const auto bad = RunCommand(kCli + " -q recon --overwrite --rig " + Path("rig.yaml") +
                              " --recording " + Path("combined") + " --out " +
                              Path("recon-combined-bad") +
                              " --set 'input.flat_frames=[100, 120]' 2>&1");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("combined/recording.yaml: input.flat_frames [100, 120]: no complete "
                            "frames of camera 'cam0' there"),
            std::string::npos)
      << bad.output;
  EXPECT_EQ(std::count(bad.output.begin(), bad.output.end(), '\n'), 1) << bad.output;
}

// A flat or dark recording that cannot serve: one line naming the file, non-zero exit.
TEST_F(PhotonLimited, BadFlatRecordingIsOneLineError) {
  const std::string recon = kCli + " -q recon --overwrite --rig " + Path("rig.yaml") +
                            " --recording " + Path("recording") + " --out " +
                            Path("recon-bad-frames") + " --set input.dark_frame=dark_frames";
  auto expect_one_line = [&](const std::string& flat, const std::string& message) {
    const auto r = RunCommand(recon + " --set 'input.flat_field=" + flat + "' 2>&1");
    EXPECT_NE(r.exit_code, 0) << flat;
    EXPECT_NE(r.output.find(message), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  };
  // A folder of images is no recording, and the recording itself is no flat.
  expect_one_line("flat_field", "recording/flat_field: a folder without recording.yaml");
  expect_one_line(".", "recording/.: the recording itself");
  // A recording of two other cameras.
  {
    calib::CameraModel other;
    other.name = "side";
    other.width = 8;
    other.height = 6;
    capture::RecordingInfo info = tomofluid::testing::IntensityRecordingInfo({other, other});
    info.cameras[1].name = "top";
    capture::RecordingWriter writer(Path("flat_elsewhere"), info);
  }
  expect_one_line(Path("flat_elsewhere"), "flat_elsewhere/recording.yaml: no camera 'cam0'");
  // A frame of the flat recording gone.
  std::filesystem::copy(Path("recording/flat_frames"), Path("flat_gone"),
                        std::filesystem::copy_options::recursive);
  std::filesystem::remove(Path("flat_gone/cam1/frame_000003.tiff"));
  expect_one_line(Path("flat_gone"), "flat_gone/cam1/frame_000003.tiff");
}

}  // namespace
}  // namespace tomofluid::recon
