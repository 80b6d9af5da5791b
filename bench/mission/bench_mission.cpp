// fiore_bench_mission: the default picking mission (`fiore run`) over several seeds, as
// separate processes (2 at a time by default), with per-seed and pooled figures next to the
// anchors and goals of issue 7.
//
// Seeds: the embedded default greenhouse is ONE fixed world (spec seed 20240611). Seed s runs
// `fiore run --seed s`: the default spec with its generator seed set to s (other plants, flowers
// and poses; the same layout) and the twin's sensor noise, camera and fault streams seeded
// with s. The planner's OMPL RNG is process-wide and not seeded (runs are not bit-reproducible).
//   fiore_bench_mission [--seeds N] [--first S] [--plants P] [--jobs J] [--out DIR] [--fault F]...
//                       [--collect DIR]...
// --collect DIR (repeatable) runs nothing: it reads DIR/report.json of runs made before (e.g.
// seeds run by hand or by an interrupted bench; the seed is the world seed in the report) and
// prints the same table.
// Defaults: 5 seeds from 1, every plant, 2 jobs, out/bench/mission; $FIORE_BINARY overrides
// the fiore binary. --plants (= --max-plants)
// visits only the first P plants in visiting order (quick runs).
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

extern char** environ;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// The fiore binary: $FIORE_BINARY when set (e.g. a copy, so that a rebuild during a long bench
// does not change it), else the one this bench was built with.
const char* fioreBinary() {
  const char* env = std::getenv("FIORE_BINARY");
  return env && *env ? env : FIORE_BINARY;
}

pid_t spawnFiore(const std::vector<std::string>& args, const std::string& logPrefix) {
  std::vector<char*> argv{const_cast<char*>(fioreBinary())};
  for (const auto& a : args)
    argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  // The child's summary and log go to files next to its report.
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, (logPrefix + ".out").c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, (logPrefix + ".err").c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, fioreBinary(), &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return rc == 0 ? pid : -1;
}

// Nearest rank, as the report.
double p95(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t k = static_cast<std::size_t>(std::ceil(0.95 * v.size()));
  return v[std::max<std::size_t>(k, 1) - 1];
}
double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v)
    s += x;
  return v.empty() ? 0 : s / v.size();
}
double num(const json& j, const char* key) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? j[key].get<double>() : 0.0;
}

struct SeedResult {
  int seed = 0;
  int exitCode = -1;
  double wall = 0;  // s, the process as the bench measured it
  bool ok = false;
  int ripe = 0, box = 0, wrong = 0, contacts = 0, harvestedCounted = 0;
  double sim = 0, distance = 0;
  std::vector<double> arm, total;           // per harvested flower
  std::map<std::string, double> phases;     // sim s per phase
  std::map<std::string, double> groups;     // sim s per group
  std::map<std::string, double> armPhases;  // the harvester's arm s per phase (arm_time_by_phase)
  std::string dir;
};

SeedResult readResult(SeedResult r) {
  std::ifstream f(r.dir + "/report.json");
  if (r.exitCode != 0 || !f) return r;
  std::stringstream ss;
  ss << f.rdbuf();
  json rep;
  try {
    rep = json::parse(ss.str());
  } catch (const json::exception&) {
    return r;
  }
  // Ripe flowers of the plants in the plan (all of them without --plants).
  r.ripe = rep["world_flowers"]["ripe"].get<int>();
  for (const auto& g : rep["missed_by_reason"])
    if (g["reason"] == "plant not in the mission plan") r.ripe -= g["count"].get<int>();
  r.box = rep["harvested_ripe"].get<int>();
  r.wrong = rep["wrongly_picked"].get<int>();
  r.contacts = rep["contacts"]["count"].get<int>();
  r.sim = num(rep, "sim_seconds");
  r.distance = num(rep, "distance_driven");
  for (const auto& fl : rep["flowers"])
    if (fl.contains("arm_seconds")) {
      r.arm.push_back(fl["arm_seconds"].get<double>());
      r.total.push_back(fl.value("total_seconds", fl["arm_seconds"].get<double>()));
    }
  r.harvestedCounted = static_cast<int>(r.arm.size());
  if (rep.contains("time_by_phase"))
    for (const auto& [k, v] : rep["time_by_phase"].items())
      r.phases[k] = num(v, "seconds");
  if (rep.contains("time_by_group"))
    for (const auto& [k, v] : rep["time_by_group"].items())
      r.groups[k] = num(v, "seconds");
  if (rep.contains("arm_time_by_phase"))
    for (const auto& [k, v] : rep["arm_time_by_phase"].items())
      r.armPhases[k] = num(v, "seconds");
  r.ok = true;
  return r;
}

void usage() {
  std::fprintf(stderr,
               "usage: fiore_bench_mission [--seeds N] [--first S] [--plants P] [--jobs J] "
               "[--out DIR] [--fault F]...\n");
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 5, first = 1, maxPlants = 0, jobs = 2;
  std::string out = "out/bench/mission";
  std::vector<std::string> faults, collect;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "fiore_bench_mission: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    auto integer = [&](int lo) {
      const std::string v = next();
      char* end = nullptr;
      const long n = std::strtol(v.c_str(), &end, 10);
      if (v.empty() || *end != '\0' || n < lo || n > 100000) {
        std::fprintf(stderr, "fiore_bench_mission: %s needs an integer >= %d, got '%s'\n",
                     a.c_str(), lo, v.c_str());
        std::exit(2);
      }
      return static_cast<int>(n);
    };
    if (a == "--seeds")
      seeds = integer(1);
    else if (a == "--first")
      first = integer(0);
    else if (a == "--plants" || a == "--max-plants")
      maxPlants = integer(0);
    else if (a == "--jobs")
      jobs = integer(1);
    else if (a == "--out")
      out = next();
    else if (a == "--fault")
      faults.push_back(next());
    else if (a == "--collect")
      collect.push_back(next());
    else {
      usage();
      return 2;
    }
  }
  std::vector<SeedResult> results;
  if (!collect.empty()) {
    std::printf("fiore_bench_mission: collecting %zu earlier run(s)\n", collect.size());
    seeds = 0;
    for (const auto& dir : collect) {
      SeedResult r;
      r.dir = dir;
      r.exitCode = 0;
      r = readResult(r);
      std::ifstream f(dir + "/report.json");
      std::stringstream ss;
      ss << f.rdbuf();
      try {
        const json rep = json::parse(ss.str());
        r.seed = rep["world"]["seed"].get<int>();
        r.wall = num(rep, "wall_seconds");
      } catch (const json::exception&) {
        r.ok = false;
      }
      results.push_back(r);
    }
  } else {
    std::printf(
        "fiore_bench_mission: default greenhouse spec, generator seeds %d..%d (the twin's noise "
        "seeded alike), %s plants, %d at a time%s\n",
        first, first + seeds - 1, maxPlants > 0 ? std::to_string(maxPlants).c_str() : "all", jobs,
        faults.empty() ? "" : ", with faults");
  }
  std::fflush(stdout);

  // ---- run the seeds, `jobs` processes at a time
  std::map<pid_t, std::pair<SeedResult, std::chrono::steady_clock::time_point>> running;
  int nextSeed = first;
  auto launch = [&]() {
    SeedResult r;
    r.seed = nextSeed++;
    r.dir = out + "/seed_" + std::to_string(r.seed);
    fs::create_directories(r.dir);
    // Each seed writes a fresh journal and world.
    for (const char* f : {"journal.sqlite", "journal.sqlite-wal", "journal.sqlite-shm"})
      fs::remove(r.dir + "/" + f);
    std::vector<std::string> args{"run", "--seed",  std::to_string(r.seed), "--out",
                                  r.dir, "--quiet", "--no-overlays"};
    if (maxPlants > 0) {
      args.push_back("--max-plants");
      args.push_back(std::to_string(maxPlants));
    }
    for (const auto& f : faults) {
      args.push_back("--fault");
      args.push_back(f);
    }
    const pid_t pid = spawnFiore(args, r.dir + "/fiore");
    if (pid <= 0) {
      results.push_back(r);
      return;
    }
    running[pid] = {r, std::chrono::steady_clock::now()};
  };
  const auto benchStart = std::chrono::steady_clock::now();
  while (nextSeed < first + seeds || !running.empty()) {
    while (nextSeed < first + seeds && static_cast<int>(running.size()) < jobs)
      launch();
    if (running.empty()) continue;
    int status = 0;
    const pid_t pid = waitpid(-1, &status, 0);
    const auto it = running.find(pid);
    if (it == running.end()) continue;
    SeedResult r = it->second.first;
    r.wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - it->second.second).count();
    r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    running.erase(it);
    r = readResult(r);
    std::printf("  seed %d done in %.0f s wall (exit %d)\n", r.seed, r.wall, r.exitCode);
    std::fflush(stdout);
    results.push_back(r);
  }
  const double benchWall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - benchStart).count();
  std::sort(results.begin(), results.end(),
            [](const SeedResult& a, const SeedResult& b) { return a.seed < b.seed; });

  // ---- per seed
  std::printf(
      "\n(ripe = ripe flowers of the plants in the plan, box = ripe ones in the box, "
      "judged by the twin; times in simulated s per harvested flower; x_rt = sim / "
      "wall)\n");
  std::printf("%-5s %5s %4s %5s %7s %8s %7s %8s %7s %8s %8s %6s %6s %6s %6s\n", "seed", "ripe",
              "box", "wrong", "success", "arm_mean", "arm_p95", "tot_mean", "tot_p95", "mission",
              "contacts", "sim_s", "wall_s", "x_rt", "m");
  std::vector<double> armAll, totAll;
  std::map<std::string, double> phaseSum, groupSum, armPhaseSum;
  int ripeSum = 0, boxSum = 0, wrongSum = 0, contactSum = 0, countedSum = 0, failures = 0;
  double wallSum = 0, simSum = 0, distSum = 0;
  for (const auto& r : results) {
    if (!r.ok) {
      std::printf("%-5d run failed (exit %d), see %s\n", r.seed, r.exitCode, r.dir.c_str());
      ++failures;
      continue;
    }
    const double succ = r.ripe > 0 ? static_cast<double>(r.box) / r.ripe : 0.0;
    const double perFlower = r.harvestedCounted > 0 ? r.sim / r.harvestedCounted : 0.0;
    std::printf(
        "%-5d %5d %4d %5d %6.1f%% %8.1f %7.1f %8.1f %7.1f %8.1f %8d %6.0f %6.0f %6.1f %6.1f\n",
        r.seed, r.ripe, r.box, r.wrong, 100 * succ, mean(r.arm), p95(r.arm), mean(r.total),
        p95(r.total), perFlower, r.contacts, r.sim, r.wall, r.wall > 0 ? r.sim / r.wall : 0.0,
        r.distance);
    armAll.insert(armAll.end(), r.arm.begin(), r.arm.end());
    totAll.insert(totAll.end(), r.total.begin(), r.total.end());
    for (const auto& [k, v] : r.phases)
      phaseSum[k] += v;
    for (const auto& [k, v] : r.groups)
      groupSum[k] += v;
    for (const auto& [k, v] : r.armPhases)
      armPhaseSum[k] += v;
    ripeSum += r.ripe;
    boxSum += r.box;
    wrongSum += r.wrong;
    contactSum += r.contacts;
    countedSum += r.harvestedCounted;
    wallSum += r.wall;
    simSum += r.sim;
    distSum += r.distance;
  }
  const int done = static_cast<int>(results.size()) - failures;
  if (done == 0) {
    std::printf("no seed completed\n");
    return 1;
  }
  const double success = ripeSum ? 100.0 * boxSum / ripeSum : 0.0;
  const double missionPer = countedSum > 0 ? simSum / countedSum : 0.0;
  const double rtf = wallSum > 0 ? simSum / wallSum : 0.0;

  // ---- pooled
  std::printf("\npooled over %d seed(s)%s:\n", done,
              failures ? (" (" + std::to_string(failures) + " failed)").c_str() : "");
  std::printf("  harvest success        %.1f %% (%d of %d ripe in the box)\n", success, boxSum,
              ripeSum);
  std::printf("  wrongly picked         %d\n", wrongSum);
  std::printf("  arm s / flower         mean %.1f  p95 %.1f  (n = %zu)\n", mean(armAll),
              p95(armAll), armAll.size());
  std::printf(
      "  incl. base s / flower  mean %.1f  p95 %.1f  (arm + the plant's driving and "
      "survey shared by its harvested flowers)\n",
      mean(totAll), p95(totAll));
  std::printf("  mission s / flower     %.1f  (all simulated time / harvested flowers)\n",
              missionPer);
  std::printf("  plant contacts         %d (%.1f per seed)\n", contactSum,
              static_cast<double>(contactSum) / done);
  std::printf("  distance driven        %.1f m per seed\n", distSum / done);
  std::printf(
      "  wall time              %.0f s of processes (%.0f s elapsed, %d at a time), sim "
      "%.0f s, real-time factor %.1f x per process\n",
      wallSum, benchWall, jobs, simSum, rtf);
  if (!phaseSum.empty()) {
    std::printf("\nwhere the simulated time goes (pooled, s per harvested flower):\n");
    for (const char* g : {"arm", "base", "battery", "localization", "other"})
      if (groupSum.count(g))
        std::printf("  %-14s %7.0f s  %5.1f %%  %5.2f s/flower\n", g, groupSum[g],
                    100.0 * groupSum[g] / std::max(simSum, 1e-9),
                    countedSum ? groupSum[g] / countedSum : 0.0);
    std::vector<std::pair<std::string, double>> ph(phaseSum.begin(), phaseSum.end());
    std::sort(ph.begin(), ph.end(),
              [](const auto& a, const auto& b) { return a.second > b.second; });
    std::printf("  phases:");
    for (const auto& [k, v] : ph)
      std::printf(" %s %.2f", k.c_str(), countedSum ? v / countedSum : 0.0);
    std::printf("\n");
  }
  if (!armPhaseSum.empty()) {
    // The harvester's own phases (survey, close_view, pre_grasp, to_box, home, ...).
    std::vector<std::pair<std::string, double>> ph(armPhaseSum.begin(), armPhaseSum.end());
    std::sort(ph.begin(), ph.end(),
              [](const auto& a, const auto& b) { return a.second > b.second; });
    double all = 0;
    for (const auto& [k, v] : ph)
      all += v;
    std::printf("where the arm's time goes (pooled, s per harvested flower): %.2f\n ",
                countedSum ? all / countedSum : 0.0);
    for (const auto& [k, v] : ph)
      std::printf(" %s %.2f", k.c_str(), countedSum ? v / countedSum : 0.0);
    std::printf("\n");
  }
  std::printf("\n%-44s %10s %12s %9s %7s\n", "", "arm s/fl", "mission s/fl", "success", "x_rt");
  std::printf("%-44s %10s %12s %9s %7s\n", "thesis simulation (ground-truth poses)", "", "~25", "",
              "");
  std::printf("%-44s %10s %12s %9s %7s\n", "SWEEPER (sweet pepper, greenhouse)", "", "24", "61 %",
              "");
  std::printf("%-44s %10s %12s %9s %7s\n", "human picker", "", "~6", "", "");
  std::printf("%-44s %10s %12s %9s %7s\n", "issue 7 goals (0 wrongly picked)", "<= 6", "<= 10",
              ">= 95 %", ">= 10");
  std::printf("%-44s %10.1f %12.1f %7.1f %% %7.1f\n", "fiore (this run)", mean(armAll), missionPer,
              success, rtf);
  std::printf(
      "(mission s/fl for fiore: all simulated time / harvested; incl. base per flower "
      "%.1f s)\n",
      mean(totAll));
  return failures ? 1 : 0;
}
