// Board-guided completion (DetectOptions::complete_board): the board tags that the detector
// missed, found where the tags it did find say they must be. Private to calib.
#pragma once

#include <set>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/detect.hpp"

namespace tomofluid::calib::internal {

// Bilinear sample of an 8-bit image at mrcal pixel coordinates; NaN outside.
double Sample(const cv::Mat& gray, double x, double y);
// Whether every corner of `tag` is finite and at least margin_px inside the image.
bool InsideMargin(const cv::Mat& gray, const TagDetection& tag, double margin_px);

// What one tag's modules read in the image, against the board's print of that tag.
struct TagReading {
  bool readable = false;   // every sample inside the image and contrast enough to read bits
  int data_errors = 0;     // data modules read as the other colour
  int border_errors = 0;   // black-border modules read as white
  int ring_errors = 0;     // modules of the white ring just outside the square read as black
  double contrast = 0;     // (mean white data - mean black data) / (ring white - border black)
};
// Samples the modules of tag `tag.id` (Board::TagModules, from libapriltag's family) through
// the homography of its four corners, each module at 3 x 3 points over its central half, and
// a ring of modules just outside the black square (white on both layouts beside the sides).
// The bit threshold is half-way between the means of the modules printed white and those
// printed black: blur lowers single modules' contrast, not their order.
TagReading ReadTag(const cv::Mat& gray, const Board& board, const TagDetection& tag);
// Whether `reading` is the expected tag, strictly: a false tag is worse than a missed one.
bool Verified(const TagReading& reading, const Board& board);
// Which board tag, if any, the quadrilateral `quad` (four corners in either winding, from any
// corner) is: the first id not in `skip` whose print it reads as (Verified), with its corners
// put in Board's order. For the quads a detector found but could not decode.
bool DecodeQuad(const cv::Mat& gray, const Board& board, const Eigen::Vector2d quad[4],
                const std::set<int>& skip, TagDetection* tag);

// Adds to *tags (the board's tags found so far, refined; ids unique) every board tag not in
// *tags or `excluded` whose neighbours were found: its corners predicted by a homography from
// the nearest found tags' corners (within 1 tag, else 2: local, so that it holds on a fisheye),
// its modules read at the prediction and verified, its corners refined (options.corner_refiner;
// a tag the refiner cannot place is not added), verified again, and kept within
// options.edge_margin_px of the image border. Repeats until no tag is added. Returns the
// number added.
int CompleteBoard(const Board& board, const cv::Mat& gray, const DetectOptions& options,
                  const std::set<int>& excluded, std::vector<TagDetection>* tags);

}  // namespace tomofluid::calib::internal
