// The reconstruction config (configs/recon/*.yaml): solver, projector, visual hull, volume,
// input conversion and outputs. Every key is documented in configs/recon/balanced.yaml.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "tomofluid/calib/rig.hpp"
#include "tomofluid/recon/novel_views.hpp"
#include "tomofluid/recon/projector.hpp"
#include "tomofluid/recon/sart.hpp"
#include "tomofluid/recon/temporal.hpp"
#include "tomofluid/recon/volume_flow.hpp"
#include "tomofluid/recon/visual_hull.hpp"

namespace tomofluid::recon {

// How camera pixels become line integrals. Recordings of quantity `optical_depth` are used as
// they are. For `intensity` (transmitted light, absorption imaging) the optical depth is
// tau = -ln((I - dark) / (flat - dark)), with (I - dark) clamped to >= min_transmission *
// (flat - dark) so saturated-dark pixels stay finite.
struct InputOptions {
  double dark_level = 0.0;          // camera counts with no light (sensor offset)
  double flat_level = 0.0;          // counts with light and no fluid; required for intensity
  double min_transmission = 1e-4;   // floor of I/I0; tau <= -ln(1e-4) = 9.2
  std::string Check() const;
};

struct OutputOptions {
  bool npy = true;   // density/frame_XXXXXX.npy
  bool vdb = true;   // density/frame_XXXXXX.vdb (grid "density")
  bool png = true;   // png/ slices and measured-vs-reprojected views
};

struct ReconConfig {
  std::string preset = "custom";  // a label only, copied into report.yaml
  // The `solver` section (the name predates SolverOptions; Solve() runs it).
  SolverOptions solver;  // the `solver` section: one value per key, cut per method (Sart(), ...)
  ProjectorOptions projector;
  bool use_visual_hull = true;
  VisualHullOptions visual_hull;
  // Novel views between the captured ones (orthographic rings only; see novel_views.hpp).
  NovelViewOptions novel_views;
  // The velocity between consecutive reconstructed frames (3-D TV-L1 flow, volume_flow.hpp),
  // written per frame in m/s. Needs two frames or more.
  bool velocity = false;
  VolumeFlowOptions flow;
  // The 4-D solve over all frames (temporal.hpp): the alternating x/u loop of the paper, or the
  // warp-and-project baseline. Its u-step uses `flow`. Needs two frames or more.
  TemporalOptions temporal;
  // Start each frame from the previous frame's result (fewer sweeps to converge on videos).
  bool warm_start = false;
  InputOptions input;
  OutputOptions output;
  // Refuse up front a reconstruction whose estimated memory exceeds this, MB (0: the memory the
  // system has available, MemAvailable in /proc/meminfo).
  double memory_budget_mb = 0.0;
  // Overrides the rig file's volume when set.
  std::optional<calib::VolumeBox> volume;

  std::string Check() const;
  // base: the values of the keys the document leaves out (nullptr: the defaults above; the CLI
  // passes its built-in balanced preset, so a config file need only say what it changes). The
  // preset name is the document's, or "custom".
  static ReconConfig FromYaml(const YAML::Node& node, const std::string& source,
                              const ReconConfig* base = nullptr);
  // `overrides` are "SECTION.KEY=VALUE" (or "KEY=VALUE" for top-level keys) set on the file's
  // YAML before it is read, e.g. "velocity.enabled=true": how the CLI's --set and parameter
  // sweeps change one setting without writing a config. VALUE is read as YAML.
  static ReconConfig Load(const std::string& path, const std::vector<std::string>& overrides = {},
                          const ReconConfig* base = nullptr);
  static ReconConfig FromYamlText(const std::string& text, const std::string& source,
                                  const std::vector<std::string>& overrides = {},
                                  const ReconConfig* base = nullptr);
  YAML::Node ToYaml() const;
};

}  // namespace tomofluid::recon
