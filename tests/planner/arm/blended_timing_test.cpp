// Linear segments with parabolic blends: limits hold, endpoints at rest, no longer than rest to
// rest, exact trapezoid on one segment, checked blends turned into stops.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.hpp"
#include "planner/arm/arm_planner.hpp"
#include "planner/arm/blended_timing.hpp"
#include "planner/common/trapezoid.hpp"

namespace fiore::planner {
namespace {

const std::vector<std::string> kNames = {"a", "b", "c"};

BlendedTimingLimits limits() {
  BlendedTimingLimits L;
  L.maxVelocity = Eigen::Vector3d(1.2, 1.4, 1.6);
  L.maxAcceleration = Eigen::Vector3d(2.5, 3.0, 4.0);
  L.period = 0.005;
  return L;
}

Eigen::VectorXd at(const JointTrajectoryPoint& p) {
  return Eigen::Map<const Eigen::VectorXd>(p.positions.data(),
                                           static_cast<Eigen::Index>(p.positions.size()));
}

std::vector<Eigen::VectorXd> randomPath(std::mt19937& rng, int waypoints) {
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  std::vector<Eigen::VectorXd> path;
  for (int i = 0; i < waypoints; ++i)
    path.push_back(Eigen::Vector3d(u(rng), u(rng), u(rng)));
  return path;
}

double restToRestDuration(const std::vector<Eigen::VectorXd>& path, const BlendedTimingLimits& L) {
  const JointTrajectory t =
      timeParametrize(path, kNames, L.maxVelocity, L.maxAcceleration, 1.0, 1.0, L.period);
  return t.points.back().time_from_start;
}

// Velocity and acceleration limits on the samples and by finite differences of positions.
void expectWithinLimits(const JointTrajectory& t, const BlendedTimingLimits& L) {
  for (std::size_t i = 0; i < t.points.size(); ++i) {
    const auto& p = t.points[i];
    for (std::size_t j = 0; j < 3; ++j) {
      EXPECT_LE(std::abs(p.velocities[j]), L.maxVelocity[j] * (1 + 1e-9)) << i << " " << j;
      EXPECT_LE(std::abs(p.accelerations[j]), L.maxAcceleration[j] * (1 + 1e-9)) << i << " " << j;
    }
    if (i == 0) continue;
    const auto& a = t.points[i - 1];
    const double dt = p.time_from_start - a.time_from_start;
    ASSERT_GT(dt, 0) << i;
    for (std::size_t j = 0; j < 3; ++j) {
      const double fd = (p.positions[j] - a.positions[j]) / dt;
      EXPECT_LE(std::abs(fd), L.maxVelocity[j] * (1 + 1e-6)) << i << " " << j;
      // Mean velocity over the step lies between the sampled end velocities (+ accel * dt).
      EXPECT_NEAR(fd, 0.5 * (p.velocities[j] + a.velocities[j]), L.maxAcceleration[j] * dt)
          << i << " " << j;
    }
  }
}

TEST(BlendedTiming, OneSegmentIsTheSynchronizedTrapezoid) {
  const BlendedTimingLimits L = limits();
  for (double scale : {0.05, 0.4, 2.5}) {
    const std::vector<Eigen::VectorXd> path = {Eigen::Vector3d(0, 0, 0),
                                               Eigen::Vector3d(scale, -0.5 * scale, 0.2 * scale)};
    const JointTrajectory t = blendedParametrize(path, kNames, L);
    const double len[] = {scale, 0.5 * scale, 0.2 * scale};
    const double v[] = {1.2, 1.4, 1.6}, a[] = {2.5, 3.0, 4.0};
    const Trapezoid law = Trapezoid::synchronized(len, v, a);
    EXPECT_NEAR(t.points.back().time_from_start, law.duration(), 1e-9) << scale;
    // Positions follow the same normalized law.
    for (const auto& p : t.points) {
      const double s = law.s(p.time_from_start);
      EXPECT_NEAR(p.positions[0], s * scale, 1e-9) << scale << " t " << p.time_from_start;
    }
    expectWithinLimits(t, L);
  }
}

TEST(BlendedTiming, RandomPathsRespectLimitsAndBeatRestToRest) {
  std::mt19937 rng(42);
  const BlendedTimingLimits L = limits();
  for (int trial = 0; trial < 40; ++trial) {
    const auto path = randomPath(rng, 2 + trial % 7);
    const JointTrajectory t = blendedParametrize(path, kNames, L);
    ASSERT_GE(t.points.size(), 2u);
    EXPECT_TRUE(at(t.points.front()).isApprox(path.front()));
    EXPECT_LT((at(t.points.back()) - path.back()).norm(), 1e-12);
    for (double v : t.points.front().velocities)
      EXPECT_EQ(v, 0.0);
    for (double v : t.points.back().velocities)
      EXPECT_EQ(v, 0.0);
    expectWithinLimits(t, L);
    const double rr = restToRestDuration(path, L);
    EXPECT_LE(t.points.back().time_from_start, rr + 1e-9) << trial;
  }
}

TEST(BlendedTiming, CollinearWaypointsAreCrossedAtCruiseSpeed) {
  // Three waypoints on one line: no stop, the same duration as the single segment.
  const BlendedTimingLimits L = limits();
  const std::vector<Eigen::VectorXd> path = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0),
                                             Eigen::Vector3d(2, 0, 0)};
  const JointTrajectory t = blendedParametrize(path, kNames, L);
  EXPECT_NEAR(t.points.back().time_from_start, 2.0 / 1.2 + 1.2 / 2.5, 1e-9);
  EXPECT_NEAR(restToRestDuration(path, L), 2 * (1.0 / 1.2 + 1.2 / 2.5), 1e-9);
}

TEST(BlendedTiming, StopsEverywhereIsRestToRest) {
  std::mt19937 rng(7);
  const BlendedTimingLimits L = limits();
  const auto path = randomPath(rng, 6);
  const std::vector<bool> all(path.size(), true);
  const JointTrajectory t = blendedParametrize(path, kNames, L, &all);
  EXPECT_NEAR(t.points.back().time_from_start, restToRestDuration(path, L), 1e-9);
  // And the trajectory passes through every waypoint exactly.
  for (const auto& q : path) {
    double best = 1e9;
    for (const auto& p : t.points)
      best = std::min(best, (at(p) - q).norm());
    EXPECT_LT(best, 1e-12);
  }
}

// Distance of q from the polyline of the path.
double offPolyline(const std::vector<Eigen::VectorXd>& path, const Eigen::VectorXd& q) {
  double best = 1e9;
  for (std::size_t k = 1; k < path.size(); ++k) {
    const Eigen::VectorXd d = path[k] - path[k - 1];
    const double s = std::clamp((q - path[k - 1]).dot(d) / d.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (path[k - 1] + s * d - q).norm());
  }
  return best;
}

TEST(BlendedTiming, CheckedBlendsLeavingTheFreeSpaceBecomeStops) {
  std::mt19937 rng(3);
  const BlendedTimingLimits L = limits();
  const auto path = randomPath(rng, 6);
  // Everything off the validated polyline "collides": every interior blend must become a stop.
  int stops = -1;
  const JointTrajectory strict = blendedParametrizeChecked(
      path, kNames, L, [&](const Eigen::VectorXd& q) { return offPolyline(path, q) < 1e-9; }, 0.01,
      &stops);
  EXPECT_EQ(stops, 4);
  EXPECT_NEAR(strict.points.back().time_from_start, restToRestDuration(path, L), 1e-9);
  for (const auto& p : strict.points)
    EXPECT_LT(offPolyline(path, at(p)), 1e-9);
  // A free space that rejects only the shortcut at waypoint 2 (off-polyline states nearer to it
  // than to any other waypoint): only that one stops.
  auto nearest = [&](const Eigen::VectorXd& q) {
    std::size_t best = 0;
    for (std::size_t k = 1; k < path.size(); ++k)
      if ((q - path[k]).norm() < (q - path[best]).norm()) best = k;
    return best;
  };
  const JointTrajectory one = blendedParametrizeChecked(
      path, kNames, L,
      [&](const Eigen::VectorXd& q) { return nearest(q) != 2 || offPolyline(path, q) < 1e-9; },
      0.01, &stops);
  EXPECT_EQ(stops, 1);
  // Everything free: no stops, the plain blended result.
  const JointTrajectory free = blendedParametrizeChecked(
      path, kNames, L, [](const Eigen::VectorXd&) { return true; }, 0.01, &stops);
  EXPECT_EQ(stops, 0);
  EXPECT_NEAR(free.points.back().time_from_start,
              blendedParametrize(path, kNames, L).points.back().time_from_start, 1e-12);
  EXPECT_LT(free.points.back().time_from_start, one.points.back().time_from_start);
  EXPECT_LT(one.points.back().time_from_start, strict.points.back().time_from_start);
}

TEST(BlendedTiming, RejectsBadInput) {
  BlendedTimingLimits L = limits();
  const std::vector<Eigen::VectorXd> path = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)};
  EXPECT_THROW(blendedParametrize(path, {"a", "b"}, L), Error);
  std::vector<Eigen::VectorXd> nan = path;
  nan[1][0] = std::nan("");
  EXPECT_THROW(blendedParametrize(nan, kNames, L), Error);
  L.velocityScaling = 0;
  EXPECT_THROW(blendedParametrize(path, kNames, L), Error);
  L = limits();
  L.maxAcceleration[1] = -1;
  EXPECT_THROW(blendedParametrize(path, kNames, L), Error);
  L = limits();
  const std::vector<bool> wrong(5, false);
  EXPECT_THROW(blendedParametrize(path, kNames, L, &wrong), Error);
  EXPECT_THROW(blendedParametrizeChecked(
                   path, kNames, L, [](const Eigen::VectorXd&) { return true; }, 0.0),
               Error);
  // A path of one repeated point: a single point at rest.
  const JointTrajectory t =
      blendedParametrize({Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(1, 2, 3)}, kNames, L);
  ASSERT_EQ(t.points.size(), 1u);
}

}  // namespace
}  // namespace fiore::planner
