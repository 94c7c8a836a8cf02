#include "pipeline/progress.hpp"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include "io/report_yaml.hpp"
#include "tomofluid/capture/durable_file.hpp"
#include "tomofluid/capture/file_text.hpp"
#include "tomofluid/recon/volume_io.hpp"

namespace tomofluid::recon::pipeline {

namespace fs = std::filesystem;

namespace {

// Outputs of a run in out_dir (what --overwrite removes).
const char* const kOutputs[] = {"density", "velocity", "png", "inputs", "progress",
                                "report.yaml", "volumes.yaml"};

}  // namespace

RunProgress::RunProgress(std::string out_dir, const std::string& plan, bool resume,
                         bool overwrite)
    : dir_(out_dir + "/progress") {
  bool earlier = fs::exists(out_dir + "/report.yaml") || fs::exists(dir_);
  if (earlier && overwrite) {  // then a fresh run, even with resume
    for (const char* name : kOutputs) fs::remove_all(out_dir + "/" + name);
    earlier = false;
  } else if (earlier && !resume) {
    throw std::runtime_error(fmt::format(
        "{}: holds an earlier reconstruction (report.yaml or progress/); --resume finishes it, "
        "--overwrite replaces it", out_dir));
  }
  if (!resume || !earlier) {
    if (resume) spdlog::info("recon: nothing to resume in {}: a fresh run", out_dir);
    fs::create_directories(dir_);
    capture::detail::WriteFileAtomic(dir_ + "/run.yaml", plan);
    return;
  }
  const std::string plan_path = dir_ + "/run.yaml";
  if (!fs::exists(plan_path))
    throw std::runtime_error(fmt::format(
        "{}: missing: the run there kept no progress records to resume (--overwrite replaces it)",
        plan_path));
  if (capture::detail::ReadFileText(plan_path) != plan)
    throw std::runtime_error(fmt::format(
        "{}: the run there had another config, rig, recording or frame range; resume it with the "
        "same ones, or --overwrite", plan_path));
  Reload();
  // A window's shared solves are removed just after its record: a run killed between the two
  // left them behind, and no later window reads them.
  for (std::size_t k = 0; k < recorded_.size(); ++k)
    if (recorded_[k]) RemoveShared(k);
  spdlog::info("recon: resuming {}: {} unit(s) of work done, {} frame(s)", out_dir,
               std::count(recorded_.begin(), recorded_.end(), true), frames_.size());
}

RunProgress::RunProgress(std::string out_dir, Follower) : dir_(out_dir + "/progress") { Reload(); }

void RunProgress::Reload() {
  units_done_ = 0;
  recorded_.clear();
  frames_.clear();
  windows_.clear();
  kept_first_solves_.clear();
  std::size_t units = 0;  // one past the highest recorded unit
  for (const fs::directory_entry& e : fs::directory_iterator(dir_)) {
    const std::string name = e.path().filename().string();
    if (name.size() == 16 && name.compare(0, 5, "unit_") == 0 &&
        name.compare(11, 5, ".yaml") == 0)
      units = std::max(units, std::size_t(std::stoul(name.substr(5, 6))) + 1);
  }
  recorded_.assign(units, false);
  for (std::size_t k = 0; k < units; ++k) {
    const std::string path = Path("unit", k, "yaml");
    if (!fs::exists(path)) continue;
    recorded_[k] = true;
    if (units_done_ == k) ++units_done_;
    const YAML::Node unit = YAML::LoadFile(path);
    for (const YAML::Node& f : unit["frames"]) {
      FrameReport fr = detail::FrameFromYaml(f);
      if (!frames_.empty() && frames_.back().frame_index == fr.frame_index) frames_.back() = fr;
      else frames_.push_back(fr);
    }
    if (unit["window"]) windows_.push_back(detail::WindowFromYaml(unit["window"]));
    kept_first_solves_.clear();
    for (const YAML::Node& f : unit["first_solves"]) kept_first_solves_.push_back(f.as<int64_t>());
  }
}

std::string RunProgress::Path(const char* kind, std::size_t n, const char* ext) const {
  return fmt::format("{}/{}_{:06d}.{}", dir_, kind, n, ext);
}

Volume RunProgress::FirstSolve(int64_t frame, const Grid& grid) const {
  if (std::find(kept_first_solves_.begin(), kept_first_solves_.end(), frame) ==
      kept_first_solves_.end())
    throw std::runtime_error(fmt::format(
        "{}: the last recorded unit kept no per-frame solve of frame {}", dir_, frame));
  return ReadNpy(Path("first_solve", std::size_t(frame), "npy"), grid);
}

std::string RunProgress::SharedDir(std::size_t window) const {
  return fmt::format("{}/shared_{:06d}", dir_, window);
}

void RunProgress::WriteShared(std::size_t window, int64_t frame, const Volume& volume) const {
  const std::string path = fmt::format("{}/frame_{:06d}.npy", SharedDir(window), frame);
  fs::create_directories(SharedDir(window));
  WriteNpy(path + ".tmp", volume);
  fs::rename(path + ".tmp", path);
}

Volume RunProgress::ReadShared(std::size_t window, int64_t frame, const Grid& grid) const {
  const std::string path = fmt::format("{}/frame_{:06d}.npy", SharedDir(window), frame);
  if (!fs::exists(path))
    throw std::runtime_error(fmt::format(
        "{}: missing: the per-frame solve that window {} shares with the window before it "
        "(the progress records were changed by hand?)", path, window));
  return ReadNpy(path, grid);
}

void RunProgress::RemoveShared(std::size_t window) const { fs::remove_all(SharedDir(window)); }

void RunProgress::Record(std::size_t unit, const std::vector<FrameReport>& frames,
                         const WindowReport* window,
                         const std::vector<std::pair<int64_t, const Volume*>>& first_solves) {
  // The shared solves first, then the record that points at them: a crash between the two
  // leaves the unit unrecorded, and the old record's solves are kept until the new one exists.
  std::vector<int64_t> kept;
  for (const auto& [frame, volume] : first_solves) {
    const std::string path = Path("first_solve", std::size_t(frame), "npy");
    WriteNpy(path + ".tmp", *volume);
    fs::rename(path + ".tmp", path);
    kept.push_back(frame);
  }
  // Everything the unit wrote (its frames' files, the solves above) reaches the disk before the
  // record that says it is done.
  if (const int e = capture::detail::SyncFileSystemOf(dir_); e != 0)
    throw std::runtime_error(fmt::format("{}: sync failed ({})", dir_, std::strerror(e)));
  YAML::Emitter out;
  out.SetDoublePrecision(17);  // the final report.yaml is written from these numbers
  out << YAML::BeginMap << YAML::Key << "frames" << YAML::Value << YAML::BeginSeq;
  for (const FrameReport& fr : frames) detail::EmitFrame(out, fr);
  out << YAML::EndSeq;
  if (window) {
    out << YAML::Key << "window" << YAML::Value;
    detail::EmitWindow(out, *window, true);
  }
  out << YAML::Key << "first_solves" << YAML::Value << YAML::Flow << kept << YAML::EndMap;
  capture::detail::WriteFileAtomic(Path("unit", unit, "yaml"), std::string(out.c_str()) + "\n");
  if (recorded_.size() <= unit) recorded_.resize(unit + 1, false);
  recorded_[unit] = true;
  while (units_done_ < recorded_.size() && recorded_[units_done_]) ++units_done_;
  for (int64_t f : kept_first_solves_)
    if (std::find(kept.begin(), kept.end(), f) == kept.end())
      fs::remove(Path("first_solve", std::size_t(f), "npy"));
  kept_first_solves_ = std::move(kept);
}

}  // namespace tomofluid::recon::pipeline
