#pragma once
// Certified distance bounds between two convex sets by GJK (Gilbert, Johnson & Keerthi 1988)
// over support functions: the convex hull of a point set (a link's mesh vertices: the hull
// contains the mesh, so the hull's distance never exceeds the mesh's), boxes, spheres,
// cylinders and capsules.
//
// The answer does not rest on GJK's convergence or on its simplex arithmetic: every iteration
// evaluates the support point w of the Minkowski difference D = A - B in the direction -v, and
// then every point x of D satisfies x . v >= w . v (w minimizes x . v over D), so the plane
// x . v / |v| = w . v / |v| separates D from the origin and dist(A, B) >= w . v / |v|. `lower`
// is the best such bound seen (minus 1 nm for rounding); `upper` is |v| for the closest point v
// of the current simplex (points of D), an upper bound of the distance.

#include "core/geometry.hpp"

namespace fiore::planner::moveit {

struct ConvexShape {
  enum class Type { kPoints, kBox, kSphere, kCylinder, kCapsule };
  Type type = Type::kPoints;
  // World <- local.
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();
  // kPoints: the hull of `count` points, local frame (structure of arrays, not owned).
  const double* px = nullptr;
  const double* py = nullptr;
  const double* pz = nullptr;
  int count = 0;
  // kBox: half extents. kSphere: (radius, -, -). kCylinder / kCapsule: (radius, -, half length
  // along local z; capsule: between the cap centres).
  Vec3 half = Vec3::Zero();

  // The point of the set farthest along d (world frame; d need not be unit).
  Vec3 support(const Vec3& d) const;
};

struct ConvexBounds {
  double lower = 0.0;    // m, <= the true distance (0: the sets may touch)
  double upper = 1e300;  // m, >= the true distance
  int iterations = 0;
};

// Bounds of the distance between a and b. Stops as soon as lower > decideAbove or
// upper <= decideBelow (either decides a "distance > h" question), at convergence, or after
// maxIterations. Never throws; an empty point set gives {0, +inf}.
// warm (optional, in and out): a separating direction from a previous call for nearby poses
// (a - b, world frame; zero: none). It is tried first, with one support evaluation (any
// direction gives a valid bound), and is replaced by the last GJK direction.
ConvexBounds convexDistance(const ConvexShape& a, const ConvexShape& b, double decideAbove = 1e300,
                            double decideBelow = -1.0, int maxIterations = 64,
                            Vec3* warm = nullptr);

}  // namespace fiore::planner::moveit
