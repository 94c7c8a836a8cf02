// Strict YAML reading for recon's option structs: every error is one line naming the source
// file and the key path; unknown keys are rejected.
#pragma once

#include <cmath>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

namespace tomofluid::recon::detail {

class YamlMap {
 public:
  // node must be a map (or null/absent, treated as empty); path is e.g. "sart" for messages.
  YamlMap(const YAML::Node& node, std::string source, std::string path)
      : node_(node), source_(std::move(source)), path_(std::move(path)) {
    if (node_ && !node_.IsNull() && !node_.IsMap())
      Fail(path_.empty() ? "document" : path_, "expected a map of keys");
  }

  [[noreturn]] void Fail(const std::string& key, const std::string& what) const {
    throw std::runtime_error(fmt::format("{}: {}: {}", source_, key, what));
  }
  std::string Key(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  bool Has(const std::string& key) {
    seen_.insert(key);
    return node_ && node_.IsMap() && node_[key] && !node_[key].IsNull();
  }

  template <typename T>
  void Read(const std::string& key, T* value) {
    if (!Has(key)) return;  // optional: keep the default
    try {
      *value = node_[key].as<T>();
    } catch (const YAML::Exception&) {
      Fail(Key(key), fmt::format("'{}' is not a valid {}", Scalar(key), TypeName<T>()));
    }
    if constexpr (std::is_floating_point_v<T>) {
      if (!std::isfinite(*value)) Fail(Key(key), "not a finite number");
    }
  }
  void ReadVector3(const std::string& key, double out[3]) {
    std::vector<double> v;
    Read(key, &v);
    if (!Has(key)) return;
    if (v.size() != 3) Fail(Key(key), fmt::format("{} values (expected [x, y, z])", v.size()));
    for (int i = 0; i < 3; ++i) {
      if (!std::isfinite(v[i])) Fail(Key(key), "not finite");
      out[i] = v[i];
    }
  }
  YamlMap Sub(const std::string& key) {
    Has(key);
    return YamlMap(node_ && node_.IsMap() ? node_[key] : YAML::Node(), source_, Key(key));
  }
  // Call last: rejects keys that no Read/Has asked for.
  void RejectUnknown() const {
    if (!node_ || !node_.IsMap()) return;
    for (const auto& kv : node_) {
      const std::string k = kv.first.as<std::string>();
      if (!seen_.count(k)) {
        std::string known;
        for (const auto& s : seen_) known += (known.empty() ? "" : ", ") + s;
        Fail(Key(k), fmt::format("unknown key (expected one of: {})", known));
      }
    }
  }
  const std::string& source() const { return source_; }

 private:
  std::string Scalar(const std::string& key) const {
    const YAML::Node n = node_[key];
    if (n.IsScalar()) return n.Scalar();
    return n.IsSequence() ? "<list>" : "<map>";
  }
  template <typename T>
  static const char* TypeName() {
    if constexpr (std::is_same_v<T, bool>) return "boolean (true/false)";
    else if constexpr (std::is_integral_v<T>) return "integer";
    else if constexpr (std::is_floating_point_v<T>) return "number";
    else if constexpr (std::is_same_v<T, std::string>) return "string";
    else return "list";
  }

  YAML::Node node_;
  std::string source_;
  std::string path_;
  std::set<std::string> seen_;
};

// Loads a YAML file, turning parse errors into one line with the position.
// `text` parsed; a syntax error is one line naming `source`, line and column.
inline YAML::Node ParseYamlText(const std::string& text, const std::string& source) {
  try {
    return YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw std::runtime_error(fmt::format("{}: YAML parse error at line {}, column {}: {}", source,
                                         e.mark.line + 1, e.mark.column + 1, e.msg));
  }
}

inline YAML::Node LoadYamlFile(const std::string& path) {
  try {
    return YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw std::runtime_error(fmt::format("{}: cannot open (missing or unreadable)", path));
  } catch (const YAML::ParserException& e) {
    throw std::runtime_error(fmt::format("{}: YAML parse error at line {}, column {}: {}", path,
                                         e.mark.line + 1, e.mark.column + 1, e.msg));
  }
}

}  // namespace tomofluid::recon::detail
