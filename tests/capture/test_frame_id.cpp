// Frame-id tracking on synthetic id sequences: GigE Vision 1.x ids wrap 65535 -> 1 and 0 is
// invalid; drops must be counted across the wrap, duplicates and stale ids never placed.
#include "tomofluid/capture/frame_id.hpp"

#include <vector>

#include <gtest/gtest.h>

namespace tomofluid::capture {
namespace {

using Kind = FrameIdTracker::Result::Kind;

struct Step {
  uint64_t id;
  Kind kind;
  int64_t index;
  int64_t dropped_before;
};

void Expect(FrameIdTracker& t, const std::vector<Step>& steps) {
  for (size_t i = 0; i < steps.size(); ++i) {
    const FrameIdTracker::Result r = t.Next(steps[i].id);
    EXPECT_EQ(r.kind, steps[i].kind) << "step " << i << " id " << steps[i].id;
    if (steps[i].kind == FrameIdTracker::Result::kNext) {
      EXPECT_EQ(r.index, steps[i].index) << "step " << i << " id " << steps[i].id;
      EXPECT_EQ(r.dropped_before, steps[i].dropped_before) << "step " << i << " id " << steps[i].id;
    }
  }
}

TEST(CaptureFrameId, ConsecutiveIdsFromAnyStartHaveNoDrops) {
  FrameIdTracker t(65535);
  // The first id is arbitrary (drivers need not reset it at stream start): index 0.
  Expect(t, {{500, Kind::kNext, 0, 0}, {501, Kind::kNext, 1, 0}, {502, Kind::kNext, 2, 0}});
  EXPECT_EQ(t.total_dropped(), 0);
  EXPECT_EQ(t.last_index(), 2);
}

TEST(CaptureFrameId, WrapFrom65535ToOneIsNotADrop) {
  FrameIdTracker t(65535);
  Expect(t, {{65534, Kind::kNext, 0, 0},
             {65535, Kind::kNext, 1, 0},
             {1, Kind::kNext, 2, 0},
             {2, Kind::kNext, 3, 0}});
  EXPECT_EQ(t.total_dropped(), 0);
}

TEST(CaptureFrameId, GapsAcrossTheWrapCountTheLostIds) {
  FrameIdTracker t(65535);
  // 65535 and 1 lost: 0 is not an id, so 65534 -> 2 skips exactly two frames.
  Expect(t, {{65534, Kind::kNext, 0, 0}, {2, Kind::kNext, 3, 2}, {3, Kind::kNext, 4, 0}});
  EXPECT_EQ(t.total_dropped(), 2);
  FrameIdTracker u(65535);
  Expect(u, {{65530, Kind::kNext, 0, 0}, {65535, Kind::kNext, 5, 4}, {5, Kind::kNext, 10, 4}});
  EXPECT_EQ(u.total_dropped(), 8);
}

TEST(CaptureFrameId, ZeroAndOutOfRangeIdsAreInvalidOnAWrappingStream) {
  FrameIdTracker t(65535);
  Expect(t, {{0, Kind::kInvalid, -1, 0},
             {10, Kind::kNext, 0, 0},
             {0, Kind::kInvalid, -1, 0},
             {70000, Kind::kInvalid, -1, 0},
             {11, Kind::kNext, 1, 0}});
}

TEST(CaptureFrameId, DuplicatesAndStaleIdsAreNotPlaced) {
  FrameIdTracker t(65535);
  Expect(t, {{100, Kind::kNext, 0, 0},
             {100, Kind::kDuplicate, -1, 0},
             {101, Kind::kNext, 1, 0},
             {99, Kind::kStale, -1, 0},  // behind: a late or replayed frame
             {102, Kind::kNext, 2, 0}});
  // Just after a wrap, an id from just before it is stale, not a jump of ~65533.
  FrameIdTracker u(65535);
  Expect(u, {{65535, Kind::kNext, 0, 0}, {1, Kind::kNext, 1, 0}, {65535, Kind::kStale, -1, 0}});
  EXPECT_EQ(u.total_dropped(), 0);
}

TEST(CaptureFrameId, LongSequenceWithPlantedDropsThroughSeveralWraps) {
  FrameIdTracker t(65535);
  uint64_t id = 65000;  // where Aravis's fake camera starts, to hit the wrap early
  int64_t expected_index = 0, expected_drops = 0;
  for (int i = 0; i < 200000; ++i) {
    const bool drop = i % 997 == 5;
    const int skip = drop ? 1 + i % 3 : 0;
    for (int k = 0; k < skip; ++k) id = id == 65535 ? 1 : id + 1;
    if (i > 0) expected_index += 1 + skip;
    if (i > 0) expected_drops += skip;
    const FrameIdTracker::Result r = t.Next(id);
    ASSERT_EQ(r.kind, Kind::kNext) << i;
    ASSERT_EQ(r.index, expected_index) << i;
    id = id == 65535 ? 1 : id + 1;
  }
  EXPECT_EQ(t.total_dropped(), expected_drops);
}

TEST(CaptureFrameId, SixtyFourBitIdsDoNotWrap) {
  FrameIdTracker t(0);
  Expect(t, {{0, Kind::kNext, 0, 0},  // USB3 Vision and the in-process fake may start at 0
             {1, Kind::kNext, 1, 0},
             {65535, Kind::kNext, 65535, 65533},
             {65536, Kind::kNext, 65536, 0},
             {65536, Kind::kDuplicate, -1, 0},
             {3, Kind::kStale, -1, 0}});
}

}  // namespace
}  // namespace tomofluid::capture
