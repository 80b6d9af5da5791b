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
// The twin advances in real time (wall clock x realTimeFactor).

#include <atomic>
#include <cstdint>
#include <string>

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
  double realTimeFactor = 1.0;
  double duration = 0.0;  // s of wall time, 0 = until stopped (SIGINT/SIGTERM or `stop`)
};

struct EmulatorStats {
  std::uint64_t steps = 0, goalsAccepted = 0, goalsRejected = 0, goalsSucceeded = 0,
                goalsAborted = 0, cmdVel = 0, watchdogStops = 0, images = 0;
};

// Runs the node on `twin` until `stop` becomes true, `duration` elapses or ROS shuts down.
// Initialises ROS in this process (one node per process). Throws fiore::Error(kUnsupported)
// when the master cannot be reached.
EmulatorStats runEmulator(twin::Twin& twin, const EmulatorOptions& options,
                          const std::atomic<bool>& stop);

}  // namespace fiore::hardware
