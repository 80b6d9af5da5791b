#include "core/geometry.hpp"

#include <cmath>

#include "core/error.hpp"

namespace fiore {

Mat3 rotationFromRpy(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
          Eigen::AngleAxisd(roll, Vec3::UnitX()))
      .toRotationMatrix();
}

Vec3 rpyFromRotation(const Mat3& R) {
  // R = Rz(y) Ry(p) Rx(r): R(2,0) = -sin(p).
  const double pitch = std::atan2(-R(2, 0), std::hypot(R(0, 0), R(1, 0)));
  double roll, yaw;
  if (std::abs(std::cos(pitch)) > 1e-9) {
    roll = std::atan2(R(2, 1), R(2, 2));
    yaw = std::atan2(R(1, 0), R(0, 0));
  } else {  // gimbal lock: only roll - yaw (or roll + yaw) is defined; put it all in roll
    yaw = 0.0;
    roll = std::atan2(-R(1, 2), R(1, 1));
  }
  return {roll, pitch, yaw};
}

Pose poseFromXyzRpy(const Vec3& xyz, const Vec3& rpy) {
  Pose X = Pose::Identity();
  X.linear() = rotationFromRpy(rpy.x(), rpy.y(), rpy.z());
  X.translation() = xyz;
  return X;
}

Quat quatFromXyzw(const std::array<double, 4>& xyzw) {
  const Quat q(xyzw[3], xyzw[0], xyzw[1], xyzw[2]);
  const double n = q.norm();
  if (!std::isfinite(n) || n < 1e-9) {
    throw Error(ErrorCode::kInvalidArgument, "", "quaternion",
                "norm must be finite and non-zero (got " + std::to_string(n) + ")");
  }
  return q.normalized();
}

std::array<double, 4> xyzwFromQuat(const Quat& q) {
  return {q.x(), q.y(), q.z(), q.w()};
}

bool allFinite(const Pose& X) {
  return X.matrix().allFinite();
}

}  // namespace fiore
