// Subcommands of the `tomofluid` CLI. Each Register* adds its subcommand to the app and binds
// a callback; the callbacks parse options into the library's option structs, call the
// library, and report. No algorithm lives here.
#pragma once

#include <CLI/CLI.hpp>

namespace tomofluid::cli {

void RegisterSynth(CLI::App& app);
void RegisterRecon(CLI::App& app);
void RegisterEval(CLI::App& app);
void RegisterDemo(CLI::App& app);
void RegisterRender(CLI::App& app);
void RegisterCapture(CLI::App& app);

// Shared by synth and demo.
struct SynthArgs;

}  // namespace tomofluid::cli
