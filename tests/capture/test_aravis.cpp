// The Aravis backend and the recorder through the real GigE Vision protocol: Aravis's
// `arv-fake-gv-camera-0.8` serves a camera on a loopback address (arv_fake_fixture.hpp; the
// fake's ramp pattern makes order, completeness and bit-exactness of every frame checkable).
// Skipped with a message when the build lacks Aravis or the program is not installed (package
// aravis-tools).
#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "arv_fake_fixture.hpp"
#include "test_helpers.hpp"
#include "tomofluid/capture/camera.hpp"
#include "tomofluid/capture/recorder.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/capture/recording_summary.hpp"

namespace tomofluid::capture {
namespace {

using tomofluid::testing::RunCommand;
using tomofluid::testing::TempDir;
namespace fs = std::filesystem;
using namespace fake_gv;

class CaptureAravis : public ::testing::Test {
 protected:
  void SetUp() override {
#ifndef TOMOFLUID_WITH_ARAVIS
    GTEST_SKIP() << "built without TOMOFLUID_WITH_ARAVIS";
#endif
    program_ = FindInPath(kFakeProgram);
    if (program_.empty())
      GTEST_SKIP() << kFakeProgram << " not in PATH (Debian package aravis-tools)";
    tmp_ = std::make_unique<TempDir>("capture_aravis");
    ASSERT_TRUE(lock_.Acquire(std::chrono::seconds(120))) << "could not lock the fake camera port";
  }
  void TearDown() override {
    fakes_.clear();  // kills every process we started
    if (!added_address_.empty())
      RunCommand("ip addr del " + added_address_ + "/8 dev lo 2>&1");
  }

  // Starts a fake on `address` and opens it; fails the test if it does not answer.
  std::unique_ptr<Camera> StartFake(const std::string& address, const std::string& serial) {
    fakes_.push_back(std::make_unique<FakeGvCamera>());
    const std::string err =
        fakes_.back()->Start(program_, address, serial, *tmp_ / ("fake_" + serial + ".log"));
    EXPECT_TRUE(err.empty()) << err;
    if (!err.empty()) return nullptr;
    std::string why;
    std::unique_ptr<Camera> cam = fakes_.back()->WaitAndOpen(&why);
    EXPECT_TRUE(cam) << "camera '" << address << "': " << why;
    return cam;
  }

  static CameraSettings Small(TriggerMode trigger, int width = 256, int height = 128) {
    CameraSettings s;
    s.pixel_format = "Mono8";
    s.width = width;
    s.height = height;
    s.trigger = trigger;
    return s;
  }

  std::string program_;
  std::unique_ptr<TempDir> tmp_;
  CrossProcessLock lock_;
  std::vector<std::unique_ptr<FakeGvCamera>> fakes_;
  std::string added_address_;
};

TEST_F(CaptureAravis, StreamDeliversTheRampInOrderAndConfigureReportsAdjustments) {
  std::unique_ptr<Camera> cam = StartFake("127.0.0.1", "TF01");
  ASSERT_TRUE(cam);
  EXPECT_EQ(cam->description().protocol, "GigEVision");
  EXPECT_EQ(cam->description().interface, "lo");
  EXPECT_EQ(cam->frame_id_period(), 65535u);

  // Asking more than the sensor: clamped and reported as adjusted with the actual value.
  CameraSettings too_big = Small(TriggerMode::kFreeRun, 100000, 64);
  const ConfigureResult adjusted = cam->Configure(too_big);
  EXPECT_EQ(adjusted.status, SettingStatus::kAdjusted) << adjusted.Summary();
  EXPECT_GT(adjusted.actual.width, 0);
  EXPECT_LT(adjusted.actual.width, 100000);
  EXPECT_NE(adjusted.Summary().find("width: asked 100000, got"), std::string::npos)
      << adjusted.Summary();
  // A format the fake does not have is refused, not silently replaced.
  CameraSettings bad_format = Small(TriggerMode::kFreeRun);
  bad_format.pixel_format = "NoSuchFormat";
  EXPECT_EQ(cam->Configure(bad_format).status, SettingStatus::kInvalid);

  CameraSettings s = Small(TriggerMode::kFreeRun, 128, 64);
  s.frame_rate_hz = 100.0;
  const ConfigureResult r = cam->Configure(s);
  ASSERT_NE(r.status, SettingStatus::kInvalid) << r.Summary();
  EXPECT_EQ(r.actual.width, 128);
  EXPECT_EQ(r.actual.height, 64);
  cam->Start();
  std::vector<int> phases;
  std::vector<uint64_t> ids;
  for (int i = 0; i < 200 && phases.size() < 20; ++i) {
    Frame f;
    if (!cam->PopFrame(&f, 200000)) continue;
    EXPECT_EQ(f.status, BufferStatus::kOk) << BufferStatusName(f.status);
    EXPECT_EQ(f.width, 128);
    EXPECT_EQ(f.height, 64);
    EXPECT_GT(f.host_timestamp_ns, 0u);
    const cv::Mat img(f.height, f.width, CV_8UC1, const_cast<uint8_t*>(f.data));
    std::string why;
    phases.push_back(RampPhase(img, &why));
    EXPECT_GE(phases.back(), 0) << why;
    ids.push_back(f.frame_id);
    cam->Requeue(&f);
  }
  cam->Stop();
  ASSERT_EQ(phases.size(), 20u) << "the fake delivered too few frames";
  for (size_t i = 1; i < phases.size(); ++i) {
    EXPECT_EQ(ids[i], ids[i - 1] == 65535 ? 1 : ids[i - 1] + 1) << "frame " << i;
    EXPECT_EQ(phases[i], (phases[i - 1] + 1) % 255) << "frame " << i;
  }
  const StreamCounters c = cam->counters();
  EXPECT_GE(c.completed, 20u);
  EXPECT_EQ(c.failed, 0u);
}

TEST_F(CaptureAravis, SoftwareTriggerRecordsEveryGroupInOrderBitExact) {
  std::unique_ptr<Camera> cam = StartFake("127.0.0.1", "TF01");
  ASSERT_TRUE(cam);
  const ConfigureResult r = cam->Configure(Small(TriggerMode::kSoftware));
  ASSERT_EQ(r.status, SettingStatus::kValid) << r.Summary();
  constexpr int kGroups = 40;  // the fake samples its trigger at 25 Hz: ~1.6 s
  RecorderOptions o;
  o.out_dir = *tmp_ / "rec";
  o.frames = kGroups;
  o.trigger = TriggerMode::kSoftware;
  o.group_timeout_ms = 3000;
  Recorder rec({cam.get()}, {r.actual}, o);
  const RecorderStats s = rec.Run();
  ASSERT_TRUE(s.error.empty()) << s.error;
  const CameraRecordStats& c = s.cameras[0];
  EXPECT_EQ(c.frames_written, kGroups);
  EXPECT_EQ(c.dropped, 0);
  EXPECT_EQ(c.frames_incomplete, 0);
  EXPECT_EQ(c.duplicates, 0);
  EXPECT_EQ(c.trigger_timeouts, 0);
  EXPECT_EQ(c.stream.failed, 0u);
  EXPECT_EQ(c.stream.underruns, 0u);
  EXPECT_EQ(s.groups_triggered, kGroups);

  const RecordingReader reader(*tmp_ / "rec");
  ASSERT_EQ(reader.num_cameras(), 1);
  EXPECT_EQ(reader.info().trigger_mode, "software");
  EXPECT_EQ(reader.info().cameras[0].width, 256);
  EXPECT_EQ(reader.info().cameras[0].height, 128);
  EXPECT_EQ(reader.info().cameras[0].pixel_format, "Mono8");
  const std::vector<FrameRecord>& frames = reader.frames(0);
  ASSERT_EQ(frames.size(), size_t(kGroups));
  int prev_phase = -1;
  for (int i = 0; i < kGroups; ++i) {
    EXPECT_EQ(frames[i].frame_index, i);
    EXPECT_EQ(frames[i].flags, uint32_t(kFrameOk));
    if (i > 0) {
      EXPECT_GT(frames[i].timestamp_ns, frames[i - 1].timestamp_ns);
    }
    const cv::Mat img = reader.ReadFrame(0, i);
    ASSERT_EQ(img.cols, 256);
    ASSERT_EQ(img.rows, 128);
    std::string why;
    const int phase = RampPhase(img, &why);
    ASSERT_GE(phase, 0) << "frame " << i << ": " << why;
    if (prev_phase >= 0) {
      EXPECT_EQ(phase, (prev_phase + 1) % 255) << "frame " << i;
    }
    prev_phase = phase;
  }
}

TEST_F(CaptureAravis, FreeRunThroughTheFrameIdWrapLosesNothing) {
  std::unique_ptr<Camera> cam = StartFake("127.0.0.1", "TF01");
  ASSERT_TRUE(cam);
  // The fake's GigE block id starts near 65000 and wraps 65535 -> 1 within ~600 frames.
  CameraSettings s = Small(TriggerMode::kFreeRun, 64, 32);
  s.frame_rate_hz = 200.0;
  const ConfigureResult r = cam->Configure(s);
  ASSERT_NE(r.status, SettingStatus::kInvalid) << r.Summary();
  constexpr int kFrames = 700;
  RecorderOptions o;
  // tmpfs when there is one: this test is about ids, not about the disk's fsync rate.
  o.out_dir = fs::is_directory("/dev/shm") ? std::string("/dev/shm/") +
                                                 fs::path(tmp_->path()).filename().string() + "_wrap"
                                           : *tmp_ / "rec";
  o.frames = kFrames;
  o.trigger = TriggerMode::kFreeRun;
  o.ring_slots = 1024;
  Recorder rec({cam.get()}, {r.actual}, o);
  const RecorderStats st = rec.Run();
  struct Cleanup {
    std::string dir;
    ~Cleanup() {
      std::error_code ec;
      fs::remove_all(dir, ec);
    }
  } cleanup{o.out_dir};
  ASSERT_TRUE(st.error.empty()) << st.error;
  const CameraRecordStats& c = st.cameras[0];
  EXPECT_EQ(c.frames_written, kFrames);
  // The ids really went through 65535 -> 1 (the fake starts near 65000).
  EXPECT_GT(c.first_frame_id, c.last_frame_id) << c.first_frame_id << " .. " << c.last_frame_id;
  EXPECT_EQ(c.dropped, 0);
  EXPECT_EQ(c.frames_incomplete, 0);
  EXPECT_EQ(c.duplicates, 0);
  const RecordingReader reader(o.out_dir);
  ASSERT_EQ(reader.frames(0).size(), size_t(kFrames));
  int prev_phase = -1;
  for (int i = 0; i < kFrames; ++i) {
    EXPECT_EQ(reader.frames(0)[i].frame_index, i);
    EXPECT_EQ(reader.frames(0)[i].flags, uint32_t(kFrameOk));
    std::string why;
    const int phase = RampPhase(reader.ReadFrame(0, i), &why);
    ASSERT_GE(phase, 0) << "frame " << i << ": " << why;
    if (prev_phase >= 0) {
      ASSERT_EQ(phase, (prev_phase + 1) % 255) << "frame " << i;
    }
    prev_phase = phase;
  }
}

TEST_F(CaptureAravis, TwoFakeProcessesOnTwoLoopbackAddressesRecordAlignedGroups) {
  // A second camera needs a second address that an interface really has.
  const std::string second = "127.0.0.2";
  const auto have = RunCommand("ip -4 addr show dev lo 2>&1");
  if (have.output.find(second + "/") == std::string::npos) {
    const auto add = RunCommand("ip addr add " + second + "/8 dev lo 2>&1");
    if (add.exit_code != 0)
      GTEST_SKIP() << "cannot add " << second << " to lo (needs root): " << add.output;
    added_address_ = second;
  }
  std::unique_ptr<Camera> a = StartFake("127.0.0.1", "TF01");
  std::unique_ptr<Camera> b = StartFake(second, "TF02");
  ASSERT_TRUE(a && b);
  EXPECT_NE(a->description().serial, b->description().serial);
  const ConfigureResult ra = a->Configure(Small(TriggerMode::kSoftware, 128, 96));
  const ConfigureResult rb = b->Configure(Small(TriggerMode::kSoftware, 160, 64));
  ASSERT_EQ(ra.status, SettingStatus::kValid) << ra.Summary();
  ASSERT_EQ(rb.status, SettingStatus::kValid) << rb.Summary();
  constexpr int kGroups = 30;
  RecorderOptions o;
  o.out_dir = *tmp_ / "rec2";
  o.frames = kGroups;
  o.trigger = TriggerMode::kSoftware;
  o.group_timeout_ms = 3000;
  o.camera_names = {"left", "right"};
  Recorder rec({a.get(), b.get()}, {ra.actual, rb.actual}, o);
  const RecorderStats s = rec.Run();
  ASSERT_TRUE(s.error.empty()) << s.error;
  for (const CameraRecordStats& c : s.cameras) {
    EXPECT_EQ(c.frames_written, kGroups) << c.name;
    EXPECT_EQ(c.dropped, 0) << c.name;
    EXPECT_EQ(c.frames_incomplete, 0) << c.name;
    EXPECT_EQ(c.trigger_timeouts, 0) << c.name;
  }
  const RecordingReader reader(*tmp_ / "rec2");
  EXPECT_EQ(reader.CompleteFrameIndices().size(), size_t(kGroups));
  for (int cam = 0; cam < 2; ++cam)
    for (int i = 0; i < kGroups; ++i) {
      std::string why;
      ASSERT_GE(RampPhase(reader.ReadFrame(cam, i), &why), 0) << cam << " " << i << ": " << why;
    }
  const RecordingSummary sum = SummarizeRecording(reader);
  EXPECT_EQ(sum.complete_groups, kGroups);
  EXPECT_EQ(sum.incomplete_groups, 0);
  // Both fire from one trigger thread in lockstep, but each fake samples its trigger on its own
  // 25 Hz tick (40 ms): a trigger that lands on a tick boundary reaches one camera a tick later
  // (measured: median 2.6 ms, max 51 ms over 100 groups). Bound: the median well inside one
  // tick, the worst case within two ticks plus scheduling slack.
  EXPECT_LT(sum.spread_median_ms, 40.0) << sum.Format();
  EXPECT_LT(sum.spread_max_ms, 120.0) << sum.Format();
}

TEST_F(CaptureAravis, InProcessFakeCamerasRecordTogether) {
  std::unique_ptr<Camera> a, b;
  try {
    a = OpenCamera("Fake_1");
    b = OpenCamera("Fake_1");
  } catch (const std::exception& e) {
    GTEST_SKIP() << "Aravis's in-process fake is not available: " << e.what();
  }
  EXPECT_EQ(a->description().protocol, "Fake");
  ConfigureResult ra = a->Configure(Small(TriggerMode::kFreeRun, 64, 48));
  ConfigureResult rb = b->Configure(Small(TriggerMode::kFreeRun, 64, 48));
  ASSERT_NE(ra.status, SettingStatus::kInvalid) << ra.Summary();
  ASSERT_NE(rb.status, SettingStatus::kInvalid) << rb.Summary();
  RecorderOptions o;
  o.out_dir = *tmp_ / "rec_fake";
  o.frames = 10;
  o.trigger = TriggerMode::kFreeRun;
  Recorder rec({a.get(), b.get()}, {ra.actual, rb.actual}, o);
  const RecorderStats s = rec.Run();
  ASSERT_TRUE(s.error.empty()) << s.error;
  for (const CameraRecordStats& c : s.cameras) {
    EXPECT_EQ(c.frames_written, 10) << c.name;
    EXPECT_EQ(c.dropped, 0) << c.name;
  }
  const RecordingReader reader(*tmp_ / "rec_fake");
  EXPECT_EQ(reader.CompleteFrameIndices().size(), 10u);
  std::string why;
  EXPECT_GE(RampPhase(reader.ReadFrame(1, 9), &why), 0) << why;
}

TEST_F(CaptureAravis, CliRecordThenInfoAndTheReaderOpensIt) {
  {
    std::unique_ptr<Camera> probe = StartFake("127.0.0.1", "TF01");
    ASSERT_TRUE(probe);
  }  // release the control channel for the CLI process
  const std::string out = *tmp_ / "cli_rec";
  const auto rec = RunCommand(std::string(TOMOFLUID_CLI) +
                              " capture record --camera 127.0.0.1 --out " + out +
                              " --frames 12 --trigger software --width 96 --height 80 2>&1");
  ASSERT_EQ(rec.exit_code, 0) << rec.output;
  EXPECT_NE(rec.output.find("12 written, 0 dropped"), std::string::npos) << rec.output;
  const auto info = RunCommand(std::string(TOMOFLUID_CLI) + " capture info " + out + " 2>&1");
  ASSERT_EQ(info.exit_code, 0) << info.output;
  EXPECT_NE(info.output.find("12 frames (indices 0..11), 0 missing"), std::string::npos)
      << info.output;
  // What `tomofluid recon` reads recordings with.
  const RecordingReader reader(out);
  EXPECT_EQ(reader.CompleteFrameIndices().size(), 12u);
  EXPECT_EQ(reader.ReadFrame(0, 11).cols, 96);
  for (const char* sub : {"list", "record", "info"}) {
    const auto help = RunCommand(std::string(TOMOFLUID_CLI) + " capture " + sub + " --help 2>&1");
    EXPECT_EQ(help.exit_code, 0) << sub << ": " << help.output;
  }
}

}  // namespace
}  // namespace tomofluid::capture
