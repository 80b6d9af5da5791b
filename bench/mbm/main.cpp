// fiore_bench_mbm: MotionBenchMaker (Panda) — our planner vs OMPL RRTConnect + FCL in one run.
// Same options as `fiore bench mbm` (see --help); the work is in mbm_runner.cpp.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "bench/mbm/mbm_runner.hpp"
#include "core/error.hpp"

namespace {

void usage() {
  std::printf(
      "usage: fiore_bench_mbm [--data DIR] [--cache DIR] [--out DIR] [--scene NAME]...\n"
      "                       [--limit N] [--time-limit S] [--edge-resolution RAD] [--range R]\n"
      "                       [--recheck-resolution RAD] [--sphere-resolution M]\n"
      "                       [--cluster-resolution M] [--with-sphere-checker] [--with-tight]\n"
      "                       [--fast-cell M] [--fast-cluster-cell M]\n"
      "                       [--certify-resolution RAD (0: off)] [--no-direct]\n"
      "                       [--max-spheres N] [--seed N] [--no-baseline] [--verbose]\n"
      "                       [--edge-block N] [--retry-fraction F] [--no-table-exact]\n"
      "                       [--exact-cache-slots N] [--fine-cell M]\n");
}

}  // namespace

int main(int argc, char** argv) {
  fiore::bench::MbmOptions o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "fiore_bench_mbm: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    try {
      if (a == "--data")
        o.dataDir = value();
      else if (a == "--cache")
        o.cacheDir = value();
      else if (a == "--out")
        o.outDir = value();
      else if (a == "--scene")
        o.scenes.push_back(value());
      else if (a == "--limit")
        o.limit = std::stoi(value());
      else if (a == "--time-limit")
        o.timeLimit = std::stod(value());
      else if (a == "--edge-resolution")
        o.edgeResolution = std::stod(value());
      else if (a == "--range")
        o.range = std::stod(value());
      else if (a == "--recheck-resolution")
        o.recheckResolution = std::stod(value());
      else if (a == "--sphere-resolution")
        o.sphereResolution = std::stod(value());
      else if (a == "--cluster-resolution")
        o.clusterResolution = std::stod(value());
      else if (a == "--certify-resolution")
        o.certifyResolution = std::stod(value());
      else if (a == "--no-direct")
        o.directConnect = false;
      else if (a == "--edge-block")
        o.edgeBlock = std::stoi(value());
      else if (a == "--retry-fraction")
        o.retryFraction = std::stod(value());
      else if (a == "--exact-cache-slots")
        o.exactCacheSlots = std::stoi(value());
      else if (a == "--fine-cell")
        o.fineCell = std::stod(value());
      else if (a == "--no-table-exact")
        o.tableExact = false;
      else if (a == "--with-tight")
        o.withTight = true;
      else if (a == "--fast-cell")
        o.fastCell = std::stod(value());
      else if (a == "--fast-cluster-cell")
        o.fastClusterCell = std::stod(value());
      else if (a == "--with-sphere-checker")
        o.withSphereChecker = true;
      else if (a == "--max-spheres")
        o.maxSpheresPerGeometry = std::stoi(value());
      else if (a == "--seed")
        o.seed = std::stoull(value());
      else if (a == "--no-baseline")
        o.baseline = false;
      else if (a == "--verbose")
        o.verbose = true;
      else if (a == "-h" || a == "--help") {
        usage();
        return 0;
      } else {
        std::fprintf(stderr, "fiore_bench_mbm: unknown argument '%s'\n", a.c_str());
        usage();
        return 2;
      }
    } catch (const std::logic_error&) {
      std::fprintf(stderr, "fiore_bench_mbm: bad value for %s\n", a.c_str());
      return 2;
    }
  }
  try {
    return fiore::bench::runMbm(o);
  } catch (const fiore::Error& e) {
    std::fprintf(stderr, "fiore_bench_mbm: %s\n", e.what());
    return 3;
  }
}
