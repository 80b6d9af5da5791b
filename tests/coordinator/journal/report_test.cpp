// The mission report: figures from a hand-built journal checked against numbers computed here
// independently, the "not judged" form, a resumed mission, JSON and text, and the run PNG.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <string>
#include <vector>

#include "coordinator/journal/journal.hpp"
#include "coordinator/journal/report.hpp"
#include "core/error.hpp"
#include "gtest/gtest.h"

namespace fs = std::filesystem;
using namespace fiore;
using namespace fiore::coordinator;
using nlohmann::json;

namespace {

fs::path scratchDir() {
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("fiore_report_test_" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

// Removes the scratch directory after the tests (FIORE_KEEP_TEST_FILES=1 keeps it, e.g. to
// look at the PNGs). Forked children leave through _exit and never get here.
class ScratchCleanup : public ::testing::Environment {
 public:
  void TearDown() override {
    if (!std::getenv("FIORE_KEEP_TEST_FILES")) {
      std::error_code ec;
      fs::remove_all(scratchDir(), ec);
    }
  }
};
[[maybe_unused]] const auto* const kCleanup =
    ::testing::AddGlobalTestEnvironment(new ScratchCleanup);

std::string freshPath(const std::string& name) {
  const fs::path p = scratchDir() / name;
  fs::remove(p);
  fs::remove(p.string() + "-wal");
  fs::remove(p.string() + "-shm");
  return p.string();
}

double wallNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// p95 by its definition: the smallest sample v with at least 95 % of the samples <= v.
double p95ByDefinition(const std::vector<double>& v) {
  double best = INFINITY;
  for (double c : v) {
    const auto below = std::count_if(v.begin(), v.end(), [&](double x) { return x <= c; });
    if (static_cast<double>(below) >= 0.95 * static_cast<double>(v.size()))
      best = std::min(best, c);
  }
  return best;
}

double meanOf(const std::vector<double>& v) {
  double s = 0;
  for (double x : v)
    s += x;
  return s / static_cast<double>(v.size());
}

RefereeFlower wf(const std::string& id, const std::string& type, const std::string& status) {
  RefereeFlower f;
  f.id = id;
  f.plantId = id.substr(0, id.rfind('_'));
  f.type = type;
  f.ripe = type == "male_open";
  f.status = status;
  return f;
}

FlowerRecord rec(const std::string& label, const std::string& plant, const std::string& result,
                 int attempts, const std::string& reason, double arm, const std::string& trueId,
                 const std::string& trueStatus) {
  FlowerRecord f;
  f.label = label;
  f.plantId = plant;
  f.result = result;
  f.attempts = attempts;
  f.reason = reason;
  f.armSeconds = arm;
  f.believedRipe = true;
  f.judged = true;
  f.trueId = trueId;
  f.trueStatus = trueStatus;
  f.trueRipe = trueId.find("_f") != std::string::npos;
  f.p_Map = Vec3(1, 2, 0.8);
  f.perceptionMs = 12.5;
  f.planningMs = 40;
  return f;
}

PlantRecord plant(const std::string& id, int order, const std::string& status, double drive,
                  double survey, const std::string& reason = "") {
  PlantRecord p;
  p.plantId = id;
  p.order = order;
  p.status = status;
  p.reason = reason;
  p.driveSeconds = drive;
  p.surveySeconds = survey;
  p.hasStop = status != "skipped";
  p.stop = {1.0 + order, -0.5, 0.0};
  return p;
}

// The hand-built mission: what happened to each flower is written next to it.
struct Scenario {
  std::string path;
  std::int64_t id = 0;
  ReportInputs inputs;
  std::vector<double> posErrors, yawErrors;
  double startedWall = 0;
};

Scenario buildScenario(const std::string& name) {
  Scenario s;
  s.path = freshPath(name);
  Journal j = Journal::open(s.path);
  MissionInfo mi;
  mi.worldName = "hand_built";
  mi.worldSeed = 7;
  mi.backend = "twin";
  s.startedWall = wallNow() - 10.0;  // the mission began 10 s ago
  mi.startedWall = s.startedWall;
  s.id = j.beginMission(mi);
  j.recordPlant(s.id, plant("b0_p00", 0, "visited", 10, 2));
  j.recordPlant(s.id, plant("b0_p01", 1, "visited", 8, 4));
  j.recordPlant(s.id, plant("b0_p02", 2, "skipped", 0, 0, "blocked aisle"));
  j.recordPlant(s.id, plant("b0_p03", 3, "visited", 6, 3));

  // L1, L2: harvested into the box (arm 4 s and 6 s) at b0_p00.
  j.recordFlower(s.id, rec("L1", "b0_p00", "harvested", 1, "", 4.0, "b0_p00_f1", "in_box"));
  j.recordFlower(s.id, rec("L2", "b0_p00", "harvested", 1, "", 6.0, "b0_p00_f2", "in_box"));
  // L3: a slip first, then the cut failed twice: last record counts.
  j.recordFlower(s.id,
                 rec("L3", "b0_p01", "failed", 1, "grasp slip", 3.0, "b0_p01_f1", "attached"));
  j.recordFlower(s.id,
                 rec("L3", "b0_p01", "failed", 2, "cut failed", 7.0, "b0_p01_f1", "attached"));
  j.recordFlower(s.id,
                 rec("L4", "b0_p01", "failed", 2, "cut failed", 7.0, "b0_p01_f2", "attached"));
  // L5: ripe but unreachable, never tried.
  j.recordFlower(s.id,
                 rec("L5", "b0_p01", "skipped", 0, "unreachable", 0.0, "b0_p01_f3", "attached"));
  // L6: a female the robot believed ripe, cut into the box (arm 5 s): wrongly picked.
  j.recordFlower(s.id, rec("L6", "b0_p01", "harvested", 1, "", 5.0, "b0_p01_f4", "in_box"));
  // L7: cut, but it fell beside the box.
  j.recordFlower(s.id, rec("L7", "b0_p03", "harvested", 1, "", 4.5, "b0_p03_f3", "free"));
  // L8: nothing there (perception false positive), skipped.
  j.recordFlower(s.id, rec("L8", "b0_p03", "skipped", 0, "lost in close view", 0.0, "", ""));

  // Poses: estimate vs truth with known errors; odometry 0 -> 4 m.
  const std::vector<std::array<double, 7>> poses{// sim, ex, ey, eyaw, tx, ty, tyaw
                                                 {0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0},
                                                 {25, 1.0, -0.5, 0.1, 1.03, -0.46, 0.12},
                                                 {50, 2.0, -0.5, 3.1, 2.0, -0.55, -3.1},
                                                 {75, 3.0, -0.5, 0.0, 3.1, -0.5, 0.05},
                                                 {100, 4.0, -0.5, 0.0, 4.0, -0.5, 0.0}};
  const std::vector<double> odom{0, 1, 2.5, 2.5, 4};
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const auto& p = poses[i];
    PoseSample ps;
    ps.simTime = p[0];
    ps.estimate = {p[1], p[2], p[3]};
    ps.hasTruth = true;
    ps.truth = {p[4], p[5], p[6]};
    ps.odomDistance = odom[i];
    ps.battery = 1.0 - 0.01 * static_cast<double>(i);
    j.recordPose(s.id, ps);
    s.posErrors.push_back(std::hypot(p[1] - p[4], p[2] - p[5]));
    double dy = std::abs(p[3] - p[6]);
    if (dy > M_PI) dy = 2 * M_PI - dy;  // 3.1 vs -3.1 is 0.083 rad apart, not 6.2
    s.yawErrors.push_back(dy);
  }
  JournalEvent e;
  e.state = "dock";
  j.recordEvent(s.id, e);
  e.simTime = 120;
  e.state = "done";
  j.recordEvent(s.id, e);
  for (int k = 1; k <= 20; ++k)
    j.recordMetric(s.id, "planner.arm_ms", 10.0 * k, k);
  j.recordMetric(s.id, "planner.arm_failed", 1.0, 30);
  j.recordMetric(s.id, "perception.survey_ms", 80.0, 31);
  j.recordMetric(s.id, "battery.recharges", 0.0, 32);
  j.recordContacts(s.id, {{"arm_link_6", "b0_p00_leaves", 5.0, 6.0, 3.0, 0.01},
                          {"arm_link_5", "b0_p01_stem", 20.0, 21.0, 7.5, 0.002},
                          {"gripper_left", "b0_p01_f1", 22.0, 22.5, 1.0, 0.001},
                          {"arm_link_3", "greenhouse/tub_b0", 23.0, 24.0, 12.0, 0.004},
                          {"arm_link_2", "fiore_mm/base_link", 25.0, 25.1, 50.0, 0.003}});
  j.finishMission(s.id, "finished");

  ReportInputs& in = s.inputs;
  in.judged = true;
  in.worldFlowers = {
      wf("b0_p00_f1", "male_open", "in_box"),     wf("b0_p00_f2", "male_open", "in_box"),
      wf("b0_p00_f3", "male_closed", "attached"), wf("b0_p01_f1", "male_open", "attached"),
      wf("b0_p01_f2", "male_open", "attached"),   wf("b0_p01_f3", "male_open", "attached"),
      wf("b0_p01_f4", "female", "in_box"),        wf("b0_p02_f1", "male_open", "attached"),
      wf("b0_p03_f1", "male_open", "attached"),   wf("b0_p03_f2", "male_closed", "torn"),
      wf("b0_p03_f3", "male_open", "free")};
  in.flowersInBox = 3;
  // The referee's current contacts: the leaves contact grew, and a new one.
  in.contacts = {{"arm_link_6", "b0_p00_leaves", 5.0, 7.0, 4.0, 0.012},
                 {"arm_link_6", "b0_p03_leaves", 40.0, 41.0, 2.0, 0.005}};
  in.overlayImages = {"close_view_L1.png"};
  return s;
}

const MissedGroup* group(const MissionReport& r, const std::string& reason) {
  for (const auto& g : r.missedByReason)
    if (g.reason == reason) return &g;
  return nullptr;
}

}  // namespace

TEST(Stat, NearestRankP95MatchesTheDefinitionOnRandomSamples) {
  std::mt19937_64 rng(99);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 60);
    std::vector<double> v;
    for (int i = 0; i < n; ++i)
      v.push_back(std::uniform_real_distribution<double>(-5, 50)(rng));
    const Stat s = statOf(v);
    ASSERT_EQ(s.count, n);
    EXPECT_EQ(s.p95, p95ByDefinition(v));
    EXPECT_NEAR(s.mean, meanOf(v), 1e-12);
    EXPECT_EQ(s.max, *std::max_element(v.begin(), v.end()));
    EXPECT_EQ(s.min, *std::min_element(v.begin(), v.end()));
  }
  EXPECT_EQ(statOf({}).count, 0);
  EXPECT_EQ(statOf({NAN, 2.0}).count, 1);  // non-finite samples are dropped
}

TEST(ContactKind, NamesOfTheTwin) {
  EXPECT_EQ(contactKind("b0_p03_leaves"), "leaves");
  EXPECT_EQ(contactKind("b0_p03_stem"), "stem");
  EXPECT_EQ(contactKind("b0_p03_string"), "stem");
  EXPECT_EQ(contactKind("b0_p03_f1"), "flower");
  EXPECT_EQ(contactKind("b0_p03_f12_peduncle"), "flower");
  EXPECT_EQ(contactKind("greenhouse/tub_b0"), "greenhouse");
  EXPECT_EQ(contactKind("fiore_mm/base_link"), "robot");
  EXPECT_EQ(contactKind("b0_p03_fx"), "other");
  // A cut peduncle's piece left on the plant is the flower's; a crate dropped at run time is an
  // obstacle (MissionScenario.BlockedAisle... took a stub for the crate when both were "other").
  EXPECT_EQ(contactKind("b0_p02_f1_stub"), "flower");
  EXPECT_EQ(contactKind("obstacle/fault_crate"), "obstacle");
  EXPECT_EQ(contactKind("b0_p02_obstacle/x"), "other");
}

TEST(Report, FiguresOfAHandBuiltMissionMatchIndependentComputation) {
  const Scenario s = buildScenario("report.db");
  const Journal j = Journal::open(s.path, JournalOptions{.readOnly = true});
  const MissionReport r = buildReport(j, s.id, s.inputs);
  EXPECT_TRUE(r.judged);
  EXPECT_EQ(r.status, "finished");
  EXPECT_EQ(r.worldName, "hand_built");
  // World.
  EXPECT_EQ(r.flowersInWorld, 11);
  EXPECT_EQ(r.ripeInWorld, 8);
  EXPECT_EQ(r.flowersByType.at("male_open"), 8);
  EXPECT_EQ(r.flowersByType.at("male_closed"), 2);
  EXPECT_EQ(r.flowersByType.at("female"), 1);
  // Plants.
  EXPECT_EQ(r.plantsPlanned, 4);
  EXPECT_EQ(r.plantsVisited, 3);
  EXPECT_EQ(r.plantsSkipped, 1);
  ASSERT_EQ(r.skippedPlants.size(), 1u);
  EXPECT_EQ(r.skippedPlants[0].second, "blocked aisle");
  // Robot's view: 8 labels; L5 and L8 never tried; L1 L2 L6 L7 believed harvested.
  EXPECT_EQ(r.detected, 8);
  EXPECT_EQ(r.attempted, 6);
  EXPECT_EQ(r.harvestedBelieved, 4);
  EXPECT_EQ(r.failed, 2);
  EXPECT_EQ(r.skipped, 2);
  EXPECT_EQ(r.failedByReason.at("cut failed"), 2);
  EXPECT_EQ(r.failedByReason.count("grasp slip"), 0u);  // superseded by L3's last record
  // Judged: in the box L1, L2 and the female of L6.
  EXPECT_EQ(r.harvested, 3);
  EXPECT_EQ(r.harvestedRipe, 2);
  EXPECT_DOUBLE_EQ(r.harvestSuccess, 2.0 / 8.0);
  EXPECT_EQ(r.falseDetections, 1);
  EXPECT_EQ(r.wronglyPicked, std::vector<std::string>{"b0_p01_f4"});
  EXPECT_EQ(r.knockedOff, std::vector<std::string>{"b0_p03_f2"});
  EXPECT_EQ(r.missed, 6);
  ASSERT_NE(group(r, "cut failed"), nullptr);
  EXPECT_EQ(group(r, "cut failed")->flowerIds,
            (std::vector<std::string>{"b0_p01_f1", "b0_p01_f2"}));
  EXPECT_EQ(r.missedByReason.front().reason, "cut failed");  // the most frequent first
  ASSERT_NE(group(r, "unreachable"), nullptr);
  EXPECT_EQ(group(r, "unreachable")->flowerIds, std::vector<std::string>{"b0_p01_f3"});
  ASSERT_NE(group(r, "plant skipped: blocked aisle"), nullptr);
  EXPECT_EQ(group(r, "plant skipped: blocked aisle")->flowerIds,
            std::vector<std::string>{"b0_p02_f1"});
  ASSERT_NE(group(r, "not detected"), nullptr);
  EXPECT_EQ(group(r, "not detected")->flowerIds, std::vector<std::string>{"b0_p03_f1"});
  ASSERT_NE(group(r, "lost after cut (free)"), nullptr);
  EXPECT_EQ(group(r, "lost after cut (free)")->flowerIds, std::vector<std::string>{"b0_p03_f3"});
  int grouped = 0;
  for (const auto& g : r.missedByReason)
    grouped += static_cast<int>(g.flowerIds.size());
  EXPECT_EQ(grouped, r.missed);
  EXPECT_EQ(r.refereeFlowersInBox, 3);

  // Contacts: leaves 2 (the grown one counted once, max 4 N), stem, flower, greenhouse; the
  // robot's self contact is listed apart and not a plant contact.
  EXPECT_EQ(r.contactCount, 5);
  EXPECT_DOUBLE_EQ(r.maxContactForce, 12.0);
  for (const auto& k : r.contactsByKind) {
    if (k.kind == "leaves") {
      EXPECT_EQ(k.count, 2);
      EXPECT_DOUBLE_EQ(k.maxForce, 4.0);
    }
    if (k.kind == "stem") {
      EXPECT_EQ(k.count, 1);
    }
    if (k.kind == "flower") {
      EXPECT_EQ(k.count, 1);
    }
    if (k.kind == "greenhouse") {
      EXPECT_DOUBLE_EQ(k.maxForce, 12.0);
    }
    if (k.kind == "robot") {
      EXPECT_EQ(k.count, 1);
    }
  }

  // Time per harvested flower: counted are L1, L2 (b0_p00: 10 + 2 s shared by two) and L6
  // (b0_p01: 8 + 4 s, the only one there); L7 is not in the box.
  const std::vector<double> arm{4.0, 6.0, 5.0};
  const std::vector<double> total{4.0 + 12.0 / 2, 6.0 + 12.0 / 2, 5.0 + 12.0};
  EXPECT_EQ(r.armSecondsPerHarvest.count, 3);
  EXPECT_DOUBLE_EQ(r.armSecondsPerHarvest.mean, meanOf(arm));
  EXPECT_DOUBLE_EQ(r.armSecondsPerHarvest.p95, p95ByDefinition(arm));
  EXPECT_DOUBLE_EQ(r.totalSecondsPerHarvest.mean, meanOf(total));
  EXPECT_DOUBLE_EQ(r.totalSecondsPerHarvest.p95, p95ByDefinition(total));
  EXPECT_DOUBLE_EQ(r.totalSecondsPerHarvest.max, 17.0);

  // Sim 0..120 s; wall: from the start 10 s ago to the finish.
  EXPECT_DOUBLE_EQ(r.simSeconds, 120.0);
  EXPECT_GE(r.wallSeconds, 10.0);
  EXPECT_LT(r.wallSeconds, 30.0);
  EXPECT_NEAR(r.realTimeFactor, 120.0 / r.wallSeconds, 1e-12);
  EXPECT_DOUBLE_EQ(r.missionSecondsPerHarvest, 120.0 / 3);
  EXPECT_DOUBLE_EQ(r.distanceDriven, 4.0);
  // Localization.
  EXPECT_EQ(r.localizationError.count, 5);
  EXPECT_NEAR(r.localizationError.mean, meanOf(s.posErrors), 1e-12);
  EXPECT_NEAR(r.localizationError.p95, p95ByDefinition(s.posErrors), 1e-12);
  EXPECT_NEAR(r.localizationError.max, *std::max_element(s.posErrors.begin(), s.posErrors.end()),
              1e-12);
  EXPECT_NEAR(r.headingError.mean, meanOf(s.yawErrors), 1e-9);
  EXPECT_NEAR(r.headingError.max, *std::max_element(s.yawErrors.begin(), s.yawErrors.end()), 1e-9);
  // Metrics by prefix.
  ASSERT_EQ(r.planner.size(), 2u);
  EXPECT_EQ(r.planner[0].name, "planner.arm_failed");
  EXPECT_EQ(r.planner[1].name, "planner.arm_ms");
  std::vector<double> armMs;
  for (int k = 1; k <= 20; ++k)
    armMs.push_back(10.0 * k);
  EXPECT_DOUBLE_EQ(r.planner[1].stat.mean, meanOf(armMs));
  EXPECT_DOUBLE_EQ(r.planner[1].stat.p95, p95ByDefinition(armMs));
  EXPECT_DOUBLE_EQ(r.planner[1].last, 200.0);
  ASSERT_EQ(r.perception.size(), 1u);
  ASSERT_EQ(r.otherMetrics.size(), 1u);
  EXPECT_DOUBLE_EQ(r.perceptionMsTotal, 9 * 12.5);  // 9 flower records
  EXPECT_DOUBLE_EQ(r.planningMsTotal, 9 * 40.0);

  // Outcomes per flower.
  std::map<std::string, std::string> outcome;
  for (const auto& f : r.flowers)
    outcome[f.id.empty() ? "label:" + f.label : f.id] = f.outcome;
  EXPECT_EQ(outcome.at("b0_p00_f1"), "harvested");
  EXPECT_EQ(outcome.at("b0_p00_f3"), "not_ripe");
  EXPECT_EQ(outcome.at("b0_p01_f1"), "failed");
  EXPECT_EQ(outcome.at("b0_p01_f3"), "missed");
  EXPECT_EQ(outcome.at("b0_p01_f4"), "wrongly_picked");
  EXPECT_EQ(outcome.at("b0_p03_f1"), "missed");
  EXPECT_EQ(outcome.at("b0_p03_f2"), "knocked_off");
  EXPECT_EQ(outcome.at("b0_p03_f3"), "failed");
  EXPECT_EQ(outcome.at("label:L8"), "false_detection");
  EXPECT_EQ(r.flowers.size(), 12u);

  // With the wall time the mission measured itself.
  ReportInputs in2 = s.inputs;
  in2.wallSeconds = 6.0;
  const MissionReport r2 = buildReport(j, s.id, in2);
  EXPECT_DOUBLE_EQ(r2.wallSeconds, 6.0);
  EXPECT_DOUBLE_EQ(r2.realTimeFactor, 20.0);
}

TEST(Report, JsonParsesAndCarriesTheFigures) {
  const Scenario s = buildScenario("json.db");
  const Journal j = Journal::open(s.path);
  const MissionReport r = buildReport(j, s.id, s.inputs);
  const json d = json::parse(reportJson(r));
  EXPECT_EQ(d["mission"], s.id);
  EXPECT_EQ(d["world"]["name"], "hand_built");
  EXPECT_EQ(d["world"]["seed"], 7);
  EXPECT_EQ(d["judged"], true);
  EXPECT_EQ(d["world_flowers"]["total"], 11);
  EXPECT_EQ(d["world_flowers"]["ripe"], 8);
  EXPECT_EQ(d["world_flowers"]["by_type"]["female"], 1);
  EXPECT_EQ(d["robot"]["detected"], 8);
  EXPECT_EQ(d["robot"]["attempted"], 6);
  EXPECT_EQ(d["harvested"], 3);
  EXPECT_EQ(d["harvested_ripe"], 2);
  EXPECT_DOUBLE_EQ(d["harvest_success"].get<double>(), 0.25);
  EXPECT_EQ(d["missed"], 6);
  EXPECT_EQ(d["missed_by_reason"][0]["reason"], "cut failed");
  EXPECT_EQ(d["missed_by_reason"][0]["count"], 2);
  EXPECT_EQ(d["wrongly_picked"], 1);
  EXPECT_EQ(d["wrongly_picked_flowers"][0], "b0_p01_f4");
  EXPECT_EQ(d["knocked_off"], 1);
  EXPECT_EQ(d["false_detections"], 1);
  EXPECT_EQ(d["contacts"]["count"], 5);
  EXPECT_DOUBLE_EQ(d["contacts"]["max_force"].get<double>(), 12.0);
  EXPECT_EQ(d["contacts"]["by_kind"]["leaves"]["count"], 2);
  EXPECT_DOUBLE_EQ(d["time_per_harvested_flower"]["arm"]["mean"].get<double>(), 5.0);
  EXPECT_DOUBLE_EQ(d["time_per_harvested_flower"]["including_base"]["p95"].get<double>(), 17.0);
  EXPECT_DOUBLE_EQ(d["sim_seconds"].get<double>(), 120.0);
  EXPECT_GT(d["wall_seconds"].get<double>(), 0.0);
  EXPECT_GT(d["real_time_factor"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(d["distance_driven"].get<double>(), 4.0);
  EXPECT_EQ(d["localization_error"]["position_m"]["count"], 5);
  EXPECT_EQ(d["planner"]["planner.arm_ms"]["count"], 20);
  EXPECT_EQ(d["perception"]["perception.survey_ms"]["count"], 1);
  EXPECT_EQ(d["flowers"].size(), 12u);
  EXPECT_EQ(d["overlay_images"][0], "close_view_L1.png");
  {
    // The harvested flowers carry the times the per-flower statistics are made of.
    std::vector<double> arm, total;
    for (const auto& f : d["flowers"])
      if (f.contains("arm_seconds")) {
        // In the box by the robot's hand: ripe (harvested) or not (wrongly picked).
        EXPECT_TRUE(f["outcome"] == "harvested" || f["outcome"] == "wrongly_picked") << f;
        arm.push_back(f["arm_seconds"].get<double>());
        total.push_back(f["total_seconds"].get<double>());
      }
    const Stat a = statOf(arm), t = statOf(total);
    EXPECT_EQ(a.count, d["time_per_harvested_flower"]["arm"]["count"].get<int>());
    EXPECT_DOUBLE_EQ(a.mean, d["time_per_harvested_flower"]["arm"]["mean"].get<double>());
    EXPECT_DOUBLE_EQ(t.p95, d["time_per_harvested_flower"]["including_base"]["p95"].get<double>());
  }

  const std::string text = reportText(r);
  for (const char* part :
       {"Harvested (in the box): 2 of 8 ripe = 25.0 %, plus 1 not ripe",
        "cut failed: 2 (b0_p01_f1, b0_p01_f2)", "plant skipped: blocked aisle",
        "Wrongly picked (not ripe): 1 (b0_p01_f4)", "False detections: 1", "Distance driven: 4.0 m",
        "planner.arm_ms", "skipped b0_p02: blocked aisle"})
    EXPECT_NE(text.find(part), std::string::npos) << "missing '" << part << "' in\n" << text;
  EXPECT_EQ(text.find("not judged"), std::string::npos) << text;
}

TEST(Report, WithoutARefereeTheJudgedFiguresSayNotJudged) {
  Scenario s = buildScenario("unjudged.db");
  s.inputs = ReportInputs{};  // live hardware: no referee, no world truth
  const Journal j = Journal::open(s.path);
  const MissionReport r = buildReport(j, s.id, s.inputs);
  EXPECT_FALSE(r.judged);
  EXPECT_EQ(r.detected, 8);
  EXPECT_EQ(r.harvestedBelieved, 4);
  // Without the referee every robot-harvested record counts for the time per flower.
  EXPECT_EQ(r.armSecondsPerHarvest.count, 4);
  EXPECT_DOUBLE_EQ(r.armSecondsPerHarvest.mean, (4.0 + 6.0 + 5.0 + 4.5) / 4);
  EXPECT_EQ(r.flowers.size(), 8u);
  const json d = json::parse(reportJson(r));
  for (const char* key :
       {"harvested", "harvest_success", "missed", "missed_by_reason", "wrongly_picked",
        "false_detections", "contacts", "knocked_off", "harvested_ripe", "referee_flowers_in_box"})
    EXPECT_EQ(d[key], "not judged") << key;
  EXPECT_EQ(d["world_flowers"]["total"], "not judged");
  EXPECT_EQ(d["robot"]["harvested_believed"], 4);
  // The poses still had truth (a twin without referee is odd, but the figure is honest).
  EXPECT_EQ(d["localization_error"]["position_m"]["count"], 5);
  const std::string text = reportText(r);
  EXPECT_NE(text.find("Harvested (in the box): not judged"), std::string::npos) << text;
  EXPECT_NE(text.find("Missed ripe flowers: not judged"), std::string::npos) << text;
  EXPECT_NE(text.find("believes it harvested 4"), std::string::npos) << text;
}

TEST(Report, ResumedMissionKeepsEarlierSessionsHarvest) {
  const std::string path = freshPath("resumed.db");
  std::int64_t id = 0;
  {
    Journal j = Journal::open(path);
    id = j.beginMission(MissionInfo{"w", 1, "{}", "twin", 0});
    j.recordPlant(id, plant("b0_p00", 0, "visited", 4, 1));
    JournalEvent e;
    e.state = "start";
    j.recordEvent(id, e);  // sim 0
    j.recordFlower(id, rec("A", "b0_p00", "harvested", 1, "", 3.0, "b0_p00_f1", "in_box"));
    e.simTime = 50;
    j.recordEvent(id, e);
  }  // the process dies here
  {
    Journal j = Journal::open(path);
    ASSERT_EQ(j.resumableMission(), id);
    j.resumeMission(id);
    j.recordPlant(id, plant("b0_p01", 1, "visited", 4, 1));
    // B went into the box, but fell out again by the end of the mission.
    j.recordFlower(id, rec("B", "b0_p01", "harvested", 1, "", 3.0, "b0_p01_f1", "in_box"));
    JournalEvent e;
    e.simTime = 50;  // the mission's clock continues from the first session
    j.recordEvent(id, e);
    e.simTime = 80;
    j.recordEvent(id, e);
    j.finishMission(id, "finished");
  }
  const Journal j = Journal::open(path);
  ReportInputs in;
  in.judged = true;
  // The restarted twin grew A again (it knows nothing of the first session).
  in.worldFlowers = {wf("b0_p00_f1", "male_open", "attached"),
                     wf("b0_p01_f1", "male_open", "free")};
  const MissionReport r = buildReport(j, id, in);
  EXPECT_EQ(r.sessions, 2);
  EXPECT_EQ(r.harvested, 1);
  EXPECT_DOUBLE_EQ(r.harvestSuccess, 0.5);
  ASSERT_NE(group(r, "lost after cut (free)"), nullptr);
  EXPECT_EQ(group(r, "lost after cut (free)")->flowerIds, std::vector<std::string>{"b0_p01_f1"});
  EXPECT_DOUBLE_EQ(r.simSeconds, 50.0 + 30.0);  // per session: 0..50 and 50..80
  EXPECT_EQ(r.armSecondsPerHarvest.count, 1);
  EXPECT_DOUBLE_EQ(r.totalSecondsPerHarvest.mean, 3.0 + 5.0);
  EXPECT_NE(reportText(r).find("resumed 1x"), std::string::npos);
}

// ------------------------------------------------------------------ PNG

namespace {

worlds::WorldData pngWorld() {
  worlds::WorldData w;
  w.name = "png_world";
  w.seed = 3;
  auto& m = w.floorMap;
  m.boundsMin = Vec2(-0.5, -1.5);
  m.boundsMax = Vec2(6.0, 1.5);
  worlds::MapPolygon tub;
  tub.name = "tub_b0";
  tub.kind = "tub";
  tub.vertices = {Vec2(0.5, 0.5), Vec2(5.5, 0.5), Vec2(5.5, 1.2), Vec2(0.5, 1.2)};
  m.obstacles.push_back(tub);
  worlds::PlantTruth p;
  p.id = "b0_p00";
  p.base = Vec3(1.0, 1.0, 0.3);
  w.truth.plants.push_back(p);
  return w;
}

cv::Vec3b pixelAt(const cv::Mat& img, const worlds::WorldData& w, double ppm, double x, double y) {
  const int col =
      static_cast<int>(std::lround((x - (w.floorMap.boundsMin.x() - kRunPngMargin)) * ppm));
  const int row =
      kRunPngTitleHeight +
      static_cast<int>(std::lround((w.floorMap.boundsMax.y() + kRunPngMargin - y) * ppm));
  return img.at<cv::Vec3b>(row, col);  // BGR
}

bool near(const cv::Vec3b& bgr, const Rgb& c, int tol) {
  return std::abs(bgr[2] - c.r) <= tol && std::abs(bgr[1] - c.g) <= tol &&
         std::abs(bgr[0] - c.b) <= tol;
}

}  // namespace

TEST(RunPng, FlowersPathsAndLegendAtTheirPlaces) {
  worlds::WorldData w = pngWorld();
  MissionReport r;
  r.judged = true;
  r.worldName = "png_world";
  r.status = "finished";
  const std::vector<std::string> outcomes{"harvested",      "failed",   "missed",
                                          "wrongly_picked", "not_ripe", "knocked_off",
                                          "false_detection"};
  for (std::size_t i = 0; i < outcomes.size(); ++i) {
    const Vec3 at(0.8 + 0.6 * static_cast<double>(i), 0.85, 0.9);
    FlowerOutcome f;
    f.outcome = outcomes[i];
    if (f.outcome == "false_detection") {
      f.hasEstimate = true;
      f.estimate = at;
    } else {
      f.id = "b0_p00_f" + std::to_string(i);
      worlds::FlowerTruth t;
      t.id = f.id;
      t.center = at;  // drawn where it grew ...
      w.truth.flowers.push_back(t);
      f.hasTruthCenter = true;
      f.truthCenter = Vec3(0.0, 0.0, 0.5);  // ... not where it ended (the box)
    }
    r.flowers.push_back(f);
  }
  for (int k = 0; k <= 50; ++k) {
    PoseSample s;
    s.session = 1;
    s.estimate = {0.1 * k, -0.4, 0.0};
    s.hasTruth = true;
    s.truth = {0.1 * k, -0.9, 0.0};
    r.path.push_back(s);
  }
  PlantRecord stop = plant("b0_p00", 0, "visited", 1, 1);
  stop.stop = {1.0, -0.4, 0.0};
  r.plants.push_back(stop);

  const double ppm = 60;
  const std::string path = freshPath("run.png");
  renderRunPng(r, w, path, ppm);
  const cv::Mat img = cv::imread(path, cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  const int mapW = static_cast<int>(std::ceil((6.5 + 2 * kRunPngMargin) * ppm));
  EXPECT_GT(img.cols, mapW + 200);  // the legend
  for (std::size_t i = 0; i < outcomes.size(); ++i) {
    const double x = 0.8 + 0.6 * static_cast<double>(i);
    if (outcomes[i] == "false_detection") {  // a cross: its arms pass 2 px off the centre too
      EXPECT_TRUE(near(pixelAt(img, w, ppm, x, 0.85), outcomeColor(outcomes[i]), 0)) << outcomes[i];
      continue;
    }
    EXPECT_TRUE(near(pixelAt(img, w, ppm, x, 0.85), outcomeColor(outcomes[i]), 0)) << outcomes[i];
  }
  // Nothing drawn at the flowers' final (box) position.
  EXPECT_FALSE(near(pixelAt(img, w, ppm, 0.0, 0.0), outcomeColor("harvested"), 30));
  // True path (white, 3 px) and estimated path (blue) where they were.
  for (double x : {0.5, 2.5, 4.5}) {
    EXPECT_TRUE(near(pixelAt(img, w, ppm, x, -0.9), truePathColor(), 0)) << x;
    const cv::Vec3b e = pixelAt(img, w, ppm, x, -0.4);
    EXPECT_TRUE(near(e, estimatedPathColor(), 60)) << x << ": " << e;
  }
  // Away from everything: the soil colour of worlds' map.
  EXPECT_TRUE(near(pixelAt(img, w, ppm, 5.8, -1.3), Rgb{150, 120, 88}, 0));
  // The tub, under no flower.
  EXPECT_TRUE(near(pixelAt(img, w, ppm, 5.3, 1.1), Rgb{140, 190, 235}, 0));
  // The stop marker near the stop.
  bool stopSeen = false;
  for (int dy = -4; dy <= 4 && !stopSeen; ++dy)
    for (int dx = -4; dx <= 4 && !stopSeen; ++dx)
      stopSeen = near(pixelAt(img, w, ppm, 1.0 + dx / ppm, -0.4 + dy / ppm), Rgb{255, 230, 0}, 40);
  EXPECT_TRUE(stopSeen);
  // The legend holds a swatch of every outcome colour.
  const cv::Mat legend = img.colRange(mapW, img.cols);
  for (const auto& o : outcomes) {
    const Rgb c = outcomeColor(o);
    bool found = false;
    for (int y = 0; y < legend.rows && !found; ++y)
      for (int x = 0; x < legend.cols && !found; ++x)
        found = near(legend.at<cv::Vec3b>(y, x), c, 0);
    EXPECT_TRUE(found) << o;
  }
}

TEST(RunPng, BadArgumentsAreErrors) {
  const worlds::WorldData w = pngWorld();
  const MissionReport r;
  EXPECT_THROW(renderRunPng(r, w, freshPath("a.png"), 2.0), Error);
  EXPECT_THROW(renderRunPng(r, w, (scratchDir() / "no_dir" / "a.png").string()), Error);
  EXPECT_THROW(renderRunPng(r, worlds::WorldData{}, freshPath("b.png")), Error);
  renderRunPng(r, w, freshPath("empty.png"));  // an empty report still draws the map
  EXPECT_TRUE(fs::exists(scratchDir() / "empty.png"));
}

// The default greenhouse through the whole chain: journal -> report -> PNG, with a synthetic
// drive along the first aisle and every flower given an outcome from its ground truth.
TEST(RunPng, DefaultWorldThroughJournalAndReport) {
  const worlds::GeneratedWorld g = worlds::generateWorld(worlds::defaultSpec());
  const worlds::WorldData& w = g.data;
  ASSERT_FALSE(w.floorMap.aisles.empty());
  const std::string path = freshPath("default.db");
  Journal j = Journal::open(path);
  const auto id = j.beginMission(MissionInfo{w.name, w.seed, "{}", "twin", 0});
  const worlds::Aisle& a = w.floorMap.aisles.front();
  JournalEvent e;
  j.recordEvent(id, e);
  for (int k = 0; k <= 100; ++k) {
    PoseSample s;
    s.simTime = k;
    const double x = a.xMin + 0.5 + (a.xMax - a.xMin - 1.0) * k / 100.0;
    s.truth = {x, a.yCenter + 0.02 * std::sin(0.3 * k), 0.0};
    s.estimate = {x + 0.03, s.truth.y - 0.04, 0.0};
    s.hasTruth = true;
    s.odomDistance = x - a.xMin;
    j.recordPose(id, s);
  }
  ReportInputs in;
  in.judged = true;
  int n = 0;
  std::map<std::string, int> want;
  for (const auto& p : w.truth.plants)
    if (p.bed == 0) {
      PlantRecord pr = plant(p.id, n, n % 5 == 4 ? "skipped" : "visited", 4, 2, "blocked aisle");
      pr.stop = {p.base.x(), a.yCenter, 0.0};
      j.recordPlant(id, pr);
      ++n;
    }
  int k = 0;
  for (const auto& f : w.truth.flowers) {
    RefereeFlower rf = wf(f.id, worlds::toString(f.type), "attached");
    rf.plantId = f.plantId;
    rf.center = f.center;
    if (f.ripe && f.bed == 0 && k++ % 4 != 3) {
      j.recordFlower(
          id, rec("L" + std::to_string(k), f.plantId, "harvested", 1, "", 4.0, f.id, "in_box"));
      rf.status = "in_box";
      ++want["harvested"];
    } else {
      ++want[f.ripe ? "missed" : "not_ripe"];
    }
    in.worldFlowers.push_back(rf);
  }
  e.simTime = 100;
  j.recordEvent(id, e);
  j.finishMission(id, "finished");
  const MissionReport r = buildReport(j, id, in);
  EXPECT_EQ(r.harvested, want["harvested"]);
  EXPECT_EQ(r.missed, want["missed"]);
  EXPECT_EQ(r.flowersInWorld, static_cast<int>(w.truth.flowers.size()));
  const std::string png = freshPath("default_run.png");
  renderRunPng(r, w, png, 50);
  const cv::Mat img = cv::imread(png, cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  // Every harvested flower shows the harvested colour at its ground-truth centre.
  for (const auto& f : r.flowers) {
    if (f.outcome != "harvested") continue;
    EXPECT_TRUE(near(pixelAt(img, w, 50, f.truthCenter.x(), f.truthCenter.y()),
                     outcomeColor("harvested"), 0))
        << f.id << " " << pixelAt(img, w, 50, f.truthCenter.x(), f.truthCenter.y());
  }
}

// The mission books its simulated time to phases ("time.<phase>" metric deltas, possibly
// several per phase and session); the report sums them, groups them, puts the sim time nobody
// booked under "unaccounted" and keeps them out of the other metrics.
TEST(Report, TimeByPhaseSumsTheBookedDeltasAndNamesTheRest) {
  const std::string path = freshPath("phases.db");
  Journal j = Journal::open(path);
  MissionInfo info;
  info.worldName = "phases";
  const auto id = j.beginMission(info);
  JournalEvent e;
  e.state = "start";
  e.simTime = 0;
  j.recordEvent(id, e);
  e.state = "done";
  e.simTime = 100;
  j.recordEvent(id, e);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(0.1, 1.0);
  // Random splits of known totals into deltas, as the mission flushes them stop by stop.
  const std::map<std::string, double> totals{{"drive", 12.5},   {"settle", 2.5},
                                             {"survey", 20.0},  {"harvest", 55.0},
                                             {"charging", 4.0}, {"localize", 0.5}};
  double booked = 0;
  for (const auto& [phase, total] : totals) {
    double left = total;
    while (left > 1e-9) {
      const double d = std::min(left, u(rng) * total / 3);
      j.recordMetric(id, "time." + phase, d, 50);
      left -= d;
    }
    booked += total;
  }
  j.recordMetric(id, "base.replans", 2, 50);
  const MissionReport r = buildReport(j, id, ReportInputs{});
  ASSERT_DOUBLE_EQ(r.simSeconds, 100.0);
  std::map<std::string, double> got;
  for (const auto& p : r.timeByPhase)
    got[p.phase] = p.seconds;
  ASSERT_EQ(got.size(), totals.size() + 1) << "every phase and 'unaccounted'";
  for (const auto& [phase, total] : totals)
    EXPECT_NEAR(got[phase], total, 1e-9) << phase;
  EXPECT_NEAR(got["unaccounted"], 100.0 - booked, 1e-9);
  for (std::size_t k = 1; k < r.timeByPhase.size(); ++k)
    EXPECT_GE(r.timeByPhase[k - 1].seconds, r.timeByPhase[k].seconds) << "largest first";
  EXPECT_NEAR(r.timeByGroup.at("arm"), 75.0, 1e-9);
  EXPECT_NEAR(r.timeByGroup.at("base"), 15.0, 1e-9);
  EXPECT_NEAR(r.timeByGroup.at("battery"), 4.0, 1e-9);
  EXPECT_NEAR(r.timeByGroup.at("localization"), 0.5, 1e-9);
  EXPECT_NEAR(r.timeByGroup.at("other"), 100.0 - booked, 1e-9);
  for (const auto& m : r.otherMetrics)
    EXPECT_NE(m.name.rfind("time.", 0), 0u) << m.name << " belongs to the time by phase";
  const json d = json::parse(reportJson(r));
  EXPECT_NEAR(d["time_by_phase"]["harvest"]["seconds"].get<double>(), 55.0, 1e-9);
  EXPECT_NEAR(d["time_by_phase"]["harvest"]["fraction"].get<double>(), 0.55, 1e-9);
  EXPECT_TRUE(d["time_by_phase"]["harvest"]["per_harvested"].is_null()) << "nothing harvested";
  EXPECT_NEAR(d["time_by_group"]["base"]["seconds"].get<double>(), 15.0, 1e-9);
  EXPECT_TRUE(d["metrics"].contains("base.replans"));
  EXPECT_FALSE(d["metrics"].contains("time.drive"));
  EXPECT_NE(reportText(r).find("Where the simulated time went: arm 75 s (75 %)"), std::string::npos)
      << reportText(r);
  for (const char* p :
       {"drive", "leave_bed", "settle", "approach", "retreat", "turn", "escape", "return_to_dock"})
    EXPECT_EQ(phaseGroup(p), "base") << p;
  EXPECT_EQ(phaseGroup("battery_trip"), "battery");
  EXPECT_EQ(phaseGroup("survey"), "arm");
  EXPECT_EQ(phaseGroup("something new"), "other");
}

// The harvester's per-phase arm time ("arm_time.<phase>" metric deltas, flushed stop by stop,
// over two sessions): summed, largest first, fractions of their total, per harvested flower
// (robot-harvested records without a referee), kept apart from the other metrics and from the
// mission's own phases.
TEST(Report, ArmTimeByPhaseSumsDeltasPerHarvestedFlower) {
  const std::string path = freshPath("arm_phases.db");
  Journal j = Journal::open(path);
  MissionInfo info;
  info.worldName = "arm_phases";
  const auto id = j.beginMission(info);
  JournalEvent e;
  e.state = "start";
  e.simTime = 0;
  j.recordEvent(id, e);
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(0.05, 1.0);
  std::map<std::string, double> totals;
  const char* phases[] = {"survey", "sweep",   "close_view", "pre_grasp", "approach", "grasp",
                          "cut",    "retreat", "to_box",     "release",   "home",     "other"};
  for (const char* ph : phases)
    totals[ph] = 40.0 * u(rng);
  double sum = 0;
  for (const auto& [phase, total] : totals) {
    double left = total;
    while (left > 1e-9) {
      const double d = std::min(left, u(rng) * total / 2);
      j.recordMetric(id, "arm_time." + phase, d, 10);
      left -= d;
    }
    sum += total;
  }
  j.recordMetric(id, "time.harvest", 123.0, 10);
  j.recordMetric(id, "harvest.arm_seconds", 77.0, 10);
  // Three robot-harvested flowers and one failed: n = 3.
  for (int k = 0; k < 4; ++k) {
    FlowerRecord f;
    f.label = "p0@a0/s1#" + std::to_string(k);
    f.plantId = "p0";
    f.result = k < 3 ? "harvested" : "failed";
    f.attempts = 1;
    f.armSeconds = 5.0 + k;
    f.startSim = 10.0 * k;
    f.endSim = f.startSim + f.armSeconds;
    j.recordFlower(id, f);
  }
  e.state = "done";
  e.simTime = 100;
  j.recordEvent(id, e);
  const MissionReport r = buildReport(j, id, ReportInputs{});
  ASSERT_EQ(r.armSecondsPerHarvest.count, 3);
  ASSERT_EQ(r.armTimeByPhase.size(), totals.size());
  EXPECT_NEAR(r.armTimeTotal, sum, 1e-9);
  for (const auto& p : r.armTimeByPhase)
    EXPECT_NEAR(p.seconds, totals.at(p.phase), 1e-9) << p.phase;
  for (std::size_t k = 1; k < r.armTimeByPhase.size(); ++k)
    EXPECT_GE(r.armTimeByPhase[k - 1].seconds, r.armTimeByPhase[k].seconds) << "largest first";
  for (const auto& p : r.timeByPhase)
    EXPECT_NE(p.phase.rfind("arm_time", 0), 0u) << p.phase << " is not a mission phase";
  for (const auto& m : r.otherMetrics)
    EXPECT_NE(m.name.rfind("arm_time.", 0), 0u) << m.name << " belongs to the arm's phases";
  const json d = json::parse(reportJson(r));
  ASSERT_TRUE(d.contains("arm_time_by_phase"));
  double fractions = 0;
  for (const auto& [phase, total] : totals) {
    const auto& o = d["arm_time_by_phase"][phase];
    EXPECT_NEAR(o["seconds"].get<double>(), total, 1e-9) << phase;
    EXPECT_NEAR(o["per_harvested"].get<double>(), total / 3, 1e-9) << phase;
    fractions += o["fraction"].get<double>();
  }
  EXPECT_NEAR(fractions, 1.0, 1e-9);
  EXPECT_NEAR(d["arm_time_total"]["per_harvested"].get<double>(), sum / 3, 1e-9);
  EXPECT_NEAR(d["time_by_phase"]["harvest"]["seconds"].get<double>(), 123.0, 1e-9);
  const std::string text = reportText(r);
  char expect[96];
  std::snprintf(expect, sizeof expect, "Where the arm's time went: %.0f s (%.1f s per harvested",
                sum, sum / 3);
  EXPECT_NE(text.find(expect), std::string::npos) << text;
  const std::string top = r.armTimeByPhase.front().phase;
  EXPECT_NE(text.find(" " + top + " "), std::string::npos) << text;
  // A mission without the metrics (older journals) has no arm section at all.
  Journal j2 = Journal::open(freshPath("arm_phases_none.db"));
  const auto id2 = j2.beginMission(info);
  const MissionReport r2 = buildReport(j2, id2, ReportInputs{});
  EXPECT_TRUE(r2.armTimeByPhase.empty());
  EXPECT_EQ(reportText(r2).find("arm's time"), std::string::npos);
  EXPECT_TRUE(json::parse(reportJson(r2))["arm_time_by_phase"].empty());
}

// ------------------------------------------------------------------ stop visits, retries, knocked
// off

TEST(Report, RetryLabelsAreRecognisedByTheirSessionMarker) {
  EXPECT_TRUE(isRetryLabel("b0_p01@a0/s1r#3"));
  EXPECT_TRUE(isRetryLabel("b0_p00+b0_p01@a0/s12r/b0_p01#0"));
  EXPECT_FALSE(isRetryLabel("b0_p01@a0/s1#3"));
  EXPECT_FALSE(isRetryLabel("b0_p00+b0_p01@a0/s2/b0_p01#0"));
  EXPECT_FALSE(isRetryLabel("b0_p01@a0/sr#3"));  // no session number
  EXPECT_FALSE(isRetryLabel("b0_p01@a0/s1r"));   // nothing after the marker
  EXPECT_FALSE(isRetryLabel("L1"));
  EXPECT_FALSE(isRetryLabel(""));
}

// A plant served from two aisles, a pair stop surveyed plant by plant (two survey events, one
// visit), a resumed session visiting a stop again, a retry record and a ripe flower knocked off:
// every visit is in the report at the pose journaled with its survey transition, and the counts
// agree with what is written here.
TEST(Report, EveryStopVisitRetriesAndRipeKnockedOff) {
  const std::string path = freshPath("visits.db");
  std::int64_t id = 0;
  struct Visit {
    std::string stop;
    double t, x, y;
  };
  const std::vector<Visit> visits{{"b0_p00+b0_p01@a0", 10, 1.0, -0.5},
                                  {"b0_p02@a0", 30, 2.0, -0.5},
                                  {"b0_p00+b0_p01@a1", 50, 1.0, 1.7}};
  {
    Journal j = Journal::open(path);
    id = j.beginMission(MissionInfo{"visits", 1, "{}", "twin", 0});
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> jitter(-0.3, 0.3);
    auto poseAt = [&](double t, double x, double y) {
      PoseSample s;
      s.simTime = t;
      s.estimate = {x, y, 0.0};
      j.recordPose(id, s);
    };
    for (const auto& v : visits) {
      // Unrelated pose samples before it (driving), then the transition and its pose.
      poseAt(v.t - 1.0, v.x + jitter(rng), v.y + jitter(rng));
      JournalEvent e;
      e.simTime = v.t;
      e.state = "survey";
      e.detail = json{{"stop", v.stop}, {"plant", "x"}}.dump();
      j.recordEvent(id, e);
      poseAt(v.t, v.x, v.y);
      if (v.stop.find('+') != std::string::npos) {  // the second plant of the pair
        e.simTime = v.t + 4;
        j.recordEvent(id, e);
        poseAt(v.t + 4, v.x, v.y);
      }
    }
    JournalEvent bad;  // a survey event without a stop key is no visit
    bad.simTime = 60;
    bad.state = "survey";
    bad.detail = "not json";
    j.recordEvent(id, bad);
    j.recordFlower(id, rec("b0_p02@a0/s1#0", "b0_p02", "failed", 1, "approach_blocked", 3.0,
                           "b0_p02_f1", "attached"));
    j.recordFlower(
        id, rec("b0_p02@a0/s1r#1", "b0_p02", "harvested", 1, "", 4.0, "b0_p02_f1", "in_box"));
  }
  {
    // Session 2 visits the first stop again.
    Journal j = Journal::open(path);
    j.resumeMission(id);
    JournalEvent e;
    e.simTime = 80;
    e.state = "survey";
    e.detail = json{{"stop", visits[0].stop}}.dump();
    j.recordEvent(id, e);
    PoseSample s;
    s.simTime = 80;
    s.estimate = {1.05, -0.45, 0.0};
    j.recordPose(id, s);
  }
  const Journal j = Journal::open(path, JournalOptions{.readOnly = true});
  ReportInputs in;
  in.judged = true;
  in.worldFlowers = {wf("b0_p02_f1", "male_open", "in_box"), wf("b0_p00_f1", "male_open", "free"),
                     wf("b0_p00_f2", "male_closed", "torn")};
  const MissionReport r = buildReport(j, id, in);
  ASSERT_EQ(r.stopVisits.size(), 4u);
  for (std::size_t k = 0; k < visits.size(); ++k) {
    EXPECT_EQ(r.stopVisits[k].stop, visits[k].stop);
    EXPECT_EQ(r.stopVisits[k].session, 1);
    EXPECT_DOUBLE_EQ(r.stopVisits[k].estimate.x, visits[k].x);
    EXPECT_DOUBLE_EQ(r.stopVisits[k].estimate.y, visits[k].y);
  }
  EXPECT_EQ(r.stopVisits[3].session, 2);
  EXPECT_DOUBLE_EQ(r.stopVisits[3].estimate.x, 1.05);
  // The retry is counted as a retry, not as a second detection.
  EXPECT_EQ(r.detected, 1);
  EXPECT_EQ(r.attempted, 1);
  EXPECT_EQ(r.retried, 1);
  EXPECT_EQ(r.retriedHarvested, 1);
  EXPECT_EQ(r.harvestedRipe, 1);
  // Knocked off: the ripe one (also missed) and the unripe one.
  EXPECT_EQ(r.knockedOff.size(), 2u);
  EXPECT_EQ(r.knockedOffRipe, 1);
  EXPECT_EQ(r.missed, 1);
  const json d = json::parse(reportJson(r));
  EXPECT_EQ(d["knocked_off"], 2);
  EXPECT_EQ(d["knocked_off_ripe"], 1);
  EXPECT_EQ(d["robot"]["retried"], 1);
  EXPECT_NE(reportText(r).find("2 (1 not ripe, 1 ripe: counted in missed)"), std::string::npos)
      << reportText(r);
}

// The PNG draws a diamond at every visit, not only at the plant's latest stop.
TEST(RunPng, EveryStopVisitGetsADiamond) {
  const worlds::WorldData w = pngWorld();
  MissionReport r;
  r.judged = true;
  PlantRecord p = plant("b0_p00", 0, "visited", 1, 1);
  p.stop = {4.0, 1.4, 0.0};  // the latest visit only
  r.plants.push_back(p);
  r.stopVisits = {{"b0_p00@a0", 1, 10, {1.0, -0.4, 0.0}}, {"b0_p00@a1", 1, 20, {4.0, 1.4, 0.0}}};
  const double ppm = 60;
  const std::string path = freshPath("visits.png");
  renderRunPng(r, w, path, ppm);
  const cv::Mat img = cv::imread(path, cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  auto diamondNear = [&](double x, double y) {
    for (int dy = -5; dy <= 5; ++dy)
      for (int dx = -5; dx <= 5; ++dx)
        if (near(pixelAt(img, w, ppm, x + dx / ppm, y + dy / ppm), Rgb{255, 230, 0}, 40))
          return true;
    return false;
  };
  EXPECT_TRUE(diamondNear(1.0, -0.4));
  EXPECT_TRUE(diamondNear(4.0, 1.4));
  EXPECT_FALSE(diamondNear(2.5, -1.0));  // nothing drawn where no visit was
}
