#include "planner/collision/fcl_geometry.hpp"

#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>

#include <mutex>
#include <unordered_map>

#include "core/error.hpp"

namespace fiore::planner {

namespace {

// Process-wide BVHs: core shares meshes process-wide, and every checker built from a model
// (one per scene version, per MBM problem) would otherwise rebuild the same OBBRSS trees
// (~34 ms per Panda scene). An entry is valid while its mesh lives (the weak_ptr names the very
// mesh, so a new mesh at a reused address cannot alias an old entry); built BVHs are immutable
// and FCL only reads them during queries, so checkers on several threads share them.
struct GlobalEntry {
  std::weak_ptr<const TriangleMesh> mesh;
  FclGeometryPtr bvh;
};
std::mutex gMutex;
std::unordered_map<const TriangleMesh*, GlobalEntry> gCache;

FclGeometryPtr buildBvh(const TriangleMesh& m) {
  auto bvh = std::make_shared<fcl::BVHModel<fcl::OBBRSSd>>();
  bvh->beginModel(static_cast<int>(m.triangles.size()), static_cast<int>(m.vertices.size()));
  for (const auto& t : m.triangles)
    bvh->addTriangle(m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]);
  bvh->endModel();
  bvh->computeLocalAABB();
  return bvh;
}

FclGeometryPtr sharedBvh(const std::shared_ptr<const TriangleMesh>& mesh) {
  {
    std::lock_guard<std::mutex> lock(gMutex);
    auto it = gCache.find(mesh.get());
    if (it != gCache.end() && it->second.mesh.lock() == mesh) return it->second.bvh;
  }
  FclGeometryPtr bvh = buildBvh(*mesh);  // outside the lock: another thread may build too
  std::lock_guard<std::mutex> lock(gMutex);
  std::erase_if(gCache, [](const auto& kv) { return kv.second.mesh.expired(); });
  auto& e = gCache[mesh.get()];
  if (e.mesh.lock() == mesh) return e.bvh;  // the other thread won: share its BVH
  e = {mesh, bvh};
  return bvh;
}

}  // namespace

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
      FclGeometryPtr bvh = sharedBvh(s.mesh);
      meshCache[s.mesh.get()] = bvh;
      return bvh;
    }
  }
  throw Error(ErrorCode::kInternal, "fcl geometry", "shape", "unknown shape type");
}

}  // namespace fiore::planner
