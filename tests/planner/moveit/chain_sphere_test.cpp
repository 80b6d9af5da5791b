// planner/moveit: the chain sphere checker (enclosing covers, Lipschitz bounds, agreement with
// exact FCL on states and whole edges) and the RRT-Connect over it, on the MBM Panda.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>

#include "core/error.hpp"
#include "planner/moveit/chain_sphere_checker.hpp"
#include "planner/moveit/moveit_io.hpp"
#include "planner/moveit/sphere_rrt.hpp"
#include "tests/planner/moveit/mesh_sampling.hpp"

namespace fs = std::filesystem;
using namespace fiore;
using namespace fiore::planner;
using namespace fiore::planner::moveit;

namespace {

const std::string kData = FIORE_TEST_DATA_DIR;
const std::string kPanda = "/work/shared/benchmarks/mbm-panda";

bool havePanda() {
  return fs::exists(kPanda + "/panda.urdf") && fs::exists(kPanda + "/panda.srdf");
}

const RobotDescription& panda() {
  static const RobotDescription d =
      loadRobotDescription(kPanda + "/panda.urdf", kPanda + "/panda.srdf");
  return d;
}

// Coarser than the defaults so the robot side builds in about a second; the guarantees do not
// depend on the resolutions.
ChainSphereOptions testOptions() {
  ChainSphereOptions o;
  o.cell = 0.02;
  o.fineCell = 0.008;
  o.fieldCell = 0.008;
  o.fineFieldCell = 0.006;
  o.tableStep = 0.05;
  o.hullMaxPieces = 16;  // off by default; on here so the agreement tests exercise the pieces
  return o;
}

const std::shared_ptr<const SphereRobot>& pandaSpheres() {
  static const auto r = SphereRobot::build(panda().model, panda().srdf, "panda_arm", testOptions());
  return r;
}

// The test scene (table plate, post, ball) and its request.
struct Fixture {
  PlanningSceneMsg ps;
  MotionPlanRequestMsg rq;
  ScenePtr scene;
  MotionPlanRequest req;
  Eigen::VectorXd start, goal;
};

Fixture fixture() {
  Fixture f;
  f.ps = loadPlanningSceneFile(kData + "/scene_small.yaml");
  f.rq = loadMotionPlanRequestFile(kData + "/request_small.yaml");
  f.scene = makeCollisionScene(panda(), f.ps);
  f.req = toPlanRequest(f.rq, *f.scene, &f.ps);
  const SphereRobot& R = *pandaSpheres();
  f.start.resize(R.dof());
  f.goal.resize(R.dof());
  for (int k = 0; k < R.dof(); ++k) {
    f.start[k] = f.req.start_state.q[R.qIndices()[k]];
    f.goal[k] = f.req.goal.joints.at(panda().model->joints[R.jointIndices()[k]].name);
  }
  return f;
}

// Exact FCL state query for group values q.
struct Exact {
  explicit Exact(const Fixture& f)
      : checker(makeFclChecker(f.scene)),
        ws(checker->makeWorkspace()),
        acm(*f.scene, f.req.allowed),
        state(f.req.start_state) {
    qo.allowed = &acm;
  }
  bool collides(const Eigen::VectorXd& q) {
    const SphereRobot& R = *pandaSpheres();
    for (int k = 0; k < R.dof(); ++k)
      state.q[R.qIndices()[k]] = q[k];
    return ws->inCollision(state, qo);
  }
  // -1 if the straight edge a -> b is free at every step of at most `step` (rad), else the index
  // of the first colliding step.
  int firstCollidingStep(const Eigen::VectorXd& a, const Eigen::VectorXd& b, double step) {
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step)));
    for (int s = 0; s <= steps; ++s)
      if (collides(a + (b - a) * (static_cast<double>(s) / steps))) return s;
    return -1;
  }
  CheckerPtr checker;
  std::unique_ptr<CollisionWorkspace> ws;
  AllowedMatrix acm;
  RobotState state;
  QueryOptions qo;
};

Eigen::VectorXd randomState(std::mt19937_64& rng) {
  const SphereRobot& R = *pandaSpheres();
  Eigen::VectorXd q(R.dof());
  for (int k = 0; k < R.dof(); ++k)
    q[k] = std::uniform_real_distribution<double>(R.lower()[k], R.upper()[k])(rng);
  return q;
}

// The Panda alone with one primitive (box: size; cylinder: radius and size.z() as length).
ScenePtr sceneWithPrimitive(const std::string& name, ShapeType type, const Vec3& size,
                            double radius, const Vec3& at) {
  SceneObject o;
  o.name = name;
  o.X_MapObject = Pose::Identity();
  o.X_MapObject.translation() = at;
  Geometry g;
  g.shape.type = type;
  g.shape.size = size;
  g.shape.radius = radius;
  g.shape.length = size.z();
  o.geometries.push_back(g);
  return CollisionScene::create(panda().model, panda().srdf, {o});
}

// One primitive of a containment test and whether the fixture's start state collides with it.
struct PrimitiveCase {
  ShapeType type;
  Vec3 size;
  double radius;
  Vec3 at;
  bool collides;
};

// The fixture's start state in a scene with no objects near the robot, and its link poses.
struct StartPoses {
  RobotState state;
  std::vector<Pose> X;
};
StartPoses startPoses(const Fixture& f) {
  const ScenePtr probe =
      sceneWithPrimitive("probe", ShapeType::kBox, Vec3(0.01, 0.01, 0.01), 0, Vec3(9, 9, 9));
  const SphereRobot& R = *pandaSpheres();
  StartPoses p{probe->defaultState(), std::vector<Pose>(panda().model->links.size())};
  for (int k = 0; k < R.dof(); ++k)
    p.state.q[R.qIndices()[k]] = f.start[k];
  probe->kinematics().linkPoses(p.state, p.X.data());
  return p;
}

}  // namespace

TEST(ChainSpheres, CoversEncloseSampledMeshSurfaces) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const SphereRobot& R = *pandaSpheres();
  const Model& m = *panda().model;
  std::mt19937_64 rng(7);
  int links = 0;
  for (std::size_t li = 0; li < m.links.size(); ++li) {
    if (m.links[li].collisions.empty()) continue;
    const std::vector<Sphere> spheres = R.linkSpheres(static_cast<int>(li));
    ASSERT_FALSE(spheres.empty()) << m.links[li].name;
    ++links;
    for (const Geometry& g : m.links[li].collisions) {
      ASSERT_TRUE(g.shape.mesh) << m.links[li].name;
      const TriangleMesh& mesh = *g.shape.mesh;
      for (int s = 0; s < 3000; ++s) {
        const Vec3 p =
            g.X_LinkGeom * test::pointOnRandomTriangle(mesh.vertices, mesh.triangles, rng);
        bool inside = false;
        for (const Sphere& sp : spheres)
          inside = inside || (p - sp.center).norm() <= sp.radius + 1e-9;
        ASSERT_TRUE(inside) << m.links[li].name << " point " << p.transpose();
      }
    }
  }
  EXPECT_EQ(links, 11);  // link0..7, hand, two fingers
  EXPECT_GT(R.fineSphereCount(), R.sphereCount());
}

// |c(q + dq) - c(q)| <= L |dq| for sphere centres, with the model's own FK (not the checker's).
// The Panda's non-convex link (link6) gets convex pieces; together they contain every vertex and
// sampled surface point of its mesh (each within 1e-9 m of some piece's hull, GJK), and the
// convex links get none.
TEST(ChainSpheres, ConvexPiecesEncloseTheNonConvexLink) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const SphereRobot& R = *pandaSpheres();
  const Model& m = *panda().model;
  std::mt19937_64 rng(6);
  int withPieces = 0;
  for (std::size_t li = 0; li < m.links.size(); ++li) {
    const auto pieces = R.hullPieces(static_cast<int>(li));
    if (pieces.empty()) {
      if (!m.links[li].collisions.empty()) {
        EXPECT_LE(R.hullConcavity(static_cast<int>(li)), 1e-3) << m.links[li].name;
      }
      continue;
    }
    ++withPieces;
    EXPECT_EQ(m.links[li].name, "panda_link6");
    EXPECT_GT(R.hullConcavity(static_cast<int>(li)), 1e-3);
    EXPECT_LE(static_cast<int>(pieces.size()), R.options().hullMaxPieces);
    for (const auto& piece : pieces)
      ASSERT_FALSE(piece.empty());
    auto distToPieces = [&](const Vec3& p) { return test::distanceToHulls(pieces, p); };
    for (const Geometry& g : m.links[li].collisions) {
      ASSERT_TRUE(g.shape.mesh);
      const TriangleMesh& mesh = *g.shape.mesh;
      for (const Vec3& v : mesh.vertices)
        ASSERT_LE(distToPieces(g.X_LinkGeom * v), 1e-9) << "vertex " << v.transpose();
      for (int s = 0; s < 2000; ++s) {
        const Vec3 p =
            g.X_LinkGeom * test::pointOnRandomTriangle(mesh.vertices, mesh.triangles, rng);
        ASSERT_LE(distToPieces(p), 1e-9) << "surface point " << p.transpose();
      }
    }
  }
  EXPECT_EQ(withPieces, 1);
}

TEST(ChainSpheres, LipschitzBoundsHoldOnRandomMotions) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const SphereRobot& R = *pandaSpheres();
  const ScenePtr S = CollisionScene::create(panda().model, panda().srdf, {});
  const Model& m = *panda().model;
  std::mt19937_64 rng(11);
  std::vector<Pose> A(m.links.size()), B(m.links.size());
  double worstRatio = 0;
  for (int trial = 0; trial < 300; ++trial) {
    Eigen::VectorXd q = randomState(rng), dq(R.dof());
    for (int k = 0; k < R.dof(); ++k)
      dq[k] = std::normal_distribution<double>(0, 1)(rng);
    dq *= 0.02 / dq.norm();
    RobotState sa = S->defaultState(), sb = sa;
    for (int k = 0; k < R.dof(); ++k) {
      sa.q[R.qIndices()[k]] = q[k];
      sb.q[R.qIndices()[k]] = q[k] + dq[k];
    }
    S->kinematics().linkPoses(sa, A.data());
    S->kinematics().linkPoses(sb, B.data());
    for (std::size_t li = 0; li < m.links.size(); ++li) {
      const double L = R.lipschitz(static_cast<int>(li));
      for (const Sphere& sp : R.linkSpheres(static_cast<int>(li))) {
        const double moved = (B[li] * sp.center - A[li] * sp.center).norm();
        // Chord of a path of length <= L |dq| (curvature only makes it shorter).
        ASSERT_LE(moved, L * dq.norm() + 1e-9) << m.links[li].name;
        if (L > 0) worstRatio = std::max(worstRatio, moved / (L * dq.norm()));
      }
    }
  }
  EXPECT_GT(worstRatio, 0.2);  // the bound is not vacuous
  EXPECT_EQ(R.lipschitz(m.linkIndex("panda_link0")), 0.0);
}

// Never "free" where FCL collides, on random states and on states near the table and post;
// the false-alarm rate is printed.
TEST(ChainSpheres, StatesAreConservativeAgainstFcl) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const Fixture f = fixture();
  Exact exact(f);
  SphereProblem P(pandaSpheres(), *f.scene, f.req.start_state, &exact.acm);
  EXPECT_EQ(P.numPrimitives(), 3u);
  std::mt19937_64 rng(3);
  int collide = 0, freeBoth = 0, falseAlarm = 0, n = 0;
  for (int i = 0; i < 4000; ++i) {
    Eigen::VectorXd q = randomState(rng);
    if (i % 2) {  // near the start / goal, where the arm is close to the table
      const Eigen::VectorXd& c = (i % 4 == 1) ? f.start : f.goal;
      q = c + 0.3 * (q - c);
    }
    const bool exactHit = exact.collides(q);
    const bool spheresFree = P.stateFree(q.data());
    ++n;
    if (exactHit) {
      ++collide;
      ASSERT_FALSE(spheresFree) << "missed collision at q = " << q.transpose();
    } else if (spheresFree) {
      ++freeBoth;
    } else {
      ++falseAlarm;
    }
  }
  std::printf("chain spheres vs FCL: %d states, %d colliding, %d free, %d false alarms (%.2f %%)\n",
              n, collide, freeBoth, falseAlarm, 100.0 * falseAlarm / std::max(1, n - collide));
  EXPECT_GT(collide, 100);
  EXPECT_GT(freeBoth, 100);
  // With the exact fallback, a false alarm needs a pair within reach of the padding.
  EXPECT_LE(falseAlarm, (n - collide) / 100);
}

// The spheres alone (no exact fallback) are conservative too: the fallback must not hide a
// cover that misses geometry.
TEST(ChainSpheres, SpheresAloneAreConservative) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  ChainSphereOptions o = testOptions();
  o.exactFallback = false;
  o.tableStep = 0;  // tables off: the pair tests themselves are under test
  const auto robot = SphereRobot::build(panda().model, panda().srdf, "panda_arm", o);
  const Fixture f = fixture();
  Exact exact(f);
  SphereProblem P(robot, *f.scene, f.req.start_state, &exact.acm);
  std::mt19937_64 rng(13);
  int collide = 0, alarms = 0;
  for (int i = 0; i < 3000; ++i) {
    Eigen::VectorXd q = randomState(rng);
    if (i % 2) q = f.goal + 0.3 * (q - f.goal);
    const bool hit = exact.collides(q);
    const bool free = P.stateFree(q.data());
    collide += hit;
    alarms += !hit && !free;
    ASSERT_FALSE(hit && free) << "missed collision at q = " << q.transpose();
  }
  EXPECT_EQ(P.stats().exactQueries, 0);
  EXPECT_GT(collide, 100);
  std::printf("spheres alone: %d colliding of 3000, %d false alarms\n", collide, alarms);
}

// An edge certified free is free everywhere: re-checked with FCL every 0.5 mrad.
TEST(ChainSpheres, CertifiedEdgesAreFreeWhenCheckedDensely) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const Fixture f = fixture();
  Exact exact(f);
  SphereProblem P(pandaSpheres(), *f.scene, f.req.start_state, &exact.acm);
  std::mt19937_64 rng(5);
  int certified = 0, blocked = 0;
  for (int i = 0; i < 150 && certified < 25; ++i) {
    const Eigen::VectorXd a = f.start + 0.4 * (randomState(rng) - f.start);
    const Eigen::VectorXd b = a + 0.25 * (randomState(rng) - a);
    if (!P.edgeFree(a.data(), b.data(), 0.01)) {
      ++blocked;
      continue;
    }
    ++certified;
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / 5e-4)));
    for (int s = 0; s <= steps; ++s) {
      const Eigen::VectorXd q = a + (b - a) * (static_cast<double>(s) / steps);
      ASSERT_FALSE(exact.collides(q)) << "certified edge collides at s = " << s << "/" << steps;
    }
  }
  EXPECT_GE(certified, 10);
  std::printf("edges: %d certified (dense FCL re-check clean), %d blocked\n", certified, blocked);
}

TEST(ChainSpheres, EdgeThroughAnObstacleIsBlocked) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const Fixture f = fixture();
  Exact exact(f);
  SphereProblem P(pandaSpheres(), *f.scene, f.req.start_state, &exact.acm);
  // A colliding midpoint: find a state FCL calls colliding, then an edge through it.
  std::mt19937_64 rng(9);
  int tested = 0;
  for (int i = 0; i < 2000 && tested < 20; ++i) {
    const Eigen::VectorXd mid = randomState(rng);
    if (!exact.collides(mid)) continue;
    const Eigen::VectorXd d = 0.05 * (randomState(rng) - mid);
    const Eigen::VectorXd a = mid - d, b = mid + d;
    bool inLimits = true;
    for (int k = 0; k < a.size(); ++k)
      inLimits = inLimits && a[k] >= pandaSpheres()->lower()[k] &&
                 b[k] <= pandaSpheres()->upper()[k] && b[k] >= pandaSpheres()->lower()[k] &&
                 a[k] <= pandaSpheres()->upper()[k];
    if (!inLimits) continue;
    ++tested;
    EXPECT_FALSE(P.edgeFree(a.data(), b.data(), 0.01));
  }
  EXPECT_GE(tested, 10);
}

TEST(SphereRrt, PlansTheFixtureAndThePathRechecksWithFcl) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const Fixture f = fixture();
  Exact exact(f);
  SphereProblem P(pandaSpheres(), *f.scene, f.req.start_state, &exact.acm);
  for (std::uint64_t seed : {1ull, 2ull, 3ull, 4ull}) {
    SphereRrtOptions o;
    o.seed = seed;
    o.direct_connect = seed != 2;  // also grow the trees
    if (seed == 3) {               // and the short retry of blocked extensions
      o.direct_connect = false;
      o.retry_fraction = 0.1;
    }
    if (seed == 4) {  // the retry of root-only trees
      o.direct_connect = false;
      o.root_retry_fraction = 0.1;
    }
    const SphereRrtResult r = planSphereRrt(P, f.start, f.goal, o);
    ASSERT_EQ(r.code, PlanErrorCode::kSuccess) << r.message;
    ASSERT_GE(r.path.size(), 2u);
    EXPECT_LE((r.path.front() - f.start).norm(), 1e-12);
    EXPECT_LE((r.path.back() - f.goal).norm(), 1e-12);
    EXPECT_LE(r.length, r.initial_length + 1e-9);
    EXPECT_GT(r.state_checks, 0);
    for (std::size_t i = 0; i + 1 < r.path.size(); ++i)
      ASSERT_EQ(exact.firstCollidingStep(r.path[i], r.path[i + 1], 2e-3), -1) << "segment " << i;
  }
}

// MBM bookshelf_small problem 89 (read from the shared archive into a per-process directory): a
// goal with the hand inside a shelf. Its goal is a pocket: almost no full-range edge leaves it
// (checked here), which left the goal tree at its root for a whole second in the session 7
// full run. The pocket escape (per-node step scales, on by default) crawls out and solves it;
// the path is re-checked densely with FCL.
TEST(SphereRrt, PocketGoalIsEscaped) {
  if (!havePanda() || !fs::exists(kPanda + "/problems.tar.bz2")) GTEST_SKIP();
  const fs::path tmp =
      fs::temp_directory_path() / ("fiore_pocket_test_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  const std::string dir = "problems/bookshelf_small_panda/";
  const std::string cmd = "tar -xjf " + kPanda + "/problems.tar.bz2 -C " + tmp.string() + " " +
                          dir + "scene0089.yaml " + dir + "request0089.yaml";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  Fixture f;
  f.ps = loadPlanningSceneFile((tmp / dir / "scene0089.yaml").string());
  f.rq = loadMotionPlanRequestFile((tmp / dir / "request0089.yaml").string());
  fs::remove_all(tmp);
  RequestConversionOptions conv;
  conv.planner_id = "RRTConnect";
  f.scene = makeCollisionScene(panda(), f.ps);
  f.req = toPlanRequest(f.rq, *f.scene, &f.ps, conv);
  const SphereRobot& R = *pandaSpheres();
  f.start.resize(R.dof());
  f.goal.resize(R.dof());
  for (int k = 0; k < R.dof(); ++k) {
    f.start[k] = f.req.start_state.q[R.qIndices()[k]];
    f.goal[k] = f.req.goal.joints.at(panda().model->joints[R.jointIndices()[k]].name);
  }
  Exact exact(f);
  ASSERT_FALSE(exact.collides(f.start));
  ASSERT_FALSE(exact.collides(f.goal));
  SphereProblem P(pandaSpheres(), *f.scene, f.req.start_state, &exact.acm);

  // The pocket: full-range (0.2 x diagonal) edges from the goal toward random samples.
  double diag = 0;
  for (int k = 0; k < R.dof(); ++k)
    diag += (R.upper()[k] - R.lower()[k]) * (R.upper()[k] - R.lower()[k]);
  const double range = 0.2 * std::sqrt(diag);
  std::mt19937_64 rng(89);
  int leave = 0;
  const int tries = 100;
  for (int i = 0; i < tries; ++i) {
    const Eigen::VectorXd s = randomState(rng);
    const Eigen::VectorXd q = f.goal + (s - f.goal) * std::min(1.0, range / (s - f.goal).norm());
    leave += P.edgeFree(f.goal.data(), q.data(), 0.01);
  }
  EXPECT_LE(leave, 3) << "the fixture's goal is no pocket";

  SphereRrtOptions o;
  o.time_limit = 60;
  o.cpu_time_limit = 5;  // the machine may be loaded: CPU, not wall
  ASSERT_GT(o.pocket_min_scale, 0) << "the pocket escape is the default";
  int solved = 0;
  for (std::uint64_t seed : {1ull, 2ull}) {
    o.seed = seed;
    const SphereRrtResult r = planSphereRrt(P, f.start, f.goal, o);
    ASSERT_EQ(r.code, PlanErrorCode::kSuccess) << "seed " << seed << ": " << r.message;
    ++solved;
    EXPECT_GT(r.scaled_nodes, 0) << "solved without the pocket escape";
    EXPECT_LE((r.path.back() - f.goal).norm(), 1e-12);
    for (std::size_t i = 0; i + 1 < r.path.size(); ++i)
      ASSERT_EQ(exact.firstCollidingStep(r.path[i], r.path[i + 1], 2e-3), -1)
          << "seed " << seed << " segment " << i;
  }
  EXPECT_EQ(solved, 2);
}

// The CPU-time limit stops the planner, by this thread's CPU clock.
TEST(SphereRrt, CpuTimeLimitStops) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const Fixture f = fixture();
  Exact exact(f);
  SphereProblem P(pandaSpheres(), *f.scene, f.req.start_state, &exact.acm);
  SphereRrtOptions o;
  o.direct_connect = false;
  o.cpu_time_limit = 1e-9;  // already spent on the start and goal checks
  o.time_limit = 60;
  const SphereRrtResult r = planSphereRrt(P, f.start, f.goal, o);
  EXPECT_EQ(r.code, PlanErrorCode::kTimedOut) << r.message;
  EXPECT_NE(r.message.find("CPU time"), std::string::npos) << r.message;
  EXPECT_LT(r.plan_cpu_time, 0.05);
  EXPECT_EQ(r.tree_nodes, 2);  // the roots only: no iteration ran
  SphereRrtOptions bad;
  bad.cpu_time_limit = -1;
  EXPECT_EQ(planSphereRrt(P, f.start, f.goal, bad).code, PlanErrorCode::kInvalidMotionPlan);
}

TEST(SphereRrt, BadRequestsGetCodes) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const Fixture f = fixture();
  Exact exact(f);
  SphereProblem P(pandaSpheres(), *f.scene, f.req.start_state, &exact.acm);
  Eigen::VectorXd shortStart = f.start.head(6);
  EXPECT_EQ(planSphereRrt(P, shortStart, f.goal).code, PlanErrorCode::kInvalidRobotState);
  Eigen::VectorXd outside = f.start;
  outside[3] = 1.0;  // panda_joint4 is limited to [-3.07, -0.07]
  const SphereRrtResult r = planSphereRrt(P, outside, f.goal);
  EXPECT_EQ(r.code, PlanErrorCode::kInvalidRobotState);
  EXPECT_NE(r.message.find("outside its limits"), std::string::npos) << r.message;
  Eigen::VectorXd nan = f.goal;
  nan[0] = NAN;
  EXPECT_EQ(planSphereRrt(P, f.start, nan).code, PlanErrorCode::kInvalidRobotState);
  // A goal in the table.
  std::mt19937_64 rng(4);
  Eigen::VectorXd inTable;
  for (int i = 0; i < 5000; ++i) {
    inTable = randomState(rng);
    if (exact.collides(inTable)) break;
  }
  ASSERT_TRUE(exact.collides(inTable));
  const SphereRrtResult g = planSphereRrt(P, f.start, inTable);
  EXPECT_EQ(g.code, PlanErrorCode::kGoalInCollision);
  EXPECT_NE(g.message.find(" -- "), std::string::npos) << g.message;  // names the pair
  EXPECT_EQ(planSphereRrt(P, inTable, f.goal).code, PlanErrorCode::kStartStateInCollision);
  SphereRrtOptions bad;
  bad.resolution = 0;
  EXPECT_EQ(planSphereRrt(P, f.start, f.goal, bad).code, PlanErrorCode::kInvalidMotionPlan);
  for (double fraction : {-0.1, 1.0, static_cast<double>(NAN)}) {
    SphereRrtOptions retry;
    retry.retry_fraction = fraction;
    const SphereRrtResult rr = planSphereRrt(P, f.start, f.goal, retry);
    EXPECT_EQ(rr.code, PlanErrorCode::kInvalidMotionPlan) << fraction;
    EXPECT_NE(rr.message.find("retry_fraction"), std::string::npos) << rr.message;
    SphereRrtOptions root;
    root.root_retry_fraction = fraction;
    const SphereRrtResult rt = planSphereRrt(P, f.start, f.goal, root);
    EXPECT_EQ(rt.code, PlanErrorCode::kInvalidMotionPlan) << fraction;
    EXPECT_NE(rt.message.find("root_retry_fraction"), std::string::npos) << rt.message;
  }
  for (double scale : {-0.1, 1.5, static_cast<double>(NAN)}) {
    SphereRrtOptions pocket;
    pocket.pocket_min_scale = scale;
    const SphereRrtResult rp = planSphereRrt(P, f.start, f.goal, pocket);
    EXPECT_EQ(rp.code, PlanErrorCode::kInvalidMotionPlan) << scale;
    EXPECT_NE(rp.message.find("pocket_min_scale"), std::string::npos) << rp.message;
  }
  SphereRrtOptions fails;
  fails.pocket_failures = 0;
  EXPECT_EQ(planSphereRrt(P, f.start, f.goal, fails).code, PlanErrorCode::kInvalidMotionPlan);
  // Cancelled before it starts growing trees.
  std::atomic<bool> cancel{true};
  SphereRrtOptions c;
  c.cancel = &cancel;
  c.direct_connect = false;
  EXPECT_EQ(planSphereRrt(P, f.start, f.goal, c).code, PlanErrorCode::kPreempted);
}

TEST(ChainSpheres, BuildAndProblemErrors) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  try {
    SphereRobot::build(panda().model, panda().srdf, "no_such_group", testOptions());
    FAIL() << "expected kUnknownGroup";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kUnknownGroup);
  }
  ChainSphereOptions bad = testOptions();
  bad.cell = 0;
  EXPECT_THROW(SphereRobot::build(panda().model, panda().srdf, "panda_arm", bad), Error);
  EXPECT_THROW(SphereRobot::build(nullptr, panda().srdf, "panda_arm", testOptions()), Error);
  // An environment mesh is not modelled by the fast path: a clear kUnsupported.
  SceneObject meshObject;
  meshObject.name = "mesh_obstacle";
  meshObject.geometries = panda().model->links[panda().model->linkIndex("panda_hand")].collisions;
  const ScenePtr withMesh = CollisionScene::create(panda().model, panda().srdf, {meshObject});
  try {
    SphereProblem P(pandaSpheres(), *withMesh, withMesh->defaultState());
    FAIL() << "expected kUnsupported";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kUnsupported);
    EXPECT_NE(std::string(e.what()).find("mesh_obstacle"), std::string::npos) << e.what();
  }
}

// The exact fallback's shortcuts (remembered FCL distances with their Lipschitz reach, mesh
// vertices within the inflation, primitives as triangle surfaces with a containment test) give
// the answers of the plain fallback: the same problem with the distance memory off agrees state
// by state and edge by edge, and nothing it calls free collides for FCL.
TEST(ChainSpheres, ExactShortcutsAgreeWithThePlainFallback) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  ChainSphereOptions off = testOptions();
  off.exactCacheSlots = 0;
  off.hullBounds = false;
  const auto plainRobot = SphereRobot::build(panda().model, panda().srdf, "panda_arm", off);
  const Fixture f = fixture();
  Exact exact(f);
  SphereProblem fast(pandaSpheres(), *f.scene, f.req.start_state, &exact.acm);
  SphereProblem plain(plainRobot, *f.scene, f.req.start_state, &exact.acm);
  std::mt19937_64 rng(21);
  int stateMismatch = 0, edgeMismatch = 0, freeEdges = 0, blockedEdges = 0;
  // Random walks near the goal (the table and the post are close there): consecutive states
  // are near each other, as along a planner's edges, so the memory is exercised.
  Eigen::VectorXd q = f.goal;
  for (int i = 0; i < 1500; ++i) {
    Eigen::VectorXd next = q + 0.03 * (randomState(rng) - q);
    if (i % 100 == 0) next = f.goal + 0.2 * (randomState(rng) - f.goal);
    const bool a = fast.stateFree(next.data()), b = plain.stateFree(next.data());
    stateMismatch += a != b;
    if (a) {
      ASSERT_FALSE(exact.collides(next)) << "called free, collides: " << next.transpose();
    }
    if (i % 5 == 0) {
      const bool ea = fast.edgeFree(q.data(), next.data(), 0.01);
      const bool eb = plain.edgeFree(q.data(), next.data(), 0.01);
      edgeMismatch += ea != eb;
      freeEdges += ea;
      blockedEdges += !ea;
    }
    q = next;
  }
  std::printf(
      "shortcuts: FCL queries %ld (plain %ld), remembered %ld, vertex decisions %ld, hull "
      "%ld/%ld; %d free / %d blocked edges; mismatches %d states, %d edges\n",
      fast.stats().exactQueries, plain.stats().exactQueries, fast.stats().exactCacheHits,
      fast.stats().vertexBlocks, fast.stats().hullFree, fast.stats().hullTests, freeEdges,
      blockedEdges, stateMismatch, edgeMismatch);
  // Both decide d > h from the same exact distances; only rounding at d == h may differ.
  EXPECT_LE(stateMismatch, 2);
  EXPECT_LE(edgeMismatch, 1);
  EXPECT_GT(freeEdges, 20);
  EXPECT_GT(blockedEdges, 5);
  EXPECT_GT(fast.stats().exactCacheHits, 0);
  EXPECT_GT(fast.stats().vertexBlocks, 0);
  EXPECT_GT(fast.stats().hullFree, 0);
  EXPECT_EQ(plain.stats().hullTests, 0);
  EXPECT_LT(fast.stats().exactQueries, plain.stats().exactQueries);
  EXPECT_EQ(plain.stats().exactCacheHits, 0);
  off.exactCacheSlots = -1;
  EXPECT_THROW(SphereRobot::build(panda().model, panda().srdf, "panda_arm", off), Error);
}

// A link swallowed whole by a primitive (no surface contact at all) collides: the solid, not
// only its surface, counts. A box and a cylinder around the hand, and one far away.
TEST(ChainSpheres, LinkInsideAPrimitiveIsBlocked) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const Fixture f = fixture();
  const Model& m = *panda().model;
  const auto [state, X] = startPoses(f);
  const Vec3 hand = X[m.linkIndex("panda_hand")].translation();
  auto withObject = [](ShapeType type, const Vec3& size, double radius, const Vec3& at) {
    return sceneWithPrimitive("swallow", type, size, radius, at);
  };
  const PrimitiveCase cases[] = {
      {ShapeType::kBox, Vec3(0.6, 0.6, 0.6), 0, hand, true},
      {ShapeType::kCylinder, Vec3(0, 0, 0.7), 0.35, hand, true},
      {ShapeType::kBox, Vec3(0.2, 0.2, 0.2), 0, hand + Vec3(0, 0, 2.5), false}};
  for (const PrimitiveCase& c : cases) {
    const ScenePtr scene = withObject(c.type, c.size, c.radius, c.at);
    const CheckerPtr fcl = makeFclChecker(scene);
    const auto ws = fcl->makeWorkspace();
    EXPECT_EQ(ws->inCollision(state, QueryOptions{}), c.collides);
    SphereProblem P(pandaSpheres(), *scene, state);
    EXPECT_EQ(P.stateFree(f.start.data()), !c.collides);
    if (c.collides) {
      EXPECT_NE(P.firstContact(f.start.data()).find("swallow"), std::string::npos);
    }
  }
}

// The containment test itself (a mesh piece inside a box / cylinder while the surfaces are
// apart): with the vertex shortcut off, a box and a cylinder 3 m across around the base hold
// every moving link (the Panda reaches ~1.1 m), so FCL's surface distance is positive for every
// pair and only the containment test can answer "blocked". States and edges are blocked, FCL
// agrees, and the counters show who decided; a small box far away stays free.
TEST(ChainSpheres, ContainmentDecidesWhenTheSurfacesAreApart) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const Fixture f = fixture();
  const Model& m = *panda().model;
  ChainSphereOptions noVertex = testOptions();
  noVertex.vertexShortcut = false;
  const auto robotNoVertex = SphereRobot::build(panda().model, panda().srdf, "panda_arm", noVertex);
  const SphereRobot& R = *pandaSpheres();
  auto withObject = [](ShapeType type, const Vec3& size, double radius, const Vec3& at) {
    return sceneWithPrimitive("hold", type, size, radius, at);
  };
  const auto [state, X] = startPoses(f);
  const Vec3 base = X[m.linkIndex("panda_link0")].translation();
  // By construction: every moving link's spheres (which enclose its meshes) lie well inside.
  double reach = 0;
  for (std::size_t l = 0; l < m.links.size(); ++l) {
    if (R.lipschitz(static_cast<int>(l)) <= 0) continue;
    for (const Sphere& s : R.linkSpheres(static_cast<int>(l)))
      reach = std::max(reach, (X[l] * s.center - base).norm() + s.radius);
  }
  ASSERT_GT(reach, 0.5);
  ASSERT_LT(reach, 1.3);
  const PrimitiveCase cases[] = {
      {ShapeType::kBox, Vec3(3, 3, 3), 0, base, true},
      {ShapeType::kCylinder, Vec3(0, 0, 3), 1.5, base, true},
      {ShapeType::kBox, Vec3(0.2, 0.2, 0.2), 0, base + Vec3(0, 0, 4), false}};
  std::mt19937_64 rng(33);
  for (const PrimitiveCase& c : cases) {
    const ScenePtr scene = withObject(c.type, c.size, c.radius, c.at);
    const auto ws = makeFclChecker(scene)->makeWorkspace();
    EXPECT_EQ(ws->inCollision(state, QueryOptions{}), c.collides);
    SphereProblem P(robotNoVertex, *scene, state);
    SphereProblem withVertex(pandaSpheres(), *scene, state);
    EXPECT_EQ(P.stateFree(f.start.data()), !c.collides);
    EXPECT_EQ(withVertex.stateFree(f.start.data()), !c.collides);
    if (c.collides) {
      const Eigen::VectorXd q = randomState(rng);
      EXPECT_FALSE(P.edgeFree(f.start.data(), q.data(), 0.05));  // blocked at its start
      EXPECT_GT(P.stats().containmentBlocks, 0);
      EXPECT_EQ(P.stats().exactRescues, 0);
      EXPECT_GT(withVertex.stats().vertexBlocks, 0);
      EXPECT_EQ(withVertex.stats().exactQueries, 0);
    } else {
      EXPECT_EQ(P.stats().containmentBlocks, 0);
    }
    EXPECT_EQ(P.stats().vertexBlocks, 0);
  }
}

// The pair tables' exact bounds (FCL's distance at a cell centre widened by the cell's reach)
// hold for FCL's distance between the two links at random configurations: never a lower bound
// above the true distance (the checker would call a touching pair free) nor an upper bound
// below it. The reference is the FCL backend's minimum distance with every other pair allowed.
TEST(ChainSpheres, PairTableBoundsHoldAgainstFcl) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const SphereRobot& R = *pandaSpheres();
  ASSERT_GT(R.pairTableCount(), 0);
  const ScenePtr scene = CollisionScene::create(panda().model, panda().srdf, {});
  const CheckerPtr fcl = makeFclChecker(scene);
  auto ws = fcl->makeWorkspace();
  const Model& m = *panda().model;
  std::vector<AllowedMatrix> only;  // per table: every robot pair allowed but the table's
  for (int t = 0; t < R.pairTableCount(); ++t) {
    const auto [la, lb] = R.pairTableLinks(t);
    ASSERT_GE(la, 0);
    ASSERT_GE(lb, 0);
    AllowedCollisions ac;
    for (std::size_t i = 0; i < m.links.size(); ++i) {
      for (std::size_t j = i + 1; j < m.links.size(); ++j) {
        const bool same = (static_cast<int>(i) == la && static_cast<int>(j) == lb) ||
                          (static_cast<int>(i) == lb && static_cast<int>(j) == la);
        if (!same) ac.allow(m.links[i].name, m.links[j].name);
      }
    }
    only.emplace_back(*scene, ac);
  }
  std::mt19937_64 rng(77);
  RobotState state = scene->defaultState();
  int below = 0, above = 0, certifiedFree = 0, certifiedBlocked = 0, outside = 0, queries = 0;
  double worstSlack = INFINITY;
  for (int i = 0; i < 1200; ++i) {
    const Eigen::VectorXd q = randomState(rng);
    for (int k = 0; k < R.dof(); ++k)
      state.q[R.qIndices()[k]] = q[k];
    for (int t = 0; t < R.pairTableCount(); ++t) {
      double lo = 0, hi = 0;
      if (!R.pairTableBounds(t, q.data(), lo, hi)) {
        ++outside;
        continue;
      }
      QueryOptions qo;
      qo.allowed = &only[t];
      qo.checkEnvironment = false;
      const double d = std::max(0.0, ws->minDistance(state, qo));
      ++queries;
      below += lo > d;  // would call the pair free at inflations in (d, lo)
      above += hi < d;
      if (lo > 0) worstSlack = std::min(worstSlack, d - lo);
      certifiedFree += lo > 1e-3 && lo < R.options().tableMargin;  // exact, not the sphere bit
      certifiedBlocked += std::isfinite(hi);
    }
  }
  std::printf(
      "pair tables: %d, %d lookups (%d outside), exact lower bounds > 1 mm %d, finite upper "
      "bounds %d, smallest d - lower (lower > 0) %.5f m\n",
      R.pairTableCount(), queries, outside, certifiedFree, certifiedBlocked, worstSlack);
  EXPECT_EQ(below, 0);
  EXPECT_EQ(above, 0);
  EXPECT_EQ(outside, 0);
  EXPECT_GT(certifiedBlocked, 0);
  // Out of range or a bad index: no answer.
  double lo = 0, hi = 0;
  std::vector<double> q(R.dof(), 0.0);
  EXPECT_FALSE(R.pairTableBounds(-1, q.data(), lo, hi));
  EXPECT_FALSE(R.pairTableBounds(R.pairTableCount(), q.data(), lo, hi));
  EXPECT_FALSE(R.pairTableBounds(0, nullptr, lo, hi));
  for (int k = 0; k < R.dof(); ++k)
    q[k] = R.upper()[k] + 1.0;
  EXPECT_FALSE(R.pairTableBounds(0, q.data(), lo, hi));
  EXPECT_EQ(R.pairTableLinks(-1).first, -1);
}

// Edge sample groups (ChainSphereOptions::edgeBlock): a group passes only when its spheres,
// inflated over the whole group, clear everything, and a failing group falls back to the same
// samples as the plain edge check, so the answers are the plain ones (edge by edge), the
// groups save state tests, and every certified edge is free for FCL when checked densely.
TEST(ChainSpheres, EdgeGroupsAgreeWithPlainSamples) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  ASSERT_GT(pandaSpheres()->options().edgeBlock, 1);
  ChainSphereOptions plainOptions = testOptions();
  plainOptions.edgeBlock = 1;
  const auto plainRobot =
      SphereRobot::build(panda().model, panda().srdf, "panda_arm", plainOptions);
  const Fixture f = fixture();
  Exact exact(f);
  SphereProblem grouped(pandaSpheres(), *f.scene, f.req.start_state, &exact.acm);
  SphereProblem plain(plainRobot, *f.scene, f.req.start_state, &exact.acm);
  std::mt19937_64 rng(31);
  int mismatch = 0, free = 0, blocked = 0, dense = 0;
  for (int i = 0; i < 300; ++i) {
    // Edges near the goal (table and post close) and long ones through the workspace.
    const Eigen::VectorXd a =
        i % 3 == 0 ? randomState(rng) : Eigen::VectorXd(f.goal + 0.3 * (randomState(rng) - f.goal));
    const Eigen::VectorXd b = a + (i % 3 == 0 ? 0.5 : 0.2) * (randomState(rng) - a);
    const bool g = grouped.edgeFree(a.data(), b.data(), 0.01);
    const bool p = plain.edgeFree(a.data(), b.data(), 0.01);
    mismatch += g != p;
    free += g;
    blocked += !g;
    if (g && dense < 20) {
      ++dense;
      ASSERT_EQ(exact.firstCollidingStep(a, b, 1e-3), -1) << "grouped edge " << i << " collides";
    }
  }
  std::printf(
      "edge groups: %d free / %d blocked edges, mismatches %d; state tests %ld grouped vs %ld "
      "plain, %ld of %ld groups passed\n",
      free, blocked, mismatch, grouped.stats().states, plain.stats().states,
      grouped.stats().groupPasses, grouped.stats().groupTests);
  EXPECT_LE(mismatch, 1);  // only float rounding at an exact tie may differ
  EXPECT_GT(free, 30);
  EXPECT_GT(blocked, 30);
  EXPECT_GT(grouped.stats().groupPasses, 0);
  EXPECT_EQ(plain.stats().groupTests, 0);
  EXPECT_LT(grouped.stats().states, plain.stats().states);
  ChainSphereOptions bad = testOptions();
  bad.edgeBlock = 0;
  EXPECT_THROW(SphereRobot::build(panda().model, panda().srdf, "panda_arm", bad), Error);
}
