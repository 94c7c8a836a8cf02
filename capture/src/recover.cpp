#include "tomofluid/capture/recover.hpp"

#include <algorithm>
#include <filesystem>
#include <set>
#include <system_error>

#include <fmt/format.h>

#include "tomofluid/capture/durable_file.hpp"
#include "tomofluid/capture/file_text.hpp"
#include "tomofluid/capture/recording.hpp"

namespace tomofluid::capture {
namespace {

namespace fs = std::filesystem;

bool IsImageName(const std::string& name) {
  const std::string ext = fs::path(name).extension().string();
  return ext == ".tiff" || ext == ".tif" || ext == ".png";
}

}  // namespace

bool RecoveryReport::changed() const {
  for (const CameraRecovery& c : cameras)
    if (c.index_rewritten || !c.temp_files_removed.empty()) return true;
  return false;
}

std::string RecoveryReport::Format() const {
  std::string out;
  for (const CameraRecovery& c : cameras) {
    out += fmt::format("{}: {} frame(s) listed, {} kept, {} dropped\n", c.name, c.frames_listed,
                       c.frames_kept, c.dropped.size());
    if (!c.damaged_last_line.empty())
      out += fmt::format("  removed the damaged last index line: '{}'\n", c.damaged_last_line);
    for (const std::string& d : c.dropped) out += fmt::format("  dropped {}\n", d);
    for (const std::string& t : c.temp_files_removed)
      out += fmt::format("  {} leftover temporary file {}\n", dry_run ? "would remove" : "removed",
                         t);
    if (!c.unindexed_files.empty()) {
      out += fmt::format("  {} image file(s) not in the index (kept, not added):", 
                         c.unindexed_files.size());
      for (size_t i = 0; i < c.unindexed_files.size() && i < 5; ++i)
        out += " " + c.unindexed_files[i];
      if (c.unindexed_files.size() > 5) out += " ...";
      out += "\n";
    }
    if (c.index_rewritten)
      out += fmt::format("  index.csv {}\n", dry_run ? "would be rewritten (dry run)"
                                                     : "rewritten (original kept as index.csv.orig)");
  }
  out += changed() ? (dry_run ? fmt::format("{}: damaged; run without --dry-run to repair\n", dir)
                              : fmt::format("{}: recovered; every listed frame now reads\n", dir))
                   : fmt::format("{}: intact; nothing to do\n", dir);
  return out;
}

RecoveryReport RecoverRecording(const std::string& dir, const RecoverOptions& options) {
  const RecordingReader reader(dir);  // throws for what cannot be recovered
  RecoveryReport report;
  report.dir = dir;
  report.dry_run = options.dry_run;
  for (int c = 0; c < reader.num_cameras(); ++c) {
    const RecordingCamera& cam = reader.info().cameras[size_t(c)];
    const std::string cam_dir = (fs::path(dir) / cam.name).string();
    const std::string index_path = (fs::path(cam_dir) / "index.csv").string();
    CameraRecovery r;
    r.name = cam.name;
    const std::vector<FrameRecord>& frames = reader.frames(c);
    r.frames_listed = int64_t(frames.size());

    // What the reader silently dropped: the text after the last complete line it accepted.
    const std::string text = detail::ReadFileText(index_path);
    std::vector<FrameRecord> kept;
    bool gap = false;
    for (const FrameRecord& f : frames) {
      try {
        (void)reader.ReadFrame(c, f.frame_index);
      } catch (const std::exception& e) {
        // The reader's message starts with the path; keep only what follows it.
        std::string why = e.what();
        const std::string path = reader.FramePath(c, f);
        if (why.rfind(path + ": ", 0) == 0) why = why.substr(path.size() + 2);
        r.dropped.push_back(fmt::format("frame {} ({}): {}", f.frame_index, f.file, why));
        gap = true;
        continue;
      }
      FrameRecord k = f;
      if (gap) k.flags |= kFrameDropBefore;
      gap = false;
      kept.push_back(k);
    }
    r.frames_kept = int64_t(kept.size());
    const std::string original_lines = FormatIndex(frames, reader.is_container(c));
    const std::string rebuilt = FormatIndex(kept, reader.is_container(c));
    // Normalize CRLF of hand-edited files before comparing, as the reader tolerates it.
    std::string normalized;
    for (size_t i = 0; i < text.size(); ++i)
      if (!(text[i] == '\r' && i + 1 < text.size() && text[i + 1] == '\n')) normalized += text[i];
    if (normalized.size() > original_lines.size() &&
        normalized.compare(0, original_lines.size(), original_lines) == 0) {
      std::string tail = normalized.substr(original_lines.size());
      for (char& ch : tail)
        if (ch == '\0') ch = '?';
      while (!tail.empty() && tail.back() == '\n') tail.pop_back();
      r.damaged_last_line = tail.substr(0, 80);
    }
    r.index_rewritten = rebuilt != normalized;

    std::set<std::string> listed;
    for (const FrameRecord& f : frames) listed.insert(f.file);
    std::error_code ec;
    for (const fs::directory_entry& e : fs::directory_iterator(cam_dir, ec)) {
      const std::string name = e.path().filename().string();
      if (name.size() > 5 && name[0] == '.' && name.compare(name.size() - 4, 4, ".tmp") == 0) {
        r.temp_files_removed.push_back(name);
        if (!options.dry_run) fs::remove(e.path(), ec);
      } else if (name[0] != '.' && IsImageName(name) && !listed.count(name)) {
        r.unindexed_files.push_back(name);
      }
    }
    std::sort(r.temp_files_removed.begin(), r.temp_files_removed.end());
    std::sort(r.unindexed_files.begin(), r.unindexed_files.end());

    if (r.index_rewritten && !options.dry_run) {
      const std::string backup = index_path + ".orig";
      if (!fs::exists(backup, ec)) detail::WriteFileAtomic(backup, text);
      detail::WriteFileAtomic(index_path, rebuilt);
    }
    report.cameras.push_back(std::move(r));
  }
  return report;
}

}  // namespace tomofluid::capture
