// The EKF's motion model on SE(2): composition against homogeneous matrices, Jacobians against
// central finite differences, the noise model's growth with travel.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "coordinator/localization/localizer.hpp"
#include "coordinator/localization/motion_model.hpp"

namespace fiore::coordinator {
namespace {

Eigen::Matrix3d homogeneous(const Pose2D& p) {
  Eigen::Matrix3d T;
  T << std::cos(p.yaw), -std::sin(p.yaw), p.x, std::sin(p.yaw), std::cos(p.yaw), p.y, 0, 0, 1;
  return T;
}

Pose2D fromHomogeneous(const Eigen::Matrix3d& T) {
  return {T(0, 2), T(1, 2), std::atan2(T(1, 0), T(0, 0))};
}

Pose2D randomPose(std::mt19937_64& rng, double t) {
  std::uniform_real_distribution<double> u(-1, 1);
  return {t * u(rng), t * u(rng), M_PI * u(rng)};
}

TEST(MotionModel, ComposeMatchesHomogeneousMatrices) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 200; ++i) {
    const Pose2D a = randomPose(rng, 20), b = randomPose(rng, 3);
    const Pose2D c = compose(a, b), ref = fromHomogeneous(homogeneous(a) * homogeneous(b));
    EXPECT_NEAR(c.x, ref.x, 1e-12);
    EXPECT_NEAR(c.y, ref.y, 1e-12);
    EXPECT_NEAR(wrapAngle(c.yaw - ref.yaw), 0.0, 1e-12);
    const Pose2D back = compose(a, between(a, c));
    EXPECT_NEAR(back.x, c.x, 1e-9);
    EXPECT_NEAR(back.y, c.y, 1e-9);
    EXPECT_NEAR(wrapAngle(back.yaw - c.yaw), 0.0, 1e-12);
    const Pose2D id = compose(a, inverse(a));
    EXPECT_NEAR(std::hypot(id.x, id.y), 0.0, 1e-9);
    EXPECT_NEAR(id.yaw, 0.0, 1e-12);
  }
}

TEST(MotionModel, WrapAngleRange) {
  EXPECT_DOUBLE_EQ(wrapAngle(M_PI), M_PI);
  EXPECT_DOUBLE_EQ(wrapAngle(-M_PI), M_PI);
  EXPECT_NEAR(wrapAngle(3 * M_PI + 0.1), -M_PI + 0.1, 1e-12);
  EXPECT_NEAR(wrapAngle(-0.2), -0.2, 1e-15);
}

TEST(MotionModel, JacobiansMatchFiniteDifferences) {
  std::mt19937_64 rng(11);
  const double h = 1e-6;
  for (int i = 0; i < 100; ++i) {
    const Pose2D x = randomPose(rng, 10), u = randomPose(rng, 0.5);
    Eigen::Matrix3d F, G;
    motionModel(x, u, &F, &G);
    auto vec = [](const Pose2D& p) { return Eigen::Vector3d(p.x, p.y, p.yaw); };
    auto pose = [](const Eigen::Vector3d& v) { return Pose2D{v.x(), v.y(), v.z()}; };
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d e = Eigen::Vector3d::Zero();
      e(k) = h;
      for (int which = 0; which < 2; ++which) {
        const Pose2D p1 =
            which == 0 ? motionModel(pose(vec(x) + e), u) : motionModel(x, pose(vec(u) + e));
        const Pose2D p0 =
            which == 0 ? motionModel(pose(vec(x) - e), u) : motionModel(x, pose(vec(u) - e));
        Eigen::Vector3d d = vec(p1) - vec(p0);
        d.z() = wrapAngle(d.z());
        const Eigen::Vector3d col = d / (2 * h);
        const Eigen::Matrix3d& J = which == 0 ? F : G;
        EXPECT_LT((col - J.col(k)).norm(), 1e-7) << "which " << which << " column " << k;
      }
    }
  }
}

TEST(MotionModel, NoiseGrowsLinearlyWithTravelNotWithCallRate) {
  LocalizerOptions o;
  // One step of 1 m versus ten steps of 0.1 m along a straight line: same covariance.
  Eigen::Matrix3d P1 = Eigen::Matrix3d::Zero(), P10 = Eigen::Matrix3d::Zero();
  Pose2D x1, x10;
  {
    Eigen::Matrix3d F, G;
    const Pose2D u{1.0, 0, 0};
    x1 = motionModel(x1, u, &F, &G);
    P1 = F * P1 * F.transpose() + G * incrementNoise(u, o) * G.transpose();
  }
  for (int i = 0; i < 10; ++i) {
    Eigen::Matrix3d F, G;
    const Pose2D u{0.1, 0, 0};
    x10 = motionModel(x10, u, &F, &G);
    P10 = F * P10 * F.transpose() + G * incrementNoise(u, o) * G.transpose();
  }
  EXPECT_NEAR(P1(0, 0), o.translationSigmaPerMetre * o.translationSigmaPerMetre, 1e-15);
  EXPECT_NEAR(P10(0, 0), P1(0, 0), 1e-12);
  EXPECT_NEAR(P10(2, 2), P1(2, 2), 1e-12);
  // Lateral variance grows faster in the fine steps: yaw uncertainty couples into y (F's
  // off-diagonal), which one coarse step cannot show.
  EXPECT_GT(P10(1, 1), P1(1, 1));
  // Pure rotation: translation variance from the per-radian term only.
  const Eigen::Matrix3d Q = incrementNoise(Pose2D{0, 0, -0.5}, o);
  EXPECT_NEAR(Q(2, 2), 0.5 * o.yawSigmaPerRadian * o.yawSigmaPerRadian, 1e-15);
  EXPECT_NEAR(Q(0, 0), 0.5 * o.translationSigmaPerRadian * o.translationSigmaPerRadian, 1e-15);
  EXPECT_EQ(incrementNoise(Pose2D{}, o), Eigen::Matrix3d::Zero());
}

}  // namespace
}  // namespace fiore::coordinator
