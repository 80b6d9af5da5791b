// Test helpers shared by the moveit tests: uniform points on mesh triangles and the distance
// from a point to the nearest of several convex hulls (GJK, planner/moveit/convex_distance.hpp).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <random>
#include <vector>

#include "planner/moveit/convex_distance.hpp"

namespace fiore::planner::moveit::test {

// A uniform point on triangle (a, b, c): the unit square folded onto the triangle.
template <class Rng>
Vec3 pointOnTriangle(const Vec3& a, const Vec3& b, const Vec3& c, Rng& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  double s = u(rng), t = u(rng);
  if (s + t > 1) {
    s = 1 - s;
    t = 1 - t;
  }
  return a + s * (b - a) + t * (c - a);
}

// A uniform point on a randomly chosen triangle of (vertices, triangles).
template <class Rng>
Vec3 pointOnRandomTriangle(const std::vector<Vec3>& vertices,
                           const std::vector<std::array<std::uint32_t, 3>>& triangles, Rng& rng) {
  const auto& t = triangles[rng() % triangles.size()];
  return pointOnTriangle(vertices[t[0]], vertices[t[1]], vertices[t[2]], rng);
}

// Lower bound on the distance from p to the nearest hull (0 inside one).
inline double distanceToHulls(const std::vector<std::vector<Vec3>>& hulls, const Vec3& p) {
  ConvexShape point;
  point.t = p;
  const double zero = 0;
  point.px = point.py = point.pz = &zero;
  point.count = 1;
  double best = 1e300;
  std::vector<double> x, y, z;
  for (const auto& hull : hulls) {
    x.clear();
    y.clear();
    z.clear();
    for (const Vec3& v : hull) {
      x.push_back(v.x());
      y.push_back(v.y());
      z.push_back(v.z());
    }
    ConvexShape h;
    h.px = x.data();
    h.py = y.data();
    h.pz = z.data();
    h.count = static_cast<int>(hull.size());
    best = std::min(best, convexDistance(h, point).lower);
  }
  return best;
}

}  // namespace fiore::planner::moveit::test
