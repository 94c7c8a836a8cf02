#include "tomofluid/recon/config.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include <fmt/format.h>

#include "tomofluid/base/yaml_reader.hpp"

namespace tomofluid::recon {

std::string InputOptions::Check() const {
  if (!(min_transmission > 0.0 && min_transmission < 1.0))
    return fmt::format("input.min_transmission = {}, expected in (0, 1)", min_transmission);
  if (flat_level != 0.0 && !(flat_level > dark_level))
    return fmt::format("input.flat_level = {} must exceed input.dark_level = {}", flat_level,
                       dark_level);
  return {};
}

namespace {

// The option structs name a bad field C++-style (SartOptions::tv_weight = ...); a config's
// reader knows it by its YAML key (solver.tv_weight), which for every field a config can set is
// the same name under the section.
std::string WithConfigKeys(const std::string& e) {
  static const std::pair<const char*, const char*> kSections[] = {
      {"SartOptions::", "solver."},
      {"ProjectorOptions::", "projector."},
      {"VisualHullOptions::", "visual_hull."},
      {"VolumeFlowOptions::", "velocity."}};
  for (const auto& [cpp, yaml] : kSections)
    if (e.rfind(cpp, 0) == 0) return yaml + e.substr(std::string(cpp).size());
  return e;
}

}  // namespace

std::string ReconConfig::Check() const {
  if (!(memory_budget_mb >= 0.0))
    return fmt::format("memory_budget_mb = {}, expected >= 0 (0: what the system has available)",
                       memory_budget_mb);
  for (const std::string& e : {sart.Check(), projector.Check(), visual_hull.Check(),
                               novel_views.Check(), flow.Check(), temporal.Check(), input.Check(),
                               volume ? volume->Check() : std::string()})
    if (!e.empty()) return WithConfigKeys(e);
  return {};
}

ReconConfig ReconConfig::FromYaml(const YAML::Node& node, const std::string& source,
                                  const ReconConfig* base) {
  ReconConfig c = base ? *base : ReconConfig{};
  c.preset = ReconConfig{}.preset;  // a file without a preset name is a custom config
  base::YamlMap root(node, source, "", "a map of config sections",
                     base::YamlRules::Lenient(), /*absent_ok=*/true);
  root.Read("preset", &c.preset);
  root.Read("memory_budget_mb", &c.memory_budget_mb);
  {
    auto m = root.Map("solver", "a map of solver keys");
    m.Read("method", &c.sart.method);
    m.Read("iterations", &c.sart.iterations);
    m.Read("relaxation", &c.sart.relaxation);
    m.Read("min_relative_change", &c.sart.min_relative_change);
    m.Read("nonnegative", &c.sart.nonnegative);
    m.Read("plane_by_plane", &c.sart.plane_by_plane);
    m.Read("tv_weight", &c.sart.tv_weight);
    m.Read("tv_softness", &c.sart.tv_softness);
    m.Read("bregman_penalty", &c.sart.bregman_penalty);
    m.Read("bregman_cg_iterations", &c.sart.bregman_cg_iterations);
    m.Read("warm_start", &c.warm_start);
    m.RejectUnknown();
  }
  {
    auto m = root.Map("projector", "a map of projector keys");
    m.Read("step_voxels", &c.projector.step_voxels);
    m.Read("supersample", &c.projector.supersample);
    m.RejectUnknown();
  }
  {
    auto m = root.Map("visual_hull", "a map of visual_hull keys");
    m.Read("enabled", &c.use_visual_hull);
    m.Read("threshold_fraction", &c.visual_hull.threshold_fraction);
    m.Read("dilate_px", &c.visual_hull.dilate_px);
    m.RejectUnknown();
  }
  {
    auto m = root.Map("novel_views", "a map of novel_views keys");
    m.Read("enabled", &c.novel_views.enabled);
    m.Read("count", &c.novel_views.count);
    m.Read("weight", &c.novel_views.weight);
    m.Read("carve_hull", &c.novel_views.carve_hull);
    double sigma_deg = c.novel_views.synthesis.confidence_sigma_rad * 180.0 / M_PI;
    m.Read("confidence_sigma_deg", &sigma_deg);
    c.novel_views.synthesis.confidence_sigma_rad = sigma_deg * M_PI / 180.0;
    m.Read("flow_levels", &c.novel_views.synthesis.flow.pyramid_levels);
    m.RejectUnknown();
  }
  {
    auto m = root.Map("velocity", "a map of velocity keys");
    m.Read("enabled", &c.velocity);
    m.Read("lambda", &c.flow.lambda);
    m.Read("zeta", &c.flow.zeta);
    m.Read("still_below", &c.flow.still_below);
    m.Read("project_divergence_free", &c.flow.project_divergence_free);
    m.Read("levels", &c.flow.levels);
    m.Read("warps", &c.flow.warps);
    m.Read("iterations", &c.flow.iterations);
    m.RejectUnknown();
  }
  {
    auto m = root.Map("temporal", "a map of temporal keys");
    m.Read("enabled", &c.temporal.enabled);
    m.Read("method", &c.temporal.method);
    m.Read("outer_iterations", &c.temporal.outer_iterations);
    m.Read("sweeps", &c.temporal.sweeps);
    m.Read("consistency_weight", &c.temporal.consistency_weight);
    m.Read("smoothness_weight", &c.temporal.smoothness_weight);
    m.Read("warp_blend", &c.temporal.warp_blend);
    m.Read("order", &c.temporal.order);
    m.Read("min_relative_change", &c.temporal.min_relative_change);
    m.RejectUnknown();
  }
  {
    auto m = root.Map("input", "a map of input keys");
    m.Read("dark_level", &c.input.dark_level);
    m.Read("flat_level", &c.input.flat_level);
    m.Read("min_transmission", &c.input.min_transmission);
    m.RejectUnknown();
  }
  {
    auto m = root.Map("output", "a map of output keys");
    m.Read("npy", &c.output.npy);
    m.Read("vdb", &c.output.vdb);
    m.Read("png", &c.output.png);
    m.RejectUnknown();
  }
  if (root.Has("volume")) {
    auto m = root.Map("volume", "a map with min_m, max_m, voxel_size_m", /*required=*/true);
    calib::VolumeBox box;
    const char* kPoint = "[x, y, z] in metres (a volume needs min_m, max_m and voxel_size_m)";
    for (auto [key, point] : {std::pair{"min_m", &box.min_m}, std::pair{"max_m", &box.max_m}}) {
      const auto v = m.Required<std::vector<double>>(key, kPoint);
      if (v.size() != 3) m.Fail(key, fmt::format("found a list of {}", v.size()), "[x, y, z]");
      *point = Eigen::Vector3d(v[0], v[1], v[2]);
    }
    box.voxel_size_m = m.Required<double>("voxel_size_m", "a voxel edge length in metres");
    m.RejectUnknown();
    c.volume = box;
  }
  root.RejectUnknown();
  if (const std::string e = c.Check(); !e.empty()) root.FailCheck(e);
  return c;
}

namespace {

// Sets each "a.b=value" of `overrides` on `root` (maps created as needed); throws one line
// naming the override that is malformed.
void ApplyOverrides(YAML::Node root, const std::vector<std::string>& overrides,
                    const std::string& source) {
  for (const std::string& o : overrides) {
    const size_t eq = o.find('=');
    const std::string path = o.substr(0, eq);
    if (eq == std::string::npos || path.empty() || path.front() == '.' || path.back() == '.' ||
        path.find("..") != std::string::npos)
      throw std::runtime_error(
          fmt::format("{}: --set '{}': expected SECTION.KEY=VALUE, e.g. velocity.enabled=true",
                      source, o));
    YAML::Node value;
    try {
      value = YAML::Load(o.substr(eq + 1));
    } catch (const YAML::ParserException& e) {
      throw std::runtime_error(
          fmt::format("{}: --set '{}': the value is not valid YAML: {}", source, o, e.msg));
    }
    std::vector<std::string> keys;
    for (size_t start = 0; start <= path.size();) {
      const size_t dot = std::min(path.find('.', start), path.size());
      keys.push_back(path.substr(start, dot - start));
      start = dot + 1;
    }
    // Walk with fresh handles (yaml-cpp's operator= on a node handle would overwrite the node).
    std::vector<YAML::Node> chain = {root};
    for (size_t i = 0; i + 1 < keys.size(); ++i) {
      YAML::Node child = chain.back()[keys[i]];
      if (child && !child.IsMap() && !child.IsNull())
        throw std::runtime_error(fmt::format("{}: --set '{}': '{}' is not a section", source, o,
                                             keys[i]));
      if (!child || child.IsNull()) chain.back()[keys[i]] = YAML::Node(YAML::NodeType::Map);
      chain.push_back(chain.back()[keys[i]]);
    }
    chain.back()[keys.back()] = value;
  }
}

std::string WithOverrides(const std::string& source, const std::vector<std::string>& overrides) {
  if (overrides.empty()) return source;
  std::string s = source + " with --set";
  for (const std::string& o : overrides) s += " " + o;
  return s;
}

// The parsed document (an empty one as an empty map) with the overrides applied, then read.
ReconConfig FromYamlWithOverrides(YAML::Node node, const std::string& source,
                                  const std::vector<std::string>& overrides,
                                  const ReconConfig* base) {
  if (!node || node.IsNull()) node = YAML::Node(YAML::NodeType::Map);
  ApplyOverrides(node, overrides, source);
  return ReconConfig::FromYaml(node, WithOverrides(source, overrides), base);
}

}  // namespace

ReconConfig ReconConfig::Load(const std::string& path, const std::vector<std::string>& overrides,
                              const ReconConfig* base) {
  return FromYamlWithOverrides(base::LoadYamlFile(path), path, overrides, base);
}

ReconConfig ReconConfig::FromYamlText(const std::string& text, const std::string& source,
                                      const std::vector<std::string>& overrides,
                                      const ReconConfig* base) {
  return FromYamlWithOverrides(base::ParseYamlText(text, source), source, overrides, base);
}

YAML::Node ReconConfig::ToYaml() const {
  YAML::Node n;
  n["preset"] = preset;
  n["memory_budget_mb"] = memory_budget_mb;
  n["solver"]["method"] = sart.method;
  n["solver"]["iterations"] = sart.iterations;
  n["solver"]["relaxation"] = sart.relaxation;
  n["solver"]["min_relative_change"] = sart.min_relative_change;
  n["solver"]["nonnegative"] = sart.nonnegative;
  n["solver"]["plane_by_plane"] = sart.plane_by_plane;
  n["solver"]["tv_weight"] = sart.tv_weight;
  n["solver"]["tv_softness"] = sart.tv_softness;
  n["solver"]["bregman_penalty"] = sart.bregman_penalty;
  n["solver"]["bregman_cg_iterations"] = sart.bregman_cg_iterations;
  n["solver"]["warm_start"] = warm_start;
  n["projector"]["step_voxels"] = projector.step_voxels;
  n["projector"]["supersample"] = projector.supersample;
  n["visual_hull"]["enabled"] = use_visual_hull;
  n["visual_hull"]["threshold_fraction"] = visual_hull.threshold_fraction;
  n["visual_hull"]["dilate_px"] = visual_hull.dilate_px;
  n["novel_views"]["enabled"] = novel_views.enabled;
  n["novel_views"]["count"] = novel_views.count;
  n["novel_views"]["weight"] = novel_views.weight;
  n["novel_views"]["carve_hull"] = novel_views.carve_hull;
  n["novel_views"]["confidence_sigma_deg"] = novel_views.synthesis.confidence_sigma_rad * 180.0 / M_PI;
  n["novel_views"]["flow_levels"] = novel_views.synthesis.flow.pyramid_levels;
  n["velocity"]["enabled"] = velocity;
  n["velocity"]["lambda"] = flow.lambda;
  n["velocity"]["zeta"] = flow.zeta;
  n["velocity"]["still_below"] = flow.still_below;
  n["velocity"]["project_divergence_free"] = flow.project_divergence_free;
  n["velocity"]["levels"] = flow.levels;
  n["velocity"]["warps"] = flow.warps;
  n["velocity"]["iterations"] = flow.iterations;
  n["temporal"]["enabled"] = temporal.enabled;
  n["temporal"]["method"] = temporal.method;
  n["temporal"]["outer_iterations"] = temporal.outer_iterations;
  n["temporal"]["sweeps"] = temporal.sweeps;
  n["temporal"]["consistency_weight"] = temporal.consistency_weight;
  n["temporal"]["smoothness_weight"] = temporal.smoothness_weight;
  n["temporal"]["warp_blend"] = temporal.warp_blend;
  n["temporal"]["order"] = temporal.order;
  n["temporal"]["min_relative_change"] = temporal.min_relative_change;
  n["input"]["dark_level"] = input.dark_level;
  n["input"]["flat_level"] = input.flat_level;
  n["input"]["min_transmission"] = input.min_transmission;
  n["output"]["npy"] = output.npy;
  n["output"]["vdb"] = output.vdb;
  n["output"]["png"] = output.png;
  if (volume) {
    for (int i = 0; i < 3; ++i) {
      n["volume"]["min_m"].push_back(volume->min_m[i]);
      n["volume"]["max_m"].push_back(volume->max_m[i]);
    }
    n["volume"]["voxel_size_m"] = volume->voxel_size_m;
  }
  return n;
}

}  // namespace tomofluid::recon
