// Slow scenarios on the default world (label: scenario).
#include <gtest/gtest.h>

#include "tests/twin/cut_util.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {
namespace {

TEST(TwinScenario, DefaultWorldRunsWithBaseAndArmMoving) {
  const auto& w = testing::defaultWorld();
  Twin twin(testing::robotDescription(), w);
  EXPECT_EQ(twin.flowers().size(), w.data.truth.flowers.size());
  twin.commandTwist({0.4, 0.0, 0.0});
  robots::Joints6 q = twin.armPositions();
  q[0] += 1.0;
  twin.commandArmPositions(q);
  twin.advance(5.0);
  EXPECT_NEAR(twin.armPositions()[0], q[0], 2e-3);
  EXPECT_GT(twin.basePose().x, 1.5);
  for (const auto& f : twin.flowers())
    EXPECT_EQ(f.status, FlowerStatus::kAttached) << f.id;
}

// The whole pick through the physics: jaws close on the peduncle, the blade cuts it, the arm
// carries the flower over the box (SRDF "drop"), the jaws open and it falls in.
TEST(TwinScenario, GraspCutAndDropIntoTheBox) {
  using namespace testing::cut;
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Twin twin(testing::robotDescription(), testing::smallWorld());
  placeAt(twin, *on);
  twin.advance(0.2);
  twin.commandGripper(0.0, 15.0);
  twin.advance(0.8);
  ASSERT_EQ(twin.heldFlower(), f->id);
  twin.commandCutter(true);
  twin.advance(0.5);
  ASSERT_TRUE(twin.cutEvents().back().success);
  twin.commandCutter(false);
  // Back out along the approach first, then over the box.
  const auto& R = testing::robotDescription();
  robots::Joints6 home, drop;
  const NamedState* h = R.srdf.findState("home", "arm");
  const NamedState* d = R.srdf.findState("drop", "arm");
  ASSERT_TRUE(h && d);
  for (int k = 0; k < 6; ++k) {
    home[k] = h->jointValues.at(R.armJointNames[k]);
    drop[k] = d->jointValues.at(R.armJointNames[k]);
  }
  twin.commandArmPositions(home);
  twin.advance(4.0);
  twin.commandArmPositions(drop);
  twin.advance(5.0);
  EXPECT_EQ(twin.flowers()[twin.flowerIndex(f->id)].status, FlowerStatus::kHeld);
  twin.commandGripper(0.04, 15.0);
  twin.advance(3.0);
  EXPECT_EQ(twin.flowersInBox(), 1);
  EXPECT_EQ(twin.flowers()[twin.flowerIndex(f->id)].status, FlowerStatus::kInBox);
  // The contact forces on the picked flower stay in a physical range: the jaws squeeze it with
  // their 15 N, the deck catches a 10 g flower (no more kN from impulse / dt).
  int onFlower = 0;
  for (const auto& c : twin.contacts()) {
    if (c.object != f->id) continue;
    ++onFlower;
    EXPECT_GT(c.maxForce, 0.0) << c.robotLink;
    EXPECT_LT(c.maxForce, 1.5 * 15.0) << c.robotLink;
  }
  EXPECT_GE(onFlower, 2);  // both jaws at least
}

}  // namespace
}  // namespace fiore::twin
