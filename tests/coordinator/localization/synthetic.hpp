#pragma once
// Test helpers: exact 2-D ray casting against polygons (independent of the matcher's field) and
// small synthetic floor maps.
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/robot_interface.hpp"
#include "worlds/world.hpp"

namespace fiore::coordinator::testing {

inline worlds::MapPolygon box(const std::string& name, const std::string& kind, double x0,
                              double y0, double x1, double y1) {
  return {name, kind, {Vec2(x0, y0), Vec2(x1, y0), Vec2(x1, y1), Vec2(x0, y1)}};
}

// A closed room [x0, x1] x [y0, y1] with 0.1 m walls.
inline void addRoom(worlds::FloorMap& m, double x0, double y0, double x1, double y1) {
  const double t = 0.1;
  m.boundsMin = Vec2(x0, y0);
  m.boundsMax = Vec2(x1, y1);
  m.obstacles.push_back(box("wall_front", "wall", x0 - t, y0 - t, x0, y1 + t));
  m.obstacles.push_back(box("wall_back", "wall", x1, y0 - t, x1 + t, y1 + t));
  m.obstacles.push_back(box("wall_right", "wall", x0, y0 - t, x1, y0));
  m.obstacles.push_back(box("wall_left", "wall", x0, y1, x1, y1 + t));
}

// A room with two long benches (kind "obstacle": taller than the scan plane) and a dock: every
// pose well constrained.
inline worlds::FloorMap roomMap() {
  worlds::FloorMap m;
  addRoom(m, -1.0, -3.0, 8.0, 3.0);
  m.obstacles.push_back(box("bench_a", "obstacle", 1.0, 1.0, 6.0, 1.3));
  m.obstacles.push_back(box("bench_b", "obstacle", 1.0, -1.3, 6.0, -1.0));
  m.obstacles.push_back(box("dock", "dock", -1.0, -0.35, -0.7, 0.35));
  m.obstacles.push_back(box("canopy_a", "canopy", 1.0, 0.9, 6.0, 1.4));
  return m;
}

// A long corridor (60 m, 2.4 m wide): from its middle a 10 m scanner sees two parallel walls.
inline worlds::FloorMap corridorMap() {
  worlds::FloorMap m;
  addRoom(m, -30.0, -1.2, 30.0, 1.2);
  return m;
}

inline double rayPolygon(const Vec2& o, const Vec2& d, const std::vector<Vec2>& v) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < v.size(); ++i) {
    const Vec2 a = v[i], b = v[(i + 1) % v.size()];
    const Vec2 e = b - a;
    const double den = d.x() * e.y() - d.y() * e.x();
    if (std::abs(den) < 1e-15) continue;
    const Vec2 w = a - o;
    const double t = (w.x() * e.y() - w.y() * e.x()) / den;
    const double s = (w.x() * d.y() - w.y() * d.x()) / den;
    if (t > 0 && s >= 0 && s <= 1) best = std::min(best, t);
  }
  return best;
}

// A scan of the polygons whose kind is not "canopy" (plus `extra`) from the base pose, laser at
// X_Base_Laser (planar part), with Gaussian range noise.
inline LaserScan rayCast(const worlds::FloorMap& map, const Pose2D& base, const Pose& X_Base_Laser,
                         double noise, std::uint64_t seed,
                         const std::vector<worlds::MapPolygon>& extra = {}, int beams = 541,
                         double rangeMax = 10.0) {
  LaserScan s;
  s.angleMin = -2.35619449;
  s.angleMax = 2.35619449;
  s.angleIncrement = (s.angleMax - s.angleMin) / (beams - 1);
  s.rangeMin = 0.05;
  s.rangeMax = rangeMax;
  const Vec3 t = X_Base_Laser.translation();
  const double laserYaw = std::atan2(X_Base_Laser.linear()(1, 0), X_Base_Laser.linear()(0, 0));
  const double c = std::cos(base.yaw), sn = std::sin(base.yaw);
  const Vec2 o(base.x + c * t.x() - sn * t.y(), base.y + sn * t.x() + c * t.y());
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int k = 0; k < beams; ++k) {
    const double a = base.yaw + laserYaw + s.angleMin + k * s.angleIncrement;
    const Vec2 d(std::cos(a), std::sin(a));
    double r = std::numeric_limits<double>::infinity();
    for (const auto& p : map.obstacles)
      if (p.kind != "canopy") r = std::min(r, rayPolygon(o, d, p.vertices));
    for (const auto& p : extra)
      r = std::min(r, rayPolygon(o, d, p.vertices));
    if (std::isfinite(r)) r += noise * g(rng);
    s.ranges.push_back(r <= rangeMax && r >= s.rangeMin ? static_cast<float>(r)
                                                        : std::numeric_limits<float>::infinity());
  }
  return s;
}

}  // namespace fiore::coordinator::testing
