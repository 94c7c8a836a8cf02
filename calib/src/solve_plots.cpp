#include "tomofluid/calib/solve_plots.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace tomofluid::calib {

namespace {

constexpr int kPlotLongSide = 1000;
constexpr int kFrame = 40;
// Arrow length of the 99th percentile residual, plot pixels: long enough to read the direction,
// short enough that neighbouring corners' arrows (tags ~30 plot pixels apart) rarely cross.
constexpr double kArrowLength = 30.0;
constexpr double kHistogramRange = 4.0;  // +- this many RMS
constexpr int kHistogramBins = 41;
constexpr double kPi = 3.14159265358979323846;

const cv::Scalar kWhite(255, 255, 255), kBlack(0, 0, 0), kGray(150, 150, 150),
    kRed(40, 40, 220), kBlue(200, 110, 30), kEmptyCell(225, 225, 250);

void Text(cv::Mat* image, const std::string& text, cv::Point at, double scale = 0.5,
          const cv::Scalar& colour = kBlack) {
  cv::putText(*image, text, at, cv::FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv::LINE_AA);
}

// The imager inside its frame: plot point of a pixel.
struct ImagerFrame {
  double scale = 1;
  cv::Mat image;
  cv::Point At(double x_px, double y_px) const {
    return {kFrame + static_cast<int>(std::lround((x_px + 0.5) * scale - 0.5)),
            kFrame + static_cast<int>(std::lround((y_px + 0.5) * scale - 0.5))};
  }
};

ImagerFrame MakeImagerFrame(const CameraModel& camera) {
  ImagerFrame frame;
  frame.scale = static_cast<double>(kPlotLongSide) / std::max(camera.width, camera.height);
  const int w = static_cast<int>(std::lround(frame.scale * camera.width));
  const int h = static_cast<int>(std::lround(frame.scale * camera.height));
  frame.image = cv::Mat(h + 2 * kFrame, w + 2 * kFrame, CV_8UC3, kWhite);
  return frame;
}

void OutlineImager(ImagerFrame* frame) {
  cv::rectangle(frame->image, cv::Point(kFrame - 1, kFrame - 1),
                cv::Point(frame->image.cols - kFrame, frame->image.rows - kFrame), kGray, 1);
}

std::vector<const CornerResidual*> ResidualsOf(const RigSolveResult& result, int camera) {
  std::vector<const CornerResidual*> out;
  for (const CornerResidual& r : result.residuals) {
    if (r.camera == camera && std::isfinite(r.x_px) && std::isfinite(r.y_px)) out.push_back(&r);
  }
  return out;
}

std::vector<const DroppedCorner*> DroppedOf(const RigSolveResult& result, int camera) {
  std::vector<const DroppedCorner*> out;
  for (const DroppedCorner& d : result.dropped) {
    if (d.camera == camera && std::isfinite(d.x_px) && std::isfinite(d.y_px)) out.push_back(&d);
  }
  return out;
}

// Every observed corner of `camera`, kept and dropped.
std::vector<const CornerRef*> ObservedOf(const RigSolveResult& result, int camera) {
  std::vector<const CornerRef*> out;
  for (const CornerResidual* r : ResidualsOf(result, camera)) out.push_back(r);
  for (const DroppedCorner* d : DroppedOf(result, camera)) out.push_back(d);
  return out;
}

// Which cells of the kCoverageGrid x kCoverageGrid imager grid (row-major) hold a corner.
std::vector<char> CoveredCells(const CameraModel& model,
                               const std::vector<const CornerRef*>& refs) {
  std::vector<char> filled(kCoverageGrid * kCoverageGrid, 0);
  for (const CornerRef* ref : refs) {
    const int i = std::clamp(static_cast<int>((ref->x_px + 0.5) / model.width * kCoverageGrid), 0,
                             kCoverageGrid - 1);
    const int j = std::clamp(static_cast<int>((ref->y_px + 0.5) / model.height * kCoverageGrid),
                             0, kCoverageGrid - 1);
    filled[j * kCoverageGrid + i] = 1;
  }
  return filled;
}

double Fraction(const std::vector<char>& filled) {
  return std::count(filled.begin(), filled.end(), 1) / static_cast<double>(filled.size());
}

// A colour per board pose: hues spread by the golden angle.
cv::Scalar PoseColour(int time) {
  const double hue = std::fmod(time * 0.618033988749895, 1.0) * 180.0;
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue, 220, 200)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  const cv::Vec3b c = bgr.at<cv::Vec3b>(0, 0);
  return {static_cast<double>(c[0]), static_cast<double>(c[1]), static_cast<double>(c[2])};
}

void CheckCamera(const RigSolveResult& result, int camera) {
  if (camera < 0 || camera >= static_cast<int>(result.rig.cameras.size()) ||
      camera >= static_cast<int>(result.stats.size())) {
    throw std::runtime_error(fmt::format("solve plots: camera index {} (expected 0 to {})", camera,
                                         static_cast<int>(result.rig.cameras.size()) - 1));
  }
}

}  // namespace

cv::Mat PlotResiduals(const RigSolveResult& result, int camera) {
  CheckCamera(result, camera);
  const CameraModel& model = result.rig.cameras[camera];
  const CameraSolveStats& stats = result.stats[camera];
  ImagerFrame frame = MakeImagerFrame(model);
  OutlineImager(&frame);
  const std::vector<const CornerResidual*> residuals = ResidualsOf(result, camera);
  std::vector<double> norms;
  for (const CornerResidual* r : residuals) norms.push_back(r->norm_px());
  double p99 = 0;
  if (!norms.empty()) {
    const size_t k = std::min(norms.size() - 1, static_cast<size_t>(0.99 * norms.size()));
    std::nth_element(norms.begin(), norms.begin() + k, norms.end());
    p99 = norms[k];
  }
  // Plot pixels per residual pixel.
  const double gain = p99 > 0 ? kArrowLength / p99 : 1.0;
  const double red_at = stats.rms_px > 0 ? 3.0 * stats.rms_px : 1.0;
  for (const CornerResidual* r : residuals) {
    const double t = std::min(1.0, r->norm_px() / red_at);
    const cv::Scalar colour = (1 - t) * kBlue + t * kRed;
    const cv::Point from = frame.At(r->x_px, r->y_px);
    const cv::Point to(from.x + static_cast<int>(std::lround(gain * r->dx_px)),
                       from.y + static_cast<int>(std::lround(gain * r->dy_px)));
    if (from == to) {
      cv::circle(frame.image, from, 1, colour, cv::FILLED);
    } else {
      cv::arrowedLine(frame.image, from, to, colour, 1, cv::LINE_AA, 0, 0.25);
    }
  }
  const std::vector<const DroppedCorner*> dropped = DroppedOf(result, camera);
  for (const DroppedCorner* d : dropped) {
    cv::drawMarker(frame.image, frame.At(d->x_px, d->y_px), kRed, cv::MARKER_TILTED_CROSS, 9, 2);
  }
  Text(&frame.image,
       fmt::format("{}: residuals (projected - observed) x{:.0f}; RMS {:.4f} px, {} corners, {} "
                   "dropped (red x)",
                   model.name, gain, stats.rms_px, residuals.size(), dropped.size()),
       {kFrame, kFrame - 14});
  // Scale bar: an arrow of the 99th percentile residual.
  const cv::Point bar(kFrame, frame.image.rows - kFrame / 2);
  cv::arrowedLine(frame.image, bar, {bar.x + static_cast<int>(kArrowLength), bar.y}, kBlack, 1,
                  cv::LINE_AA, 0, 0.25);
  Text(&frame.image,
       fmt::format("= {:.4f} px (99th percentile); blue 0 to red >= 3 RMS", p99),
       {bar.x + static_cast<int>(kArrowLength) + 8, bar.y + 5});
  return frame.image;
}

cv::Mat PlotResidualHistogram(const RigSolveResult& result, int camera) {
  CheckCamera(result, camera);
  const CameraModel& model = result.rig.cameras[camera];
  const CameraSolveStats& stats = result.stats[camera];
  cv::Mat image(kHistogramPlotHeight, kHistogramPlotWidth, CV_8UC3, kWhite);
  const double rms = stats.rms_px > 0 ? stats.rms_px : 1e-3;
  const double half = kHistogramRange * rms, bin = 2 * half / kHistogramBins;
  std::vector<int> counts(kHistogramBins, 0);
  int total = 0, beyond = 0;
  for (const CornerResidual* r : ResidualsOf(result, camera)) {
    for (const double value : {r->dx_px, r->dy_px}) {
      ++total;
      const int i = static_cast<int>(std::floor((value + half) / bin));
      if (i < 0 || i >= kHistogramBins) {
        ++beyond;
        continue;
      }
      ++counts[i];
    }
  }
  // The Gaussian of the RMS, in counts per bin.
  auto expected = [&](double x) {
    return total * bin * std::exp(-0.5 * x * x / (rms * rms)) / (rms * std::sqrt(2 * kPi));
  };
  const int peak = std::max(1, *std::max_element(counts.begin(), counts.end()));
  const double top = 1.1 * std::max<double>(peak, expected(0));
  const int left = 60, right = kHistogramPlotWidth - 20, top_y = 50,
            bottom = kHistogramPlotHeight - 50;
  auto x_of = [&](double value) {
    return left + static_cast<int>(std::lround((value + half) / (2 * half) * (right - left)));
  };
  auto y_of = [&](double count) {
    return bottom - static_cast<int>(std::lround(count / top * (bottom - top_y)));
  };
  for (int i = 0; i < kHistogramBins; ++i) {
    if (counts[i] == 0) continue;
    cv::rectangle(image, cv::Point(x_of(-half + i * bin) + 1, y_of(counts[i])),
                  cv::Point(x_of(-half + (i + 1) * bin) - 1, bottom), kBlue, cv::FILLED);
  }
  std::vector<cv::Point> curve;
  for (int k = 0; k <= 200; ++k) {
    const double x = -half + 2 * half * k / 200.0;
    curve.push_back({x_of(x), y_of(expected(x))});
  }
  cv::polylines(image, curve, false, kRed, 2, cv::LINE_AA);
  cv::line(image, {left, bottom}, {right, bottom}, kBlack, 1);
  cv::line(image, {left, bottom}, {left, top_y}, kBlack, 1);
  for (int k = -3; k <= 3; ++k) {
    const int x = x_of(k * rms);
    cv::line(image, {x, bottom}, {x, bottom + 5}, kBlack, 1);
    Text(&image, fmt::format("{:+.3f}", k * rms), {x - 24, bottom + 20}, 0.4);
  }
  Text(&image, "px", {right - 20, bottom + 38}, 0.4);
  Text(&image, fmt::format("{}", peak), {8, y_of(peak) + 5}, 0.4);
  Text(&image,
       fmt::format("{}: residual coordinates dx, dy (N = {}, RMS {:.4f} px; {} beyond +-4 RMS)",
                   model.name, total, stats.rms_px, beyond),
       {left, 22});
  Text(&image, "red: the Gaussian of that RMS", {left, 42}, 0.45, kRed);
  return image;
}

double CoverageFraction(const RigSolveResult& result, int camera) {
  CheckCamera(result, camera);
  return Fraction(CoveredCells(result.rig.cameras[camera], ObservedOf(result, camera)));
}

cv::Mat PlotCoverage(const RigSolveResult& result, int camera) {
  CheckCamera(result, camera);
  const CameraModel& model = result.rig.cameras[camera];
  const CameraSolveStats& stats = result.stats[camera];
  ImagerFrame frame = MakeImagerFrame(model);
  // Every observed corner, grouped by board pose.
  const std::vector<const CornerRef*> observed = ObservedOf(result, camera);
  std::map<int, std::vector<cv::Point>> by_time;
  for (const CornerRef* ref : observed) {
    by_time[ref->time].push_back(frame.At(ref->x_px, ref->y_px));
  }
  const std::vector<char> filled = CoveredCells(model, observed);
  for (int j = 0; j < kCoverageGrid; ++j) {
    for (int i = 0; i < kCoverageGrid; ++i) {
      if (filled[j * kCoverageGrid + i]) continue;
      const cv::Point a = frame.At(static_cast<double>(i) * model.width / kCoverageGrid - 0.5,
                                   static_cast<double>(j) * model.height / kCoverageGrid - 0.5);
      const cv::Point b =
          frame.At(static_cast<double>(i + 1) * model.width / kCoverageGrid - 0.5,
                   static_cast<double>(j + 1) * model.height / kCoverageGrid - 0.5);
      cv::rectangle(frame.image, a, b, kEmptyCell, cv::FILLED);
    }
  }
  OutlineImager(&frame);
  for (const auto& [time, points] : by_time) {
    const cv::Scalar colour = PoseColour(time);
    if (points.size() >= 3) {
      std::vector<cv::Point> hull;
      cv::convexHull(points, hull);
      cv::polylines(frame.image, hull, true, colour, 1, cv::LINE_AA);
    }
    for (const cv::Point& p : points) {
      cv::circle(frame.image, p, 2, colour, cv::FILLED, cv::LINE_AA);
    }
  }
  const double fraction = Fraction(filled);
  Text(&frame.image,
       fmt::format("{}: board coverage, {} views, {} corners; {:.0f} % of the {} x {} cells hold "
                   "a corner (empty: shaded)",
                   model.name, stats.views, stats.corners + stats.dropped, 100 * fraction,
                   kCoverageGrid, kCoverageGrid),
       {kFrame, kFrame - 14});
  return frame.image;
}

std::vector<std::string> WriteSolvePlots(const RigSolveResult& result, const std::string& out_dir) {
  std::vector<std::string> written;
  auto write = [&](const cv::Mat& image, const std::string& name) {
    const std::string path = (std::filesystem::path(out_dir) / name).string();
    bool ok = false;
    try {
      ok = cv::imwrite(path, image);
    } catch (const cv::Exception& e) {
      throw std::runtime_error(fmt::format("{}: cannot write ({})", path, e.what()));
    }
    if (!ok) throw std::runtime_error(fmt::format("{}: cannot write", path));
    written.push_back(path);
  };
  for (int c = 0; c < static_cast<int>(result.rig.cameras.size()); ++c) {
    const std::string& name = result.rig.cameras[c].name;
    write(PlotResiduals(result, c), name + "-residuals.png");
    write(PlotResidualHistogram(result, c), name + "-residual-histogram.png");
    write(PlotCoverage(result, c), name + "-coverage.png");
  }
  return written;
}

}  // namespace tomofluid::calib
