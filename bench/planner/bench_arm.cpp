// fiore_bench_arm: flower-approach planning (home -> pre-grasp 0.30-0.40 m in front of every
// ripe flower of the default world, base placed by tests/planner/arm/approach_problems.hpp) with
// our planner (RRTConnect on the sphere checker) against the baseline MoveIt configures: the
// same OMPL RRTConnect, range and edge resolution on FCL. Success within 1 s, median / p95
// planning time, path length; OMPL benchmark log (Planner Arena) in out/bench/.

#include <ompl/base/PlannerStatus.h>
#include <ompl/config.h>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "planner/arm/closed_form_ik.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "tests/planner/arm/approach_problems.hpp"

using namespace fiore;
using namespace fiore::planner;

namespace {

struct Result {
  std::string name;
  std::vector<MotionPlanResponse> runs;
};

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * v.size()))];
}

int omplStatus(PlanErrorCode c) {
  using S = ompl::base::PlannerStatus;
  switch (c) {
    case PlanErrorCode::kSuccess: return S::EXACT_SOLUTION;
    case PlanErrorCode::kTimedOut: return S::TIMEOUT;
    case PlanErrorCode::kStartStateInCollision: return S::INVALID_START;
    case PlanErrorCode::kGoalInCollision:
    case PlanErrorCode::kNoIkSolution: return S::INVALID_GOAL;
    default: return S::UNKNOWN;
  }
}

// OMPL's Benchmark::saveResultsToStream layout, which Planner Arena's ompl_benchmark_statistics
// reads: one experiment, one run per problem for each planner.
void writeLog(const std::string& path, const std::vector<Result>& results, double seconds) {
  std::ofstream out(path);
  out << "OMPL version " << OMPL_MAJOR_VERSION << "." << OMPL_MINOR_VERSION << "."
      << OMPL_PATCH_VERSION << "\n";
  out << "Experiment fiore_flower_approaches\n0 experiment properties\nRunning on localhost\n";
  const std::time_t now = std::time(nullptr);
  char date[64];
  std::strftime(date, sizeof date, "%Y-%b-%d %H:%M:%S", std::gmtime(&now));
  out << "Starting at " << date
      << "\n<<<|\ndefault greenhouse, home -> pre-grasp\n|>>>\n<<<|\n|>>>\n";
  out << "0 is the random seed\n1 seconds per run\n4096 MB per run\n"
      << results.front().runs.size() << " runs per planner\n"
      << seconds << " seconds spent to collect the data\n1 enum type\nstatus";
  for (int i = 0; i < ompl::base::PlannerStatus::TYPE_COUNT; ++i) {
    out << '|'
        << ompl::base::PlannerStatus(static_cast<ompl::base::PlannerStatus::StatusType>(i))
               .asString();
  }
  out << "\n" << results.size() << " planners\n";
  for (const auto& r : results) {
    out << r.name << "\n0 common properties\n5 properties for each run\n"
        << "time REAL\nsolved BOOLEAN\nstatus ENUM\nsolution length REAL\ngoal states INTEGER\n"
        << r.runs.size() << " runs\n";
    for (const auto& x : r.runs) {
      const bool ok = x.error_code == PlanErrorCode::kSuccess;
      out << x.planning_time << "; " << ok << "; " << omplStatus(x.error_code) << "; ";
      if (ok) out << x.path_length;
      out << "; " << x.goal_states << "; \n";
    }
    out << "0 progress properties for each run\n0 runs\n.\n";
  }
}

// CPU time of this thread (s): on a loaded machine the wall clock of a short plan is inflated
// less than that of a long one (fewer preemptions), so wall-clock ratios drift with the load;
// thread CPU time does not.
// Where the plans' time went: median of every stage (ms) and of the collision queries, mean
// share of planning time, and how many plans the straight edge solved.
void printProfile(const Result& r) {
  std::vector<double> st[8], share[8], checks, motions;
  int direct = 0, built = 0, repairs = 0, n = 0;
  for (const auto& x : r.runs) {
    if (x.error_code != PlanErrorCode::kSuccess) continue;
    const PlanProfile& p = x.profile;
    const double v[8] = {p.validation, p.goals,    p.setup,   p.direct,
                         p.solve,      p.simplify, p.certify, p.parametrize};
    for (int k = 0; k < 8; ++k) {
      st[k].push_back(1e3 * v[k]);
      share[k].push_back(x.planning_time > 0 ? v[k] / x.planning_time : 0);
    }
    checks.push_back(static_cast<double>(p.state_checks));
    motions.push_back(static_cast<double>(p.motion_checks));
    direct += p.solved_direct;
    built += p.context_built;
    repairs += p.repairs;
    ++n;
  }
  static const char* names[8] = {"validate", "goals/IK", "setup",   "direct",
                                 "solve",    "simplify", "certify", "time-param"};
  std::printf("  %s: stage medians (ms) / mean share of planning time:\n   ", r.name.c_str());
  for (int k = 0; k < 8; ++k) {
    double m = 0;
    for (double x : share[k])
      m += x;
    std::printf(" %s %.3f/%.0f%%", names[k], percentile(st[k], 0.5),
                100.0 * m / std::max<std::size_t>(1, share[k].size()));
  }
  std::printf(
      "\n    state checks median %.0f (p95 %.0f), edges median %.0f; straight edge solved %d / "
      "%d; OMPL context built %d times; repaired shortcuts %d\n",
      percentile(checks, 0.5), percentile(checks, 0.95), percentile(motions, 0.5), direct, n, built,
      repairs);
}

double threadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

}  // namespace

// Arguments (for profiling): --ours-only [repeat] skips the FCL baseline and the dense
// re-check and plans every problem `repeat` times.
int main(int argc, char** argv) {
  const bool oursOnly = argc > 1 && std::string(argv[1]) == "--ours-only";
  const int repeat = oursOnly && argc > 2 ? std::max(1, std::atoi(argv[2])) : 1;
  const auto& w = testing::testWorld();
  const IkFunction ik = closedFormIk(robots::ArmKinematics(w.robot.arm));
  const CheckerPtr spheres = makeSphereChecker(w.scene);
  const CheckerPtr fcl = makeFclChecker(w.scene);
  auto placeWs = spheres->makeWorkspace();
  const auto set = testing::approachProblemSet(w, ik, *placeWs);
  std::printf(
      "fiore_bench_arm: %zu flower-approach problems (%d (flower, eta) without a base "
      "placement), RRTConnect, 1 s each\n",
      set.problems.size(), set.unplaced);
  // Same range (OMPL default) and edge resolution for all. Ours: the straight edge first and
  // the returned path certified at half the edge resolution. The baseline as MoveIt
  // runs it: OMPL alone (no straight-edge try, no certification). A third row runs our whole
  // pipeline on FCL, so the checker's share of the ratio can be read apart from the pipeline's.
  ArmPlannerOptions opt;
  if (std::getenv("FIORE_NO_CLEARANCE")) opt.clearance_steps = false;
  opt.direct_connect = std::getenv("FIORE_NO_DIRECT") == nullptr;
  opt.certify_resolution = std::getenv("FIORE_NO_CERTIFY") ? 0.0 : 0.5 * opt.edge_resolution;
  ArmPlannerOptions moveitOpt;
  moveitOpt.direct_connect = false;
  moveitOpt.certify_resolution = 0;
  const ArmPlanner ours(spheres, opt, ik), baseline(fcl, moveitOpt, ik), samePipe(fcl, opt, ik);
  std::vector<Result> results{{"geometric_RRTConnect_spheres", {}},
                              {"geometric_RRTConnect_fcl_moveit", {}},
                              {"fiore_pipeline_on_fcl", {}}};
  const auto t0 = std::chrono::steady_clock::now();
  auto oursWs = spheres->makeWorkspace();
  auto fclWs = fcl->makeWorkspace();
  for (int rep = 1; rep < repeat; ++rep) {  // profiling: planning dominates the setup
    for (const auto& p : set.problems)
      (void)ours.plan(p.request, *oursWs);
  }
  std::vector<double> cpu[3];  // ms per plan, thread CPU time
  for (const auto& p : set.problems) {
    double c0 = threadCpuSeconds();
    results[0].runs.push_back(ours.plan(p.request, *oursWs));
    cpu[0].push_back(1e3 * (threadCpuSeconds() - c0));
    if (!oursOnly) {
      c0 = threadCpuSeconds();
      results[1].runs.push_back(baseline.plan(p.request, *fclWs));
      cpu[1].push_back(1e3 * (threadCpuSeconds() - c0));
      c0 = threadCpuSeconds();
      results[2].runs.push_back(samePipe.plan(p.request, *fclWs));
      cpu[2].push_back(1e3 * (threadCpuSeconds() - c0));
    }
  }
  if (oursOnly) {
    std::vector<double> t;
    for (const auto& x : results[0].runs)
      t.push_back(1e3 * x.planning_time);
    std::printf("  ours only: median %.3f ms  p95 %.3f ms  CPU median %.3f ms  p95 %.3f ms\n",
                percentile(t, 0.5), percentile(t, 0.95), percentile(cpu[0], 0.5),
                percentile(cpu[0], 0.95));
    printProfile(results[0]);
    return 0;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::vector<double> medians;
  for (const auto& r : results) {
    std::vector<double> t, len;
    int ok = 0;
    for (const auto& x : r.runs) {
      if (x.error_code != PlanErrorCode::kSuccess) continue;
      ++ok;
      t.push_back(1e3 * x.planning_time);
      len.push_back(x.path_length);
    }
    medians.push_back(percentile(t, 0.5));
    std::printf(
        "  %-34s success %d / %zu = %.1f%%  time median %.3f ms  p95 %.3f ms  path "
        "length median %.3f rad\n",
        r.name.c_str(), ok, r.runs.size(), 100.0 * ok / std::max<std::size_t>(1, r.runs.size()),
        percentile(t, 0.5), percentile(t, 0.95), percentile(len, 0.5));
  }
  std::printf("  median planning time ratio baseline / ours: %.1fx\n",
              medians[1] / std::max(1e-9, medians[0]));
  for (const auto& r : results)
    printProfile(r);
  for (int k = 0; k < 3; ++k) {
    std::vector<double> t;
    for (std::size_t i = 0; i < results[k].runs.size(); ++i) {
      if (results[k].runs[i].error_code == PlanErrorCode::kSuccess) t.push_back(cpu[k][i]);
    }
    medians[k] = percentile(t, 0.5);
    std::printf("  %-34s thread CPU time per plan: median %.3f ms  p95 %.3f ms\n",
                results[k].name.c_str(), percentile(t, 0.5), percentile(t, 0.95));
  }
  std::printf("  median CPU-time ratio baseline / ours: %.1fx (load-independent)\n",
              medians[1] / std::max(1e-9, medians[0]));
  std::printf("  median CPU-time ratio our pipeline on FCL / ours: %.1fx (the checker's share)\n",
              medians[2] / std::max(1e-9, medians[0]));
  // Dense exact re-check of our paths (2 mm joint steps, FCL).
  const AllowedMatrix acm(*w.scene, groundContacts(*w.scene));
  std::vector<int> armQ;
  for (int j : groupJointIndices(w.scene->robot(), w.scene->srdf(), "arm"))
    armQ.push_back(w.scene->robot().joints[j].qIndex);
  int dense = 0, solved = 0;
  for (std::size_t i = 0; i < set.problems.size(); ++i) {
    if (results[0].runs[i].error_code != PlanErrorCode::kSuccess) continue;
    ++solved;
    dense += testing::denselyFree(set.problems[i].request, results[0].runs[i], armQ, *fclWs, acm);
  }
  std::printf("  our paths densely FCL-free: %d / %d\n", dense, solved);
  std::filesystem::create_directories(FIORE_SOURCE_DIR "/out/bench");
  const std::string log = FIORE_SOURCE_DIR "/out/bench/fiore_bench_arm.log";
  writeLog(log, results, seconds);
  std::printf("  OMPL benchmark log: %s\n", log.c_str());
  return 0;
}
