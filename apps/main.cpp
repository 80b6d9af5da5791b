// The `fiore` command line. Only this file (and bench/mbm/mbm_cli.cpp, whose options `fiore bench
// mbm` shares with fiore_bench_mbm) includes CLI11: commands take plain option structs.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "apps/exit_codes.hpp"
#include "apps/kin_commands.hpp"
#include "apps/perception_commands.hpp"
#include "apps/ros_commands.hpp"
#include "apps/run_commands.hpp"
#include "apps/server_commands.hpp"
#include "apps/twin_commands.hpp"
#include "apps/world_commands.hpp"
#include "bench/mbm/mbm_cli.hpp"
#include "bench/mbm/mbm_runner.hpp"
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

  // fiore run
  RunOptions runOpt;
  auto* runCmd = app.add_subcommand(
      "run", "The picking mission (default: the embedded greenhouse on the twin); journal, report");
  auto* runWorld = runCmd->add_option("--world", runOpt.worldDir, "Generated world directory");
  auto* runSpec = runCmd->add_option("--spec", runOpt.specPath, "Greenhouse spec to generate");
  runWorld->excludes(runSpec);
  runCmd->add_option("--seed", runOpt.seed, "World (spec) and twin noise seed");
  runCmd->add_option("--out", runOpt.outDir, "Output directory")->capture_default_str();
  runCmd->add_flag("--resume", runOpt.resume, "Continue the running mission of --out's journal");
  runCmd->add_option("--fault", runOpt.faults,
                     "Inject a fault (repeatable): grasp-slip[:p] cut-failure[:p] "
                     "false-positive[:p] frame-drop[:p] odometry-drift[:slip] "
                     "blocked-aisle[:x,y] planner-timeout[:n] arm-stuck[:n] none");
  runCmd->add_option("--config", runOpt.configPath, "Mission config JSON (faults, battery, ...)");
  runCmd->add_option("--max-plants", runOpt.maxPlants, "Visit only the first N plants (0 = all)")
      ->capture_default_str();
  runCmd->add_option("--backend", runOpt.backend, "Robot backend")->capture_default_str();
  bool runQuiet = false, runNoOverlays = false;
  runCmd->add_flag("--quiet", runQuiet, "No live progress on stderr");
  runCmd->add_flag("--no-overlays", runNoOverlays, "Skip the close-view overlay PNGs");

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
  // fiore twin ros-emulate (apps/ros_commands.hpp; needs the ROS 1 build)
  TwinRosEmulateOptions tros;
  auto* twinRosCmd = twinCmd->add_subcommand(
      "ros-emulate",
      "Serve the twin over ROS 1 as a live robot's drivers would (docs/HARDWARE.md)");
  twinRosCmd->add_option("--world", tros.worldDir, "Generated world dir");
  twinRosCmd->add_flag("--default", tros.useDefault, "Use the embedded default world");
  twinRosCmd->add_flag("--small", tros.small, "One bed of three plants");
  twinRosCmd->add_option("--config", tros.config, "Topic/action names (JSON)");
  twinRosCmd->add_option("--master", tros.masterUri, "ROS master URI (default: ROS_MASTER_URI)");
  twinRosCmd->add_option("--out", tros.outDir, "Output directory")->capture_default_str();
  twinRosCmd->add_option("--seed", tros.seed, "Noise seed")->capture_default_str();
  twinRosCmd->add_option("--duration", tros.duration, "Seconds to run (0 = until signalled)");
  twinRosCmd->add_option("--camera-rate", tros.cameraRate, "Camera frames/s")
      ->capture_default_str();
  twinRosCmd->add_option("--depth-encoding", tros.depthEncoding, "32FC1 (m) or 16UC1 (mm)")
      ->capture_default_str();
  twinRosCmd->add_option("--real-time-factor", tros.realTimeFactor, "Twin s per wall s")
      ->capture_default_str();
  twinRosCmd->add_option("--cmd-vel-timeout", tros.cmdVelTimeout, "Driver watchdog, s")
      ->capture_default_str();
  twinRosCmd->add_flag("--sim-time", tros.simTime, "Publish /clock, set /use_sim_time");
  twinRosCmd->add_option("--state", tros.statePath, "State file: written, restored if present");

  // fiore serve / fiore call
  ServeOptions serveOpt;
  auto* serveCmd = app.add_subcommand(
      "serve",
      "JSON-RPC 2.0 server on a Unix socket (and optionally 127.0.0.1 TCP); docs/PROTOCOL.md");
  serveCmd->add_option("--socket", serveOpt.socketPath,
                       "Unix socket path (default: $XDG_RUNTIME_DIR/fiore.sock)");
  serveCmd->add_flag("--no-unix", serveOpt.noUnix, "Do not listen on a Unix socket (TCP only)");
  auto* serveTcp = serveCmd->add_option("--tcp", serveOpt.tcpPort, "Also listen on 127.0.0.1:PORT")
                       ->check(CLI::Range(0, 65535));
  auto* serveToken =
      serveCmd->add_option("--token", serveOpt.token, "Token TCP clients must present");
  serveTcp->needs(serveToken);
  serveCmd->add_option("--workers", serveOpt.workers, "Worker threads (0: one per core)")
      ->check(CLI::Range(0, 256));
  serveCmd->add_option("--max-message-bytes", serveOpt.maxMessageBytes, "Largest message")
      ->capture_default_str()
      ->check(CLI::Range(std::size_t{64}, std::size_t{1} << 30));
  serveCmd->add_option("--max-connections", serveOpt.maxConnections, "Concurrent connections")
      ->capture_default_str();
  serveCmd->add_option("--max-queued", serveOpt.maxQueued, "Requests waiting for a worker")
      ->capture_default_str();
  serveCmd
      ->add_option("--max-queued-per-connection", serveOpt.maxQueuedPerConnection,
                   "Requests one connection may have queued or running")
      ->capture_default_str()
      ->check(CLI::Range(std::size_t{1}, std::size_t{1} << 20));
  serveCmd->add_option("--request-timeout", serveOpt.requestTimeout, "Default deadline, s")
      ->capture_default_str()
      ->check(CLI::Range(0.001, 3600.0));
  serveCmd->add_flag("--default-world", serveOpt.defaultWorld, "Load the embedded default world");
  serveCmd->add_option("--missions-dir", serveOpt.missionsDir, "mission.start output (no out_dir)")
      ->capture_default_str();
  CallOptions callOpt;
  auto* callCmd = app.add_subcommand("call", "Send one JSON-RPC request to a running fiore serve");
  callCmd->add_option("method", callOpt.method, "Method name, e.g. server.info")->required();
  callCmd->add_option("params", callOpt.params, "Params as a JSON object")->capture_default_str();
  callCmd->add_option("--socket", callOpt.socketPath, "Unix socket path");
  auto* callTcp = callCmd->add_option("--tcp", callOpt.tcpPort, "Connect to 127.0.0.1:PORT")
                      ->check(CLI::Range(1, 65535));
  auto* callToken = callCmd->add_option("--token", callOpt.token, "Server token (TCP)");
  callTcp->needs(callToken);
  callCmd->add_option("--timeout", callOpt.timeout, "Seconds to wait")->capture_default_str();

  // fiore bench ...
  auto* benchCmd = app.add_subcommand("bench", "Benchmarks that print figures against peers");
  benchCmd->require_subcommand(1);
  fiore::bench::MbmOptions mbm;
  auto* mbmCmd = benchCmd->add_subcommand(
      "mbm", "MotionBenchMaker (Panda): our planner vs OMPL RRTConnect + FCL, same run");
  fiore::bench::addMbmOptions(*mbmCmd, mbm);

  // fiore perception ...
  auto* perceptionCmd = app.add_subcommand("perception", "Perception: evaluation on the twin");
  perceptionCmd->require_subcommand(1);
  PerceptionEvalOptions pev;
  auto* pevCmd = perceptionCmd->add_subcommand(
      "eval", "Render randomized views, score thesis vs fiore against ground truth");
  pevCmd->add_option("--views", pev.views, "Number of views")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  pevCmd->add_option("--seed", pev.seed, "Worlds and views seed")->capture_default_str();
  pevCmd->add_option("--seeds", pev.seeds,
                     "Seed set: tune (1-5), test (held-out 101-105), A-B, a,b");
  pevCmd->add_option("--out", pev.outDir, "Overlay PNGs and worlds")->capture_default_str();
  pevCmd->add_option("--config", pev.config, "thesis, fiore or both")
      ->capture_default_str()
      ->check(CLI::IsMember({"thesis", "fiore", "both"}));
  bool pevNoOverlays = false;
  pevCmd->add_flag("--no-overlays", pevNoOverlays, "Skip the overlay PNGs");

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
    if (*twinRosCmd) return twinRosEmulate(tros);
    if (*runCmd) {
      runOpt.progress = !runQuiet;
      runOpt.overlays = !runNoOverlays;
      return runMission(runOpt);
    }
    if (*serveCmd) return serve(serveOpt);
    if (*mbmCmd) return fiore::bench::runMbm(mbm);
    if (*pevCmd) {
      pev.overlays = !pevNoOverlays;
      return perceptionEval(pev);
    }
    if (*callCmd) return call(callOpt);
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
