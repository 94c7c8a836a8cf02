// tomofluid: one executable, one subcommand per job. Errors are printed as one line and give
// a non-zero exit status.
#include <cstdio>
#include <exception>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "tomofluid/recon/ranks.hpp"

namespace tomofluid::cli {
// Calibration subcommands (cmd_board.cpp, cmd_calib.cpp).
void RegisterBoard(CLI::App& app);
void RegisterCalib(CLI::App& app);
}  // namespace tomofluid::cli

int main(int argc, char** argv) {
  CLI::App app{"TomoFluid: 4D tomography of fluids from a few synchronized cameras"};
  app.require_subcommand(1);
  bool verbose = false, quiet = false;
  app.add_flag("-v,--verbose", verbose, "debug logging");
  app.add_flag("-q,--quiet", quiet, "warnings and errors only");
  app.set_version_flag("--version", "tomofluid 0.1.0");
  tomofluid::cli::RegisterSynth(app);
  tomofluid::cli::RegisterRecon(app);
  tomofluid::cli::RegisterEval(app);
  tomofluid::cli::RegisterRender(app);
  tomofluid::cli::RegisterDemo(app);
  tomofluid::cli::RegisterCapture(app);
  tomofluid::cli::RegisterBoard(app);
  tomofluid::cli::RegisterCalib(app);
  app.parse_complete_callback([&] {
    spdlog::set_pattern("[%H:%M:%S] %^%l%$ %v");
    spdlog::set_level(verbose ? spdlog::level::debug : quiet ? spdlog::level::warn : spdlog::level::info);
  });
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    tomofluid::recon::StopRanks(false);
    return app.exit(e);
  } catch (const std::exception& e) {
    // Under mpirun or srun (`recon`) the line names the rank, and MPI_Abort stops the other
    // ranks, which may wait for this one.
    const tomofluid::recon::Ranks* ranks = tomofluid::recon::StartedRanks();
    if (ranks && ranks->size > 1)
      std::fprintf(stderr, "tomofluid: rank %d: error: %s\n", ranks->rank, e.what());
    else
      std::fprintf(stderr, "tomofluid: error: %s\n", e.what());
    tomofluid::recon::StopRanks(true);
    return 1;
  }
  tomofluid::recon::StopRanks(false);
  return 0;
}
