#pragma once
// Geometry vocabulary of fiore, on Eigen. Poses are named by their two frames (Drake style):
// X_AB is the pose of frame B expressed in frame A, so X_AC = X_AB * X_BC.
// Units: metres, radians. Quaternions in files and on the wire are (x, y, z, w).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>

namespace fiore {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;
using Pose = Eigen::Isometry3d;

// Roll-pitch-yaw as in URDF: R = Rz(yaw) * Ry(pitch) * Rx(roll).
Mat3 rotationFromRpy(double roll, double pitch, double yaw);
Vec3 rpyFromRotation(const Mat3& R);
Pose poseFromXyzRpy(const Vec3& xyz, const Vec3& rpy);
// Quaternion from (x, y, z, w); throws fiore::Error(kInvalidArgument) on a zero/non-finite norm.
Quat quatFromXyzw(const std::array<double, 4>& xyzw);
std::array<double, 4> xyzwFromQuat(const Quat& q);

// True when every entry is finite.
bool allFinite(const Pose& X);

}  // namespace fiore
