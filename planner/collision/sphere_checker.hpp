#pragma once
// Our fast conservative checker. The robot is approximated by spheres generated from each
// link's collision geometry so that they ENCLOSE it; the environment keeps its exact primitives
// (boxes, cylinders, spheres, capsules, mesh triangles) in a uniform grid. A sphere touching a
// primitive counts as a collision, so whenever the exact geometry collides the spheres do too:
// the checker never answers "free" where FCL reports a collision. It may raise false alarms.
//
// Layout: robot spheres in float structure-of-arrays (x, y, z, r contiguous) so the
// sphere-vs-primitive loops vectorize; the grid is a CSR array (cell -> primitive ids).

#include <vector>

#include "planner/collision/checker.hpp"

namespace fiore::planner {

struct SphereCheckerOptions {
  double resolution = 0.04;        // m, target cell edge when covering a geometry with spheres
  int maxSpheresPerGeometry = 64;  // coarsen the cover until it fits (large base boxes)
  double padding = 0.0;            // m added to every robot sphere (clearance / edge checks)
  double gridCell = 0.10;          // m, environment grid cell edge (exact primitive lists)
  double fieldCell = 0.03;         // m, cell of the world distance field (one byte per cell)
  double selfFieldCell = 0.02;     // m, cell of the base-frame fields of the base-fixed links
  // Boxes and cylinders: among finer grids (and the column layout for cylinders) within a few
  // times the default sphere count, keep the cover with the least volume outside the solid.
  bool tightCovers = true;
  // m, cell of the fine covers of the base-fixed links, refined once per base pose where their
  // regular spheres touch the world (0: off).
  double fixedFineResolution = 0.02;
  double coverGrowth = 3.0;  // tight covers: at most this many times the default count (>= 8)
};

// A sphere in some frame: centre (x, y, z) and radius.
struct Sphere {
  Vec3 center = Vec3::Zero();
  double radius = 0.0;
};

// Spheres (in the frame the geometry is attached to, i.e. including Geometry::X_LinkGeom) whose
// union contains the geometry: the solid for box / cylinder / sphere / capsule, the triangles
// for a mesh (FCL's semantics for BVH meshes). Throws kUnsupported for an unloaded mesh.
std::vector<Sphere> enclosingSpheres(const Geometry& geometry,
                                     const SphereCheckerOptions& options = {});

CheckerPtr makeSphereChecker(ScenePtr scene, const SphereCheckerOptions& options = {});

// The spheres a sphere checker uses for robot link `link` (index into robotLinks()), link frame.
// Throws kInvalidArgument if checker is not a sphere checker.
std::vector<Sphere> robotLinkSpheres(const CollisionChecker& checker, int link);

}  // namespace fiore::planner
