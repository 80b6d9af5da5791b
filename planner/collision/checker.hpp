#pragma once
// One interface, three backends (FCL, Bullet, our conservative sphere checker).
//
// A CollisionChecker is a scene compiled for one backend: immutable and thread-safe, shared by
// all workers. Each worker calls makeWorkspace() once and queries through its own
// CollisionWorkspace (scratch transforms, broadphase state): workspaces are not thread-safe,
// checkers are. No FCL / Bullet header leaks from here (pimpl).

#include <cstdint>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include "planner/collision/scene.hpp"

namespace fiore::planner {

// One pair in contact: a robot link (index into CollisionScene::robotLinks()) with either
// another robot link (self collision) or an environment object (index into objects()).
struct CollisionPair {
  int link = -1;
  int otherLink = -1;  // >= 0 for self collision
  int object = -1;     // >= 0 for environment collision
  bool operator==(const CollisionPair&) const = default;
};

struct QueryOptions {
  // Extra pairs allowed to touch for this query (e.g. the target flower and the jaws). The SRDF
  // disabled pairs are always applied. Null = none. Must be compiled for the same scene.
  const AllowedMatrix* allowed = nullptr;
  bool checkSelf = true;
  bool checkEnvironment = true;
};

class CollisionWorkspace {
 public:
  virtual ~CollisionWorkspace() = default;
  // True when any checked pair touches or penetrates. Precondition: scene().validate(state).
  virtual bool inCollision(const RobotState& state, const QueryOptions& options = {}) = 0;
  // Every colliding pair (cleared first; reuse `out` to stay allocation-free).
  virtual void collidingPairs(const RobotState& state, std::vector<CollisionPair>& out,
                              const QueryOptions& options = {}) = 0;
  // Minimum separation distance over checked pairs (m); <= 0 when in collision (FCL: 0 or
  // negative, Bullet: penetration depth; sphere checker: a lower bound of the true distance).
  // closest (optional) receives the pair. Backends that cannot answer throw kUnsupported.
  virtual double minDistance(const RobotState& state, const QueryOptions& options = {},
                             CollisionPair* closest = nullptr) = 0;
  // inCollision(), plus, when free, lower bounds for conservative advancement (a motion
  // validator skips states certified free): linkClearance[l] (m) for robot link l (index into
  // robotLinks()): how far any point of l may move before it can touch the environment or a
  // link fixed on the base; pairClearance[k] (m) for the k-th of scene().selfPairs(): the
  // distance between the two links (how far they may move relative to each other). Allowed
  // pairs are not excluded (still conservative). Backends without distance information fill 0
  // (no skip). Sizes: robotLinks().size() and selfPairs().size().
  virtual bool inCollisionWithClearance(const RobotState& state, std::span<float> linkClearance,
                                        std::span<float> pairClearance,
                                        const QueryOptions& options = {});
  // Conservative advancement in one call: inCollision(), plus, when free, `radius`, a lower
  // bound of min(min_l linkClearance[l] / linkRate[l], min_k pairClearance[k] / pairRate[k])
  // over the entries with a positive rate (rates: how far link l / pair k may move per unit of
  // the motion parameter; sizes as inCollisionWithClearance's spans). Computed only as precisely
  // as needed: refinements that cannot lower the minimum are skipped, and once the bound is
  // known to be at most `floor` the answer is radius = 0 (nothing certified beyond the state).
  // The default goes through inCollisionWithClearance.
  virtual bool inCollisionWithRadius(const RobotState& state, std::span<const double> linkRate,
                                     std::span<const double> pairRate, double floor, double& radius,
                                     const QueryOptions& options = {});
  // out[i] = inCollision(states[i]). out.size() must equal states.size().
  virtual void inCollisionBatch(std::span<const RobotState> states, std::span<std::uint8_t> out,
                                const QueryOptions& options = {});
};

class CollisionChecker {
 public:
  virtual ~CollisionChecker() = default;
  virtual std::string_view backendName() const = 0;
  virtual const CollisionScene& scene() const = 0;
  virtual std::unique_ptr<CollisionWorkspace> makeWorkspace() const = 0;
};

using CheckerPtr = std::shared_ptr<const CollisionChecker>;

// FCL 0.7: primitives as FCL shapes, meshes as BVHModel<OBBRSS>, DynamicAABBTree managers for
// robot and environment (as MoveIt's FCL plugin does).
CheckerPtr makeFclChecker(ScenePtr scene);
// Bullet 3.24 btCollisionWorld (btDbvtBroadphase), static meshes as btBvhTriangleMeshShape.
// Reports a pair when a contact point has distance <= 0. minDistance: see bullet_checker.cpp.
CheckerPtr makeBulletChecker(ScenePtr scene);

// Human-readable "arm_link_4 -- b0_p03/b0_p03_leaves" for logs and tests.
std::string describe(const CollisionScene& scene, const CollisionPair& pair);

}  // namespace fiore::planner
