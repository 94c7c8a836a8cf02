// The four replay sources behind FrameSource, and the factory that picks one by path.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <stdexcept>
#include <system_error>

#include <glob.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <opencv2/videoio/registry.hpp>

#include "tomofluid/capture/mraw.hpp"
#include "tomofluid/capture/replay.hpp"

namespace tomofluid::capture {
namespace {

namespace fs = std::filesystem;

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

const char* CvTypeText(int type) {
  switch (type) {
    case CV_8UC1: return "CV_8UC1 (8-bit)";
    case CV_16UC1: return "CV_16UC1 (16-bit)";
    case CV_32FC1: return "CV_32FC1 (32-bit float)";
    default: return "an unsupported pixel type";
  }
}

const char* PixelFormatOf(int type) {
  switch (type) {
    case CV_8UC1: return "Mono8";
    case CV_16UC1: return "Mono16";
    case CV_32FC1: return "Mono32f";
    default: return "";
  }
}

int64_t TimestampAt(int64_t index, double rate_hz) {
  return int64_t(std::llround(double(index) * 1e9 / rate_hz));
}

void CheckPosition(int64_t position, int64_t n, const std::string& what) {
  if (position < 0 || position >= n)
    throw std::out_of_range(
        fmt::format("{}: frame position {} out of range (0..{})", what, position, n - 1));
}

// "img_10" after "img_9": digit runs compare as numbers, the rest byte by byte.
bool NaturalLess(const std::string& a, const std::string& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit((unsigned char)a[i]) && std::isdigit((unsigned char)b[j])) {
      size_t ie = i, je = j;
      while (ie < a.size() && std::isdigit((unsigned char)a[ie])) ++ie;
      while (je < b.size() && std::isdigit((unsigned char)b[je])) ++je;
      // Compare without leading zeros: longer digit run = larger number.
      size_t is = i, js = j;
      while (is + 1 < ie && a[is] == '0') ++is;
      while (js + 1 < je && b[js] == '0') ++js;
      if (ie - is != je - js) return ie - is < je - js;
      const int c = a.compare(is, ie - is, b, js, je - js);
      if (c != 0) return c < 0;
      // Equal numbers: fewer leading zeros first, so the order is total.
      if (ie - i != je - j) return ie - i < je - j;
      i = ie;
      j = je;
      continue;
    }
    if (a[i] != b[j]) return (unsigned char)a[i] < (unsigned char)b[j];
    ++i;
    ++j;
  }
  return a.size() - i < b.size() - j;
}

bool IsImageFile(const fs::path& p) {
  const std::string ext = Lower(p.extension().string());
  return ext == ".tif" || ext == ".tiff" || ext == ".png";
}

// ---- recording --------------------------------------------------------------------------------

class RecordingSource : public FrameSource {
 public:
  RecordingSource(const std::string& dir, const SourceOptions& o) : reader_(dir) {
    if (o.recording_camera.empty()) {
      if (reader_.num_cameras() != 1) {
        std::string names;
        for (const RecordingCamera& c : reader_.info().cameras)
          names += (names.empty() ? "" : ", ") + c.name;
        throw std::runtime_error(fmt::format(
            "{}/recording.yaml: {} cameras ({}); say which one to replay", dir,
            reader_.num_cameras(), names));
      }
      camera_ = 0;
    } else {
      camera_ = reader_.CameraIndex(o.recording_camera);
      if (camera_ < 0)
        throw std::runtime_error(
            fmt::format("{}/recording.yaml: no camera '{}'", dir, o.recording_camera));
    }
    description_ = fmt::format("recording {} camera {}", dir, camera().name);
  }
  const std::string& description() const override { return description_; }
  const RecordingCamera& camera() const override { return reader_.info().cameras[camera_]; }
  double frame_rate_hz() const override { return reader_.info().frame_rate_hz; }
  int64_t num_frames() const override { return int64_t(reader_.frames(camera_).size()); }
  SourceFrame Read(int64_t position) override {
    CheckPosition(position, num_frames(), description_);
    const FrameRecord& r = reader_.frames(camera_)[size_t(position)];
    SourceFrame f;
    f.frame_index = r.frame_index;
    f.timestamp_ns = r.timestamp_ns;
    f.flags = r.flags;
    f.image = reader_.ReadFrame(camera_, r.frame_index);
    return f;
  }
  const RecordingInfo* recording_info() const override { return &reader_.info(); }
  int64_t FrameIndexAt(int64_t position) const override {
    CheckPosition(position, num_frames(), description_);
    return reader_.frames(camera_)[size_t(position)].frame_index;
  }

 private:
  RecordingReader reader_;
  int camera_ = 0;
  std::string description_;
};

// ---- image sequence ---------------------------------------------------------------------------

class SequenceSource : public FrameSource {
 public:
  SequenceSource(const std::string& pattern, const SourceOptions& o) : rate_hz_(o.frame_rate_hz) {
    std::error_code ec;
    if (fs::is_directory(pattern, ec)) {
      for (const fs::directory_entry& e : fs::directory_iterator(pattern, ec)) {
        const std::string name = e.path().filename().string();
        if (name.empty() || name[0] == '.') continue;  // hidden / temporary files
        if (e.is_regular_file(ec) && IsImageFile(e.path())) files_.push_back(e.path().string());
      }
      if (ec)
        throw std::runtime_error(fmt::format("{}: cannot be listed ({})", pattern, ec.message()));
      if (files_.empty())
        throw std::runtime_error(
            fmt::format("{}: no .tif, .tiff or .png images in this folder", pattern));
    } else {
      glob_t g{};
      const int rc = ::glob(pattern.c_str(), GLOB_NOSORT, nullptr, &g);
      if (rc == 0)
        for (size_t i = 0; i < g.gl_pathc; ++i)
          if (fs::is_regular_file(g.gl_pathv[i], ec)) files_.push_back(g.gl_pathv[i]);
      globfree(&g);
      if (files_.empty())
        throw std::runtime_error(fmt::format("{}: no file matches this pattern", pattern));
    }
    std::sort(files_.begin(), files_.end(), NaturalLess);
    if (!(rate_hz_ > 0))
      throw std::runtime_error(fmt::format(
          "{}: an image sequence has no frame rate; give one (e.g. --fps 1000)", pattern));
    const cv::Mat first = Load(0);
    RecordingCamera& c = camera_;
    c.name = o.camera_name;
    c.width = first.cols;
    c.height = first.rows;
    c.pixel_format = PixelFormatOf(first.type());
    c.bit_depth = first.type() == CV_8UC1    ? 8
                  : first.type() == CV_16UC1 ? (o.bit_depth > 0 ? o.bit_depth : 16)
                                             : 32;
    c.notes = fmt::format("exported from the image sequence {} ({} files)", pattern,
                          files_.size());
    description_ = fmt::format("image sequence {} ({} files)", pattern, files_.size());
  }
  const std::string& description() const override { return description_; }
  const RecordingCamera& camera() const override { return camera_; }
  double frame_rate_hz() const override { return rate_hz_; }
  int64_t num_frames() const override { return int64_t(files_.size()); }
  SourceFrame Read(int64_t position) override {
    CheckPosition(position, num_frames(), description_);
    SourceFrame f;
    f.frame_index = position;
    f.timestamp_ns = TimestampAt(position, rate_hz_);
    f.image = Load(position);
    const std::string& path = files_[size_t(position)];
    if (f.image.cols != camera_.width || f.image.rows != camera_.height ||
        PixelFormatOf(f.image.type()) != camera_.pixel_format)
      throw std::runtime_error(fmt::format("{}: {}x{} {} (expected {}x{} {} like {})", path,
                                           f.image.cols, f.image.rows, CvTypeText(f.image.type()),
                                           camera_.width, camera_.height,
                                           CvTypeText(PixelFormatCvType(camera_.pixel_format)),
                                           files_[0]));
    return f;
  }
  const std::vector<std::string>& files() const { return files_; }

 private:
  cv::Mat Load(int64_t position) const {
    const std::string& path = files_[size_t(position)];
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) throw std::runtime_error(fmt::format("{}: missing", path));
    cv::Mat m;
    try {
      m = cv::imread(path, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception& e) {
      throw std::runtime_error(fmt::format("{}: unreadable or corrupt image ({})", path, e.err));
    }
    if (m.empty()) throw std::runtime_error(fmt::format("{}: unreadable or corrupt image", path));
    if (m.channels() != 1)
      throw std::runtime_error(fmt::format(
          "{}: {} channels (expected one-channel images; convert colour to grey first)", path,
          m.channels()));
    if (m.type() != CV_8UC1 && m.type() != CV_16UC1 && m.type() != CV_32FC1)
      throw std::runtime_error(fmt::format(
          "{}: {} (expected 8- or 16-bit unsigned or 32-bit float pixels)", path,
          CvTypeText(m.type())));
    if (m.type() == CV_32FC1 && !cv::checkRange(m))
      throw std::runtime_error(fmt::format("{}: NaN or infinite pixels", path));
    return m;
  }

  std::vector<std::string> files_;
  double rate_hz_;
  RecordingCamera camera_;
  std::string description_;
};

// ---- video ------------------------------------------------------------------------------------

class VideoSource : public FrameSource {
 public:
  VideoSource(const std::string& path, const SourceOptions& o) : path_(path) {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) throw std::runtime_error(fmt::format("{}: missing", path));
    Open();
    rate_hz_ = o.frame_rate_hz > 0 ? o.frame_rate_hz : cap_.get(cv::CAP_PROP_FPS);
    if (!(rate_hz_ > 0) || !std::isfinite(rate_hz_))
      throw std::runtime_error(
          fmt::format("{}: the video states no frame rate; give one (e.g. --fps 1000)", path));
    cv::Mat first;
    if (!cap_.read(first) || first.empty())
      throw std::runtime_error(fmt::format("{}: no frame could be decoded", path));
    const cv::Mat grey = ToGrey(first);
    const double stated = cap_.get(cv::CAP_PROP_FRAME_COUNT);  // the container's estimate
    int64_t n = 1;
    while (cap_.grab()) ++n;
    frames_ = n;
    // A copy cut short still decodes up to the cut, and FFmpeg conceals the damage of the frame
    // the cut went through (measured with FFV1: the last decoded frame differs), so leave that
    // one out and say so rather than pass the file off as whole.
    if (stated > double(n) && n > 1) {
      frames_ = n - 1;
      spdlog::warn("{}: {} frame(s) decode but the container states {:.0f}: cut short? the last "
                   "decoded frame, possibly partial, is left out",
                   path, n, stated);
    }
    next_ = frames_;  // at the end: the first Read reopens
    camera_.name = o.camera_name;
    camera_.width = grey.cols;
    camera_.height = grey.rows;
    camera_.pixel_format = PixelFormatOf(grey.type());
    camera_.bit_depth = grey.type() == CV_8UC1 ? 8 : (o.bit_depth > 0 ? o.bit_depth : 16);
    camera_.notes = fmt::format("exported from the video {}", path);
    description_ = fmt::format("video {}", path);
  }
  const std::string& description() const override { return description_; }
  const RecordingCamera& camera() const override { return camera_; }
  double frame_rate_hz() const override { return rate_hz_; }
  int64_t num_frames() const override { return frames_; }
  SourceFrame Read(int64_t position) override {
    CheckPosition(position, frames_, description_);
    if (position < next_) {
      Open();
      next_ = 0;
    }
    for (; next_ < position; ++next_)
      if (!cap_.grab())
        throw std::runtime_error(fmt::format("{}: frame {} cannot be decoded", path_, next_));
    cv::Mat raw;
    if (!cap_.read(raw) || raw.empty())
      throw std::runtime_error(fmt::format("{}: frame {} cannot be decoded", path_, position));
    ++next_;
    SourceFrame f;
    f.frame_index = position;
    f.timestamp_ns = TimestampAt(position, rate_hz_);
    f.image = ToGrey(raw);
    if (f.image.cols != camera_.width || f.image.rows != camera_.height)
      throw std::runtime_error(fmt::format("{}: frame {} is {}x{} (expected {}x{})", path_,
                                           position, f.image.cols, f.image.rows, camera_.width,
                                           camera_.height));
    return f;
  }

 private:
  void Open() {
    cap_.release();
    bool ok = false;
    // FFmpeg when OpenCV has it: the other backends (GStreamer, image patterns) print noise
    // on files they do not take and read "img_%04d.png" names as sequences.
    const int api = cv::videoio_registry::hasBackend(cv::CAP_FFMPEG) ? cv::CAP_FFMPEG : cv::CAP_ANY;
    try {
      ok = cap_.open(path_, api);
    } catch (const cv::Exception& e) {
      throw std::runtime_error(fmt::format("{}: cannot be opened as a video ({})", path_, e.err));
    }
    if (!ok || !cap_.isOpened())
      throw std::runtime_error(fmt::format(
          "{}: cannot be opened as a video (no OpenCV backend decodes it)", path_));
  }
  cv::Mat ToGrey(const cv::Mat& m) const {
    cv::Mat grey;
    if (m.channels() == 3) cv::cvtColor(m, grey, cv::COLOR_BGR2GRAY);
    else if (m.channels() == 4) cv::cvtColor(m, grey, cv::COLOR_BGRA2GRAY);
    else grey = m;
    if (grey.type() != CV_8UC1 && grey.type() != CV_16UC1)
      throw std::runtime_error(fmt::format("{}: decoded frames are {} (expected 8 or 16 bit)",
                                           path_, CvTypeText(grey.type())));
    return grey;
  }

  std::string path_;
  cv::VideoCapture cap_;
  double rate_hz_ = 0.0;
  int64_t frames_ = 0;
  int64_t next_ = 0;  // position of the frame the next read() returns
  RecordingCamera camera_;
  std::string description_;
};

// ---- MRAW -------------------------------------------------------------------------------------

class MrawSource : public FrameSource {
 public:
  MrawSource(const std::string& path, const SourceOptions& o) : reader_(path) {
    const MrawHeader& h = reader_.header();
    camera_.name = o.camera_name;
    camera_.width = h.width;
    camera_.height = h.height;
    camera_.pixel_format = h.color_bit == 8 ? "Mono8" : "Mono16";
    camera_.bit_depth = h.effective_bit_depth;
    camera_.notes = fmt::format("exported from Photron MRAW {} ({}-bit, start frame {}{}{})",
                                fs::path(reader_.mraw_path()).filename().string(), h.color_bit,
                                h.start_frame, h.camera_type.empty() ? "" : ", ", h.camera_type);
    description_ = fmt::format("MRAW {}", reader_.mraw_path());
  }
  const std::string& description() const override { return description_; }
  const RecordingCamera& camera() const override { return camera_; }
  double frame_rate_hz() const override { return reader_.header().record_rate_hz; }
  int64_t num_frames() const override { return reader_.num_frames(); }
  SourceFrame Read(int64_t position) override {
    CheckPosition(position, num_frames(), description_);
    SourceFrame f;
    f.frame_index = position;
    f.timestamp_ns = TimestampAt(position, frame_rate_hz());
    f.image = reader_.ReadFrame(position);
    return f;
  }

 private:
  MrawReader reader_;
  RecordingCamera camera_;
  std::string description_;
};

bool HasGlobCharacters(const std::string& s) { return s.find_first_of("*?[") != std::string::npos; }

}  // namespace

std::string SourceOptions::Check() const {
  if (frame_rate_hz < 0 || !std::isfinite(frame_rate_hz))
    return fmt::format("SourceOptions::frame_rate_hz = {}, expected >= 0 (0 = from the file)",
                       frame_rate_hz);
  if (bit_depth < 0 || bit_depth > 16)
    return fmt::format("SourceOptions::bit_depth = {}, expected 0..16 (0 = 16)", bit_depth);
  RecordingInfo probe;
  probe.frame_rate_hz = 1.0;
  probe.cameras.push_back(RecordingCamera{camera_name, 1, 1, "Mono8", 8, ""});
  const std::string problem = probe.Check();
  if (!problem.empty())
    return fmt::format("SourceOptions::camera_name = '{}', expected a folder name", camera_name);
  return {};
}

namespace {
void ThrowIfInvalid(const SourceOptions& o) {
  if (const std::string p = o.Check(); !p.empty()) throw std::invalid_argument(p);
}
}  // namespace

std::unique_ptr<FrameSource> OpenRecordingSource(const std::string& dir, const SourceOptions& o) {
  ThrowIfInvalid(o);
  return std::make_unique<RecordingSource>(dir, o);
}

std::unique_ptr<FrameSource> OpenImageSequence(const std::string& pattern,
                                               const SourceOptions& o) {
  ThrowIfInvalid(o);
  return std::make_unique<SequenceSource>(pattern, o);
}

std::unique_ptr<FrameSource> OpenVideoSource(const std::string& path, const SourceOptions& o) {
  ThrowIfInvalid(o);
  return std::make_unique<VideoSource>(path, o);
}

std::unique_ptr<FrameSource> OpenMrawSource(const std::string& path, const SourceOptions& o) {
  ThrowIfInvalid(o);
  return std::make_unique<MrawSource>(path, o);
}

std::unique_ptr<FrameSource> OpenFrameSource(const std::string& path, const SourceOptions& o) {
  std::error_code ec;
  const std::string ext = Lower(fs::path(path).extension().string());
  if (fs::is_directory(path, ec)) {
    if (fs::exists(fs::path(path) / "recording.yaml", ec)) return OpenRecordingSource(path, o);
    return OpenImageSequence(path, o);
  }
  if (ext == ".mraw" || ext == ".cih" || ext == ".cihx") return OpenMrawSource(path, o);
  if (HasGlobCharacters(path) && !fs::exists(path, ec)) return OpenImageSequence(path, o);
  if (!fs::exists(path, ec)) throw std::runtime_error(fmt::format("{}: missing", path));
  return OpenVideoSource(path, o);
}

}  // namespace tomofluid::capture
