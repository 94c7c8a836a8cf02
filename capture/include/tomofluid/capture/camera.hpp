// The camera backend interface: open by id, configure, start, pop frames, stop.
//
// A backend owns a preallocated pool of frame buffers. PopFrame lends one buffer to the caller
// (Frame::data points into it) until the caller hands it back with Requeue; while lent it is not
// refilled. A caller that never requeues starves the stream: the backend then counts underruns.
//
// Thread safety: one thread may call PopFrame/Requeue while another calls SoftwareTrigger and
// counters(); Configure/Start/Stop must not overlap with anything else. Errors are
// std::runtime_error with one line naming the camera and the problem:
//   "camera '127.0.0.1': set ExposureTime: <GenICam message>".
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace tomofluid::capture {

enum class TriggerMode {
  kFreeRun,   // the camera runs at its frame rate
  kSoftware,  // one frame per SoftwareTrigger()
  kHardware,  // one frame per edge on CameraSettings::trigger_source (a trigger box, a line)
};
const char* TriggerModeName(TriggerMode mode);  // "free_run", "software", "hardware"
// Parses "free_run" / "software" / "hardware"; std::nullopt for anything else.
std::optional<TriggerMode> ParseTriggerMode(const std::string& name);

// What to ask of the camera. Unset optionals leave the camera's current value.
struct CameraSettings {
  // GenICam PixelFormat name; the recorder writes Mono8 as Mono8 and Mono10/12/14/16 (unpacked,
  // little endian) as Mono16.
  std::string pixel_format = "Mono8";
  // Region of interest in sensor pixels; width/height 0 means "as large as the sensor allows
  // from the offset".
  int offset_x = 0;
  int offset_y = 0;
  int width = 0;
  int height = 0;
  std::optional<double> exposure_us;
  std::optional<double> gain;           // the camera's Gain feature unit (usually dB)
  std::optional<double> frame_rate_hz;  // free-run rate; ignored by cameras without the feature
  TriggerMode trigger = TriggerMode::kFreeRun;
  // GenICam TriggerSource of kHardware (e.g. "Line1", "Line0"); empty means "Line1". Software
  // trigger always uses the source "Software".
  std::string trigger_source;
  // GigE Vision stream packet size in bytes; 0 keeps the camera's (Aravis negotiates on start).
  int packet_size = 0;
  // Buffers in the backend's pool; more buffers ride out longer stalls of the popping thread.
  int num_buffers = 32;
  // Empty if valid, else e.g. "CameraSettings::num_buffers = 1, expected >= 2".
  std::string Check() const;
};

// libcamera-style validation of each requested setting.
enum class SettingStatus {
  kValid,     // applied as asked
  kAdjusted,  // applied, but the camera rounded or clamped it: see `actual`
  kInvalid,   // refused or not supported: see `message`
};
const char* SettingStatusName(SettingStatus status);

struct SettingResult {
  std::string name;       // "width", "exposure_us", ...
  std::string requested;  // as text, e.g. "1000"
  std::string actual;     // what the camera reports after setting it
  SettingStatus status = SettingStatus::kValid;
  std::string message;    // why it was adjusted or refused
};

struct ConfigureResult {
  SettingStatus status = SettingStatus::kValid;  // the worst of `settings`
  std::vector<SettingResult> settings;
  CameraSettings actual;  // the settings as the camera now holds them
  // Appends one setting's result and lowers `status` to it if it is worse.
  void Add(SettingResult setting);
  // One line per adjusted/invalid setting, e.g. "width: asked 1001, got 1000 (increment 8)".
  std::string Summary() const;
};

// Status of one delivered buffer (Aravis's ArvBufferStatus, backend-neutral).
enum class BufferStatus {
  kOk,
  kMissingPackets,  // some packets never arrived: the image has holes
  kTimeout,         // the frame was not completed in time
  kWrongPacketId,
  kSizeMismatch,    // the payload did not fit the buffer
  kAborted,         // acquisition stopped while filling
  kDeviceError,     // the driver flagged the data as damaged (V4L2_BUF_FLAG_ERROR)
  kUnknown,
};
const char* BufferStatusName(BufferStatus status);

// One frame lent by the backend. data/size are valid until Requeue(frame).
struct Frame {
  // The device's frame (block) id as delivered. GigE Vision 1.x: 16 bits, 0 invalid, wraps
  // 65535 -> 1 (see Camera::frame_id_period()).
  uint64_t frame_id = 0;
  uint64_t device_timestamp_ns = 0;  // the camera's clock (PTP or free-running counter)
  uint64_t host_timestamp_ns = 0;    // CLOCK_REALTIME when the host completed the buffer
  BufferStatus status = BufferStatus::kUnknown;
  int width = 0;
  int height = 0;
  std::string pixel_format;  // GenICam name of the payload
  int bytes_per_pixel = 0;   // 1 or 2
  const uint8_t* data = nullptr;  // width*height*bytes_per_pixel bytes, rows packed
  size_t size = 0;
  void* token = nullptr;  // backend-private: the buffer to requeue
};

// Stream counters as the backend reports them; recorded, never ignored.
struct StreamCounters {
  uint64_t completed = 0;        // buffers delivered complete
  uint64_t failed = 0;           // buffers delivered with a bad status
  uint64_t underruns = 0;        // frames lost because no free buffer was queued
  uint64_t missing_packets = 0;  // GigE: packets never received
  uint64_t resent_packets = 0;   // GigE: packets recovered by resend
};

struct CameraDescription {
  std::string id;         // what OpenCamera accepts
  std::string protocol;   // "GigEVision", "USB3Vision", "Fake", "V4L2"
  std::string vendor;
  std::string model;
  std::string serial;
  std::string address;    // GigE: device IP; USB: bus path
  std::string interface;  // the host network interface that reaches it ("lo", "eth0"), if known
};

class Camera {
 public:
  virtual ~Camera() = default;
  virtual const CameraDescription& description() const = 0;
  // Applies the settings (acquisition must be stopped). Throws std::runtime_error only when the
  // camera cannot be talked to; settings it refuses are reported as kInvalid in the result.
  virtual ConfigureResult Configure(const CameraSettings& settings) = 0;
  // Allocates the buffer pool for the current payload and starts acquisition.
  virtual void Start() = 0;
  // Stops acquisition and frees the pool; lent frames must have been requeued. Idempotent.
  virtual void Stop() = 0;
  // Fires one software trigger (TriggerMode::kSoftware).
  virtual void SoftwareTrigger() = 0;
  // Waits up to timeout_us for the next delivered buffer. Returns false on timeout.
  virtual bool PopFrame(Frame* frame, int64_t timeout_us) = 0;
  // Gives a popped frame's buffer back to the pool.
  virtual void Requeue(Frame* frame) = 0;
  virtual StreamCounters counters() const = 0;
  // Frame ids run 1..period and wrap to 1 (GigE Vision 1.x: 65535); 0 means 64-bit ids that
  // do not wrap.
  virtual uint64_t frame_id_period() const = 0;
};

// Cameras the compiled backends find: Aravis's (GigE Vision, USB3 Vision) and the V4L2 video
// capture devices under /dev/video*. include_fake adds Aravis's in-process "Fake" interface.
// Throws std::runtime_error if no backend is compiled in.
std::vector<CameraDescription> ListCameras(bool include_fake = false);

// Opens a camera by id:
//   "127.0.0.1"          a GigE Vision camera by IPv4 address, opened directly from the local
//                        address that routes to it (discovery as root can tie a loopback camera
//                        to another interface whose packet socket then receives nothing);
//   "Fake_1"             Aravis's in-process fake camera (no network; each open is a new one);
//   "/dev/video0"        a V4L2 capture device (tomofluid/capture/v4l2.hpp);
//   anything else        an Aravis device id as ListCameras reports it.
// Throws std::runtime_error "camera '<id>': <problem>" if it cannot be opened.
std::unique_ptr<Camera> OpenCamera(const std::string& id);

// True if the library was built with a backend that OpenCamera can use.
bool HaveCameraBackend();

}  // namespace tomofluid::capture
