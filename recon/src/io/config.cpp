#include "tomofluid/recon/config.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <optional>
#include <string>
#include <type_traits>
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
  if (!(max_transmission >= 1.0 && max_transmission <= 100.0))
    return fmt::format("input.max_transmission = {}, expected in [1, 100]", max_transmission);
  if (!(saturation_level >= 0.0))
    return fmt::format("input.saturation_level = {}, expected >= 0 (0: full scale)",
                       saturation_level);
  if (weighting != "auto" && weighting != "on" && weighting != "off")
    return fmt::format("input.weighting = '{}', expected auto, on or off", weighting);
  const auto check_range = [](const char* key, const std::vector<int64_t>& range,
                              const std::string& file, const char* file_key) -> std::string {
    if (range.empty()) return {};
    if (range.size() != 2 || range[0] < 0 || range[1] < range[0])
      return fmt::format("input.{}: expected [first, last], frame indices with 0 <= first <= last",
                         key);
    if (!file.empty())
      return fmt::format("input.{} and input.{} are both set (expected one or the other)", key,
                         file_key);
    return {};
  };
  if (std::string e = check_range("flat_frames", flat_frames, flat_field, "flat_field"); !e.empty())
    return e;
  if (std::string e = check_range("dark_frames", dark_frames, dark_frame, "dark_frame"); !e.empty())
    return e;
  if (!flat_frames.empty() && !dark_frames.empty() && flat_frames[0] <= dark_frames[1] &&
      dark_frames[0] <= flat_frames[1])
    return "input.flat_frames and input.dark_frames overlap";
  if (!(gain_counts_per_e >= 0.0) || !(read_noise_counts >= 0.0))
    return fmt::format("input.gain_counts_per_e = {}, input.read_noise_counts = {}: expected "
                       ">= 0 (gain 0: estimated from the images)", gain_counts_per_e,
                       read_noise_counts);
  return {};
}

std::string SequenceOptions::Check() const {
  if (concurrent_frames < 0 || concurrent_frames > 1024)
    return fmt::format("sequence.concurrent_frames = {}, expected in [0, 1024] (0: from the grid "
                       "size and the threads)", concurrent_frames);
  if (unit_frames < 1)
    return fmt::format("sequence.unit_frames = {}, expected >= 1", unit_frames);
  return {};
}

namespace {

// The option structs name a bad field C++-style (SartOptions::tv_weight = ...); a config's
// reader knows it by its YAML key (solver.tv_weight), which for every field a config can set is
// the same name under the section.
std::string WithConfigKeys(const std::string& e) {
  static const std::pair<const char*, const char*> kSections[] = {
      {"SartOptions::", "solver."},
      {"SirtOptions::", "solver."},
      {"PsartTvOptions::", "solver."},
      {"SplitBregmanTvOptions::", "solver."},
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
  for (const std::string& e : {solver.Check(), weight_choice.Check(), projector.Check(),
                               visual_hull.Check(), novel_views.Check(), flow.Check(),
                               temporal.Check(), input.Check(), sequence.Check(),
                               volume ? volume->Check() : std::string()})
    if (!e.empty()) return WithConfigKeys(e);
  return {};
}

namespace {

// An angle kept in radians, written in degrees in the file.
template <typename D>
struct Degrees {
  D* rad;
};
template <typename D>
Degrees<D> InDegrees(D& rad) {
  return {&rad};
}

// A number that may be given as `auto` instead (solver.tv_weight, solver.iterations): the number stays as it was
// (the fallback) and the flag is set.
template <typename D, typename B>
struct AutoOr {
  D* value;
  B* automatic;
};
template <typename D, typename B>
AutoOr<D, B> OrAuto(D& value, B& automatic) {
  return {&value, &automatic};
}

// The config's schema, written once: every section and key in file order. V is a visitor
// (ConfigReader or ConfigWriter) with Section(name), Key(name, field) and EndSection(); C is
// ReconConfig or const ReconConfig. The volume (optional, all or none of its keys) is apart.
template <typename C, typename V>
void VisitConfig(C& c, V& v) {
  v.Key("preset", c.preset);
  v.Key("memory_budget_mb", c.memory_budget_mb);
  v.Section("solver");
  v.Key("method", c.solver.method);
  v.Key("iterations", OrAuto(c.solver.iterations, c.solver.iterations_auto));
  v.Key("relaxation", c.solver.relaxation);
  v.Key("min_relative_change", c.solver.min_relative_change);
  v.Key("nonnegative", c.solver.nonnegative);
  v.Key("plane_by_plane", c.solver.plane_by_plane);
  v.Key("tv_weight", OrAuto(c.solver.tv_weight, c.solver.tv_weight_auto));
  v.Key("tv_weight_two_views", c.solver.tv_weight_two_views);
  v.Key("tv_softness", c.solver.tv_softness);
  v.Key("bregman_penalty", c.solver.bregman_penalty);
  v.Key("bregman_cg_iterations", c.solver.bregman_cg_iterations);
  v.Key("warm_start", c.warm_start);
  v.EndSection();
  v.Section("weight_choice");
  v.Key("candidates", c.weight_choice.candidates);
  v.Key("holdout_fraction", c.weight_choice.holdout_fraction);
  v.Key("block_px", c.weight_choice.block_px);
  v.Key("frames", c.weight_choice.frames);
  v.Key("refine", c.weight_choice.refine);
  v.Key("patience", c.weight_choice.patience);
  v.Key("stop_within_noise", c.weight_choice.stop_within_noise);
  v.Key("weight_within_noise", c.weight_choice.weight_within_noise);
  v.Key("larger_beyond_noise", c.weight_choice.larger_beyond_noise);
  v.Key("smaller_within_noise", c.weight_choice.smaller_within_noise);
  v.Key("one_standard_error", c.weight_choice.one_standard_error);
  v.Key("max_iterations", c.weight_choice.max_iterations);
  v.Key("max_rounds", c.weight_choice.max_rounds);
  v.Key("average_candidates", c.weight_choice.average_candidates);
  v.Key("sweeps_candidates", c.weight_choice.sweeps_candidates);
  v.Key("consistency_candidates", c.weight_choice.consistency_candidates);
  v.Key("holdout_by_frame", c.weight_choice.holdout_by_frame);
  v.EndSection();
  v.Section("projector");
  v.Key("step_voxels", c.projector.step_voxels);
  v.Key("supersample", c.projector.supersample);
  v.Key("simd", c.projector.simd);
  v.Key("pixel_binning", c.projector.pixel_binning);
  v.Key("compare_coarse", c.projector.compare_coarse);
  v.EndSection();
  v.Section("visual_hull");
  v.Key("enabled", c.use_visual_hull);
  v.Key("threshold_fraction", c.visual_hull.threshold_fraction);
  v.Key("dilate_px", c.visual_hull.dilate_px);
  v.Key("noise_sigmas", c.visual_hull.noise_sigmas);
  v.EndSection();
  v.Section("novel_views");
  v.Key("enabled", c.novel_views.enabled);
  v.Key("count", c.novel_views.count);
  v.Key("weight", c.novel_views.weight);
  v.Key("carve_hull", c.novel_views.carve_hull);
  v.Key("reprojection_hull", c.novel_views.reprojection_hull);
  v.Key("confidence_sigma_deg", InDegrees(c.novel_views.synthesis.confidence_sigma_rad));
  v.Key("flow_levels", c.novel_views.synthesis.flow.pyramid_levels);
  v.EndSection();
  v.Section("velocity");
  v.Key("enabled", c.velocity);
  v.Key("lambda", c.flow.lambda);
  v.Key("zeta", c.flow.zeta);
  v.Key("still_below", c.flow.still_below);
  v.Key("project_divergence_free", c.flow.project_divergence_free);
  v.Key("levels", c.flow.levels);
  v.Key("warps", c.flow.warps);
  v.Key("iterations", c.flow.iterations);
  v.EndSection();
  v.Section("temporal");
  v.Key("enabled", c.temporal.enabled);
  v.Key("method", c.temporal.method);
  v.Key("outer_iterations", OrAuto(c.temporal.outer_iterations, c.temporal.outer_iterations_auto));
  v.Key("sweeps", OrAuto(c.temporal.sweeps, c.temporal.sweeps_auto));
  v.Key("consistency_weight",
        OrAuto(c.temporal.consistency_weight, c.temporal.consistency_weight_auto));
  v.Key("smoothness_weight", c.temporal.smoothness_weight);
  v.Key("warp_blend", c.temporal.warp_blend);
  v.Key("flow_level", c.temporal.flow_level);
  v.Key("order", c.temporal.order);
  v.Key("min_relative_change", c.temporal.min_relative_change);
  v.Key("window_frames", c.temporal.window_frames);
  v.Key("halo_frames", c.temporal.halo_frames);
  v.Key("joint_energy", c.temporal.joint_energy);
  v.Key("frame_average", OrAuto(c.temporal.frame_average, c.temporal.frame_average_auto));
  v.EndSection();
  v.Section("input");
  v.Key("dark_level", c.input.dark_level);
  v.Key("flat_level", c.input.flat_level);
  v.Key("min_transmission", c.input.min_transmission);
  v.Key("max_transmission", c.input.max_transmission);
  v.Key("flat_field", c.input.flat_field);
  v.Key("dark_frame", c.input.dark_frame);
  v.Key("flat_frames", c.input.flat_frames);
  v.Key("dark_frames", c.input.dark_frames);
  v.Key("saturation_level", c.input.saturation_level);
  v.Key("mask_bad_pixels", c.input.mask_bad_pixels);
  v.Key("fill_bad_pixels", c.input.fill_bad_pixels);
  v.Key("weighting", c.input.weighting);
  v.Key("gain_counts_per_e", c.input.gain_counts_per_e);
  v.Key("read_noise_counts", c.input.read_noise_counts);
  v.EndSection();
  v.Section("output");
  v.Key("npy", c.output.npy);
  v.Key("vdb", c.output.vdb);
  v.Key("png", c.output.png);
  v.Key("inputs", c.output.inputs);
  v.EndSection();
  v.Section("sequence");
  v.Key("concurrent_frames", c.sequence.concurrent_frames);
  v.Key("unit_frames", c.sequence.unit_frames);
  v.EndSection();
}

// Reads the keys a document has into a config (the others keep their values).
class ConfigReader {
 public:
  explicit ConfigReader(base::YamlMap* root) : root_(root) {}
  void Section(const char* name) {
    section_.emplace(root_->Map(name, fmt::format("a map of {} keys", name)));
  }
  void EndSection() {
    section_->RejectUnknown();
    section_.reset();
  }
  template <typename T>
  void Key(const char* key, T& field) {
    Map().Read(key, &field);
  }
  void Key(const char* key, Degrees<double> field) {
    // Through degrees even when absent, as before: the round trip is part of the value.
    double deg = *field.rad * 180.0 / M_PI;
    Map().Read(key, &deg);
    *field.rad = deg * M_PI / 180.0;
  }
  template <typename D>
  void Key(const char* key, AutoOr<D, bool> field) {
    if (!Map().Has(key)) return;
    const YAML::Node n = Map().Get(key);
    if (n.IsScalar() && n.Scalar() == "auto") {
      *field.automatic = true;
      return;
    }
    Map().Read(key, field.value,
               std::is_integral_v<D> ? "an integer or auto" : "a finite number or auto");
    *field.automatic = false;
  }
  void Key(const char* key, SolverMethod& field) {
    ReadName(key, &field, ParseSolverMethod, "sart, sirt, psart_tv, split_bregman_tv or mart");
  }
  void Key(const char* key, TemporalMethod& field) {
    ReadName(key, &field, ParseTemporalMethod, "tomofluid or warp_and_project");
  }

 private:
  base::YamlMap& Map() { return section_ ? *section_ : *root_; }
  template <typename E, typename Parse>
  void ReadName(const char* key, E* field, Parse parse, const char* expected) {
    std::string name;
    if (!Map().Read(key, &name, expected)) return;
    const std::optional<E> value = parse(name);
    if (!value) Map().Fail(key, fmt::format("found '{}'", name), expected);
    *field = *value;
  }
  base::YamlMap* root_;
  std::optional<base::YamlMap> section_;
};

// Writes every key of a config.
class ConfigWriter {
 public:
  explicit ConfigWriter(YAML::Node* root) : root_(root) {}
  void Section(const char* name) { section_ = (*root_)[name]; }
  void EndSection() { section_.reset(); }
  template <typename T>
  void Key(const char* key, const T& field) {
    Set(key, field);
  }
  void Key(const char* key, Degrees<const double> field) { Set(key, *field.rad * 180.0 / M_PI); }
  template <typename D>
  void Key(const char* key, AutoOr<const D, const bool> field) {
    if (*field.automatic)
      Set(key, std::string("auto"));
    else
      Set(key, *field.value);
  }
  void Key(const char* key, SolverMethod field) { Set(key, std::string(SolverMethodName(field))); }
  void Key(const char* key, TemporalMethod field) {
    Set(key, std::string(TemporalMethodName(field)));
  }

 private:
  // Through the root itself at the top level: a copy of an empty YAML::Node handle is not
  // bound to the same node.
  template <typename T>
  void Set(const char* key, const T& value) {
    if (section_)
      (*section_)[key] = value;
    else
      (*root_)[key] = value;
  }
  YAML::Node* root_;
  std::optional<YAML::Node> section_;
};

}  // namespace

ReconConfig ReconConfig::FromYaml(const YAML::Node& node, const std::string& source,
                                  const ReconConfig* base) {
  ReconConfig c = base ? *base : ReconConfig{};
  c.preset = ReconConfig{}.preset;  // a file without a preset name is a custom config
  base::YamlMap root(node, source, "", "a map of config sections",
                     base::YamlRules::Lenient(), /*absent_ok=*/true);
  ConfigReader reader(&root);
  VisitConfig(c, reader);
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
  ConfigWriter writer(&n);
  VisitConfig(*this, writer);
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
