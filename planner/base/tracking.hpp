#pragma once
// Trajectory tracking for the Mecanum base (thesis 3.3.3) and a closed-loop simulation helper.
//
// Both laws start from the thesis' error (3.8) and its desired velocity vector
//   u = (xdot_r + c1 e_x, ydot_r + c2 e_y)        (inside 3.10 / 3.11)
// - kThesis, faithful to 3.10-3.12: v = |u|, alpha = atan2(u_y, u_x),
//   omega = alpha_dot + c3 (alpha - theta), driven as a unicycle (3.9): body twist (v, 0, omega).
//   The heading is pulled onto the direction of motion, so the reference heading theta_r is
//   ignored; it suits HeadingMode::kTangent only, cannot strafe, and alpha is undefined at rest
//   (then omega = c3 (theta_r - theta) and v = 0).
// - kHolonomic (default): the Mecanum platform realizes u directly in any direction, so the
//   body twist is R(theta)^T u and the heading is tracked on its own, omega = thetadot_r +
//   c3 (theta_r - theta). The closed loop is e_x' = -c1 e_x, e_y' = -c2 e_y, e_theta' = -c3
//   e_theta: independent lateral correction, exponential convergence, and the held heading
//   along the aisle that the lateral approach (3.4) relies on.
// The body twist goes through the Mecanum inverse kinematics (3.5) to wheel speeds; limits
// scale the whole twist uniformly so the direction of motion is kept.

#include <vector>

#include "planner/base/base_types.hpp"
#include "planner/base/time_law.hpp"
#include "robots/kinematics/mecanum.hpp"
#include "robots/robot_description.hpp"

namespace fiore::planner {

enum class TrackingLaw { kThesis, kHolonomic };

struct TrackingOptions {
  TrackingLaw law = TrackingLaw::kHolonomic;
  double c1 = 2.0, c2 = 2.0, c3 = 3.0;  // 1/s
  robots::MecanumParameters mecanum;
  robots::BaseLimits limits;  // maxSpeed 0.8 m/s, maxYawRate 1.0 rad/s
  // Wheel speed limit, rad/s; <= 0 means maxSpeed / wheelRadius (straight driving at maxSpeed).
  double maxWheelSpeed = 0.0;
};

struct TrackingCommand {
  robots::BaseTwist twist;                   // body frame, after limits
  robots::WheelSpeeds wheels;                // FL, FR, RL, RR rad/s
  double v = 0.0, alpha = 0.0, omega = 0.0;  // the thesis' quantities before limits
  bool saturated = false;
};

// One control step. v_Map is the measured base velocity in map (for alpha_dot in kThesis).
// Throws kInvalidArgument for non-finite input or non-positive gains.
TrackingCommand trackingControl(const TrajectorySample& reference, const Pose2& X_MapBase,
                                const Vec2& v_Map, const TrackingOptions& options = {});

// Exact integration of a constant body twist over dt (SE(2) exponential).
Pose2 integrateTwist(const Pose2& X_MapBase, const robots::BaseTwist& twist, double dt);

struct SimulationOptions {
  double dt = 0.01;         // s, control and integration step
  double settleTime = 3.0;  // s simulated after the trajectory ends
  Pose2 X_MapStart;         // initial pose (e.g. the trajectory start plus an offset)
  double wheelSlip = 0.0;   // fraction of each wheel speed lost (a crude slip model)
};

struct SimulationResult {
  std::vector<double> t;
  std::vector<Pose2> poses;
  std::vector<robots::WheelSpeeds> wheels;
  std::vector<double> positionError;  // |p_r - p| per step
  double finalPositionError = 0.0, finalHeadingError = 0.0;
  double maxWheelSpeed = 0.0, maxSpeed = 0.0, maxYawRate = 0.0;
};

// Closed loop: controller -> wheel speeds -> Mecanum forward kinematics (3.4) -> integration.
SimulationResult simulateTracking(const BaseTrajectory& trajectory,
                                  const TrackingOptions& tracking = {},
                                  const SimulationOptions& options = {});

}  // namespace fiore::planner
