// The pictures a scientist reads: panels where the layout says, oriented as the axes say, the
// colour bar spanning the scale, differences white where volumes agree, plots of the sizes
// asked for.
#include "tomofluid/recon/pictures.hpp"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/recon_output.hpp"
#include "tomofluid/synth/eval_pictures.hpp"
#include "tomofluid/synth/synthetic_rig.hpp"

namespace tomofluid::recon {
namespace {

cv::Vec3b Inferno(int level) {
  cv::Mat grey(1, 1, CV_8U, cv::Scalar(level)), colour;
  cv::applyColorMap(grey, colour, cv::COLORMAP_INFERNO);
  return colour.at<cv::Vec3b>(0, 0);
}

// The colour at the middle of value pixel (col, row) of a figure's panel.
cv::Vec3b At(const Figure& fig, int panel, int col, int row) {
  const cv::Rect& p = fig.panels[panel];
  return fig.image.at<cv::Vec3b>(p.y + row * fig.factor + fig.factor / 2,
                                 p.x + col * fig.factor + fig.factor / 2);
}

bool AllPixels(const cv::Mat& image, const cv::Vec3b& colour) {
  for (int r = 0; r < image.rows; ++r)
    for (int c = 0; c < image.cols; ++c)
      if (image.at<cv::Vec3b>(r, c) != colour) return false;
  return true;
}

int DarkPixels(const cv::Mat& image) {
  int n = 0;
  for (int r = 0; r < image.rows; ++r)
    for (int c = 0; c < image.cols; ++c)
      if (image.at<cv::Vec3b>(r, c)[1] < 128) ++n;
  return n;
}

// One bright voxel near the top left of the xy slice: the slices cut through it (it is the
// centre of density), so each panel shows it once, where its axes put it.
Volume OneVoxel(int ix, int iy, int iz, float value) {
  Volume v(Grid::Centred(12, 20, 8, 0.005));
  v.at(ix, iy, iz) = value;
  return v;
}

TEST(Pictures, SlicesArePlacedOrientedAndScaled) {
  const Volume vol = OneVoxel(1, 18, 5, 2.0f);
  const Figure fig = SlicesImage(vol, 2.0f, 7);
  ASSERT_EQ(fig.panels.size(), 3u);
  ASSERT_EQ(fig.bars.size(), 1u);
  // The tallest panel (ny = 20 rows) is enlarged by ceil(kPanelHeight / 20) = 15.
  EXPECT_EQ(fig.factor, 15);
  EXPECT_EQ(fig.panels[0].size(), cv::Size(12 * 15, 20 * 15));  // xy
  EXPECT_EQ(fig.panels[1].size(), cv::Size(8 * 15, 20 * 15));   // zy
  EXPECT_EQ(fig.panels[2].size(), cv::Size(12 * 15, 8 * 15));   // xz
  const cv::Vec3b top = Inferno(255), bottom = Inferno(0);
  // xy and zy: y up, so iy = 18 of 20 is row 1; xz: z down, so iz = 5 is row 5.
  EXPECT_EQ(At(fig, 0, 1, 1), top);
  EXPECT_EQ(At(fig, 0, 1, 18), bottom);
  EXPECT_EQ(At(fig, 1, 5, 1), top);
  EXPECT_EQ(At(fig, 2, 1, 5), top);
  EXPECT_EQ(At(fig, 2, 1, 2), bottom);
  // The colour bar runs from the scale's maximum at its top to its minimum at its bottom.
  const cv::Rect& bar = fig.bars[0];
  EXPECT_EQ(fig.image.at<cv::Vec3b>(bar.y, bar.x + bar.width / 2), top);
  EXPECT_EQ(fig.image.at<cv::Vec3b>(bar.y + bar.height - 1, bar.x + bar.width / 2), bottom);
  // Labels are drawn: the strip above each panel holds its title, the space right of the bar
  // its numbers.
  for (const cv::Rect& p : fig.panels)
    EXPECT_GT(DarkPixels(fig.image(cv::Rect(p.x, p.y - 18, p.width, 16))), 20);
  EXPECT_GT(DarkPixels(fig.image(cv::Rect(bar.x + bar.width + 2, bar.y, 30, bar.height))), 30);
}

TEST(Pictures, CentreOfDensity) {
  EXPECT_EQ(CentreOfDensity(OneVoxel(3, 4, 5, 1.0f)), (std::array<int, 3>{3, 4, 5}));
  // Nothing to weigh: the middle voxel.
  EXPECT_EQ(CentreOfDensity(Volume(Grid::Centred(12, 20, 8, 0.005))), (std::array<int, 3>{6, 10, 4}));
}

TEST(Pictures, DivergingMapIsWhiteAtZeroAndSymmetric) {
  cv::Mat values = (cv::Mat_<float>(1, 3) << -2.0f, 0.0f, 2.0f);
  const ColourScale scale = DifferenceScale(values, "1/m");
  EXPECT_EQ(scale.min, -2.0);
  EXPECT_EQ(scale.max, 2.0);
  const cv::Mat colour = ToColour(values, scale);
  const cv::Vec3b low = colour.at<cv::Vec3b>(0, 0), high = colour.at<cv::Vec3b>(0, 2);
  EXPECT_EQ(colour.at<cv::Vec3b>(0, 1), kDivergingCentre);
  EXPECT_GT(low[0], low[2]);    // blue below zero (BGR)
  EXPECT_GT(high[2], high[0]);  // red above
  // All zero: a zero range, still the centre colour (no division by zero).
  const cv::Mat zeros = cv::Mat::zeros(2, 2, CV_32F);
  EXPECT_TRUE(AllPixels(ToColour(zeros, DifferenceScale(zeros, "")), kDivergingCentre));
}

TEST(Pictures, CompareOfAVolumeWithItselfHasWhiteDifferences) {
  Volume truth = OneVoxel(4, 9, 3, 1.5f);
  truth.at(5, 9, 3) = 0.5f;
  const Projector renderer(truth.grid, synth::OrthographicRing(truth.grid, {30.0}, 1.0, true));
  const Figure same = synth::CompareImage(truth, truth, renderer, 30.0, 0);
  // Rows truth, reconstruction, difference; four panels each (xy, zy, xz, projection).
  ASSERT_EQ(same.panels.size(), 12u);
  ASSERT_EQ(same.bars.size(), 6u);
  for (int p = 8; p < 12; ++p)
    EXPECT_TRUE(AllPixels(same.image(same.panels[p]), kDivergingCentre)) << "panel " << p;
  // The truth row shows the truth (not the difference) and equals the reconstruction row.
  EXPECT_EQ(At(same, 0, 4, 20 - 1 - 9), Inferno(255));
  for (int p = 0; p < 4; ++p)
    EXPECT_EQ(cv::norm(same.image(same.panels[p]), same.image(same.panels[p + 4]), cv::NORM_INF), 0.0);
  // Twice the truth: the difference is the truth, red where it is largest.
  Volume twice = truth;
  for (float& v : twice.data) v *= 2.0f;
  const Figure more = synth::CompareImage(truth, twice, renderer, 30.0, 0);
  const cv::Vec3b red = At(more, 8, 4, 20 - 1 - 9);
  EXPECT_GT(red[2], 150);
  EXPECT_LT(red[0], 80);
  EXPECT_EQ(At(more, 8, 0, 0), kDivergingCentre);
}

TEST(Pictures, ViewTitlesNameCamerasAndRingAngles) {
  const Grid grid = Grid::Centred(12, 20, 8, 0.005);
  const std::vector<std::string> ring = ViewTitles(synth::OrthographicRing(grid, {0.0, 45.0, 90.0}));
  ASSERT_EQ(ring.size(), 3u);
  EXPECT_EQ(ring[1], "cam1 at 45.0 deg");
  // Perspective cameras are no orthographic ring: names only.
  EXPECT_EQ(ViewTitles(synth::PerspectiveRing(grid, {0.0, 60.0}))[1], "cam1");
}

TEST(Pictures, PlotsHaveTheirSizeAndDrawTheirLines) {
  const cv::Scalar colour(200, 30, 30);
  const cv::Mat plot = PlotLines({"t", "sweep", "residual", true, true},
                                 {{"frame 0", {1, 2, 3}, {1.0, 0.1, 0.01}, colour}}, 500, 300);
  EXPECT_EQ(plot.size(), cv::Size(500, 300));
  int line = 0;
  for (int r = 0; r < plot.rows; ++r)
    for (int c = 0; c < plot.cols; ++c)
      if (plot.at<cv::Vec3b>(r, c) == cv::Vec3b(200, 30, 30)) ++line;
  EXPECT_GT(line, 100);
  // Nothing drawable on a log axis (zeros, NaN): an empty plot, no throw.
  EXPECT_NO_THROW(PlotLines({"t", "x", "y", true, false}, {{"", {1, 2}, {0.0, NAN}, colour}}));
}

TEST(Pictures, ConvergenceHasOnePlotPerQuantity) {
  ReconSummary summary;
  FrameReport frame;
  frame.solve.residual = {0.5, 0.1, 0.05};
  summary.frames = {frame, frame};
  EXPECT_EQ(ConvergenceImage(summary).cols, 640);  // per-frame residuals only
  OuterIterationReport round;
  round.data_residual = 0.02;
  round.relative_change = 0.01;
  summary.temporal.outer = {round, round};
  EXPECT_EQ(ConvergenceImage(summary).cols, 2 * 640);  // + residual and change per round
  round.x_energy.data = 1.0;
  round.x_energy.tv = 2.0;
  summary.temporal.outer = {round, round};
  EXPECT_EQ(ConvergenceImage(summary).cols, 3 * 640);  // + the x-step's energy (tomofluid)
}

}  // namespace
}  // namespace tomofluid::recon
