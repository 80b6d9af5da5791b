// The shared 1-D trapezoid (planner/common/trapezoid.hpp): thesis 4.58-4.61, the triangle case,
// stretched and synchronized laws.

#include <gtest/gtest.h>

#include <cmath>

#include "planner/common/trapezoid.hpp"

namespace fiore::planner {
namespace {

void expectConsistent(const Trapezoid& law, double vmax, double amax) {
  const double dt = 1e-5;
  for (double t = 0; t <= law.duration(); t += law.duration() / 997) {
    double s, sd, sdd;
    law.sample(t, s, sd, sdd);
    EXPECT_EQ(s, law.s(t));
    EXPECT_LE(sd, vmax + 1e-12);
    EXPECT_LE(std::abs(sdd), amax + 1e-12);
    EXPECT_GE(s, -1e-15);
    EXPECT_LE(s, law.length() + 1e-15);
    if (t > dt && t < law.duration() - dt) {
      EXPECT_NEAR((law.s(t + dt) - law.s(t - dt)) / (2 * dt), sd, amax * dt);
    }
  }
  EXPECT_DOUBLE_EQ(law.s(law.duration()), law.length());
  EXPECT_EQ(law.sd(law.duration()), 0.0);
}

TEST(Trapezoid, ThesisFormulas) {
  const double l = 0.35, V = 0.5, A = 1.0;  // an approach: l > V^2 / A = 0.25
  const auto law = Trapezoid::fastest(l, V, A);
  EXPECT_FALSE(law.triangular());
  EXPECT_DOUBLE_EQ(law.rampTime(), V / A);                      // 4.58
  EXPECT_DOUBLE_EQ(law.duration(), (l * A + V * V) / (A * V));  // 4.59
  const double T = law.duration(), Ts = law.rampTime();
  EXPECT_NEAR(law.s(0.3), A * 0.09 / 2, 1e-15);                           // 4.60, first piece
  EXPECT_NEAR(law.s(0.6), V * 0.6 - V * V / (2 * A), 1e-15);              // cruise
  EXPECT_NEAR(law.s(T - 0.1), -A * 0.01 / 2 + V * T - V * V / A, 1e-15);  // thesis' last piece
  EXPECT_NEAR(law.sd(0.3), A * 0.3, 1e-15);                               // 4.61
  EXPECT_NEAR(law.sd(0.6), V, 1e-15);
  EXPECT_NEAR(law.sd(T - 0.1), -A * (T - 0.1 - T), 1e-15);
  EXPECT_EQ(law.sdd(0.5 * Ts), A);
  EXPECT_EQ(law.sdd(0.5 * T), 0.0);
  EXPECT_EQ(law.sdd(T - 0.5 * Ts), -A);
  expectConsistent(law, V, A);
}

TEST(Trapezoid, TriangleStretchAndZero) {
  const auto tri = Trapezoid::fastest(0.1, 0.5, 1.0);
  EXPECT_TRUE(tri.triangular());
  EXPECT_NEAR(tri.peakVelocity(), std::sqrt(0.1), 1e-15);
  EXPECT_NEAR(tri.duration(), 2 * std::sqrt(0.1), 1e-15);
  expectConsistent(tri, 0.5, 1.0);
  const auto slow = Trapezoid::withDuration(0.3, 1.0, 2.0);
  EXPECT_DOUBLE_EQ(slow.duration(), 2.0);
  EXPECT_NEAR(slow.s(1.0), 0.15, 1e-12);
  expectConsistent(slow, slow.peakVelocity(), 1.0);
  // Too short a duration is raised to the acceleration limit (a triangle at A).
  const auto raised = Trapezoid::withDuration(0.3, 1.0, 0.1);
  EXPECT_NEAR(raised.duration(), 2 * std::sqrt(0.3), 1e-12);
  EXPECT_NEAR(raised.s(raised.duration()), 0.3, 1e-12);
  const Trapezoid zero = Trapezoid::fastest(0.0, 1.0, 1.0);
  EXPECT_EQ(zero.duration(), 0.0);
  EXPECT_EQ(zero.s(1.0), 0.0);
  EXPECT_EQ(Trapezoid::fastest(-1.0, 1.0, 1.0).length(), 0.0);
}

TEST(Trapezoid, SynchronizedSegment) {
  // Joint 0 moves 1.0 rad (1 rad/s, 2 rad/s^2), joint 1 moves -0.2 rad (0.1 rad/s, 5 rad/s^2),
  // joint 2 stands still: joint 1 bounds the speed, joint 0 the acceleration.
  const double len[3] = {1.0, -0.2, 0.0}, v[3] = {1.0, 0.1, 1e-9}, a[3] = {2.0, 5.0, 1e-9};
  const auto law = Trapezoid::synchronized(len, v, a);
  EXPECT_DOUBLE_EQ(law.length(), 1.0);
  EXPECT_DOUBLE_EQ(law.peakVelocity(), 0.5);
  EXPECT_DOUBLE_EQ(law.acceleration(), 2.0);
  for (double t = 0; t <= law.duration(); t += 0.01) {
    for (int j = 0; j < 3; ++j) {
      EXPECT_LE(std::abs(len[j]) * law.sd(t), v[j] + 1e-12);
      EXPECT_LE(std::abs(len[j]) * std::abs(law.sdd(t)), a[j] + 1e-12);
    }
  }
  const double none[2] = {0.0, 0.0}, one[2] = {1.0, 1.0};
  EXPECT_EQ(Trapezoid::synchronized(none, one, one).duration(), 0.0);
}

}  // namespace
}  // namespace fiore::planner
