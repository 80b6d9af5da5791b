// fiore_bench_mbm: MotionBenchMaker (Panda) — our planner vs OMPL RRTConnect + FCL in one run.
// The same options as `fiore bench mbm` (mbm_cli.cpp); the work is in mbm_runner.cpp.
#include <CLI/CLI.hpp>
#include <cstdio>

#include "bench/mbm/mbm_cli.hpp"
#include "bench/mbm/mbm_runner.hpp"
#include "core/error.hpp"

int main(int argc, char** argv) {
  CLI::App app{"MotionBenchMaker (Panda): our planner vs OMPL RRTConnect + FCL, same run",
               "fiore_bench_mbm"};
  fiore::bench::MbmOptions options;
  fiore::bench::addMbmOptions(app, options);
  CLI11_PARSE(app, argc, argv);
  try {
    return fiore::bench::runMbm(options);
  } catch (const fiore::Error& e) {
    std::fprintf(stderr, "fiore_bench_mbm: %s\n", e.what());
    return 3;
  }
}
