#include "tomofluid/recon/input.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

namespace tomofluid::recon {

namespace {

// A hot pixel's dark level stands out of its 5x5 median by more than this many robust sigmas
// of the dark frame's fixed pattern (and at least kHotMinCounts): at 10 sigmas a Gaussian
// pattern of a megapixel sensor flags none by chance.
constexpr double kHotSigmas = 10.0;
constexpr double kHotMinCounts = 4.0;
// A dead pixel responds to light with less than this fraction of its neighbours' median.
constexpr double kDeadFraction = 0.5;
// The noise fit: at least this many second differences, in this many bins of level.
constexpr int kNoiseMinSamples = 200;
constexpr int kNoiseBins = 16;
// Background for the noise fit: a 5x5 median transmission above 1 - this.
constexpr float kBackground = 0.02f;
// The line's slope and intercept are fitted only over levels spanning at least this ratio.
constexpr double kMinLevelSpread = 1.2;

enum : uint8_t { kGood = 0, kHot = 1, kDead = 2, kSaturated = 3 };

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + std::ptrdiff_t(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// The robust sigma (1.4826 MAD) of a CV_32F image's values.
double RobustSigma(const cv::Mat& m) {
  std::vector<double> v(m.begin<float>(), m.end<float>());
  const double med = Median(v);
  for (double& x : v) x = std::abs(x - med);
  return 1.4826 * Median(v);
}

// pattern with {camera} replaced, relative to the recording folder unless absolute.
std::string CameraPath(const std::string& pattern, const std::string& camera,
                       const std::string& recording_dir) {
  std::string path = pattern;
  for (std::size_t at; (at = path.find("{camera}")) != std::string::npos;)
    path.replace(at, 8, camera);
  if (std::filesystem::path(path).is_relative()) path = recording_dir + "/" + path;
  return path;
}

// A flat or dark image: single-channel, the camera's size, finite, as CV_32F counts.
cv::Mat ReadCalibrationImage(const std::string& path, const char* key,
                             const calib::CameraModel& cam) {
  const std::string what = fmt::format("input.{} of camera '{}'", key, cam.name);
  if (!std::filesystem::exists(path))
    throw std::runtime_error(fmt::format("{}: missing ({})", path, what));
  cv::Mat raw;
  try {
    // haveImageReader first: imread on a file of no known format logs a warning of its own.
    if (cv::haveImageReader(path)) raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception&) {
    raw.release();
  }
  if (raw.empty())
    throw std::runtime_error(fmt::format("{}: not a readable image ({}; expected a "
                                         "single-channel TIFF or PNG)", path, what));
  if (raw.channels() != 1)
    throw std::runtime_error(fmt::format("{}: {} channels ({}; expected one)", path,
                                         raw.channels(), what));
  if (raw.cols != cam.width || raw.rows != cam.height)
    throw std::runtime_error(fmt::format("{}: {}x{} pixels ({}; the camera is {}x{})", path,
                                         raw.cols, raw.rows, what, cam.width, cam.height));
  cv::Mat value;
  raw.convertTo(value, CV_32F);
  for (int y = 0; y < value.rows; ++y)
    for (int x = 0; x < value.cols; ++x)
      if (!std::isfinite(value.at<float>(y, x)))
        throw std::runtime_error(fmt::format("{}: pixel ({}, {}) is not finite ({})", path, x, y,
                                             what));
  return value;
}

// A flat field or dark frame: its per-pixel mean and, from a recording of two frames or more,
// the variance of one frame about it (the photon transfer's input; else empty).
struct Calibration {
  cv::Mat mean, variance;  // CV_32F counts, counts^2
  int frames = 0;          // 0: an image file
};

// The frame indices in [first, last] of camera `index`, its incomplete frames (a partial buffer)
// left out.
std::vector<int64_t> CalibrationFrames(const capture::RecordingReader& rec, int index,
                                       int64_t first, int64_t last) {
  std::vector<int64_t> frames;
  for (const capture::FrameRecord& f : rec.frames(index))
    if (f.frame_index >= first && f.frame_index <= last && !(f.flags & capture::kFrameIncomplete))
      frames.push_back(f.frame_index);
  return frames;
}

// The mean of a recording's frames `frames` of camera `index`, and with two or more the variance
// of one frame about it. A pixel at or above `saturation` (> 0) in any frame is saturated in the
// mean too, so it is found as stuck. RecordingReader's errors for a missing or damaged frame.
Calibration MeanOfFrames(const capture::RecordingReader& rec, int index,
                         const std::vector<int64_t>& frames, double saturation) {
  const capture::RecordingCamera& rc = rec.info().cameras[std::size_t(index)];
  cv::Mat sum = cv::Mat::zeros(rc.height, rc.width, CV_64F), sum2 = sum.clone();
  cv::Mat saturated = cv::Mat::zeros(rc.height, rc.width, CV_8U);
  for (int64_t f : frames) {
    cv::Mat value;
    rec.ReadFrame(index, f).convertTo(value, CV_64F);
    sum += value;
    sum2 += value.mul(value);
    if (saturation > 0.0) saturated |= value >= saturation;
  }
  Calibration out;
  const double n = double(frames.size());
  cv::Mat mean = sum / n;
  mean.setTo(saturation, saturated);
  mean.convertTo(out.mean, CV_32F);
  if (frames.size() >= 2) {
    cv::Mat var = (sum2 - mean.mul(sum)) / (n - 1.0);
    cv::max(var, 0.0, var);  // rounding, where every frame read the same
    var.convertTo(out.variance, CV_32F);
  }
  out.frames = int(frames.size());
  return out;
}

// input.KEY as an image file, or as the frames of a recording (a folder with recording.yaml,
// not the recording reconstructed): the mean of every frame of the camera of the rig's name in
// it (or of its only camera).
Calibration ReadCalibration(const std::string& path, const char* key,
                            const calib::CameraModel& cam, double saturation,
                            const std::string& recording_dir) {
  if (!std::filesystem::is_directory(path)) {
    Calibration out;
    out.mean = ReadCalibrationImage(path, key, cam);
    return out;
  }
  const std::string what = fmt::format("input.{} of camera '{}'", key, cam.name);
  std::error_code ec;
  if (std::filesystem::equivalent(path, recording_dir, ec))
    throw std::runtime_error(fmt::format(
        "{}: the recording itself ({}: the frames of a flat or dark recording, without fluid)",
        path, what));
  if (!std::filesystem::exists(path + "/recording.yaml"))
    throw std::runtime_error(
        fmt::format("{}: a folder without recording.yaml ({}: an image, or a recording of frames)",
                    path, what));
  const capture::RecordingReader rec(path);
  int index = rec.CameraIndex(cam.name);
  if (index < 0 && rec.num_cameras() == 1) index = 0;
  if (index < 0)
    throw std::runtime_error(
        fmt::format("{}/recording.yaml: no camera '{}' ({})", path, cam.name, what));
  const capture::RecordingCamera& rc = rec.info().cameras[std::size_t(index)];
  if (rec.info().quantity != "intensity")
    throw std::runtime_error(fmt::format(
        "{}/recording.yaml: quantity {} ({} needs camera counts: quantity intensity)", path,
        rec.info().quantity, what));
  if (rc.width != cam.width || rc.height != cam.height)
    throw std::runtime_error(fmt::format("{}/recording.yaml: camera '{}' is {}x{} ({}; the "
                                         "camera is {}x{})", path, rc.name, rc.width, rc.height,
                                         what, cam.width, cam.height));
  const std::vector<int64_t> frames = CalibrationFrames(rec, index, 0, INT64_MAX);
  if (frames.empty())
    throw std::runtime_error(
        fmt::format("{}/{}/index.csv: no complete frames ({})", path, rc.name, what));
  return MeanOfFrames(rec, index, frames, saturation);
}

// input.KEY_frames: the mean of this recording's frames [range[0], range[1]] of camera `index`.
Calibration FramesOfTheRecording(const capture::RecordingReader& rec, int index,
                                 const std::vector<int64_t>& range, const char* key,
                                 const calib::CameraModel& cam, double saturation) {
  const std::vector<int64_t> frames = CalibrationFrames(rec, index, range[0], range[1]);
  if (frames.empty())
    throw std::runtime_error(fmt::format(
        "{}/recording.yaml: input.{} [{}, {}]: no complete frames of camera '{}' there",
        rec.dir(), key, range[0], range[1], cam.name));
  return MeanOfFrames(rec, index, frames, saturation);
}

// The median of the good pixels within `radius` of (x, y) (growing to 4 when none), else 0.
float GoodNeighbourMedian(const cv::Mat& tau, const cv::Mat& bad, int x, int y) {
  std::vector<double> good;
  for (int radius = 2; radius <= 4 && good.empty(); radius += 2)
    for (int yy = std::max(0, y - radius); yy <= std::min(tau.rows - 1, y + radius); ++yy)
      for (int xx = std::max(0, x - radius); xx <= std::min(tau.cols - 1, x + radius); ++xx)
        if (!bad.at<uint8_t>(yy, xx)) good.push_back(tau.at<float>(yy, xx));
  return float(Median(good));
}

// The samples (level, value) sorted by level in kNoiseBins bins of equal count: each bin's
// median level and `reduce` of its values.
template <typename Reduce>
void BinByLevel(std::vector<std::pair<double, double>>* samples, std::vector<double>* level,
                std::vector<double>* value, Reduce reduce) {
  std::sort(samples->begin(), samples->end());
  const std::size_t per_bin = samples->size() / kNoiseBins;
  for (int k = 0; k < kNoiseBins; ++k) {
    const std::size_t begin = k * per_bin;
    const std::size_t end = k + 1 == kNoiseBins ? samples->size() : begin + per_bin;
    std::vector<double> l, v;
    for (std::size_t i = begin; i < end; ++i) {
      l.push_back((*samples)[i].first);
      v.push_back((*samples)[i].second);
    }
    level->push_back(Median(l));
    value->push_back(reduce(std::move(v)));
  }
}

// The mean of the values up to kTrimFactor times their median: a pixel with telegraph noise or
// a missed hot pixel does not inflate a bin's variance, and the mean keeps what the median of a
// few frames' variances would not (it sits below their mean: 4 % at 16 frames).
constexpr double kTrimFactor = 10.0;
double TrimmedMean(std::vector<double> v) {
  const double cut = kTrimFactor * Median(v);
  double sum = 0.0;
  int n = 0;
  for (double x : v)
    if (x <= cut) sum += x, ++n;
  return n > 0 ? sum / n : 0.0;
}

// var = read_var + gain * level through the bins' (level, var), levels ascending: least squares
// where the levels span at least kMinLevelSpread and the intercept is >= 0, else shot noise
// alone (gain the median ratio, read_var the quantisation's 1/12 count^2, which is also the
// floor of read_var: no pixel is better measured than that).
bool FitNoiseLine(const std::vector<double>& level, const std::vector<double>& var, double* gain,
                  double* read_var) {
  const double n = double(level.size());
  double ml = 0.0, mv = 0.0;
  for (std::size_t k = 0; k < level.size(); ++k) ml += level[k] / n, mv += var[k] / n;
  double sll = 0.0, slv = 0.0;
  for (std::size_t k = 0; k < level.size(); ++k) {
    sll += (level[k] - ml) * (level[k] - ml);
    slv += (level[k] - ml) * (var[k] - mv);
  }
  double a = 0.0, b = 0.0;
  if (level.front() > 0.0 && level.back() >= kMinLevelSpread * level.front() && sll > 0.0) {
    b = slv / sll;
    a = mv - b * ml;
  }
  if (!(b > 0.0) || a < 0.0) {
    std::vector<double> ratio;
    for (std::size_t k = 0; k < level.size(); ++k)
      if (level[k] > 0.0) ratio.push_back(var[k] / level[k]);
    b = Median(ratio);
    a = 0.0;
  }
  a = std::max(a, 1.0 / 12.0);
  if (!std::isfinite(a) || !std::isfinite(b) || !(b > 0.0)) return false;
  *gain = b;
  *read_var = a;
  return true;
}

}  // namespace

int InputReport::Bad() const {
  int n = 0;
  for (const CameraInputReport& c : cameras) n += c.Bad();
  return n;
}

std::string InputReport::BadPixelSummary() const {
  std::string s;
  for (const CameraInputReport& c : cameras)
    s += fmt::format("{}{} {} hot, {} dead, {} saturated", s.empty() ? "" : "; ", c.camera, c.hot,
                     c.dead, c.saturated);
  return s;
}

bool EstimateNoiseModel(const cv::Mat& j, const cv::Mat& response, const cv::Mat& bad,
                        double* gain, double* read_var) {
  CV_Assert(j.type() == CV_32F && response.type() == CV_32F && j.size() == response.size());
  // The background: pixels whose 5x5 median transmission is within kBackground of 1. There the
  // signal is the flat's smooth vignette alone; on the fluid, structure at the pixel scale
  // (a turbulent plume's edges) passes the second differences and posed as noise (the fit
  // over all pixels read 25 counts of read noise and no shot noise at 1e4 photo-electrons).
  cv::Mat t(j.size(), CV_32F);
  for (int y = 0; y < j.rows; ++y)
    for (int x = 0; x < j.cols; ++x) {
      const float r = response.at<float>(y, x);
      t.at<float>(y, x) = r > 0.0f ? j.at<float>(y, x) / r : 0.0f;
    }
  cv::Mat t_median;
  cv::medianBlur(t, t_median, 5);
  std::vector<std::pair<double, double>> samples;  // (level, second difference)
  for (int y = 0; y < j.rows; ++y)
    for (int x = 1; x + 1 < j.cols; ++x) {
      if (!bad.empty() && (bad.at<uint8_t>(y, x - 1) || bad.at<uint8_t>(y, x) ||
                           bad.at<uint8_t>(y, x + 1)))
        continue;
      if (!(t_median.at<float>(y, x) > 1.0f - kBackground)) continue;
      const double a = j.at<float>(y, x - 1), b = j.at<float>(y, x), c = j.at<float>(y, x + 1);
      samples.emplace_back(response.at<float>(y, x), a - 2.0 * b + c);
    }
  if (int(samples.size()) < kNoiseMinSamples) return false;
  // Per bin: the robust variance of one pixel (a second difference of three independent pixels
  // of equal variance has 6 times it).
  std::vector<double> level, var;
  BinByLevel(&samples, &level, &var, [](std::vector<double> d) {
    const double med = Median(d);
    for (double& x : d) x = std::abs(x - med);
    const double sigma = 1.4826 * Median(d);
    return sigma * sigma / 6.0;
  });
  return FitNoiseLine(level, var, gain, read_var);
}

bool PhotonTransfer(const cv::Mat& flat_var, const cv::Mat& response, const cv::Mat& dark_var,
                    const cv::Mat& bad, double* gain, double* read_var) {
  CV_Assert(flat_var.type() == CV_32F && response.type() == CV_32F &&
            flat_var.size() == response.size());
  CV_Assert(dark_var.empty() || (dark_var.type() == CV_32F && dark_var.size() == response.size()));
  auto good = [&](int y, int x) {
    return (bad.empty() || !bad.at<uint8_t>(y, x)) && response.at<float>(y, x) > 0.0f;
  };
  std::vector<std::pair<double, double>> samples;  // (level, the pixel's variance over frames)
  std::vector<double> dark;
  for (int y = 0; y < response.rows; ++y)
    for (int x = 0; x < response.cols; ++x)
      if (good(y, x)) {
        samples.emplace_back(response.at<float>(y, x), flat_var.at<float>(y, x));
        if (!dark_var.empty()) dark.push_back(dark_var.at<float>(y, x));
      }
  if (int(samples.size()) < kNoiseMinSamples) return false;
  std::vector<double> level, var;
  BinByLevel(&samples, &level, &var, TrimmedMean);
  if (dark_var.empty()) return FitNoiseLine(level, var, gain, read_var);
  // The dark frames' variance is the read noise (with the dark current's shot noise); the slope
  // through it is the gain: least squares of var - read_var = gain * level over the bins.
  const double a = std::max(TrimmedMean(dark), 1.0 / 12.0);
  double num = 0.0, den = 0.0;
  for (std::size_t k = 0; k < level.size(); ++k) {
    num += (var[k] - a) * level[k];
    den += level[k] * level[k];
  }
  if (!(den > 0.0) || !(num > 0.0) || !std::isfinite(num / den)) return false;
  *gain = num / den;
  *read_var = a;
  return true;
}

cv::Mat NoiseGatedView(const cv::Mat& tau, const cv::Mat& tau_sigma, double sigmas) {
  CV_Assert(tau.type() == CV_32F && tau_sigma.type() == CV_32F && tau.size() == tau_sigma.size());
  // A unit Gaussian's weights have a root sum of squares of 1 / (2 sqrt(pi)) = 0.282.
  constexpr double kSmoothedNoise = 0.282;
  cv::Mat smooth;
  cv::GaussianBlur(tau, smooth, cv::Size(5, 5), 1.0, 1.0, cv::BORDER_REPLICATE);
  for (int y = 0; y < smooth.rows; ++y)
    for (int x = 0; x < smooth.cols; ++x)
      if (smooth.at<float>(y, x) <= sigmas * kSmoothedNoise * tau_sigma.at<float>(y, x))
        smooth.at<float>(y, x) = 0.0f;
  return smooth;
}

InputConverter::InputConverter(const capture::RecordingReader& recording,
                               const std::vector<calib::CameraModel>& cameras,
                               const InputOptions& input)
    : o_(input), cameras_(cameras) {
  const capture::RecordingInfo& info = recording.info();
  intensity_ = info.quantity == "intensity";
  report_.quantity = info.quantity;
  if (intensity_) {
    // "recording" replaces "images" below where the file is a recording's folder.
    report_.flat_source =
        !o_.flat_frames.empty() ? "frames" : o_.flat_field.empty() ? "flat_level" : "images";
    report_.dark_source =
        !o_.dark_frames.empty() ? "frames" : o_.dark_frame.empty() ? "dark_level" : "images";
  }
  report_.masked = intensity_ && o_.mask_bad_pixels;
  report_.weighted = intensity_ && o_.Weighted(info.quantity);
  if (!intensity_ && (!o_.flat_field.empty() || !o_.dark_frame.empty() ||
                     !o_.flat_frames.empty() || !o_.dark_frames.empty() || o_.weighting == "on"))
    spdlog::warn("recon: input.flat_field, input.dark_frame, their _frames and input.weighting: "
                 "on apply to intensity recordings only; {} holds optical depth, used as it is",
                 recording.dir());
  if (intensity_ && !report_.per_pixel_flat() && !(o_.flat_level > o_.dark_level))
    throw std::runtime_error(fmt::format(
        "{}/recording.yaml: quantity: intensity needs input.flat_field (per-pixel images or a "
        "recording), input.flat_frames or input.flat_level > input.dark_level in the recon "
        "config (the light level with no fluid)",
        recording.dir()));
  for (const calib::CameraModel& cam : cameras) {
    Camera c;
    c.index = recording.CameraIndex(cam.name);
    if (c.index < 0)
      throw std::runtime_error(fmt::format("{}/recording.yaml: no camera '{}' (the rig has it)",
                                           recording.dir(), cam.name));
    const capture::RecordingCamera& rc = info.cameras[c.index];
    if (rc.width != cam.width || rc.height != cam.height)
      throw std::runtime_error(fmt::format(
          "{}/recording.yaml: camera '{}' is {}x{}, but the rig's imagersize is {}x{}",
          recording.dir(), cam.name, rc.width, rc.height, cam.width, cam.height));
    CameraInputReport cr;
    cr.camera = cam.name;
    if (intensity_) {
      if (o_.saturation_level > 0.0)
        saturation_ = o_.saturation_level;
      else if (rc.pixel_format == "Mono8" || rc.pixel_format == "Mono16")
        saturation_ = std::ldexp(1.0, rc.bit_depth) - 1.0;
      // The dark and the flat: frames of this recording, a file (an image or a recording's
      // folder), or the level.
      const auto calibration = [&](const std::vector<int64_t>& range, const char* range_key,
                                   const std::string& file, const char* key, double level,
                                   std::string* source) {
        Calibration k;
        if (!range.empty()) {
          k = FramesOfTheRecording(recording, c.index, range, range_key, cam, saturation_);
        } else if (!file.empty()) {
          k = ReadCalibration(CameraPath(file, cam.name, recording.dir()), key, cam, saturation_,
                              recording.dir());
          if (k.frames > 0) *source = "recording";
        } else {
          k.mean = cv::Mat(cam.height, cam.width, CV_32F, cv::Scalar(level));
        }
        return k;
      };
      const Calibration dark = calibration(o_.dark_frames, "dark_frames", o_.dark_frame,
                                           "dark_frame", o_.dark_level, &report_.dark_source);
      const Calibration flat = calibration(o_.flat_frames, "flat_frames", o_.flat_field,
                                           "flat_field", o_.flat_level, &report_.flat_source);
      c.dark = dark.mean;
      c.flat_frames = flat.frames;
      cr.flat_frames = flat.frames;
      cr.dark_frames = dark.frames;
      c.response = flat.mean - c.dark;
      c.stuck = cv::Mat::zeros(cam.height, cam.width, CV_8U);
      if (o_.mask_bad_pixels) {
        cv::Mat dark_median, response_median;
        cv::medianBlur(c.dark, dark_median, 5);
        cv::medianBlur(c.response, response_median, 5);
        const cv::Mat dark_excess = c.dark - dark_median;
        const double hot_above =
            std::max(kHotSigmas * RobustSigma(dark_excess), kHotMinCounts);
        for (int y = 0; y < cam.height; ++y)
          for (int x = 0; x < cam.width; ++x) {
            uint8_t& kind = c.stuck.at<uint8_t>(y, x);
            if (saturation_ > 0.0 &&
                (flat.mean.at<float>(y, x) >= saturation_ || c.dark.at<float>(y, x) >= saturation_))
              kind = kSaturated;
            else if (report_.per_pixel_dark() && dark_excess.at<float>(y, x) > hot_above)
              kind = kHot;
            else if (c.response.at<float>(y, x) <= 0.0f ||
                     (report_.per_pixel_flat() &&
                      c.response.at<float>(y, x) < kDeadFraction * response_median.at<float>(y, x)))
              kind = kDead;
            cr.hot += kind == kHot;
            cr.dead += kind == kDead;
          }
      }
      if (report_.weighted && o_.gain_counts_per_e > 0.0) {
        c.noise_known = true;
        c.gain = o_.gain_counts_per_e;
        c.read_var = std::max(o_.read_noise_counts * o_.read_noise_counts, 1.0 / 12.0);
        cr.noise_model = "given";
      } else if (report_.weighted && !flat.variance.empty()) {
        // The photon transfer: the flat frames' variance against their level, the dark frames'
        // variance as the read noise where they are a recording too.
        c.noise_known = PhotonTransfer(flat.variance, c.response, dark.variance, c.stuck, &c.gain,
                                       &c.read_var);
        if (c.noise_known) cr.noise_model = "photon_transfer";
      }
    }
    cams_.push_back(std::move(c));
    report_.cameras.push_back(cr);
  }
}

InputFrame InputConverter::Load(const capture::RecordingReader& recording, int64_t frame_index) {
  InputFrame out;
  const bool first = reference_var_ == 0.0;
  std::vector<cv::Mat> bad_of(cams_.size()), j_of(cams_.size());
  bool any_bad = false;
  for (std::size_t k = 0; k < cams_.size(); ++k) {
    Camera& c = cams_[k];
    cv::Mat value;
    recording.ReadFrame(c.index, frame_index).convertTo(value, CV_32F);
    if (!intensity_) {
      out.optical_depth.push_back(value);
      continue;
    }
    cv::Mat bad = c.stuck.clone();
    int saturated = 0;
    if (o_.mask_bad_pixels && saturation_ > 0.0)
      for (int y = 0; y < value.rows; ++y)
        for (int x = 0; x < value.cols; ++x) {
          uint8_t& kind = bad.at<uint8_t>(y, x);
          if (kind == kGood && value.at<float>(y, x) >= saturation_) kind = kSaturated;
          saturated += kind == kSaturated;
        }
    CameraInputReport& cr = report_.cameras[k];
    cr.saturated = std::max(cr.saturated, saturated);
    any_bad = any_bad || cr.Bad() > 0;
    const cv::Mat j = value - c.dark;
    cv::Mat tau(value.size(), CV_32F);
    const float t_min = float(o_.min_transmission), t_max = float(o_.max_transmission);
    for (int y = 0; y < value.rows; ++y)
      for (int x = 0; x < value.cols; ++x) {
        const float response = c.response.at<float>(y, x);
        // No response (F <= D) is a dead pixel: no attenuation can be read from it.
        const float t = response > 0.0f ? j.at<float>(y, x) / response : 1.0f;
        tau.at<float>(y, x) = -std::log(std::clamp(t, t_min, t_max));
      }
    if (o_.mask_bad_pixels) {
      const cv::Mat measured = tau.clone();
      for (int y = 0; y < value.rows; ++y)
        for (int x = 0; x < value.cols; ++x)
          if (bad.at<uint8_t>(y, x)) tau.at<float>(y, x) = GoodNeighbourMedian(measured, bad, x, y);
    }
    out.optical_depth.push_back(tau);
    bad_of[k] = o_.mask_bad_pixels ? bad : cv::Mat::zeros(value.size(), CV_8U);
    j_of[k] = j;
  }
  if (!intensity_) return out;

  if (first) {
    if (any_bad)
      spdlog::warn("recon: bad pixels, their values not used ({}): {}",
                   o_.fill_bad_pixels ? "filled from their good neighbours" : "weight 0",
                   report_.BadPixelSummary());
    // The noise model (estimated from this first frame where not given), then the weights' unit.
    bool known = true;
    for (std::size_t k = 0; k < cams_.size() && report_.weighted; ++k) {
      Camera& c = cams_[k];
      if (!c.noise_known) {
        c.noise_known = EstimateNoiseModel(j_of[k], c.response, bad_of[k], &c.gain, &c.read_var);
        if (c.noise_known) report_.cameras[k].noise_model = "estimated";
      }
      known = known && c.noise_known;
      report_.cameras[k].gain_counts_per_e = c.gain;
      report_.cameras[k].read_noise_counts = std::sqrt(c.read_var);
    }
    if (report_.weighted && !known) {
      spdlog::warn("recon: input.weighting off: the noise model could not be estimated from "
                   "the images (set input.gain_counts_per_e and input.read_noise_counts)");
      report_.weighted = false;
    }
    reference_var_ = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < cams_.size() && report_.weighted; ++k) {
      const Camera& c = cams_[k];
      double brightest = 0.0;
      for (int y = 0; y < c.response.rows; ++y)
        for (int x = 0; x < c.response.cols; ++x)
          if (!c.stuck.at<uint8_t>(y, x))
            brightest = std::max(brightest, double(c.response.at<float>(y, x)));
      if (brightest > 0.0)
        reference_var_ =
            std::min(reference_var_, (c.read_var + c.gain * brightest) / (brightest * brightest));
    }
    if (report_.weighted) {
      std::string models;
      for (const CameraInputReport& cr : report_.cameras)
        models += fmt::format("{}{} gain {:.3g} counts/e-, read noise {:.3g} counts ({})",
                              models.empty() ? "" : "; ", cr.camera, cr.gain_counts_per_e,
                              cr.read_noise_counts, cr.noise_model);
      spdlog::info("recon: data term weighted by 1/var(tau): {}", models);
    }
  }
  if (!report_.weighted && !(report_.masked && any_bad && !o_.fill_bad_pixels)) return out;
  for (std::size_t k = 0; k < cams_.size(); ++k) {
    const Camera& c = cams_[k];
    const cv::Mat& bad = bad_of[k];
    cv::Mat w(bad.size(), CV_32F, cv::Scalar(1.0f));
    if (report_.weighted) {
      // (I - D) from the filled optical depth (bad pixels take their neighbours'), smoothed.
      cv::Mat level(bad.size(), CV_32F);
      for (int y = 0; y < level.rows; ++y)
        for (int x = 0; x < level.cols; ++x)
          level.at<float>(y, x) = std::max(c.response.at<float>(y, x), 0.0f) *
                                  std::exp(-out.optical_depth[k].at<float>(y, x));
      cv::blur(level, level, cv::Size(3, 3), cv::Point(-1, -1), cv::BORDER_REPLICATE);
      cv::Mat sigma(bad.size(), CV_32F);
      const double floor = std::sqrt(c.read_var + c.gain);  // about one noise sigma of one e-
      for (int y = 0; y < level.rows; ++y)
        for (int x = 0; x < level.cols; ++x) {
          const double j = std::max(double(level.at<float>(y, x)), floor);
          double var_tau = (c.read_var + c.gain * j) / (j * j);
          if (c.flat_frames > 0) {
            // The flat is a mean of flat_frames frames: its own noise, the same in every frame.
            const double r = std::max(double(c.response.at<float>(y, x)), floor);
            var_tau += (c.read_var + c.gain * r) / (c.flat_frames * r * r);
          }
          w.at<float>(y, x) = float(std::min(1.0, reference_var_ / var_tau));
          sigma.at<float>(y, x) = float(std::sqrt(var_tau));
        }
      out.tau_sigma.push_back(sigma);
    }
    // Dropped from the data term, or (fill) fitted at their neighbours' median like a pixel of
    // that level: without data along one ray the unregularised solvers leave its line integral
    // free (SART's error there reached 10x its neighbours' on the test plume).
    if (!o_.fill_bad_pixels) w.setTo(0.0f, bad);
    out.weights.push_back(w);
  }
  return out;
}

}  // namespace tomofluid::recon
