// Replay: recorded data read back as frames, either by random access (FrameSource: export,
// reconstruction, offline work) or behind the Camera interface (ReplayCamera: anything that
// records or processes live cameras, e.g. the Recorder, runs unchanged on a recording).
//
// Sources (one camera stream each):
//   a recording folder        one camera of it; frame indices, timestamps and flags as recorded
//   a TIFF/PNG sequence       a folder's .tif/.tiff/.png files, or a glob ("shots/img_*.tif"),
//                             in natural order (img_2 before img_10); frame i = the i-th file
//   a video file              anything OpenCV's VideoCapture decodes; colour is converted to
//                             grey (8-bit)
//   Photron MRAW              .mraw with .cihx/.cih (mraw.hpp)
// Outside recordings, the frame index is the position in the source and the device timestamp
// is index / frame rate (from the file, or given).
//
// Errors are std::runtime_error with one line naming the file and the problem, e.g.
// "shots/img_0007.tif: unreadable or corrupt image".
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/capture/camera.hpp"
#include "tomofluid/capture/recording.hpp"

namespace tomofluid::capture {

struct SourceFrame {
  int64_t frame_index = 0;   // recording index, or position in the source
  int64_t timestamp_ns = 0;  // device time: the recording's, or index * 1e9 / frame rate
  uint32_t flags = kFrameOk; // recording flags (kFrameOk for other sources)
  cv::Mat image;             // one channel: CV_8U (Mono8), CV_16U (Mono16) or CV_32F (Mono32f)
};

// Random access to one camera stream. Not thread-safe (a video decodes sequentially).
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // What it reads, for messages: "MRAW shot.mraw", "video run.avi", "recording rec/ camera cam0".
  virtual const std::string& description() const = 0;
  // Name (for the recording folder), size, pixel format and bit depth of every frame.
  virtual const RecordingCamera& camera() const = 0;
  virtual double frame_rate_hz() const = 0;
  virtual int64_t num_frames() const = 0;
  // The frame at `position` (0..num_frames()-1, source order). std::out_of_range outside;
  // std::runtime_error naming the file if it is missing, corrupt or of another size or type.
  virtual SourceFrame Read(int64_t position) = 0;
  // The recording's recording.yaml for recording sources (export keeps its trigger mode,
  // quantity and start time); nullptr for other sources.
  virtual const RecordingInfo* recording_info() const { return nullptr; }
  // The frame index at `position` without reading the image (= position outside recordings).
  virtual int64_t FrameIndexAt(int64_t position) const { return position; }
};

struct SourceOptions {
  // Folder name of the stream in an export (sources other than recordings).
  std::string camera_name = "cam0";
  // Frames per second for sequences (required) and videos (0 = the file's rate).
  double frame_rate_hz = 0.0;
  // Significant bits of 16-bit sequences (0 = 16). MRAW has its own (the header's).
  int bit_depth = 0;
  // Which camera of a recording ("" = the only one; required if it has several).
  std::string recording_camera;
  std::string Check() const;  // empty if valid
};

std::unique_ptr<FrameSource> OpenRecordingSource(const std::string& dir,
                                                 const SourceOptions& options);
// `pattern` is a folder (its .tif/.tiff/.png files) or a glob pattern. The first image fixes
// size and type; it is read at open, so an empty or unreadable start fails early.
std::unique_ptr<FrameSource> OpenImageSequence(const std::string& pattern,
                                               const SourceOptions& options);
// Decodes the whole file once at open to count its frames (containers' frame counts are
// estimates) and to find a cut-off end early; Read then decodes forward, reopening to go back.
// If fewer frames decode than the container states (a copy cut short), the last decoded one,
// which FFmpeg may have patched up, is left out, with a warning.
std::unique_ptr<FrameSource> OpenVideoSource(const std::string& path,
                                             const SourceOptions& options);
std::unique_ptr<FrameSource> OpenMrawSource(const std::string& path,
                                            const SourceOptions& options);
// Picks the kind by the path: a folder holding recording.yaml is a recording; .mraw/.cih/.cihx
// is MRAW; another folder, or a path with * ? or [, is an image sequence; anything else a video.
std::unique_ptr<FrameSource> OpenFrameSource(const std::string& path,
                                             const SourceOptions& options);

// ---- Replay behind the Camera interface -------------------------------------------------------

struct ReplayOptions {
  // Delivery pace for free run: the source's frame rate times `speed` (1 = real time), or, with
  // as_fast_as_possible, as fast as the source reads. A Configure() frame_rate_hz overrides the
  // rate. Software trigger: one frame per trigger, unpaced.
  double speed = 1.0;
  bool as_fast_as_possible = false;
  // Range of source positions to replay: [first, first + count); count < 0 = to the end.
  int64_t first = 0;
  int64_t count = -1;
  std::string Check() const;  // empty if valid
};

// A Camera whose frames come from a FrameSource. Frame ids are the source's frame indices
// (frame_id_period() == 0), so a gap in a recording shows up as a drop downstream; the device
// timestamp is the source's, the host timestamp CLOCK_REALTIME at delivery. Frames flagged
// incomplete in a recording are delivered with BufferStatus::kMissingPackets.
//
// What Configure accepts: pixel format, width and height equal to the source's (0 = keep),
// zero offsets, a frame rate (the replay pace), the trigger mode and the pool size; anything
// else (exposure, gain, another size) is reported kInvalid: a replay cannot change the images.
// The Camera interface has no end of stream: after the last frame PopFrame times out and
// finished() turns true.
class ReplayCamera : public Camera {
 public:
  // Takes ownership of the source. std::invalid_argument for bad options.
  ReplayCamera(std::unique_ptr<FrameSource> source, ReplayOptions options);
  ~ReplayCamera() override;

  const CameraDescription& description() const override { return description_; }
  ConfigureResult Configure(const CameraSettings& settings) override;
  void Start() override;
  void Stop() override;
  void SoftwareTrigger() override;
  // Errors of the source (a corrupt frame) are thrown from here, naming the file.
  bool PopFrame(Frame* frame, int64_t timeout_us) override;
  void Requeue(Frame* frame) override;
  StreamCounters counters() const override;
  uint64_t frame_id_period() const override { return 0; }

  // True once every frame of the range has been delivered.
  bool finished() const { return next_ >= end_; }
  // The settings that reproduce the source (pixel format as the Recorder names it: Mono8,
  // Mono10..Mono16 by bit depth, Mono32f).
  CameraSettings NativeSettings() const;
  const FrameSource& source() const { return *source_; }

 private:
  struct Buffer {
    SourceFrame frame;
    bool lent = false;
  };
  std::unique_ptr<FrameSource> source_;
  ReplayOptions options_;
  CameraDescription description_;
  CameraSettings settings_;
  double pace_hz_ = 0.0;  // 0 = unpaced
  std::vector<Buffer> pool_;
  int64_t next_ = 0;      // next source position to deliver
  int64_t end_ = 0;
  bool started_ = false;
  int64_t start_steady_ns_ = 0;
  int64_t delivered_ = 0;
  mutable std::mutex mutex_;  // guards triggers_ and counters_
  std::condition_variable trigger_cv_;
  int64_t triggers_ = 0;
  StreamCounters counters_;
};

// ---- Export to a recording folder -------------------------------------------------------------

struct ExportOptions {
  std::string out_dir;  // must not hold a recording
  // Frame indices [first, last) to export; last < 0 = to the end. (Outside recordings the
  // index is the position in the source.)
  int64_t first = 0;
  int64_t last = -1;
  // recording.yaml fields for sources that are not recordings (recordings keep their own).
  std::string trigger_mode = "free_run";
  std::string quantity = "intensity";
  // Called after every frame written, with frames done and the total.
  std::function<void(int64_t done, int64_t total)> on_progress;
  std::string Check() const;  // empty if valid
};

struct ExportResult {
  std::vector<int64_t> frames_per_camera;
  int64_t frames_written = 0;
};

// Writes the sources (one camera each, distinct camera names, same frame rate expected) as one
// recording folder: recording.yaml, per camera index.csv and one TIFF per frame, keeping frame
// indices, timestamps and flags. std::invalid_argument for bad options or an empty range;
// std::runtime_error naming the file for a source or write error (frames written before stay
// readable: the writer's crash guarantees hold).
ExportResult ExportToRecording(std::vector<std::unique_ptr<FrameSource>> sources,
                               const ExportOptions& options);

}  // namespace tomofluid::capture
