// The mission's pure parts: stops, serpentine visiting order, blocked-corridor detection and
// the return-charge estimate.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>

#include "coordinator/mission/mission_plan.hpp"
#include "core/error.hpp"
#include "planner/base/voronoi_roadmap.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

using namespace fiore;
using namespace fiore::coordinator;

namespace {

constexpr double kArm = 0.22;

worlds::WorldData smallWorld(int beds, int plants, std::uint64_t seed = 3) {
  worlds::GreenhouseSpec spec = worlds::defaultSpec();
  spec.beds.count = beds;
  spec.beds.plantsPerBed = plants;
  spec.seed = seed;
  return worlds::generateWorld(spec).data;
}

Vec2 rot(const Vec2& p, double a) {
  return Vec2(std::cos(a) * p.x() - std::sin(a) * p.y(), std::sin(a) * p.x() + std::cos(a) * p.y());
}

}  // namespace

TEST(PlanStops, OneStopPerPlantAndAisleIgnoringFlowers) {
  const worlds::WorldData w = smallWorld(2, 5);
  const planner::VoronoiRoadmap roadmap(w.floorMap);
  const auto stops = planStops(roadmap, w, kArm);
  // Every bed has an aisle on both sides: 2 stops per plant.
  ASSERT_EQ(stops.size(), 2 * w.truth.plants.size());
  std::set<std::string> keys;
  for (const auto& s : stops) {
    EXPECT_TRUE(keys.insert(s.key).second) << s.key;
    EXPECT_TRUE(s.skipReason.empty()) << s.key << ": " << s.skipReason;
    const auto& aisle = w.floorMap.aisles.at(s.aisle);
    EXPECT_TRUE(s.aisle == s.bed || s.aisle == s.bed + 1);
    for (int h = 0; h < 2; ++h) {
      const auto& X = s.candidate[h];
      EXPECT_NEAR(X.x, s.plantX + (h == 0 ? -kArm : kArm), 1e-9);
      EXPECT_GE(X.y, aisle.driveYMin);
      EXPECT_LE(X.y, aisle.driveYMax);
      EXPECT_TRUE(roadmap.checkPoint(X.position()).empty());
    }
  }
  // No ground truth steers it: the same stops without the flowers.
  worlds::WorldData blind = w;
  blind.truth.flowers.clear();
  const auto again = planStops(roadmap, blind, kArm);
  ASSERT_EQ(again.size(), stops.size());
  for (std::size_t i = 0; i < stops.size(); ++i) {
    EXPECT_EQ(again[i].key, stops[i].key);
    EXPECT_DOUBLE_EQ(again[i].X_MapStop.y, stops[i].X_MapStop.y);
  }
}

TEST(PlanStops, UnusableStopKeepsAReason) {
  worlds::WorldData w = smallWorld(1, 4);
  // A crate on aisle 0 right where plant 2's stop would be.
  const auto& p = w.truth.plants.at(2);
  const auto& a0 = w.floorMap.aisles.at(0);
  worlds::MapPolygon crate;
  crate.name = "crate";
  crate.kind = "obstacle";
  const double x0 = p.base.x() - 0.5, x1 = p.base.x() + 0.5;
  crate.vertices = {{x0, a0.yMin}, {x1, a0.yMin}, {x1, a0.yMax}, {x0, a0.yMax}};
  w.floorMap.obstacles.push_back(crate);
  const planner::VoronoiRoadmap roadmap(w.floorMap);
  const auto stops = planStops(roadmap, w, kArm);
  int skipped = 0;
  for (const auto& s : stops) {
    if (s.plantId == p.id && s.aisle == 0) {
      EXPECT_FALSE(s.candidateSkip[0].empty());
      EXPECT_FALSE(s.candidateSkip[1].empty());
      ++skipped;
    } else if (s.aisle == 1) {
      EXPECT_TRUE(s.skipReason.empty()) << s.key << ": " << s.skipReason;
    }
  }
  EXPECT_EQ(skipped, 1);
}

TEST(OrderStops, SerpentineFromTheDockAisle) {
  const worlds::WorldData w = smallWorld(3, 6);
  const planner::VoronoiRoadmap roadmap(w.floorMap);
  auto stops = planStops(roadmap, w, kArm);
  const auto order = orderStops(stops, w.floorMap, kArm);
  ASSERT_EQ(order.size(), stops.size());
  std::set<int> seen(order.begin(), order.end());
  EXPECT_EQ(seen.size(), stops.size());  // a permutation
  // Aisles visited in blocks 0, 1, 2, 3 (dock in aisle 0), alternating directions.
  int lastAisle = -1, blocks = 0;
  double lastX = 0;
  for (int i : order) {
    const auto& s = stops[i];
    if (s.aisle != lastAisle) {
      EXPECT_EQ(s.aisle, lastAisle + 1);
      lastAisle = s.aisle;
      ++blocks;
    } else {
      const bool forward = (blocks % 2) == 1;
      if (forward) {
        EXPECT_GE(s.X_MapStop.x, lastX - 1e-9);
      } else {
        EXPECT_LE(s.X_MapStop.x, lastX + 1e-9);
      }
    }
    lastX = s.X_MapStop.x;
    const bool forward = (blocks % 2) == 1;
    EXPECT_NEAR(s.X_MapStop.theta, forward ? 0.0 : 3.14159265358979323846, 1e-12);
    EXPECT_NEAR(s.X_MapStop.x, s.plantX + (forward ? -kArm : kArm), 1e-9);
    // side: the stem on the base's left (+y of base_link) iff side = +1.
    const Vec2 left(-std::sin(s.X_MapStop.theta), std::cos(s.X_MapStop.theta));
    const double l = left.dot(s.stem.head<2>() - s.X_MapStop.position());
    EXPECT_EQ(s.side, l > 0 ? 1 : -1) << s.key;
  }
  EXPECT_EQ(blocks, 4);
}

TEST(CorridorBlocked, DetectsOnlyWhatLiesAheadInTheCorridor) {
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> ang(-3.1, 3.1), off(-5, 5), noise(-0.01, 0.01);
  for (int trial = 0; trial < 30; ++trial) {
    const double a = ang(rng);
    const Vec2 o(off(rng), off(rng));
    auto T = [&](const Vec2& p) { return Vec2(o + rot(p, a)); };
    const std::vector<Vec2> path{T({0, 0}), T({5, 0}), T({10, 0})};
    const Vec2 pos = T({1.0, 0.05});
    // A face of a crate 2 m ahead across the corridor.
    std::vector<Vec2> face;
    for (int k = 0; k < 12; ++k)
      face.push_back(T({3.0 + noise(rng), -0.3 + 0.05 * k}));
    const auto b = corridorBlocked(face, path, pos);
    ASSERT_TRUE(b.has_value()) << trial;
    EXPECT_EQ(b->points, 12);
    EXPECT_NEAR(b->alongPath, 2.0, 0.05);
    for (const auto& p : face)
      EXPECT_TRUE(planner::pointInPolygon(p, b->polygon));
    // The box extends away from the robot (the unseen depth of the crate).
    EXPECT_TRUE(planner::pointInPolygon(T({3.2, 0.0}), b->polygon));
    EXPECT_FALSE(planner::pointInPolygon(T({2.8, 0.0}), b->polygon));
    // Known already: ignored.
    EXPECT_FALSE(corridorBlocked(face, path, pos, {}, {b->polygon}).has_value());
    // Beside the corridor, behind the robot, beyond the lookahead, too few: nothing.
    std::vector<Vec2> side, behind, far, few(face.begin(), face.begin() + 4);
    for (int k = 0; k < 12; ++k) {
      side.push_back(T({3.0, 0.8 + 0.05 * k}));
      behind.push_back(T({0.2, -0.3 + 0.05 * k}));
      far.push_back(T({4.5, -0.3 + 0.05 * k}));
    }
    EXPECT_FALSE(corridorBlocked(side, path, pos).has_value());
    EXPECT_FALSE(corridorBlocked(behind, path, pos).has_value());
    EXPECT_FALSE(corridorBlocked(far, path, pos).has_value());
    EXPECT_FALSE(corridorBlocked(few, path, pos).has_value());
    CorridorOptions longer;
    longer.lookahead = 5.0;
    EXPECT_TRUE(corridorBlocked(far, path, pos, longer).has_value());
  }
  EXPECT_FALSE(corridorBlocked({}, {{0, 0}, {1, 0}}, {0, 0}).has_value());
  EXPECT_FALSE(corridorBlocked({{0.5, 0}}, {}, {0, 0}).has_value());
}

TEST(ReturnCharge, ClosedFormAndBadInput) {
  // 10 m at 0.5 m/s = 20 s at 1e-4/s, plus 0.002 per metre; x1.5.
  EXPECT_NEAR(returnChargeNeeded(10, 0.002, 1e-4, 0.5, 1.5), 1.5 * (0.02 + 0.002), 1e-12);
  EXPECT_DOUBLE_EQ(returnChargeNeeded(0, 0.1, 0.1, 0.5), 0.0);
  EXPECT_THROW(returnChargeNeeded(-1, 0, 0, 0.5), Error);
  EXPECT_THROW(returnChargeNeeded(1, 0, 0, 0.0), Error);
  EXPECT_THROW(returnChargeNeeded(1, 0, 0, 0.5, 0.5), Error);
  EXPECT_THROW(returnChargeNeeded(std::nan(""), 0, 0, 0.5), Error);
}
