// Photron MRAW: the packing rules byte for byte, exact decode of files written by those rules
// (8, 12, 16 bit; .cihx and .cih), a PFV-style header written by hand, and refusal of truncated
// files and headers that disagree with the data.
#include "tomofluid/capture/mraw.hpp"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "test_checks.hpp"

#include "test_helpers.hpp"

namespace tomofluid::capture {
namespace {

using tomofluid::testing::BitExact;
using tomofluid::testing::ErrorOf;
using tomofluid::testing::ReadText;
using tomofluid::testing::WriteText;

using tomofluid::testing::TempDir;
namespace fs = std::filesystem;

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

// Random frames with every pixel below 2^bits; CV_8U for 8 bits, CV_16U otherwise.
std::vector<cv::Mat> RandomFrames(int n, int width, int height, int bits, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<cv::Mat> frames;
  for (int f = 0; f < n; ++f) {
    cv::Mat m(height, width, bits <= 8 ? CV_8UC1 : CV_16UC1);
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        const uint32_t v = rng() & ((1u << bits) - 1);
        if (bits <= 8) m.at<uint8_t>(y, x) = uint8_t(v);
        else m.at<uint16_t>(y, x) = uint16_t(v);
      }
    // The extremes, so that a lost top or bottom bit shows.
    if (bits <= 8) {
      m.at<uint8_t>(0, 0) = uint8_t((1u << bits) - 1);
      m.at<uint8_t>(0, 1) = 0;
    } else {
      m.at<uint16_t>(0, 0) = uint16_t((1u << bits) - 1);
      m.at<uint16_t>(0, 1) = 0;
    }
    frames.push_back(m);
  }
  return frames;
}

#define EXPECT_ONE_LINE_CONTAINING(msg, needle)                                         \
  do {                                                                                  \
    const std::string m_ = (msg);                                                       \
    EXPECT_NE(m_.find(needle), std::string::npos) << "message: " << m_ << "\nmissing: " << (needle); \
    EXPECT_EQ(m_.find('\n'), std::string::npos) << "not one line: " << m_;             \
  } while (false)

TEST(Mraw, TwelveBitPackingIsPhotronsBitOrder) {
  // p0 = b0 << 4 | b1 >> 4, p1 = (b1 & 0xF) << 8 | b2: 0xABC, 0x123 <-> AB C1 23.
  const uint16_t pixels[4] = {0xABC, 0x123, 0xFFF, 0x001};
  uint8_t packed[6] = {};
  PackMono12(pixels, 4, packed);
  const uint8_t expected[6] = {0xAB, 0xC1, 0x23, 0xFF, 0xF0, 0x01};
  for (int i = 0; i < 6; ++i) EXPECT_EQ(packed[i], expected[i]) << "byte " << i;
  uint16_t back[4] = {};
  UnpackMono12(expected, 4, back);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(back[i], pixels[i]) << "pixel " << i;
}

TEST(Mraw, WrittenBytesFollowTheFormatRules) {
  TempDir tmp("mraw");
  // 4x1 pixels, one frame, each depth; check the .mraw bytes directly.
  cv::Mat m16(1, 4, CV_16UC1);
  m16.at<uint16_t>(0, 0) = 0x0ABC;
  m16.at<uint16_t>(0, 1) = 0x0123;
  m16.at<uint16_t>(0, 2) = 0x0FFF;
  m16.at<uint16_t>(0, 3) = 0x0001;
  MrawWriteOptions o;
  o.color_bit = 12;
  WriteMraw(tmp / "p12", {m16}, o);
  EXPECT_EQ(ReadBytes(tmp / "p12.mraw"), std::string("\xAB\xC1\x23\xFF\xF0\x01", 6));
  o.color_bit = 16;
  WriteMraw(tmp / "p16", {m16}, o);  // little endian
  EXPECT_EQ(ReadBytes(tmp / "p16.mraw"), std::string("\xBC\x0A\x23\x01\xFF\x0F\x01\x00", 8));
  o.effective_bit_depth = 12;
  o.effective_bit_high = true;  // the 12 bits at the top of the word
  WriteMraw(tmp / "p16h", {m16}, o);
  EXPECT_EQ(ReadBytes(tmp / "p16h.mraw"), std::string("\xC0\xAB\x30\x12\xF0\xFF\x10\x00", 8));
  cv::Mat m8(1, 4, CV_8UC1);
  for (int i = 0; i < 4; ++i) m8.at<uint8_t>(0, i) = uint8_t(0x10 * i + 7);
  MrawWriteOptions o8;
  o8.color_bit = 8;
  WriteMraw(tmp / "p8", {m8}, o8);
  EXPECT_EQ(ReadBytes(tmp / "p8.mraw"), std::string("\x07\x17\x27\x37", 4));
}

struct RoundTripCase {
  int color_bit;
  int effective_bits;
  bool high;
  bool cihx;
};

// Printed in test names and failures (gtest's default dumps the struct's bytes, padding
// included, which makes CTest's discovered names change between builds).
void PrintTo(const RoundTripCase& c, std::ostream* os) {
  *os << c.color_bit << "-bit, " << c.effective_bits << " effective"
      << (c.high ? " (higher)" : "") << (c.cihx ? ", .cihx" : ", .cih");
}

class MrawRoundTrip : public ::testing::TestWithParam<RoundTripCase> {};

TEST_P(MrawRoundTrip, DecodesExactlyByIndex) {
  const RoundTripCase c = GetParam();
  TempDir tmp("mraw");
  const int width = 38, height = 21;  // odd sizes: 798 pixels, even count for 12-bit pairs
  const int n = 7;
  const std::vector<cv::Mat> frames =
      RandomFrames(n, width, height, c.effective_bits, uint32_t(c.color_bit * 10 + c.cihx));
  MrawWriteOptions o;
  o.color_bit = c.color_bit;
  o.effective_bit_depth = c.effective_bits;
  o.effective_bit_high = c.high;
  o.record_rate_hz = 67500.0;
  o.start_frame = -120;
  o.cihx = c.cihx;
  const std::string base = tmp / "shot";
  WriteMraw(base, frames, o);
  EXPECT_EQ(int64_t(fs::file_size(base + ".mraw")),
            int64_t(n) * width * height * c.color_bit / 8);

  // Opened through the header and through the .mraw: the same.
  for (const std::string& path : {base + (c.cihx ? ".cihx" : ".cih"), base + ".mraw"}) {
    const MrawReader reader(path);
    const MrawHeader& h = reader.header();
    EXPECT_EQ(h.width, width);
    EXPECT_EQ(h.height, height);
    EXPECT_EQ(h.frames, n);
    EXPECT_EQ(h.color_bit, c.color_bit);
    EXPECT_EQ(h.effective_bit_depth, c.effective_bits);
    EXPECT_EQ(h.effective_bit_high, c.high);
    EXPECT_EQ(h.record_rate_hz, 67500.0);
    EXPECT_EQ(h.start_frame, -120);
    EXPECT_EQ(reader.header_path(), base + (c.cihx ? ".cihx" : ".cih"));
    // Out of order, so each read has to seek.
    for (int i : {6, 0, 3, 5, 1, 4, 2}) {
      const cv::Mat got = reader.ReadFrame(i);
      EXPECT_EQ(got.type(), c.color_bit == 8 ? CV_8UC1 : CV_16UC1);
      EXPECT_TRUE(BitExact(got, frames[size_t(i)])) << path << " frame " << i;
    }
    EXPECT_THROW(reader.ReadFrame(n), std::out_of_range);
    EXPECT_THROW(reader.ReadFrame(-1), std::out_of_range);
  }
}

INSTANTIATE_TEST_SUITE_P(Depths, MrawRoundTrip,
                         ::testing::Values(RoundTripCase{8, 8, false, true},
                                           RoundTripCase{8, 8, false, false},
                                           RoundTripCase{12, 12, false, true},
                                           RoundTripCase{12, 12, false, false},
                                           RoundTripCase{16, 16, false, true},
                                           RoundTripCase{16, 12, false, false},
                                           RoundTripCase{16, 12, true, true},
                                           RoundTripCase{16, 10, true, false}),
                         [](const ::testing::TestParamInfo<RoundTripCase>& info) {
                           const RoundTripCase& c = info.param;
                           return "bit" + std::to_string(c.color_bit) + "_effective" +
                                  std::to_string(c.effective_bits) + (c.high ? "_higher" : "") +
                                  (c.cihx ? "_cihx" : "_cih");
                         });

// A header laid out as PFV writes it (sections after the first empty line repeat keys of other
// devices; "Partition Number: 1" has no space before the colon), with data packed by hand.
TEST(Mraw, PfvStyleCihWrittenByHand) {
  TempDir tmp("mraw");
  const std::string cih =
      "#Camera Information Header\r\n"
      "Date : 2016/4/21\r\n"
      "Camera Type : FASTCAM SA-Z type 2100K-M-64GB\r\n"
      "Record Rate(fps) : 60000\r\n"
      "Shutter Speed(s) : 1/800000\r\n"
      "Trigger Mode : Start\r\n"
      "Original Total Frame : 677\r\n"
      "Total Frame : 2\r\n"
      "Start Frame : 49300\r\n"
      "Image Width : 4\r\n"
      "Image Height : 1\r\n"
      "Color Type : Mono\r\n"
      "Color Bit : 12\r\n"
      "File Format : MRaw\r\n"
      "EffectiveBit Depth : 12\r\n"
      "EffectiveBit Side : Lower\r\n"
      "Partition Number: 1\r\n"
      "Device Last Error : -1:0xffffffff\r\n"
      "\r\n"
      "#Device 1 (Current):\r\n"
      "Image Width : 1024\r\n"
      "END\r\n";
  WriteBytes(tmp / "pfv.cih", cih);
  // Frame 0: 0xABC 0x123 0xFFF 0x001; frame 1: 0x000 0x800 0x7FF 0x555.
  WriteBytes(tmp / "pfv.mraw", std::string("\xAB\xC1\x23\xFF\xF0\x01"
                                           "\x00\x08\x00\x7F\xF5\x55",
                                           12));
  const MrawReader reader(tmp / "pfv.cih");
  EXPECT_EQ(reader.header().width, 4);
  EXPECT_EQ(reader.header().frames, 2);
  EXPECT_EQ(reader.header().start_frame, 49300);
  EXPECT_EQ(reader.header().record_rate_hz, 60000.0);
  EXPECT_EQ(reader.header().camera_type, "FASTCAM SA-Z type 2100K-M-64GB");
  const cv::Mat f0 = reader.ReadFrame(0), f1 = reader.ReadFrame(1);
  const uint16_t e0[4] = {0xABC, 0x123, 0xFFF, 0x001}, e1[4] = {0x000, 0x800, 0x7FF, 0x555};
  for (int x = 0; x < 4; ++x) {
    EXPECT_EQ(f0.at<uint16_t>(0, x), e0[x]) << "frame 0 pixel " << x;
    EXPECT_EQ(f1.at<uint16_t>(0, x), e1[x]) << "frame 1 pixel " << x;
  }
}

TEST(Mraw, TruncatedOrLongerFileIsRefusedNamingIt) {
  TempDir tmp("mraw");
  const std::string base = tmp / "cut";
  MrawWriteOptions o;
  o.color_bit = 12;
  WriteMraw(base, RandomFrames(5, 16, 8, 12, 3), o);  // 192 bytes per frame
  const std::string mraw = base + ".mraw";
  const std::string full = ReadBytes(mraw);
  ASSERT_EQ(full.size(), 5u * 192u);
  WriteBytes(mraw, full.substr(0, 4 * 192 + 100));  // a copy that stopped mid-frame
  const std::string cut = ErrorOf([&] { MrawReader r(base + ".cihx"); });
  EXPECT_ONE_LINE_CONTAINING(cut, mraw + ": 868 bytes");
  EXPECT_ONE_LINE_CONTAINING(cut, "5 frames of 16x8 at 12 bit = 192 bytes each, 960 in all");
  EXPECT_ONE_LINE_CONTAINING(cut, "truncated? it holds 4 whole frame(s) and 100 bytes");
  WriteBytes(mraw, full + std::string(7, '\0'));
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(mraw); }), "7 extra bytes");
  WriteBytes(mraw, full);
  EXPECT_NO_THROW(MrawReader r(mraw));
}

TEST(Mraw, HeaderThatDisagreesWithTheDataIsRefused) {
  TempDir tmp("mraw");
  const std::string base = tmp / "h";
  MrawWriteOptions o;
  o.color_bit = 16;
  WriteMraw(base, RandomFrames(3, 10, 6, 16, 4), o);
  const std::string cihx = base + ".cihx";
  const std::string good = ReadBytes(cihx);
  auto edit = [&](const std::string& from, const std::string& to,
                  const std::string& from2 = "", const std::string& to2 = "") {
    std::string s = good;
    const size_t at = s.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    s.replace(at, from.size(), to);
    if (!from2.empty()) {
      const size_t at2 = s.find(from2);
      EXPECT_NE(at2, std::string::npos) << from2;
      s.replace(at2, from2.size(), to2);
    }
    WriteBytes(cihx, s);
  };
  edit("<width>10</width>", "<width>12</width>");  // 12x6x2 bytes x 3 != 360
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cihx); }), base + ".mraw: 360 bytes");
  edit("<totalFrame>3</totalFrame>", "<totalFrame>4</totalFrame>");
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cihx); }), "truncated?");
  edit("<bit>16</bit>", "<bit>8</bit>", "<depth>16</depth>", "<depth>8</depth>");  // 180 bytes
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cihx); }), "longer than the header says");
  edit("<bit>16</bit>", "<bit>10</bit>");
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cihx); }),
                             cihx + ": colour bit 10 (expected 8, 12 or 16)");
  edit("<type>Mono</type>", "<type>Color</type>");
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cihx); }),
                             cihx + ": imageDataInfo/colorInfo/type: 'Color'");
  edit("<height>6</height>", "<height>six</height>");
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cihx); }),
                             cihx + ": imageDataInfo/resolution/height: 'six' (expected an integer)");
  edit("<recordRate>1000</recordRate>", "");
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cihx); }),
                             cihx + ": recordInfo/recordRate: missing");
  WriteBytes(cihx, good.substr(0, good.size() / 2));  // cut short
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cihx); }), cihx + ": malformed XML");
  WriteBytes(cihx, good);
  EXPECT_NO_THROW(MrawReader r(cihx));
}

TEST(Mraw, CihHeaderErrorsNameFileAndKey) {
  TempDir tmp("mraw");
  const std::string base = tmp / "t";
  MrawWriteOptions o;
  o.color_bit = 8;
  o.cihx = false;
  WriteMraw(base, RandomFrames(2, 8, 4, 8, 5), o);
  const std::string cih = base + ".cih";
  const std::string good = ReadBytes(cih);
  auto without = [&](const std::string& line) {
    std::string s = good;
    const size_t at = s.find(line);
    EXPECT_NE(at, std::string::npos) << line;
    s.erase(at, s.find('\n', at) - at + 1);
    WriteBytes(cih, s);
  };
  without("Image Width : 8");
  // The second section's "Image Width : 0" must not stand in for the missing first one.
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cih); }), cih + ": Image Width: missing");
  without("File Format : MRaw");
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cih); }), cih + ": File Format: missing");
  WriteBytes(cih, good);
  fs::remove(cih);
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(base + ".mraw"); }),
                             base + ".mraw: no header beside it");
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cih); }), cih + ": missing");
  WriteBytes(cih, good);
  fs::remove(base + ".mraw");
  EXPECT_ONE_LINE_CONTAINING(ErrorOf([&] { MrawReader r(cih); }), base + ".mraw: cannot be opened");
}

TEST(Mraw, WriterRefusesValuesAboveTheBitDepth) {
  TempDir tmp("mraw");
  cv::Mat m(2, 2, CV_16UC1, cv::Scalar(4096));
  MrawWriteOptions o;
  o.color_bit = 12;
  EXPECT_THROW(WriteMraw(tmp / "x", {m}, o), std::invalid_argument);
  o.color_bit = 16;
  o.effective_bit_depth = 12;
  EXPECT_THROW(WriteMraw(tmp / "x", {m}, o), std::invalid_argument);
  o.effective_bit_depth = 13;
  EXPECT_NO_THROW(WriteMraw(tmp / "x", {m}, o));
  cv::Mat odd(3, 3, CV_16UC1, cv::Scalar(1));
  o.color_bit = 12;
  o.effective_bit_depth = 0;
  EXPECT_THROW(WriteMraw(tmp / "y", {odd}, o), std::invalid_argument);
}

}  // namespace
}  // namespace tomofluid::capture
