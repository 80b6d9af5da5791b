// Laser, battery, joint states, the robot interface.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/twin.hpp"
#include "twin/twin_robot.hpp"

namespace fiore::twin {
namespace {

using testing::robotDescription;
using testing::smallWorld;

TEST(TwinLaser, RangesToTheDockStationAreExactWithoutNoise) {
  TwinOptions o;
  o.laser.rangeNoise = 0.0;
  Twin twin(robotDescription(), smallWorld(), o);
  twin.setBasePose({2.0, 0.0, M_PI});  // facing the dock (at the front wall, -x)
  const LaserScan s = twin.laserScan();
  ASSERT_EQ(s.ranges.size(), 541u);
  const std::size_t mid = s.ranges.size() / 2;
  EXPECT_NEAR(s.angleMin + mid * s.angleIncrement, 0.0, 1e-9);
  const auto& spec = smallWorld().data.spec;
  const double stationFace = -spec.dock.wallGap + spec.dock.stationSize.x();
  const double laserX = 2.0 - o.laser.X_Base_Laser.translation().x();
  EXPECT_NEAR(s.ranges[mid], laserX - stationFace, 2e-3);
  int hits = 0;
  for (float r : s.ranges)
    hits += std::isfinite(r);
  EXPECT_GT(hits, 400);  // walls all around within 10 m
}

TEST(TwinLaser, RangeNoiseHasItsSigma) {
  TwinOptions o;
  o.laser.rangeNoise = 0.01;
  Twin twin(robotDescription(), smallWorld(), o);
  twin.setBasePose({2.0, 0.0, M_PI});
  const std::size_t mid = 270;
  const double truth =
      2.0 - o.laser.X_Base_Laser.translation().x() -
      (-smallWorld().data.spec.dock.wallGap + smallWorld().data.spec.dock.stationSize.x());
  double sum = 0, sum2 = 0;
  const int n = 400;
  for (int i = 0; i < n; ++i) {
    const double e = twin.laserScan().ranges[mid] - truth;
    sum += e;
    sum2 += e * e;
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 4 * 0.01 / std::sqrt(n) + 1e-3);
  EXPECT_NEAR(sd, 0.01, 0.002);
}

TEST(TwinBattery, DrainsWithMotionAndChargesAtTheDock) {
  TwinOptions o;
  o.battery.initialStateOfCharge = 0.5;
  Twin twin(robotDescription(), smallWorld(), o);
  twin.setBasePose({1.0, 0.0, 0.0});
  twin.advance(10.0);
  const double idle = 0.5 - twin.battery().stateOfCharge;
  EXPECT_GT(idle, 0.0);
  EXPECT_FALSE(twin.battery().charging);
  const double before = twin.battery().stateOfCharge;
  twin.commandTwist({0.5, 0, 0});
  twin.advance(10.0);
  EXPECT_GT(before - twin.battery().stateOfCharge, 1.5 * idle);  // moving costs more
  twin.commandTwist({0, 0, 0});
  twin.advance(2.0);
  twin.setBasePose({0.0, 0.0, 0.0});  // docked
  const double docked = twin.battery().stateOfCharge;
  twin.advance(10.0);
  EXPECT_TRUE(twin.battery().charging);
  EXPECT_GT(twin.battery().stateOfCharge, docked);
  EXPECT_GT(twin.battery().current, 0.0);
}

TEST(TwinRobotInterface, DrivesTheTwinThroughCoreInterfaces) {
  Twin twin(robotDescription(), smallWorld());
  TwinRobot robot(twin);
  RobotInterface& r = robot;
  EXPECT_EQ(r.arm().jointNames().size(), 6u);
  const JointState js = r.arm().jointState();
  EXPECT_EQ(js.names.size(), 9u);  // arm + two fingers + blade
  EXPECT_EQ(js.positions.size(), js.names.size());
  r.base().commandTwist({0.2, 0.0, 0.0});
  r.clock().sleep(2.0);
  EXPECT_NEAR(r.clock().now(), 2.0, 1e-9);
  EXPECT_GT(r.base().odometry().pose.x, 0.2);
  r.base().stop();
  std::vector<double> q(js.positions.begin(), js.positions.begin() + 6);
  q[0] += 0.2;
  r.arm().commandPositions(q);
  r.clock().sleep(1.0);
  EXPECT_NEAR(r.arm().jointState().positions[0], q[0], 2e-3);
  r.gripper().close();
  r.clock().sleep(1.0);
  EXPECT_LT(r.gripper().opening(), 1e-3);
  r.cutter().close();
  r.clock().sleep(0.5);
  EXPECT_TRUE(r.cutter().closed());
  EXPECT_EQ(r.cutter().cutCount(), 0);
  EXPECT_GT(r.battery().battery().stateOfCharge, 0.9);
  EXPECT_EQ(r.laser().scan().ranges.size(), 541u);
  EXPECT_THROW(r.arm().commandPositions({1.0, 2.0}), Error);
}

}  // namespace
}  // namespace fiore::twin
