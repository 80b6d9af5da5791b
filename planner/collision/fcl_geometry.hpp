#pragma once
// FCL narrow-phase geometry from core shapes, shared by the FCL backend and every other FCL user
// (planner/moveit). Includes FCL: only .cpp files of FCL-linked targets may include it.

#include <fcl/geometry/collision_geometry.h>

#include <map>
#include <memory>

#include "core/model.hpp"

namespace fiore::planner {

using FclGeometryPtr = std::shared_ptr<fcl::CollisionGeometryd>;
// One BVH per mesh: meshes are shared between links and models (core caches them), so their
// FCL models are built once per process (a process-wide cache behind makeFclGeometry, valid
// while the mesh lives) and once more looked up per FclMeshCache.
using FclMeshCache = std::map<const TriangleMesh*, FclGeometryPtr>;

// Box, cylinder, sphere, capsule or an OBBRSS BVH of a loaded mesh. Throws
// Error(kUnsupported) for a mesh that was not loaded (models need loadMeshes = true).
FclGeometryPtr makeFclGeometry(const Shape& shape, FclMeshCache& meshCache);

}  // namespace fiore::planner
