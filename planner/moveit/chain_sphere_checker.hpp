#pragma once
// A fast, conservative state and edge checker for one planning group of a URDF + SRDF arm (the
// MotionBenchMaker Panda), in two parts:
//
// - SphereRobot, built ONCE per (robot, group) and shared by every problem: the forward
//   kinematics compiled into a flat program over the links the group moves (one rigid transform
//   and one joint motion per step, no tree walk); every collision geometry covered by ENCLOSING
//   spheres at two resolutions (meshes: planner/collision's surface cover; primitives:
//   enclosingSpheres), each grouped link bound -> cluster spheres -> spheres (float
//   structure-of-arrays); distance fields (lower bounds of the distance to a link's spheres) for
//   the root-side link of every self pair the SRDF leaves; pair tables for self pairs whose
//   relative pose depends on at most two group joints (the Panda's link5 vs link7 / hand /
//   fingers: q6, q7), a bit per cell certifying it free and, where the bit is not set, FCL's
//   exact distance bounds over the cell (tableExact); per link the joint-distance bounds R_k
//   (how fast a sphere centre can move per rad of joint k) behind the edge guarantee; and,
//   for the exact fallback, the links' FCL geometry (OBBRSS BVHs).
// - SphereProblem, built per problem (about 20 us): the scene's primitives (box, sphere,
//   cylinder, capsule) in float, the links the group does not move frozen at the problem's
//   state, the checked pairs (moving link vs object, moving link vs link; SRDF disabled pairs,
//   same-body pairs and the request's allowed pairs removed).
//
// A (link, object) test: bound sphere, then the convex hull of the link's mesh vertices against
// the primitive by warm-started GJK (hullBounds, a certified lower bound: the hull contains the
// mesh), then clusters -> spheres; where the coarse spheres touch, the fine cover decides, and
// where it touches too, FCL's exact distance between the link's meshes and the primitive does
// (exactFallback). A self pair: the pair table, then the probe link's coarse then fine spheres
// looked up in the other link's fields, then the two hulls by GJK, then FCL's mesh-mesh
// distance. Before FCL, for a (link, primitive) pair: a mesh vertex of the link within the
// inflation decides "not free"; remembered FCL distances of the pair at nearby configurations
// (Lipschitz reach over the joints the pair depends on) decide either way; boxes and cylinders
// are FCL triangle surfaces (cylinders: the circumscribed 32-gon prism) plus a containment
// test of one vertex per mesh piece, so FCL fits no bounding volume per query. Every stage is
// conservative, so:
//
// Guarantees. stateFree(q) == true implies the exact geometry is free at q. edgeFree(a, b) ==
// true implies it is free along the WHOLE straight segment (continuous, not sampled): a sample
// at arc length t stands for [t - w, t + w] and is tested with every sphere of link l inflated by
// w * sum_k R_k |u_k| (u: the edge's unit direction; a bound of |d centre / ds| by the chain
// rule and the triangle inequality; pairs use the joints below their common ancestor only), and
// the exact fallback accepts a pair only when FCL's distance exceeds that inflation. Samples are
// at most `resolution` apart (w = half the spacing); one that fails inflated but is free itself
// is split into two halves of half the inflation, up to 6 levels, so edges can leave states a
// few mm from contact. Answers may be false alarms within the padding (0.1 mm) and at
// configurations the subdivision gives up on.
//
// Pairs that no group joint changes (links the group does not move against the environment or
// against each other) are constant along any path and are NOT tested here: validate the start
// state once with an exact checker (the MBM runner does, with FCL).

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "planner/collision/checker.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "planner/moveit/convex_distance.hpp"

namespace fiore::planner::moveit {

struct ChainSphereOptions {
  double cell = 0.01;           // m, voxel of the mesh surface covers (overshoot ~cell * 0.9)
  double primitiveCell = 0.02;  // m, sphere resolution of primitive link geometry
  double clusterCell = 0.08;    // m, voxel that groups a link's spheres under cluster spheres
  double padding = 1e-4;        // m added to every sphere (float rounding of the fast path)
  // Self pairs: the link nearer the root is a distance field (lower bound of the distance to
  // the union of its spheres, on a grid of this cell, `fieldMargin` beyond them), the other
  // link's spheres are looked up in it: O(spheres) instead of O(spheres^2) per pair.
  double fieldCell = 0.005;   // m
  double fieldMargin = 0.06;  // m (at least the largest cluster radius + 2 cm)
  // Where the spheres of a (link, object) or (link, link) pair touch, ask FCL for the exact
  // distance between the link's meshes and the other side (OBBRSS BVHs): the pair is free when
  // that distance exceeds the sphere inflation, which keeps the guarantees (continuous edges
  // included) while removing the cover's false alarms near contact. Off: spheres alone.
  bool exactFallback = true;
  // A second, finer cover tried where the first one touches an object, before FCL (0: off).
  double fineCell = 0.004;        // m
  double fineClusterCell = 0.03;  // m
  double fineFieldCell = 0.003;   // m, grid of the fine covers' distance fields (margin 2 cm)
  // Pair tables (pairs that depend on at most two group joints; 0: off).
  double tableStep = 0.02;     // rad
  double tableMargin = 0.006;  // m of inflation a set bit still certifies
  // Cells the spheres do not certify get FCL's exact distance between the two links' meshes at
  // the cell centre, widened by the cell's reach (sum_k R_k step / 2 over the pair's joints):
  // a lower bound (the pair is free for inflations below it) and an upper bound (blocked for
  // inflations at or above it) over the whole cell, so near-contact self pairs need no FCL
  // query at planning time. Built once per robot (false: the sphere bits alone).
  bool tableExact = true;
  // Exact distances remembered per pair (the last `exactCacheSlots` configurations FCL was
  // asked at, 0: off): the distance at q differs from the one at q0 by at most L |q - q0|
  // (L: the pair's L2 Lipschitz bound), so a remembered distance decides a query near q0 either
  // way (free: d0 - L |q - q0| > inflation; blocked: d0 + L |q - q0| <= inflation) without FCL.
  // Planners revisit the same configurations (tree nodes, the goal) and their neighbours.
  int exactCacheSlots = 8;
  // Before FCL, a mesh vertex of the link within the inflation of a primitive answers "not
  // free" (off: FCL and the containment test always decide; for tests and measurements).
  bool vertexShortcut = true;
  // Edges: groups of this many consecutive samples (a power of two; 1: off) are first tried as
  // one sample inflated over the whole group with the spheres alone (no fine cover, no FCL),
  // then halves, then the samples themselves: away from obstacles an edge costs a fraction of
  // its samples, near contact the full test decides as before.
  int edgeBlock = 4;
  // Where the coarse spheres of a pair touch, the convex hulls of the links' mesh vertices
  // (links whose collision geometry is all meshes) are tested against the primitive or the
  // other link's hull by GJK (convex_distance.hpp): the hull contains the mesh, so a certified
  // hull distance above the inflation proves the pair free without the fine cover or FCL. The
  // MBM Panda's collision meshes are convex within 1 mm except link6's.
  bool hullBounds = true;
  // Links whose mesh is not convex within hullPieceTolerance (the Panda's link6) also get an
  // approximate convex decomposition (convex_distance.hpp: splitIntoConvexPieces, at most
  // hullMaxPieces pieces, each the hull of its triangles' vertices): where the whole hull is
  // within the inflation, every piece tested beyond it proves the pair free (with one point of
  // the other side outside the whole hull, so it is not inside the link's solid). 0 pieces: off.
  // Off by default: on MBM cage --limit 20 (session 8), 16 pieces of link6 proved 733 of 17,640
  // piece tests free and FCL queries fell by 1 % (39,174 -> 38,726; 98 % of them confirm a
  // collision, which a piece cannot), same 20/20 solved, paired planning CPU ratio 1.01.
  double hullPieceTolerance = 0.001;  // m
  int hullMaxPieces = 0;
};

struct ChainSphereExact;  // FCL geometry of links / primitives (chain_sphere_checker.cpp)

// Immutable, shareable between problems and threads.
class SphereRobot {
 public:
  // Throws kUnknownGroup (no such SRDF group), kInvalidArgument (null model, bad options, a
  // group joint of a type other than revolute / continuous / prismatic), kUnsupported (an
  // unloaded mesh).
  static std::shared_ptr<const SphereRobot> build(std::shared_ptr<const Model> model,
                                                  const Srdf& srdf, const std::string& group,
                                                  const ChainSphereOptions& options = {});

  const Model& model() const { return *model_; }
  const std::string& group() const { return group_; }
  int dof() const { return static_cast<int>(jointIndex_.size()); }
  const std::vector<int>& jointIndices() const { return jointIndex_; }  // Model::joints
  const std::vector<int>& qIndices() const { return qIndex_; }          // into RobotState::q
  const std::vector<double>& lower() const { return lower_; }
  const std::vector<double>& upper() const { return upper_; }
  std::size_t sphereCount() const { return x_.size(); }
  std::size_t clusterCount() const { return cl_.size(); }
  std::size_t fineSphereCount() const { return fine_.x.size(); }
  // Spheres of Model link `modelLink` in its frame (empty if it has no collision geometry or
  // the group does not move it: frozen links are covered too, see sphere counts), and the
  // Lipschitz bound of a moving link (0 for a frozen one).
  std::vector<Sphere> linkSpheres(int modelLink) const;
  double lipschitz(int modelLink) const;
  const ChainSphereOptions& options() const { return options_; }
  // Pair tables (diagnostics and tests): how many, their two Model links (field side first),
  // and the bounds a table certifies for the exact distance between the two links' geometry at
  // group values q (lower: free for inflations below it; upper: +inf when unknown). False when
  // q lies outside the table's joint ranges or t is out of range.
  int pairTableCount() const { return static_cast<int>(tables_.size()); }
  std::pair<int, int> pairTableLinks(int t) const;
  // Convex pieces of Model link `modelLink` (hullMaxPieces; empty when the link is convex within
  // the tolerance, has non-mesh geometry or hulls are off): each piece's points, link frame;
  // and the concavity of its whole mesh (m).
  std::vector<std::vector<Vec3>> hullPieces(int modelLink) const;
  double hullConcavity(int modelLink) const;
  // Points of the link's whole hull (its hull vertices among the mesh vertices; 0: no hull).
  int hullPointCount(int modelLink) const;
  bool pairTableBounds(int t, const double* q, double& lower, double& upper) const;

 private:
  friend class SphereProblem;
  SphereRobot() = default;

  struct Step {                   // X_MapChild = X_MapParent * X_ParentJoint * motion(q)
    int child = -1, parent = -1;  // Model links
    int dofIndex = -1;            // group joint index, -1: constant motion (fixed / other joint)
    int joint = -1;               // Model joint
    bool prismatic = false;
    bool axisZ = false;  // axis == +z (fast path)
    Pose X_ParentJoint = Pose::Identity();
    Vec3 axis = Vec3::UnitZ();
  };

 public:
  // Internal layout, public for the checker's helpers (not a stable interface).
  struct Cluster {
    float x, y, z, r;  // link frame
    int begin, end;    // range in the sphere arrays
  };
  struct Level {  // a cover of every link: clusters over float SoA spheres (link frames)
    std::vector<Cluster> cl;
    std::vector<float> x, y, z, r;
  };

 private:
  struct LinkCover {
    int modelLink = -1;
    bool moving = false;
    float bx = 0, by = 0, bz = 0, br = 0;  // bound sphere, link frame
    int clusterBegin = 0, clusterEnd = 0;
    int fineBegin = 0, fineEnd = 0;  // clusters of fine_
    double lipschitz = 0.0;
    // Steps root-ward from the link: their child link and R_k (0 for a non-group joint).
    std::vector<int> pathChild, pathParent, pathDof;
    std::vector<double> pathR;
  };
  // Lipschitz bound of cover c's sphere centres relative to the frame of link `ancestor`
  // (only the group joints below it count); ancestor -1 or not on the path: all of them.
  double lipschitzBelow(int c, int ancestor) const;
  int fieldSideOf(int coverA, int coverB) const;
  void buildTables(const Srdf& srdf);
  struct Field;
  static Field buildField(const Level& level, int clusterBegin, int clusterEnd, float cell,
                          float margin);
  // Lowest common ancestor link of two Model links.
  int commonAncestor(int linkA, int linkB) const;

  std::shared_ptr<const Model> model_;
  std::string group_;
  ChainSphereOptions options_;
  std::vector<int> jointIndex_, qIndex_;
  std::vector<double> lower_, upper_;
  std::vector<Step> steps_;        // topological; only links that the group moves
  std::vector<char> movingLink_;   // per Model link
  std::vector<LinkCover> covers_;  // links with collision geometry
  std::vector<int> coverOfLink_;   // per Model link, -1 if none
  struct Field {                   // in the link frame
    float ox = 0, oy = 0, oz = 0, cell = 0, margin = 0, slack = 0;  // slack: cell * sqrt(3) / 2
    int nx = 0, ny = 0, nz = 0;
    std::vector<float> v;  // min over spheres (|p - c| - r), capped at margin
    // Lower bound of the distance from p to the union of the link's spheres.
    float lower(float x, float y, float z) const;
  };
  std::vector<Field> fields_, fineFields_;  // indexed by fieldOfCover_
  // Pairs whose relative pose depends on at most two group joints: a table over those joints
  // (cells of `step` rad), a set bit = free for every configuration of the cell with an
  // inflation up to `margin` (tested at the cell centre, inflated by the cell's reach).
  struct PairTable {
    int fieldCover = -1, probeCover = -1;
    int d0 = -1, d1 = -1;  // group joint indices (d1 -1: one joint)
    double lo0 = 0, lo1 = 0, hi0 = 0, hi1 = 0, step = 0;
    int n0 = 1, n1 = 1;
    float margin = 0;
    std::vector<std::uint8_t> free;
    // tableExact: per cell, bounds of the exact distance over the cell (m); empty: off.
    std::vector<float> lower, upper;
    // Index of the cell holding (v0, v1), or -1 outside the ranges.
    long cellOf(double v0, double v1) const;
  };
  std::vector<PairTable> tables_;
  // Probe cover pc against the field of cover fc, pc's frame -> fc's frame (Rr, tr).
  bool probeLevels(int fc, int pc, const float* Rr, const float* tr, float h, long& tests) const;
  std::shared_ptr<const ChainSphereExact> exact_;  // per cover: FCL parts (exactFallback)
  std::vector<int> fieldOfCover_;                  // per cover, -1 if none
  std::vector<Cluster> cl_;
  Level fine_;
  std::vector<float> x_, y_, z_, r_;  // spheres, link frames, grouped by cluster
  // hullBounds: per cover, the distinct mesh vertices in the link frame (empty: no hull, the
  // link has non-mesh geometry or the option is off).
  struct HullPoints {
    std::vector<double> x, y, z;
    // Convex pieces (hullMaxPieces): piece k is the hull of points [begin[k], begin[k + 1])
    // of px / py / pz. Empty: the link is convex within the tolerance (or pieces are off).
    std::vector<int> begin;
    std::vector<double> px, py, pz;
    double concavity = 0.0;  // of the whole mesh (triangleSetConcavity)
  };
  std::vector<HullPoints> hulls_;
};

struct SphereQueryStats {
  long states = 0;             // configurations tested (edge samples included)
  long edges = 0;              // edges tested
  long sphereTests = 0;        // fine sphere-vs-primitive / sphere-vs-sphere tests
  long exactQueries = 0;       // FCL distance queries of the exact fallback
  long exactRescues = 0;       // ... that found the pair free after the spheres flagged it
  long exactCacheHits = 0;     // exact-fallback questions the distance cache answered (no FCL)
  double exactSeconds = 0;     // wall time inside the FCL queries
  long vertexBlocks = 0;       // fallback questions a mesh vertex within the inflation decided
  long containmentBlocks = 0;  // FCL queries a mesh piece inside a box / cylinder decided
  long tableFree = 0;          // self pairs a table's exact lower bound certified free
  long tableBlocked = 0;       // ... and its upper bound found blocked (no FCL either way)
  long groupTests = 0;         // edgeBlock group tests (spheres only)
  long groupPasses = 0;        // ... that certified their whole group
  long hullTests = 0;          // hullBounds GJK tests (link hull vs primitive or hull)
  long hullFree = 0;           // ... that proved the pair free
  long pieceTests = 0;         // convex-piece tests after the whole hull did not decide
  long pieceFree = 0;          // ... that proved the pair free
};

// One problem: robot + scene primitives + frozen state + allowed pairs. Not thread-safe (scratch
// poses); make one per thread, they are cheap.
class SphereProblem {
 public:
  // `base`: the full robot state the non-group joints and the base pose are taken from.
  // allowed (optional): the request's allowed pairs, compiled for `scene`. The scene's robot
  // must be robot's model (same links). Throws kUnsupported for an environment mesh (the fast
  // path models primitives only) and kInvalidArgument for a foreign scene or a bad state.
  SphereProblem(std::shared_ptr<const SphereRobot> robot, const CollisionScene& scene,
                const RobotState& base, const AllowedMatrix* allowed = nullptr);

  int dof() const { return robot_->dof(); }
  const SphereRobot& robot() const { return *robot_; }
  // q: dof() group joint values. True = free (provably, for the exact geometry).
  bool stateFree(const double* q);
  // The straight segment a -> b, endpoints included, continuously (see the header comment);
  // samples at most `resolution` rad (L2) apart, tested coarse-to-fine (bisection order).
  bool edgeFree(const double* a, const double* b, double resolution);
  // The first pair whose spheres touch at q (inflated as an edge sample `scale` rad from its
  // neighbours would be: 0 for a plain state), e.g. "panda_hand -- Can3", or "" when free.
  std::string firstContact(const double* q, double scale = 0.0);
  const SphereQueryStats& stats() const { return stats_; }
  void resetStats() { stats_ = {}; }
  std::size_t numPrimitives() const { return prims_.size(); }
  std::size_t numSelfPairs() const { return selfPairs_.size(); }

 private:
  struct Prim {
    int type = 0;                                       // 0 box, 1 sphere, 2 cylinder, 3 capsule
    float cx, cy, cz;                                   // centre
    float r00, r01, r02, r10, r11, r12, r20, r21, r22;  // rotation (world <- local)
    float hx, hy, hz;  // box half extents; cylinder / capsule: radius, -, half length
    float bound;       // bounding radius about the centre
    int object = -1;   // scene object
  };
  struct LinkState {  // world pose of a cover's link (float)
    float R[9], t[3];
  };
  bool check(const double* q, float inflateScale, std::string* contact = nullptr);
  void computePoses(const double* q);
  bool linkVsPrims(int cover, float inflate);
  bool fineFree(int cover, int prim, float inflate);
  bool pairFree(int a, int b, float inflate);
  bool probeFree(int fieldCover, int probeCover, float inflate);

  std::shared_ptr<const SphereRobot> robot_;
  std::vector<Pose> X_;          // per Model link, map frame (frozen ones set once)
  std::vector<Pose> stepConst_;  // per step: X_ParentJoint * (constant motion)
  std::vector<Prim> prims_;
  std::vector<std::string> objectNames_;
  std::shared_ptr<const ChainSphereExact> exactPrims_;  // per primitive (exactFallback)
  // FCL distance between cover c's link geometry and primitive p (or cover b) exceeds h.
  bool exactPrimFree(int c, int p, float h);
  // A mesh vertex of cover c within h of primitive p (so the pair is not free at h).
  bool vertexWithin(int c, int p, float h) const;
  bool exactPairFree(int pair, float h);  // selfPairs_[pair]
  // hullBounds: the link hull of cover c (or of both covers of a self pair) provably more than
  // h from primitive p (from the other hull).
  ConvexShape hullOf(int c) const;
  ConvexShape pieceOf(int c, int k) const;  // convex piece k of cover c (HullPoints::begin)
  // Every piece of cover c (the whole hull if it has none) provably more than h from `other`,
  // and, for pieces, the point `inside` of `other` outside c's whole hull.
  bool piecesFree(int c, const ConvexShape& other, const Vec3& inside, double h, Vec3 warm);
  bool hullPrimFree(int c, int p, float h);
  bool hullPairFree(int pair, float h);
  std::vector<ConvexShape> primShapes_;  // per primitive (hullBounds)
  // GJK warm starts: the last separating direction per (cover, primitive) and per self pair.
  std::vector<Vec3> primWarm_, pairWarm_;
  // Remembered exact distances (ChainSphereOptions::exactCacheSlots) of one pair.
  struct ExactMemory {
    int count = 0, next = 0;
    std::vector<double> q;  // slots x dof
    std::vector<double> d;  // slots
  };
  // 1 free, 0 blocked, -1 unknown (ask FCL); `record` stores a fresh answer. `dofs`: the group
  // joints the pair's distance depends on (|q - q0| over those only).
  // rates: R_k per joint of `dofs` (|d(q) - d(q0)| <= sum_k rates_k |q_k - q0_k|).
  int recallExact(ExactMemory& m, float h, const std::vector<int>& dofs,
                  const std::vector<double>& rates);
  void recordExact(ExactMemory& m, double d);
  std::vector<ExactMemory> primMemory_;      // cover * prims + prim
  std::vector<ExactMemory> pairMemory_;      // cover * covers + cover
  const double* curQ_ = nullptr;             // configuration of the running check()
  std::vector<std::vector<int>> linkPrims_;  // per cover: primitives it is checked against
  struct SelfPair {
    int a, b;                   // covers, a moving; b has a field (or -1 field: sphere pairs)
    bool field;                 // a is probed against b's distance field
    float la, lb;               // Lipschitz bounds relative to their common ancestor (m/rad)
    int table = -1;             // SphereRobot::tables_
    int anc = -1;               // common ancestor link
    std::vector<int> dofs;      // group joints below anc on both paths (the pair depends on these)
    std::vector<double> rates;  // per dofs entry: R_k of both links summed
  };
  std::vector<std::vector<int>> coverDofs_;      // per cover: the group joints on its path
  std::vector<std::vector<double>> coverRates_;  // ... and their R_k
  std::vector<SelfPair> selfPairs_;
  std::vector<int> movingCovers_;
  // Inflation rates (m per rad of the motion parameter) of the current edge: per cover and per
  // self pair; directional bounds sum_k R_k |u_k| for the edge direction u (<= the L2 bounds).
  std::vector<float> coverRate_, pairRate_;
  void setDirection(const double* u);  // u: unit direction, or null for the L2 bounds
  bool cheap_ = false;                 // check(): spheres only (edgeBlock group tests)
  std::vector<LinkState> ls_;          // per cover
  std::vector<double> sampleScratch_;
  std::vector<int> order_;
  SphereQueryStats stats_;
};

}  // namespace fiore::planner::moveit
