// ZYZ Euler angles and Mecanum platform kinematics.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "robots/kinematics/euler_zyz.hpp"
#include "robots/kinematics/mecanum.hpp"

namespace fiore::robots {
namespace {

TEST(EulerZyz, MatchesDefinitionEntries) {
  // Independent of Eigen's composition: the entries of Rz(phi) Ry(theta) Rz(psi) multiplied out
  // (A.1 as printed has wrong signs in r12, r21, r22).
  const double f = 0.3, t = 1.1, p = -0.7;
  const Mat3 R = rotationFromZyz({f, t, p});
  const double cf = std::cos(f), sf = std::sin(f), ct = std::cos(t), st = std::sin(t);
  const double cp = std::cos(p), sp = std::sin(p);
  Mat3 E;
  E << cf * ct * cp - sf * sp, -cf * ct * sp - sf * cp, cf * st,  //
      sf * ct * cp + cf * sp, -sf * ct * sp + cf * cp, sf * st,   //
      -st * cp, st * sp, ct;
  EXPECT_LT((R - E).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(EulerZyz, RoundTripsBothBranches) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<> ang(-M_PI, M_PI), th(0.0, M_PI);
  for (int k = 0; k < 5000; ++k) {
    const Zyz a{ang(rng), th(rng), ang(rng)};
    const Mat3 R = rotationFromZyz(a);
    const Zyz pos = zyzFromRotation(R, true), neg = zyzFromRotation(R, false);
    EXPECT_GE(pos.theta, 0.0);
    EXPECT_LE(neg.theta, 0.0);
    EXPECT_LT((rotationFromZyz(pos) - R).norm(), 1e-12);
    EXPECT_LT((rotationFromZyz(neg) - R).norm(), 1e-12);
    if (a.theta > 1e-3 && a.theta < M_PI - 1e-3) {
      EXPECT_NEAR(pos.phi, a.phi, 1e-9);
      EXPECT_NEAR(pos.theta, a.theta, 1e-9);
      EXPECT_NEAR(pos.psi, a.psi, 1e-9);
      EXPECT_NEAR(neg.theta, -a.theta, 1e-9);
    }
  }
}

TEST(EulerZyz, SingularThetaZeroAndPi) {
  for (double theta : {0.0, M_PI}) {
    for (double phi : {-2.0, 0.4, 3.0}) {
      const Mat3 R = rotationFromZyz({phi, theta, 0.9});
      for (bool positive : {true, false}) {
        const Zyz z = zyzFromRotation(R, positive);
        EXPECT_EQ(z.psi, 0.0);
        EXPECT_NEAR(std::abs(z.theta), theta, 1e-12);
        EXPECT_LT((rotationFromZyz(z) - R).norm(), 1e-12) << theta << " " << phi;
      }
    }
  }
}

TEST(EulerZyz, NearSingularRoundTripStaysExact) {
  for (double theta : {1e-13, 1e-11, 1e-9, 1e-7, 1e-5, M_PI - 1e-11, M_PI - 1e-7}) {
    const Mat3 R = rotationFromZyz({0.7, theta, -2.1});
    for (bool positive : {true, false}) {
      EXPECT_LT((rotationFromZyz(zyzFromRotation(R, positive)) - R).norm(), 1e-12) << theta;
    }
  }
}

TEST(EulerZyz, RateMatrixMatchesFiniteDifference) {
  const Zyz a{0.4, 0.9, -1.3};
  const Eigen::Vector3d rates(0.3, -0.5, 0.8);
  const double h = 1e-6;
  const Zyz ap{a.phi + h * rates[0], a.theta + h * rates[1], a.psi + h * rates[2]};
  const Zyz am{a.phi - h * rates[0], a.theta - h * rates[1], a.psi - h * rates[2]};
  const Eigen::AngleAxisd d(Mat3(rotationFromZyz(ap) * rotationFromZyz(am).transpose()));
  const Vec3 omega = d.angle() * d.axis() / (2 * h);
  EXPECT_LT((zyzRateToAngularVelocity(a) * rates - omega).norm(), 1e-8);
}

TEST(Mecanum, ForwardOfInverseIsIdentity) {
  const MecanumParameters p;
  std::mt19937 rng(8);
  std::uniform_real_distribution<> v(-0.8, 0.8), w(-1.0, 1.0);
  for (int k = 0; k < 1000; ++k) {
    const BaseTwist t{v(rng), v(rng), w(rng)};
    const BaseTwist back = mecanumForward(p, mecanumInverse(p, t));
    EXPECT_NEAR(back.vx, t.vx, 1e-12);
    EXPECT_NEAR(back.vy, t.vy, 1e-12);
    EXPECT_NEAR(back.wz, t.wz, 1e-12);
  }
}

TEST(Mecanum, AgreesWithRollerContactModel) {
  // Independent model: a roller spins freely about its axis g, so the wheel fixes only the
  // contact velocity along g: (v + w x r_i) . g = omega_i R (x . g).
  const MecanumParameters p;
  const double lx = p.halfWheelbase, ly = p.halfTrack;
  const std::array<Vec2, 4> pos{Vec2(lx, ly), Vec2(lx, -ly), Vec2(-lx, ly), Vec2(-lx, -ly)};
  const std::array<Vec2, 4> g{Vec2(1, -1), Vec2(1, 1), Vec2(1, 1), Vec2(1, -1)};
  const BaseTwist t{0.31, -0.17, 0.6};
  const WheelSpeeds w = mecanumInverse(p, t);
  for (int i = 0; i < 4; ++i) {
    const Vec2 vc(t.vx - t.wz * pos[i].y(), t.vy + t.wz * pos[i].x());
    const Vec2 gi = g[i].normalized();
    EXPECT_NEAR(w[i], vc.dot(gi) / (p.wheelRadius * gi.x()), 1e-12) << i;
  }
}

TEST(Mecanum, PureLateralMoveAsThesisFig311) {
  const MecanumParameters p;
  const WheelSpeeds w = mecanumInverse(p, {0.0, 0.3, 0.0});  // approach a bed on the left
  const double m = 0.3 / p.wheelRadius;
  EXPECT_NEAR(std::abs(w[0]), m, 1e-12);
  for (int i = 1; i < 4; ++i)
    EXPECT_NEAR(std::abs(w[i]), std::abs(w[0]), 1e-12);
  EXPECT_LT(w[0], 0.0);             // FL backwards
  EXPECT_NEAR(w[3], w[0], 1e-12);   // RR with FL
  EXPECT_NEAR(w[1], -w[0], 1e-12);  // FR opposite
  EXPECT_NEAR(w[2], -w[0], 1e-12);  // RL with FR
  const BaseTwist t = mecanumForward(p, w);
  EXPECT_NEAR(t.vx, 0.0, 1e-12);
  EXPECT_NEAR(t.wz, 0.0, 1e-12);
  // Pure yaw: left wheels back, right wheels forward, lever arm lx + ly.
  const WheelSpeeds y = mecanumInverse(p, {0.0, 0.0, 1.0});
  EXPECT_NEAR(y[1], (p.halfWheelbase + p.halfTrack) / p.wheelRadius, 1e-12);
  EXPECT_LT(y[0], 0.0);
  EXPECT_LT(y[2], 0.0);
  EXPECT_GT(y[3], 0.0);
}

}  // namespace
}  // namespace fiore::robots
