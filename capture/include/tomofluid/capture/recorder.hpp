// The recorder: N cameras -> one recording folder (docs/formats.md), losing no frame silently.
//
// Per camera: a grab thread pops frames from the backend, copies them into a bounded ring of
// preallocated, page-aligned slots and requeues the backend's buffer at once; a writer thread
// drains the ring into the RecordingWriter (by default the raw container: the slots themselves
// are written with one O_DIRECT pwritev; or TIFF per frame). What waits in the ring, up to 32
// frames, is written as one durability group, so a writer that falls behind catches up in
// larger writes instead of overflowing. The ring absorbs disk stalls (single writes stall
// up to 50 ms here, a flush costs several ms): size it for well over 50 ms of frames.
//
// Frame groups: with a software trigger a frame belongs to the group whose trigger it answers;
// free-running or hardware-triggered cameras are grouped by host timestamp through a
// FrameGrouper (frame_grouper.hpp): each camera's frames follow its own schedule (the lower
// envelope of its timestamps, frame ids keeping their place), the first camera matched is the
// reference whose schedule is the group grid, and every other camera joins at the group nearest
// in time. A camera that stalls and resumes on a shifted schedule moves its own groups (once
// kAlignFrames frames agree; its frames wait that long, so they move too) and never another
// camera's; a burst of late frames stays where its ids put it. So a camera that starts late
// or stalls leaves groups incomplete, never shifted; a frame whose time does not confirm its
// group is written flagged kFrameOffSchedule (readers count that group incomplete); a move
// leaves a group without the camera (no drop flag) or a frame whose group is taken (not
// written, counted as unmatched).
//
// In software-trigger mode one trigger thread fires every camera once per frame group and waits
// (bounded) for each camera's frame of that group before firing the next, so a camera that
// samples its trigger at a fixed tick (Aravis's fake: 25 Hz) never merges two triggers.
//
// Within a camera, frame indices follow the device frame ids (wrap-aware, FrameIdTracker) from
// the group of its first frame, so a frame lost anywhere (in transport, for want of a buffer, or
// because the ring was full) leaves a gap and the next frame written carries kFrameDropBefore.
// A buffer with a bad status (missing packets, timeout...) is written with kFrameIncomplete
// when its size is right (the holes are the camera's, never passed off as good) and skipped
// and counted otherwise.
//
// No exception escapes a recorder thread: each stores its first error in its camera's stats and
// stops the recording; Run() then returns with `error` set. Frames already in the rings are
// still written after an error elsewhere (a camera that vanished, another camera's disk error);
// only a writer's own failure (e.g. a full disk: RecordingWriter keeps every frame before it
// readable) ends that camera's writing early.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "tomofluid/capture/camera.hpp"
#include "tomofluid/capture/frame_grouper.hpp"
#include "tomofluid/capture/recording.hpp"

namespace tomofluid::capture {

struct RecorderOptions {
  // Output folder; must not already hold a recording.
  std::string out_dir;
  // Folder names of the cameras, one per camera; empty means cam0, cam1, ...
  std::vector<std::string> camera_names;
  // Frame groups to record (each camera records frame indices 0 .. frames-1).
  int64_t frames = 100;
  // For a recording bounded by duration_s alone.
  static constexpr int64_t kUnlimitedFrames = int64_t(1) << 60;
  // Stop after this many seconds from the start of acquisition (0 = no limit; `frames` still
  // bounds it). The recording then ends on a common group: software trigger stops firing,
  // free-running cameras stop after the highest group any camera has reached, so the last
  // group is complete unless a camera falls silent.
  double duration_s = 0.0;
  TriggerMode trigger = TriggerMode::kSoftware;
  // Software trigger: groups per second at most (0 = as fast as every camera delivers).
  double trigger_rate_hz = 0.0;
  // Software trigger: how long to wait for a camera's frame of a group before moving on
  // (the group is then incomplete). Generous: a loaded 2-core machine stalls for 100s of ms.
  int64_t group_timeout_ms = 2000;
  // Free run: give up if a camera delivers nothing for this long.
  int64_t stall_timeout_ms = 5000;
  // Ring slots per camera; 0 = enough for ring_seconds at the expected frame rate, at least 16.
  int ring_slots = 0;
  double ring_seconds = 0.5;
  // Upper bound of one camera's ring memory; ring_slots is reduced to fit (at least 4 slots).
  size_t ring_max_bytes = size_t(512) << 20;
  // How frames are stored: the raw container (fast: large aligned O_DIRECT writes straight from
  // the ring) or a TIFF per frame (the interchange form; `capture export` converts later).
  FrameStorage storage = FrameStorage::kRawContainer;
  // Write buffers with a bad status flagged kFrameIncomplete (true) or skip them (false);
  // either way they are counted.
  bool write_incomplete = true;
  // index.csv timestamp: "host" (CLOCK_REALTIME at buffer completion: comparable across
  // cameras without PTP) or "device" (the camera's clock).
  std::string timestamp_source = "host";
  // recording.yaml frame_rate_hz when the cameras do not report one (software trigger).
  double nominal_frame_rate_hz = 0.0;
  // Live stats: called from Run()'s thread every stats_interval_s (and once at the end).
  std::function<void(const struct RecorderStats&)> on_stats;
  double stats_interval_s = 1.0;
  // Empty if valid, else e.g. "RecorderOptions::frames = 0, expected >= 1".
  std::string Check() const;
};

struct CameraRecordStats {
  std::string name;
  std::string id;
  int64_t frames_received = 0;    // buffers popped from the backend
  int64_t frames_written = 0;     // frames in index.csv (including flagged incomplete ones)
  int64_t frames_incomplete = 0;  // buffers with a bad status (written flagged or skipped)
  int64_t incomplete_skipped = 0; // of those, not written (wrong size / write_incomplete off)
  int64_t dropped = 0;            // frames lost before reaching the ring (id gaps)
  int64_t ring_overflows = 0;     // frames lost because the ring was full (also in `dropped`)
  int64_t duplicates = 0;         // repeated / stale / invalid frame ids, not written
  int64_t trigger_timeouts = 0;   // software trigger: groups this camera did not deliver in time
  int64_t first_group = 0;        // frame group of the camera's first frame (> 0: it started late)
  int64_t before_start = 0;       // frames from before group 0 (another camera started later), not written
  int64_t regroups = 0;           // free run: moves to other groups (a stall's shift, a drift)
  int64_t unmatched = 0;          // free run: frames whose group already had this camera's frame
  int64_t off_schedule = 0;       // free run: frames written flagged kFrameOffSchedule
  uint64_t first_frame_id = 0;    // device frame ids of the first and last placed frame
  uint64_t last_frame_id = 0;
  int ring_capacity = 0;
  int ring_fill = 0;              // slots holding frames not yet written
  int ring_high_water = 0;
  double fps = 0.0;               // frames written per second over the last stats interval
  double mb_per_s = 0.0;          // pixel MB (1e6 bytes) written per second, same interval
  int64_t bytes_written = 0;
  StreamCounters stream;          // the backend's counters (final values at the end)
  std::string error;              // first error of this camera's threads
};

struct RecorderStats {
  std::vector<CameraRecordStats> cameras;
  double elapsed_s = 0.0;
  int64_t groups_triggered = 0;
  bool finished = false;
  std::string error;  // first error of any thread; empty on success
  // One status line: "cam0 25.0 fps 6.6 MB/s ring 1/64 drops 0 | cam1 ...".
  std::string StatusLine() const;
};

class Recorder {
 public:
  // Borrows the cameras (configured, not started) for the recorder's lifetime; `settings` are
  // what each camera's Configure returned (sizes, pixel formats). Throws std::invalid_argument if
  // options or the camera list are invalid, std::runtime_error for unsupported pixel formats.
  Recorder(std::vector<Camera*> cameras, std::vector<CameraSettings> settings,
           RecorderOptions options);
  ~Recorder();
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  // Creates the recording, starts the cameras, records, stops them. Blocks until every camera
  // has recorded options.frames frame indices (or given up), RequestStop(), or an error.
  // Throws only for errors before any thread starts (e.g. the folder already holds a recording);
  // later errors are in the returned stats' `error`.
  RecorderStats Run();
  // Thread-safe, e.g. from a signal-watching thread: finish the frames in the rings and return.
  void RequestStop() { stop_requested_ = true; }

 private:
  struct CameraState;
  void GrabLoop(CameraState& cam);
  void WriteLoop(CameraState& cam);
  void TriggerLoop();
  // A frame popped but not yet placed.
  struct HeldFrame {
    int64_t index = 0;  // the tracker's, relative to the camera's first frame
    uint64_t frame_id = 0, host_ns = 0, device_ns = 0;
    int64_t dropped_before = 0;
    bool bad = false, size_ok = false;
    bool regrouped = false;     // the first frame after a move to later groups (no drop)
    bool off_schedule = false;  // FrameGrouper: its time does not confirm its group
    int64_t offset = 0;         // its group is index + offset
    int buffer = -1;            // its pixels in the camera's held_data while held
  };
  // Frames a joining camera is matched on, and frames that must agree before a camera's
  // schedule shifts (FrameGrouperOptions::confirm_frames).
  static constexpr int kAlignFrames = 5;
  bool MatchByTime() const;
  // The offset (group - index) of a camera's first frame when groups are not matched by time
  // (one camera, software trigger, or no frame rate known).
  int64_t GroupOffsetCandidate(int64_t index) const;
  void SetGroupOffset(CameraState& cam, int64_t offset, int64_t first_group);
  // Places a frame in the ring (or counts why not); true when the camera has its last group.
  // `lock` holds cam.mutex on entry and exit.
  bool PlaceFrame(CameraState& cam, std::unique_lock<std::mutex>& lock, const HeldFrame& h,
                  const uint8_t* data);
  // Holds a frame (copies its pixels) / places the oldest held one.
  void HoldFrame(CameraState& cam, HeldFrame h, const uint8_t* data);
  bool PlaceOldestHeld(CameraState& cam, std::unique_lock<std::mutex>& lock);
  // Places the oldest held frames as the FrameGrouper decided them (same order); true when
  // the camera has its last group.
  bool PlaceDecided(CameraState& cam, std::unique_lock<std::mutex>& lock,
                    const std::vector<GroupDecision>& decisions, int64_t regroups);
  RecorderStats Snapshot(double interval_s);
  void SetError(CameraState* cam, const std::string& message);
  // The steps of Run. The group rate (Hz) the options and the first camera give, 0 if none.
  double GroupRate() const;
  // Sets the group period, the grouper, the frame limit and the start time; what
  // recording.yaml will say.
  RecordingInfo PlanRecording();
  // Preallocates a camera's ring (and the buffers of frames held for matching). Needs writer_:
  // with the raw container the writer fixes the slot size.
  void AllocateRing(CameraState& cam);
  // Starts every camera; if one fails, stops those started and rethrows.
  void StartCameras();
  // Waits until every camera is done, ending the recording at duration_s and reporting stats.
  void Supervise();
  void EndAtDuration();

  std::vector<std::unique_ptr<CameraState>> cams_;
  RecorderOptions options_;
  std::unique_ptr<class RecordingWriter> writer_;
  std::atomic<bool> stop_requested_{false};
  std::atomic<bool> abort_{false};  // an error: stop everything
  std::atomic<int64_t> groups_triggered_{0};
  std::atomic<int64_t> group_firing_{0};  // software trigger: the group being fired
  // Groups to record: options_.frames, lowered when duration_s is reached.
  std::atomic<int64_t> frames_limit_{0};
  std::atomic<bool> duration_reached_{false};
  // Free run / hardware: the frame period and the grouping of frames by time (its calls
  // under group_mutex_; lock order: a camera's mutex is never held while taking it).
  double group_period_ns_ = 0.0;
  std::mutex group_mutex_;
  std::unique_ptr<FrameGrouper> grouper_;
  std::mutex error_mutex_;  // guards first_error_
  std::string first_error_;
  // Signalled when a camera places a frame (the trigger thread waits for its group).
  std::mutex progress_mutex_;
  std::condition_variable progress_;
  int64_t start_ns_ = 0;
};

}  // namespace tomofluid::capture
