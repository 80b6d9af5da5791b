// End to end: `fiore run` on a small generated greenhouse (1 bed, 4 plants, about 6 flowers),
// clean, under each fault class, with a low battery, and killed (-9) and resumed. The report is
// compared against the world's ground truth (read here from the world files) and the journal,
// never against hard-coded outcomes.
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fcntl.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#include "coordinator/journal/journal.hpp"
#include "planner/base/base_types.hpp"
#include "planner/base/stops.hpp"
#include "robots/robot_description.hpp"
#include "tests/coordinator/mission/journal_poll.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

extern char** environ;

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace fiore;

namespace {

fs::path scratch() {
  static const fs::path d =
      fs::temp_directory_path() / ("fiore_mission_test_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

// The world, generated once per process from tests/coordinator/mission/data/small_world.json.
const fs::path& worldDir() {
  static const fs::path d = [] {
    const fs::path dir = scratch() / "world";
    worlds::writeWorld(
        worlds::generateWorld(worlds::parseSpecFile(FIORE_TEST_DATA_DIR "/small_world.json")),
        dir.string());
    return dir;
  }();
  return d;
}

pid_t spawn(const std::vector<std::string>& args, const fs::path& log) {
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(FIORE_BINARY));
  for (const auto& a : args)
    argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, (log.string() + ".out").c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, (log.string() + ".err").c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, FIORE_BINARY, &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return rc == 0 ? pid : -1;
}

int waitExit(pid_t pid) {
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::string readText(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

struct MissionRun {
  int exitCode = -1;
  fs::path out;
  json report;
  std::string stderrText;
};

// Runs `fiore run` to the end (results cached by name: several tests share one run).
const MissionRun& runMission(const std::string& name, const std::vector<std::string>& extra) {
  static std::map<std::string, MissionRun> cache;
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  MissionRun r;
  r.out = scratch() / name;
  std::vector<std::string> args{
      "run", "--world", worldDir().string(), "--out", r.out.string(), "--seed", "5", "--quiet"};
  args.insert(args.end(), extra.begin(), extra.end());
  fs::create_directories(r.out);
  const pid_t pid = spawn(args, r.out / "fiore");
  r.exitCode = pid > 0 ? waitExit(pid) : -1;
  r.stderrText = readText(r.out / "fiore.err");
  const std::string text = readText(r.out / "report.json");
  if (!text.empty()) r.report = json::parse(text);
  return cache.emplace(name, r).first->second;
}

struct Truth {
  int plants = 0, flowers = 0, ripe = 0;
};
Truth truth() {
  const auto data = worlds::loadWorld(worldDir().string()).data;
  Truth t;
  t.plants = static_cast<int>(data.truth.plants.size());
  t.flowers = static_cast<int>(data.truth.flowers.size());
  for (const auto& f : data.truth.flowers)
    t.ripe += f.ripe;
  return t;
}

coordinator::Journal openJournal(const MissionRun& r) {
  coordinator::JournalOptions o;
  o.readOnly = true;
  return coordinator::Journal::open((r.out / "journal.sqlite").string(), o);
}

// The robot ends at the dock (the referee's true pose of the last sample) and finished.
void expectEndedAtDock(const MissionRun& r) {
  ASSERT_EQ(r.exitCode, 0) << r.stderrText;
  ASSERT_TRUE(r.report.is_object()) << r.stderrText;
  EXPECT_EQ(r.report["status"], "finished");
  auto j = openJournal(r);
  const auto id = j.missions().back().id;
  const auto poses = j.poses(id);
  ASSERT_FALSE(poses.empty());
  ASSERT_TRUE(poses.back().hasTruth);
  EXPECT_LT(std::hypot(poses.back().truth.x, poses.back().truth.y), 0.15);
  const auto events = j.events(id);
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.back().state, "done");
  EXPECT_EQ(events.back().block, 22);
}

double metric(const json& report, const std::string& group, const std::string& name) {
  const json& g = report.at(group);
  return g.contains(name) ? g.at(name).at("last").get<double>() : -1.0;
}

int eventsNamed(const MissionRun& r, const std::string& state) {
  auto j = openJournal(r);
  int n = 0;
  for (const auto& e : j.events(j.missions().back().id))
    n += e.state == state;
  return n;
}

// Judged figures that must hold in every run: never a wrong pick, counts consistent.
void expectSound(const MissionRun& r) {
  const Truth t = truth();
  const json& rep = r.report;
  EXPECT_EQ(rep["world_flowers"]["total"], t.flowers);
  EXPECT_EQ(rep["world_flowers"]["ripe"], t.ripe);
  EXPECT_EQ(rep["wrongly_picked"], 0) << rep["wrongly_picked_flowers"];
  EXPECT_LE(rep["harvested"].get<int>(), t.flowers);
  EXPECT_EQ(rep["harvested"].get<int>(), rep["referee_flowers_in_box"].get<int>());
  for (const auto& f : rep["flowers"])
    if (f["outcome"] == "harvested") {
      EXPECT_TRUE(f["ripe"].get<bool>()) << f;
    }
}

}  // namespace

TEST(MissionScenario, SmallGreenhouseEndToEnd) {
  const MissionRun& r = runMission("clean", {});
  expectEndedAtDock(r);
  expectSound(r);
  const Truth t = truth();
  ASSERT_GT(t.ripe, 0);
  // Every plant visited (from both aisles), the box holds what the robot harvested.
  EXPECT_EQ(r.report["plants"]["planned"], t.plants);
  EXPECT_EQ(r.report["plants"]["visited"], t.plants);
  EXPECT_GE(r.report["harvest_success"].get<double>(), 0.6) << r.report.dump(2);
  EXPECT_GT(r.report["time_per_harvested_flower"]["arm"]["count"].get<int>(), 0);
  // The localization held: error against the twin's truth stays small.
  EXPECT_LT(r.report["localization_error"]["position_m"]["p95"].get<double>(), 0.08);
  // The artefacts exist.
  for (const char* f : {"journal.sqlite", "report.json", "report.txt", "run.png"})
    EXPECT_TRUE(fs::exists(r.out / f)) << f;
  EXPECT_NE(readText(r.out / "fiore.out").find("harvest"), std::string::npos);
  // The safety interlock never refused a base motion in a healthy run (the arm was stowed
  // before every leg, approach, retreat and turn, by the harvester or by the interlock's own
  // safe state).
  EXPECT_EQ(eventsNamed(r, "base_motion_refused"), 0);
  EXPECT_EQ(metric(r.report, "metrics", "base.interlock_refusals"), 0) << r.report["metrics"];
  EXPECT_GE(metric(r.report, "metrics", "base.interlock_stowed_deviation_max_rad"), 0);
  EXPECT_LT(metric(r.report, "metrics", "base.interlock_stowed_deviation_max_rad"), 0.05);
  // Where the arm's time went is in the report.
  EXPECT_GT(r.report["arm_time_total"]["seconds"].get<double>(), 0) << r.report.dump(2);
  EXPECT_TRUE(r.report["arm_time_by_phase"].contains("survey")) << r.report["arm_time_by_phase"];
}

// Safety interlock: an arm that freezes at its first survey view (fault arm-stuck:1: it obeys one
// trajectory, then ignores every command) stays out; the mission finds it out before the next
// base motion, calls the safe state (which cannot move it), and then never moves the base: the
// robot's true pose stays where it stood, every later stop is skipped and it ends away from the
// dock (exit code 1).
TEST(MissionScenario, ArmStuckOutKeepsTheBaseStill) {
  const MissionRun& r = runMission("arm_stuck", {"--max-plants", "2", "--fault", "arm-stuck:1"});
  ASSERT_EQ(r.exitCode, 1) << r.stderrText;
  ASSERT_TRUE(r.report.is_object()) << r.stderrText;
  // The stops from the trip on end with the interlock's reason.
  EXPECT_GE(r.report["plants"]["skipped"].get<int>(), 1) << r.report["plants"];
  EXPECT_NE(r.report["plants"].dump().find("not stowed"), std::string::npos) << r.report["plants"];
  auto j = openJournal(r);
  const auto id = j.missions().back().id;
  const auto events = j.events(id);
  double tripTime = -1;
  int refused = 0;
  for (const auto& e : events) {
    if (e.state == "arm_not_stowed" && tripTime < 0) {
      tripTime = e.simTime;
      const json d = json::parse(e.detail);
      ASSERT_TRUE(d["deviation_rad"].is_number()) << e.detail;
      EXPECT_GT(d["deviation_rad"].get<double>(), d["tolerance_rad"].get<double>()) << e.detail;
    }
    refused += e.state == "base_motion_refused";
  }
  ASSERT_GE(tripTime, 0) << "the interlock never found the arm out";
  EXPECT_GE(refused, 1);
  EXPECT_GE(metric(r.report, "metrics", "base.interlock_refusals"), 1);
  // From the first trip on the base stands still (the referee's true pose at every sample).
  const auto poses = j.poses(id);
  std::optional<coordinator::PoseSample> first;
  int after = 0;
  for (const auto& p : poses) {
    if (!p.hasTruth || p.simTime < tripTime) continue;
    if (!first) first = p;
    ++after;
    EXPECT_LT(std::hypot(p.truth.x - first->truth.x, p.truth.y - first->truth.y), 0.01)
        << "t = " << p.simTime;
    EXPECT_LT(std::abs(std::remainder(p.truth.yaw - first->truth.yaw, 2 * M_PI)), 0.01)
        << "t = " << p.simTime;
  }
  EXPECT_GE(after, 2) << "pose samples after the trip";
  ASSERT_TRUE(first.has_value());
  EXPECT_GT(std::hypot(first->truth.x, first->truth.y), 0.3) << "it had left the dock";
  EXPECT_EQ(events.back().state, "done");
}

// Several fault classes share one run (ctest runs every TEST in its own process, so a run per
// class would multiply the suite's time); each class is checked for its own evidence of the
// fault and of the recovery. Two plants (four stops) are enough to meet every fault.
TEST(MissionScenario, ArmFaultsGraspSlipCutFailurePlannerTimeoutRecover) {
  // Cut failures get their own run: sharing one, a failed cut leaves no carry for the slip to
  // show in, and a slip-free run leaves no cut to fail (one of the two was missing in 5 of 6
  // runs of the shared version).
  const MissionRun& r = runMission("arm_faults", {"--max-plants", "3", "--fault", "grasp-slip:0.5",
                                                  "--fault", "planner-timeout:3"});
  const MissionRun& cuts =
      runMission("cut_faults", {"--max-plants", "3", "--fault", "cut-failure:0.8"});
  expectEndedAtDock(cuts);
  expectSound(cuts);
  expectEndedAtDock(r);
  expectSound(r);
  {
    SCOPED_TRACE("grasp slip: a slipped flower is not in the box, the mission goes on");
    const int believed = r.report["robot"]["harvested_believed"];
    const int inBox = r.report["harvested"];
    const auto& failed = r.report["robot"]["failed_by_reason"];
    EXPECT_TRUE(believed > inBox || failed.contains("dropped") ||
                r.report["knocked_off"].get<int>() > 0)
        << r.report.dump(2);
  }
  {
    // 0.8: a run whose two or three cuts all succeed (no retry to see) is about 1 % likely.
    SCOPED_TRACE("cut failure: the harvester cuts again");
    EXPECT_GT(metric(cuts.report, "metrics", "harvest.cut_retries"), 0) << cuts.report["metrics"];
  }
  {
    // The first three plans get 0.1 ms each; one whose direct edge is free still succeeds in
    // that time (OMPL tries the goal at once), so not every forced plan times out.
    SCOPED_TRACE("planner timeout: the forced plans time out, then re-planned");
    EXPECT_GE(metric(r.report, "planner", "planner.arm_plan_timeouts"), 1) << r.report["planner"];
    EXPECT_GT(metric(r.report, "planner", "planner.arm_replans"), 0) << r.report["planner"];
  }
  EXPECT_GT(r.report["robot"]["attempted"].get<int>(), 0);
}

TEST(MissionScenario, SensorFaultsFalsePositiveFrameDropOdometryDriftRecover) {
  const MissionRun& r =
      runMission("sensor_faults", {"--max-plants", "3", "--fault", "false-positive:0.5", "--fault",
                                   "frame-drop:0.3", "--fault", "odometry-drift:0.1"});
  expectEndedAtDock(r);
  {
    SCOPED_TRACE("false positive: painted blobs are never picked as flowers");
    expectSound(r);
  }
  {
    SCOPED_TRACE("frame drop: captures failed and the survey / close views went on");
    EXPECT_GT(metric(r.report, "perception", "perception.frame_drops"), 0)
        << r.report["perception"];
    EXPECT_GT(r.report["plants"]["visited"].get<int>(), 0);
  }
  {
    SCOPED_TRACE("odometry drift: 10 % wheel slip, the laser keeps the estimate on the truth");
    EXPECT_GT(r.report["distance_driven"].get<double>(), 5.0);
    EXPECT_LT(r.report["localization_error"]["position_m"]["p95"].get<double>(), 0.10);
  }
  EXPECT_GT(r.report["harvested"].get<int>(), 0);
}

TEST(MissionScenario, BlockedAisleIsDetectedAndReplanned) {
  const MissionRun& r = runMission("blocked", {"--fault", "blocked-aisle"});
  expectEndedAtDock(r);
  expectSound(r);
  EXPECT_GE(eventsNamed(r, "obstacle_detected"), 1);
  EXPECT_GT(metric(r.report, "metrics", "base.replans"), 0);
  // Stops were either visited or skipped with a reason; the plants behind the crate are
  // reached from the other end or the other aisle.
  for (const auto& s : r.report["plants"]["skipped_plants"])
    EXPECT_FALSE(s["reason"].get<std::string>().empty());
  EXPECT_GT(r.report["plants"]["visited"].get<int>(), 0);
  // Nothing of the robot touched the crate (in the twin only the arm can: the kinematic chassis
  // has no contacts with static structure, so the laser and the map are what keep it off), and
  // nothing unclassified was touched either. (A cut peduncle's stub, once "other", made this
  // fail in about 1 of 8 runs; it is a flower contact now.)
  const json& kinds = r.report["contacts"]["by_kind"];
  EXPECT_EQ(kinds.value("obstacle", json::object()).value("count", -1), 0) << r.report["contacts"];
  EXPECT_EQ(kinds.value("other", json::object()).value("count", 0), 0) << r.report["contacts"];
  {
    auto j = openJournal(r);
    for (const auto& c : j.contacts(j.missions().back().id))
      EXPECT_NE(c.contact.object.rfind("obstacle/", 0), 0u)
          << c.contact.robotLink << " touched " << c.contact.object
          << " at t = " << c.contact.firstTime << " s";
  }
  // The chassis never overlapped the crate: the true footprint (0.80 x 0.56 m, sampled every
  // 2 cm along its edges) at every journaled true pose after the drop stays outside the crate
  // (where the twin put it, from the injection's log line).
  const std::string tag = "blocked-aisle: crate 0.4 x ";
  const auto at = r.stderrText.find(tag);
  ASSERT_NE(at, std::string::npos) << r.stderrText;
  double width = 0, cx = 0, cy = 0, dropped = 0;
  ASSERT_EQ(std::sscanf(r.stderrText.c_str() + at + tag.size(), "%lf m at (%lf, %lf) at t = %lf",
                        &width, &cx, &cy, &dropped),
            4)
      << r.stderrText.substr(at, 120);
  auto j = openJournal(r);
  int checked = 0;
  for (const auto& p : j.poses(j.missions().back().id)) {
    if (!p.hasTruth || p.simTime < dropped) continue;
    ++checked;
    const double c = std::cos(p.truth.yaw), s = std::sin(p.truth.yaw);
    for (int k = 0; k <= 40; ++k)
      for (int side = 0; side < 4; ++side) {
        const double u = -0.5 + k / 40.0;  // along an edge, -0.5 .. 0.5 of its length
        const double a = side < 2 ? u * 0.80 : (side == 2 ? 0.40 : -0.40);
        const double b = side < 2 ? (side == 0 ? 0.28 : -0.28) : u * 0.56;
        const double x = p.truth.x + c * a - s * b, y = p.truth.y + s * a + c * b;
        EXPECT_FALSE(std::abs(x - cx) < 0.2 && std::abs(y - cy) < 0.5 * width)
            << "footprint in the crate at t = " << p.simTime << " s, pose (" << p.truth.x << ", "
            << p.truth.y << ", " << p.truth.yaw << ")";
      }
  }
  EXPECT_GT(checked, 10);
}

// This run also takes the lateral approach's stand-off from its config (0.30 m instead of the
// default 0.20 m): wherever the base harvests from, the twin's true platform rectangle lies
// that far from the nearest tub, less the approach's overshoot (measured 4-5 cm on the default
// greenhouse; with 0.20 the same check read 0.152 m, with 0.10 0.058 m, and fails).
TEST(MissionScenario, LowBatteryReturnsToChargeAndResumes) {
  const fs::path cfg = scratch() / "battery.json";
  constexpr double kStandOff = 0.30;
  std::ofstream(cfg) << R"({"battery": {"capacity_wh": 20.0, "initial_state_of_charge": 0.30},
                            "low_battery": 0.25, "approach_stand_off": 0.30})";
  const MissionRun& r = runMission("battery", {"--config", cfg.string(), "--max-plants", "2"});
  expectEndedAtDock(r);
  expectSound(r);
  EXPECT_GE(eventsNamed(r, "charging"), 1);
  EXPECT_GE(eventsNamed(r, "charged"), 1);
  EXPECT_GE(eventsNamed(r, "resume_after_charge"), 1);
  EXPECT_EQ(r.report["plants"]["visited"], 2);

  // The stand-off, against the twin's truth: every true pose between a "harvest" event and the
  // stop's next "retreat" (the base stands still while the arm works).
  const planner::PlatformFootprint footprint = planner::footprintOf(robots::loadRobotDescription());
  const worlds::FloorMap map = worlds::loadWorld(worldDir().string()).data.floorMap;
  auto tubDistance = [&](const Pose2D& X) {
    double d = std::numeric_limits<double>::infinity();
    for (const auto& o : map.obstacles)
      if (o.kind == "tub")
        d = std::min(d, planner::polygonDistance(footprint.corners({X.x, X.y, X.yaw}), o.vertices));
    return d;
  };
  auto j = openJournal(r);
  const auto id = j.missions().back().id;
  const auto events = j.events(id);
  const auto poses = j.poses(id);
  int checked = 0;
  for (std::size_t k = 0; k < events.size(); ++k) {
    if (events[k].state != "harvest") continue;
    double until = std::numeric_limits<double>::infinity();
    for (std::size_t m = k + 1; m < events.size(); ++m)
      if (events[m].state == "retreat" || events[m].state == "drive_to_stop") {
        until = events[m].simTime;
        break;
      }
    for (const auto& p : poses) {
      if (!p.hasTruth || p.simTime < events[k].simTime || p.simTime > until) continue;
      const double d = tubDistance(p.truth);
      EXPECT_GT(d, kStandOff - 0.06) << "t = " << p.simTime;
      EXPECT_LT(d, kStandOff + 0.01) << "t = " << p.simTime;
      ++checked;
    }
  }
  EXPECT_GT(checked, 0) << "no pose journaled while harvesting";
}

TEST(MissionScenario, BadInputIsAClearError) {
  const fs::path out = scratch() / "bad";
  fs::create_directories(out);
  auto runArgs = [&](const std::vector<std::string>& a, const std::string& tag) {
    const pid_t pid = spawn(a, out / tag);
    const int rc = waitExit(pid);
    return std::make_pair(rc, readText(out / (tag + ".err")));
  };
  auto [rc1, e1] = runArgs({"run", "--world", "/nonexistent/world", "--out", out.string()}, "a");
  EXPECT_EQ(rc1, 3);
  EXPECT_NE(e1.find("/nonexistent/world"), std::string::npos) << e1;
  auto [rc2, e2] = runArgs(
      {"run", "--world", worldDir().string(), "--out", out.string(), "--fault", "warp"}, "b");
  EXPECT_EQ(rc2, 3);
  EXPECT_NE(e2.find("unknown fault 'warp'"), std::string::npos) << e2;
  const fs::path spec = out / "bad_spec.json";
  std::ofstream(spec) << R"({"name": "bad", "beds": {"count": 0}})";
  auto [rc3, e3] = runArgs({"run", "--spec", spec.string(), "--out", out.string()}, "c");
  EXPECT_EQ(rc3, 3);
  EXPECT_NE(e3.find("beds.count"), std::string::npos) << e3;
  auto [rc4, e4] = runArgs({"run", "--resume", "--out", (out / "nothing").string()}, "d");
  EXPECT_EQ(rc4, 3);
  EXPECT_NE(e4.find("resume"), std::string::npos) << e4;
}

// Killed (-9) after its first harvested flower and resumed: no stop visited twice, no outcome
// lost, the battery continues from the journaled charge (a small battery makes the drain
// visible), and faults given on the resume replace the journaled ones (no faults at first,
// forced planner timeouts after) while the planned settings cannot change.
TEST(MissionScenario, KillNineAndResume) {
  const fs::path out = scratch() / "resume";
  fs::create_directories(out);
  const fs::path cfg = scratch() / "resume_battery.json";
  std::ofstream(cfg) << R"({"battery": {"capacity_wh": 40.0}})";
  const std::vector<std::string> args{
      "run",    "--world", worldDir().string(), "--out",    out.string(),
      "--seed", "5",       "--quiet",           "--config", cfg.string()};
  const pid_t pid = spawn(args, out / "first");
  ASSERT_GT(pid, 0);
  // Kill once the journal holds a flower outcome (or a finished stop) and the run is not over.
  const fs::path jpath = out / "journal.sqlite";
  std::set<std::string> doneBefore;
  std::vector<coordinator::FlowerRecord> flowersBefore;
  const bool killed = test_support::pollJournal(
      jpath, std::chrono::milliseconds(200), std::chrono::minutes(5),
      [&] {
        int status = 0;
        return waitpid(pid, &status, WNOHANG) != pid;  // finished before we could kill it
      },
      [&](const coordinator::Journal& j, std::int64_t id) {
        bool outcome = false;
        for (const auto& f : j.resumeState(id).flowers)
          outcome = outcome || f.result == "harvested";
        if (!outcome) return false;
        kill(pid, SIGKILL);
        waitExit(pid);
        // What the journal holds after the kill.
        coordinator::JournalOptions o;
        o.readOnly = true;
        const auto rs2 = coordinator::Journal::open(jpath.string(), o).resumeState(id);
        for (const auto& [k, v] : rs2.values)
          if (k.rfind("stop:", 0) == 0) doneBefore.insert(k.substr(5));
        flowersBefore = rs2.flowers;
        return true;
      });
  ASSERT_TRUE(killed) << "the mission ended before an outcome was journaled";
  ASSERT_FALSE(flowersBefore.empty());
  // What the mission was planned with cannot change on a resume.
  const pid_t bad =
      spawn({"run", "--resume", "--out", out.string(), "--quiet", "--seed", "6"}, out / "bad_seed");
  EXPECT_EQ(waitExit(bad), 3);
  EXPECT_NE(readText(out / "bad_seed.err").find("started with seed 5"), std::string::npos)
      << readText(out / "bad_seed.err");
  double batteryAtKill = -1;
  {
    coordinator::JournalOptions o;
    o.readOnly = true;
    auto j = coordinator::Journal::open(jpath.string(), o);
    const auto rs = j.resumeState(j.missions().back().id);
    ASSERT_TRUE(rs.lastPose.has_value());
    batteryAtKill = rs.lastPose->battery;
  }
  ASSERT_LT(batteryAtKill, 0.995) << "the first session drained too little to tell";
  const pid_t pid2 =
      spawn({"run", "--resume", "--out", out.string(), "--quiet", "--fault", "planner-timeout:2"},
            out / "second");
  ASSERT_EQ(waitExit(pid2), 0) << readText(out / "second.err");
  const std::string err2 = readText(out / "second.err");
  EXPECT_NE(err2.find("resume: faults planner-timeout:2 (were none)"), std::string::npos) << err2;
  const json rep = json::parse(readText(out / "report.json"));
  EXPECT_EQ(rep["sessions"], 2);
  EXPECT_EQ(rep["status"], "finished");
  EXPECT_EQ(rep["wrongly_picked"], 0);
  coordinator::JournalOptions o;
  o.readOnly = true;
  auto j = coordinator::Journal::open(jpath.string(), o);
  const auto id = j.missions().back().id;
  {
    SCOPED_TRACE("the battery: the second session starts with the charge the first one left");
    const auto poses = j.poses(id);
    const auto first2 =
        std::find_if(poses.begin(), poses.end(),
                     [](const coordinator::PoseSample& p) { return p.session == 2; });
    ASSERT_NE(first2, poses.end());
    EXPECT_NEAR(first2->battery, batteryAtKill, 0.002);
  }
  {
    SCOPED_TRACE("faults given on the resume: journaled and applied in the second session");
    // (Whether a forced plan times out depends on OMPL: a free direct edge succeeds at once.)
    EXPECT_EQ(j.value(id, "faults").value_or(""), R"(["planner-timeout:2"])");
  }
  // No stop finished before the kill was driven to again in the second session.
  for (const auto& e : j.events(id)) {
    if (e.session != 2 || e.state != "drive_to_stop") continue;
    const std::string stop = json::parse(e.detail).value("stop", "");
    EXPECT_EQ(doneBefore.count(stop), 0u) << stop << " visited twice";
  }
  // No recorded outcome lost; no real flower harvested twice.
  const auto rs = j.resumeState(id);
  std::set<std::string> labels;
  for (const auto& f : rs.flowers)
    labels.insert(f.label);
  for (const auto& f : flowersBefore)
    EXPECT_EQ(labels.count(f.label), 1u) << f.label;
  std::set<std::string> harvestedIds;
  int harvestedRecords = 0;
  for (const auto& f : rs.flowers)
    if (f.result == "harvested" && !f.trueId.empty()) {
      ++harvestedRecords;
      EXPECT_TRUE(harvestedIds.insert(f.trueId).second) << f.trueId << " harvested twice";
    }
  // The box holds the flowers of both sessions (restored ones included).
  EXPECT_GE(rep["harvested"].get<int>(), 1);
  EXPECT_LE(rep["harvested"].get<int>(), harvestedRecords);
  // Every plant visited over the two sessions.
  EXPECT_EQ(rep["plants"]["visited"], truth().plants);
}
