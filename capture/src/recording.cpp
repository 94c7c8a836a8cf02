#include "tomofluid/capture/recording.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <climits>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include <opencv2/imgcodecs.hpp>

#include "tomofluid/capture/durable_file.hpp"
#include "tomofluid/capture/file_text.hpp"
#include "tomofluid/base/yaml_reader.hpp"

namespace tomofluid::capture {
namespace {

namespace fs = std::filesystem;
using base::YamlMap;
using detail::FsyncDir;
using detail::SyncFileSystemOf;
using detail::WriteAll;
using detail::WriteFileAtomic;
using detail::WriteFileDurable;

constexpr const char* kIndexHeader = "frame_index,timestamp_ns,flags,file";
constexpr const char* kContainerIndexHeader = "frame_index,timestamp_ns,flags,file,offset";
constexpr const char* kIndexFile = "index.csv";
constexpr const char* kInfoFile = "recording.yaml";

std::string JoinPath(const std::string& dir, const std::string& name) {
  return (fs::path(dir) / name).string();
}

std::string ErrnoText(int err) { return std::strerror(err); }

std::string CvTypeName(int type) {
  const int depth = CV_MAT_DEPTH(type);
  const char* names[] = {"8U", "8S", "16U", "16S", "32S", "32F", "64F", "16F"};
  const std::string d = depth >= 0 && depth < 8 ? names[depth] : "?";
  return fmt::format("CV_{}C{}", d, CV_MAT_CN(type));
}

// Shortest round-trip text of a double that still reads as a float in YAML ("100.0", "29.97").
std::string FormatDouble(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

bool IsOneOf(const std::string& s, std::initializer_list<const char*> options) {
  for (const char* o : options)
    if (s == o) return true;
  return false;
}

// A camera name is a folder name: no separators, no hidden/relative names.
bool IsValidName(const std::string& name) {
  if (name.empty() || name[0] == '.') return false;
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '-' || c == '.';
    if (!ok) return false;
  }
  return true;
}

// A frame file is a plain file name inside the camera folder: same character set as names
// (which also keeps commas out of index.csv).
bool IsValidFrameFile(const std::string& file) { return IsValidName(file); }

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string Extension(const std::string& file) {
  const auto dot = file.rfind('.');
  return dot == std::string::npos ? std::string() : Lower(file.substr(dot));
}

}  // namespace

// ---- RecordingInfo ----------------------------------------------------------------------------

int PixelFormatCvType(const std::string& pixel_format) {
  if (pixel_format == "Mono8") return CV_8UC1;
  if (pixel_format == "Mono16") return CV_16UC1;
  if (pixel_format == "Mono32f") return CV_32FC1;
  return -1;
}

std::string FrameFileName(int64_t frame_index) {
  return fmt::format("frame_{:06d}.tiff", frame_index);
}

std::string RecordingInfo::Check() const {
  if (!(frame_rate_hz > 0.0) || !std::isfinite(frame_rate_hz))
    return fmt::format("frame_rate_hz: {} (expected a finite value > 0)", frame_rate_hz);
  if (!IsOneOf(trigger_mode, {"free_run", "software", "hardware", "synthetic"}))
    return fmt::format("trigger_mode: '{}' (expected free_run, software, hardware or synthetic)",
                       trigger_mode);
  if (start_time_ns < 0) return fmt::format("start_time_ns: {} (expected >= 0)", start_time_ns);
  if (!IsOneOf(quantity, {"intensity", "optical_depth"}))
    return fmt::format("quantity: '{}' (expected intensity or optical_depth)", quantity);
  if (cameras.empty()) return "cameras: empty (expected at least one camera)";
  std::set<std::string> names;
  for (size_t i = 0; i < cameras.size(); ++i) {
    const RecordingCamera& c = cameras[i];
    const std::string k = fmt::format("cameras[{}].", i);
    if (!IsValidName(c.name))
      return fmt::format("{}name: '{}' (expected a folder name of letters, digits, '_', '-', '.',"
                         " not starting with '.')",
                         k, c.name);
    if (!names.insert(c.name).second)
      return fmt::format("{}name: '{}' (expected unique camera names)", k, c.name);
    if (c.width <= 0) return fmt::format("{}width: {} (expected > 0)", k, c.width);
    if (c.height <= 0) return fmt::format("{}height: {} (expected > 0)", k, c.height);
    const int type = PixelFormatCvType(c.pixel_format);
    if (type < 0)
      return fmt::format("{}pixel_format: '{}' (expected Mono8, Mono16 or Mono32f)", k,
                         c.pixel_format);
    if (type == CV_8UC1 && (c.bit_depth < 1 || c.bit_depth > 8))
      return fmt::format("{}bit_depth: {} (expected 1..8 for Mono8)", k, c.bit_depth);
    if (type == CV_16UC1 && (c.bit_depth < 1 || c.bit_depth > 16))
      return fmt::format("{}bit_depth: {} (expected 1..16 for Mono16)", k, c.bit_depth);
    if (type == CV_32FC1 && c.bit_depth != 32)
      return fmt::format("{}bit_depth: {} (expected 32 for Mono32f)", k, c.bit_depth);
  }
  return {};
}

RecordingInfo LoadRecordingInfo(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec))
    base::ThrowYamlError(path, "", "missing", "a recording folder with a recording.yaml");
  YamlMap root(base::LoadYamlFile(path), path, "",
               "a map with format_version, frame_rate_hz, trigger_mode, start_time_ns, quantity, "
               "cameras",
               base::YamlRules::Lenient());
  root.Declare({"format_version", "frame_rate_hz", "trigger_mode", "start_time_ns", "quantity",
                "cameras"});
  root.RejectUnknown();

  const int version = root.Required<int>("format_version", "an integer, 1");
  if (version != kRecordingFormatVersion)
    root.Fail("format_version", fmt::format("found {}", version),
              fmt::format("{}", kRecordingFormatVersion));

  RecordingInfo info;
  info.frame_rate_hz = root.Required<double>("frame_rate_hz", "a number in Hz");
  info.trigger_mode =
      root.Required<std::string>("trigger_mode", "free_run, software, hardware or synthetic");
  info.start_time_ns = root.Required<int64_t>("start_time_ns", "an integer in ns");
  info.quantity = root.Required<std::string>("quantity", "intensity or optical_depth");

  const base::YamlList cams = root.List("cameras", "a list of cameras");
  for (size_t i = 0; i < cams.size(); ++i) {
    YamlMap c = cams.Map(i, "a camera");
    c.Declare({"name", "width", "height", "pixel_format", "bit_depth", "notes"});
    c.RejectUnknown();
    RecordingCamera cam;
    cam.name = c.Required<std::string>("name", "a folder name");
    cam.width = c.Required<int>("width", "an integer in pixels");
    cam.height = c.Required<int>("height", "an integer in pixels");
    cam.pixel_format = c.Required<std::string>("pixel_format", "Mono8, Mono16 or Mono32f");
    cam.bit_depth = c.Required<int>("bit_depth", "an integer number of significant bits");
    // notes is the one optional key: hand-written recordings (converted exports) omit it.
    c.Read("notes", &cam.notes, "a string");
    info.cameras.push_back(cam);
  }
  const std::string problem = info.Check();
  if (!problem.empty()) base::ThrowCheckError(path, "", problem);
  return info;
}

void SaveRecordingInfo(const RecordingInfo& info, const std::string& path) {
  const std::string problem = info.Check();
  if (!problem.empty()) throw std::invalid_argument(fmt::format("{}: {}", path, problem));
  YAML::Emitter out;
  out << YAML::BeginMap;
  out << YAML::Key << "format_version" << YAML::Value << kRecordingFormatVersion;
  out << YAML::Key << "frame_rate_hz" << YAML::Value << FormatDouble(info.frame_rate_hz);
  out << YAML::Key << "trigger_mode" << YAML::Value << info.trigger_mode;
  out << YAML::Key << "start_time_ns" << YAML::Value << info.start_time_ns;
  out << YAML::Key << "quantity" << YAML::Value << info.quantity;
  out << YAML::Key << "cameras" << YAML::Value << YAML::BeginSeq;
  for (const RecordingCamera& c : info.cameras) {
    out << YAML::BeginMap;
    out << YAML::Key << "name" << YAML::Value << c.name;
    out << YAML::Key << "width" << YAML::Value << c.width;
    out << YAML::Key << "height" << YAML::Value << c.height;
    out << YAML::Key << "pixel_format" << YAML::Value << c.pixel_format;
    out << YAML::Key << "bit_depth" << YAML::Value << c.bit_depth;
    out << YAML::Key << "notes" << YAML::Value << YAML::DoubleQuoted << c.notes;
    out << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
  if (!out.good())
    throw std::runtime_error(fmt::format("{}: YAML emit failed ({})", path, out.GetLastError()));
  WriteFileAtomic(path, std::string(out.c_str()) + "\n");
}

// ---- RecordingWriter --------------------------------------------------------------------------

std::string FormatIndex(const std::vector<FrameRecord>& frames, bool container) {
  std::string out = std::string(container ? kContainerIndexHeader : kIndexHeader) + "\n";
  for (const FrameRecord& f : frames) {
    out += fmt::format("{},{},{},{}", f.frame_index, f.timestamp_ns, f.flags, f.file);
    out += container ? fmt::format(",{}\n", f.offset) : std::string("\n");
  }
  return out;
}

std::optional<FrameStorage> ParseFrameStorage(const std::string& name) {
  if (name == "raw") return FrameStorage::kRawContainer;
  if (name == "tiff") return FrameStorage::kImageFiles;
  return std::nullopt;
}

// The index lines of `frames` alone (FormatIndex without its header).
std::string IndexLines(const std::vector<FrameRecord>& frames, bool container) {
  const std::string all = FormatIndex(frames, container);
  return all.substr(all.find('\n') + 1);
}

struct RecordingWriter::CameraState {
  std::string dir;
  std::string index_path;
  int index_fd = -1;
  off_t index_size = 0;          // bytes of complete lines in index.csv
  int64_t last_frame_index = -1;
  bool broken = false;           // a failed append could not be undone
  // Raw container.
  std::string data_path;
  int data_fd = -1;
  bool direct = false;           // data_fd has O_DIRECT
  off_t data_size = 0;           // bytes of committed (indexed) frames in frames.raw
  off_t written_size = 0;        // bytes written, committed or not
  std::vector<FrameRecord> uncommitted;  // written, not yet flushed and indexed
  std::chrono::steady_clock::time_point last_commit = std::chrono::steady_clock::now();
  int64_t last_committed_index = -1;
  int64_t frames_committed = 0;
  size_t frame_bytes = 0;
  size_t stride = 0;
  ~CameraState() {
    if (index_fd >= 0) ::close(index_fd);
    if (data_fd >= 0) ::close(data_fd);
  }
};

namespace {

size_t BytesPerPixel(const std::string& pixel_format) {
  return CV_ELEM_SIZE(PixelFormatCvType(pixel_format));
}

// Frees what std::aligned_alloc returned.
struct FreeDeleter {
  void operator()(uint8_t* p) const { std::free(p); }
};

}  // namespace

RecordingWriter::RecordingWriter(const std::string& dir, const RecordingInfo& info,
                                 FrameStorage storage)
    : dir_(dir), info_(info), storage_(storage) {
  const std::string yaml_path = JoinPath(dir, kInfoFile);
  const std::string problem = info.Check();
  if (!problem.empty()) throw std::invalid_argument(fmt::format("{}: {}", yaml_path, problem));
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw std::runtime_error(fmt::format("{}: cannot create folder ({})", dir, ec.message()));
  if (fs::exists(yaml_path, ec))
    throw std::runtime_error(
        fmt::format("{}: already exists (refusing to overwrite a recording)", yaml_path));

  for (const RecordingCamera& c : info_.cameras) {
    auto st = std::make_unique<CameraState>();
    st->dir = JoinPath(dir, c.name);
    st->index_path = JoinPath(st->dir, kIndexFile);
    fs::create_directories(st->dir, ec);
    if (ec)
      throw std::runtime_error(
          fmt::format("{}: cannot create folder ({})", st->dir, ec.message()));
    st->index_fd = ::open(st->index_path.c_str(),
                          O_WRONLY | O_CREAT | O_EXCL | O_APPEND | O_CLOEXEC, 0644);
    if (st->index_fd < 0) {
      const int err = errno;
      if (err == EEXIST)
        throw std::runtime_error(fmt::format(
            "{}: already exists (refusing to overwrite a recording)", st->index_path));
      throw std::runtime_error(
          fmt::format("{}: cannot create ({})", st->index_path, ErrnoText(err)));
    }
    const bool container = storage_ == FrameStorage::kRawContainer;
    if (container) {
      st->data_path = JoinPath(st->dir, kRawContainerFile);
      st->frame_bytes = size_t(c.width) * size_t(c.height) * BytesPerPixel(c.pixel_format);
      st->stride = (st->frame_bytes + kRawAlignment - 1) / kRawAlignment * kRawAlignment;
      const int flags = O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC;
      // O_DIRECT: the blocks go from the recorder's ring to the disk without a page-cache copy,
      // and the kernel never stalls the writer to flush a cache full of frames. A file system
      // without it (older tmpfs) answers EINVAL: write buffered there.
      st->data_fd = ::open(st->data_path.c_str(), flags | O_DIRECT, 0644);
      st->direct = st->data_fd >= 0;
      if (st->data_fd < 0 && errno == EINVAL) st->data_fd = ::open(st->data_path.c_str(), flags, 0644);
      if (st->data_fd < 0) {
        const int err = errno;
        throw std::runtime_error(fmt::format(
            "{}: cannot create ({})", st->data_path,
            err == EEXIST ? "already exists: refusing to overwrite a recording" : ErrnoText(err)));
      }
    }
    const std::string header = FormatIndex({}, container);
    int err = WriteAll(st->index_fd, header.data(), header.size());
    if (err == 0 && ::fsync(st->index_fd) != 0) err = errno;
    if (err == 0) err = FsyncDir(st->dir);
    if (err != 0)
      throw std::runtime_error(
          fmt::format("{}: write failed ({})", st->index_path, ErrnoText(err)));
    st->index_size = off_t(header.size());
    cameras_.push_back(std::move(st));
  }
  // recording.yaml last: a folder with one is complete enough to read.
  SaveRecordingInfo(info_, yaml_path);
}

RecordingWriter::~RecordingWriter() {
  for (auto& st : cameras_) {
    if (st->data_fd < 0) continue;
    try {
      CommitRaw(*st);
    } catch (const std::exception& e) {
      spdlog::error("{}", e.what());  // a destructor cannot throw; the frames are not indexed
    }
  }
}

int64_t RecordingWriter::last_frame_index(int camera) const {
  return cameras_.at(size_t(camera))->last_frame_index;
}

size_t RecordingWriter::raw_stride(int camera) const {
  const CameraState& st = *cameras_.at(size_t(camera));
  if (st.stride == 0)
    throw std::logic_error("RecordingWriter::raw_stride: the writer stores image files");
  return st.stride;
}

// Checks a frame against the camera and its predecessor and encodes it; the file name and bytes.
struct RecordingWriter::Encoded {
  std::string file;
  std::string path;
  std::vector<uchar> bytes;
};

void RecordingWriter::CheckFrame(int camera, const FrameRecord& record, const cv::Mat& image,
                                 int64_t previous_index) const {
  if (camera < 0 || camera >= int(cameras_.size()))
    throw std::invalid_argument(fmt::format("RecordingWriter::WriteFrame: camera {} out of range "
                                            "({} cameras in {})",
                                            camera, cameras_.size(), dir_));
  const RecordingCamera& cam = info_.cameras[camera];
  const CameraState& st = *cameras_[camera];
  const std::string who = fmt::format("{}: camera '{}' frame {}", st.dir, cam.name,
                                      record.frame_index);
  if (st.broken)
    throw std::runtime_error(fmt::format(
        "{}: a failed append could not be undone; no more frames for this camera",
        st.index_path));
  const int type = PixelFormatCvType(cam.pixel_format);
  if (image.empty() || image.type() != type || image.cols != cam.width ||
      image.rows != cam.height)
    throw std::invalid_argument(fmt::format("{}: image {}x{} {} (expected {}x{} {} for {})", who,
                                            image.cols, image.rows, CvTypeName(image.type()),
                                            cam.width, cam.height, CvTypeName(type),
                                            cam.pixel_format));
  if (record.frame_index < 0 || record.frame_index <= previous_index)
    throw std::invalid_argument(fmt::format(
        "{}: frame_index must be >= 0 and greater than the previous one ({})", who,
        previous_index));
  if (storage_ == FrameStorage::kRawContainer && !record.file.empty())
    throw std::invalid_argument(fmt::format(
        "{}: file '{}' given, but this writer stores frames in {} (leave file empty)", who,
        record.file, kRawContainerFile));
  if (type == CV_32FC1) {
    for (int y = 0; y < image.rows; ++y) {
      const float* row = image.ptr<float>(y);
      for (int x = 0; x < image.cols; ++x)
        if (!std::isfinite(row[x]))
          throw std::invalid_argument(
              fmt::format("{}: pixel ({}, {}) is {}", who, x, y, std::isnan(row[x]) ? "NaN" : "Inf"));
    }
  }
}

RecordingWriter::Encoded RecordingWriter::Encode(int camera, const FrameRecord& record,
                                                 const cv::Mat& image,
                                                 int64_t previous_index) const {
  CheckFrame(camera, record, image, previous_index);
  const CameraState& st = *cameras_[camera];
  const int type = PixelFormatCvType(info_.cameras[camera].pixel_format);
  Encoded e;
  e.file = record.file.empty() ? FrameFileName(record.frame_index) : record.file;
  const std::string ext = Extension(e.file);
  if (!IsValidFrameFile(e.file) || !IsOneOf(ext, {".tiff", ".tif", ".png"}) ||
      (ext == ".png" && type == CV_32FC1))
    throw std::invalid_argument(fmt::format(
        "{}: camera '{}' frame {}: file '{}' (expected a plain file name ending in .tiff or "
        ".tif, or .png for integer formats)",
        st.dir, info_.cameras[camera].name, record.frame_index, e.file));
  e.path = JoinPath(st.dir, e.file);
  // Encode in memory so that our own write()/fsync() report the errno (imwrite only says false).
  try {
    if (!cv::imencode(ext, image, e.bytes))
      throw std::runtime_error(fmt::format("{}: write failed (image encoding failed)", e.path));
  } catch (const cv::Exception& ex) {
    throw std::runtime_error(fmt::format("{}: write failed ({})", e.path, ex.err));
  }
  return e;
}

// Appends index lines in one write and fsyncs the index; on failure undoes the partial append
// (or marks the camera broken) and throws naming the index.
void RecordingWriter::AppendIndex(CameraState& st, const std::string& lines) {
  int err = WriteAll(st.index_fd, lines.data(), lines.size());
  if (err == 0 && ::fsync(st.index_fd) != 0) err = errno;
  if (err != 0) {
    // Undo a partial line so later appends do not follow garbage; if that fails too, stop.
    if (::ftruncate(st.index_fd, st.index_size) != 0 || ::fsync(st.index_fd) != 0)
      st.broken = true;
    throw std::runtime_error(fmt::format("{}: write failed ({})", st.index_path, ErrnoText(err)));
  }
  st.index_size += off_t(lines.size());
}

void RecordingWriter::WriteFrame(int camera, const FrameRecord& record, const cv::Mat& image) {
  if (storage_ == FrameStorage::kRawContainer) {
    WriteFrames(camera, {record}, {image});
    return;
  }
  const Encoded e = Encode(camera, record, image,
                           camera >= 0 && camera < int(cameras_.size())
                               ? cameras_[camera]->last_frame_index
                               : -1);
  CameraState& st = *cameras_[camera];
  auto fail = [&](const std::string& p, const std::string& why) {
    return std::runtime_error(fmt::format("{}: write failed ({})", p, why));
  };
  const std::string tmp = JoinPath(st.dir, "." + e.file + ".tmp");
  int err = WriteFileDurable(tmp, e.bytes.data(), e.bytes.size());
  if (err == 0 && ::rename(tmp.c_str(), e.path.c_str()) != 0) err = errno;
  if (err != 0) {
    ::unlink(tmp.c_str());
    throw fail(e.path, ErrnoText(err));
  }
  err = FsyncDir(st.dir);
  if (err != 0) throw fail(e.path, ErrnoText(err));

  // The frame is durable; now its index line (one write so a crash truncates, never interleaves).
  try {
    FrameRecord indexed = record;
    indexed.file = e.file;
    AppendIndex(st, IndexLines({indexed}, false));
    st.frames_committed++;
  } catch (...) {
    ::unlink(e.path.c_str());
    throw;
  }
  st.last_frame_index = record.frame_index;
}

size_t RecordingWriter::WriteFrames(int camera, const std::vector<FrameRecord>& records,
                                    const std::vector<cv::Mat>& images) {
  if (records.size() != images.size())
    throw std::invalid_argument(fmt::format("RecordingWriter::WriteFrames: {} records, {} images",
                                            records.size(), images.size()));
  if (records.empty()) return 0;
  int64_t previous = camera >= 0 && camera < int(cameras_.size())
                         ? cameras_[camera]->last_frame_index
                         : -1;
  if (storage_ == FrameStorage::kRawContainer) {
    // Check each frame and copy it into an aligned block; a frame that fails its check ends the
    // group there (the frames before it are still written), as with image files.
    const size_t stride = raw_stride(camera);
    std::unique_ptr<uint8_t, FreeDeleter> staging(
        static_cast<uint8_t*>(std::aligned_alloc(kRawAlignment, stride * records.size())));
    if (!staging) throw std::bad_alloc();
    std::vector<const uint8_t*> blocks;
    std::exception_ptr failure;
    for (size_t i = 0; i < records.size(); ++i) {
      try {
        CheckFrame(camera, records[i], images[i], previous);
      } catch (...) {
        failure = std::current_exception();
        break;
      }
      uint8_t* block = staging.get() + i * stride;
      const size_t row_bytes = size_t(images[i].cols) * images[i].elemSize();
      for (int y = 0; y < images[i].rows; ++y)
        std::memcpy(block + size_t(y) * row_bytes, images[i].ptr(y), row_bytes);
      std::memset(block + cameras_[camera]->frame_bytes, 0, stride - cameras_[camera]->frame_bytes);
      blocks.push_back(block);
      previous = records[i].frame_index;
    }
    const std::vector<FrameRecord> valid(records.begin(), records.begin() + blocks.size());
    const size_t committed = WriteRawFrames(camera, valid, blocks);
    if (failure) std::rethrow_exception(failure);
    return committed;
  }
  std::vector<Encoded> placed;  // renamed into place, not yet durable or indexed
  std::exception_ptr failure;
  for (size_t i = 0; i < records.size(); ++i) {
    try {
      Encoded e = Encode(camera, records[i], images[i], previous);
      const std::string tmp = JoinPath(cameras_[camera]->dir, "." + e.file + ".tmp");
      int err = WriteFileDurable(tmp, e.bytes.data(), e.bytes.size(), /*sync=*/false);
      if (err == 0 && ::rename(tmp.c_str(), e.path.c_str()) != 0) err = errno;
      if (err != 0) {
        ::unlink(tmp.c_str());
        throw std::runtime_error(fmt::format("{}: write failed ({})", e.path, ErrnoText(err)));
      }
      previous = records[i].frame_index;
      e.bytes.clear();
      placed.push_back(std::move(e));
    } catch (...) {
      failure = std::current_exception();
      break;
    }
  }
  CameraState& st = *cameras_[camera];
  if (!placed.empty()) {
    // One flush of the file system makes every placed image and its name durable (syncfs: one
    // journal commit instead of two fsyncs per frame), and only then are they indexed.
    const int err = SyncFileSystemOf(st.dir);
    if (err != 0) {
      for (const Encoded& e : placed) ::unlink(e.path.c_str());
      throw std::runtime_error(
          fmt::format("{}: write failed ({})", placed.front().path, ErrnoText(err)));
    }
    std::vector<FrameRecord> indexed(records.begin(), records.begin() + placed.size());
    for (size_t i = 0; i < placed.size(); ++i) indexed[i].file = placed[i].file;
    const std::string lines = IndexLines(indexed, false);
    try {
      AppendIndex(st, lines);
    } catch (...) {
      for (const Encoded& e : placed) ::unlink(e.path.c_str());
      throw;
    }
    st.frames_committed += int64_t(placed.size());
    st.last_frame_index = records[placed.size() - 1].frame_index;
  }
  if (failure) std::rethrow_exception(failure);
  return placed.size();
}

size_t RecordingWriter::WriteRawFrames(int camera, const std::vector<FrameRecord>& records,
                                       const std::vector<const uint8_t*>& blocks) {
  if (storage_ != FrameStorage::kRawContainer)
    throw std::logic_error("RecordingWriter::WriteRawFrames: the writer stores image files");
  if (records.size() != blocks.size())
    throw std::invalid_argument(fmt::format(
        "RecordingWriter::WriteRawFrames: {} records, {} blocks", records.size(), blocks.size()));
  if (camera < 0 || camera >= int(cameras_.size()))
    throw std::invalid_argument(fmt::format("RecordingWriter::WriteRawFrames: camera {} out of "
                                            "range ({} cameras in {})",
                                            camera, cameras_.size(), dir_));
  if (records.empty()) return 0;
  CameraState& st = *cameras_[camera];
  const RecordingCamera& cam = info_.cameras[camera];
  const int type = PixelFormatCvType(cam.pixel_format);
  int64_t previous = st.last_frame_index;
  for (size_t i = 0; i < records.size(); ++i) {
    if (reinterpret_cast<uintptr_t>(blocks[i]) % kRawAlignment != 0)
      throw std::invalid_argument(fmt::format(
          "RecordingWriter::WriteRawFrames: block {} not aligned to {} bytes", i, kRawAlignment));
    // The pixel checks of WriteFrame, on the block seen as an image (no copy).
    CheckFrame(camera, records[i],
               cv::Mat(cam.height, cam.width, type, const_cast<uint8_t*>(blocks[i])), previous);
    previous = records[i].frame_index;
  }

  // One pwritev of the aligned blocks at the end of the container; a short write continues
  // where it stopped (buffered if that is not on an aligned boundary).
  const size_t total = st.stride * records.size();
  size_t done = 0;
  int err = 0;
  while (done < total) {
    std::vector<iovec> iov;
    for (size_t i = done / st.stride; i < records.size() && iov.size() < IOV_MAX; ++i) {
      const size_t skip = i == done / st.stride ? done % st.stride : 0;
      iov.push_back({const_cast<uint8_t*>(blocks[i]) + skip, st.stride - skip});
    }
    const ssize_t w =
        ::pwritev(st.data_fd, iov.data(), int(iov.size()), st.written_size + off_t(done));
    if (w < 0 && errno == EINTR) continue;
    if (w < 0 && errno == EINVAL && st.direct) {
      // The file system takes O_DIRECT at open but not for this write: go buffered.
      if (::fcntl(st.data_fd, F_SETFL, ::fcntl(st.data_fd, F_GETFL) & ~O_DIRECT) != 0) {
        err = errno;
        break;
      }
      st.direct = false;
      continue;
    }
    if (w <= 0) {
      err = w < 0 ? errno : ENOSPC;
      break;
    }
    done += size_t(w);
    if (st.direct && done % kRawAlignment != 0) {
      ::fcntl(st.data_fd, F_SETFL, ::fcntl(st.data_fd, F_GETFL) & ~O_DIRECT);
      st.direct = false;
    }
  }
  const size_t complete = done / st.stride;
  for (size_t i = 0; i < complete; ++i) {
    FrameRecord r = records[i];
    r.file = kRawContainerFile;
    r.offset = int64_t(st.written_size) + int64_t(i * st.stride);
    st.uncommitted.push_back(r);
  }
  st.written_size += off_t(complete * st.stride);
  if (complete > 0) st.last_frame_index = records[complete - 1].frame_index;
  if (err != 0) {
    // A write cut short (a full disk): the bytes past the last complete frame are removed so
    // the container ends on a frame boundary (failing that they stay, unindexed, never read);
    // every whole frame is committed; then the write's error.
    if (done % st.stride != 0 && ::ftruncate(st.data_fd, st.written_size) != 0)
      spdlog::warn("{}: could not trim to {} bytes ({})", st.data_path, st.written_size,
                   ErrnoText(errno));
    CommitRaw(st);
    throw std::runtime_error(fmt::format("{}: write failed ({})", st.data_path, ErrnoText(err)));
  }
  if (st.uncommitted.size() >= kCommitFrames ||
      std::chrono::steady_clock::now() - st.last_commit >= kCommitInterval)
    CommitRaw(st);
  return complete;
}

void RecordingWriter::CommitRaw(CameraState& st) {
  st.last_commit = std::chrono::steady_clock::now();
  if (st.uncommitted.empty()) return;
  // On failure the uncommitted frames are given up: the container is cut back to the
  // committed frames, the camera's last frame index is the last committed one.
  auto give_up = [&]() {
    if (::ftruncate(st.data_fd, st.data_size) != 0)
      spdlog::warn("{}: could not trim to {} bytes ({})", st.data_path, st.data_size,
                   ErrnoText(errno));
    st.written_size = st.data_size;
    st.last_frame_index = st.last_committed_index;
    st.uncommitted.clear();
  };
  // fdatasync: the frames' bytes and the file's new size are durable before the index names
  // them (O_DIRECT alone leaves both in the disk's cache and the journal).
  if (::fdatasync(st.data_fd) != 0) {
    const int err = errno;
    give_up();
    throw std::runtime_error(fmt::format("{}: write failed ({})", st.data_path, ErrnoText(err)));
  }
  try {
    AppendIndex(st, IndexLines(st.uncommitted, true));
  } catch (...) {
    give_up();
    throw;
  }
  st.data_size = st.written_size;
  st.last_committed_index = st.uncommitted.back().frame_index;
  st.frames_committed += int64_t(st.uncommitted.size());
  st.uncommitted.clear();
}

void RecordingWriter::Commit(int camera) {
  CameraState& st = *cameras_.at(size_t(camera));
  if (st.data_fd >= 0) CommitRaw(st);
}

int64_t RecordingWriter::frames_committed(int camera) const {
  return cameras_.at(size_t(camera))->frames_committed;
}

// ---- RecordingReader --------------------------------------------------------------------------

namespace {

template <typename T>
bool ParseInt(const std::string& s, T* value) {
  if (s.empty()) return false;
  const char* end = s.data() + s.size();
  const auto res = std::from_chars(s.data(), end, *value);
  return res.ec == std::errc() && res.ptr == end;
}

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  size_t start = 0;
  while (true) {
    const size_t pos = s.find(sep, start);
    out.push_back(s.substr(start, pos == std::string::npos ? std::string::npos : pos - start));
    if (pos == std::string::npos) break;
    start = pos + 1;
  }
  return out;
}

// Parses one index line (with the offset field in a container's index); empty string if fine,
// else what is wrong.
std::string ParseIndexLine(const std::string& line, bool container, FrameRecord* r) {
  const std::vector<std::string> f = Split(line, ',');
  const size_t fields = container ? 5 : 4;
  if (f.size() != fields)
    return fmt::format("{} fields (expected {}: {})", f.size(), fields,
                       container ? kContainerIndexHeader : kIndexHeader);
  if (!ParseInt(f[0], &r->frame_index) || r->frame_index < 0)
    return fmt::format("frame_index '{}' (expected an integer >= 0)", f[0]);
  if (!ParseInt(f[1], &r->timestamp_ns))
    return fmt::format("timestamp_ns '{}' (expected an integer)", f[1]);
  if (!ParseInt(f[2], &r->flags)) return fmt::format("flags '{}' (expected an integer)", f[2]);
  if (!IsValidFrameFile(f[3]))
    return fmt::format("file '{}' (expected a plain file name in the camera folder)", f[3]);
  r->file = f[3];
  r->offset = -1;
  if (container && (!ParseInt(f[4], &r->offset) || r->offset < 0 ||
                    r->offset % int64_t(kRawAlignment) != 0))
    return fmt::format("offset '{}' (expected a byte offset >= 0, a multiple of {})", f[4],
                       kRawAlignment);
  return {};
}

// Reads index.csv; *container tells which header it has.
std::vector<FrameRecord> ReadIndex(const std::string& path, bool* container) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw std::runtime_error(fmt::format("{}: missing", path));
  const std::string text = detail::ReadFileText(path);

  std::vector<std::string> lines = Split(text, '\n');
  // The segment after the last '\n' is a line the writer did not finish (empty if none).
  const std::string tail = lines.back();
  lines.pop_back();
  for (std::string& l : lines)
    if (!l.empty() && l.back() == '\r') l.pop_back();  // tolerate CRLF from hand edits
  *container = !lines.empty() && lines[0] == kContainerIndexHeader;
  if (lines.empty() || (lines[0] != kIndexHeader && !*container))
    throw std::runtime_error(fmt::format("{}: line 1: '{}' (expected the header '{}' or '{}')",
                                         path, lines.empty() ? tail : lines[0], kIndexHeader,
                                         kContainerIndexHeader));

  std::vector<FrameRecord> frames;
  for (size_t i = 1; i < lines.size(); ++i) {
    FrameRecord r;
    const std::string problem = ParseIndexLine(lines[i], *container, &r);
    if (!problem.empty()) {
      // Only the last line can be what a crash left behind (a filesystem may leave a zero-filled
      // tail); anywhere else the file is damaged.
      if (i + 1 == lines.size() && tail.empty()) {
        spdlog::warn("{}: ignoring damaged last line {}: {}", path, i + 1, problem);
        break;
      }
      throw std::runtime_error(fmt::format("{}: line {}: {}", path, i + 1, problem));
    }
    if (!frames.empty() && r.frame_index <= frames.back().frame_index)
      throw std::runtime_error(fmt::format(
          "{}: line {}: frame_index {} after {} (expected strictly increasing indices)", path,
          i + 1, r.frame_index, frames.back().frame_index));
    frames.push_back(r);
  }
  if (!tail.empty())
    spdlog::warn("{}: ignoring truncated last line {} (no newline): '{}'", path,
                 lines.size() + 1, tail.substr(0, 80));
  return frames;
}

// One frame of a raw container: width*height pixels of `type` at `offset`.
cv::Mat ReadRawFrame(const std::string& path, int64_t offset, const RecordingCamera& cam,
                     int type) {
  cv::Mat image(cam.height, cam.width, type);
  const size_t bytes = image.total() * image.elemSize();
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(fmt::format("{}: cannot be read ({})", path, ErrnoText(errno)));
  size_t done = 0;
  int err = 0;
  while (done < bytes) {
    const ssize_t r = ::pread(fd, image.data + done, bytes - done, off_t(offset) + off_t(done));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) {
      err = r < 0 ? errno : 0;
      break;
    }
    done += size_t(r);
  }
  ::close(fd);
  if (done < bytes)
    throw std::runtime_error(
        err != 0 ? fmt::format("{}: cannot be read at byte {} ({})", path, offset, ErrnoText(err))
                 : fmt::format("{}: truncated: the frame at byte {} needs {} bytes, {} there "
                               "(cut off by a crash or a copy?)",
                               path, offset, bytes, done));
  return image;
}

}  // namespace

RecordingReader::RecordingReader(const std::string& dir) : dir_(dir) {
  info_ = LoadRecordingInfo(JoinPath(dir, kInfoFile));
  for (const RecordingCamera& c : info_.cameras) {
    bool container = false;
    frames_.push_back(ReadIndex(JoinPath(JoinPath(dir, c.name), kIndexFile), &container));
    container_.push_back(container);
  }
}

int RecordingReader::CameraIndex(const std::string& name) const {
  for (int i = 0; i < num_cameras(); ++i)
    if (info_.cameras[i].name == name) return i;
  return -1;
}

std::vector<int64_t> RecordingReader::CompleteFrameIndices() const {
  if (frames_.empty()) return {};
  // A frame whose time did not confirm its group (kFrameOffSchedule) makes no complete group.
  std::vector<int64_t> common;
  for (const FrameRecord& r : frames_[0])
    if (!(r.flags & kFrameOffSchedule)) common.push_back(r.frame_index);
  for (size_t c = 1; c < frames_.size(); ++c) {
    std::vector<int64_t> mine, both;
    for (const FrameRecord& r : frames_[c])
      if (!(r.flags & kFrameOffSchedule)) mine.push_back(r.frame_index);
    std::set_intersection(common.begin(), common.end(), mine.begin(), mine.end(),
                          std::back_inserter(both));
    common.swap(both);
  }
  return common;
}

std::string RecordingReader::FramePath(int camera, const FrameRecord& record) const {
  return JoinPath(JoinPath(dir_, info_.cameras.at(camera).name), record.file);
}

cv::Mat RecordingReader::ReadFrame(int camera, int64_t frame_index) const {
  if (camera < 0 || camera >= num_cameras())
    throw std::out_of_range(fmt::format("{}: camera {} out of range ({} cameras)", dir_, camera,
                                        num_cameras()));
  const RecordingCamera& cam = info_.cameras[camera];
  const std::vector<FrameRecord>& frames = frames_[camera];
  const auto it = std::lower_bound(
      frames.begin(), frames.end(), frame_index,
      [](const FrameRecord& r, int64_t i) { return r.frame_index < i; });
  if (it == frames.end() || it->frame_index != frame_index)
    throw std::out_of_range(fmt::format("{}: no frame {}",
                                        JoinPath(JoinPath(dir_, cam.name), kIndexFile),
                                        frame_index));
  const std::string path = FramePath(camera, *it);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec))
    throw std::runtime_error(fmt::format("{}: missing (listed in {})", path, kIndexFile));
  const int type = PixelFormatCvType(cam.pixel_format);
  cv::Mat image;
  if (it->offset >= 0) {
    image = ReadRawFrame(path, it->offset, cam, type);
  } else {
    try {
      image = cv::imread(path, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception& e) {
      throw std::runtime_error(fmt::format("{}: unreadable or corrupt image ({})", path, e.err));
    }
    if (image.empty())
      throw std::runtime_error(fmt::format("{}: unreadable or corrupt image", path));
  }
  if (image.type() != type)
    throw std::runtime_error(fmt::format("{}: image type {} (expected {} for {})", path,
                                         CvTypeName(image.type()), CvTypeName(type),
                                         cam.pixel_format));
  if (image.cols != cam.width || image.rows != cam.height)
    throw std::runtime_error(fmt::format("{}: image {}x{} (expected {}x{} from {})", path,
                                         image.cols, image.rows, cam.width, cam.height,
                                         kInfoFile));
  if (type == CV_32FC1) {
    for (int y = 0; y < image.rows; ++y) {
      const float* row = image.ptr<float>(y);
      for (int x = 0; x < image.cols; ++x) {
        if (std::isfinite(row[x])) continue;
        const char* what = std::isnan(row[x]) ? "NaN" : (row[x] > 0 ? "+Inf" : "-Inf");
        throw std::runtime_error(fmt::format("{}: pixel ({}, {}) is {}", path, x, y, what));
      }
    }
  }
  return image;
}

}  // namespace tomofluid::capture
