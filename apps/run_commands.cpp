// `fiore run`: the whole picking mission (thesis ch. 2 flow chart) on a backend, with the journal,
// the report and live progress.
#include "apps/run_commands.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "apps/backends.hpp"
#include "apps/exit_codes.hpp"
#include "coordinator/journal/journal.hpp"
#include "coordinator/journal/report.hpp"
#include "coordinator/mission/faults.hpp"
#include "coordinator/mission/mission.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "robots/robot_description.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::apps {

namespace {

using nlohmann::json;
namespace fs = std::filesystem;

void ensureDir(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error(ErrorCode::kInvalidArgument, dir, "", "cannot create: " + ec.message());
}

void writeText(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
  if (!f) throw Error(ErrorCode::kInvalidArgument, path, "", "cannot write");
}

// The world the mission runs in: an existing directory, or a spec generated into outDir/world.
std::string prepareWorld(const RunOptions& o, std::uint64_t seed, bool seedGiven) {
  if (!o.worldDir.empty()) {
    if (!fs::is_directory(o.worldDir))
      throw Error(ErrorCode::kFileNotFound, o.worldDir, "--world",
                  "is not a directory (generate one with `fiore world generate`)");
    return fs::absolute(o.worldDir).string();
  }
  worlds::GreenhouseSpec spec =
      o.specPath.empty() ? worlds::defaultSpec() : worlds::parseSpecFile(o.specPath);
  if (seedGiven) spec.seed = seed;
  const std::string dir = fs::absolute(fs::path(o.outDir) / "world").string();
  worlds::writeWorld(worlds::generateWorld(spec), dir);
  return dir;
}

class Progress {
 public:
  explicit Progress(bool on) : on_(on), tty_(isatty(fileno(stderr)) != 0) {}
  void update(const coordinator::MissionProgress& p, bool force = false) {
    if (!on_) return;
    const auto now = std::chrono::steady_clock::now();
    const double since = std::chrono::duration<double>(now - last_).count();
    if (!force && since < (tty_ ? 0.25 : 10.0)) return;
    last_ = now;
    const double rtf = p.wallTime > 0 ? p.simTime / p.wallTime : 0.0;
    std::fprintf(stderr,
                 "%splants %d/%d  stops %d/%d  harvested %d (attempted %d)  sim %.0f s  wall "
                 "%.0f s  x%.1f  battery %.0f%%  %-18s%s",
                 tty_ ? "\r" : "", p.plantsDone, p.plantsTotal, p.stopsDone, p.stopsTotal,
                 p.harvested, p.attempted, p.simTime, p.wallTime, rtf, 100.0 * p.battery,
                 p.state.c_str(), tty_ ? "" : "\n");
    std::fflush(stderr);
    dirty_ = tty_;
  }
  void done() {
    if (on_ && dirty_) std::fputc('\n', stderr);
  }

 private:
  bool on_, tty_;
  bool dirty_ = false;
  std::chrono::steady_clock::time_point last_{};
};

}  // namespace

int runMission(const RunOptions& options) {
  return executeMission(options).atDock ? kExitOk : kExitFailure;
}

RunOutcome executeMission(const RunOptions& in) {
  RunOptions o = in;
  coordinator::FaultPlan faults = coordinator::parseFaults(o.faults);
  coordinator::MissionConfig cfg;
  if (!o.configPath.empty()) {
    cfg = coordinator::parseMissionConfigFile(o.configPath);
    for (const auto& t : cfg.faultTexts)
      coordinator::addFault(faults, t, o.configPath);
    if (cfg.maxPlants && o.maxPlants == 0) o.maxPlants = *cfg.maxPlants;
    if (cfg.seed && !o.seed) o.seed = cfg.seed;
  }
  if (o.maxPlants < 0)
    throw Error(ErrorCode::kInvalidArgument, "fiore run", "--max-plants", "must be >= 0");
  ensureDir(o.outDir);
  const std::string journalPath = (fs::path(o.outDir) / "journal.sqlite").string();
  std::vector<std::string> faultTexts = o.faults;
  faultTexts.insert(faultTexts.end(), cfg.faultTexts.begin(), cfg.faultTexts.end());

  // ---- the journal and, for a resume, what the first session was run with
  if (o.resume && !fs::exists(journalPath))
    throw Error(ErrorCode::kFileNotFound, journalPath, "--resume",
                "no journal to resume in " + o.outDir);
  coordinator::Journal journal = coordinator::Journal::open(journalPath);
  std::string worldDir;
  std::uint64_t seed = o.seed.value_or(1);
  json config;
  std::optional<coordinator::ResumeState> resumeState;
  if (o.resume) {
    const auto id = journal.resumableMission();
    if (!id)
      throw Error(ErrorCode::kInvalidArgument, journalPath, "--resume",
                  "the journal holds no running mission (the last one finished)");
    const auto row = journal.mission(*id);
    resumeState = journal.resumeState(*id);
    // What the mission was planned with cannot change; faults can (they replace the
    // journaled ones from this session on; `--fault none` clears them).
    const bool faultsGiven = !o.faults.empty() || !cfg.faultTexts.empty();
    const std::vector<std::string> newFaults = faultTexts;
    auto fixed = [&](const std::string& option, const std::string& why) {
      throw Error(ErrorCode::kInvalidArgument, journalPath, "--resume " + option,
                  why +
                      ": the resumed mission keeps what it was started with (faults may "
                      "change: --fault ..., --fault none)");
    };
    try {
      config = json::parse(row.info.configJson);
      worldDir = config.at("world_dir").get<std::string>();
      seed = config.at("seed").get<std::uint64_t>();
      faultTexts = config.at("faults").get<std::vector<std::string>>();
      if (const auto latest = journal.value(*id, "faults"))
        faultTexts = json::parse(*latest).get<std::vector<std::string>>();
      const int plannedPlants = config.at("max_plants").get<int>();
      if (o.maxPlants != 0 && o.maxPlants != plannedPlants)
        fixed("--max-plants", "the mission was planned for " + std::to_string(plannedPlants) +
                                  " plants (0 = all), not " + std::to_string(o.maxPlants));
      o.maxPlants = plannedPlants;
      if (in.backend != "twin" && in.backend != config.at("backend").get<std::string>())
        fixed("--backend", "the mission runs on '" + config.at("backend").get<std::string>() + "'");
      o.backend = config.at("backend").get<std::string>();
      if (config.contains("capacity_wh"))
        cfg.batteryCapacityWh = config["capacity_wh"].get<double>();
      if (config.contains("initial_soc"))
        cfg.initialStateOfCharge = config["initial_soc"].get<double>();
      if (config.contains("low_battery")) cfg.lowBattery = config["low_battery"].get<double>();
      if (config.contains("pair_plants_within"))
        cfg.pairPlantsWithin = config["pair_plants_within"].get<double>();
      if (config.contains("retry_shifted")) cfg.retryShifted = config["retry_shifted"].get<bool>();
      if (config.contains("approach_stand_off"))
        cfg.approachStandOff = config["approach_stand_off"].get<double>();
    } catch (const json::exception& e) {
      throw Error(ErrorCode::kParseError, journalPath, "mission config",
                  std::string("cannot read the first session's settings: ") + e.what());
    }
    if (!o.worldDir.empty() || !o.specPath.empty())
      fixed(o.worldDir.empty() ? "--spec" : "--world", "the mission's world is " + worldDir);
    if (o.seed && *o.seed != seed)
      fixed("--seed", "the mission was started with seed " + std::to_string(seed));
    if (faultsGiven) {
      const coordinator::FaultPlan given = coordinator::parseFaults(newFaults);
      std::fprintf(stderr, "fiore run: resume: faults %s (were %s)\n", given.describe().c_str(),
                   coordinator::parseFaults(faultTexts, journalPath).describe().c_str());
      faultTexts = newFaults;
      journal.putValue(*id, "faults", json(faultTexts).dump());
    }
    faults = coordinator::parseFaults(faultTexts, journalPath);
    if (!fs::is_directory(worldDir))
      throw Error(ErrorCode::kFileNotFound, worldDir, "--resume",
                  "the mission's world directory is gone");
  } else {
    worldDir = prepareWorld(o, seed, o.seed.has_value());
    config = {{"world_dir", worldDir},
              {"seed", seed},
              {"faults", faultTexts},
              {"max_plants", o.maxPlants},
              {"backend", o.backend}};
    if (cfg.batteryCapacityWh) config["capacity_wh"] = *cfg.batteryCapacityWh;
    if (cfg.initialStateOfCharge) config["initial_soc"] = *cfg.initialStateOfCharge;
    if (cfg.lowBattery) config["low_battery"] = *cfg.lowBattery;
    if (cfg.pairPlantsWithin) config["pair_plants_within"] = *cfg.pairPlantsWithin;
    if (cfg.retryShifted) config["retry_shifted"] = *cfg.retryShifted;
    if (cfg.approachStandOff) config["approach_stand_off"] = *cfg.approachStandOff;
  }

  const robots::RobotDescription robot = robots::loadRobotDescription();
  const worlds::LoadedWorld world = worlds::loadWorld(worldDir);

  BackendOptions bo;
  bo.kind = o.backend;
  bo.description = &robot;
  bo.world = &world;
  bo.seed = seed;
  bo.faults = faults;
  bo.batteryCapacityWh = cfg.batteryCapacityWh;
  bo.initialStateOfCharge = cfg.initialStateOfCharge;
  // A resumed twin starts with the charge the journal last recorded (a live battery is real).
  if (resumeState && resumeState->lastPose && o.backend == "twin")
    bo.initialStateOfCharge = std::clamp(resumeState->lastPose->battery, 0.0, 1.0);
  const auto backend = createBackend(bo);

  if (o.resume) {
    const auto id = journal.resumableMission();
    const coordinator::ResumeState& rs = *resumeState;
    std::optional<Pose2D> truePose;
    if (rs.lastPose) truePose = rs.lastPose->hasTruth ? rs.lastPose->truth : rs.lastPose->estimate;
    // In the box: what the referee saw there at the last finished stop, plus flowers the robot
    // released into the box after it (still falling, "free", when the outcome was recorded).
    std::set<std::string> inBoxSet;
    if (rs.values.count("referee_in_box")) {
      try {
        for (const auto& boxed : json::parse(rs.values.at("referee_in_box")))
          inBoxSet.insert(boxed.get<std::string>());
      } catch (const json::exception&) {
      }
    }
    for (const auto& f : rs.flowers)
      if (f.result == "harvested" && !f.trueId.empty() &&
          (f.trueStatus == "in_box" || f.trueStatus == "free" || f.trueStatus == "held"))
        inBoxSet.insert(f.trueId);
    const std::vector<std::string> inBox(inBoxSet.begin(), inBoxSet.end());
    backend->restore(truePose, inBox);
    std::size_t stopsDone = 0;
    for (const auto& [k, v] : rs.values)
      stopsDone += k.rfind("stop:", 0) == 0;
    std::fprintf(stderr,
                 "fiore run: resuming mission %lld (%zu stops done, %zu flowers back in "
                 "the box, battery %.1f %%)\n",
                 static_cast<long long>(*id), stopsDone, inBox.size(),
                 100.0 * backend->robot().battery().battery().stateOfCharge);
  }

  coordinator::MissionOptions mo;
  mo.maxPlants = o.maxPlants;
  mo.resume = o.resume;
  mo.backend = backend->name();
  mo.configJson = config.dump();
  mo.X_Base_Laser = backend->X_Base_Laser();
  if (cfg.lowBattery) mo.lowBattery = *cfg.lowBattery;
  if (cfg.pairPlantsWithin) mo.pairPlantsWithin = *cfg.pairPlantsWithin;
  if (cfg.retryShifted) mo.retryShifted = *cfg.retryShifted;
  if (cfg.approachStandOff) mo.approachStandOff = *cfg.approachStandOff;
  mo.harvest.forcedPlannerTimeouts = faults.plannerTimeouts;
  mo.harvest.seed = static_cast<unsigned>(seed);
  const std::string overlayDir = (fs::path(o.outDir) / "overlays").string();
  if (o.overlays) {
    ensureDir(overlayDir);
    mo.harvest.overlayDir = overlayDir;
  }
  Progress progress(o.progress);
  coordinator::MissionHooks hooks;
  hooks.progress = [&](const coordinator::MissionProgress& p) {
    progress.update(p);
    if (o.onProgress) o.onProgress(p);
  };
  hooks.cancelRequested = o.cancelRequested;
  hooks.onTransition = [&](const std::string& s, const coordinator::StopTask* stop) {
    backend->onTransition(s, stop);
  };
  if (!faults.empty()) std::fprintf(stderr, "fiore run: faults %s\n", faults.describe().c_str());
  coordinator::Mission mission(backend->robot(), robot, world, journal, backend->referee(), mo,
                               hooks);
  const coordinator::MissionResult res = mission.run();
  progress.done();

  // ---- report
  coordinator::ReportInputs ri;
  if (const auto* ref = backend->referee()) {
    ri.judged = true;
    ri.worldFlowers = ref->flowers();
    ri.contacts = ref->contacts();
    ri.flowersInBox = ref->flowersInBox();
  }
  ri.overlayImages = res.overlays;
  const coordinator::MissionReport report = coordinator::buildReport(journal, res.mission, ri);
  const fs::path out(o.outDir);
  writeText((out / "report.json").string(), coordinator::reportJson(report));
  const std::string text = coordinator::reportText(report);
  writeText((out / "report.txt").string(), text);
  coordinator::renderRunPng(report, world.data, (out / "run.png").string());
  if (o.printSummary) {
    std::fputs(text.c_str(), stdout);
    for (const auto& s : backend->injected())
      std::printf("  injected  %s\n", s.c_str());
    std::printf("  written   %s (journal.sqlite, report.json, report.txt, run.png%s)\n",
                o.outDir.c_str(), o.overlays ? ", overlays/" : "");
  }
  RunOutcome outcome;
  outcome.mission = res.mission;
  outcome.status = res.status;
  outcome.atDock = res.atDock;
  outcome.cancelled = res.cancelled;
  outcome.stopsVisited = res.stopsVisited;
  outcome.stopsSkipped = res.stopsSkipped;
  outcome.harvestedBelieved = res.harvestedBelieved;
  outcome.attempted = res.attempted;
  outcome.simSeconds = res.simSeconds;
  outcome.wallSeconds = res.wallSeconds;
  outcome.worldDir = worldDir;
  outcome.reportJsonPath = fs::absolute(out / "report.json").string();
  outcome.reportTextPath = fs::absolute(out / "report.txt").string();
  outcome.reportText = text;
  return outcome;
}

}  // namespace fiore::apps
