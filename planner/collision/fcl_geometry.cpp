#include "planner/collision/fcl_geometry.hpp"

#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>

#include "core/error.hpp"

namespace fiore::planner {

FclGeometryPtr makeFclGeometry(const Shape& s, FclMeshCache& meshCache) {
  switch (s.type) {
    case ShapeType::kBox: return std::make_shared<fcl::Boxd>(s.size.x(), s.size.y(), s.size.z());
    case ShapeType::kCylinder: return std::make_shared<fcl::Cylinderd>(s.radius, s.length);
    case ShapeType::kSphere: return std::make_shared<fcl::Sphered>(s.radius);
    case ShapeType::kCapsule: return std::make_shared<fcl::Capsuled>(s.radius, s.length);
    case ShapeType::kMesh: {
      if (!s.mesh) {
        throw Error(ErrorCode::kUnsupported, "fcl geometry", "mesh '" + s.meshPath + "'",
                    "mesh not loaded (load models with loadMeshes = true)");
      }
      auto it = meshCache.find(s.mesh.get());
      if (it != meshCache.end()) return it->second;
      auto bvh = std::make_shared<fcl::BVHModel<fcl::OBBRSSd>>();
      bvh->beginModel(static_cast<int>(s.mesh->triangles.size()),
                      static_cast<int>(s.mesh->vertices.size()));
      for (const auto& t : s.mesh->triangles) {
        bvh->addTriangle(s.mesh->vertices[t[0]], s.mesh->vertices[t[1]], s.mesh->vertices[t[2]]);
      }
      bvh->endModel();
      bvh->computeLocalAABB();
      meshCache[s.mesh.get()] = bvh;
      return bvh;
    }
  }
  throw Error(ErrorCode::kInternal, "fcl geometry", "shape", "unknown shape type");
}

}  // namespace fiore::planner
