// planner/moveit/convex_distance: GJK bounds against closed-form distances (random poses, sizes
// and seeds): the lower bound never exceeds the true distance, converges to it, and the early
// decisions are right.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "planner/moveit/convex_distance.hpp"
#include "tests/planner/moveit/mesh_sampling.hpp"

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

namespace {

// The boundary of a set of unit voxels (integer corners), two triangles per exposed face,
// wound counter-clockwise seen from outside.
struct VoxelMesh {
  std::vector<Vec3> v;
  std::vector<std::array<std::uint32_t, 3>> t;
};
VoxelMesh voxelSurface(const std::vector<std::array<int, 3>>& cells) {
  VoxelMesh m;
  auto has = [&](int x, int y, int z) {
    return std::find(cells.begin(), cells.end(), std::array<int, 3>{x, y, z}) != cells.end();
  };
  for (const auto& c : cells) {
    for (int axis = 0; axis < 3; ++axis) {
      for (int side : {0, 1}) {
        std::array<int, 3> nb = c;
        nb[axis] += side ? 1 : -1;
        if (has(nb[0], nb[1], nb[2])) continue;
        const int u = (axis + 1) % 3, w = (axis + 2) % 3;
        Vec3 corner[4];
        for (int k = 0; k < 4; ++k) {
          Vec3 p(c[0], c[1], c[2]);
          p[axis] += side;
          p[u] += (k == 1 || k == 2) ? 1 : 0;
          p[w] += (k >= 2) ? 1 : 0;
          corner[k] = p;
        }
        Vec3 n = Vec3::Zero();
        n[axis] = side ? 1 : -1;
        const auto base = static_cast<std::uint32_t>(m.v.size());
        for (const Vec3& p : corner)
          m.v.push_back(p);
        for (const auto& tri : {std::array<std::uint32_t, 3>{0, 1, 2}, {0, 2, 3}}) {
          std::array<std::uint32_t, 3> x{base + tri[0], base + tri[1], base + tri[2]};
          if ((m.v[x[1]] - m.v[x[0]]).cross(m.v[x[2]] - m.v[x[0]]).dot(n) < 0)
            std::swap(x[1], x[2]);
          m.t.push_back(x);
        }
      }
    }
  }
  return m;
}

std::vector<int> allOf(const VoxelMesh& m) {
  std::vector<int> a(m.t.size());
  for (std::size_t i = 0; i < a.size(); ++i)
    a[i] = static_cast<int>(i);
  return a;
}

}  // namespace

// Concavity against shapes with known values: a cube and a box are convex (0); an L of three
// unit voxels has its inner faces 1 below the support planes (1); a U of five voxels (3 wide, a
// notch of one voxel), 2: the notch's side faces lie 2 below the far side's support plane; a
// staircase of three steps, 2.
TEST(ConvexPieces, ConcavityOfVoxelShapes) {
  const VoxelMesh cube = voxelSurface({{0, 0, 0}});
  EXPECT_EQ(cube.t.size(), 12u);
  EXPECT_NEAR(triangleSetConcavity(cube.v, cube.t, allOf(cube)), 0.0, 1e-12);
  const VoxelMesh box =
      voxelSurface({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}, {0, 1, 0}});
  EXPECT_NEAR(triangleSetConcavity(box.v, box.t, allOf(box)), 0.0, 1e-12);
  const VoxelMesh L = voxelSurface({{0, 0, 0}, {1, 0, 0}, {0, 0, 1}});
  EXPECT_NEAR(triangleSetConcavity(L.v, L.t, allOf(L)), 1.0, 1e-12);
  const VoxelMesh U = voxelSurface({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {0, 0, 1}, {2, 0, 1}});
  EXPECT_NEAR(triangleSetConcavity(U.v, U.t, allOf(U)), 2.0, 1e-12);
  const VoxelMesh stairs =
      voxelSurface({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {0, 0, 1}, {1, 0, 1}, {0, 0, 2}});
  EXPECT_NEAR(triangleSetConcavity(stairs.v, stairs.t, allOf(stairs)), 2.0, 1e-12);
  EXPECT_EQ(triangleSetConcavity(cube.v, cube.t, {}), 0.0);  // no triangles
  // One face of the L alone (two triangles) is flat: convex.
  EXPECT_NEAR(triangleSetConcavity(L.v, L.t, {0, 1}), 0.0, 1e-12);
}

// The decomposition partitions the triangles, each piece within the tolerance once it may split
// freely, every surface point inside some piece's hull (GJK from a random point to the pieces),
// and a convex shape stays one piece.
TEST(ConvexPieces, PiecesPartitionAndEncloseTheSurface) {
  std::mt19937_64 rng(11);
  const VoxelMesh cube = voxelSurface({{0, 0, 0}});
  EXPECT_EQ(splitIntoConvexPieces(cube.v, cube.t, 1e-6, 16).size(), 1u);
  for (const auto& cells : std::vector<std::vector<std::array<int, 3>>>{
           {{0, 0, 0}, {1, 0, 0}, {0, 0, 1}},
           {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {0, 0, 1}, {2, 0, 1}},
           {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {0, 0, 1}, {1, 0, 1}, {0, 0, 2}, {0, 1, 0}}}) {
    const VoxelMesh m = voxelSurface(cells);
    const auto pieces = splitIntoConvexPieces(m.v, m.t, 1e-6, 256);
    EXPECT_GT(pieces.size(), 1u);
    std::vector<int> seen(m.t.size(), 0);
    std::vector<std::vector<Vec3>> hulls(pieces.size());
    for (std::size_t k = 0; k < pieces.size(); ++k) {
      EXPECT_LE(triangleSetConcavity(m.v, m.t, pieces[k]), 1e-6) << "piece " << k;
      for (int t : pieces[k]) {
        ++seen[t];
        for (std::uint32_t v : m.t[t])
          hulls[k].push_back(m.v[v]);
      }
    }
    for (int c : seen)
      ASSERT_EQ(c, 1);
    // Random surface points: in (within 1e-9 of) some piece's hull.
    for (int s = 0; s < 500; ++s) {
      const Vec3 p = test::pointOnRandomTriangle(m.v, m.t, rng);
      ASSERT_LE(test::distanceToHulls(hulls, p), 1e-9) << p.transpose();
    }
  }
  // maxPieces caps the split.
  const VoxelMesh U = voxelSurface({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {0, 0, 1}, {2, 0, 1}});
  EXPECT_EQ(splitIntoConvexPieces(U.v, U.t, 1e-6, 3).size(), 3u);
  EXPECT_EQ(splitIntoConvexPieces(U.v, U.t, 1e-6, 1).size(), 1u);
}

// The hull vertex subset keeps the hull: a cube's corners among random interior points are
// exactly what remains, and over random clouds (interior and surface points) the support value
// in 2,000 random directions is the same over the subset as over all points.
TEST(ConvexPieces, HullVertexSubsetKeepsTheHull) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> x, y, z;
  for (int i = 0; i < 300; ++i) {
    x.push_back(0.99 * u(rng));
    y.push_back(0.99 * u(rng));
    z.push_back(0.99 * u(rng));
  }
  for (int c = 0; c < 8; ++c) {
    x.push_back(c & 1 ? 1 : -1);
    y.push_back(c & 2 ? 1 : -1);
    z.push_back(c & 4 ? 1 : -1);
  }
  const std::vector<int> cube = hullVertexSubset(x.data(), y.data(), z.data(), 308);
  ASSERT_EQ(cube.size(), 8u);
  for (int i : cube)
    EXPECT_GE(i, 300);
  for (int trial = 0; trial < 5; ++trial) {
    x.clear();
    y.clear();
    z.clear();
    const Mat3 R = randomRotation(rng);
    for (int i = 0; i < 400; ++i) {
      Vec3 p(u(rng), u(rng), u(rng));
      if (i % 2) p = p.normalized() * (0.5 + 0.1 * trial);  // on an ellipsoid-ish surface
      p = R * Vec3(p.x(), 0.4 * p.y(), 0.2 * p.z());
      x.push_back(p.x());
      y.push_back(p.y());
      z.push_back(p.z());
    }
    const std::vector<int> sub = hullVertexSubset(x.data(), y.data(), z.data(), 400);
    EXPECT_LT(sub.size(), 400u);
    EXPECT_TRUE(std::is_sorted(sub.begin(), sub.end()));
    for (int d = 0; d < 2000; ++d) {
      const Vec3 dir(u(rng), u(rng), u(rng));
      double all = -1e300, kept = -1e300;
      for (int i = 0; i < 400; ++i)
        all = std::max(all, dir.dot(Vec3(x[i], y[i], z[i])));
      for (int i : sub)
        kept = std::max(kept, dir.dot(Vec3(x[i], y[i], z[i])));
      ASSERT_NEAR(kept, all, 1e-11) << "trial " << trial << " direction " << dir.transpose();
    }
  }
  // Few points: all kept.
  EXPECT_EQ(hullVertexSubset(x.data(), y.data(), z.data(), 3).size(), 3u);
  EXPECT_TRUE(hullVertexSubset(x.data(), y.data(), z.data(), 0).empty());
}
