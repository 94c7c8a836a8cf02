#include "tomofluid/recon/pictures.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "tomofluid/recon/novel_views.hpp"

namespace tomofluid::recon {

namespace {

const cv::Scalar kWhite(255, 255, 255), kBlack(0, 0, 0), kGrey(150, 150, 150),
    kLightGrey(225, 225, 225);
// The diverging map's ends (ColorBrewer RdBu), BGR.
const cv::Vec3b kDivergingLow(172, 102, 33), kDivergingHigh(43, 24, 178);

// Text sizes (FONT_HERSHEY_SIMPLEX scales): ~14, ~11 and ~9 pixels high capitals.
constexpr double kTitleFont = 0.6, kHeadingFont = 0.5, kLabelFont = 0.42;
// Layout, pixels.
constexpr int kMargin = 12;        // around the figure
constexpr int kTitleHeight = 30;   // the figure's title line
constexpr int kHeadingHeight = 24; // a row's heading line
constexpr int kPanelTitle = 20;    // a panel's title, above it
constexpr int kAxisLeft = 56;      // left of a panel with axes: the up axis' extent
constexpr int kAxisBelow = 36;     // below a panel: the right axis' extent and name
constexpr int kGap = 10;           // between panels
constexpr int kBarWidth = 18;

void Text(cv::Mat* image, const std::string& text, cv::Point at, double font = kLabelFont,
          const cv::Scalar& colour = kBlack) {
  cv::putText(*image, text, at, cv::FONT_HERSHEY_SIMPLEX, font, colour, 1, cv::LINE_AA);
}
int TextWidth(const std::string& text, double font = kLabelFont) {
  int baseline = 0;
  return cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, font, 1, &baseline).width;
}
// Text ending at x (right-aligned).
void TextLeftOf(cv::Mat* image, const std::string& text, int x, int y, double font = kLabelFont) {
  Text(image, text, {x - TextWidth(text, font), y}, font);
}

std::string Metres(double m) { return fmt::format("{:.3f}", m); }
std::string Value(double v) { return fmt::format("{:.3g}", v); }

cv::Mat Enlarged(const cv::Mat& colour, int factor) {
  cv::Mat out;
  cv::resize(colour, out, cv::Size(), factor, factor, cv::INTER_NEAREST);
  return out;
}

// Width of a group's colour bar column: the bar, its numbers, the quantity under it.
int BarColumnWidth(const ColourScale& s) {
  int numbers = 0;
  for (double v : {s.min, s.max, 0.5 * (s.min + s.max)}) numbers = std::max(numbers, TextWidth(Value(v)));
  return std::max(kBarWidth + 6 + numbers, TextWidth(s.quantity)) + kGap;
}

bool HasAxes(const Panel& p) { return !p.right_axis.empty() || !p.up_axis.empty(); }
int PanelLeft(const Panel& p) { return HasAxes(p) ? kAxisLeft : 4; }
int PanelWidth(const Panel& p, int factor) {
  return std::max(PanelLeft(p) + p.values.cols * factor, TextWidth(p.title) + 4) + kGap;
}

void DrawColourBar(cv::Mat* image, cv::Rect bar, const ColourScale& scale) {
  cv::Mat ramp(bar.height, 1, CV_32F);
  for (int r = 0; r < bar.height; ++r)
    ramp.at<float>(r) = float(scale.max - (scale.max - scale.min) * r / std::max(bar.height - 1, 1));
  cv::Mat colour;
  cv::resize(ToColour(ramp, scale), colour, bar.size(), 0, 0, cv::INTER_NEAREST);
  colour.copyTo((*image)(bar));
  cv::rectangle(*image, {bar.x - 1, bar.y - 1, bar.width + 2, bar.height + 2}, kGrey, 1);
  const int x = bar.x + bar.width + 6;
  Text(image, Value(scale.max), {x, bar.y + 9});
  Text(image, Value(0.5 * (scale.min + scale.max)), {x, bar.y + bar.height / 2 + 4});
  Text(image, Value(scale.min), {x, bar.y + bar.height});
  Text(image, scale.quantity, {bar.x, bar.y + bar.height + 18});
}

// The tile's frame, and the extents of its axes in metres: right axis below, up axis left.
void DrawAxes(cv::Mat* image, cv::Rect tile, const Panel& p) {
  cv::rectangle(*image, {tile.x - 1, tile.y - 1, tile.width + 2, tile.height + 2}, kGrey, 1);
  if (!p.right_axis.empty()) {
    const int y = tile.y + tile.height + 14;
    Text(image, Metres(p.left_m), {tile.x, y});
    TextLeftOf(image, Metres(p.right_m), tile.x + tile.width, y);
    const std::string name = p.right_axis + " (m)";
    const int centre = tile.x + tile.width / 2, w = TextWidth(name);
    Text(image, name, {centre - w / 2, y + 16});
    cv::arrowedLine(*image, {centre + w / 2 + 4, y + 12}, {centre + w / 2 + 26, y + 12}, kBlack, 1,
                    cv::LINE_AA, 0, 0.3);
  }
  if (!p.up_axis.empty()) {
    const int x = tile.x - 5;
    TextLeftOf(image, Metres(p.top_m), x, tile.y + 9);
    TextLeftOf(image, Metres(p.bottom_m), x, tile.y + tile.height);
    const int middle = tile.y + tile.height / 2, towards = p.top_m > p.bottom_m ? -1 : 1;
    TextLeftOf(image, p.up_axis, x - 14, middle + 4);
    TextLeftOf(image, "(m)", x, middle + 22);
    cv::arrowedLine(*image, {x - 6, middle - 5 - 11 * towards}, {x - 6, middle - 5 + 11 * towards},
                    kBlack, 1, cv::LINE_AA, 0, 0.3);
  }
}

}  // namespace

cv::Mat ToColour(const cv::Mat& image, const ColourScale& scale) {
  const double span = scale.max - scale.min;
  const bool flat = !(span > 0.0);
  if (scale.map == ColourMap::kDiverging) {
    const double middle = 0.5 * (scale.min + scale.max), half = 0.5 * span;
    cv::Mat colour(image.size(), CV_8UC3);
    for (int r = 0; r < image.rows; ++r)
      for (int c = 0; c < image.cols; ++c) {
        const double v = image.at<float>(r, c);
        const double t = flat ? 0.0 : std::clamp((v - middle) / half, -1.0, 1.0);
        const cv::Vec3b& end = t < 0 ? kDivergingLow : kDivergingHigh;
        const double a = std::abs(t);
        cv::Vec3b& out = colour.at<cv::Vec3b>(r, c);
        for (int k = 0; k < 3; ++k)
          out[k] = cv::saturate_cast<uchar>((1.0 - a) * kDivergingCentre[k] + a * end[k]);
      }
    return colour;
  }
  const double top = scale.map == ColourMap::kGrey ? 204.0 : 255.0;
  const double alpha = flat ? 0.0 : top / span;
  cv::Mat scaled;
  image.convertTo(scaled, CV_8U, alpha, flat ? 0.0 : -scale.min * alpha);
  cv::Mat colour;
  if (scale.map == ColourMap::kGrey)
    cv::cvtColor(scaled, colour, cv::COLOR_GRAY2BGR);
  else
    cv::applyColorMap(scaled, colour, cv::COLORMAP_INFERNO);
  return colour;
}

cv::Mat ToColour(const cv::Mat& image, float max_value) {
  return ToColour(image, ColourScale{ColourMap::kInferno, 0.0, std::max(0.0f, max_value), ""});
}

ColourScale DifferenceScale(const cv::Mat& difference, const std::string& quantity) {
  double lo = 0.0, hi = 0.0;
  cv::minMaxLoc(difference, &lo, &hi);
  const double m = std::max(std::abs(lo), std::abs(hi));
  return {ColourMap::kDiverging, -m, m, quantity};
}

Figure ComposeFigure(const std::string& title, const std::vector<FigureRow>& rows) {
  int tallest = 1;
  for (const FigureRow& row : rows)
    for (const PanelGroup& g : row.groups)
      for (const Panel& p : g.panels) {
        if (p.values.empty() || p.values.type() != CV_32F)
          throw std::invalid_argument("ComposeFigure: panel '" + p.title + "' is empty or not CV_32F");
        tallest = std::max(tallest, p.values.rows);
      }
  Figure fig;
  fig.factor = std::max(1, (kPanelHeight + tallest - 1) / tallest);
  const int k = fig.factor;

  // Sizes first: each row's width and height.
  int width = TextWidth(title, kTitleFont), height = kTitleHeight;
  std::vector<int> row_tile_height;
  for (const FigureRow& row : rows) {
    int w = 0, h = 0;
    for (const PanelGroup& g : row.groups) {
      for (const Panel& p : g.panels) {
        w += PanelWidth(p, k);
        h = std::max(h, p.values.rows * k);
      }
      w += BarColumnWidth(g.scale);
    }
    width = std::max(width, w);
    row_tile_height.push_back(h);
    height += (row.heading.empty() ? 0 : kHeadingHeight) + kPanelTitle + h + kAxisBelow;
  }
  fig.image = cv::Mat(height + 2 * kMargin, width + 2 * kMargin, CV_8UC3, kWhite);
  cv::Mat* image = &fig.image;
  Text(image, title, {kMargin, kMargin + 18}, kTitleFont);

  int y = kMargin + kTitleHeight;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const FigureRow& row = rows[r];
    if (!row.heading.empty()) {
      Text(image, row.heading, {kMargin, y + 16}, kHeadingFont);
      y += kHeadingHeight;
    }
    const int tile_y = y + kPanelTitle;
    int x = kMargin;
    for (const PanelGroup& g : row.groups) {
      for (const Panel& p : g.panels) {
        const cv::Rect tile(x + PanelLeft(p), tile_y, p.values.cols * k, p.values.rows * k);
        cv::Mat enlarged = Enlarged(ToColour(p.values, g.scale), k);
        if (p.overlay) p.overlay(&enlarged, k);
        enlarged.copyTo((*image)(tile));
        DrawAxes(image, tile, p);
        Text(image, p.title, {tile.x, tile_y - 6});
        fig.panels.push_back(tile);
        x += PanelWidth(p, k);
      }
      const cv::Rect bar(x, tile_y, kBarWidth, row_tile_height[r]);
      DrawColourBar(image, bar, g.scale);
      fig.bars.push_back(bar);
      x += BarColumnWidth(g.scale);
    }
    y = tile_y + row_tile_height[r] + kAxisBelow;
  }
  return fig;
}

std::array<int, 3> CentreOfDensity(const Volume& volume) {
  const Grid& g = volume.grid;
  double sum = 0.0, sx = 0.0, sy = 0.0, sz = 0.0;
  for (int iz = 0; iz < g.nz; ++iz)
    for (int iy = 0; iy < g.ny; ++iy)
      for (int ix = 0; ix < g.nx; ++ix) {
        const double w = std::max(0.0f, volume.at(ix, iy, iz));
        sum += w, sx += w * ix, sy += w * iy, sz += w * iz;
      }
  if (!(sum > 0.0)) return {g.nx / 2, g.ny / 2, g.nz / 2};
  auto voxel = [&](double s, int n) { return std::clamp(int(std::lround(s / sum)), 0, n - 1); };
  return {voxel(sx, g.nx), voxel(sy, g.ny), voxel(sz, g.nz)};
}

std::vector<Panel> SlicePanels(const Volume& volume, const std::array<int, 3>& at) {
  const Grid& g = volume.grid;
  const int cx = at[0], cy = at[1], cz = at[2];
  const Eigen::Vector3d lo = g.origin_m, hi = g.MaxCorner(), centre = g.VoxelCentre(cx, cy, cz);
  // Row 0 of xy and zy is the top (largest y), as a camera would show it.
  Panel xy{cv::Mat(g.ny, g.nx, CV_32F), fmt::format("xy at z = {} m", Metres(centre.z())),
           "x", "y", lo.x(), hi.x(), lo.y(), hi.y(), {}};
  Panel zy{cv::Mat(g.ny, g.nz, CV_32F), fmt::format("zy at x = {} m", Metres(centre.x())),
           "z", "y", lo.z(), hi.z(), lo.y(), hi.y(), {}};
  // xz as seen from above (looking down y): z grows downwards.
  Panel xz{cv::Mat(g.nz, g.nx, CV_32F), fmt::format("xz at y = {} m", Metres(centre.y())),
           "x", "z", lo.x(), hi.x(), hi.z(), lo.z(), {}};
  for (int iy = 0; iy < g.ny; ++iy)
    for (int ix = 0; ix < g.nx; ++ix) xy.values.at<float>(g.ny - 1 - iy, ix) = volume.at(ix, iy, cz);
  for (int iy = 0; iy < g.ny; ++iy)
    for (int iz = 0; iz < g.nz; ++iz) zy.values.at<float>(g.ny - 1 - iy, iz) = volume.at(cx, iy, iz);
  for (int iz = 0; iz < g.nz; ++iz)
    for (int ix = 0; ix < g.nx; ++ix) xz.values.at<float>(iz, ix) = volume.at(ix, cy, iz);
  return {xy, zy, xz};
}

Figure SlicesImage(const Volume& volume, float max_value, int64_t frame,
                   const std::string& quantity) {
  const Grid& g = volume.grid;
  return ComposeFigure(
      fmt::format("frame {}: density, slices through its centre of density ({}x{}x{} grid, {} mm voxels)", frame, g.nx,
                  g.ny, g.nz, g.voxel_size_m * 1e3),
      {{"", {{SlicePanels(volume, CentreOfDensity(volume)), {ColourMap::kInferno, 0.0, std::max(0.0f, max_value), quantity}}}}});
}

std::vector<std::string> ViewTitles(const std::vector<calib::CameraModel>& cameras) {
  const OrthographicRingGeometry ring = DetectOrthographicRing(cameras);
  std::vector<std::string> titles;
  for (std::size_t c = 0; c < cameras.size(); ++c)
    titles.push_back(ring.valid ? fmt::format("{} at {:.1f} deg", cameras[c].name,
                                              ring.angles_rad[c] * 180.0 / M_PI)
                                : cameras[c].name);
  return titles;
}

Figure ViewsImage(const std::vector<cv::Mat>& measured, const std::vector<cv::Mat>& reprojected,
                  const std::vector<std::string>& titles, int64_t frame) {
  double max_value = 0.0;
  for (const cv::Mat& m : measured) {
    double mx;
    cv::minMaxLoc(m, nullptr, &mx);
    max_value = std::max(max_value, mx);
  }
  const ColourScale scale{ColourMap::kInferno, 0.0, max_value, kViewQuantity};
  PanelGroup top{{}, scale}, bottom{{}, scale};
  for (std::size_t v = 0; v < measured.size(); ++v) {
    const std::string name = v < titles.size() && !titles[v].empty() ? titles[v] : fmt::format("view {}", v);
    top.panels.push_back({measured[v], name, "", "", 0, 0, 0, 0, {}});
    bottom.panels.push_back({reprojected[v], name, "", "", 0, 0, 0, 0, {}});
  }
  return ComposeFigure(fmt::format("frame {}: the cameras' views, {}", frame, kViewQuantity),
                       {{"measured", {top}}, {"reprojected from the reconstruction", {bottom}}});
}

Figure ViewImage(const cv::Mat& view, const std::string& name, int64_t frame) {
  double max_value = 0.0;
  cv::minMaxLoc(view, nullptr, &max_value);
  return ComposeFigure(fmt::format("frame {}: {}, {}", frame, name, kViewQuantity),
                       {{"", {{{{view, name, "", "", 0, 0, 0, 0, {}}},
                               {ColourMap::kInferno, 0.0, max_value, kViewQuantity}}}}});
}

// One arrow per `step` voxels, the fastest spanning 2 steps.
Figure VelocityImage(const Volume& density, const VectorVolume& velocity, int64_t frame) {
  const Grid& g = density.grid;
  const int iz = g.nz / 2;
  Panel panel = SlicePanels(density, {g.nx / 2, g.ny / 2, iz})[0];
  double max_density = 0.0;
  cv::minMaxLoc(panel.values, nullptr, &max_density);
  const int step = std::max(1, std::max(g.nx, g.ny) / 25);
  double max_speed = 0.0;
  for (int iy = step / 2; iy < g.ny; iy += step)
    for (int ix = step / 2; ix < g.nx; ix += step) {
      const std::size_t i = 3 * g.Index(ix, iy, iz);
      max_speed = std::max(max_speed, double(std::hypot(velocity.data[i], velocity.data[i + 1])));
    }
  panel.title += fmt::format(", arrow of {} voxels = {} m/s", 2 * step, Value(max_speed));
  if (max_speed > 0.0)
    panel.overlay = [&, step, max_speed, iz](cv::Mat* tile, int factor) {
      const double length = 2.0 * step * factor / max_speed;
      for (int iy = step / 2; iy < g.ny; iy += step)
        for (int ix = step / 2; ix < g.nx; ix += step) {
          const std::size_t i = 3 * g.Index(ix, iy, iz);
          const cv::Point2d from((ix + 0.5) * factor, (g.ny - 1 - iy + 0.5) * factor);
          const cv::Point2d to =
              from + cv::Point2d(length * velocity.data[i], -length * velocity.data[i + 1]);
          cv::arrowedLine(*tile, from, to, cv::Scalar(0, 160, 255), 1, cv::LINE_AA, 0, 0.3);
        }
    };
  return ComposeFigure(
      fmt::format("frame {}: velocity (x, y) in m/s over the density", frame),
      {{"", {{{panel}, {ColourMap::kGrey, 0.0, max_density, kDensityQuantity}}}}});
}

cv::Scalar SeriesColour(int i, int n) {
  // Inferno from near black to orange: its pale yellow end would vanish on white.
  cv::Mat value(1, 1, CV_8U, cv::Scalar(n > 1 ? 20 + 180 * i / (n - 1) : 120));
  cv::Mat colour;
  cv::applyColorMap(value, colour, cv::COLORMAP_INFERNO);
  const cv::Vec3b c = colour.at<cv::Vec3b>(0, 0);
  return cv::Scalar(c[0], c[1], c[2]);
}

namespace {

// Round tick positions (1, 2 or 5 times a power of ten) covering [lo, hi], about `count` of them.
std::vector<double> LinearTicks(double lo, double hi, int count, bool integer) {
  const double raw = (hi - lo) / std::max(count, 1);
  const double power = std::pow(10.0, std::floor(std::log10(raw)));
  double step = power;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * power >= raw) {
      step = m * power;
      break;
    }
  if (integer) step = std::max(1.0, std::round(step));
  std::vector<double> ticks;
  for (double t = std::ceil(lo / step) * step; t <= hi + 1e-9 * step; t += step) ticks.push_back(t);
  return ticks;
}

}  // namespace

cv::Mat PlotLines(const PlotAxes& axes, const std::vector<PlotSeries>& series, int width,
                  int height) {
  cv::Mat image(height, width, CV_8UC3, kWhite);
  // The legend stands right of the plot, where it cannot hide a line.
  int legend_width = 0;
  for (const PlotSeries& s : series)
    if (!s.name.empty()) legend_width = std::max(legend_width, TextWidth(s.name) + 44);
  const int left = 78, right = width - 16 - legend_width, top = 56, bottom = height - 48;
  auto usable = [&](double y) { return std::isfinite(y) && (!axes.log_y || y > 0.0); };
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  for (const PlotSeries& s : series)
    for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!usable(s.y[i]) || !std::isfinite(s.x[i])) continue;
      const double y = axes.log_y ? std::log10(s.y[i]) : s.y[i];
      x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, y), y1 = std::max(y1, y);
    }
  Text(&image, axes.title, {left, 22}, kHeadingFont);
  cv::rectangle(image, {left, top}, {right, bottom}, kBlack, 1);
  if (!(x0 <= x1)) {
    Text(&image, "no data to plot", {(left + right) / 2 - 60, (top + bottom) / 2});
    return image;
  }
  if (x1 - x0 < 1e-12) x0 -= 1.0, x1 += 1.0;
  const double x_pad = 0.03 * (x1 - x0);  // keeps the first and last points off the frame
  x0 -= x_pad, x1 += x_pad;
  if (y1 - y0 < 1e-12 * std::max(1.0, std::abs(y0))) {
    const double pad = axes.log_y ? 0.5 : std::max(1e-12, 0.1 * std::abs(y0));
    y0 -= pad, y1 += pad;
  } else {
    const double pad = 0.05 * (y1 - y0);
    y0 -= pad, y1 += pad;
  }
  auto px = [&](double x) { return left + int(std::lround((x - x0) / (x1 - x0) * (right - left))); };
  auto py = [&](double y) { return bottom - int(std::lround((y - y0) / (y1 - y0) * (bottom - top))); };

  for (double t : LinearTicks(x0, x1, 8, axes.integer_x)) {
    const int x = px(t);
    cv::line(image, {x, top}, {x, bottom}, kLightGrey, 1);
    cv::line(image, {x, bottom}, {x, bottom + 5}, kBlack, 1);
    const std::string label = fmt::format("{:g}", t == 0.0 ? 0.0 : t);  // not "-0"
    Text(&image, label, {x - TextWidth(label) / 2, bottom + 19});
  }
  Text(&image, axes.x_label, {(left + right) / 2 - TextWidth(axes.x_label) / 2, bottom + 40});
  // Log axes: ticks at powers of ten, with 2 and 5 between them when the range is short.
  std::vector<std::pair<double, std::string>> y_ticks;
  if (axes.log_y) {
    const bool fine = y1 - y0 < 2.5;
    for (int e = int(std::floor(y0)); e <= int(std::ceil(y1)); ++e)
      for (double m : {1.0, 2.0, 5.0}) {
        if (m != 1.0 && !fine) continue;
        const double t = e + std::log10(m);
        if (t >= y0 && t <= y1) y_ticks.push_back({t, fmt::format("{:g}", m * std::pow(10.0, e))});
      }
    // Less than a factor of 2.5 (e.g. a residual that barely moves): round values between.
    if (y_ticks.size() < 3) {
      y_ticks.clear();
      for (double t : LinearTicks(std::pow(10.0, y0), std::pow(10.0, y1), 4, false))
        if (t > 0.0) y_ticks.push_back({std::log10(t), fmt::format("{:.3g}", t)});
    }
  } else {
    for (double t : LinearTicks(y0, y1, 6, false))
      y_ticks.push_back({t, fmt::format("{:g}", std::abs(t) < 1e-12 * (y1 - y0) ? 0.0 : t)});
  }
  for (const auto& [t, label] : y_ticks) {
    const int y = py(t);
    cv::line(image, {left, y}, {right, y}, kLightGrey, 1);
    cv::line(image, {left - 5, y}, {left, y}, kBlack, 1);
    TextLeftOf(&image, label, left - 8, y + 4);
  }
  Text(&image, axes.y_label + (axes.log_y ? " (log scale)" : ""), {left, top - 8});
  cv::rectangle(image, {left, top}, {right, bottom}, kBlack, 1);

  const cv::Rect clip(left, top, right - left + 1, bottom - top + 1);
  int legend_y = top + 18;
  for (const PlotSeries& s : series) {
    std::vector<cv::Point> line;
    for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!usable(s.y[i])) continue;
      line.push_back({px(s.x[i]), py(axes.log_y ? std::log10(s.y[i]) : s.y[i])});
    }
    cv::Mat area = image(clip);
    for (cv::Point& p : line) p -= clip.tl();
    cv::polylines(area, line, false, s.colour, 2, cv::LINE_AA);
    for (const cv::Point& p : line) cv::circle(area, p, 3, s.colour, cv::FILLED, cv::LINE_AA);
    if (s.name.empty()) continue;
    const int x = right + 12;
    cv::line(image, {x, legend_y - 4}, {x + 22, legend_y - 4}, s.colour, 2, cv::LINE_AA);
    Text(&image, s.name, {x + 28, legend_y});
    legend_y += 18;
  }
  return image;
}

// Small pictures (e.g. a render of a small volume) are enlarged by nearest neighbour so pixels
// stay visible as blocks.
void WritePng(const std::string& path, const cv::Mat& image) {
  cv::Mat out = image;
  const int factor = (300 + image.rows - 1) / std::max(image.rows, 1);
  if (factor > 1) cv::resize(image, out, cv::Size(), factor, factor, cv::INTER_NEAREST);
  if (!cv::imwrite(path, out)) throw std::runtime_error(path + ": write failed");
}

}  // namespace tomofluid::recon
