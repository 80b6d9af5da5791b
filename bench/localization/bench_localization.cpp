// EKF localization on the twin: the default greenhouse, a drive down aisle 1 (between two
// beds), across the front and back up aisle 0 to the dock, with wheel slip and noise. Prints
// the error of the estimate and of odometry alone against ground truth, and the time per
// correction (541 beams) for beam strides 1, 2 and 4, all measured in this run.
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <vector>

#include "coordinator/localization/localizer.hpp"
#include "robots/robot_description.hpp"
#include "twin/twin.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

using namespace fiore;
using coordinator::between;
using coordinator::compose;
using coordinator::inverse;
using coordinator::wrapAngle;

namespace {

// CPU time of this thread: the machine may be shared, so wall time per call would include
// preemption (LocalizationUpdate::seconds is wall time).
double threadSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

struct Run {
  int stride = 1;
  std::vector<double> ms, wallMs, err, yawErr, odomErr;
  int accepted = 0;
  double distance = 0, simTime = 0, wall = 0;
};

double pct(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * (v.size() - 1))];
}

Run drive(const robots::RobotDescription& robot, const worlds::LoadedWorld& world, int stride) {
  twin::TwinOptions o;
  o.loadFlowers = false;
  o.seed = 5;
  o.base.wheelSlip = 0.05;
  o.base.wheelNoise = 0.3;
  o.base.encoderNoise = 0.05;
  twin::Twin t(robot, world, o);
  const auto& map = world.data.floorMap;
  coordinator::LocalizerOptions lo;
  lo.beamStride = stride;
  coordinator::Localizer L(map, o.laser.X_Base_Laser, lo);
  t.setBasePose({0, 0, 0});
  L.reset({0, 0, 0}, Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal());
  const Odometry o0 = t.odometry();
  L.predict(o0);
  const Pose2D mapOdom0 = compose(t.basePose(), inverse(o0.pose));
  const double y1 = map.aisles.at(1).yCenter, y0 = map.aisles.at(0).yCenter;
  const double xFar = map.aisles.at(1).xMax - 1.0, xFront = 0.8;
  const std::vector<Pose2D> wps = {
      {xFront, y0, M_PI / 2}, {xFront, y1, 0},         {xFar, y1, 0}, {xFar, y1, M_PI},
      {xFront, y1, M_PI},     {xFront, y0, -M_PI / 2}, {xFar, y0, 0}, {0.3, y0, 0}};
  Run r;
  r.stride = stride;
  const auto w0 = std::chrono::steady_clock::now();
  Pose2D prev = t.basePose();
  for (const auto& wp : wps) {
    for (int step = 0; step < 600; ++step) {
      const Pose2D e = between(L.estimate(), wp);
      if (std::hypot(e.x, e.y) < 0.03 && std::abs(e.yaw) < 0.03) break;
      t.commandTwist({std::clamp(1.5 * e.x, -0.5, 0.5), std::clamp(1.5 * e.y, -0.5, 0.5),
                      std::clamp(1.5 * e.yaw, -0.8, 0.8)});
      t.advance(0.1);
      L.predict(t.odometry());
      const LaserScan scan = t.laserScan();
      const double c0 = threadSeconds();
      const auto u = L.correct(scan);
      r.ms.push_back(1e3 * (threadSeconds() - c0));
      r.accepted += u.accepted;
      r.wallMs.push_back(1e3 * u.seconds);
      const Pose2D truth = t.basePose();
      r.distance += std::hypot(truth.x - prev.x, truth.y - prev.y);
      prev = truth;
      r.err.push_back(std::hypot(L.estimate().x - truth.x, L.estimate().y - truth.y));
      r.yawErr.push_back(std::abs(wrapAngle(L.estimate().yaw - truth.yaw)));
      const Pose2D od = compose(mapOdom0, t.odometry().pose);
      r.odomErr.push_back(std::hypot(od.x - truth.x, od.y - truth.y));
    }
  }
  r.simTime = t.time();
  r.wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  return r;
}

}  // namespace

int main() {
  const robots::RobotDescription robot = robots::loadRobotDescription();
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("fiore_bench_localization_" + std::to_string(::getpid())))
                              .string();
  worlds::writeWorld(worlds::generateWorld(worlds::defaultSpec()), dir);
  const worlds::LoadedWorld world = worlds::loadWorld(dir);
  std::filesystem::remove_all(dir);
  {
    const auto t0 = std::chrono::steady_clock::now();
    coordinator::Localizer L(world.data.floorMap, Pose(Eigen::Translation3d(0.42, 0, 0.30)));
    std::printf("likelihood field of the default world (2 cm): built in %.1f ms\n",
                1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::printf(
      "drive: dock -> aisle 1 -> back along aisle 0, slip 5 %%, wheel noise 0.3 rad/s, "
      "corrections at 10 Hz of simulated time\n");
  std::printf("%-7s %6s %8s | %9s %9s %9s | %9s %9s | %9s %9s %9s\n", "stride", "corr", "accept",
              "ekf mean", "ekf p95", "ekf max", "yaw max", "odom max", "ms mean", "ms p95",
              "ms max");
  std::printf("(ms: CPU time of correct() per scan; wall-time median in the last column)\n");
  double base = 0;
  for (const int stride : {1, 2, 4}) {
    const Run r = drive(robot, world, stride);
    double mean = 0, msMean = 0;
    for (double e : r.err)
      mean += e;
    for (double m : r.ms)
      msMean += m;
    mean /= std::max<std::size_t>(1, r.err.size());
    msMean /= std::max<std::size_t>(1, r.ms.size());
    if (stride == 1) base = msMean;
    std::printf(
        "%-7d %6zu %7.1f%% | %7.1fmm %7.1fmm %7.1fmm | %7.3fdeg %7.0fmm | %9.3f %9.3f %9.3f"
        "  (x%.2f vs stride 1; wall median %.3f)\n",
        stride, r.ms.size(), 100.0 * r.accepted / std::max<std::size_t>(1, r.ms.size()), 1e3 * mean,
        1e3 * pct(r.err, 0.95), 1e3 * pct(r.err, 1.0), pct(r.yawErr, 1.0) * 180 / M_PI,
        1e3 * pct(r.odomErr, 1.0), msMean, pct(r.ms, 0.95), pct(r.ms, 1.0), base / msMean,
        pct(r.wallMs, 0.5));
    if (stride == 1)
      std::printf("        driven %.1f m in %.1f s simulated (%.1f s wall incl. twin)\n",
                  r.distance, r.simTime, r.wall);
  }
  return 0;
}
