#include "planner/moveit/sphere_model.hpp"

#include <array>
#include <cmath>
#include <map>
#include <tuple>

#include "core/error.hpp"

namespace fiore::planner::moveit {

std::vector<Sphere> tightMeshSpheres(const Geometry& g, double cell) {
  if (!(cell > 0))
    throw Error(ErrorCode::kInvalidArgument, "sphere model", "cell", "must be positive");
  if (g.shape.type != ShapeType::kMesh || !g.shape.mesh) {
    throw Error(ErrorCode::kUnsupported, "sphere model", "geometry '" + g.name + "'",
                "not a loaded mesh");
  }
  const TriangleMesh& m = *g.shape.mesh;
  // Longest-edge bisection until every edge is at most half a cell, so a triangle assigned
  // to a voxel (by its centroid) reaches at most half a cell outside it.
  const double maxEdge = cell / 2;
  std::map<std::tuple<int, int, int>, std::vector<Vec3>> groups;
  std::vector<std::array<Vec3, 3>> stack;
  for (const auto& t : m.triangles) {
    stack.push_back({m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]});
    while (!stack.empty()) {
      const std::array<Vec3, 3> tri = stack.back();
      stack.pop_back();
      int k = 0;
      double longest = -1;
      for (int i = 0; i < 3; ++i) {
        const double l = (tri[(i + 1) % 3] - tri[i]).norm();
        if (l > longest) {
          longest = l;
          k = i;
        }
      }
      if (longest > maxEdge) {
        const Vec3 mid = (tri[k] + tri[(k + 1) % 3]) / 2;
        stack.push_back({tri[k], mid, tri[(k + 2) % 3]});
        stack.push_back({mid, tri[(k + 1) % 3], tri[(k + 2) % 3]});
        continue;
      }
      const Vec3 c = (tri[0] + tri[1] + tri[2]) / 3;
      auto& pts = groups[{static_cast<int>(std::floor(c.x() / cell)),
                          static_cast<int>(std::floor(c.y() / cell)),
                          static_cast<int>(std::floor(c.z() / cell))}];
      pts.insert(pts.end(), tri.begin(), tri.end());
    }
  }
  std::vector<Sphere> out;
  out.reserve(groups.size());
  for (const auto& [key, pts] : groups) {
    Vec3 lo = pts.front(), hi = pts.front();
    for (const Vec3& p : pts) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    const Vec3 c = (lo + hi) / 2;
    double r = 0;
    for (const Vec3& p : pts)
      r = std::max(r, (p - c).norm());
    // A hair more than the farthest vertex: float rounding in the checker must not uncover it.
    out.push_back({g.X_LinkGeom * c, r + 1e-6});
  }
  return out;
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
