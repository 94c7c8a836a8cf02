// Strict YAML reading shared by every module's file readers (board files, rig.yaml, capture
// rig files, recording.yaml, recon configs). Every error is one std::runtime_error whose
// message has one shape,
//
//   FILE: KEY: PROBLEM (expected WHAT)
//
// e.g. "configs/rig.yaml: cameras[2].imagersize: missing (expected [width, height])". KEY is the
// path from the document's top: dots between map keys, [i] for list items. Errors that concern
// the whole file (it cannot be opened, YAML syntax) put the position or "document" where the key
// goes: "rig.yaml: line 3, column 7: illegal map value (expected valid YAML)".
//
// Not thread-safe per object; distinct readers may be used concurrently.
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

#include <yaml-cpp/yaml.h>

namespace tomofluid::base {

// How lenient a file's reader is where the file formats differ. The defaults are strict (board
// files and rig.yaml); the capture and recon configs accepted more before the readers were
// shared, and still do (YamlRules::Lenient()), so that every file that loaded still loads.
struct YamlRules {
  // A quoted scalar ("0.03") read as a number or boolean. Strict: YAML says it is a string.
  bool quoted_scalars = false;
  // A key twice in one map (yaml-cpp keeps both; lookups see the first). Strict: an error.
  bool duplicate_keys = false;
  // `key:` with no value (null) read as if the key were absent (optional keys keep their
  // default). Strict: null is a value, and reading it as a number or string fails.
  bool null_is_absent = false;

  static YamlRules Lenient() { return {true, true, true}; }
};

// What a node holds, for "found ..." in messages: 'text', a list of 3, a map, nothing.
std::string DescribeYaml(const YAML::Node& node);

// "FILE: KEY: PROBLEM (expected EXPECTED)"; an empty key gives "FILE: PROBLEM (expected ...)".
std::string FormatYamlError(const std::string& file, const std::string& key,
                            const std::string& problem, const std::string& expected);
[[noreturn]] void ThrowYamlError(const std::string& file, const std::string& key,
                                 const std::string& problem, const std::string& expected);

// Turns the message of an options struct's Check() into the shape above and throws it. Check()
// messages read "KEY = VALUE, expected WHAT", "KEY = VALUE (expected WHAT)" or
// "KEY: PROBLEM (expected WHAT)"; KEY is taken as a path under `prefix` (e.g. "volume"). A
// message of another form is reported whole at the key `prefix` (or "document").
[[noreturn]] void ThrowCheckError(const std::string& file, const std::string& prefix,
                                  const std::string& check_message);

// Parses a file. A missing or unreadable file ("FILE: cannot open (expected EXPECTED)") and a
// syntax error are one line each.
YAML::Node LoadYamlFile(const std::string& path,
                        const std::string& expected = "a readable YAML file");
// Parses `text`; `source` names it in messages.
YAML::Node ParseYamlText(const std::string& text, const std::string& source);

// A scalar or list read from `node` at key path `key` of `file`; fails with "found ..." and
// `expected`. T: std::string, bool, an integer type, a floating-point type (finite only) or
// a std::vector of those.
template <typename T>
T ReadYamlValue(const YAML::Node& node, const std::string& file, const std::string& key,
                const std::string& expected, const YamlRules& rules = {});

class YamlList;

// One key of a map's schema, for YamlMap::Expect.
struct YamlKey {
  std::string key;
  bool required = false;
  std::string expected;  // what its value should be, for "missing (expected ...)"
};

// What a value of type T is called in "(expected ...)" when the caller says nothing more.
template <typename T>
const char* ExpectedOf() {
  if constexpr (std::is_same_v<T, bool>) return "true or false";
  else if constexpr (std::is_integral_v<T>) return "an integer";
  else if constexpr (std::is_floating_point_v<T>) return "a finite number";
  else if constexpr (std::is_same_v<T, std::string>) return "a string";
  else if constexpr (std::is_same_v<T, std::vector<std::string>>) return "a list of strings";
  else if constexpr (std::is_same_v<T, std::vector<bool>>) return "a list of true/false";
  else return "a list of numbers";
}

// A map node being read. Each Read/Require/Has/Map/List call declares its key as known;
// RejectUnknown() then rejects every other key. Lookups never insert keys into the node.
class YamlMap {
 public:
  // `node` must be a map; absent or null counts as an empty map when `absent_ok` (an optional
  // section), else fails "found nothing (expected EXPECTED)". `path` is the map's key path
  // ("" for the document, "cameras[0]", "solver").
  YamlMap(const YAML::Node& node, std::string file, std::string path, std::string expected,
          YamlRules rules = {}, bool absent_ok = false);

  const std::string& file() const { return file_; }
  const std::string& path() const { return path_; }
  const YamlRules& rules() const { return rules_; }
  // The key path of `key` in this map: "cameras[0].name".
  std::string Key(const std::string& key) const;

  // Throws "FILE: PATH.KEY: PROBLEM (expected EXPECTED)"; an empty key names this map.
  [[noreturn]] void Fail(const std::string& key, const std::string& problem,
                         const std::string& expected) const;
  // A Check() message about this map's fields (see ThrowCheckError), keys relative to it.
  [[noreturn]] void FailCheck(const std::string& check_message) const;

  // Declares keys known without reading them (for RejectUnknown before the reads).
  void Declare(const std::vector<std::string>& keys);
  // Declares `keys`, then rejects unknown keys and the first required key that is missing
  // ("missing (expected EXPECTED)"), in that order: a misspelt key is reported as unknown, not
  // as the key it was meant to be.
  void Expect(const std::vector<YamlKey>& keys);
  // Whether `key` is present (under null_is_absent: and not null). Declares it.
  bool Has(const std::string& key);
  // The node under `key`, an undefined node if absent. Declares it.
  YAML::Node Get(const std::string& key);
  // The node under `key`; absent fails "missing (expected EXPECTED)". Declares it.
  YAML::Node Require(const std::string& key, const std::string& expected);

  // An optional key: read into *value when present, else *value keeps its default. Returns
  // whether it was read.
  template <typename T>
  bool Read(const std::string& key, T* value, const std::string& expected) {
    if (!Has(key)) return false;
    *value = ReadYamlValue<T>(Get(key), file_, Key(key), expected, rules_);
    return true;
  }
  // The same, expecting what the type says ("a number", "an integer", "true or false", ...).
  template <typename T>
  bool Read(const std::string& key, T* value) {
    return Read(key, value, ExpectedOf<T>());
  }
  // A required key.
  template <typename T>
  T Required(const std::string& key, const std::string& expected) {
    return ReadYamlValue<T>(Require(key, expected), file_, Key(key), expected, rules_);
  }

  // A section: absent (or null) is an empty map unless `required`.
  YamlMap Map(const std::string& key, const std::string& expected, bool required = false);
  // A list; absent fails unless `required` is false (then an empty list).
  YamlList List(const std::string& key, const std::string& expected, bool required = true);

  // Rejects the first key that was not declared: "unknown key (expected one of: a, b, c)".
  void RejectUnknown() const;

 private:
  YAML::Node node_;
  std::string file_;
  std::string path_;
  YamlRules rules_;
  std::vector<std::string> known_;  // in the order declared, for messages
};

// A list node being read; items are addressed as PATH[i].
class YamlList {
 public:
  YamlList(const YAML::Node& node, std::string file, std::string path, std::string expected,
           YamlRules rules = {});
  size_t size() const { return node_.size(); }
  std::string Key(size_t i) const;
  const YAML::Node& node() const { return node_; }
  // Item i as a map.
  YamlMap Map(size_t i, const std::string& expected) const;
  [[noreturn]] void Fail(const std::string& problem, const std::string& expected) const;

 private:
  YAML::Node node_;
  std::string file_;
  std::string path_;
  YamlRules rules_;
};

// ---- implementation of the template ------------------------------------------------------------

namespace detail {
bool DecodeYamlScalar(const YAML::Node& node, std::string* value);
bool DecodeYamlScalar(const YAML::Node& node, bool* value);
bool DecodeYamlScalar(const YAML::Node& node, int* value);
bool DecodeYamlScalar(const YAML::Node& node, int64_t* value);
bool DecodeYamlScalar(const YAML::Node& node, double* value);
bool DecodeYamlScalar(const YAML::Node& node, float* value);
template <typename T>
struct IsVector : std::false_type {};
template <typename E>
struct IsVector<std::vector<E>> : std::true_type {};
std::string ItemKey(const std::string& key, size_t i);
[[noreturn]] void FailYamlValue(const YAML::Node& node, const std::string& file,
                                const std::string& key, const std::string& expected,
                                bool quoted);
}  // namespace detail

template <typename T>
T ReadYamlValue(const YAML::Node& node, const std::string& file, const std::string& key,
                const std::string& expected, const YamlRules& rules) {
  if constexpr (detail::IsVector<T>::value) {
    using Item = typename T::value_type;
    if (!node.IsSequence()) detail::FailYamlValue(node, file, key, expected, false);
    T values;
    for (size_t i = 0; i < node.size(); ++i)
      values.push_back(ReadYamlValue<Item>(node[i], file, detail::ItemKey(key, i),
                                           ExpectedOf<Item>(), rules));
    return values;
  } else {
    T value{};
    if (!node.IsScalar()) detail::FailYamlValue(node, file, key, expected, false);
    if constexpr (!std::is_same_v<T, std::string>) {
      // A quoted scalar ("1.0") is a string in YAML, even where yaml-cpp would convert it.
      if (!rules.quoted_scalars && node.Tag() == "!")
        detail::FailYamlValue(node, file, key, expected, true);
    }
    if (!detail::DecodeYamlScalar(node, &value))
      detail::FailYamlValue(node, file, key, expected, false);
    if constexpr (std::is_floating_point_v<T>) {
      if (!std::isfinite(value)) detail::FailYamlValue(node, file, key, expected, false);
    }
    return value;
  }
}

}  // namespace tomofluid::base
