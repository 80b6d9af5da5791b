#include "planner/moveit/sphere_model.hpp"

#include <cmath>

#include "core/error.hpp"

namespace fiore::planner::moveit {

std::vector<Sphere> tightMeshSpheres(const Geometry& g, double cell) {
  return surfaceMeshSpheres(g, cell);  // planner/collision's kSurface cover: one generator
}

std::shared_ptr<const Model> sphereApproximatedModel(const Model& model, double cell) {
  auto out = std::make_shared<Model>(model);
  for (Link& link : out->links) {
    std::vector<Geometry> geoms;
    for (const Geometry& g : link.collisions) {
      if (g.shape.type != ShapeType::kMesh) {
        geoms.push_back(g);
        continue;
      }
      int i = 0;
      for (const Sphere& s : tightMeshSpheres(g, cell)) {
        Geometry sg;
        sg.name = g.name + "#s" + std::to_string(i++);
        sg.X_LinkGeom = Pose::Identity();
        sg.X_LinkGeom.translation() = s.center;
        sg.shape.type = ShapeType::kSphere;
        sg.shape.radius = s.radius;
        geoms.push_back(std::move(sg));
      }
    }
    link.collisions = std::move(geoms);
  }
  out->finalize();
  return out;
}

}  // namespace fiore::planner::moveit
