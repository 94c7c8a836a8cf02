// The V4L2 backend against a scripted device behind its ioctl seam (ScriptedV4l2Device below):
// this machine has no V4L2 device and cannot load vivid or v4l2loopback, so the driver is the one
// part mocked. The script plays what real drivers do — sequence gaps, V4L2_BUF_FLAG_ERROR, short
// buffers, EAGAIN after poll, poll timeouts, EIO, a device that vanishes (ENODEV), the sequence's
// 32-bit wrap, padded rows, YUYV-only cameras — and the tests check what the backend and the
// recorder make of it, pixel for pixel. A last test runs against real /dev/video* devices when
// there are any and is a CTest skip otherwise.
#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <deque>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "test_helpers.hpp"
#include "tomofluid/capture/camera.hpp"
#include "tomofluid/capture/recorder.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/capture/v4l2.hpp"

namespace tomofluid::capture::v4l2 {
namespace {

using tomofluid::testing::TempDir;

// One step of the script, consumed by Poll (timing) and DQBUF (the frame).
struct Event {
  enum Kind { kFrame, kTimeout, kEagain, kEio, kVanish } kind = kFrame;
  uint32_t sequence = 0;
  bool error_flag = false;
  bool short_frame = false;  // bytesused half the frame
  uint32_t timestamp_flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
};
Event FrameEvent(uint32_t seq) { return Event{Event::kFrame, seq}; }
Event Timing(Event::Kind kind) { return Event{kind, 0}; }

// The test pattern of frame `seq`: distinct per frame and pixel.
uint8_t Luma(uint32_t seq, int x, int y) { return uint8_t((x + 2 * y + 5 * seq) & 0xff); }
uint16_t Word(uint32_t seq, int x, int y) { return uint16_t((x + 3 * y + 11 * seq) & 0xffff); }
constexpr int64_t kFramePeriodNs = 33333333;
constexpr int64_t kMonotonicBaseNs = 5000000000;  // the driver's stamp of sequence 0

// What the scripted driver knows and records; shared between the test and the device the
// camera owns.
struct DriverState {
  // Configuration.
  std::set<std::string> paths = {"/dev/video0"};
  uint32_t caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
  std::vector<uint32_t> formats = {V4L2_PIX_FMT_GREY};
  uint32_t max_width = 640, max_height = 480, width_step = 8;
  uint32_t row_padding = 0;  // bytes added to each row (bytesperline > width * bpp)
  std::vector<double> rates = {30.0, 60.0, 120.0};
  uint32_t max_buffers = 8;
  std::vector<Event> script;
  // State.
  v4l2_format fmt{};
  std::vector<std::vector<uint8_t>> memory;
  std::deque<uint32_t> queue;  // buffers queued by the application, in order
  std::set<uint32_t> queued;
  bool streaming = false;
  bool gone = false;
  size_t pos = 0;
  int pending_errno = 0;  // what the next DQBUF answers (EAGAIN/EIO events)
  std::map<uint32_t, int32_t> controls;
  double rate = 30.0;
  // Records.
  int opens = 0, closes = 0, qbufs = 0, dqbufs = 0, munmaps = 0, streamons = 0, streamoffs = 0;
  std::vector<uint32_t> requested_buffer_counts;
};

int SrcBpp(uint32_t fourcc) { return fourcc == V4L2_PIX_FMT_GREY ? 1 : 2; }

class ScriptedV4l2Device : public V4l2Device {
 public:
  explicit ScriptedV4l2Device(std::shared_ptr<DriverState> s) : s_(std::move(s)) {}

  int Open(const std::string& path, int) override {
    if (!s_->paths.count(path)) return Errno(ENOENT);
    s_->opens++;
    return 7;
  }
  int Close(int) override {
    s_->closes++;
    return 0;
  }
  void* Mmap(size_t length, int, int, int, int64_t offset) override {
    const size_t index = size_t(offset >> 16);
    if (index >= s_->memory.size() || length != s_->memory[index].size()) {
      errno = EINVAL;
      return MAP_FAILED;
    }
    return s_->memory[index].data();
  }
  int Munmap(void*, size_t) override {
    s_->munmaps++;
    return 0;
  }
  int Poll(int, short, short* revents, int) override {
    *revents = 0;
    if (s_->gone) {
      *revents = POLLERR | POLLHUP;
      return 1;
    }
    if (s_->pos >= s_->script.size()) return 0;  // the script is over: silence
    const Event& e = s_->script[s_->pos];
    switch (e.kind) {
      case Event::kTimeout: s_->pos++; return 0;
      case Event::kEagain: s_->pos++; s_->pending_errno = EAGAIN; *revents = POLLIN; return 1;
      case Event::kEio: s_->pos++; s_->pending_errno = EIO; *revents = POLLIN; return 1;
      case Event::kVanish: s_->pos++; s_->gone = true; *revents = POLLERR | POLLHUP; return 1;
      case Event::kFrame:
        if (s_->queue.empty()) {  // videobuf2: no buffer queued -> POLLERR
          *revents = POLLERR;
          return 1;
        }
        *revents = POLLIN;
        return 1;
    }
    return 0;
  }

  int Ioctl(int, unsigned long request, void* arg) override {
    if (s_->gone) return Errno(ENODEV);
    switch (request) {
      case VIDIOC_QUERYCAP: {
        auto* cap = static_cast<v4l2_capability*>(arg);
        *cap = v4l2_capability{};
        std::strcpy(reinterpret_cast<char*>(cap->driver), "scripted");
        std::strcpy(reinterpret_cast<char*>(cap->card), "Scripted Camera");
        std::strcpy(reinterpret_cast<char*>(cap->bus_info), "test:0");
        cap->capabilities = s_->caps | V4L2_CAP_DEVICE_CAPS;
        cap->device_caps = s_->caps;
        return 0;
      }
      case VIDIOC_S_FMT: {
        if (s_->streaming) return Errno(EBUSY);
        auto* f = static_cast<v4l2_format*>(arg);
        if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return Errno(EINVAL);
        v4l2_pix_format& p = f->fmt.pix;
        bool known = false;
        for (uint32_t fourcc : s_->formats) known = known || fourcc == p.pixelformat;
        if (!known) p.pixelformat = s_->formats[0];  // drivers substitute, they do not refuse
        p.width = std::clamp<uint32_t>(p.width, 16, s_->max_width) / s_->width_step * s_->width_step;
        p.height = std::clamp<uint32_t>(p.height, 16, s_->max_height);
        p.bytesperline = p.width * uint32_t(SrcBpp(p.pixelformat)) + s_->row_padding;
        p.sizeimage = p.bytesperline * p.height;
        p.field = V4L2_FIELD_NONE;
        s_->fmt = *f;
        return 0;
      }
      case VIDIOC_G_FMT:
        *static_cast<v4l2_format*>(arg) = s_->fmt;
        return 0;
      case VIDIOC_G_PARM:
      case VIDIOC_S_PARM: {
        auto* p = static_cast<v4l2_streamparm*>(arg);
        if (request == VIDIOC_S_PARM) {
          const v4l2_fract t = p->parm.capture.timeperframe;
          const double asked = double(t.denominator) / double(t.numerator);
          double best = s_->rates[0];
          for (double r : s_->rates)
            if (std::abs(r - asked) < std::abs(best - asked)) best = r;
          s_->rate = best;
        }
        p->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
        p->parm.capture.timeperframe.numerator = 1;
        p->parm.capture.timeperframe.denominator = uint32_t(s_->rate);
        return 0;
      }
      case VIDIOC_QUERYCTRL: {
        auto* q = static_cast<v4l2_queryctrl*>(arg);
        if (q->id == V4L2_CID_EXPOSURE_ABSOLUTE) {
          q->minimum = 1;
          q->maximum = 10000;  // 100 µs .. 1 s
          q->step = 1;
        } else if (q->id == V4L2_CID_GAIN) {
          q->minimum = 0;
          q->maximum = 100;
          q->step = 2;
        } else {
          return Errno(EINVAL);
        }
        return 0;
      }
      case VIDIOC_S_CTRL: {
        auto* c = static_cast<v4l2_control*>(arg);
        s_->controls[c->id] = c->value;
        return 0;
      }
      case VIDIOC_G_CTRL: {
        auto* c = static_cast<v4l2_control*>(arg);
        if (!s_->controls.count(c->id)) return Errno(EINVAL);
        c->value = s_->controls[c->id];
        return 0;
      }
      case VIDIOC_REQBUFS: {
        auto* r = static_cast<v4l2_requestbuffers*>(arg);
        if (r->memory != V4L2_MEMORY_MMAP) return Errno(EINVAL);
        s_->requested_buffer_counts.push_back(r->count);
        s_->queue.clear();
        s_->queued.clear();
        s_->memory.clear();
        r->count = std::min(r->count, s_->max_buffers);
        for (uint32_t i = 0; i < r->count; ++i) s_->memory.emplace_back(s_->fmt.fmt.pix.sizeimage, 0);
        return 0;
      }
      case VIDIOC_QUERYBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= s_->memory.size()) return Errno(EINVAL);
        b->length = uint32_t(s_->memory[b->index].size());
        b->m.offset = b->index << 16;
        return 0;
      }
      case VIDIOC_QBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= s_->memory.size() || s_->queued.count(b->index)) return Errno(EINVAL);
        s_->queue.push_back(b->index);
        s_->queued.insert(b->index);
        s_->qbufs++;
        return 0;
      }
      case VIDIOC_DQBUF: return Dequeue(static_cast<v4l2_buffer*>(arg));
      case VIDIOC_STREAMON:
        s_->streaming = true;
        s_->streamons++;
        return 0;
      case VIDIOC_STREAMOFF:
        s_->streaming = false;
        s_->queue.clear();
        s_->queued.clear();
        s_->streamoffs++;
        return 0;
      default:
        return Errno(ENOTTY);
    }
  }

 private:
  static int Errno(int e) {
    errno = e;
    return -1;
  }

  int Dequeue(v4l2_buffer* b) {
    if (s_->pending_errno) {
      const int e = s_->pending_errno;
      s_->pending_errno = 0;
      return Errno(e);
    }
    if (!s_->streaming || s_->pos >= s_->script.size() || s_->queue.empty() ||
        s_->script[s_->pos].kind != Event::kFrame)
      return Errno(EAGAIN);
    const Event e = s_->script[s_->pos++];
    const uint32_t index = s_->queue.front();
    s_->queue.pop_front();
    s_->queued.erase(index);
    s_->dqbufs++;
    // Fill the buffer as the hardware would; padding bytes get a marker a repack must drop.
    const v4l2_pix_format& p = s_->fmt.fmt.pix;
    std::vector<uint8_t>& mem = s_->memory[index];
    std::fill(mem.begin(), mem.end(), uint8_t(0xEE));
    for (uint32_t y = 0; y < p.height; ++y) {
      uint8_t* row = mem.data() + size_t(y) * p.bytesperline;
      for (uint32_t x = 0; x < p.width; ++x) {
        if (p.pixelformat == V4L2_PIX_FMT_GREY) {
          row[x] = Luma(e.sequence, int(x), int(y));
        } else if (p.pixelformat == V4L2_PIX_FMT_YUYV) {
          row[2 * x] = Luma(e.sequence, int(x), int(y));
          row[2 * x + 1] = 0x80;  // chroma
        } else {
          const uint16_t w = Word(e.sequence, int(x), int(y));
          row[2 * x] = uint8_t(w & 0xff);  // little endian
          row[2 * x + 1] = uint8_t(w >> 8);
        }
      }
    }
    *b = v4l2_buffer{};
    b->type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b->memory = V4L2_MEMORY_MMAP;
    b->index = index;
    b->sequence = e.sequence;
    b->bytesused = e.short_frame ? p.sizeimage / 2 : p.sizeimage;
    b->flags = e.timestamp_flags | (e.error_flag ? V4L2_BUF_FLAG_ERROR : 0);
    const int64_t ts = kMonotonicBaseNs + int64_t(e.sequence % 100000) * kFramePeriodNs;
    b->timestamp.tv_sec = ts / 1000000000;
    b->timestamp.tv_usec = (ts % 1000000000) / 1000;
    return 0;
  }

  std::shared_ptr<DriverState> s_;
};

std::unique_ptr<Camera> Open(const std::shared_ptr<DriverState>& s,
                             const std::string& path = "/dev/video0") {
  return OpenV4l2Camera(path, std::make_unique<ScriptedV4l2Device>(s));
}

CameraSettings Mono(const char* format, int w, int h, int buffers = 4) {
  CameraSettings c;
  c.pixel_format = format;
  c.width = w;
  c.height = h;
  c.trigger = TriggerMode::kFreeRun;
  c.num_buffers = buffers;
  return c;
}

int64_t ClockNs(clockid_t clock) {
  timespec ts{};
  clock_gettime(clock, &ts);
  return int64_t(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

// Pops until `n` frames arrived or `max_polls` polls passed; each frame is checked by `check`
// and requeued.
template <typename Check>
int PopN(Camera& cam, int n, int max_polls, Check check) {
  int got = 0;
  for (int i = 0; i < max_polls && got < n; ++i) {
    Frame f;
    if (!cam.PopFrame(&f, 1000)) continue;
    check(f);
    cam.Requeue(&f);
    ++got;
  }
  return got;
}

TEST(CaptureV4l2, StreamsGreyWithSequenceGapsErrorFlagsShortFramesAndSpuriousWakeups) {
  auto s = std::make_shared<DriverState>();
  s->script = {FrameEvent(0),        FrameEvent(1),   Timing(Event::kEagain), FrameEvent(2),
               Timing(Event::kTimeout), FrameEvent(5),  // sequences 3 and 4 dropped by the driver
               Timing(Event::kEio),  FrameEvent(6),   FrameEvent(7),          FrameEvent(8)};
  s->script[6 + 1].error_flag = true;  // sequence 6: V4L2_BUF_FLAG_ERROR
  s->script[8].short_frame = true;     // sequence 7: bytesused half a frame
  std::unique_ptr<Camera> cam = Open(s);
  EXPECT_EQ(cam->description().protocol, "V4L2");
  EXPECT_EQ(cam->description().vendor, "scripted");
  EXPECT_EQ(cam->description().model, "Scripted Camera");
  EXPECT_EQ(cam->description().interface, "test:0");
  EXPECT_EQ(cam->frame_id_period(), uint64_t(1) << 32);
  const ConfigureResult r = cam->Configure(Mono("Mono8", 64, 32, 3));
  ASSERT_EQ(r.status, SettingStatus::kValid) << r.Summary();
  cam->Start();
  EXPECT_EQ(s->requested_buffer_counts.back(), 3u);
  EXPECT_EQ(s->qbufs, 3);  // every buffer queued before STREAMON
  EXPECT_EQ(s->streamons, 1);

  struct Seen {
    uint64_t id;
    BufferStatus status;
    uint64_t device_ns, host_ns;
  };
  std::vector<Seen> seen;
  const int64_t offset_ns = ClockNs(CLOCK_REALTIME) - ClockNs(CLOCK_MONOTONIC);
  const int got = PopN(*cam, 7, 100, [&](const Frame& f) {
    seen.push_back({f.frame_id, f.status, f.device_timestamp_ns, f.host_timestamp_ns});
    ASSERT_EQ(f.width, 64);
    ASSERT_EQ(f.height, 32);
    ASSERT_EQ(f.bytes_per_pixel, 1);
    ASSERT_EQ(f.size, 64u * 32u);
    ASSERT_EQ(f.pixel_format, "Mono8");
    if (f.status != BufferStatus::kOk) return;
    const uint32_t seq = uint32_t(f.frame_id - 1);
    for (int y = 0; y < 32; ++y)
      for (int x = 0; x < 64; ++x)
        ASSERT_EQ(f.data[y * 64 + x], Luma(seq, x, y)) << "seq " << seq << " (" << x << "," << y << ")";
  });
  ASSERT_EQ(got, 7);
  const std::vector<uint64_t> ids = {1, 2, 3, 6, 7, 8, 9};  // sequence + 1
  for (size_t i = 0; i < ids.size(); ++i) EXPECT_EQ(seen[i].id, ids[i]) << i;
  EXPECT_EQ(seen[4].status, BufferStatus::kDeviceError);
  EXPECT_EQ(seen[5].status, BufferStatus::kSizeMismatch);
  for (size_t i : {0, 1, 2, 3, 6}) EXPECT_EQ(seen[i].status, BufferStatus::kOk) << i;
  // The driver's monotonic stamp is the device time; the host time is that instant on
  // CLOCK_REALTIME. Tolerance: the offset is measured at each dequeue; clock slewing between
  // two reads a few µs apart stays far below 5 ms.
  for (const Seen& x : seen) {
    const int64_t seq = int64_t(x.id - 1);
    // struct timeval: the driver's stamp has µs resolution.
    EXPECT_EQ(int64_t(x.device_ns), (kMonotonicBaseNs + seq * kFramePeriodNs) / 1000 * 1000);
    EXPECT_NEAR(double(int64_t(x.host_ns) - int64_t(x.device_ns)), double(offset_ns), 5e6);
  }
  const StreamCounters c = cam->counters();
  EXPECT_EQ(c.completed, 5u);
  EXPECT_EQ(c.failed, 3u);     // error flag, short frame, EIO
  EXPECT_EQ(c.underruns, 2u);  // the sequence gap 2 -> 5
  // Three buffers carried seven frames: each was re-queued right after use.
  EXPECT_EQ(s->dqbufs, 7);
  EXPECT_EQ(s->qbufs, 3 + 7);
  Frame none;
  EXPECT_FALSE(cam->PopFrame(&none, 1000));  // the script is over: a timeout, not an error
  cam->Stop();
  EXPECT_EQ(s->streamoffs, 1);
  EXPECT_EQ(s->munmaps, 3);
  EXPECT_EQ(s->requested_buffer_counts.back(), 0u);  // buffers freed
  cam->Stop();  // idempotent
  EXPECT_EQ(s->streamoffs, 1);
  cam.reset();
  EXPECT_EQ(s->closes, 1);
}

TEST(CaptureV4l2, RequeueIsWhatKeepsTheStreamGoing) {
  // Two buffers, six frames: if a popped buffer were never re-queued the driver would run dry.
  auto s = std::make_shared<DriverState>();
  for (uint32_t i = 0; i < 6; ++i) s->script.push_back(FrameEvent(i));
  std::unique_ptr<Camera> cam = Open(s);
  ASSERT_EQ(cam->Configure(Mono("Mono8", 32, 16, 2)).status, SettingStatus::kValid);
  cam->Start();
  // Hold both buffers without requeueing: the third frame cannot be delivered, and the
  // driver's POLLERR for "nothing queued" is not taken for a device error.
  Frame a, b, c;
  ASSERT_TRUE(cam->PopFrame(&a, 1000));
  ASSERT_TRUE(cam->PopFrame(&b, 1000));
  EXPECT_FALSE(cam->PopFrame(&c, 1000));
  EXPECT_FALSE(cam->PopFrame(&c, 1000));
  cam->Requeue(&a);
  cam->Requeue(&b);
  EXPECT_EQ(a.token, nullptr);
  const int got = PopN(*cam, 4, 20, [](const Frame&) {});
  EXPECT_EQ(got, 4);
  cam->Stop();
}

TEST(CaptureV4l2, YuyvOnlyDeviceGivesMono8LumaAndPaddedRowsAreRepacked) {
  auto s = std::make_shared<DriverState>();
  s->formats = {V4L2_PIX_FMT_YUYV};
  s->row_padding = 24;
  s->script = {FrameEvent(10), FrameEvent(11)};
  std::unique_ptr<Camera> cam = Open(s);
  const ConfigureResult r = cam->Configure(Mono("Mono8", 48, 20));
  ASSERT_EQ(r.status, SettingStatus::kValid) << r.Summary();
  EXPECT_EQ(s->fmt.fmt.pix.pixelformat, uint32_t(V4L2_PIX_FMT_YUYV));  // GREY tried, YUYV taken
  cam->Start();
  const int got = PopN(*cam, 2, 10, [](const Frame& f) {
    ASSERT_EQ(f.status, BufferStatus::kOk);
    ASSERT_EQ(f.size, 48u * 20u);
    for (int y = 0; y < 20; ++y)
      for (int x = 0; x < 48; ++x)
        ASSERT_EQ(f.data[y * 48 + x], Luma(uint32_t(f.frame_id - 1), x, y)) << x << "," << y;
  });
  EXPECT_EQ(got, 2);
  cam->Stop();
}

TEST(CaptureV4l2, Y16WithPaddingIsMono16LittleEndianAndUnknownFormatsAreRefused) {
  auto s = std::make_shared<DriverState>();
  s->formats = {V4L2_PIX_FMT_Y16};
  s->row_padding = 16;
  s->script = {FrameEvent(3)};
  std::unique_ptr<Camera> cam = Open(s);
  // Mono8 is not offered (the driver substitutes Y16): refused, naming what was tried.
  const ConfigureResult bad = cam->Configure(Mono("Mono8", 32, 16));
  EXPECT_EQ(bad.status, SettingStatus::kInvalid);
  EXPECT_NE(bad.Summary().find("GREY -> Y16"), std::string::npos) << bad.Summary();
  EXPECT_NE(bad.Summary().find("YUYV -> Y16"), std::string::npos) << bad.Summary();
  EXPECT_THROW(cam->Start(), std::runtime_error);  // no usable format negotiated
  const ConfigureResult packed = cam->Configure(Mono("Mono12Packed", 32, 16));
  EXPECT_EQ(packed.status, SettingStatus::kInvalid);
  EXPECT_NE(packed.Summary().find("records Mono8, Mono10, Mono12 or Mono16"), std::string::npos);

  const ConfigureResult r = cam->Configure(Mono("Mono16", 32, 16));
  ASSERT_EQ(r.status, SettingStatus::kValid) << r.Summary();
  cam->Start();
  const int got = PopN(*cam, 1, 10, [](const Frame& f) {
    ASSERT_EQ(f.bytes_per_pixel, 2);
    ASSERT_EQ(f.size, 32u * 16u * 2u);
    const auto* px = reinterpret_cast<const uint16_t*>(f.data);
    for (int y = 0; y < 16; ++y)
      for (int x = 0; x < 32; ++x) ASSERT_EQ(px[y * 32 + x], Word(3, x, y)) << x << "," << y;
  });
  EXPECT_EQ(got, 1);
  cam->Stop();
}

TEST(CaptureV4l2, ConfigureReportsWhatTheDriverAdjustedOrRefused) {
  auto s = std::make_shared<DriverState>();
  std::unique_ptr<Camera> cam = Open(s);
  CameraSettings want = Mono("Mono8", 101, 50);
  want.frame_rate_hz = 50.0;   // driver offers 30/60/120
  want.exposure_us = 1234.0;   // 100 µs steps
  want.gain = 7.0;             // step 2
  const ConfigureResult r = cam->Configure(want);
  EXPECT_EQ(r.status, SettingStatus::kAdjusted) << r.Summary();
  EXPECT_EQ(r.actual.width, 96);  // width step 8
  EXPECT_EQ(r.actual.height, 50);
  ASSERT_TRUE(r.actual.frame_rate_hz && r.actual.exposure_us && r.actual.gain);
  EXPECT_DOUBLE_EQ(*r.actual.frame_rate_hz, 60.0);
  EXPECT_DOUBLE_EQ(*r.actual.exposure_us, 1200.0);
  EXPECT_DOUBLE_EQ(*r.actual.gain, 6.0);
  EXPECT_EQ(s->controls[V4L2_CID_EXPOSURE_AUTO], int32_t(V4L2_EXPOSURE_MANUAL));
  const std::string sum = r.Summary();
  for (const char* line : {"width: asked 101, got 96", "frame_rate_hz: asked 50, got 60",
                           "exposure_us: asked 1234, got 1200", "gain: asked 7, got 6"})
    EXPECT_NE(sum.find(line), std::string::npos) << line << " in:\n" << sum;

  // Width/height 0: as large as the driver allows.
  const ConfigureResult full = cam->Configure(Mono("Mono8", 0, 0));
  EXPECT_EQ(full.status, SettingStatus::kValid) << full.Summary();
  EXPECT_EQ(full.actual.width, 640);
  EXPECT_EQ(full.actual.height, 480);

  CameraSettings refused = Mono("Mono8", 64, 32);
  refused.offset_x = 8;
  refused.trigger = TriggerMode::kSoftware;
  refused.packet_size = 1500;
  const ConfigureResult no = cam->Configure(refused);
  EXPECT_EQ(no.status, SettingStatus::kInvalid);
  for (const char* what : {"offset_x: asked 8, refused", "trigger: asked software, refused",
                           "packet_size: asked 1500, refused"})
    EXPECT_NE(no.Summary().find(what), std::string::npos) << what << " in:\n" << no.Summary();
  EXPECT_THROW(cam->SoftwareTrigger(), std::runtime_error);
}

TEST(CaptureV4l2, AVanishingDeviceIsAClearErrorAndStopStillReleases) {
  auto s = std::make_shared<DriverState>();
  s->script = {FrameEvent(0), FrameEvent(1), Timing(Event::kVanish)};
  std::unique_ptr<Camera> cam = Open(s);
  ASSERT_EQ(cam->Configure(Mono("Mono8", 32, 16)).status, SettingStatus::kValid);
  cam->Start();
  EXPECT_EQ(PopN(*cam, 2, 10, [](const Frame&) {}), 2);
  Frame f;
  try {
    cam->PopFrame(&f, 1000);
    FAIL() << "expected an error for the vanished device";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("camera '/dev/video0': device vanished"),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("No such device"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(cam->Stop());  // STREAMOFF answers ENODEV: nothing left to stop
  EXPECT_EQ(s->munmaps, 4);
}

TEST(CaptureV4l2, RequeueFailureIsReportedByTheNextPop) {
  auto s = std::make_shared<DriverState>();
  s->script = {FrameEvent(0), FrameEvent(1)};
  std::unique_ptr<Camera> cam = Open(s);
  ASSERT_EQ(cam->Configure(Mono("Mono8", 32, 16)).status, SettingStatus::kValid);
  cam->Start();
  Frame f;
  ASSERT_TRUE(cam->PopFrame(&f, 1000));
  s->gone = true;  // unplugged while the frame was lent
  EXPECT_NO_THROW(cam->Requeue(&f));
  s->gone = false;
  try {
    cam->PopFrame(&f, 1000);
    FAIL() << "expected the deferred re-queue error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("re-queue buffer"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("device vanished"), std::string::npos) << e.what();
  }
  cam->Stop();
}

TEST(CaptureV4l2, OpenRefusesMissingAndNonCaptureDevicesAndListingKeepsOnlyCameras) {
  auto s = std::make_shared<DriverState>();
  s->paths = {"/dev/video0"};
  try {
    Open(s, "/dev/video9");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "camera '/dev/video9': cannot open (No such file or directory)");
  }
  auto meta = std::make_shared<DriverState>();
  meta->caps = V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING;
  try {
    Open(meta);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("not a video capture device"), std::string::npos)
        << e.what();
  }
  auto read_only = std::make_shared<DriverState>();
  read_only->caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_READWRITE;
  EXPECT_THROW(Open(read_only), std::runtime_error);
  EXPECT_EQ(meta->opens, meta->closes);  // a refused device is closed again

  ScriptedV4l2Device cams(s), metas(meta);
  const std::vector<CameraDescription> found = ListV4l2Cameras(cams, {"/dev/video0", "/dev/video1"});
  ASSERT_EQ(found.size(), 1u);  // video1 cannot be opened
  EXPECT_EQ(found[0].id, "/dev/video0");
  EXPECT_EQ(found[0].protocol, "V4L2");
  EXPECT_EQ(found[0].model, "Scripted Camera");
  EXPECT_TRUE(ListV4l2Cameras(metas, {"/dev/video0"}).empty());  // metadata node: not a camera
}

TEST(CaptureV4l2, FindVideoDevicesSortsNumericallyAndSkipsOtherNames) {
  TempDir tmp("v4l2_find");
  for (const char* name : {"video10", "video2", "video0", "videoX", "vbi0", "video"})
    std::ofstream(tmp / name) << "";
  const std::vector<std::string> any = FindVideoDevices(tmp.path(), true);
  ASSERT_EQ(any.size(), 3u);
  EXPECT_EQ(any[0], tmp / "video0");
  EXPECT_EQ(any[1], tmp / "video2");
  EXPECT_EQ(any[2], tmp / "video10");
  EXPECT_TRUE(FindVideoDevices(tmp.path()).empty());  // regular files are not devices
  EXPECT_TRUE(FindVideoDevices(tmp / "no_such_dir").empty());
}

TEST(CaptureV4l2, RecorderFlagsDriverDropsAndErrorFramesThroughTheSequenceWrap) {
  TempDir tmp("v4l2_record");
  auto s = std::make_shared<DriverState>();
  // 0xFFFFFFFE, 0xFFFFFFFF, 0, [1 dropped], 2 (error flag), 3, [4, 5 dropped], 6
  // -> indices 0 1 2 4 5 8
  s->script = {FrameEvent(0xFFFFFFFEu), FrameEvent(0xFFFFFFFFu), FrameEvent(0), FrameEvent(2),
               FrameEvent(3), Timing(Event::kEagain), FrameEvent(6), FrameEvent(7)};
  s->script[3].error_flag = true;
  std::unique_ptr<Camera> cam = Open(s);
  const ConfigureResult r = cam->Configure(Mono("Mono8", 40, 24, 4));
  ASSERT_EQ(r.status, SettingStatus::kValid) << r.Summary();
  RecorderOptions o;
  o.out_dir = tmp / "rec";
  o.frames = 9;
  o.trigger = TriggerMode::kFreeRun;
  // The scripted driver answers at once (its EAGAIN included) and the recording ends at index 8:
  // nothing here waits for a stall, so the timeout only has to be far above a thread's
  // scheduling delay on a loaded machine.
  o.stall_timeout_ms = 60'000;
  o.nominal_frame_rate_hz = 30.0;
  Recorder rec({cam.get()}, {r.actual}, o);
  const RecorderStats st = rec.Run();
  ASSERT_TRUE(st.error.empty()) << st.error;
  const CameraRecordStats& c = st.cameras[0];
  EXPECT_EQ(c.frames_written, 6);
  EXPECT_EQ(c.dropped, 3);
  EXPECT_EQ(c.frames_incomplete, 1);
  EXPECT_EQ(c.stream.underruns, 3u);  // the backend saw the same gaps in `sequence`
  EXPECT_EQ(c.first_frame_id, 0xFFFFFFFFull);
  EXPECT_EQ(c.last_frame_id, 7u);

  const RecordingReader reader(tmp / "rec");
  const std::vector<FrameRecord>& f = reader.frames(0);
  const std::vector<int64_t> indices = {0, 1, 2, 4, 5, 8};
  const std::vector<uint32_t> seqs = {0xFFFFFFFEu, 0xFFFFFFFFu, 0, 2, 3, 6};
  const std::vector<uint32_t> flags = {kFrameOk, kFrameOk, kFrameOk,
                                       kFrameIncomplete | kFrameDropBefore, kFrameOk,
                                       kFrameDropBefore};
  ASSERT_EQ(f.size(), indices.size());
  for (size_t i = 0; i < f.size(); ++i) {
    EXPECT_EQ(f[i].frame_index, indices[i]) << i;
    EXPECT_EQ(f[i].flags, flags[i]) << i;
    if (flags[i] & kFrameIncomplete) continue;
    const cv::Mat img = reader.ReadFrame(0, f[i].frame_index);
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x)
        ASSERT_EQ(img.at<uint8_t>(y, x), Luma(seqs[i], x, y)) << "frame " << i;
  }
}

TEST(CaptureV4l2, RecorderKeepsWhatArrivedWhenTheDeviceVanishes) {
  TempDir tmp("v4l2_vanish");
  auto s = std::make_shared<DriverState>();
  for (uint32_t i = 0; i < 5; ++i) s->script.push_back(FrameEvent(i));
  s->script.push_back(Timing(Event::kVanish));
  std::unique_ptr<Camera> cam = Open(s);
  const ConfigureResult r = cam->Configure(Mono("Mono8", 40, 24, 4));
  RecorderOptions o;
  o.out_dir = tmp / "rec";
  o.frames = 50;
  o.trigger = TriggerMode::kFreeRun;
  o.nominal_frame_rate_hz = 30.0;
  Recorder rec({cam.get()}, {r.actual}, o);
  const RecorderStats st = rec.Run();
  EXPECT_NE(st.error.find("camera '/dev/video0': device vanished"), std::string::npos) << st.error;
  EXPECT_EQ(st.cameras[0].frames_written, 5);
  const RecordingReader reader(tmp / "rec");
  ASSERT_EQ(reader.frames(0).size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(reader.ReadFrame(0, i).at<uint8_t>(3, 2), Luma(uint32_t(i), 2, 3));
}

// Real hardware: runs where /dev/video* capture devices exist, a CTest skip elsewhere.
TEST(CaptureV4l2Hardware, StreamsFromTheFirstCaptureDevice) {
#ifndef TOMOFLUID_WITH_V4L2
  GTEST_SKIP() << "built without TOMOFLUID_WITH_V4L2 (libv4l2)";
#else
  const std::vector<std::string> nodes = FindVideoDevices();
  if (nodes.empty()) GTEST_SKIP() << "no /dev/video* device on this machine";
  std::unique_ptr<V4l2Device> sys = SystemV4l2Device();
  const std::vector<CameraDescription> found = ListV4l2Cameras(*sys, nodes);
  if (found.empty())
    GTEST_SKIP() << nodes.size() << " /dev/video* node(s), none a streaming capture device";
  std::unique_ptr<Camera> cam = OpenCamera(found[0].id);
  ConfigureResult r = cam->Configure(Mono("Mono8", 320, 240, 8));
  if (r.status == SettingStatus::kInvalid) r = cam->Configure(Mono("Mono16", 320, 240, 8));
  ASSERT_NE(r.status, SettingStatus::kInvalid) << found[0].id << ": " << r.Summary();
  cam->Start();
  uint64_t prev_id = 0, prev_ts = 0;
  int got = 0;
  for (int i = 0; i < 100 && got < 10; ++i) {  // up to 10 s for 10 frames
    Frame f;
    if (!cam->PopFrame(&f, 100000)) continue;
    EXPECT_EQ(f.width, r.actual.width);
    EXPECT_EQ(f.height, r.actual.height);
    if (got > 0) {
      EXPECT_GT(f.frame_id, prev_id);
      EXPECT_GT(f.device_timestamp_ns, prev_ts);
    }
    prev_id = f.frame_id;
    prev_ts = f.device_timestamp_ns;
    cam->Requeue(&f);
    ++got;
  }
  cam->Stop();
  EXPECT_EQ(got, 10) << found[0].id << " delivered too few frames";
#endif
}

}  // namespace
}  // namespace tomofluid::capture::v4l2
