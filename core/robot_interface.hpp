#pragma once
// The robot interface: what the coordinator needs from a robot, whether it is the Bullet twin or
// live hardware (a ROS 1 backend later maps each struct onto a message: sensor_msgs/JointState,
// trajectory_msgs/JointTrajectory, geometry_msgs/Twist, nav_msgs/Odometry,
// sensor_msgs/LaserScan, sensor_msgs/Image + CameraInfo, sensor_msgs/BatteryState).
// Plain structs and abstract classes only: no Bullet, OpenCV or GL here. Units SI, frames per
// REP-103/105 (DESIGN.md section 3). Stamps are seconds on the robot clock.

#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry.hpp"

namespace fiore {

// ------------------------------------------------------------------ messages
struct JointState {
  double stamp = 0.0;
  std::vector<std::string> names;
  std::vector<double> positions;   // rad or m
  std::vector<double> velocities;  // rad/s or m/s
  std::vector<double> efforts;     // N m or N (measured/estimated)
};

struct JointTrajectoryPoint {
  std::vector<double> positions;
  std::vector<double> velocities;     // empty = derived by interpolation
  std::vector<double> accelerations;  // may be empty
  double timeFromStart = 0.0;         // s, strictly increasing along the trajectory
};

struct JointTrajectory {
  std::vector<std::string> jointNames;
  std::vector<JointTrajectoryPoint> points;
};

struct Twist2D {
  double vx = 0.0, vy = 0.0, wz = 0.0;  // base_link: m/s, m/s, rad/s
};

struct Pose2D {
  double x = 0.0, y = 0.0, yaw = 0.0;
};

struct Odometry {
  double stamp = 0.0;
  std::string frame = "odom";
  std::string childFrame = "base_link";
  Pose2D pose;    // base_link in odom
  Twist2D twist;  // in base_link
};

struct WheelEncoders {
  double stamp = 0.0;
  std::vector<std::string> names;  // FL, FR, RL, RR
  std::vector<double> positions;   // accumulated wheel angles, rad
  std::vector<double> velocities;  // rad/s
};

struct LaserScan {
  double stamp = 0.0;
  std::string frame = "laser_link";
  double angleMin = 0.0, angleMax = 0.0, angleIncrement = 0.0;  // rad, about +z of the frame
  double rangeMin = 0.0, rangeMax = 0.0;                        // m
  std::vector<float> ranges;  // m; +inf = no return within rangeMax
};

struct CameraIntrinsics {
  int width = 0, height = 0;
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;  // pixels, (cx, cy) from the top-left corner
};

// One colour + depth pair. Rows are top-down; colour is RGB8 interleaved (width*height*3),
// depth is float metres along the optical axis (REP-118; 0 = no return), each stream with its
// own resolution, intrinsics and optical frame.
struct RgbdImage {
  double stamp = 0.0;
  std::string colorFrame, depthFrame;
  CameraIntrinsics colorIntrinsics, depthIntrinsics;
  std::vector<std::uint8_t> color;
  std::vector<float> depth;
  Pose X_Map_ColorOptical = Pose::Identity();  // where the image was taken; twin only knows it
  Pose X_Map_DepthOptical = Pose::Identity();  // exactly (hardware: from TF, if localized)
  bool flashUsed = false;
};

struct BatteryState {
  double stamp = 0.0;
  double voltage = 0.0;        // V
  double current = 0.0;        // A, negative while discharging
  double stateOfCharge = 0.0;  // [0, 1]
  bool charging = false;
};

// --------------------------------------------------------------- interfaces
// Every call returns at once; motions run on the robot and progress with the clock.
class RobotClock {
 public:
  virtual ~RobotClock() = default;
  virtual double now() const = 0;
  // Lets the robot time advance by `seconds` (twin: steps physics; hardware: sleeps).
  virtual void sleep(double seconds) = 0;
};

class BaseInterface {
 public:
  virtual ~BaseInterface() = default;
  // Wheel-speed command, rad/s in FL, FR, RL, RR order (held until the next command).
  virtual void commandWheelSpeeds(const std::vector<double>& speeds) = 0;
  // Convenience: the wheel speeds realising a base twist (Mecanum inverse kinematics).
  virtual void commandTwist(const Twist2D& twist) = 0;
  virtual void stop() = 0;
  virtual Odometry odometry() const = 0;
  virtual WheelEncoders encoders() const = 0;
};

class ArmInterface {
 public:
  virtual ~ArmInterface() = default;
  virtual std::vector<std::string> jointNames() const = 0;
  virtual JointState jointState() const = 0;
  // Position targets (held, approached within the joint velocity/acceleration limits).
  virtual void commandPositions(const std::vector<double>& positions) = 0;
  virtual void commandVelocities(const std::vector<double>& velocities) = 0;
  // Executes a time-stamped trajectory (interpolated); replaces any running one. Throws
  // fiore::Error(kInvalidArgument) on unknown joints or non-increasing times.
  virtual void executeTrajectory(const JointTrajectory& trajectory) = 0;
  virtual bool trajectoryActive() const = 0;
  virtual void stop() = 0;
};

class GripperInterface {
 public:
  virtual ~GripperInterface() = default;
  // Target opening between the jaw faces, m (clamped to the stroke), with a force limit, N.
  virtual void commandOpening(double opening, double maxForce) = 0;
  void open() { commandOpening(1.0, 20.0); }
  void close(double maxForce = 20.0) { commandOpening(0.0, maxForce); }
  virtual double opening() const = 0;  // measured, m
  // True when the jaws stopped on an object before reaching the commanded opening.
  virtual bool holdingObject() const = 0;
};

class CutterInterface {
 public:
  virtual ~CutterInterface() = default;
  virtual void close() = 0;  // closes the blade across the jaw gap
  virtual void open() = 0;
  virtual bool closed() const = 0;  // blade at its closed stop
  // Number of cuts completed by the blade (hardware: blade current spike; twin: geometry).
  virtual int cutCount() const = 0;
};

class CameraInterface {
 public:
  virtual ~CameraInterface() = default;
  virtual CameraIntrinsics colorIntrinsics() const = 0;
  virtual CameraIntrinsics depthIntrinsics() const = 0;
  // Latest colour + depth pair (twin: rendered now). Throws fiore::Error on failure.
  virtual RgbdImage capture() = 0;
};

class LaserInterface {
 public:
  virtual ~LaserInterface() = default;
  virtual LaserScan scan() = 0;
};

class BatteryInterface {
 public:
  virtual ~BatteryInterface() = default;
  virtual BatteryState battery() const = 0;
};

// The whole robot: one object the coordinator is handed.
class RobotInterface {
 public:
  virtual ~RobotInterface() = default;
  virtual RobotClock& clock() = 0;
  virtual BaseInterface& base() = 0;
  virtual ArmInterface& arm() = 0;
  virtual GripperInterface& gripper() = 0;
  virtual CutterInterface& cutter() = 0;
  virtual CameraInterface& camera() = 0;
  virtual LaserInterface& laser() = 0;
  virtual BatteryInterface& battery() = 0;
};

}  // namespace fiore
