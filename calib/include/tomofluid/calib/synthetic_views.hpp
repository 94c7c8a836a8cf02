// Synthetic board observations for the rig solve: the true projections of board corners through
// known cameras plus Gaussian noise, with what a detector would lose dropped (tags cut by the
// image edge, tags seen at grazing angles). Library code so that tests and benchmarks share it;
// rendered images with detection are board_render.hpp's.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/camera.hpp"
#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib {

struct SyntheticCornerOptions {
  // Gaussian noise added to each pixel coordinate, pixels. The refined detector measured
  // 0.02-0.03 px RMS on rendered boards (docs/calibration.md).
  double noise_sigma_px = 0.05;
  uint64_t seed = 1;
  // Tags with a corner closer than this to the image border are left out, as DetectBoard does.
  double edge_margin_px = 4.0;
  // Tags whose normal is further than this from the direction to the camera are left out (the
  // detector loses them, or finds them biased: issue 4).
  double max_incidence_deg = 70.0;
  // Empty if valid, else e.g. "SyntheticCornerOptions::noise_sigma_px = -1, expected >= 0".
  std::string Check() const;
};

// One RigView per (camera, board pose) with at least one tag in view, in pose-major order;
// view.time is the index into world_from_board, view.image is "<camera name>/<time, 3 digits>".
// Throws std::runtime_error for invalid options, board or cameras.
std::vector<RigView> SynthesizeCornerViews(const Board& board,
                                           const std::vector<CameraModel>& cameras,
                                           const std::vector<Pose>& world_from_board,
                                           const SyntheticCornerOptions& options = {});

}  // namespace tomofluid::calib
