// Export of replay sources into recording folders (library and `tomofluid capture export`),
// `tomofluid recon` reading an export, and `capture recover` on a recording cut off mid-frame.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "test_checks.hpp"
#include <opencv2/imgcodecs.hpp>

#include "test_helpers.hpp"
#include "tomofluid/capture/mraw.hpp"
#include "tomofluid/capture/recover.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/capture/replay.hpp"

namespace tomofluid::capture {
namespace {

using tomofluid::testing::BitExact;
using tomofluid::testing::ErrorOf;
using tomofluid::testing::ExpectOneLineError;
using tomofluid::testing::ReadText;
using tomofluid::testing::WriteText;

using tomofluid::testing::CommandResult;
using tomofluid::testing::RunCommand;
using tomofluid::testing::TempDir;
namespace fs = std::filesystem;

const std::string kCli = TOMOFLUID_CLI;

std::vector<cv::Mat> Frames12(int n, int width, int height, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<cv::Mat> out;
  for (int i = 0; i < n; ++i) {
    cv::Mat m(height, width, CV_16UC1);
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) m.at<uint16_t>(y, x) = uint16_t(rng() & 0x0FFF);
    out.push_back(m);
  }
  return out;
}


std::string WriteMraw12(const TempDir& tmp, const std::string& name, int n,
                        std::vector<cv::Mat>* frames, double rate_hz = 2000.0) {
  *frames = Frames12(n, 20, 12, uint32_t(n));
  MrawWriteOptions o;
  o.color_bit = 12;
  o.record_rate_hz = rate_hz;
  WriteMraw(tmp / name, *frames, o);
  return tmp / (name + ".cihx");
}

TEST(Export, MrawToRecordingBitExactWithTimestampsFromTheRate) {
  TempDir tmp("export");
  std::vector<cv::Mat> frames;
  const std::string cihx = WriteMraw12(tmp, "shot", 6, &frames);
  SourceOptions so;
  so.camera_name = "fastcam";
  std::vector<std::unique_ptr<FrameSource>> sources;
  sources.push_back(OpenMrawSource(cihx, so));
  ExportOptions eo;
  eo.out_dir = tmp / "rec";
  int64_t calls = 0, last_total = 0;
  eo.on_progress = [&](int64_t done, int64_t total) {
    ++calls;
    EXPECT_EQ(done, calls);
    last_total = total;
  };
  const ExportResult r = ExportToRecording(std::move(sources), eo);
  EXPECT_EQ(r.frames_written, 6);
  EXPECT_EQ(calls, 6);
  EXPECT_EQ(last_total, 6);

  const RecordingReader reader(tmp / "rec");
  ASSERT_EQ(reader.num_cameras(), 1);
  const RecordingCamera& c = reader.info().cameras[0];
  EXPECT_EQ(c.name, "fastcam");
  EXPECT_EQ(c.pixel_format, "Mono16");
  EXPECT_EQ(c.bit_depth, 12);
  EXPECT_NE(c.notes.find("shot.mraw"), std::string::npos) << c.notes;
  EXPECT_EQ(reader.info().frame_rate_hz, 2000.0);
  EXPECT_EQ(reader.info().trigger_mode, "free_run");
  EXPECT_EQ(reader.info().quantity, "intensity");
  ASSERT_EQ(reader.frames(0).size(), 6u);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(reader.frames(0)[size_t(i)].frame_index, i);
    EXPECT_EQ(reader.frames(0)[size_t(i)].timestamp_ns, int64_t(i) * 500000);
    EXPECT_TRUE(BitExact(reader.ReadFrame(0, i), frames[size_t(i)])) << "frame " << i;
  }
}

TEST(Export, RangeIsHalfOpenAndAnEmptyRangeCreatesNothing) {
  TempDir tmp("export");
  std::vector<cv::Mat> frames;
  const std::string cihx = WriteMraw12(tmp, "shot", 8, &frames);
  {
    std::vector<std::unique_ptr<FrameSource>> s;
    s.push_back(OpenMrawSource(cihx, SourceOptions{}));
    ExportOptions eo;
    eo.out_dir = tmp / "part";
    eo.first = 2;
    eo.last = 5;
    EXPECT_EQ(ExportToRecording(std::move(s), eo).frames_written, 3);
    const RecordingReader reader(tmp / "part");
    EXPECT_EQ(reader.CompleteFrameIndices(), (std::vector<int64_t>{2, 3, 4}));
    EXPECT_TRUE(BitExact(reader.ReadFrame(0, 4), frames[4]));
  }
  std::vector<std::unique_ptr<FrameSource>> s;
  s.push_back(OpenMrawSource(cihx, SourceOptions{}));
  ExportOptions eo;
  eo.out_dir = tmp / "none";
  eo.first = 8;
  try {
    ExportToRecording(std::move(s), eo);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no frame in 8:"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("frame indices 0..7"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(tmp / "none"));
}

TEST(Export, RecordingKeepsIndicesTimestampsFlagsAndInfo) {
  TempDir tmp("export");
  RecordingInfo info;
  info.frame_rate_hz = 120.0;
  info.trigger_mode = "hardware";
  info.start_time_ns = 1700000000000000042;
  info.quantity = "optical_depth";
  for (const char* n : {"a", "b"}) info.cameras.push_back(RecordingCamera{n, 9, 7, "Mono32f", 32, ""});
  std::vector<std::vector<cv::Mat>> images(2);
  {
    RecordingWriter w(tmp / "rec", info);
    for (int f : {3, 4, 6, 7})
      for (int c = 0; c < 2; ++c) {
        if (c == 1 && f == 4) continue;  // camera b missed frame 4
        cv::Mat m(7, 9, CV_32FC1);
        cv::randu(m, -2.0f, 5.0f);
        images[size_t(c)].push_back(m);
        FrameRecord r;
        r.frame_index = f;
        r.timestamp_ns = info.start_time_ns + f * 1000 + c;
        r.flags = (c == 1 && f == 6) ? kFrameDropBefore : (f == 7 ? kFrameIncomplete : kFrameOk);
        w.WriteFrame(c, r, m);
      }
  }
  std::vector<std::unique_ptr<FrameSource>> s;
  for (const char* n : {"a", "b"}) {
    SourceOptions o;
    o.recording_camera = n;
    s.push_back(OpenRecordingSource(tmp / "rec", o));
  }
  ExportOptions eo;
  eo.out_dir = tmp / "copy";
  eo.first = 4;  // drops frame 3 of both
  EXPECT_EQ(ExportToRecording(std::move(s), eo).frames_written, 3 + 2);
  const RecordingReader orig(tmp / "rec"), copy(tmp / "copy");
  EXPECT_EQ(copy.info().trigger_mode, "hardware");
  EXPECT_EQ(copy.info().quantity, "optical_depth");
  EXPECT_EQ(copy.info().start_time_ns, info.start_time_ns);
  EXPECT_EQ(copy.info().frame_rate_hz, 120.0);
  for (int c = 0; c < 2; ++c) {
    const auto& fo = orig.frames(c);
    const auto& fc = copy.frames(c);
    ASSERT_EQ(fc.size() + 1, fo.size());
    for (size_t i = 0; i < fc.size(); ++i) {
      EXPECT_EQ(fc[i].frame_index, fo[i + 1].frame_index);
      EXPECT_EQ(fc[i].timestamp_ns, fo[i + 1].timestamp_ns);
      EXPECT_EQ(fc[i].flags, fo[i + 1].flags);
      EXPECT_TRUE(BitExact(copy.ReadFrame(c, fc[i].frame_index), images[size_t(c)][i + 1]));
    }
  }
  EXPECT_EQ(copy.CompleteFrameIndices(), (std::vector<int64_t>{6, 7}));
}

TEST(ExportCli, MrawWithRangeThenTheReaderOpensIt) {
  TempDir tmp("export");
  std::vector<cv::Mat> frames;
  const std::string cihx = WriteMraw12(tmp, "shot", 10, &frames);
  const std::string out = tmp / "rec";
  const CommandResult r =
      RunCommand(kCli + " capture export " + cihx + " --out " + out + " --frames 4:7");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("export 100% 3/3"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("wrote " + out + ": cam0 3 frames"), std::string::npos) << r.output;
  const RecordingReader reader(out);
  EXPECT_EQ(reader.CompleteFrameIndices(), (std::vector<int64_t>{4, 5, 6}));
  EXPECT_TRUE(BitExact(reader.ReadFrame(0, 6), frames[6]));
  // Open-ended range from the .mraw path.
  const CommandResult tail = RunCommand(kCli + " -q capture export " + tmp / "shot.mraw" +
                                        " --out " + tmp / "tail" + " --frames 8: --name hs");
  ASSERT_EQ(tail.exit_code, 0) << tail.output;
  EXPECT_EQ(RecordingReader(tmp / "tail").frames(0).size(), 2u);
  EXPECT_EQ(RecordingReader(tmp / "tail").info().cameras[0].name, "hs");
}

TEST(ExportCli, HelpNamesTheOptions) {
  const CommandResult e = RunCommand(kCli + " capture export --help");
  ASSERT_EQ(e.exit_code, 0) << e.output;
  for (const char* option : {"--out", "--frames", "--fps", "--name", "--camera", "--bit-depth"})
    EXPECT_NE(e.output.find(option), std::string::npos) << option << " not in:\n" << e.output;
  const CommandResult r = RunCommand(kCli + " capture recover --help");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("--dry-run"), std::string::npos) << r.output;
}

TEST(ExportCli, BadInputGivesOneLineNamingTheFile) {
  TempDir tmp("export");
  std::vector<cv::Mat> frames;
  const std::string cihx = WriteMraw12(tmp, "shot", 4, &frames);
  const std::string mraw = tmp / "shot.mraw";

  ExpectOneLineError(RunCommand(kCli + " capture export " + tmp / "absent.cihx" + " --out " +
                                tmp / "o1"),
                     tmp / "absent.cihx: missing");
  ExpectOneLineError(RunCommand(kCli + " capture export " + tmp / "absent.avi" + " --out " +
                                tmp / "o1"),
                     tmp / "absent.avi: missing");
  ExpectOneLineError(
      RunCommand(kCli + " capture export " + cihx + " --out " + tmp / "o1" + " --frames 5-9"),
      "--frames '5-9'");
  ExpectOneLineError(
      RunCommand(kCli + " capture export " + cihx + " --out " + tmp / "o1" + " --frames 4:"),
      "no frame in 4:");
  EXPECT_FALSE(fs::exists(tmp / "o1"));

  const std::string full = ReadText(mraw);
  WriteText(mraw, full.substr(0, full.size() - 50));  // cut mid-frame
  ExpectOneLineError(RunCommand(kCli + " capture export " + cihx + " --out " + tmp / "o2"),
                     mraw + ": ");
  const CommandResult cut = RunCommand(kCli + " capture export " + cihx + " --out " + tmp / "o2");
  EXPECT_NE(cut.output.find("truncated?"), std::string::npos) << cut.output;
  EXPECT_FALSE(fs::exists(tmp / "o2"));
  WriteText(mraw, full);

  ASSERT_EQ(RunCommand(kCli + " -q capture export " + cihx + " --out " + tmp / "o3").exit_code, 0);
  ExpectOneLineError(RunCommand(kCli + " capture export " + cihx + " --out " + tmp / "o3"),
                     tmp / "o3/recording.yaml: already exists");

  // A sequence without --fps, and a corrupt image in a sequence.
  const std::string seq = tmp / "seq";
  fs::create_directories(seq);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(cv::imwrite(seq + "/f" + std::to_string(i) + ".tif", frames[size_t(i)]));
  ExpectOneLineError(RunCommand(kCli + " capture export " + seq + " --out " + tmp / "o4"),
                     "no frame rate");
  WriteText(seq + "/f1.tif", "II*\0 broken");
  ExpectOneLineError(
      RunCommand(kCli + " capture export " + seq + " --fps 30 --out " + tmp / "o5"),
      seq + "/f1.tif: unreadable or corrupt image");
}

// Three Photron cameras, one MRAW each, exported together and reconstructed by `tomofluid
// recon`: the export is a recording recon accepts, intensities included.
TEST(ExportCli, ThreeMrawCamerasExportedThenReconReadsThem) {
  TempDir tmp("export");
  const std::string synth = tmp / "synth";
  const CommandResult s =
      RunCommand(kCli + " -q synth --small --frames 2 --skip 4 --out " + synth);
  ASSERT_EQ(s.exit_code, 0) << s.output;
  const RecordingReader views(synth + "/recording");
  // Transmitted light from optical depth, 12-bit counts: I = 4000 exp(-tau).
  constexpr double kFlat = 4000.0;
  std::string sources, names;
  for (int c = 0; c < views.num_cameras(); ++c) {
    std::vector<cv::Mat> counts;
    for (int64_t f : views.CompleteFrameIndices()) {
      const cv::Mat tau = views.ReadFrame(c, f);
      cv::Mat i16(tau.size(), CV_16UC1);
      for (int y = 0; y < tau.rows; ++y)
        for (int x = 0; x < tau.cols; ++x)
          i16.at<uint16_t>(y, x) = uint16_t(std::lround(kFlat * std::exp(-tau.at<float>(y, x))));
      counts.push_back(i16);
    }
    MrawWriteOptions o;
    o.color_bit = 12;
    o.record_rate_hz = views.info().frame_rate_hz;
    o.cihx = c % 2 == 0;  // both header kinds in one export
    const std::string base = tmp / ("photron" + std::to_string(c));
    WriteMraw(base, counts, o);
    sources += " " + base + (o.cihx ? ".cihx" : ".cih");
    names += " --name " + views.info().cameras[size_t(c)].name;
  }
  const std::string rec = tmp / "rec";
  const CommandResult e = RunCommand(kCli + " -q capture export" + sources + names + " --out " + rec);
  ASSERT_EQ(e.exit_code, 0) << e.output;
  EXPECT_EQ(RecordingReader(rec).CompleteFrameIndices().size(), 2u);

  const std::string config = tmp / "fast_intensity.yaml";
  WriteText(config, ReadText(std::string(TOMOFLUID_SOURCE_DIR) + "/configs/recon/fast.yaml") +
                        "input:\n  flat_level: 4000.0\n");
  const std::string out = tmp / "out";
  const CommandResult r = RunCommand(kCli + " -q recon --rig " + synth + "/rig.yaml --recording " +
                                     rec + " --config " + config + " --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(out + "/density/frame_000000.npy"));
  EXPECT_TRUE(fs::exists(out + "/density/frame_000001.npy"));
}

// ---- recover ----------------------------------------------------------------------------------

// A one-camera Mono16 recording of n frames; returns its folder.
std::string SmallRecording(const TempDir& tmp, int n, std::vector<cv::Mat>* images) {
  RecordingInfo info;
  info.frame_rate_hz = 100.0;
  info.trigger_mode = "software";
  info.cameras.push_back(RecordingCamera{"cam0", 40, 30, "Mono16", 12, ""});
  const std::string dir = tmp / "rec";
  RecordingWriter w(dir, info);
  *images = Frames12(n, 40, 30, 9);
  for (int f = 0; f < n; ++f) {
    FrameRecord r;
    r.frame_index = f;
    r.timestamp_ns = f * 10000000;
    w.WriteFrame(0, r, (*images)[size_t(f)]);
  }
  return dir;
}

// What a crash of a copy leaves: frame 3's TIFF cut mid-file, index.csv cut mid-line, and a
// writer's temporary file.
void Damage(const std::string& dir) {
  const std::string tiff = dir + "/cam0/frame_000003.tiff";
  const std::string bytes = ReadText(tiff);
  WriteText(tiff, bytes.substr(0, bytes.size() / 2));
  const std::string index = dir + "/cam0/index.csv";
  WriteText(index, ReadText(index) + "6,60000000,0,frame_0000");
  WriteText(dir + "/cam0/.frame_000006.tiff.tmp", "partial");
}

TEST(Recover, CutOffRecordingReadsFullyAfterwards) {
  TempDir tmp("recover");
  std::vector<cv::Mat> images;
  const std::string dir = SmallRecording(tmp, 6, &images);
  const std::string index = dir + "/cam0/index.csv";
  Damage(dir);
  const std::string damaged_index = ReadText(index);
  {
    // Before: the reader opens it, but frame 3 fails only when read.
    const RecordingReader reader(dir);
    EXPECT_EQ(reader.frames(0).size(), 6u);
    EXPECT_THROW(reader.ReadFrame(0, 3), std::runtime_error);
  }
  RecoverOptions dry;
  dry.dry_run = true;
  const RecoveryReport preview = RecoverRecording(dir, dry);
  EXPECT_TRUE(preview.changed());
  EXPECT_EQ(ReadText(index), damaged_index) << "a dry run changed the index";
  EXPECT_TRUE(fs::exists(dir + "/cam0/.frame_000006.tiff.tmp"));

  const RecoveryReport r = RecoverRecording(dir);
  ASSERT_EQ(r.cameras.size(), 1u);
  const CameraRecovery& c = r.cameras[0];
  EXPECT_EQ(c.frames_listed, 6);
  EXPECT_EQ(c.frames_kept, 5);
  ASSERT_EQ(c.dropped.size(), 1u);
  EXPECT_NE(c.dropped[0].find("frame 3 (frame_000003.tiff)"), std::string::npos) << c.dropped[0];
  EXPECT_EQ(c.damaged_last_line, "6,60000000,0,frame_0000");
  EXPECT_EQ(c.temp_files_removed, (std::vector<std::string>{".frame_000006.tiff.tmp"}));
  EXPECT_TRUE(c.index_rewritten);
  EXPECT_EQ(ReadText(index + ".orig"), damaged_index);
  EXPECT_FALSE(fs::exists(dir + "/cam0/.frame_000006.tiff.tmp"));
  // The truncated TIFF stays on disk, no longer listed.
  EXPECT_EQ(c.unindexed_files, (std::vector<std::string>{}));
  const std::string text = r.Format();
  EXPECT_NE(text.find("cam0: 6 frame(s) listed, 5 kept, 1 dropped"), std::string::npos) << text;

  const RecordingReader after(dir);
  ASSERT_EQ(after.frames(0).size(), 5u);
  std::vector<int64_t> indices;
  for (const FrameRecord& f : after.frames(0)) {
    indices.push_back(f.frame_index);
    EXPECT_TRUE(BitExact(after.ReadFrame(0, f.frame_index), images[size_t(f.frame_index)]));
    EXPECT_EQ(f.flags, f.frame_index == 4 ? uint32_t(kFrameDropBefore) : uint32_t(kFrameOk));
  }
  EXPECT_EQ(indices, (std::vector<int64_t>{0, 1, 2, 4, 5}));
  // Recovering again finds nothing to do and keeps the first backup.
  const RecoveryReport again = RecoverRecording(dir);
  EXPECT_FALSE(again.changed());
  EXPECT_EQ(again.cameras[0].unindexed_files, (std::vector<std::string>{"frame_000003.tiff"}));
  EXPECT_EQ(ReadText(index + ".orig"), damaged_index);
}

TEST(Recover, IntactRecordingIsLeftByteForByte) {
  TempDir tmp("recover");
  std::vector<cv::Mat> images;
  const std::string dir = SmallRecording(tmp, 3, &images);
  const std::string before = ReadText(dir + "/cam0/index.csv");
  const RecoveryReport r = RecoverRecording(dir);
  EXPECT_FALSE(r.changed());
  EXPECT_EQ(r.cameras[0].frames_kept, 3);
  EXPECT_EQ(ReadText(dir + "/cam0/index.csv"), before);
  EXPECT_FALSE(fs::exists(dir + "/cam0/index.csv.orig"));
  EXPECT_NE(r.Format().find("intact; nothing to do"), std::string::npos) << r.Format();
}

TEST(RecoverCli, ReportsWhatItDroppedAndTheRecordingThenExportsWhole) {
  TempDir tmp("recover");
  std::vector<cv::Mat> images;
  const std::string dir = SmallRecording(tmp, 6, &images);
  Damage(dir);
  const CommandResult dry = RunCommand(kCli + " capture recover --dry-run " + dir);
  ASSERT_EQ(dry.exit_code, 0) << dry.output;
  EXPECT_NE(dry.output.find("run without --dry-run"), std::string::npos) << dry.output;
  // Before recovery an export stops at the damaged frame, naming it.
  ExpectOneLineError(RunCommand(kCli + " capture export " + dir + " --out " + tmp / "x1"),
                     dir + "/cam0/frame_000003.tiff");
  const CommandResult r = RunCommand(kCli + " capture recover " + dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("dropped frame 3 (frame_000003.tiff)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("removed the damaged last index line"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("recovered"), std::string::npos) << r.output;
  const CommandResult again = RunCommand(kCli + " capture recover " + dir);
  EXPECT_NE(again.output.find("intact"), std::string::npos) << again.output;
  const CommandResult e = RunCommand(kCli + " -q capture export " + dir + " --out " + tmp / "x2");
  ASSERT_EQ(e.exit_code, 0) << e.output;
  EXPECT_EQ(RecordingReader(tmp / "x2").frames(0).size(), 5u);
  ExpectOneLineError(RunCommand(kCli + " capture recover " + tmp / "nothing"),
                     tmp / "nothing/recording.yaml: missing");
}

}  // namespace
}  // namespace tomofluid::capture
