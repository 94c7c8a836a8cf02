// Replay sources (recording, image sequence, video, MRAW), ReplayCamera's pacing and trigger
// behind the Camera interface, and the Recorder running unchanged on a replay.
#include "tomofluid/capture/replay.hpp"

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "test_checks.hpp"
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "test_helpers.hpp"
#include "tomofluid/capture/mraw.hpp"
#include "tomofluid/capture/recorder.hpp"

namespace tomofluid::capture {
namespace {

using tomofluid::testing::BitExact;
using tomofluid::testing::ErrorOf;
using tomofluid::testing::ReadText;
using tomofluid::testing::WriteText;

using tomofluid::testing::TempDir;
namespace fs = std::filesystem;

cv::Mat Pattern(int width, int height, int type, uint32_t seed, int max_value) {
  std::mt19937 rng(seed);
  cv::Mat m(height, width, type);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const int v = int(rng() % uint32_t(max_value + 1));
      if (type == CV_8UC1) m.at<uint8_t>(y, x) = uint8_t(v);
      else if (type == CV_16UC1) m.at<uint16_t>(y, x) = uint16_t(v);
      else m.at<float>(y, x) = float(v) * 0.25f;
    }
  return m;
}

void ExpectOneLineContaining(const std::string& msg, const std::string& needle) {
  EXPECT_NE(msg.find(needle), std::string::npos) << "message: " << msg << "\nmissing: " << needle;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << "not one line: " << msg;
}

// img_1.png .. img_n.png, deliberately without zero padding (natural order must sort them).
std::vector<cv::Mat> WriteSequence(const std::string& dir, int n, int type = CV_16UC1) {
  fs::create_directories(dir);
  std::vector<cv::Mat> images;
  for (int i = 0; i < n; ++i) {
    images.push_back(Pattern(24, 16, type, uint32_t(i), type == CV_8UC1 ? 255 : 4095));
    EXPECT_TRUE(cv::imwrite(dir + "/img_" + std::to_string(i + 1) + ".png", images.back()));
  }
  return images;
}

TEST(ReplaySequence, FolderInNaturalOrderWithTimestampsFromTheRate) {
  TempDir tmp("replay");
  const std::string dir = tmp / "seq";
  const std::vector<cv::Mat> images = WriteSequence(dir, 12);
  std::ofstream(dir + "/notes.txt") << "not an image";
  std::ofstream(dir + "/.img_0.png.tmp") << "hidden";
  SourceOptions o;
  o.frame_rate_hz = 500.0;
  o.bit_depth = 12;
  auto s = OpenImageSequence(dir, o);
  ASSERT_EQ(s->num_frames(), 12);
  EXPECT_EQ(s->camera().width, 24);
  EXPECT_EQ(s->camera().height, 16);
  EXPECT_EQ(s->camera().pixel_format, "Mono16");
  EXPECT_EQ(s->camera().bit_depth, 12);
  EXPECT_EQ(s->frame_rate_hz(), 500.0);
  for (int i : {11, 0, 9, 1, 10}) {  // img_10 .. img_12 after img_9
    const SourceFrame f = s->Read(i);
    EXPECT_EQ(f.frame_index, i);
    EXPECT_EQ(f.timestamp_ns, int64_t(i) * 2000000);
    EXPECT_TRUE(BitExact(f.image, images[size_t(i)])) << "position " << i;
  }
  EXPECT_THROW(s->Read(12), std::out_of_range);
}

TEST(ReplaySequence, GlobPickupsOnlyMatchingFiles) {
  TempDir tmp("replay");
  const std::string dir = tmp / "seq";
  const std::vector<cv::Mat> images = WriteSequence(dir, 5, CV_8UC1);
  ASSERT_TRUE(cv::imwrite(dir + "/other_1.png", images[0]));
  SourceOptions o;
  o.frame_rate_hz = 100.0;
  auto s = OpenFrameSource(dir + "/img_*.png", o);
  ASSERT_EQ(s->num_frames(), 5);
  EXPECT_EQ(s->camera().pixel_format, "Mono8");
  EXPECT_TRUE(BitExact(s->Read(4).image, images[4]));
  ExpectOneLineContaining(ErrorOf([&] { OpenFrameSource(dir + "/nothing_*.tif", o); }),
                          dir + "/nothing_*.tif: no file matches");
}

TEST(ReplaySequence, CorruptMissingOrMismatchedImageNamesTheFile) {
  TempDir tmp("replay");
  const std::string dir = tmp / "seq";
  WriteSequence(dir, 6);
  SourceOptions o;
  o.frame_rate_hz = 100.0;
  auto s = OpenImageSequence(dir, o);
  std::ofstream(dir + "/img_3.png", std::ios::trunc) << "garbage, not a PNG";
  ExpectOneLineContaining(ErrorOf([&] { s->Read(2); }), dir + "/img_3.png: unreadable or corrupt");
  ASSERT_TRUE(cv::imwrite(dir + "/img_4.png", cv::Mat(16, 25, CV_16UC1, cv::Scalar(1))));
  ExpectOneLineContaining(ErrorOf([&] { s->Read(3); }), dir + "/img_4.png: 25x16");
  ASSERT_TRUE(cv::imwrite(dir + "/img_5.png", cv::Mat(16, 24, CV_8UC1, cv::Scalar(1))));
  ExpectOneLineContaining(ErrorOf([&] { s->Read(4); }), dir + "/img_5.png: 24x16 CV_8UC1");
  fs::remove(dir + "/img_6.png");
  ExpectOneLineContaining(ErrorOf([&] { s->Read(5); }), dir + "/img_6.png: missing");
  EXPECT_NO_THROW(s->Read(0));
  // The first image is read at open: a corrupt start fails there.
  std::ofstream(dir + "/img_1.png", std::ios::trunc) << "x";
  ExpectOneLineContaining(ErrorOf([&] { OpenImageSequence(dir, o); }), dir + "/img_1.png");
  // Colour images and a missing frame rate are refused.
  const std::string colour = tmp / "colour";
  fs::create_directories(colour);
  ASSERT_TRUE(cv::imwrite(colour + "/c_1.png", cv::Mat(4, 4, CV_8UC3, cv::Scalar(1, 2, 3))));
  ExpectOneLineContaining(ErrorOf([&] { OpenImageSequence(colour, o); }),
                          colour + "/c_1.png: 3 channels");
  ExpectOneLineContaining(ErrorOf([&] { OpenImageSequence(dir, SourceOptions{}); }),
                          "no frame rate");
  const std::string empty = tmp / "empty";
  fs::create_directories(empty);
  ExpectOneLineContaining(ErrorOf([&] { OpenImageSequence(empty, o); }),
                          empty + ": no .tif, .tiff or .png images");
}

// A lossless grey video (FFV1), so decoded frames can be compared exactly.
std::vector<cv::Mat> WriteVideo(const std::string& path, int n, double fps) {
  cv::VideoWriter w(path, cv::VideoWriter::fourcc('F', 'F', 'V', '1'), fps, cv::Size(32, 24),
                    false);
  EXPECT_TRUE(w.isOpened()) << "OpenCV cannot write FFV1 to " << path;
  std::vector<cv::Mat> frames;
  for (int i = 0; i < n; ++i) {
    frames.push_back(Pattern(32, 24, CV_8UC1, uint32_t(100 + i), 255));
    w.write(frames.back());
  }
  return frames;
}

// A file cut short (a copy that stopped) must fail, not decode to a partial image.
TEST(ReplaySequence, TruncatedTiffOrPngIsAnErrorNamingIt) {
  TempDir tmp("replay");
  for (const char* ext : {".tif", ".png"}) {
    const std::string dir = tmp / (std::string("seq") + (ext + 1));
    fs::create_directories(dir);
    for (int i = 0; i < 3; ++i)
      ASSERT_TRUE(cv::imwrite(dir + "/f" + std::to_string(i) + ext,
                              Pattern(64, 48, CV_16UC1, uint32_t(i), 65535)));
    const std::string victim = dir + "/f1" + ext;
    fs::resize_file(victim, fs::file_size(victim) * 2 / 3);
    SourceOptions o;
    o.frame_rate_hz = 10.0;
    auto s = OpenImageSequence(dir, o);
    EXPECT_NO_THROW(s->Read(2));
    ExpectOneLineContaining(ErrorOf([&] { s->Read(1); }), victim + ": unreadable or corrupt");
  }
}

TEST(ReplayVideo, DecodesEveryFrameExactlyForwardAndBack) {
  TempDir tmp("replay");
  const std::string path = tmp / "run.avi";
  const std::vector<cv::Mat> frames = WriteVideo(path, 9, 50.0);
  SourceOptions o;
  auto s = OpenFrameSource(path, o);
  ASSERT_EQ(s->num_frames(), 9);
  EXPECT_EQ(s->frame_rate_hz(), 50.0);
  EXPECT_EQ(s->camera().pixel_format, "Mono8");
  EXPECT_EQ(s->camera().width, 32);
  for (int i : {0, 1, 2, 7, 3, 8, 8, 0}) {
    const SourceFrame f = s->Read(i);
    EXPECT_EQ(f.frame_index, i);
    EXPECT_EQ(f.timestamp_ns, int64_t(i) * 20000000);
    EXPECT_TRUE(BitExact(f.image, frames[size_t(i)])) << "frame " << i;
  }
  o.frame_rate_hz = 1000.0;
  EXPECT_EQ(OpenVideoSource(path, o)->Read(3).timestamp_ns, 3000000);
  std::ofstream(tmp / "bad.avi") << "not a video at all";
  ExpectOneLineContaining(ErrorOf([&] { OpenVideoSource(tmp / "bad.avi", o); }),
                          tmp / "bad.avi");
  ExpectOneLineContaining(ErrorOf([&] { OpenFrameSource(tmp / "none.avi", o); }),
                          tmp / "none.avi: missing");
}

TEST(ReplayVideo, CutOffFileDecodesUpToTheCutExactly) {
  TempDir tmp("replay");
  const std::string path = tmp / "cut.avi";
  const std::vector<cv::Mat> frames = WriteVideo(path, 12, 25.0);
  const auto size = fs::file_size(path);
  fs::resize_file(path, size * 6 / 10);
  auto s = OpenVideoSource(path, SourceOptions{});
  ASSERT_GT(s->num_frames(), 0);
  ASSERT_LT(s->num_frames(), 12);
  for (int64_t i = 0; i < s->num_frames(); ++i)
    EXPECT_TRUE(BitExact(s->Read(i).image, frames[size_t(i)])) << "frame " << i;
}

RecordingInfo TwoCameraInfo() {
  RecordingInfo info;
  info.frame_rate_hz = 200.0;
  info.trigger_mode = "software";
  info.start_time_ns = 1700000000000000000;
  info.quantity = "intensity";
  for (const char* name : {"left", "right"})
    info.cameras.push_back(RecordingCamera{name, 20, 10, "Mono16", 12, ""});
  return info;
}

TEST(ReplayRecording, OneCameraWithIndicesTimestampsAndFlags) {
  TempDir tmp("replay");
  const std::string dir = tmp / "rec";
  std::vector<cv::Mat> right;
  {
    RecordingWriter w(dir, TwoCameraInfo());
    for (int f : {10, 11, 13}) {
      FrameRecord r;
      r.frame_index = f;
      r.timestamp_ns = 1700000000000000000 + f * 5000000;
      r.flags = f == 13 ? kFrameDropBefore : kFrameOk;
      w.WriteFrame(0, r, Pattern(20, 10, CV_16UC1, uint32_t(f), 4095));
      right.push_back(Pattern(20, 10, CV_16UC1, uint32_t(1000 + f), 4095));
      w.WriteFrame(1, r, right.back());
    }
  }
  ExpectOneLineContaining(ErrorOf([&] { OpenRecordingSource(dir, SourceOptions{}); }),
                          "2 cameras (left, right)");
  SourceOptions o;
  o.recording_camera = "nope";
  ExpectOneLineContaining(ErrorOf([&] { OpenRecordingSource(dir, o); }), "no camera 'nope'");
  o.recording_camera = "right";
  auto s = OpenFrameSource(dir, o);
  ASSERT_EQ(s->num_frames(), 3);
  EXPECT_EQ(s->camera().name, "right");
  EXPECT_EQ(s->camera().bit_depth, 12);
  ASSERT_NE(s->recording_info(), nullptr);
  EXPECT_EQ(s->recording_info()->trigger_mode, "software");
  EXPECT_EQ(s->FrameIndexAt(2), 13);
  const SourceFrame f = s->Read(2);
  EXPECT_EQ(f.frame_index, 13);
  EXPECT_EQ(f.timestamp_ns, 1700000000000000000 + 13 * 5000000);
  EXPECT_EQ(f.flags, uint32_t(kFrameDropBefore));
  EXPECT_TRUE(BitExact(f.image, right[2]));
}

// An MRAW-backed ReplayCamera with n frames of 12 bit, at `rate_hz`.
std::unique_ptr<ReplayCamera> MrawCamera(const TempDir& tmp, int n, double rate_hz,
                                         ReplayOptions ro, std::vector<cv::Mat>* frames) {
  frames->clear();
  for (int i = 0; i < n; ++i) frames->push_back(Pattern(16, 8, CV_16UC1, uint32_t(i), 4095));
  MrawWriteOptions mo;
  mo.color_bit = 12;
  mo.record_rate_hz = rate_hz;
  WriteMraw(tmp / "cam", *frames, mo);
  return std::make_unique<ReplayCamera>(OpenMrawSource(tmp / "cam.cihx", SourceOptions{}), ro);
}

TEST(ReplayCamera, RealTimePacingDeliversAtTheSourceRate) {
  TempDir tmp("replay");
  std::vector<cv::Mat> frames;
  auto cam = MrawCamera(tmp, 6, 50.0, ReplayOptions{}, &frames);  // 20 ms apart
  const ConfigureResult r = cam->Configure(cam->NativeSettings());
  ASSERT_EQ(r.status, SettingStatus::kValid) << r.Summary();
  EXPECT_EQ(r.actual.pixel_format, "Mono12");
  cam->Start();
  const auto t0 = std::chrono::steady_clock::now();
  uint64_t last_host = 0;
  for (int i = 0; i < 6; ++i) {
    Frame f;
    ASSERT_TRUE(cam->PopFrame(&f, 2000000)) << "frame " << i;
    EXPECT_EQ(f.frame_id, uint64_t(i));
    EXPECT_EQ(f.device_timestamp_ns, uint64_t(i) * 20000000);
    EXPECT_GE(f.host_timestamp_ns, last_host);
    last_host = f.host_timestamp_ns;
    EXPECT_EQ(f.status, BufferStatus::kOk);
    ASSERT_EQ(f.size, 16u * 8u * 2u);
    EXPECT_EQ(std::memcmp(f.data, frames[size_t(i)].data, f.size), 0) << "frame " << i;
    cam->Requeue(&f);
  }
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // Five intervals of 20 ms; sleeping never returns early, so this bound is strict.
  EXPECT_GE(elapsed_s, 0.100);
  EXPECT_TRUE(cam->finished());
  Frame f;
  EXPECT_FALSE(cam->PopFrame(&f, 1000));  // no end of stream in the interface: a timeout
  EXPECT_EQ(cam->counters().completed, 6u);
  cam->Stop();
}

TEST(ReplayCamera, AsFastAsPossibleIgnoresTheRateAndRangeIsHonoured) {
  TempDir tmp("replay");
  std::vector<cv::Mat> frames;
  ReplayOptions ro;
  ro.as_fast_as_possible = true;
  ro.first = 2;
  ro.count = 4;
  // At the source's 1 Hz a paced replay holds the second frame until 1 s after Start; asked
  // with a timeout of 1 ms it returns no frame (PopFrame only waits for a frame due within its
  // timeout; tried: it fails here). Unpaced, every frame is there at once, however loaded the
  // machine: no clock is read to tell the two apart.
  auto cam = MrawCamera(tmp, 8, 1.0, ro, &frames);
  cam->Start();
  for (int i = 2; i < 6; ++i) {
    Frame f;
    ASSERT_TRUE(cam->PopFrame(&f, 1000)) << "source position " << i;
    EXPECT_EQ(f.frame_id, uint64_t(i));
    cam->Requeue(&f);
  }
  EXPECT_TRUE(cam->finished());
}

TEST(ReplayCamera, SoftwareTriggerDeliversOneFramePerTrigger) {
  TempDir tmp("replay");
  std::vector<cv::Mat> frames;
  auto cam = MrawCamera(tmp, 3, 1000.0, ReplayOptions{}, &frames);
  CameraSettings s = cam->NativeSettings();
  s.trigger = TriggerMode::kSoftware;
  ASSERT_EQ(cam->Configure(s).status, SettingStatus::kValid);
  cam->Start();
  Frame f;
  EXPECT_FALSE(cam->PopFrame(&f, 20000)) << "a frame without a trigger";
  cam->SoftwareTrigger();
  ASSERT_TRUE(cam->PopFrame(&f, 20000));
  EXPECT_EQ(f.frame_id, 0u);
  cam->Requeue(&f);
  EXPECT_FALSE(cam->PopFrame(&f, 20000)) << "one trigger, one frame";
  cam->SoftwareTrigger();
  cam->SoftwareTrigger();
  for (uint64_t id : {1u, 2u}) {
    ASSERT_TRUE(cam->PopFrame(&f, 20000));
    EXPECT_EQ(f.frame_id, id);
    cam->Requeue(&f);
  }
}

TEST(ReplayCamera, SettingsAReplayCannotHonourAreInvalid) {
  TempDir tmp("replay");
  std::vector<cv::Mat> frames;
  auto cam = MrawCamera(tmp, 2, 100.0, ReplayOptions{}, &frames);
  CameraSettings s = cam->NativeSettings();
  s.exposure_us = 100.0;
  ConfigureResult r = cam->Configure(s);
  EXPECT_EQ(r.status, SettingStatus::kInvalid);
  EXPECT_NE(r.Summary().find("exposure_us: asked 100, refused"), std::string::npos) << r.Summary();
  s = cam->NativeSettings();
  s.width = 8;
  EXPECT_EQ(cam->Configure(s).status, SettingStatus::kInvalid);
  s = cam->NativeSettings();
  s.pixel_format = "Mono8";
  EXPECT_EQ(cam->Configure(s).status, SettingStatus::kInvalid);
  s = cam->NativeSettings();
  s.width = 0;  // keep
  s.frame_rate_hz = 250.0;
  r = cam->Configure(s);
  EXPECT_EQ(r.status, SettingStatus::kValid) << r.Summary();
  EXPECT_EQ(*r.actual.frame_rate_hz, 250.0);
}

// The point of putting replay behind Camera: the Recorder runs on it unchanged.
TEST(ReplayCamera, RecorderRecordsAReplayBitExact) {
  TempDir tmp("replay");
  std::vector<cv::Mat> frames;
  ReplayOptions ro;
  ro.as_fast_as_possible = true;
  auto cam = MrawCamera(tmp, 8, 400.0, ro, &frames);
  const ConfigureResult cr = cam->Configure(cam->NativeSettings());
  ASSERT_EQ(cr.status, SettingStatus::kValid);
  RecorderOptions o;
  o.out_dir = tmp / "rec";
  o.frames = 8;
  o.trigger = TriggerMode::kFreeRun;
  o.timestamp_source = "device";
  Recorder recorder({cam.get()}, {cr.actual}, o);
  const RecorderStats stats = recorder.Run();
  ASSERT_TRUE(stats.error.empty()) << stats.error;
  EXPECT_EQ(stats.cameras[0].frames_written, 8);
  EXPECT_EQ(stats.cameras[0].dropped, 0);
  const RecordingReader reader(tmp / "rec");
  EXPECT_EQ(reader.info().cameras[0].pixel_format, "Mono16");
  EXPECT_EQ(reader.info().cameras[0].bit_depth, 12);
  EXPECT_EQ(reader.info().frame_rate_hz, 400.0);
  ASSERT_EQ(reader.frames(0).size(), 8u);
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(reader.frames(0)[size_t(i)].timestamp_ns, int64_t(i) * 2500000);
    EXPECT_TRUE(BitExact(reader.ReadFrame(0, i), frames[size_t(i)])) << "frame " << i;
  }
}

}  // namespace
}  // namespace tomofluid::capture
