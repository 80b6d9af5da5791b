// Arm kinematics against independent formulas, finite differences and round trips.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.hpp"
#include "robots/kinematics/arm_kinematics.hpp"
#include "robots/kinematics/euler_zyz.hpp"

namespace fiore::robots {
namespace {

ArmParameters fioreParams() {
  ArmParameters p;  // the limits of robots/fiore_mm.urdf (checked there by the description test)
  p.limits.lower << -3.05, -2.25, M_PI / 2 - 2.6, -3.05, -2.2, -6.2;
  p.limits.upper << 3.05, 2.25, M_PI / 2 + 2.6, 3.05, 2.2, 6.2;
  return p;
}

Joints6 randomWithin(std::mt19937& rng, const ArmJointLimits& L) {
  Joints6 q;
  for (int i = 0; i < 6; ++i)
    q[i] = std::uniform_real_distribution<>(L.lower[i], L.upper[i])(rng);
  return q;
}

Joints6 randomAngles(std::mt19937& rng) {
  Joints6 q;
  for (int i = 0; i < 6; ++i)
    q[i] = std::uniform_real_distribution<>(-M_PI, M_PI)(rng);
  return q;
}

double angleBetween(const Mat3& A, const Mat3& B) {
  return Eigen::AngleAxisd(Mat3(A.transpose() * B)).angle();
}

double wrapPi(double a) {
  return std::remainder(a, 2 * M_PI);
}

bool sameAngles(const Joints6& a, const Joints6& b, double tol) {
  for (int i = 0; i < 6; ++i) {
    if (std::abs(wrapPi(a[i] - b[i])) > tol) return false;
  }
  return true;
}

// Thesis eqs. 4.3-4.6, multiplied out by hand from Table 4.1. The printed n_z carries c23 s5 s6
// (correct: c23 s5 c6) and the printed s_6 swaps s6/c6 throughout; the corrected forms are used.
// (Eq. 4.28 also misprints the (2,1) entry s4c5c6 - c4s6: it is s4c5c6 + c4s6.)
Pose thesisClosedForm(const ArmParameters& P, const Joints6& q) {
  const double c1 = std::cos(q[0]), s1 = std::sin(q[0]), c2 = std::cos(q[1]), s2 = std::sin(q[1]);
  const double c23 = std::cos(q[1] + q[2]), s23 = std::sin(q[1] + q[2]);
  const double c4 = std::cos(q[3]), s4 = std::sin(q[3]), c5 = std::cos(q[4]), s5 = std::sin(q[4]);
  const double c6 = std::cos(q[5]), s6 = std::sin(q[5]);
  Vec3 n, s, a, p;
  n << c1 * (c23 * (c4 * c5 * c6 - s4 * s6) - s23 * s5 * c6) + s1 * (s4 * c5 * c6 + c4 * s6),
      s1 * (c23 * (c4 * c5 * c6 - s4 * s6) - s23 * s5 * c6) - c1 * (s4 * c5 * c6 + c4 * s6),
      s23 * (c4 * c5 * c6 - s4 * s6) + c23 * s5 * c6;
  s << c1 * (-c23 * (c4 * c5 * s6 + s4 * c6) + s23 * s5 * s6) + s1 * (-s4 * c5 * s6 + c4 * c6),
      s1 * (-c23 * (c4 * c5 * s6 + s4 * c6) + s23 * s5 * s6) - c1 * (-s4 * c5 * s6 + c4 * c6),
      -s23 * (c4 * c5 * s6 + s4 * c6) - c23 * s5 * s6;
  a << c1 * (c23 * c4 * s5 + s23 * c5) + s1 * s4 * s5,
      s1 * (c23 * c4 * s5 + s23 * c5) - c1 * s4 * s5, s23 * c4 * s5 - c23 * c5;
  p << P.a2 * c1 * c2 + P.d4 * c1 * s23 + P.d6 * a.x(),
      P.a2 * s1 * c2 + P.d4 * s1 * s23 + P.d6 * a.y(), P.a2 * s2 - P.d4 * c23 + P.d6 * a.z();
  Pose X = Pose::Identity();
  X.linear().col(0) = n;
  X.linear().col(1) = s;
  X.linear().col(2) = a;
  X.translation() = p;
  return X;
}

TEST(ArmKinematics, DhMatchesThesisClosedForm) {
  const ArmKinematics kin(fioreParams());
  std::mt19937 rng(1);
  for (int k = 0; k < 2000; ++k) {
    const Joints6 q = randomAngles(rng);
    const Pose A = kin.forward(q), B = thesisClosedForm(kin.parameters(), q);
    ASSERT_LT((A.matrix() - B.matrix()).cwiseAbs().maxCoeff(), 1e-12) << q.transpose();
  }
}

TEST(ArmKinematics, FramesChainAndZeroPose) {
  const ArmKinematics kin;
  const auto T = kin.frames(Joints6::Zero());
  EXPECT_TRUE(T[0].isApprox(Pose::Identity()));
  // q = 0: upper arm forward along x0, forearm hanging down, tool pointing down.
  EXPECT_NEAR((T[6].translation() - Vec3(0.40, 0.0, -0.55)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((T[6].linear().col(2) - Vec3(0, 0, -1)).norm(), 0.0, 1e-12);
  EXPECT_TRUE(T[6].isApprox(kin.forward(Joints6::Zero())));
}

TEST(ArmKinematics, IkRoundTripEverySolutionWithinLimits) {
  const ArmKinematics kin(fioreParams());
  std::mt19937 rng(2);
  int total = 0;
  for (int k = 0; k < 3000; ++k) {
    const Joints6 q = randomWithin(rng, kin.parameters().limits);
    const Pose X = kin.forward(q);
    IkQuery query;
    query.seed = q;
    const auto sols = kin.inverse(X, query);
    ASSERT_FALSE(sols.empty()) << q.transpose() << ": " << kin.explainNoSolution(X, query);
    // Nearest first: the configuration that produced the pose comes back first (or a wrist
    // singular twin of it).
    EXPECT_LT((sols.front().q - q).norm(), 1e-6) << q.transpose();
    for (const auto& s : sols) {
      ASSERT_TRUE(s.q.allFinite());
      EXPECT_TRUE(kin.withinLimits(s.q));
      const Pose Y = kin.forward(s.q);
      EXPECT_LT((Y.translation() - X.translation()).norm(), 1e-9);
      EXPECT_LT(angleBetween(Y.linear(), X.linear()), 1e-9);
      ++total;
    }
    for (size_t i = 1; i < sols.size(); ++i) {
      EXPECT_LE((sols[i - 1].q - q).norm(), (sols[i].q - q).norm() + 1e-12);
    }
  }
  EXPECT_GT(total, 3000);
}

TEST(ArmKinematics, EightDistinctSolutionsAtGenericPoses) {
  const ArmKinematics kin(fioreParams());
  std::mt19937 rng(3);
  IkQuery all;
  all.filterLimits = false;
  int tested = 0;
  while (tested < 2000) {
    const Joints6 q = randomAngles(rng);
    const auto T = kin.frames(q);
    // Generic: away from the wrist (s5), elbow (c3) and shoulder (wrist centre on z0)
    // singularities.
    if (std::abs(std::sin(q[4])) < 0.05 || std::abs(std::cos(q[2])) < 0.05 ||
        T[4].translation().head<2>().norm() < 0.02)
      continue;
    ++tested;
    const auto sols = kin.inverse(T[6], all);
    ASSERT_EQ(sols.size(), 8u) << q.transpose();
    int flags[2][2][2] = {};
    bool foundOriginal = false;
    for (const auto& s : sols) {
      const Pose Y = kin.forward(s.q);
      EXPECT_LT((Y.translation() - T[6].translation()).norm(), 1e-9);
      EXPECT_LT(angleBetween(Y.linear(), T[6].linear()), 1e-9);
      ++flags[s.shoulderFront][s.elbowUp][s.wristFlip];
      foundOriginal = foundOriginal || sameAngles(s.q, q, 1e-7);
      // Branch flags describe the geometry: elbow above the shoulder-wrist line.
      const Vec3 e = kin.frames(s.q)[2].translation(), w = kin.frames(s.q)[4].translation();
      const Vec3 h = Vec3(w.x(), w.y(), 0.0).normalized();
      const double cross = (w.dot(h)) * e.z() - w.z() * (e.dot(h));
      EXPECT_EQ(s.elbowUp, cross > 0.0) << s.q.transpose();
      EXPECT_EQ(s.wristFlip, s.q[4] < 0.0);
    }
    EXPECT_TRUE(foundOriginal) << q.transpose();
    for (int a = 0; a < 2; ++a)
      for (int b = 0; b < 2; ++b)
        for (int c = 0; c < 2; ++c)
          EXPECT_EQ(flags[a][b][c], 1);
  }
}

// Branches that coincide up to rounding (elbow stretched or nearly so: the two elbow
// solutions differ by ~sqrt(eps); wrist at or near q5 = 0) are one solution, not two: no two
// results closer than 1e-6 rad on every joint, and every result still reproduces the pose.
TEST(ArmKinematics, NearCoincidentBranchesAreReportedOnce) {
  const ArmKinematics kin(fioreParams());
  std::mt19937 rng(17);
  IkQuery all;
  all.filterLimits = false;
  int stretchedCollapsed = 0;
  for (int trial = 0; trial < 400; ++trial) {
    Joints6 q = randomAngles(rng);
    // Elbow stretched (q3 = pi/2 with Table 4.1's q3) within 0 .. 1e-9 rad, or wrist near
    // singular, or both.
    const int kind = trial % 3;
    if (kind != 1) q[2] = M_PI / 2 + std::uniform_real_distribution<>(-1e-9, 1e-9)(rng);
    if (kind != 0) q[4] = std::uniform_real_distribution<>(-1e-11, 1e-11)(rng);
    const Pose X = kin.forward(q);
    const auto sols = kin.inverse(X, all);
    ASSERT_FALSE(sols.empty()) << q.transpose() << ": " << kin.explainNoSolution(X, all);
    for (std::size_t i = 0; i < sols.size(); ++i) {
      const Pose Y = kin.forward(sols[i].q);
      EXPECT_LT((Y.translation() - X.translation()).norm(), 1e-6) << q.transpose();
      EXPECT_LT(angleBetween(Y.linear(), X.linear()), 1e-6) << q.transpose();
      for (std::size_t j = 0; j < i; ++j)
        EXPECT_FALSE(sameAngles(sols[i].q, sols[j].q, 1e-6))
            << "solutions " << j << " and " << i << " repeat: " << sols[i].q.transpose();
    }
    // Stretched elbow, generic wrist: 2 shoulders x 2 wrists, the elbow branches merged.
    if (kind == 0) {
      EXPECT_LE(sols.size(), 4u) << q.transpose();
      stretchedCollapsed += sols.size() <= 4u;
    }
  }
  EXPECT_GT(stretchedCollapsed, 0);
}

TEST(ArmKinematics, UnreachableGivesEmptyAndReason) {
  const ArmKinematics kin(fioreParams());
  Pose X = Pose::Identity();
  X.translation() = Vec3(1.2, 0.3, 0.4);
  EXPECT_TRUE(kin.inverse(X).empty());
  const std::string why = kin.explainNoSolution(X);
  EXPECT_NE(why.find("out of reach"), std::string::npos) << why;
  EXPECT_NE(why.find("max 0.800 m"), std::string::npos) << why;
  std::mt19937 rng(4);
  for (int k = 0; k < 2000; ++k) {
    Pose Y = Pose::Identity();
    Y.linear() = Eigen::Quaterniond::UnitRandom().toRotationMatrix();
    Y.translation() = Vec3::Random() * 3.0;
    IkQuery any;
    any.filterLimits = false;
    for (const auto& s : kin.inverse(Y, any))
      ASSERT_TRUE(s.q.allFinite());
  }
  // Reachable but every branch outside the limits.
  ArmParameters tight = fioreParams();
  tight.limits.lower[0] = 0.0;
  tight.limits.upper[0] = 0.1;
  const ArmKinematics narrow(tight);
  Joints6 q;
  q << 1.5, 0.3, 0.2, 0.1, 0.8, 0.1;
  const Pose Z = kin.forward(q);
  EXPECT_TRUE(narrow.inverse(Z).empty());
  const std::string why2 = narrow.explainNoSolution(Z);
  EXPECT_NE(why2.find("violate joint limits"), std::string::npos) << why2;
  EXPECT_NE(why2.find("q1"), std::string::npos) << why2;
  EXPECT_EQ(kin.explainNoSolution(Z), "");
}

TEST(ArmKinematics, InvalidInputThrows) {
  const ArmKinematics kin;
  Pose X = Pose::Identity();
  X.translation().x() = std::nan("");
  EXPECT_THROW(kin.inverse(X), Error);
  Pose Y = Pose::Identity();
  Y.linear() *= 2.0;
  EXPECT_THROW(kin.inverse(Y), Error);
  ArmParameters bad;
  bad.a2 = -1;
  EXPECT_THROW(ArmKinematics{bad}, Error);
}

TEST(ArmKinematics, WristSingularityKeepsSeedQ4) {
  const ArmKinematics kin(fioreParams());
  Joints6 q;
  q << 0.4, 0.5, 0.3, 0.7, 0.0, -0.2;  // q5 = 0: only q4 + q6 matters
  const Pose X = kin.forward(q);
  IkQuery query;
  query.seed = q;
  const auto sols = kin.inverse(X, query);
  ASSERT_FALSE(sols.empty());
  bool seedKept = false;
  for (const auto& s : sols) {
    ASSERT_TRUE(s.q.allFinite());
    const Pose Y = kin.forward(s.q);
    EXPECT_LT((Y.translation() - X.translation()).norm(), 1e-9);
    EXPECT_LT(angleBetween(Y.linear(), X.linear()), 1e-9);
    if (std::abs(s.q[4]) < 1e-9) seedKept = seedKept || std::abs(s.q[3] - 0.7) < 1e-12;
  }
  EXPECT_TRUE(seedKept);
  EXPECT_LT((sols.front().q - q).norm(), 1e-9);
  // Without a seed q4 = 0 and the wrist singular branches are not duplicated.
  const auto noSeed = kin.inverse(X);
  ASSERT_FALSE(noSeed.empty());
  EXPECT_LE(noSeed.size(), 4u);
  for (const auto& s : noSeed)
    EXPECT_NEAR(s.q[3], 0.0, 1e-12);
}

TEST(ArmKinematics, NearWristSingularityStaysAccurate) {
  const ArmKinematics kin(fioreParams());
  for (double q5 : {1e-13, 1e-11, 1e-9, 1e-7, 1e-5, M_PI - 1e-9}) {
    Joints6 q;
    q << -0.3, 0.6, 0.4, 1.1, q5, 0.5;
    const Pose X = kin.forward(q);
    IkQuery any;
    any.filterLimits = false;
    const auto sols = kin.inverse(X, any);
    ASSERT_FALSE(sols.empty()) << q5;
    for (const auto& s : sols) {
      const Pose Y = kin.forward(s.q);
      EXPECT_LT((Y.translation() - X.translation()).norm(), 1e-9) << q5;
      EXPECT_LT(angleBetween(Y.linear(), X.linear()), 1e-9) << q5;
    }
  }
}

TEST(ArmKinematics, ShoulderSingularityIsFinite) {
  const ArmKinematics kin(fioreParams());
  Pose X = Pose::Identity();
  // Tool pointing down, wrist centre exactly on the z0 axis.
  X.linear() = Eigen::AngleAxisd(M_PI, Vec3::UnitX()).toRotationMatrix();
  X.translation() = Vec3(0.0, 0.0, 0.45 - 0.15);
  IkQuery any;
  any.filterLimits = false;
  const auto sols = kin.inverse(X, any);
  ASSERT_FALSE(sols.empty());
  for (const auto& s : sols) {
    ASSERT_TRUE(s.q.allFinite());
    const Pose Y = kin.forward(s.q);
    EXPECT_LT((Y.translation() - X.translation()).norm(), 1e-9);
    EXPECT_LT(angleBetween(Y.linear(), X.linear()), 1e-9);
  }
}

TEST(ArmKinematics, WrapIntoLimitsPrefersSeed) {
  const ArmKinematics kin(fioreParams());  // q6 in [-6.2, 6.2], q3 up to pi/2 + 2.6
  Joints6 q;
  q << 0.2, -0.3, 3.6, 0.4, 0.9, 5.0;  // q3 > pi and q6 > pi: only reachable by 2*pi shifts
  const Pose X = kin.forward(q);
  IkQuery query;
  query.seed = q;
  const auto sols = kin.inverse(X, query);
  ASSERT_FALSE(sols.empty());
  EXPECT_LT((sols.front().q - q).norm(), 1e-9);
  query.seed = Joints6(q - Joints6::Unit(5) * 2 * M_PI);
  const auto other = kin.inverse(X, query);
  ASSERT_FALSE(other.empty());
  EXPECT_NEAR(other.front().q[5], q[5] - 2 * M_PI, 1e-9);
}

Vec3 rotationLogDelta(const Mat3& Rplus, const Mat3& Rminus) {
  const Eigen::AngleAxisd aa(Mat3(Rplus * Rminus.transpose()));
  return aa.angle() * aa.axis();
}

TEST(ArmKinematics, GeometricJacobianMatchesFiniteDifferences) {
  const ArmKinematics kin;
  std::mt19937 rng(5);
  const double h = 1e-6;
  for (int k = 0; k < 300; ++k) {
    const Joints6 q = randomAngles(rng);
    const Mat6 J = kin.geometricJacobian(q);
    for (int i = 0; i < 6; ++i) {
      const Joints6 dq = Joints6::Unit(i) * h;
      const Pose P = kin.forward(q + dq), M = kin.forward(q - dq);
      const Vec3 v = (P.translation() - M.translation()) / (2 * h);
      const Vec3 w = rotationLogDelta(P.linear(), M.linear()) / (2 * h);
      EXPECT_LT((J.block<3, 1>(0, i) - v).norm(), 1e-7);
      EXPECT_LT((J.block<3, 1>(3, i) - w).norm(), 1e-7);
    }
  }
}

TEST(ArmKinematics, AnalyticJacobianMatchesFiniteDifferences) {
  const ArmKinematics kin;
  std::mt19937 rng(6);
  const double h = 1e-6;
  int tested = 0;
  for (int k = 0; k < 300; ++k) {
    const Joints6 q = randomAngles(rng);
    const Zyz e = zyzFromRotation(kin.forward(q).linear());
    if (std::abs(std::sin(e.theta)) < 0.1) continue;
    ++tested;
    const Mat6 JA = kin.analyticJacobian(q);
    for (int i = 0; i < 6; ++i) {
      const Joints6 dq = Joints6::Unit(i) * h;
      const Pose P = kin.forward(q + dq), M = kin.forward(q - dq);
      const Zyz ep = zyzFromRotation(P.linear()), em = zyzFromRotation(M.linear());
      Eigen::Matrix<double, 6, 1> d;
      d.head<3>() = (P.translation() - M.translation()) / (2 * h);
      d[3] = wrapPi(ep.phi - em.phi) / (2 * h);
      d[4] = wrapPi(ep.theta - em.theta) / (2 * h);
      d[5] = wrapPi(ep.psi - em.psi) / (2 * h);
      EXPECT_LT((JA.col(i) - d).norm(), 1e-6 / std::abs(std::sin(e.theta)));
    }
  }
  EXPECT_GT(tested, 200);
  // q = 0: tool z antiparallel to z0, the ZYZ singularity.
  EXPECT_THROW(kin.analyticJacobian(Joints6::Zero()), Error);
}

}  // namespace
}  // namespace fiore::robots
