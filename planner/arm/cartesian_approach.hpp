#pragma once
// The final straight-line approach of thesis 4.4.1 (pre-grasp -> grasp), executed under the
// kinematic control of 4.4.2 and recorded as a joint trajectory.
//
// Path: p(s) = p_i + s p_e / |p_e| (4.52). Orientation: Phi(s) = Phi_i + s Phi_e / |Phi_e| in
// ZYZ Euler angles of R_ArmBase_Tool (4.54), the goal angles unwrapped to the nearest copy of
// the start's. ZYZ is singular at theta = 0 / pi (only phi +- psi is defined there, so phi and
// psi jump and the interpolated orientation swings): when either end lies within
// `zyzSingularMargin` of theta = 0 / pi, the orientation follows the axis-angle geodesic
// R(s) = exp(s_hat angle [axis]) R_i instead, and the response says so.
// Time law: one synchronized trapezoid (planner/common/trapezoid.hpp) on s_hat in [0, 1] under
// the tool speed / acceleration and the orientation-rate limits.
//
// Control (Fig. 4.23, eq. 4.36): q' = J^+(q) (x'_d + K e), integrated at controlRate (the
// low-level joint controller as an integrator). We use the GEOMETRIC Jacobian with the
// orientation error e_o = log(R_d R^T) (axis times angle, arm base frame) and the desired
// angular velocity omega_d = T(Phi) Phi' (ZYZ) or axis angle' (axis-angle): unlike the
// analytic Jacobian J_A = T_A^-1 J it stays defined at the Euler singularity, and the error
// from the rotation matrix is the same for both orientation paths. J^+ is the inverse, damped
// near singularities (Nakamura / Chiaverini): with w = |det J| (Yoshikawa's manipulability),
// lambda^2 = lambda_max^2 (1 - w / w0)^2 below w0, J^+ = J^T (J J^T + lambda^2 I)^-1. The
// commanded tool speed is clamped to the limit; q' is scaled as a whole (its direction kept)
// when a joint would exceed its velocity limit. After T the goal is held until the pose is
// within tolerance (or settleTime passes). Every control step is collision-checked.
//
// Not thread-safe per call (each call uses its workspace); the object itself is immutable.

#include <string>
#include <vector>

#include "planner/arm/arm_planner.hpp"
#include "robots/kinematics/arm_kinematics.hpp"

namespace fiore::planner {

enum class OrientationPath { kZyz, kAxisAngle };
const char* toString(OrientationPath path);  // "zyz", "axis_angle"

struct CartesianApproachOptions {
  double maxToolSpeed = 0.5;                // m/s (RobotDescription::maxToolSpeed)
  double maxToolAcceleration = 1.0;         // m/s^2 (RobotDescription::maxToolAcceleration)
  double maxOrientationRate = 1.0;          // rad/s along the orientation path
  double maxOrientationAcceleration = 2.0;  // rad/s^2
  double controlRate = 250.0;               // Hz
  double positionGain = 20.0;               // 1/s, K for the position error
  double orientationGain = 20.0;            // 1/s, K for the orientation error
  double manipulabilityThreshold = 0.01;    // w0 (|det J|, m^3) where damping starts
  double maxDamping = 0.05;                 // lambda_max
  double zyzSingularMargin = 0.05;          // rad from theta = 0 / pi: axis-angle path
  double positionTolerance = 1e-3;          // m, final pose
  double orientationTolerance = 0.5 * M_PI / 180.0;  // rad, final pose
  double settleTime = 0.5;                           // s after T allowed to reach the tolerances
  bool checkCollisions = true;
};

struct CartesianApproachRequest {
  RobotState start_state;             // full robot; the arm at (close to) the pre-grasp
  Pose X_MapGoal = Pose::Identity();  // tool0 at the grasp pose, map
  std::string group_name = "arm";
  double max_velocity_scaling_factor = 1.0;      // (0, 1]: joint and tool speeds
  double max_acceleration_scaling_factor = 1.0;  // (0, 1]
  // Pairs allowed to touch (plus the SRDF's and the wheels on the floor): the target flower
  // and its peduncle with the jaws and blade (graspAllowedCollisions()).
  AllowedCollisions allowed;
};

struct CartesianApproachResponse {
  PlanErrorCode error_code = PlanErrorCode::kPlanningFailed;
  std::string message;
  JointTrajectory trajectory;  // the control steps up to the goal (or up to the block)
  OrientationPath orientation_path = OrientationPath::kZyz;
  double fraction = 0.0;           // of the path s_hat reached without collision (MoveIt style)
  double duration = 0.0;           // s, time law T (the trajectory may settle a little longer)
  double path_length = 0.0;        // m, |p_e|
  double orientation_angle = 0.0;  // rad, angle between start and goal orientations
  double final_position_error = 0.0, final_orientation_error = 0.0;  // m, rad
  double max_path_deviation = 0.0;      // m, tool distance from the straight segment
  double max_tool_speed = 0.0;          // m/s, |J q'| over the steps
  double min_manipulability = 0.0;      // |det J| over the steps
  double max_damping = 0.0;             // lambda used
  std::vector<CollisionPair> contacts;  // when blocked: the pairs at the first colliding step
};

class CartesianApproach {
 public:
  // kinematics: the arm's DH model; frame 0 = the group chain's base link, frame 6 = its tip.
  // Throws kInvalidArgument for a null checker or non-positive rates / limits.
  CartesianApproach(CheckerPtr checker, robots::ArmKinematics kinematics,
                    CartesianApproachOptions options = {});

  // Never throws for a bad request. Codes: INVALID_GROUP_NAME, INVALID_ROBOT_STATE,
  // INVALID_MOTION_PLAN (bad scaling; a step would leave the joint limits; the path is blocked:
  // `contacts` and the message name the obstacle), START_STATE_IN_COLLISION,
  // GOAL_IN_COLLISION (blocked at the goal itself), NO_IK_SOLUTION (goal out of reach),
  // TIMED_OUT (tolerances not reached within settleTime), SUCCESS.
  CartesianApproachResponse plan(const CartesianApproachRequest& request) const;
  CartesianApproachResponse plan(const CartesianApproachRequest& request,
                                 CollisionWorkspace& workspace) const;

  const CartesianApproachOptions& options() const { return options_; }

 private:
  CheckerPtr checker_;
  robots::ArmKinematics kin_;
  CartesianApproachOptions options_;
};

// Allow the target (e.g. "b0_p03/b0_p03_f1" and "b0_p03/b0_p03_f1_peduncle") to touch the
// end-effector: the links of the SRDF group `gripperGroup` (jaws, blade), the link they are
// mounted on and every link rigidly fixed to those (tool0, the wrist flange, the camera).
AllowedCollisions graspAllowedCollisions(const CollisionScene& scene,
                                         const std::vector<std::string>& targetObjects,
                                         const std::string& gripperGroup = "gripper");

}  // namespace fiore::planner
