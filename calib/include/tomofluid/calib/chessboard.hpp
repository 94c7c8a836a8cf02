// Chessboards (BoardType::kChessboard) through mrgingham, mrcal's own chessboard detector: the
// detection that DetectBoard dispatches to, and rendered chessboard views with their exact
// corners for the tests and benchmarks. Conventions: board.hpp (a chessboard's points are its
// inner corners, (tag_id = grid index, corner = 0)); docs/calibration.md, "Chessboards".
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/board_render.hpp"
#include "tomofluid/calib/detect.hpp"

namespace tomofluid::calib {

// The preprocessing and search of the `mrgingham` tool, whose defaults these are (its library
// call does none of the preprocessing itself).
struct ChessboardDetectOptions {
  // Stretch the image to 0..255, then CLAHE with clip limit 8 (mrgingham's tool): evens out
  // uneven lighting, which most real images have.
  bool clahe = true;
  // With clahe: where the equalised image shows no board, search the image as it is (no
  // CLAHE, the same blur) before giving up. CLAHE's local contrast stretch lifts the texture of
  // the dark and bright surroundings to the squares' contrast: on the Raspberry Pi camera's
  // photographs of a printed 7 x 7 board (tests/data/chessboard-photos/picam-640) mrgingham
  // with CLAHE finds 4 of the 25 upstream boards (1 of the 13 vendored), without it all 25;
  // boards found with CLAHE keep their corners (docs/BENCHMARKS.md, "Chessboard photographs").
  bool retry_without_clahe = true;
  // Box blur of (2 r + 1)^2 pixels after CLAHE (which amplifies noise); 0: none.
  int blur_radius_px = 1;
  // Image pyramid level to search: 0 = full resolution, l > 0 = downsampled by 2^l, -1 = try
  // several levels, coarse first, and take the first that finds the grid.
  int pyramid_level = -1;
  // Re-locate every corner at the finer levels (mrgingham's refinement; off: corners keep the
  // level they were found at, up to 2^l px of quantisation).
  bool refine = true;
  // Then move each corner to the X-junction of the grid's two lines through it, found by a
  // cross window along them (the Kalibr junctions' CrossSubPix; docs/calibration.md,
  // "Chessboards"); off: mrgingham's corners. On the rendered boards with exact truth: 0.080 ->
  // 0.014 px RMS (docs/BENCHMARKS.md, "The cross window at chessboard corners").
  bool cross_window = true;
  // Where mrgingham finds no board (with its CLAHE retry): OpenCV's findChessboardCornersSB
  // (NORMALIZE_IMAGE | EXHAUSTIVE | ACCURACY) on the image as it is, its corners labelled as
  // mrgingham's are and then refined as they are (cross_window). mrgingham loses boards seen
  // steeply: of the LifeCam's 7 vendored photographs it misses img10 (tilted, half the board
  // foreshortened), which OpenCV finds (docs/BENCHMARKS.md, "Chessboard photographs").
  bool opencv_fallback = true;
  // Empty if valid, else e.g. "ChessboardDetectOptions::blur_radius_px = -1, expected >= 0".
  std::string Check() const;
};

// One N x N chessboard (board.IsChessboard(), N = board.corner_cols) in an 8-bit gray image, by
// mrgingham::find_chessboard_from_image_array (else opencv_fallback). mrgingham reports all N^2
// inner corners or none, ordered from the image's top-left: along the grid edge that is topmost
// and most horizontal, left to right, then row by row downwards. Each becomes the board point of
// an upright board:
// mrgingham row r, column c -> ix = c, iy = N - 1 - r (board y up the print), so the assignment
// is right when the print is seen from its front with less than 45 deg of roll; a square
// chessboard rolled further (or seen mirrored) is indistinguishable from one with other labels
// and gets them. Pixels in mrcal's convention (mrgingham's own: pixel centres at integers).
// Corners nearer than edge_margin_px to the image border drop the whole board (counted in
// dropped_at_edge). Thread-safe. Throws std::runtime_error for an invalid board or options, or
// an image that is not CV_8UC1.
BoardDetection DetectChessboard(const Board& board, const cv::Mat& gray,
                                const ChessboardDetectOptions& options = {},
                                double edge_margin_px = 0.0);

// The true pixel (CameraModel::Project) of every inner corner of a chessboard at pose
// world_from_board that lands in [0, width - 1] x [0, height - 1] with the print facing the
// camera, as (grid index, 0) TagCorners in index order.
std::vector<TagCorner> TrueChessboardCorners(const Board& board, const CameraModel& camera,
                                             const Pose& world_from_board);

// A rendered view of a chessboard: RenderBoard's image (exact area coverage of the squares, any
// lens) with TrueChessboardCorners as its corners. `rays` must be ComputeRays(camera, 1). Throws
// std::runtime_error like RenderBoard, or for a board that is not a chessboard.
RenderedBoard RenderChessboard(const Board& board, const CameraModel& camera,
                               const RayBundle& rays, const Pose& world_from_board,
                               const BoardRenderOptions& options = {});

}  // namespace tomofluid::calib
