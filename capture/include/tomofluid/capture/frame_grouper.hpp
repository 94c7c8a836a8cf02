// Grouping free-running (or hardware-triggered) cameras' frames by time. Pure logic, no
// threads, no I/O: unit-tested on scripted timestamp streams (tests/capture/
// test_frame_grouper.cpp); the recorder calls it under one mutex from its grab threads.
//
// The model. Each camera runs on a schedule: frame n (its FrameIdTracker index, so dropped
// frames keep their place) is due at anchor_t + (n - anchor_n) * period. Host timestamps are
// that instant plus a delivery delay that is never negative (a loaded host, a stalled stream
// thread, a burst of frames that waited in a socket), so the schedule follows the lower
// envelope of a camera's timestamps: a frame earlier than the schedule moves it down at once,
// and every `envelope_frames` frames it moves up by the smallest lateness seen (clock drift).
// A frame is never placed by its own timestamp, only by its camera's schedule, so a burst of
// late frames stays in the groups their ids say.
//
// A schedule shift: a camera that stalls and then goes on on another schedule without a gap in
// its frame ids (Aravis's fake under load: 100-200 ms later, a whole number of periods, since it
// draws on a grid of CLOCK_REALTIME). When `confirm_frames` consecutive frames are off the
// schedule by the same amount (within the tolerance), the schedule moves there and the camera's
// group offset moves with it; those frames wait undecided, so they move too. Frames off the
// schedule that do not agree (a burst of late frames) leave the schedule alone.
//
// Groups. The first camera to be matched (confirm_frames frames) is the reference: its frame n
// is group n + offset (offset 0 until it shifts), and the group grid (the time of group g) is
// its schedule. Its small schedule moves (drift, lower envelope) move the grid with it; its
// shifts do not (its offset changes instead), so a reference that stalls and resumes
// elsewhere leaves groups incomplete and never drags the other cameras. Every other camera
// joins at the group nearest in time to its schedule and keeps its offset while its schedule
// stays within (0.5 + kWrapHysteresis) periods of the grid; beyond that (free-running cameras
// drift apart) it moves to the neighbouring group. A camera matches only the grid, never
// another camera's latest frame, so no camera's shift moves another camera's frames.
//
// Tolerance. A frame whose timestamp lies more than `tolerance` periods from its camera's
// schedule is decided with `off_schedule` set: its group is where its id puts it, but its time
// does not confirm it. The recorder writes it flagged kFrameOffSchedule; readers count its group
// as incomplete (never as a good group with a mis-grouped frame). A late frame between two
// frames on the same schedule (one decided before it, one among the frames waiting behind it)
// is confirmed by its id: a camera makes at most one frame a period, so it was in its slot.
//
// Not thread-safe: one instance shared by the cameras of a recording, behind one mutex.
#pragma once

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

namespace tomofluid::capture {

struct FrameGrouperOptions {
  // The cameras' frame period in ns (1 / frame rate); every camera runs at this rate.
  double period_ns = 0.0;
  // Allowed distance of a frame's timestamp from its camera's schedule, in periods. Half a
  // period: a frame nearer its own slot than a neighbour's is in tolerance.
  double tolerance = 0.5;
  // Frames a camera is matched on before it joins, and consecutive frames that must agree
  // before its schedule shifts. Each camera's frames wait this many frames undecided.
  int confirm_frames = 5;
  // Frames after which the schedule moves up to the lowest lateness seen: how fast it follows
  // a camera slower than the nominal rate. Short, so that a camera 2 % slow (an exposure longer
  // than the period, a host clock against the camera's) slips at most 8 x 2 % = 0.16 periods
  // between moves, well inside the tolerance; a burst of late frames that moves it up is undone
  // by the next frame on time (the envelope goes down at once).
  int envelope_frames = 8;
  // Empty if valid, else e.g. "FrameGrouperOptions::period_ns = 0, expected > 0".
  std::string Check() const;
};

// How one frame was grouped.
struct GroupDecision {
  int64_t index = 0;         // the camera's frame index (as passed to Add)
  int64_t timestamp_ns = 0;  // as passed to Add
  int64_t group = 0;         // its frame group; negative: before group 0 (not recorded)
  // Its timestamp is more than `tolerance` periods from its camera's schedule.
  bool off_schedule = false;
  // The first frame decided after its camera moved to later groups (a shift or a drift): the
  // groups skipped are incomplete, no frame was lost.
  bool moved_later = false;
};

class FrameGrouper {
 public:
  // Throws std::invalid_argument if options are invalid or num_cameras < 1.
  FrameGrouper(int num_cameras, FrameGrouperOptions options);

  // Camera `camera`'s next frame: `index` increasing (gaps are dropped frames), its timestamp
  // in ns. Returns that camera's frames whose group is now decided, oldest first (each frame
  // exactly once, in the order added).
  std::vector<GroupDecision> Add(int camera, int64_t index, int64_t timestamp_ns);
  // The end of a camera's stream: decides its frames still waiting, oldest first.
  std::vector<GroupDecision> Flush(int camera);

  // Whether the camera has joined (its offset is decided); the reference camera (-1: none yet).
  bool joined(int camera) const { return cams_.at(size_t(camera)).joined; }
  int reference() const { return reference_; }
  // Group of the camera's first decided frame that was in group 0 or later (its join).
  int64_t first_group(int camera) const { return cams_.at(size_t(camera)).first_group; }
  // Times the camera's group offset changed after it joined: schedule shifts and drift moves.
  int64_t regroups(int camera) const { return cams_.at(size_t(camera)).regroups; }

  // Drift moves happen only beyond half a period plus this much (no flicker at the boundary).
  static constexpr double kWrapHysteresis = 0.05;

 private:
  struct Pending {
    int64_t index;
    int64_t t;
  };
  struct Cam {
    bool joined = false;
    std::deque<Pending> pending;  // frames added but not decided, oldest first
    int64_t anchor_n = 0;         // the schedule: frame anchor_n due at anchor_t
    int64_t anchor_t = 0;
    int64_t offset = 0;           // group = index + offset
    double envelope_min = 0.0;    // lowest lateness (ns) since the last envelope move
    int envelope_count = 0;
    bool moved_later = false;     // mark the next decided frame
    bool on_schedule_seen = false;  // a frame decided on the current schedule
    int64_t first_group = 0;
    int64_t regroups = 0;
  };
  // Schedule time of frame n and a timestamp's lateness against it, ns.
  double Residual(const Cam& c, int64_t index, int64_t t) const;
  void Join(int camera);
  void MoveSchedule(int camera, int64_t anchor_n, int64_t anchor_t, bool shift);
  GroupDecision Decide(int camera, const Pending& p);

  FrameGrouperOptions options_;
  std::vector<Cam> cams_;
  int reference_ = -1;
  int64_t grid_t0_ = 0;  // time of group 0 (group g at grid_t0_ + g * period)
};

}  // namespace tomofluid::capture
