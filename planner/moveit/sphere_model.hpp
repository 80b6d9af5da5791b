#pragma once
// Tight sphere models for robots given as meshes (any arm, e.g. the MBM Panda).
//
// Why: the sphere checker covers a mesh with the circumscribed spheres of the voxels its
// triangles' bounding boxes touch (sphere_checker.cpp, coverOnce). For the Panda that cover
// sticks out 1.5-3 cm, more than the 2.2 cm between panda_link5 and panda_link7 in the
// MotionBenchMaker start pose, so every problem looked "start in collision". Here the mesh
// is split into small triangles, the triangles are grouped by voxel, and each group gets the
// smallest-box-centred sphere through all its vertices: the sphere contains the convex hull
// of each of its triangles, so the union still ENCLOSES the mesh (the checker stays
// conservative), but it follows the surface: overshoot about half the voxel diagonal.

#include <memory>
#include <vector>

#include "core/model.hpp"
#include "planner/collision/sphere_checker.hpp"

namespace fiore::planner::moveit {

// Spheres in the link frame (Geometry::X_LinkGeom applied) enclosing a mesh geometry.
// cell: voxel edge (m). Throws kUnsupported for an unloaded mesh, kInvalidArgument for cell<=0.
std::vector<Sphere> tightMeshSpheres(const Geometry& geometry, double cell);

// A copy of `model` whose mesh collision geometries are replaced by sphere primitives from
// tightMeshSpheres (primitives and visuals unchanged; same links, joints and q layout), to
// build the sphere checker's scene from. Collision checks against exact geometry keep using
// the original model.
std::shared_ptr<const Model> sphereApproximatedModel(const Model& model, double cell);

}  // namespace fiore::planner::moveit
