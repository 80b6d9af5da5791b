#pragma once
// State sets shared by the planner benches and the conservativeness scenario: the arm-planning
// workload (the base stands still while the arm moves), grouped by base stop.

#include <random>
#include <vector>

#include "tests/planner/collision/test_world.hpp"

namespace fiore::planner::testing {

// `stops` base stops (randomState's base pose and wheel angles), `perStop` arm + gripper
// configurations uniform within their limits at each stop.
inline std::vector<RobotState> groupedStates(const TestWorld& w, std::mt19937_64& rng, int stops,
                                             int perStop) {
  const Model& M = w.scene->robot();
  std::vector<int> baseQ;
  for (int j : groupJointIndices(M, w.scene->srdf(), "base"))
    baseQ.push_back(M.joints[j].qIndex);
  std::vector<RobotState> out;
  out.reserve(static_cast<std::size_t>(stops) * perStop);
  for (int s = 0; s < stops; ++s) {
    const RobotState stop = randomState(w, rng);
    for (int k = 0; k < perStop; ++k) {
      RobotState st = randomState(w, rng);
      st.X_MapBase = stop.X_MapBase;
      for (int i : baseQ)
        st.q[i] = stop.q[i];
      out.push_back(std::move(st));
    }
  }
  return out;
}

}  // namespace fiore::planner::testing
