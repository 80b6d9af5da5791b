#pragma once
// A conservative sphere-hierarchy checker for arms given as meshes (the MBM Panda), written here
// as a workaround while planner/collision's sphere checker is being reworked: that checker's
// mesh cover sticks out 1.5-3 cm (sphere_model.hpp) and its self-collision test compares every
// sphere of one link with every sphere of the other, which with a tight cover (2,700 spheres)
// costs ~100 us per check, slower than FCL.
//
// Broad phase — robot: tight enclosing spheres (tightMeshSpheres for meshes, enclosingSpheres
// otherwise), grouped under cluster spheres, under one bounding sphere per link; tests descend only
// where the coarser level touches. Environment: exact sphere-vs-primitive distances for boxes,
// cylinders, spheres and capsules (MoveIt's primitives; environment meshes are rejected with
// kUnsupported: use makeSphereChecker or FCL for those). The robot spheres ENCLOSE the robot, so
// "free" here means free for the exact geometry. Narrow phase (default on): flagged pairs are
// confirmed with FCL, so the answer is FCL's. minDistance is not offered (kUnsupported).

#include <vector>

#include "planner/collision/sphere_checker.hpp"

namespace fiore::planner::moveit {

struct TightSphereOptions {
  double cell = 0.03;         // m, voxel of the fine spheres (overshoot about cell * 0.7)
  double clusterCell = 0.08;  // m, voxel that groups fine spheres under one cluster sphere
  // Confirm every pair the spheres flag with FCL on the exact geometry (meshes as OBBRSS BVHs,
  // as fcl_checker.cpp): answers then equal FCL's, without its false alarms; the spheres only
  // decide the (common) far-from-contact cases. false: spheres alone (conservative).
  bool exactConfirm = true;
};

CheckerPtr makeTightSphereChecker(ScenePtr scene, const TightSphereOptions& options = {});

// Fine spheres of robot link `link` (index into robotLinks()), link frame; for tests.
// Throws kInvalidArgument if checker is not a tight sphere checker.
std::vector<Sphere> tightCheckerLinkSpheres(const CollisionChecker& checker, int link);

}  // namespace fiore::planner::moveit
