#pragma once
// Small synthetic floor maps for the base planner tests.

#include <string>

#include "worlds/world.hpp"

namespace fiore::planner::test {

inline worlds::MapPolygon box(const std::string& name, double x0, double y0, double x1, double y1,
                              const std::string& kind = "obstacle") {
  return {name, kind, {Vec2(x0, y0), Vec2(x1, y0), Vec2(x1, y1), Vec2(x0, y1)}};
}

inline worlds::FloorMap emptyMap(double x0, double y0, double x1, double y1) {
  worlds::FloorMap m;
  m.boundsMin = Vec2(x0, y0);
  m.boundsMax = Vec2(x1, y1);
  return m;
}

}  // namespace fiore::planner::test
