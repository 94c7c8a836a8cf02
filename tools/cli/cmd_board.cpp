// tomofluid board: a printable calibration board (SVG at exact scale, optional PNG) from a board
// file.
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "tomofluid/calib/board.hpp"

namespace tomofluid::cli {

void RegisterBoard(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "board", "Write a printable calibration board (SVG in mm at exact scale, optional PNG)");
  struct Args {
    std::string board, out = "board.svg", png;
    double dpi = 300;
  };
  auto args = std::make_shared<Args>();
  cmd->add_option("--board", args->board, "board file (configs/boards/*.yaml)")->required();
  cmd->add_option("-o,--out", args->out, "SVG to write")->capture_default_str();
  cmd->add_option("--png", args->png, "also write this PNG (8-bit gray, area-sampled)");
  cmd->add_option("--dpi", args->dpi, "PNG resolution, dots per inch")->capture_default_str();
  cmd->callback([args] {
    const calib::Board board = calib::LoadBoard(args->board);
    const std::string svg = calib::BoardSvg(board);
    std::ofstream file(args->out, std::ios::binary | std::ios::trunc);
    file << svg;
    file.close();
    if (!file) throw std::runtime_error(fmt::format("{}: cannot write", args->out));
    const calib::BoardPage page = calib::BoardPageLayout(board);
    spdlog::info("board: wrote {} ({:.1f} x {:.1f} mm; {})", args->out, page.width_m * 1e3,
                 page.height_m * 1e3, board.Summary());
    if (!args->png.empty()) {
      const cv::Mat png = calib::BoardPng(board, args->dpi);
      if (!cv::imwrite(args->png, png)) {
        throw std::runtime_error(fmt::format("{}: cannot write", args->png));
      }
      spdlog::info("board: wrote {} ({} x {} px at {} dpi)", args->png, png.cols, png.rows,
                   args->dpi);
    }
  });
}

}  // namespace tomofluid::cli
