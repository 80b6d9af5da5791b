#include <gtest/gtest.h>

#include <cmath>

#include "core/error.hpp"
#include "planner/base/stops.hpp"
#include "planner/base/time_law.hpp"
#include "planner/base/tracking.hpp"
#include "planner/base/voronoi_roadmap.hpp"
#include "worlds/world.hpp"

namespace fiore::planner {
namespace {

const VoronoiRoadmap& defaultRoadmap() {
  static const auto world = worlds::generateWorld(worlds::defaultSpec()).data;
  static const VoronoiRoadmap rm(world.floorMap);
  return rm;
}

TEST(TrapezoidalProfile, ThesisNumbersAndLimits) {
  // Thesis 3.3.2: a 5 m path at 0.5 m/s takes "almost 10 s"; with the ramps T = L/V + V/A.
  const TrapezoidalProfile p(5.0, 0.5, 0.5);
  EXPECT_FALSE(p.triangular());
  EXPECT_DOUBLE_EQ(p.rampTime(), 1.0);
  EXPECT_DOUBLE_EQ(p.duration(), (5.0 * 0.5 + 0.25) / (0.5 * 0.5));  // 4.59
  EXPECT_DOUBLE_EQ(p.s(p.duration()), 5.0);
  EXPECT_DOUBLE_EQ(p.s(0.0), 0.0);
  EXPECT_DOUBLE_EQ(p.sd(p.duration()), 0.0);
  const double dt = 1e-4;
  for (double t = 0.0; t <= p.duration(); t += 0.01) {
    EXPECT_LE(p.sd(t), 0.5 + 1e-12);
    EXPECT_LE(std::abs(p.sdd(t)), 0.5 + 1e-12);
    if (t > dt && t < p.duration() - dt) {
      EXPECT_NEAR((p.s(t + dt) - p.s(t - dt)) / (2 * dt), p.sd(t), 0.5 * dt);  // s, sd consistent
      EXPECT_NEAR(p.s(t + dt) - p.s(t), dt * p.sd(t), 0.5 * 0.5 * dt * dt + 1e-12);
    }
  }
  // Continuity at the phase joints.
  for (double tj : {p.rampTime(), p.duration() - p.rampTime()}) {
    EXPECT_NEAR(p.s(tj - 1e-9), p.s(tj + 1e-9), 1e-8);
    EXPECT_NEAR(p.sd(tj - 1e-9), p.sd(tj + 1e-9), 1e-8);
  }
  // Short path: triangular, peak sqrt(L A).
  const TrapezoidalProfile q(0.1, 0.5, 0.5);
  EXPECT_TRUE(q.triangular());
  EXPECT_NEAR(q.peakSpeed(), std::sqrt(0.05), 1e-12);
  EXPECT_NEAR(q.duration(), 2 * std::sqrt(0.1 / 0.5), 1e-12);
  EXPECT_DOUBLE_EQ(q.s(q.duration()), 0.1);
  EXPECT_NEAR(q.s(0.5 * q.duration()), 0.05, 1e-12);
  EXPECT_THROW(TrapezoidalProfile(-1.0, 0.5, 0.5), Error);
  EXPECT_THROW(TrapezoidalProfile(1.0, 0.0, 0.5), Error);
  EXPECT_THROW(TrapezoidalProfile(1.0, 0.5, std::nan("")), Error);
  const TrapezoidalProfile zero(0.0, 0.5, 0.5);
  EXPECT_EQ(zero.duration(), 0.0);
}

TEST(BaseTrajectory, RespectsLimitsAndEndsExactlyOnTheGoal) {
  const auto& rm = defaultRoadmap();
  const Vec2 goal(7.5, 4.6);
  const BasePath path = rm.plan(Vec2(0, 0), goal);
  const BaseTrajectory traj(path.points);
  EXPECT_NEAR(traj.length(), path.length, 1e-9);
  const auto samples = traj.sampleUniform(0.01);
  EXPECT_DOUBLE_EQ(samples.back().t, traj.duration());
  EXPECT_EQ(samples.back().pose.position(), goal);
  EXPECT_EQ(samples.front().pose.position(), Vec2(0, 0));
  for (std::size_t k = 0; k < samples.size(); ++k) {
    EXPECT_LE(samples[k].velocity.norm(), 0.5 + 1e-9);
    EXPECT_EQ(samples[k].pose.theta, 0.0);  // held along the aisle
    if (k > 0) {
      const double dv = samples[k].sd - samples[k - 1].sd;
      EXPECT_LE(std::abs(dv) / (samples[k].t - samples[k - 1].t), 0.5 + 1e-6);
      // Position advances by the arc length travelled (no jumps).
      EXPECT_LE((samples[k].pose.position() - samples[k - 1].pose.position()).norm(),
                samples[k].s - samples[k - 1].s + 1e-9);
    }
  }
  EXPECT_TRUE(traj.cornerLimited());
  EXPECT_LE(traj.peakLateralAcceleration(), 0.5 + 1e-9);
  TimeLawOptions plain;
  plain.limitCorners = false;
  const BaseTrajectory thesis(path.points, plain);
  EXPECT_GT(thesis.peakLateralAcceleration(), 0.5) << "the bare trapezoid overshoots at corners";
  EXPECT_LT(thesis.duration(), traj.duration());
  // A straight path keeps the analytic trapezoid exactly.
  const BaseTrajectory straight({{0, 0}, {2.5, 0}, {5, 0}});
  EXPECT_FALSE(straight.cornerLimited());
  EXPECT_DOUBLE_EQ(straight.duration(), 11.0);

  TimeLawOptions tangent;
  tangent.heading = HeadingMode::kTangent;
  const BaseTrajectory t2({{0, 0}, {1, 0}, {1, 1}}, tangent);
  EXPECT_NEAR(t2.sample(0.1).pose.theta, 0.0, 1e-12);
  EXPECT_NEAR(t2.sample(t2.duration()).pose.theta, M_PI / 2, 1e-12);
  EXPECT_NEAR(t2.sample(0.5 * t2.duration()).pose.theta, M_PI / 4, 1e-9);  // blends through
  EXPECT_THROW(BaseTrajectory({}), Error);
  EXPECT_THROW(BaseTrajectory({{0, 0}, {std::nan(""), 1}}), Error);
}

TEST(Tracking, HolonomicLawConvergesFromAnOffset) {
  const BaseTrajectory traj({{0.5, 2.3}, {6.5, 2.3}});
  TrackingOptions o;
  SimulationOptions so;
  so.X_MapStart = {0.4, 2.45, 0.15};  // 10 cm behind, 15 cm to the side, 8.6 degrees off
  const SimulationResult r = simulateTracking(traj, o, so);
  EXPECT_LT(r.finalPositionError, 0.01);
  EXPECT_LT(r.finalHeadingError, 0.01);
  // Within 3 s of the start the error is below 1 cm (gains 2 1/s: e^-6 of 18 cm).
  for (std::size_t k = 0; k < r.t.size(); ++k)
    if (r.t[k] > 3.0) {
      EXPECT_LT(r.positionError[k], 0.01) << "t = " << r.t[k];
    }
  EXPECT_LE(r.maxSpeed, o.limits.maxSpeed + 1e-9);
  EXPECT_LE(r.maxYawRate, o.limits.maxYawRate + 1e-9);
  EXPECT_LE(r.maxWheelSpeed, o.limits.maxSpeed / o.mecanum.wheelRadius + 1e-9);
}

TEST(Tracking, HolonomicLawOnAPlannedPathWithSlip) {
  const auto& rm = defaultRoadmap();
  const BasePath path = rm.plan(Vec2(0, 0), Vec2(7.5, 4.6));
  const BaseTrajectory traj(path.points);
  SimulationOptions so;
  so.X_MapStart = {0.05, -0.05, -0.05};
  so.wheelSlip = 0.05;
  const SimulationResult r = simulateTracking(traj, {}, so);
  EXPECT_LT(r.finalPositionError, 0.01);
  double worst = 0;
  for (std::size_t k = 0; k < r.t.size(); ++k)
    if (r.t[k] > 3.0) worst = std::max(worst, r.positionError[k]);
  EXPECT_LT(worst, 0.05) << "tracking error along the path";
  // The driven poses keep the footprint clear of obstacles.
  for (const auto& X : r.poses)
    EXPECT_GT(rm.footprintClearance(X), 0.0);
}

TEST(Tracking, ThesisLawConvergesOnATangentTrajectory) {
  TimeLawOptions tl;
  tl.heading = HeadingMode::kTangent;
  const BaseTrajectory traj({{0, 0}, {3, 0}, {3.5, 0.2}, {6, 1.5}}, tl);
  TrackingOptions o;
  o.law = TrackingLaw::kThesis;
  SimulationOptions so;
  so.X_MapStart = {-0.1, 0.1, 0.2};
  so.settleTime = 5.0;
  const SimulationResult r = simulateTracking(traj, o, so);
  EXPECT_LT(r.finalPositionError, 0.01);
  EXPECT_LE(r.maxSpeed, o.limits.maxSpeed + 1e-9);
  EXPECT_LE(r.maxYawRate, o.limits.maxYawRate + 1e-9);
}

TEST(Tracking, LateralApproachDrivesAllWheelsAtOneSpeed) {
  // Thesis Fig. 3.11: a pure sideways translation turns every wheel at the same rate.
  const auto world = worlds::generateWorld(worlds::defaultSpec()).data;
  const auto a = lateralApproach(world.floorMap, {}, {4.0, -0.045, 0.0}, +1);
  std::vector<Vec2> pts;
  for (const auto& X : a.approach)
    pts.push_back(X.position());
  const BaseTrajectory traj(pts);
  const auto ref = traj.sample(0.5 * traj.duration());
  const TrackingCommand c = trackingControl(ref, ref.pose, ref.velocity);
  EXPECT_NEAR(c.twist.vx, 0.0, 1e-12);
  EXPECT_GT(c.twist.vy, 0.0);
  const double w = std::abs(c.wheels[0]);
  for (double x : c.wheels)
    EXPECT_NEAR(std::abs(x), w, 1e-12);
  EXPECT_LT(c.wheels[0], 0.0);  // FL and RR backwards, FR and RL forwards (eq. 3.5, +y)
  EXPECT_GT(c.wheels[1], 0.0);
  EXPECT_GT(c.wheels[2], 0.0);
  EXPECT_LT(c.wheels[3], 0.0);
  const SimulationResult r = simulateTracking(traj, {}, {0.01, 2.0, a.X_MapStop, 0.0});
  EXPECT_LT(r.finalPositionError, 0.005);
  EXPECT_NEAR(r.poses.back().y, a.X_MapApproach.y, 0.005);
}

TEST(Tracking, SaturatesButKeepsDirection) {
  TrajectorySample ref;
  ref.pose = {5.0, 5.0, 0.0};
  TrackingOptions o;
  const auto c = trackingControl(ref, {0, 0, 0.0}, Vec2::Zero(), o);
  EXPECT_TRUE(c.saturated);
  EXPECT_NEAR(std::hypot(c.twist.vx, c.twist.vy), 0.0 + std::min(0.8, 0.8), 0.8);
  EXPECT_NEAR(c.twist.vx, c.twist.vy, 1e-12);
  for (double w : c.wheels)
    EXPECT_LE(std::abs(w), 8.0 + 1e-9);
  const auto back = robots::mecanumForward(o.mecanum, c.wheels);
  EXPECT_NEAR(back.vx, c.twist.vx, 1e-12);
  EXPECT_NEAR(back.vy, c.twist.vy, 1e-12);
  EXPECT_THROW(trackingControl(ref, {std::nan(""), 0, 0}, Vec2::Zero(), o), Error);
}

}  // namespace
}  // namespace fiore::planner
