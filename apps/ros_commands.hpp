#pragma once
// `fiore twin ros-emulate`: the twin behind a ROS 1 node that serves the topics, actions and
// frames of a live robot (hardware/ros_emulator). Parsing lives in main.cpp.
#include <cstdint>
#include <string>

namespace fiore::apps {

struct TwinRosEmulateOptions {
  std::string worldDir;     // generated world directory
  bool useDefault = false;  // the embedded default world (generated into outDir/world)
  bool small = false;       // one bed of three plants (generated into outDir/world)
  std::string config;       // RosConfig JSON (hardware/ros/config); "" = built-in defaults
  std::string masterUri;    // "" = ROS_MASTER_URI
  std::string outDir = "out/ros-emulate";
  std::uint64_t seed = 1;
  double duration = 0;  // s, 0 = until SIGINT/SIGTERM
  double cameraRate = 5;
  std::string depthEncoding = "32FC1";  // or 16UC1
  double realTimeFactor = 1;            // with simTime, <= 0: as fast as the twin steps
  double cmdVelTimeout = 0.25;
  bool simTime = false;   // /clock from the twin, /use_sim_time set (docs/HARDWARE.md)
  std::string statePath;  // "" = none; else written continuously, restored when it exists
};
// Runs until stopped; prints the emulator's counters and the twin's outcome (flowers in the box,
// true base pose, every flower's status) as one JSON line. Exit codes as the README says;
// the ROS master unreachable is kUnsupported.
int twinRosEmulate(const TwinRosEmulateOptions& options);

}  // namespace fiore::apps
