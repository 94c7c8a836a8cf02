// tomofluid eval: compare a reconstruction with ground truth (PSNR/SSIM, Table-1 row, EPE).
#include <cstdio>

#include "commands.hpp"
#include "steps.hpp"

namespace tomofluid::cli {

void RegisterEval(CLI::App& app) {
  auto* cmd = app.add_subcommand("eval", "Evaluate a reconstruction against ground truth");
  struct Args {
    std::string truth, recon, out, name = "recon";
    synth::EvalOptions options;
  };
  auto args = std::make_shared<Args>();
  cmd->add_option("--truth", args->truth, "ground-truth volume folder (synth's truth/)")->required();
  cmd->add_option("--recon", args->recon, "reconstruction output folder")->required();
  cmd->add_option("-o,--out", args->out, "where eval.yaml and eval.csv go (default: --recon)");
  cmd->add_option("--name", args->name, "row label in the table")->capture_default_str();
  cmd->add_option("--angles", args->options.num_angles, "number of evaluation angles over 180°")->capture_default_str();
  cmd->add_option("--table-angles", args->options.table_angles_deg, "table columns, degrees")->delimiter(',');
  auto cache_mb = std::make_shared<double>(args->options.cache_budget_bytes / 1e6);
  cmd->add_option("--cache-mb", *cache_mb,
                  "truth projections kept from the data-range pass, MB: the frames beyond are "
                  "rendered again (0: every frame), so memory stays bounded whatever the length")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->callback([args, cache_mb] {
    args->options.cache_budget_bytes = *cache_mb * 1e6;
    const std::string out = args->out.empty() ? args->recon : args->out;
    const synth::EvalResult r = RunEval(args->truth, args->recon, args->options, args->name, out);
    std::printf("%s", synth::FormatTable({r.row}, args->options.table_angles_deg).c_str());
    std::printf("(PSNR dB / SSIM over %d frames; wrote %s/eval.yaml and eval.csv)\n", r.row.frames,
                out.c_str());
  });
}

}  // namespace tomofluid::cli
