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

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "arv_fake_fixture.hpp"
#include "test_checks.hpp"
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

// A real camera whose acquisition starts `delay` after the recorder starts it: what a camera
// that is slow to start (or plugged in late) looks like to the recorder. Start() only notes the
// time; the first PopFrame after the delay starts the camera.
class LateStartCamera : public Camera {
 public:
  LateStartCamera(Camera* camera, std::chrono::milliseconds delay)
      : camera_(camera), delay_(delay) {}
  const CameraDescription& description() const override { return camera_->description(); }
  ConfigureResult Configure(const CameraSettings& s) override { return camera_->Configure(s); }
  void Start() override { due_ = Clock::now() + delay_; }
  void Stop() override {
    if (started_) camera_->Stop();
    started_ = false;
  }
  void SoftwareTrigger() override {
    if (started_) camera_->SoftwareTrigger();
  }
  bool PopFrame(Frame* frame, int64_t timeout_us) override {
    if (!started_) {
      const auto now = Clock::now();
      if (now < due_) {
        std::this_thread::sleep_for(
            std::min<Clock::duration>(due_ - now, std::chrono::microseconds(timeout_us)));
        return false;
      }
      camera_->Start();
      started_ = true;
    }
    return camera_->PopFrame(frame, timeout_us);
  }
  void Requeue(Frame* frame) override { camera_->Requeue(frame); }
  StreamCounters counters() const override {
    return started_ ? camera_->counters() : StreamCounters();
  }
  uint64_t frame_id_period() const override { return camera_->frame_id_period(); }

 private:
  Camera* camera_;
  std::chrono::milliseconds delay_;
  Clock::time_point due_;
  std::atomic<bool> started_{false};
};

class CaptureAravis : public FakeCameraTest {
 protected:
  CaptureAravis() : FakeCameraTest("capture_aravis", std::chrono::seconds(120)) {}

  // Fakes on 127.0.0.1 and 127.0.0.2 (a second camera needs a second address that an
  // interface really has: added to lo if missing); false and *why (skip) if it cannot be.
  bool StartTwoFakes(std::unique_ptr<Camera>* a, std::unique_ptr<Camera>* b, std::string* why) {
    if (!HaveLoopbackAddress("127.0.0.2", why)) return false;
    *a = StartFake("127.0.0.1", "TF01");
    *b = StartFake("127.0.0.2", "TF02");
    return true;
  }

  // `tomofluid capture record --config <capture_rig> --out <out> <flags>`, the rig file
  // written first from `rig_text`.
  static tomofluid::testing::CommandResult RecordWithConfig(const std::string& capture_rig,
                                                            const std::string& rig_text,
                                                            const std::string& out,
                                                            const std::string& flags = "") {
    tomofluid::testing::WriteText(capture_rig, rig_text);
    return RunCommand(std::string(TOMOFLUID_CLI) + " capture record --config " + capture_rig +
                      " --out " + out + " " + flags + " 2>&1");
  }

  static CameraSettings Small(TriggerMode trigger, int width = 256, int height = 128) {
    CameraSettings s;
    s.pixel_format = "Mono8";
    s.width = width;
    s.height = height;
    s.trigger = trigger;
    return s;
  }

  // Configures two cameras free-running at `rate_hz`, 64x48 Mono8; their actual settings (a
  // setting refused fails the test).
  static std::vector<CameraSettings> FreeRunPair(Camera& a, Camera& b, double rate_hz) {
    CameraSettings s = Small(TriggerMode::kFreeRun, 64, 48);
    s.frame_rate_hz = rate_hz;
    std::vector<CameraSettings> actual;
    for (Camera* cam : {&a, &b}) {
      const ConfigureResult r = cam->Configure(s);
      EXPECT_NE(r.status, SettingStatus::kInvalid) << r.Summary();
      actual.push_back(r.actual);
    }
    return actual;
  }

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
  std::unique_ptr<Camera> a, b;
  std::string why;
  if (!StartTwoFakes(&a, &b, &why)) GTEST_SKIP() << why;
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

// The median over complete groups of |t(cam 0) - t(cam 1)| with camera 1's frames shifted by
// `shift` groups.
double MedianSpreadMs(const RecordingReader& reader, int64_t shift) {
  std::vector<double> spreads;
  for (const FrameRecord& a : reader.frames(0))
    for (const FrameRecord& b : reader.frames(1))
      if (b.frame_index == a.frame_index + shift)
        spreads.push_back(std::abs(double(a.timestamp_ns - b.timestamp_ns)) * 1e-6);
  if (spreads.empty()) return 1e9;
  std::sort(spreads.begin(), spreads.end());
  return spreads[spreads.size() / 2];
}

TEST_F(CaptureAravis, ALateCameraLeavesTheGroupsBeforeItIncompleteNeverMisaligned) {
  std::unique_ptr<Camera> a, b_real;
  std::string why;
  if (!StartTwoFakes(&a, &b_real, &why)) GTEST_SKIP() << why;
  ASSERT_TRUE(a && b_real);
  // Free-running at 50 Hz; camera b's acquisition starts 1 s after camera a's.
  constexpr double kRateHz = 50.0;
  const std::vector<CameraSettings> settings = FreeRunPair(*a, *b_real, kRateHz);
  LateStartCamera b(b_real.get(), std::chrono::milliseconds(1000));
  // 4 s: camera b's stream was seen to start 1 s to 2.1 s after it was asked (group 55 to 112 on
  // an idle machine), so 120 groups left it too few to check, and the test skipped itself.
  constexpr int kGroups = 200;
  RecorderOptions o;
  o.out_dir = *tmp_ / "rec_late";
  o.frames = kGroups;
  o.trigger = TriggerMode::kFreeRun;
  Recorder rec({a.get(), &b}, settings, o);
  const RecorderStats st = rec.Run();
  ASSERT_TRUE(st.error.empty()) << st.error;
  const CameraRecordStats& early = st.cameras[0];
  const CameraRecordStats& late = st.cameras[1];
  EXPECT_EQ(early.first_group, 0);
  EXPECT_EQ(early.dropped, 0);
  // Every group unless the fake stalled and went on on a later schedule (a loaded machine): its
  // later frames then go to the groups of their time and the groups between stay without it.
  if (early.regroups == 0) {
    EXPECT_EQ(early.frames_written, kGroups);
  }
  // The late camera joined at a later group and recorded the groups from there (all of them
  // unless the two free-running fakes drifted and it was re-matched: then a group is skipped,
  // or a frame that found its group taken is left out, and counted).
  ASSERT_GT(late.first_group, 0) << "camera b started 1 s late but joined at group 0";
  // Camera b joins about 50 to 110 groups in. A machine so loaded that the fakes' processes starve
  // (seen: group 526 with four busy loops beside a test at nice 19) leaves nothing to check.
  if (late.first_group > kGroups - 10)
    GTEST_SKIP() << "camera b joined at group " << late.first_group << " of " << kGroups
                 << ": the machine is too loaded to test the alignment";
  EXPECT_EQ(late.dropped, 0);
  if (late.regroups == 0) {
    EXPECT_EQ(late.frames_written, kGroups - late.first_group);
  }

  const RecordingReader reader(o.out_dir);
  ASSERT_EQ(reader.frames(1).size(), size_t(late.frames_written));
  ASSERT_GT(late.frames_written, 0) << "camera b joined at group " << late.first_group;
  EXPECT_EQ(reader.frames(1).front().frame_index, late.first_group);
  // Joining late (or moving to a later group) is not a drop: no frame carries the flag. A
  // frame may be flagged off schedule (the fake sends its first frame at once, then the next
  // on its grid less than a period later; a loaded host delays some): its group is then not
  // complete.
  for (const FrameRecord& r : reader.frames(1))
    EXPECT_EQ(r.flags & ~uint32_t(kFrameOffSchedule), uint32_t(kFrameOk));
  // A group is complete when both cameras have a frame in it and neither is off schedule. The
  // early camera may miss a group of the late one (a fake delayed past a slot skips it without a
  // gap in its ids; CI saw 5 under load), and that group may hold an off-schedule frame too, so
  // the count is taken per group, not by subtracting the two kinds.
  std::map<int64_t, bool> early_on_schedule;
  for (const FrameRecord& r : reader.frames(0))
    early_on_schedule[r.frame_index] = (r.flags & kFrameOffSchedule) == 0;
  int64_t both_on_schedule = 0;
  for (const FrameRecord& r : reader.frames(1)) {
    const auto it = early_on_schedule.find(r.frame_index);
    both_on_schedule += !(r.flags & kFrameOffSchedule) && it != early_on_schedule.end() &&
                        it->second;
  }
  const RecordingSummary sum = SummarizeRecording(reader);
  EXPECT_EQ(sum.complete_groups, both_on_schedule) << sum.Format();
  EXPECT_EQ(sum.complete_groups, int64_t(reader.CompleteFrameIndices().size()));
  std::set<int64_t> groups;
  for (int cam = 0; cam < 2; ++cam)
    for (const FrameRecord& r : reader.frames(cam)) groups.insert(r.frame_index);
  EXPECT_EQ(sum.complete_groups + sum.incomplete_groups, int64_t(groups.size())) << sum.Format();
  EXPECT_EQ(reader.frames(0).size(), size_t(early.frames_written));
  // Aligned: each complete group pairs the two cameras' frames nearest in time. Two
  // independently free-running cameras are some phase apart; the right pairing is off by at
  // most half a period, a pairing one group off by at least half a period. (The median over
  // 90 to 150 groups is immune to a few frames delayed by a loaded machine.)
  // (The first groups of camera b, for the failure message; on a loaded machine it may have
  // joined only a frame or two before the end, and camera a may lack one of those groups.)
  std::string times;
  ASSERT_FALSE(reader.frames(0).empty());
  const int64_t t0 = reader.frames(0).front().timestamp_ns;
  for (size_t i = 0; i < std::min<size_t>(4, reader.frames(1).size()); ++i) {
    const FrameRecord& rb = reader.frames(1)[i];
    std::string a = "none";
    for (const FrameRecord& ra : reader.frames(0))
      if (ra.frame_index == rb.frame_index)
        a = fmt::format("{:.3f} ms", (ra.timestamp_ns - t0) * 1e-6);
    times += fmt::format("group {}: a {}, b {:.3f} ms\n", rb.frame_index, a,
                         (rb.timestamp_ns - t0) * 1e-6);
  }
  SCOPED_TRACE(times);
  const double half_period_ms = 0.5e3 / kRateHz;
  const double aligned = MedianSpreadMs(reader, 0);
  EXPECT_LE(aligned, MedianSpreadMs(reader, 1) + 1.0) << sum.Format();
  EXPECT_LE(aligned, MedianSpreadMs(reader, -1) + 1.0) << sum.Format();
  EXPECT_LE(aligned, half_period_ms + 2.0) << sum.Format();
  // Every frame is the fake's, in order (camera b's frames left out are the only gaps).
  for (int cam = 0; cam < 2; ++cam) {
    int prev = -1;
    int64_t skipped = 0;
    for (const FrameRecord& r : reader.frames(cam)) {
      const int phase = RampPhase(reader.ReadFrame(cam, r.frame_index), &why);
      ASSERT_GE(phase, 0) << cam << " " << r.frame_index << ": " << why;
      if (prev >= 0) {
        const int step = (phase - prev + 255) % 255;
        EXPECT_GE(step, 1) << cam << " " << r.frame_index;
        skipped += step - 1;
      }
      prev = phase;
    }
    EXPECT_EQ(skipped, cam == 0 ? 0 : late.unmatched) << cam;
  }
}

// The failure of the grouping benchmark, planted: two free-running fakes, each stopped
// (SIGSTOP) for 200 ms in turn. A fake that goes on sends one frame at once, then draws on its
// CLOCK_REALTIME grid again, 5 periods later, without a gap in its frame ids, as a loaded host
// makes it do by chance. With device timestamps in the index (both fakes draw on the same grid)
// a right group has a spread of the fakes' wake-up latency (that first frame after a stop: up to
// half a period, or it is flagged off schedule), a group one frame off at least a period minus
// that latency. The recorder of commit 0e00b9c, in this scene: max spreads of 166 and 192 ms
// (the stopped reference dragged the other camera), 5 and 6 groups over half a period.
TEST_F(CaptureAravis, AFakeStoppedAndResumedOnAShiftedScheduleDragsNoOtherCamera) {
  std::unique_ptr<Camera> a, b;
  std::string why;
  if (!StartTwoFakes(&a, &b, &why)) GTEST_SKIP() << why;
  ASSERT_TRUE(a && b);
  constexpr double kRateHz = 25.0;  // half a period (20 ms) well above wake-up latency under load
  const std::vector<CameraSettings> settings = FreeRunPair(*a, *b, kRateHz);
  constexpr int kGroups = 90;
  RecorderOptions o;
  o.out_dir = *tmp_ / "rec_stop";
  o.frames = kGroups;
  o.trigger = TriggerMode::kFreeRun;
  o.timestamp_source = "device";
  std::thread stopper([this] {
    for (size_t i = 0; i < 2; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1200));
      ::kill(fakes_[i]->pid(), SIGSTOP);
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      ::kill(fakes_[i]->pid(), SIGCONT);
    }
  });
  Recorder rec({a.get(), b.get()}, settings, o);
  const RecorderStats st = rec.Run();
  stopper.join();
  ASSERT_TRUE(st.error.empty()) << st.error;
  for (const CameraRecordStats& c : st.cameras) EXPECT_GE(c.regroups, 1) << c.name;
  const RecordingReader reader(o.out_dir);
  const RecordingSummary sum = SummarizeRecording(reader);
  // Over half a period only by a frame sent at a resume (one per stop, and only if it lands
  // within a millisecond of the tolerance, where host delay decides); never a period off.
  EXPECT_LE(sum.groups_over_half_period, 2) << sum.Format();
  EXPECT_LT(sum.spread_max_ms, 0.75e3 / kRateHz) << sum.Format();
  // Each stop leaves the groups of its 200 ms (5 periods) without that camera.
  EXPECT_GE(sum.incomplete_groups, 2 * 4) << sum.Format();
  EXPECT_GE(sum.complete_groups, kGroups / 2) << sum.Format();
}

TEST_F(CaptureAravis, ALateCameraUnderSoftwareTriggerJoinsAtTheGroupItAnswers) {
  std::unique_ptr<Camera> a, b_real;
  std::string why;
  if (!StartTwoFakes(&a, &b_real, &why)) GTEST_SKIP() << why;
  ASSERT_TRUE(a && b_real);
  const ConfigureResult ra = a->Configure(Small(TriggerMode::kSoftware, 64, 48));
  const ConfigureResult rb = b_real->Configure(Small(TriggerMode::kSoftware, 64, 48));
  ASSERT_EQ(ra.status, SettingStatus::kValid) << ra.Summary();
  ASSERT_EQ(rb.status, SettingStatus::kValid) << rb.Summary();
  // Camera b starts acquiring 700 ms late: the triggers before that reach no camera (the
  // wrapper drops them), so those groups time out for b.
  LateStartCamera b(b_real.get(), std::chrono::milliseconds(700));
  constexpr int kGroups = 30;
  RecorderOptions o;
  o.out_dir = *tmp_ / "rec_late_sw";
  o.frames = kGroups;
  o.trigger = TriggerMode::kSoftware;
  o.group_timeout_ms = 250;
  Recorder rec({a.get(), &b}, {ra.actual, rb.actual}, o);
  const RecorderStats st = rec.Run();
  ASSERT_TRUE(st.error.empty()) << st.error;
  const CameraRecordStats& late = st.cameras[1];
  EXPECT_EQ(st.cameras[0].frames_written, kGroups);
  ASSERT_GT(late.first_group, 0);
  // Every group from the one it joined at, each frame answering that group's trigger: the
  // groups it missed are exactly the ones that timed out for it.
  EXPECT_EQ(late.frames_written, kGroups - late.first_group);
  EXPECT_EQ(late.trigger_timeouts, late.first_group);
  EXPECT_EQ(late.dropped, 0);
  const RecordingReader reader(o.out_dir);
  const RecordingSummary sum = SummarizeRecording(reader);
  EXPECT_EQ(sum.incomplete_groups, late.first_group) << sum.Format();
  // Same trigger, same group: the two frames of a group are one fake trigger tick (40 ms)
  // apart at most, plus scheduling slack (as in the two-fake test above); one group off would
  // be a whole group period (>= 40 ms at the fake's 25 Hz tick) on every group.
  EXPECT_LT(sum.spread_median_ms, 40.0) << sum.Format();
  for (const FrameRecord& r : reader.frames(1)) {
    EXPECT_EQ(r.flags, uint32_t(kFrameOk)) << r.frame_index;
    ASSERT_GE(RampPhase(reader.ReadFrame(1, r.frame_index), &why), 0) << why;
  }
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
  // Free-running cameras start independently: one whose first frame comes after the first
  // group's tolerance joins at a later group (logged; ALateCamera... tests that path), so under
  // load a camera may miss group 0 (seen in CI: joined at group 1, 9 frames). What must hold:
  // from the group it joined at, every camera has every frame up to group 9, none dropped, and
  // every group from the last join on is complete.
  const RecordingReader reader(*tmp_ / "rec_fake");
  ASSERT_EQ(reader.num_cameras(), 2);
  int64_t last_join = 0;
  for (int c = 0; c < 2; ++c) {
    const std::vector<FrameRecord>& frames = reader.frames(c);
    ASSERT_FALSE(frames.empty()) << c;
    const int64_t join = frames.front().frame_index;
    EXPECT_LE(join, 3) << "camera " << c << " joined very late";
    last_join = std::max(last_join, join);
    EXPECT_EQ(int64_t(frames.size()), 10 - join) << c;
    for (std::size_t k = 0; k < frames.size(); ++k)
      EXPECT_EQ(frames[k].frame_index, join + int64_t(k)) << c;
  }
  for (const CameraRecordStats& c : s.cameras) EXPECT_EQ(c.dropped, 0) << c.name;
  EXPECT_EQ(int64_t(reader.CompleteFrameIndices().size()), 10 - last_join);
  std::string why;
  EXPECT_GE(RampPhase(reader.ReadFrame(1, 9), &why), 0) << why;
}

// `capture record --config`: the rig file drives the camera; --frames and --seconds bound the
// recording; flags override the file.
TEST_F(CaptureAravis, CliRecordFromAConfigWithFramesAndWithSeconds) {
  {
    std::unique_ptr<Camera> probe = StartFake("127.0.0.1", "TF01");
    ASSERT_TRUE(probe);
  }  // release the control channel for the CLI process
  const std::string config = *tmp_ / "rig.yaml";
  const std::string rig_text = R"(recording:
  trigger: free_run
  frames: 1000
cameras:
  - id: 127.0.0.1
    name: top
    pixel_format: Mono8
    width: 128
    height: 96
    frame_rate_hz: 50.0
)";
  const std::string by_frames = *tmp_ / "rec_frames";
  const auto r1 = RecordWithConfig(config, rig_text, by_frames, "--frames 15 --width 96");
  ASSERT_EQ(r1.exit_code, 0) << r1.output;
  EXPECT_NE(r1.output.find("top (127.0.0.1): 15 written, 0 dropped"), std::string::npos)
      << r1.output;
  {
    const RecordingReader reader(by_frames);
    ASSERT_EQ(reader.num_cameras(), 1);
    EXPECT_EQ(reader.info().cameras[0].name, "top");
    EXPECT_EQ(reader.info().cameras[0].width, 96);  // the flag overrode the file's 128
    EXPECT_EQ(reader.info().cameras[0].height, 96);
    EXPECT_EQ(reader.info().trigger_mode, "free_run");
    EXPECT_DOUBLE_EQ(reader.info().frame_rate_hz, 50.0);
    ASSERT_EQ(reader.frames(0).size(), 15u);
    std::string why;
    EXPECT_GE(RampPhase(reader.ReadFrame(0, 14), &why), 0) << why;
  }
  const std::string by_seconds = *tmp_ / "rec_seconds";
  const auto r2 = RecordWithConfig(config, rig_text, by_seconds, "--seconds 1.5");
  ASSERT_EQ(r2.exit_code, 0) << r2.output;
  const RecordingReader reader(by_seconds);
  const size_t n = reader.frames(0).size();
  // 1.5 s at 50 Hz is 75 frames; the bounds only say it stopped on time rather than at the
  // file's 1000 frames, and that it recorded (a loaded machine starts the camera late).
  EXPECT_GE(n, 10u);
  EXPECT_LT(n, 1000u);
  for (size_t i = 0; i < n; ++i) EXPECT_EQ(reader.frames(0)[i].frame_index, int64_t(i));
  EXPECT_EQ(reader.info().cameras[0].width, 128);
}

// The issue's done-when: `tomofluid recon` reads a recording that `tomofluid capture record`
// made, from two fake cameras driven by a capture rig file, with a rig.yaml that has a camera
// per recording camera (orthographic, 90 degrees apart).
TEST_F(CaptureAravis, ReconReadsARecordingThatCaptureRecordMadeFromTwoCameras) {
  {
    std::unique_ptr<Camera> a, b;
    std::string why;
    if (!StartTwoFakes(&a, &b, &why)) GTEST_SKIP() << why;
    ASSERT_TRUE(a && b);
  }  // release the control channels for the CLI process
  const std::string rec = *tmp_ / "rec_for_recon";
  const auto r = RecordWithConfig(*tmp_ / "capture.yaml", R"(recording:
  trigger: software
  frames: 3
cameras:
  - id: 127.0.0.1
    name: side
    pixel_format: Mono8
    width: 64
    height: 48
  - id: 127.0.0.2
    name: front
    pixel_format: Mono8
    width: 64
    height: 48
)",
                                  rec);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string cli = TOMOFLUID_CLI;
  // 64x48 pixels at 1000 px/m see a 64 x 48 mm window; the volume fits inside both views.
  const std::string rig = *tmp_ / "rig.yaml";
  tomofluid::testing::WriteText(rig, R"(cameras:
  - name: side
    imagersize: [64, 48]
    model: orthographic
    intrinsics: [1000.0, 1000.0, 31.5, 23.5]
    rt_cam_from_world: [0, 0, 0, 0, 0, 0.3]
  - name: front
    imagersize: [64, 48]
    model: orthographic
    intrinsics: [1000.0, 1000.0, 31.5, 23.5]
    rt_cam_from_world: [0, 1.5707963267948966, 0, 0, 0, 0.3]
volume:
  min_m: [-0.02, -0.02, -0.02]
  max_m: [0.02, 0.02, 0.02]
  voxel_size_m: 0.002
)");
  // The fake's pixels are intensities (its ramp): recon needs their flat level.
  const std::string config = *tmp_ / "recon.yaml";
  tomofluid::testing::WriteText(
      config, tomofluid::testing::ReadText(std::string(TOMOFLUID_SOURCE_DIR) +
                                           "/configs/recon/fast.yaml") +
                  "input:\n  flat_level: 255.0\n");
  const std::string out = *tmp_ / "recon_out";
  const auto recon = RunCommand(cli + " recon --rig " + rig + " --recording " + rec +
                                " --config " + config + " --out " + out + " 2>&1");
  ASSERT_EQ(recon.exit_code, 0) << recon.output;
  for (int f = 0; f < 3; ++f)
    EXPECT_TRUE(fs::exists(out + "/density/" + fmt::format("frame_{:06d}.npy", f))) << recon.output;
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
