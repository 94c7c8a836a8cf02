// Recording folder I/O: round trips, crash leftovers, and every reader error naming its file.
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/capture/recover.hpp"

#include <csignal>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>

#include <sys/resource.h>

#include <gtest/gtest.h>

#include "test_checks.hpp"
#include <opencv2/imgcodecs.hpp>

#include "test_helpers.hpp"

namespace tomofluid::capture {
namespace {

using tomofluid::testing::BitExact;
using tomofluid::testing::ErrorOf;
using tomofluid::testing::ReadText;
using tomofluid::testing::RunCommand;
using tomofluid::testing::WriteText;

using tomofluid::testing::TempDir;
namespace fs = std::filesystem;

RecordingInfo MakeInfo(const std::vector<std::string>& formats, int width = 100,
                       int height = 150) {
  RecordingInfo info;
  info.frame_rate_hz = 100.0;
  info.trigger_mode = "synthetic";
  info.start_time_ns = 1700000000123456789;
  info.quantity = "optical_depth";
  for (size_t i = 0; i < formats.size(); ++i) {
    RecordingCamera c;
    c.name = "cam" + std::to_string(i);
    c.width = width;
    c.height = height;
    c.pixel_format = formats[i];
    c.bit_depth = formats[i] == "Mono8" ? 8 : formats[i] == "Mono16" ? 12 : 32;
    c.notes = i == 0 ? "first: \"quoted\" note" : "";
    info.cameras.push_back(c);
  }
  return info;
}

// A random image of the pixel format; float images span many exponents so a lossy path shows.
cv::Mat RandomImage(const RecordingCamera& c, uint32_t seed) {
  std::mt19937 rng(seed);
  const int type = PixelFormatCvType(c.pixel_format);
  cv::Mat m(c.height, c.width, type);
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x) {
      if (type == CV_8UC1) m.at<uint8_t>(y, x) = uint8_t(rng());
      if (type == CV_16UC1) m.at<uint16_t>(y, x) = uint16_t(rng() & 0x0fff);
      if (type == CV_32FC1)
        m.at<float>(y, x) = std::ldexp(float(rng()) / 4294967296.0f, int(rng() % 40) - 20) *
                            ((rng() & 1) ? 1.0f : -1.0f);
    }
  return m;
}

// Runs f, expects std::runtime_error (or a subclass) whose message contains every needle.
template <typename F>
void ExpectErrorContaining(F f, const std::vector<std::string>& needles) {
  try {
    f();
    ADD_FAILURE() << "no exception thrown";
  } catch (const std::exception& e) {
    const std::string msg = e.what();
    for (const std::string& n : needles)
      EXPECT_NE(msg.find(n), std::string::npos) << "message: " << msg << "\nmissing: " << n;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "message is not one line: " << msg;
  }
}

TEST(Recording, RoundTripAllPixelFormatsBitExact) {
  TempDir tmp("rec");
  const std::string dir = tmp / "rec";
  const RecordingInfo info = MakeInfo({"Mono8", "Mono16", "Mono32f"});
  std::vector<std::vector<cv::Mat>> images(3);
  {
    RecordingWriter writer(dir, info);
    for (int f = 0; f < 3; ++f)
      for (int c = 0; c < 3; ++c) {
        images[c].push_back(RandomImage(info.cameras[c], 1000 * c + f));
        FrameRecord r;
        r.frame_index = 10 + f;
        r.timestamp_ns = info.start_time_ns + f * 10000000;
        r.flags = f == 1 ? kFrameDropBefore : kFrameOk;
        writer.WriteFrame(c, r, images[c].back());
      }
  }
  EXPECT_TRUE(fs::exists(dir + "/cam2/frame_000011.tiff"));
  EXPECT_EQ(ReadText(dir + "/cam0/index.csv"),
            "frame_index,timestamp_ns,flags,file\n"
            "10,1700000000123456789,0,frame_000010.tiff\n"
            "11,1700000000133456789,2,frame_000011.tiff\n"
            "12,1700000000143456789,0,frame_000012.tiff\n");
  // The schema as written, key for key.
  const std::string yaml = ReadText(dir + "/recording.yaml");
  for (const char* line : {"format_version: 1\n", "frame_rate_hz: 100.0\n",
                           "trigger_mode: synthetic\n", "start_time_ns: 1700000000123456789\n",
                           "quantity: optical_depth\n", "- name: cam0\n", "width: 100\n",
                           "height: 150\n", "pixel_format: Mono32f\n", "bit_depth: 12\n",
                           "notes: \"\"\n"})
    EXPECT_NE(yaml.find(line), std::string::npos) << line << " not in:\n" << yaml;

  const RecordingReader reader(dir);
  ASSERT_EQ(reader.num_cameras(), 3);
  EXPECT_EQ(reader.info().frame_rate_hz, 100.0);
  EXPECT_EQ(reader.info().trigger_mode, "synthetic");
  EXPECT_EQ(reader.info().start_time_ns, info.start_time_ns);
  EXPECT_EQ(reader.info().quantity, "optical_depth");
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(reader.info().cameras[c].name, info.cameras[c].name);
    EXPECT_EQ(reader.info().cameras[c].pixel_format, info.cameras[c].pixel_format);
    EXPECT_EQ(reader.info().cameras[c].bit_depth, info.cameras[c].bit_depth);
    EXPECT_EQ(reader.info().cameras[c].notes, info.cameras[c].notes);
    EXPECT_EQ(reader.CameraIndex(info.cameras[c].name), c);
    ASSERT_EQ(reader.frames(c).size(), 3u);
    EXPECT_EQ(reader.frames(c)[1].flags, uint32_t(kFrameDropBefore));
    EXPECT_EQ(reader.frames(c)[2].timestamp_ns, info.start_time_ns + 20000000);
    for (int f = 0; f < 3; ++f)
      EXPECT_TRUE(BitExact(reader.ReadFrame(c, 10 + f), images[c][f]))
          << "camera " << c << " frame " << f;
  }
  EXPECT_EQ(reader.CameraIndex("nope"), -1);
  EXPECT_EQ(reader.CompleteFrameIndices(), (std::vector<int64_t>{10, 11, 12}));
  EXPECT_THROW(reader.ReadFrame(0, 13), std::out_of_range);
}

TEST(Recording, CompleteFrameIndicesSkipsAFrameOneCameraMissed) {
  TempDir tmp("rec");
  const RecordingInfo info = MakeInfo({"Mono8", "Mono8"}, 16, 12);
  {
    RecordingWriter writer(tmp / "rec", info);
    for (int f = 0; f < 5; ++f)
      for (int c = 0; c < 2; ++c) {
        if (c == 1 && f == 2) continue;  // camera 1 dropped frame 2
        FrameRecord r;
        r.frame_index = f;
        r.timestamp_ns = f * 1000;
        r.flags = (c == 1 && f == 3) ? kFrameDropBefore : kFrameOk;
        writer.WriteFrame(c, r, RandomImage(info.cameras[c], f));
      }
  }
  const RecordingReader reader(tmp / "rec");
  EXPECT_EQ(reader.frames(0).size(), 5u);
  EXPECT_EQ(reader.frames(1).size(), 4u);
  EXPECT_EQ(reader.CompleteFrameIndices(), (std::vector<int64_t>{0, 1, 3, 4}));
  EXPECT_THROW(reader.ReadFrame(1, 2), std::out_of_range);
}

// Writes a one-camera Mono32f recording with n frames of constant value = frame index.
std::string WriteSmallRecording(const TempDir& tmp, int n, int width = 20, int height = 10) {
  const std::string dir = tmp / "rec";
  RecordingWriter writer(dir, MakeInfo({"Mono32f"}, width, height));
  for (int f = 0; f < n; ++f) {
    FrameRecord r;
    r.frame_index = f;
    r.timestamp_ns = 1000 * f;
    writer.WriteFrame(0, r, cv::Mat(height, width, CV_32FC1, cv::Scalar(float(f))));
  }
  return dir;
}

TEST(Recording, TruncatedLastIndexLineIsIgnored) {
  TempDir tmp("rec");
  const std::string dir = WriteSmallRecording(tmp, 3);
  const std::string index = dir + "/cam0/index.csv";
  const std::string full = ReadText(index);
  // A crash mid-append: no newline at the end.
  WriteText(index, full + "3,3000,0,frame_0000");
  {
    const RecordingReader reader(dir);
    EXPECT_EQ(reader.frames(0).size(), 3u);
    EXPECT_EQ(reader.ReadFrame(0, 2).at<float>(0, 0), 2.0f);
  }
  // A zero-filled tail that a filesystem may leave: a complete-looking but wrong last line.
  WriteText(index, full + std::string(5, '\0') + "\n");
  EXPECT_EQ(RecordingReader(dir).frames(0).size(), 3u);
  // The same damage in the middle is an error naming the file and line.
  WriteText(index, "frame_index,timestamp_ns,flags,file\n0,0,0,frame_000000.tiff\n1,1000\n"
                   "2,2000,0,frame_000002.tiff\n");
  ExpectErrorContaining([&] { RecordingReader r(dir); }, {index, "line 3"});
}

TEST(Recording, NonMonotonicIndexIsAnError) {
  TempDir tmp("rec");
  const std::string dir = WriteSmallRecording(tmp, 3);
  const std::string index = dir + "/cam0/index.csv";
  WriteText(index, "frame_index,timestamp_ns,flags,file\n0,0,0,frame_000000.tiff\n"
                   "2,2000,0,frame_000002.tiff\n1,1000,0,frame_000001.tiff\n");
  ExpectErrorContaining([&] { RecordingReader r(dir); }, {index, "line 4", "frame_index 1 after 2"});
  WriteText(index, "frame_index,timestamp_ns,flags,file\n0,0,0,frame_000000.tiff\n"
                   "0,1000,0,frame_000001.tiff\n");
  ExpectErrorContaining([&] { RecordingReader r(dir); }, {index, "frame_index 0 after 0"});
  fs::remove(index);
  ExpectErrorContaining([&] { RecordingReader r(dir); }, {index, "missing"});
}

TEST(Recording, MissingFrameFileErrorNamesTheFile) {
  TempDir tmp("rec");
  const std::string dir = WriteSmallRecording(tmp, 3);
  const std::string file = dir + "/cam0/frame_000001.tiff";
  fs::remove(file);
  const RecordingReader reader(dir);
  EXPECT_NO_THROW(reader.ReadFrame(0, 0));
  ExpectErrorContaining([&] { reader.ReadFrame(0, 1); }, {file, "missing"});
}

TEST(Recording, NanPixelErrorNamesFileAndPixel) {
  TempDir tmp("rec");
  const std::string dir = WriteSmallRecording(tmp, 4, 50, 60);
  // The writer refuses NaN, so plant it behind its back as another tool would.
  cv::Mat bad(60, 50, CV_32FC1, cv::Scalar(1.0f));
  bad.at<float>(40, 12) = std::numeric_limits<float>::quiet_NaN();
  bad.at<float>(45, 3) = std::numeric_limits<float>::infinity();  // later in scan order
  const std::string file = dir + "/cam0/frame_000003.tiff";
  ASSERT_TRUE(cv::imwrite(file, bad));
  const RecordingReader reader(dir);
  ExpectErrorContaining([&] { reader.ReadFrame(0, 3); }, {file + ": pixel (12, 40) is NaN"});
  bad.at<float>(40, 12) = 0.0f;
  ASSERT_TRUE(cv::imwrite(file, bad));
  ExpectErrorContaining([&] { reader.ReadFrame(0, 3); }, {file + ": pixel (3, 45) is +Inf"});
}

TEST(Recording, WrongSizeOrTypeOnDiskIsAnError) {
  TempDir tmp("rec");
  const std::string dir = WriteSmallRecording(tmp, 2, 20, 10);
  const std::string file = dir + "/cam0/frame_000001.tiff";
  ASSERT_TRUE(cv::imwrite(file, cv::Mat(10, 21, CV_32FC1, cv::Scalar(0.0f))));
  const RecordingReader reader(dir);
  ExpectErrorContaining([&] { reader.ReadFrame(0, 1); }, {file, "21x10", "expected 20x10"});
  ASSERT_TRUE(cv::imwrite(file, cv::Mat(10, 20, CV_16UC1, cv::Scalar(0))));
  ExpectErrorContaining([&] { reader.ReadFrame(0, 1); }, {file, "CV_16UC1", "Mono32f"});
}

TEST(Recording, CorruptImageIsAnError) {
  TempDir tmp("rec");
  const std::string dir = WriteSmallRecording(tmp, 2);
  const std::string file = dir + "/cam0/frame_000001.tiff";
  WriteText(file, "this is not a TIFF file, just garbage bytes \x01\x02\x03");
  const RecordingReader reader(dir);
  ExpectErrorContaining([&] { reader.ReadFrame(0, 1); }, {file, "corrupt"});
  // A TIFF cut short (a crash of some other writer): also an error, not a partial image.
  const std::string good = ReadText(dir + "/cam0/frame_000000.tiff");
  WriteText(file, good.substr(0, good.size() / 2));
  ExpectErrorContaining([&] { reader.ReadFrame(0, 1); }, {file});
}

TEST(Recording, MalformedYamlAndUnknownKeyErrors) {
  TempDir tmp("rec");
  const std::string dir = WriteSmallRecording(tmp, 1);
  const std::string yaml = dir + "/recording.yaml";
  const std::string good = ReadText(yaml);

  WriteText(yaml, "format_version: 1\ncameras: [unclosed\n");
  ExpectErrorContaining([&] { RecordingReader r(dir); },
                        {yaml + ": line ", "(expected valid YAML)"});

  WriteText(yaml, good + "exposure_us: 100\n");
  ExpectErrorContaining([&] { RecordingReader r(dir); }, {yaml + ": exposure_us: unknown key"});

  std::string camera_key = good;
  camera_key.replace(camera_key.find("    width:"), 0, "    gain_db: 3\n");
  WriteText(yaml, camera_key);
  ExpectErrorContaining([&] { RecordingReader r(dir); },
                        {yaml + ": cameras[0].gain_db: unknown key"});

  std::string missing = good;
  missing.erase(missing.find("quantity:"), missing.find('\n', missing.find("quantity:")) -
                                               missing.find("quantity:") + 1);
  WriteText(yaml, missing);
  ExpectErrorContaining([&] { RecordingReader r(dir); }, {yaml + ": quantity: missing"});

  std::string bad_format = good;
  bad_format.replace(bad_format.find("Mono32f"), 7, "Mono9");
  WriteText(yaml, bad_format);
  ExpectErrorContaining(
      [&] { RecordingReader r(dir); },
      {yaml + ": cameras[0].pixel_format: 'Mono9' (expected Mono8, Mono16 or Mono32f)"});

  std::string bad_width = good;
  bad_width.replace(bad_width.find("width: 20"), 9, "width: wide");
  WriteText(yaml, bad_width);
  ExpectErrorContaining([&] { RecordingReader r(dir); },
                        {yaml + ": cameras[0].width: found 'wide' (expected an integer in "
                                "pixels)"});

  fs::remove(yaml);
  ExpectErrorContaining([&] { RecordingReader r(dir); }, {yaml, "missing"});

  WriteText(yaml, good);
  EXPECT_NO_THROW(RecordingReader r(dir));
}

TEST(Recording, WriterRefusesToOverwrite) {
  TempDir tmp("rec");
  const std::string dir = WriteSmallRecording(tmp, 2);
  ExpectErrorContaining([&] { RecordingWriter w(dir, MakeInfo({"Mono8"})); },
                        {dir + "/recording.yaml", "already exists"});
  // The old recording is untouched.
  EXPECT_EQ(RecordingReader(dir).frames(0).size(), 2u);
}

TEST(Recording, WriterRejectsWrongImagesNamingTheCamera) {
  TempDir tmp("rec");
  const RecordingInfo info = MakeInfo({"Mono16"}, 8, 6);
  RecordingWriter writer(tmp / "rec", info);
  FrameRecord r;
  ExpectErrorContaining([&] { writer.WriteFrame(0, r, cv::Mat(6, 9, CV_16UC1)); },
                        {"cam0", "9x6", "expected 8x6"});
  ExpectErrorContaining([&] { writer.WriteFrame(0, r, cv::Mat(6, 8, CV_8UC1)); },
                        {"cam0", "CV_8UC1", "Mono16"});
  EXPECT_THROW(writer.WriteFrame(1, r, cv::Mat(6, 8, CV_16UC1)), std::invalid_argument);
  writer.WriteFrame(0, r, cv::Mat(6, 8, CV_16UC1, cv::Scalar(7)));
  EXPECT_THROW(writer.WriteFrame(0, r, cv::Mat(6, 8, CV_16UC1)), std::invalid_argument)
      << "repeated frame index";
  RecordingInfo bad = MakeInfo({"Mono8"});
  bad.cameras[0].bit_depth = 12;
  ExpectErrorContaining([&] { RecordingWriter w(tmp / "rec2", bad); },
                        {"cameras[0].bit_depth: 12 (expected 1..8 for Mono8)"});
}

// A full disk, simulated with RLIMIT_FSIZE (works as root, unlike a read-only folder): the write
// fails with EFBIG, the error names the frame file, and the frames before stay readable.
TEST(Recording, WriteFailureNamesFileAndKeepsEarlierFrames) {
  TempDir tmp("rec");
  const std::string dir = tmp / "rec";
  const RecordingInfo info = MakeInfo({"Mono32f"}, 100, 150);
  RecordingWriter writer(dir, info);
  FrameRecord r;
  for (int f = 0; f < 12; ++f) {
    r.frame_index = f;
    writer.WriteFrame(0, r, RandomImage(info.cameras[0], f));
  }
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);
  rlimit small = old;
  small.rlim_cur = 4096;  // far below one 100x150 float frame (60 kB)
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &small), 0);
  r.frame_index = 12;
  try {
    writer.WriteFrame(0, r, RandomImage(info.cameras[0], 12));
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(dir + "/cam0/frame_000012.tiff: write failed ("),
              std::string::npos)
        << e.what();
  }
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &old), 0);
  std::signal(SIGXFSZ, old_handler);
  EXPECT_FALSE(fs::exists(dir + "/cam0/frame_000012.tiff"));
  {
    const RecordingReader reader(dir);
    ASSERT_EQ(reader.frames(0).size(), 12u);
    EXPECT_NO_THROW(reader.ReadFrame(0, 11));
  }
  // Space is back: the writer continues.
  writer.WriteFrame(0, r, RandomImage(info.cameras[0], 12));
  EXPECT_EQ(RecordingReader(dir).frames(0).size(), 13u);
}

TEST(Recording, WriteFramesCommitsAGroupAndStopsAtTheFirstBadFrame) {
  TempDir tmp("rec");
  const std::string dir = tmp / "rec";
  const RecordingInfo info = MakeInfo({"Mono16"}, 40, 30);
  RecordingWriter writer(dir, info);
  std::vector<FrameRecord> records;
  std::vector<cv::Mat> images;
  for (int f = 0; f < 6; ++f) {
    FrameRecord r;
    r.frame_index = f;
    r.timestamp_ns = 1000 + 10 * f;
    r.flags = f == 3 ? uint32_t(kFrameIncomplete) : uint32_t(kFrameOk);
    records.push_back(r);
    images.push_back(RandomImage(info.cameras[0], 100 + f));
  }
  EXPECT_EQ(writer.WriteFrames(0, records, images), 6u);
  EXPECT_EQ(writer.last_frame_index(0), 5);
  {
    const RecordingReader reader(dir);
    ASSERT_EQ(reader.frames(0).size(), 6u);
    for (int f = 0; f < 6; ++f) {
      EXPECT_EQ(reader.frames(0)[f].timestamp_ns, 1000 + 10 * f);
      EXPECT_EQ(reader.frames(0)[f].flags, records[f].flags);
      EXPECT_TRUE(BitExact(reader.ReadFrame(0, f), images[f])) << f;
    }
  }
  // 6, 7, then 7 again: the bad frame throws, the frames before it are committed, none after.
  records.clear();
  images.clear();
  for (int f : {6, 7, 7, 9}) {
    FrameRecord r;
    r.frame_index = f;
    records.push_back(r);
    images.push_back(RandomImage(info.cameras[0], 200 + f));
  }
  ExpectErrorContaining([&] { writer.WriteFrames(0, records, images); },
                        {"camera 'cam0' frame 7", "greater than the previous one (7)"});
  EXPECT_EQ(writer.last_frame_index(0), 7);
  {
    const RecordingReader reader(dir);
    ASSERT_EQ(reader.frames(0).size(), 8u);
    EXPECT_TRUE(BitExact(reader.ReadFrame(0, 7), images[1]));
  }
  EXPECT_FALSE(fs::exists(dir + "/cam0/frame_000009.tiff"));
  for (const auto& e : fs::directory_iterator(dir + "/cam0"))
    EXPECT_NE(e.path().filename().string()[0], '.') << "leftover " << e.path();
  // Single-frame writes continue the same index.
  FrameRecord r;
  r.frame_index = 9;
  writer.WriteFrame(0, r, images[3]);
  EXPECT_EQ(RecordingReader(dir).frames(0).size(), 9u);
  EXPECT_THROW(writer.WriteFrames(0, {r}, {}), std::invalid_argument);
}

// The raw container (FrameStorage::kRawContainer): what the recorder writes.
TEST(RawContainer, RoundTripIsBitExactForEveryFormatWithPaddedFrames) {
  const TempDir tmp("raw_container");
  const std::string dir = tmp / "rec";
  // 33x17: no format's frame is a multiple of 4 KiB, so every frame is padded.
  const RecordingInfo info = MakeInfo({"Mono8", "Mono16", "Mono32f"}, 33, 17);
  std::vector<std::vector<cv::Mat>> images(3);
  {
    RecordingWriter w(dir, info, FrameStorage::kRawContainer);
    EXPECT_EQ(w.raw_stride(0), kRawAlignment);
    for (int c = 0; c < 3; ++c) {
      for (int i = 0; i < 5; ++i) images[c].push_back(RandomImage(info.cameras[c], 100 * c + i));
      FrameRecord r;
      r.frame_index = 0;
      r.timestamp_ns = 1000;
      w.WriteFrame(c, r, images[c][0]);  // one frame alone, then a group with a gap
      std::vector<FrameRecord> group;
      for (int i = 1; i < 5; ++i) {
        FrameRecord g;
        g.frame_index = i + 1;
        g.timestamp_ns = 1000 + i;
        g.flags = i == 1 ? kFrameDropBefore : kFrameOk;
        group.push_back(g);
      }
      EXPECT_EQ(w.WriteFrames(c, group, {images[c].begin() + 1, images[c].end()}), 4u);
    }
  }
  EXPECT_EQ(ReadText(dir + "/cam0/index.csv").substr(0, 65),
            "frame_index,timestamp_ns,flags,file,offset\n0,1000,0,frames.raw,0\n");
  const RecordingReader reader(dir);
  for (int c = 0; c < 3; ++c) {
    SCOPED_TRACE(info.cameras[c].pixel_format);
    ASSERT_TRUE(reader.is_container(c));
    ASSERT_EQ(reader.frames(c).size(), 5u);
    EXPECT_EQ(reader.frames(c)[1].frame_index, 2);
    EXPECT_EQ(reader.frames(c)[1].flags, uint32_t(kFrameDropBefore));
    const size_t stride = (33 * 17 * images[c][0].elemSize() + kRawAlignment - 1) /
                          kRawAlignment * kRawAlignment;
    EXPECT_EQ(reader.frames(c)[4].offset, int64_t(4 * stride));
    EXPECT_EQ(fs::file_size(dir + "/cam" + std::to_string(c) + "/frames.raw"), 5 * stride);
    for (int i = 0; i < 5; ++i)
      EXPECT_TRUE(BitExact(reader.ReadFrame(c, reader.frames(c)[i].frame_index), images[c][i]))
          << "frame " << i;
  }
  // The writer's checks hold for the container as for images: a NaN is refused, and so is a
  // file name (the container names the file).
  RecordingWriter w(tmp / "rec2", info, FrameStorage::kRawContainer);
  cv::Mat nan_image = images[2][0].clone();
  nan_image.at<float>(3, 4) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_NE(ErrorOf([&] { w.WriteFrame(2, FrameRecord(), nan_image); }).find("pixel (4, 3) is NaN"),
            std::string::npos);
  FrameRecord named;
  named.file = "x.tiff";
  EXPECT_NE(ErrorOf([&] { w.WriteFrame(0, named, images[0][0]); }).find("leave file empty"),
            std::string::npos);
}

TEST(RawContainer, ACutOffContainerIsReportedAndRecoverKeepsTheWholeFrames) {
  const TempDir tmp("raw_cut");
  const std::string dir = tmp / "rec";
  const RecordingInfo info = MakeInfo({"Mono16"}, 64, 64);  // 8 KiB frames, no padding
  std::vector<cv::Mat> images;
  {
    RecordingWriter w(dir, info, FrameStorage::kRawContainer);
    for (int i = 0; i < 4; ++i) {
      images.push_back(RandomImage(info.cameras[0], i));
      FrameRecord r;
      r.frame_index = i;
      w.WriteFrame(0, r, images.back());
    }
  }
  // A copy that stopped in the middle of the last frame.
  fs::resize_file(dir + "/cam0/frames.raw", 3 * 8192 + 100);
  const RecordingReader cut(dir);
  EXPECT_EQ(ErrorOf([&] { cut.ReadFrame(0, 3); }),
            dir + "/cam0/frames.raw: truncated: the frame at byte 24576 needs 8192 bytes, 100 "
                  "there (cut off by a crash or a copy?)");
  const RecoveryReport report = RecoverRecording(dir, RecoverOptions());
  ASSERT_EQ(report.cameras.size(), 1u);
  EXPECT_EQ(report.cameras[0].frames_kept, 3);
  const RecordingReader after(dir);
  ASSERT_TRUE(after.is_container(0));
  ASSERT_EQ(after.frames(0).size(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(BitExact(after.ReadFrame(0, i), images[i]));
  EXPECT_EQ(ReadText(dir + "/cam0/index.csv").rfind("frame_index,timestamp_ns,flags,file,offset\n", 0),
            0u);
}

TEST(RawContainer, ExportTurnsItIntoATiffRecording) {
  const TempDir tmp("raw_export");
  const std::string dir = tmp / "rec";
  const RecordingInfo info = MakeInfo({"Mono8", "Mono16"}, 40, 30);
  std::vector<std::vector<cv::Mat>> images(2);
  {
    RecordingWriter w(dir, info, FrameStorage::kRawContainer);
    for (int c = 0; c < 2; ++c)
      for (int i = 0; i < 3; ++i) {
        images[c].push_back(RandomImage(info.cameras[c], 10 * c + i));
        FrameRecord r;
        r.frame_index = i;
        r.timestamp_ns = 5000 + i;
        w.WriteFrame(c, r, images[c].back());
      }
  }
  const std::string out = tmp / "tiff";
  const auto r = RunCommand(std::string(TOMOFLUID_CLI) + " capture export " +
                                                dir + " --out " + out + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const RecordingReader tiff(out);
  for (int c = 0; c < 2; ++c) {
    EXPECT_FALSE(tiff.is_container(c));
    ASSERT_EQ(tiff.frames(c).size(), 3u);
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(tiff.frames(c)[i].file, FrameFileName(i));
      EXPECT_EQ(tiff.frames(c)[i].timestamp_ns, 5000 + i);
      EXPECT_TRUE(BitExact(tiff.ReadFrame(c, i), images[c][i]));
    }
  }
}

}  // namespace
}  // namespace tomofluid::capture
