#pragma once
// Our fast conservative checker. The robot is approximated by spheres generated from each
// link's collision geometry so that they ENCLOSE it; the environment keeps its exact primitives
// (boxes, cylinders, spheres, capsules, mesh triangles) in a uniform grid. A sphere touching a
// primitive counts as a collision, so whenever the exact geometry collides the spheres do too:
// the checker never answers "free" where FCL reports a collision. It may raise false alarms.
//
// Layout: robot spheres in float structure-of-arrays (x, y, z, r contiguous) so the
// sphere-vs-primitive loops vectorize; the grid is a CSR array (cell -> primitive ids). Links
// with many spheres (mesh links: the Panda's ~300 per link) keep them grouped under cluster
// spheres, and every test descends link bound -> cluster -> spheres only where the coarser level
// is unsure. Optionally (exactConfirm) a pair the spheres flag is confirmed with FCL on the exact
// geometry, so answers equal FCL's while the spheres decide the (common) far cases.
//
// One mechanism for every robot: our primitive-built fiore_mm and mesh arms given as URDF + SRDF
// (planner/moveit's makeTightSphereChecker is this checker with mesh-friendly options).

#include <cstddef>
#include <utility>
#include <vector>

#include "planner/collision/checker.hpp"

namespace fiore::planner {

// How a mesh is covered. kSurface: triangles split until every edge is at most half a cell,
// grouped by the voxel of their centroid, each group enclosed by the box-centred sphere through
// all its vertices (it contains the convex hull of each of its triangles, so the union encloses
// the surface; the overshoot is about half a voxel diagonal and follows the surface). kVoxels:
// circumscribed spheres of the voxels the triangles' bounding boxes touch (sticks out up to a
// voxel diagonal: 1.5-3 cm on the Panda at 3 cm voxels).
enum class MeshCover { kSurface, kVoxels };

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
  MeshCover meshCover = MeshCover::kSurface;
  // Links with more than clusterMinSpheres spheres: spheres grouped by clusterCell voxels under
  // one cluster sphere each (self pairs and field tests descend through the clusters).
  double clusterCell = 0.08;
  int clusterMinSpheres = 24;
  // Confirm every (link, object) and (link, link) pair the spheres flag with FCL on the exact
  // geometry (meshes as OBBRSS BVHs, as the FCL backend): inCollision / collidingPairs then
  // answer as FCL does, without false alarms. minDistance and the clearances stay the spheres'
  // lower bounds. Costs an FCL narrow phase per flagged pair (near contact only).
  bool exactConfirm = false;
  // Links fixed on the base (chassis, box, pedestal, wheels) are tested once per base pose: where
  // their spheres touch the world, the (link, object) pair is decided by FCL on the exact
  // geometry instead of by a fine sphere cover (fixedFineResolution is then unused). Exact and
  // cheaper than thousands of fine spheres; answers for the base links equal FCL's.
  bool exactFixedLinks = true;
  // inCollision reads the world fields as brick maps (one 32-bit entry per 4x4x4 brick: its
  // minimum, and the brick's 64 values only where that minimum is below sparseKeep, m). The
  // answers do not depend on it (the fields only prune; every value stays a lower bound), the
  // memory touched per query does. Negative: the largest sphere / cluster radius tested against
  // the fields (then every test the dense field decides is decided by the same value).
  double sparseKeep = -1.0;
  // Self tests whose relative pose depends on one or two limited joints (a moving link against
  // the links fixed on the base, e.g. the arm's second link against chassis and box; a pair of
  // moving links, e.g. wrist against forearm) get a table over those joints' ranges, at most
  // jointTableCells cells per joint: a cell is "free" when every sphere test of the pair fails
  // throughout the cell (clearance at the cell centre minus how far the spheres / shapes can
  // move within it), "hit" when one succeeds throughout, else "unsure" (the test runs). The
  // answers do not depend on it (free and hit are the sphere tests' own answers); a query reads
  // one byte per table before any FK. 0: off. Hit cells are not used with exactConfirm.
  int jointTableCells = 128;
  // The world fields (the distance fields inCollision and the clearances read) only over this
  // map-frame box; default (lo > hi): over the whole world. Building them is most of a
  // checker's build (the default greenhouse: ~10 M cells), so a caller that rebuilds the
  // checker per base stop (the harvester: every stop and every perceived flower added or
  // removed) limits them to the arm's reach: robotReachRegion(scene, X_MapBase). The answers
  // do not depend on it: inside the box the fields hold the same lower bounds (every value also
  // clamped to the cell's distance from the box's faces, behind which the field sees nothing),
  // outside it a sphere is decided by the exact primitive tests (slower, never "free" wrongly);
  // the clearances of inCollisionWithClearance / WithRadius stay lower bounds (smaller near
  // and beyond the box's faces).
  Vec3 fieldRegionLo = Vec3::Constant(1.0), fieldRegionHi = Vec3::Constant(-1.0);
  bool hasFieldRegion() const { return (fieldRegionLo.array() <= fieldRegionHi.array()).all(); }
};

// A map-frame box holding every point of every robot link (collision geometry) at any joint
// values within the limits, with the base at X_MapBase, grown by margin (m) on every side: a
// bound through the triangle inequality (joint offsets, prismatic travel, geometry extents
// from the base origin). For SphereCheckerOptions::fieldRegionLo / Hi. Throws
// kInvalidArgument for a negative or non-finite margin, and kUnsupported when a prismatic
// joint has no position limits (no finite reach).
std::pair<Vec3, Vec3> robotReachRegion(const CollisionScene& scene, const Pose& X_MapBase,
                                       double margin = 0.25);

// Sizes of a sphere checker's world fields (bytes): the dense field the clearance queries read
// and the brick maps inCollision reads (world field, base-links field, self fields).
struct SphereFieldStats {
  double sparseKeep = 0;                   // m, as resolved
  std::size_t denseBytes = 0;              // world field, bricked dense layout
  std::size_t sparseBytes = 0;             // world field brick map: table + stored bricks
  std::size_t bricks = 0, fineBricks = 0;  // world field: bricks, bricks with values stored
  std::size_t baseSparseBytes = 0, selfSparseBytes = 0;
  // Joint tables (SphereCheckerOptions::jointTableCells): how many, their cells, and the cells
  // decided (free or hit) over all tables.
  std::size_t jointTables = 0, jointTableCells = 0, jointTableDecided = 0;
  double jointTableBuildMs = 0;  // wall time spent building them (part of the checker's build)
  // Taken from an earlier checker of the same robot side (same spheres, shapes, joints and
  // options: the tables never depend on the environment), not built again.
  bool jointTablesShared = false;
  // The world field's cells (dense count over its grid) and whether it spans only
  // SphereCheckerOptions::fieldRegionLo / Hi.
  std::size_t fieldCells = 0;
  bool fieldRegion = false;
  // makeSphereChecker(scene, options, previous): the world fields were taken from `previous`
  // (lowered around this many primitives of the objects it did not have), not built.
  bool fieldsReused = false;
  std::size_t fieldObjectsAddedPrims = 0;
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

// The kSurface cover of a mesh geometry at voxel edge `cell` (link frame, X_LinkGeom applied).
// Throws kUnsupported for an unloaded mesh or a non-mesh geometry, kInvalidArgument for cell <= 0.
std::vector<Sphere> surfaceMeshSpheres(const Geometry& geometry, double cell);

CheckerPtr makeSphereChecker(ScenePtr scene, const SphereCheckerOptions& options = {});

// The same checker, its world fields taken from `previous` (a sphere checker of an earlier
// version of the scene, e.g. before CollisionScene::withObject / withoutObject) when that is
// cheaper than building them: the same robot (one Model object) and the same fieldCell,
// sparseKeep and field region (a region whose faces are all within 0.1 m of the previous one's
// counts as the same: the previous region is kept; outside a field's box the exact tests
// decide, so the answers do not depend on it), the large boxes (floor, walls, tubs) unchanged,
// and the scenes
// differing by removed objects (the old fields stay lower bounds: only less tight) and at most
// 32 added small objects (< 1 m, <= 64 primitives; the fields are lowered around each, exactly
// as a fresh build bounds them). Otherwise built as above. Answers equal a fresh checker's
// (the fields only prune); SphereFieldStats::fieldsReused says which. The new checker does not
// keep `previous` alive. Throws kInvalidArgument when previous is not a sphere checker (null:
// built).
CheckerPtr makeSphereChecker(ScenePtr scene, const SphereCheckerOptions& options,
                             const CollisionChecker* previous);

// Throws kInvalidArgument if checker is not a sphere checker.
SphereFieldStats sphereFieldStats(const CollisionChecker& checker);

// The spheres a sphere checker uses for robot link `link` (index into robotLinks()), link frame.
// Throws kInvalidArgument if checker is not a sphere checker.
std::vector<Sphere> robotLinkSpheres(const CollisionChecker& checker, int link);

}  // namespace fiore::planner
