// Recon config: --set overrides on top of a file or the built-in text, and a base config for the
// keys a file leaves out.
#include <fstream>
#include <stdexcept>
#include <string>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "test_checks.hpp"
#include "test_helpers.hpp"
#include "tomofluid/recon/config.hpp"

namespace tomofluid::recon {
namespace {

using testing::ErrorOf;

TEST(ReconConfigOverrides, SetKeysInExistingAndNewSections) {
  testing::TempDir dir("config");
  const std::string path = dir.path() + "/c.yaml";
  std::ofstream(path) << "solver: {method: sart, iterations: 10}\nvelocity:\n  enabled: false\n";
  const ReconConfig c = ReconConfig::Load(
      path, {"solver.iterations=25", "velocity.enabled=true", "temporal.sweeps=7",
             "temporal.flow_level=2", "memory_budget_mb=512", "visual_hull.threshold_fraction=0.25",
             "visual_hull.noise_sigmas=4.5"});
  EXPECT_EQ(c.solver.method, SolverMethod::kSart);
  EXPECT_EQ(c.solver.iterations, 25);
  EXPECT_TRUE(c.velocity);
  EXPECT_EQ(c.temporal.sweeps, 7);
  EXPECT_EQ(c.temporal.flow_level, 2);
  EXPECT_DOUBLE_EQ(c.memory_budget_mb, 512.0);
  EXPECT_DOUBLE_EQ(c.visual_hull.threshold_fraction, 0.25);
  EXPECT_DOUBLE_EQ(c.visual_hull.noise_sigmas, 4.5);
  // The last of two overrides of one key wins; text configs take them too.
  const ReconConfig t = ReconConfig::FromYamlText("solver: {iterations: 3}\n", "<text>",
                                                  {"solver.iterations=4", "solver.iterations=5"});
  EXPECT_EQ(t.solver.iterations, 5);
  EXPECT_EQ(ReconConfig::FromYamlText("", "<empty>", {"solver.iterations=6"}).solver.iterations, 6);
}

// The keys a document leaves out keep the base's values (the CLI's base: the balanced preset);
// the ones it sets, and --set, win; the preset label is the document's or "custom".
TEST(ReconConfigOverrides, MissingKeysKeepTheBase) {
  const ReconConfig base = ReconConfig::FromYamlText(
      "preset: balanced\nsolver: {method: split_bregman_tv, tv_weight: 0.002}\n"
      "temporal: {enabled: true, warp_blend: 0.2}\n",
      "<base>");
  const ReconConfig c = ReconConfig::FromYamlText("solver: {iterations: 20}\n", "<text>",
                                                  {"temporal.sweeps=4"}, &base);
  EXPECT_EQ(c.solver.iterations, 20);
  EXPECT_EQ(c.solver.method, SolverMethod::kSplitBregmanTv);
  EXPECT_DOUBLE_EQ(c.solver.tv_weight, 0.002);
  EXPECT_TRUE(c.temporal.enabled);
  EXPECT_DOUBLE_EQ(c.temporal.warp_blend, 0.2);
  EXPECT_EQ(c.temporal.sweeps, 4);
  EXPECT_EQ(c.preset, "custom");
  EXPECT_EQ(ReconConfig::FromYamlText("preset: mine\n", "<text>", {}, &base).preset, "mine");
  // Without a base the library's defaults fill in.
  EXPECT_EQ(ReconConfig::FromYamlText("solver: {iterations: 20}\n", "<text>").solver.method,
            ReconConfig{}.solver.method);
}

TEST(ReconConfigOverrides, BadOverridesAreOneLineErrors) {
  const std::string text = "solver: {iterations: 3}\n";
  auto error = [&](const std::string& o) {
    return ErrorOf([&] { ReconConfig::FromYamlText(text, "<text>", {o}); });
  };
  for (const std::string o : {"solver.iterations", "=3", ".iterations=3", "solver..x=1",
                              "solver.=1"})
    EXPECT_NE(error(o).find("expected SECTION.KEY=VALUE"), std::string::npos)
        << o << ": " << error(o);
  EXPECT_NE(error("solver.iterations.x=1").find("'iterations' is not a section"), std::string::npos)
      << error("solver.iterations.x=1");
  // Unknown keys and bad values are the reader's errors, naming the override.
  const std::string unknown = error("solver.iteratoins=5");
  EXPECT_NE(unknown.find("--set solver.iteratoins=5"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find("solver.iteratoins: unknown key"), std::string::npos) << unknown;
  EXPECT_NE(error("solver.iterations=abc")
                .find("solver.iterations: found 'abc' (expected an integer or auto)"),
            std::string::npos);
  EXPECT_NE(error("solver.relaxation=[1").find("not valid YAML"), std::string::npos);
  // Out-of-range values name the YAML key, not the C++ field.
  const std::string range = error("solver.tv_weight=1e6");
  EXPECT_NE(range.find("solver.tv_weight: found 1000000 (expected in [0, 100])"), std::string::npos)
      << range;
  EXPECT_NE(error("velocity.lambda=0").find("velocity.lambda: found 0 (expected"),
            std::string::npos)
      << error("velocity.lambda=0");
  for (const auto& [set, message] :
       {std::pair<std::string, std::string>{"novel_views.flow_levels=0",
                                            "novel_views.flow_levels: found 0 (expected >= 1)"},
        {"temporal.flow_level=-1", "temporal.flow_level: found -1 (expected in [0, 15])"},
        {"visual_hull.noise_sigmas=-1", "visual_hull.noise_sigmas"},
        {"novel_views.confidence_sigma_deg=-2",
         "novel_views.confidence_sigma_deg: found -2 (expected finite and > 0)"},
        {"input.flat_frames=[3, 1]",
         "input.flat_frames: expected [first, last], frame indices with 0 <= first <= last"},
        {"input.dark_frames=[0, 1, 2]",
         "input.dark_frames: expected [first, last], frame indices with 0 <= first <= last"}})
    EXPECT_NE(error(set).find(message), std::string::npos) << error(set);
  // The flat as frames of the recording and as a file at once, and overlapping ranges.
  const auto error2 = [&](const std::string& a, const std::string& b) {
    return ErrorOf([&] { ReconConfig::FromYamlText(text, "<text>", {a, b}); });
  };
  EXPECT_NE(error2("input.flat_frames=[0, 9]", "input.flat_field=flat")
                .find("input.flat_frames and input.flat_field are both set"),
            std::string::npos);
  EXPECT_NE(error2("input.flat_frames=[0, 9]", "input.dark_frames=[9, 12]")
                .find("input.flat_frames and input.dark_frames overlap"),
            std::string::npos);
  for (const std::string& e : {unknown, error("solver.iterations")})
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
}

// Methods are enums in code and names only in the file: each name reads into its enum and is
// written back as it was; a misspelt one is the reader's one-line error.
TEST(ReconConfigSchema, MethodNamesReadAndWriteBack) {
  for (const char* name : {"sart", "sirt", "psart_tv", "split_bregman_tv", "mart"}) {
    const ReconConfig c =
        ReconConfig::FromYamlText(fmt::format("solver: {{method: {}}}\n", name), "<text>");
    EXPECT_STREQ(SolverMethodName(c.solver.method), name);
    EXPECT_EQ(c.ToYaml()["solver"]["method"].as<std::string>(), name);
  }
  for (const char* name : {"tomofluid", "warp_and_project"}) {
    const ReconConfig c =
        ReconConfig::FromYamlText(fmt::format("temporal: {{method: {}}}\n", name), "<text>");
    EXPECT_STREQ(TemporalMethodName(c.temporal.method), name);
    EXPECT_EQ(c.ToYaml()["temporal"]["method"].as<std::string>(), name);
  }
  EXPECT_EQ(ErrorOf([] { ReconConfig::FromYamlText("solver: {method: art}\n", "<text>"); }),
            "<text>: solver.method: found 'art' (expected sart, sirt, psart_tv, "
            "split_bregman_tv or mart)");
  EXPECT_EQ(ErrorOf([] { ReconConfig::FromYamlText("temporal: {method: tf}\n", "<text>"); }),
            "<text>: temporal.method: found 'tf' (expected tomofluid or warp_and_project)");
}

// ToYaml writes what FromYaml reads: a preset read back from its own ToYaml is the same config.
TEST(ReconConfigSchema, ToYamlReadsBackToTheSameConfig) {
  for (const char* preset : {"fast", "balanced", "best"}) {
    const ReconConfig c = ReconConfig::Load(std::string(TOMOFLUID_SOURCE_DIR) +
                                            "/configs/recon/" + preset + ".yaml");
    const ReconConfig back = ReconConfig::FromYaml(c.ToYaml(), "<ToYaml>");
    YAML::Emitter a, b;
    a << c.ToYaml();
    b << back.ToYaml();
    EXPECT_EQ(std::string(a.c_str()), std::string(b.c_str())) << preset;
  }
}

}  // namespace
}  // namespace tomofluid::recon
