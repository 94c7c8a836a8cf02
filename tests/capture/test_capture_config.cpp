// The capture rig file (configs/capture/*.yaml, capture_config.hpp): the shipped examples parse
// to what their comments say, and every kind of bad input (unknown key, missing key, wrong
// value) is one error line naming the file and the key, from the library and from
// `tomofluid capture record --config`.
#include <string>

#include <gtest/gtest.h>

#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/capture/capture_config.hpp"

namespace tomofluid::capture {
namespace {

using tomofluid::testing::ErrorOf;
using tomofluid::testing::ExpectOneLineError;
using tomofluid::testing::RunCommand;
using tomofluid::testing::TempDir;
using tomofluid::testing::WriteText;

const std::string kConfigs = std::string(TOMOFLUID_SOURCE_DIR) + "/configs/capture/";

// A minimal valid file; the tests below break one thing at a time.
constexpr const char* kMinimal = R"(recording:
  trigger: free_run
cameras:
  - id: 127.0.0.1
    pixel_format: Mono8
)";

TEST(CaptureConfig, ShippedExamplesParse) {
  const CaptureConfig one = LoadCaptureConfig(kConfigs + "fake_gige.yaml");
  ASSERT_EQ(one.cameras.size(), 1u);
  EXPECT_EQ(one.cameras[0].id, "127.0.0.1");
  EXPECT_EQ(one.cameras[0].name, "cam0");
  EXPECT_EQ(one.cameras[0].settings.pixel_format, "Mono8");
  EXPECT_EQ(one.cameras[0].settings.width, 512);
  EXPECT_EQ(one.cameras[0].settings.height, 512);
  EXPECT_FALSE(one.cameras[0].settings.exposure_us);  // null: keep the camera's
  EXPECT_FALSE(one.cameras[0].settings.gain);
  ASSERT_TRUE(one.cameras[0].settings.frame_rate_hz);
  EXPECT_DOUBLE_EQ(*one.cameras[0].settings.frame_rate_hz, 100.0);
  EXPECT_EQ(one.cameras[0].settings.trigger, TriggerMode::kSoftware);
  EXPECT_EQ(one.cameras[0].settings.trigger_source, "Line1");
  EXPECT_EQ(one.cameras[0].settings.num_buffers, 32);
  EXPECT_EQ(one.recorder.trigger, TriggerMode::kSoftware);
  EXPECT_DOUBLE_EQ(one.recorder.trigger_rate_hz, 20.0);
  EXPECT_EQ(one.recorder.frames, 100);
  EXPECT_DOUBLE_EQ(one.recorder.duration_s, 0.0);
  EXPECT_EQ(one.recorder.ring_max_bytes, size_t(512) << 20);
  EXPECT_EQ(one.recorder.timestamp_source, "host");
  EXPECT_TRUE(one.recorder.write_incomplete);

  const CaptureConfig two = LoadCaptureConfig(kConfigs + "two_fakes.yaml");
  ASSERT_EQ(two.cameras.size(), 2u);
  EXPECT_EQ(two.cameras[1].id, "127.0.0.2");
  EXPECT_EQ(two.cameras[1].name, "right");
  EXPECT_EQ(two.recorder.trigger, TriggerMode::kFreeRun);
  EXPECT_EQ(two.cameras[1].settings.trigger, TriggerMode::kFreeRun);
  EXPECT_EQ(two.recorder.frames, 200);
}

TEST(CaptureConfig, SecondsInsteadOfFramesAndDefaults) {
  const CaptureConfig c = CaptureConfig::FromYaml(
      YAML::Load("recording: {trigger: hardware, seconds: 2.5}\n"
                 "cameras: [{id: a, pixel_format: Mono12}]"),
      "rig.yaml");
  EXPECT_EQ(c.recorder.trigger, TriggerMode::kHardware);
  EXPECT_DOUBLE_EQ(c.recorder.duration_s, 2.5);
  EXPECT_EQ(c.recorder.frames, RecorderOptions::kUnlimitedFrames);
  const CameraSettings defaults;
  EXPECT_EQ(c.cameras[0].settings.num_buffers, defaults.num_buffers);
  EXPECT_EQ(c.cameras[0].settings.width, 0);
  EXPECT_TRUE(c.cameras[0].name.empty());
}

// What FromYaml throws for `text` read as "rig.yaml".
std::string ParseError(const std::string& text) {
  return ErrorOf([&] { CaptureConfig::FromYaml(YAML::Load(text), "rig.yaml"); });
}

TEST(CaptureConfig, BadInputNamesTheFileAndTheKey) {
  EXPECT_EQ(ParseError(std::string(kMinimal) + "    exposure: 100\n"),
            "rig.yaml: cameras[0].exposure: unknown key (expected one of: id, name, pixel_format, "
            "offset_x, offset_y, width, height, exposure_us, gain, frame_rate_hz, "
            "trigger_source, packet_size, buffers)");
  EXPECT_EQ(ParseError("recording: {trigger: free_run, triger_rate_hz: 3}\n"
                       "cameras: [{id: a, pixel_format: Mono8}]")
                .rfind("rig.yaml: recording.triger_rate_hz: unknown key", 0),
            0u);
  EXPECT_EQ(ParseError("recording: {trigger: free_run}\ncameras: [{pixel_format: Mono8}]"),
            "rig.yaml: cameras[0].id: missing (expected a camera id as `tomofluid capture list` "
            "shows it)");
  EXPECT_EQ(ParseError("cameras: [{id: a, pixel_format: Mono8}]"),
            "rig.yaml: recording: missing (expected a map with at least trigger)");
  EXPECT_EQ(ParseError("recording: {trigger: sometimes}\ncameras: [{id: a, pixel_format: Mono8}]"),
            "rig.yaml: recording.trigger: found 'sometimes' (expected software, free_run or "
            "hardware)");
  EXPECT_EQ(ParseError(std::string(kMinimal) + "    exposure_us: fast\n"),
            "rig.yaml: cameras[0].exposure_us: found 'fast' (expected a number in us)");
  EXPECT_EQ(ParseError(std::string(kMinimal) + "    exposure_us: -5\n"),
            "rig.yaml: cameras[0].exposure_us: found -5 (expected > 0)");
  EXPECT_EQ(ParseError(std::string(kMinimal) + "    buffers: 1\n"),
            "rig.yaml: cameras[0].buffers: found 1 (expected >= 2)");
  EXPECT_EQ(ParseError("recording: {trigger: free_run, frames: 10, seconds: 1}\n"
                       "cameras: [{id: a, pixel_format: Mono8}]")
                .rfind("rig.yaml: recording.seconds: given with recording.frames", 0),
            0u);
  EXPECT_EQ(ParseError("recording: {trigger: free_run, frames: 0}\n"
                       "cameras: [{id: a, pixel_format: Mono8}]"),
            "rig.yaml: recording.frames: found 0 (expected >= 1)");
  EXPECT_EQ(ParseError("recording: {trigger: free_run}\n"
                       "cameras: [{id: a, pixel_format: Mono8}, {id: a, pixel_format: Mono8}]"),
            "rig.yaml: cameras[1].id: 'a' is listed twice (expected unique ids)");
  EXPECT_EQ(ParseError("recording: {trigger: free_run}\ncameras: []"),
            "rig.yaml: cameras: found an empty list (expected at least one `- id: ...` entry)");
}

TEST(CaptureConfig, CliRejectsAMalformedConfigWithOneLine) {
  const TempDir tmp("capture_config");
  const std::string cli = TOMOFLUID_CLI;
  struct Case {
    std::string text;
    std::string expected;  // after "tomofluid: error: <file>: "
  };
  const Case cases[] = {
      {std::string(kMinimal) + "    colour: red\n", "cameras[0].colour: unknown key"},
      {std::string(kMinimal) + "    width: wide\n", "cameras[0].width: found 'wide'"},
      {"recording: {trigger: free_run}\ncameras:\n  - id: [1\n", "line 4, column 1: "},
  };
  int n = 0;
  for (const Case& c : cases) {
    const std::string path = tmp / ("bad" + std::to_string(n++) + ".yaml");
    WriteText(path, c.text);
    const std::string out = tmp / ("rec" + std::to_string(n));
    const auto r = RunCommand(cli + " capture record --config " + path + " --out " + out + " 2>&1");
    ExpectOneLineError(r, path);
    EXPECT_NE(r.output.find("tomofluid: error: " + path + ": " + c.expected), std::string::npos)
        << r.output;
  }
  const auto missing = RunCommand(cli + " capture record --config " + tmp / "none.yaml" +
                                  " --out " + tmp / "rec_none" + " 2>&1");
  ExpectOneLineError(missing, tmp / "none.yaml");
  // Cameras come from one place.
  const std::string ok = tmp / "ok.yaml";
  WriteText(ok, kMinimal);
  const auto both = RunCommand(cli + " capture record --config " + ok + " --camera 1.2.3.4 --out " +
                               tmp / "rec_both" + " 2>&1");
  ExpectOneLineError(both, ok);
}

}  // namespace
}  // namespace tomofluid::capture
