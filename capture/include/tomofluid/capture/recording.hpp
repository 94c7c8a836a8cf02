// The recording folder (DESIGN.md "Recording"; schema in docs/formats.md):
//
//   rec/recording.yaml          cameras, pixel format, bit depth, frame rate, trigger, start time
//   rec/<camera>/index.csv      frame_index,timestamp_ns,flags,file[,offset]   (one line a frame)
//   rec/<camera>/<file>         one image per frame: TIFF (8/16-bit integer or 32-bit float) or
//                               PNG; or
//   rec/<camera>/frames.raw     the raw container: every frame's pixels as stored in memory
//                               (rows packed, little endian), at the byte `offset` its index line
//                               gives, each frame padded to a multiple of kRawAlignment bytes
//
// The writer appends a frame's index line only after its image (or its bytes in the container)
// is completely written and flushed, so after a crash every line of index.csv points to a
// complete frame; a truncated last line is ignored by the reader, and container bytes past the
// last indexed frame are never read.
//
// recording.yaml (format_version 1), written exactly in this shape; the reader rejects unknown
// and missing keys (only `notes` may be absent) with "rec/recording.yaml: cameras[1].width: ...":
//
//   format_version: 1
//   frame_rate_hz: 100.0
//   trigger_mode: synthetic        # free_run | software | hardware | synthetic
//   start_time_ns: 0
//   quantity: optical_depth        # intensity | optical_depth
//   cameras:
//     - name: cam0                 # folder rec/cam0/
//       width: 100
//       height: 150
//       pixel_format: Mono32f      # Mono8 | Mono16 | Mono32f
//       bit_depth: 32              # 1..8 for Mono8, 1..16 for Mono16, 32 for Mono32f
//       notes: ""
//
// index.csv: the header line `frame_index,timestamp_ns,flags,file`, then one line per frame with
// strictly increasing frame indices; `file` is a plain file name in the camera folder
// (default frame_000012.tiff: the frame index, 6 digits or more). A raw-container camera's
// index has the header `frame_index,timestamp_ns,flags,file,offset` and every line names the
// container (`frames.raw`) and the frame's byte offset in it. `tomofluid capture export`
// turns either into TIFF per frame.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace tomofluid::capture {

// Bits of FrameRecord::flags.
enum FrameFlags : uint32_t {
  kFrameOk = 0,
  kFrameIncomplete = 1u << 0,  // missing packets / partial buffer
  kFrameDropBefore = 1u << 1,  // one or more frames were lost before this one
  kFrameDuplicate = 1u << 2,
  // Free run: the frame's timestamp is more than half a period from its camera's schedule
  // (FrameGrouper), so its group is not confirmed by time; readers count that group incomplete.
  kFrameOffSchedule = 1u << 3,
};

// The recording.yaml format_version this code writes and reads.
inline constexpr int kRecordingFormatVersion = 1;

struct RecordingCamera {
  std::string name;           // also the folder name
  int width = 0;
  int height = 0;
  std::string pixel_format;   // "Mono8", "Mono16", "Mono32f"
  int bit_depth = 0;          // significant bits (e.g. 12 in Mono16)
  std::string notes;
};

struct RecordingInfo {
  std::vector<RecordingCamera> cameras;
  double frame_rate_hz = 0.0;
  std::string trigger_mode = "software";  // "free_run", "software", "hardware", "synthetic"
  int64_t start_time_ns = 0;              // CLOCK_REALTIME of the first frame group
  // What a pixel holds: "intensity" (linear camera counts) or "optical_depth" (-log(I/I0)).
  std::string quantity = "intensity";
  // Empty if valid, else the first problem with its key, e.g.
  // "cameras[1].pixel_format: 'Mono9' (expected Mono8, Mono16 or Mono32f)".
  std::string Check() const;
};

// The OpenCV type of a pixel format: CV_8UC1 (Mono8), CV_16UC1 (Mono16), CV_32FC1 (Mono32f);
// -1 for an unknown format.
int PixelFormatCvType(const std::string& pixel_format);
// The default frame file name: "frame_000012.tiff".
std::string FrameFileName(int64_t frame_index);

// Reads / writes recording.yaml alone. Errors name the file and the key.
RecordingInfo LoadRecordingInfo(const std::string& path);
void SaveRecordingInfo(const RecordingInfo& info, const std::string& path);

// Frames in a raw container start at multiples of this (O_DIRECT's alignment on every disk we
// know of: 4 KiB pages and sectors); a frame's slot is its size rounded up to it.
inline constexpr size_t kRawAlignment = 4096;
// The container's file name in each camera folder.
inline constexpr const char* kRawContainerFile = "frames.raw";

struct FrameRecord {
  int64_t frame_index = 0;
  int64_t timestamp_ns = 0;
  uint32_t flags = kFrameOk;
  std::string file;  // relative to the camera folder
  // Byte offset of the frame in `file` when `file` is a raw container; -1 for an image file.
  int64_t offset = -1;
};

// index.csv's text for `frames`: the header (with the offset column when `container`) and one
// line per frame. What the writer appends and `capture recover` rewrites.
std::string FormatIndex(const std::vector<FrameRecord>& frames, bool container);

// How a RecordingWriter stores frames.
enum class FrameStorage {
  kImageFiles,    // a TIFF/PNG per frame: the interchange form
  kRawContainer,  // frames.raw per camera, written in large aligned blocks (O_DIRECT where the
                  // file system has it): the recorder's form, several times faster
};
// "raw" / "tiff" (as in capture rig files and `capture record --storage`); nullopt otherwise.
std::optional<FrameStorage> ParseFrameStorage(const std::string& name);

// Writes a recording folder. Not thread-safe; one writer per folder.
// Exception (relied on by the Recorder's writer thread per camera): WriteFrame calls for
// *different* cameras may run concurrently, since each camera has its own folder, index file and
// state and info() is only read; calls for one camera must not overlap.
//
// Durability: each frame is encoded in memory, written to a hidden temporary file, fsync'd,
// renamed to its final name, the camera folder is fsync'd, and only then is the index line
// appended (one write) and the index fsync'd. That is three fsyncs per frame: correct after a
// power cut, but on a slow disk it bounds the frame rate (here ~115 fps). WriteFrames keeps the
// guarantee for a group of frames with two flushes per group (the Recorder writes whatever waits
// in its ring as one group). Image files cost an encode per frame (OpenCV's TIFF is LZW) and
// go through the page cache: measured ~200 MB/s at 1024x1024 here, where the disk takes
// ~1.3 GB/s O_DIRECT; hence the raw container below for recording.
//
// Raw container (FrameStorage::kRawContainer): a group of frames is written with one pwritev of
// aligned blocks at the end of frames.raw (opened O_DIRECT, so the page cache neither copies
// nor stalls on them; buffered where the file system refuses O_DIRECT). Written frames are
// committed — fdatasync, then their index lines appended and fsync'd: the same guarantee —
// once kCommitFrames are waiting or kCommitInterval has passed since the last commit, and by
// Commit() and the destructor: two flushes per commit rather than per group, so a writer that
// keeps up with small groups still runs at the disk's rate. A crash loses at most the frames
// of the last interval (they were never indexed). A write that fails part-way (a full disk)
// commits the frames that were wholly written, truncates the rest and throws.
class RecordingWriter {
 public:
  // Creates dir and one folder per camera with an index.csv holding only the header, then
  // writes recording.yaml. Throws std::invalid_argument if info.Check() fails and
  // std::runtime_error naming the file if dir already holds a recording.yaml (or a camera folder
  // already holds an index.csv) or on any I/O failure.
  RecordingWriter(const std::string& dir, const RecordingInfo& info,
                  FrameStorage storage = FrameStorage::kImageFiles);
  ~RecordingWriter();
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;

  // Writes one frame of camera `camera` (index into info.cameras). The image type must match the
  // camera's pixel format (CV_8U Mono8, CV_16U Mono16, CV_32F Mono32f) and size, a float image
  // must be finite, and record.frame_index must be >= 0 and greater than the camera's previous
  // one: otherwise std::invalid_argument naming the camera. record.file empty means
  // FrameFileName(record.frame_index); a given name must be a plain file name ending in .tiff,
  // .tif or .png (PNG only for Mono8/Mono16). Throws std::runtime_error
  // "rec/cam0/frame_000012.tiff: write failed (<strerror>)" on any I/O failure (e.g. a full
  // disk); frames written before stay readable and the failed frame is not in the index. If even
  // the index could not be restored after a failed append, later calls for that camera throw.
  void WriteFrame(int camera, const FrameRecord& record, const cv::Mat& image);
  // Writes consecutive frames of one camera as one durability group: each image is written and
  // renamed into place, then one syncfs() makes all of them durable, then their index lines are
  // appended in one write and fsync'd. The same guarantee as WriteFrame (an index line only ever
  // points to a complete, durable image) for two flushes per group instead of three per frame:
  // what lets a recorder keep up with a fast camera on a disk whose flush costs milliseconds.
  // The checks and errors are WriteFrame's. If frame k fails, frames before k are still
  // committed (indexed) and the error for frame k is thrown; later frames are not written.
  // Returns the number of frames committed (all of them when it returns).
  // With kRawContainer, WriteFrame and WriteFrames copy the images into aligned blocks and call
  // WriteRawFrames; record.file must then be empty.
  size_t WriteFrames(int camera, const std::vector<FrameRecord>& records,
                     const std::vector<cv::Mat>& images);
  // kRawContainer only: writes consecutive frames of one camera from caller-owned blocks, each
  // raw_stride(camera) bytes (the frame's pixels, rows packed, then padding) at an address
  // aligned to kRawAlignment; the blocks are borrowed for the call. Checks, errors and the
  // return value as WriteFrames. std::invalid_argument for a misaligned block.
  // Returns the frames written (their blocks may be reused); they are indexed at the next
  // commit. If a commit fails, the uncommitted frames are lost, last_frame_index() goes back to
  // the last committed frame and the error is thrown.
  size_t WriteRawFrames(int camera, const std::vector<FrameRecord>& records,
                        const std::vector<const uint8_t*>& blocks);
  // Commits the camera's written frames now (raw container; image files commit at once).
  void Commit(int camera);
  // Frames of `camera` in index.csv so far.
  int64_t frames_committed(int camera) const;
  static constexpr size_t kCommitFrames = 256;
  static constexpr std::chrono::milliseconds kCommitInterval{100};
  // Bytes a frame of `camera` occupies in the container: its size rounded up to kRawAlignment.
  size_t raw_stride(int camera) const;
  FrameStorage storage() const { return storage_; }
  // The frame index last written for `camera` (-1 before the first); committed except for a
  // raw container's frames waiting for their commit.
  int64_t last_frame_index(int camera) const;
  const RecordingInfo& info() const { return info_; }
  const std::string& dir() const { return dir_; }

 private:
  struct CameraState;
  struct Encoded;
  Encoded Encode(int camera, const FrameRecord& record, const cv::Mat& image,
                 int64_t previous_index) const;
  static void AppendIndex(CameraState& st, const std::string& lines);
  void CommitRaw(CameraState& st);
  void CheckFrame(int camera, const FrameRecord& record, const cv::Mat& image,
                  int64_t previous_index) const;
  std::string dir_;
  RecordingInfo info_;
  FrameStorage storage_ = FrameStorage::kImageFiles;
  std::vector<std::unique_ptr<CameraState>> cameras_;
};

// Reads a recording folder. Every error names the file and the problem. Thread-safe once
// constructed (ReadFrame only reads).
class RecordingReader {
 public:
  // Reads recording.yaml and every camera's index.csv; throws std::runtime_error naming the
  // file for a missing or malformed recording.yaml, a missing index.csv, a malformed line or
  // non-increasing frame indices. A truncated last index line (no trailing newline, or one that
  // does not parse) is what a crash leaves: it is dropped with a warning.
  explicit RecordingReader(const std::string& dir);
  const RecordingInfo& info() const { return info_; }
  const std::string& dir() const { return dir_; }
  int num_cameras() const { return int(info_.cameras.size()); }
  int CameraIndex(const std::string& name) const;  // -1 if absent
  const std::vector<FrameRecord>& frames(int camera) const { return frames_[camera]; }
  // Whether the camera's frames are in a raw container (its index has the offset column).
  bool is_container(int camera) const { return container_[size_t(camera)]; }
  // Frame indices present for every camera (the complete frame groups), ascending; a frame
  // flagged kFrameOffSchedule counts as absent (its group is not confirmed by time).
  std::vector<int64_t> CompleteFrameIndices() const;
  // Reads the image of `camera` with frame index `frame_index`; throws std::runtime_error naming
  // the file if it is missing, unreadable, of the wrong size or type, or (float) holds a NaN or
  // Inf: "rec/cam0/frame_000003.tiff: pixel (12, 40) is NaN" with the pixel as (x, y).
  // Returned as stored (CV_8U/16U/32F). std::out_of_range for a camera or a frame index that is
  // not in the index.
  cv::Mat ReadFrame(int camera, int64_t frame_index) const;
  // The path of a camera's frame file (whether or not it exists).
  std::string FramePath(int camera, const FrameRecord& record) const;

 private:
  std::string dir_;
  RecordingInfo info_;
  std::vector<std::vector<FrameRecord>> frames_;
  std::vector<bool> container_;
};

}  // namespace tomofluid::capture
