// The recorder when things go wrong, with the real GigE Vision fake (arv-fake-gv-camera-0.8 on
// loopback, arv_fake_fixture.hpp) and the real CLI process:
//   - `kill -9` of `tomofluid capture record` mid-recording: the reader and `capture recover`
//     keep every complete frame, none corrupt;
//   - a full disk (a 1 MiB tmpfs mounted for the test): one clean error line naming the path,
//     a non-zero exit, and the recording readable up to the last complete frame;
//   - packet loss injected by the fake (-r, per mille of GVSP packets): every damaged buffer is
//     flagged per frame in index.csv (or skipped when asked), never written as good;
//   - the camera vanishing mid-recording (its process killed): a clear error, the data kept.
// Every frame's pixels are checked against the fake's ramp, whose phase must advance with the
// frame index, so a frame that is torn, stale or misplaced fails.
// Skipped with a message without Aravis, without the fake program, or (full disk) without the
// right to mount a tmpfs.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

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

using tomofluid::testing::ExpectOneLineError;
using tomofluid::testing::ReadText;
using tomofluid::testing::RunCommand;
using tomofluid::testing::TempDir;
namespace fs = std::filesystem;
using namespace fake_gv;

// A loaded 2-core machine (parallel ctest, benchmarks) can stall a process for seconds.
constexpr auto kProgressTimeout = std::chrono::seconds(60);

// Complete lines after the header in a camera's index.csv (0 if absent).
int IndexLines(const std::string& index_path) {
  const std::string t = ReadText(index_path);
  int n = 0;
  for (char c : t) n += c == '\n';
  return std::max(0, n - 1);
}

// A child process running the CLI with its stdout+stderr in a log file.
class CliProcess {
 public:
  ~CliProcess() {
    if (pid_ > 0) {  // only our own child
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  void Start(const std::vector<std::string>& args, const std::string& log) {
    log_ = log;
    std::vector<std::string> all = {TOMOFLUID_CLI};
    all.insert(all.end(), args.begin(), args.end());
    pid_ = fake_gv::SpawnLogged(std::move(all), log);
  }
  bool Running() {
    if (pid_ <= 0) return false;
    if (::waitpid(pid_, &status_, WNOHANG) == pid_) pid_ = -1;
    return pid_ > 0;
  }
  // Waits for the exit (bounded); the wait status, or nullopt if it is still running.
  std::optional<int> Wait(std::chrono::seconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (Running()) {
      if (Clock::now() > deadline) return std::nullopt;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return status_;
  }
  void Kill9() {
    ASSERT_GT(pid_, 0);
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, &status_, 0);
    pid_ = -1;
  }
  int status() const { return status_; }
  std::string Log() const { return ReadText(log_); }

 private:
  pid_t pid_ = -1;
  int status_ = 0;
  std::string log_;
};

// Every listed frame of camera 0 must read; unflagged frames must carry the fake's ramp with
// the phase the frame index predicts (from the first good frame). Returns the number of frames
// flagged incomplete, and in *broken how many of those fail the ramp.
int CheckFrames(const RecordingReader& reader, int* broken = nullptr) {
  int flagged = 0, torn = 0;
  int64_t ref_index = -1;
  int ref_phase = 0;
  for (const FrameRecord& r : reader.frames(0)) {
    cv::Mat img;
    try {
      img = reader.ReadFrame(0, r.frame_index);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "frame " << r.frame_index << ": " << e.what();
      continue;
    }
    std::string why;
    const int phase = RampPhase(img, &why);
    if (r.flags & kFrameIncomplete) {
      ++flagged;
      if (phase < 0) ++torn;
      continue;
    }
    EXPECT_GE(phase, 0) << "frame " << r.frame_index << " (flags " << r.flags << "): " << why;
    if (phase < 0) continue;
    if (ref_index < 0) {
      ref_index = r.frame_index;
      ref_phase = phase;
    } else {
      EXPECT_EQ(phase, int((ref_phase + (r.frame_index - ref_index)) % 255))
          << "frame " << r.frame_index << " is not the frame its index says";
    }
  }
  if (broken) *broken = torn;
  return flagged;
}

class CaptureRobust : public FakeCameraTest {
 protected:
  // The same lock as every other fake-camera test (other worktrees' runs included): one
  // process at a time binds GVCP on 127.0.0.1.
  CaptureRobust() : FakeCameraTest("capture_robust", std::chrono::seconds(300)) {}
  void TearDown() override {
    FakeCameraTest::TearDown();
    if (!mounted_.empty()) {
      const auto r = RunCommand("umount '" + mounted_ + "' 2>&1");
      EXPECT_EQ(r.exit_code, 0) << "umount " << mounted_ << ": " << r.output;
    }
  }

  // Mounts a 1 MiB tmpfs (unmounted in TearDown), starts the fake and records 256x256 Mono8
  // frames (64 KiB each) with `storage` until the disk is full, after about 15 frames; *out is
  // the recording. False (and *why) if it cannot mount: the test is then skipped.
  bool RecordOntoAFullDisk(const std::string& storage, std::string* out,
                           tomofluid::testing::CommandResult* result, std::string* why) {
    const std::string mnt = *tmp_ / "small_disk";
    fs::create_directories(mnt);
    const auto m =
        RunCommand("mount -t tmpfs -o size=1m tomofluid_test_full_disk '" + mnt + "' 2>&1");
    if (m.exit_code != 0) {
      *why = "cannot mount a 1 MiB tmpfs for the full-disk test (needs root or CAP_SYS_ADMIN): " +
             m.output;
      return false;
    }
    mounted_ = mnt;
    EXPECT_TRUE(StartFake());
    *out = mnt + "/rec";
    *result = RunCommand(std::string(TOMOFLUID_CLI) + " capture record --camera 127.0.0.1 --out " +
                         *out + " --frames 500 --trigger free_run --frame-rate 50 --width 256 "
                         "--height 256 --storage " + storage + " 2>&1");
    return true;
  }

  // The one fake of these tests, on 127.0.0.1.
  std::unique_ptr<Camera> StartFake(const std::vector<std::string>& extra = {}) {
    return FakeCameraTest::StartFake("127.0.0.1", "TFR1", extra);
  }

  // Waits until the CLI has indexed `lines` frames; false (test failed) if it exits or stalls.
  bool WaitForFrames(CliProcess& cli, const std::string& index, int lines) {
    const auto deadline = Clock::now() + kProgressTimeout;
    while (IndexLines(index) < lines) {
      if (!cli.Running()) {
        ADD_FAILURE() << "the recorder exited early:\n" << cli.Log();
        return false;
      }
      if (Clock::now() > deadline) {
        ADD_FAILURE() << "only " << IndexLines(index) << " frames after the timeout:\n" << cli.Log();
        return false;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return true;
  }

  std::string mounted_;
};

std::vector<std::string> RecordArgs(const std::string& out, int frames, int width, int height,
                                    double rate_hz) {
  return {"capture",      "record",           "--camera",           "127.0.0.1",
          "--out",        out,                "--frames",           std::to_string(frames),
          "--trigger",    "free_run",         "--frame-rate",       std::to_string(rate_hz),
          "--width",      std::to_string(width), "--height",        std::to_string(height)};
}

TEST_F(CaptureRobust, Kill9MidRecordingLosesNoCompleteFrame) {
  ASSERT_TRUE(StartFake());  // released at once: the CLI process takes the control channel
  const std::string out = *tmp_ / "rec";
  CliProcess cli;
  cli.Start(RecordArgs(out, 1000000, 256, 128, 100.0), *tmp_ / "record.log");
  // Well into the recording: the writer is mid-stream (encode, temp file, rename, index).
  ASSERT_TRUE(WaitForFrames(cli, out + "/cam0/index.csv", 40));
  cli.Kill9();
  ASSERT_TRUE(WIFSIGNALED(cli.status()) && WTERMSIG(cli.status()) == SIGKILL) << cli.status();

  std::size_t listed = 0;
  {
    const RecordingReader reader(out);  // a cut-off last index line is tolerated
    listed = reader.frames(0).size();
    EXPECT_GE(listed, 40u);
    EXPECT_EQ(CheckFrames(reader), 0);  // nothing flagged: no loss on loopback at this rate
    for (const FrameRecord& r : reader.frames(0))
      EXPECT_EQ(r.flags & kFrameIncomplete, 0u) << r.frame_index;
  }
  const auto rec = RunCommand(std::string(TOMOFLUID_CLI) + " capture recover " + out + " 2>&1");
  ASSERT_EQ(rec.exit_code, 0) << rec.output;
  // Every complete frame stays: recover drops none of what the index lists.
  const std::string kept = "cam0: " + std::to_string(listed) + " frame(s) listed, " +
                           std::to_string(listed) + " kept, 0 dropped";
  EXPECT_NE(rec.output.find(kept), std::string::npos) << rec.output;
  const RecordingReader after(out);
  EXPECT_EQ(after.frames(0).size(), listed);
  EXPECT_EQ(CheckFrames(after), 0);
  for (const auto& e : fs::directory_iterator(out + "/cam0"))
    EXPECT_FALSE(e.path().filename().string().rfind(".", 0) == 0)
        << "leftover temporary file " << e.path();
}

TEST_F(CaptureRobust, FullDiskIsOneCleanErrorAndTheRecordingStaysReadable) {
  std::string out, why;
  tomofluid::testing::CommandResult r;
  if (!RecordOntoAFullDisk("raw", &out, &r, &why)) GTEST_SKIP() << why;
  EXPECT_NE(r.exit_code, 0) << r.output;
  // One error line, naming the file that did not fit and why.
  std::vector<std::string> errors;
  std::istringstream lines(r.output);
  for (std::string line; std::getline(lines, line);) {
    const size_t at = line.find("tomofluid: error:");
    if (at != std::string::npos) errors.push_back(line.substr(at));
  }
  ASSERT_EQ(errors.size(), 1u) << r.output;
  EXPECT_NE(errors[0].find(out + "/cam0/"), std::string::npos) << errors[0];
  EXPECT_NE(errors[0].find("No space left on device"), std::string::npos) << errors[0];

  const RecordingReader reader(out);
  const std::size_t n = reader.frames(0).size();
  EXPECT_GE(n, 5u);
  EXPECT_LT(n, 500u);
  EXPECT_EQ(CheckFrames(reader), 0);
  for (std::size_t i = 0; i < n; ++i) EXPECT_EQ(reader.frames(0)[i].frame_index, int64_t(i));
  // Nothing half-written is left beside the indexed frames: the container ends with the last
  // indexed frame (the cut-off write was trimmed), and no temporary file is left.
  for (const auto& e : fs::directory_iterator(out + "/cam0")) {
    const std::string name = e.path().filename().string();
    EXPECT_NE(name[0], '.') << "leftover " << name;
  }
  ASSERT_TRUE(reader.is_container(0));
  EXPECT_EQ(fs::file_size(out + "/cam0/" + kRawContainerFile), n * 256 * 256);
}

TEST_F(CaptureRobust, FullDiskWithTiffStorageKeepsEveryIndexedImage) {
  std::string out, why;
  tomofluid::testing::CommandResult r;
  if (!RecordOntoAFullDisk("tiff", &out, &r, &why)) GTEST_SKIP() << why;
  ExpectOneLineError(r, out + "/cam0/");
  EXPECT_NE(r.output.find("No space left on device"), std::string::npos) << r.output;
  const RecordingReader reader(out);
  const std::size_t n = reader.frames(0).size();
  EXPECT_GE(n, 5u);
  EXPECT_EQ(CheckFrames(reader), 0);
  // No image without its index line, no leftover temporary file.
  int images = 0;
  for (const auto& e : fs::directory_iterator(out + "/cam0")) {
    const std::string name = e.path().filename().string();
    EXPECT_NE(name[0], '.') << "leftover " << name;
    images += name.rfind("frame_", 0) == 0;
  }
  EXPECT_EQ(images, int(n));
}

TEST_F(CaptureRobust, PacketLossIsFlaggedPerFrameAndNeverWrittenAsGood) {
  // 2 % of GVSP packets lost; a 256x128 frame is ~25 packets, so ~40 % of frames are hit.
  // (This Aravis fake does not honour resend requests, so lost packets stay lost.)
  std::unique_ptr<Camera> cam = StartFake({"-r", "20"});
  ASSERT_TRUE(cam);
  CameraSettings s;
  s.pixel_format = "Mono8";
  s.width = 256;
  s.height = 128;
  s.trigger = TriggerMode::kFreeRun;
  s.frame_rate_hz = 100.0;
  const ConfigureResult cr = cam->Configure(s);
  ASSERT_NE(cr.status, SettingStatus::kInvalid) << cr.Summary();
  constexpr int kFrames = 200;

  for (const bool write_incomplete : {true, false}) {
    SCOPED_TRACE(write_incomplete ? "write_incomplete" : "skip incomplete");
    RecorderOptions o;
    o.out_dir = *tmp_ / (write_incomplete ? "rec_flagged" : "rec_skipped");
    o.frames = kFrames;
    o.trigger = TriggerMode::kFreeRun;
    o.write_incomplete = write_incomplete;
    Recorder rec({cam.get()}, {cr.actual}, o);
    const RecorderStats st = rec.Run();
    ASSERT_TRUE(st.error.empty()) << st.error;
    const CameraRecordStats& c = st.cameras[0];
    // Detected: by the stream and by the recorder, buffer by buffer.
    EXPECT_GT(c.stream.missing_packets, 0u);
    EXPECT_GT(c.stream.failed, 0u);
    EXPECT_GE(c.frames_incomplete, 10) << "2 % packet loss hit fewer frames than expected";

    const RecordingReader reader(o.out_dir);
    int torn = 0;
    const int flagged = CheckFrames(reader, &torn);  // every unflagged frame is intact
    EXPECT_EQ(flagged, c.frames_incomplete - c.incomplete_skipped);
    EXPECT_EQ(SummarizeRecording(reader).cameras[0].flagged_incomplete, flagged);
    if (write_incomplete) {
      EXPECT_EQ(c.incomplete_skipped, 0);
      EXPECT_EQ(flagged, c.frames_incomplete);
      // The flag matters: most damaged frames really have holes (stale pixels).
      EXPECT_GE(torn, flagged / 2) << torn << " of " << flagged << " flagged frames torn";
    } else {
      EXPECT_EQ(flagged, 0);
      EXPECT_EQ(c.incomplete_skipped, c.frames_incomplete);
      // A skipped frame leaves a gap that the next written frame reports.
      int drop_flags = 0;
      for (const FrameRecord& r : reader.frames(0)) drop_flags += (r.flags & kFrameDropBefore) != 0;
      EXPECT_GT(drop_flags, 0);
    }
  }
}

TEST_F(CaptureRobust, VanishingCameraIsAClearErrorAndTheDataIsKept) {
  ASSERT_TRUE(StartFake());
  const std::string out = *tmp_ / "rec";
  CliProcess cli;
  cli.Start(RecordArgs(out, 1000000, 128, 64, 50.0), *tmp_ / "record.log");
  ASSERT_TRUE(WaitForFrames(cli, out + "/cam0/index.csv", 20));
  fakes_.back()->Kill(SIGKILL);  // the camera is gone, mid-stream
  const auto t0 = Clock::now();
  const std::optional<int> status = cli.Wait(std::chrono::seconds(60));
  ASSERT_TRUE(status) << "the recorder did not give up on the vanished camera:\n" << cli.Log();
  const double took_s = std::chrono::duration<double>(Clock::now() - t0).count();
  EXPECT_TRUE(WIFEXITED(*status) && WEXITSTATUS(*status) == 1) << cli.Log();
  const std::string log = cli.Log();
  const size_t at = log.find("tomofluid: error: camera '127.0.0.1': ");
  ASSERT_NE(at, std::string::npos) << log;
  const std::string error = log.substr(at, log.find('\n', at) - at);
  EXPECT_TRUE(error.find("connection lost") != std::string::npos ||
              error.find("no frame for") != std::string::npos)
      << error;
  // The recorder's stall timeout (5 s) or Aravis's heartbeat, then stopping a camera that no
  // longer answers (GVCP retries: measured 8 s), plus slack for a loaded machine.
  EXPECT_LT(took_s, 45.0) << error;

  const RecordingReader reader(out);
  ASSERT_GE(reader.frames(0).size(), 20u);
  // Every frame intact, except that the one in flight when the camera died may have arrived in
  // part: then it is the last one, flagged incomplete (CI saw this once).
  EXPECT_LE(CheckFrames(reader), 1);
  for (std::size_t k = 0; k + 1 < reader.frames(0).size(); ++k)
    EXPECT_EQ(reader.frames(0)[k].flags & kFrameIncomplete, 0u) << "frame " << k;
  // The final report still went out, with what was written.
  EXPECT_NE(log.find("cam0 (127.0.0.1): " + std::to_string(reader.frames(0).size()) + " written"),
            std::string::npos)
      << log;
}

}  // namespace
}  // namespace tomofluid::capture
