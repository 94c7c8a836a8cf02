#include "steps.hpp"

#include <algorithm>

#include <spdlog/spdlog.h>

#include "builtin_configs.hpp"
#include "progress.hpp"
#include "tomofluid/recon/config.hpp"
#include "tomofluid/synth/eval_pictures.hpp"

namespace tomofluid::cli {

synth::SynthSummary RunSynth(const synth::SynthOptions& options, const std::string& out_dir) {
  spdlog::info("synth: {}x{}x{} smoke, {} frames (+{} warm-up), {} rig, {} views -> {}",
               options.sim.nx, options.sim.ny, options.sim.nz, options.frames, options.skip_frames,
               options.rig, options.angles_deg.size(), out_dir);
  ProgressLine progress("synth", "frames");
  const synth::SynthSummary s = synth::Synthesize(
      options, out_dir, [&](int done, int total) { progress.Update(done, total); });
  spdlog::info("synth: simulated in {:.1f} s, rendered in {:.1f} s; max |div u| {:.3g} 1/s",
               s.simulate_s, s.render_s, s.max_divergence_per_s);
  return s;
}

recon::ReconSummary RunRecon(const recon::ReconInputs& inputs, const std::string& out_dir) {
  ProgressLine progress("recon", "frames");
  recon::ReconProgress callbacks;
  callbacks.on_frame = [&](int done, int total) { progress.Update(done, total); };
  const recon::ReconSummary s = recon::Reconstruct(inputs, out_dir, callbacks);
  // Under MPI a rank counts the frames it solved (the first rank: the run's).
  spdlog::info("recon: {} frame(s) in {:.2f} s ({:.3f} s/frame) -> {}", s.frames.size(),
               s.total_s, s.total_s / double(std::max<std::size_t>(s.frames.size(), 1)), out_dir);
  return s;
}

synth::EvalResult RunEval(const std::string& truth_dir, const std::string& recon_dir,
                          const synth::EvalOptions& options, const std::string& name,
                          const std::string& out_dir) {
  ProgressLine progress("eval", "steps");
  synth::EvalResult r = synth::Evaluate(truth_dir, recon_dir, options, name,
                                        [&](int done, int total) { progress.Update(done, total); });
  if (r.resampled)
    spdlog::info("eval: {} is on another grid than the truth; resampled onto the truth's grid "
                 "(trilinear) for every metric", recon_dir);
  synth::WriteEval(r, out_dir);
  synth::WriteEvalPictures(r, truth_dir, recon_dir, out_dir);
  return r;
}

recon::ReconConfig BuiltinBalancedConfig(const std::vector<std::string>& overrides) {
  return recon::ReconConfig::FromYamlText(kBalancedYaml, "<built-in balanced.yaml>", overrides);
}

}  // namespace tomofluid::cli
