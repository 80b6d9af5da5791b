// The sphere checker's contract on >= 100,000 states of the default greenhouse (scenario:
// about a minute with FCL as the reference).

#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include "bench/planner/bench_states.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "tests/planner/collision/test_world.hpp"

namespace fiore::planner {
namespace {

using testing::testWorld;

// The contract on >= 100,000 states: random, grouped by base stop (the planner's workload,
// which exercises the per-base-pose cache) and near-contact (both sides of the FCL boundary
// found by bisection to 1e-4 rad). Zero missed collisions; the false-alarm rate is printed.
TEST(CollisionBackends, SphereCheckerIsConservative100k) {
  const auto& w = testWorld();
  auto fclC = makeFclChecker(w.scene);
  auto fcl = fclC->makeWorkspace();
  auto spheres = makeSphereChecker(w.scene)->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  std::mt19937_64 rng(2024);
  long total = 0, hits = 0, missed = 0, alarms = 0, nearStates = 0;
  auto check = [&](const RobotState& st) {
    const bool f = fcl->inCollision(st, o);
    const bool s = spheres->inCollision(st, o);
    ++total;
    hits += f;
    if (f && !s) {
      ++missed;
      std::vector<CollisionPair> pairs;
      fcl->collidingPairs(st, pairs, o);
      ADD_FAILURE() << "missed: " << (pairs.empty() ? "?" : describe(*w.scene, pairs[0]));
    }
    alarms += (s && !f);
  };
  while (total < 50000)
    check(testing::randomState(w, rng));
  for (const auto& st : testing::groupedStates(w, rng, 150, 200))
    check(st);
  RobotState a, b;
  while (nearStates < 20000) {
    if (!testing::nearContactPair(w, *fcl, rng, a, b)) continue;
    check(a);
    check(b);
    nearStates += 2;
  }
  std::printf(
      "conservativeness: %ld states (%ld near contact), %ld colliding, missed %ld, false "
      "alarms %ld = %.2f%% of free states\n",
      total, nearStates, hits, missed, alarms, 100.0 * alarms / std::max(1L, total - hits));
  EXPECT_EQ(missed, 0);
  EXPECT_GE(total, 100000);
}

}  // namespace
}  // namespace fiore::planner
