#pragma once
// RRT-Connect over a SphereProblem (chain_sphere_checker.hpp): the straight edge start -> goal
// first, then two trees grown toward uniform samples and connected greedily (Kuffner & LaValle
// 2000, OMPL's RRTConnect: same default range, 0.2 x the joint-space diagonal), then path
// simplification (greedy vertex reduction, random shortcuts, reduction again). Every edge of
// the trees and of the simplified path is certified free continuously by edgeFree(), so the
// returned path is collision-free for the exact geometry along its whole length, as long as
// the start state's constant pairs were checked (see chain_sphere_checker.hpp).
//
// No OMPL: the planner is a few hundred lines over flat arrays, so its overhead per problem is
// microseconds. Wall-clock time limit; cooperative cancellation through a flag.

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "planner/arm/arm_planner.hpp"
#include "planner/moveit/chain_sphere_checker.hpp"

namespace fiore::planner::moveit {

struct SphereRrtOptions {
  double resolution = 0.01;  // rad, largest L2 spacing of edge samples (continuous guarantee)
  double range = 0.0;        // rad, extension step; 0 = OMPL's default (0.2 x diagonal)
  double time_limit = 1.0;   // s, wall clock, planning and simplification together
  // s of this thread's CPU time, planning and simplification together (0: off). For A/B runs
  // on a loaded machine, where a wall-clock limit measures the other processes too.
  double cpu_time_limit = 0.0;
  // An extension (or a connection step) whose edge is blocked is retried once toward the same
  // point with this fraction of the range (0: off, as OMPL's RRTConnect). Off by default: on
  // the MBM cage the short edges end near contact, where the exact fallback is expensive, and
  // 0.1 solved fewer problems (3-4/20 against 7/20, session 6).
  double retry_fraction = 0.0;
  // The same retry, but only while the tree being extended is its root alone: a start or goal
  // in a pocket (a hand inside a shelf) that no full-range edge leaves (all 17 non-cage
  // timeouts of the session 7 full run). Applies when retry_fraction is 0. Off by default
  // until a full run measures it: 0.1 solved bookshelf_small --limit 25 in 24 against 21 and
  // cage --limit 20 in 13 against 12, at ~8 % more CPU on table_pick / box / bookshelf_small.
  // Session 8, 1 s of CPU: bookshelves 291 of 300 (pocket escape below: 298).
  double root_retry_fraction = 0.0;
  // Pocket escape: every tree node carries its own step scale (1 = range). An extension from a
  // node that is blocked counts a failure against it; after `pocket_failures` of them its scale
  // halves, down to pocket_min_scale (0: off, every step is the full range). A node added from
  // a parent of scale s gets min(1, 2 s), so a tree that crawls out of a pocket (a goal with the
  // hand inside a shelf, which no full-range edge leaves) is back at full range a few nodes
  // later. With pocket_connect, a blocked first connection step from a node counts too (the
  // connection aims at the other tree: out of the pocket), and connection steps use the node's
  // scale. Session 8 (1 s of CPU per problem, seed 1, against all off): bookshelf_small / tall
  // / thin 295 -> 298 of 300, cage --limit 20 17 -> 20; paired planning CPU median ratio 1.03
  // on table_pick / table_under_pick / box --limit 34, 0.88 on the bookshelves, 0.76 on cage.
  // pocket_failures 3 solved 299 / 20 but cost 13 % on the easy scenes.
  double pocket_min_scale = 0.0625;
  int pocket_failures = 6;
  bool pocket_connect = true;
  bool direct_connect = true;
  bool simplify = true;
  int shortcut_attempts = 0;  // random shortcuts; 0 = 2 x the waypoints after reduction (>= 8)
  std::uint64_t seed = 1;
  const std::atomic<bool>* cancel = nullptr;
};

struct SphereRrtResult {
  PlanErrorCode code = PlanErrorCode::kPlanningFailed;
  std::string message;
  std::vector<Eigen::VectorXd> path;  // simplified (or raw, simplify off), start and goal included
  std::vector<Eigen::VectorXd> raw_path;
  double plan_time = 0.0;                     // s, wall clock up to the raw path
  double plan_cpu_time = 0.0;                 // s, this thread's CPU time up to the raw path
  double simplify_time = 0.0;                 // s, wall clock of the simplification
  double initial_length = 0.0, length = 0.0;  // L2 joint space
  bool solved_direct = false;
  int tree_nodes = 0;
  int short_extensions = 0;  // nodes added by the retry_fraction retry
  int scaled_nodes = 0;      // pocket escape: nodes added with a step scale below 1
  long state_checks = 0, edge_checks = 0;
  long exact_queries = 0, exact_rescues = 0;  // FCL fallback (chain_sphere_checker.hpp)
  long exact_cache_hits = 0;                  // fallback questions the distance cache answered
  double exact_time = 0.0;                    // s inside FCL queries (planning + simplification)
  long hull_tests = 0, hull_free = 0;         // hull GJK tiers (ChainSphereOptions::hullBounds)
  long piece_tests = 0, piece_free = 0;       // convex pieces (ChainSphereOptions::hullMaxPieces)
};

// start / goal: dof() group joint values. Codes: kSuccess; kInvalidRobotState (wrong size,
// non-finite or outside the joint limits); kStartStateInCollision / kGoalInCollision (the
// spheres flag them: a true collision or a false alarm within the cover's overshoot);
// kTimedOut; kPreempted. Never throws for a bad request.
SphereRrtResult planSphereRrt(SphereProblem& problem, const Eigen::VectorXd& start,
                              const Eigen::VectorXd& goal, const SphereRrtOptions& options = {});

}  // namespace fiore::planner::moveit
