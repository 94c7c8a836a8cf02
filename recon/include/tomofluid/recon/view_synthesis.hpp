// Novel-view synthesis for orthographic rings (the paper's novel-view regularizer, section
// 3.1.3, eq. 4-6): the projections at angles that no camera captured, estimated from the two
// neighbouring captured projections by flow-based warping and blending, with a confidence weight
// per novel view and a silhouette mask for it (section 3.1.4).
//
// Geometry. The views are orthographic projections on a ring about the world y axis
// (docs/conventions.md): the camera at angle phi looks along (sin phi, 0, cos phi), its image x
// axis is world (-cos phi, 0, sin phi), its rows go down (world -y), and all views share one
// imager size with the rotation axis on the centre column, cx = (width - 1) / 2, as
// OrthographicRing makes them. Then the view at phi + pi is the view at phi mirrored left-right
// (the same rays traversed backwards, and line integrals do not depend on the direction; the
// image x axis flips, y does not): MirrorView. With this the captured views at angles A also give
// "captured" views at A + pi, so a 0/45/90 degree rig yields novel views in (90, 180) degrees by
// interpolating between 90 and the mirrored 0 (the paper's observation (1)).
//
// Interpolation of one view. Captured images f_i at phi_i and f_k at phi_k > phi_i, target
// phi_j in between, s = (phi_j - phi_i) / (phi_k - phi_i) in (0, 1). v = ComputeOpticalFlow(f_i,
// f_k), so f_k(x + v(x)) ~= f_i(x): the content at pixel x of view i is at x + v(x) in view k.
// Where it is in view j, x + D(x), depends on the trajectory option:
//   kLinear (the paper's eq. 4-5): D(x) = s v(x), a fraction s of the flow.
//   kSinusoidal: the exact path of a point under an orthographic rotation about the image's
//     centre column c = (width - 1) / 2. A point's column relative to c is
//     a(phi) = -cos(phi) X + sin(phi) Z, so a_j = A a_i + B a_k with A = sin(phi_k - phi_j) /
//     sin(phi_k - phi_i), B = sin(phi_j - phi_i) / sin(phi_k - phi_i), which gives
//     D_x(x) = (A + B - 1) (x - c) + B v_x(x), D_y(x) = s v_y(x) (no vertical motion on a ring).
//     The linear path shortcuts the arc: at the middle of a 45 degree gap it puts a point
//     1 - 1 / 1.082 = 7.6 % of its distance to the axis too close to it, at the middle of a
//     90 degree gap 29 %. For gaps of 170 degrees or more sin(gap) ~ 0 and kLinear is used.
// Eq. 4 and 5 bring both images onto view j by backward warping (bilinear, border replicated):
// for every target pixel y, with x the point of view i that lands on y (x + D(x) = y),
//     f~_i(y) = f_i(x)                     (f_i's content moved forward onto view j: eq. 4)
//     f~_k(y) = f_k(x + v(x))              (f_k's content moved back onto view j: eq. 5)
// and, for kLinear, x = y - s v(x), x + v(x) = y + (1 - s) v(x): eq. 4-5 with the flow taken
// at the source point. x is found by the fixed-point iteration x <- y - D(x) from x = y
// (flow_inversion_iterations; 1 takes v at y, i.e. eq. 4-5 literally, f~_i(y) = f_i(y - s v(y)),
// f~_k(y) = f_k(y + (1 - s) v(y))). More iterations remove a first-order error where the flow
// varies. Then (eq. 6)
//     f_j = (1 - s) f~_i + s f~_k.
// Silhouettes (CV_8U, 0 or 255) are warped with the same maps, blended with the same weights as
// values in [0, 1], and thresholded: 255 where the blend > mask_threshold.
//
// Confidence. omega_j = exp(-(d_j / sigma)^2), d_j the angular distance (radians, on the circle,
// counting the mirrored views) from phi_j to the nearest captured view, sigma =
// confidence_sigma_rad. So omega = 1 at a captured view, falls monotonically with d, and lies in
// (0, 1) strictly between captured views; with sigma = 20 degrees it is 0.28 at the midpoint of a
// 45 degree gap and 0.78 at 10 degrees from a captured view.
//
// Thread safety: pure functions; the flow parallelises inside with OpenMP (see optical_flow.hpp).
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/optical_flow.hpp"
#include "tomofluid/recon/visual_hull.hpp"

namespace tomofluid::recon {

enum class ViewTrajectory {
  kLinear,      // D = s v: the paper's eq. 4-5
  // The exact orthographic rotation path of a point (see above). Exact when the flow is the
  // motion of compact features (one Gaussian blob 12 voxels off the axis, 22.5 from 0/45
  // degrees: 43.2 dB against 33.1 dB linear), but the flow of a volumetric projection is
  // apparent motion, not a point's: an axisymmetric plume has zero flow, and this path would
  // still stretch it by A + B - 1 about the axis. Measured worse than kLinear on the simulated
  // plume (tools/bench/bench_view_interpolation) and on blob clouds.
  kSinusoidal,
};

struct ViewSynthesisOptions {
  // How content moves between the two captured views (see above). kLinear (the paper's) is the
  // better one on plumes and blob clouds; kSinusoidal only on compact isolated features (see
  // the enum).
  ViewTrajectory trajectory = ViewTrajectory::kLinear;
  // The flow between neighbouring captured views (paper: 8 levels, horizontal 10, vertical 1).
  OpticalFlowOptions flow;
  // Fixed-point iterations that find the flow of the point landing on each target pixel (see
  // above); 1 reproduces eq. 4-5 literally (flow taken at the target pixel). >= 1.
  int flow_inversion_iterations = 3;
  // sigma of the confidence weight omega = exp(-(d / sigma)^2), radians (default 20 degrees).
  double confidence_sigma_rad = 20.0 * 3.14159265358979323846 / 180.0;
  // Silhouettes of captured views that come without one: recon::Silhouette with these options.
  VisualHullOptions silhouette;
  // A novel view's mask is 255 where the blended warped silhouettes exceed this, in (0, 1).
  // 0.5: inside where the warped masks agree on average, so a pixel that only one warped mask
  // covers (possible at large s) is kept only when its weight dominates.
  double mask_threshold = 0.5;
  // Use the mirror symmetry phi + pi <-> mirrored phi (see above). Without it, targets are
  // interpolated between captured views only, wrapping around the full circle.
  bool use_mirror_symmetry = true;
  // A target within this of a captured (or mirrored captured) view is that view, radians.
  double same_angle_tolerance_rad = 1e-6;
  // Empty if valid, else the first violated constraint (including flow.Check()).
  std::string Check() const;
};

// The view at phi + pi from the view at phi: left-right mirror (cv::flip about the vertical
// axis). Exact for the orthographic rings above (rotation axis on the centre column).
cv::Mat MirrorView(const cv::Mat& image);

// Plain cross-dissolve, the baseline: (1 - s) f_i + s f_k. CV_32F images of one size, s in [0, 1].
cv::Mat CrossDissolve(const cv::Mat& f_i, const cv::Mat& f_k, double s);

// The geometry of one interpolation: captured angles phi_i < phi_k (radians, phi_k - phi_i in
// (0, 2 pi)) and the target phi_j in [phi_i, phi_k].
struct ViewTriple {
  double phi_i_rad = 0.0, phi_k_rad = 0.0, phi_j_rad = 0.0;
  double s() const { return (phi_j_rad - phi_i_rad) / (phi_k_rad - phi_i_rad); }
};

// For every pixel y of the target view, where its content is in view i and in view k (pixel
// coordinates x, y; CV_32FC2 each, the flow's size): x and x + v(x) above.
struct TargetCorrespondence {
  cv::Mat position_i;
  cv::Mat position_k;
};
TargetCorrespondence ComputeTargetCorrespondence(const cv::Mat& flow_i_to_k, const ViewTriple& views,
                                                 const ViewSynthesisOptions& options);

struct InterpolatedView {
  cv::Mat image;       // CV_32F, f_j of eq. 6
  cv::Mat silhouette;  // CV_8U 0/255; empty unless both input silhouettes were given
};
// Eq. 4-6 with a given flow v from f_i to f_k. Silhouettes optional (both or neither; CV_8U).
InterpolatedView InterpolateView(const cv::Mat& f_i, const cv::Mat& f_k, const cv::Mat& flow_i_to_k,
                                 const ViewTriple& views, const ViewSynthesisOptions& options,
                                 const cv::Mat& silhouette_i = cv::Mat(),
                                 const cv::Mat& silhouette_k = cv::Mat());
// The same, computing the flow first (options.flow).
InterpolatedView SynthesizeView(const cv::Mat& f_i, const cv::Mat& f_k, const ViewTriple& views,
                                const ViewSynthesisOptions& options = {},
                                const cv::Mat& silhouette_i = cv::Mat(),
                                const cv::Mat& silhouette_k = cv::Mat());

// omega = exp(-(distance_rad / sigma_rad)^2); 1 at distance 0. distance_rad >= 0.
double ConfidenceWeight(double distance_rad, double sigma_rad);
// Angular distance (radians, in [0, pi]) on the circle from angle_rad to the nearest of
// captured_angles_rad, and to their mirrors (angle + pi) when use_mirror_symmetry.
double DistanceToCaptured(double angle_rad, const std::vector<double>& captured_angles_rad,
                          bool use_mirror_symmetry = true);

// k pi / count for k = 0 .. count - 1: count evenly spaced evaluation angles in [0, pi) (180 for
// every degree, the paper's protocol).
std::vector<double> EvenlySpacedAnglesRad(int count);

struct CapturedView {
  double angle_rad = 0.0;  // phi of the camera (any real value; taken modulo 2 pi)
  cv::Mat image;           // CV_32F, height x width, the same size for every view
  cv::Mat silhouette;      // optional CV_8U 0/255 mask; empty: Silhouette(image, options)
};

struct NovelView {
  double angle_rad = 0.0;  // the requested target angle, as given
  cv::Mat image;           // CV_32F estimate of the projection at angle_rad
  cv::Mat silhouette;      // CV_8U 0/255 mask
  double confidence = 0.0; // omega_j (1 for a captured view)
  bool captured = false;   // the target coincides with a (possibly mirrored) captured view
  // The two captured views it was interpolated from (indices into the captured list) and whether
  // each was used mirrored (as the view at its angle + pi); s the fraction from view_i to view_k.
  // For a captured target view_i == view_k and s == 0.
  int view_i = -1, view_k = -1;
  bool mirrored_i = false, mirrored_k = false;
  double s = 0.0;
};

// Every target view from the captured views: each target is interpolated between its two
// neighbours on the circle of captured (and mirrored) angles; one flow per neighbouring pair,
// computed once and shared by all targets between them. Needs at least two distinct angles on
// that circle (one captured view suffices with the mirror). Throws std::invalid_argument on bad
// options, fewer views, or images of different sizes or types.
std::vector<NovelView> SynthesizeNovelViews(const std::vector<CapturedView>& captured,
                                            const std::vector<double>& target_angles_rad,
                                            const ViewSynthesisOptions& options = {});

}  // namespace tomofluid::recon
