// The recorder against a scripted in-memory camera: planted drops (id gaps, across the GigE
// wrap), incomplete buffers and wrong-size buffers must show up in index.csv flags and in the
// counters; good frames must reach the files bit-exactly. No hardware, no network.
#include "tomofluid/capture/recorder.hpp"

#include <chrono>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "test_helpers.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/capture/recording_summary.hpp"

namespace tomofluid::capture {
namespace {

using tomofluid::testing::TempDir;

// One scripted delivery.
struct ScriptFrame {
  uint64_t id;
  BufferStatus status = BufferStatus::kOk;
  int width = 0;        // 0 = the configured size
  uint64_t host_ns = 0;  // 0 = 1 s + id us
};

// The pixel value of frame id `id` at (x, y): distinct per frame and per pixel.
uint8_t Pattern(uint64_t id, int x, int y) { return uint8_t((x + 3 * y + 7 * id) % 251); }

// A Camera that delivers a script: all at once in free run, one entry per SoftwareTrigger in
// software mode. Thread-safe like the interface demands.
class ScriptedCamera : public Camera {
 public:
  ScriptedCamera(std::string id, std::vector<ScriptFrame> script, int width, int height)
      : script_(std::move(script)), width_(width), height_(height) {
    desc_.id = std::move(id);
    desc_.protocol = "Scripted";
  }
  const CameraDescription& description() const override { return desc_; }
  uint64_t frame_id_period() const override { return 65535; }
  ConfigureResult Configure(const CameraSettings& s) override {
    ConfigureResult r;
    r.actual = s;
    r.actual.width = width_;
    r.actual.height = height_;
    trigger_ = s.trigger;
    return r;
  }
  void Start() override {
    std::lock_guard<std::mutex> lock(mutex_);
    released_ = trigger_ == TriggerMode::kFreeRun ? script_.size() : 0;
  }
  void Stop() override {}
  void SoftwareTrigger() override {
    std::lock_guard<std::mutex> lock(mutex_);
    triggers_++;
    if (released_ < script_.size()) released_++;
    cv_.notify_all();
  }
  bool PopFrame(Frame* f, int64_t timeout_us) override {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!cv_.wait_for(lock, std::chrono::microseconds(timeout_us),
                      [&] { return next_ < released_; }))
      return false;
    const ScriptFrame& s = script_[next_++];
    *f = Frame();
    f->frame_id = s.id;
    f->status = s.status;
    f->width = s.width > 0 ? s.width : width_;
    f->height = height_;
    f->bytes_per_pixel = 1;
    f->pixel_format = "Mono8";
    f->host_timestamp_ns = s.host_ns > 0 ? s.host_ns : 1000000000ull + s.id * 1000;
    f->device_timestamp_ns = s.id;
    auto* buf = new std::vector<uint8_t>(size_t(f->width) * size_t(f->height));
    for (int y = 0; y < f->height; ++y)
      for (int x = 0; x < f->width; ++x) (*buf)[size_t(y) * f->width + x] = Pattern(s.id, x, y);
    f->data = buf->data();
    f->size = buf->size();
    f->token = buf;
    return true;
  }
  void Requeue(Frame* f) override {
    delete static_cast<std::vector<uint8_t>*>(f->token);
    f->token = nullptr;
    requeued_++;
  }
  StreamCounters counters() const override { return {}; }
  int triggers() {
    std::lock_guard<std::mutex> lock(mutex_);
    return triggers_;
  }
  int requeued() const { return requeued_; }

 private:
  CameraDescription desc_;
  std::vector<ScriptFrame> script_;
  int width_, height_;
  TriggerMode trigger_ = TriggerMode::kFreeRun;
  std::mutex mutex_;
  std::condition_variable cv_;
  size_t released_ = 0, next_ = 0;
  int triggers_ = 0;
  std::atomic<int> requeued_{0};
};

CameraSettings Configured(Camera& cam, TriggerMode trigger) {
  CameraSettings s;
  s.trigger = trigger;
  return cam.Configure(s).actual;
}

RecorderOptions Options(const std::string& out, int64_t frames, TriggerMode trigger) {
  RecorderOptions o;
  o.out_dir = out;
  o.frames = frames;
  o.trigger = trigger;
  // Scripted frames come at once (free run) or on the trigger (software); no test here waits
  // for a group to time out, so a timeout could only be a grab thread that a loaded machine did
  // not run in time (with 200 ms, as before, a trigger_timeouts the tests expect to be 0). Far
  // above any scheduling delay, the counts do not depend on the machine's load.
  o.group_timeout_ms = 60'000;
  o.nominal_frame_rate_hz = 50.0;
  return o;
}

TEST(CaptureRecorder, FreeRunWithPlantedDropsAcrossTheWrapFlagsEveryGap) {
  TempDir tmp("recorder_drops");
  // ids 65533, 65534, [65535 lost], 1, 2, [3, 4 lost], 5, 6 -> indices 0 1 3 4 7 8.
  ScriptedCamera cam("scripted0",
                     {{65533}, {65534}, {1}, {2}, {5}, {6}, {7}, {8}, {9}, {10}}, 32, 16);
  const CameraSettings settings = Configured(cam, TriggerMode::kFreeRun);
  Recorder rec({&cam}, {settings}, Options(tmp / "rec", 10, TriggerMode::kFreeRun));
  const RecorderStats s = rec.Run();
  ASSERT_TRUE(s.error.empty()) << s.error;
  ASSERT_EQ(s.cameras.size(), 1u);
  EXPECT_EQ(s.cameras[0].dropped, 3);
  EXPECT_EQ(s.cameras[0].frames_written, 7);  // indices 0 1 3 4 7 8 9; id 10 = index 10 >= 10
  EXPECT_EQ(cam.requeued(), s.cameras[0].frames_received);

  const RecordingReader reader(tmp / "rec");
  const std::vector<FrameRecord>& f = reader.frames(0);
  const std::vector<int64_t> indices = {0, 1, 3, 4, 7, 8, 9};
  const std::vector<uint64_t> ids = {65533, 65534, 1, 2, 5, 6, 7};
  ASSERT_EQ(f.size(), indices.size());
  for (size_t i = 0; i < f.size(); ++i) {
    EXPECT_EQ(f[i].frame_index, indices[i]);
    const bool gap = i > 0 && indices[i] != indices[i - 1] + 1;
    EXPECT_EQ(f[i].flags, gap ? uint32_t(kFrameDropBefore) : uint32_t(kFrameOk)) << i;
    const cv::Mat img = reader.ReadFrame(0, f[i].frame_index);
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x)
        ASSERT_EQ(img.at<uint8_t>(y, x), Pattern(ids[i], x, y)) << "frame " << i;
  }
  const RecordingSummary sum = SummarizeRecording(reader);
  EXPECT_EQ(sum.cameras[0].missing, 3);
  EXPECT_EQ(sum.cameras[0].flagged_drop_before, 2);
}

TEST(CaptureRecorder, IncompleteBuffersAreFlaggedAndWrongSizesSkippedAndCounted) {
  TempDir tmp("recorder_incomplete");
  ScriptedCamera cam("scripted0",
                     {{10},
                      {11, BufferStatus::kMissingPackets},
                      {12, BufferStatus::kOk, 8},  // wrong width: cannot be written
                      {13, BufferStatus::kTimeout},
                      {14},
                      {14},  // duplicate id
                      {15}},
                     32, 16);
  const CameraSettings settings = Configured(cam, TriggerMode::kFreeRun);
  Recorder rec({&cam}, {settings}, Options(tmp / "rec", 6, TriggerMode::kFreeRun));
  const RecorderStats s = rec.Run();
  ASSERT_TRUE(s.error.empty()) << s.error;
  const CameraRecordStats& c = s.cameras[0];
  EXPECT_EQ(c.frames_incomplete, 3);
  EXPECT_EQ(c.incomplete_skipped, 1);
  EXPECT_EQ(c.duplicates, 1);
  EXPECT_EQ(c.frames_written, 5);
  const RecordingReader reader(tmp / "rec");
  const std::vector<FrameRecord>& f = reader.frames(0);
  ASSERT_EQ(f.size(), 5u);
  EXPECT_EQ(f[0].flags, uint32_t(kFrameOk));
  EXPECT_EQ(f[1].flags, uint32_t(kFrameIncomplete));
  EXPECT_EQ(f[2].frame_index, 3);  // index 2 skipped: the next written frame says so
  EXPECT_EQ(f[2].flags, uint32_t(kFrameIncomplete | kFrameDropBefore));
  EXPECT_EQ(f[3].flags, uint32_t(kFrameOk));
  EXPECT_EQ(f[4].frame_index, 5);
}

TEST(CaptureRecorder, SkipIncompleteWritesOnlyGoodBuffers) {
  TempDir tmp("recorder_skip");
  ScriptedCamera cam("scripted0", {{1}, {2, BufferStatus::kMissingPackets}, {3}}, 16, 8);
  RecorderOptions o = Options(tmp / "rec", 3, TriggerMode::kFreeRun);
  o.write_incomplete = false;
  Recorder rec({&cam}, {Configured(cam, TriggerMode::kFreeRun)}, o);
  const RecorderStats s = rec.Run();
  ASSERT_TRUE(s.error.empty()) << s.error;
  EXPECT_EQ(s.cameras[0].incomplete_skipped, 1);
  const RecordingReader reader(tmp / "rec");
  ASSERT_EQ(reader.frames(0).size(), 2u);
  for (const FrameRecord& r : reader.frames(0)) EXPECT_EQ(r.flags & kFrameIncomplete, 0u);
  EXPECT_EQ(reader.frames(0)[1].flags, uint32_t(kFrameDropBefore));
}

TEST(CaptureRecorder, SoftwareTriggerFiresEveryCameraOncePerGroup) {
  TempDir tmp("recorder_trigger");
  constexpr int kGroups = 20;
  std::vector<ScriptFrame> a, b;
  for (int i = 0; i < kGroups; ++i) {
    a.push_back({uint64_t((65530 + i - 1) % 65535 + 1)});  // crosses the wrap
    b.push_back({uint64_t(100 + i)});
  }
  ScriptedCamera cam_a("a", a, 24, 12), cam_b("b", b, 20, 10);
  RecorderOptions o = Options(tmp / "rec", kGroups, TriggerMode::kSoftware);
  o.camera_names = {"left", "right"};
  Recorder rec({&cam_a, &cam_b},
               {Configured(cam_a, TriggerMode::kSoftware), Configured(cam_b, TriggerMode::kSoftware)},
               o);
  const RecorderStats s = rec.Run();
  ASSERT_TRUE(s.error.empty()) << s.error;
  EXPECT_EQ(s.groups_triggered, kGroups);
  EXPECT_EQ(cam_a.triggers(), kGroups);
  EXPECT_EQ(cam_b.triggers(), kGroups);
  for (const CameraRecordStats& c : s.cameras) {
    EXPECT_EQ(c.frames_written, kGroups) << c.name;
    EXPECT_EQ(c.dropped, 0) << c.name;
    EXPECT_EQ(c.trigger_timeouts, 0) << c.name;
  }
  const RecordingReader reader(tmp / "rec");
  EXPECT_EQ(reader.info().trigger_mode, "software");
  EXPECT_EQ(reader.CameraIndex("left"), 0);
  EXPECT_EQ(reader.CompleteFrameIndices().size(), size_t(kGroups));
  EXPECT_EQ(reader.info().cameras[1].width, 20);
}

// Free run, two cameras at 50 Hz (Options' nominal rate): camera a stalls after its 20th frame
// and goes on 100 ms (5 periods) later without a gap in its ids, as Aravis's fake does under
// load. Its later frames go to the groups of their time, the 5 groups of the stall stay without
// it (incomplete, no drop flag), and camera b's frames stay in theirs, whichever camera the
// grouper took as its reference (the grab threads race).
TEST(CaptureRecorder, FreeRunCameraThatStallsOnAShiftedScheduleMovesOnlyItself) {
  TempDir tmp("recorder_stall");
  constexpr int kGroups = 60;
  constexpr uint64_t kT0 = 1'800'000'000'000'000'000ull;
  constexpr uint64_t kPeriodNs = 20'000'000;
  std::vector<ScriptFrame> a, b;
  // More frames than groups: a camera stops at the first frame decided past the last group.
  for (uint64_t id = 1; id <= 70; ++id) {
    const uint64_t stall = id > 20 ? 5 * kPeriodNs : 0;
    a.push_back({id, BufferStatus::kOk, 0, kT0 + (id - 1) * kPeriodNs + stall});
    b.push_back({id + 500, BufferStatus::kOk, 0, kT0 + (id - 1) * kPeriodNs + 1'000'000});
  }
  ScriptedCamera cam_a("a", a, 16, 8), cam_b("b", b, 16, 8);
  RecorderOptions o = Options(tmp / "rec", kGroups, TriggerMode::kFreeRun);
  o.ring_slots = 128;  // the script arrives at once: no ring overflow
  Recorder rec({&cam_a, &cam_b},
               {Configured(cam_a, TriggerMode::kFreeRun), Configured(cam_b, TriggerMode::kFreeRun)},
               o);
  const RecorderStats s = rec.Run();
  ASSERT_TRUE(s.error.empty()) << s.error;
  EXPECT_EQ(s.cameras[0].regroups, 1);
  EXPECT_EQ(s.cameras[1].regroups, 0);
  for (const CameraRecordStats& c : s.cameras) {
    EXPECT_EQ(c.dropped, 0) << c.name;
    EXPECT_EQ(c.unmatched, 0) << c.name;
  }
  const RecordingReader reader(tmp / "rec");
  ASSERT_EQ(reader.frames(0).size(), size_t(kGroups - 5));
  ASSERT_EQ(reader.frames(1).size(), size_t(kGroups));
  for (const FrameRecord& r : reader.frames(0)) {
    // Frame id k was taken at group k - 1 before the stall and k - 1 + 5 after it.
    const uint64_t id = r.frame_index < 20 ? uint64_t(r.frame_index) + 1 : r.frame_index - 5 + 1;
    EXPECT_TRUE(r.frame_index < 20 || r.frame_index >= 25) << r.frame_index;
    EXPECT_EQ(r.timestamp_ns, int64_t(kT0 + uint64_t(r.frame_index) * kPeriodNs))
        << r.frame_index;
    EXPECT_EQ(r.flags, uint32_t(kFrameOk)) << r.frame_index;
    const cv::Mat img = reader.ReadFrame(0, r.frame_index);
    EXPECT_EQ(img.at<uint8_t>(3, 5), Pattern(id, 5, 3)) << r.frame_index;
  }
  for (const FrameRecord& r : reader.frames(1)) EXPECT_EQ(r.flags, uint32_t(kFrameOk));
  const RecordingSummary sum = SummarizeRecording(reader);
  EXPECT_EQ(sum.complete_groups, kGroups - 5) << sum.Format();
  EXPECT_EQ(sum.incomplete_groups, 5) << sum.Format();
  EXPECT_EQ(sum.groups_over_half_period, 0) << sum.Format();
  EXPECT_NEAR(sum.spread_max_ms, 1.0, 1e-6) << sum.Format();
}

TEST(CaptureRecorder, RefusesAnExistingRecordingBeforeStartingCameras) {
  TempDir tmp("recorder_exists");
  ScriptedCamera cam("scripted0", {{1}}, 8, 8);
  {
    Recorder rec({&cam}, {Configured(cam, TriggerMode::kFreeRun)},
                 Options(tmp / "rec", 1, TriggerMode::kFreeRun));
    ASSERT_TRUE(rec.Run().error.empty());
  }
  ScriptedCamera cam2("scripted1", {{1}}, 8, 8);
  Recorder rec({&cam2}, {Configured(cam2, TriggerMode::kFreeRun)},
               Options(tmp / "rec", 1, TriggerMode::kFreeRun));
  try {
    rec.Run();
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("already exists"), std::string::npos) << e.what();
  }
}

TEST(CaptureRecorder, OptionsCheckNamesTheField) {
  RecorderOptions o;
  o.out_dir = "x";
  o.frames = 0;
  EXPECT_NE(o.Check().find("frames = 0"), std::string::npos);
  o.frames = 1;
  o.timestamp_source = "gps";
  EXPECT_NE(o.Check().find("timestamp_source"), std::string::npos);
  CameraSettings s;
  s.num_buffers = 1;
  EXPECT_NE(s.Check().find("num_buffers = 1"), std::string::npos);
}

}  // namespace
}  // namespace tomofluid::capture
