// Round-trip overhead of the ROS 1 backend against the in-process twin, per command:
//   cutter    close command -> blade reported closed (state topic at 40 Hz)
//   base      twist command -> odometry shows the motion (odometry at 40 Hz)
//   arm       0.3 s trajectory -> action result (wall time minus the trajectory's duration)
//   query     jointState() call (cached message vs direct twin read)
// The twin is measured in its own time (simulated seconds, plus the wall cost of the call), so
// "overhead" is what ROS adds on top of the physical motion time.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <thread>
#include <vector>

#include "core/srdf.hpp"
#include "hardware/ros/ros_robot.hpp"
#include "hardware/ros_emulator/launch.hpp"
#include "robots/robot_description.hpp"
#include "twin/twin.hpp"
#include "twin/twin_robot.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

using namespace fiore;

namespace {

double wall() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

struct Figures {
  std::vector<double> cutter, base, arm, query;
};

// Time until `done` holds, polling through the robot's own clock.
template <class F>
double until(RobotInterface& r, F done, double timeout, bool simulated) {
  const double w0 = wall(), t0 = r.clock().now();
  while (!done()) {
    r.clock().sleep(simulated ? 1.0 / 240.0 : 0.001);
    if ((simulated ? r.clock().now() - t0 : wall() - w0) > timeout) return NAN;
  }
  return simulated ? r.clock().now() - t0 : wall() - w0;
}

Figures measure(RobotInterface& r, bool sim, int reps) {
  Figures f;
  for (int k = 0; k < reps; ++k) {
    r.cutter().close();
    f.cutter.push_back(until(
        r, [&] { return r.cutter().closed(); }, 3, sim));
    r.cutter().open();
    until(
        r, [&] { return !r.cutter().closed(); }, 3, sim);

    const double x0 = r.base().odometry().pose.x;
    r.base().commandTwist({0.1, 0, 0});
    f.base.push_back(until(
        r, [&] { return r.base().odometry().pose.x > x0 + 1e-4; }, 3, sim));
    r.base().stop();
    r.clock().sleep(0.3);

    JointState s = r.arm().jointState();
    JointTrajectory t;
    t.jointNames = r.arm().jointNames();
    std::vector<double> q(6);
    for (std::size_t i = 0; i < 6; ++i)
      for (std::size_t j = 0; j < s.names.size(); ++j)
        if (s.names[j] == t.jointNames[i]) q[i] = s.positions[j];
    q[0] += (k % 2 ? -0.05 : 0.05);
    t.points.push_back({q, std::vector<double>(6, 0.0), {}, 0.3});
    r.arm().executeTrajectory(t);
    f.arm.push_back(until(
                        r, [&] { return !r.arm().trajectoryActive(); }, 5, sim) -
                    0.3);

    const double w0 = wall();
    for (int i = 0; i < 100; ++i)
      (void)r.arm().jointState();
    f.query.push_back((wall() - w0) / 100.0);
  }
  return f;
}

void print(const char* name, const Figures& f) {
  std::printf("%-6s cutter %7.1f ms  base %7.1f ms  arm-overrun %7.1f ms  jointState() %7.2f us\n",
              name, 1e3 * median(f.cutter), 1e3 * median(f.base), 1e3 * median(f.arm),
              1e6 * median(f.query));
}

}  // namespace

int main(int argc, char** argv) {
  const int reps = argc > 1 ? std::max(1, std::atoi(argv[1])) : 10;
  const auto dir =
      std::filesystem::temp_directory_path() / ("fiore_bench_hw_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const robots::RobotDescription robot = robots::loadRobotDescription();

  // In-process twin on the same small world the emulator serves.
  worlds::GreenhouseSpec spec = worlds::defaultSpec();
  spec.name = "ros_small";
  spec.beds.count = 1;
  spec.beds.segments = 1;
  spec.beds.plantsPerBed = 3;
  spec.obstacles.clear();
  spec.dock.aisle = 0;
  worlds::writeWorld(worlds::generateWorld(spec), (dir / "world").string());
  const worlds::LoadedWorld world = worlds::loadWorld((dir / "world").string());
  Figures twinF;
  {
    twin::Twin tw(robot, world);
    const std::vector<int> idx(robot.armJointIndices.begin(), robot.armJointIndices.end());
    tw.setArmPositions(namedStatePositions(robot.model, robot.srdf, "home", idx));
    twin::TwinRobot tr(tw);
    twinF = measure(tr, true, reps);
  }

  hardware::RosMaster master((dir / "master.log").string());
  hardware::ChildProcess emu(
      {FIORE_BIN, "twin", "ros-emulate", "--small", "--out", (dir / "emu").string(), "--master",
       master.uri(), "--camera-rate", "1"},
      {"ROS_MASTER_URI=" + master.uri(), "ROS_HOME=" + dir.string()},
      (dir / "emulator.log").string());
  hardware::RosConfig c;
  c.masterUri = master.uri();
  Figures rosF;
  {
    hardware::RosRobot rr(robot, c);
    rr.waitForState(60);
    rosF = measure(rr, false, reps);
  }
  std::printf("round trip per command (median of %d; twin in simulated time)\n", reps);
  print("twin", twinF);
  print("ros", rosF);
  std::printf("ros overhead: cutter %+.1f ms, base %+.1f ms, arm %+.1f ms\n",
              1e3 * (median(rosF.cutter) - median(twinF.cutter)),
              1e3 * (median(rosF.base) - median(twinF.base)),
              1e3 * (median(rosF.arm) - median(twinF.arm)));
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  return 0;
}
