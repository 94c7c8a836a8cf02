// Photron MRAW: the raw frame file of Photron FASTCAM cameras (PFV software), with its
// camera information header beside it: `name.cihx` (XML, current PFV versions) or `name.cih`
// (older: `Key : Value` text lines). The rules below are those of the public readers that decode
// PFV's files (pyMRAW; Ivo Peters' mraw reader) and of PFV-written headers published with
// them; no PFV-written .mraw was at hand to test against, so the tests build files by these rules:
//
//   name.mraw   frames back to back, no header, no padding; one frame is width*height pixels,
//               rows top to bottom, packed by "Color Bit" (cih) / colorInfo/bit (cihx):
//                 8  bit: one byte per pixel;
//                 12 bit: two pixels in three bytes, most significant bits first:
//                         p0 = b0 << 4 | b1 >> 4,   p1 = (b1 & 0x0F) << 8 | b2;
//                 16 bit: two bytes per pixel, little endian.
//   name.cih    lines `Key : Value` up to the first empty line: Image Width, Image Height,
//               Total Frame, Color Type (Mono), Color Bit, EffectiveBit Depth,
//               EffectiveBit Side (Lower | Higher), Record Rate(fps), File Format (MRaw),
//               Start Frame.
//   name.cihx   optional binary bytes, then <cih> ... </cih> (UTF-8 XML): frameInfo/totalFrame,
//               frameInfo/startFrame, recordInfo/recordRate, imageDataInfo/resolution/{width,
//               height}, imageDataInfo/colorInfo/{type,bit}, imageDataInfo/effectiveBit/{depth,
//               side}, imageFileInfo/fileFormat.
//
// Decoded frames keep their counts in the low bits: 8-bit files give CV_8U, 12- and 16-bit files
// CV_16U. "EffectiveBit Side: Higher" (the significant bits at the top of each word) is
// shifted down by color bit - depth so that a pixel is always < 2^depth, as Mono16 with bit_depth
// promises elsewhere in the suite (the bits shifted out are zero in such files).
//
// Errors are std::runtime_error with one line naming the file and the problem:
//   "shot.mraw: 868 bytes, but shot.cihx says 5 frames of 16x8 at 12 bit = 192 bytes each, 960
//    in all (truncated? it holds 4 whole frame(s) and 100 bytes)",
//   "shot.cih: Image Width: missing", "shot.cihx: malformed XML at byte 412: ...".
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace tomofluid::capture {

struct MrawHeader {
  int width = 0;                  // pixels
  int height = 0;
  int64_t frames = 0;             // frames in the .mraw file (cih "Total Frame")
  int64_t start_frame = 0;        // camera frame number of the first stored frame (may be < 0)
  int color_bit = 0;              // bits per stored pixel: 8, 12 or 16
  int effective_bit_depth = 0;    // significant bits of a pixel (<= color_bit)
  bool effective_bit_high = false;  // significant bits at the top of the word ("Higher")
  double record_rate_hz = 0.0;    // frames per second as recorded
  std::string camera_type;        // e.g. "FASTCAM SA-Z ..." (informational, may be empty)
  // Bytes of one packed frame.
  int64_t FrameBytes() const { return int64_t(width) * height * color_bit / 8; }
  // Empty if consistent, else e.g. "Color Bit: 10 (expected 8, 12 or 16)".
  std::string Check() const;
};

// Reads a .cih or .cihx file (chosen by its extension). Throws std::runtime_error naming the
// file and the key for a missing, unparsable or unsupported value (colour data, a file format
// other than MRaw, a colour bit other than 8/12/16).
MrawHeader ReadMrawHeader(const std::string& header_path);

// 12-bit packing as Photron writes it. n_pixels must be even; `packed` holds n_pixels*3/2 bytes.
void UnpackMono12(const uint8_t* packed, size_t n_pixels, uint16_t* pixels);
void PackMono12(const uint16_t* pixels, size_t n_pixels, uint8_t* packed);

// Random access to the frames of one MRAW file; each ReadFrame seeks (pread) to its frame, so
// the file is never loaded whole. Thread-safe once constructed.
class MrawReader {
 public:
  // `path` is the .cihx, the .cih or the .mraw (the header is then looked for beside it, .cihx
  // first). Throws std::runtime_error naming the file if the header is bad, the .mraw is
  // missing, or its size is not frames x frame bytes (a truncated copy, or a header that
  // disagrees with the data).
  explicit MrawReader(const std::string& path);
  ~MrawReader();
  MrawReader(const MrawReader&) = delete;
  MrawReader& operator=(const MrawReader&) = delete;

  const MrawHeader& header() const { return header_; }
  const std::string& mraw_path() const { return mraw_path_; }
  const std::string& header_path() const { return header_path_; }
  int64_t num_frames() const { return header_.frames; }
  // Frame i (0-based position in the file) as CV_8U (8-bit) or CV_16U (12/16-bit).
  // std::out_of_range outside 0..num_frames()-1; std::runtime_error naming the file on a read
  // failure (e.g. the file shrank since it was opened).
  cv::Mat ReadFrame(int64_t i) const;

 private:
  MrawHeader header_;
  std::string mraw_path_;
  std::string header_path_;
  int fd_ = -1;
};

// Writes an MRAW file and its header by the rules above: for tests and for handing data to
// Photron tools. Meant for synthetic data, so it checks hard.
struct MrawWriteOptions {
  int color_bit = 16;             // 8, 12 or 16
  int effective_bit_depth = 0;    // 0 = color_bit
  bool effective_bit_high = false;  // store pixel << (16 - depth) in 16-bit files ("Higher")
  double record_rate_hz = 1000.0;
  int64_t start_frame = 0;
  bool cihx = true;               // write name.cihx (XML) or name.cih (text)
  std::string Check() const;      // empty if valid
};

// Writes base_path + ".mraw" and base_path + (".cihx" | ".cih"). Every frame must be one
// channel, the same size, CV_8U for color_bit 8 and CV_16U otherwise, with every pixel
// < 2^effective_bit_depth; 12-bit frames need an even pixel count. std::invalid_argument for a
// frame that breaks this, std::runtime_error naming the file on an I/O failure.
void WriteMraw(const std::string& base_path, const std::vector<cv::Mat>& frames,
               const MrawWriteOptions& options);

}  // namespace tomofluid::capture
