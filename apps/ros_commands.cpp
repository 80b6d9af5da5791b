#include "apps/ros_commands.hpp"

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>

#include "core/error.hpp"
#include "core/srdf.hpp"
#include "robots/robot_description.hpp"
#include "twin/twin.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

#ifdef FIORE_HAVE_ROS
#include "hardware/ros/ros_config.hpp"
#include "hardware/ros_emulator/emulator.hpp"
#endif

namespace fiore::apps {

#ifdef FIORE_HAVE_ROS
namespace {
std::atomic<bool> g_stop{false};
extern "C" void onSignal(int) {
  g_stop = true;
}
}  // namespace
#endif

int twinRosEmulate(const TwinRosEmulateOptions& o) {
#ifndef FIORE_HAVE_ROS
  (void)o;
  throw Error(ErrorCode::kUnsupported, "fiore twin ros-emulate", "build",
              "fiore was built without ROS 1 (scripts/setup.sh installs the packages)");
#else
  const int sources = (o.worldDir.empty() ? 0 : 1) + (o.useDefault ? 1 : 0) + (o.small ? 1 : 0);
  if (sources != 1)
    throw Error(ErrorCode::kInvalidArgument, "fiore twin ros-emulate", "--world",
                "give exactly one of --world DIR, --default, --small");
  if (o.depthEncoding != "32FC1" && o.depthEncoding != "16UC1")
    throw Error(ErrorCode::kInvalidArgument, "fiore twin ros-emulate", "--depth-encoding",
                "must be 32FC1 or 16UC1");
  hardware::EmulatorOptions eo;
  if (!o.config.empty()) eo.names = hardware::loadRosConfig(o.config);
  if (!o.masterUri.empty()) eo.names.masterUri = o.masterUri;
  eo.cameraRate = o.cameraRate;
  eo.depthEncoding = o.depthEncoding == "16UC1" ? hardware::DepthEncoding::k16UC1
                                                : hardware::DepthEncoding::k32FC1;
  eo.realTimeFactor = o.realTimeFactor;
  eo.cmdVelTimeout = o.cmdVelTimeout;
  eo.duration = o.duration;
  eo.simTime = o.simTime;
  if (!o.simTime && !(o.realTimeFactor > 0))
    throw Error(ErrorCode::kInvalidArgument, "fiore twin ros-emulate", "--real-time-factor",
                "must be > 0 in wall time (<= 0, as fast as possible, needs --sim-time)");
  eo.statePath = o.statePath;
  std::optional<hardware::EmulatorState> restored;
  if (!o.statePath.empty() && std::filesystem::exists(o.statePath)) {
    restored = hardware::readEmulatorState(o.statePath);
    eo.clockOffset = restored->time;
    eo.cutCountOffset = restored->cutCount;
  }

  const robots::RobotDescription robot = robots::loadRobotDescription();
  worlds::LoadedWorld world;
  if (!o.worldDir.empty()) {
    world = worlds::loadWorld(o.worldDir);
  } else {
    worlds::GreenhouseSpec spec = worlds::defaultSpec();
    if (o.small) {
      spec.name = "ros_small";
      spec.beds.count = 1;
      spec.beds.segments = 1;
      spec.beds.plantsPerBed = 3;
      spec.obstacles.clear();
      spec.dock.aisle = 0;
    }
    const std::string dir = (std::filesystem::path(o.outDir) / "world").string();
    worlds::writeWorld(worlds::generateWorld(spec), dir);
    world = worlds::loadWorld(dir);
  }
  twin::TwinOptions to;
  to.seed = o.seed;
  if (restored) to.battery.initialStateOfCharge = restored->stateOfCharge;
  twin::Twin tw(robot, world, to);
  const std::vector<int> idx(robot.armJointIndices.begin(), robot.armJointIndices.end());
  const Eigen::VectorXd home = namedStatePositions(robot.model, robot.srdf, "home", idx);
  tw.setArmPositions(home);
  if (restored) {
    hardware::applyEmulatorState(tw, *restored);
    std::fprintf(stderr,
                 "fiore twin ros-emulate: continuing from %s (t = %.2f s, base %.3f %.3f, %zu "
                 "flowers in the box)\n",
                 o.statePath.c_str(), restored->time, restored->base.x, restored->base.y,
                 restored->inBox.size());
  }

  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  const hardware::EmulatorStats s = hardware::runEmulator(tw, eo, g_stop);
  nlohmann::json inBox = nlohmann::json::array(), flowers = nlohmann::json::object();
  for (const auto& f : tw.flowers()) {
    flowers[f.id] = twin::toString(f.status);
    if (f.status == twin::FlowerStatus::kInBox) inBox.push_back(f.id);
  }
  const Pose2D bp = tw.basePose();
  std::cout << nlohmann::json{{"steps", s.steps},
                              {"twin_time", tw.time()},
                              {"clock", eo.clockOffset + tw.time()},
                              {"wall_seconds", s.wallSeconds},
                              {"clock_messages", s.clockMessages},
                              {"state_writes", s.stateWrites},
                              {"base_pose", {bp.x, bp.y, bp.yaw}},
                              {"in_box", inBox},
                              {"flowers", flowers},
                              {"goals_accepted", s.goalsAccepted},
                              {"goals_rejected", s.goalsRejected},
                              {"goals_succeeded", s.goalsSucceeded},
                              {"goals_aborted", s.goalsAborted},
                              {"cmd_vel", s.cmdVel},
                              {"watchdog_stops", s.watchdogStops},
                              {"images", s.images}}
                   .dump()
            << std::endl;
  return 0;
#endif
}

}  // namespace fiore::apps
