// FrameGrouper on scripted timestamp streams: cameras on known schedules (the truth), host
// timestamps = truth + a delivery delay, with planted stalls that resume on a shifted schedule,
// bursts of late frames, drops, late joins and drift. No processes, no clocks: deterministic.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <random>
#include <stdexcept>
#include <vector>

#include "tomofluid/capture/frame_grouper.hpp"

namespace tomofluid::capture {
namespace {

constexpr double kPeriodNs = 10e6;  // 100 Hz
constexpr int64_t kT0 = int64_t(1'800'000'000) * 1'000'000'000;  // a CLOCK_REALTIME-sized epoch
// Host delivery jitter on a loaded machine, as a fraction of the period: always late, up to 2 ms
// at 100 Hz (the median spread of host timestamps measured in BENCHMARKS.md's grouping rows).
constexpr double kJitterPeriods = 0.2;

struct ScriptFrame {
  int64_t index = 0;    // the camera's frame index (FrameIdTracker's)
  double true_ns = 0;   // when the camera took it
  int64_t host_ns = 0;  // when the host saw it
};

// A camera whose frame i is taken at kT0 + (first_slot + i * scale + phase) periods.
std::vector<ScriptFrame> Schedule(int64_t first_slot, int n, double phase = 0.0,
                                  double scale = 1.0) {
  std::vector<ScriptFrame> out;
  for (int i = 0; i < n; ++i) {
    ScriptFrame f;
    f.index = i;
    f.true_ns = double(kT0) + (double(first_slot) + double(i) * scale + phase) * kPeriodNs;
    out.push_back(f);
  }
  return out;
}

// The camera stalls before frame `from` and goes on `slots` periods later, ids unbroken.
void Stall(std::vector<ScriptFrame>* cam, int64_t from, double slots) {
  for (ScriptFrame& f : *cam)
    if (f.index >= from) f.true_ns += slots * kPeriodNs;
}

// Host timestamps: truth + a deterministic delay in [0, kJitterPeriods) periods.
void Deliver(std::vector<ScriptFrame>* cam, uint64_t seed) {
  std::mt19937_64 rng(seed);
  for (ScriptFrame& f : *cam)
    f.host_ns = int64_t(std::llround(f.true_ns + double(rng() >> 11) * 0x1p-53 *
                                                     kJitterPeriods * kPeriodNs));
}

// Frames [from, to) wait in a socket and arrive together with frame `to`.
void Burst(std::vector<ScriptFrame>* cam, int64_t from, int64_t to) {
  int64_t arrival = 0;
  for (const ScriptFrame& f : *cam)
    if (f.index == to) arrival = f.host_ns;
  for (ScriptFrame& f : *cam)
    if (f.index >= from && f.index < to) f.host_ns = arrival - (to - f.index);  // in id order
}

void Drop(std::vector<ScriptFrame>* cam, std::vector<int64_t> indices) {
  cam->erase(std::remove_if(cam->begin(), cam->end(),
                            [&](const ScriptFrame& f) {
                              return std::find(indices.begin(), indices.end(), f.index) !=
                                     indices.end();
                            }),
             cam->end());
}

struct Result {
  std::vector<std::vector<GroupDecision>> decisions;  // per camera, in decision order
  std::vector<std::map<int64_t, const ScriptFrame*>> truth;  // per camera: index -> frame
};

// Feeds every camera's frames in host-time order (as grab threads would), then flushes.
Result Feed(FrameGrouper* grouper, const std::vector<std::vector<ScriptFrame>>& cams) {
  struct Event {
    int64_t host_ns;
    int cam;
    const ScriptFrame* f;
  };
  std::vector<Event> events;
  Result r;
  r.decisions.resize(cams.size());
  r.truth.resize(cams.size());
  for (size_t c = 0; c < cams.size(); ++c)
    for (const ScriptFrame& f : cams[c]) {
      events.push_back({f.host_ns, int(c), &f});
      r.truth[c][f.index] = &f;
    }
  std::stable_sort(events.begin(), events.end(),
                   [](const Event& a, const Event& b) { return a.host_ns < b.host_ns; });
  for (const Event& e : events)
    for (const GroupDecision& d : grouper->Add(e.cam, e.f->index, e.f->host_ns))
      r.decisions[size_t(e.cam)].push_back(d);
  for (size_t c = 0; c < cams.size(); ++c)
    for (const GroupDecision& d : grouper->Flush(int(c))) r.decisions[c].push_back(d);
  return r;
}

FrameGrouperOptions Options() {
  FrameGrouperOptions o;
  o.period_ns = kPeriodNs;
  return o;
}

// How far (in periods) a frame's true time is from the time of the group it was put in, the
// reference camera being at phase 0 on slot 0 = group 0.
double GroupError(const ScriptFrame& f, int64_t group) {
  return std::abs((f.true_ns - double(kT0)) / kPeriodNs - double(group));
}

// Every frame decided once, in order; every frame not flagged off schedule is in the group
// nearest its true time (within `max_error` periods); no group holds two frames of a camera.
// Returns the number of frames flagged off schedule.
int64_t CheckGrouping(const Result& r, const std::vector<std::vector<ScriptFrame>>& cams,
                      double max_error = 0.25) {
  int64_t flagged = 0;
  for (size_t c = 0; c < cams.size(); ++c) {
    const std::vector<GroupDecision>& d = r.decisions[c];
    EXPECT_EQ(d.size(), cams[c].size()) << "camera " << c;
    for (size_t i = 0; i < std::min(d.size(), cams[c].size()); ++i) {
      EXPECT_EQ(d[i].index, cams[c][i].index) << "camera " << c << " decision " << i;
      if (i > 0) {
        EXPECT_GT(d[i].group, d[i - 1].group) << "camera " << c << " frame " << i;
      }
      if (d[i].off_schedule) {
        ++flagged;
        continue;
      }
      EXPECT_LE(GroupError(*r.truth[c].at(d[i].index), d[i].group), max_error)
          << "camera " << c << " frame " << d[i].index << " put in group " << d[i].group;
    }
  }
  return flagged;
}

TEST(FrameGrouper, JitterAndDropsGroupEveryFrameInItsSlot) {
  std::vector<std::vector<ScriptFrame>> cams = {Schedule(0, 500), Schedule(0, 500, 0.02)};
  Drop(&cams[0], {17, 18, 250});
  Drop(&cams[1], {3, 400, 401, 402});
  Deliver(&cams[0], 1);
  Deliver(&cams[1], 2);
  FrameGrouper g(2, Options());
  const Result r = Feed(&g, cams);
  EXPECT_EQ(CheckGrouping(r, cams), 0);
  EXPECT_EQ(g.regroups(0), 0);
  EXPECT_EQ(g.regroups(1), 0);
}

// The failure BENCHMARKS.md measured: the camera that defines the groups stalls and goes on 100
// ms later without a gap in its ids. Its later frames go to the groups of their time (the
// groups of the stall stay incomplete) and the other camera's frames stay where they were.
TEST(FrameGrouper, TheReferenceStallingOnAShiftedScheduleDragsNoOtherCamera) {
  std::vector<std::vector<ScriptFrame>> cams = {Schedule(0, 600), Schedule(0, 610, 0.1)};
  Stall(&cams[0], 200, 10);  // 100 ms
  Stall(&cams[0], 400, 20);  // and again, 200 ms
  Deliver(&cams[0], 3);
  Deliver(&cams[1], 4);
  FrameGrouper g(2, Options());
  const Result r = Feed(&g, cams);
  EXPECT_EQ(g.reference(), 0);
  EXPECT_EQ(CheckGrouping(r, cams), 0);
  EXPECT_EQ(g.regroups(0), 2);
  EXPECT_EQ(g.regroups(1), 0);
  // The first frame after each stall is where the groups jump (no frame was lost).
  int moved = 0;
  for (const GroupDecision& d : r.decisions[0]) moved += d.moved_later;
  EXPECT_EQ(moved, 2);
  EXPECT_TRUE(r.decisions[0][200].moved_later);
  EXPECT_EQ(r.decisions[0][200].group, 210);
  EXPECT_EQ(r.decisions[0][400].group, 430);
}

TEST(FrameGrouper, AFollowerStallingMovesOnlyItself) {
  std::vector<std::vector<ScriptFrame>> cams = {Schedule(0, 600), Schedule(0, 580, -0.15)};
  Stall(&cams[1], 150, 7);
  Stall(&cams[1], 300, 3.4);  // a schedule that is not the grid's: nearest group, phase 0.25
  Deliver(&cams[0], 5);
  Deliver(&cams[1], 6);
  FrameGrouper g(2, Options());
  const Result r = Feed(&g, cams);
  EXPECT_EQ(CheckGrouping(r, cams, 0.3), 0);
  EXPECT_EQ(g.regroups(0), 0);
  EXPECT_EQ(g.regroups(1), 2);
  EXPECT_EQ(r.decisions[1][300].group, 300 + 10);  // 7 + 3.4 periods - 0.15 -> 10
}

// A host stall: frames wait and arrive at once. Their ids place them and the schedule does not
// move; those decided while every frame behind them (confirm_frames - 1 of them) is late too are
// flagged, the last ones of a burst are confirmed by the on-schedule frame after them.
TEST(FrameGrouper, ABurstOfLateFramesIsPlacedByIdAndFlaggedNeverShifted) {
  std::vector<std::vector<ScriptFrame>> cams = {Schedule(0, 400), Schedule(0, 400, 0.05)};
  Deliver(&cams[0], 7);
  Deliver(&cams[1], 8);
  Burst(&cams[1], 100, 112);  // 120 ms late at the worst
  Burst(&cams[0], 250, 256);
  FrameGrouper g(2, Options());
  const Result r = Feed(&g, cams);
  // Every frame in its slot, including the flagged ones (placed by id).
  for (size_t c = 0; c < 2; ++c)
    for (const GroupDecision& d : r.decisions[c])
      EXPECT_LE(GroupError(*r.truth[c].at(d.index), d.group), 0.25) << c << " " << d.index;
  // Flagged: burst frames with only late frames behind them: 100..107 of camera 1 (frames
  // 108..111 see frame 112 on schedule), 250..251 of camera 0 (252 sees 256).
  EXPECT_EQ(CheckGrouping(r, cams), 8 + 2);
  for (const GroupDecision& d : r.decisions[1])
    if (d.off_schedule) {
      EXPECT_TRUE(d.index >= 100 && d.index < 108) << d.index;
    }
  EXPECT_EQ(g.regroups(0), 0);
  EXPECT_EQ(g.regroups(1), 0);
}

TEST(FrameGrouper, ALateCameraJoinsAtTheGroupNearestInTime) {
  // Camera 1 starts 0.8 s later, 0.3 periods after the reference's ticks; its first frame is
  // off its schedule (Aravis's fake sends one at once, then the next on its grid, less than a
  // period later).
  std::vector<std::vector<ScriptFrame>> cams = {Schedule(0, 300), Schedule(80, 200, 0.3)};
  cams[1][0].true_ns += 0.7 * kPeriodNs;
  Deliver(&cams[0], 9);
  Deliver(&cams[1], 10);
  FrameGrouper g(2, Options());
  const Result r = Feed(&g, cams);
  EXPECT_EQ(g.reference(), 0);
  EXPECT_EQ(g.first_group(0), 0);
  EXPECT_EQ(g.first_group(1), 80);
  EXPECT_EQ(r.decisions[1][1].group, 81);
  // The first frame is not on the schedule: flagged (it is 0.7 periods off).
  EXPECT_TRUE(r.decisions[1][0].off_schedule);
  EXPECT_EQ(CheckGrouping(r, cams, 0.35), 1);
}

// Two free-running cameras whose clocks differ by 0.1 %: over 1500 frames one slips 1.5
// periods. Its frames move to the neighbouring group as it passes half a period (a group
// skipped, none doubled); every frame stays within half a period of its group's time, plus the
// hysteresis and what the schedule lags behind the drift between envelope moves (64 frames x
// 0.1 % of a period).
TEST(FrameGrouper, DriftMovesTheSlowerCameraToTheNeighbouringGroup) {
  std::vector<std::vector<ScriptFrame>> cams = {Schedule(0, 1500), Schedule(0, 1500, 0.0, 1.001)};
  Deliver(&cams[0], 11);
  Deliver(&cams[1], 12);
  FrameGrouper g(2, Options());
  const Result r = Feed(&g, cams);
  EXPECT_EQ(CheckGrouping(r, cams, 0.5 + FrameGrouper::kWrapHysteresis + 0.1), 0);
  EXPECT_EQ(g.regroups(0), 0);
  EXPECT_EQ(g.regroups(1), 1);  // 1.5 periods of drift: one move, at about half a period
  EXPECT_EQ(r.decisions[1].back().group, 1499 + 1);
}

// Both cameras 2 % slower than their nominal rate (what the grouper is told): the schedules
// follow, nothing moves and every frame stays in its slot. (With the envelope moved up every 64
// frames instead of 8, 37 regroups each and 67 of 1000 groups paired frames more than half a
// period apart.)
TEST(FrameGrouper, CamerasSlowerThanTheirNominalRateStayInTheirSlots) {
  std::vector<std::vector<ScriptFrame>> cams = {Schedule(0, 1000, 0.0, 1.02),
                                                Schedule(0, 1000, 0.1, 1.02)};
  Deliver(&cams[0], 13);
  Deliver(&cams[1], 14);
  FrameGrouper g(2, Options());
  const Result r = Feed(&g, cams);
  EXPECT_EQ(g.regroups(0), 0);
  EXPECT_EQ(g.regroups(1), 0);
  // Both cameras' frame i is in group i; frame i was taken at slot 1.02 i (+ 0.1), so compare
  // with the reference's frame of the same group, not with the nominal grid.
  for (size_t c = 0; c < 2; ++c)
    for (const GroupDecision& d : r.decisions[c]) {
      EXPECT_EQ(d.group, d.index) << c;
      EXPECT_FALSE(d.off_schedule) << c << " " << d.index;
    }
}

TEST(FrameGrouper, OptionsCheckNamesTheField) {
  FrameGrouperOptions o;
  EXPECT_NE(o.Check().find("period_ns"), std::string::npos);
  o.period_ns = kPeriodNs;
  EXPECT_EQ(o.Check(), "");
  o.tolerance = 0.7;
  EXPECT_NE(o.Check().find("tolerance"), std::string::npos);
  EXPECT_THROW(FrameGrouper(2, o), std::invalid_argument);
  EXPECT_THROW(FrameGrouper(0, Options()), std::invalid_argument);
}

}  // namespace
}  // namespace tomofluid::capture
