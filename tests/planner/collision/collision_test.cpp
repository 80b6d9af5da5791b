// Collision scene and backends: sphere covers enclose their geometry, backends agree, the
// sphere checker is conservative against FCL, updates and allowed pairs behave.

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <limits>
#include <random>

#include "bench/planner/bench_states.hpp"
#include "core/error.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "tests/planner/collision/test_world.hpp"

namespace fiore::planner {
namespace {

using testing::testWorld;

bool covered(const std::vector<Sphere>& spheres, const Vec3& p) {
  for (const auto& s : spheres) {
    if ((p - s.center).norm() <= s.radius + 1e-12) return true;
  }
  return false;
}

// Points on the surface (and inside, for solids) of a geometry, in its link frame.
std::vector<Vec3> samplePoints(const Geometry& g, std::mt19937_64& rng, int n) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Vec3> out;
  const Shape& s = g.shape;
  for (int i = 0; i < n; ++i) {
    Vec3 p = Vec3::Zero();
    switch (s.type) {
      case ShapeType::kBox: {
        p = Vec3(u(rng), u(rng), u(rng));
        if (i % 2 == 0) p[i % 3] = p[i % 3] < 0 ? -1 : 1;  // on a face
        if (i % 7 == 0) p = Vec3(p.x() < 0 ? -1 : 1, p.y() < 0 ? -1 : 1, p.z() < 0 ? -1 : 1);
        p = p.cwiseProduct(s.size / 2);
        break;
      }
      case ShapeType::kCylinder: {
        const double a = u(rng) * M_PI;
        const double rr = (i % 2 == 0) ? s.radius : s.radius * std::sqrt(std::abs(u(rng)));
        double z = u(rng) * s.length / 2;
        if (i % 3 == 0) z = (z < 0 ? -1 : 1) * s.length / 2;
        p = Vec3(rr * std::cos(a), rr * std::sin(a), z);
        break;
      }
      case ShapeType::kSphere: p = Vec3(u(rng), u(rng), u(rng)).normalized() * s.radius; break;
      case ShapeType::kCapsule: {
        const Vec3 d = Vec3(u(rng), u(rng), u(rng)).normalized() * s.radius;
        p = Vec3(0, 0, u(rng) * s.length / 2) + d;
        if (i % 4 == 0) p = Vec3(0, 0, (d.z() < 0 ? -1 : 1) * s.length / 2) + d;
        break;
      }
      case ShapeType::kMesh: {
        const auto& t = s.mesh->triangles[static_cast<std::size_t>(i) % s.mesh->triangles.size()];
        double a = 0.5 * (u(rng) + 1), b = 0.5 * (u(rng) + 1);
        if (a + b > 1) {
          a = 1 - a;
          b = 1 - b;
        }
        p = s.mesh->vertices[t[0]] + a * (s.mesh->vertices[t[1]] - s.mesh->vertices[t[0]]) +
            b * (s.mesh->vertices[t[2]] - s.mesh->vertices[t[0]]);
        break;
      }
    }
    out.push_back(g.X_LinkGeom * p);
  }
  return out;
}

TEST(SphereCover, EnclosesEveryRobotAndWorldGeometry) {
  const auto& w = testWorld();
  std::mt19937_64 rng(7);
  std::vector<Geometry> geoms;
  for (const auto& l : w.scene->robotLinks())
    geoms.insert(geoms.end(), l.geometries.begin(), l.geometries.end());
  // Synthetic shapes covering every type and aspect ratio, plus a leaf mesh from the world.
  auto add = [&](ShapeType t, Vec3 size, double r, double len) {
    Geometry g;
    g.shape.type = t;
    g.shape.size = size;
    g.shape.radius = r;
    g.shape.length = len;
    g.X_LinkGeom = poseFromXyzRpy(Vec3(0.1, -0.2, 0.3), Vec3(0.3, -0.5, 1.1));
    geoms.push_back(g);
  };
  add(ShapeType::kBox, Vec3(0.8, 0.56, 0.18), 0, 0);
  add(ShapeType::kBox, Vec3(0.01, 0.4, 0.25), 0, 0);
  add(ShapeType::kCylinder, Vec3::Zero(), 0.3, 0.02);
  add(ShapeType::kCylinder, Vec3::Zero(), 0.004, 0.12);
  add(ShapeType::kSphere, Vec3::Zero(), 0.05, 0);
  add(ShapeType::kCapsule, Vec3::Zero(), 0.03, 0.2);
  int meshes = 0;
  for (const auto& o : w.scene->objects()) {
    for (const auto& g : o.geometries) {
      if (g.shape.type == ShapeType::kMesh && meshes < 3) {
        geoms.push_back(g);
        ++meshes;
      }
    }
  }
  ASSERT_GT(meshes, 0);
  long points = 0;
  for (const auto& g : geoms) {
    const auto spheres = enclosingSpheres(g);
    ASSERT_FALSE(spheres.empty());
    EXPECT_LE(spheres.size(), 64u);
    for (const Vec3& p : samplePoints(g, rng, 4000)) {
      ASSERT_TRUE(covered(spheres, p))
          << "shape type " << static_cast<int>(g.shape.type) << " point " << p.transpose();
      ++points;
    }
  }
  std::printf("sphere cover: %zu geometries, %ld sampled points, all enclosed\n", geoms.size(),
              points);
}

TEST(CollisionScene, KnownFreeAndCollidingStates) {
  const auto& w = testWorld();
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  auto bullet = makeBulletChecker(w.scene)->makeWorkspace();
  auto spheres = makeSphereChecker(w.scene)->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  const Model& M = w.scene->robot();
  // Stowed near the dock: free for the exact backends (the folded elbow brings the upper arm
  // and forearm spheres close, so the conservative checker may raise an alarm here).
  RobotState s = w.scene->defaultState();
  const auto arm = groupJointIndices(M, w.scene->srdf(), "arm");
  const Eigen::VectorXd stow = namedStatePositions(M, w.scene->srdf(), "stow", arm);
  for (std::size_t i = 0; i < arm.size(); ++i)
    s.q[M.joints[arm[i]].qIndex] = stow[i];
  s.X_MapBase = w.world.data.floorMap.X_MapDock;
  s.X_MapBase.translation().x() += 1.0;
  EXPECT_FALSE(fcl->inCollision(s, o));
  EXPECT_FALSE(bullet->inCollision(s, o));
  {
    QueryOptions env = o;
    env.checkSelf = false;
    EXPECT_FALSE(spheres->inCollision(s, env));
  }
  // Without the ground entries, wheels sunk 1 mm into the floor collide.
  RobotState sunk = s;
  sunk.X_MapBase.translation().z() -= 1e-3;
  EXPECT_TRUE(fcl->inCollision(sunk));
  EXPECT_FALSE(fcl->inCollision(sunk, o));
  // The base driven into a tub.
  RobotState t = s;
  const auto& plant = w.world.data.truth.plants.front();
  t.X_MapBase.translation() = Vec3(plant.base.x(), plant.base.y(), 0);
  EXPECT_TRUE(fcl->inCollision(t, o));
  EXPECT_TRUE(bullet->inCollision(t, o));
  EXPECT_TRUE(spheres->inCollision(t, o));
  std::vector<CollisionPair> pairs;
  fcl->collidingPairs(t, pairs, o);
  ASSERT_FALSE(pairs.empty());
  bool tub = false;
  for (const auto& p : pairs)
    tub |= describe(*w.scene, p).find("tub") != std::string::npos ||
           describe(*w.scene, p).find(plant.id) != std::string::npos;
  EXPECT_TRUE(tub) << describe(*w.scene, pairs.front());
  // Self collision: the elbow folded fully back drives the forearm into the upper arm / base.
  RobotState f = s;
  f.q[M.joints[arm[2]].qIndex] = M.joints[arm[2]].limits.lower;
  f.q[M.joints[arm[1]].qIndex] = M.joints[arm[1]].limits.lower;
  const bool fs = fcl->inCollision(f, o);
  EXPECT_EQ(fs, bullet->inCollision(f, o));
  if (fs) {
    EXPECT_TRUE(spheres->inCollision(f, o));
  }
  // Distances: free state has positive FCL distance and the sphere bound does not exceed it.
  const double df = fcl->minDistance(s, o);
  const double ds = spheres->minDistance(s, o);
  EXPECT_GT(df, 0.0);
  EXPECT_LE(ds, df + 1e-6);
  EXPECT_LE(fcl->minDistance(t, o), 0.0);
  EXPECT_THROW(bullet->minDistance(s, o), Error);
}

TEST(CollisionScene, UpdatesAndAllowedPairs) {
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  RobotState s = w.scene->defaultState();
  s.X_MapBase.translation() = Vec3(1.0, 0.0, 0.0);
  // Where is tool0? Put a box there.
  std::vector<Pose> X(M.links.size());
  w.scene->kinematics().linkPoses(s, X.data());
  const Pose X_MapTool = X[M.linkIndex("tool0")];
  SceneObject box;
  box.name = "test/crate";
  Geometry g;
  g.shape.type = ShapeType::kBox;
  g.shape.size = Vec3(0.1, 0.1, 0.1);
  box.geometries.push_back(g);
  box.X_MapObject = X_MapTool;
  const auto s1 = w.scene->withObject(box);
  EXPECT_NE(s1->version(), w.scene->version());
  EXPECT_EQ(s1->objects().size(), w.scene->objects().size() + 1);
  EXPECT_THROW(CollisionScene::create(w.scene->robotPtr(), w.scene->srdf(), {box, box}), Error);
  const AllowedMatrix ground1(*s1, groundContacts(*s1));
  QueryOptions o;
  o.allowed = &ground1;
  for (auto make : {&makeFclChecker, &makeBulletChecker}) {
    auto ws0 = make(w.scene)->makeWorkspace();
    auto ws = make(s1)->makeWorkspace();
    const AllowedMatrix ground0(*w.scene, groundContacts(*w.scene));
    QueryOptions o0;
    o0.allowed = &ground0;
    EXPECT_FALSE(ws0->inCollision(s, o0));
    EXPECT_TRUE(ws->inCollision(s, o));
    std::vector<CollisionPair> pairs;
    ws->collidingPairs(s, pairs, o);
    ASSERT_FALSE(pairs.empty());
    for (const auto& p : pairs)
      EXPECT_EQ(p.object, *s1->findObject("test/crate"));
    // Allowing every link against the crate clears it.
    AllowedCollisions allow = groundContacts(*s1);
    allow.allow("*", "test/crate");
    const AllowedMatrix am(*s1, allow);
    QueryOptions oa;
    oa.allowed = &am;
    EXPECT_FALSE(ws->inCollision(s, oa));
    // Moved away, then removed.
    Pose away = X_MapTool;
    away.translation().z() += 1.0;
    EXPECT_FALSE(make(s1->withObjectPose("test/crate", away))->makeWorkspace()->inCollision(s, o));
    const auto s3 = s1->withoutObject("test/crate");
    const AllowedMatrix g3(*s3, groundContacts(*s3));
    QueryOptions o3;
    o3.allowed = &g3;
    EXPECT_FALSE(make(s3)->makeWorkspace()->inCollision(s, o3));
  }
  auto sp = makeSphereChecker(s1)->makeWorkspace();
  EXPECT_TRUE(sp->inCollision(s, o));
  EXPECT_THROW(s1->withoutObject("nope"), Error);
}

// Agreement on random states: FCL and Bullet agree on environment contacts except within 2 mm
// of contact (self-collision disagreements are counted and printed: Bullet's contactPairTest
// misses some shallow arm-vs-arm penetrations FCL reports); the sphere checker never says free
// where FCL says collision. Batch answers equal single answers.
TEST(CollisionBackends, AgreeOnRandomStates) {
  const auto& w = testWorld();
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  auto bullet = makeBulletChecker(w.scene)->makeWorkspace();
  auto spheres = makeSphereChecker(w.scene)->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  std::mt19937_64 rng(11);
  std::vector<RobotState> states;
  for (int i = 0; i < 3000; ++i)
    states.push_back(testing::randomState(w, rng));
  std::vector<std::uint8_t> f(states.size()), b(states.size()), s(states.size());
  std::vector<std::uint8_t> fe(states.size()), be(states.size());
  QueryOptions env = o;
  env.checkSelf = false;
  fcl->inCollisionBatch(states, f, o);
  bullet->inCollisionBatch(states, b, o);
  fcl->inCollisionBatch(states, fe, env);
  bullet->inCollisionBatch(states, be, env);
  spheres->inCollisionBatch(states, s, o);
  int collisions = 0, disagree = 0, selfDisagree = 0, alarms = 0;
  for (std::size_t i = 0; i < states.size(); ++i) {
    collisions += f[i];
    EXPECT_EQ(f[i], fcl->inCollision(states[i], o) ? 1 : 0);
    if (f[i]) {
      EXPECT_TRUE(s[i]) << "sphere checker missed a collision at state " << i;
    }
    alarms += (s[i] && !f[i]);
    selfDisagree += (f[i] != b[i]) && (fe[i] == be[i]);
    if (fe[i] != be[i]) {
      ++disagree;
      // Only grazing contacts may differ (Bullet's 1 mm margins).
      EXPECT_LT(std::abs(fcl->minDistance(states[i], env)), 2e-3) << "state " << i;
    }
  }
  std::printf(
      "3000 random states: %d colliding (FCL), FCL/Bullet disagree on %d (environment), "
      "%d more (self); sphere false alarms %d (%.1f%% of free)\n",
      collisions, disagree, selfDisagree, alarms, 100.0 * alarms / std::max(1, 3000 - collisions));
  EXPECT_GT(collisions, 100);
  EXPECT_LT(collisions, 2900);
  EXPECT_LE(disagree, 30);
  EXPECT_LE(selfDisagree, 150);
}

// The links fixed on the base are tested once per base pose against a field without the large
// boxes (floor, walls, tubs) plus exact tests of those boxes. Stress that path where it matters:
// base poses anywhere in the greenhouse (over tubs, against walls and the dock), sunk into the
// floor by up to 6 cm and tilted by up to 0.1 rad, arm random. The fast and the general path
// report every collision FCL reports (environment pairs of the fixed links included), and the
// states really exercise it (many fixed-link collisions with floor, walls and tubs).
TEST(SphereChecker, BaseLinksAgainstLargeBoxesAgreeWithFcl) {
  const auto& w = testWorld();
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  auto spheres = makeSphereChecker(w.scene)->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  std::mt19937_64 rng(5150);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int n = 2500;
  int colliding = 0, fixedEnvHits = 0, missed = 0, missedPairs = 0, alarms = 0;
  std::vector<CollisionPair> fp, sp;
  const auto& links = w.scene->robotLinks();
  const auto fixedName = [&](int l) {
    const std::string& s = links[l].name;
    return s == "base_link" || s == "collection_box" || s == "arm_base_link" ||
           s.rfind("wheel_", 0) == 0;
  };
  for (int i = 0; i < n; ++i) {
    RobotState s = testing::randomState(w, rng);
    const double x = -1.0 + 9.5 * u(rng), y = -1.2 + 11.6 * u(rng), yaw = 2 * M_PI * u(rng);
    const double roll = 0.2 * (u(rng) - 0.5), pitch = 0.2 * (u(rng) - 0.5);
    s.X_MapBase = Pose::Identity();
    s.X_MapBase.translation() = Vec3(x, y, -0.06 + 0.08 * u(rng));
    s.X_MapBase.linear() =
        (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
         Eigen::AngleAxisd(roll, Vec3::UnitX()))
            .toRotationMatrix();
    const bool f = fcl->inCollision(s, o);
    const bool fast = spheres->inCollision(s, o);
    colliding += f;
    alarms += fast && !f;
    if (f && !fast) {
      ++missed;
      ADD_FAILURE() << "fast path missed a collision at state " << i;
    }
    fcl->collidingPairs(s, fp, o);
    spheres->collidingPairs(s, sp, o);
    for (const CollisionPair& cp : fp) {
      if (cp.object >= 0 && fixedName(cp.link)) ++fixedEnvHits;
      // The general path reports environment pairs as FCL does (self pairs by link pair).
      const bool found =
          std::find(sp.begin(), sp.end(), cp) != sp.end() ||
          std::find(sp.begin(), sp.end(), CollisionPair{cp.otherLink, cp.link, -1}) != sp.end();
      if (!found) {
        ++missedPairs;
        ADD_FAILURE() << "general path missed " << describe(*w.scene, cp) << " at state " << i;
      }
    }
  }
  std::printf(
      "%d base poses anywhere (sunk, tilted): %d colliding (FCL), %d fixed-link environment "
      "pairs; missed %d states, %d pairs; false alarms %d\n",
      n, colliding, fixedEnvHits, missed, missedPairs, alarms);
  EXPECT_EQ(missed, 0);
  EXPECT_EQ(missedPairs, 0);
  EXPECT_GT(fixedEnvHits, 300);  // the fixed links really meet floor, walls and tubs
  EXPECT_LT(colliding, n);
}

// The sphere checker's fast path (per-base-pose cache, distance fields, lazy FK) answers like
// its general path (collidingPairs), under changing allowed matrices and query flags, and a
// workspace reused across base stops answers like a fresh one.
TEST(SphereChecker, FastPathMatchesGeneralPathAndCache) {
  const auto& w = testWorld();
  auto checker = makeSphereChecker(w.scene);
  auto ws = checker->makeWorkspace();
  std::mt19937_64 rng(99);
  const auto states = testing::groupedStates(w, rng, 30, 50);
  AllowedCollisions none;
  AllowedCollisions all = groundContacts(*w.scene);
  all.allow("*", "greenhouse/floor");
  const AllowedMatrix noneM(*w.scene, none), allM(*w.scene, all);
  std::vector<CollisionPair> pairs;
  int hits = 0;
  for (std::size_t i = 0; i < states.size(); ++i) {
    QueryOptions o;
    o.allowed = (i % 3 == 0) ? &w.ground : (i % 3 == 1 ? &noneM : &allM);
    o.checkSelf = (i % 5) != 0;
    o.checkEnvironment = (i % 7) != 0;
    const bool fast = ws->inCollision(states[i], o);
    ws->collidingPairs(states[i], pairs, o);
    EXPECT_EQ(fast, !pairs.empty()) << "state " << i;
    auto fresh = checker->makeWorkspace();
    EXPECT_EQ(fast, fresh->inCollision(states[i], o)) << "state " << i;
    hits += fast;
  }
  EXPECT_GT(hits, 100);
  EXPECT_LT(hits, 1400);
}

// The clearances a motion validator advances by are conservative: moving the arm by less than
// they allow (with a crude Lipschitz bound of 2 m per rad, L1 over the arm joints, for every
// link and twice that for pairs) never reaches a colliding state.
TEST(SphereChecker, ClearancesAreConservative) {
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  const auto ck = makeSphereChecker(w.scene);
  auto ws = ck->makeWorkspace();
  auto ref = ck->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  std::vector<int> armQ;
  for (int j : groupJointIndices(M, w.scene->srdf(), "arm"))
    armQ.push_back(M.joints[j].qIndex);
  std::vector<std::size_t> armLinks;
  for (std::size_t l = 0; l < w.scene->robotLinks().size(); ++l) {
    const auto& n = w.scene->robotLinks()[l].name;
    if (n.rfind("wheel", 0) != 0) armLinks.push_back(l);  // wheels do not move with the arm
  }
  std::mt19937_64 rng(77);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const auto states = testing::groupedStates(w, rng, 20, 50);
  std::vector<float> c(w.scene->robotLinks().size()), pc(w.scene->selfPairs().size());
  int free = 0, moved = 0;
  for (const auto& s : states) {
    const bool hit = ws->inCollisionWithClearance(s, c, pc, o);
    ASSERT_EQ(hit, ref->inCollision(s, o));
    if (hit) continue;
    ++free;
    double budget = 1e9;
    for (std::size_t l : armLinks)
      budget = std::min<double>(budget, c[l]);
    for (float v : pc)
      budget = std::min<double>(budget, 0.5 * v);
    budget /= 2.0;  // rad, L1 over the arm joints
    if (budget <= 1e-4) continue;
    ++moved;
    for (int k = 0; k < 5; ++k) {
      RobotState m = s;
      double l1 = 0;
      std::vector<double> d(armQ.size());
      for (double& x : d)
        l1 += std::abs(x = u(rng));
      for (std::size_t i = 0; i < armQ.size(); ++i)
        m.q[armQ[i]] += 0.999 * budget * d[i] / l1;
      EXPECT_FALSE(ref->inCollision(m, o));
    }
  }
  std::printf("clearance: %d free states, %d moved within their clearance\n", free, moved);
  EXPECT_GT(moved, 50);
  // FCL has no distance bounds to offer: zeros, same answer.
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  std::fill(c.begin(), c.end(), 1.0f);
  EXPECT_EQ(fcl->inCollisionWithClearance(states[0], c, pc, o), fcl->inCollision(states[0], o));
  EXPECT_EQ(*std::max_element(c.begin(), c.end()), 0.0f);
}

// inCollisionWithRadius is inCollisionWithClearance's certified radius computed lazily: the
// same radius whenever it exceeds the floor, 0 (nothing certified) otherwise, for random rates;
// the default implementation (FCL) certifies nothing.
TEST(SphereChecker, RadiusQueryEqualsClearanceRadius) {
  const auto& w = testWorld();
  const auto ck = makeSphereChecker(w.scene);
  auto lazy = ck->makeWorkspace();
  auto full = ck->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  std::mt19937_64 rng(91);
  std::uniform_real_distribution<double> u(0.0, 2.0);
  const auto states = testing::groupedStates(w, rng, 10, 60);
  const std::size_t nl = w.scene->robotLinks().size(), np = w.scene->selfPairs().size();
  std::vector<float> c(nl), pc(np);
  std::vector<double> lr(nl), pr(np);
  int compared = 0, floored = 0;
  for (const auto& s : states) {
    for (double& x : lr)
      x = u(rng) < 0.2 ? 0.0 : u(rng);  // some links do not move
    for (double& x : pr)
      x = u(rng);
    const double floor = u(rng) < 0.5 ? 0.0 : 0.02;
    double radius = -1;
    const bool hit = lazy->inCollisionWithRadius(s, lr, pr, floor, radius, o);
    ASSERT_EQ(hit, full->inCollisionWithClearance(s, c, pc, o));
    if (hit) continue;
    double expect = std::numeric_limits<double>::infinity();
    for (std::size_t l = 0; l < nl; ++l) {
      if (lr[l] > 0) expect = std::min(expect, c[l] / lr[l]);
    }
    for (std::size_t k = 0; k < np; ++k) {
      if (pr[k] > 0) expect = std::min(expect, pc[k] / pr[k]);
    }
    if (expect <= floor) {
      EXPECT_EQ(radius, 0.0);
      ++floored;
    } else {
      EXPECT_NEAR(radius, expect, 1e-6 * std::max(1.0, expect));
      ++compared;
    }
  }
  EXPECT_GT(compared, 50);
  EXPECT_GT(floored, 5);
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  double r = -1;
  EXPECT_EQ(fcl->inCollisionWithRadius(states[0], lr, pr, 0.0, r, o),
            fcl->inCollision(states[0], o));
  EXPECT_EQ(r, 0.0);
}

// exactConfirm: every answer equals FCL's (the spheres only decide far cases); the default
// checker never misses and raises more alarms; exactFixedLinks off (fine covers) never misses.
TEST(SphereChecker, ExactConfirmationAnswersAsFcl) {
  const auto& w = testWorld();
  SphereCheckerOptions exact, fine;
  exact.exactConfirm = true;
  fine.exactFixedLinks = false;
  auto e = makeSphereChecker(w.scene, exact)->makeWorkspace();
  auto d = makeSphereChecker(w.scene)->makeWorkspace();
  auto f = makeSphereChecker(w.scene, fine)->makeWorkspace();
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  std::mt19937_64 rng(5);
  const auto states = testing::groupedStates(w, rng, 15, 40);
  int colliding = 0, alarmsDefault = 0;
  std::vector<CollisionPair> pe, pf;
  for (std::size_t i = 0; i < states.size(); ++i) {
    const bool ref = fcl->inCollision(states[i], o);
    ASSERT_EQ(e->inCollision(states[i], o), ref) << "state " << i;
    const bool def = d->inCollision(states[i], o);
    ASSERT_TRUE(def || !ref) << "default sphere checker missed state " << i;
    ASSERT_TRUE(f->inCollision(states[i], o) || !ref) << "fine covers missed state " << i;
    colliding += ref;
    alarmsDefault += def && !ref;
    if (i % 25 == 0) {
      e->collidingPairs(states[i], pe, o);
      EXPECT_EQ(pe.empty(), !ref) << "state " << i;
    }
  }
  EXPECT_GT(colliding, 50);
  EXPECT_GT(alarmsDefault, 0);  // the spheres alone do raise false alarms
}

TEST(SphereChecker, SurfaceCoverErrors) {
  Geometry box;
  box.shape.type = ShapeType::kBox;
  box.shape.size = Vec3(0.1, 0.1, 0.1);
  EXPECT_THROW(surfaceMeshSpheres(box, 0.02), Error);  // not a mesh
  Geometry mesh;
  mesh.shape.type = ShapeType::kMesh;
  mesh.shape.meshPath = "/nowhere/part.stl";
  EXPECT_THROW(surfaceMeshSpheres(mesh, 0.02), Error);  // not loaded
  auto tri = std::make_shared<TriangleMesh>();
  tri->vertices = {Vec3(0, 0, 0), Vec3(0.2, 0, 0), Vec3(0, 0.2, 0)};
  tri->triangles = {{0, 1, 2}};
  mesh.shape.mesh = tri;
  EXPECT_THROW(surfaceMeshSpheres(mesh, 0.0), Error);
  // Every point of the triangle lies in some sphere (barycentric samples).
  const auto spheres = surfaceMeshSpheres(mesh, 0.05);
  ASSERT_FALSE(spheres.empty());
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> uu(0, 1);
  for (int k = 0; k < 2000; ++k) {
    double a = uu(rng), b = uu(rng);
    if (a + b > 1) {
      a = 1 - a;
      b = 1 - b;
    }
    const Vec3 p = a * tri->vertices[1] + b * tri->vertices[2];
    bool inside = false;
    for (const auto& sp : spheres)
      inside |= (p - sp.center).norm() <= sp.radius;
    ASSERT_TRUE(inside) << "sample " << k;
  }
}

// Joint angles far outside [-pi, pi] (a continuous joint after many turns; validate() does not
// clamp): the fast path reduces them in double before its single-precision kinematics, so
// q + 2 pi k answers as q, and never "free" where FCL reports a collision at q + 2 pi k. (With
// |k| up to 1e6 a float cast of the angle is off by up to 0.25 rad: the former float-only
// kinematics answered for a different arm pose.)
TEST(SphereChecker, LargeJointAnglesAnswerAsTheirReducedAngles) {
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  auto ws = makeSphereChecker(w.scene)->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  std::vector<int> revolute;
  for (int i = 0; i < M.nq(); ++i) {
    const JointType t = M.joints[M.movableJoints()[i]].type;
    if (t == JointType::kRevolute || t == JointType::kContinuous) revolute.push_back(i);
  }
  ASSERT_GE(revolute.size(), 6u);
  std::mt19937_64 rng(31337);
  std::uniform_int_distribution<int> turns(-1000000, 1000000);
  int mismatches = 0, missed = 0, hits = 0;
  const int n = 600;
  for (int i = 0; i < n; ++i) {
    const RobotState s = testing::randomState(w, rng);
    RobotState big = s;
    for (int k : revolute)
      big.q[k] += 2 * M_PI * turns(rng);
    const bool a = ws->inCollision(s, o), b = ws->inCollision(big, o);
    hits += a;
    mismatches += a != b;
    if (fcl->inCollision(big, o) && !b) {
      ++missed;
      ADD_FAILURE() << "missed a collision at state " << i << " (angles + 2 pi k)";
    }
  }
  EXPECT_EQ(missed, 0);
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(hits, n / 10);  // both outcomes occur
  EXPECT_LT(hits, n - n / 10);
  // Non-finite angles are a precondition violation; they must not crash the fast path.
  RobotState bad = testing::randomState(w, rng);
  bad.q[revolute.front()] = std::numeric_limits<double>::quiet_NaN();
  (void)ws->inCollision(bad, o);
}

// The base links against the floor, walls and tubs exactly at the contact boundary: the base
// is moved sideways (y, either sign) from a stop beside a plant until FCL's answer flips
// (bisection to 1e-5 m); on the colliding side the sphere checker must report the collision
// (the separating-axis stage decides "apart" only with a 1e-4 m margin, "penetrating" only
// beyond it, and hands everything in between to the exact FCL path).
TEST(SphereChecker, BaseContactBoundaryAgainstFcl) {
  const auto& w = testWorld();
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  auto ws = makeSphereChecker(w.scene)->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  o.checkSelf = false;
  const auto& links = w.scene->robotLinks();
  auto fixedLink = [&](int l) {
    const std::string& name = links[l].name;
    return name == "base_link" || name == "collection_box" || name == "arm_base_link" ||
           name.rfind("wheel_", 0) == 0;
  };
  std::mt19937_64 rng(8086);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int boundaries = 0, baseContacts = 0, missed = 0, alarms = 0;
  std::vector<CollisionPair> pairs;
  for (int trial = 0; trial < 1500 && boundaries < 150; ++trial) {
    RobotState s = testing::randomState(w, rng);
    // Arm folded over the base so the boundary is mostly the base's own.
    for (int i = 0; i < s.q.size(); ++i)
      s.q[i] *= 0.1;
    const double sign = u(rng) < 0.5 ? -1.0 : 1.0;
    auto at = [&](double t) {
      RobotState m = s;
      m.X_MapBase.translation().y() += sign * t;
      return m;
    };
    if (fcl->inCollision(at(0.0), o) || !fcl->inCollision(at(1.0), o)) continue;
    double lo = 0.0, hi = 1.0;
    while (hi - lo > 1e-5) {
      const double mid = 0.5 * (lo + hi);
      (fcl->inCollision(at(mid), o) ? hi : lo) = mid;
    }
    ++boundaries;
    const RobotState hit = at(hi), free = at(lo);
    fcl->collidingPairs(hit, pairs, o);
    for (const CollisionPair& cp : pairs)
      baseContacts += cp.object >= 0 && fixedLink(cp.link);
    if (!ws->inCollision(hit, o)) {
      ++missed;
      ADD_FAILURE() << "missed the contact of trial " << trial << ": "
                    << (pairs.empty() ? "?" : describe(*w.scene, pairs[0]));
    }
    alarms += ws->inCollision(free, o);
  }
  std::printf("%d contact boundaries, %d with a base link; missed %d, alarms on the free side %d\n",
              boundaries, baseContacts, missed, alarms);
  EXPECT_EQ(missed, 0);
  EXPECT_GE(boundaries, 100);
  EXPECT_GE(baseContacts, 50);  // the base links' own contacts are exercised
}

// The brick maps inCollision reads only prune: whatever is stored (nothing but the brick minima,
// the default, every brick), the answers are the same, and none misses an FCL collision. On
// arm-planning states (base fixed per stop), random base poses and both sides of FCL contact
// boundaries (bisected in joint space and along the base's lateral axis).
TEST(SphereChecker, SparseFieldsOnlyPrune) {
  const auto& w = testWorld();
  SphereCheckerOptions coarseOnly, everything, nan;
  coarseOnly.sparseKeep = 0.0;
  everything.sparseKeep = 10.0;
  nan.sparseKeep = std::numeric_limits<double>::quiet_NaN();  // as negative: automatic
  const auto def = makeSphereChecker(w.scene);
  const auto c0 = makeSphereChecker(w.scene, coarseOnly);
  const auto c1 = makeSphereChecker(w.scene, everything);
  const SphereFieldStats sd = sphereFieldStats(*def), s0 = sphereFieldStats(*c0),
                         s1 = sphereFieldStats(*c1);
  EXPECT_EQ(sphereFieldStats(*makeSphereChecker(w.scene, nan)).sparseKeep, sd.sparseKeep);
  // Automatic keep: the largest sphere / cluster radius (a few cm to a few dm).
  EXPECT_GT(sd.sparseKeep, 0.02);
  EXPECT_LT(sd.sparseKeep, 0.5);
  EXPECT_EQ(s0.fineBricks, 0u);
  EXPECT_EQ(s0.sparseBytes, s0.bricks * 4);
  EXPECT_GT(sd.fineBricks, 0u);
  EXPECT_LT(sd.fineBricks, s1.fineBricks);
  EXPECT_LT(s1.fineBricks, s1.bricks);  // uniform bricks are never stored
  EXPECT_LT(sd.sparseBytes, sd.denseBytes / 2);
  EXPECT_GT(sd.baseSparseBytes, 0u);
  EXPECT_THROW(sphereFieldStats(*makeFclChecker(w.scene)), Error);

  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  std::unique_ptr<CollisionWorkspace> ws[3] = {def->makeWorkspace(), c0->makeWorkspace(),
                                               c1->makeWorkspace()};
  std::mt19937_64 rng(5150);
  std::vector<RobotState> states = testing::groupedStates(w, rng, 12, 60);
  for (int i = 0; i < 400; ++i)
    states.push_back(testing::randomState(w, rng));
  int pairs = 0;
  for (int trial = 0; trial < 400 && pairs < 60; ++trial) {
    RobotState a, b;
    if (!testing::nearContactPair(w, *fcl, rng, a, b)) continue;
    states.push_back(a);
    states.push_back(b);
    ++pairs;
  }
  QueryOptions o;
  o.allowed = &w.ground;
  for (int trial = 0; trial < 300; ++trial) {  // base contacts: lateral bisection, arm folded
    RobotState s = testing::randomState(w, rng);
    for (int i = 0; i < s.q.size(); ++i)
      s.q[i] *= 0.1;
    auto at = [&](double t) {
      RobotState m = s;
      m.X_MapBase.translation().y() += (trial % 2 ? 1.0 : -1.0) * t;
      return m;
    };
    if (fcl->inCollision(at(0.0), o) || !fcl->inCollision(at(1.0), o)) continue;
    double lo = 0.0, hi = 1.0;
    while (hi - lo > 1e-5)
      (fcl->inCollision(at(0.5 * (lo + hi)), o) ? hi : lo) = 0.5 * (lo + hi);
    states.push_back(at(lo));
    states.push_back(at(hi));
  }
  EXPECT_GE(pairs, 20);
  int hits = 0, exactHits = 0, missed = 0;
  for (std::size_t i = 0; i < states.size(); ++i) {
    const bool exact = fcl->inCollision(states[i], o);
    const bool d = ws[0]->inCollision(states[i], o);
    EXPECT_EQ(d, ws[1]->inCollision(states[i], o)) << "state " << i << ": minima only";
    EXPECT_EQ(d, ws[2]->inCollision(states[i], o)) << "state " << i << ": every brick";
    if (exact && !d) {
      ++missed;
      ADD_FAILURE() << "missed the FCL collision of state " << i;
    }
    hits += d;
    exactHits += exact;
  }
  std::printf("%zu states (%d near-contact pairs): %d colliding for FCL, %d for the spheres\n",
              states.size(), pairs, exactHits, hits);
  EXPECT_EQ(missed, 0);
  EXPECT_GT(exactHits, static_cast<int>(states.size()) / 5);
  EXPECT_LT(hits, static_cast<int>(states.size()));
}

// Joint tables (SphereCheckerOptions::jointTableCells) only replace sphere tests by their own
// answers: the checker with tables answers exactly as the one without, on random, grouped,
// near-contact and cell-boundary states, outside the joint limits, with self tests only and
// under an allowed matrix that allows a tabulated pair; and never misses an FCL collision.
TEST(SphereChecker, JointTablesAnswerAsTheSphereTests) {
  const auto& w = testWorld();
  SphereCheckerOptions off;
  off.jointTableCells = 0;
  const auto with = makeSphereChecker(w.scene);
  const auto without = makeSphereChecker(w.scene, off);
  const SphereFieldStats st = sphereFieldStats(*with);
  EXPECT_GE(st.jointTables, 2u);  // at least the arm's second link against chassis and box
  EXPECT_GT(st.jointTableDecided * 2, st.jointTableCells);
  EXPECT_EQ(sphereFieldStats(*without).jointTables, 0u);
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  auto a = with->makeWorkspace(), b = without->makeWorkspace();
  const Model& M = w.scene->robot();
  std::mt19937_64 rng(6060);
  std::vector<RobotState> states = testing::groupedStates(w, rng, 10, 60);
  for (int i = 0; i < 600; ++i)
    states.push_back(testing::randomState(w, rng));
  int pairs = 0;
  for (int trial = 0; trial < 400 && pairs < 60; ++trial) {
    RobotState x, y;
    if (!testing::nearContactPair(w, *fcl, rng, x, y)) continue;
    states.push_back(x);
    states.push_back(y);
    ++pairs;
  }
  EXPECT_GE(pairs, 20);
  // Limited joints on cell boundaries of a 128-cell table and at the limits themselves, and
  // (a few) beyond the limits, where the tables must stand aside.
  std::uniform_int_distribution<int> k128(0, 128);
  for (int i = 0; i < 600; ++i) {
    RobotState s = states[static_cast<std::size_t>(i) % states.size()];
    for (int j : M.movableJoints()) {
      const Joint& jt = M.joints[j];
      if (!jt.limits.hasPosition || jt.qIndex < 0) continue;
      const double r = jt.limits.upper - jt.limits.lower;
      if (i % 3 == 0) s.q[jt.qIndex] = jt.limits.lower + r * k128(rng) / 128.0;
      if (i % 7 == 1) s.q[jt.qIndex] = k128(rng) % 2 ? jt.limits.upper : jt.limits.lower;
      if (i % 11 == 2) s.q[jt.qIndex] = jt.limits.upper + 0.05 * r;
    }
    states.push_back(s);
  }
  AllowedCollisions allow = groundContacts(*w.scene);
  allow.allow("arm_link_2", "base_link");
  allow.allow("arm_link_2", "collection_box");
  allow.allow("arm_link_4", "arm_link_6");
  const AllowedMatrix am(*w.scene, allow);
  QueryOptions o, selfOnly, allowed;
  o.allowed = &w.ground;
  selfOnly.allowed = &w.ground;
  selfOnly.checkEnvironment = false;
  allowed.allowed = &am;
  int hits = 0, exactHits = 0, missed = 0, mismatches = 0;
  for (std::size_t i = 0; i < states.size(); ++i) {
    const RobotState& s = states[i];
    for (const QueryOptions* q : {&o, &selfOnly, &allowed}) {
      const bool t = a->inCollision(s, *q);
      if (t != b->inCollision(s, *q)) {
        ++mismatches;
        ADD_FAILURE() << "state " << i << ": tables " << t << ", without tables " << !t;
      }
      if (q != &o) continue;
      const bool exact = fcl->inCollision(s, o);
      if (exact && !t) {
        ++missed;
        ADD_FAILURE() << "missed the FCL collision of state " << i;
      }
      hits += t;
      exactHits += exact;
    }
  }
  std::printf(
      "%zu states x 3 query kinds: %d colliding for FCL, %d for the spheres, %d mismatches\n",
      states.size(), exactHits, hits, mismatches);
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(missed, 0);
  EXPECT_GT(exactHits, static_cast<int>(states.size()) / 5);
}

// The tables depend only on the robot side: a checker of the same robot in a changed
// environment (the harvester adds and removes flowers per attempt) shares them instead of
// building them again, and answers its self queries exactly as a table-free checker does.
TEST(SphereChecker, JointTablesAreSharedBetweenCheckersOfOneRobot) {
  const auto& w = testWorld();
  SphereCheckerOptions unique;  // a cell count no other test uses: the first build is fresh
  unique.jointTableCells = 97;
  const auto first = makeSphereChecker(w.scene, unique);
  const SphereFieldStats a = sphereFieldStats(*first);
  ASSERT_GE(a.jointTables, 2u);
  EXPECT_FALSE(a.jointTablesShared);
  SceneObject ball;
  ball.name = "test_ball";
  Geometry g;
  g.shape.type = ShapeType::kSphere;
  g.shape.radius = 0.05;
  ball.geometries.push_back(g);
  ball.X_MapObject = Pose::Identity();
  ball.X_MapObject.translation() = Vec3(0.3, 0.2, 0.9);
  const auto changed = w.scene->withObject(ball);
  const auto second = makeSphereChecker(changed, unique);
  const SphereFieldStats b = sphereFieldStats(*second);
  EXPECT_TRUE(b.jointTablesShared);
  EXPECT_EQ(b.jointTables, a.jointTables);
  EXPECT_EQ(b.jointTableCells, a.jointTableCells);
  EXPECT_EQ(b.jointTableDecided, a.jointTableDecided);
  SphereCheckerOptions other = unique;  // another robot-side input: built, not shared
  other.jointTableCells = 96;
  EXPECT_FALSE(sphereFieldStats(*makeSphereChecker(changed, other)).jointTablesShared);
  SphereCheckerOptions off;
  off.jointTableCells = 0;
  auto withTables = second->makeWorkspace();
  auto plain = makeSphereChecker(changed, off)->makeWorkspace();
  QueryOptions selfOnly;
  selfOnly.allowed = &w.ground;
  selfOnly.checkEnvironment = false;
  std::mt19937_64 rng(7171);
  int hits = 0;
  for (int i = 0; i < 400; ++i) {
    const RobotState s = testing::randomState(w, rng);
    const bool t = withTables->inCollision(s, selfOnly);
    EXPECT_EQ(t, plain->inCollision(s, selfOnly)) << "state " << i;
    hits += t;
  }
  EXPECT_GT(hits, 0);  // the states reach self contact: the comparison is not all-free
}

// robotReachRegion holds every point of the robot's collision geometry at any joint values
// (sampled on and in every geometry, at random and extreme joint values), and rejects bad
// margins.
TEST(SphereChecker, ReachRegionHoldsTheRobot) {
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  std::mt19937_64 rng(6061);
  std::vector<Pose> X(M.links.size());
  for (int trial = 0; trial < 60; ++trial) {
    RobotState s = testing::randomState(w, rng);
    if (trial % 3 == 0) {  // every joint at a limit
      for (int i = 0; i < M.nq(); ++i) {
        const Joint& j = M.joints[M.movableJoints()[i]];
        if (j.limits.hasPosition) s.q[i] = (trial / 3 + i) % 2 ? j.limits.upper : j.limits.lower;
      }
    }
    const auto [lo, hi] = robotReachRegion(*w.scene, s.X_MapBase, 0.0);
    const auto [lo2, hi2] = robotReachRegion(*w.scene, s.X_MapBase, 0.5);
    EXPECT_NEAR((lo - lo2).minCoeff(), 0.5, 1e-5);
    EXPECT_NEAR((hi2 - hi).minCoeff(), 0.5, 1e-5);
    EXPECT_LT((hi - lo).maxCoeff(), 6.0);  // a bound, not the world
    w.scene->kinematics().linkPoses(s, X.data());
    for (const auto& link : w.scene->robotLinks()) {
      for (const auto& g : link.geometries) {
        for (const Vec3& p : samplePoints(g, rng, 40)) {
          const Vec3 m = X[link.link] * p;
          EXPECT_TRUE((m.array() >= lo.array()).all() && (m.array() <= hi.array()).all())
              << link.name << " at " << m.transpose();
        }
      }
    }
  }
  EXPECT_THROW(robotReachRegion(*w.scene, Pose::Identity(), -0.1), Error);
  EXPECT_THROW(robotReachRegion(*w.scene, Pose::Identity(), std::nan("")), Error);
  Pose bad = Pose::Identity();
  bad.translation().x() = std::numeric_limits<double>::infinity();
  EXPECT_THROW(robotReachRegion(*w.scene, bad, 0.1), Error);
}

// World fields limited to a region (SphereCheckerOptions::fieldRegionLo / Hi): the answers are
// those of the whole-world field, inside the region (the arm at its stop, near-contact states
// found by bisection there) and outside it (other base poses, a region far from everything),
// and never miss an FCL collision; the clearances stay conservative; the field is much
// smaller and cheaper to build.
// Near-contact states: bisects between consecutive pairs of `states` (the first 2 * pairs)
// that the exact checker answers differently, down to 1e-4 rad, and appends both ends.
void addNearContactStates(std::vector<RobotState>& states, int pairs, CollisionWorkspace& exact,
                          const QueryOptions& o) {
  for (int k = 0; k < pairs; ++k) {
    RobotState lo = states[static_cast<std::size_t>(2 * k)], hi = states[2 * k + 1];
    if (exact.inCollision(lo, o) == exact.inCollision(hi, o)) continue;
    if (exact.inCollision(lo, o)) std::swap(lo, hi);
    while ((hi.q - lo.q).norm() > 1e-4) {
      RobotState m = lo;
      m.q = 0.5 * (lo.q + hi.q);
      (exact.inCollision(m, o) ? hi : lo) = m;
    }
    states.push_back(lo);
    states.push_back(hi);
  }
}

// The clearances `checked` certifies for a free state s are a motion budget: moving the arm
// joints by less than half of it (weighted L1) must stay free for `full` too. Returns whether
// s was free with a usable budget (and so was moved and re-checked).
bool moveWithinClearanceStaysFree(CollisionWorkspace& checked, CollisionWorkspace& full,
                                  const CollisionScene& scene, const RobotState& s,
                                  const std::vector<int>& armQ, std::vector<float>& linkClearance,
                                  std::vector<float>& pairClearance, const QueryOptions& o,
                                  std::mt19937_64& rng) {
  if (checked.inCollisionWithClearance(s, linkClearance, pairClearance, o)) return false;
  double budget = 1e9;
  for (std::size_t l = 0; l < linkClearance.size(); ++l) {
    if (scene.robotLinks()[l].name.rfind("wheel", 0) != 0)
      budget = std::min<double>(budget, linkClearance[l]);
  }
  for (float v : pairClearance)
    budget = std::min<double>(budget, 0.5 * v);
  budget /= 2.0;
  if (budget <= 1e-4) return false;
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  RobotState m = s;
  double l1 = 0;
  std::vector<double> d(armQ.size());
  for (double& x : d)
    l1 += std::abs(x = u(rng));
  for (std::size_t i = 0; i < armQ.size(); ++i)
    m.q[armQ[i]] += 0.999 * budget * d[i] / l1;
  EXPECT_FALSE(full.inCollision(m, o));
  return true;
}

TEST(SphereChecker, FieldRegionAnswersAsTheWholeField) {
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  using Ms = std::chrono::duration<double, std::milli>;
  auto t0 = std::chrono::steady_clock::now();
  const auto full = makeSphereChecker(w.scene);
  const double fullMs = Ms(std::chrono::steady_clock::now() - t0).count();
  auto fullWs = full->makeWorkspace();
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  const SphereFieldStats fs = sphereFieldStats(*full);
  EXPECT_FALSE(fs.fieldRegion);
  QueryOptions o, envOnly;
  o.allowed = &w.ground;
  envOnly = o;
  envOnly.checkSelf = false;
  std::vector<int> armQ;
  for (int j : groupJointIndices(M, w.scene->srdf(), "arm"))
    armQ.push_back(M.joints[j].qIndex);
  std::mt19937_64 rng(9393);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int compared = 0, hits = 0, missed = 0, outside = 0, moved = 0;
  std::vector<float> c(w.scene->robotLinks().size()), pc(w.scene->selfPairs().size());
  for (int stop = 0; stop < 4; ++stop) {
    const RobotState base = testing::randomState(w, rng);
    SphereCheckerOptions ro;
    if (stop < 3) {
      std::tie(ro.fieldRegionLo, ro.fieldRegionHi) = robotReachRegion(*w.scene, base.X_MapBase);
    } else {  // a region far from every object: everything through the exact tests
      ro.fieldRegionLo = Vec3(200, 200, 50);
      ro.fieldRegionHi = Vec3(201, 201, 51);
    }
    t0 = std::chrono::steady_clock::now();
    const auto reg = makeSphereChecker(w.scene, ro);
    const double regMs = Ms(std::chrono::steady_clock::now() - t0).count();
    const SphereFieldStats rs = sphereFieldStats(*reg);
    EXPECT_TRUE(rs.fieldRegion);
    EXPECT_LT(rs.fieldCells * 4, fs.fieldCells);
    std::printf(
        "stop %d: world field %zu cells in the region, %zu whole; built in %.0f ms (whole "
        "world %.0f ms)\n",
        stop, rs.fieldCells, fs.fieldCells, regMs, fullMs);
    auto ws = reg->makeWorkspace();
    std::vector<RobotState> states;
    for (int k = 0; k < 150; ++k) {  // the arm at this stop
      RobotState s = testing::randomState(w, rng);
      s.X_MapBase = base.X_MapBase;
      s.q = base.q;
      const RobotState r = testing::randomState(w, rng);
      for (int i : armQ)
        s.q[i] = r.q[i];
      states.push_back(s);
    }
    addNearContactStates(states, 40, *fcl, o);  // near contact at this stop
    for (int k = 0; k < 100; ++k)  // elsewhere in the greenhouse (mostly outside the region)
      states.push_back(testing::randomState(w, rng));
    for (const RobotState& s : states) {
      const bool f = fcl->inCollision(s, o);
      const bool r = ws->inCollision(s, o);
      EXPECT_EQ(r, fullWs->inCollision(s, o)) << "stop " << stop << ", state " << compared;
      EXPECT_EQ(ws->inCollision(s, envOnly), fullWs->inCollision(s, envOnly));
      if (f && !r) ++missed;
      hits += r;
      ++compared;
      const Vec3 p = s.X_MapBase.translation();
      outside += !((p.array() >= ro.fieldRegionLo.array()).all() &&
                   (p.array() <= ro.fieldRegionHi.array()).all());
      // Clearances: moving the arm within the certified budget stays free for the full
      // checker (which is conservative against FCL).
      moved += moveWithinClearanceStaysFree(*ws, *fullWs, *w.scene, s, armQ, c, pc, o, rng);
    }
  }
  std::printf(
      "field region: %d states (%d outside the region), %d colliding, %d moved within "
      "their clearance, %d missed\n",
      compared, outside, hits, moved, missed);
  EXPECT_EQ(missed, 0);
  EXPECT_GT(hits, compared / 5);
  EXPECT_LT(hits, compared);
  EXPECT_GT(outside, 300);
  EXPECT_GT(moved, 50);
}

// makeSphereChecker(scene, options, previous): fields taken from the checker of the scene
// before an update (flowers removed, added, moved) answer as a freshly built checker, on
// states at the stop (many touching the added flowers), near contact and elsewhere; the
// clearances stay conservative; unusable previous checkers are not reused (answers still
// equal) or rejected.
TEST(SphereChecker, FieldReuseAnswersAsAFreshBuild) {
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  std::mt19937_64 rng(4711);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const RobotState base = testing::randomState(w, rng);
  std::vector<int> armQ;
  for (int j : groupJointIndices(M, w.scene->srdf(), "arm"))
    armQ.push_back(M.joints[j].qIndex);
  auto atStop = [&] {
    RobotState s = base;
    const RobotState r = testing::randomState(w, rng);
    for (int i : armQ)
      s.q[i] = r.q[i];
    return s;
  };
  // Flowers where the arm's last link is in random configurations (so states touch them).
  const int tip = w.scene->robotLinks().back().link;
  std::vector<Pose> X(M.links.size());
  std::vector<RobotState> atFlowers;  // the arm touching a flower, and slightly off it
  auto flower = [&](const std::string& name) {
    RobotState s = atStop();
    for (int tries = 0; tries < 1000; ++tries) {  // the camera away from the base's body
      w.scene->kinematics().linkPoses(s, X.data());
      const Vec3 rel = X[tip].translation() - base.X_MapBase.translation();
      if (rel.head<2>().norm() > 0.6 && rel.z() > 0.3) break;
      s = atStop();
    }
    for (int k = 0; k < 8; ++k) {
      RobotState m = s;
      for (int i : armQ)
        m.q[i] += 0.02 * k * u(rng);
      atFlowers.push_back(m);
    }
    w.scene->kinematics().linkPoses(s, X.data());
    SceneObject f;
    f.name = name;
    Geometry g;
    g.shape.type = ShapeType::kSphere;
    g.shape.radius = 0.04;
    f.geometries.push_back(g);
    f.X_MapObject = Pose::Identity();
    f.X_MapObject.translation() = X[tip].translation() + Vec3(0.03 * u(rng), 0.03 * u(rng), 0);
    return f;
  };
  ScenePtr a = w.scene;
  for (int k = 0; k < 4; ++k)
    a = a->withObject(flower("test_flower_" + std::to_string(k)));
  SphereCheckerOptions ro;
  std::tie(ro.fieldRegionLo, ro.fieldRegionHi) = robotReachRegion(*a, base.X_MapBase);
  const auto ckA = makeSphereChecker(a, ro);
  // B: one flower harvested, two perceived, one moved.
  const ScenePtr b = a->withoutObject("test_flower_0")
                         ->withObject(flower("test_flower_4"))
                         ->withObject(flower("test_flower_5"))
                         ->withObjectPose("test_flower_1", flower("x").X_MapObject);
  const auto reused = makeSphereChecker(b, ro, ckA.get());
  const SphereFieldStats st = sphereFieldStats(*reused);
  EXPECT_TRUE(st.fieldsReused);
  EXPECT_EQ(st.fieldObjectsAddedPrims, 3u);
  EXPECT_FALSE(sphereFieldStats(*ckA).fieldsReused);
  const auto fresh = makeSphereChecker(b, ro);
  EXPECT_FALSE(sphereFieldStats(*fresh).fieldsReused);
  // Not reusable: other field cells, a region against the whole world, a large box added.
  SphereCheckerOptions otherCell = ro;
  otherCell.fieldCell = 0.04;
  EXPECT_FALSE(sphereFieldStats(*makeSphereChecker(b, otherCell, ckA.get())).fieldsReused);
  EXPECT_FALSE(
      sphereFieldStats(*makeSphereChecker(b, SphereCheckerOptions{}, ckA.get())).fieldsReused);
  SceneObject slab;
  slab.name = "test_slab";
  Geometry sg;
  sg.shape.type = ShapeType::kBox;
  sg.shape.size = Vec3(2.0, 0.05, 0.05);
  slab.geometries.push_back(sg);
  slab.X_MapObject = flower("y").X_MapObject;
  const ScenePtr c = b->withObject(slab);
  const auto withSlab = makeSphereChecker(c, ro, reused.get());
  EXPECT_FALSE(sphereFieldStats(*withSlab).fieldsReused);
  EXPECT_THROW(makeSphereChecker(b, ro, makeFclChecker(b).get()), Error);
  // The same stop with the base estimate a few cm off: the previous region is kept (and its
  // fields); a region 0.5 m away is built.
  SphereCheckerOptions drift = ro, away = ro;
  drift.fieldRegionLo += Vec3(0.04, -0.03, 0);
  drift.fieldRegionHi += Vec3(0.04, -0.03, 0);
  away.fieldRegionLo.x() += 0.5;
  away.fieldRegionHi.x() += 0.5;
  const auto drifted = makeSphereChecker(b, drift, ckA.get());
  EXPECT_TRUE(sphereFieldStats(*drifted).fieldsReused);
  EXPECT_FALSE(sphereFieldStats(*makeSphereChecker(b, away, ckA.get())).fieldsReused);
  EXPECT_TRUE(sphereFieldStats(*makeSphereChecker(b, drift, drifted.get())).fieldsReused);
  EXPECT_FALSE(sphereFieldStats(*makeSphereChecker(b, ro, nullptr)).fieldsReused);

  auto fcl = makeFclChecker(b)->makeWorkspace();
  auto rw = reused->makeWorkspace(), fw = fresh->makeWorkspace(), dw = drifted->makeWorkspace();
  auto slabFresh = makeSphereChecker(c, ro)->makeWorkspace(), slabWs = withSlab->makeWorkspace();
  QueryOptions o, envOnly;
  o.allowed = &w.ground;
  envOnly = o;
  envOnly.checkSelf = false;
  std::vector<RobotState> states;
  for (int k = 0; k < 300; ++k)
    states.push_back(atStop());
  addNearContactStates(states, 60, *fcl, envOnly);  // near contact at the stop
  for (int k = 0; k < 100; ++k)
    states.push_back(testing::randomState(w, rng));
  states.insert(states.end(), atFlowers.begin(), atFlowers.end());
  const int firstAdded = static_cast<int>(a->objects().size()) - 1;  // flowers 4, 5 come last
  std::vector<CollisionPair> pairs;
  std::vector<float> cl(b->robotLinks().size()), pc(b->selfPairs().size());
  int hits = 0, flowerHits = 0, missed = 0, moved = 0;
  for (std::size_t i = 0; i < states.size(); ++i) {
    const RobotState& s = states[i];
    const bool r = rw->inCollision(s, o);
    EXPECT_EQ(r, fw->inCollision(s, o)) << "state " << i;
    EXPECT_EQ(dw->inCollision(s, o), r) << "state " << i << ", drifted region";
    EXPECT_EQ(rw->inCollision(s, envOnly), fw->inCollision(s, envOnly)) << "state " << i;
    EXPECT_EQ(slabWs->inCollision(s, o), slabFresh->inCollision(s, o)) << "state " << i;
    const bool f = fcl->inCollision(s, o);
    missed += f && !r;
    hits += r;
    fcl->collidingPairs(s, pairs, envOnly);
    for (const auto& cp : pairs) {
      const std::string& n = b->objects()[static_cast<std::size_t>(cp.object)].name;
      if (n.rfind("test_flower_", 0) == 0 && (cp.object >= firstAdded || n == "test_flower_1")) {
        ++flowerHits;
        break;
      }
    }
    moved += moveWithinClearanceStaysFree(*rw, *fw, *b, s, armQ, cl, pc, o, rng);
  }
  std::printf(
      "field reuse: %zu states, %d colliding, %d touching an added or moved flower, %d "
      "moved within their clearance, %d missed\n",
      states.size(), hits, flowerHits, moved, missed);
  EXPECT_EQ(missed, 0);
  EXPECT_GT(flowerHits, 10);
  EXPECT_GT(moved, 30);
}

}  // namespace
}  // namespace fiore::planner
