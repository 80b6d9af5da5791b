#pragma once
// Where the base stops for each plant (thesis Fig. 3.9), the lateral approach toward the bed
// (thesis 3.4, Fig. 3.11), and the thesis' alternative of a hand-written path (Fig. 3.10).

#include <string>
#include <vector>

#include "planner/base/base_types.hpp"
#include "planner/base/voronoi_roadmap.hpp"
#include "worlds/world.hpp"

namespace fiore::planner {

struct StopPointOptions {
  // base_link x of the arm shoulder (RobotDescription::X_Base_ArmBase.translation().x(); the
  // URDF has 0.22 m): the base stops with the shoulder abreast of the stem. 0 stops the
  // platform centre there.
  double armOffsetX = 0.0;
  // Stop on both aisles next to a plant even when all its flowers face one of them.
  bool bothSides = false;
};

struct PlantStop {
  std::string plantId;
  int bed = 0;
  int aisle = 0;           // the aisle the stop lies in
  int side = 0;            // +1: the plant is on the base's left (+y of base_link), -1: right
  int flowersFacing = 0;   // flowers of the plant facing this aisle
  Pose2 X_MapBase;         // on the roadmap, heading along the aisle (+x)
  double clearance = 0.0;  // gamma at the stop, m
  RoadmapAnchor anchor;    // where it sits on the roadmap
};

// One stop per (plant, aisle its flowers face); throws fiore::Error(kNoSolution) naming the
// plant when its aisle has no roadmap at that x or the stop pose is not drivable.
std::vector<PlantStop> plantStopPoints(const VoronoiRoadmap& roadmap,
                                       const worlds::WorldData& world,
                                       const StopPointOptions& options = {});

struct LateralApproachOptions {
  double standOff = 0.10;  // m kept between the platform side and the tub (worlds ReachModel)
  double maxTravel = 2.0;  // m, give up beyond this
  double step = 0.01;      // m, sampling of the returned motions
  // Polygons the approach may enter: the canopy (leaves yield to the platform).
  std::vector<std::string> passableKinds{"canopy"};
};

struct LateralApproach {
  Pose2 X_MapStop;         // where it starts (a stop point)
  Pose2 X_MapApproach;     // where it ends: side standOff from the nearest obstacle
  double travel = 0.0;     // m along base_link +/- y
  double clearance = 0.0;  // exact distance platform rectangle - nearest non-passable polygon
  std::string limitingObstacle;
  std::vector<Pose2> approach;  // stop -> approach, pure sideways translation, fixed heading
  std::vector<Pose2> retreat;   // approach -> stop
};

// Sideways translation (base_link y) from the stop toward side (+1 left, -1 right) until the
// rectangle is standOff from the nearest non-passable polygon (exact polygon distance, not the
// grid). Throws kNoSolution when the start is already closer than standOff or nothing stops the
// travel within maxTravel; kInvalidArgument for side not +/-1 or bad options.
LateralApproach lateralApproach(const worlds::FloorMap& map, const PlatformFootprint& footprint,
                                const Pose2& X_MapStop, int side,
                                const LateralApproachOptions& options = {});

struct HandWrittenPathOptions {
  double heading = 0.0;          // rad, held along the path
  double footprintMargin = 0.0;  // m the rectangle must keep from obstacles
};

// Validates a user-given polyline (thesis Fig. 3.10): at least two finite waypoints inside the
// map, no repeated consecutive waypoint, and the platform rectangle at the held heading clear
// of every obstacle along each segment (checked every half cell). Returns it as a BasePath.
// Throws kInvalidArgument (malformed) or kNoSolution (collision) naming waypoint/segment, the
// point and the obstacle.
BasePath validateHandWrittenPath(const VoronoiRoadmap& roadmap, const std::vector<Vec2>& waypoints,
                                 const HandWrittenPathOptions& options = {});

// Exact distance between two simple polygons (0 when they overlap).
double polygonDistance(const std::vector<Vec2>& a, const std::vector<Vec2>& b);

}  // namespace fiore::planner
