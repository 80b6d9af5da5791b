#pragma once
// The hardware emulator: a ROS 1 node that serves exactly the topics, actions and frames of
// RosConfig from the twin, with driver-like behaviour:
//   - FollowJointTrajectory: goals with unknown/missing joints (INVALID_JOINTS), positions
//     outside the joint limits, segment velocities above the limits or non-increasing times
//     (INVALID_GOAL) are rejected; accepted goals run on the twin with feedback at the joint
//     state rate and end SUCCEEDED or ABORTED (GOAL_TOLERANCE_VIOLATED) per goal_tolerance
//     and goal_time_tolerance; a new goal preempts the running one.
//   - joint_states at 40 Hz, odometry + odom->base_link TF at 40 Hz, wheel states, laser at
//     10 Hz, battery at 1 Hz, camera (colour + depth + infos, identical stamps) at its frame
//     rate while someone subscribes.
//   - cmd_vel watchdog: the base stops when no Twist arrived for cmdVelTimeout.
//   - emergency stop topic: stops everything and rejects goals while true.
// Time: by default the twin advances in real time (wall clock x realTimeFactor) and messages
// carry wall stamps. With simTime (like Gazebo) the node sets /use_sim_time, publishes
// rosgraph_msgs/Clock on /clock from the twin's time, stamps everything with it, runs every
// rate and its cmd_vel watchdog in sim time, and steps the twin at realTimeFactor x wall
// (realTimeFactor <= 0: as fast as the twin steps).
// State file (statePath): the twin's state (clock, true base pose, arm, gripper, charge, cut
// count, flowers in the box / cut loose) is written every statePeriod of twin time, so a killed
// emulator restarted on the same file continues where it died, as a restarted driver of the
// same robot would (the robot did not teleport, the box kept its flowers).

#include <array>
#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "core/robot_interface.hpp"
#include "hardware/ros/ros_config.hpp"

namespace fiore::twin {
class Twin;
}

namespace fiore::hardware {

struct EmulatorOptions {
  RosConfig names;
  double jointStateRate = 40.0;  // Hz
  double odomRate = 40.0;        // Hz
  double scanRate = 10.0;        // Hz
  double batteryRate = 1.0;      // Hz
  double cameraRate = 5.0;       // Hz (rendering costs; only while subscribed)
  DepthEncoding depthEncoding = DepthEncoding::k32FC1;
  double cmdVelTimeout = 0.25;         // s, driver-side watchdog
  double defaultGoalTolerance = 0.05;  // rad when a goal names none
  double realTimeFactor = 1.0;         // twin s per wall s; <= 0 with simTime: as fast as it steps
  double duration = 0.0;  // s of wall time, 0 = until stopped (SIGINT/SIGTERM or `stop`)
  bool simTime = false;   // publish /clock, set /use_sim_time, stamp and tick in twin time
  std::string clockTopic = "/clock";
  double clockOffset = 0.0;   // s added to the twin's time on /clock and stamps (a restart)
  int cutCountOffset = 0;     // added to the published cut count (a restart)
  std::string statePath;      // "" = none; else the state is written here (atomically)
  double statePeriod = 0.25;  // s of twin time between state writes
};

// What a restarted emulator needs to continue (the state file, JSON).
struct EmulatorState {
  double time = 0;  // ROS time of the snapshot, s
  Pose2D base;      // true base pose in the map
  std::array<double, 6> arm{};
  double gripperOpening = 0;
  double stateOfCharge = 1;
  int cutCount = 0;
  std::vector<std::string> inBox;     // flowers in the collection box
  std::vector<std::string> released;  // cut or torn off and not in the box (held, fallen)
};
// Throws fiore::Error: kFileNotFound, kParseError (names the file and the field).
EmulatorState readEmulatorState(const std::string& path);
// Puts the twin where the state says (base, arm, gripper, box contents, loose flowers).
// The charge is a twin option: construct the twin with state.stateOfCharge.
void applyEmulatorState(twin::Twin& twin, const EmulatorState& state);

struct EmulatorStats {
  std::uint64_t steps = 0, goalsAccepted = 0, goalsRejected = 0, goalsSucceeded = 0,
                goalsAborted = 0, cmdVel = 0, watchdogStops = 0, images = 0;
  std::uint64_t clockMessages = 0, stateWrites = 0;
  double wallSeconds = 0;  // of the run loop
};

// Runs the node on `twin` until `stop` becomes true, `duration` elapses or ROS shuts down.
// Initialises ROS in this process (one node per process). Throws fiore::Error(kUnsupported)
// when the master cannot be reached.
EmulatorStats runEmulator(twin::Twin& twin, const EmulatorOptions& options,
                          const std::atomic<bool>& stop);

}  // namespace fiore::hardware
