// World construction, free fall, determinism and loading errors.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "core/error.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {
namespace {

using testing::robotDescription;
using testing::smallWorld;

TEST(TwinWorld, BuildsEveryFlowerAndStartsAtHome) {
  Twin twin(robotDescription(), smallWorld());
  EXPECT_EQ(twin.flowers().size(), smallWorld().data.truth.flowers.size());
  EXPECT_GT(twin.flowers().size(), 0u);
  EXPECT_NEAR(twin.options().timeStep, 1.0 / 240.0, 1e-15);
  // Flower poses match the ground truth (the generator's flower link origin = centre).
  for (const auto& ft : smallWorld().data.truth.flowers) {
    const int i = twin.flowerIndex(ft.id);
    ASSERT_GE(i, 0);
    EXPECT_LT((twin.flowers()[i].X_Map_Flower.translation() - ft.center).norm(), 1e-5) << ft.id;
    EXPECT_LT((twin.flowers()[i].X_Map_Peduncle.translation() - ft.peduncleStart).norm(), 1e-5);
  }
  // The arm holds its home pose against gravity without self-collision kicks.
  const robots::Joints6 q0 = twin.armPositions();
  twin.advance(1.0);
  EXPECT_LT((twin.armPositions() - q0).cwiseAbs().maxCoeff(), 2e-3);
  EXPECT_EQ(twin.stepCount(), 240);
}

TEST(TwinWorld, FreeFallMatchesClosedForm) {
  Twin twin(robotDescription(), smallWorld());
  const auto& f0 = smallWorld().data.truth.flowers.front();
  const int i = twin.flowerIndex(f0.id);
  const double z0 = twin.flowers()[i].X_Map_Peduncle.translation().z();
  twin.releaseFlower(f0.id);
  const double g = 9.81, dt = twin.options().timeStep;
  // 0.15 s: an 11 cm drop, clear of anything below the flower band.
  for (int n = 1; n <= 36; ++n) {
    twin.step();
    const double t = n * dt;
    const double z = twin.flowers()[i].X_Map_Peduncle.translation().z();
    // Bullet integrates semi-implicitly: z_n = z0 - g dt^2 n(n+1)/2, i.e. the closed form
    // minus g dt t / 2; float positions add ~1e-6.
    EXPECT_NEAR(z, z0 - 0.5 * g * t * t, 0.5 * g * dt * t + 2e-5) << "t = " << t;
    EXPECT_NEAR(z, z0 - 0.5 * g * dt * dt * n * (n + 1), 2e-5) << "t = " << t;
  }
  EXPECT_EQ(twin.flowers()[i].status, FlowerStatus::kFree);
}

// Runs a fixed command script and returns a fingerprint of the whole state.
std::vector<double> scriptedRun(std::uint64_t seed) {
  TwinOptions o;
  o.seed = seed;
  o.base.wheelSlip = 0.02;
  o.base.wheelNoise = 0.05;
  o.base.encoderNoise = 0.02;
  Twin twin(robotDescription(), smallWorld(), o);
  twin.commandTwist({0.3, 0.1, 0.2});
  robots::Joints6 q = twin.armPositions();
  q[0] += 0.4;
  q[1] -= 0.2;
  twin.commandArmPositions(q);
  twin.releaseFlower(smallWorld().data.truth.flowers.back().id);
  twin.advance(1.5);
  twin.commandGripper(0.0, 10.0);
  twin.advance(0.5);
  std::vector<double> out;
  const auto p = twin.basePose();
  out.insert(out.end(), {p.x, p.y, p.yaw});
  const auto od = twin.odometry().pose;
  out.insert(out.end(), {od.x, od.y, od.yaw});
  for (int k = 0; k < 6; ++k)
    out.push_back(twin.armPositions()[k]);
  for (const auto& f : twin.flowers())
    for (int k = 0; k < 3; ++k)
      out.push_back(f.X_Map_Flower.translation()[k]);
  const auto scan = twin.laserScan();
  for (float r : scan.ranges)
    out.push_back(r);
  return out;
}

TEST(TwinWorld, DeterministicUnderSeed) {
  const auto a = scriptedRun(11), b = scriptedRun(11), c = scriptedRun(12);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i)
    EXPECT_EQ(std::memcmp(&a[i], &b[i], sizeof(double)), 0) << "entry " << i;
  EXPECT_NE(a, c);  // the noise is really seeded
}

TEST(TwinWorld, LoadingErrorsAreSpecific) {
  robots::RobotDescription r = robotDescription();
  r.model.links[r.model.linkIndex("arm_link_3")].inertial.reset();
  try {
    Twin twin(r, smallWorld());
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kMissingInertial);
    EXPECT_NE(std::string(e.what()).find("arm_link_3"), std::string::npos);
  }
  robots::RobotDescription r2 = robotDescription();
  r2.model.links[r2.model.linkIndex("arm_link_2")].inertial->mass = -1.0;
  try {
    Twin twin(r2, smallWorld());
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidInertial);
  }
  TwinOptions bad;
  bad.timeStep = 0.0;
  EXPECT_THROW(Twin(robotDescription(), smallWorld(), bad), Error);
  worlds::LoadedWorld w = smallWorld();
  w.data.truth.flowers.front().link = "no_such_link";
  try {
    Twin twin(robotDescription(), w);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kUnknownLink);
  }
}

}  // namespace
}  // namespace fiore::twin
