// fiore_bench_twin: prints the twin's real-time factor on the default world (base and arm
// moving; without rendering and with one RGB-D pair every 0.2 s of simulated time), the cost
// per physics step, the CPU time per capture, and the renderer's frame rates at the colour and
// depth resolutions. Goals (issue #3): physics >= 100x real time; with the camera at 5 Hz
// >= 10x, i.e. a frame pair plus 48 physics steps within 20 ms; aimed at 15x of CPU time
// (13.3 ms per pair) so that an idle 2-core machine shows 10x by the wall clock. In the 5 Hz
// run each pair renders on the camera's render thread while the twin steps on (startCapture /
// finishCapture). Every figure is given as wall clock and as CPU time (process, main thread,
// render thread, llvmpipe's rasteriser threads): on a shared machine the wall-clock ones
// inflate with the load (printed), CPU time much less.
#include <time.h>
#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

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
  double threadCpu = 0, processCpu = 0, renderThreadCpu = 0;
  int frames = 0;
  // captureCpu: the render thread's CPU per pair (llvmpipe's own rasteriser threads not
  // included); captureWall: time the main thread spent starting and collecting pairs.
  double captureCpu = 0, captureWall = 0, captureCpuMax = 0;
  fiore::Pose worstColor = fiore::Pose::Identity(), worstDepth = fiore::Pose::Identity();
};

void noteFrame(Run& r, const fiore::RgbdImage& image, double cpu) {
  r.captureCpu += cpu;
  if (cpu > r.captureCpuMax) {
    r.captureCpuMax = cpu;
    r.worstColor = image.X_Map_ColorOptical;
    r.worstDepth = image.X_Map_DepthOptical;
  }
}

Run simulate(fiore::twin::Twin& twin, fiore::twin::TwinCamera* cam, double simSeconds) {
  const auto home = twin.armPositions();
  const int steps = static_cast<int>(std::lround(simSeconds / twin.options().timeStep));
  const int frameEvery = static_cast<int>(std::lround(0.2 / twin.options().timeStep));
  Run r;
  fiore::RgbdImage image;
  double renderCpu0 = 0;
  const double render0 = cam ? cam->renderThreadCpuSeconds() : 0.0;
  const auto t0 = Clock::now();
  const double c0 = cpuSeconds(CLOCK_THREAD_CPUTIME_ID), p0 = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
  for (int n = 0; n < steps; ++n) {
    if (n % 24 == 0) command(twin, home, twin.time());  // 10 Hz command rate
    twin.step();
    if (cam && n % frameEvery == 0) {
      // Collect the previous pair (rendered on the camera's thread while the twin stepped),
      // then start the next one from the current state.
      const auto w0 = Clock::now();
      if (cam->captureInFlight()) {
        cam->finishCapture(image);
        noteFrame(r, image, cam->renderThreadCpuSeconds() - renderCpu0);
      }
      renderCpu0 = cam->renderThreadCpuSeconds();
      cam->startCapture();
      r.captureWall += secondsSince(w0);
      ++r.frames;
    }
  }
  if (cam && cam->captureInFlight()) {
    const auto w0 = Clock::now();
    cam->finishCapture(image);
    noteFrame(r, image, cam->renderThreadCpuSeconds() - renderCpu0);
    r.captureWall += secondsSince(w0);
  }
  if (cam) r.renderThreadCpu = cam->renderThreadCpuSeconds() - render0;
  r.wall = secondsSince(t0);
  r.threadCpu = cpuSeconds(CLOCK_THREAD_CPUTIME_ID) - c0;
  r.processCpu = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID) - p0;
  r.sim = steps * twin.options().timeStep;
  return r;
}

double loadAverage() {
  double l = -1;
  if (FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &l) != 1) l = -1;
    std::fclose(f);
  }
  return l;
}

const char* verdict(bool ok) {
  return ok ? "met" : "NOT met";
}

}  // namespace

// `fiore_bench_twin --physics-only [seconds]`: only the physics run (for `perf record`).
int main(int argc, char** argv) {
  using namespace fiore;
  const bool physicsOnly = argc > 1 && std::string(argv[1]) == "--physics-only";
  const double physicsSeconds = physicsOnly && argc > 2 ? std::atof(argv[2]) : 20.0;
  if (!(physicsSeconds > 0)) {
    std::fprintf(stderr, "usage: fiore_bench_twin [--physics-only [seconds > 0]]\n");
    return 2;
  }
  const auto robot = robots::loadRobotDescription();
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("fiore_bench_twin_world_" + std::to_string(::getpid())))
                              .string();
  // The scratch world goes on every way out (an exception thrown while writing or loading
  // it included); loadWorld keeps no reference to its files.
  struct RemoveDir {
    std::string path;
    ~RemoveDir() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  } scratch{dir};
  auto t0 = Clock::now();
  worlds::writeWorld(worlds::generateWorld(worlds::defaultSpec()), dir);
  const worlds::LoadedWorld world = worlds::loadWorld(dir);
  std::filesystem::remove_all(dir);
  const double genLoad = secondsSince(t0);
  t0 = Clock::now();
  twin::Twin twin(robot, world);
  const double build = secondsSince(t0);
  const auto summary = worlds::summarize(world.data);
  std::printf("fiore_bench_twin: default world '%s': %d plants, %d flowers, %zu triangles\n",
              summary.name.c_str(), summary.plants, summary.flowers, summary.triangles);
  std::printf(
      "  machine: %ld cores, load average %.1f at start (wall-clock figures inflate "
      "with it)\n",
      ::sysconf(_SC_NPROCESSORS_ONLN), loadAverage());
  std::printf("  world generate+write+load   %8.3f s\n", genLoad);
  std::printf("  twin build (Bullet bodies)  %8.3f s\n", build);

  const Run warm = simulate(twin, nullptr, 1.0);
  (void)warm;
  const Run phys = simulate(twin, nullptr, physicsSeconds);
  const double physRtf = phys.sim / phys.wall, physCpuRtf = phys.sim / phys.threadCpu;
  std::printf("  physics only, arm + base moving:\n");
  std::printf("    wall clock                %8.1f x real time  (%.1f us per 1/240 s step)\n",
              physRtf, 1e6 * phys.wall / (phys.sim * 240.0));
  std::printf("    CPU time                  %8.1f x real time  (%.1f us CPU per step)\n",
              physCpuRtf, 1e6 * phys.threadCpu / (phys.sim * 240.0));
  if (physicsOnly) return 0;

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
  const double camRtf = withCam.sim / withCam.wall, camCpuRtf = withCam.sim / withCam.processCpu;
  const double capCpu = 1e3 * withCam.captureCpu / withCam.frames;
  const double pairCpu = 1e3 * withCam.processCpu / withCam.frames;
  std::printf(
      "  physics + RGB-D pair every 0.2 s of sim time (%d pairs, colour %dx%d + depth "
      "%dx%d):\n",
      withCam.frames, robot.camera.color.width, robot.camera.color.height, robot.camera.depth.width,
      robot.camera.depth.height);
  std::printf(
      "    wall clock                %8.1f x real time  (main thread waits %.1f ms per pair: "
      "rendered on the camera's thread while physics steps)\n",
      camRtf, 1e3 * withCam.captureWall / withCam.frames);
  std::printf(
      "    CPU time                  %8.1f x real time  (process CPU, all threads; main "
      "thread %.1f x, render thread %.1f x, llvmpipe's rasteriser threads %.1f x)\n",
      camCpuRtf, withCam.sim / withCam.threadCpu, withCam.sim / withCam.renderThreadCpu,
      withCam.sim /
          std::max(1e-9, withCam.processCpu - withCam.threadCpu - withCam.renderThreadCpu));
  std::printf(
      "    CPU per pair              %8.1f ms process CPU with its 48 physics steps; render "
      "thread %.1f ms mean, %.1f ms max\n",
      1e3 * withCam.processCpu / withCam.frames, capCpu, 1e3 * withCam.captureCpuMax);

  // Renderer alone, from the robot's camera at home and from the run's most expensive view
  // (looking down the aisle: most of the greenhouse in view), at each stream's resolution.
  twin::render::Frame f;
  const auto& camp = robot.camera;
  struct Case {
    const char* what;
    bool color, ids;
  };
  for (int view = 0; view < 2; ++view) {
    std::printf("  renderer alone, %s:\n", view == 0 ? "robot's camera at the end of the run"
                                                     : "the run's most expensive view");
    for (const Case& c :
         {Case{"colour (RGB, as capture)", true, false}, Case{"colour + instance ids", true, true},
          Case{"depth (float + noise model)", false, false}}) {
      const CameraIntrinsics K = c.color ? cam.colorIntrinsics() : cam.depthIntrinsics();
      const Pose X = view == 0 ? (c.color ? twin.X_Map_ColorOptical() : twin.X_Map_DepthOptical())
                               : (c.color ? withCam.worstColor : withCam.worstDepth);
      const int n = c.color ? 30 : 60;
      const double farClip = c.color ? camp.colorFar : camp.depthMaxRange + 1.0;
      cam.renderView(X, K, 0.05, farClip, f, c.color, !c.color, c.ids, !c.color);
      t0 = Clock::now();
      const double p0 = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID),
                   m0 = cpuSeconds(CLOCK_THREAD_CPUTIME_ID);
      for (int i = 0; i < n; ++i)
        cam.renderView(X, K, 0.05, farClip, f, c.color, !c.color, c.ids, !c.color);
      const double dt = secondsSince(t0), dc = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID) - p0,
                   dm = cpuSeconds(CLOCK_THREAD_CPUTIME_ID) - m0;
      std::printf(
          "    %-28s %4dx%-4d %7.1f frames/s wall, %6.1f ms CPU per frame (%.1f ms main "
          "thread)\n",
          c.what, K.width, K.height, n / dt, 1e3 * dc / n, 1e3 * dm / n);
    }
  }
  {
    // Level of detail against full detail on the most expensive view, interleaved so that the
    // machine's load affects both alike.
    twin::CameraOptions exactOptions = co;
    exactOptions.levelOfDetail = false;
    twin::TwinCamera exact(twin, nullptr, exactOptions);
    const CameraIntrinsics K = cam.colorIntrinsics();
    twin::render::Frame a, b;
    exact.renderView(withCam.worstColor, K, 0.05, camp.colorFar, b, true, false, false, false);
    cam.renderView(withCam.worstColor, K, 0.05, camp.colorFar, a, true, false, false, false);
    double lodCpu = 0, exactCpu = 0;
    for (int i = 0; i < 20; ++i) {
      double c0 = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
      cam.renderView(withCam.worstColor, K, 0.05, camp.colorFar, a, true, false, false, false);
      double c1 = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
      exact.renderView(withCam.worstColor, K, 0.05, camp.colorFar, b, true, false, false, false);
      double c2 = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
      lodCpu += c1 - c0;
      exactCpu += c2 - c1;
    }
    std::size_t differ = 0;
    for (std::size_t i = 0; i + 2 < a.rgb.size(); i += 3)
      differ +=
          a.rgb[i] != b.rgb[i] || a.rgb[i + 1] != b.rgb[i + 1] || a.rgb[i + 2] != b.rgb[i + 2];
    std::printf(
        "    level of detail, worst colour view: %.1f ms CPU with, %.1f ms at full detail "
        "(%.2f %% of the pixels differ)\n",
        1e3 * lodCpu / 20, 1e3 * exactCpu / 20, 100.0 * differ / (a.rgb.size() / 3));
  }
  RgbdImage image;
  cam.capture(image);
  t0 = Clock::now();
  const double pc0 = cpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
  for (int i = 0; i < 20; ++i)
    cam.capture(image);
  std::printf("    capture() pair, home pose %8.1f ms wall, %.1f ms CPU\n",
              1e3 * secondsSince(t0) / 20, 1e3 * (cpuSeconds(CLOCK_PROCESS_CPUTIME_ID) - pc0) / 20);
  std::printf("  robot contacts recorded: %zu pairs\n", twin.contacts().size());
  const double rtfGoal = 100.0, camGoal = 10.0, capGoal = 13.3;
  std::printf("  goals: physics >= %.0fx real time: %s by wall clock, %s by CPU time\n", rtfGoal,
              verdict(physRtf >= rtfGoal), verdict(physCpuRtf >= rtfGoal));
  std::printf("         with the 5 Hz camera >= %.0fx: %s by wall clock, %s by CPU time\n", camGoal,
              verdict(camRtf >= camGoal), verdict(camCpuRtf >= camGoal));
  std::printf(
      "         15x by CPU time for margin (<= %.1f ms process CPU per pair with its 48 "
      "steps): %s\n",
      capGoal, verdict(pairCpu <= capGoal));
  std::printf("  load average at the end: %.1f\n", loadAverage());
  return 0;
}
