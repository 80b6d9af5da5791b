#pragma once
// Joint-space arm planning with OMPL, base pose fixed (MoveIt's MotionPlanRequest / Response
// reduced to what fiore needs). The group comes from the SRDF; nothing here assumes a joint
// count or joint names except the optional closed-form IK that serves tool-pose goals.
// OMPL headers stay in the .cpp (pimpl-free: the planner keeps no OMPL state between calls).

#include <atomic>
#include <functional>
#include <map>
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
};

struct JointTrajectoryPoint {
  std::vector<double> positions, velocities, accelerations;
  double time_from_start = 0.0;  // s
};

struct JointTrajectory {
  std::vector<std::string> joint_names;
  std::vector<JointTrajectoryPoint> points;
};

struct MotionPlanResponse {
  PlanErrorCode error_code = PlanErrorCode::kPlanningFailed;
  std::string message;
  JointTrajectory trajectory;
  std::vector<Eigen::VectorXd> path;  // simplified waypoints, group joints
  double planning_time = 0.0;         // s, wall clock including validation and IK
  double path_length = 0.0;           // L2 in joint space
  int goal_states = 0;                // goal configurations handed to OMPL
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

}  // namespace fiore::planner
