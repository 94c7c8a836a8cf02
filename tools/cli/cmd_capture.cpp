// tomofluid capture: list cameras, record a recording folder, summarize, export and recover one.
#include <atomic>
#include <charconv>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <functional>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "progress.hpp"
#include "tomofluid/capture/camera.hpp"
#include "tomofluid/capture/capture_config.hpp"
#include "tomofluid/capture/recorder.hpp"
#include "tomofluid/capture/recording.hpp"
#include "tomofluid/capture/recording_summary.hpp"
#include "tomofluid/capture/recover.hpp"
#include "tomofluid/capture/replay.hpp"

namespace tomofluid::cli {
namespace {

using namespace tomofluid::capture;

std::atomic<bool> g_interrupted{false};
extern "C" void OnInterrupt(int) { g_interrupted = true; }

// `record`'s flags. Each one that was given overrides --config's value (for every camera).
struct RecordArgs {
  std::string config;
  std::vector<std::string> cameras;
  std::vector<std::string> names;
  std::string out;
  int64_t frames = 100;
  double seconds = 0.0;
  std::string trigger = "software";
  double trigger_rate_hz = 0.0;
  CameraSettings settings;
  double exposure_us = 0, gain = 0, frame_rate_hz = 0;
  std::string trigger_source;
  int ring_slots = 0;
  std::string timestamps = "host";
  std::string storage = "raw";
  bool skip_incomplete = false;
  // Which flags were given (CLI11's count() of each option).
  std::function<bool(const std::string&)> given;
};

// The rig file (or, without --config, the flags alone) with the given flags applied on top.
CaptureConfig MergeRecordArgs(const RecordArgs& a) {
  const auto given = [&](const char* flag) { return a.given(flag); };
  CaptureConfig c;
  if (!a.config.empty()) {
    c = LoadCaptureConfig(a.config);
    if (given("--camera") || given("--name"))
      throw std::runtime_error(fmt::format(
          "--camera/--name: {} lists the cameras (edit it, or record without --config)",
          a.config));
  } else {
    if (a.cameras.empty())
      throw std::runtime_error("record: give --config configs/capture/<rig>.yaml or --camera");
    if (!a.names.empty() && a.names.size() != a.cameras.size())
      throw std::runtime_error(fmt::format("--name given {} time(s) for {} camera(s)",
                                           a.names.size(), a.cameras.size()));
    c.recorder.trigger = TriggerMode::kSoftware;
    for (size_t i = 0; i < a.cameras.size(); ++i) {
      CaptureCameraConfig cam;
      cam.id = a.cameras[i];
      cam.name = a.names.empty() ? std::string() : a.names[i];
      c.cameras.push_back(cam);
    }
  }
  if (given("--trigger")) {
    const auto trigger = ParseTriggerMode(a.trigger);
    if (!trigger)
      throw std::runtime_error(
          fmt::format("--trigger '{}': expected software, free_run or hardware", a.trigger));
    c.recorder.trigger = *trigger;
  }
  if (given("--frames") && given("--seconds"))
    throw std::runtime_error("--frames and --seconds: give one (the length in groups or in s)");
  if (given("--frames")) {
    c.recorder.frames = a.frames;
    c.recorder.duration_s = 0.0;
  }
  if (given("--seconds")) {
    if (!(a.seconds > 0.0))
      throw std::runtime_error(fmt::format("--seconds {}: expected a duration > 0", a.seconds));
    c.recorder.frames = RecorderOptions::kUnlimitedFrames;
    c.recorder.duration_s = a.seconds;
  }
  if (given("--trigger-rate")) c.recorder.trigger_rate_hz = a.trigger_rate_hz;
  if (given("--ring-slots")) c.recorder.ring_slots = a.ring_slots;
  if (given("--timestamps")) c.recorder.timestamp_source = a.timestamps;
  if (given("--skip-incomplete")) c.recorder.write_incomplete = !a.skip_incomplete;
  if (given("--storage")) {
    const auto storage = ParseFrameStorage(a.storage);
    if (!storage)
      throw std::runtime_error(fmt::format("--storage '{}': expected raw or tiff", a.storage));
    c.recorder.storage = *storage;
  }
  for (CaptureCameraConfig& cam : c.cameras) {
    CameraSettings& s = cam.settings;
    s.trigger = c.recorder.trigger;
    if (given("--pixel-format")) s.pixel_format = a.settings.pixel_format;
    if (given("--width")) s.width = a.settings.width;
    if (given("--height")) s.height = a.settings.height;
    if (given("--offset-x")) s.offset_x = a.settings.offset_x;
    if (given("--offset-y")) s.offset_y = a.settings.offset_y;
    if (given("--exposure-us")) s.exposure_us = a.exposure_us;
    if (given("--gain")) s.gain = a.gain;
    if (given("--frame-rate")) s.frame_rate_hz = a.frame_rate_hz;
    if (given("--trigger-source")) s.trigger_source = a.trigger_source;
    if (given("--packet-size")) s.packet_size = a.settings.packet_size;
    if (given("--buffers")) s.num_buffers = a.settings.num_buffers;
  }
  const std::string problem = c.Check();
  if (!problem.empty())
    throw std::runtime_error(a.config.empty() ? problem : fmt::format("{}: {}", a.config, problem));
  return c;
}

void RunRecord(const RecordArgs& a) {
  const CaptureConfig config = MergeRecordArgs(a);
  std::vector<std::unique_ptr<Camera>> cameras;
  std::vector<Camera*> borrowed;
  std::vector<CameraSettings> actual;
  std::vector<std::string> names;
  for (size_t i = 0; i < config.cameras.size(); ++i) {
    const std::string& id = config.cameras[i].id;
    cameras.push_back(OpenCamera(id));
    const ConfigureResult r = cameras.back()->Configure(config.cameras[i].settings);
    const std::string summary = r.Summary();
    if (r.status == SettingStatus::kInvalid)
      throw std::runtime_error(fmt::format("camera '{}': {}", id, summary));
    if (r.status == SettingStatus::kAdjusted)
      for (size_t p = 0, q; p < summary.size(); p = q + 1) {
        q = summary.find('\n', p);
        if (q == std::string::npos) q = summary.size();
        spdlog::warn("camera '{}': {}", id, summary.substr(p, q - p));
      }
    spdlog::info("camera '{}': {} {} serial {} ({}), {}x{} {}", id,
                 cameras.back()->description().vendor, cameras.back()->description().model,
                 cameras.back()->description().serial, cameras.back()->description().protocol,
                 r.actual.width, r.actual.height, r.actual.pixel_format);
    borrowed.push_back(cameras.back().get());
    actual.push_back(r.actual);
    names.push_back(config.cameras[i].name.empty() ? fmt::format("cam{}", i)
                                                   : config.cameras[i].name);
  }

  RecorderOptions options = config.recorder;
  options.out_dir = a.out;
  options.camera_names = names;
  // recording.yaml's rate when the cameras report none: the first camera's asked free-run rate.
  if (config.cameras[0].settings.frame_rate_hz)
    options.nominal_frame_rate_hz = *config.cameras[0].settings.frame_rate_hz;
  // The status line goes to stderr every second; Ctrl-C finishes the frames in the rings.
  options.on_stats = [](const RecorderStats& s) {
    if (!s.finished) std::fprintf(stderr, "\r%s ", s.StatusLine().c_str());
  };
  Recorder live(borrowed, actual, options);
  std::signal(SIGINT, OnInterrupt);
  std::signal(SIGTERM, OnInterrupt);
  std::atomic<bool> done{false};
  std::thread watch([&] {
    while (!done) {
      if (g_interrupted) live.RequestStop();
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  });
  RecorderStats s;
  try {
    s = live.Run();
  } catch (...) {
    done = true;
    watch.join();
    throw;
  }
  done = true;
  watch.join();
  std::fprintf(stderr, "\n");
  for (const CameraRecordStats& c : s.cameras) {
    std::printf(
        "%s (%s): %lld written, %lld dropped (%lld ring overflows), %lld incomplete (%lld "
        "skipped), %lld duplicate ids, %lld trigger timeouts; %.1f fps, %.1f MB/s, ring high "
        "water %d/%d; stream: %llu completed, %llu failed, %llu underruns, %llu missing "
        "packets, %llu resent\n",
        c.name.c_str(), c.id.c_str(), (long long)c.frames_written, (long long)c.dropped,
        (long long)c.ring_overflows, (long long)c.frames_incomplete,
        (long long)c.incomplete_skipped, (long long)c.duplicates, (long long)c.trigger_timeouts,
        c.fps, c.mb_per_s, c.ring_high_water, c.ring_capacity,
        (unsigned long long)c.stream.completed, (unsigned long long)c.stream.failed,
        (unsigned long long)c.stream.underruns, (unsigned long long)c.stream.missing_packets,
        (unsigned long long)c.stream.resent_packets);
    if (c.first_group > 0 || c.before_start > 0 || c.regroups > 0 || c.unmatched > 0 ||
        c.off_schedule > 0)
      std::printf("%s: first frame in group %lld (groups before it lack this camera), %lld "
                  "frame(s) from before group 0 not written; timestamp matching: %lld regroups, "
                  "%lld unmatched frame(s) not written, %lld written flagged off schedule\n",
                  c.name.c_str(), (long long)c.first_group, (long long)c.before_start,
                  (long long)c.regroups, (long long)c.unmatched, (long long)c.off_schedule);
  }
  std::printf("wrote %s in %.2f s\n", a.out.c_str(), s.elapsed_s);
  if (!s.error.empty()) throw std::runtime_error(s.error);
}

struct ExportArgs {
  std::vector<std::string> sources;
  std::string out;
  std::string frames;                // "a:b"
  std::vector<std::string> cameras;  // recording cameras to export (default: all)
  std::vector<std::string> names;    // other sources: one folder name each (default cam0...)
  double fps = 0.0;
  int bit_depth = 0;
  std::string quantity = "intensity";
  std::string trigger_mode = "free_run";
};

// "a:b", "a:", ":b" -> [first, last) with last -1 for "to the end".
void ParseFrameRange(const std::string& text, int64_t* first, int64_t* last) {
  *first = 0;
  *last = -1;
  if (text.empty()) return;
  const auto bad = [&] {
    return std::runtime_error(fmt::format(
        "--frames '{}': expected first:last (frame indices, last excluded; either may be left "
        "out, e.g. 100:200 or 100:)",
        text));
  };
  const size_t colon = text.find(':');
  if (colon == std::string::npos || text.find(':', colon + 1) != std::string::npos) throw bad();
  const auto parse = [&](const std::string& s, int64_t* v) {
    if (s.empty()) return;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size() || *v < 0) throw bad();
  };
  parse(text.substr(0, colon), first);
  parse(text.substr(colon + 1), last);
  if (*last >= 0 && *last <= *first) throw bad();
}

void RunExport(const ExportArgs& a) {
  SourceOptions so;
  so.frame_rate_hz = a.fps;
  so.bit_depth = a.bit_depth;
  ExportOptions eo;
  eo.out_dir = a.out;
  ParseFrameRange(a.frames, &eo.first, &eo.last);
  eo.quantity = a.quantity;
  eo.trigger_mode = a.trigger_mode;

  std::vector<std::unique_ptr<FrameSource>> sources;
  std::error_code ec;
  const std::filesystem::path first(a.sources[0]);
  if (std::filesystem::exists(first / "recording.yaml", ec)) {
    if (a.sources.size() != 1)
      throw std::runtime_error(fmt::format(
          "{}: a recording is exported on its own (give one recording folder)", a.sources[0]));
    if (!a.names.empty())
      throw std::runtime_error("--name: a recording keeps its camera names (select with --camera)");
    std::vector<std::string> names = a.cameras;
    if (names.empty())
      for (const RecordingCamera& c : LoadRecordingInfo((first / "recording.yaml").string()).cameras)
        names.push_back(c.name);
    for (const std::string& n : names) {
      SourceOptions o = so;
      o.recording_camera = n;
      sources.push_back(OpenRecordingSource(a.sources[0], o));
    }
  } else {
    if (!a.cameras.empty())
      throw std::runtime_error(fmt::format(
          "--camera: {} is not a recording folder (use --name for the exported camera names)",
          a.sources[0]));
    if (!a.names.empty() && a.names.size() != a.sources.size())
      throw std::runtime_error(fmt::format("--name given {} time(s) for {} source(s)",
                                           a.names.size(), a.sources.size()));
    for (size_t i = 0; i < a.sources.size(); ++i) {
      SourceOptions o = so;
      o.camera_name = a.names.empty() ? fmt::format("cam{}", i) : a.names[i];
      if (const std::string p = o.Check(); !p.empty()) throw std::runtime_error(p);
      if (std::filesystem::exists(std::filesystem::path(a.sources[i]) / "recording.yaml", ec))
        throw std::runtime_error(fmt::format(
            "{}: a recording is exported on its own, not with other sources", a.sources[i]));
      sources.push_back(OpenFrameSource(a.sources[i], o));
    }
  }
  for (const auto& s : sources)
    spdlog::info("export: {}: {} frame(s), {}x{} {} ({} bit), {} fps", s->description(),
                 s->num_frames(), s->camera().width, s->camera().height, s->camera().pixel_format,
                 s->camera().bit_depth, s->frame_rate_hz());
  ProgressLine progress("export", "frames");
  eo.on_progress = [&](int64_t done, int64_t total) { progress.Update(int(done), int(total)); };
  const ExportResult r = ExportToRecording(std::move(sources), eo);
  const RecordingReader check(a.out);  // what recon reads it with
  std::string per_camera;
  for (int c = 0; c < check.num_cameras(); ++c)
    per_camera += fmt::format("{}{} {} frames", c ? ", " : "", check.info().cameras[c].name,
                              r.frames_per_camera[size_t(c)]);
  std::printf("wrote %s: %s\n", a.out.c_str(), per_camera.c_str());
}

}  // namespace

void RegisterCapture(CLI::App& app) {
  auto* cmd = app.add_subcommand("capture", "Record from cameras (Aravis, V4L2), inspect, export and recover recordings");
  cmd->require_subcommand(1);

  auto* list = cmd->add_subcommand("list", "List the cameras found, with their interfaces");
  auto include_fake = std::make_shared<bool>(false);
  list->add_flag("--fake", *include_fake, "also list Aravis's in-process fake camera");
  list->callback([include_fake] {
    const std::vector<CameraDescription> found = ListCameras(*include_fake);
    if (found.empty()) std::printf("no cameras found\n");
    for (const CameraDescription& d : found)
      std::printf("%s\t%s\tinterface %s\taddress %s\t%s %s serial %s\n", d.id.c_str(),
                  d.protocol.c_str(), d.interface.empty() ? "?" : d.interface.c_str(),
                  d.address.c_str(), d.vendor.c_str(), d.model.c_str(), d.serial.c_str());
  });

  auto* record = cmd->add_subcommand(
      "record",
      "Record frame groups from one or more cameras into a recording folder: the cameras and "
      "settings from a capture rig file (--config) or flags; a flag given overrides the file");
  auto a = std::make_shared<RecordArgs>();
  record->add_option("-c,--config", a->config,
                     "capture rig file, e.g. configs/capture/fake_gige.yaml (cameras by id with "
                     "their settings, trigger, length, ring, timestamps)");
  record->add_option("--camera", a->cameras,
                     "without --config: camera id (repeatable): an IPv4 address, an Aravis device "
                     "id, Fake_1, or a V4L2 device path such as /dev/video0 (free_run only)");
  record->add_option("--name", a->names,
                     "without --config: folder name per camera (repeatable; default cam0, cam1...)");
  record->add_option("-o,--out", a->out, "output recording folder (must not hold a recording)")
      ->required();
  record->add_option("--frames", a->frames, "frame groups to record (default 100)");
  record->add_option("--seconds", a->seconds, "record for this many seconds instead of --frames");
  record->add_option("--trigger", a->trigger, "software | free_run | hardware (default software)");
  record->add_option("--trigger-rate", a->trigger_rate_hz,
                     "software trigger: groups per second at most (0 = as fast as delivered); "
                     "hardware: the trigger box's rate, for recording.yaml");
  record->add_option("--trigger-source", a->trigger_source,
                     "hardware trigger input, GenICam TriggerSource (default Line1)");
  record->add_option("--pixel-format", a->settings.pixel_format,
                     "GenICam pixel format (default Mono8)");
  record->add_option("--width", a->settings.width, "ROI width (0 = sensor)");
  record->add_option("--height", a->settings.height, "ROI height (0 = sensor)");
  record->add_option("--offset-x", a->settings.offset_x, "ROI offset x");
  record->add_option("--offset-y", a->settings.offset_y, "ROI offset y");
  record->add_option("--exposure-us", a->exposure_us, "exposure time, microseconds (default: keep)");
  record->add_option("--gain", a->gain, "gain in the camera's unit (default: keep)");
  record->add_option("--frame-rate", a->frame_rate_hz, "free-run frame rate, Hz (default: keep)");
  record->add_option("--packet-size", a->settings.packet_size,
                     "GigE Vision packet size, bytes (0 = negotiated)");
  record->add_option("--buffers", a->settings.num_buffers, "backend buffers per camera (default 32)");
  record->add_option("--ring-slots", a->ring_slots,
                     "recorder ring slots per camera (0 = 0.5 s of frames, at least 16)");
  record->add_option("--timestamps", a->timestamps, "index timestamps: host | device (default host)");
  record->add_option("--storage", a->storage,
                     "raw (frames.raw per camera, fast; default) | tiff (a TIFF per frame); "
                     "`capture export` turns raw into TIFF");
  record->add_flag("--skip-incomplete", a->skip_incomplete,
                   "skip buffers with missing packets instead of writing them flagged");
  a->given = [record](const std::string& flag) { return record->count(flag) > 0; };
  record->callback([a] { RunRecord(*a); });

  auto* info = cmd->add_subcommand("info", "Summarize a recording: frames, drops, flags, sync");
  auto dir = std::make_shared<std::string>();
  info->add_option("dir", *dir, "recording folder")->required();
  info->callback([dir] {
    const RecordingReader reader(*dir);
    std::printf("%s", SummarizeRecording(reader).Format().c_str());
  });

  auto* exp = cmd->add_subcommand(
      "export",
      "Write a recording folder (TIFF per frame + index) from a recording, a Photron MRAW "
      "(.mraw/.cihx/.cih), a TIFF/PNG sequence (folder or glob) or a video file");
  auto e = std::make_shared<ExportArgs>();
  exp->add_option("source", e->sources,
                  "a recording folder; or one or more of: .mraw/.cihx/.cih, an image folder or "
                  "quoted glob, a video (one camera each, e.g. one MRAW per Photron camera)")
      ->required();
  exp->add_option("-o,--out", e->out, "output recording folder (must not hold a recording)")
      ->required();
  exp->add_option("--frames", e->frames,
                  "frame indices first:last, last excluded (e.g. 100:200, 100:, :50)");
  exp->add_option("--camera", e->cameras,
                  "recording source: camera to export (repeatable; default all)");
  exp->add_option("--name", e->names,
                  "other sources: camera folder name, one per source in order (default cam0, "
                  "cam1, ...)");
  exp->add_option("--fps", e->fps,
                  "frame rate, Hz: required for image sequences, overrides a video's");
  exp->add_option("--bit-depth", e->bit_depth,
                  "significant bits of 16-bit sequences/videos (default 16)");
  exp->add_option("--quantity", e->quantity,
                  "what pixels hold, for recording.yaml: intensity | optical_depth")
      ->capture_default_str();
  exp->add_option("--trigger-mode", e->trigger_mode,
                  "for recording.yaml: free_run | software | hardware | synthetic")
      ->capture_default_str();
  exp->callback([e] { RunExport(*e); });

  auto* rec = cmd->add_subcommand(
      "recover",
      "Make a cut-off recording readable: drop frames whose image is missing or corrupt, trim a "
      "damaged index line, remove leftover temporary files; report what was dropped");
  auto rdir = std::make_shared<std::string>();
  auto dry_run = std::make_shared<bool>(false);
  rec->add_option("dir", *rdir, "recording folder")->required();
  rec->add_flag("--dry-run", *dry_run, "report only, change nothing");
  rec->callback([rdir, dry_run] {
    RecoverOptions o;
    o.dry_run = *dry_run;
    std::printf("%s", RecoverRecording(*rdir, o).Format().c_str());
  });
}

}  // namespace tomofluid::cli
