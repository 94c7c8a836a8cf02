// What a rig solve leaves behind: calib-report.yaml, and the files of SaveRigSolve (rig.yaml, the
// .cameramodel files, the plots of solve_plots.hpp). The layer above the solve and its plots:
// neither includes this header.
#pragma once

#include <string>
#include <vector>

#include "tomofluid/calib/solve.hpp"

namespace tomofluid::calib {

// calib-report.yaml: per camera the model, views, corners, RMS, robust sigma, the uncertainties,
// worst residuals, and every dropped corner. `notes` (may be empty) are added as a `notes:` list,
// e.g. how the model was chosen; `plots` (file names, may be empty) as a `plots:` list. Throws
// std::runtime_error naming the file if it cannot be written.
void WriteCalibReport(const RigSolveResult& result, const std::vector<std::string>& notes,
                      const std::string& path, const std::vector<std::string>& plots = {});

// Everything a solve leaves behind, in `out_dir` (created if needed): rig.yaml (SaveRig, read
// by `tomofluid recon`), <camera name>.cameramodel for every camera mrcal can model (all but
// orthographic ones; full precision, for mrcal's tools), with `plots` the PNG plots of every
// camera (solve_plots.hpp; named in the report), and calib-report.yaml. Returns the paths
// written. Throws std::runtime_error naming the file that could not be written.
std::vector<std::string> SaveRigSolve(const RigSolveResult& result,
                                      const std::vector<std::string>& notes,
                                      const std::string& out_dir, bool plots = false);

}  // namespace tomofluid::calib
