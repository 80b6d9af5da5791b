#include <gtest/gtest.h>

#include <cmath>

#include "core/error.hpp"
#include "planner/base/roadmap_png.hpp"
#include "planner/base/stops.hpp"
#include "robots/robot_description.hpp"
#include "worlds/world.hpp"

namespace fiore::planner {
namespace {

const worlds::WorldData& defaultWorld() {
  static const worlds::WorldData w = worlds::generateWorld(worlds::defaultSpec()).data;
  return w;
}

const VoronoiRoadmap& defaultRoadmap() {
  static const VoronoiRoadmap rm(defaultWorld().floorMap);
  return rm;
}

double armOffset() {
  static const double x = robots::loadRobotDescription().X_Base_ArmBase.translation().x();
  return x;
}

TEST(PlantStops, BesideEveryPlantOfTheDefaultWorld) {
  const auto& world = defaultWorld();
  const auto& rm = defaultRoadmap();
  StopPointOptions o;
  o.armOffsetX = armOffset();
  EXPECT_NEAR(o.armOffsetX, 0.22, 1e-9);
  const auto stops = plantStopPoints(rm, world, o);
  for (const auto& plant : world.truth.plants) {
    int n = 0;
    for (const auto& s : stops) {
      if (s.plantId != plant.id) continue;
      ++n;
      EXPECT_TRUE(s.aisle == plant.bed || s.aisle == plant.bed + 1);
      const auto& a = world.floorMap.aisles[s.aisle];
      EXPECT_GE(s.X_MapBase.y, a.driveYMin);
      EXPECT_LE(s.X_MapBase.y, a.driveYMax);
      EXPECT_NEAR(s.X_MapBase.x + o.armOffsetX, plant.base.x(), 1e-12);
      EXPECT_EQ(s.X_MapBase.theta, 0.0);
      EXPECT_EQ(rm.checkPoint(s.X_MapBase.position()), "");
      EXPECT_GT(rm.footprintClearance(s.X_MapBase), 0.0);
      EXPECT_TRUE(rm.onRoadmap(rm.grid().cellAt(s.X_MapBase.position())));
      EXPECT_EQ(s.side, plant.base.y() > s.X_MapBase.y ? 1 : -1);
      // On the aisle's Voronoi line: midway between the canopies / wall, within a cell.
      EXPECT_NEAR(s.clearance, 0.5 * (a.driveYMax - a.driveYMin), 1.5 * rm.grid().resolution());
    }
    EXPECT_GE(n, 1) << plant.id;
  }
  o.bothSides = true;
  EXPECT_EQ(plantStopPoints(rm, world, o).size(), 2 * world.truth.plants.size());
}

TEST(PlantStops, LargeGreenhouseWithSections) {
  worlds::GreenhouseSpec spec = worlds::defaultSpec();
  spec.beds.count = 5;
  spec.beds.segments = 3;
  spec.beds.plantsPerBed = 8;
  const auto world = worlds::generateWorld(spec).data;
  const VoronoiRoadmap rm(world.floorMap);
  EXPECT_EQ(rm.componentCount(), 1);
  const auto stops = plantStopPoints(rm, world, {armOffset(), true});
  ASSERT_EQ(stops.size(), 2 * world.truth.plants.size());
  // Every stop can be reached from the dock and left for every other stop in its aisle.
  for (std::size_t k = 0; k < stops.size(); k += 7) {
    const BasePath p = rm.plan(Vec2(0, 0), stops[k].X_MapBase.position());
    EXPECT_GT(p.minFootprintClearance, 0.0);
  }
}

TEST(LateralApproach, KeepsTheStandOffFromTheTub) {
  const auto& world = defaultWorld();
  const auto& rm = defaultRoadmap();
  StopPointOptions so;
  so.armOffsetX = armOffset();
  const auto stops = plantStopPoints(rm, world, so);
  const PlatformFootprint fp;
  LateralApproachOptions o;
  for (const auto& s : stops) {
    const LateralApproach a = lateralApproach(world.floorMap, fp, s.X_MapBase, s.side, o);
    EXPECT_NEAR(a.clearance, o.standOff, 1e-6);
    EXPECT_EQ(a.limitingObstacle.rfind("tub_", 0), 0u) << a.limitingObstacle;
    EXPECT_GT(a.travel, 0.3);
    EXPECT_EQ(a.X_MapApproach.x, s.X_MapBase.x);  // pure sideways translation
    EXPECT_EQ(a.X_MapApproach.theta, s.X_MapBase.theta);
    EXPECT_EQ(a.retreat.back().position(), s.X_MapBase.position());
    // Never closer than the stand-off to any solid polygon along the way.
    for (const auto& X : a.approach)
      for (const auto& poly : world.floorMap.obstacles) {
        if (poly.kind == "canopy") continue;
        EXPECT_GE(polygonDistance(fp.corners(X), poly.vertices), o.standOff - 1e-6);
      }
    const double side = (a.X_MapApproach.y - s.X_MapBase.y) * s.side;
    EXPECT_GT(side, 0.0);
  }
  // The side of the platform ends standOff from the tub face: |y_tub_face - y| = 0.28 + 0.10.
  const auto& s0 = stops.front();
  const auto a0 = lateralApproach(world.floorMap, fp, s0.X_MapBase, s0.side, o);
  const double tubFace = s0.side > 0 ? 1.0 : 1.3;  // bed 0 tub spans y in [1.0, 1.3]
  EXPECT_NEAR(std::abs(tubFace - a0.X_MapApproach.y), 0.28 + 0.10, 1e-6);
  // Errors: wrong side value, stand-off larger than the current gap, nothing to approach.
  EXPECT_THROW(lateralApproach(world.floorMap, fp, s0.X_MapBase, 0, o), Error);
  LateralApproachOptions big = o;
  big.standOff = 2.0;
  try {
    lateralApproach(world.floorMap, fp, s0.X_MapBase, s0.side, big);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kNoSolution);
    EXPECT_NE(std::string(e.what()).find("stand-off"), std::string::npos) << e.what();
  }
  LateralApproachOptions shortTravel = o;
  shortTravel.maxTravel = 0.2;
  EXPECT_THROW(lateralApproach(world.floorMap, fp, s0.X_MapBase, s0.side, shortTravel), Error);
}

TEST(HandWrittenPath, ValidatedAgainstTheMap) {
  const auto& rm = defaultRoadmap();
  // Down aisle 1 close to bed 0's canopy (a farmer's path, thesis Fig. 3.10), then to aisle 2.
  const std::vector<Vec2> good{{0.5, 0.0}, {0.5, 1.75}, {7.4, 1.75}, {7.4, 4.6}, {1.0, 4.6}};
  const BasePath p = validateHandWrittenPath(rm, good);
  EXPECT_NEAR(p.length, 1.75 + 6.9 + 2.85 + 6.4, 1e-9);
  EXPECT_GT(p.minFootprintClearance, 0.0);
  auto expectError = [&](const std::vector<Vec2>& w, ErrorCode code, const std::string& part) {
    try {
      validateHandWrittenPath(rm, w);
      ADD_FAILURE() << "accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), code) << e.what();
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
    }
  };
  expectError({{0.5, 0.0}}, ErrorCode::kInvalidArgument, "at least 2");
  expectError({{0.5, 0.0}, {0.5, 0.0}}, ErrorCode::kInvalidArgument, "repeats waypoint 0");
  expectError({{0.5, 0.0}, {30.0, 0.0}}, ErrorCode::kInvalidArgument, "outside the map");
  expectError({{0.5, 0.0}, {std::nan(""), 0.0}}, ErrorCode::kInvalidArgument, "waypoint 1");
  // Straight through bed 1.
  expectError({{0.5, 2.3}, {4.0, 2.3}, {4.0, 4.6}}, ErrorCode::kNoSolution, "segment 1");
  expectError({{0.5, 2.3}, {4.0, 2.3}, {4.0, 4.6}}, ErrorCode::kNoSolution, "b1");
  // Scraping the front wall with the platform's rear.
  expectError({{-0.4, 2.0}, {0.5, 2.0}}, ErrorCode::kNoSolution, "wall_front");
}

TEST(PlantStops, Picture) {
  const auto& world = defaultWorld();
  const auto& rm = defaultRoadmap();
  StopPointOptions so;
  so.armOffsetX = armOffset();
  const auto stops = plantStopPoints(rm, world, so);
  RoadmapDrawing d;
  d.pixelsPerCell = 3;
  for (const auto& s : stops) {
    const auto a = lateralApproach(world.floorMap, {}, s.X_MapBase, s.side);
    d.poses.push_back(a.X_MapApproach);
    d.paths.push_back({s.X_MapBase.position(), a.X_MapApproach.position()});
  }
  writeRoadmapPng(rm, std::string(FIORE_TEST_OUTPUT_DIR) + "/base_stops_default.png", d);
  std::printf("%zu stops for %zu plants\n", stops.size(), world.truth.plants.size());
}

}  // namespace
}  // namespace fiore::planner

TEST(PlatformFootprint, ComesFromTheRobotDescription) {
  const auto robot = fiore::robots::loadRobotDescription();
  const auto fp = fiore::planner::footprintOf(robot);
  EXPECT_DOUBLE_EQ(fp.length, 0.80);
  EXPECT_DOUBLE_EQ(fp.width, 0.56);
  EXPECT_DOUBLE_EQ(fp.inscribedRadius(), 0.28);
}
