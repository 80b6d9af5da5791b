#pragma once
// RosRobot: core's RobotInterface on a live robot driven through ROS 1 (roscpp + actionlib).
//
//   arm       control_msgs/FollowJointTrajectory action client + sensor_msgs/JointState
//   gripper   control_msgs/GripperCommand action client (opening from joint_states)
//   cutter    std_msgs/Bool command, std_msgs/Bool closed + std_msgs/Int32 cut count
//   base      geometry_msgs/Twist on cmd_vel (re-sent at baseCommandRate while fresh),
//             nav_msgs/Odometry + wheel JointState
//   camera    colour + depth sensor_msgs/Image (depth 32FC1 m or 16UC1 mm) + CameraInfo,
//             matched on identical stamps
//   laser     sensor_msgs/LaserScan; battery: sensor_msgs/BatteryState
//
// Safety: every motion command is checked before anything is sent and refused with
// fiore::Error (kInvalidArgument: joint limits, velocity caps, sizes; kUnsupported: no state
// received yet, driver silent, master lost, emergency stop engaged). The held base command
// expires after baseCommandTimeout (the base stops unless the caller refreshes it); the driver
// side has its own watchdog. emergencyStop() cancels every goal, zeroes the base, latches the
// stop topic and refuses motion until releaseEmergencyStop().
// Time: the clock is the ROS clock. With /use_sim_time set on the master before the backend
// starts (the emulator's --sim-time does it, as Gazebo's launch files do), it follows /clock:
// now() is the simulator's time (never going backwards), sleep() and the held base command's
// expiry (baseCommandTimeout, re-sent at baseCommandRate) run in sim time. The driver-silence
// watchdog (stateTimeout), the master check, camera/connect timeouts and driverWaitTimeout stay
// in wall time: they must fire when the simulator and its clock are gone.
// Lost driver / master: the first sleep, command or capture that finds it gone pauses the caller
// (logged "MISSION PAUSED: <reason>") until the driver answers again (driverWaitTimeout, wall),
// then logs "MISSION RESUMED", re-anchors odometry across the restart (the base stood still:
// both watchdogs stopped it), re-sends the rest of an interrupted arm trajectory and gripper goal
// and returns: the mission continues where it was. One RosRobot per process (ROS 1 allows one
// node per process). ROS headers stay behind the pimpl.

#include <cstdint>
#include <memory>
#include <string>

#include "core/robot_interface.hpp"
#include "hardware/ros/ros_config.hpp"
#include "robots/robot_description.hpp"

namespace fiore::hardware {

struct RosHealth {
  bool ok = false;
  std::string reason;  // "" when ok, e.g. "driver silent: no /my_gen3/joint_states for 1.3 s"
};

// Messages that crossed ROS (proof that commands did not take a shortcut).
struct RosTraffic {
  std::uint64_t trajectoryGoals = 0, gripperGoals = 0, cmdVel = 0, cutterCommands = 0,
                velocityCommands = 0;
  std::uint64_t jointStates = 0, odometry = 0, images = 0, scans = 0, batteries = 0,
                trajectoryFeedback = 0;
  // Lost-driver handling: pauses, wall seconds paused, odometry re-anchorings after a gap,
  // interrupted arm trajectories re-sent after the driver came back.
  std::uint64_t pauses = 0, odometryReanchors = 0, trajectoriesResumed = 0;
  double pausedSeconds = 0;
};

class RosRobot final : public RobotInterface {
 public:
  // Initialises ROS (once per process), connects to the master and subscribes. Throws
  // fiore::Error(kUnsupported) when the master cannot be reached within connectTimeout.
  RosRobot(const robots::RobotDescription& robot, const RosConfig& config = {});
  ~RosRobot() override;
  RosRobot(const RosRobot&) = delete;
  RosRobot& operator=(const RosRobot&) = delete;

  RobotClock& clock() override;
  BaseInterface& base() override;
  ArmInterface& arm() override;
  GripperInterface& gripper() override;
  CutterInterface& cutter() override;
  CameraInterface& camera() override;
  LaserInterface& laser() override;
  BatteryInterface& battery() override;

  // Blocks until joint states, odometry and the battery arrived and the action servers
  // answer; throws
  // fiore::Error(kUnsupported) naming what is missing after `timeout` s.
  void waitForState(double timeout);
  // Master reachable, states fresh, no emergency stop.
  RosHealth health() const;
  void emergencyStop();
  void releaseEmergencyStop();
  bool emergencyStopped() const;
  // Last result of the arm action ("" while none): e.g. "succeeded", "rejected: ...".
  std::string lastTrajectoryResult() const;
  RosTraffic traffic() const;
  const RosConfig& config() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace fiore::hardware
