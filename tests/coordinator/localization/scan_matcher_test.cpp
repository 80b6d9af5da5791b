// The likelihood field against exact geometry, and the scan matcher on exact ray-cast scans:
// recovery of a known offset, robustness to unmapped objects, the covariance's shape.
#include <gtest/gtest.h>

#include <time.h>
#include <Eigen/Dense>

#include <chrono>
#include <cmath>
#include <random>

#include "coordinator/localization/localizer.hpp"
#include "coordinator/localization/scan_matcher.hpp"
#include "core/error.hpp"
#include "tests/coordinator/localization/synthetic.hpp"

namespace fiore::coordinator {
namespace {

using testing::box;
using testing::corridorMap;
using testing::rayCast;
using testing::roomMap;

const Pose kLaser = Pose(Eigen::Translation3d(0.42, 0.0, 0.30));
const Vec2 kSensor(0.42, 0.0);

std::vector<std::vector<Vec2>> polygonsOf(const worlds::FloorMap& m, bool clutter) {
  std::vector<std::vector<Vec2>> out;
  for (const auto& p : m.obstacles)
    if ((p.kind == "canopy") == clutter) out.push_back(p.vertices);
  return out;
}

LikelihoodField fieldOf(const worlds::FloorMap& m, double res = 0.02) {
  return LikelihoodField(polygonsOf(m, false), polygonsOf(m, true),
                         m.boundsMin - Vec2::Constant(1.0), m.boundsMax + Vec2::Constant(1.0), res,
                         0.5, 0.05, m.boundsMin, m.boundsMax);
}

std::vector<Vec2> basePoints(const LaserScan& s, const Pose& X_Base_Laser) {
  std::vector<Vec2> pts;
  for (std::size_t k = 0; k < s.ranges.size(); ++k) {
    const double r = s.ranges[k];
    if (!std::isfinite(r)) continue;
    const double a = s.angleMin + k * s.angleIncrement;
    const Vec3 p = X_Base_Laser * Vec3(r * std::cos(a), r * std::sin(a), 0);
    pts.emplace_back(p.x(), p.y());
  }
  return pts;
}

double segDist(const Vec2& p, const Vec2& a, const Vec2& b) {
  const Vec2 e = b - a;
  const double t = std::clamp((p - a).dot(e) / e.squaredNorm(), 0.0, 1.0);
  return (p - a - t * e).norm();
}

TEST(LikelihoodField, DistanceAndGradientMatchExactGeometry) {
  const worlds::FloorMap m = roomMap();
  const double res = 0.02;
  const LikelihoodField f = fieldOf(m, res);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> ux(-1.0, 8.0), uy(-3.0, 3.0);  // the free region
  int checked = 0, gradChecked = 0;
  for (int i = 0; i < 20000; ++i) {
    const Vec2 p(ux(rng), uy(rng));
    double exact = 1e9;
    bool inside = false;
    for (const auto& poly : m.obstacles) {
      if (poly.kind == "canopy") continue;
      for (std::size_t e = 0; e < poly.vertices.size(); ++e)
        exact = std::min(
            exact, segDist(p, poly.vertices[e], poly.vertices[(e + 1) % poly.vertices.size()]));
      const Vec2 lo = poly.vertices[0], hi = poly.vertices[2];
      inside = inside || (p.x() > lo.x() && p.x() < hi.x() && p.y() > lo.y() && p.y() < hi.y());
    }
    if (exact > 0.45) continue;
    Vec2 g;
    const double d = f.distance(p, &g);
    // Bilinear interpolation of a distance function: exact along flat faces, within a cell's
    // half diagonal near corners and medial lines.
    EXPECT_NEAR(std::abs(d), exact, 0.75 * res) << p.transpose();
    if (exact > 2 * res) {
      EXPECT_EQ(d < 0, inside) << p.transpose();
      ++checked;
    }
    // Away from corners and medial lines, |grad| = 1.
    if (exact > 0.05 && exact < 0.12 && std::abs(g.norm() - 1.0) < 0.05) ++gradChecked;
  }
  EXPECT_GT(checked, 1000);
  EXPECT_GT(gradChecked, 500);
  Vec2 g;
  EXPECT_EQ(f.distance(Vec2(100, 100), &g), 0.5);  // outside the grid: clamped, no gradient
  EXPECT_EQ(g, Vec2::Zero());
  // Beyond the walls is solid: the walls' outer faces are no edges.
  EXPECT_NEAR(f.distance(Vec2(8.1, 0.0)), -0.1, 1e-6);
  EXPECT_NEAR(f.distance(Vec2(8.3, 0.0)), -0.3, 1e-6);
  EXPECT_NEAR(f.distance(Vec2(3.0, -3.25)), -0.25, 1e-6);
  EXPECT_EQ(g, Vec2::Zero());
  EXPECT_TRUE(f.isClutter(Vec2(3.0, 1.35)));  // inside the canopy polygon
  EXPECT_TRUE(f.isClutter(Vec2(3.0, 1.43)));  // within the clutter margin
  EXPECT_FALSE(f.isClutter(Vec2(3.0, 1.5)));
  EXPECT_FALSE(f.isClutter(Vec2(3.0, 0.0)));
}

TEST(LikelihoodField, RejectsBadInput) {
  const auto polys = polygonsOf(roomMap(), false);
  EXPECT_THROW(LikelihoodField({}, {}, Vec2(0, 0), Vec2(1, 1), 0.02, 0.5, 0.05), Error);
  EXPECT_THROW(LikelihoodField(polys, {}, Vec2(0, 0), Vec2(1, 1), 0.0, 0.5, 0.05), Error);
  EXPECT_THROW(LikelihoodField(polys, {}, Vec2(1, 1), Vec2(0, 0), 0.02, 0.5, 0.05), Error);
  EXPECT_THROW(LikelihoodField(polys, {}, Vec2(0, 0), Vec2(1e4, 1e4), 0.001, 0.5, 0.05), Error);
}

TEST(ScanMatcher, RecoversAKnownOffsetFromRandomStarts) {
  const worlds::FloorMap m = roomMap();
  const LikelihoodField f = fieldOf(m);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  MatchOptions o;
  o.initialScale = 0.25;
  double worstXY = 0, worstYaw = 0;
  for (int trial = 0; trial < 20; ++trial) {
    const Pose2D truth{0.5 + 5.0 * (0.5 + 0.5 * u(rng)), 0.5 * u(rng),
                       M_PI * u(rng)};  // in the aisle
    const LaserScan s = rayCast(m, truth, kLaser, 0.01, 100 + trial);
    // ~0.2 m and 5 degrees off.
    const Pose2D start{truth.x + 0.2 * u(rng), truth.y + 0.2 * u(rng),
                       truth.yaw + 5.0 * M_PI / 180 * u(rng)};
    const MatchResult r = matchScan(f, basePoints(s, kLaser), kSensor, start, o);
    EXPECT_TRUE(r.converged) << trial;
    if (std::hypot(r.pose.x - truth.x, r.pose.y - truth.y) > 0.01)
      ADD_FAILURE() << "trial " << trial << " truth " << truth.x << " " << truth.y << " "
                    << truth.yaw << " start " << start.x << " " << start.y << " " << start.yaw
                    << " got " << r.pose.x << " " << r.pose.y << " " << r.pose.yaw << " it "
                    << r.iterations << " matched " << r.matched << "/" << r.points;
    worstXY = std::max(worstXY, std::hypot(r.pose.x - truth.x, r.pose.y - truth.y));
    worstYaw = std::max(worstYaw, std::abs(wrapAngle(r.pose.yaw - truth.yaw)));
    EXPECT_GT(r.matched, 0.95 * r.points);
    EXPECT_LT(r.unexplained.size(), 0.02 * r.points);
  }
  EXPECT_LT(worstXY, 0.01);
  EXPECT_LT(worstYaw, 0.3 * M_PI / 180);
  std::printf("[ matcher ] worst error from 0.2 m / 5 deg starts: %.2f mm, %.3f deg\n",
              1e3 * worstXY, worstYaw * 180 / M_PI);
}

TEST(ScanMatcher, CovarianceIsLargeAlongACorridorAndTightAcross) {
  const worlds::FloorMap m = corridorMap();
  const LikelihoodField f = fieldOf(m);
  const Pose2D truth{0.0, 0.1, 0.0};
  const LaserScan s = rayCast(m, truth, kLaser, 0.01, 9);
  const MatchResult r = matchScan(f, basePoints(s, kLaser), kSensor, Pose2D{0.05, 0.12, 0.01}, {});
  // Across and in yaw: well determined.
  EXPECT_NEAR(r.pose.y, truth.y, 0.01);
  EXPECT_NEAR(r.pose.yaw, truth.yaw, 0.005);
  EXPECT_LT(std::sqrt(r.covariance(1, 1)), 0.01);
  EXPECT_LT(std::sqrt(r.covariance(2, 2)), 0.01);
  // Along: the parallel walls say nothing; the covariance must say so.
  EXPECT_GT(std::sqrt(r.covariance(0, 0)), 1.0);
  EXPECT_GT(r.covariance(0, 0), 1e4 * r.covariance(1, 1));

  // The same scanner in a small room: every direction constrained.
  const worlds::FloorMap room = roomMap();
  const LikelihoodField fr = fieldOf(room);
  const Pose2D t2{3.0, 0.0, 0.3};
  const MatchResult r2 =
      matchScan(fr, basePoints(rayCast(room, t2, kLaser, 0.01, 10), kLaser), kSensor, t2, {});
  EXPECT_LT(std::sqrt(r2.covariance(0, 0)), 0.01);
  EXPECT_LT(std::sqrt(r2.covariance(1, 1)), 0.01);
  EXPECT_LT(std::sqrt(r2.covariance(2, 2)), 0.01);
}

TEST(ScanMatcher, UnmappedBoxIsUnexplainedAndDoesNotPullTheFit) {
  const worlds::FloorMap m = roomMap();
  const LikelihoodField f = fieldOf(m);
  const Pose2D truth{1.0, 0.0, 0.0};
  // A 0.6 x 0.4 crate 2 m ahead in the aisle, not in the map.
  const auto crate = box("crate", "obstacle", 3.3, -0.4, 3.7, 0.2);
  const LaserScan s = rayCast(m, truth, kLaser, 0.01, 21, {crate});
  const MatchResult r = matchScan(f, basePoints(s, kLaser), kSensor, Pose2D{1.1, -0.08, 0.04}, {});
  EXPECT_NEAR(r.pose.x, truth.x, 0.01);
  EXPECT_NEAR(r.pose.y, truth.y, 0.01);
  EXPECT_NEAR(r.pose.yaw, truth.yaw, 0.005);
  ASSERT_GT(r.unexplained.size(), 20u);
  int onCrate = 0;
  for (const auto& q : r.unexplained) {
    const bool near = q.x() > 3.25 && q.x() < 3.75 && q.y() > -0.45 && q.y() < 0.25;
    onCrate += near;
  }
  EXPECT_EQ(onCrate, static_cast<int>(r.unexplained.size()));
}

TEST(ScanMatcher, IsFast) {
  const worlds::FloorMap m = roomMap();
  const LikelihoodField f = fieldOf(m);
  const Pose2D truth{2.0, 0.3, 0.2};
  const auto pts = basePoints(rayCast(m, truth, kLaser, 0.01, 4), kLaser);
  const int n = 200;
  // Thread CPU time: ctest -j2 on a shared machine must not make this flaky.
  auto cpu = [] {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
  };
  const double t0 = cpu();
  double sink = 0;
  for (int i = 0; i < n; ++i)
    sink += matchScan(f, pts, kSensor, Pose2D{truth.x + 0.05, truth.y - 0.05, truth.yaw + 0.02}, {})
                .pose.x;
  const double ms = 1e3 * (cpu() - t0) / n;
  std::printf("[ matcher ] %zu points: %.3f ms (CPU) per match\n", pts.size(), ms);
  EXPECT_GT(sink, 0);
  EXPECT_LT(ms, 3.0);
}

}  // namespace
}  // namespace fiore::coordinator
