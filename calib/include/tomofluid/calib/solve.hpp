// The rig solve: every camera's intrinsics, every camera pose and every board pose, jointly, by
// Ceres from board corners seen by several cameras. Initialization needs no user hints
// (init.hpp seeds each camera; a camera graph of simultaneous board views chains the camera
// poses). A robust loss and iterated outlier rejection name every observation they drop. The
// files a solve leaves behind (calib-report.yaml, SaveRigSolve) are solve_report.hpp's.
//
// Frames and units (docs/conventions.md): the world is the reference camera's frame
// (RigSolveOptions::reference_camera, camera 0 by default); poses are mrcal's rt_a_from_b
// (rotation vector in rad, then translation in m); pixels in mrcal's convention (the centre of
// the top-left pixel is (0, 0)).
#pragma once

#include <array>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "tomofluid/calib/board.hpp"
#include "tomofluid/calib/board_fit.hpp"
#include "tomofluid/calib/camera.hpp"
#include "tomofluid/calib/rig.hpp"

namespace tomofluid::calib {

// The model name that asks SolveRig to choose (RigSolveOptions::model_selection_tolerance).
inline constexpr const char* kAutoModel = "auto";

// A camera to calibrate: its imager and the projection model to fit ("orthographic", an mrcal
// lens model name, e.g. "LENSMODEL_OPENCV8", or "auto").
struct RigCameraSpec {
  std::string name;
  int width = 0, height = 0;  // pixels
  std::string lensmodel = "LENSMODEL_OPENCV8";
  // Orthographic only: radial distortion terms to fit, 0 (none), 1 (k1) or 2 (k1, k2); see
  // CameraModel::intrinsics.
  int orthographic_radial_terms = 0;
};

// The board seen by one camera at one instant. Views of different cameras with the same
// `time` saw the board in the same pose: those tie the cameras together.
struct RigView {
  int camera = 0;     // index into the RigCameraSpec list
  int time = 0;       // board pose index (>= 0), shared across cameras
  std::string image;  // where the corners came from, for reports
  std::vector<TagCorner> corners;
};

enum class RobustLoss { kNone, kHuber, kCauchy };

// The loss of a name as `tomofluid calib solve --loss` spells it: "huber", "cauchy" or "none";
// nullopt for any other name.
std::optional<RobustLoss> RobustLossFromName(const std::string& name);

struct RigSolveOptions {
  // The camera whose frame is the world (rt_cam_from_world = 0).
  int reference_camera = 0;
  // Robust loss on each corner's 2-D residual |r|, at scale a: Huber is least squares up to
  // |r| = a and linear beyond; Cauchy weighs a corner by 1 / (1 + |r|^2 / a^2).
  // The first joint solve runs at a = loss_scale_px. With loss_scale_sigmas > 0, each camera's
  // a is then loss_scale_sigmas x the robust sigma of its residuals (as outlier_k's), the rig is
  // solved again, and every outlier round re-measures it. Detector errors have tails (tags at
  // grazing angles, modules near the blur's size: 0.07-1.5 px where the spread is 0.015 px, on
  // the rendered tank rig); least squares lets each of them pull. 2.385 sigma is Cauchy's
  // scale of 95 % efficiency on Gaussian noise. Measured on the tank rig's corners
  // (docs/BENCHMARKS.md): against Huber at 1 px (least squares there), volume error 0.000799
  // -> 0.000758 px, focal length 0.00072 -> 0.00055 %, principal point 0.057 -> 0.046 px.
  // 0: loss_scale_px throughout.
  RobustLoss loss = RobustLoss::kCauchy;
  double loss_scale_px = 1.0;
  double loss_scale_sigmas = 2.385;
  // Outlier rejection: after each solve, corners whose residual norm exceeds
  // outlier_k * sigma are dropped and the rig is solved again, until none is dropped or
  // max_outlier_rounds is reached. sigma is the camera's robust residual spread per coordinate
  // (1.4826 x the median absolute residual coordinate), so detector noise of any level is
  // judged alike. 5 sigma drops ~4e-6 of Gaussian corners (|r| / sigma is Rayleigh) and catches
  // the 0.3-2.7 px biases of tags seen at grazing angles (issue 4). 0 turns rejection off.
  double outlier_k = 5.0;
  int max_outlier_rounds = 6;
  // A corner beyond outlier_k sigma is kept when it lies within outlier_k sigma, and within
  // half its residual, of where the homography of the `outlier_neighbours` corners nearest to
  // it on the board (in its image) puts it: it agrees with the corners around it, so the
  // residual is mostly the model's misfit there (RigSolveResult::systematic, and a warning),
  // which dropping would hide, not a wrong corner.
  // Measured on three Pixel 7 photographs (docs/BENCHMARKS.md): the corners dropped at the
  // imager's edge agreed with an independent detector's within 0.11 px. 0: drop on the
  // residual alone.
  int outlier_neighbours = 12;
  // A weak prior on every distortion coefficient (all intrinsics after fx, fy, cx, cy of mrcal
  // models): each costs (coefficient / sigma)^2 px^2, like one corner's residual of
  // coefficient / sigma px. It keeps the rational OPENCV8/12 terms out of their degenerate
  // valley (measured without it: k1 = 6430 for a true -0.12, and the focal length 0.15 % off,
  // while projections agreed within 0.1 px). 0 turns it off.
  double distortion_prior_sigma = 1.0;
  // --model auto: a camera whose pinhole fit is degenerate (focal length and board distance
  // correlate > 0.99 for every board pose) gets the orthographic model; otherwise each candidate (orthographic,
  // LENSMODEL_PINHOLE, LENSMODEL_OPENCV4, LENSMODEL_OPENCV8) is fitted to the camera alone and
  // scored by its reprojection RMS on held-out board poses (5-fold cross-validation), and the
  // simplest within this fraction of the best score wins. 0.05: with thousands of held-out
  // corners the RMS is known to ~1 %, while a missing distortion term costs tens of percent.
  double model_selection_tolerance = 0.05;
  // Ceres: Levenberg-Marquardt iterations per solve, and threads (0: all cores).
  int max_iterations = 200;
  int threads = 0;
  // The reconstruction volume, in the world frame (the reference camera's): the rays' 1-sigma
  // error is sampled in it and reported in its voxels (RayUncertainty), and the solved rig
  // carries it (rig.yaml's `volume`). Unset: the rays are sampled in the bounding box of the
  // board corners seen, and reported in mm only.
  std::optional<VolumeBox> volume;
  // Empty if valid, else e.g. "RigSolveOptions::loss_scale_px = 0, expected > 0".
  std::string Check() const;
};

// Which corner of which view, and where it was seen: the key of every per-corner report.
struct CornerRef {
  int camera = 0;
  int time = 0;
  std::string image;
  int tag_id = 0;
  int corner = 0;
  double x_px = NAN, y_px = NAN;  // the observed corner
};

// One corner that the outlier rejection dropped.
struct DroppedCorner : CornerRef {
  double residual_px = 0;  // norm of its residual when it was dropped
  int round = 0;           // outlier round that dropped it (1 = after the first solve)
};

// One corner's residual after the final solve, for reports.
struct CornerResidual : CornerRef {
  double dx_px = 0, dy_px = 0;  // projected minus observed
  double norm_px() const;
};

// How far a camera's projections may be off because the solve is uncertain: 1 sigma, the larger
// axis of the pixel covariance J C J^T, from ceres::Covariance of the final solve scaled by the
// residual variance (J = dpixel/dparameters by central differences of CameraModel::Project), on
// a 9 x 9 grid over the imager (5 % in from the edges) for points at range_m along each pixel's
// ray. Two figures: for a point fixed in the camera's own frame (intrinsics only), and for a
// point fixed in the world (intrinsics and the camera pose relative to the reference camera,
// with their correlation; the two agree for the reference camera). NaN where not computed.
struct ProjectionUncertainty {
  double range_m = NAN;     // the median distance of the camera's board poses
  double centre_px = NAN;   // intrinsics only: at the imager centre
  double mean_px = NAN;     // over the grid
  double worst_px = NAN;    // the grid's largest (usually a corner)
  double world_centre_px = NAN;  // intrinsics and pose: at the imager centre
  double world_mean_px = NAN;
  double world_worst_px = NAN;
};

// 1 sigma of a camera's pose relative to the reference camera (zero for the reference camera
// itself: it defines the world), board poses marginalized. Each is the root of the trace of a
// 3 x 3 covariance, i.e. the RMS of the error's length: the small rotation between the true and
// the solved camera frame, the translation of rt_cam_from_world, the camera centre in the world.
struct PoseUncertainty {
  double rotation_deg = NAN;
  double translation_mm = NAN;
  double centre_mm = NAN;
};

// How far the camera's reconstruction rays may pass from where they should, inside a box of the
// world: for points on a regular grid over the box (RayErrorInBox), the ray through the pixel the
// point projects to moves, under the intrinsics' and pose's covariance, by a 2-D displacement
// perpendicular to the ray at the point; its 1-sigma larger axis is the point's error. Only points
// that project into the imager count.
struct RayUncertainty {
  std::string box;  // "volume" (RigSolveOptions::volume) or "boards" (the board corners' box)
  Eigen::Vector3d min_m = Eigen::Vector3d::Constant(NAN), max_m = Eigen::Vector3d::Constant(NAN);
  int points = 0;  // grid points in the camera's view
  double mean_mm = NAN, worst_mm = NAN;
  double voxel_size_m = NAN;  // the volume's; NaN for the board box
  double mean_voxels = NAN, worst_voxels = NAN;  // the same divided by the voxel size
};

struct CameraSolveStats {
  int views = 0;          // board views (images with corners) used
  int corners = 0;        // corners kept in the final solve
  int dropped = 0;        // corners dropped as outliers
  // Root mean square of the residual coordinates of the kept corners (mrcal's definition:
  // sqrt(sum(dx^2 + dy^2) / (2 corners))); with Gaussian detector noise of sigma per
  // coordinate this approaches sigma.
  double rms_px = 0;
  double robust_sigma_px = 0;  // 1.4826 x median |residual coordinate|
  // The robust loss's scale in the final solve (RigSolveOptions::loss_scale_sigmas x the
  // camera's sigma then); NaN where the loss kept RigSolveOptions::loss_scale_px.
  double loss_scale_px = NAN;
  std::vector<CornerResidual> worst;  // the largest residuals, largest first (up to 10)
  // The covariance of [intrinsics, rt_cam_from_world] (n + 6 square, n = intrinsics.size()) at
  // the final solve, board poses and the other cameras marginalized, scaled by the pooled residual
  // variance per coordinate (Ceres assumes unit-variance residuals). Zero in the pose block of the
  // reference camera and in held parameters (an orthographic camera's principal point and z
  // translation). Empty if it could not be computed.
  Eigen::MatrixXd covariance;
  ProjectionUncertainty uncertainty;
  PoseUncertainty pose_uncertainty;
  RayUncertainty ray_uncertainty;
};

struct RigSolveResult {
  Rig rig;  // the solved cameras, in RigCameraSpec order; the reference camera's pose is 0
  // Per camera: "as requested", or why --model auto chose the model (the cross-validated RMS of
  // every candidate, or the pinhole fit's degeneracy).
  std::vector<std::string> model_reasons;
  std::vector<CameraSolveStats> stats;  // per camera
  // world_from_board of every board pose index (NaN where no camera saw it).
  std::vector<std::array<double, 6>> rt_world_from_board;
  std::vector<DroppedCorner> dropped;
  // Corners beyond outlier_k sigma kept because their neighbours share the residual
  // (RigSolveOptions::outlier_neighbours), as the last outlier round found them.
  std::vector<DroppedCorner> systematic;
  std::vector<CornerResidual> residuals;  // every kept corner after the final solve
  int outlier_rounds = 0;  // solves after the first one
  bool converged = false;  // Ceres' last termination: converged (not iteration limit / failure)
  double final_cost = 0;   // Ceres' cost (robustified, 1/2 sum) of the last solve
  std::string ceres_summary;  // Ceres' one-line report of the last solve
  // tagSpacing fitted from the corners of every view (FitTagSpacing), to check the board file.
  TagSpacingFit tag_spacing_fit;
  // What the data says is wrong, one line each (DiagnoseSolve, solve_diagnostics.hpp), also
  // logged as warnings by SolveRig and written to calib-report.yaml. Empty when all is well.
  std::vector<std::string> warnings;
};

// Solves the rig. Throws std::runtime_error with a one-line reason for unusable input: invalid
// options or camera specs; a camera with too few views for its model
// ("camera 'cam1': 2 board views with >= 8 corners (LENSMODEL_OPENCV8 needs >= 3)");
// cameras that share no board pose ("cameras {cam2} share no board pose with {cam0, cam1}").
RigSolveResult SolveRig(const Board& board, const std::vector<RigCameraSpec>& cameras,
                        const std::vector<RigView>& views, const RigSolveOptions& options = {});

// Whether SolveRig can fit `spec`'s model ("auto" included), before any image is read: empty,
// or the reason as SolveRig would give it ("camera 'cam1': model: 'LENSMODEL_FOO' is not a lens
// model (...)"). The imager size is not checked.
std::string CheckSolveModel(const RigCameraSpec& spec);

// The ray error of `camera` (with its pose) under `covariance` (as CameraSolveStats::covariance)
// over a samples_per_axis^3 grid spanning `box` (corners included); box.voxel_size_m may be 0
// (then the voxel figures are NaN). `name` becomes RayUncertainty::box. Throws
// std::runtime_error if the covariance has the wrong size or samples_per_axis < 2.
RayUncertainty RayErrorInBox(const CameraModel& camera, const Eigen::MatrixXd& covariance,
                             const VolumeBox& box, const std::string& name = "volume",
                             int samples_per_axis = 5);

// Board views tied to one camera graph, for error messages and tests: the connected groups of
// cameras (camera indices, ascending; the group of the reference camera first) where two
// cameras are joined when they saw the same board pose (each view >= 4 corners).
std::vector<std::vector<int>> CameraIslands(int num_cameras, const std::vector<RigView>& views,
                                            int reference_camera = 0);

}  // namespace tomofluid::calib
