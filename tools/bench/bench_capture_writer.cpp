// Writer throughput: frames through RecordingWriter to a folder, as the recorder's writer
// thread sends them when it is behind (groups of --group frames, each group one durability
// unit), with nothing else running. Prints one line:
//   storage raw 1024x1024 Mono8: 2000 frames in 1.52 s = 1316.3 fps, 1380.2 MB/s (pixels)
// MB = 1e6 bytes of pixels. The frames carry the fake camera's ramp (pixel (x, y) of frame n
// is (x + y + n) % 255), which LZW compresses well: the TIFF row is a best case for TIFF.
// tools/bench/capture_bench.sh --writer runs it beside `dd oflag=direct` of the same block size.
//
// Usage: bench_capture_writer --dir DIR [--width 1024] [--height 1024] [--frames 2000]
//                             [--group 32] [--storage raw|tiff]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/capture/recording.hpp"

using namespace tomofluid::capture;

int main(int argc, char** argv) {
  std::string dir, storage = "raw";
  int width = 1024, height = 1024, frames = 2000, group = 32;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--dir") dir = v;
    else if (k == "--width") width = std::atoi(v.c_str());
    else if (k == "--height") height = std::atoi(v.c_str());
    else if (k == "--frames") frames = std::atoi(v.c_str());
    else if (k == "--group") group = std::atoi(v.c_str());
    else if (k == "--storage") storage = v;
    else {
      std::fprintf(stderr, "bench_capture_writer: unknown option %s\n", k.c_str());
      return 2;
    }
  }
  const auto kind = ParseFrameStorage(storage);
  if (dir.empty() || !kind || width <= 0 || height <= 0 || frames <= 0 || group <= 0) {
    std::fprintf(stderr, "usage: bench_capture_writer --dir DIR [--width W] [--height H] "
                         "[--frames N] [--group G] [--storage raw|tiff]\n");
    return 2;
  }
  try {
    RecordingInfo info;
    info.frame_rate_hz = 100.0;
    info.trigger_mode = "free_run";
    info.cameras.push_back(RecordingCamera{"cam0", width, height, "Mono8", 8, "writer bench"});
    RecordingWriter writer(dir, info, *kind);
    // A ring of `group` aligned slots, as the recorder's.
    const size_t frame_bytes = size_t(width) * size_t(height);
    const size_t stride = (frame_bytes + kRawAlignment - 1) / kRawAlignment * kRawAlignment;
    std::vector<std::unique_ptr<uint8_t, void (*)(void*)>> slots;
    for (int i = 0; i < group; ++i) {
      slots.emplace_back(static_cast<uint8_t*>(std::aligned_alloc(kRawAlignment, stride)),
                         &std::free);
      uint8_t* p = slots.back().get();
      std::memset(p, 0, stride);
      for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x) p[size_t(y) * width + x] = uint8_t((x + y + i) % 255);
    }
    // The pattern is drawn once, outside the timing: the ring's slots are written as they are,
    // so the time is the writer's alone.
    const auto t0 = std::chrono::steady_clock::now();
    for (int first = 0; first < frames; first += group) {
      const int n = std::min(group, frames - first);
      std::vector<FrameRecord> records(static_cast<size_t>(n));
      std::vector<const uint8_t*> blocks;
      std::vector<cv::Mat> images;
      for (int i = 0; i < n; ++i) {
        const int f = first + i;
        uint8_t* p = slots[size_t(i)].get();
        records[size_t(i)].frame_index = f;
        records[size_t(i)].timestamp_ns = int64_t(f) * 10000000;
        blocks.push_back(p);
        images.emplace_back(height, width, CV_8UC1, p);
      }
      if (*kind == FrameStorage::kRawContainer)
        writer.WriteRawFrames(0, records, blocks);
      else
        writer.WriteFrames(0, records, images);
    }
    writer.Commit(0);  // the last frames' flush and index belong to the time
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("storage %s %dx%d Mono8: %d frames in %.2f s = %.1f fps, %.1f MB/s (pixels)\n",
                storage.c_str(), width, height, frames, s, frames / s,
                double(frames) * double(frame_bytes) / s / 1e6);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_capture_writer: %s\n", e.what());
    return 1;
  }
  return 0;
}
