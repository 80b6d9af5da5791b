// The `fiore` command line. Only this file includes CLI11: commands take plain option structs.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "apps/exit_codes.hpp"
#include "apps/kin_commands.hpp"
#include "apps/twin_commands.hpp"
#include "apps/world_commands.hpp"
#include "core/error.hpp"
#include "core/log.hpp"

namespace {

int exitCodeFor(fiore::ErrorCode code) {
  using fiore::ErrorCode;
  switch (code) {
    case ErrorCode::kNoSolution: return fiore::apps::kExitNoSolution;
    case ErrorCode::kInternal: return fiore::apps::kExitInternal;
    default: return fiore::apps::kExitBadInput;
  }
}

// Words no (sub)command consumed, innermost parsed subcommand first.
std::vector<std::string> unparsedWords(const CLI::App& app) {
  for (const CLI::App* sub : app.get_subcommands()) {
    auto words = unparsedWords(*sub);
    if (!words.empty()) return words;
  }
  return app.remaining();
}

}  // namespace

int main(int argc, char** argv) {
  using namespace fiore::apps;
  CLI::App app{
      "fiore: digital twin and planning service for a zucchini-flower harvesting robot.\n"
      "Frames follow REP-103/105; units are SI. Exit codes: 0 ok, 1 job failed, 2 usage,\n"
      "3 rejected input, 4 no solution, 70 internal error."};
  app.require_subcommand(1);
  bool verbose = false;
  app.add_flag("-v,--verbose", verbose, "Debug logging on stderr");
  app.set_version_flag("--version", std::string("fiore ") + FIORE_VERSION);

  // fiore world ...
  auto* world = app.add_subcommand("world", "Greenhouse worlds: generate, describe");
  world->require_subcommand(1);
  WorldGenerateOptions gen;
  auto* generate = world->add_subcommand(
      "generate", "Generate URDFs, ground truth, floor map and map.png from a spec");
  generate->add_option("--spec", gen.specPath, "Greenhouse spec (JSON); default: embedded world")
      ->check(CLI::ExistingFile);
  generate->add_option("--out", gen.outDir, "Output directory")->capture_default_str();
  generate->add_option("--seed", gen.seed, "Override the spec's random seed");
  generate->add_option("--map-resolution", gen.mapPixelsPerMetre, "map.png pixels per metre")
      ->capture_default_str()
      ->check(CLI::Range(5.0, 400.0));
  WorldDescribeOptions desc;
  auto* describe = world->add_subcommand(
      "describe", "Counts, bounds and a top-down map of a spec or a generated world directory");
  describe->add_option("source", desc.specPath,
                       "Spec file or generated world directory; default: embedded world");
  describe->add_option("--png", desc.mapPng, "Write the top-down map PNG here");
  describe->add_flag("--json", desc.json, "Print the summary as JSON");
  describe->add_option("--map-resolution", desc.mapPixelsPerMetre, "PNG pixels per metre")
      ->capture_default_str()
      ->check(CLI::Range(5.0, 400.0));
  auto* defaultSpec = world->add_subcommand("default-spec", "Print the embedded default spec");

  // fiore kin ...
  auto* kin = app.add_subcommand("kin", "Arm kinematics of fiore_mm (JSON on stdout)");
  kin->require_subcommand(1);
  KinFkOptions fk;
  auto* fkCmd = kin->add_subcommand("fk", "Forward kinematics: tool0 pose in arm_base_link");
  fkCmd->add_option("q", fk.q, "Six joint angles in radians")->required()->expected(6);
  KinIkOptions ik;
  auto* ikCmd = kin->add_subcommand("ik", "All closed-form inverse kinematics solutions");
  ikCmd->add_option("--xyz", ik.position, "tool0 position in arm_base_link, m")
      ->required()
      ->expected(3);
  auto* quatOpt = ikCmd->add_option("--quat", ik.quaternion, "Orientation x y z w")->expected(4);
  auto* rpyOpt = ikCmd->add_option("--rpy", ik.rpy, "Orientation roll pitch yaw, rad")->expected(3);
  quatOpt->excludes(rpyOpt);
  ikCmd->add_option("--seed", ik.seed, "Sort solutions by distance to these 6 angles")->expected(6);
  ikCmd->add_flag("--ignore-limits", ik.ignoreLimits, "Keep solutions outside joint limits");

  // fiore twin ...
  auto* twinCmd = app.add_subcommand("twin", "Digital twin: render RGB-D views, scripted runs");
  twinCmd->require_subcommand(1);
  TwinRenderOptions tren;
  auto* twinRenderCmd = twinCmd->add_subcommand(
      "render", "Render colour, depth and instance images (PNG + raw float depth)");
  auto* trWorld = twinRenderCmd->add_option("--world", tren.world.worldDir, "Generated world dir");
  auto* trDefault =
      twinRenderCmd->add_flag("--default", tren.world.useDefault, "Use the embedded default world");
  trWorld->excludes(trDefault);
  auto* trPose =
      twinRenderCmd
          ->add_option("--pose", tren.pose, "Camera optical frame in map: x y z qx qy qz qw")
          ->expected(7);
  auto* trBase =
      twinRenderCmd->add_option("--base", tren.base, "Base pose in map: x y yaw")->expected(3);
  trPose->excludes(trBase);
  twinRenderCmd->add_option("--joints", tren.joints, "Six arm joint angles (rad)")->expected(6);
  twinRenderCmd->add_option("--out", tren.outDir, "Output directory")->capture_default_str();
  twinRenderCmd->add_option("--seed", tren.seed, "Noise seed")->capture_default_str();
  bool trNoNoise = false;
  twinRenderCmd->add_flag("--no-noise", trNoNoise, "Ideal depth (no noise, no dropouts)");
  TwinStepOptions tstep;
  auto* twinStepCmd =
      twinCmd->add_subcommand("step", "Run a scripted simulation, write the trajectory");
  auto* tsWorld = twinStepCmd->add_option("--world", tstep.world.worldDir, "Generated world dir");
  auto* tsDefault =
      twinStepCmd->add_flag("--default", tstep.world.useDefault, "Use the embedded default world");
  tsWorld->excludes(tsDefault);
  twinStepCmd->add_option("--script", tstep.scriptPath, "Command script (JSON)")
      ->required()
      ->check(CLI::ExistingFile);
  twinStepCmd->add_option("--out", tstep.outDir, "Output directory")->capture_default_str();
  twinStepCmd->add_option("--seed", tstep.seed, "Noise seed")->capture_default_str();

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // CLI11 reports "a subcommand is required" for a misspelt command; name the word instead.
    const auto unparsed = unparsedWords(app);
    if (e.get_exit_code() != 0 && !unparsed.empty()) {
      std::fprintf(stderr, "fiore: unknown command or argument '%s' (see fiore --help)\n",
                   unparsed.front().c_str());
      return kExitUsage;
    }
    const int rc = app.exit(e);
    return rc == 0 ? kExitOk : kExitUsage;
  }
  fiore::log::setLevel(verbose ? fiore::log::Level::kDebug : fiore::log::Level::kInfo);

  try {
    if (*twinRenderCmd) {
      tren.noise = !trNoNoise;
      return twinRender(tren);
    }
    if (*twinStepCmd) return twinStep(tstep);
    if (*generate) return worldGenerate(gen);
    if (*describe) return worldDescribe(desc);
    if (*defaultSpec) return worldDefaultSpec();
    if (*fkCmd) return kinFk(fk);
    if (*ikCmd) {
      if (ik.quaternion.empty() && ik.rpy.empty()) ik.quaternion = {0, 0, 0, 1};
      return kinIk(ik);
    }
  } catch (const fiore::Error& e) {
    std::fprintf(stderr, "fiore: error [%s]: %s\n", std::string(toString(e.code())).c_str(),
                 e.what());
    return exitCodeFor(e.code());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fiore: internal error: %s\n", e.what());
    return kExitInternal;
  }
  return kExitUsage;
}
