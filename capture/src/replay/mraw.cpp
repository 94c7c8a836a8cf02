#include "tomofluid/capture/mraw.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fmt/format.h>

#include "tomofluid/capture/file_text.hpp"

namespace tomofluid::capture {
namespace {

namespace fs = std::filesystem;

std::string Trim(const std::string& s) {
  const char* ws = " \t\r\n";
  const size_t a = s.find_first_not_of(ws);
  if (a == std::string::npos) return {};
  const size_t b = s.find_last_not_of(ws);
  return s.substr(a, b - a + 1);
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// Header values by key; the key spelling in errors is the file's own ("Image Width" for .cih,
// "imageDataInfo/resolution/width" for .cihx).
class KeyValues {
 public:
  KeyValues(std::string file, std::map<std::string, std::string> values)
      : file_(std::move(file)), values_(std::move(values)) {}

  [[noreturn]] void Fail(const std::string& key, const std::string& what) const {
    throw std::runtime_error(fmt::format("{}: {}: {}", file_, key, what));
  }
  bool Has(const std::string& key) const { return values_.count(key) > 0; }
  std::string Text(const std::string& key) const {
    const auto it = values_.find(key);
    if (it == values_.end()) Fail(key, "missing");
    return it->second;
  }
  std::string TextOr(const std::string& key, const std::string& fallback) const {
    return Has(key) ? Text(key) : fallback;
  }
  int64_t Int(const std::string& key) const {
    const std::string s = Text(key);
    int64_t v = 0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (s.empty() || r.ec != std::errc() || r.ptr != s.data() + s.size())
      Fail(key, fmt::format("'{}' (expected an integer)", s));
    return v;
  }
  int64_t IntOr(const std::string& key, int64_t fallback) const {
    return Has(key) ? Int(key) : fallback;
  }
  double Double(const std::string& key) const {
    const std::string s = Text(key);
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || errno != 0 || end != s.c_str() + s.size() || !std::isfinite(v))
      Fail(key, fmt::format("'{}' (expected a number)", s));
    return v;
  }

 private:
  std::string file_;
  std::map<std::string, std::string> values_;
};

// .cih: `Key : Value` lines up to the first empty line (later sections repeat keys of other
// devices and software versions). The first occurrence of a key wins.
std::map<std::string, std::string> ParseCihText(const std::string& text) {
  std::map<std::string, std::string> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (Trim(line).empty()) break;
    if (line[0] == '#') continue;  // "#Camera Information Header"
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = Trim(line.substr(0, colon));
    if (!key.empty()) out.emplace(key, Trim(line.substr(colon + 1)));
  }
  return out;
}

std::string DecodeEntities(const std::string& s) {
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '&') {
      out += s[i];
      continue;
    }
    const size_t semi = s.find(';', i);
    const std::string name = semi == std::string::npos ? "" : s.substr(i + 1, semi - i - 1);
    const char* plain = name == "amp" ? "&" : name == "lt" ? "<" : name == "gt" ? ">"
                      : name == "quot" ? "\"" : name == "apos" ? "'" : nullptr;
    if (!plain) {
      out += s[i];
      continue;
    }
    out += plain;
    i = semi;
  }
  return out;
}

// .cihx: the <cih> element (PFV puts binary bytes before it), as "a/b/c" -> text of leaf
// elements. A small strict reader of the XML subset PFV writes: elements, attributes (ignored),
// text, comments, processing instructions, CDATA. Repeated elements keep their first value.
std::map<std::string, std::string> ParseCihx(const std::string& file, const std::string& data) {
  auto fail = [&](size_t pos, const std::string& what) {
    return std::runtime_error(fmt::format("{}: malformed XML at byte {}: {}", file, pos, what));
  };
  const size_t begin = data.find("<cih>");
  if (begin == std::string::npos)
    throw std::runtime_error(fmt::format("{}: no <cih> element (not a Photron .cihx file?)", file));
  std::map<std::string, std::string> out;
  std::vector<std::string> stack;
  std::string text;
  size_t i = begin;
  while (i < data.size()) {
    if (data[i] != '<') {
      text += data[i++];
      continue;
    }
    if (data.compare(i, 4, "<!--") == 0) {
      const size_t e = data.find("-->", i);
      if (e == std::string::npos) throw fail(i, "unterminated comment");
      i = e + 3;
      continue;
    }
    if (data.compare(i, 9, "<![CDATA[") == 0) {
      const size_t e = data.find("]]>", i);
      if (e == std::string::npos) throw fail(i, "unterminated CDATA");
      text += data.substr(i + 9, e - i - 9);
      i = e + 3;
      continue;
    }
    const size_t close = data.find('>', i);
    if (close == std::string::npos) throw fail(i, "unterminated tag");
    std::string tag = data.substr(i + 1, close - i - 1);
    const size_t at = i;
    i = close + 1;
    if (!tag.empty() && (tag[0] == '?' || tag[0] == '!')) continue;
    if (!tag.empty() && tag[0] == '/') {
      const std::string name = Trim(tag.substr(1));
      if (stack.empty() || stack.back() != name)
        throw fail(at, fmt::format("</{}> does not close <{}>", name,
                                   stack.empty() ? std::string() : stack.back()));
      std::string path;
      for (const std::string& s : stack) path += (path.empty() ? "" : "/") + s;
      // Paths relative to <cih>: drop the leading "cih/".
      if (stack.size() > 1) out.emplace(path.substr(4), DecodeEntities(Trim(text)));
      text.clear();
      stack.pop_back();
      if (stack.empty()) return out;
      continue;
    }
    const bool self_closing = !tag.empty() && tag.back() == '/';
    if (self_closing) tag.pop_back();
    const std::string name = tag.substr(0, tag.find_first_of(" \t\r\n"));
    if (name.empty()) throw fail(at, "empty tag");
    text.clear();
    if (self_closing) {
      std::string path;
      for (const std::string& s : stack) path += (path.empty() ? "" : "/") + s;
      if (!stack.empty()) out.emplace((path + "/" + name).substr(4), "");
      continue;
    }
    stack.push_back(name);
  }
  throw fail(data.size(), fmt::format("<{}> is not closed (file cut short?)",
                                      stack.empty() ? std::string("cih") : stack.back()));
}

MrawHeader HeaderFromCih(const KeyValues& kv) {
  MrawHeader h;
  if (Lower(kv.Text("File Format")) != "mraw")
    kv.Fail("File Format", fmt::format("'{}' (expected MRaw)", kv.Text("File Format")));
  const std::string type = kv.TextOr("Color Type", "Mono");
  if (Lower(type) != "mono")
    kv.Fail("Color Type", fmt::format("'{}' (expected Mono: colour MRAW is not supported)", type));
  h.width = int(kv.Int("Image Width"));
  h.height = int(kv.Int("Image Height"));
  h.frames = kv.Int("Total Frame");
  h.start_frame = kv.IntOr("Start Frame", 0);
  h.color_bit = int(kv.Int("Color Bit"));
  h.effective_bit_depth = int(kv.IntOr("EffectiveBit Depth", h.color_bit));
  const std::string side = kv.TextOr("EffectiveBit Side", "Lower");
  if (Lower(side) != "lower" && Lower(side) != "higher")
    kv.Fail("EffectiveBit Side", fmt::format("'{}' (expected Lower or Higher)", side));
  h.effective_bit_high = Lower(side) == "higher";
  h.record_rate_hz = kv.Double("Record Rate(fps)");
  h.camera_type = kv.TextOr("Camera Type", "");
  return h;
}

MrawHeader HeaderFromCihx(const KeyValues& kv) {
  MrawHeader h;
  const std::string ff = kv.Text("imageFileInfo/fileFormat");
  if (Lower(ff) != "mraw")
    kv.Fail("imageFileInfo/fileFormat", fmt::format("'{}' (expected MRaw)", ff));
  const std::string type = kv.TextOr("imageDataInfo/colorInfo/type", "Mono");
  if (Lower(type) != "mono")
    kv.Fail("imageDataInfo/colorInfo/type",
            fmt::format("'{}' (expected Mono: colour MRAW is not supported)", type));
  h.width = int(kv.Int("imageDataInfo/resolution/width"));
  h.height = int(kv.Int("imageDataInfo/resolution/height"));
  h.frames = kv.Int("frameInfo/totalFrame");
  h.start_frame = kv.IntOr("frameInfo/startFrame", 0);
  h.color_bit = int(kv.Int("imageDataInfo/colorInfo/bit"));
  h.effective_bit_depth = int(kv.IntOr("imageDataInfo/effectiveBit/depth", h.color_bit));
  const std::string side = kv.TextOr("imageDataInfo/effectiveBit/side", "Lower");
  if (Lower(side) != "lower" && Lower(side) != "higher")
    kv.Fail("imageDataInfo/effectiveBit/side",
            fmt::format("'{}' (expected Lower or Higher)", side));
  h.effective_bit_high = Lower(side) == "higher";
  h.record_rate_hz = kv.Double("recordInfo/recordRate");
  h.camera_type = kv.TextOr("deviceInfo/deviceName", "");
  return h;
}

std::string Extension(const std::string& path) { return Lower(fs::path(path).extension().string()); }

// Writes all bytes; throws naming the file.
void WriteAllTo(std::ofstream& out, const std::string& path, const void* data, size_t n) {
  out.write(static_cast<const char*>(data), std::streamsize(n));
  if (!out) throw std::runtime_error(fmt::format("{}: write failed ({})", path,
                                                 std::strerror(errno)));
}

}  // namespace

std::string MrawHeader::Check() const {
  if (width <= 0 || height <= 0)
    return fmt::format("image size {}x{} (expected positive width and height)", width, height);
  if (frames < 1) return fmt::format("total frames {} (expected >= 1)", frames);
  if (color_bit != 8 && color_bit != 12 && color_bit != 16)
    return fmt::format("colour bit {} (expected 8, 12 or 16)", color_bit);
  if (effective_bit_depth < 1 || effective_bit_depth > color_bit)
    return fmt::format("effective bit depth {} (expected 1..{} for {}-bit data)",
                       effective_bit_depth, color_bit, color_bit);
  if (color_bit == 12 && (int64_t(width) * height) % 2 != 0)
    return fmt::format("image size {}x{} has an odd pixel count (12-bit packing needs pairs)",
                       width, height);
  if (!(record_rate_hz > 0.0) || !std::isfinite(record_rate_hz))
    return fmt::format("record rate {} (expected > 0 fps)", record_rate_hz);
  return {};
}

MrawHeader ReadMrawHeader(const std::string& header_path) {
  const std::string ext = Extension(header_path);
  if (ext != ".cih" && ext != ".cihx")
    throw std::runtime_error(
        fmt::format("{}: not a Photron header (expected a .cih or .cihx file)", header_path));
  std::error_code ec;
  if (!fs::is_regular_file(header_path, ec))
    throw std::runtime_error(fmt::format("{}: missing", header_path));
  const std::string data = detail::ReadFileText(header_path);
  MrawHeader h = ext == ".cih" ? HeaderFromCih(KeyValues(header_path, ParseCihText(data)))
                               : HeaderFromCihx(KeyValues(header_path, ParseCihx(header_path, data)));
  const std::string problem = h.Check();
  if (!problem.empty()) throw std::runtime_error(fmt::format("{}: {}", header_path, problem));
  return h;
}

void UnpackMono12(const uint8_t* packed, size_t n_pixels, uint16_t* pixels) {
  for (size_t i = 0; i + 1 < n_pixels; i += 2, packed += 3) {
    pixels[i] = uint16_t(packed[0] << 4 | packed[1] >> 4);
    pixels[i + 1] = uint16_t((packed[1] & 0x0F) << 8 | packed[2]);
  }
}

void PackMono12(const uint16_t* pixels, size_t n_pixels, uint8_t* packed) {
  for (size_t i = 0; i + 1 < n_pixels; i += 2, packed += 3) {
    const uint16_t a = pixels[i] & 0x0FFF, b = pixels[i + 1] & 0x0FFF;
    packed[0] = uint8_t(a >> 4);
    packed[1] = uint8_t((a & 0x0F) << 4 | b >> 8);
    packed[2] = uint8_t(b & 0xFF);
  }
}

// ---- MrawReader -------------------------------------------------------------------------------

MrawReader::MrawReader(const std::string& path) {
  const std::string ext = Extension(path);
  std::error_code ec;
  if (ext == ".mraw") {
    mraw_path_ = path;
    for (const char* e : {".cihx", ".cih"}) {
      const std::string candidate = fs::path(path).replace_extension(e).string();
      if (fs::is_regular_file(candidate, ec)) {
        header_path_ = candidate;
        break;
      }
    }
    if (header_path_.empty())
      throw std::runtime_error(fmt::format(
          "{}: no header beside it (expected {} or {})", path,
          fs::path(path).replace_extension(".cihx").filename().string(),
          fs::path(path).replace_extension(".cih").filename().string()));
  } else if (ext == ".cih" || ext == ".cihx") {
    header_path_ = path;
    mraw_path_ = fs::path(path).replace_extension(".mraw").string();
  } else {
    throw std::runtime_error(
        fmt::format("{}: not a Photron file (expected .mraw, .cihx or .cih)", path));
  }
  header_ = ReadMrawHeader(header_path_);
  fd_ = ::open(mraw_path_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0)
    throw std::runtime_error(fmt::format("{}: cannot be opened ({}; the data file of {})",
                                         mraw_path_, std::strerror(errno), header_path_));
  struct stat st {};
  if (::fstat(fd_, &st) != 0) {
    const int err = errno;
    ::close(fd_);
    throw std::runtime_error(fmt::format("{}: cannot stat ({})", mraw_path_, std::strerror(err)));
  }
  const int64_t expected = header_.frames * header_.FrameBytes();
  if (int64_t(st.st_size) != expected) {
    ::close(fd_);
    fd_ = -1;
    const int64_t frame = header_.FrameBytes();
    const std::string why =
        int64_t(st.st_size) < expected
            ? fmt::format("truncated? it holds {} whole frame(s) and {} bytes", st.st_size / frame,
                          st.st_size % frame)
            : fmt::format("longer than the header says ({} extra bytes)", st.st_size - expected);
    throw std::runtime_error(fmt::format(
        "{}: {} bytes, but {} says {} frames of {}x{} at {} bit = {} bytes each, {} in all ({})",
        mraw_path_, st.st_size, fs::path(header_path_).filename().string(), header_.frames,
        header_.width, header_.height, header_.color_bit, frame, expected, why));
  }
}

MrawReader::~MrawReader() {
  if (fd_ >= 0) ::close(fd_);
}

cv::Mat MrawReader::ReadFrame(int64_t i) const {
  if (i < 0 || i >= header_.frames)
    throw std::out_of_range(
        fmt::format("{}: frame {} out of range (0..{})", mraw_path_, i, header_.frames - 1));
  const int64_t n = header_.FrameBytes();
  std::vector<uint8_t> bytes(static_cast<size_t>(n));
  int64_t done = 0;
  while (done < n) {
    const ssize_t r = ::pread(fd_, bytes.data() + done, size_t(n - done), off_t(i * n + done));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0)
      throw std::runtime_error(fmt::format("{}: frame {}: read failed ({})", mraw_path_, i,
                                           r == 0 ? "end of file: the file shrank?"
                                                  : std::strerror(errno)));
    done += r;
  }
  const size_t pixels = size_t(header_.width) * size_t(header_.height);
  if (header_.color_bit == 8) {
    cv::Mat m(header_.height, header_.width, CV_8UC1);
    std::memcpy(m.data, bytes.data(), pixels);
    return m;
  }
  cv::Mat m(header_.height, header_.width, CV_16UC1);
  uint16_t* out = m.ptr<uint16_t>();
  if (header_.color_bit == 12) {
    UnpackMono12(bytes.data(), pixels, out);
  } else {
    for (size_t p = 0; p < pixels; ++p)
      out[p] = uint16_t(bytes[2 * p] | bytes[2 * p + 1] << 8);  // little endian on any host
  }
  if (header_.effective_bit_high && header_.effective_bit_depth < header_.color_bit) {
    const int shift = header_.color_bit - header_.effective_bit_depth;
    for (size_t p = 0; p < pixels; ++p) out[p] = uint16_t(out[p] >> shift);
  }
  return m;
}

// ---- WriteMraw --------------------------------------------------------------------------------

std::string MrawWriteOptions::Check() const {
  if (color_bit != 8 && color_bit != 12 && color_bit != 16)
    return fmt::format("MrawWriteOptions::color_bit = {}, expected 8, 12 or 16", color_bit);
  const int depth = effective_bit_depth == 0 ? color_bit : effective_bit_depth;
  if (depth < 1 || depth > color_bit)
    return fmt::format("MrawWriteOptions::effective_bit_depth = {}, expected 1..{}",
                       effective_bit_depth, color_bit);
  if (!(record_rate_hz > 0.0) || !std::isfinite(record_rate_hz))
    return fmt::format("MrawWriteOptions::record_rate_hz = {}, expected > 0", record_rate_hz);
  return {};
}

void WriteMraw(const std::string& base_path, const std::vector<cv::Mat>& frames,
               const MrawWriteOptions& o) {
  if (const std::string p = o.Check(); !p.empty()) throw std::invalid_argument(p);
  if (frames.empty()) throw std::invalid_argument("WriteMraw: no frames");
  const int depth = o.effective_bit_depth == 0 ? o.color_bit : o.effective_bit_depth;
  const int width = frames[0].cols, height = frames[0].rows;
  const int type = o.color_bit == 8 ? CV_8UC1 : CV_16UC1;
  const size_t pixels = size_t(width) * size_t(height);
  if (o.color_bit == 12 && pixels % 2 != 0)
    throw std::invalid_argument(
        fmt::format("WriteMraw: {}x{} has an odd pixel count (12-bit packing needs pairs)",
                    width, height));
  const std::string mraw_path = base_path + ".mraw";
  std::ofstream out(mraw_path, std::ios::binary | std::ios::trunc);
  if (!out)
    throw std::runtime_error(fmt::format("{}: cannot be created ({})", mraw_path,
                                         std::strerror(errno)));
  std::vector<uint8_t> bytes;
  std::vector<uint16_t> word(pixels);
  for (size_t f = 0; f < frames.size(); ++f) {
    const cv::Mat& m = frames[f];
    if (m.type() != type || m.cols != width || m.rows != height)
      throw std::invalid_argument(fmt::format(
          "WriteMraw: frame {} is {}x{} type {} (expected {}x{} {})", f, m.cols, m.rows,
          m.type(), width, height, type == CV_8UC1 ? "CV_8UC1" : "CV_16UC1"));
    const cv::Mat c = m.isContinuous() ? m : m.clone();
    double max_value = 0;
    cv::minMaxLoc(c, nullptr, &max_value);
    if (max_value >= std::ldexp(1.0, depth))
      throw std::invalid_argument(fmt::format(
          "WriteMraw: frame {} has pixel value {} (expected < 2^{})", f, max_value, depth));
    if (o.color_bit == 8) {
      WriteAllTo(out, mraw_path, c.data, pixels);
      continue;
    }
    const uint16_t* src = c.ptr<uint16_t>();
    const int shift = o.effective_bit_high ? o.color_bit - depth : 0;
    for (size_t p = 0; p < pixels; ++p) word[p] = uint16_t(src[p] << shift);
    if (o.color_bit == 12) {
      bytes.resize(pixels * 3 / 2);
      PackMono12(word.data(), pixels, bytes.data());
    } else {
      bytes.resize(pixels * 2);
      for (size_t p = 0; p < pixels; ++p) {
        bytes[2 * p] = uint8_t(word[p] & 0xFF);
        bytes[2 * p + 1] = uint8_t(word[p] >> 8);
      }
    }
    WriteAllTo(out, mraw_path, bytes.data(), bytes.size());
  }
  out.close();
  if (!out) throw std::runtime_error(fmt::format("{}: write failed", mraw_path));

  const char* side = o.effective_bit_high ? "Higher" : "Lower";
  std::string header;
  std::string header_path;
  if (o.cihx) {
    header_path = base_path + ".cihx";
    // PFV precedes the XML with binary bytes; readers search for <cih>. Write a few so that
    // our reader is exercised the same way.
    header = std::string("\x01\x00\x00\x00", 4);
    header += fmt::format(
        "<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"yes\"?>\n"
        "<cih>\n"
        "  <fileInfo><date>2026/01/01</date><time>00:00</time></fileInfo>\n"
        "  <deviceInfo><deviceName>TomoFluid WriteMraw</deviceName></deviceInfo>\n"
        "  <recordInfo><recordRate>{}</recordRate><shutterSpeed>1</shutterSpeed></recordInfo>\n"
        "  <frameInfo><totalFrame>{}</totalFrame><recordedFrame>{}</recordedFrame>"
        "<startFrame>{}</startFrame></frameInfo>\n"
        "  <imageDataInfo>\n"
        "    <resolution><width>{}</width><height>{}</height></resolution>\n"
        "    <colorInfo><type>Mono</type><bit>{}</bit></colorInfo>\n"
        "    <effectiveBit><depth>{}</depth><side>{}</side></effectiveBit>\n"
        "  </imageDataInfo>\n"
        "  <imageFileInfo><fileFormat>MRaw</fileFormat></imageFileInfo>\n"
        "  <basicInfo><comment>written by tomofluid</comment></basicInfo>\n"
        "</cih>\n",
        o.record_rate_hz, frames.size(), frames.size(), o.start_frame, width,
        height, o.color_bit, depth, side);
  } else {
    header_path = base_path + ".cih";
    header = fmt::format(
        "#Camera Information Header\r\n"
        "Camera Type : TomoFluid WriteMraw\r\n"
        "Record Rate(fps) : {}\r\n"
        "Shutter Speed(s) : 1/1000\r\n"
        "Original Total Frame : {}\r\n"
        "Total Frame : {}\r\n"
        "Start Frame : {}\r\n"
        "Image Width : {}\r\n"
        "Image Height : {}\r\n"
        "Color Type : Mono\r\n"
        "Color Bit : {}\r\n"
        "File Format : MRaw\r\n"
        "EffectiveBit Depth : {}\r\n"
        "EffectiveBit Side : {}\r\n"
        "Comment Text : written by tomofluid\r\n"
        "\r\n"
        "#Device Information:\r\n"
        "Image Width : 0\r\n"
        "END\r\n",
        o.record_rate_hz, frames.size(), frames.size(), o.start_frame, width,
        height, o.color_bit, depth, side);
  }
  std::ofstream h(header_path, std::ios::binary | std::ios::trunc);
  if (!h)
    throw std::runtime_error(fmt::format("{}: cannot be created ({})", header_path,
                                         std::strerror(errno)));
  WriteAllTo(h, header_path, header.data(), header.size());
  h.close();
  if (!h) throw std::runtime_error(fmt::format("{}: write failed", header_path));
}

}  // namespace tomofluid::capture
