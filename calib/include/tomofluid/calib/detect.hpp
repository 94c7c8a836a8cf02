// Board detection: tag corners in an image, each tagged (tag id, corner) -> board point, and
// mrcal's corners.vnl cache of them. Conventions: docs/calibration.md.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/board.hpp"

namespace tomofluid::calib {

// How DetectOptions::refine_corners re-locates a tag's corners (docs/calibration.md, "Corner
// refinement", measures each against exact truth on realistic renders).
enum class CornerRefiner {
  // A blurred-edge model fitted to the pixels along each side of the tag's black square (edge
  // position and direction, blur width, black and white levels varying along the side, a light
  // gradient across it), the corners where neighbouring sides meet. The corner region itself
  // is never sampled, so it is the same at our grid's L-corners and at Kalibr's X-junctions.
  // Where the fit refuses (e.g. a perfectly sharp print) the tag gets kEdgeBalance.
  kEdgeFit,
  // The earlier refiner: per profile across a side, where the white area balances between
  // black and white levels read at the profile's ends (at most 3 px out); lines through those,
  // intersected. Loses its levels once the blur reaches past 3 px (issue 13).
  kEdgeBalance,
  // OpenCV's cv::cornerSubPix (gradients orthogonal to the offset from the corner) in a window
  // of up to 1.5 modules: exact at a point-symmetric X-junction, biased at an L-corner.
  kCornerSubPix,
  // Kalibr's AprilGrid: kEdgeFit's corners, then each corner's X-junction (the tag's corner
  // touching a gap square) on the image smoothed by min(1 px, 0.15 module) (against
  // pixel-locking on sharp edges): where the edge fit measures a blur of 1 px or more, from
  // the two lines through it in a cross window along them (up to the next junction); on
  // sharper images by cv::cornerSubPix in a square window clear of the data bits. The two
  // straight edges through a junction make the blurred image point-symmetric about it, and
  // any monotone tone curve (a phone's gamma, a monitor's bloom, sharpening) keeps it so: the
  // junction stays where it is, where a blurred edge's position moves with the tone curve
  // (real photographs, issue 13: the edge fit put phone photographs' corners 0.1-0.3 px inside
  // the tags). Boards without X-junctions (apriltag_grid's L-corners) get kEdgeFit.
  kXJunction,
};

struct DetectOptions {
  // libapriltag (apriltag_grid boards): quads are found on an image decimated by this factor
  // (decoding stays at full resolution). On the rendered benchmark (docs/calibration.md) 1, 1.5
  // and 2 find the same tags with the same refined accuracy and 2 is ~2-3x faster; from 3 on,
  // small tags are lost. 1 is the default for the smallest tags.
  double quad_decimate = 1.0;
  // libapriltag: snap the quad's edges to the full-resolution gradients. Only acts when
  // quad_decimate > 1, where it removes most of the decimation's offset.
  bool refine_edges = true;
  // libapriltag: Gaussian blur (px) of the image used for quad segmentation; 0 = none.
  double quad_sigma = 0.0;
  // libapriltag: how many worker threads one detection uses.
  int threads = 1;
  // Tags with a corner closer than this to the image border are dropped: a tag cut by the edge
  // still decodes, with corners up to 16 px wrong (measured, issue 4). Except on Kalibr grids
  // with kXJunction: there such a tag keeps the corners whose X-junction window lies inside
  // the image, refined there (at least 2 of 4; BoardDetection::kept_at_edge), and gives up the
  // others (docs/calibration.md, "Detection").
  double edge_margin_px = 4.0;
  // Our sub-pixel refinement of every accepted tag (corner_refiner below): each side of the
  // outer black square is re-located and the corners are where neighbouring sides meet.
  // Measured on rendered boards against ground truth (docs/calibration.md, "Corner
  // refinement"): it lowers the RMS corner error of both detectors; a corner it would move too
  // far keeps the detector's value.
  bool refine_corners = true;
  // Which refinement. kXJunction: on real photographs of Kalibr grids the only one that agrees
  // with an independent detector (docs/BENCHMARKS.md, "Calibration on real photographs"); on
  // linear renders within issue 13's targets, a little noisier than kEdgeFit (0.040 against
  // 0.030 px RMS at blur 1.5 px), which it is on apriltag_grid boards.
  CornerRefiner corner_refiner = CornerRefiner::kXJunction;
  // With refine_corners: fit each side as a parabola across its chord instead of a straight
  // line, and put the corners where neighbouring parabolas meet. Lens distortion bends a tag's
  // sides (0.010-0.011 px RMS on the rendered tank rig); straight lines then leave a smooth
  // corner bias in every view that the board poses absorb and no solver removes. Measured on
  // that rig (docs/BENCHMARKS.md, "Tag sides chosen by the lens"): the solved rig's volume
  // reprojection error 0.0017 px instead of 0.0075, at ~1.4x the per-corner noise; without
  // distortion 0.0029 instead of 0.0005. Off here; `calib solve --sides auto` sets it per
  // camera from the solved lens's bend (side_bend.hpp).
  bool curved_sides = false;
  // OpenCV aruco (aprilgrid boards): sub-pixel corner refinement (cv::aruco
  // CORNER_REFINE_SUBPIX). Without it aruco's corners are fits to integer contour pixels.
  bool aruco_subpix = true;
  // Board-guided completion (with refine_corners): after the detector, every board tag it
  // missed whose neighbours it found is looked for where their corners put it (a local
  // homography from the nearest found tags), its modules read and compared with the board's
  // print of that tag (at most 2 of 36 data bits wrong, the black border black, contrast
  // enough), its corners refined and the modules read again; repeated until no tag is added.
  // aruco misses Kalibr tags whose borders blur into the gap squares (docs/BENCHMARKS.md,
  // "Board-guided completion"); a tag covered or absent reads wrong and is not added. Before
  // that, the quadrilaterals aruco found but could not decode are read the same way (at a blur
  // of 4 px it decodes no Kalibr tag, and these are then the only seeds).
  bool complete_board = true;
  // Empty if valid, else e.g. "DetectOptions::quad_decimate = 0.5, expected >= 1".
  std::string Check() const;
  // The options that change the corners, as one line ("rev 4 decimate 2 refine_edges 1 ...
  // sides curved ..."; threads left out), after the detectors' code revision: corners.vnl
  // records it, and DetectImages reuses a cache only when it matches.
  std::string CacheKey() const;
};

// The board seen in one image. `corners` holds the four corners of every accepted tag, pixel
// coordinates in mrcal's convention (the centre of the top-left pixel is (0, 0)).
struct BoardDetection {
  int width = 0, height = 0;       // image size
  std::vector<int> tag_ids;        // accepted tags, ascending
  // 4 per accepted tag, in tag_ids order, corners 0..3 (at least 2 for one of kept_at_edge; a
  // chessboard: every inner corner or none, (index, 0) in index order, and tag_ids lists the
  // indices).
  std::vector<TagCorner> corners;
  int dropped_at_edge = 0;         // tags dropped by edge_margin_px
  // Of tag_ids: tags within edge_margin_px of the border kept without the corners whose
  // refinement window leaves the image (DetectOptions::edge_margin_px).
  int kept_at_edge = 0;
  int dropped_other = 0;           // tags not on the board, or seen twice
  int completed = 0;               // of tag_ids, found by DetectOptions::complete_board
};

// One decoded tag, before any board logic: id and corners 0..3 (Board's order), mrcal pixels.
struct TagDetection {
  int id = 0;
  Eigen::Vector2d corner[4];
};
// Every tag36h11 tag libapriltag finds in an 8-bit gray image (ids may repeat), corners shifted
// by -0.5 px into mrcal's pixel convention. Throws like DetectBoard.
std::vector<TagDetection> DetectAprilTags(const cv::Mat& gray, const DetectOptions& options = {});

// DetectOptions::refine_corners on one tag whose outer black square is modules_per_tag modules
// across with a black border of border_modules (standard tag36h11: 8 and 1; Kalibr's: 10 and
// 2). Leaves the corners unchanged when a side cannot be re-located (too small, no contrast,
// off the image) or a corner would move by more than 1.5 px; returns whether it refined.
// `curved_sides`: DetectOptions::curved_sides.
bool RefineTagCorners(const cv::Mat& gray, int modules_per_tag, int border_modules,
                      TagDetection* tag, bool curved_sides = false);

// What a refiner needs to know of the print around a tag's black square, in modules: its side,
// its black border, and the white beyond it (our grid: the 4-module margin of the outer tags;
// Kalibr's: the gap, tagSpacing x 10). x_junctions: a black square touches each tag corner
// (Kalibr's AprilGrid).
struct TagLayout {
  int modules_per_tag = 8;
  int border_modules = 1;
  double white_modules = 4.0;
  bool x_junctions = false;
};
TagLayout TagLayoutOf(const Board& board);

// DetectOptions::refine_corners with any CornerRefiner (kEdgeBalance is RefineTagCorners
// above). `modules`: the tag's printed modules (Board::TagModules; may be null): kEdgeFit then
// models the data modules next to the black border too, so that a blur reaching past the
// border does not move the edges. Leaves the corners unchanged and returns false when a side
// (or corner) cannot be re-located or a corner would move by more than max(1.5 px, half a
// module).
bool RefineTagCornersWith(const cv::Mat& gray, const TagLayout& layout, CornerRefiner refiner,
                          bool curved_sides, TagDetection* tag,
                          const std::vector<uint8_t>* modules = nullptr);

// Detects `board` in an 8-bit gray image (libapriltag for apriltag_grid, OpenCV aruco with
// DICT_APRILTAG_36h11 and markerBorderBits = 2 for aprilgrid, mrgingham for chessboards:
// DetectChessboard with its default options and edge_margin_px, chessboard.hpp). Thread-safe (each call makes its
// own detector). Throws std::runtime_error for invalid options or a board/image it cannot use
// (not CV_8UC1, empty).
BoardDetection DetectBoard(const Board& board, const cv::Mat& gray, const DetectOptions& options = {});

// ---------------------------------------------------------------------------------------------
// corners.vnl: mrcal's corner file. A legend line "# filename x y level", then for each image
// either board.NumCorners() rows in Board::CornerIndex order (mrcal's object-point order) or one
// row "filename - - -" when no tag was found. Corners not seen are written "nan nan -" (mrcal's
// tools seed partial boards wrongly from "- - -" rows, issue 4); seen corners have level 0
// (weight 1). A comment "## board: <Board::Summary()>" names the board the rows belong to, and
// "## detector: <DetectOptions::CacheKey()>" the options that found them (absent in files that
// mrcal's tools or older versions wrote).

struct ImageCorners {
  std::string filename;  // as given to DetectImages, also mrcal's key
  BoardDetection detection;  // width/height 0 when read back from a file
};

// `detector`: the "## detector:" line's text (none if empty).
void WriteCornersVnl(const Board& board, const std::vector<ImageCorners>& images,
                     const std::string& path, const std::string& detector = "");
// Reads a corners.vnl written for `board`. Throws std::runtime_error naming the file and line
// for a file of another board, a malformed row, or an image with the wrong number of rows.
// `detector` (if given) gets the "## detector:" line's text, empty without one.
std::vector<ImageCorners> ReadCornersVnl(const Board& board, const std::string& path,
                                         std::string* detector = nullptr);

struct DetectRunSummary {
  int images = 0;
  int cached = 0;             // taken from an existing corners.vnl
  int with_board = 0;         // images with at least one accepted tag
  long corners = 0;           // accepted corners over all images
  long dropped_at_edge = 0;   // tags
};

// Detects the board in every image, reusing the rows of `corners_vnl` if it exists and was
// written for the same board (a file for another board is ignored with a warning) by the same
// options (DetectOptions::CacheKey; other options detect every image again), then writes
// `corners_vnl` with all images in the given order. `progress(done, total, filename)` is called
// after each image (may be empty). Throws std::runtime_error naming an image that cannot be
// read; images detected before it are saved first.
std::vector<ImageCorners> DetectImages(
    const Board& board, const std::vector<std::string>& image_paths, const std::string& corners_vnl,
    const DetectOptions& options,
    const std::function<void(int, int, const std::string&)>& progress, DetectRunSummary* summary);

}  // namespace tomofluid::calib
