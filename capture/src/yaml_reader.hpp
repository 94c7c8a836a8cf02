// Internal: strict YAML reading for the capture module's files (recording.yaml, capture rig
// configs). Every error is one line naming the file and the key path,
// "configs/capture/rig.yaml: cameras[1].exposure_us: 'fast' (expected a number in us)".
#pragma once

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

namespace tomofluid::capture::detail {

class YamlReader {
 public:
  explicit YamlReader(std::string file) : file_(std::move(file)) {}
  const std::string& file() const { return file_; }

  [[noreturn]] void Fail(const std::string& key, const std::string& what) const {
    throw std::runtime_error(key.empty() ? fmt::format("{}: {}", file_, what)
                                         : fmt::format("{}: {}: {}", file_, key, what));
  }

  // Parses the file; a missing file or a syntax error is one line with the position.
  YAML::Node LoadFile(const std::string& missing_hint) const {
    try {
      return YAML::LoadFile(file_);
    } catch (const YAML::BadFile&) {
      Fail("", fmt::format("missing or unreadable{}", missing_hint));
    } catch (const YAML::ParserException& e) {
      Fail("", fmt::format("malformed YAML at line {}, column {}: {}", e.mark.line + 1,
                           e.mark.column + 1, e.msg));
    } catch (const YAML::Exception& e) {
      Fail("", fmt::format("cannot be read ({})", e.msg));
    }
  }

  // Rejects keys of map `node` (at key path `prefix`, e.g. "cameras[0].") not in `allowed`.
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

  // A scalar of type T; numbers must be finite.
  template <typename T>
  T Scalar(const YAML::Node& n, const std::string& key, const std::string& expected) const {
    if (!n.IsScalar()) Fail(key, fmt::format("not a scalar (expected {})", expected));
    T value{};
    try {
      value = n.as<T>();
    } catch (const YAML::Exception&) {
      Fail(key, fmt::format("'{}' (expected {})", n.Scalar(), expected));
    }
    if constexpr (std::is_floating_point_v<T>) {
      if (!std::isfinite(value)) Fail(key, fmt::format("'{}' (expected {})", n.Scalar(), expected));
    }
    return value;
  }

  // map[key] read into *value if present and not null (an optional key keeps its default).
  // Returns whether it was read.
  template <typename T>
  bool Optional(const YAML::Node& map, const std::string& prefix, const std::string& key,
                const std::string& expected, T* value) const {
    const YAML::Node n = map[key];
    if (!n.IsDefined() || n.IsNull()) return false;
    *value = Scalar<T>(n, prefix + key, expected);
    return true;
  }

 private:
  std::string file_;
};

}  // namespace tomofluid::capture::detail
