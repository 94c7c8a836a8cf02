#include "tomofluid/base/yaml_reader.hpp"

#include <algorithm>
#include <cctype>
#include <stdexcept>

#include <fmt/format.h>

namespace tomofluid::base {

std::string DescribeYaml(const YAML::Node& node) {
  switch (node.Type()) {
    case YAML::NodeType::Scalar:
      return fmt::format("'{}'", node.Scalar());
    case YAML::NodeType::Sequence:
      return fmt::format("a list of {}", node.size());
    case YAML::NodeType::Map:
      return "a map";
    default:  // Null and Undefined
      return "nothing";
  }
}

std::string FormatYamlError(const std::string& file, const std::string& key,
                            const std::string& problem, const std::string& expected) {
  const std::string where = key.empty() ? file : fmt::format("{}: {}", file, key);
  return fmt::format("{}: {} (expected {})", where, problem, expected);
}

void ThrowYamlError(const std::string& file, const std::string& key, const std::string& problem,
                    const std::string& expected) {
  throw std::runtime_error(FormatYamlError(file, key, problem, expected));
}

namespace {

std::string JoinKey(const std::string& path, const std::string& key) {
  if (path.empty()) return key;
  if (key.empty()) return path;
  return key.front() == '[' ? path + key : path + "." + key;
}

// Whether `text` looks like a key path: letters, digits, '_', '.', '[', ']'.
bool IsAbsent(const YAML::Node& node) { return !node.IsDefined() || node.IsNull(); }

bool IsKeyPath(const std::string& text) {
  if (text.empty()) return false;
  return std::all_of(text.begin(), text.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '[' ||
           c == ']';
  });
}

}  // namespace

void ThrowCheckError(const std::string& file, const std::string& prefix,
                     const std::string& check_message) {
  const std::string& m = check_message;
  // "KEY = VALUE, expected WHAT" / "KEY = VALUE (expected WHAT)".
  const size_t eq = m.find(" = ");
  if (eq != std::string::npos && IsKeyPath(m.substr(0, eq))) {
    const std::string key = JoinKey(prefix, m.substr(0, eq));
    const std::string rest = m.substr(eq + 3);
    for (const char* sep : {", expected ", " (expected "}) {
      const size_t at = rest.find(sep);
      if (at == std::string::npos) continue;
      std::string expected = rest.substr(at + std::string(sep).size());
      if (sep[1] == '(' && !expected.empty() && expected.back() == ')') expected.pop_back();
      const std::string value = rest.substr(0, at);
      // "found 2.5"; a sentence ("1 is not above min_m.x = 2") reads as it is.
      ThrowYamlError(file, key, value.find(' ') == std::string::npos ? "found " + value : value,
                     expected);
    }
  }
  // "KEY: PROBLEM (expected WHAT)".
  const size_t colon = m.find(": ");
  const size_t open = m.rfind(" (expected ");
  if (colon != std::string::npos && IsKeyPath(m.substr(0, colon)) && open != std::string::npos &&
      open > colon && m.back() == ')') {
    ThrowYamlError(file, JoinKey(prefix, m.substr(0, colon)), m.substr(colon + 2, open - colon - 2),
                   m.substr(open + 11, m.size() - open - 12));
  }
  ThrowYamlError(file, prefix.empty() ? "document" : prefix, m, "values the options accept");
}

YAML::Node ParseYamlText(const std::string& text, const std::string& source) {
  try {
    return YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    // yaml-cpp counts lines and columns from 0.
    ThrowYamlError(source, fmt::format("line {}, column {}", e.mark.line + 1, e.mark.column + 1),
                   e.msg, "valid YAML");
  } catch (const YAML::Exception& e) {
    ThrowYamlError(source, "document", e.msg, "valid YAML");
  }
}

YAML::Node LoadYamlFile(const std::string& path, const std::string& expected) {
  try {
    return YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    ThrowYamlError(path, "", "missing or unreadable", expected);
  } catch (const YAML::ParserException& e) {
    ThrowYamlError(path, fmt::format("line {}, column {}", e.mark.line + 1, e.mark.column + 1),
                   e.msg, "valid YAML");
  } catch (const YAML::Exception& e) {
    ThrowYamlError(path, "document", e.msg, "valid YAML");
  }
}

namespace detail {

bool DecodeYamlScalar(const YAML::Node& node, std::string* value) {
  *value = node.Scalar();
  return true;
}
bool DecodeYamlScalar(const YAML::Node& node, bool* value) {
  return YAML::convert<bool>::decode(node, *value);
}
bool DecodeYamlScalar(const YAML::Node& node, int* value) {
  return YAML::convert<int>::decode(node, *value);
}
bool DecodeYamlScalar(const YAML::Node& node, int64_t* value) {
  return YAML::convert<int64_t>::decode(node, *value);
}
bool DecodeYamlScalar(const YAML::Node& node, double* value) {
  return YAML::convert<double>::decode(node, *value);
}
bool DecodeYamlScalar(const YAML::Node& node, float* value) {
  return YAML::convert<float>::decode(node, *value);
}

std::string ItemKey(const std::string& key, size_t i) { return fmt::format("{}[{}]", key, i); }

void FailYamlValue(const YAML::Node& node, const std::string& file, const std::string& key,
                   const std::string& expected, bool quoted) {
  ThrowYamlError(file, key,
                 fmt::format("found {}{}", quoted ? "the quoted string " : "", DescribeYaml(node)),
                 expected);
}

}  // namespace detail

// ---- YamlMap ----------------------------------------------------------------------------------

namespace {

// `node`, or an empty node of `type` where it is absent or null. (Not by assignment: operator=
// on a node handle writes into the node it refers to, and an absent key's handle is invalid.)
YAML::Node OrEmpty(const YAML::Node& node, YAML::NodeType::value type) {
  return IsAbsent(node) ? YAML::Node(type) : node;
}

}  // namespace

YamlMap::YamlMap(const YAML::Node& node, std::string file, std::string path, std::string expected,
                 YamlRules rules, bool absent_ok)
    : node_(OrEmpty(node, YAML::NodeType::Map)),
      file_(std::move(file)),
      path_(std::move(path)),
      rules_(rules) {
  const std::string here = path_.empty() ? "document" : path_;
  if (IsAbsent(node)) {
    if (!absent_ok) ThrowYamlError(file_, here, "found nothing", expected);
    return;
  }
  if (!node_.IsMap()) ThrowYamlError(file_, here, "found " + DescribeYaml(node_), expected);
  std::vector<std::string> seen;
  for (const auto& entry : node_) {
    if (!entry.first.IsScalar())
      ThrowYamlError(file_, here, "found a key that is " + DescribeYaml(entry.first),
                     "keys that are names");
    const std::string& key = entry.first.Scalar();
    // yaml-cpp keeps duplicate keys silently; lookups would see the first value only.
    if (!rules_.duplicate_keys && std::find(seen.begin(), seen.end(), key) != seen.end())
      ThrowYamlError(file_, Key(key), "duplicate key", "each key once per map");
    seen.push_back(key);
  }
}

std::string YamlMap::Key(const std::string& key) const { return JoinKey(path_, key); }

void YamlMap::Fail(const std::string& key, const std::string& problem,
                   const std::string& expected) const {
  ThrowYamlError(file_, key.empty() ? (path_.empty() ? "document" : path_) : Key(key), problem,
                 expected);
}

void YamlMap::FailCheck(const std::string& check_message) const {
  ThrowCheckError(file_, path_, check_message);
}

void YamlMap::Declare(const std::vector<std::string>& keys) {
  for (const std::string& key : keys)
    if (std::find(known_.begin(), known_.end(), key) == known_.end()) known_.push_back(key);
}

void YamlMap::Expect(const std::vector<YamlKey>& keys) {
  for (const YamlKey& k : keys) Declare({k.key});
  RejectUnknown();
  const YAML::Node& map = node_;
  for (const YamlKey& k : keys)
    if (k.required && !map[k.key].IsDefined()) Fail(k.key, "missing", k.expected);
}

bool YamlMap::Has(const std::string& key) {
  Declare({key});
  // Const access: yaml-cpp's non-const operator[] inserts the keys it looks up.
  const YAML::Node& map = node_;
  const YAML::Node value = map[key];
  return value.IsDefined() && !(rules_.null_is_absent && value.IsNull());
}

YAML::Node YamlMap::Get(const std::string& key) {
  Declare({key});
  const YAML::Node& map = node_;
  return map[key];
}

YAML::Node YamlMap::Require(const std::string& key, const std::string& expected) {
  const YAML::Node value = Get(key);
  if (!value.IsDefined()) Fail(key, "missing", expected);
  return value;
}

YamlMap YamlMap::Map(const std::string& key, const std::string& expected, bool required) {
  const YAML::Node value = required ? Require(key, expected) : Get(key);
  return YamlMap(value, file_, Key(key), expected, rules_, !required);
}

YamlList YamlMap::List(const std::string& key, const std::string& expected, bool required) {
  const YAML::Node value = required ? Require(key, expected) : Get(key);
  return YamlList(required ? value : OrEmpty(value, YAML::NodeType::Sequence), file_, Key(key),
                  expected, rules_);
}

void YamlMap::RejectUnknown() const {
  for (const auto& entry : node_) {
    const std::string& key = entry.first.Scalar();
    if (std::find(known_.begin(), known_.end(), key) != known_.end()) continue;
    std::string names;
    for (const std::string& k : known_) names += (names.empty() ? "" : ", ") + k;
    Fail(key, "unknown key", "one of: " + names);
  }
}

// ---- YamlList ---------------------------------------------------------------------------------

YamlList::YamlList(const YAML::Node& node, std::string file, std::string path,
                   std::string expected, YamlRules rules)
    : node_(node), file_(std::move(file)), path_(std::move(path)), rules_(rules) {
  if (!node_.IsSequence()) ThrowYamlError(file_, path_, "found " + DescribeYaml(node_), expected);
}

std::string YamlList::Key(size_t i) const { return fmt::format("{}[{}]", path_, i); }

YamlMap YamlList::Map(size_t i, const std::string& expected) const {
  return YamlMap(node_[i], file_, Key(i), expected, rules_);
}

void YamlList::Fail(const std::string& problem, const std::string& expected) const {
  ThrowYamlError(file_, path_, problem, expected);
}

}  // namespace tomofluid::base
