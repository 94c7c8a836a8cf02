// Novel views in the reconstruction (the paper's L_novel, section 3.1.3, and the novel-view
// part of the reprojection consistency, 3.1.4): cameras at angles no camera captured, on the
// ring of the captured orthographic views, with images and silhouettes from SynthesizeNovelViews
// (view_synthesis.hpp) and confidence weights omega_j.
//
// Ring geometry. The captured cameras must form an orthographic ring about a vertical axis:
// every camera orthographic, of one imager size and one set of intrinsics, looking horizontally
// (viewing direction (sin phi, 0, cos phi) in world), image rows down the world y axis
// (camera y = world -y), and one vertical axis (x = a_x, z = a_z) that every camera images on its
// centre column (cx = (width - 1) / 2), so the view at phi + pi is the mirrored view at phi (the
// identity SynthesizeNovelViews relies on). DetectOrthographicRing checks all of this and says
// which condition fails; the axis comes from a least-squares fit over the cameras (at least two
// angles not 0 or 180 degrees apart). A novel camera at angle phi is the first captured camera
// turned about that axis by phi - phi_0.
//
// Perspective rigs (MakeVirtualOrthographicRig): the captured images are first resampled onto
// virtual orthographic views that share one vertical rotation axis, through the centre of the
// volume box, so that the interpolation runs where its assumption (views on one orthographic
// ring) holds; the novel views are then made between those virtual views. How, and what that
// approximation costs: docs/reconstruction.md, "Novel views on perspective rigs".
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "tomofluid/calib/camera.hpp"
#include "tomofluid/recon/view_synthesis.hpp"
#include "tomofluid/recon/volume.hpp"

namespace tomofluid::recon {

struct OrthographicRingGeometry {
  bool valid = false;
  std::string why_not;               // when !valid: the first condition that fails, one line
  std::vector<double> angles_rad;    // phi of each camera, in [0, 2 pi)
  double axis_x_m = 0.0, axis_z_m = 0.0;
  double axis_error_px = 0.0;        // worst distance of the axis' image from a centre column
};
// Tolerances: directions within 1e-6 of horizontal / vertical, axis within 0.25 px.
OrthographicRingGeometry DetectOrthographicRing(const std::vector<calib::CameraModel>& cameras);

// cameras[0] turned about the ring's axis to look from angle_rad (name: "novel_<degrees>").
calib::CameraModel RingCamera(const std::vector<calib::CameraModel>& cameras,
                              const OrthographicRingGeometry& ring, double angle_rad);

// One virtual orthographic camera per captured camera, all on one ring about the vertical axis
// through the volume box's centre: camera c looks horizontally along the horizontal direction
// from its centre to the axis (angle phi_c), one pixel per voxel, the imager covering the box
// from any angle. Each virtual pixel's ray meets the plane through the axis perpendicular to
// that direction at a point q; the virtual image there is the captured image at q's projection
// (bilinear) times the cosine of the angle between the captured ray through q and the virtual
// ray (a line integral along a slanted ray is longer by 1 / cos). Exact for a density that is
// constant along the virtual rays over the depth of the box; the error grows with the box depth
// over the camera distance (the rays' spread) — nothing for telecentric lenses.
struct VirtualOrthographicRig {
  std::vector<calib::CameraModel> cameras;  // orthographic, one per captured camera
  OrthographicRingGeometry ring;            // of `cameras` (valid)
  // Per camera: CV_32FC2, the captured pixel each virtual pixel reads (-1 off the imager).
  std::vector<cv::Mat> maps;
  // Per camera: CV_32F, cos(captured ray, virtual ray); 0 off the imager.
  std::vector<cv::Mat> path_scale;
  // The largest angle between a used captured ray and its virtual ray.
  double max_obliquity_deg = 0.0;
};
// Throws std::invalid_argument naming the camera when one looks more than 30 degrees off the
// horizontal, sits on the axis, or shares its angle (mod 180 degrees) with another.
VirtualOrthographicRig MakeVirtualOrthographicRig(const std::vector<calib::CameraModel>& cameras,
                                                  const Grid& grid);
// The captured image of `camera` (an optical-depth image, CV_32F, the camera's size) on its
// virtual orthographic view.
cv::Mat ToVirtualView(const VirtualOrthographicRig& rig, int camera, const cv::Mat& image);

struct NovelViewOptions {
  bool enabled = false;
  // Target angles: `count` evenly spaced over [0, 180) degrees (k * 180 / count), less those
  // that coincide with a captured (or mirrored captured) view.
  int count = 12;
  // Multiplies each novel view's confidence omega_j (its weight in the solve, relative to 1 for
  // a captured view).
  double weight = 1.0;
  // The novel views' silhouettes carve the visual hull too (reprojection consistency).
  bool carve_hull = true;
  // The paper's reprojection-consistency constraint (section 3.1.4, Algorithm 1 line 4): before
  // the 4-D solve, each frame's first (TV) volume is rendered at the novel angles, the
  // renders' silhouettes are intersected with the interpolated views' silhouettes, and those
  // masks carve the frame's hull further (ReprojectionHull, visual_hull.hpp); the x-step then
  // solves inside it. Needs the 4-D solve; the novel views may have weight 0 (masks only).
  bool reprojection_hull = false;
  ViewSynthesisOptions synthesis;
  std::string Check() const;
};

struct NovelViewSet {
  std::vector<calib::CameraModel> cameras;  // one per novel view
  std::vector<double> angles_rad;
  std::vector<double> weights;              // options.weight * omega_j
  std::vector<cv::Mat> images;              // CV_32F, the captured size
  std::vector<cv::Mat> silhouettes;         // CV_8U 0/255
};
// The novel views of one frame group. images/silhouettes: the captured views in camera order
// (silhouettes from recon::Silhouette). Throws std::invalid_argument if the ring is not valid.
NovelViewSet MakeNovelViews(const std::vector<calib::CameraModel>& cameras,
                            const OrthographicRingGeometry& ring,
                            const std::vector<cv::Mat>& images,
                            const std::vector<cv::Mat>& silhouettes,
                            const NovelViewOptions& options);

}  // namespace tomofluid::recon
