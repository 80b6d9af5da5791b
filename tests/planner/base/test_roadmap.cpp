#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "core/error.hpp"
#include "planner/base/roadmap_png.hpp"
#include "planner/base/voronoi_roadmap.hpp"
#include "test_helpers.hpp"
#include "worlds/world.hpp"

namespace fiore::planner {
namespace {

using test::box;
using test::emptyMap;

const worlds::WorldData& defaultWorld() {
  static const worlds::WorldData w = worlds::generateWorld(worlds::defaultSpec()).data;
  return w;
}

const VoronoiRoadmap& defaultRoadmap() {
  static const VoronoiRoadmap rm(defaultWorld().floorMap);
  return rm;
}

ErrorCode codeOf(const std::function<void()>& f, std::string* message = nullptr) {
  try {
    f();
  } catch (const Error& e) {
    if (message) *message = e.what();
    return e.code();
  }
  ADD_FAILURE() << "no fiore::Error thrown";
  return ErrorCode::kInternal;
}

TEST(ClearanceGrid, FeatureTransformMatchesBruteForce) {
  std::mt19937 rng(7);
  const int w = 37, h = 23;
  for (int trial = 0; trial < 5; ++trial) {
    std::vector<std::uint8_t> seed(w * h, 0);
    for (auto& s : seed)
      s = (rng() % 17 == 0) ? 1 : 0;
    std::vector<float> d2;
    std::vector<std::int32_t> nearest;
    euclideanFeatureTransform(w, h, seed, d2, nearest);
    for (int c = 0; c < w * h; ++c) {
      double best = std::numeric_limits<double>::infinity();
      for (int s = 0; s < w * h; ++s)
        if (seed[s]) {
          const double dx = c % w - s % w, dy = c / w - s / w;
          best = std::min(best, dx * dx + dy * dy);
        }
      ASSERT_EQ(d2[c], static_cast<float>(best)) << "cell " << c;
      ASSERT_TRUE(seed[nearest[c]]);
      const double dx = c % w - nearest[c] % w, dy = c / w - nearest[c] / w;
      ASSERT_EQ(dx * dx + dy * dy, best);
    }
  }
}

TEST(ClearanceGrid, ClearanceOfAnOffGridWall) {
  auto map = emptyMap(0, 0, 10, 3);
  map.obstacles.push_back(box("top", 0, 2.23, 10, 3, "wall"));
  ClearanceGrid g(map);
  // A point 1 m above the floor wall and 1.23 m below the top wall.
  EXPECT_NEAR(g.clearanceAt(Vec2(5.0, 1.0)), 1.0, 0.5 * g.resolution());
  EXPECT_NEAR(g.clearanceAt(Vec2(5.0, 1.8)), 0.43, 0.5 * g.resolution());
  EXPECT_EQ(g.nearestObstacleName(Vec2(5.0, 2.0)), "top");
}

TEST(VoronoiRoadmap, CorridorCentrelineWithinOneCell) {
  // Straight corridor between the floor-side bound (y = 0) and a wall not aligned to the grid.
  auto map = emptyMap(0, 0, 10, 3);
  map.obstacles.push_back(box("top", 0, 2.23, 10, 3, "wall"));
  VoronoiRoadmap rm(map);
  const double centre = 2.23 / 2, h = rm.grid().resolution();
  int checked = 0;
  for (int c = 0; c < rm.grid().width() * rm.grid().height(); ++c) {
    const Vec2 p = rm.grid().cellCenter(c);
    if (!rm.onRoadmap(c) || p.x() < 2.0 || p.x() > 8.0) continue;
    EXPECT_NEAR(p.y(), centre, h) << "roadmap cell at x = " << p.x();
    ++checked;
  }
  EXPECT_GT(checked, 100);
  const BasePath path = rm.plan(Vec2(3.0, 0.5), Vec2(9.0, 1.6));
  for (const Vec2& p : path.points)
    if (p.x() > 3.5 && p.x() < 7.5) {
      EXPECT_NEAR(p.y(), centre, h);
    }
  EXPECT_NEAR(path.startRetraction.anchor.position.y(), centre, h);
  EXPECT_GE(path.minClearance, rm.inflationRadius() - 1e-9);
}

TEST(VoronoiRoadmap, UShapedSingleObstacleKeepsItsRidge) {
  // One obstacle component around a dead-end corridor: the ridge needs the angle criterion.
  auto map = emptyMap(0, 0, 8, 6);
  map.obstacles.push_back(box("u", 2, 1, 8, 2, "wall"));
  map.obstacles.push_back(box("u2", 2, 4, 8, 5, "wall"));
  map.obstacles.push_back(box("u3", 7, 1, 8, 5, "wall"));
  VoronoiRoadmap rm(map);
  const int c = rm.grid().cellAt(Vec2(5.0, 3.0));
  bool found = false;
  for (int dj = -1; dj <= 1; ++dj)
    found = found || rm.onRoadmap(c + dj * rm.grid().width());
  EXPECT_TRUE(found) << "no roadmap on the centre line of the U";
}

TEST(VoronoiRoadmap, DefaultWorldGraph) {
  const auto& rm = defaultRoadmap();
  EXPECT_EQ(rm.componentCount(), 1);
  // Every aisle carries a roadmap line at mid-length of the beds.
  for (const auto& a : defaultWorld().floorMap.aisles) {
    bool found = false;
    for (double y = a.driveYMin; y <= a.driveYMax && !found; y += 0.5 * rm.grid().resolution())
      found = rm.onRoadmap(rm.grid().cellAt(Vec2(4.25, y)));
    EXPECT_TRUE(found) << "aisle " << a.index;
  }
  for (const auto& e : rm.edges()) {
    EXPECT_GE(e.minClearance, rm.inflationRadius());
    EXPECT_NEAR(e.length, polylineLength(e.polyline), 1e-9);
    EXPECT_EQ(e.polyline.front(), rm.nodes()[e.a].position);
    EXPECT_EQ(e.polyline.back(), rm.nodes()[e.b].position);
  }
}

// Dijkstra over the roadmap graph, O(N^2), as the reference for A*.
double bruteForce(const VoronoiRoadmap& rm, int s, int t) {
  const int N = static_cast<int>(rm.nodes().size());
  std::vector<double> d(N, std::numeric_limits<double>::infinity());
  std::vector<char> done(N, 0);
  d[s] = 0;
  for (int it = 0; it < N; ++it) {
    int u = -1;
    for (int k = 0; k < N; ++k)
      if (!done[k] && (u < 0 || d[k] < d[u])) u = k;
    if (u < 0 || !std::isfinite(d[u])) break;
    done[u] = 1;
    for (const auto& e : rm.edges()) {
      if (e.a == u) d[e.b] = std::min(d[e.b], d[u] + e.length);
      if (e.b == u) d[e.a] = std::min(d[e.a], d[u] + e.length);
    }
  }
  return d[t];
}

TEST(VoronoiRoadmap, AStarMatchesDijkstra) {
  worlds::GreenhouseSpec spec = worlds::defaultSpec();
  spec.beds.count = 6;
  spec.beds.segments = 3;
  spec.beds.plantsPerBed = 6;
  spec.obstacles.push_back({"crate", Vec2(5.0, 2.3), Vec3(0.6, 1.6, 0.4), 0.3});
  const auto world = worlds::generateWorld(spec).data;
  VoronoiRoadmap rm(world.floorMap);
  const int N = static_cast<int>(rm.nodes().size());
  ASSERT_GT(N, 20);
  std::mt19937 rng(3);
  for (int k = 0; k < 200; ++k) {
    const int s = rng() % N, t = rng() % N;
    RoadmapAnchor a, b;
    a.node = s;
    a.position = rm.nodes()[s].position;
    b.node = t;
    b.position = rm.nodes()[t].position;
    const double ref = bruteForce(rm, s, t);
    if (!std::isfinite(ref)) continue;
    double len = -1;
    std::vector<int> nodes;
    const auto poly = rm.roadmapRoute(a, b, &nodes, &len);
    EXPECT_NEAR(len, ref, 1e-9) << s << " -> " << t;
    EXPECT_NEAR(polylineLength(poly), ref, 1e-6);
  }
}

TEST(VoronoiRoadmap, AStarFromEdgeAnchorsMatchesDijkstra) {
  const auto& rm = defaultRoadmap();
  std::mt19937 rng(5);
  const int E = static_cast<int>(rm.edges().size());
  for (int k = 0; k < 300; ++k) {
    RoadmapAnchor a, b;
    a.edge = rng() % E;
    b.edge = rng() % E;
    const auto& ea = rm.edges()[a.edge];
    const auto& eb = rm.edges()[b.edge];
    a.index = rng() % ea.polyline.size();
    b.index = rng() % eb.polyline.size();
    a.position = ea.polyline[a.index];
    b.position = eb.polyline[b.index];
    const double sa = ea.arcLength[a.index], sb = eb.arcLength[b.index];
    double ref = std::numeric_limits<double>::infinity();
    if (a.edge == b.edge) ref = std::abs(sa - sb);
    for (const auto& [na, ca] : {std::pair{ea.a, sa}, std::pair{ea.b, ea.length - sa}})
      for (const auto& [nb, cb] : {std::pair{eb.a, sb}, std::pair{eb.b, eb.length - sb}})
        ref = std::min(ref, ca + bruteForce(rm, na, nb) + cb);
    double len = -1;
    const auto poly = rm.roadmapRoute(a, b, nullptr, &len);
    EXPECT_NEAR(len, ref, 1e-9) << "edge " << a.edge << "[" << a.index << "] -> edge " << b.edge
                                << "[" << b.index << "]";
    EXPECT_NEAR(polylineLength(poly), ref, 1e-6);
    EXPECT_LT((poly.front() - a.position).norm(), 1e-12);
    EXPECT_LT((poly.back() - b.position).norm(), 1e-12);
  }
}

TEST(VoronoiRoadmap, TwoRoutesTakesTheShorterAndDetoursWhenBlocked) {
  auto map = emptyMap(0, 0, 10, 6);
  map.obstacles.push_back(box("block", 3, 1.2, 7, 3.8));
  {
    VoronoiRoadmap rm(map);
    const BasePath p = rm.plan(Vec2(1, 2.5), Vec2(9, 2.5));
    double maxY = -1;
    for (const auto& q : p.points) {
      if (q.x() > 3.2 && q.x() < 6.8) maxY = std::max(maxY, q.y());
    }
    EXPECT_LT(maxY, 1.2) << "should pass below the block (shorter)";
  }
  map.obstacles.push_back(box("gate", 4.9, 0.0, 5.1, 0.9));  // leaves 0.3 m < 2 x 0.33 m
  VoronoiRoadmap rm(map);
  const BasePath p = rm.plan(Vec2(1, 2.5), Vec2(9, 2.5));
  double minY = 10;
  for (const auto& q : p.points) {
    if (q.x() > 3.2 && q.x() < 6.8) minY = std::min(minY, q.y());
  }
  EXPECT_GT(minY, 3.8) << "the bottom passage is closed; must go over the top";
  EXPECT_GE(p.minClearance, rm.inflationRadius() - 1e-9);
}

TEST(VoronoiRoadmap, RetractionAscendsOntoTheRoadmap) {
  const auto& rm = defaultRoadmap();
  const auto& g = rm.grid();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> ux(-0.7, 8.2), uy(-0.95, 10.15);
  int tried = 0;
  for (int k = 0; k < 2000 && tried < 300; ++k) {
    const Vec2 q(ux(rng), uy(rng));
    if (!rm.checkPoint(q).empty()) continue;
    ++tried;
    const Retraction r = rm.retract(q);
    ASSERT_GE(r.path.size(), 2u);
    EXPECT_TRUE(rm.onRoadmap(g.cellAt(r.path.back())));
    // Strict ascent between cell centres; the final snap onto the thinned ridge may lose at
    // most one cell of clearance.
    for (std::size_t i = 2; i + 1 < r.clearances.size(); ++i)
      EXPECT_GT(r.clearances[i], r.clearances[i - 1]) << "from " << q.transpose();
    if (r.clearances.size() > 2) {
      EXPECT_GE(r.clearances.back(), r.clearances[r.clearances.size() - 2] - g.resolution());
    }
    for (double c : r.clearances)
      EXPECT_GE(c, 0.9 * rm.inflationRadius());
  }
  EXPECT_GT(tried, 100);
  // r(q) = q on the roadmap.
  const Vec2 on = rm.edges().front().polyline[rm.edges().front().polyline.size() / 2];
  EXPECT_LE(rm.retract(on).path.size(), 2u);
}

TEST(VoronoiRoadmap, UnreachableGoalsGiveClearErrors) {
  const auto& rm = defaultRoadmap();
  std::string msg;
  EXPECT_EQ(codeOf([&] { rm.plan(Vec2(0, 0), Vec2(4.0, 3.45)); }, &msg), ErrorCode::kNoSolution);
  EXPECT_NE(msg.find("goal (4.000, 3.450)"), std::string::npos) << msg;
  EXPECT_NE(msg.find("tub_b1"), std::string::npos) << msg;
  EXPECT_EQ(codeOf([&] { rm.plan(Vec2(0, 0), Vec2(20.0, 3.0)); }, &msg), ErrorCode::kNoSolution);
  EXPECT_NE(msg.find("outside the map bounds"), std::string::npos) << msg;
  EXPECT_EQ(codeOf([&] { rm.plan(Vec2(0, 0), Vec2(4.0, -0.9)); }, &msg), ErrorCode::kNoSolution);
  EXPECT_NE(msg.find("inflation radius"), std::string::npos) << msg;
  EXPECT_NE(msg.find("wall_right"), std::string::npos) << msg;
  EXPECT_EQ(codeOf([&] { rm.plan(Vec2(0, std::nan("")), Vec2(4.0, 2.3)); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([&] { rm.plan(Vec2(4.0, 1.1), Vec2(0, 0)); }, &msg), ErrorCode::kNoSolution);
  EXPECT_NE(msg.find("start"), std::string::npos) << msg;

  // Centre clear of the inflated wall, but the rear of the rectangle in the front wall.
  EXPECT_EQ(codeOf([&] { rm.plan(Vec2(-0.38, 2.0), Vec2(4.0, 2.3)); }, &msg),
            ErrorCode::kNoSolution);
  EXPECT_NE(msg.find("start (-0.380, 2.000)"), std::string::npos) << msg;
  EXPECT_NE(msg.find("wall_front"), std::string::npos) << msg;

  // A wall across the map: two components.
  auto map = emptyMap(0, 0, 10, 4);
  map.obstacles.push_back(box("partition", 4.9, 0, 5.1, 4, "wall"));
  VoronoiRoadmap split(map);
  EXPECT_EQ(split.componentCount(), 2);
  EXPECT_EQ(codeOf([&] { split.plan(Vec2(1, 2), Vec2(9, 2)); }, &msg), ErrorCode::kNoSolution);
  EXPECT_NE(msg.find("not connected"), std::string::npos) << msg;
}

TEST(VoronoiRoadmap, PlannedPathsAreDrivable) {
  const auto& rm = defaultRoadmap();
  const std::vector<Vec2> goals{{7.5, 4.6}, {4.0, 9.2}, {1.0, 6.9}, {7.7, -0.2}, {0.0, 0.0}};
  for (const auto& goal : goals)
    for (auto sm : {Smoothing::kNone, Smoothing::kMovingAverage, Smoothing::kShortcut}) {
      PlanOptions o;
      o.smoothing = sm;
      const BasePath p = rm.plan(Vec2(0, 0), goal, o);
      EXPECT_EQ(p.points.front(), Vec2(0, 0));
      EXPECT_EQ(p.points.back(), goal);
      EXPECT_GE(p.minClearance, rm.inflationRadius() - 1e-6) << goal.transpose();
      EXPECT_GT(p.minFootprintClearance, 0.0);
      EXPECT_GE(p.length + 1e-9, (goal - Vec2(0, 0)).norm());
    }
  // Smoothing shortens the raw staircase.
  PlanOptions raw, avg;
  raw.smoothing = Smoothing::kNone;
  raw.simplifyTolerance = 0;
  EXPECT_LT(rm.plan(Vec2(0, 0), Vec2(7.5, 4.6), avg).length,
            rm.plan(Vec2(0, 0), Vec2(7.5, 4.6), raw).length);
}

TEST(VoronoiRoadmap, RejectsBadOptionsAndHandlesNoFreeSpace) {
  const auto map = emptyMap(0, 0, 10, 4);
  RoadmapOptions o;
  o.resolution = 0.0;
  EXPECT_EQ(codeOf([&] { VoronoiRoadmap rm(map, o); }), ErrorCode::kInvalidArgument);
  o = {};
  o.safetyMargin = -0.1;
  EXPECT_EQ(codeOf([&] { VoronoiRoadmap rm(map, o); }), ErrorCode::kInvalidArgument);
  o = {};
  o.resolution = 1e-4;  // 100000 x 40000 cells
  EXPECT_EQ(codeOf([&] { VoronoiRoadmap rm(map, o); }), ErrorCode::kInvalidArgument);
  // A 0.5 m wide room: nothing wide enough for the platform.
  VoronoiRoadmap narrow(emptyMap(0, 0, 5, 0.5));
  EXPECT_TRUE(narrow.nodes().empty());
  std::string msg;
  EXPECT_EQ(codeOf([&] { narrow.plan(Vec2(1, 0.25), Vec2(4, 0.25)); }, &msg),
            ErrorCode::kNoSolution);
  EXPECT_NE(msg.find("start (1.000, 0.250)"), std::string::npos) << msg;
}

TEST(VoronoiRoadmap, DefaultWorldPicture) {
  const auto& rm = defaultRoadmap();
  const auto path = rm.plan(Vec2(0, 0), Vec2(7.5, 4.6));
  RoadmapDrawing d;
  d.paths.push_back(path.points);
  d.poses.push_back({0, 0, 0});
  d.poses.push_back({7.5, 4.6, 0});
  d.pixelsPerCell = 3;
  const std::string file = std::string(FIORE_TEST_OUTPUT_DIR) + "/base_roadmap_default.png";
  writeRoadmapPng(rm, file, d);
  std::printf("roadmap: %zu nodes, %zu edges; dock -> (7.5, 4.6): %.3f m, min clearance %.3f m\n",
              rm.nodes().size(), rm.edges().size(), path.length, path.minClearance);
  EXPECT_EQ(codeOf([&] { writeRoadmapPng(rm, "/nonexistent_dir/x.png"); }),
            ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace fiore::planner
