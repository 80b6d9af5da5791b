// fiore_bench_twin: prints the twin's real-time factor on the default world (base and arm
// moving; without rendering and with one RGB-D pair every 0.2 s of simulated time), the cost
// per physics step, and the renderer's frame rates at the colour and depth resolutions.
// Goals (issue): physics >= 100x real time; with the camera at 5 Hz >= 10x.
#include <time.h>
#include <unistd.h>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "robots/robot_description.hpp"
#include "twin/camera.hpp"
#include "twin/twin.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// CPU seconds of this thread / of the whole process (llvmpipe's render threads included):
// on a shared, loaded machine these stay comparable where wall-clock figures do not.
double cpuSeconds(clockid_t clock) {
  timespec ts{};
  clock_gettime(clock, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// A mission-like load: the base drives back and forth along the dock aisle (staying on its
// centreline, clear of walls and plants), the arm sweeps every joint around "home".
void command(fiore::twin::Twin& twin, const fiore::robots::Joints6& home, double t) {
  twin.commandTwist({0.4 * std::sin(0.2 * t), 0.0, 0.0});
  fiore::robots::Joints6 q = home;
  for (int k = 0; k < 6; ++k)
    q[k] += 0.3 * std::sin(0.7 * t + k);
  twin.commandArmPositions(q);
}

struct Run {
  double wall = 0, sim = 0;
  double threadCpu = 0, processCpu = 0;
  int frames = 0;
};

Run simulate(fiore::twin::Twin& twin, fiore::twin::TwinCamera* cam, double simSeconds) {
  const auto home = twin.armPositions();
  const int steps = static_cast<int>(std::lround(simSeconds / twin.options().timeStep));
  const int frameEvery = static_cast<int>(std::lround(0.2 / twin.options().timeStep));
  Run r;
  fiore::RgbdImage image;
  const auto t0 = Clock::now();
  const double c0 = cpuSeconds(CLOCK_THREAD_CPUTIME_ID), p0 = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
  for (int n = 0; n < steps; ++n) {
    if (n % 24 == 0) command(twin, home, twin.time());  // 10 Hz command rate
    twin.step();
    if (cam && n % frameEvery == 0) {
      cam->capture(image);
      ++r.frames;
    }
  }
  r.wall = secondsSince(t0);
  r.threadCpu = cpuSeconds(CLOCK_THREAD_CPUTIME_ID) - c0;
  r.processCpu = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID) - p0;
  r.sim = steps * twin.options().timeStep;
  return r;
}

}  // namespace

int main() {
  using namespace fiore;
  const auto robot = robots::loadRobotDescription();
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("fiore_bench_twin_world_" + std::to_string(::getpid())))
                              .string();
  auto t0 = Clock::now();
  worlds::writeWorld(worlds::generateWorld(worlds::defaultSpec()), dir);
  const worlds::LoadedWorld world = worlds::loadWorld(dir);
  const double genLoad = secondsSince(t0);
  t0 = Clock::now();
  twin::Twin twin(robot, world);
  const double build = secondsSince(t0);
  const auto summary = worlds::summarize(world.data);
  std::printf("fiore_bench_twin: default world '%s': %d plants, %d flowers, %zu triangles\n",
              summary.name.c_str(), summary.plants, summary.flowers, summary.triangles);
  std::printf("  world generate+write+load   %8.3f s\n", genLoad);
  std::printf("  twin build (Bullet bodies)  %8.3f s\n", build);

  const Run warm = simulate(twin, nullptr, 1.0);
  (void)warm;
  const Run phys = simulate(twin, nullptr, 20.0);
  std::printf("  physics only                %8.1f x real time  (%.1f us per 1/240 s step)\n",
              phys.sim / phys.wall, 1e6 * phys.wall / (phys.sim * 240.0));
  std::printf("    CPU time                  %8.1f x real time  (%.1f us CPU per step)\n",
              phys.sim / phys.threadCpu, 1e6 * phys.threadCpu / (phys.sim * 240.0));

  t0 = Clock::now();
  twin::CameraOptions co;
  co.instanceIds = false;  // evaluation-only output; the mission loop does not need it
  twin::TwinCamera cam(twin, nullptr, co);
  const double camBuild = secondsSince(t0);
  std::printf("  camera scene upload         %8.3f s (%d objects, %s)\n", camBuild,
              cam.renderer().objectCount(), cam.renderer().description().c_str());
  {
    RgbdImage warmup;  // llvmpipe compiles its shader variants on first use
    for (int i = 0; i < 3; ++i)
      cam.capture(warmup);
  }
  const Run withCam = simulate(twin, &cam, 10.0);
  std::printf("  physics + RGB-D at 5 Hz     %8.1f x real time  (%d frame pairs)\n",
              withCam.sim / withCam.wall, withCam.frames);
  std::printf(
      "    CPU time                  %8.1f x real time on one core (main thread %.1f x; "
      "%.1f ms process CPU per frame pair incl. physics)\n",
      withCam.sim / withCam.processCpu, withCam.sim / withCam.threadCpu,
      1e3 * withCam.processCpu / withCam.frames);

  // Renderer alone, from the robot's camera, at each stream's resolution.
  twin::render::Frame f;
  const auto& camp = robot.camera;
  for (int which = 0; which < 2; ++which) {
    const bool color = which == 0;
    const CameraIntrinsics K = color ? cam.colorIntrinsics() : cam.depthIntrinsics();
    const Pose X = color ? twin.X_Map_ColorOptical() : twin.X_Map_DepthOptical();
    const int n = color ? 40 : 80;
    t0 = Clock::now();
    for (int i = 0; i < n; ++i)
      cam.renderView(X, K, 0.05, color ? camp.colorFar : camp.depthMaxRange + 1.0, f, color, !color,
                     color, !color);
    const double dt = secondsSince(t0);
    std::printf("  render %-5s %4dx%-4d       %8.1f frames/s (%s)\n", color ? "color" : "depth",
                K.width, K.height, n / dt,
                color ? "RGB + instance ids" : "float depth + noise model");
  }
  RgbdImage image;
  cam.capture(image);
  t0 = Clock::now();
  const double pc0 = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
  for (int i = 0; i < 20; ++i)
    cam.capture(image);
  std::printf("  capture() colour+depth pair  %8.1f ms  (%.1f ms process CPU)\n",
              1e3 * secondsSince(t0) / 20, 1e3 * (cpuSeconds(CLOCK_PROCESS_CPUTIME_ID) - pc0) / 20);
  const double rtfGoal = 100.0, camGoal = 10.0;
  std::printf("  robot contacts recorded: %zu pairs\n", twin.contacts().size());
  std::printf("  goals: physics >= %.0fx: %s; with camera >= %.0fx: %s\n", rtfGoal,
              phys.sim / phys.wall >= rtfGoal ? "met" : "NOT met", camGoal,
              withCam.sim / withCam.wall >= camGoal ? "met" : "NOT met");
  return 0;
}
