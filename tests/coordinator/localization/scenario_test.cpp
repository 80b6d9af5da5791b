// Scenario: the default greenhouse, a 24 m drive through two aisles with heavy wheel slip, a
// crate dropped in the second aisle on the way. The EKF (closed loop: the controller steers on
// the estimate) must stay within 1 cm of the truth where odometry alone drifts by metres.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <vector>

#include "coordinator/localization/localizer.hpp"
#include "robots/robot_description.hpp"
#include "twin/twin.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::coordinator {
namespace {

TEST(LocalizerScenario, DefaultGreenhouseTwoAislesHeavySlipAndADroppedCrate) {
  const robots::RobotDescription robot = robots::loadRobotDescription();
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("fiore_localization_scenario_" + std::to_string(::getpid())))
                              .string();
  worlds::writeWorld(worlds::generateWorld(worlds::defaultSpec()), dir);
  const worlds::LoadedWorld world = worlds::loadWorld(dir);
  std::filesystem::remove_all(dir);
  const auto& map = world.data.floorMap;

  twin::TwinOptions o;
  o.loadFlowers = false;
  o.seed = 11;
  o.base.wheelSlip = 0.15;
  o.base.wheelNoise = 0.5;
  o.base.encoderNoise = 0.1;
  twin::Twin t(robot, world, o);
  t.setBasePose({0, 0, 0});
  Localizer L(map, o.laser.X_Base_Laser);
  L.reset({0, 0, 0}, Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal());
  const Odometry o0 = t.odometry();
  L.predict(o0);
  const Pose2D mapOdom0 = compose(t.basePose(), inverse(o0.pose));

  const double y0 = map.aisles.at(0).yCenter, y2 = map.aisles.at(2).yCenter;
  const double xFar = map.aisles.at(0).xMax - 1.0, xFront = 0.8;
  const Vec2 crate(0.5 * (xFront + xFar), y2 + 0.6);  // beside the path, in aisle 2
  const std::vector<Pose2D> wps = {
      {xFront, y0, M_PI / 2}, {xFront, y2, 0},         {xFar, y2, 0}, {xFar, y2, M_PI},
      {xFront, y2, M_PI},     {xFront, y0, -M_PI / 2}, {0.3, y0, 0}};
  double maxErr = 0, maxYaw = 0, maxOdom = 0, distance = 0;
  int corrections = 0, accepted = 0, crateSeen = 0;
  bool dropped = false;
  Pose2D prev = t.basePose();
  for (const auto& wp : wps) {
    for (int step = 0; step < 900; ++step) {
      const Pose2D e = between(L.estimate(), wp);
      if (std::hypot(e.x, e.y) < 0.03 && std::abs(e.yaw) < 0.03) break;
      t.commandTwist({std::clamp(1.5 * e.x, -0.5, 0.5), std::clamp(1.5 * e.y, -0.5, 0.5),
                      std::clamp(1.5 * e.yaw, -0.8, 0.8)});
      t.advance(0.1);
      if (!dropped && t.basePose().y > y2 - 0.05) {
        t.addObstacle("crate", Pose(Eigen::Translation3d(crate.x(), crate.y(), 0.2)),
                      Vec3(0.3, 0.2, 0.2));
        dropped = true;
      }
      L.predict(t.odometry());
      const LocalizationUpdate u = L.correct(t.laserScan());
      ++corrections;
      accepted += u.accepted;
      const Pose2D truth = t.basePose();
      distance += std::hypot(truth.x - prev.x, truth.y - prev.y);
      prev = truth;
      maxErr = std::max(maxErr, std::hypot(L.estimate().x - truth.x, L.estimate().y - truth.y));
      maxYaw = std::max(maxYaw, std::abs(wrapAngle(L.estimate().yaw - truth.yaw)));
      const Pose2D od = compose(mapOdom0, t.odometry().pose);
      maxOdom = std::max(maxOdom, std::hypot(od.x - truth.x, od.y - truth.y));
      for (const auto& q : L.unexplainedPoints())
        crateSeen += (q - crate).cwiseAbs().maxCoeff() < 0.35;
      ASSERT_FALSE(t.baseBumped()) << "at " << truth.x << ", " << truth.y;
    }
    const Pose2D e = between(t.basePose(), wp);  // the waypoint was reached in truth too
    EXPECT_LT(std::hypot(e.x, e.y), 0.05);
  }
  std::printf(
      "[ scenario ] %.1f m in %.0f s simulated, %d corrections (%d accepted): EKF max "
      "%.1f mm, yaw max %.3f deg; odometry alone max %.0f mm; %d crate returns\n",
      distance, t.time(), corrections, accepted, 1e3 * maxErr, maxYaw * 180 / M_PI, 1e3 * maxOdom,
      crateSeen);
  EXPECT_GT(distance, 20.0);
  EXPECT_GT(accepted, 0.95 * corrections);
  EXPECT_LT(maxErr, 0.01);
  EXPECT_LT(maxYaw, 0.3 * M_PI / 180);
  EXPECT_GT(maxOdom, 1.0);
  EXPECT_GT(crateSeen, 100);
}

}  // namespace
}  // namespace fiore::coordinator
