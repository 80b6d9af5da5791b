// Mission hooks of the twin: injected faults, runtime obstacles, restoring the box after a
// crash, the platform's bumper, the split peduncle.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <optional>

#include "core/error.hpp"
#include "tests/twin/cut_util.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {
namespace {

using testing::robotDescription;
using testing::smallWorld;
using namespace testing::cut;

const ContactRecord* findContact(const Twin& twin, const std::string& object) {
  for (const auto& c : twin.contacts())
    if (c.object == object) return &c;
  return nullptr;
}

// Axis-aligned extents of the platform's collision geometry (every link not moved by the
// arm), base_link frame, from the model alone (independent of the twin's Bullet shapes).
struct Extents {
  Vec3 lo = Vec3::Constant(1e9), hi = Vec3::Constant(-1e9);
};
Extents platformExtents() {
  const auto& R = robotDescription();
  const Model& M = R.model;
  const auto X = linkPoses(M, Eigen::VectorXd::Zero(M.nq()), Pose::Identity());
  std::vector<char> onArm(M.links.size(), 0);
  for (int j : M.topologicalJoints())
    onArm[M.joints[j].childLink] = j == R.armJointIndices[0] || onArm[M.joints[j].parentLink];
  Extents e;
  for (std::size_t l = 0; l < M.links.size(); ++l) {
    if (onArm[l]) continue;
    for (const auto& c : M.links[l].collisions) {
      Vec3 half = Vec3::Zero();
      if (c.shape.type == ShapeType::kBox) half = c.shape.size / 2;
      if (c.shape.type == ShapeType::kCylinder)
        half = Vec3(c.shape.radius, c.shape.radius, c.shape.length / 2);
      if (c.shape.type == ShapeType::kSphere) half = Vec3::Constant(c.shape.radius);
      const Pose G = X[l] * c.X_LinkGeom;
      const Vec3 h = G.linear().cwiseAbs() * half;
      e.lo = e.lo.cwiseMin(G.translation() - h);
      e.hi = e.hi.cwiseMax(G.translation() + h);
    }
  }
  return e;
}

// ------------------------------------------------------------------ faults

TEST(TwinFaults, ProbabilitiesOutsideTheUnitIntervalAreRejected) {
  Twin twin(robotDescription(), smallWorld());
  TwinFaults f;
  f.graspSlipProbability = 1.5;
  EXPECT_THROW(twin.setFaults(f), Error);
  f.graspSlipProbability = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(twin.setFaults(f), Error);
  f.graspSlipProbability = 0;
  f.cutFailureProbability = -0.1;
  EXPECT_THROW(twin.setFaults(f), Error);
  f.cutFailureProbability = 1.0;
  twin.setFaults(f);
  EXPECT_EQ(twin.faults().cutFailureProbability, 1.0);
}

TEST(TwinFaults, ACertainCutFailureCrossesThePeduncleWithoutSeveringIt) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Twin twin(robotDescription(), smallWorld());
  TwinFaults faults;
  faults.cutFailureProbability = 1.0;
  twin.setFaults(faults);
  placeAt(twin, *on);
  twin.advance(0.2);
  twin.commandCutter(true);
  twin.advance(0.6);
  EXPECT_TRUE(twin.bladeClosed());
  ASSERT_FALSE(twin.cutEvents().empty());
  const CutEvent& e = twin.cutEvents().back();
  EXPECT_FALSE(e.success);
  EXPECT_EQ(e.reason, "fault");
  EXPECT_EQ(e.clearance, 0.0);  // it did cross
  EXPECT_TRUE(e.flowerId.empty());
  const auto& st = twin.flowers()[twin.flowerIndex(f->id)];
  EXPECT_EQ(st.status, FlowerStatus::kAttached);
  EXPECT_FALSE(st.cut);
}

TEST(TwinFaults, MissedCutsSayWhyAndSuccessfulOnesHaveNoReason) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  const auto off = solveCut(*f, kOff);
  ASSERT_TRUE(off);
  for (bool across : {false, true}) {
    Twin twin(robotDescription(), smallWorld());
    placeAt(twin, across ? *on : *off);
    twin.advance(0.2);
    twin.commandCutter(true);
    twin.advance(0.6);
    ASSERT_FALSE(twin.cutEvents().empty());
    EXPECT_EQ(twin.cutEvents().back().success, across);
    EXPECT_EQ(twin.cutEvents().back().reason, across ? "" : "missed");
  }
}

// Faults come from the twin's seeded stream: the same seed repeats the same outcomes.
TEST(TwinFaults, CutFailuresAreDeterministicUnderTheSeed) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  auto run = [&](std::uint64_t seed) {
    TwinOptions o;
    o.seed = seed;
    Twin twin(robotDescription(), smallWorld(), o);
    TwinFaults faults;
    faults.cutFailureProbability = 0.5;
    twin.setFaults(faults);
    placeAt(twin, *on);
    twin.advance(0.2);
    std::string outcome;
    for (int k = 0;
         k < 8 && twin.flowers()[twin.flowerIndex(f->id)].status == FlowerStatus::kAttached; ++k) {
      twin.commandCutter(true);
      twin.advance(0.4);
      twin.commandCutter(false);
      twin.advance(0.4);
      outcome += twin.cutEvents().back().success ? 'S' : 'F';
    }
    return outcome;
  };
  int withFailures = 0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const std::string a = run(seed);
    EXPECT_EQ(a, run(seed)) << "seed " << seed;
    ASSERT_FALSE(a.empty());
    // Every failure before the success was the injected fault (the blade was across).
    EXPECT_EQ(a.find('S'), a.size() - 1) << a;
    withFailures += a.size() > 1;
  }
  EXPECT_GT(withFailures, 0);  // p = 0.5: all five first cuts succeeding has odds 1/32
}

// Grasp, cut, lift: with a certain slip the flower leaves the jaws within 1.5 s of the cut and
// falls (physically: it ends well below where it was carried).
TEST(TwinFaults, ACertainGraspSlipDropsTheCarriedFlower) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Twin twin(robotDescription(), smallWorld());
  TwinFaults faults;
  faults.graspSlipProbability = 1.0;
  twin.setFaults(faults);
  placeAt(twin, *on);
  twin.advance(0.2);
  twin.commandGripper(0.0, 15.0);
  twin.advance(0.8);
  ASSERT_EQ(twin.heldFlower(), f->id);
  twin.commandCutter(true);
  const int i = twin.flowerIndex(f->id);
  bool heldAfterCut = false;
  for (int n = 0; n < 120 && twin.cutEvents().empty(); ++n) {
    twin.step();
    heldAfterCut = heldAfterCut || twin.flowers()[i].status == FlowerStatus::kHeld;
  }
  ASSERT_FALSE(twin.cutEvents().empty());
  ASSERT_TRUE(twin.cutEvents().back().success);
  EXPECT_TRUE(heldAfterCut || twin.flowers()[i].status == FlowerStatus::kHeld);
  twin.advance(1.6);
  EXPECT_TRUE(twin.heldFlower().empty());
  EXPECT_EQ(twin.flowers()[i].status, FlowerStatus::kFree);
  twin.advance(0.5);
  EXPECT_LT(twin.flowers()[i].X_Map_Flower.translation().z(), f->center.z() - 0.1);
  EXPECT_FALSE(twin.gripperHolding());
}

// ------------------------------------------------------------------ obstacles

TEST(TwinObstacles, BadNamesAndGeometryAreRejected) {
  Twin twin(robotDescription(), smallWorld());
  const Pose X = Pose(Eigen::Translation3d(1.5, 0, 0.3));
  EXPECT_THROW(twin.addObstacle("", X, Vec3(0.1, 0.1, 0.3)), Error);
  EXPECT_THROW(twin.addObstacle("a", X, Vec3(0.1, 0.0, 0.3)), Error);
  EXPECT_THROW(twin.addObstacle("a", X, Vec3(0.1, std::nan(""), 0.3)), Error);
  Pose bad = X;
  bad.translation().x() = std::numeric_limits<double>::infinity();
  EXPECT_THROW(twin.addObstacle("a", bad, Vec3(0.1, 0.1, 0.3)), Error);
  bad = X;
  bad.linear() *= 2.0;
  EXPECT_THROW(twin.addObstacle("a", bad, Vec3(0.1, 0.1, 0.3)), Error);
  twin.addObstacle("a", X, Vec3(0.1, 0.1, 0.3));
  try {
    twin.addObstacle("a", X, Vec3(0.1, 0.1, 0.3));
    ADD_FAILURE() << "duplicate accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kDuplicateName);
  }
  EXPECT_THROW(twin.removeObstacle("b"), Error);
  twin.removeObstacle("a");
  EXPECT_THROW(twin.removeObstacle("a"), Error);
  EXPECT_TRUE(twin.obstacleNames().empty());
  twin.addObstacle("a", X, Vec3(0.1, 0.1, 0.3));  // the name is free again
}

TEST(TwinObstacles, TheLaserSeesAnObstacleUntilItIsRemoved) {
  TwinOptions o;
  o.laser.rangeNoise = 0.0;
  Twin twin(robotDescription(), smallWorld(), o);
  twin.setBasePose({0.0, 0.0, 0.0});
  const std::size_t mid = o.laser.beams / 2;
  const double laserX = o.laser.X_Base_Laser.translation().x();
  const double before = twin.laserScan().ranges[mid];
  // A yawed box: its face toward the robot is at x = 1.6 - 0.1 along the beam.
  Pose X = Pose::Identity();
  X.translation() = Vec3(1.6, 0.0, 0.4);
  twin.addObstacle("crate", X, Vec3(0.1, 0.25, 0.4));
  EXPECT_NEAR(twin.laserScan().ranges[mid], 1.5 - laserX, 2e-3);
  twin.removeObstacle("crate");
  EXPECT_NEAR(twin.laserScan().ranges[mid], before, 1e-6);
  // Visual items: the box is drawn while present.
  bool drawn = false, hidden = false;
  for (const auto& v : twin.visualItems())
    if (v.instance == "obstacle/crate") {
      drawn = true;
      hidden = !v.visible;
      EXPECT_NEAR(v.geometry->shape.size.y(), 0.5, 1e-12);
    }
  EXPECT_TRUE(drawn);
  EXPECT_TRUE(hidden);
}

TEST(TwinObstacles, TheArmCollidesWithAnObstacle) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  robots::Joints6 q = on->q;
  q[0] -= 0.4;  // the turret sweeps the tool away from the plant
  auto sweep = [&](Twin& twin) {
    placeAt(twin, *on);
    twin.commandArmPositions(q);
    twin.advance(1.0);
  };
  Vec3 from, to;
  {
    Twin twin(robotDescription(), smallWorld());
    placeAt(twin, *on);
    from = twin.robotLinkPose("tool0").translation();
    sweep(twin);
    to = twin.robotLinkPose("tool0").translation();
  }
  ASSERT_GT((to - from).norm(), 0.1);
  Twin twin(robotDescription(), smallWorld());
  Pose X = Pose::Identity();
  X.translation() = 0.5 * (from + to);
  twin.addObstacle("post", X, Vec3(0.03, 0.03, 0.03));
  sweep(twin);
  const ContactRecord* c = findContact(twin, "obstacle/post");
  ASSERT_NE(c, nullptr) << twin.contacts().size() << " records";
  EXPECT_GT(c->maxForce, 1.0);
  // Blocked: the tool did not get through to the end of its sweep.
  EXPECT_GT((twin.robotLinkPose("tool0").translation() - to).norm(), 0.03);
}

// ------------------------------------------------------------------ restore into the box

TEST(TwinRestore, AFlowerRestoredIntoTheBoxRidesWithThePlatform) {
  Twin twin(robotDescription(), smallWorld());
  EXPECT_THROW(twin.restoreFlowerInBox("no_such_flower"), Error);
  const auto& truth = smallWorld().data.truth.flowers;
  ASSERT_GE(truth.size(), 2u);
  twin.restoreFlowerInBox(truth[0].id);
  twin.restoreFlowerInBox(truth[1].id);
  twin.restoreFlowerInBox(truth[1].id);  // already there: nothing changes
  EXPECT_EQ(twin.flowersInBox(), 2);
  const auto& R = robotDescription();
  for (int k = 0; k < 2; ++k) {
    const auto& st = twin.flowers()[twin.flowerIndex(truth[k].id)];
    EXPECT_EQ(st.status, FlowerStatus::kInBox);
    EXPECT_TRUE(st.cut);
  }
  twin.commandTwist({0.3, 0.0, 0.2});
  twin.advance(1.0);
  const Pose2D p = twin.basePose();
  Pose X_Map_Base = Pose::Identity();
  X_Map_Base.translation() = Vec3(p.x, p.y, 0);
  X_Map_Base.linear() = Eigen::AngleAxisd(p.yaw, Vec3::UnitZ()).toRotationMatrix();
  for (int k = 0; k < 2; ++k) {
    const auto& st = twin.flowers()[twin.flowerIndex(truth[k].id)];
    EXPECT_EQ(st.status, FlowerStatus::kInBox);
    const Vec3 c = X_Map_Base.inverse() * st.X_Map_Flower.translation();
    // The bloom lies within the box's walls (in plan) and above its floor.
    EXPECT_TRUE((c.head<2>().array() > R.collectionBoxInsideMin.head<2>().array()).all()) << c;
    EXPECT_TRUE((c.head<2>().array() < R.collectionBoxInsideMax.head<2>().array()).all()) << c;
    EXPECT_GT(c.z(), R.collectionBoxInsideMin.z());
  }
}

// ------------------------------------------------------------------ bumper

// Backing out of the dock the platform's rear meets the dock station: it stops there, the
// contact is recorded, and driving forward frees it.
TEST(TwinBumper, BackingIntoTheDockStationStopsAtIt) {
  Twin twin(robotDescription(), smallWorld());
  const auto& spec = smallWorld().data.spec;
  const double stationFace = -spec.dock.wallGap + spec.dock.stationSize.x();
  const Extents e = platformExtents();
  twin.setBasePose({0.0, 0.0, 0.0});
  EXPECT_FALSE(twin.baseBumped());
  twin.commandTwist({-0.3, 0.0, 0.0});
  twin.advance(2.0);
  EXPECT_TRUE(twin.baseBumped());
  // The rear face touches the station (within one step's travel and the margins).
  EXPECT_NEAR(twin.basePose().x + e.lo.x(), stationFace, 3e-3);
  EXPECT_NEAR(twin.baseTwist().vx, 0.0, 1e-12);
  const ContactRecord* c = findContact(twin, "greenhouse/dock_station");
  ASSERT_NE(c, nullptr);
  EXPECT_GT(c->maxForce, 0.0);
  EXPECT_GT(c->steps, 10);  // keeps pushing: keeps touching
  twin.commandTwist({0.3, 0.0, 0.0});
  twin.advance(1.0);
  EXPECT_FALSE(twin.baseBumped());
  EXPECT_GT(twin.basePose().x + e.lo.x(), stationFace + 0.1);
}

TEST(TwinBumper, DrivingIntoAWallOrAnObstacleStops) {
  Twin twin(robotDescription(), smallWorld());
  const Extents e = platformExtents();
  // Sideways into an obstacle box.
  twin.setBasePose({1.5, 0.0, 0.0});
  Pose X = Pose::Identity();
  X.translation() = Vec3(1.5, 1.0, 0.3);
  twin.addObstacle("bin", X, Vec3(0.2, 0.2, 0.3));
  twin.commandTwist({0.0, 0.4, 0.0});
  twin.advance(3.0);
  EXPECT_TRUE(twin.baseBumped());
  EXPECT_NEAR(twin.basePose().y + e.hi.y(), 0.8, 3e-3);
  EXPECT_NE(findContact(twin, "obstacle/bin"), nullptr);
  // Removing it frees the way.
  twin.removeObstacle("bin");
  twin.advance(0.5);
  EXPECT_FALSE(twin.baseBumped());
  EXPECT_GT(twin.basePose().y + e.hi.y(), 0.85);
  // On towards the bed: the tub (or a wall) stops it for good.
  twin.advance(20.0);
  EXPECT_TRUE(twin.baseBumped());
  bool wall = false;
  for (const auto& c : twin.contacts())
    wall = wall || c.object.rfind("greenhouse/wall_", 0) == 0 ||
           c.object.rfind("greenhouse/tub", 0) == 0;
  EXPECT_TRUE(wall);
  const double y = twin.basePose().y;
  twin.advance(1.0);
  EXPECT_NEAR(twin.basePose().y, y, 1e-12);
}

// ------------------------------------------------------------------ laser mounting

TEST(TwinLaserMount, ComesFromTheModelsLaserLinkUnlessOverridden) {
  const Model& M = robotDescription().model;
  const auto l = M.findLink("laser_link");
  ASSERT_TRUE(l.has_value());
  const auto X = linkPoses(M, Eigen::VectorXd::Zero(M.nq()), Pose::Identity());
  const Pose X_Base_Laser = X[static_cast<std::size_t>(M.rootLink)].inverse() * X[*l];
  {
    Twin twin(robotDescription(), smallWorld());
    EXPECT_LT((twin.options().laser.X_Base_Laser.matrix() - X_Base_Laser.matrix()).norm(), 1e-12);
  }
  TwinOptions o;
  o.laser.rangeNoise = 0.0;
  o.laser.X_Base_Laser = Pose(Eigen::Translation3d(0.30, 0.0, 0.25));
  Twin twin(robotDescription(), smallWorld(), o);
  EXPECT_NEAR(twin.options().laser.X_Base_Laser.translation().x(), 0.30, 1e-15);
  twin.setBasePose({2.0, 0.0, M_PI});
  const auto& spec = smallWorld().data.spec;
  const double stationFace = -spec.dock.wallGap + spec.dock.stationSize.x();
  EXPECT_NEAR(twin.laserScan().ranges[o.laser.beams / 2], 2.0 - 0.30 - stationFace, 2e-3);
}

// ------------------------------------------------------------------ split peduncle

TEST(TwinCut, TheStubStaysOnTheStemAndTheRestGoesWithTheFlower) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Twin twin(robotDescription(), smallWorld());
  placeAt(twin, *on);
  twin.advance(0.2);
  twin.commandCutter(true);
  twin.advance(0.6);
  ASSERT_TRUE(twin.cutEvents().back().success);
  const auto& st = twin.flowers()[twin.flowerIndex(f->id)];
  const Vec3 cut = twin.cutEvents().back().point;
  EXPECT_NEAR(st.cutAt, (cut - f->peduncleStart).dot(f->peduncleAxis), 5e-3);
  EXPECT_GT(st.cutAt, 0.0);
  EXPECT_LT(st.cutAt, st.peduncleLength);
  // Visuals: the whole peduncle is hidden; a static stub of length cutAt starts at the stem.
  int whole = 0, stub = 0, upper = 0;
  for (const auto& v : twin.visualItems()) {
    if (v.instance != f->peduncleLink) continue;
    if (!v.visible) {
      ++whole;
      continue;
    }
    const double len = v.geometry->shape.length;
    if (std::abs(len - st.cutAt) < 1e-9) {
      ++stub;
      const Pose X = twin.anchorPose(v.anchor) * v.X_Anchor_Geom;
      EXPECT_LT((X.translation() - (f->peduncleStart + 0.5 * st.cutAt * f->peduncleAxis)).norm(),
                5e-3);
    } else if (std::abs(len - (st.peduncleLength - st.cutAt)) < 1e-9) {
      ++upper;
    }
  }
  EXPECT_EQ(whole, 1);
  EXPECT_EQ(stub, 1);
  EXPECT_EQ(upper, 1);
}

}  // namespace
}  // namespace fiore::twin
