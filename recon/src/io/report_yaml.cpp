#include "io/report_yaml.hpp"

namespace tomofluid::recon::detail {

namespace {

void EmitJointEnergy(YAML::Emitter& out, const char* key, const JointEnergy& e) {
  out << YAML::Key << key << YAML::Value << YAML::Flow << YAML::BeginMap;
  out << YAML::Key << "data" << YAML::Value << e.data;
  out << YAML::Key << "novel" << YAML::Value << e.novel;
  out << YAML::Key << "tv" << YAML::Value << e.tv;
  out << YAML::Key << "consistency" << YAML::Value << e.consistency;
  out << YAML::Key << "temporal_l2" << YAML::Value << e.temporal_l2;
  out << YAML::Key << "flow_tv" << YAML::Value << e.flow_tv;
  out << YAML::Key << "flow_divergence" << YAML::Value << e.flow_divergence;
  out << YAML::Key << "total" << YAML::Value << e.Total();
  out << YAML::EndMap;
}

JointEnergy JointEnergyFromYaml(const YAML::Node& n) {
  JointEnergy e;
  if (!n) return e;
  e.data = n["data"].as<double>(0.0);
  e.novel = n["novel"].as<double>(0.0);
  e.tv = n["tv"].as<double>(0.0);
  e.consistency = n["consistency"].as<double>(0.0);
  e.temporal_l2 = n["temporal_l2"].as<double>(0.0);
  e.flow_tv = n["flow_tv"].as<double>(0.0);
  e.flow_divergence = n["flow_divergence"].as<double>(0.0);
  return e;
}

}  // namespace

// One round of the 4-D solve: the terms of the energy it lowers and its timings.
void EmitOuterIteration(YAML::Emitter& out, const OuterIterationReport& it, bool tomofluid) {
  out << YAML::Flow << YAML::BeginMap;
  out << YAML::Key << "data_residual" << YAML::Value << it.data_residual;
  out << YAML::Key << "total_variation" << YAML::Value << it.total_variation;
  out << YAML::Key << "consistency" << YAML::Value << it.consistency;
  out << YAML::Key << "temporal_l2" << YAML::Value << it.temporal_l2;
  out << YAML::Key << "flow_data" << YAML::Value << it.flow_data;
  out << YAML::Key << "flow_tv" << YAML::Value << it.flow_tv;
  out << YAML::Key << "flow_divergence" << YAML::Value << it.flow_divergence;
  if (tomofluid) {
    out << YAML::Key << "energy_data" << YAML::Value << it.x_energy.data;
    out << YAML::Key << "energy_tv" << YAML::Value << it.x_energy.tv;
    out << YAML::Key << "energy_anchors" << YAML::Value << it.x_energy.anchors;
    out << YAML::Key << "energy" << YAML::Value << it.x_energy.Total();
  }
  out << YAML::Key << "relative_change" << YAML::Value << it.relative_change;
  out << YAML::Key << "flow_s" << YAML::Value << it.flow_s;
  out << YAML::Key << "x_step_s" << YAML::Value << it.x_step_s;
  if (it.joint.Total() != 0.0) {  // temporal.joint_energy
    out << YAML::Key << "joint_energy_after_flow" << YAML::Value << it.joint_after_flow;
    EmitJointEnergy(out, "joint_energy", it.joint);
    out << YAML::Key << "energy_s" << YAML::Value << it.energy_s;
  }
  out << YAML::EndMap;
}

// One frame: its timings, the first solve's convergence and the velocity's energies.
void EmitFrame(YAML::Emitter& out, const FrameReport& fr) {
  out << YAML::BeginMap;
  out << YAML::Key << "frame" << YAML::Value << fr.frame_index;
  out << YAML::Key << "total_s" << YAML::Value << fr.total_s;
  out << YAML::Key << "load_s" << YAML::Value << fr.load_s;
  out << YAML::Key << "hull_s" << YAML::Value << fr.hull_s;
  if (fr.velocity_s > 0.0) out << YAML::Key << "velocity_s" << YAML::Value << fr.velocity_s;
  if (fr.novel_views > 0) {
    out << YAML::Key << "novel_views" << YAML::Value << fr.novel_views;
    out << YAML::Key << "novel_views_s" << YAML::Value << fr.novel_views_s;
  }
  out << YAML::Key << "solve_s" << YAML::Value << fr.solve.solve_s;
  out << YAML::Key << "write_s" << YAML::Value << fr.write_s;
  out << YAML::Key << "iterations" << YAML::Value << fr.solve.iterations;
  out << YAML::Key << "stop_reason" << YAML::Value << fr.solve.stop_reason;
  out << YAML::Key << "plane_by_plane" << YAML::Value << fr.solve.plane_by_plane;
  out << YAML::Key << "hull_fraction" << YAML::Value << fr.hull_fraction;
  out << YAML::Key << "residual" << YAML::Value << YAML::Flow << fr.solve.residual;
  out << YAML::Key << "relative_change" << YAML::Value << YAML::Flow << fr.solve.relative_change;
  if (!fr.flow.data_term.empty()) {
    out << YAML::Key << "velocity_energy" << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "data" << YAML::Value << YAML::Flow << fr.flow.data_term;
    out << YAML::Key << "tv" << YAML::Value << YAML::Flow << fr.flow.tv_term;
    out << YAML::Key << "divergence" << YAML::Value << YAML::Flow << fr.flow.divergence_term;
    out << YAML::EndMap;
  }
  if (!fr.solve.total_variation.empty())
    out << YAML::Key << "total_variation" << YAML::Value << YAML::Flow << fr.solve.total_variation;
  out << YAML::EndMap;
}


void EmitRounds(YAML::Emitter& out, const TemporalReport& temporal, bool tomofluid) {
  out << YAML::Key << "stop_reason" << YAML::Value << temporal.stop_reason;
  if (temporal.frame_average > 0.0)
    out << YAML::Key << "frame_average" << YAML::Value << temporal.frame_average;
  out << YAML::Key << "outer_iterations" << YAML::Value << YAML::BeginSeq;
  for (const OuterIterationReport& it : temporal.outer) EmitOuterIteration(out, it, tomofluid);
  out << YAML::EndSeq;
  if (temporal.outer.empty() || temporal.energy_weights.alpha.empty()) return;  // none evaluated
  EmitJointEnergy(out, "joint_energy_initial", temporal.energy_initial);
  if (temporal.has_final) EmitJointEnergy(out, "joint_energy_final", temporal.energy_final);
  out << YAML::Key << "joint_energy_fell" << YAML::Value << temporal.energy_fell;
  const JointEnergyWeights& w = temporal.energy_weights;
  out << YAML::Key << "joint_energy_weights" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "alpha" << YAML::Value << YAML::Flow << w.alpha;
  out << YAML::Key << "delta" << YAML::Value << YAML::Flow << w.delta;
  out << YAML::Key << "beta" << YAML::Value << YAML::Flow << w.beta;
  out << YAML::Key << "gamma" << YAML::Value << YAML::Flow << w.gamma;
  out << YAML::Key << "zeta" << YAML::Value << YAML::Flow << w.zeta;
  out << YAML::EndMap;
}

void EmitWindow(YAML::Emitter& out, const WindowReport& w, bool tomofluid) {
  out << YAML::BeginMap;
  out << YAML::Key << "frames" << YAML::Value << YAML::Flow << YAML::BeginSeq << w.first_frame
      << w.last_frame << YAML::EndSeq;
  out << YAML::Key << "solved" << YAML::Value << YAML::Flow << YAML::BeginSeq << w.solved_first
      << w.solved_last << YAML::EndSeq;
  out << YAML::Key << "total_s" << YAML::Value << w.solve_s;
  EmitRounds(out, w.temporal, tomofluid);
  out << YAML::EndMap;
}

namespace {

template <typename T>
void ReadIf(const YAML::Node& n, const char* key, T* value) {
  if (n[key]) *value = n[key].as<T>();
}

OuterIterationReport OuterIterationFromYaml(const YAML::Node& n) {
  OuterIterationReport it;
  ReadIf(n, "data_residual", &it.data_residual);
  ReadIf(n, "total_variation", &it.total_variation);
  ReadIf(n, "consistency", &it.consistency);
  ReadIf(n, "temporal_l2", &it.temporal_l2);
  ReadIf(n, "flow_data", &it.flow_data);
  ReadIf(n, "flow_tv", &it.flow_tv);
  ReadIf(n, "flow_divergence", &it.flow_divergence);
  ReadIf(n, "energy_data", &it.x_energy.data);
  ReadIf(n, "energy_tv", &it.x_energy.tv);
  ReadIf(n, "energy_anchors", &it.x_energy.anchors);
  ReadIf(n, "relative_change", &it.relative_change);
  ReadIf(n, "flow_s", &it.flow_s);
  ReadIf(n, "x_step_s", &it.x_step_s);
  ReadIf(n, "joint_energy_after_flow", &it.joint_after_flow);
  it.joint = JointEnergyFromYaml(n["joint_energy"]);
  ReadIf(n, "energy_s", &it.energy_s);
  return it;
}

}  // namespace

FrameReport FrameFromYaml(const YAML::Node& n) {
  FrameReport fr;
  ReadIf(n, "frame", &fr.frame_index);
  ReadIf(n, "total_s", &fr.total_s);
  ReadIf(n, "load_s", &fr.load_s);
  ReadIf(n, "hull_s", &fr.hull_s);
  ReadIf(n, "velocity_s", &fr.velocity_s);
  ReadIf(n, "novel_views", &fr.novel_views);
  ReadIf(n, "novel_views_s", &fr.novel_views_s);
  ReadIf(n, "solve_s", &fr.solve.solve_s);
  ReadIf(n, "write_s", &fr.write_s);
  ReadIf(n, "iterations", &fr.solve.iterations);
  ReadIf(n, "stop_reason", &fr.solve.stop_reason);
  ReadIf(n, "plane_by_plane", &fr.solve.plane_by_plane);
  ReadIf(n, "hull_fraction", &fr.hull_fraction);
  ReadIf(n, "residual", &fr.solve.residual);
  ReadIf(n, "relative_change", &fr.solve.relative_change);
  ReadIf(n, "total_variation", &fr.solve.total_variation);
  if (const YAML::Node v = n["velocity_energy"]) {
    ReadIf(v, "data", &fr.flow.data_term);
    ReadIf(v, "tv", &fr.flow.tv_term);
    ReadIf(v, "divergence", &fr.flow.divergence_term);
  }
  return fr;
}

WindowReport WindowFromYaml(const YAML::Node& n) {
  WindowReport w;
  w.first_frame = n["frames"][0].as<int64_t>();
  w.last_frame = n["frames"][1].as<int64_t>();
  w.solved_first = n["solved"][0].as<int64_t>();
  w.solved_last = n["solved"][1].as<int64_t>();
  ReadIf(n, "total_s", &w.solve_s);
  ReadIf(n, "stop_reason", &w.temporal.stop_reason);
  ReadIf(n, "frame_average", &w.temporal.frame_average);
  for (const YAML::Node& it : n["outer_iterations"]) w.temporal.outer.push_back(OuterIterationFromYaml(it));
  w.temporal.energy_initial = JointEnergyFromYaml(n["joint_energy_initial"]);
  w.temporal.has_final = bool(n["joint_energy_final"]);
  w.temporal.energy_final = JointEnergyFromYaml(n["joint_energy_final"]);
  ReadIf(n, "joint_energy_fell", &w.temporal.energy_fell);
  if (const YAML::Node wn = n["joint_energy_weights"]) {
    JointEnergyWeights& jw = w.temporal.energy_weights;
    ReadIf(wn, "alpha", &jw.alpha);
    ReadIf(wn, "delta", &jw.delta);
    ReadIf(wn, "beta", &jw.beta);
    ReadIf(wn, "gamma", &jw.gamma);
    ReadIf(wn, "zeta", &jw.zeta);
  }
  return w;
}

}  // namespace tomofluid::recon::detail
