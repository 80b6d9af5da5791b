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

#include <array>
#include <cstdint>
#include <vector>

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

// Indices of a subset of the points (px, py, pz: count of them) with the same convex hull: the
// supports over 512 spread directions, then every other point kept unless GJK proves it inside
// (within 1e-12 m of) the kept points' hull. Support scans over the subset are cheaper and give
// the same answers (ties aside). Increasing order.
std::vector<int> hullVertexSubset(const double* px, const double* py, const double* pz, int count);

// Concavity of a triangle set (outward winding: counter-clockwise seen from outside): the largest
// gap, over its triangles t, between t's plane and the support plane of the set's vertices in
// t's outward normal n_t: max_t (max_v v . n_t - c_t . n_t). Zero for a convex surface (every
// face plane supports it); at least the depth below the hull of any face's centroid, so a set
// of concavity h lies within h of its hull's boundary there. Degenerate triangles are skipped.
double triangleSetConcavity(const std::vector<Vec3>& vertices,
                            const std::vector<std::array<std::uint32_t, 3>>& triangles,
                            const std::vector<int>& subset);

// An approximate convex decomposition of a closed triangle mesh: the triangles are split
// recursively at the median of their centroids along the axis of largest spread, the most
// concave group first, until every group's concavity is at most `tolerance` or `maxPieces`
// groups exist (a single triangle is convex). Returns the groups (indices
// into `triangles`; together every triangle exactly once). The convex hull of a group's
// vertices contains the group's triangles, so the union of the pieces' hulls contains the
// whole surface.
std::vector<std::vector<int>> splitIntoConvexPieces(
    const std::vector<Vec3>& vertices, const std::vector<std::array<std::uint32_t, 3>>& triangles,
    double tolerance, int maxPieces);

}  // namespace fiore::planner::moveit
