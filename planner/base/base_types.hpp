#pragma once
// Small vocabulary of the base planner: planar poses and the platform footprint.

#include <cmath>
#include <vector>

#include "core/geometry.hpp"

namespace fiore::robots {
struct RobotDescription;
}

namespace fiore::planner {

// Planar pose of base_link in map (x, y, heading theta about z).
struct Pose2 {
  double x = 0.0, y = 0.0, theta = 0.0;
  Vec2 position() const { return Vec2(x, y); }
};

// The platform's rectangle in base_link, centred on the origin. The defaults are fiore_mm's
// (DESIGN.md section 4); footprintOf() reads them from a loaded robot description.
struct PlatformFootprint {
  double length = 0.80;  // along base_link x
  double width = 0.56;   // along base_link y
  double inscribedRadius() const { return 0.5 * std::min(length, width); }
  double circumscribedRadius() const { return 0.5 * std::hypot(length, width); }
  // Corners (CCW) in map for a base pose.
  std::vector<Vec2> corners(const Pose2& X_MapBase) const;
};

PlatformFootprint footprintOf(const robots::RobotDescription& robot);

// Even-odd rule; the polygon is a closed ring given without repeating its first vertex.
bool pointInPolygon(const Vec2& p, const std::vector<Vec2>& poly);

// Wraps an angle to (-pi, pi].
double wrapAngle(double a);

}  // namespace fiore::planner
