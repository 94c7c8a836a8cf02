// The CLI's steps, shared by the single-job subcommands and the demo: each runs one library
// job with a progress line and log lines.
#pragma once

#include <string>

#include "tomofluid/synth/eval.hpp"
#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/synth/synth.hpp"

namespace tomofluid::cli {

synth::SynthSummary RunSynth(const synth::SynthOptions& options, const std::string& out_dir);
recon::ReconSummary RunRecon(const recon::ReconInputs& inputs, const std::string& out_dir);
synth::EvalResult RunEval(const std::string& truth_dir, const std::string& recon_dir,
                          const synth::EvalOptions& options, const std::string& name,
                          const std::string& out_dir);
// The built-in balanced preset (configs/recon/balanced.yaml, compiled in).
recon::ReconConfig BuiltinBalancedConfig(const std::vector<std::string>& overrides = {});

}  // namespace tomofluid::cli
