// fiore_bench_base: Voronoi roadmap build and query times on the default world and on a
// generated 50 m x 20 m greenhouse at 5 cm, plus our exact EDT against OpenCV's
// cv::distanceTransform (DIST_L2, precise mask, with nearest-pixel labels) on the same raster.
// Prints median and p95 over repeated runs. Goal: query under 1 ms.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "planner/base/roadmap_png.hpp"
#include "planner/base/stops.hpp"
#include "planner/base/time_law.hpp"
#include "planner/base/voronoi_roadmap.hpp"
#include "worlds/world.hpp"

using namespace fiore;
using namespace fiore::planner;
using Clock = std::chrono::steady_clock;

namespace {

struct Stats {
  double median = 0, p95 = 0, max = 0;
};

Stats stats(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  Stats s;
  if (v.empty()) return s;
  s.median = v[v.size() / 2];
  s.p95 = v[std::min(v.size() - 1, static_cast<std::size_t>(0.95 * v.size()))];
  s.max = v.back();
  return s;
}

template <typename F>
double timeMs(F&& f) {
  const auto t0 = Clock::now();
  f();
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Thread CPU time of f (ms): next to the wall time it tells preemption from work.
template <typename F>
double cpuMs(F&& f) {
  timespec t0{}, t1{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0);
  f();
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t1);
  return (t1.tv_sec - t0.tv_sec) * 1e3 + (t1.tv_nsec - t0.tv_nsec) * 1e-6;
}

worlds::GreenhouseSpec bigSpec() {
  worlds::GreenhouseSpec s = worlds::defaultSpec();
  s.name = "greenhouse_50x20";
  s.beds.count = 8;
  s.beds.segments = 2;
  s.beds.plantsPerBed = 44;  // bed length 22 m
  s.beds.crossAisleWidth = 1.5;
  s.walls.sideMargin = 1.8;  // 2 x 1.8 + 8 x 0.3 + 7 x 2.0 = 20 m
  s.walls.frontMargin = 2.5;
  s.walls.backMargin = 2.0;  // 2.5 + 2 x 22 + 1.5 + 2.0 = 50 m
  s.flowers.perPlant = {1, 2};
  return s;
}

void run(const std::string& label, const worlds::WorldData& world, int builds, int queries,
         const std::string& png) {
  const auto& map = world.floorMap;
  std::printf("\n== %s: %.1f m x %.1f m, %zu obstacles, %zu plants\n", label.c_str(),
              map.boundsMax.x() - map.boundsMin.x(), map.boundsMax.y() - map.boundsMin.y(),
              map.obstacles.size(), world.truth.plants.size());
  std::vector<double> tb, tg, tcv, tcvl;
  std::unique_ptr<VoronoiRoadmap> rm;
  for (int k = 0; k < builds; ++k) {
    tg.push_back(timeMs([&] { ClearanceGrid g(map); }));
    tb.push_back(timeMs([&] { rm = std::make_unique<VoronoiRoadmap>(map); }));
  }
  const ClearanceGrid& g = rm->grid();
  cv::Mat free(g.height(), g.width(), CV_8U);
  for (int j = 0; j < g.height(); ++j)
    for (int i = 0; i < g.width(); ++i)
      free.at<std::uint8_t>(j, i) = g.occupied(g.index(i, j)) ? 0 : 255;
  cv::Mat dist, labels;
  for (int k = 0; k < builds; ++k) {
    tcv.push_back(
        timeMs([&] { cv::distanceTransform(free, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE); }));
    tcvl.push_back(timeMs([&] {
      cv::distanceTransform(free, dist, labels, cv::DIST_L2, cv::DIST_MASK_5, cv::DIST_LABEL_PIXEL);
    }));
  }
  std::vector<float> d2;
  std::vector<std::int32_t> nearest;
  std::vector<std::uint8_t> seed(g.width() * g.height());
  for (int c = 0; c < g.width() * g.height(); ++c)
    seed[c] = g.occupied(c);
  std::vector<double> tft;
  for (int k = 0; k < builds; ++k)
    tft.push_back(
        timeMs([&] { euclideanFeatureTransform(g.width(), g.height(), seed, d2, nearest); }));
  double maxDiff = 0;
  cv::distanceTransform(free, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  for (int j = 0; j < g.height(); ++j)
    for (int i = 0; i < g.width(); ++i)
      maxDiff =
          std::max(maxDiff, std::abs(std::sqrt(double(d2[g.index(i, j)])) - dist.at<float>(j, i)));
  std::printf("grid %d x %d = %d cells at %.2f m; roadmap %zu nodes, %zu edges, %d component(s)\n",
              g.width(), g.height(), g.width() * g.height(), g.resolution(), rm->nodes().size(),
              rm->edges().size(), rm->componentCount());
  const Stats sb = stats(tb), sg = stats(tg), sf = stats(tft), sc = stats(tcv), scl = stats(tcvl);
  std::printf("build roadmap (grid + EDT + GVD + thinning + graph): median %.2f ms, p95 %.2f ms\n",
              sb.median, sb.p95);
  std::printf("  of which raster + labels + EDT: median %.2f ms\n", sg.median);
  std::printf("  fiore EDT + feature transform:  median %.2f ms\n", sf.median);
  std::printf(
      "  cv::distanceTransform L2 precise: median %.2f ms (ratio fiore/cv %.2f), "
      "max |d| diff %.3g cells\n",
      sc.median, sf.median / sc.median, maxDiff);
  std::printf("  cv::distanceTransform + labels (mask 5, approximate): median %.2f ms\n",
              scl.median);

  std::mt19937 rng(42);
  std::uniform_real_distribution<double> ux(map.boundsMin.x(), map.boundsMax.x());
  std::uniform_real_distribution<double> uy(map.boundsMin.y(), map.boundsMax.y());
  std::vector<Vec2> pts;
  while (static_cast<int>(pts.size()) < 2 * queries) {
    const Vec2 q(ux(rng), uy(rng));
    if (rm->checkPoint(q).empty()) pts.push_back(q);
  }
  std::vector<double> tq, tr, ta, ts, tqc, tnf;
  int preempted = 0;  // full plans over 1 ms wall, under 1 ms thread CPU
  int failures = 0;
  double lengthSum = 0;
  for (int k = 0; k < queries; ++k) {
    const Vec2 a = pts[2 * k], b = pts[2 * k + 1];
    try {
      PlanOptions raw;
      raw.smoothing = Smoothing::kNone;
      raw.simplifyTolerance = 0.0;
      raw.checkFootprint = false;
      tr.push_back(timeMs([&] { rm->plan(a, b, raw); }));
      BasePath p;
      double cpu = 0;
      tq.push_back(timeMs([&] { cpu = cpuMs([&] { p = rm->plan(a, b); }); }));
      tqc.push_back(cpu);
      if (tq.back() >= 1.0 && cpu < 1.0) ++preempted;
      PlanOptions nf;  // the default smoothing without the footprint checks
      nf.checkFootprint = false;
      tnf.push_back(cpuMs([&] { rm->plan(a, b, nf); }));
      lengthSum += p.length;
      PlanOptions sc2;
      sc2.smoothing = Smoothing::kShortcut;
      ts.push_back(timeMs([&] { rm->plan(a, b, sc2); }));
      const auto ra = rm->retract(a), rb = rm->retract(b);
      ta.push_back(timeMs([&] { rm->roadmapRoute(ra.anchor, rb.anchor); }));
    } catch (const Error&) {
      ++failures;  // e.g. a footprint that does not fit next to a corner
    }
  }
  const Stats q = stats(tq), r = stats(tr), a = stats(ta), s = stats(ts), qc = stats(tqc),
              nfc = stats(tnf);
  std::printf("query (%d random start/goal pairs, %d rejected, mean path %.1f m):\n", queries,
              failures, lengthSum / std::max<std::size_t>(1, tq.size()));
  std::printf(
      "  full plan, moving average + footprint check: median %.3f ms, p95 %.3f ms, max %.3f ms\n",
      q.median, q.p95, q.max);
  std::printf(
      "  full plan, thread CPU:                       median %.3f ms, p95 %.3f ms, max %.3f ms "
      "(%d of %zu over 1 ms wall, under 1 ms CPU: preempted)\n",
      qc.median, qc.p95, qc.max, preempted, tq.size());
  std::printf("  same without footprint checks, thread CPU:   median %.3f ms, p95 %.3f ms\n",
              nfc.median, nfc.p95);
  std::printf("  full plan, shortcut smoothing:               median %.3f ms, p95 %.3f ms\n",
              s.median, s.p95);
  std::printf("  retraction + A* + assembly, no smoothing:    median %.3f ms, p95 %.3f ms\n",
              r.median, r.p95);
  std::printf("  A* between anchors only:                     median %.4f ms, p95 %.4f ms\n",
              a.median, a.p95);
  std::printf("  query goal < 1 ms (full plan p95): %s wall, %s thread CPU\n",
              q.p95 < 1.0 ? "met" : "NOT met", qc.p95 < 1.0 ? "met" : "NOT met");
  std::vector<double> tstop;
  std::vector<PlantStop> stops;
  tstop.push_back(timeMs([&] { stops = plantStopPoints(*rm, world, {0.22, false}); }));
  std::printf("plant stop points: %zu in %.2f ms\n", stops.size(), tstop.front());
  {
    // Lateral acceleration at the smoothed corners: the bare thesis trapezoid against the
    // corner-limited law (BaseTrajectory, limitCorners).
    const BasePath p = rm->plan(map.X_MapDock.translation().head<2>(), pts[1]);
    TimeLawOptions bare;
    bare.limitCorners = false;
    const BaseTrajectory t0(p.points, bare), t1(p.points);
    std::printf(
        "dock -> random goal: %.2f m; thesis trapezoid %.2f s, peak corner lateral "
        "acceleration %.2f m/s^2; corner-limited %.2f s, %.2f m/s^2\n",
        p.length, t0.duration(), t0.peakLateralAcceleration(), t1.duration(),
        t1.peakLateralAcceleration());
  }
  if (!png.empty()) {
    RoadmapDrawing d;
    d.paths.push_back(rm->plan(map.X_MapDock.translation().head<2>(), pts[1]).points);
    writeRoadmapPng(*rm, png, d);
    std::printf("picture: %s\n", png.c_str());
  }
}

}  // namespace

int main(int argc, char** argv) {
  const std::string outDir = argc > 1 ? argv[1] : ".";
  const auto def = worlds::generateWorld(worlds::defaultSpec()).data;
  run("default world", def, 15, 400, outDir + "/bench_base_default.png");
  const auto big = worlds::generateWorld(bigSpec()).data;
  run("generated 50 m x 20 m greenhouse", big, 7, 400, outDir + "/bench_base_50x20.png");
  return 0;
}
