// Every module reads its files through one strict YAML reader (tomofluid/base/yaml_reader.hpp):
// a malformed key in a board file, rig.yaml, a capture rig file, recording.yaml or a recon
// config gives the same one-line shape, "FILE: KEY: PROBLEM (expected WHAT)".
#include <functional>
#include <regex>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/capture/capture_config.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/recon/config.hpp"

namespace tomofluid {
namespace {

using testing::ErrorOf;
using testing::TempDir;
using testing::WriteText;

const std::string kCli = TOMOFLUID_CLI;

// `text` with the first `from` replaced by `to` (which must be there).
std::string Edit(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

std::string RegexEscape(const std::string& text) {
  return std::regex_replace(text, std::regex(R"([.^$|()\[\]{}*+?\\])"), R"(\$&)");
}

// The message names `file` and `key` and ends with what was expected, all on one line.
void ExpectUniformError(const std::string& message, const std::string& file,
                        const std::string& key) {
  const std::regex shape("^" + RegexEscape(file) + ": " + RegexEscape(key) +
                         R"(: .+ \(expected .+\)$)");
  EXPECT_TRUE(std::regex_match(message, shape))
      << "message: " << message << "\nexpected: " << file << ": " << key
      << ": PROBLEM (expected ...)";
}

struct Kind {
  const char* name;
  std::string good;                             // a valid file
  std::function<void(const std::string&)> load;  // reads a file of this kind
};

std::vector<Kind> Kinds() {
  return {
      {"board",
       "target_type: aprilgrid\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n",
       [](const std::string& path) { calib::LoadBoard(path); }},
      {"rig",
       "cameras:\n"
       "  - name: cam0\n"
       "    imagersize: [160, 240]\n"
       "    model: orthographic\n"
       "    intrinsics: [2000.0, 2000.0, 79.5, 119.5]\n"
       "    rt_cam_from_world: [0, 0, 0, 0, 0, 0.5]\n",
       [](const std::string& path) { calib::LoadRig(path); }},
      {"capture config",
       "recording:\n  trigger: software\n  frames: 10\n"
       "cameras:\n  - id: 127.0.0.1\n    pixel_format: Mono8\n    exposure_us: 5000\n",
       [](const std::string& path) { capture::LoadCaptureConfig(path); }},
      {"recording.yaml",
       "format_version: 1\nframe_rate_hz: 100\ntrigger_mode: synthetic\nstart_time_ns: 0\n"
       "quantity: optical_depth\n"
       "cameras:\n  - name: cam0\n    width: 20\n    height: 10\n    pixel_format: Mono8\n"
       "    bit_depth: 8\n",
       [](const std::string& path) { capture::LoadRecordingInfo(path); }},
      {"recon config",
       "solver:\n  method: sart\n  iterations: 10\n  relaxation: 0.5\n"
       "volume:\n  min_m: [0, 0, 0]\n  max_m: [1, 1, 1]\n  voxel_size_m: 0.1\n",
       [](const std::string& path) { recon::ReconConfig::Load(path); }},
  };
}

// One malformed key per kind of file and per kind of problem: unknown, missing, a value of the
// wrong type, a value out of range.
struct Malformed {
  const char* kind;
  const char* problem;
  std::string from, to;  // the edit of Kind::good
  std::string key;       // the key path the message must name
};

std::vector<Malformed> Cases() {
  return {
      {"board", "unknown", "tagSpacing:", "tagSpaceing:", "tagSpaceing"},
      {"board", "missing", "tagSize: 0.088\n", "", "tagSize"},
      {"board", "type", "tagCols: 6", "tagCols: six", "tagCols"},
      {"board", "range", "tagSize: 0.088", "tagSize: -1", "tagSize"},
      {"rig", "unknown", "    model:", "    lens: x\n    model:", "cameras[0].lens"},
      {"rig", "missing", "    imagersize: [160, 240]\n", "", "cameras[0].imagersize"},
      {"rig", "type", "0, 0.5]", "0, half]", "cameras[0].rt_cam_from_world[5]"},
      {"rig", "range", "[160, 240]", "[160, 0]", "cameras[0].imagersize[1]"},
      {"capture config", "unknown", "    exposure_us:", "    exposure:", "cameras[0].exposure"},
      {"capture config", "missing", "    pixel_format: Mono8\n", "", "cameras[0].pixel_format"},
      {"capture config", "type", "exposure_us: 5000", "exposure_us: fast",
       "cameras[0].exposure_us"},
      {"capture config", "range", "frames: 10", "frames: 0", "recording.frames"},
      {"recording.yaml", "unknown", "    bit_depth:", "    gain_db: 3\n    bit_depth:",
       "cameras[0].gain_db"},
      {"recording.yaml", "missing", "quantity: optical_depth\n", "", "quantity"},
      {"recording.yaml", "type", "width: 20", "width: wide", "cameras[0].width"},
      {"recording.yaml", "range", "bit_depth: 8", "bit_depth: 9", "cameras[0].bit_depth"},
      {"recon config", "unknown", "  relaxation:", "  relaxatoin:", "solver.relaxatoin"},
      {"recon config", "missing", "  voxel_size_m: 0.1\n", "", "volume.voxel_size_m"},
      {"recon config", "type", "iterations: 10", "iterations: ten", "solver.iterations"},
      {"recon config", "range", "relaxation: 0.5", "relaxation: 2.5", "solver.relaxation"},
  };
}

TEST(YamlErrors, EveryKindOfFileGivesTheSameShape) {
  const TempDir dir("yaml-errors");
  for (const Kind& kind : Kinds()) {
    const std::string path = dir / "file.yaml";
    WriteText(path, kind.good);
    EXPECT_EQ(ErrorOf([&] { kind.load(path); }), "(no exception)") << kind.name;
    for (const Malformed& c : Cases()) {
      if (c.kind != std::string(kind.name)) continue;
      SCOPED_TRACE(std::string(c.kind) + ", " + c.problem);
      WriteText(path, Edit(kind.good, c.from, c.to));
      ExpectUniformError(ErrorOf([&] { kind.load(path); }), path, c.key);
    }
  }
}

TEST(YamlErrors, SyntaxErrorsAndDuplicateKeysToo) {
  const TempDir dir("yaml-errors");
  const std::string path = dir / "file.yaml";
  for (const Kind& kind : Kinds()) {
    SCOPED_TRACE(kind.name);
    WriteText(path, kind.good + "extra: [unclosed\n");
    const std::string syntax = ErrorOf([&] { kind.load(path); });
    const std::regex shape("^" + RegexEscape(path) +
                           R"(: line \d+, column \d+: .+ \(expected valid YAML\)$)");
    EXPECT_TRUE(std::regex_match(syntax, shape)) << syntax;
  }
  // Board and rig files are strict about duplicate keys (yaml-cpp would keep the first).
  WriteText(path, Kinds()[0].good + "tagCols: 5\n");
  ExpectUniformError(ErrorOf([&] { calib::LoadBoard(path); }), path, "tagCols");
}

// The CLI prints the reader's message after "tomofluid: error: ", one line, non-zero exit.
TEST(YamlErrors, CliPrintsTheMessageAsItIs) {
  const TempDir dir("yaml-errors");
  const std::string board = dir / "board.yaml";
  WriteText(board, Edit(Kinds()[0].good, "tagCols: 6", "tagCols: six"));
  const testing::CommandResult r =
      testing::RunCommand(kCli + " board --board " + board + " -o " + (dir / "b.svg"));
  testing::ExpectOneLineError(r, board + ": tagCols: found 'six' (expected");
}

}  // namespace
}  // namespace tomofluid
