// Cutting, grasping and dropping flowers; plant contacts.
#include <gtest/gtest.h>

#include <cmath>
#include <optional>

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

TEST(TwinFlowers, AReleasedFlowerLandsInTheBox) {
  Twin twin(robotDescription(), smallWorld());
  const auto& R = robotDescription();
  const Vec3 boxCentre = 0.5 * (R.collectionBoxInsideMin + R.collectionBoxInsideMax);
  // A flower well above the box (the twin's base may overlap a tub: it is kinematic).
  const worlds::FlowerTruth* pick = nullptr;
  for (const auto& f : smallWorld().data.truth.flowers)
    if (f.center.z() > 0.8 && f.aisle == 0) {
      pick = &f;
      break;
    }
  ASSERT_NE(pick, nullptr);
  const Vec3 com = 0.5 * (pick->peduncleStart + pick->center);
  twin.setBasePose({com.x() - boxCentre.x(), com.y() - boxCentre.y(), 0.0});
  EXPECT_EQ(twin.flowersInBox(), 0);
  twin.releaseFlower(pick->id);
  twin.advance(2.5);
  EXPECT_EQ(twin.flowersInBox(), 1);
  EXPECT_EQ(twin.flowers()[twin.flowerIndex(pick->id)].status, FlowerStatus::kInBox);
  // It rides with the platform.
  const Vec3 before = twin.flowers()[twin.flowerIndex(pick->id)].X_Map_Flower.translation();
  twin.commandTwist({-0.3, 0, 0});
  twin.advance(2.0);
  const Vec3 after = twin.flowers()[twin.flowerIndex(pick->id)].X_Map_Flower.translation();
  EXPECT_LT(after.x(), before.x() - 0.4);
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

}  // namespace
}  // namespace fiore::twin
