#pragma once
// Message glue shared by the backend and the emulator: core structs <-> ROS messages.
// Includes ROS message headers: only .cpp files of hardware/ include it.

#include <actionlib_msgs/GoalStatus.h>
#include <control_msgs/FollowJointTrajectoryAction.h>
#include <control_msgs/GripperCommandAction.h>
#include <geometry_msgs/Twist.h>
#include <nav_msgs/Odometry.h>
#include <sensor_msgs/BatteryState.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/JointState.h>
#include <sensor_msgs/LaserScan.h>

#include <string>

#include "core/robot_interface.hpp"
#include "hardware/ros/ros_config.hpp"

namespace fiore::hardware::msg {

ros::Time toRosTime(double seconds);  // clamps negative to 0

sensor_msgs::JointState toRos(const JointState& s);
JointState fromRos(const sensor_msgs::JointState& m);

trajectory_msgs::JointTrajectory toRos(const JointTrajectory& t);
JointTrajectory fromRos(const trajectory_msgs::JointTrajectory& m);

geometry_msgs::Twist toRos(const Twist2D& t);
Twist2D fromRos(const geometry_msgs::Twist& m);

nav_msgs::Odometry toRos(const Odometry& o);
Odometry fromRos(const nav_msgs::Odometry& m);

sensor_msgs::LaserScan toRos(const LaserScan& s);
LaserScan fromRos(const sensor_msgs::LaserScan& m);

sensor_msgs::BatteryState toRos(const BatteryState& b);
BatteryState fromRos(const sensor_msgs::BatteryState& m);

sensor_msgs::CameraInfo cameraInfo(const CameraIntrinsics& k, const std::string& frame,
                                   double stamp);
CameraIntrinsics intrinsicsFromRos(const sensor_msgs::CameraInfo& m);

// Colour: rgb8. Depth: 32FC1 metres or 16UC1 millimetres (0 = no return; NaN/inf -> 0 mm).
sensor_msgs::Image colorImage(const RgbdImage& img);
sensor_msgs::Image depthImage(const RgbdImage& img, DepthEncoding encoding);
// Throws fiore::Error(kInvalidArgument) for an unsupported encoding or inconsistent sizes.
std::vector<std::uint8_t> rgbFromRos(const sensor_msgs::Image& m);
std::vector<float> depthFromRos(const sensor_msgs::Image& m);

double yawFromQuaternion(double x, double y, double z, double w);

}  // namespace fiore::hardware::msg
