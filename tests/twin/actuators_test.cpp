// Arm motors, trajectories, base kinematics with slip, odometry drift, gripper.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {
namespace {

using testing::robotDescription;
using testing::smallWorld;

TEST(TwinArm, JointTracksAStepWithinLimits) {
  Twin twin(robotDescription(), smallWorld());
  robots::Joints6 q = twin.armPositions();
  const robots::Joints6 start = q;
  q[0] += 0.6;  // turret
  q[2] -= 0.3;  // elbow
  twin.commandArmPositions(q);
  const auto& lim = robotDescription().arm.limits;
  double maxV0 = 0;
  for (int n = 0; n < 240 * 3; ++n) {
    twin.step();
    maxV0 = std::max(maxV0, std::abs(twin.armVelocities()[0]));
  }
  EXPECT_LT((twin.armPositions() - q).cwiseAbs().maxCoeff(), 2e-3);
  EXPECT_LE(maxV0, lim.velocity[0] * 1.02);
  EXPECT_GT(maxV0, 0.5 * lim.velocity[0]);  // really moved at speed
  // Joints not commanded to move stayed put.
  EXPECT_NEAR(twin.armPositions()[3], start[3], 2e-3);
  // Efforts are bounded by the URDF limits (max impulse = effort x dt).
  const auto e = twin.armEfforts();
  for (int k = 0; k < 6; ++k)
    EXPECT_LE(std::abs(e[k]),
              robotDescription().model.joints[robotDescription().armJointIndices[k]].limits.effort +
                  1e-6);
}

TEST(TwinArm, FollowsATimedTrajectory) {
  Twin twin(robotDescription(), smallWorld());
  const robots::Joints6 q0 = twin.armPositions();
  JointTrajectory tr;
  tr.jointNames.assign(twin.armJointNames().begin(), twin.armJointNames().end());
  const double T = 3.0;
  auto ref = [&](double t, int k) {
    const double s = std::clamp(t / T, 0.0, 1.0);
    const double blend = 10 * std::pow(s, 3) - 15 * std::pow(s, 4) + 6 * std::pow(s, 5);
    const double amp[6] = {0.8, -0.3, 0.4, 0.6, -0.4, 1.0};
    return q0[k] + amp[k] * blend;
  };
  for (int p = 1; p <= 30; ++p) {
    JointTrajectoryPoint pt;
    pt.timeFromStart = T * p / 30.0;
    for (int k = 0; k < 6; ++k)
      pt.positions.push_back(ref(pt.timeFromStart, k));
    tr.points.push_back(pt);
  }
  twin.executeTrajectory(tr);
  EXPECT_TRUE(twin.trajectoryActive());
  const double t0 = twin.time();
  double worst = 0;
  while (twin.time() - t0 < T + 1.0) {
    twin.step();
    for (int k = 0; k < 6; ++k) {
      const double e = std::abs(twin.armPositions()[k] - ref(twin.time() - t0, k));
      worst = std::max(worst, e);
    }
  }
  EXPECT_FALSE(twin.trajectoryActive());
  EXPECT_LT(worst, 0.005);               // feed-forward + position loop
  EXPECT_TRUE(twin.contacts().empty());  // no self-collision along the way (SRDF filter)
  for (int k = 0; k < 6; ++k)
    EXPECT_NEAR(twin.armPositions()[k], ref(T, k), 2e-3) << k;
}

TEST(TwinArm, RejectsBadTrajectories) {
  Twin twin(robotDescription(), smallWorld());
  JointTrajectory tr;
  tr.jointNames = {"arm_joint_1", "no_such_joint"};
  tr.points.push_back({{0, 0}, {}, {}, 1.0});
  EXPECT_THROW(twin.executeTrajectory(tr), Error);
  tr.jointNames = {"arm_joint_1"};
  tr.points = {{{0.1}, {}, {}, 1.0}, {{0.2}, {}, {}, 0.5}};
  try {
    twin.executeTrajectory(tr);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
  }
}

TEST(TwinBase, StrafeAndRotationMatchCommandsWithinSlip) {
  TwinOptions o;
  o.base.wheelSlip = 0.05;
  Twin twin(robotDescription(), smallWorld(), o);
  const double s = o.base.wheelSlip;
  // Strafe left at 0.3 m/s for 3 s: ramp 0.6 s at 0.5 m/s^2 loses 0.3 m/s x 0.3 s.
  twin.commandTwist({0.0, 0.3, 0.0});
  twin.advance(3.0);
  EXPECT_NEAR(twin.baseTwist().vy, 0.3 * (1 - s), 1e-9);
  EXPECT_NEAR(twin.basePose().y, (1 - s) * 0.3 * (3.0 - 0.3), 3e-3);
  EXPECT_NEAR(twin.basePose().x, 0.0, 1e-9);
  EXPECT_NEAR(twin.basePose().yaw, 0.0, 1e-9);
  // Odometry believes the wheels: it overestimates by the slip.
  EXPECT_NEAR(twin.odometry().pose.y, 0.3 * (3.0 - 0.3), 3e-3);
  twin.commandTwist({0, 0, 0});
  twin.advance(1.0);
  // Rotate at 0.5 rad/s for 2 s: ramp 0.5 s at 1 rad/s^2 (clear of the dock station: the
  // platform's corners would sweep into it at the dock).
  twin.setBasePose({1.0, 0, 0});
  twin.commandTwist({0.0, 0.0, 0.5});
  twin.advance(2.0);
  EXPECT_NEAR(twin.basePose().yaw, (1 - s) * 0.5 * (2.0 - 0.25), 3e-3);
  EXPECT_NEAR(twin.basePose().x, 1.0, 1e-9);
  // Speed limit: 2 m/s asked, 0.8 m/s allowed (along the aisle).
  twin.setBasePose({0, 0, 0});
  twin.commandTwist({2.0, 0.0, 0.0});
  twin.advance(3.0);
  EXPECT_NEAR(std::hypot(twin.baseTwist().vx, twin.baseTwist().vy),
              robotDescription().base.maxSpeed * (1 - s), 1e-9);
}

TEST(TwinBase, OdometryDriftStaysWithinItsModel) {
  TwinOptions o;
  o.base.wheelSlip = 0.03;
  o.base.wheelNoise = 0.05;  // rad/s per wheel, white, per step
  o.base.encoderNoise = 0.02;
  o.seed = 3;
  Twin twin(robotDescription(), smallWorld(), o);
  twin.commandTwist({0.5, 0.0, 0.0});
  twin.advance(10.0);
  const auto truth = twin.basePose();
  const auto odo = twin.odometry().pose;
  // Systematic part: odometry = truth / (1 - slip). Random part: the per-step wheel noise
  // integrates to sigma * r * dt * sqrt(n) / 2 per axis (4 wheels averaged): about 1 mm here.
  const double n = 10.0 * 240.0, dt = 1.0 / 240.0, r = robotDescription().mecanum.wheelRadius;
  const double sigma =
      std::hypot(o.base.wheelNoise, o.base.encoderNoise) * r * dt * std::sqrt(n) / 2.0;
  EXPECT_NEAR(odo.x * (1 - o.base.wheelSlip), truth.x, 4 * sigma + 2e-3);
  EXPECT_GT(odo.x - truth.x, 0.5 * o.base.wheelSlip * truth.x);  // the drift is there
  EXPECT_LT(std::abs(truth.yaw), 0.05);
  const auto enc = twin.encoders();
  ASSERT_EQ(enc.positions.size(), 4u);
  EXPECT_NEAR(enc.positions[0] * r, odo.x, 0.05);
}

TEST(TwinGripper, ClosesAndOpensWithinStroke) {
  Twin twin(robotDescription(), smallWorld());
  EXPECT_NEAR(twin.gripperOpening(), 0.04, 1e-4);
  twin.commandGripper(0.0, 20.0);
  twin.advance(1.0);
  EXPECT_NEAR(twin.gripperOpening(), 0.0, 5e-4);
  EXPECT_FALSE(twin.gripperHolding());  // closed on nothing
  EXPECT_TRUE(twin.heldFlower().empty());
  twin.commandGripper(0.03, 20.0);
  twin.advance(1.0);
  EXPECT_NEAR(twin.gripperOpening(), 0.03, 5e-4);
  twin.commandCutter(true);
  twin.advance(0.5);
  EXPECT_TRUE(twin.bladeClosed());
  ASSERT_EQ(twin.cutEvents().size(), 1u);
  EXPECT_FALSE(twin.cutEvents()[0].success);  // nothing between the blades
}

}  // namespace
}  // namespace fiore::twin
