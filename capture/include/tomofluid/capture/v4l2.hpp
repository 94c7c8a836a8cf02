// The V4L2 backend (Video4Linux2 capture devices, /dev/videoN): mmap streaming through libv4l2.
//
// Every call into the kernel goes through a V4l2Device, a seam with the shape of the system calls
// (open/close/ioctl/mmap/munmap/poll, -1 and errno on failure). SystemV4l2Device() is libv4l2
// (v4l2_open, v4l2_ioctl, v4l2_mmap...; the fd it returns is the kernel's, so poll() works on
// it); tests plug in a scripted device that plays sequence gaps, error flags, EAGAIN, timeouts
// and a device that vanishes (ENODEV), since no V4L2 device exists on the build machines.
//
// What the backend does with a driver:
//   - pixel formats: Mono8 <- GREY, or YUYV (the luma bytes are kept); Mono16 <- Y16;
//     Mono10/Mono12 <- Y10/Y12 (16-bit little-endian containers, as GenICam's unpacked formats).
//     Rows padded by the driver (bytesperline > width * bytes per pixel) are repacked.
//   - size: S_FMT with the asked size (0 = as large as the driver allows); the driver's rounding
//     is reported as adjusted. ROI offsets need the selection API and are refused (invalid).
//   - frame rate via S_PARM (timeperframe), exposure via V4L2_CID_EXPOSURE_ABSOLUTE (100 µs
//     units, auto exposure switched to manual), gain via V4L2_CID_GAIN (driver units).
//   - frame ids: Frame::frame_id = v4l2_buffer.sequence + 1, so ids run 1..2^32 and wrap to 1
//     (frame_id_period() = 2^32), which FrameIdTracker turns into drop-aware indices. A gap in
//     `sequence` is a frame the driver dropped (no queued buffer, or lost by the hardware): it is
//     counted in StreamCounters::underruns and shows as a gap in the recording.
//   - timestamps: with V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC the driver's timestamp (CLOCK_MONOTONIC
//     at the frame's capture) is Frame::device_timestamp_ns, and host_timestamp_ns is that
//     instant on CLOCK_REALTIME (offset measured at dequeue). Other timestamp sources: the
//     driver's value as is, and host_timestamp_ns = CLOCK_REALTIME at dequeue.
//   - V4L2_BUF_FLAG_ERROR -> BufferStatus::kDeviceError; bytesused short of the format's size ->
//     kSizeMismatch. Such frames are counted in StreamCounters::failed and still delivered so the
//     recorder can flag or skip them; every buffer is re-queued on Requeue.
//   - ENODEV (unplugged) from any call -> std::runtime_error "camera '/dev/video0': device
//     vanished (...)"; EAGAIN after poll is a spurious wake-up (PopFrame returns false).
// Thread safety as the Camera interface says; Requeue never throws (an error there is kept and
// thrown by the next PopFrame).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tomofluid/capture/camera.hpp"

namespace tomofluid::capture::v4l2 {

// The system-call seam. Same contracts as the calls it names: -1 (or MAP_FAILED) with errno set.
class V4l2Device {
 public:
  virtual ~V4l2Device() = default;
  virtual int Open(const std::string& path, int flags) = 0;
  virtual int Close(int fd) = 0;
  virtual int Ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual void* Mmap(size_t length, int prot, int flags, int fd, int64_t offset) = 0;
  virtual int Munmap(void* addr, size_t length) = 0;
  // poll(2) for one fd: >0 with *revents set, 0 on timeout, -1 with errno.
  virtual int Poll(int fd, short events, short* revents, int timeout_ms) = 0;
};

// libv4l2 (format emulation included). Only with TOMOFLUID_WITH_V4L2; otherwise throws
// std::runtime_error.
std::unique_ptr<V4l2Device> SystemV4l2Device();

// "/dev/video0", "/dev/video1"... found in `dir` (character devices named video<N>, or any file
// so named when `any_file` is set, for tests), in numeric order.
std::vector<std::string> FindVideoDevices(const std::string& dir = "/dev", bool any_file = false);

// The video capture devices among `paths` that support streaming (others, e.g. metadata nodes,
// are left out; devices that cannot be opened are logged and left out).
std::vector<CameraDescription> ListV4l2Cameras(V4l2Device& device,
                                               const std::vector<std::string>& paths);

// Opens a capture device by path through `device` (the camera owns it). Throws
// std::runtime_error "camera '<path>': <problem>" if it cannot be opened, is not a video capture
// device, or cannot stream.
std::unique_ptr<Camera> OpenV4l2Camera(const std::string& path,
                                       std::unique_ptr<V4l2Device> device);

}  // namespace tomofluid::capture::v4l2
