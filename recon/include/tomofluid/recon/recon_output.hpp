// The output folder of `tomofluid recon` (docs/formats.md), owned by one writer:
//   density/frame_XXXXXX.{npy,vdb}   float32 density (the .vdb also holds the velocity grid)
//   velocity/frame_XXXXXX.npy        float32 (nz, ny, nx, 3), m/s (velocity: enabled)
//   png/frame_XXXXXX_{slices,views,velocity}.png, png/convergence.png
//   volumes.yaml, report.yaml
// The pipeline hands it finished frames; it decides which files each output option asks for.
// Not thread safe. Write errors throw std::runtime_error naming the file.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "tomofluid/recon/config.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/reconstruct.hpp"
#include "tomofluid/recon/volume.hpp"
#include "tomofluid/recon/volume_sequence.hpp"

namespace tomofluid::recon {

class ReconWriter {
 public:
  // Creates out_dir/density, and png/ and velocity/ when the run writes them. with_velocity:
  // each frame's .vdb waits for WriteVelocity, which writes both grids. cameras (the rig's, in
  // the order of WriteDensity's images) name the views in the pictures, with their angles on
  // an orthographic ring; without them the views are numbered.
  ReconWriter(std::string out_dir, const OutputOptions& output, bool with_velocity,
              const std::vector<calib::CameraModel>& cameras = {});

  // One frame's density: .npy, .vdb (unless it waits for the velocity), the mid-slice picture
  // and the measured views (`images`, captured views in rig order) against their reprojection
  // through `projector` (whose first views are the captured ones).
  void WriteDensity(int64_t frame, const Volume& density, const std::vector<cv::Mat>& images,
                    const Projector& projector) const;
  // With output.inputs: one frame's captured views as solved on (rig order) and its visual hull
  // (free voxels in grid order, 1 = inside; empty: no hull, nothing written for it).
  void WriteInputs(int64_t frame, const std::vector<cv::Mat>& images,
                   const std::vector<uint8_t>& hull, const Grid& grid) const;
  // One frame's velocity in m/s with its density: .npy, the .vdb with both grids, the arrows.
  void WriteVelocity(int64_t frame, const Volume& density, const VectorVolume& velocity) const;
  // volumes.yaml (written with output.npy: it indexes the .npy files).
  void WriteSequence(const VolumeSequence& sequence) const;
  // report.yaml: inputs, config, grid, timings, memory, the 4-D solve per round, each frame's
  // solve; with output.png also png/convergence.png (ConvergenceImage).
  void WriteReport(const ReconInputs& inputs, const ReconSummary& summary) const;

  const std::string& dir() const { return dir_; }

 private:
  std::string dir_;
  OutputOptions output_;
  bool with_velocity_;
  std::vector<std::string> view_titles_;  // ViewTitles of the cameras
  std::vector<std::string> camera_names_;  // inputs/ folder names (cam0, cam1, ... without)
};

// The convergence of a run, the numbers of report.yaml as plots side by side: each frame's
// residual ||b - Ax|| / ||b|| per sweep (log), and with the 4-D solve its data residual and
// relative change per round (log) and, for method tomofluid, the x-step's energy and its terms
// per round (log).
cv::Mat ConvergenceImage(const ReconSummary& summary);

}  // namespace tomofluid::recon
