#include "planner/moveit/tight_sphere_checker.hpp"

#include "core/error.hpp"
#include "planner/collision/sphere_checker.hpp"

namespace fiore::planner::moveit {

SphereCheckerOptions tightSphereCheckerOptions(const TightSphereOptions& options) {
  SphereCheckerOptions so;
  so.resolution = options.cell;
  so.maxSpheresPerGeometry = 4096;  // the voxel decides, not a cap
  so.meshCover = MeshCover::kSurface;
  so.clusterCell = options.clusterCell;
  so.exactConfirm = options.exactConfirm;
  return so;
}

CheckerPtr makeTightSphereChecker(ScenePtr scene, const TightSphereOptions& options) {
  if (!scene) throw Error(ErrorCode::kInvalidArgument, "tight sphere checker", "scene", "null");
  if (!(options.cell > 0) || !(options.clusterCell > 0))
    throw Error(ErrorCode::kInvalidArgument, "tight sphere checker", "options",
                "cells must be positive");
  return makeSphereChecker(std::move(scene), tightSphereCheckerOptions(options));
}

std::vector<Sphere> tightCheckerLinkSpheres(const CollisionChecker& checker, int link) {
  if (link < 0 || link >= static_cast<int>(checker.scene().robotLinks().size()))
    throw Error(ErrorCode::kInvalidArgument, "tight sphere checker", "link", "out of range");
  return robotLinkSpheres(checker, link);
}

}  // namespace fiore::planner::moveit
