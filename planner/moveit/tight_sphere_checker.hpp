#pragma once
// The sphere checker (planner/collision/sphere_checker.hpp) set up for arms given as meshes (the
// MBM Panda): surface-following mesh covers (MeshCover::kSurface) at a small voxel, spheres
// grouped under cluster spheres, and by default every pair the spheres flag confirmed with FCL on
// the exact geometry, so answers equal FCL's while the spheres decide the (common) cases far from
// contact. One mechanism: this is makeSphereChecker with these options, nothing of its own.

#include <vector>

#include "planner/collision/sphere_checker.hpp"

namespace fiore::planner::moveit {

struct TightSphereOptions {
  double cell = 0.03;         // m, voxel of the mesh covers (overshoot about cell * 0.7)
  double clusterCell = 0.08;  // m, voxel that groups spheres under one cluster sphere
  // Confirm every pair the spheres flag with FCL on the exact geometry (meshes as OBBRSS BVHs,
  // as fcl_checker.cpp): inCollision / collidingPairs then equal FCL's, without its false
  // alarms. false: spheres alone (conservative). minDistance is the spheres' lower bound.
  bool exactConfirm = true;
};

// The SphereCheckerOptions these options stand for.
SphereCheckerOptions tightSphereCheckerOptions(const TightSphereOptions& options);

// Throws kInvalidArgument for a null scene or non-positive cells.
CheckerPtr makeTightSphereChecker(ScenePtr scene, const TightSphereOptions& options = {});

// Spheres of robot link `link` (index into robotLinks()), link frame; for tests. Throws
// kInvalidArgument if checker is not a sphere checker or the link is out of range.
std::vector<Sphere> tightCheckerLinkSpheres(const CollisionChecker& checker, int link);

}  // namespace fiore::planner::moveit
