// planner/moveit: MoveIt PlanningScene / MotionPlanRequest input, the Panda (URDF + SRDF) through
// the planner and all three backends, and the Panda's sphere model.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <random>
#include <string>

#include "core/error.hpp"
#include "planner/arm/arm_planner.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "planner/moveit/moveit_io.hpp"
#include "planner/moveit/sphere_model.hpp"
#include "planner/moveit/tight_sphere_checker.hpp"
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

// The Error's full message for a request text, or "" when it parses.
std::string requestError(const std::string& text) {
  try {
    parseMotionPlanRequest(text, "request0001.yaml");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}
std::string sceneError(const std::string& text) {
  try {
    parsePlanningScene(text, "scene0001.yaml");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

const char* kGoodRequest = R"(
group_name: panda_arm
goal_constraints:
  - joint_constraints:
      - {joint_name: panda_joint1, position: 0.1}
      - {joint_name: panda_joint2, position: 0.2}
      - {joint_name: panda_joint3, position: 0.3}
)";

// Dense FCL check of a joint path of the group.
bool pathFree(const CollisionScene& S, const MotionPlanRequest& req,
              const std::vector<Eigen::VectorXd>& path) {
  const auto joints = groupJointIndices(S.robot(), S.srdf(), req.group_name);
  const AllowedMatrix acm(S, req.allowed);
  QueryOptions qo;
  qo.allowed = &acm;
  auto ws = makeFclChecker(std::shared_ptr<const CollisionScene>(&S, [](const CollisionScene*) {
            }))->makeWorkspace();
  RobotState st = req.start_state;
  for (std::size_t k = 0; k + 1 < path.size(); ++k) {
    const int n = std::max(1, static_cast<int>(std::ceil((path[k + 1] - path[k]).norm() / 0.005)));
    for (int i = 0; i <= n; ++i) {
      const Eigen::VectorXd q = path[k] + (path[k + 1] - path[k]) * (static_cast<double>(i) / n);
      for (std::size_t j = 0; j < joints.size(); ++j)
        st.q[S.robot().joints[joints[j]].qIndex] = q[static_cast<Eigen::Index>(j)];
      if (ws->inCollision(st, qo)) return false;
    }
  }
  return true;
}

}  // namespace

// ------------------------------------------------------------------------------- parsing

TEST(MoveItParse, FixturesLoad) {
  const auto s = loadPlanningSceneFile(kData + "/scene_small.yaml");
  EXPECT_EQ(s.name, "test_scene");
  ASSERT_EQ(s.collision_objects.size(), 2u);
  EXPECT_EQ(s.collision_objects[0].id, "table");
  EXPECT_EQ(s.collision_objects[0].frame_id, "world");
  EXPECT_NEAR(s.collision_objects[0].pose.translation().x(), 0.6, 1e-12);
  ASSERT_EQ(s.collision_objects[1].primitives.size(), 2u);
  EXPECT_EQ(s.collision_objects[1].primitives[0].type, PrimitiveType::kCylinder);
  EXPECT_EQ(s.collision_objects[1].primitives[1].type, PrimitiveType::kSphere);
  ASSERT_TRUE(s.robot_state.has_value());
  EXPECT_EQ(s.robot_state->joint_state.name.size(), 8u);
  ASSERT_EQ(s.allowed_collision_matrix.entry_names.size(), 2u);
  const auto r = loadMotionPlanRequestFile(kData + "/request_small.yaml");
  EXPECT_EQ(r.group_name, "panda_arm");
  EXPECT_DOUBLE_EQ(r.allowed_planning_time, 2.0);
  EXPECT_DOUBLE_EQ(r.max_velocity_scaling_factor, 0.5);
  EXPECT_DOUBLE_EQ(r.max_acceleration_scaling_factor, 1.0);  // 0 = MoveIt default
  ASSERT_EQ(r.goal_constraints.size(), 1u);
  EXPECT_EQ(r.goal_constraints[0].joint_constraints.size(), 7u);
  EXPECT_DOUBLE_EQ(r.goal_constraints[0].joint_constraints[6].tolerance_above, 0.01);
}

TEST(MoveItParse, JsonTextIsAccepted) {
  const auto r = parseMotionPlanRequest(
      R"({"group_name": "panda_arm", "planner_id": "RRTConnect", "goal_constraints":
          [{"joint_constraints": [{"joint_name": "panda_joint1", "position": 0.5}]}]})",
      "rpc");
  EXPECT_EQ(r.planner_id, "RRTConnect");
  EXPECT_DOUBLE_EQ(r.goal_constraints[0].joint_constraints[0].position, 0.5);
}

TEST(MoveItParse, NonFiniteNumberNamesFileAndPath) {
  std::string t = kGoodRequest;
  t.replace(t.find("position: 0.3"), 13, "position: .nan");
  EXPECT_EQ(requestError(t),
            "request0001.yaml: goal_constraints[0].joint_constraints[2].position: must be a "
            "finite number");
  t = kGoodRequest;
  t.replace(t.find("position: 0.3"), 13, "position: abc");
  EXPECT_NE(requestError(t).find("joint_constraints[2].position: must be a finite number"),
            std::string::npos);
}

TEST(MoveItParse, BadSyntax) {
  try {
    parsePlanningScene("world: {collision_objects: [\n", "scene0001.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kParseError);
    EXPECT_EQ(e.source(), "scene0001.yaml");
  }
  EXPECT_NE(sceneError("- a\n- b\n").find("not a mapping"), std::string::npos);
}

TEST(MoveItParse, WrongTypes) {
  EXPECT_NE(requestError("group_name: [a, b]\ngoal_constraints: []\n")
                .find("group_name: must be a string"),
            std::string::npos);
  EXPECT_NE(requestError(std::string(kGoodRequest) + "num_planning_attempts: 1.5\n")
                .find("num_planning_attempts: must be an integer"),
            std::string::npos);
  EXPECT_NE(requestError(std::string(kGoodRequest) + "max_velocity_scaling_factor: 2\n")
                .find("max_velocity_scaling_factor: must be in [0, 1]"),
            std::string::npos);
  EXPECT_NE(sceneError("world: {collision_objects: {id: a}}\n")
                .find("world.collision_objects: must be a list"),
            std::string::npos);
  EXPECT_NE(sceneError("allowed_collision_matrix: {entry_names: [a, b], entry_values: "
                       "[[false, maybe], [true, false]]}\n")
                .find("allowed_collision_matrix.entry_values[0][1]: must be true or false"),
            std::string::npos);
}

TEST(MoveItParse, UnknownFieldsAndPrimitives) {
  EXPECT_NE(requestError(std::string(kGoodRequest) + "planer_id: RRT\n")
                .find("request0001.yaml: planer_id: unknown field"),
            std::string::npos);
  const std::string scene = R"(
world:
  collision_objects:
    - id: thing
      primitives: [{type: torus, dimensions: [1, 2]}]
      primitive_poses: [{position: [0, 0, 0], orientation: [0, 0, 0, 1]}]
)";
  EXPECT_NE(sceneError(scene).find("world.collision_objects[0].primitives[0].type: unknown "
                                   "primitive type 'torus'"),
            std::string::npos);
  std::string cone = scene;
  cone.replace(cone.find("torus"), 5, "cone");
  try {
    parsePlanningScene(cone, "s.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kUnsupported);
  }
  std::string dims = scene;
  dims.replace(dims.find("torus, dimensions: [1, 2]"), 25, "box, dimensions: [1, 2]");
  EXPECT_NE(sceneError(dims).find("dimensions: must have 3 numbers for a box, has 2"),
            std::string::npos);
}

TEST(MoveItParse, ZeroNormQuaternion) {
  const std::string scene = R"(
world:
  collision_objects:
    - id: thing
      primitives: [{type: box, dimensions: [1, 1, 1]}]
      primitive_poses: [{position: [0, 0, 0], orientation: [0, 0, 0, 0]}]
)";
  EXPECT_EQ(sceneError(scene),
            "scene0001.yaml: world.collision_objects[0].primitive_poses[0].orientation: "
            "quaternion has zero norm");
}

TEST(MoveItParse, MissingFields) {
  EXPECT_NE(requestError("goal_constraints: []\n").find("group_name: missing field"),
            std::string::npos);
  EXPECT_NE(requestError("group_name: panda_arm\n").find("goal_constraints: missing field"),
            std::string::npos);
  EXPECT_NE(requestError("group_name: panda_arm\ngoal_constraints:\n  - joint_constraints:\n"
                         "      - {joint_name: panda_joint1}\n")
                .find("goal_constraints[0].joint_constraints[0].position: missing field"),
            std::string::npos);
  EXPECT_NE(sceneError("world:\n  collision_objects:\n    - primitives: []\n")
                .find("world.collision_objects[0].id: missing field"),
            std::string::npos);
  EXPECT_NE(sceneError("world:\n  collision_objects:\n    - id: a\n      primitives: [{type: "
                       "box, dimensions: [1, 1, 1]}]\n")
                .find("primitive_poses: has 0 entries but primitives has 1"),
            std::string::npos);
}

// ------------------------------------------------------------------- conversion, the Panda

TEST(MoveItPanda, ObjectPosesComposeAsMoveIt) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const auto s = loadPlanningSceneFile(kData + "/scene_small.yaml");
  const auto objs = toSceneObjects(s, *panda().model);
  ASSERT_EQ(objs.size(), 2u);
  // table: object pose (0.6, 0, 0) then primitive pose (0, 0, 0.2).
  const Pose X = objs[0].X_MapObject * objs[0].geometries[0].X_LinkGeom;
  EXPECT_NEAR((X.translation() - Vec3(0.6, 0, 0.2)).norm(), 0, 1e-12);
  EXPECT_EQ(objs[1].geometries[0].shape.type, ShapeType::kCylinder);
  EXPECT_DOUBLE_EQ(objs[1].geometries[0].shape.length, 0.6);
  EXPECT_DOUBLE_EQ(objs[1].geometries[0].shape.radius, 0.03);
}

TEST(MoveItPanda, JointNotInGroupAndUnknownGroup) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const auto ps = loadPlanningSceneFile(kData + "/scene_small.yaml");
  const ScenePtr S = makeCollisionScene(panda(), ps);
  auto r = loadMotionPlanRequestFile(kData + "/request_small.yaml");
  r.goal_constraints[0].joint_constraints[2].joint_name = "panda_finger_joint1";
  try {
    toPlanRequest(r, *S, &ps);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kUnknownJoint);
    EXPECT_NE(std::string(e.what()).find("goal_constraints[0].joint_constraints[2].joint_name: "
                                         "joint 'panda_finger_joint1' is not in group "
                                         "'panda_arm'"),
              std::string::npos);
  }
  r = loadMotionPlanRequestFile(kData + "/request_small.yaml");
  r.goal_constraints[0].joint_constraints.pop_back();
  EXPECT_THROW(toPlanRequest(r, *S, &ps), Error);  // panda_joint7 unconstrained
  r = loadMotionPlanRequestFile(kData + "/request_small.yaml");
  r.start_state->joint_state.name[0] = "elbow";
  EXPECT_THROW(toPlanRequest(r, *S, &ps), Error);
}

TEST(MoveItPanda, RobotWithoutSrdfGroupGivesClearError) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const RobotDescription bare =
      loadRobotDescription(kPanda + "/panda.urdf", kData + "/no_group.srdf");
  const auto ps = loadPlanningSceneFile(kData + "/scene_small.yaml");
  const ScenePtr S = makeCollisionScene(bare, ps);
  const auto r = loadMotionPlanRequestFile(kData + "/request_small.yaml");
  try {
    toPlanRequest(r, *S, &ps);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kUnknownGroup);
    EXPECT_NE(std::string(e.what()).find("has no SRDF group 'panda_arm' (its SRDF defines no "
                                         "groups)"),
              std::string::npos);
  }
}

TEST(MoveItPanda, PlansWithEveryBackendAndRechecks) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const auto ps = loadPlanningSceneFile(kData + "/scene_small.yaml");
  const auto rq = loadMotionPlanRequestFile(kData + "/request_small.yaml");
  const ScenePtr S = makeCollisionScene(panda(), ps);
  const MotionPlanRequest req = toPlanRequest(rq, *S, &ps);
  ASSERT_EQ(req.goal.joints.size(), 7u);
  // The scene ACM's true entry reaches the request.
  ASSERT_EQ(req.allowed.entries().size(), 1u);
  const ScenePtr spheres = CollisionScene::create(sphereApproximatedModel(*panda().model, 0.02),
                                                  panda().srdf, S->objects());
  const std::vector<std::pair<std::string, CheckerPtr>> backends = {
      {"tight", makeTightSphereChecker(S)},
      {"fcl", makeFclChecker(S)},
      {"bullet", makeBulletChecker(S)},
      {"spheres", makeSphereChecker(spheres)}};
  for (const auto& [name, checker] : backends) {
    SCOPED_TRACE(name);
    const ArmPlanner planner(checker);
    const MotionPlanResponse res = planner.plan(req);
    ASSERT_EQ(res.error_code, PlanErrorCode::kSuccess) << res.message;
    ASSERT_GE(res.path.size(), 2u);
    EXPECT_TRUE(pathFree(*S, req, res.path));
    // Time parametrization over 7 joints, from the URDF limits, scaled by 0.5.
    ASSERT_FALSE(res.trajectory.points.empty());
    EXPECT_EQ(res.trajectory.joint_names.size(), 7u);
    EXPECT_EQ(res.trajectory.points.back().positions.size(), 7u);
    EXPECT_GT(res.trajectory.points.back().time_from_start, 0.0);
    for (const auto& p : res.trajectory.points) {
      for (std::size_t j = 0; j < 7; ++j) {
        const Joint& jt = S->robot().joints[S->robot().jointIndex(res.trajectory.joint_names[j])];
        EXPECT_LE(std::abs(p.velocities[j]), 0.5 * jt.limits.velocity + 1e-9);
      }
    }
  }
}

TEST(MoveItPanda, SrdfDisabledPairsAreHonoured) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const ScenePtr S = CollisionScene::create(panda().model, panda().srdf, {});
  for (const auto& [a, b] : S->selfPairs()) {
    for (const auto& d : panda().srdf.disabledCollisions) {
      const std::string& na = S->robotLinks()[a].name;
      const std::string& nb = S->robotLinks()[b].name;
      EXPECT_FALSE((na == d.link1 && nb == d.link2) || (na == d.link2 && nb == d.link1))
          << na << " " << nb;
    }
  }
}

TEST(MoveItPanda, SphereModelEnclosesMeshes) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  std::mt19937 rng(7);
  int meshes = 0;
  for (const Link& link : panda().model->links) {
    for (const Geometry& g : link.collisions) {
      if (g.shape.type != ShapeType::kMesh) continue;
      ++meshes;
      const auto spheres = tightMeshSpheres(g, 0.02);
      ASSERT_FALSE(spheres.empty());
      const TriangleMesh& m = *g.shape.mesh;
      for (const auto& t : m.triangles) {
        for (int k = 0; k < 20; ++k) {
          const Vec3 p = g.X_LinkGeom * test::pointOnTriangle(m.vertices[t[0]], m.vertices[t[1]],
                                                              m.vertices[t[2]], rng);
          bool inside = false;
          for (const Sphere& s : spheres)
            inside = inside || (p - s.center).norm() <= s.radius;
          ASSERT_TRUE(inside) << link.name << " point " << p.transpose();
        }
      }
    }
  }
  EXPECT_GE(meshes, 10);
}

TEST(MoveItPanda, MbmProblemFromTheDatasetLoads) {
  if (!havePanda() || !fs::exists(kPanda + "/problems.tar.bz2")) GTEST_SKIP();
  // Reads one problem straight from the archive into a temp dir (the dataset stays shared).
  const fs::path tmp =
      fs::temp_directory_path() / ("fiore_moveit_test_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  const std::string cmd = "tar -xjf " + kPanda + "/problems.tar.bz2 -C " + tmp.string() +
                          " problems/box_panda/scene0001.yaml problems/box_panda/request0001.yaml";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const auto ps = loadPlanningSceneFile((tmp / "problems/box_panda/scene0001.yaml").string());
  const auto rq = loadMotionPlanRequestFile((tmp / "problems/box_panda/request0001.yaml").string());
  const ScenePtr S = makeCollisionScene(panda(), ps);
  RequestConversionOptions o;
  o.planner_id = "RRTConnect";
  const MotionPlanRequest req = toPlanRequest(rq, *S, &ps, o);
  EXPECT_EQ(S->objects().size(), ps.collision_objects.size());
  EXPECT_EQ(req.goal.joints.size(), 7u);
  EXPECT_FALSE(req.allowed.entries().empty());
}

// Random states of the test scene: the sphere hierarchy alone never misses an FCL collision, and
// with the exact confirmation (the default) it answers exactly as FCL.
TEST(MoveItPanda, TightCheckerAgreesWithFcl) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const auto ps = loadPlanningSceneFile(kData + "/scene_small.yaml");
  const auto rq = loadMotionPlanRequestFile(kData + "/request_small.yaml");
  const ScenePtr S = makeCollisionScene(panda(), ps);
  const MotionPlanRequest req = toPlanRequest(rq, *S, &ps);
  const AllowedMatrix acm(*S, req.allowed);
  QueryOptions qo;
  qo.allowed = &acm;
  auto fcl = makeFclChecker(S)->makeWorkspace();
  TightSphereOptions spheresOnly;
  spheresOnly.exactConfirm = false;
  auto coarse = makeTightSphereChecker(S, spheresOnly)->makeWorkspace();
  auto exact = makeTightSphereChecker(S)->makeWorkspace();
  const auto joints = groupJointIndices(S->robot(), S->srdf(), "panda_arm");
  std::mt19937 rng(3);
  RobotState st = req.start_state;
  int colliding = 0, alarms = 0;
  std::vector<CollisionPair> pf, pe;
  for (int k = 0; k < 2000; ++k) {
    for (int j : joints) {
      const Joint& J = S->robot().joints[j];
      st.q[J.qIndex] = std::uniform_real_distribution<double>(J.limits.lower, J.limits.upper)(rng);
    }
    const bool f = fcl->inCollision(st, qo);
    const bool c = coarse->inCollision(st, qo);
    ASSERT_EQ(exact->inCollision(st, qo), f) << "state " << k;
    ASSERT_TRUE(c || !f) << "sphere hierarchy missed a collision, state " << k;
    colliding += f;
    alarms += c && !f;
    if (f && k % 10 == 0) {
      exact->collidingPairs(st, pe, qo);
      EXPECT_FALSE(pe.empty());
    }
  }
  EXPECT_GT(colliding, 100);
  EXPECT_EQ(req.start_state.q.size(), st.q.size());
  (void)alarms;
  EXPECT_FALSE(exact->inCollision(req.start_state, qo));
  // minDistance is the spheres' lower bound of FCL's (exact) distance.
  const double lb = exact->minDistance(req.start_state, qo, nullptr);
  EXPECT_LE(lb, fcl->minDistance(req.start_state, qo, nullptr) + 1e-6);
  EXPECT_THROW(makeTightSphereChecker(S, TightSphereOptions{0.0, 0.08, true}), Error);
}

TEST(MoveItPanda, TightCheckerSpheresEncloseMeshes) {
  if (!havePanda()) GTEST_SKIP() << "no Panda at " << kPanda;
  const ScenePtr S = CollisionScene::create(panda().model, panda().srdf, {});
  const CheckerPtr c = makeTightSphereChecker(S);
  std::mt19937 rng(11);
  for (std::size_t l = 0; l < S->robotLinks().size(); ++l) {
    const auto spheres = tightCheckerLinkSpheres(*c, static_cast<int>(l));
    for (const Geometry& g : S->robotLinks()[l].geometries) {
      if (g.shape.type != ShapeType::kMesh) continue;
      const TriangleMesh& m = *g.shape.mesh;
      for (const auto& t : m.triangles) {
        for (int k = 0; k < 10; ++k) {
          const Vec3 p = g.X_LinkGeom * test::pointOnTriangle(m.vertices[t[0]], m.vertices[t[1]],
                                                              m.vertices[t[2]], rng);
          bool inside = false;
          for (const Sphere& s : spheres)
            inside = inside || (p - s.center).norm() <= s.radius;
          ASSERT_TRUE(inside) << S->robotLinks()[l].name;
        }
      }
    }
  }
  EXPECT_THROW(tightCheckerLinkSpheres(*makeFclChecker(S), 0), Error);
}
