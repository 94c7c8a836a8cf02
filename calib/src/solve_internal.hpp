// The rig solve's private parts, shared by its sources (solve.hpp is the public face):
//   solve_problem.cpp      camera specs, observations, the Ceres problem with its losses and
//                          priors, residuals
//   solve_seed.cpp         seeds: each camera alone, the camera graph, board poses in the world
//   solve_uncertainty.cpp  covariance and what follows from it (projection, pose, ray errors)
//   model_selection.cpp    --model auto
//   solve.cpp              SolveRig: the stages in order, and the per-camera results
//   solve_report.cpp       calib-report.yaml and the files a solve leaves behind
// Private to calib: nothing here is public API.
#pragma once

#include <array>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "mrcal_c.hpp"
#include "tomofluid/calib/camera.hpp"
#include "tomofluid/calib/init.hpp"
#include "tomofluid/calib/solve.hpp"

namespace ceres {
class Problem;
}

namespace tomofluid::calib::internal {

using Rt = std::array<double, 6>;

// Corners a board view needs to give a board pose (6 unknowns; PnP needs 4 points).
inline constexpr size_t kMinCornersForPose = 4;
// Corners a view needs to enter the homography seed (SeedPinhole's own limit).
inline constexpr size_t kMinCornersForSeed = 8;

// ---------------------------------------------------------------------------------------------
// The problem (solve_problem.cpp)

// What the solve needs to know about a camera's projection model.
struct ModelInfo {
  bool orthographic = false;
  mrcal_lensmodel_t lensmodel{};
  int num_intrinsics = 4;
  int min_views = 2;  // board views with >= kMinCornersForSeed corners the model needs
  // Intrinsics from this index on are held at 0 in the first stage (-1: none). The rich models
  // are first solved as their simpler prefix (OPENCV5/8/12 as OPENCV4: k1, k2, p1, p2; the
  // splined model as its stereographic core), then freed: started from a pinhole seed, the
  // rational OPENCV8 terms measurably often settled in a basin with the focal length 0.1-0.2 %
  // off (issue 4's unidentifiable coefficients); mrcal's docs advise the same staging.
  int staged_from = -1;
};

// Parses and vets a camera spec. Throws with "camera 'x': ..." for what the solve cannot fit.
ModelInfo ParseSpec(const RigCameraSpec& spec);

// One corner of one view, flattened.
struct Observation {
  int camera = 0;
  int time = 0;
  int view = 0;  // index into the views
  int tag_id = 0;
  int corner = 0;
  Eigen::Vector3d p_board;
  Eigen::Vector2d pixel;
  bool active = true;
};

// The unknowns of the solve. Board poses seen by two or more cameras live in the world frame;
// a board pose seen by one camera only is that camera's rt_cam_from_board (it ties nothing
// together, and so it needs no camera pose, which keeps single-camera rigs and the per-camera
// pre-solve in one code path).
struct State {
  std::vector<std::vector<double>> intrinsics;
  std::vector<Rt> rt_cam_from_world;
  std::map<int, Rt> rt_world_from_board;             // by time
  std::map<std::pair<int, int>, Rt> rt_cam_from_board;  // by (camera, time)
  // The robust loss's scale per camera, px, once the joint solve has measured the residual
  // spread (RigSolveOptions::loss_scale_sigmas); empty: RigSolveOptions::loss_scale_px.
  std::vector<double> loss_scale_px;
};

// Which cameras saw which board pose (time), over active observations with enough corners.
std::map<int, std::vector<int>> CamerasPerTime(const std::vector<Observation>& observations);

// A camera of `spec` with `intrinsics` at rt_cam_from_world = 0.
CameraModel CameraOf(const RigCameraSpec& spec, const std::vector<double>& intrinsics);

// How one solve treats the unknowns.
struct Stage {
  // Board poses seen by several of the solved cameras live in the world frame (false: every
  // view gets its own rt_cam_from_board, for the per-camera solves).
  bool world_boards = true;
  // Rich models solved as their simpler prefix (ModelInfo::staged_from).
  bool staged = false;
  // Intrinsics held constant (board poses only: the held-out views of cross-validation).
  bool fix_intrinsics = false;
  // If set (a single camera, world_boards false): FocalDistanceCorrelation at the solution.
  double* focal_distance_correlation = nullptr;
  // If set: each solved camera's covariance of [intrinsics, rt_cam_from_world] (ambient, unit
  // residual variance) from ceres::Covariance at the solution (CameraCovariance); empty
  // matrices where it could not be computed.
  std::vector<Eigen::MatrixXd>* camera_covariance = nullptr;
};

struct SolveOutcome {
  bool converged = false;
  double cost = 0;
  std::string summary;
};

// One Ceres solve over the active observations of `cameras` (a subset for the per-camera
// pre-solves), as `stage` says, from and into *state. Throws std::runtime_error if there is
// nothing to solve or Ceres gives no usable solution.
SolveOutcome SolveState(const std::vector<ModelInfo>& models, const std::vector<int>& cameras,
                        const std::vector<Observation>& observations, const Stage& stage,
                        int reference_camera, const RigSolveOptions& options, State* state);

// Residual (projected - observed) of one observation under `state`, or NaN when the board pose is
// not part of the state.
Eigen::Vector2d Residual(const std::vector<ModelInfo>& models, const State& state,
                         const std::map<int, std::vector<int>>& cameras_per_time, bool world_boards,
                         const Observation& o);

// Robust spread of residual coordinates: 1.4826 x median |component|.
double RobustSigma(const std::vector<Eigen::Vector2d>& residuals);

// ---------------------------------------------------------------------------------------------
// Seeds (solve_seed.cpp)

// Board views of one camera with their times, for the seeds.
struct CameraViews {
  std::vector<int> times;
  std::vector<BoardView> views;
};

// The active views of `camera` with >= kMinCornersForPose corners, by time.
CameraViews ViewsOfCamera(const std::vector<Observation>& observations, int camera);

// A telecentric camera sees a planar board through an affine map, pixel = A (x, y) + b with
// A = s P, P the top-left 2 x 2 of rt_cam_from_board's rotation (for equal pixels per metre on
// both axes). P's larger singular value is 1, so s = sigma_max(A); the rotation's third column
// follows up to the sign of its tilt, which no telecentric view of a plane can tell (the Necker
// ambiguity). `flip` picks the sign. Translation: x, y from b; z = 0 (unobservable).
Rt AffineBoardPose(const Eigen::Matrix2d& a, const Eigen::Vector2d& b, double scale,
                   const Eigen::Vector2d& principal, bool flip);

// Least-squares affine map of one view: pixel = A (x, y) + b.
void FitAffine(const BoardView& view, Eigen::Matrix2d* a, Eigen::Vector2d* b);

// Seeds one camera: intrinsics and the rt_cam_from_board of each of its views. `flip_alternative`
// receives, for telecentric cameras, the other tilt sign of each view (empty otherwise).
void SeedCamera(const RigCameraSpec& spec, const ModelInfo& model, const CameraViews& cv,
                std::vector<double>* intrinsics, std::vector<Rt>* rt_cam_from_board,
                std::vector<Rt>* flip_alternative);

// Stage 1 of SolveRig: every camera alone, seeded (SeedCamera), then solved with its own board
// poses (its rich model as its simpler prefix). Sizes and fills state's intrinsics and
// rt_cam_from_board; rt_cam_from_world stays 0. Returns, for telecentric views, the
// rt_cam_from_board of the other tilt sign by (camera, time).
std::map<std::pair<int, int>, Rt> SeedCamerasAlone(const std::vector<RigCameraSpec>& cameras,
                                                    const std::vector<ModelInfo>& models,
                                                    const std::vector<CameraViews>& camera_views,
                                                    const std::vector<Observation>& observations,
                                                    const RigSolveOptions& options, State* state);

// Stage 2 of SolveRig, the camera poses through the camera graph: a maximum spanning tree (edge
// weight = board poses two cameras share) grown from the reference camera, each camera placed
// from the medoid of the poses its shared views give (both tilt signs of a telecentric view,
// `flipped`). The cameras must be connected (CameraIslands).
void PlaceCameras(const std::map<int, std::vector<int>>& cameras_per_time,
                  const std::map<std::pair<int, int>, Rt>& flipped, int reference_camera,
                  State* state);

// Then board poses seen by several cameras move into the world frame (rt_world_from_board), from
// the camera that saw most of the board (preferring perspective cameras, whose board poses have
// no tilt ambiguity).
void BoardPosesIntoWorld(const std::vector<ModelInfo>& models,
                         const std::vector<Observation>& observations,
                         const std::map<int, std::vector<int>>& cameras_per_time, State* state);

// ---------------------------------------------------------------------------------------------
// Uncertainty (solve_uncertainty.cpp)

// min over board poses b of |corr(fx, tz_b)| from Ceres' covariance of `problem` at the
// solution: how well even the best-determined board's distance trades with the focal length.
// NaN if the covariance cannot be computed.
double FocalDistanceCorrelation(ceres::Problem* problem, double* intrinsics,
                                const std::set<std::pair<int, int>>& board_keys, State* state);

// Ceres' covariance of every camera's [intrinsics, rt_cam_from_world] at the solution, for
// unit-variance residuals (scale by the residual variance), the board poses and the other
// cameras marginalized. Empty matrices where it could not be computed.
std::vector<Eigen::MatrixXd> CameraCovariance(ceres::Problem* problem,
                                              const std::vector<int>& cameras, State* state);

// ProjectionUncertainty of `camera` (with its solved pose) under `covariance` (n + 6 square), on
// a 9 x 9 grid of pixels over the imager, for points `range_m` away along each pixel's ray.
ProjectionUncertainty GridUncertainty(const CameraModel& camera, const Eigen::MatrixXd& covariance,
                                      double range_m);

// PoseUncertainty from the pose block of `covariance` (n + 6 square).
PoseUncertainty PoseSigmas(const CameraModel& camera, const Eigen::MatrixXd& covariance);

// The rays' error (CameraSolveStats::ray_uncertainty) of every camera of `result` with a
// covariance, from its rig, stats and rt_world_from_board: in the reconstruction volume
// (options.volume), else in the box of the active board corners seen (where the calibration has
// data).
void AddRayUncertainty(const RigSolveOptions& options,
                       const std::vector<Observation>& observations, RigSolveResult* result);

// ---------------------------------------------------------------------------------------------
// --model auto (model_selection.cpp)

struct ModelChoice {
  std::string model;
  std::string reason;
};

// --model auto for one camera (its active observations, camera index 0): orthographic if a
// pinhole fit is degenerate, else the simplest candidate whose cross-validated RMS is within
// model_selection_tolerance of the best. Throws std::runtime_error naming the camera if it has
// too few board views or no candidate can be fitted.
ModelChoice ChooseModel(const RigCameraSpec& spec, const std::vector<Observation>& observations,
                        const RigSolveOptions& options);

}  // namespace tomofluid::calib::internal
