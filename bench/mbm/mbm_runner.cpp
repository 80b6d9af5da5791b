#include "bench/mbm/mbm_runner.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>

#include "core/error.hpp"
#include "planner/arm/arm_planner.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "planner/moveit/chain_sphere_checker.hpp"
#include "planner/moveit/moveit_io.hpp"
#include "planner/moveit/sphere_model.hpp"
#include "planner/moveit/sphere_rrt.hpp"
#include "planner/moveit/tight_sphere_checker.hpp"

#include <ompl/config.h>
#include <ompl/util/RandomNumbers.h>

namespace fiore::bench {

namespace fs = std::filesystem;
using namespace fiore::planner;
using Clock = std::chrono::steady_clock;

namespace {

// The published order of the MotionBenchMaker scenes.
const std::vector<std::string> kScenes = {
    "table_pick",     "table_under_pick", "box", "bookshelf_small",
    "bookshelf_tall", "bookshelf_thin",   "cage"};

struct Run {
  std::string scene;
  int problem = 0;
  bool valid = false;     // start and goal collision-free (FCL, exact meshes)
  bool solved = false;    // planner success AND the returned path passed the dense re-check
  bool collided = false;  // planner returned a path that collides
  PlanErrorCode code = PlanErrorCode::kPlanningFailed;
  double planTime = 0, simplifyTime = 0;  // s
  PlanProfile profile;                    // the planner's own stage times and query counts
  double cpuTime = 0;                     // s, thread CPU time of plan() (load-independent)
  double planCpu = 0;                     // s, ours: thread CPU up to the raw path (no simplify)
  double initialLength = 0, simplifiedLength = 0;
  int initialWaypoints = 0, simplifiedWaypoints = 0;
};

struct PlannerSetup {
  std::string name;  // table heading and Planner Arena name
  std::string checker;
  std::vector<Run> runs;
};

// Collision test of one joint-space segment: interior states every `res` (L2), in bisection
// order so a blocked edge is usually found after a few checks (as OMPL's motion validator).
class SegmentChecker {
 public:
  SegmentChecker(CollisionWorkspace& ws, RobotState base, std::vector<int> qIndex, QueryOptions qo)
      : ws_(ws), probe_(std::move(base)), qIndex_(std::move(qIndex)), qo_(qo) {}

  bool stateFree(const Eigen::VectorXd& q) {
    for (std::size_t i = 0; i < qIndex_.size(); ++i)
      probe_.q[qIndex_[i]] = q[static_cast<Eigen::Index>(i)];
    return !ws_.inCollision(probe_, qo_);
  }
  // Dense check of every state along a path (endpoints included) at step res: the first
  // colliding state, or -1.
  double firstCollision(const std::vector<Eigen::VectorXd>& path, double res,
                        std::vector<CollisionPair>* pairs) {
    for (std::size_t k = 0; k < path.size(); ++k) {
      if (!stateFree(path[k])) {
        if (pairs) ws_.collidingPairs(probe_, *pairs, qo_);
        return static_cast<double>(k);
      }
      if (k + 1 == path.size()) break;
      const Eigen::VectorXd& a = path[k];
      const Eigen::VectorXd& b = path[k + 1];
      const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / res)));
      for (int i = 1; i < n; ++i) {
        const double s = static_cast<double>(i) / n;
        if (!stateFree(a + (b - a) * s)) {
          if (pairs) ws_.collidingPairs(probe_, *pairs, qo_);
          return static_cast<double>(k) + s;
        }
      }
    }
    return -1;
  }

 private:
  CollisionWorkspace& ws_;
  RobotState probe_;
  std::vector<int> qIndex_;
  QueryOptions qo_;
};

double pathLength(const std::vector<Eigen::VectorXd>& p) {
  double l = 0;
  for (std::size_t i = 1; i < p.size(); ++i)
    l += (p[i] - p[i - 1]).norm();
  return l;
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const std::size_t k =
      std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(q * v.size())) - (q > 0 ? 1 : 0));
  return v[k];
}
double mean(const std::vector<double>& v) {
  if (v.empty()) return NAN;
  double s = 0;
  for (double x : v)
    s += x;
  return s / static_cast<double>(v.size());
}

// CPU time of this thread (s): wall-clock times inflate with the machine's load, this does not.
double threadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

std::string sceneDirName(const std::string& s) {
  return s.size() > 6 && s.compare(s.size() - 6, 6, "_panda") == 0 ? s : s + "_panda";
}

void ensureExtracted(const MbmOptions& o) {
  const fs::path marker = fs::path(o.cacheDir) / "problems" / "cage_panda" / "request0100.yaml";
  if (fs::exists(marker)) return;
  const fs::path tarball = fs::path(o.dataDir) / "problems.tar.bz2";
  if (!fs::exists(tarball))
    throw Error(ErrorCode::kFileNotFound, tarball.string(), "", "MBM problem archive missing");
  fs::create_directories(o.cacheDir);
  const std::string cmd = "tar -xjf '" + tarball.string() + "' -C '" + o.cacheDir + "'";
  std::printf("extracting %s into %s\n", tarball.c_str(), o.cacheDir.c_str());
  if (std::system(cmd.c_str()) != 0 || !fs::exists(marker))
    throw Error(ErrorCode::kInternal, cmd, "", "extraction failed");
}

std::string fmtUs(double s) {
  char b[32];
  if (std::isnan(s)) return "-";
  const double us = s * 1e6;
  if (us < 10000)
    std::snprintf(b, sizeof b, "%.0f us", us);
  else
    std::snprintf(b, sizeof b, "%.1f ms", us / 1000);
  return b;
}

void printTable(const PlannerSetup& p, const std::vector<std::string>& scenes) {
  std::printf("\n== %s (collision checker: %s)\n", p.name.c_str(), p.checker.c_str());
  std::printf("%-17s %15s | %9s %9s %9s %9s | %9s %9s | %8s %8s\n", "scene", "solved/valid/all",
              "plan mean", "median", "p95", "max", "simp mean", "median", "len init", "simpl.");
  auto row = [&](const std::string& label, const std::vector<const Run*>& rs) {
    int valid = 0, solved = 0;
    std::vector<double> pt, st, li, ls;
    for (const Run* r : rs) {
      valid += r->valid;
      if (!r->valid || !r->solved) continue;
      ++solved;
      pt.push_back(r->planTime);
      st.push_back(r->simplifyTime);
      li.push_back(r->initialLength);
      ls.push_back(r->simplifiedLength);
    }
    char counts[32];
    std::snprintf(counts, sizeof counts, "%d/%d/%zu", solved, valid, rs.size());
    std::printf("%-17s %15s | %9s %9s %9s %9s | %9s %9s | %8.2f %8.2f\n", label.c_str(), counts,
                fmtUs(mean(pt)).c_str(), fmtUs(quantile(pt, 0.5)).c_str(),
                fmtUs(quantile(pt, 0.95)).c_str(), fmtUs(quantile(pt, 1.0)).c_str(),
                fmtUs(mean(st)).c_str(), fmtUs(quantile(st, 0.5)).c_str(), mean(li), mean(ls));
  };
  std::vector<const Run*> all;
  for (const std::string& s : scenes) {
    std::vector<const Run*> rs;
    for (const Run& r : p.runs) {
      if (r.scene == s) rs.push_back(&r);
    }
    all.insert(all.end(), rs.begin(), rs.end());
    row(s, rs);
  }
  row("all", all);
  int collided = 0, failedValid = 0;
  std::map<std::string, int> codes;
  for (const Run& r : p.runs) {
    collided += r.collided;
    if (r.valid && !r.solved) {
      ++failedValid;
      ++codes[r.collided ? "PATH_IN_COLLISION (dense FCL re-check)" : toString(r.code)];
    }
  }
  std::printf("  failures on valid problems: %d", failedValid);
  for (const auto& [c, n] : codes)
    std::printf("  %s x%d", c.c_str(), n);
  std::printf("\n  returned paths that collide (dense FCL re-check): %d%s\n", collided,
              collided ? "   <<<<<<<<<< FAILURE" : "");
  // Where the solved problems' time went (the planner's own profile), medians.
  std::vector<double> v[9];
  int direct = 0, repairs = 0;
  for (const Run& r : p.runs) {
    if (!r.valid || !r.solved) continue;
    const PlanProfile& f = r.profile;
    const double x[9] = {f.validation, f.goals,       f.setup,
                         f.direct,     f.solve,       f.simplify,
                         f.certify,    f.parametrize, static_cast<double>(f.state_checks)};
    for (int k = 0; k < 9; ++k)
      v[k].push_back(x[k]);
    direct += f.solved_direct;
    repairs += f.repairs;
  }
  std::printf(
      "  stage medians: validate %s, goals %s, setup %s, straight edge %s, solve %s, "
      "simplify %s, certify %s, time-param %s; state checks %.0f (p95 %.0f); solved by the "
      "straight edge %d; repaired shortcuts %d\n",
      fmtUs(quantile(v[0], 0.5)).c_str(), fmtUs(quantile(v[1], 0.5)).c_str(),
      fmtUs(quantile(v[2], 0.5)).c_str(), fmtUs(quantile(v[3], 0.5)).c_str(),
      fmtUs(quantile(v[4], 0.5)).c_str(), fmtUs(quantile(v[5], 0.5)).c_str(),
      fmtUs(quantile(v[6], 0.5)).c_str(), fmtUs(quantile(v[7], 0.5)).c_str(), quantile(v[8], 0.5),
      quantile(v[8], 0.95), direct, repairs);
}

// OMPL's benchmark log (what ompl_benchmark_statistics.py / Planner Arena read): one experiment
// per scene, one run per problem.
void writeLog(const MbmOptions& o, const std::string& scene, const std::vector<PlannerSetup>& ps,
              double seconds) {
  fs::create_directories(o.outDir);
  const fs::path file = fs::path(o.outDir) / ("mbm_" + scene + ".log");
  std::ofstream out(file);
  char host[256] = "unknown";
  gethostname(host, sizeof host - 1);
  char date[64];
  const std::time_t now = std::time(nullptr);
  std::strftime(date, sizeof date, "%Y-%m-%d %H:%M:%S", std::localtime(&now));
  out << "OMPL version " << OMPL_MAJOR_VERSION << "." << OMPL_MINOR_VERSION << "."
      << OMPL_PATCH_VERSION << "\n";
  out << "Experiment mbm_" << scene << "\n";
  out << "0 experiment properties\n";
  out << "Running on " << host << "\n";
  out << "Starting at " << date << "\n";
  out << "<<<|\nMotionBenchMaker Panda " << scene << " via fiore_bench_mbm; edge resolution "
      << o.edgeResolution << " rad, range " << o.range << "\n|>>>\n";
  out << "<<<|\n2 vCPU\n|>>>\n";
  out << o.seed << " is the random seed\n";
  out << o.timeLimit << " seconds per run\n";
  out << "0 MB per run\n";
  out << "1 runs per planner\n";
  out << seconds << " seconds spent to collect the data\n";
  out << "0 enum types\n";
  out << ps.size() << " planners\n";
  for (const PlannerSetup& p : ps) {
    out << p.name << "\n";
    out << "1 common properties\n";
    out << "collision_checker = " << p.checker << "\n";
    out << "10 properties for each run\n"
           "problem INTEGER\nvalid BOOLEAN\nsolved BOOLEAN\npath_in_collision BOOLEAN\n"
           "status INTEGER\ntime REAL\nsimplification time REAL\nsolution length REAL\n"
           "simplified solution length REAL\nsimplified solution waypoints INTEGER\n";
    std::vector<const Run*> rs;
    for (const Run& r : p.runs) {
      if (r.scene == scene) rs.push_back(&r);
    }
    out << rs.size() << " runs\n";
    for (const Run* r : rs) {
      out << r->problem << "; " << r->valid << "; " << r->solved << "; " << r->collided << "; "
          << static_cast<int>(r->code) << "; " << r->planTime << "; ";
      if (r->solved) {
        out << r->simplifyTime << "; " << r->initialLength << "; " << r->simplifiedLength << "; "
            << r->simplifiedWaypoints << "; ";
      } else {
        out << "; ; ; ; ";
      }
      out << "\n";
    }
    out << ".\n";
  }
}

}  // namespace

int runMbm(const MbmOptions& o) {
  ompl::RNG::setSeed(o.seed);  // effective only before the process's first OMPL RNG
  ensureExtracted(o);
  std::vector<std::string> scenes;
  if (o.scenes.empty()) {
    scenes = kScenes;
  } else {
    for (std::string s : o.scenes) {
      if (s.size() > 6 && s.compare(s.size() - 6, 6, "_panda") == 0) s.resize(s.size() - 6);
      if (std::find(kScenes.begin(), kScenes.end(), s) == kScenes.end()) {
        std::string list;
        for (const auto& k : kScenes)
          list += (list.empty() ? "" : ", ") + k;
        throw Error(ErrorCode::kInvalidArgument, "fiore bench mbm", "--scene",
                    "unknown scene '" + s + "' (scenes: " + list + ")");
      }
      scenes.push_back(s);
    }
  }
  const auto robot = moveit::loadRobotDescription((fs::path(o.dataDir) / "panda.urdf").string(),
                                                  (fs::path(o.dataDir) / "panda.srdf").string());
  // Our checker: planner/collision's sphere checker with surface covers of the Panda's meshes,
  // clusters and exact FCL confirmation (tight_sphere_checker.hpp).
  moveit::TightSphereOptions to;
  to.cell = o.sphereResolution;
  to.clusterCell = o.clusterResolution;
  moveit::TightSphereOptions spheresOnly = to;
  spheresOnly.exactConfirm = false;
  if (o.withTight || o.withSphereChecker) {
    const ScenePtr bare = CollisionScene::create(robot.model, robot.srdf, {});
    const CheckerPtr c = moveit::makeTightSphereChecker(bare, to);
    std::size_t n = 0;
    for (std::size_t l = 0; l < bare->robotLinks().size(); ++l)
      n += robotLinkSpheres(*c, static_cast<int>(l)).size();
    std::printf(
        "Panda sphere cover: %zu spheres on %zu links (surface voxel %.3g m, clusters %.3g m)\n", n,
        bare->robotLinks().size(), o.sphereResolution, o.clusterResolution);
  }

  ArmPlannerOptions po;
  po.edge_resolution = o.edgeResolution;
  po.range = o.range;
  // The planner simplifies (greedy shortcuts) and certifies the returned path; the table
  // reports its simplification time apart from planning, as the published tables do.
  po.simplify = true;
  po.blend_waypoints = false;  // rest to rest: the figures are about planning, as before
  // Discrete edge checks (as the baseline): conservative advancement pays for itself on our
  // primitive robot but not on the Panda's 1,177 mesh spheres, whose clearance bounds cost more
  // than the states they skip (A/B in docs/BENCHMARKS.md). FIORE_CLEARANCE=1 turns it on.
  po.clearance_steps = std::getenv("FIORE_CLEARANCE") != nullptr;
  // Only segment ends are sampled: the MBM figures are about planning, and a 10 ms sampled
  // trajectory of a raw RRT path costs more than the plan itself (tested in the unit tests).
  po.trajectory_period = 1e6;

  // Our default: RRT-Connect over the chain sphere checker, robot side built once here (the
  // environment per problem, microseconds; timed below and reported apart, like the FCL
  // checker's build for the baseline).
  moveit::ChainSphereOptions co;
  co.cell = o.fastCell;
  co.clusterCell = o.fastClusterCell;
  if (o.edgeBlock > 0) co.edgeBlock = o.edgeBlock;
  if (o.exactCacheSlots >= 0) co.exactCacheSlots = o.exactCacheSlots;
  if (o.fineCell >= 0) co.fineCell = o.fineCell;
  co.tableExact = o.tableExact;
  co.hullBounds = o.hullBounds;
  if (o.hullPieces >= 0) co.hullMaxPieces = o.hullPieces;
  const auto tr0 = Clock::now();
  const auto sphereRobot = moveit::SphereRobot::build(robot.model, robot.srdf, "panda_arm", co);
  const double robotBuild = std::chrono::duration<double>(Clock::now() - tr0).count();
  std::printf(
      "chain sphere robot (built once, %.0f ms): %zu spheres in %zu clusters, surface voxel %.3g "
      "m; Lipschitz bounds (m/rad):",
      robotBuild * 1e3, sphereRobot->sphereCount(), sphereRobot->clusterCount(), o.fastCell);
  for (std::size_t l = 0; l < robot.model->links.size(); ++l) {
    if (sphereRobot->lipschitz(static_cast<int>(l)) > 0)
      std::printf(" %s %.2f", robot.model->links[l].name.c_str(),
                  sphereRobot->lipschitz(static_cast<int>(l)));
  }
  std::printf("\n");
  std::printf("hull points per link:");
  for (std::size_t l = 0; l < robot.model->links.size(); ++l) {
    const int n = sphereRobot->hullPointCount(static_cast<int>(l));
    if (n > 0) std::printf(" %s %d", robot.model->links[l].name.c_str(), n);
  }
  std::printf("\n");
  for (std::size_t l = 0; l < robot.model->links.size(); ++l) {
    const auto pieces = sphereRobot->hullPieces(static_cast<int>(l));
    if (pieces.empty()) continue;
    std::printf("  %s: mesh concavity %.1f mm, %zu convex pieces\n",
                robot.model->links[l].name.c_str(),
                1e3 * sphereRobot->hullConcavity(static_cast<int>(l)), pieces.size());
  }
  moveit::SphereRrtOptions fo;
  fo.resolution = o.edgeResolution;
  fo.range = o.range;
  fo.time_limit = o.timeLimit;
  fo.cpu_time_limit = o.cpuTimeLimit;
  fo.direct_connect = o.directConnect;
  fo.seed = o.seed;
  if (o.retryFraction >= 0) fo.retry_fraction = o.retryFraction;
  if (o.rootRetryFraction >= 0) fo.root_retry_fraction = o.rootRetryFraction;
  if (o.pocketMinScale >= 0) fo.pocket_min_scale = o.pocketMinScale;
  if (o.pocketFailures >= 1) fo.pocket_failures = o.pocketFailures;
  if (o.pocketConnect >= 0) fo.pocket_connect = o.pocketConnect != 0;

  std::vector<PlannerSetup> planners;
  planners.push_back({"fiore_SphereRRTConnect",
                      "fiore chain sphere checker (enclosing spheres, continuous edges)",
                      {}});
  if (o.withTight) {
    planners.push_back(
        {"fiore_RRTConnect_tight", "fiore sphere checker + exact FCL confirmation", {}});
  }
  if (o.withSphereChecker) {
    planners.push_back(
        {"fiore_RRTConnect_spheres", "fiore sphere checker alone (conservative)", {}});
  }
  if (o.baseline) planners.push_back({"ompl_RRTConnect_FCL", "FCL 0.7 (MoveIt-style)", {}});

  // Ours: the straight edge first, and the returned path certified at certify resolution (a
  // segment that fails is repaired from the planner's waypoints, a raw edge that fails means
  // planning again). The baseline as MoveIt runs it: OMPL alone, no straight edge, no
  // certification (its paths are re-checked below like ours, and a collision counts).
  ArmPlannerOptions ourOpts = po;
  ourOpts.direct_connect = o.directConnect;
  ourOpts.certify_resolution = o.certifyResolution;
  ArmPlannerOptions baseOpts = po;
  baseOpts.direct_connect = false;
  baseOpts.certify_resolution = 0;

  moveit::RequestConversionOptions conv;
  conv.planner_id = "RRTConnect";  // MBM requests name MoveIt configs (BKPIECEGood)
  conv.allowed_planning_time = o.timeLimit;
  conv.num_planning_attempts = 1;

  std::printf(
      "MotionBenchMaker Panda: %zu scene(s), %s problems each; time limit %.3g s; edge "
      "resolution %.3g rad; range %s; dense FCL re-check every %.3g rad\n",
      scenes.size(), o.limit > 0 ? std::to_string(o.limit).c_str() : "all", o.timeLimit,
      o.edgeResolution, o.range > 0 ? std::to_string(o.range).c_str() : "OMPL default",
      o.recheckResolution);
  bool anyCollided = false, anyError = false;
  double buildSphere = 0, buildFcl = 0, buildFast = 0;
  int built = 0;
  for (const std::string& scene : scenes) {
    const auto t0 = Clock::now();
    const fs::path dir = fs::path(o.cacheDir) / "problems" / sceneDirName(scene);
    const int count = o.limit > 0 ? std::min(o.limit, 100) : 100;
    for (int i = 1; i <= count; ++i) {
      char stem[32];
      std::snprintf(stem, sizeof stem, "%04d.yaml", i);
      Run base;
      base.scene = scene;
      base.problem = i;
      try {
        const auto ps =
            moveit::loadPlanningSceneFile((dir / ("scene" + std::string(stem))).string());
        const auto rq =
            moveit::loadMotionPlanRequestFile((dir / ("request" + std::string(stem))).string());
        const auto tb0 = Clock::now();
        const ScenePtr S = moveit::makeCollisionScene(robot, ps);
        const MotionPlanRequest req = moveit::toPlanRequest(rq, *S, &ps, conv);
        const CheckerPtr fcl = makeFclChecker(S);
        const auto tb1 = Clock::now();
        CheckerPtr tight;
        if (o.withTight) tight = moveit::makeTightSphereChecker(S, to);
        CheckerPtr spheres;
        if (o.withSphereChecker) spheres = moveit::makeTightSphereChecker(S, spheresOnly);
        const auto tb2 = Clock::now();
        buildFcl += std::chrono::duration<double>(tb1 - tb0).count();
        buildSphere += std::chrono::duration<double>(tb2 - tb1).count();
        ++built;

        const std::vector<int> joints = groupJointIndices(S->robot(), S->srdf(), req.group_name);
        std::vector<int> qIndex;
        Eigen::VectorXd goal(static_cast<Eigen::Index>(joints.size()));
        for (std::size_t k = 0; k < joints.size(); ++k) {
          const Joint& j = S->robot().joints[joints[k]];
          qIndex.push_back(j.qIndex);
          goal[static_cast<Eigen::Index>(k)] = req.goal.joints.at(j.name);
        }
        const AllowedMatrix acm(*S, req.allowed);
        QueryOptions qo;
        qo.allowed = &acm;
        auto fclWs = fcl->makeWorkspace();
        SegmentChecker exact(*fclWs, req.start_state, qIndex, qo);
        Eigen::VectorXd start(goal.size());
        for (std::size_t k = 0; k < qIndex.size(); ++k)
          start[static_cast<Eigen::Index>(k)] = req.start_state.q[qIndex[k]];
        base.valid = exact.stateFree(start) && exact.stateFree(goal);
        // Every returned path is re-checked densely with exact FCL; only a clean one counts.
        const auto recheck = [&](const auto& path, const std::string& planner, Run& r) {
          std::vector<CollisionPair> pairs;
          const double hit = exact.firstCollision(path, o.recheckResolution, &pairs);
          if (hit >= 0) {
            r.collided = true;
            anyCollided = true;
            std::printf(
                "!!! PATH IN COLLISION: %s problem %d, planner %s: returned path, segment "
                "%.3f: %s\n",
                scene.c_str(), i, planner.c_str(), hit,
                pairs.empty() ? "?" : describe(*S, pairs.front()).c_str());
          } else {
            r.solved = true;
          }
        };

        for (PlannerSetup& p : planners) {
          Run r = base;
          if (p.name == "fiore_SphereRRTConnect") {
            const auto tp0 = Clock::now();
            moveit::SphereProblem problem(sphereRobot, *S, req.start_state, &acm);
            buildFast += std::chrono::duration<double>(Clock::now() - tp0).count();
            const double c1 = threadCpuSeconds();
            const moveit::SphereRrtResult res = moveit::planSphereRrt(problem, start, goal, fo);
            r.cpuTime = threadCpuSeconds() - c1;
            r.planCpu = res.plan_cpu_time;
            r.code = res.code;
            r.planTime = res.plan_time;
            r.profile.solve = res.plan_time;
            r.profile.simplify = res.simplify_time;
            r.profile.state_checks = res.state_checks;
            r.profile.motion_checks = res.edge_checks;
            r.profile.solved_direct = res.solved_direct;
            if (res.code == PlanErrorCode::kSuccess) {
              r.initialLength = res.initial_length;
              r.initialWaypoints = static_cast<int>(res.raw_path.size());
              r.simplifyTime = res.simplify_time;
              r.simplifiedLength = res.length;
              r.simplifiedWaypoints = static_cast<int>(res.path.size());
              recheck(res.path, p.name, r);
            }
            if (o.verbose) {
              std::printf(
                  "%s %03d %-26s valid=%d %-26s plan %s simp %s cpu %s pcpu %s len %.2f -> %.2f "
                  "wp %d -> %d scaled %d states "
                  "%ld edges %ld exact %ld/%ld nodes %d direct %d fcl %s cached %ld hull %ld/%ld "
                  "pieces %ld/%ld %s\n",
                  scene.c_str(), i, p.name.c_str(), r.valid, toString(r.code),
                  fmtUs(r.planTime).c_str(), fmtUs(r.simplifyTime).c_str(),
                  fmtUs(r.cpuTime).c_str(), fmtUs(r.planCpu).c_str(), r.initialLength,
                  r.simplifiedLength, static_cast<int>(res.raw_path.size()),
                  static_cast<int>(res.path.size()), res.scaled_nodes, res.state_checks,
                  res.edge_checks, res.exact_rescues, res.exact_queries, res.tree_nodes,
                  res.solved_direct, fmtUs(res.exact_time).c_str(), res.exact_cache_hits,
                  res.hull_free, res.hull_tests, res.piece_free, res.piece_tests,
                  res.message.c_str());
            }
            p.runs.push_back(r);
            continue;
          }
          const CheckerPtr& checker = p.name == "fiore_RRTConnect_tight"     ? tight
                                      : p.name == "fiore_RRTConnect_spheres" ? spheres
                                                                             : fcl;
          const bool isBaseline = p.name == "ompl_RRTConnect_FCL";
          const ArmPlanner planner(checker, isBaseline ? baseOpts : ourOpts);
          auto ws = checker->makeWorkspace();
          const double c0 = threadCpuSeconds();
          const MotionPlanResponse res = planner.plan(req, *ws);
          r.cpuTime = threadCpuSeconds() - c0;
          r.code = res.error_code;
          r.profile = res.profile;
          // Planning time without the simplification (reported apart, as published).
          r.planTime = res.planning_time - res.profile.simplify;
          if (res.error_code == PlanErrorCode::kSuccess) {
            r.initialLength = res.profile.initial_length;
            r.initialWaypoints = res.profile.initial_waypoints;
            r.simplifyTime = res.profile.simplify;
            r.simplifiedLength = pathLength(res.path);
            r.simplifiedWaypoints = static_cast<int>(res.path.size());
            // The returned (simplified) path, every state at recheck resolution, exact FCL.
            recheck(res.path, p.name, r);
          }
          if (o.verbose) {
            std::printf(
                "%s %03d %-26s valid=%d %-26s plan %s simp %s len %.2f -> %.2f checks %ld "
                "direct %d %s\n",
                scene.c_str(), i, p.name.c_str(), r.valid, toString(r.code),
                fmtUs(r.planTime).c_str(), fmtUs(r.simplifyTime).c_str(), r.initialLength,
                r.simplifiedLength, res.profile.state_checks, res.profile.solved_direct,
                res.message.c_str());
          }
          p.runs.push_back(r);
        }
      } catch (const Error& e) {
        anyError = true;
        std::printf("!!! %s problem %d: %s\n", scene.c_str(), i, e.what());
        for (PlannerSetup& p : planners)
          p.runs.push_back(base);
      }
    }
    writeLog(o, scene, planners, std::chrono::duration<double>(Clock::now() - t0).count());
    std::fflush(stdout);
  }
  for (const PlannerSetup& p : planners)
    printTable(p, scenes);
  if (o.baseline) {
    auto medianOf = [](const PlannerSetup& p) {
      std::vector<double> t;
      for (const Run& r : p.runs) {
        if (r.valid && r.solved) t.push_back(r.planTime);
      }
      return quantile(t, 0.5);
    };
    const double a = medianOf(planners.front()), b = medianOf(planners.back());
    std::printf("\nmedian planning time: ours %s, OMPL + FCL %s: %.1fx lower\n", fmtUs(a).c_str(),
                fmtUs(b).c_str(), b / a);
    // The same over thread CPU time of plan() (simplification included), which the machine's
    // load does not inflate; and over the problems both solved, so that neither median is
    // shifted by the other's failures.
    auto cpuMedian = [](const PlannerSetup& p, const PlannerSetup* other) {
      std::vector<double> t;
      for (std::size_t k = 0; k < p.runs.size(); ++k) {
        const Run& r = p.runs[k];
        if (!r.valid || !r.solved) continue;
        if (other && !other->runs[k].solved) continue;
        t.push_back(r.cpuTime);
      }
      return quantile(t, 0.5);
    };
    const PlannerSetup &P = planners.front(), &B = planners.back();
    std::printf("median thread CPU time per plan: ours %s, OMPL + FCL %s: %.1fx lower\n",
                fmtUs(cpuMedian(P, nullptr)).c_str(), fmtUs(cpuMedian(B, nullptr)).c_str(),
                cpuMedian(B, nullptr) / cpuMedian(P, nullptr));
    std::printf("  on the problems both solved: ours %s, OMPL + FCL %s: %.1fx lower\n",
                fmtUs(cpuMedian(P, &B)).c_str(), fmtUs(cpuMedian(B, &P)).c_str(),
                cpuMedian(B, &P) / cpuMedian(P, &B));
  }
  {
    // Ours: thread CPU time of planning alone (up to the raw path, as the published planning
    // time), which the machine's load does not inflate.
    std::vector<double> t;
    for (const Run& r : planners.front().runs) {
      if (r.valid && r.solved) t.push_back(r.planCpu);
    }
    std::printf("ours: median planning thread CPU (raw path, no simplification) %s, p95 %s\n",
                fmtUs(quantile(t, 0.5)).c_str(), fmtUs(quantile(t, 0.95)).c_str());
  }
  if (built > 0) {
    std::printf(
        "scene build per problem (not in planning time): FCL %s, chain sphere problem %s, "
        "tight sphere checker (--with-tight; x2 with --with-sphere-checker) %s\n",
        fmtUs(buildFcl / built).c_str(), fmtUs(buildFast / built).c_str(),
        fmtUs(buildSphere / built).c_str());
  }
  std::printf("OMPL benchmark logs: %s/mbm_<scene>.log\n", o.outDir.c_str());
  return (anyCollided || anyError) ? 1 : 0;
}

}  // namespace fiore::bench
