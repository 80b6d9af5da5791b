// planner/moveit/convex_distance: GJK bounds against closed-form distances (random poses, sizes
// and seeds): the lower bound never exceeds the true distance, converges to it, and the early
// decisions are right.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "planner/moveit/convex_distance.hpp"

using namespace fiore;
using namespace fiore::planner::moveit;

namespace {

Mat3 randomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return q.toRotationMatrix();
}

// Distance from a point to a box (half extents h, pose R, t).
double pointBox(const Vec3& p, const Mat3& R, const Vec3& t, const Vec3& h) {
  const Vec3 l = R.transpose() * (p - t);
  const Vec3 q = (l.cwiseAbs() - h).cwiseMax(0.0);
  return q.norm();
}

// Distance from a point to a solid cylinder (radius r, half length hz along local z).
double pointCylinder(const Vec3& p, const Mat3& R, const Vec3& t, double r, double hz) {
  const Vec3 l = R.transpose() * (p - t);
  const double dr = std::max(std::hypot(l.x(), l.y()) - r, 0.0);
  const double dz = std::max(std::abs(l.z()) - hz, 0.0);
  return std::hypot(dr, dz);
}

// Distance from a point to the segment of half length hz along local z.
double pointSegment(const Vec3& p, const Mat3& R, const Vec3& t, double hz) {
  const Vec3 l = R.transpose() * (p - t);
  const double z = std::clamp(l.z(), -hz, hz);
  return (l - Vec3(0, 0, z)).norm();
}

// A point set whose hull is the box: its corners plus points inside (and on faces).
struct Cloud {
  std::vector<double> x, y, z;
  ConvexShape shape(const Mat3& R, const Vec3& t) const {
    ConvexShape s;
    s.type = ConvexShape::Type::kPoints;
    s.R = R;
    s.t = t;
    s.px = x.data();
    s.py = y.data();
    s.pz = z.data();
    s.count = static_cast<int>(x.size());
    return s;
  }
};
Cloud boxCloud(const Vec3& h, std::mt19937_64& rng) {
  Cloud c;
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 8; ++i) {
    c.x.push_back((i & 1 ? 1 : -1) * h.x());
    c.y.push_back((i & 2 ? 1 : -1) * h.y());
    c.z.push_back((i & 4 ? 1 : -1) * h.z());
  }
  for (int i = 0; i < 60; ++i) {
    Vec3 p(u(rng) * h.x(), u(rng) * h.y(), u(rng) * h.z());
    if (i % 3 == 0) p.x() = h.x();  // on a face
    c.x.push_back(p.x());
    c.y.push_back(p.y());
    c.z.push_back(p.z());
  }
  // Shuffle so the corners are not found first.
  std::vector<int> idx(c.x.size());
  for (std::size_t i = 0; i < idx.size(); ++i)
    idx[i] = static_cast<int>(i);
  std::shuffle(idx.begin(), idx.end(), rng);
  Cloud s;
  for (int i : idx) {
    s.x.push_back(c.x[i]);
    s.y.push_back(c.y[i]);
    s.z.push_back(c.z[i]);
  }
  return s;
}

ConvexShape primitive(ConvexShape::Type type, const Mat3& R, const Vec3& t, const Vec3& half) {
  ConvexShape s;
  s.type = type;
  s.R = R;
  s.t = t;
  s.half = half;
  return s;
}

}  // namespace

TEST(ConvexDistance, BoundsMatchClosedFormsOnRandomPairs) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> size(0.01, 0.3), pos(-0.6, 0.6);
  int separated = 0, overlapping = 0;
  double worstGap = 0;  // true distance - lower bound, separated pairs run to convergence
  for (int trial = 0; trial < 4000; ++trial) {
    const Mat3 Ra = randomRotation(rng);
    const Vec3 ta(pos(rng), pos(rng), pos(rng));
    const Vec3 h(size(rng), size(rng), size(rng));
    const Vec3 tb(pos(rng), pos(rng), pos(rng));
    const double r = size(rng);
    ConvexShape a, b;
    double exact = 0;
    Cloud cloud;
    const int kind = trial % 6;
    if (kind == 0) {  // hull of a box's points vs sphere
      cloud = boxCloud(h, rng);
      a = cloud.shape(Ra, ta);
      b = primitive(ConvexShape::Type::kSphere, Mat3::Identity(), tb, Vec3(r, r, r));
      exact = std::max(0.0, pointBox(tb, Ra, ta, h) - r);
    } else if (kind == 1) {  // box vs sphere
      a = primitive(ConvexShape::Type::kBox, Ra, ta, h);
      b = primitive(ConvexShape::Type::kSphere, randomRotation(rng), tb, Vec3(r, r, r));
      exact = std::max(0.0, pointBox(tb, Ra, ta, h) - r);
    } else if (kind == 2) {  // sphere vs cylinder
      a = primitive(ConvexShape::Type::kSphere, Mat3::Identity(), tb, Vec3(r, r, r));
      b = primitive(ConvexShape::Type::kCylinder, Ra, ta, Vec3(h.x(), h.x(), h.z()));
      exact = std::max(0.0, pointCylinder(tb, Ra, ta, h.x(), h.z()) - r);
    } else if (kind == 3) {  // capsule vs sphere
      a = primitive(ConvexShape::Type::kCapsule, Ra, ta, Vec3(h.x(), h.x(), h.z()));
      b = primitive(ConvexShape::Type::kSphere, Mat3::Identity(), tb, Vec3(r, r, r));
      exact = std::max(0.0, pointSegment(tb, Ra, ta, h.z()) - h.x() - r);
    } else {  // hull of a box's points vs a box of the same orientation (gap per axis)
      cloud = boxCloud(h, rng);
      const Vec3 hb(size(rng), size(rng), size(rng));
      a = cloud.shape(Ra, ta);
      b = primitive(ConvexShape::Type::kBox, Ra, tb, hb);
      const Vec3 d = Ra.transpose() * (tb - ta);
      exact = (d.cwiseAbs() - h - hb).cwiseMax(0.0).norm();
      if (kind == 5) std::swap(a, b);
    }
    const ConvexBounds full = convexDistance(a, b);
    ASSERT_LE(full.lower, exact + 1e-12) << "trial " << trial << " kind " << kind;
    ASSERT_GE(full.upper, exact - 1e-9) << "trial " << trial << " kind " << kind;
    ASSERT_GE(full.lower, 0.0);
    if (exact > 1e-6) {
      ++separated;
      worstGap = std::max(worstGap, exact - full.lower);
    } else {
      ++overlapping;
      EXPECT_LE(full.lower, 1e-12);
    }
    // Early decisions about "distance > q" for thresholds around the true distance, cold and
    // warm-started from an unrelated direction (any direction gives a valid bound).
    Vec3 warm(pos(rng), pos(rng), pos(rng));
    for (double q : {exact - 0.01, exact - 1e-4, exact + 1e-4, exact + 0.01}) {
      const ConvexBounds w = convexDistance(a, b, q, q, 64, &warm);
      if (w.lower > q) {
        ASSERT_GT(exact, q - 1e-12) << "trial " << trial << " (warm)";
      }
      ASSERT_LE(w.lower, exact + 1e-12) << "trial " << trial << " (warm)";
      const ConvexBounds e = convexDistance(a, b, q, q);
      if (e.lower > q) {
        ASSERT_GT(exact, q - 1e-12) << "trial " << trial;
      }
      if (e.upper <= q) {
        ASSERT_LE(exact, q + 1e-9) << "trial " << trial;
      }
    }
  }
  std::printf("convex distance: %d separated, %d overlapping pairs; worst lower-bound gap %.3g m\n",
              separated, overlapping, worstGap);
  EXPECT_GT(separated, 1000);
  EXPECT_GT(overlapping, 100);
  EXPECT_LT(worstGap, 1e-5);  // converged: the bound is tight, not only safe
}

TEST(ConvexDistance, WarmStartDecidesNearbyPosesInOneSupport) {
  std::mt19937_64 rng(11);
  const Cloud cloud = boxCloud(Vec3(0.05, 0.08, 0.12), rng);
  const ConvexShape box = primitive(ConvexShape::Type::kBox, randomRotation(rng),
                                    Vec3(0.7, 0.1, -0.2), Vec3(0.2, 0.3, 0.05));
  Mat3 R = randomRotation(rng);
  Vec3 t(0, 0, 0.1);
  Vec3 warm = Vec3::Zero();
  int oneSupport = 0;
  for (int i = 0; i < 200; ++i) {  // a slow motion, as consecutive edge samples
    t += Vec3(0.0005, -0.0003, 0.0002);
    R = R * Eigen::AngleAxisd(0.002, Vec3::UnitZ()).toRotationMatrix();
    const ConvexShape a = cloud.shape(R, t);
    const ConvexBounds exact = convexDistance(a, box);
    const double q = 0.5 * exact.lower;  // a question the bound can answer
    const ConvexBounds w = convexDistance(a, box, q, q, 64, &warm);
    ASSERT_GT(w.lower, q);
    ASSERT_LE(w.lower, exact.upper + 1e-12);
    oneSupport += w.iterations == 1;
  }
  EXPECT_GT(oneSupport, 150);
}

TEST(ConvexDistance, DegenerateInputs) {
  // An empty point set: nothing is claimed.
  ConvexShape empty;
  empty.type = ConvexShape::Type::kPoints;
  ConvexShape ball;
  ball.type = ConvexShape::Type::kSphere;
  ball.half = Vec3(0.1, 0.1, 0.1);
  ball.t = Vec3(1, 0, 0);
  const ConvexBounds e = convexDistance(empty, ball);
  EXPECT_EQ(e.lower, 0.0);
  // A single point (and coincident points) against a sphere: |p - c| - r.
  const std::vector<double> x{0, 0, 0}, y{0, 0, 0}, z{0, 0, 0};
  ConvexShape pt;
  pt.type = ConvexShape::Type::kPoints;
  pt.px = x.data();
  pt.py = y.data();
  pt.pz = z.data();
  pt.count = 3;
  const ConvexBounds b = convexDistance(pt, ball);
  EXPECT_NEAR(b.lower, 0.9, 1e-8);
  EXPECT_LE(b.lower, 0.9);
  // Flat point sets (a square in a plane) against a box touching it: distance 0.
  const std::vector<double> sx{-1, 1, -1, 1}, sy{-1, -1, 1, 1}, sz{0, 0, 0, 0};
  ConvexShape sq = pt;
  sq.px = sx.data();
  sq.py = sy.data();
  sq.pz = sz.data();
  sq.count = 4;
  ConvexShape box;
  box.type = ConvexShape::Type::kBox;
  box.half = Vec3(0.2, 0.2, 0.2);
  box.t = Vec3(0.3, 0.1, 0.2);  // its bottom face on the square's plane
  EXPECT_LE(convexDistance(sq, box).lower, 1e-9);
  box.t.z() = 0.25;
  EXPECT_NEAR(convexDistance(sq, box).lower, 0.05, 1e-7);
}
