// PNG pictures of volumes, views, velocities and convergence, shared by `tomofluid recon` (png/),
// `tomofluid eval` (eval-png/) and `tomofluid render`. Images are 8-bit BGR (OpenCV's order),
// row 0 at the top.
//
// A figure is composed at its output size: every panel is enlarged by one integer factor
// (nearest neighbour, so voxels stay visible as blocks) until the tallest is at least
// kPanelHeight pixels, and the labels (title, panel names, axis extents in metres, one colour
// bar per group of panels with its range and quantity) are drawn afterwards at a fixed font
// size, so they stay legible however small the volume.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

// The tallest panel of a figure is enlarged to at least this many pixels.
inline constexpr int kPanelHeight = 300;

// Quantities and units written on the pictures.
inline constexpr const char* kDensityQuantity = "extinction (1/m)";
inline constexpr const char* kViewQuantity = "optical depth";

enum class ColourMap {
  kInferno,    // black (min) to pale yellow (max)
  kDiverging,  // blue (min) to white (the middle) to red (max): for differences
  kGrey,       // black to grey (80 % white): a background for drawn arrows
};

// A colour map and the values its ends stand for, and what those values are.
struct ColourScale {
  ColourMap map = ColourMap::kInferno;
  double min = 0.0, max = 1.0;  // values at the ends; max <= min colours everything as min
  std::string quantity;         // with its unit, printed under the colour bar
};

// The colour of the middle of the diverging map (a difference of zero), BGR.
inline const cv::Vec3b kDivergingCentre(255, 255, 255);

// Colour-mapped 8-bit image of a CV_32F image; values beyond the scale's ends saturate.
cv::Mat ToColour(const cv::Mat& image, const ColourScale& scale);
// Inferno over [0, max_value] (max_value <= 0 gives black).
cv::Mat ToColour(const cv::Mat& image, float max_value);
// The diverging scale of a difference image: symmetric, [-m, m], m = max |difference|.
ColourScale DifferenceScale(const cv::Mat& difference, const std::string& quantity);

// One tile of a figure: a float image (row 0 at the top) and what it shows.
struct Panel {
  cv::Mat values;     // CV_32F
  std::string title;  // above the tile, e.g. "xy at z = 0.002 m"
  // The world axes along the tile's rows and columns (e.g. "x", "y"; empty: no axis drawn) and
  // the world coordinates, metres, of its left and right edges and of its bottom and top edges
  // (top_m < bottom_m: that axis grows downwards; the arrow beside it says so).
  std::string right_axis, up_axis;
  double left_m = 0.0, right_m = 0.0, bottom_m = 0.0, top_m = 0.0;
  // Drawn over the enlarged tile (e.g. arrows), with the enlargement factor: value pixel (c, r)
  // covers tile pixels [c * factor, (c + 1) * factor) x [r * factor, (r + 1) * factor).
  std::function<void(cv::Mat* tile, int factor)> overlay;
};
// Panels that share one colour scale, followed by its colour bar.
struct PanelGroup {
  std::vector<Panel> panels;
  ColourScale scale;
};
// A row of groups under a heading (e.g. "truth", "reconstruction - truth").
struct FigureRow {
  std::string heading;
  std::vector<PanelGroup> groups;
};

// A composed picture and where its parts are (image coordinates), for tests and overlays.
struct Figure {
  cv::Mat image;                  // CV_8UC3
  int factor = 1;                 // enlargement of every panel
  std::vector<cv::Rect> panels;   // row by row, group by group, panel by panel
  std::vector<cv::Rect> bars;     // one colour bar per group, in the same order
};
// Title on top, then the rows. Throws std::invalid_argument if a panel is empty or not CV_32F.
Figure ComposeFigure(const std::string& title, const std::vector<FigureRow>& rows);

// The voxel (ix, iy, iz) nearest the density-weighted mean position (negative values count as
// zero); the grid's middle voxel when the volume holds no density. Slices through it cut the
// plume, where slices through the grid's middle may miss it.
std::array<int, 3> CentreOfDensity(const Volume& volume);
// Three slices of a volume through voxel `at` as panels: xy at its z, zy at its x (z to the
// right), both y up as a camera would show them, and xz at its y seen from above (z down);
// their positions are in the titles ("xy at z = 0.002 m").
std::vector<Panel> SlicePanels(const Volume& volume, const std::array<int, 3>& at);
// Slices of one frame's density through its CentreOfDensity over [0, max_value], in
// `quantity` (its unit).
Figure SlicesImage(const Volume& volume, float max_value, int64_t frame,
                   const std::string& quantity = kDensityQuantity);
// One title per camera, its name and, when the cameras form an orthographic ring about the
// vertical axis (DetectOrthographicRing), its angle on it: "cam1 at 45.0 deg".
std::vector<std::string> ViewTitles(const std::vector<calib::CameraModel>& cameras);
// Measured views on top, reprojections of the reconstruction below, one optical-depth scale
// (the measured views' maximum), titles[v] above view v (empty titles: "view v"). Views may
// differ in size.
Figure ViewsImage(const std::vector<cv::Mat>& measured, const std::vector<cv::Mat>& reprojected,
                  const std::vector<std::string>& titles, int64_t frame);
// One view (optical depth) over [0, its maximum] under `name` (e.g. "angle 22.5 deg").
Figure ViewImage(const cv::Mat& view, const std::string& name, int64_t frame);
// The velocity (m/s) on the central z slice (x right, y up) as arrows over the density slice,
// with the speed the longest arrow stands for.
Figure VelocityImage(const Volume& density, const VectorVolume& velocity, int64_t frame);

// A line of a plot: y over x; points with a non-finite y (or y <= 0 on a log axis) are skipped.
struct PlotSeries {
  std::string name;  // in the legend (empty: not listed)
  std::vector<double> x, y;
  cv::Scalar colour;  // BGR
};
struct PlotAxes {
  std::string title, x_label, y_label;
  bool log_y = false;
  bool integer_x = false;  // ticks at whole numbers only (iterations, frames)
};
// A width x height line plot with axes, ticks, labels and a legend; white background. A plot
// with no drawable point says so in its middle.
cv::Mat PlotLines(const PlotAxes& axes, const std::vector<PlotSeries>& series, int width = 640,
                  int height = 420);
// The i-th of n colours along a map (for many similar lines, e.g. one per frame).
cv::Scalar SeriesColour(int i, int n);

// Writes image as PNG, enlarged by an integer factor (nearest neighbour) to at least 300
// pixels high (composed figures already are). Throws std::runtime_error naming the path when
// the write fails.
void WritePng(const std::string& path, const cv::Mat& image);

}  // namespace tomofluid::recon
