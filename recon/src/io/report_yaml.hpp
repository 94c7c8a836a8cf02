// report.yaml's per-frame and per-window entries, written by ReconWriter and read back by the
// progress records of a resumable run (pipeline/progress.hpp), so both use one schema.
// Private to the recon library. The readers take what the writers wrote (no validation: the
// files are the program's own).
#pragma once

#include <yaml-cpp/yaml.h>

#include "tomofluid/recon/reconstruct.hpp"

namespace tomofluid::recon::detail {

void EmitOuterIteration(YAML::Emitter& out, const OuterIterationReport& it, bool tomofluid);
void EmitFrame(YAML::Emitter& out, const FrameReport& fr);
// stop_reason, outer_iterations and the joint energy's entries, as keys of the open map.
void EmitRounds(YAML::Emitter& out, const TemporalReport& temporal, bool tomofluid);
void EmitWindow(YAML::Emitter& out, const WindowReport& w, bool tomofluid);

FrameReport FrameFromYaml(const YAML::Node& node);
WindowReport WindowFromYaml(const YAML::Node& node);

}  // namespace tomofluid::recon::detail
