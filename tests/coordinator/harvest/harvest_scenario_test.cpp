// The harvest skill on the Bullet twin (label: scenario). Targets come from the simulated camera
// only; the twin's ground truth is read for the assertions.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>

#include "coordinator/harvest/harvester.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "planner/base/stops.hpp"
#include "planner/base/voronoi_roadmap.hpp"
#include "robots/robot_description.hpp"
#include "twin/twin.hpp"
#include "twin/twin_robot.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::coordinator {
namespace {

// The harvester's planner seed (HarvestOptions::seed; every plan request is seeded from it):
// FIORE_HARVEST_OMPL_SEED overrides the tests' default 7 (dev loop: other seeds, same worlds).
unsigned plannerSeed() {
  const char* e = std::getenv("FIORE_HARVEST_OMPL_SEED");
  return e ? static_cast<unsigned>(std::strtoul(e, nullptr, 10)) : 7u;
}

const robots::RobotDescription& description() {
  static const robots::RobotDescription r = robots::loadRobotDescription();
  return r;
}

std::string scratch(const std::string& tag) {
  return (std::filesystem::temp_directory_path() /
          ("fiore_harvest_test_" + tag + "_" + std::to_string(::getpid())))
      .string();
}

// One bed of three plants, several flowers each (ripe and not).
worlds::GreenhouseSpec smallSpec(std::uint64_t seed) {
  worlds::GreenhouseSpec s = worlds::defaultSpec();
  s.name = "harvest_small";
  s.seed = seed;
  s.beds.count = 1;
  s.beds.segments = 1;
  s.beds.plantsPerBed = 3;
  s.obstacles.clear();
  s.dock.aisle = 0;
  s.flowers.perPlant = {4, 6};
  return s;
}

const worlds::LoadedWorld& smallWorld(std::uint64_t seed) {
  static std::map<std::uint64_t, std::unique_ptr<worlds::LoadedWorld>> cache;
  auto& w = cache[seed];
  if (!w) {
    const std::string dir = scratch("world" + std::to_string(seed));
    worlds::writeWorld(worlds::generateWorld(smallSpec(seed)), dir);
    w = std::make_unique<worlds::LoadedWorld>(worlds::loadWorld(dir));
  }
  return *w;
}

// The world as the robot knows it: no flower ground truth.
worlds::LoadedWorld robotView(const worlds::LoadedWorld& w) {
  worlds::LoadedWorld k = w;
  k.data.truth.flowers.clear();
  for (auto& p : k.data.truth.plants)
    p.flowerIds.clear();
  return k;
}

// A camera that drops frames: every `period`-th capture throws.
class DroppingRobot final : public RobotInterface {
 public:
  DroppingRobot(RobotInterface& inner, int period)
      : inner_(inner), camera_(inner.camera(), period) {}
  RobotClock& clock() override { return inner_.clock(); }
  BaseInterface& base() override { return inner_.base(); }
  ArmInterface& arm() override { return inner_.arm(); }
  GripperInterface& gripper() override { return inner_.gripper(); }
  CutterInterface& cutter() override { return inner_.cutter(); }
  CameraInterface& camera() override { return camera_; }
  LaserInterface& laser() override { return inner_.laser(); }
  BatteryInterface& battery() override { return inner_.battery(); }
  int dropped() const { return camera_.dropped; }

 private:
  struct Camera final : CameraInterface {
    Camera(CameraInterface& c, int p) : inner(c), period(p) {}
    CameraIntrinsics colorIntrinsics() const override { return inner.colorIntrinsics(); }
    CameraIntrinsics depthIntrinsics() const override { return inner.depthIntrinsics(); }
    RgbdImage capture() override {
      if (++count % period == 0) {
        ++dropped;
        throw Error(ErrorCode::kInternal, "test camera", "capture", "frame dropped");
      }
      return inner.capture();
    }
    CameraInterface& inner;
    int period, count = 0, dropped = 0;
  };
  RobotInterface& inner_;
  Camera camera_;
};

struct Outcome {
  int ripe = 0, ripeInBox = 0, wrongInBox = 0, harvested = 0, attempts = 0;
  double armSeconds = 0;
  std::vector<FlowerAttempt> attemptsList;
  PlantSurvey survey;
  int surveyRecall = 0;
  int frameDrops = 0;
  HarvestStats stats;
  std::string skippedOnPurpose;  // truth id of the flower left out by RunConfig::skipOne
  std::string skippedStatus;     // its twin status at the end
  Vec3 p_Map_Skipped = Vec3::Zero();
  std::vector<Vec3> onlyNear;
  double armMovedRad = 0;  // largest joint change over the harvest call
  int torn = 0;            // flowers torn off their plants (twin ground truth)
  int tornUntargeted = 0;  // of those, flowers no attempt was aimed at
  // HarvestOptions::bloomMemory: the blooms remembered after the survey and after the harvest,
  // and the flowers torn off whose true (hanging) centre is within 0.06 m of one of them and
  // that no attempt aimed at: blooms the harvester knew and knocked off anyway.
  std::vector<Vec3> remembered, rememberedEnd;
  int tornRemembered = 0;
  std::vector<std::string> tornIds;
};

struct RunConfig {
  std::uint64_t seed = 11;
  int plantIndex = -1;  // -1: the plant with the most ripe flowers facing its stop
  HarvestOptions options = [] {
    HarvestOptions o;
    o.seed = plannerSeed();
    return o;
  }();
  int dropPeriod = 0;
  bool survey = true;
  Vec3 baseError = Vec3(0.01, -0.008, 0.004);  // x, y, yaw of the estimate
  // Harvest only chosen flowers (Harvester::harvest with p_Map_OnlyNear): the survey's
  // candidates except those near the ripe flower facing the stop that the survey saw first
  // (that one is skipped on purpose; its id goes to Outcome::skippedOnPurpose).
  bool skipOne = false;
  bool onlyNearEmpty = false;  // an empty list: nothing attempted
};

// Of the world's plant stop points, the one with the most ripe flowers facing it (twin ground
// truth: the test chooses where to stand; the harvester never sees it). *ripeFacing gets that
// count.
std::optional<planner::PlantStop> stopWithMostRipe(const worlds::LoadedWorld& world,
                                                   int* ripeFacing) {
  const planner::VoronoiRoadmap roadmap(world.data.floorMap);
  planner::StopPointOptions so;
  so.armOffsetX = description().X_Base_ArmBase.translation().x();
  const auto stops = planner::plantStopPoints(roadmap, world.data, so);
  const planner::PlantStop* stop = nullptr;
  int bestRipe = -1;
  for (const auto& s : stops) {
    int ripe = 0;
    for (const auto& f : world.data.truth.flowers)
      if (f.plantId == s.plantId && f.ripe && f.aisle == s.aisle) ++ripe;
    if (ripe > bestRipe) {
      bestRipe = ripe;
      stop = &s;
    }
  }
  *ripeFacing = bestRipe;
  if (!stop) return std::nullopt;
  return *stop;
}

Outcome run(const RunConfig& rc) {
  if (std::getenv("FIORE_HARVEST_DEBUG")) log::setLevel(log::Level::kDebug);
  const auto& R = description();
  const worlds::LoadedWorld& world = smallWorld(rc.seed);
  const worlds::LoadedWorld known = robotView(world);
  twin::TwinOptions to;
  to.seed = rc.seed;
  twin::Twin tw(R, world, to);
  twin::TwinRobot robot(tw);
  DroppingRobot dropping(robot, rc.dropPeriod > 0 ? rc.dropPeriod : 1 << 30);

  int bestRipe = -1;
  const std::optional<planner::PlantStop> stop = stopWithMostRipe(world, &bestRipe);
  EXPECT_TRUE(stop.has_value());
  Outcome o;
  if (!stop) return o;
  auto place = [&](const planner::Pose2& p) { tw.setBasePose({p.x, p.y, p.theta}); };
  auto estimate = [&]() {
    const Pose2D t = tw.basePose();
    return Pose2D{t.x + rc.baseError.x(), t.y + rc.baseError.y(), t.yaw + rc.baseError.z()};
  };
  RobotInterface& ri = rc.dropPeriod > 0 ? static_cast<RobotInterface&>(dropping) : robot;
  HarvestOptions options = rc.options;
  // Measurement switch (dev loop): FIORE_HARVEST_NO_VIA=1 plans every joint move as before.
  if (std::getenv("FIORE_HARVEST_NO_VIA")) options.viaMoves = false;
  if (std::getenv("FIORE_HARVEST_SMALL_OBSTACLES")) options.smallBloomsAsObstacles = true;
  if (const char* e = std::getenv("FIORE_HARVEST_SPHERES")) options.sphereChecker = e[0] == '1';
  Harvester h(ri, R, known, options, estimate);
  place(stop->X_MapBase);
  tw.advance(0.1);
  if (rc.survey) {
    o.survey = h.survey(stop->plantId, stop->side);
    o.remembered = h.rememberedBlooms();
    for (const auto& f : world.data.truth.flowers) {
      if (f.plantId != stop->plantId || !f.ripe || f.aisle != stop->aisle) continue;
      for (const Vec3& c : o.survey.p_Map_Candidates)
        if ((c - f.center).norm() < 0.06) {
          ++o.surveyRecall;
          break;
        }
    }
  }
  const planner::LateralApproach la = planner::lateralApproach(
      world.data.floorMap, planner::PlatformFootprint{}, stop->X_MapBase, stop->side);
  place(la.X_MapApproach);
  tw.advance(0.1);
  const double t0 = tw.time();
  auto print = [](const FlowerAttempt& a) {
    std::printf("  %s %s %s (%d attempts, %.1f s) at (%.3f %.3f %.3f)\n", a.label.c_str(),
                a.result.c_str(), a.reason.c_str(), a.attempts, a.endTime - a.startTime,
                a.p_Map_Flower.x(), a.p_Map_Flower.y(), a.p_Map_Flower.z());
  };
  const JointState jsBefore = robot.arm().jointState();
  if (rc.skipOne || rc.onlyNearEmpty) {
    if (rc.skipOne) {
      // The first ripe flower facing the stop that the survey saw is left out.
      for (const auto& f : world.data.truth.flowers) {
        if (f.plantId != stop->plantId || !f.ripe || f.aisle != stop->aisle ||
            !o.skippedOnPurpose.empty())
          continue;
        for (const Vec3& c : o.survey.p_Map_Candidates)
          if ((c - f.center).norm() < 0.06) {
            o.skippedOnPurpose = f.id;
            o.p_Map_Skipped = f.center;
          }
      }
      EXPECT_FALSE(o.skippedOnPurpose.empty()) << "no ripe flower facing the stop was surveyed";
      for (const Vec3& c : o.survey.p_Map_Candidates)
        if ((c - o.p_Map_Skipped).norm() > 0.12) o.onlyNear.push_back(c);
    }
    o.attemptsList = h.harvest(stop->plantId, stop->side, print, o.onlyNear, 0.06);
  } else {
    o.attemptsList = h.harvest(stop->plantId, stop->side, print);
  }
  {
    const JointState js = robot.arm().jointState();
    for (std::size_t i = 0; i < js.positions.size() && i < jsBefore.positions.size(); ++i)
      o.armMovedRad = std::max(o.armMovedRad, std::abs(js.positions[i] - jsBefore.positions[i]));
  }
  o.armSeconds = tw.time() - t0;
  o.rememberedEnd = h.rememberedBlooms();
  for (const auto& a : o.attemptsList) {
    const worlds::FlowerTruth* best = nullptr;
    for (const auto& f : world.data.truth.flowers)
      if (!best || (f.center - a.p_Map_Flower).norm() < (best->center - a.p_Map_Flower).norm())
        best = &f;
    if (best)
      std::printf(
          "  %s -> %s: centre err %.1f mm, cut (%.3f %.3f %.3f) err %.1f mm, axis (%.2f %.2f "
          "%.2f)\n",
          a.label.c_str(), best->id.c_str(), 1000 * (best->center - a.p_Map_Flower).norm(),
          best->cutPoint.x(), best->cutPoint.y(), best->cutPoint.z(),
          1000 * (best->cutPoint - a.p_Map_Cut).norm(), best->peduncleAxis.x(),
          best->peduncleAxis.y(), best->peduncleAxis.z());
    if (best) {
      const Vec3 d = a.p_Map_Cut - best->peduncleStart;
      const double t = d.dot(best->peduncleAxis);
      std::printf("     off the true peduncle line %.1f mm, along %.1f mm of %.1f\n",
                  1000 * (d - t * best->peduncleAxis).norm(), 1000 * t,
                  1000 * best->peduncleLength);
    }
  }
  for (const auto& f : world.data.truth.flowers) {
    const auto& s = tw.flowers()[static_cast<std::size_t>(tw.flowerIndex(f.id))];
    const bool inBox = s.status == twin::FlowerStatus::kInBox;
    if (f.plantId == stop->plantId && f.ripe && f.aisle == stop->aisle) {
      ++o.ripe;
      o.ripeInBox += inBox;
    }
    if (inBox && !f.ripe) ++o.wrongInBox;
    if (f.id == o.skippedOnPurpose) o.skippedStatus = twin::toString(s.status);
    if (s.torn) {
      ++o.torn;
      bool targeted = false;
      for (const auto& a : o.attemptsList)
        targeted = targeted || (a.p_Map_Flower - f.center).norm() < 0.06;
      o.tornUntargeted += !targeted;
      bool remembered = false;
      for (const auto* list : {&o.remembered, &o.rememberedEnd})
        for (const Vec3& b : *list)
          remembered = remembered || (b - f.center).norm() < 0.06;
      o.tornRemembered += remembered && !targeted;
      o.tornIds.push_back(f.id);
      std::printf("  torn %s %s at t=%.2f (%s, peak %.1f N %.2f N m)\n", f.id.c_str(),
                  f.plantId.c_str(), s.tornAt, targeted ? "targeted" : "not targeted",
                  s.maxPeduncleForce, s.maxPeduncleTorque);
    }
    std::printf("  truth %s %s ripe %d aisle %d status %s at (%.3f %.3f %.3f)\n", f.id.c_str(),
                f.plantId.c_str(), f.ripe, f.aisle, twin::toString(s.status), f.center.x(),
                f.center.y(), f.center.z());
  }
  for (const auto& a : o.attemptsList) {
    o.harvested += a.result == "harvested";
    o.attempts += a.attempts;
  }
  const HarvestStats st = h.stats();
  o.stats = st;
  o.frameDrops = dropping.dropped();
  std::printf(
      "plant %s: ripe facing %d, in box %d, wrong %d, harvested (believed) %d, survey %d views "
      "%d candidates recall %d; arm %.1f s; plans %d (fail %d, timeouts %d), captures %d "
      "(drops %d), planning %.0f ms, perception %.0f ms, box %d\n",
      stop->plantId.c_str(), o.ripe, o.ripeInBox, o.wrongInBox, o.harvested, o.survey.views,
      static_cast<int>(o.survey.p_Map_Candidates.size()), o.surveyRecall, o.armSeconds, st.plans,
      st.planFailures, st.planTimeouts, st.captures, st.frameDrops, st.planningMs, st.perceptionMs,
      tw.flowersInBox());
  std::printf("  arm time by phase:");
  double phaseSum = 0;
  for (const auto& [name, sec] : st.phaseSeconds) {
    std::printf(" %s %.1f s", name.c_str(), sec);
    EXPECT_GE(sec, 0.0) << name;
    phaseSum += sec;
  }
  std::printf("\n");
  // The phases partition the arm's robot time (survey + harvest), nothing counted twice.
  EXPECT_NEAR(phaseSum, st.armSeconds, 1e-6);
  return o;
}

void expectWellFormed(const Outcome& o) {
  for (const auto& a : o.attemptsList) {
    EXPECT_TRUE(a.result == "harvested" || a.result == "failed" || a.result == "skipped")
        << a.label << ": " << a.result;
    if (a.result == "harvested") {
      EXPECT_TRUE(a.reason.empty()) << a.label;
      EXPECT_TRUE(a.believedRipe) << a.label;
      EXPECT_GE(a.attempts, 1) << a.label;
    } else {
      EXPECT_FALSE(a.reason.empty()) << a.label << " " << a.result;
    }
    if (a.result == "skipped") {
      EXPECT_EQ(a.reason, "not_ripe") << a.label;
    }
    EXPECT_LE(a.startTime, a.endTime);
  }
}

// Perception in the loop on two seeds (two plants, their ripe flowers facing the stop): the
// twin decides what is in the box.
TEST(HarvestScenario, HarvestsRipeFlowersWithPerceptionInTheLoop) {
  int ripe = 0, inBox = 0, wrong = 0, harvested = 0, graspAttempts = 0, torn = 0,
      tornUntargeted = 0;
  double seconds = 0, preGraspSeconds = 0;
  for (std::uint64_t seed : {11u, 23u}) {
    RunConfig rc;
    rc.seed = seed;
    const Outcome o = run(rc);
    expectWellFormed(o);
    ripe += o.ripe;
    inBox += o.ripeInBox;
    wrong += o.wrongInBox;
    harvested += o.harvested;
    seconds += o.armSeconds;
    graspAttempts += o.stats.attempted;
    torn += o.torn;
    tornUntargeted += o.tornUntargeted;
    if (auto it = o.stats.phaseSeconds.find("pre_grasp"); it != o.stats.phaseSeconds.end())
      preGraspSeconds += it->second;
  }
  std::printf("pre-grasp moves: %.1f s over %d grasp attempts\n", preGraspSeconds, graspAttempts);
  // The close view is taken at a pre-approach pose in the grasp orientation expected from the
  // stem: the move to the refined pre-grasp is then short. Measured 1.1-1.3 s per grasp attempt
  // over OMPL seeds 1-5 (3.0 s when the close view looked at the flower centre from eta and
  // the pre-grasp was a second large move).
  if (graspAttempts > 0) {
    EXPECT_LT(preGraspSeconds / graspAttempts, 2.0);
  }
  std::printf(
      "harvest success %d / %d ripe flowers (%.0f %%), %.1f s of arm time per flower in the box\n",
      inBox, ripe, 100.0 * inBox / std::max(1, ripe), seconds / std::max(1, inBox));
  ASSERT_GE(ripe, 3);
  EXPECT_EQ(wrong, 0);
  // Measured over OMPL seeds 1-5 (aligned close views): 67-83 % (4-5 of 6), 15.3-20.3 s of arm
  // time per flower in the box (20.6-26.1 s and 50-83 % before; issue #7's goals are 95 % and
  // 6 s). The misses: seed 23's flower that is never confirmed and a cut flower that does not
  // settle in the box. The floor guards against regressions with a margin below the worst run
  // (planning times are wall clock, so a loaded CI machine times out more plans than a quiet
  // one).
  EXPECT_GE(inBox * 3, ripe);
  // What the harvester believes it harvested is in the box (no false claims beyond one).
  EXPECT_LE(harvested, inBox + 1);
  // Flowers knocked off their plants (the twin's peduncles tear at 5 N / 0.3 N m), judged by the
  // twin. Measured over OMPL seeds 1-7: seed 11's plant none; seed 23's plant 2-3 per run: its
  // ripe f1 every time (the camera brushing it on the straight approach to its neighbour f0,
  // whose every clear approach line brushes f1 and vice versa) and 1-2 unripe blooms the
  // camera never detected (close-view moves; box-leg via moves and plans). The bound guards
  // against regressions; issue #7 wants none.
  std::printf("flowers torn off: %d (%d never targeted)\n", torn, tornUntargeted);
  EXPECT_LE(tornUntargeted, 3);
  EXPECT_LE(torn, 4);
}

// HarvestOptions::seed makes a harvest repeatable: the same world and seed give the same
// attempts (outcome, reason, grasp attempts, robot-clock times), the same plan counts and the
// same flowers in the box (twin). Searches end on a collision-query budget (planningChecks)
// with a generous wall-clock backstop, so a loaded machine does not change them (with the clock
// alone, 1 s, a loaded CI machine timed out 3-4 plans per run and the runs differed). Another
// seed changes the plans (the sampled paths, hence the robot-clock times), printed only.
TEST(HarvestScenario, SameSeedRepeatsTheHarvest) {
  RunConfig rc;
  rc.seed = 23;
  rc.survey = false;
  rc.options.seed = 5;
  rc.options.planningChecks = 20000;
  rc.options.planningTime = 30.0;
  const Outcome a = run(rc);
  const Outcome b = run(rc);
  ASSERT_FALSE(a.attemptsList.empty());
  ASSERT_EQ(a.attemptsList.size(), b.attemptsList.size());
  for (std::size_t k = 0; k < a.attemptsList.size(); ++k) {
    const FlowerAttempt &x = a.attemptsList[k], &y = b.attemptsList[k];
    EXPECT_EQ(x.label, y.label);
    EXPECT_EQ(x.result, y.result) << x.label;
    EXPECT_EQ(x.reason, y.reason) << x.label;
    EXPECT_EQ(x.attempts, y.attempts) << x.label;
    EXPECT_EQ(x.startTime, y.startTime) << x.label;
    EXPECT_EQ(x.endTime, y.endTime) << x.label;
    EXPECT_EQ(x.p_Map_Cut, y.p_Map_Cut) << x.label;
  }
  EXPECT_EQ(a.stats.plans, b.stats.plans);
  EXPECT_EQ(a.stats.planFailures, b.stats.planFailures);
  EXPECT_EQ(a.ripeInBox, b.ripeInBox);
  EXPECT_EQ(a.torn, b.torn);
  EXPECT_EQ(a.armSeconds, b.armSeconds);
  rc.options.seed = 6;
  const Outcome c = run(rc);
  std::printf("seed 5: arm %.3f s, %d in box; seed 6: arm %.3f s, %d in box\n", a.armSeconds,
              a.ripeInBox, c.armSeconds, c.ripeInBox);
  EXPECT_EQ(c.wrongInBox, 0);
}

// Session 8 (HarvestOptions::bloomMemory): every bloom the camera saw, of any plant and ripe or
// not, is an obstacle of the arm's moves until it is cut. Judged by the twin's ground truth:
// the survey's ripe candidates are among the remembered blooms, which are more than those (the
// unripe blooms too), no bloom remembered within 6 cm of its true centre is knocked off unless
// an attempt aimed at it, and at most one bloom no attempt aimed at tears off (OMPL seed 7:
// without the memory, FIORE_HARVEST_BLOOM_MEMORY=0, two tore, the unripe f2 and f3, and this test
// fails; with it f3 only, which the survey put 82 mm from its centre). Zero wrongly picked and
// the ripe harvest (2 of 3 either way) stay.
TEST(HarvestScenario, RememberedBloomsAreNotKnockedOff) {
  RunConfig rc;
  rc.seed = 23;
  rc.options.bloomMemory = true;
  const Outcome o = run(rc);
  expectWellFormed(o);
  const worlds::LoadedWorld& world = smallWorld(rc.seed);
  ASSERT_GT(o.remembered.size(), o.survey.p_Map_Candidates.size());
  ASSERT_GE(o.rememberedEnd.size(), o.remembered.size() - static_cast<std::size_t>(o.harvested));
  int real = 0;
  for (const Vec3& b : o.remembered) {
    const worlds::FlowerTruth* best = nullptr;
    for (const auto& f : world.data.truth.flowers)
      if (!best || (f.center - b).norm() < (best->center - b).norm()) best = &f;
    ASSERT_NE(best, nullptr);
    const double d = (best->center - b).norm();
    real += d < 0.08;
    std::printf("  remembered (%.3f %.3f %.3f): %s %.0f mm off\n", b.x(), b.y(), b.z(),
                best->id.c_str(), 1000 * d);
  }
  std::printf(
      "remembered %zu blooms after the survey (%d near a true flower), %zu after the "
      "harvest, %zu candidates; torn %d, not targeted %d, of those remembered %d\n",
      o.remembered.size(), real, o.rememberedEnd.size(), o.survey.p_Map_Candidates.size(), o.torn,
      o.tornUntargeted, o.tornRemembered);
  // The survey's ripe candidates are among them, plus blooms that are no target.
  EXPECT_GT(real, static_cast<int>(o.survey.p_Map_Candidates.size()) - 1);
  // No bloom the harvester knew where it was is knocked off (the twin's status).
  EXPECT_EQ(o.tornRemembered, 0);
  EXPECT_LE(o.tornUntargeted, 1);
  EXPECT_EQ(o.wrongInBox, 0);
  ASSERT_GE(o.ripe, 1);
  EXPECT_GE(o.ripeInBox * 3, o.ripe);
}

TEST(HarvestScenario, SurveyFromTheStopFindsThePlantsFlowers) {
  RunConfig rc;
  rc.seed = 11;
  const Outcome o = run(rc);
  EXPECT_GE(o.survey.views, 2);
  EXPECT_TRUE(o.survey.flowersSeen);
  EXPECT_TRUE(o.survey.failure.empty()) << o.survey.failure;
  ASSERT_GT(o.ripe, 0);
  EXPECT_GE(o.surveyRecall * 3, o.ripe * 2);  // recall of the ripe flowers facing the stop
}

// survey(..., endAtHome = false) leaves the arm at its last view; the next survey starts there
// (the mission's second plant of a pair stop), and the default ends at the SRDF home. The
// candidates are checked against the twin's ripe flowers facing the stop.
TEST(HarvestScenario, ChainedSurveysEndAtTheLastViewOrHome) {
  const auto& R = description();
  const worlds::LoadedWorld& world = smallWorld(11);
  const worlds::LoadedWorld known = robotView(world);
  twin::TwinOptions to;
  to.seed = 11;
  twin::Twin tw(R, world, to);
  twin::TwinRobot robot(tw);
  int bestRipe = -1;
  const std::optional<planner::PlantStop> stop = stopWithMostRipe(world, &bestRipe);
  ASSERT_TRUE(stop.has_value());
  ASSERT_GT(bestRipe, 0);
  tw.setBasePose({stop->X_MapBase.x, stop->X_MapBase.y, stop->X_MapBase.theta});
  tw.advance(0.1);
  HarvestOptions options;
  options.seed = plannerSeed();
  Harvester h(robot, R, known, options, [&] { return tw.basePose(); });
  const NamedState* home = R.srdf.findState("home", "arm");
  ASSERT_NE(home, nullptr);
  auto fromHome = [&] {
    const JointState js = robot.arm().jointState();
    double d = 0;
    for (std::size_t i = 0; i < js.names.size(); ++i)
      if (auto it = home->jointValues.find(js.names[i]); it != home->jointValues.end())
        d = std::max(d, std::abs(js.positions[i] - it->second));
    return d;
  };
  auto recall = [&](const PlantSurvey& sv) {
    int n = 0;
    for (const auto& f : world.data.truth.flowers) {
      if (f.plantId != stop->plantId || !f.ripe || f.aisle != stop->aisle) continue;
      for (const Vec3& c : sv.p_Map_Candidates)
        if ((c - f.center).norm() < 0.06) {
          ++n;
          break;
        }
    }
    return n;
  };
  const double t0 = tw.time();
  const PlantSurvey a = h.survey(stop->plantId, stop->side, false);
  const double t1 = tw.time();
  EXPECT_GT(fromHome(), 0.1) << "the arm went home although asked to stay";
  const PlantSurvey b = h.survey(stop->plantId, stop->side, false);
  const double t2 = tw.time();
  EXPECT_GT(fromHome(), 0.1);
  const PlantSurvey c = h.survey(stop->plantId, stop->side);
  const double t3 = tw.time();
  EXPECT_LT(fromHome(), 0.01) << "the default survey ends at home";
  for (const PlantSurvey* sv : {&a, &b, &c}) {
    EXPECT_GE(sv->views, 2);
    EXPECT_TRUE(sv->failure.empty()) << sv->failure;
    EXPECT_GE(recall(*sv) * 3, bestRipe * 2);
  }
  // Started at the last view of the same plant, the chained survey moves less than the first
  // (from home, views in the cheapest order); every survey stays within the measured 5.3 s per
  // plant of the default mission before session 7.
  std::printf("  surveys: %.2f s (from home, stays), %.2f s (chained, stays), %.2f s (home)\n",
              t1 - t0, t2 - t1, t3 - t2);
  EXPECT_LT(t2 - t1, t1 - t0 + 0.5);
  for (double dt : {t1 - t0, t2 - t1, t3 - t2})
    EXPECT_LT(dt, 6.0);
  const HarvestStats st = h.stats();
  double phaseSum = 0;
  for (const auto& [name, sec] : st.phaseSeconds)
    phaseSum += sec;
  EXPECT_NEAR(phaseSum, st.armSeconds, 1e-6);
  EXPECT_NEAR(st.armSeconds, t3 - t0, 0.05);
}

TEST(HarvestScenario, SurvivesCameraFrameDrops) {
  RunConfig rc;
  rc.seed = 11;
  rc.dropPeriod = 3;  // every third capture throws
  const Outcome o = run(rc);
  expectWellFormed(o);
  EXPECT_GT(o.frameDrops, 0);
  EXPECT_GE(o.ripeInBox, 1);
  EXPECT_EQ(o.wrongInBox, 0);
}

TEST(HarvestScenario, ForcedPlannerTimeoutIsReplanned) {
  RunConfig rc;
  rc.seed = 11;
  rc.options.forcedPlannerTimeouts = 1;
  const Outcome o = run(rc);
  expectWellFormed(o);
  EXPECT_GE(o.stats.planTimeouts, 1);
  EXPECT_GE(o.stats.replans, 1);
  EXPECT_GE(o.ripeInBox, 1);
  EXPECT_EQ(o.wrongInBox, 0);
}

// Planning home fails at the end of the harvest: the arm runs its moves since home backwards
// and ends where it started (home), so the base may drive.
TEST(HarvestScenario, ArmRetracesItsMovesHomeWhenPlanningHomeFails) {
  RunConfig rc;
  rc.seed = 11;
  rc.options.forcedSafeStatePlanFailures = 1;
  const Outcome o = run(rc);
  expectWellFormed(o);
  ASSERT_GE(o.attempts, 1);
  EXPECT_EQ(o.stats.homeRetraces, 1);
  EXPECT_LT(o.armMovedRad, 0.01);
}

TEST(HarvestScenario, HarvestsWithoutASurveyAndWritesOverlays) {
  RunConfig rc;
  rc.seed = 23;
  rc.survey = false;  // the harvester sweeps the plant from the approach pose itself
  rc.options.overlayDir = scratch("overlays");
  const Outcome o = run(rc);
  expectWellFormed(o);
  // The sweep from the approach pose finds the plant's flowers and every one gets an outcome.
  EXPECT_GE(static_cast<int>(o.attemptsList.size()), 2);
  EXPECT_EQ(o.wrongInBox, 0);
  int overlays = 0;
  for (const auto& a : o.attemptsList)
    for (const auto& p : a.overlays)
      overlays += std::filesystem::exists(p);
  EXPECT_GT(overlays, 0);
  std::filesystem::remove_all(rc.options.overlayDir);
}

// A retry from a shifted base pose harvests only chosen flowers: one ripe flower the survey saw
// is left out on purpose and stays on its plant (the twin's state), nothing near it is
// attempted or reported, and the chosen ones are harvested as usual.
TEST(HarvestScenario, HarvestsOnlyTheChosenFlowers) {
  RunConfig rc;
  rc.seed = 11;
  rc.skipOne = true;
  const Outcome o = run(rc);
  expectWellFormed(o);
  ASSERT_FALSE(o.skippedOnPurpose.empty());
  EXPECT_EQ(o.skippedStatus, "attached") << o.skippedOnPurpose;
  for (const auto& a : o.attemptsList) {
    EXPECT_GT((a.p_Map_Flower - o.p_Map_Skipped).norm(), 0.04) << a.label;
    bool near = false;
    for (const Vec3& q : o.onlyNear)
      near = near || (a.p_Map_Flower - q).norm() <= 0.06;
    EXPECT_TRUE(near) << a.label << " was not among the chosen flowers";
  }
  EXPECT_EQ(o.wrongInBox, 0);
  // The others were chosen: at least one of them is harvested.
  if (!o.onlyNear.empty()) {
    EXPECT_GE(o.ripeInBox, 1);
  }
}

TEST(HarvestScenario, EmptyChoiceAttemptsNothing) {
  RunConfig rc;
  rc.seed = 11;
  rc.onlyNearEmpty = true;
  const Outcome o = run(rc);
  EXPECT_TRUE(o.attemptsList.empty());
  EXPECT_EQ(o.ripeInBox, 0);
  EXPECT_LT(o.armMovedRad, 0.01);
  EXPECT_EQ(o.stats.attempted, 0);
}

// The robot in scenario world 11 with the twin's pose as its estimate: enough to construct
// harvesters (the option and argument checks), nothing is run.
struct IdleRig {
  const robots::RobotDescription& R = description();
  const worlds::LoadedWorld& world = smallWorld(11);
  const worlds::LoadedWorld known = robotView(world);
  twin::Twin tw{R, world, {}};
  twin::TwinRobot robot{tw};
  std::function<Pose2D()> estimate = [this] { return tw.basePose(); };
};

TEST(HarvestScenario, RejectsBadChoiceArguments) {
  IdleRig rig;
  auto& [R, world, known, tw, robot, estimate] = rig;
  Harvester h(robot, R, known, {}, estimate);
  const std::string plant = world.data.truth.plants.front().id;
  const std::vector<Vec3> one{Vec3(1, 1, 1)};
  EXPECT_THROW(h.harvest(plant, 1, nullptr, one, 0.0), Error);
  EXPECT_THROW(h.harvest(plant, 1, nullptr, one, std::numeric_limits<double>::quiet_NaN()), Error);
  EXPECT_THROW(h.harvest(plant, 1, nullptr, {Vec3(std::nan(""), 0, 0)}, 0.06), Error);
  EXPECT_THROW(h.harvest("no_such_plant", 1, nullptr, {}, 0.06), Error);
  EXPECT_THROW(h.harvest(plant, 0, nullptr, one, 0.06), Error);
  EXPECT_TRUE(h.harvest(plant, 1, nullptr, {}, 0.06).empty());
}

TEST(HarvestScenario, RejectsBadGraspOptions) {
  IdleRig rig;
  auto& [R, world, known, tw, robot, estimate] = rig;
  for (int k = 0; k < 12; ++k) {
    HarvestOptions o;
    if (k == 9) o.bloomRadius = 0.0;
    if (k == 10) o.bloomRadius = 0.5;
    if (k == 11) o.bloomRadius = std::numeric_limits<double>::quiet_NaN();
    if (k == 7) o.planningChecks = -1;
    if (k == 8) o.forcedSafeStatePlanFailures = -1;
    if (k == 0) o.preGraspCandidates = 0;
    if (k == 1) o.graspDepth = 0.2;
    if (k == 2) o.graspDepth = std::numeric_limits<double>::quiet_NaN();
    if (k == 3) o.graspForce = 0.0;
    if (k == 4) o.graspForce = std::numeric_limits<double>::quiet_NaN();
    if (k == 5) o.holdForce = -1.0;
    if (k == 6) o.holdForce = 100.0;
    EXPECT_THROW(Harvester(robot, R, known, o, estimate), Error) << k;
  }
  HarvestOptions ok;
  ok.graspDepth = -0.01;
  ok.preGraspCandidates = 1;
  ok.bloomMemory = true;
  ok.bloomRadius = 0.1;
  EXPECT_NO_THROW(Harvester(robot, R, known, ok, estimate));
}

// The measurement hooks (FIORE_HARVEST_* environment overrides): malformed values are errors
// naming the variable, well-formed ones construct (restored afterwards).
TEST(HarvestScenario, RejectsMalformedEnvironmentOverrides) {
  IdleRig rig;
  auto& [R, world, known, tw, robot, estimate] = rig;
  struct Case {
    const char* name;
    const char* bad;
    const char* good;
  };
  for (const Case& c :
       {Case{"FIORE_HARVEST_PLANNING_CHECKS", "20k", "20000"},
        Case{"FIORE_HARVEST_PLANNING_CHECKS", "-5", "0"},
        Case{"FIORE_HARVEST_PLANNING_TIME", "0", "2.5"},
        Case{"FIORE_HARVEST_PLANNING_TIME", "fast", "30"},
        Case{"FIORE_HARVEST_FAST_HOME", "yes", "0"}, Case{"FIORE_HARVEST_FAST_PRE_GRASP", "2", "1"},
        Case{"FIORE_HARVEST_LEAVE_STEM", "", "1"}, Case{"FIORE_HARVEST_SPHERE_CHECKER", "on", "0"},
        Case{"FIORE_HARVEST_BLOOM_MEMORY", "true", "1"}}) {
    const char* before = std::getenv(c.name);
    const std::string saved = before ? before : "";
    setenv(c.name, c.bad, 1);
    try {
      Harvester h(robot, R, known, {}, estimate);
      ADD_FAILURE() << c.name << "=" << c.bad << " accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(c.name), std::string::npos) << e.what();
    }
    setenv(c.name, c.good, 1);
    EXPECT_NO_THROW(Harvester(robot, R, known, {}, estimate)) << c.name << "=" << c.good;
    if (before)
      setenv(c.name, saved.c_str(), 1);
    else
      unsetenv(c.name);
  }
}

}  // namespace
}  // namespace fiore::coordinator
