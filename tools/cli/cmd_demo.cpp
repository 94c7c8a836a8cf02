// tomofluid demo: the whole pipeline on an embedded default, no arguments needed.
#include <chrono>
#include <cstdio>
#include <filesystem>

#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "steps.hpp"
#include "tomofluid/calib/rig.hpp"

namespace tomofluid::cli {

void RegisterDemo(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "demo", "Simulate a small plume, render 3 views, reconstruct (balanced), evaluate");
  struct Args {
    std::string out = "tomofluid-demo";
    int frames = 8;
  };
  auto args = std::make_shared<Args>();
  cmd->add_option("-o,--out", args->out, "output folder")->capture_default_str();
  cmd->add_option("--frames", args->frames, "frames to simulate and reconstruct")->capture_default_str();
  cmd->callback([args] {
    namespace fs = std::filesystem;
    const auto t0 = std::chrono::steady_clock::now();
    const std::string out = args->out;
    if (fs::exists(out + "/synth/recording/recording.yaml")) {
      spdlog::info("demo: replacing the previous demo in {}", out);
      fs::remove_all(out);
    }
    synth::SynthOptions synth;
    synth.sim = synth::SmokeSimOptions::Small();
    synth.frames = args->frames;
    synth.skip_frames = 16;  // 0.4 s of plume rise before the first frame
    synth.angles_deg = {0.0, 45.0, 90.0};
    RunSynth(synth, out + "/synth");

    recon::ReconInputs in;
    in.rig_path = out + "/synth/rig.yaml";
    in.rig = calib::LoadRig(in.rig_path);
    in.recording_dir = out + "/synth/recording";
    in.config = BuiltinBalancedConfig();
    in.config_path = "<built-in balanced.yaml>";
    in.overwrite = true;  // the demo's own folder: a second demo replaces the first
    const recon::ReconSummary rs = RunRecon(in, out + "/recon");

    const synth::EvalOptions eval_options;
    synth::EvalResult ev = RunEval(out + "/synth/truth", out + "/recon", eval_options,
                                   "TomoFluid", out + "/recon");
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("\nTable 1 (PSNR dB / SSIM), %d frames, 3 views at 0/45/90 deg, %d evaluation angles:\n%s",
                ev.row.frames, eval_options.num_angles,
                synth::FormatTable({ev.row}, eval_options.table_angles_deg).c_str());
    std::printf("\nrecon: %.3f s/frame; whole demo: %.1f s\n", rs.total_s / rs.frames.size(), seconds);
    const char* o = out.c_str();
    std::printf("Look at:\n"
                "  %s/recon/eval-png/   truth | reconstruction | difference, slices and a projection\n"
                "  %s/recon/eval-psnr.png  PSNR per frame\n"
                "  %s/recon/png/        slices, measured-vs-reprojected views, convergence.png\n"
                "  %s/recon/density/    volumes (.npy, .vdb)\n  %s/recon/eval.yaml   metrics per frame\n"
                "  %s/synth/            rig.yaml, recording/, truth/\n",
                o, o, o, o, o, o);
  });
}

}  // namespace tomofluid::cli
