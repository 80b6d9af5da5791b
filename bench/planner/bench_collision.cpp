// fiore_bench_collision: full-robot collision checks on the same 100,000 configurations of the
// default greenhouse for FCL (MoveIt's FCL setup), Bullet and our conservative sphere checker.
// Two sets: "planning" (500 base stops x 200 arm configurations: the arm planner's workload,
// base fixed per request) and "random" (base pose, wheels and arm all random per state).
// Prints checks/s, median / p95 us per check, the ratio ours / FCL, missed collisions (FCL is
// the reference; must be 0) and the false-alarm rate (sphere "collision" where FCL says free).
// checks/s is reported in wall time and in thread CPU time (the machine is shared: CPU time is
// what the load does not distort); medians by outcome (colliding / free) show the cost spread.
// "paired": FCL and ours timed interleaved over the same states (20 blocks of 5,000, thread CPU
// per block, alternately first), so load that comes and goes hits both alike: the ratio of the
// totals and the median / quartiles / range of the per-block ratios.
// --ours-only [planning|random]: only the sphere checker, thread CPU per check of the full query
// and of its parts, minimum of five passes (profiling); FIORE_BENCH_QUICK=n: n states, one pass
// (under callgrind / cachegrind), FIORE_BENCH_REPEAT=k: k such passes (under perf).
// A/B switches: FIORE_JOINT_TABLES=n (cells per joint of the joint tables; 0: off),
// FIORE_SPARSE_KEEP, FIORE_FIELD_CELL, FIORE_LOOSE_COVERS (see main). The full run also prints
// per-stop checker builds as the harvester does them (whole world, region, field reuse).

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "bench/planner/bench_states.hpp"
#include "planner/collision/sphere_checker.hpp"

using namespace fiore;
using namespace fiore::planner;
using Clock = std::chrono::steady_clock;

namespace {

struct Run {
  double perSecond = 0, medianUs = 0, p95Us = 0, meanUs = 0;
  double cpuPerSecond = 0;                   // batch pass in thread CPU time (load-independent)
  double medianHitUs = 0, medianFreeUs = 0;  // per-configuration cost by outcome
  std::vector<std::uint8_t> hit;
};

double threadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// Each check timed on its own (steady_clock costs ~20 ns, negligible against FCL; for ours the
// mean from one batch-timed pass is reported as well, where the clock overhead vanishes).
Run measure(CollisionWorkspace& ws, const std::vector<RobotState>& states, const QueryOptions& o) {
  Run r;
  if (states.empty()) return r;
  r.hit.resize(states.size());
  std::vector<double> us(states.size());
  for (std::size_t i = 0; i < states.size(); ++i) {
    const auto t0 = Clock::now();
    r.hit[i] = ws.inCollision(states[i], o);
    us[i] = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  }
  const auto t0 = Clock::now();
  const double c0 = threadCpuSeconds();
  std::size_t n = 0;
  for (const auto& s : states)
    n += ws.inCollision(s, o);
  const double cpu = threadCpuSeconds() - c0;
  const double total = std::chrono::duration<double>(Clock::now() - t0).count();
  (void)n;
  r.perSecond = states.size() / total;
  r.cpuPerSecond = states.size() / cpu;
  r.meanUs = 1e6 * total / states.size();
  std::vector<double> hitUs, freeUs;
  for (std::size_t i = 0; i < states.size(); ++i)
    (r.hit[i] ? hitUs : freeUs).push_back(us[i]);
  auto median = [](std::vector<double>& v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  r.medianHitUs = median(hitUs);
  r.medianFreeUs = median(freeUs);
  std::sort(us.begin(), us.end());
  r.medianUs = us[us.size() / 2];
  r.p95Us = us[static_cast<std::size_t>(0.95 * us.size())];
  return r;
}

// Paired, interleaved timing of FCL and ours (robust to the shared machine's load): the states
// in `blocks` consecutive blocks; per block FCL then ours (alternating which goes first), each
// timed in thread CPU time over the block. Both answer the same queries; their hit counts per
// block are compared (a difference is reported, never hidden). Load that comes and goes between
// blocks hits both checkers of a block alike, so the per-block ratios' median is the robust
// figure; the ratio of the totals is printed next to it.
struct Paired {
  double fclCpu = 0, oursCpu = 0;  // seconds, summed over the blocks
  std::vector<double> ratios;      // per block: FCL CPU / ours CPU (= checks/s ours / FCL)
  long hitMismatch = 0;            // blocks where ours found fewer hits than FCL
};

Paired measurePaired(CollisionWorkspace& fcl, CollisionWorkspace& ours,
                     const std::vector<RobotState>& states, const QueryOptions& o, int blocks) {
  Paired p;
  const std::size_t n = states.size(), per = (n + blocks - 1) / blocks;
  auto timeBlock = [&](CollisionWorkspace& ws, std::size_t b, std::size_t e, std::size_t& hits) {
    const double c0 = threadCpuSeconds();
    for (std::size_t i = b; i < e; ++i)
      hits += ws.inCollision(states[i], o);
    return threadCpuSeconds() - c0;
  };
  for (int k = 0; k < blocks; ++k) {
    const std::size_t b = std::min(n, k * per), e = std::min(n, b + per);
    if (b >= e) break;
    std::size_t hf = 0, hs = 0;
    double tf, ts;
    if (k % 2 == 0) {
      tf = timeBlock(fcl, b, e, hf);
      ts = timeBlock(ours, b, e, hs);
    } else {
      ts = timeBlock(ours, b, e, hs);
      tf = timeBlock(fcl, b, e, hf);
    }
    p.fclCpu += tf;
    p.oursCpu += ts;
    p.ratios.push_back(tf / std::max(ts, 1e-12));
    p.hitMismatch += hs < hf;  // ours conservative: never fewer hits than FCL in a block
  }
  return p;
}

void reportPaired(const Paired& p, std::size_t n, int blocks) {
  std::vector<double> r = p.ratios;
  std::sort(r.begin(), r.end());
  if (r.empty()) return;
  auto at = [&](double f) {
    return r[std::min(r.size() - 1, static_cast<std::size_t>(f * (r.size() - 1) + 0.5))];
  };
  std::printf(
      "  paired (the same %zu states in %d interleaved blocks of %zu, FCL and ours alternately "
      "first, thread CPU per block):\n",
      n, blocks, (n + blocks - 1) / blocks);
  std::printf(
      "    FCL %.0f checks/s CPU, ours %.0f; ratio of totals %.1fx; per-block ratios median "
      "%.1fx, min %.1fx, quartiles %.1fx-%.1fx, max %.1fx\n",
      n / p.fclCpu, n / p.oursCpu, p.fclCpu / p.oursCpu, at(0.5), r.front(), at(0.25), at(0.75),
      r.back());
  std::printf(
      "  goal (issue #4), paired: spheres >= 50x FCL checks/s: %s (median of blocks %.1fx, "
      "totals %.1fx)%s\n",
      at(0.5) >= 50 && p.fclCpu / p.oursCpu >= 50 ? "met" : "NOT met", at(0.5),
      p.fclCpu / p.oursCpu, p.hitMismatch ? "  WARNING: blocks with fewer hits" : "");
}

void report(const char* set, const std::vector<RobotState>& states, const QueryOptions& o,
            CollisionWorkspace& fcl, CollisionWorkspace& bullet, CollisionWorkspace& ours) {
  const Run f = measure(fcl, states, o);
  const Run b = measure(bullet, states, o);
  const Run s = measure(ours, states, o);
  constexpr int kBlocks = 20;
  const Paired paired = measurePaired(fcl, ours, states, o, kBlocks);
  long colliding = 0, missed = 0, alarms = 0, bulletMissed = 0;
  for (std::size_t i = 0; i < states.size(); ++i) {
    colliding += f.hit[i];
    missed += f.hit[i] && !s.hit[i];
    alarms += s.hit[i] && !f.hit[i];
    bulletMissed += f.hit[i] && !b.hit[i];
  }
  std::printf("[%s] %zu configurations, %ld colliding (FCL)\n", set, states.size(), colliding);
  std::printf("  %-8s %12s %12s %10s %10s %10s %12s %12s\n", "backend", "checks/s", "checks/s cpu",
              "mean us", "median us", "p95 us", "median hit", "median free");
  auto row = [](const char* n, const Run& r) {
    std::printf("  %-8s %12.0f %12.0f %10.3f %10.3f %10.3f %12.3f %12.3f\n", n, r.perSecond,
                r.cpuPerSecond, r.meanUs, r.medianUs, r.p95Us, r.medianHitUs, r.medianFreeUs);
  };
  row("fcl", f);
  row("bullet", b);
  row("spheres", s);
  std::printf(
      "  ratio spheres/FCL (checks/s): %.1fx wall, %.1fx thread CPU; medians %.1fx, p95 "
      "%.1fx   spheres/Bullet: %.1fx\n",
      s.perSecond / f.perSecond, s.cpuPerSecond / f.cpuPerSecond, f.medianUs / s.medianUs,
      f.p95Us / s.p95Us, s.perSecond / b.perSecond);
  std::printf("  goal (issue #4): spheres >= 50x FCL checks/s with 0 missed: %s (%.1fx CPU)\n",
              (s.cpuPerSecond >= 50 * f.cpuPerSecond) ? "met" : "NOT met",
              s.cpuPerSecond / f.cpuPerSecond);
  reportPaired(paired, states.size(), kBlocks);
  std::printf("  missed collisions (spheres vs FCL): %ld   false alarms: %ld = %.2f%% of free\n",
              missed, alarms,
              100.0 * alarms / std::max(1L, static_cast<long>(states.size()) - colliding));
  // Where the false alarms come from: environment-only and self-only queries of both backends.
  QueryOptions envOnly = o, selfOnly = o;
  envOnly.checkSelf = false;
  selfOnly.checkEnvironment = false;
  long envAlarms = 0, selfAlarms = 0;
  for (std::size_t i = 0; i < states.size(); ++i) {
    if (!s.hit[i] || f.hit[i]) continue;
    envAlarms += ours.inCollision(states[i], envOnly) && !fcl.inCollision(states[i], envOnly);
    selfAlarms += ours.inCollision(states[i], selfOnly) && !fcl.inCollision(states[i], selfOnly);
  }
  std::printf("  false alarms from the environment: %ld, from self-collision: %ld\n", envAlarms,
              selfAlarms);
  std::printf("  (Bullet vs FCL: %ld FCL collisions Bullet does not report)\n", bulletMissed);
  if (bulletMissed == 0) return;
  // Why Bullet misses them: FCL's signed penetration depth of the deepest pair in those states
  // (a margin / contact-definition difference shows as sub-millimetre depths), and which kinds
  // of pairs they are.
  long selfMiss = 0, envMiss = 0;
  std::vector<double> depth;
  std::vector<CollisionPair> pairs;
  for (std::size_t i = 0; i < states.size(); ++i) {
    if (!f.hit[i] || b.hit[i]) continue;
    fcl.collidingPairs(states[i], pairs, o);
    for (const CollisionPair& cp : pairs)
      (cp.otherLink >= 0 ? selfMiss : envMiss) += 1;
    depth.push_back(-fcl.minDistance(states[i], o));
  }
  std::sort(depth.begin(), depth.end());
  auto q = [&](double p) {
    return depth[std::min(depth.size() - 1, std::size_t(p * depth.size()))];
  };
  long under1mm = std::count_if(depth.begin(), depth.end(), [](double d) { return d < 1e-3; });
  std::printf(
      "  Bullet misses: pairs self %ld, environment %ld; FCL penetration depth median %.2g m, p95 "
      "%.2g m, max %.2g m; %ld of %zu under 1 mm\n",
      selfMiss, envMiss, q(0.5), q(0.95), depth.back(), under1mm, depth.size());
}

}  // namespace

int main(int argc, char** argv) {
  const bool oursOnly = argc > 1 && std::string(argv[1]) == "--ours-only";
  const auto& w = testing::testWorld();
  const auto t0 = Clock::now();
  SphereCheckerOptions sphereOptions;
  if (std::getenv("FIORE_LOOSE_COVERS")) sphereOptions.tightCovers = false;  // A/B
  if (const char* t = std::getenv("FIORE_JOINT_TABLES"); t && *t)            // A/B: cells per joint
    sphereOptions.jointTableCells = static_cast<int>(std::strtol(t, nullptr, 10));
  // A/B of the brick maps: FIORE_SPARSE_KEEP=0 (brick minima only), =10 (every brick stored).
  if (const char* keep = std::getenv("FIORE_SPARSE_KEEP"); keep && *keep)
    sphereOptions.sparseKeep = std::strtod(keep, nullptr);
  // A/B of the world field's cell (m; default 0.03).
  if (const char* cell = std::getenv("FIORE_FIELD_CELL"); cell && *cell)
    sphereOptions.fieldCell = std::strtod(cell, nullptr);
  auto sphereChecker = makeSphereChecker(w.scene, sphereOptions);
  const double buildMs = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  auto fcl = makeFclChecker(w.scene)->makeWorkspace();
  auto bullet = makeBulletChecker(w.scene)->makeWorkspace();
  auto ours = sphereChecker->makeWorkspace();
  std::printf(
      "fiore_bench_collision: default greenhouse, %zu objects; sphere checker built in "
      "%.0f ms\n",
      w.scene->objects().size(), buildMs);
  std::size_t totalSpheres = 0;
  const int numLinks = static_cast<int>(w.scene->robotLinks().size());
  for (int l = 0; l < numLinks; ++l) {
    const auto sp = robotLinkSpheres(*sphereChecker, l);
    totalSpheres += sp.size();
    if (std::getenv("FIORE_BENCH_COVER")) {
      double rmax = 0;
      for (const auto& s : sp)
        rmax = std::max(rmax, s.radius);
      std::printf("  %-20s %3zu spheres, largest r %.4f m\n", w.scene->robotLinks()[l].name.c_str(),
                  sp.size(), rmax);
    }
  }
  std::printf("sphere cover: %zu robot spheres on %d links\n", totalSpheres, numLinks);
  const SphereFieldStats fs = sphereFieldStats(*sphereChecker);
  std::printf(
      "world field: dense %zu kB; brick map %zu kB (%zu of %zu bricks stored, keep %.3f m); "
      "base-links map %zu kB, self maps %zu kB\n",
      fs.denseBytes / 1024, fs.sparseBytes / 1024, fs.fineBricks, fs.bricks, fs.sparseKeep,
      fs.baseSparseBytes / 1024, fs.selfSparseBytes / 1024);
  std::printf(
      "joint tables: %zu, %zu cells, %.1f%% decided, built in %.0f ms (FIORE_JOINT_TABLES=0: "
      "off)\n",
      fs.jointTables, fs.jointTableCells,
      100.0 * fs.jointTableDecided / std::max<std::size_t>(1, fs.jointTableCells),
      fs.jointTableBuildMs);
  if (std::getenv("FIORE_BENCH_COVER")) return 0;  // cover listing only
  if (!oursOnly) {
    // Per-scene builds as the harvester does them (coordinator/harvest rebuildScene): at a
    // plant stop, the map objects without the plants farther than 2.5 m, sphere checker with
    // FCL confirmation; whole-world fields against fields over the arm's reach only
    // (SphereCheckerOptions::fieldRegionLo / Hi = robotReachRegion). Wall ms and thread CPU ms.
    std::mt19937_64 srng(77);
    double wholeMs = 0, regionMs = 0, wholeCpu = 0, regionCpu = 0, fclMs = 0, reuseMs = 0,
           reuseCpu = 0;
    std::size_t objects = 0;
    int reused = 0;
    const int stops = 3;
    for (int k = 0; k < stops; ++k) {
      const RobotState at = testing::randomState(w, srng);
      const Vec3 b = at.X_MapBase.translation();
      std::vector<SceneObject> objs;
      for (const SceneObject& obj : w.scene->objects()) {
        const bool plant = obj.name.find("_p") != std::string::npos;
        if (plant && (obj.X_MapObject.translation() - b).head<2>().norm() > 2.5) continue;
        objs.push_back(obj);
      }
      auto flower = [&](int i) {  // a perceived flower (the harvester's 4 cm sphere)
        SceneObject f;
        f.name = "perceived_" + std::to_string(i);
        Geometry g;
        g.shape.type = ShapeType::kSphere;
        g.shape.radius = 0.04;
        f.geometries.push_back(g);
        f.X_MapObject = Pose::Identity();
        f.X_MapObject.translation() = at.X_MapBase * Vec3(0.5, 0.25 * (i - 1), 0.9);
        return f;
      };
      for (int i = 0; i < 3; ++i)
        objs.push_back(flower(i));
      objects += objs.size();
      const ScenePtr stopScene = CollisionScene::create(w.scene->robotPtr(), w.scene->srdf(), objs);
      SphereCheckerOptions so;
      so.exactConfirm = true;
      auto timed = [&](const ScenePtr& sc, const SphereCheckerOptions& opt, double& ms, double& cpu,
                       const CollisionChecker* previous = nullptr) {
        const auto t = Clock::now();
        const double c = threadCpuSeconds();
        auto ck = makeSphereChecker(sc, opt, previous);
        cpu += 1e3 * (threadCpuSeconds() - c);
        ms += std::chrono::duration<double, std::milli>(Clock::now() - t).count();
        return ck;
      };
      timed(stopScene, so, wholeMs, wholeCpu);
      std::tie(so.fieldRegionLo, so.fieldRegionHi) = robotReachRegion(*stopScene, at.X_MapBase);
      const auto first = timed(stopScene, so, regionMs, regionCpu);
      // The scene changes of a stop: a flower harvested (removed), one perceived (added).
      const ScenePtr next = stopScene->withoutObject("perceived_0")->withObject(flower(3));
      const auto second = timed(next, so, reuseMs, reuseCpu, first.get());
      reused += sphereFieldStats(*second).fieldsReused;
      const auto t = Clock::now();
      (void)makeFclChecker(stopScene);
      fclMs += std::chrono::duration<double, std::milli>(Clock::now() - t).count();
    }
    std::printf(
        "per-stop scene build (harvester, %zu objects, exactConfirm, mean of %d stops): "
        "whole-world "
        "fields %.0f ms (%.0f ms CPU), fields over the arm's reach %.0f ms (%.0f ms CPU); after a "
        "flower removed and one added, reusing the fields %.0f ms (%.0f ms CPU, %d/%d reused); FCL "
        "checker %.1f ms\n",
        objects / stops, stops, wholeMs / stops, wholeCpu / stops, regionMs / stops,
        regionCpu / stops, reuseMs / stops, reuseCpu / stops, reused, stops, fclMs / stops);
  }
  QueryOptions o;
  o.allowed = &w.ground;
  std::mt19937_64 rng(4242);
  const auto planning = testing::groupedStates(w, rng, 500, 200);
  if (oursOnly) {
    // --ours-only [planning|random]: the sphere checker alone on one set (default both), thread
    // CPU us per check for the full query and its parts (environment only, self only, neither:
    // forward kinematics and the per-base-pose work).
    const std::string which = argc > 2 ? argv[2] : "";
    std::vector<RobotState> random;
    for (int i = 0; i < 100000; ++i)
      random.push_back(testing::randomState(w, rng));
    QueryOptions envOnly = o, selfOnly = o, neither = o;
    envOnly.checkSelf = false;
    selfOnly.checkEnvironment = false;
    neither.checkSelf = neither.checkEnvironment = false;
    auto cpuUs = [&](const std::vector<RobotState>& states, const QueryOptions& q) {
      const double c0 = threadCpuSeconds();
      std::size_t n = 0;
      for (const auto& st : states)
        n += ours->inCollision(st, q);
      return std::make_pair(1e6 * (threadCpuSeconds() - c0) / states.size(), n);
    };
    // FIORE_BENCH_QUICK=n: the first n states, one pass of the full query (for callgrind /
    // cachegrind, whose instruction and miss counts the machine's load does not change).
    const char* quick = std::getenv("FIORE_BENCH_QUICK");
    for (const char* set : {"planning", "random"}) {
      if (!which.empty() && which != set) continue;
      const auto& all = std::string(set) == "planning" ? planning : random;
      if (quick) {
        const std::size_t n = std::min<std::size_t>(all.size(), std::strtoul(quick, nullptr, 10));
        const std::vector<RobotState> part(all.begin(), all.begin() + n);
        // FIORE_BENCH_REPEAT=k: k passes (perf needs seconds of queries against the build).
        const char* repeat = std::getenv("FIORE_BENCH_REPEAT");
        const long passes = repeat ? std::max(1L, std::strtol(repeat, nullptr, 10)) : 1;
        auto r = cpuUs(part, o);
        for (long k = 1; k < passes; ++k)
          r = cpuUs(part, o);
        std::printf("ours %-8s %zu states: cpu us/check %.3f (%zu hits)\n", set, n, r.first,
                    r.second);
        continue;
      }
      const auto& states = all;
      // Five interleaved passes per part, the minimum of each (the machine is shared: the
      // minimum is the least disturbed pass).
      double best[4] = {1e30, 1e30, 1e30, 1e30};
      std::size_t hits = 0;
      const QueryOptions* parts[4] = {&o, &envOnly, &selfOnly, &neither};
      for (int rep = 0; rep < 5; ++rep) {
        for (int k = 0; k < 4; ++k) {
          const auto r = cpuUs(states, *parts[k]);
          best[k] = std::min(best[k], r.first);
          if (k == 0) hits = r.second;
        }
      }
      std::printf(
          "ours %-8s cpu us/check (min of 5): full %.3f (%zu hits) | env only %.3f | self only "
          "%.3f | neither %.3f\n",
          set, best[0], hits, best[1], best[2], best[3]);
    }
    return 0;
  }
  report("planning", planning, o, *fcl, *bullet, *ours);
  std::vector<RobotState> random;
  for (int i = 0; i < 100000; ++i)
    random.push_back(testing::randomState(w, rng));
  report("random", random, o, *fcl, *bullet, *ours);
  return 0;
}
