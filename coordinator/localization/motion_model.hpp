#pragma once
// The EKF's motion model on SE(2) (internal to coordinator/localization; exposed for tests).
//
// State x = (x, y, yaw) of base_link in map; control u = (dx, dy, dyaw), the odometry increment
// in the body frame at the start of the step. x' = x (+) u:
//   x'   = x + cos(yaw) dx - sin(yaw) dy
//   y'   = y + sin(yaw) dx + cos(yaw) dy
//   yaw' = yaw + dyaw
// F = dx'/dx and G = dx'/du are the Jacobians; the covariance propagates as
// P' = F P F^T + G Q(u) G^T with Q(u) the body-frame noise of the increment.

#include <Eigen/Core>

#include "core/robot_interface.hpp"

namespace fiore::coordinator {

struct LocalizerOptions;

// x (+) u, with the Jacobians when the pointers are non-null.
Pose2D motionModel(const Pose2D& x, const Pose2D& u, Eigen::Matrix3d* F = nullptr,
                   Eigen::Matrix3d* G = nullptr);

// Body-frame covariance of an increment u: translation variance
// a^2 |d| + b^2 |dyaw| on both axes, yaw variance c^2 |d| + e^2 |dyaw|, with d = |(dx, dy)|
// and a, b, c, e the options' per-metre / per-radian sigmas.
Eigen::Matrix3d incrementNoise(const Pose2D& u, const LocalizerOptions& options);

}  // namespace fiore::coordinator
