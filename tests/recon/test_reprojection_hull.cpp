// The reprojection-consistency hull (visual_hull.hpp, ReprojectionHull; the paper's 3.1.4).
#include <algorithm>

#include <gtest/gtest.h>

#include "recon_scenes.hpp"
#include "tomofluid/recon/visual_hull.hpp"
#include "tomofluid/synth/phantoms.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

namespace tomofluid::recon {

using namespace tomofluid::synth;
namespace {

// Three captured views at 0/45/90 deg and two "novel" ones at 22.5 and 67.5 deg; a cloud of
// blobs as the volume. The captured views' hull holds ghost regions that the 22.5/67.5 deg
// renders of the volume do not cover: those are carved, the volume's support is kept.
TEST(ReprojectionHull, CarvesTheCapturedHullsGhostsAndKeepsTheSupport) {
  const Grid grid = Grid::Centred(24, 20, 24, 0.002);
  const std::vector<calib::CameraModel> cameras =
      OrthographicRing(grid, {0, 45, 90, 22.5, 67.5}, 1.0, true);
  const std::vector<calib::CameraModel> captured(cameras.begin(), cameras.begin() + 3);
  const std::vector<calib::CameraModel> novel(cameras.begin() + 3, cameras.end());
  const Volume x = BlobPhantom(grid, RandomBlobs(grid, 5, 7));
  const Projector projector(grid, cameras);
  std::vector<cv::Mat> silhouettes;
  for (int v = 0; v < 3; ++v) silhouettes.push_back(Silhouette(projector.Forward(x, v), {}));
  const std::vector<uint8_t> hull = VisualHull(grid, captured, silhouettes);

  // Interpolated masks that cover the whole image: the renders alone decide.
  std::vector<cv::Mat> full(2, cv::Mat(cameras[3].height, cameras[3].width, CV_8U, cv::Scalar(255)));
  const std::vector<uint8_t> refined = ReprojectionHull(projector, x, 3, novel, full, hull, {});
  std::size_t in_hull = 0, kept = 0;
  for (std::size_t i = 0; i < hull.size(); ++i) {
    EXPECT_TRUE(!refined[i] || hull[i]) << "voxel " << i << " is outside the hull it refines";
    if (x.data[i] > 0.02f * x.Max()) {
      EXPECT_TRUE(refined[i]) << "support voxel " << i << " carved";
    }
    in_hull += hull[i];
    kept += refined[i];
  }
  EXPECT_LT(kept, in_hull);  // three views' hull of five blobs has ghosts

  // The interpolated masks take part: empty masks carve every voxel the novel views see.
  std::vector<cv::Mat> empty(2, cv::Mat(cameras[3].height, cameras[3].width, CV_8U, cv::Scalar(0)));
  const std::vector<uint8_t> none = ReprojectionHull(projector, x, 3, novel, empty, hull, {});
  EXPECT_EQ(std::count(none.begin(), none.end(), 1), 0);
  // Mismatched inputs are refused.
  EXPECT_THROW(ReprojectionHull(projector, x, 4, novel, full, hull, {}), std::invalid_argument);
  EXPECT_THROW(ReprojectionHull(projector, x, 3, novel, {full[0]}, hull, {}), std::invalid_argument);
}

}  // namespace
}  // namespace tomofluid::recon
