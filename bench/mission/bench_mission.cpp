// fiore_bench_mission: runs `fiore run` on the embedded default greenhouse for several seeds
// (each seed generates its own world from the default spec: other flowers, other poses) and
// prints per-seed and pooled figures against the anchors of issue 7.
//   fiore_bench_mission [--seeds N] [--first S] [--max-plants P] [--out DIR] [--fault F]...
// Defaults: 5 seeds from 1, every plant, out/bench/mission.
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
#include <sstream>
#include <string>
#include <vector>

#include "coordinator/journal/journal.hpp"

extern char** environ;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

int runFiore(const std::vector<std::string>& args, const std::string& logPrefix) {
  std::vector<char*> argv{const_cast<char*>(FIORE_BINARY)};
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
  const int rc = posix_spawn(&pid, FIORE_BINARY, &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) return -1;
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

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
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : 0.0;
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 5, first = 1, maxPlants = 0;
  std::string out = "out/bench/mission";
  std::vector<std::string> faults;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "fiore_bench_mission: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--seeds")
      seeds = std::atoi(next().c_str());
    else if (a == "--first")
      first = std::atoi(next().c_str());
    else if (a == "--max-plants")
      maxPlants = std::atoi(next().c_str());
    else if (a == "--out")
      out = next();
    else if (a == "--fault")
      faults.push_back(next());
    else {
      std::fprintf(stderr,
                   "usage: fiore_bench_mission [--seeds N] [--first S] [--max-plants P] "
                   "[--out DIR] [--fault F]...\n");
      return 2;
    }
  }
  if (seeds < 1) seeds = 1;
  std::printf("fiore_bench_mission: default greenhouse, seeds %d..%d, %s plants%s\n", first,
              first + seeds - 1, maxPlants > 0 ? std::to_string(maxPlants).c_str() : "all",
              faults.empty() ? "" : ", with faults");
  std::printf("(ripe = ripe flowers of the plants in the plan; times in simulated s)\n");
  std::printf("%-5s %6s %5s %5s %8s %9s %9s %9s %9s %8s %8s %7s %6s\n", "seed", "ripe", "box",
              "wrong", "success", "arm_mean", "arm_p95", "tot_mean", "tot_p95", "contacts", "sim_s",
              "wall_s", "x_rt");
  std::vector<double> armAll, totMeans, totP95s, success, rtf, missionPer;
  int ripeSum = 0, boxSum = 0, wrongSum = 0, contactSum = 0, failures = 0;
  double wallSum = 0, simSum = 0;
  for (int s = first; s < first + seeds; ++s) {
    const std::string dir = out + "/seed_" + std::to_string(s);
    fs::create_directories(dir);
    std::vector<std::string> args{"run", "--seed",  std::to_string(s), "--out",
                                  dir,   "--quiet", "--no-overlays"};
    if (maxPlants > 0) {
      args.push_back("--max-plants");
      args.push_back(std::to_string(maxPlants));
    }
    for (const auto& f : faults) {
      args.push_back("--fault");
      args.push_back(f);
    }
    // Each seed writes a fresh journal.
    fs::remove(dir + "/journal.sqlite");
    fs::remove(dir + "/journal.sqlite-wal");
    fs::remove(dir + "/journal.sqlite-shm");
    const auto t0 = std::chrono::steady_clock::now();
    const int rc = runFiore(args, dir + "/fiore");
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::ifstream f(dir + "/report.json");
    if (rc != 0 || !f) {
      std::printf("%-5d run failed (exit %d), see %s\n", s, rc, dir.c_str());
      ++failures;
      continue;
    }
    std::stringstream ss;
    ss << f.rdbuf();
    const json r = json::parse(ss.str());
    // Ripe flowers of the plants in the mission plan (all of them without --max-plants).
    int ripe = r["world_flowers"]["ripe"];
    for (const auto& g : r["missed_by_reason"])
      if (g["reason"] == "plant not in the mission plan") ripe -= g["count"].get<int>();
    const int box = r["harvested"];
    const int wrong = r["wrongly_picked"];
    const int contacts = r["contacts"]["count"];
    const auto& tp = r["time_per_harvested_flower"];
    // Per-flower arm seconds from the journal (pooled over seeds for the p95).
    fiore::coordinator::JournalOptions jo;
    jo.readOnly = true;
    auto j = fiore::coordinator::Journal::open(dir + "/journal.sqlite", jo);
    std::map<std::string, double> armByLabel;
    for (const auto& fr : j.flowers(j.missions().back().id))
      armByLabel[fr.label] = fr.armSeconds;
    for (const auto& fl : r["flowers"])
      if (fl["outcome"] == "harvested" && armByLabel.count(fl["label"].get<std::string>()))
        armAll.push_back(armByLabel[fl["label"].get<std::string>()]);
    const double sim = num(r, "sim_seconds");
    ripeSum += ripe;
    boxSum += box;
    wrongSum += wrong;
    contactSum += contacts;
    wallSum += wall;
    simSum += sim;
    const double succ = ripe > 0 ? static_cast<double>(box) / ripe : 0.0;
    success.push_back(succ);
    totMeans.push_back(num(tp["including_base"], "mean"));
    totP95s.push_back(num(tp["including_base"], "p95"));
    missionPer.push_back(num(tp, "mission_per_harvested"));
    rtf.push_back(wall > 0 ? sim / wall : 0);
    std::printf("%-5d %6d %5d %5d %7.1f%% %9.1f %9.1f %9.1f %9.1f %8d %8.0f %7.0f %6.1f\n", s, ripe,
                box, wrong, 100 * succ, num(tp["arm"], "mean"), num(tp["arm"], "p95"),
                num(tp["including_base"], "mean"), num(tp["including_base"], "p95"), contacts, sim,
                wall, rtf.back());
    std::fflush(stdout);
  }
  if (success.empty()) {
    std::printf("no seed completed\n");
    return 1;
  }
  std::printf("\npooled over %zu seed(s)%s:\n", success.size(),
              failures ? (" (" + std::to_string(failures) + " failed)").c_str() : "");
  std::printf("  harvest success      %.1f %% (%d of %d ripe in the box; per-seed mean %.1f %%)\n",
              ripeSum ? 100.0 * boxSum / ripeSum : 0.0, boxSum, ripeSum, 100 * mean(success));
  std::printf("  wrongly picked       %d\n", wrongSum);
  std::printf("  arm s / flower       mean %.1f  p95 %.1f  (n = %zu, pooled)\n", mean(armAll),
              p95(armAll), armAll.size());
  std::printf("  incl. base s/flower  mean %.1f  p95 %.1f  (mean of seeds; worst seed p95)\n",
              mean(totMeans),
              totP95s.empty() ? 0 : *std::max_element(totP95s.begin(), totP95s.end()));
  std::printf("  mission s / flower   %.1f  (all simulated time / flowers in the box)\n",
              mean(missionPer));
  std::printf("  plant contacts       %d (%.1f per seed)\n", contactSum,
              static_cast<double>(contactSum) / success.size());
  std::printf("  wall time            %.0f s total, sim %.0f s, real-time factor %.1f x\n", wallSum,
              simSum, wallSum > 0 ? simSum / wallSum : 0);
  std::printf("\nanchors (s per flower / success):\n");
  std::printf("  thesis simulation, ground-truth poses   ~25 s\n");
  std::printf("  SWEEPER (sweet pepper, field)           24 s/fruit, 61 %%\n");
  std::printf("  human picker                            ~6 s\n");
  std::printf(
      "  issue 7 goals: >= 95 %%, arm <= 6 s, mission <= 10 s incl. driving, 0 wrong, "
      ">= 10x real time\n");
  std::printf(
      "  fiore (this run)                        arm %.1f s, incl. base %.1f s, %.1f %%, "
      "%.1fx\n",
      mean(armAll), mean(totMeans), ripeSum ? 100.0 * boxSum / ripeSum : 0.0,
      wallSum > 0 ? simSum / wallSum : 0);
  return failures ? 1 : 0;
}
