// tomofluid render: projections of a reconstructed (or true) volume at chosen angles, as a
// labelled PNG (title, colour bar) and the values as 32-bit float TIFF.
#include <filesystem>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/pictures.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"
#include "tomofluid/recon/volume_sequence.hpp"

namespace tomofluid::cli {

void RegisterRender(CLI::App& app) {
  auto* cmd = app.add_subcommand("render", "Render orthographic projections of volumes at chosen angles");
  struct Args {
    std::string volumes, out = "render";
    std::vector<double> angles{0, 22.5, 45, 67.5, 90};
    int64_t frame = -1;
  };
  auto args = std::make_shared<Args>();
  cmd->add_option("--volumes", args->volumes, "volume folder (recon output or synth truth/)")->required();
  cmd->add_option("--angles", args->angles, "angles about y, degrees")->delimiter(',');
  cmd->add_option("--frame", args->frame, "frame index (-1: all)")->capture_default_str();
  cmd->add_option("-o,--out", args->out, "output folder")->capture_default_str();
  cmd->callback([args] {
    const recon::VolumeSequence seq = recon::VolumeSequence::Load(args->volumes);
    const recon::Projector renderer(seq.grid, synth::OrthographicRing(seq.grid, args->angles, 1.0, true));
    std::filesystem::create_directories(args->out);
    int written = 0;
    for (int64_t f : seq.frames) {
      if (args->frame >= 0 && f != args->frame) continue;
      const recon::Volume vol = seq.ReadDensity(args->volumes, f);
      for (int v = 0; v < renderer.num_views(); ++v) {
        const cv::Mat image = renderer.Forward(vol, v);
        const std::string base = fmt::format("{}/frame_{:06d}_angle_{:05.1f}", args->out, f, args->angles[v]);
        if (!cv::imwrite(base + ".tiff", image)) throw std::runtime_error(base + ".tiff: write failed");
        recon::WritePng(base + ".png",
                        recon::ViewImage(image, fmt::format("projection at {:.1f} deg", args->angles[v]), f).image);
        ++written;
      }
    }
    if (written == 0) throw std::runtime_error(fmt::format("{}: no frame {}", args->volumes, args->frame));
    spdlog::info("render: wrote {} image(s) to {}", written, args->out);
  });
}

}  // namespace tomofluid::cli
