#pragma once
// Names and safety settings of the ROS 1 backend: which topics, actions and frames carry each
// part of core's robot interface. Defaults follow ros_kortex (Kinova Gen3) for the arm and a
// neo_mpo_500-like mecanum node for the base; a JSON file (hardware/ros/config/*.json, format
// in docs/HARDWARE.md) overrides any subset, so a different driver needs no recompilation.
// Plain struct: no ROS headers here.

#include <string>
#include <vector>

namespace fiore::hardware {

enum class DepthEncoding { k32FC1, k16UC1 };  // metres / millimetres (REP-118)

struct RosConfig {
  std::string nodeName = "fiore";
  std::string masterUri;  // empty: the ROS_MASTER_URI environment variable

  // ------------------------------------------------------------- arm (ros_kortex names)
  std::string armAction = "/my_gen3/gen3_joint_trajectory_controller/follow_joint_trajectory";
  std::string jointStates = "/my_gen3/joint_states";
  // std_msgs/Float64MultiArray, ros_control JointGroupVelocityController convention
  std::string armVelocityCommand = "/my_gen3/joint_group_velocity_controller/command";
  // ------------------------------------------------------------- end effector
  std::string gripperAction = "/my_gen3/gripper_controller/gripper_cmd";
  // opening (m) = sum of these joints' positions in joint_states
  std::vector<std::string> gripperJoints = {"finger_left_joint", "finger_right_joint"};
  std::string cutterCommand = "/cutter/command";  // std_msgs/Bool: true = close the blade
  std::string cutterState = "/cutter/closed";     // std_msgs/Bool: blade at its closed stop
  std::string cutterCount = "/cutter/cut_count";  // std_msgs/Int32: completed cuts
  // ------------------------------------------------------------- base (REP-105)
  std::string cmdVel = "/cmd_vel";
  std::string odom = "/odom";
  std::string tf = "/tf";
  std::string wheelStates = "/wheel_states";  // sensor_msgs/JointState, FL FR RL RR
  std::string odomFrame = "odom", baseFrame = "base_link";
  // ------------------------------------------------------------- sensors
  std::string colorImage = "/camera/color/image_raw";
  std::string colorInfo = "/camera/color/camera_info";
  std::string depthImage = "/camera/depth/image_rect_raw";
  std::string depthInfo = "/camera/depth/camera_info";
  std::string scan = "/scan";
  std::string battery = "/battery_state";
  std::string emergencyStop = "/emergency_stop";  // std_msgs/Bool, latched

  // ------------------------------------------------------------- safety
  double baseCommandTimeout = 0.5;      // s: the base stops unless commandTwist is refreshed
  double baseCommandRate = 20.0;        // Hz: the held command is re-sent at this rate
  double stateTimeout = 0.5;            // s: joint states / odometry older than this: driver silent
  double connectTimeout = 5.0;          // s: master, first states, action servers
  double masterCheckPeriod = 0.5;       // s: how often the master is pinged
  double velocityScale = 1.0;           // fraction of the URDF joint velocity limits allowed
  double positionMargin = 1e-6;         // rad: slack on the joint position limits
  double goalPositionTolerance = 0.02;  // rad, sent as goal_tolerance
  double goalTimeTolerance = 1.0;       // s, sent as goal_time_tolerance
  double cameraTimeout = 3.0;           // s: capture() waits this long for a synchronized set
  double cameraSyncTolerance = 0.0;     // s: max stamp difference of colour / depth / infos
  // s (wall): a lost driver or master pauses the caller (sleeps, commands, captures block, the
  // mission holds) this long for it to come back, then resumes the interrupted arm/gripper goal
  // and continues; after it, commands fail with the reason. 0: fail at once (no pause).
  double driverWaitTimeout = 600.0;
};

// Reads a JSON object of RosConfig fields (snake_case keys, e.g. "arm_action"), starting from
// the defaults. Throws fiore::Error: kFileNotFound, kParseError, kInvalidSpec (unknown key,
// wrong type, non-positive timeout).
RosConfig loadRosConfig(const std::string& path);
// The same from JSON text (source names the origin in errors).
RosConfig parseRosConfig(const std::string& jsonText, const std::string& source);
// Directory of the shipped configurations (hardware/ros/config).
std::string defaultRosConfigDirectory();

}  // namespace fiore::hardware
