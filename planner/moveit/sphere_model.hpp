#pragma once
// Tight sphere models for robots given as meshes (any arm, e.g. the MBM Panda).
//
// The sphere checker covers meshes itself (SphereCheckerOptions::meshCover, default kSurface:
// triangles split to edges of half a voxel, grouped by voxel, each group enclosed by the sphere
// through all its vertices; the union ENCLOSES the mesh and follows its surface, overshoot about
// half a voxel diagonal). The older voxel-box cover (kVoxels) stuck out 1.5-3 cm on the Panda,
// more than the 2.2 cm between panda_link5 and panda_link7 in the MotionBenchMaker start pose.
// These helpers expose the same cover to callers that want the spheres as a model.

#include <memory>
#include <vector>

#include "core/model.hpp"
#include "planner/collision/sphere_checker.hpp"

namespace fiore::planner::moveit {

// Spheres in the link frame (Geometry::X_LinkGeom applied) enclosing a mesh geometry: the
// sphere checker's MeshCover::kSurface cover (surfaceMeshSpheres), kept under this name.
// cell: voxel edge (m). Throws kUnsupported for an unloaded mesh, kInvalidArgument for cell<=0.
std::vector<Sphere> tightMeshSpheres(const Geometry& geometry, double cell);

// A copy of `model` whose mesh collision geometries are replaced by sphere primitives from
// tightMeshSpheres (primitives and visuals unchanged; same links, joints and q layout), to
// build the sphere checker's scene from. Collision checks against exact geometry keep using
// the original model.
std::shared_ptr<const Model> sphereApproximatedModel(const Model& model, double cell);

}  // namespace fiore::planner::moveit
