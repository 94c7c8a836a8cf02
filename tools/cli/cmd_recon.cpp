// tomofluid recon: reconstruct per-frame density volumes from a recording and a rig.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "steps.hpp"
#include "tomofluid/calib/rig.hpp"
#include "tomofluid/recon/ranks.hpp"

namespace tomofluid::cli {

void RegisterRecon(CLI::App& app) {
  auto* cmd = app.add_subcommand("recon", "Reconstruct density volumes from a recording");
  struct Args {
    std::string rig, recording, config, out = "recon-out";
    int64_t first = 0, count = -1;
    bool resume = false, overwrite = false;
    std::vector<std::string> set;
  };
  auto args = std::make_shared<Args>();
  cmd->add_option("--rig", args->rig, "rig file (rig.yaml)")->required();
  cmd->add_option("--recording", args->recording, "recording folder")->required();
  cmd->add_option("--config", args->config,
                  "recon config (configs/recon/{fast,balanced,best}.yaml); default: built-in balanced");
  cmd->add_option("--set", args->set,
                  "change one config key, SECTION.KEY=VALUE (repeatable), e.g. --set "
                  "velocity.enabled=true");
  cmd->add_option("-o,--out", args->out, "output folder")->capture_default_str();
  cmd->add_option("--first", args->first, "first frame index")->capture_default_str();
  cmd->add_option("--frames", args->count, "number of frames (-1: all)")->capture_default_str();
  cmd->add_flag("--resume", args->resume,
                "finish an interrupted run in --out: redo only the frames or windows its "
                "progress/ records lack (same rig, recording, config and frames)");
  cmd->add_flag("--overwrite", args->overwrite, "replace an earlier run in --out")
      ->excludes("--resume");
  cmd->callback([args] {
    // Under mpirun or srun: the ranks of the run, whose log lines name them.
    const recon::Ranks& ranks = recon::StartRanks();
    if (ranks.size > 1)
      spdlog::set_pattern(fmt::format("[%H:%M:%S] rank {} %^%l%$ %v", ranks.rank));
    recon::ReconInputs in;
    in.rig = calib::LoadRig(args->rig);
    in.rig_path = args->rig;
    in.recording_dir = args->recording;
    // A config file's missing keys keep the built-in balanced preset's values.
    const recon::ReconConfig balanced = BuiltinBalancedConfig();
    in.config = args->config.empty() ? BuiltinBalancedConfig(args->set)
                                     : recon::ReconConfig::Load(args->config, args->set, &balanced);
    in.config_path = args->config.empty() ? "<built-in balanced.yaml>" : args->config;
    for (const std::string& o : args->set) in.config_path += " --set " + o;
    in.first_frame = args->first;
    in.max_frames = args->count;
    in.resume = args->resume;
    in.overwrite = args->overwrite;
    RunRecon(in, args->out);
    if (ranks.rank == 0)  // the first rank writes the report
      spdlog::info("recon: wrote {0}/report.yaml, {0}/density/, {0}/png/", args->out);
  });
}

}  // namespace tomofluid::cli
