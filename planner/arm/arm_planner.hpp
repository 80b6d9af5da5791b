#pragma once
// Joint-space arm planning with OMPL, base pose fixed (MoveIt's MotionPlanRequest / Response
// reduced to what fiore needs). The group comes from the SRDF; nothing here assumes a joint
// count or joint names except the optional closed-form IK that serves tool-pose goals.
// OMPL headers stay in the .cpp (pimpl-free: the planner keeps no OMPL state between calls).

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "planner/collision/checker.hpp"

namespace fiore::planner {

// MoveIt error codes (moveit_msgs/MoveItErrorCodes), same numbers.
enum class PlanErrorCode : int {
  kSuccess = 1,
  kPlanningFailed = -1,
  kInvalidMotionPlan = -2,
  kTimedOut = -6,
  kPreempted = -7,  // cancelled through MotionPlanRequest::cancel / cancel_flag
  kStartStateInCollision = -10,
  kStartStateViolatesPathConstraints = -11,
  kGoalInCollision = -12,
  kGoalViolatesPathConstraints = -13,
  kInvalidGroupName = -15,
  kInvalidGoalConstraints = -16,
  kInvalidRobotState = -17,
  kNoIkSolution = -31,
};
const char* toString(PlanErrorCode code);  // "SUCCESS", "PLANNING_FAILED", ...

struct PlanGoal {
  enum class Kind { kJoints, kNamedState, kToolPose };
  Kind kind = Kind::kNamedState;
  std::map<std::string, double> joints;  // kJoints: every group joint by name (rad / m)
  std::string namedState;                // kNamedState: SRDF group_state of the group
  // kToolPose: pose of the group's tip link in map, with tolerances (m, rad). Solved with the
  // planner's IK function; every collision-free solution becomes a goal state.
  Pose X_MapTip = Pose::Identity();
  double positionTolerance = 1e-3;
  double orientationTolerance = 1e-2;
};

struct MotionPlanRequest {
  RobotState start_state;  // full robot: base pose + every joint; non-group joints stay fixed
  std::string group_name = "arm";
  PlanGoal goal;
  std::string planner_id = "RRTConnect";     // any OMPL geometric planner listed in plannerIds()
  double allowed_planning_time = 1.0;        // s, for all attempts together
  int num_planning_attempts = 1;             // the shortest successful attempt wins
  double max_velocity_scaling_factor = 1.0;  // (0, 1]
  double max_acceleration_scaling_factor = 1.0;  // (0, 1]
  AllowedCollisions allowed;                     // pairs allowed to touch (plus the SRDF's)
  // Cooperative cancellation (optional, either or both): polled between the request's stages and
  // inside OMPL's solve() through its PlannerTerminationCondition (every few hundred
  // microseconds, on the planner's thread). When cancel() returns true or *cancel_flag is set,
  // plan() stops and returns kPreempted ("PREEMPTED", MoveIt's code) with the stage it stopped
  // in. cancel is called from the planning thread; cancel_flag may be set from any thread.
  std::function<bool()> cancel;
  const std::atomic<bool>* cancel_flag = nullptr;
  // Reproducible sampling (fiore addition): when set, OMPL's state samples for this request are
  // drawn from a generator seeded with this value (reseeded at the start of every request; no
  // process-wide state), so the same request on the same scene gives the same path whatever
  // ran before. Unset (default): OMPL's process-wide seed stream, as before. A search that ends
  // on allowed_planning_time still depends on the machine's speed: see max_state_checks.
  // Tested for RRTConnect (the default). KPIECE1 repeated in two test runs and differed in a
  // third (same seed, same process): some generator of its is not reached yet.
  std::optional<std::uint64_t> seed;
  // > 0: the OMPL search also stops (TIMED_OUT) after this many collision queries (states plus
  // edges' states) in solve(), whichever of it and allowed_planning_time comes first: with a
  // seed, a budget that binds before the clock makes even failures reproducible. 0 = no limit.
  long max_state_checks = 0;
};

struct JointTrajectoryPoint {
  std::vector<double> positions, velocities, accelerations;
  double time_from_start = 0.0;  // s
};

struct JointTrajectory {
  std::vector<std::string> joint_names;
  std::vector<JointTrajectoryPoint> points;
};

// Where one plan() call spent its time (s, wall clock) and how many collision queries it made.
// Stages in order; together they account for planning_time up to bookkeeping.
struct PlanProfile {
  double validation = 0;       // group lookup, request checks, start state check
  double goals = 0;            // goal states (joint / named / IK solutions) and their checks
  double setup = 0;            // OMPL context lookup (or build), problem definition
  double direct = 0;           // straight start -> goal edge(s) before any sampling
  double solve = 0;            // OMPL solve()
  double simplify = 0;         // vertex reduction + shortcuts
  double certify = 0;          // final path re-check (ArmPlannerOptions::certify_resolution)
  double parametrize = 0;      // time parametrization
  long state_checks = 0;       // single-state collision queries (edge states included)
  long motion_checks = 0;      // edges validated (valid + invalid)
  int repairs = 0;             // returned segments that failed certification and were replaced
  double initial_length = 0;   // L2 joint-space length of the path before simplification
  int initial_waypoints = 0;   // its waypoints
  bool solved_direct = false;  // the straight edge start -> goal was free: no sampling at all
  bool context_built = false;  // the OMPL context was built for this request (not reused)
};

struct MotionPlanResponse {
  PlanErrorCode error_code = PlanErrorCode::kPlanningFailed;
  std::string message;
  JointTrajectory trajectory;
  std::vector<Eigen::VectorXd> path;  // simplified waypoints, group joints
  double planning_time = 0.0;         // s, wall clock including validation and IK
  double path_length = 0.0;           // L2 in joint space
  int goal_states = 0;                // goal configurations handed to OMPL
  PlanProfile profile;
};

// Tip pose in the group's chain base frame -> joint solutions (group joint order).
using IkFunction = std::function<std::vector<Eigen::VectorXd>(const Pose& X_ChainBaseTip)>;

struct ArmPlannerOptions {
  double edge_resolution = 0.01;    // rad: largest L2 joint step between checked edge states
  double range = 0.0;               // RRT-family extension range (0: OMPL's default)
  bool simplify = true;             // vertex reduction + greedy shortcuts
  double trajectory_period = 0.01;  // s between trajectory samples
  int tolerance_samples = 16;       // extra tool poses sampled inside the tolerances when needed
  // With the sphere checker: edges are validated by conservative advancement (per-link
  // clearances and Lipschitz bounds skip states certified free; never coarser than
  // edge_resolution). Other backends always use OMPL's discrete validator.
  bool clearance_steps = true;
  // Before any sampling, try the straight edge from the start to each goal state (nearest
  // first), validated exactly as planner edges are; a free one is the path (IK goals are then
  // checked lazily, nearest first). It ignores planner_id and the time budget (it is the
  // shortest path to its goal), so callers that rely on OMPL running (cancellation of a long
  // RRTstar search, a forced timeout) must leave it off. Off (default) = OMPL alone, as MoveIt.
  bool direct_connect = false;
  // > 0: the returned path is re-checked at this resolution (rad, L2, finer than
  // edge_resolution; by conservative advancement on the sphere checker) before it is returned.
  // A simplified segment that fails is replaced by the planner's waypoints it shortcut; if an
  // unsimplified edge fails, the attempt counts as failed (the next attempt, or TIMED_OUT /
  // PLANNING_FAILED). 0 = off.
  double certify_resolution = 0.0;
  // Shortcut budget (s) of the greedy simplification; 0 = unbounded. Past it the path is
  // returned as far as it was simplified.
  double simplify_budget = 0.0;
  // Time the path through its waypoints without stopping (blended_timing.hpp; blends re-checked
  // at half the edge resolution, colliding ones become stops). Off: rest to rest at every
  // waypoint.
  bool blend_waypoints = true;
};

// Shared, thread-safe: plan() uses only its arguments and a workspace.
class ArmPlanner {
 public:
  ArmPlanner(CheckerPtr checker, ArmPlannerOptions options = {}, IkFunction ik = {});

  // Never throws for a bad request: the response carries the error code and the reason.
  MotionPlanResponse plan(const MotionPlanRequest& request) const;
  // The same with a caller-owned workspace (one per worker thread) of the same checker.
  MotionPlanResponse plan(const MotionPlanRequest& request, CollisionWorkspace& workspace) const;

  const CollisionChecker& checker() const { return *checker_; }
  const ArmPlannerOptions& options() const { return options_; }
  static std::vector<std::string> plannerIds();

 private:
  CheckerPtr checker_;
  ArmPlannerOptions options_;
  IkFunction ik_;
};

// Rest-to-rest time parametrization of a joint path: every segment follows a synchronized
// trapezoidal law (time_law.hpp) bounded by min_j(v_j s_v / |dq_j|) and min_j(a_j s_a / |dq_j|).
// Samples every `period` s plus every segment end.
JointTrajectory timeParametrize(const std::vector<Eigen::VectorXd>& path,
                                const std::vector<std::string>& names,
                                const Eigen::VectorXd& maxVelocity,
                                const Eigen::VectorXd& maxAcceleration, double velocityScaling,
                                double accelerationScaling, double period);

// The same motion run backwards in time: point k of the result is point n-1-k of t at time
// T - t_(n-1-k), velocities negated, accelerations kept (x(T - s) has x'' unchanged). Limits
// that hold for t hold for the result; it retraces t's path exactly.
JointTrajectory reversed(const JointTrajectory& t);

}  // namespace fiore::planner
