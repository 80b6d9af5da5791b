#pragma once
// Shared by the planner tests and benches: fiore_mm in the default greenhouse, loaded once per
// process, and samplers of robot states (random and near-contact).

#include <unistd.h>
#include <filesystem>
#include <random>
#include <string>

#include "planner/collision/checker.hpp"
#include "robots/robot_description.hpp"
#include "worlds/reach.hpp"
#include "worlds/world.hpp"

namespace fiore::planner::testing {

struct TestWorld {
  robots::RobotDescription robot;
  worlds::LoadedWorld world;
  ScenePtr scene;
  AllowedMatrix ground;  // wheels on the floor
  std::vector<worlds::FlowerReach> reach;
};

inline const TestWorld& testWorld() {
  static const TestWorld w = [] {
    TestWorld t;
    t.robot = robots::loadRobotDescription();
    const auto dir = std::filesystem::temp_directory_path() /
                     ("fiore_planner_world_" + std::to_string(::getpid()));
    worlds::writeWorld(worlds::generateWorld(worlds::defaultSpec()), dir.string());
    t.world = worlds::loadWorld(dir.string());
    std::filesystem::remove_all(dir);
    t.scene = CollisionScene::create(std::make_shared<Model>(t.robot.model), t.robot.srdf,
                                     CollisionScene::objectsFromWorld(t.world));
    t.ground = AllowedMatrix(*t.scene, groundContacts(*t.scene));
    t.reach = worlds::flowerReach(t.world.data);
    return t;
  }();
  return w;
}

// A base pose beside a random plant (the lateral-approach stop of a random flower, jittered),
// heading +x or -x, and every joint uniform within its limits (continuous: [-pi, pi]).
inline RobotState randomState(const TestWorld& w, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Model& M = w.scene->robot();
  RobotState s = w.scene->defaultState();
  const auto& fr = w.reach[static_cast<std::size_t>(u(rng) * w.reach.size()) % w.reach.size()];
  const double yaw = (u(rng) < 0.5 ? 0.0 : M_PI) + (u(rng) - 0.5) * 0.3;
  s.X_MapBase = Pose::Identity();
  s.X_MapBase.translation() = Vec3(fr.approachBase.x() + (u(rng) - 0.5) * 0.6,
                                   fr.approachBase.y() + (u(rng) - 0.5) * 0.1, 0);
  s.X_MapBase.linear() = Eigen::AngleAxisd(yaw, Vec3::UnitZ()).toRotationMatrix();
  for (int i = 0; i < M.nq(); ++i) {
    const Joint& j = M.joints[M.movableJoints()[i]];
    const double lo = j.limits.hasPosition ? j.limits.lower : -M_PI;
    const double hi = j.limits.hasPosition ? j.limits.upper : M_PI;
    s.q[i] = lo + u(rng) * (hi - lo);
  }
  return s;
}

// Near-contact states: bisect (in joint space, base fixed) between a colliding and a free
// state of `exact` until the gap is below `tol` rad; returns both sides of the boundary.
inline bool nearContactPair(const TestWorld& w, CollisionWorkspace& exact, std::mt19937_64& rng,
                            RobotState& freeSide, RobotState& hitSide, double tol = 1e-4) {
  QueryOptions o;
  o.allowed = &w.ground;
  RobotState a = randomState(w, rng);
  RobotState b = a;
  RobotState r = randomState(w, rng);
  b.q = r.q;
  const bool ca = exact.inCollision(a, o), cb = exact.inCollision(b, o);
  if (ca == cb) return false;
  if (ca) std::swap(a, b);  // a free, b colliding
  RobotState m = a;
  while ((b.q - a.q).norm() > tol) {
    m.q = 0.5 * (a.q + b.q);
    if (exact.inCollision(m, o)) {
      b.q = m.q;
    } else {
      a.q = m.q;
    }
  }
  freeSide = a;
  hitSide = b;
  return true;
}

}  // namespace fiore::planner::testing
