// Recording pixels -> what the solve fits: optical depth per pixel, the data term's weights
// and the bad pixels left out (the `input` section of the recon config, InputOptions).
//
// For `quantity: intensity`, per camera with dark frame D and flat field F (per-pixel images, the
// means of recordings of frames, or the scalar levels) and counts I:
//   tau = -ln(t),  t = (I - D) / (F - D) clamped to [min_transmission, max_transmission]
// (F - D <= 0: no response, a dead pixel). Bad pixels: saturated where I >= the saturation
// level (per frame) or F or D is (stuck), hot where D stands out of its 5x5 median by more than
// kHotSigmas robust sigmas (dark frame given), dead where F - D is below half its 5x5 median
// (flat field given). With mask_bad_pixels they get weight 0, and in the optical depth the
// median of their good 5x5 neighbours (the hull and the novel views see no hole or spike).
// The weights (weighting on): var(tau) ~= var(I - D) / (I - D)^2 with the noise model
// var(I - D) = read^2 + gain (I - D), (I - D) smoothed over 3x3 so the weight does not follow
// the pixel's own noise (plus, for a flat that is the mean of N recorded frames, the flat's own
// (read^2 + gain (F - D)) / (N (F - D)^2)), each divided into the smallest var(tau) of the run's
// best-lit pixels (the flat's brightest good pixel over all cameras): weights in (0, 1], 1 where
// the light is brightest, as for an unweighted fit.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/recon/config.hpp"

namespace tomofluid::recon {

// What the conversion found for one camera.
struct CameraInputReport {
  std::string camera;
  int hot = 0, dead = 0;  // from the dark frame and the flat field (the same in every frame)
  int saturated = 0;      // the most in one frame (stuck ones included), hot and dead excluded
  // The noise model in use (weighting on): counts per photo-electron and rms read noise in
  // counts, "given" (the config), "photon_transfer" (from the flat's and the dark's recorded
  // frames) or "estimated" (from the first frame); "" when unweighted.
  double gain_counts_per_e = 0.0;
  double read_noise_counts = 0.0;
  std::string noise_model;
  // The frames the flat field and dark frame are the means of, where they are recordings
  // (0: an image file or the scalar level).
  int flat_frames = 0, dark_frames = 0;
  int Bad() const { return hot + dead + saturated; }
};

struct InputReport {
  std::string quantity;        // the recording's
  // Where the flat field and the dark frame come from (intensity recordings): "images" (files),
  // "recording" (the frames of another recording), "frames" (frames of this recording), or the
  // scalar "flat_level" / "dark_level".
  std::string flat_source, dark_source;
  bool per_pixel_flat() const { return !flat_source.empty() && flat_source != "flat_level"; }
  bool per_pixel_dark() const { return !dark_source.empty() && dark_source != "dark_level"; }
  bool weighted = false;
  bool masked = false;          // mask_bad_pixels
  std::vector<CameraInputReport> cameras;  // rig order
  int Bad() const;
  // "cam0 3 hot, 2 dead, 1 saturated; cam1 ..." (the warning line's body).
  std::string BadPixelSummary() const;
};

// One frame group as the solve takes it.
struct InputFrame {
  std::vector<cv::Mat> optical_depth;  // per camera (rig order), CV_32F, finite
  // Per camera, CV_32F in [0, 1] (0: masked); empty: unweighted and nothing masked.
  std::vector<cv::Mat> weights;
  // Per camera, the noise model's rms of tau per pixel (CV_32F); empty without a noise model.
  std::vector<cv::Mat> tau_sigma;
};

// The image a view's silhouette is cut from (Silhouette, visual_hull.hpp) when its noise is
// known: tau smoothed by a Gaussian of 1 pixel, kept where it exceeds `sigmas` times the
// smoothed noise (the noise's rms shrinks 0.28x; visual_hull.noise_sigmas, 3 by default) and 0
// elsewhere. On raw noisy views the silhouette's threshold (a fraction of the peak) let the noise
// through: at 1e4 photo-electrons the plume's hull held 8.8 % of the box against 3.3 % with the
// bad pixels' spikes as the peak.
cv::Mat NoiseGatedView(const cv::Mat& tau, const cv::Mat& tau_sigma, double sigmas);

// Converts a recording's frames for a rig's cameras. Reads the flat and dark (images, or the
// frames of recordings: their means, and with two frames or more the photon transfer's noise
// model where the config gives none) and finds the hot and dead pixels once, at construction;
// std::runtime_error naming the file (and the key) for a flat or dark image that is missing,
// unreadable, of the wrong size or not finite, a flat or dark recording without the camera, of
// another size, of optical depth or with no frames (and RecordingReader's errors for its
// files), and naming recording.yaml for an intensity recording without flat_field or
// flat_level.
class InputConverter {
 public:
  InputConverter(const capture::RecordingReader& recording,
                 const std::vector<calib::CameraModel>& cameras, const InputOptions& input);
  // Errors as RecordingReader::ReadFrame. Not thread-safe (the first call estimates the noise
  // model and the calls update report()).
  InputFrame Load(const capture::RecordingReader& recording, int64_t frame_index);
  const InputReport& report() const { return report_; }

 private:
  struct Camera {
    int index = 0;                // in the recording
    cv::Mat dark, response;       // CV_32F: D and F - D per pixel
    cv::Mat stuck;                // CV_8U: 1 hot, 2 dead, 3 saturated in F or D
    bool noise_known = false;
    double gain = 0.0, read_var = 0.0;  // var(I - D) = read_var + gain (I - D)
    int flat_frames = 0;                // the flat's recorded frames (0: its noise unknown)
  };
  InputOptions o_;
  const std::vector<calib::CameraModel>& cameras_;
  bool intensity_ = false;
  double saturation_ = 0.0;  // counts; 0: none
  std::vector<Camera> cams_;
  double reference_var_ = 0.0;  // var(tau) of the best-lit pixel, the weights' unit
  InputReport report_;
};

// The noise model from the photon transfer of a flat recorded as frames: flat_var (CV_32F) the
// variance of one frame about their mean per pixel, response the mean's F - D. var = read_var +
// gain * response fitted over kNoiseBins bins of level (each bin's mean variance, values above
// 10 times its median left out), as EstimateNoiseModel's line; with dark_var (the dark frames'
// variance, CV_32F, may be empty) read_var is its mean and only the slope is fitted. Pixels
// where `bad` (CV_8U, may be empty) is nonzero or the response is <= 0 are left out. Returns
// false (gain, read_var unset) with too few pixels or no positive slope. A backlight that
// flickers from frame to frame adds variance that grows as the level squared; this assumes
// none.
bool PhotonTransfer(const cv::Mat& flat_var, const cv::Mat& response, const cv::Mat& dark_var,
                    const cv::Mat& bad, double* gain, double* read_var);

// The noise model of a dark-subtracted image j (CV_32F counts) with flat response F - D
// (`response`): var(j) = read_var + gain * j fitted on the background (the 5x5 median
// transmission j / response within 2 % of 1, where the signal is the smooth flat alone) to the
// robust variances of second differences along rows, binned by level. Levels spanning less
// than 1.2x (no vignetting), or a negative intercept: shot noise alone (read_var the 1/12 of
// quantisation). Pixels where `bad` (CV_8U, may be empty) is nonzero are left out. Returns false
// (gain, read_var unset) when too few background pixels are left.
bool EstimateNoiseModel(const cv::Mat& j, const cv::Mat& response, const cv::Mat& bad,
                        double* gain, double* read_var);

}  // namespace tomofluid::recon
