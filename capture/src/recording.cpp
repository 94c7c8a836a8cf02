#include "tomofluid/capture/recording.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include <opencv2/imgcodecs.hpp>

#include "file_text.hpp"

namespace tomofluid::capture {
namespace {

namespace fs = std::filesystem;

constexpr const char* kIndexHeader = "frame_index,timestamp_ns,flags,file";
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

// Writes all n bytes (retrying short writes and EINTR). Returns 0 or an errno value.
int WriteAll(int fd, const void* data, size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    if (w == 0) return EIO;
    p += w;
    n -= size_t(w);
  }
  return 0;
}

// Creates/truncates path, writes the bytes and (sync) fsyncs. Returns 0 or an errno value.
int WriteFileDurable(const std::string& path, const void* data, size_t n, bool sync = true) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return errno;
  int err = WriteAll(fd, data, n);
  if (sync && err == 0 && ::fsync(fd) != 0) err = errno;
  if (::close(fd) != 0 && err == 0) err = errno;
  return err;
}

// fsync of a directory makes a rename or file creation in it durable. Returns 0 or errno.
int FsyncDir(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return errno;
  int err = 0;
  if (::fsync(fd) != 0) err = errno;
  ::close(fd);
  return err;
}

// Flushes the whole file system that holds `dir` (data and metadata, waiting for it). Returns 0
// or an errno value (Linux >= 5.8 reports write-back errors such as ENOSPC or EIO here).
int SyncFileSystemOf(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return errno;
  int err = 0;
  if (::syncfs(fd) != 0) err = errno;
  ::close(fd);
  return err;
}

// Writes path atomically: a temporary file in the same folder, fsync, rename, fsync folder.
void WriteFileAtomic(const std::string& path, const std::string& content) {
  const fs::path p(path);
  const std::string tmp = (p.parent_path() / ("." + p.filename().string() + ".tmp")).string();
  int err = WriteFileDurable(tmp, content.data(), content.size());
  if (err == 0 && ::rename(tmp.c_str(), path.c_str()) != 0) err = errno;
  if (err != 0) {
    ::unlink(tmp.c_str());
    throw std::runtime_error(fmt::format("{}: write failed ({})", path, ErrnoText(err)));
  }
  const std::string parent = p.parent_path().empty() ? "." : p.parent_path().string();
  err = FsyncDir(parent);
  if (err != 0)
    throw std::runtime_error(fmt::format("{}: write failed ({})", path, ErrnoText(err)));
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

// ---- YAML reading with key checks -------------------------------------------------------------

class YamlReader {
 public:
  explicit YamlReader(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void Fail(const std::string& key, const std::string& what) const {
    throw std::runtime_error(key.empty() ? fmt::format("{}: {}", file_, what)
                                         : fmt::format("{}: {}: {}", file_, key, what));
  }

  // Rejects keys of map `node` (at key path `prefix`) that are not in `allowed`.
  void CheckKeys(const YAML::Node& node, const std::string& prefix,
                 const std::vector<std::string>& allowed) const {
    for (const auto& kv : node) {
      const std::string key = kv.first.as<std::string>("");
      if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
        std::string list;
        for (size_t i = 0; i < allowed.size(); ++i) list += (i ? ", " : "") + allowed[i];
        Fail(prefix + key, fmt::format("unknown key (expected one of {})", list));
      }
    }
  }

  YAML::Node Required(const YAML::Node& map, const std::string& prefix, const std::string& key,
                      const std::string& expected) const {
    const YAML::Node n = map[key];
    if (!n.IsDefined()) Fail(prefix + key, fmt::format("missing (expected {})", expected));
    return n;
  }

  template <typename T>
  T Scalar(const YAML::Node& n, const std::string& key, const std::string& expected) const {
    if (!n.IsScalar()) Fail(key, fmt::format("not a scalar (expected {})", expected));
    try {
      return n.as<T>();
    } catch (const YAML::Exception&) {
      Fail(key, fmt::format("'{}' (expected {})", n.Scalar(), expected));
    }
  }

 private:
  std::string file_;
};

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
  const YamlReader r(path);
  std::error_code ec;
  if (!fs::exists(path, ec)) r.Fail("", "missing (not a recording folder?)");
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::ParserException& e) {
    r.Fail("", fmt::format("malformed YAML at line {}, column {}: {}", e.mark.line + 1,
                           e.mark.column + 1, e.msg));
  } catch (const YAML::Exception& e) {
    r.Fail("", fmt::format("cannot be read ({})", e.msg));
  }
  if (!root.IsMap())
    r.Fail("", "not a YAML map (expected format_version, frame_rate_hz, trigger_mode, "
               "start_time_ns, quantity, cameras)");
  r.CheckKeys(root, "",
              {"format_version", "frame_rate_hz", "trigger_mode", "start_time_ns", "quantity",
               "cameras"});

  const int version = r.Scalar<int>(r.Required(root, "", "format_version", "1"),
                                    "format_version", "an integer");
  if (version != kRecordingFormatVersion)
    r.Fail("format_version", fmt::format("{} (expected {})", version, kRecordingFormatVersion));

  RecordingInfo info;
  info.frame_rate_hz = r.Scalar<double>(r.Required(root, "", "frame_rate_hz", "a rate in Hz"),
                                        "frame_rate_hz", "a number in Hz");
  info.trigger_mode = r.Scalar<std::string>(
      r.Required(root, "", "trigger_mode", "free_run, software, hardware or synthetic"),
      "trigger_mode", "a string");
  info.start_time_ns = r.Scalar<int64_t>(
      r.Required(root, "", "start_time_ns", "an integer in ns"), "start_time_ns",
      "an integer in ns");
  info.quantity = r.Scalar<std::string>(
      r.Required(root, "", "quantity", "intensity or optical_depth"), "quantity", "a string");

  const YAML::Node cams = r.Required(root, "", "cameras", "a list of cameras");
  if (!cams.IsSequence()) r.Fail("cameras", "not a list (expected a list of cameras)");
  for (size_t i = 0; i < cams.size(); ++i) {
    const YAML::Node c = cams[i];
    const std::string k = fmt::format("cameras[{}].", i);
    if (!c.IsMap()) r.Fail(fmt::format("cameras[{}]", i), "not a map (expected a camera)");
    r.CheckKeys(c, k, {"name", "width", "height", "pixel_format", "bit_depth", "notes"});
    RecordingCamera cam;
    cam.name = r.Scalar<std::string>(r.Required(c, k, "name", "a folder name"), k + "name",
                                     "a string");
    cam.width = r.Scalar<int>(r.Required(c, k, "width", "pixels"), k + "width", "an integer");
    cam.height =
        r.Scalar<int>(r.Required(c, k, "height", "pixels"), k + "height", "an integer");
    cam.pixel_format = r.Scalar<std::string>(
        r.Required(c, k, "pixel_format", "Mono8, Mono16 or Mono32f"), k + "pixel_format",
        "a string");
    cam.bit_depth = r.Scalar<int>(r.Required(c, k, "bit_depth", "significant bits"),
                                  k + "bit_depth", "an integer");
    // notes is the one optional key: hand-written recordings (converted exports) omit it.
    const YAML::Node notes = c["notes"];
    if (notes.IsDefined() && !notes.IsNull())
      cam.notes = r.Scalar<std::string>(notes, k + "notes", "a string");
    info.cameras.push_back(cam);
  }
  const std::string problem = info.Check();
  if (!problem.empty()) r.Fail("", problem);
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

struct RecordingWriter::CameraState {
  std::string dir;
  std::string index_path;
  int index_fd = -1;
  off_t index_size = 0;          // bytes of complete lines in index.csv
  int64_t last_frame_index = -1;
  bool broken = false;           // a failed append could not be undone
  ~CameraState() {
    if (index_fd >= 0) ::close(index_fd);
  }
};

RecordingWriter::RecordingWriter(const std::string& dir, const RecordingInfo& info)
    : dir_(dir), info_(info) {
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
    const std::string header = std::string(kIndexHeader) + "\n";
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

RecordingWriter::~RecordingWriter() = default;

int64_t RecordingWriter::last_frame_index(int camera) const {
  return cameras_.at(size_t(camera))->last_frame_index;
}

// Checks a frame against the camera and its predecessor and encodes it; the file name and bytes.
struct RecordingWriter::Encoded {
  std::string file;
  std::string path;
  std::vector<uchar> bytes;
};

RecordingWriter::Encoded RecordingWriter::Encode(int camera, const FrameRecord& record,
                                                 const cv::Mat& image,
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
  Encoded e;
  e.file = record.file.empty() ? FrameFileName(record.frame_index) : record.file;
  const std::string ext = Extension(e.file);
  if (!IsValidFrameFile(e.file) || !IsOneOf(ext, {".tiff", ".tif", ".png"}) ||
      (ext == ".png" && type == CV_32FC1))
    throw std::invalid_argument(fmt::format(
        "{}: file '{}' (expected a plain file name ending in .tiff or .tif, or .png for "
        "integer formats)",
        who, e.file));
  if (type == CV_32FC1) {
    for (int y = 0; y < image.rows; ++y) {
      const float* row = image.ptr<float>(y);
      for (int x = 0; x < image.cols; ++x)
        if (!std::isfinite(row[x]))
          throw std::invalid_argument(
              fmt::format("{}: pixel ({}, {}) is {}", who, x, y, std::isnan(row[x]) ? "NaN" : "Inf"));
    }
  }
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
    AppendIndex(st, fmt::format("{},{},{},{}\n", record.frame_index, record.timestamp_ns,
                                record.flags, e.file));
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
    std::string lines;
    for (size_t i = 0; i < placed.size(); ++i)
      lines += fmt::format("{},{},{},{}\n", records[i].frame_index, records[i].timestamp_ns,
                           records[i].flags, placed[i].file);
    try {
      AppendIndex(st, lines);
    } catch (...) {
      for (const Encoded& e : placed) ::unlink(e.path.c_str());
      throw;
    }
    st.last_frame_index = records[placed.size() - 1].frame_index;
  }
  if (failure) std::rethrow_exception(failure);
  return placed.size();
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

// Parses one index line; empty string if fine, else what is wrong.
std::string ParseIndexLine(const std::string& line, FrameRecord* r) {
  const std::vector<std::string> f = Split(line, ',');
  if (f.size() != 4) return fmt::format("{} fields (expected 4: {})", f.size(), kIndexHeader);
  if (!ParseInt(f[0], &r->frame_index) || r->frame_index < 0)
    return fmt::format("frame_index '{}' (expected an integer >= 0)", f[0]);
  if (!ParseInt(f[1], &r->timestamp_ns))
    return fmt::format("timestamp_ns '{}' (expected an integer)", f[1]);
  if (!ParseInt(f[2], &r->flags)) return fmt::format("flags '{}' (expected an integer)", f[2]);
  if (!IsValidFrameFile(f[3]))
    return fmt::format("file '{}' (expected a plain file name in the camera folder)", f[3]);
  r->file = f[3];
  return {};
}

std::vector<FrameRecord> ReadIndex(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw std::runtime_error(fmt::format("{}: missing", path));
  const std::string text = detail::ReadFileText(path);

  std::vector<std::string> lines = Split(text, '\n');
  // The segment after the last '\n' is a line the writer did not finish (empty if none).
  const std::string tail = lines.back();
  lines.pop_back();
  for (std::string& l : lines)
    if (!l.empty() && l.back() == '\r') l.pop_back();  // tolerate CRLF from hand edits
  if (lines.empty() || lines[0] != kIndexHeader)
    throw std::runtime_error(fmt::format("{}: line 1: '{}' (expected the header '{}')", path,
                                         lines.empty() ? tail : lines[0], kIndexHeader));

  std::vector<FrameRecord> frames;
  for (size_t i = 1; i < lines.size(); ++i) {
    FrameRecord r;
    const std::string problem = ParseIndexLine(lines[i], &r);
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

}  // namespace

RecordingReader::RecordingReader(const std::string& dir) : dir_(dir) {
  info_ = LoadRecordingInfo(JoinPath(dir, kInfoFile));
  for (const RecordingCamera& c : info_.cameras)
    frames_.push_back(ReadIndex(JoinPath(JoinPath(dir, c.name), kIndexFile)));
}

int RecordingReader::CameraIndex(const std::string& name) const {
  for (int i = 0; i < num_cameras(); ++i)
    if (info_.cameras[i].name == name) return i;
  return -1;
}

std::vector<int64_t> RecordingReader::CompleteFrameIndices() const {
  if (frames_.empty()) return {};
  std::vector<int64_t> common;
  for (const FrameRecord& r : frames_[0]) common.push_back(r.frame_index);
  for (size_t c = 1; c < frames_.size(); ++c) {
    std::vector<int64_t> mine, both;
    for (const FrameRecord& r : frames_[c]) mine.push_back(r.frame_index);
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
  cv::Mat image;
  try {
    image = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(fmt::format("{}: unreadable or corrupt image ({})", path, e.err));
  }
  if (image.empty())
    throw std::runtime_error(fmt::format("{}: unreadable or corrupt image", path));
  const int type = PixelFormatCvType(cam.pixel_format);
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
