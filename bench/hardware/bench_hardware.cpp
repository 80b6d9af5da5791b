// Round-trip overhead of the ROS 1 backend against the in-process twin, per command:
//   cutter    close command -> blade reported closed (state topic at 40 Hz)
//   base      twist command -> odometry shows the motion (odometry at 40 Hz)
//   arm       0.3 s trajectory -> action result (wall time minus the trajectory's duration)
//   query     jointState() call (cached message vs direct twin read)
// The twin is measured in its own time (simulated seconds, plus the wall cost of the call), so
// "overhead" is what ROS adds on top of the physical motion time.
// Then the whole mission (`fiore run`, the small scenario greenhouse of tests/coordinator/mission,
// seed 5, the first N plants) on the in-process twin backend and over ROS (rosmaster + the
// emulator in sim time at a real-time factor): wall time, sim time, and per pick the wall
// seconds and the simulated arm seconds, ROS minus twin.
//   fiore_bench_hardware [reps=10] [mission plants=2, 0 = skip] [real-time factor=3]
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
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

struct MissionFigures {
  bool ok = false;
  double wall = 0, sim = 0;
  int attempted = 0, harvested = 0, plantsVisited = 0;
  double armPerHarvest = 0;  // simulated s, mean
};

std::string readText(const std::filesystem::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// `fiore run` to the end; the report's figures. harvested: the referee's box on the twin, the
// emulator's box (its exit JSON) over ROS.
MissionFigures runMission(const std::vector<std::string>& argv, const std::vector<std::string>& env,
                          const std::filesystem::path& out) {
  MissionFigures m;
  const double w0 = wall();
  hardware::ChildProcess p(argv, env, out.string() + ".log");
  while (p.running())
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  m.wall = wall() - w0;
  const int st = p.exitStatus();
  const std::string text = readText(out / "report.json");
  if (!WIFEXITED(st) || WEXITSTATUS(st) != 0 || text.empty()) {
    std::fprintf(stderr, "mission failed (%s.log):\n%s\n", out.string().c_str(),
                 readText(out.string() + ".log").c_str());
    return m;
  }
  const auto r = nlohmann::json::parse(text);
  m.ok = r.value("status", "") == "finished";
  m.sim = r.value("sim_seconds", 0.0);
  m.attempted = r["robot"].value("attempted", 0);
  m.harvested = r["harvested"].is_number() ? r["harvested"].get<int>() : -1;
  m.plantsVisited = r["plants"].value("visited", 0);
  const auto& arm = r["time_per_harvested_flower"]["arm"];
  m.armPerHarvest = arm.value("mean", 0.0);
  return m;
}

int boxOf(const std::filesystem::path& emulatorLog) {
  std::istringstream in(readText(emulatorLog));
  int n = -1;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] != '{') continue;
    try {
      const auto j = nlohmann::json::parse(line);
      if (j.contains("in_box")) n = static_cast<int>(j["in_box"].size());
    } catch (const nlohmann::json::exception&) {
    }
  }
  return n;
}

void printMission(const char* name, const MissionFigures& m) {
  std::printf(
      "%-5s %s  wall %6.1f s  sim %6.1f s (x%.2f)  plants %d  picks %d  in box %d  wall/pick "
      "%5.1f s  arm/harvested %5.2f s sim\n",
      name, m.ok ? "finished" : "FAILED  ", m.wall, m.sim, m.wall > 0 ? m.sim / m.wall : 0.0,
      m.plantsVisited, m.attempted, m.harvested, m.attempted > 0 ? m.wall / m.attempted : 0.0,
      m.armPerHarvest);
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
  emu.stop(5.0);

  // ---- the whole mission
  const int plants = argc > 2 ? std::max(0, std::atoi(argv[2])) : 2;
  const double rtf = argc > 3 ? std::atof(argv[3]) : 3.0;
  int rc = 0;
  if (plants > 0) {
    const std::string mworld = (dir / "mission_world").string();
    worlds::writeWorld(worlds::generateWorld(worlds::parseSpecFile(FIORE_MISSION_WORLD_SPEC)),
                       mworld);
    const std::vector<std::string> common = {
        "--world", mworld, "--seed", "5", "--quiet", "--max-plants", std::to_string(plants)};
    auto cmd = [&](const std::string& backend, const std::filesystem::path& out) {
      std::vector<std::string> a = {FIORE_BIN, "run", "--backend", backend, "--out", out.string()};
      a.insert(a.end(), common.begin(), common.end());
      return a;
    };
    const MissionFigures twinM = runMission(cmd("twin", dir / "twin"), {}, dir / "twin");
    hardware::RosMaster m2((dir / "master2.log").string());
    const std::vector<std::string> env = {"ROS_MASTER_URI=" + m2.uri(), "ROS_IP=127.0.0.1",
                                          "ROS_HOME=" + dir.string()};
    const auto emuLog = dir / "mission_emulator.log";
    hardware::ChildProcess e2({FIORE_BIN, "twin", "ros-emulate", "--world", mworld, "--out",
                               (dir / "emu2").string(), "--master", m2.uri(), "--seed", "5",
                               "--sim-time", "--real-time-factor", std::to_string(rtf)},
                              env, emuLog.string());
    while (readText(emuLog).find("ros emulator: serving") == std::string::npos && e2.running())
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    MissionFigures rosM = runMission(cmd("ros", dir / "ros"), env, dir / "ros");
    e2.stop(10.0);
    rosM.harvested = boxOf(emuLog);
    std::printf("\nwhole mission, %d plants of %s, seed 5 (ros: emulator in sim time x%.1f)\n",
                plants, FIORE_MISSION_WORLD_SPEC, rtf);
    printMission("twin", twinM);
    printMission("ros", rosM);
    if (twinM.attempted > 0 && rosM.attempted > 0)
      std::printf(
          "ros overhead: wall %+.1f s (x%.2f); per pick %+.1f s wall, %+.2f s simulated arm "
          "time per harvested flower\n",
          rosM.wall - twinM.wall, rosM.wall / twinM.wall,
          rosM.wall / rosM.attempted - twinM.wall / twinM.attempted,
          rosM.armPerHarvest - twinM.armPerHarvest);
    rc = twinM.ok && rosM.ok ? 0 : 1;
  }
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  return rc;
}
