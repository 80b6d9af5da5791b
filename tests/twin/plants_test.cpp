// Cutting, grasping and dropping flowers; plant contacts.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "core/error.hpp"
#include "robots/kinematics/arm_kinematics.hpp"
#include "tests/twin/cut_util.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {
namespace {

using testing::robotDescription;
using testing::smallWorld;
using namespace testing::cut;

TEST(TwinCutter, BladeAcrossThePeduncleCutsAndTwoCentimetresOffDoesNot) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr) << "no reachable male flower in the small world";
  const auto off = solveCut(*f, kOff);
  ASSERT_TRUE(off.has_value());
  {
    Twin twin(robotDescription(), smallWorld());
    placeAt(twin, *off);
    twin.advance(0.2);
    twin.commandCutter(true);
    twin.advance(0.6);
    ASSERT_FALSE(twin.cutEvents().empty());
    EXPECT_FALSE(twin.cutEvents().back().success);
    EXPECT_GT(twin.cutEvents().back().clearance, 0.015);
    EXPECT_EQ(twin.flowers()[twin.flowerIndex(f->id)].status, FlowerStatus::kAttached);
  }
  {
    Twin twin(robotDescription(), smallWorld());
    placeAt(twin, *on);
    twin.advance(0.2);
    twin.commandCutter(true);
    twin.advance(0.6);
    ASSERT_FALSE(twin.cutEvents().empty());
    const CutEvent& e = twin.cutEvents().back();
    EXPECT_TRUE(e.success);
    EXPECT_EQ(e.flowerId, f->id);
    EXPECT_LT((e.point - (f->cutPoint - 0.02 * f->peduncleAxis)).norm(), 0.01);
    const auto& st = twin.flowers()[twin.flowerIndex(f->id)];
    EXPECT_TRUE(st.cut);
    // Freed (with a vertical jaw axis it comes to rest on the lower, open jaw).
    EXPECT_EQ(st.status, FlowerStatus::kFree);
  }
}

TEST(TwinGripper, HoldsOnlyWhenTheJawsCloseOnThePeduncle) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Twin twin(robotDescription(), smallWorld());
  placeAt(twin, *on);
  twin.advance(0.2);
  twin.commandGripper(0.0, 15.0);
  twin.advance(0.8);
  EXPECT_TRUE(twin.gripperHolding());
  EXPECT_EQ(twin.heldFlower(), f->id);
  twin.advance(0.4);
  EXPECT_TRUE(twin.gripperHolding());
  // Stalled on the 8 mm peduncle, at most 0.6 mm a side inside it (contact position
  // correction with the drive holding once the grasp is made).
  EXPECT_GT(twin.gripperOpening(), 2 * f->peduncleRadius - 1.2e-3);
  EXPECT_LT(twin.gripperOpening(), 2 * f->peduncleRadius + 5e-4);
  twin.commandCutter(true);
  twin.advance(0.5);
  ASSERT_FALSE(twin.cutEvents().empty());
  EXPECT_TRUE(twin.cutEvents().back().success);
  const int i = twin.flowerIndex(f->id);
  EXPECT_EQ(twin.flowers()[i].status, FlowerStatus::kHeld);
  // Cut, not torn: the jaws closing on it loaded the peduncle below its strength (about 3 N,
  // 0.6 of it, from the closing jaws).
  EXPECT_TRUE(twin.flowers()[i].cut);
  EXPECT_FALSE(twin.flowers()[i].torn);
  EXPECT_LT(twin.flowers()[i].maxPeduncleForce, 0.8 * twin.options().peduncleBreakForce);
  EXPECT_LT(twin.flowers()[i].maxPeduncleTorque, 0.5 * twin.options().peduncleBreakTorque);
  // Carried along: the flower keeps its place relative to tool0 while the arm turns.
  const Pose rel0 = twin.robotLinkPose("tool0").inverse() * twin.flowers()[i].X_Map_Flower;
  robots::Joints6 q = on->q;
  q[0] -= 0.5;
  twin.commandArmPositions(q);
  twin.advance(1.5);
  const Pose rel1 = twin.robotLinkPose("tool0").inverse() * twin.flowers()[i].X_Map_Flower;
  EXPECT_LT((rel1.translation() - rel0.translation()).norm(), 0.01);
  EXPECT_EQ(twin.flowers()[i].status, FlowerStatus::kHeld);
  // Opened: it drops.
  twin.commandGripper(0.04, 15.0);
  twin.advance(0.8);
  EXPECT_EQ(twin.flowers()[i].status, FlowerStatus::kFree);
  EXPECT_TRUE(twin.heldFlower().empty());
}

TEST(TwinGripper, ClosingBesideThePeduncleHoldsNothing) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  const auto away = solveCut(*f, kOff);  // the peduncle lies ahead of the jaw tips
  ASSERT_TRUE(away.has_value());
  Twin twin(robotDescription(), smallWorld());
  placeAt(twin, *away);
  twin.advance(0.2);
  twin.commandGripper(0.0, 15.0);
  twin.advance(0.8);
  EXPECT_TRUE(twin.heldFlower().empty());
  EXPECT_LT(twin.gripperOpening(), 1e-3);
}

// The base pose that puts the collection box's centre under flower f's centre of mass.
Pose2D boxUnder(const worlds::FlowerTruth& f) {
  const auto& R = robotDescription();
  const Vec3 boxCentre = 0.5 * (R.collectionBoxInsideMin + R.collectionBoxInsideMax);
  const Vec3 com = 0.5 * (f.peduncleStart + f.center);
  return Pose2D{com.x() - boxCentre.x(), com.y() - boxCentre.y(), 0.0};
}

// A flower well above the box whose boxUnder pose leaves the robot clear of rigid structure
// (the kinematic base may overlap a tub; an arm link inside a stem would hold the platform
// back at the wheels' tractive limit, BaseOptions::tractionCoefficient).
const worlds::FlowerTruth* flowerAboveAClearBox() {
  for (const auto& f : smallWorld().data.truth.flowers) {
    if (!(f.center.z() > 0.8 && f.aisle == 0)) continue;
    Twin probe(robotDescription(), smallWorld());
    probe.setBasePose(boxUnder(f));
    probe.advance(0.05);
    bool clear = true;
    for (const auto& c : probe.contacts())
      clear = clear && c.object.find("_stem") == std::string::npos &&
              c.object.find("greenhouse/") == std::string::npos;
    if (clear) return &f;
  }
  return nullptr;
}

TEST(TwinFlowers, AReleasedFlowerLandsInTheBox) {
  const worlds::FlowerTruth* pick = flowerAboveAClearBox();
  ASSERT_NE(pick, nullptr);
  Twin twin(robotDescription(), smallWorld());
  twin.setBasePose(boxUnder(*pick));
  EXPECT_EQ(twin.flowersInBox(), 0);
  twin.releaseFlower(pick->id);
  twin.advance(2.5);
  EXPECT_EQ(twin.flowersInBox(), 1);
  EXPECT_EQ(twin.flowers()[twin.flowerIndex(pick->id)].status, FlowerStatus::kInBox);
  EXPECT_FALSE(twin.flowers()[twin.flowerIndex(pick->id)].crushed) << "the landing crushed it";
  // It rides with the platform (which stops short where its arm would meet the next stem).
  const Vec3 before = twin.flowers()[twin.flowerIndex(pick->id)].X_Map_Flower.translation();
  const Pose2D baseBefore = twin.basePose();
  twin.commandTwist({-0.3, 0, 0});
  twin.advance(2.0);
  const Vec3 after = twin.flowers()[twin.flowerIndex(pick->id)].X_Map_Flower.translation();
  const double driven = twin.basePose().x - baseBefore.x;
  EXPECT_LT(driven, -0.2);
  EXPECT_NEAR(after.x() - before.x(), driven, 0.03);
  EXPECT_EQ(twin.flowers()[twin.flowerIndex(pick->id)].status, FlowerStatus::kInBox);
}

// Driving along the bed from under a flower, the arm's turret meets the next plant's stem. A
// kinematic platform would drag it through with any force (thousands of N); the wheels slip at
// their tractive limit instead, so the platform stops and the contact stays near mu m g.
TEST(TwinContacts, AStemInTheArmsWayStopsThePlatformAtTheTractiveLimit) {
  const worlds::FlowerTruth* pick = flowerAboveAClearBox();
  ASSERT_NE(pick, nullptr);
  struct Drive {
    double driven = 0, stemForce = 0;
  };
  auto drive = [&](const TwinOptions& o) {
    Twin twin(robotDescription(), smallWorld(), o);
    twin.setBasePose(boxUnder(*pick));
    twin.advance(0.1);
    const double x0 = twin.basePose().x;
    twin.commandTwist({-0.3, 0, 0});
    twin.advance(4.0);
    Drive d;
    d.driven = x0 - twin.basePose().x;
    for (const auto& c : twin.contacts())
      if (c.object.find("_stem") != std::string::npos)
        d.stemForce = std::max(d.stemForce, c.maxForce);
    return d;
  };
  TwinOptions dragging;
  dragging.base.tractionCoefficient = std::numeric_limits<double>::infinity();
  const Drive free = drive(dragging);
  const TwinOptions real;
  const Drive held = drive(real);
  constexpr double kPlatformMass = 130.0;  // kg, order of the robot model's base link
  const double limit = real.base.tractionCoefficient * kPlatformMass * real.gravity;
  ASSERT_GT(free.stemForce, 2 * limit) << "the arm met no stem: the test is not testing";
  EXPECT_GT(free.driven, 1.0);
  EXPECT_LT(held.driven, free.driven - 0.3);
  EXPECT_GT(held.driven, 0.1);
  EXPECT_GT(held.stemForce, 0.0);
  EXPECT_LT(held.stemForce, 2 * limit);
  for (double bad : {0.0, -0.5, std::nan("")}) {
    TwinOptions o;
    o.base.tractionCoefficient = bad;
    EXPECT_THROW(Twin(robotDescription(), smallWorld(), o), Error) << bad;
  }
}

TEST(TwinContacts, ArmSweepingThroughAPlantRecordsContacts) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Twin twin(robotDescription(), smallWorld());
  placeAt(twin, *on);
  // Sweep the turret across the plant.
  robots::Joints6 q = on->q;
  q[0] += 0.6;
  twin.commandArmPositions(q);
  twin.advance(2.0);
  bool plant = false;
  for (const auto& c : twin.contacts()) {
    if (c.object.rfind(f->plantId, 0) == 0 && c.maxForce > 0) plant = true;
    EXPECT_GE(c.lastTime, c.firstTime);
  }
  EXPECT_TRUE(plant) << twin.contacts().size() << " contact records";
}

// Grasped, cut and carried fast from the plant to "home" and on to "drop", the bloom shaking:
// the jaws jitter on the peduncle, yet holdingObject() must stay set the whole way (the
// coordinator watches it to detect a flower dropped in transit; it used to drop out for
// hundreds of steps whenever the jaws moved).
TEST(TwinGripper, HoldingStaysSetThroughAFastCarry) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Twin twin(robotDescription(), smallWorld());
  placeAt(twin, *on);
  twin.advance(0.2);
  twin.commandGripper(0.0, 15.0);
  twin.advance(0.6);
  ASSERT_TRUE(twin.gripperHolding());
  twin.commandCutter(true);
  twin.advance(0.5);
  ASSERT_FALSE(twin.cutEvents().empty());
  ASSERT_TRUE(twin.cutEvents().back().success);
  twin.commandCutter(false);
  const int i = twin.flowerIndex(f->id);
  ASSERT_EQ(twin.flowers()[i].status, FlowerStatus::kHeld);
  // Out of the plant to "home", then on to "drop" over the box, as fast as the joints go.
  const auto& R = robotDescription();
  const NamedState* h = R.srdf.findState("home", "arm");
  const NamedState* d = R.srdf.findState("drop", "arm");
  ASSERT_TRUE(h && d);
  JointTrajectory tr;
  tr.jointNames.assign(twin.armJointNames().begin(), twin.armJointNames().end());
  double t = 0;
  for (const auto& [state, duration] : {std::pair{h, 0.6}, std::pair{d, 0.4}}) {
    JointTrajectoryPoint p;
    for (const auto& name : tr.jointNames)
      p.positions.push_back(state->jointValues.at(name));
    t += duration;
    p.timeFromStart = t;
    tr.points.push_back(p);
  }
  twin.executeTrajectory(tr);
  int notHolding = 0, steps = 0;
  double maxSpeed = 0;
  while (twin.trajectoryActive() || steps < 300) {
    // The bloom shakes in transit: a 1 N tug across the jaws, reversing every 25 ms (well
    // below what the jaws' friction holds) makes the jaws jitter on the peduncle.
    const Vec3 across = twin.robotLinkPose("tool0").linear().col(0);
    twin.applyFlowerForce(f->id, ((steps / 6) % 2 ? 1.0 : -1.0) * across);
    twin.step();
    ++steps;
    notHolding += !twin.gripperHolding();
    maxSpeed = std::max(maxSpeed, twin.armVelocities().cwiseAbs().maxCoeff());
  }
  twin.applyFlowerForce(f->id, Vec3::Zero());
  EXPECT_GT(maxSpeed, 1.0) << "the carry was meant to be fast";
  EXPECT_EQ(notHolding, 0) << "holding dropped for " << notHolding << " of " << steps
                           << " steps while the flower stayed in the jaws";
  EXPECT_EQ(twin.flowers()[i].status, FlowerStatus::kHeld);
  EXPECT_EQ(twin.heldFlower(), f->id);
  // Opening clears it.
  twin.commandGripper(0.04, 15.0);
  twin.step();
  EXPECT_FALSE(twin.gripperHolding()) << twin.gripperOpening() << " held " << twin.heldFlower();
  twin.advance(0.5);
  EXPECT_FALSE(twin.gripperHolding());
  EXPECT_TRUE(twin.heldFlower().empty());
}

// Held lightly and pulled out of the jaw mouth (along tool0 +z) harder than the jaws' friction
// can resist: holdingObject() clears, the flower is let go and ends up out of the jaws.
TEST(TwinGripper, HoldingClearsWhenTheFlowerIsPulledOut) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Twin twin(robotDescription(), smallWorld());
  EXPECT_THROW(twin.applyFlowerForce("no_such_flower", Vec3::UnitX()), Error);
  EXPECT_THROW(twin.applyFlowerForce(f->id, Vec3(NAN, 0, 0)), Error);
  placeAt(twin, *on);
  twin.advance(0.2);
  twin.commandGripper(0.0, 2.0);  // 2 N: friction holds about 2 x 0.8 x 2 N
  twin.advance(0.8);
  twin.commandCutter(true);
  twin.advance(0.5);
  ASSERT_TRUE(twin.cutEvents().back().success);
  twin.commandCutter(false);
  twin.advance(0.3);
  const int i = twin.flowerIndex(f->id);
  ASSERT_EQ(twin.flowers()[i].status, FlowerStatus::kHeld);
  ASSERT_TRUE(twin.gripperHolding());
  // A light tug first (below the friction limit): still held.
  const Vec3 out = twin.robotLinkPose("tool0").linear().col(2);
  twin.applyFlowerForce(f->id, 0.5 * out);
  twin.advance(0.3);
  EXPECT_TRUE(twin.gripperHolding());
  EXPECT_EQ(twin.heldFlower(), f->id);
  // Then a hard pull.
  twin.applyFlowerForce(f->id, 12.0 * out);
  double clearedAt = -1;
  for (int n = 0; n < 120 && clearedAt < 0; ++n) {
    twin.step();
    if (!twin.gripperHolding()) clearedAt = n / 240.0;
  }
  twin.applyFlowerForce(f->id, Vec3::Zero());
  EXPECT_GE(clearedAt, 0.0) << "holding stayed set with the flower pulled out";
  EXPECT_LT(clearedAt, 0.3);
  EXPECT_TRUE(twin.heldFlower().empty());
  EXPECT_EQ(twin.flowers()[i].status, FlowerStatus::kFree);
  twin.advance(0.3);
  const Vec3 tool = twin.robotLinkPose("tool0").translation();
  EXPECT_GT((twin.flowers()[i].X_Map_Flower.translation() - tool).norm(), 0.08);
  EXPECT_FALSE(twin.gripperHolding());  // the jaws closed on nothing: no new grasp
}

// Closed form for the contact force estimate: a freed flower dropped onto the platform's deck
// comes to rest there, and the force the deck reports then equals its weight m g (the sum
// over the robot links it rests on; before the fix it was each step's impulse / dt, which
// also carries the penetration correction). The impact itself stays in a physical range.
TEST(TwinContacts, AFlowerRestingOnTheDeckWeighsMG) {
  const auto& world = smallWorld();
  const worlds::FlowerTruth* pick = testing::highOpenMaleInAisle0(world);
  ASSERT_NE(pick, nullptr);
  double mass = 0;
  for (std::size_t m = 0; m < world.models.size(); ++m)
    if (world.data.models[m].name == pick->model)
      for (const auto& l : world.models[m].links)
        if ((l.name == pick->link || l.name == pick->peduncleLink) && l.inertial)
          mass += l.inertial->mass;
  ASSERT_GT(mass, 0.0);
  Twin twin(robotDescription(), smallWorld());
  // Under the flower's centre of mass: a free patch of the deck (top at z = 0.40 in base_link)
  // beside the collection box, clear of the arm pedestal, on the side towards the bed (aisle 0
  // lies at -y of its bed), so the platform stands in the aisle.
  const Vec3 com = 0.5 * (pick->peduncleStart + pick->center);
  const Vec3 deck(0.02, 0.22, 0.40);
  twin.setBasePose({com.x() - deck.x(), com.y() - deck.y(), 0.0});
  twin.releaseFlower(pick->id);
  twin.advance(3.0);
  const int i = twin.flowerIndex(pick->id);
  const Vec3 p0 = twin.flowers()[i].X_Map_Flower.translation();
  twin.advance(0.5);
  const Vec3 p1 = twin.flowers()[i].X_Map_Flower.translation();
  ASSERT_EQ(twin.flowers()[i].status, FlowerStatus::kFree);
  ASSERT_LT((p1 - p0).norm(), 1e-3) << "not at rest";
  ASSERT_NEAR(p1.z(), 0.42, 0.06) << "not on the deck " << p1.transpose();
  double resting = 0, peak = 0;
  for (const auto& c : twin.contacts()) {
    if (c.object != pick->id) continue;
    peak = std::max(peak, c.maxForce);
    if (c.lastTime >= twin.time() - 1e-9) resting += c.force;
  }
  const double g = twin.options().gravity;
  EXPECT_NEAR(resting, mass * g, 0.03 * mass * g) << "m = " << mass << " kg";
  // Landing from ~0.5 m: momentum m v = m sqrt(2 g h) spread over the 50 ms window is
  // m sqrt(2 g h) / 0.05 ~ 0.6 N for 10 g; a few times that at most.
  const double v = std::sqrt(2.0 * g * (com.z() - 0.40));
  EXPECT_LT(peak, 3.0 * mass * v / 0.05 + mass * g) << "impact peak " << peak << " N";
}

}  // namespace
}  // namespace fiore::twin
