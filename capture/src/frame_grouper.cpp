#include "tomofluid/capture/frame_grouper.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

namespace tomofluid::capture {

std::string FrameGrouperOptions::Check() const {
  if (!(period_ns > 0.0) || !std::isfinite(period_ns))
    return fmt::format("FrameGrouperOptions::period_ns = {}, expected > 0", period_ns);
  if (!(tolerance > 0.0 && tolerance <= 0.5))
    return fmt::format("FrameGrouperOptions::tolerance = {}, expected in (0, 0.5] periods",
                       tolerance);
  if (confirm_frames < 1)
    return fmt::format("FrameGrouperOptions::confirm_frames = {}, expected >= 1",
                       confirm_frames);
  if (envelope_frames < 1)
    return fmt::format("FrameGrouperOptions::envelope_frames = {}, expected >= 1",
                       envelope_frames);
  return {};
}

FrameGrouper::FrameGrouper(int num_cameras, FrameGrouperOptions options)
    : options_(options) {
  const std::string problem = options_.Check();
  if (!problem.empty()) throw std::invalid_argument(problem);
  if (num_cameras < 1)
    throw std::invalid_argument(fmt::format("FrameGrouper: {} cameras, expected >= 1",
                                            num_cameras));
  cams_.resize(size_t(num_cameras));
}

double FrameGrouper::Residual(const Cam& c, int64_t index, int64_t t) const {
  return double(t - c.anchor_t) - double(index - c.anchor_n) * options_.period_ns;
}

std::vector<GroupDecision> FrameGrouper::Add(int camera, int64_t index, int64_t timestamp_ns) {
  Cam& c = cams_.at(size_t(camera));
  c.pending.push_back({index, timestamp_ns});
  std::vector<GroupDecision> out;
  const size_t confirm = size_t(options_.confirm_frames);
  if (!c.joined) {
    if (c.pending.size() < confirm) return out;
    return Flush(camera);
  }
  const double tolerance_ns = options_.tolerance * options_.period_ns;
  const double r = Residual(c, index, timestamp_ns);
  if (std::abs(r) <= tolerance_ns) {
    if (r < 0) {
      MoveSchedule(camera, index, timestamp_ns, false);  // the lower envelope goes down
    } else {
      c.envelope_min = c.envelope_count == 0 ? r : std::min(c.envelope_min, r);
      if (++c.envelope_count >= options_.envelope_frames) {
        // Every frame of the window was late: the schedule itself moved up (drift).
        const int64_t up = std::llround(c.envelope_min);
        if (up > 0) MoveSchedule(camera, c.anchor_n, c.anchor_t + up, false);
        c.envelope_count = 0;
      }
    }
  } else if (c.pending.size() >= confirm) {
    // A shift when the newest `confirm` frames are all off the schedule by the same amount; a
    // burst of late frames is off by less and less and moves nothing.
    double lo = std::numeric_limits<double>::infinity();
    double hi = -lo;
    const Pending* earliest = nullptr;
    bool all_off = true;
    for (size_t i = c.pending.size() - confirm; i < c.pending.size(); ++i) {
      const double ri = Residual(c, c.pending[i].index, c.pending[i].t);
      all_off = all_off && std::abs(ri) > tolerance_ns;
      if (ri < lo) earliest = &c.pending[i];
      lo = std::min(lo, ri);
      hi = std::max(hi, ri);
    }
    if (all_off && hi - lo <= tolerance_ns) {
      const Pending p = *earliest;
      MoveSchedule(camera, p.index, p.t, true);
    }
  }
  while (c.pending.size() >= confirm) {
    out.push_back(Decide(camera, c.pending.front()));
    c.pending.pop_front();
  }
  return out;
}

std::vector<GroupDecision> FrameGrouper::Flush(int camera) {
  Cam& c = cams_.at(size_t(camera));
  std::vector<GroupDecision> out;
  if (c.pending.empty()) return out;
  if (!c.joined) Join(camera);
  while (!c.pending.empty()) {
    out.push_back(Decide(camera, c.pending.front()));
    c.pending.pop_front();
  }
  return out;
}

void FrameGrouper::Join(int camera) {
  Cam& c = cams_[size_t(camera)];
  const double period = options_.period_ns;
  // The schedule through the least delayed of the frames seen (the lower envelope): the first
  // frames' times scatter (Aravis's fake sends its first frame at once, then settles on its
  // grid; a loaded host delays some).
  const Pending* best = &c.pending.front();
  for (const Pending& p : c.pending)
    if (double(p.t - best->t) - double(p.index - best->index) * period < 0) best = &p;
  c.anchor_n = best->index;
  c.anchor_t = best->t;
  if (reference_ < 0) {
    reference_ = camera;  // its frame n is group n: the first camera to join defines group 0
    c.offset = 0;
    grid_t0_ = c.anchor_t - std::llround(double(c.anchor_n) * period);
  } else {
    c.offset = std::llround(double(c.anchor_t - grid_t0_) / period) - c.anchor_n;
  }
  c.first_group = std::max<int64_t>(0, c.pending.front().index + c.offset);
  c.joined = true;
  c.envelope_count = 0;
}

void FrameGrouper::MoveSchedule(int camera, int64_t anchor_n, int64_t anchor_t, bool shift) {
  Cam& c = cams_[size_t(camera)];
  const double period = options_.period_ns;
  int64_t offset = c.offset;
  if (camera == reference_) {
    // A shift moves the reference's groups by whole periods (the grid stays); the rest of the
    // move, and every small move, carries the grid along.
    if (shift) offset += std::llround(Residual(c, anchor_n, anchor_t) / period);
    c.anchor_n = anchor_n;
    c.anchor_t = anchor_t;
    grid_t0_ = c.anchor_t - std::llround(double(c.anchor_n + offset) * period);
  } else {
    c.anchor_n = anchor_n;
    c.anchor_t = anchor_t;
    // After a shift: the group nearest in time. Small moves keep the offset (Decide moves it
    // once the schedule is past half a period from the grid).
    if (shift) offset = std::llround(double(c.anchor_t - grid_t0_) / period) - c.anchor_n;
  }
  if (shift) c.on_schedule_seen = false;
  if (offset != c.offset) {
    c.regroups++;
    if (offset > c.offset) c.moved_later = true;
    c.offset = offset;
  }
  c.envelope_count = 0;
}

GroupDecision FrameGrouper::Decide(int camera, const Pending& p) {
  Cam& c = cams_[size_t(camera)];
  const double period = options_.period_ns;
  if (camera != reference_) {
    // Drift against the reference (its grid): move to the neighbouring group once past half a
    // period (with hysteresis, so jitter at the boundary does not flicker).
    const double phase =
        double(c.anchor_t - grid_t0_) - double(c.anchor_n + c.offset) * period;
    if (std::abs(phase) > (0.5 + kWrapHysteresis) * period) {
      const int64_t offset = std::llround(double(c.anchor_t - grid_t0_) / period) - c.anchor_n;
      c.regroups++;
      if (offset > c.offset) c.moved_later = true;
      c.offset = offset;
    }
  }
  GroupDecision d;
  d.index = p.index;
  d.timestamp_ns = p.t;
  d.group = p.index + c.offset;
  const double tolerance_ns = options_.tolerance * period;
  d.off_schedule = std::abs(Residual(c, p.index, p.t)) > tolerance_ns;
  if (d.off_schedule && c.on_schedule_seen) {
    // Late, but between frames on the same schedule: a camera makes at most one frame a
    // period, so frames between two on-schedule frames with consecutive ids are each in their
    // slot; only the host saw them late. (Not for a camera's first frames: Aravis's fake sends
    // its first one less than a period before the next.)
    for (const Pending& q : c.pending)
      if (q.index > p.index && std::abs(Residual(c, q.index, q.t)) <= tolerance_ns) {
        d.off_schedule = false;
        break;
      }
  }
  if (!d.off_schedule) c.on_schedule_seen = true;
  d.moved_later = c.moved_later;
  c.moved_later = false;
  return d;
}

}  // namespace tomofluid::capture
