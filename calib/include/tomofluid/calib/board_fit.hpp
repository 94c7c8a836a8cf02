// What the images say about the board, without a camera model: the tagSpacing that best explains
// where the tags lie relative to each other, and per image the planar-homography residual of the
// corners. A board file that does not match the print (a wrong tagSpacing) is the most common
// user error behind a solve that drops many corners (issue 13). Conventions: board.hpp.
#pragma once

#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "tomofluid/calib/board.hpp"

namespace tomofluid::calib {

struct TagSpacingFit {
  int images = 0;     // images that had at least one pair of neighbouring tags
  int tag_pairs = 0;  // pairs of neighbouring tags (8-neighbourhood) that were measured
  // The fitted gap between tags / tag size (Kalibr's tagSpacing), the median over the pairs,
  // and the robust spread of one pair's estimate (1.4826 x median absolute deviation). NaN
  // when no pair was measured.
  double tag_spacing = NAN;
  double spread = NAN;
  // The standard error of tag_spacing (spread / sqrt(pairs), times 1.25 for the median).
  double StandardError() const;
};

// Fits tagSpacing from where the tags lie in each image. For every tag with all four corners,
// the homography from its own square (which does not depend on the spacing) to the image
// predicts its neighbours' corners in the tag's frame: a neighbour Δ = (Δcol, Δrow) away has
// its corner k at Δ (1 + spacing) + corner k of the unit square. Each neighbouring pair gives
// a least-squares (1 + spacing) from its four corners. Only neighbours are used, so lens
// distortion, which is nearly projective over two tags, biases little. `views`: the corners of
// each image (TagCorner, any order; tags with fewer than 4 corners are skipped). The board's own
// tag_spacing is not used (only its layout: tag_cols, first_id). tagSize in metres cannot be
// fitted from images alone: it only scales the board's distance.
TagSpacingFit FitTagSpacing(const Board& board, const std::vector<std::vector<TagCorner>>& views);

// One line when the fit disagrees with the board file, else empty: e.g. "the images fit
// tagSpacing 0.25 (+-0.003, 412 tag pairs in 8 images), the board file says 0.30: a board
// file that does not match the print biases every corner's board point; measure the print
// (the gap between two tags / a tag's black square) and fix tagSpacing". Disagreement: more
// than max(0.02, 4 standard errors) apart, with at least 4 pairs.
std::string TagSpacingMismatch(const Board& board, const TagSpacingFit& fit);

// The homography (plane x, y -> pixel) fitted to the point pairs by least squares over all
// of them (cv::findHomography, method 0: no RANSAC); nullopt for fewer than 4 pairs or no fit.
std::optional<Eigen::Matrix3d> FitHomography(const std::vector<Eigen::Vector2d>& plane,
                                             const std::vector<Eigen::Vector2d>& pixels);

// The homography (board x, y in metres -> pixel) fitted by least squares to `corners` and the
// RMS of its residual norms (sqrt(sum |r|^2 / n)), px. NaN for fewer than 4 corners. On a lens
// without distortion this is the detector's noise (and bias) plus any board-file mismatch.
double HomographyRms_px(const Board& board, const std::vector<TagCorner>& corners,
                        Eigen::Matrix3d* pixel_from_board = nullptr);

}  // namespace tomofluid::calib
