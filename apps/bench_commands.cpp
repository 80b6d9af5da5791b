#include "apps/bench_commands.hpp"

#include "bench/mbm/mbm_runner.hpp"

namespace fiore::apps {

int benchMbm(const BenchMbmOptions& in) {
  bench::MbmOptions o;
  o.dataDir = in.dataDir;
  o.cacheDir = in.cacheDir;
  o.outDir = in.outDir;
  o.scenes = in.scenes;
  o.limit = in.limit;
  o.timeLimit = in.timeLimit;
  o.baseline = !in.noBaseline;
  o.withSphereChecker = in.withSphereChecker;
  o.withTight = in.withTight;
  o.edgeResolution = in.edgeResolution;
  o.range = in.range;
  o.seed = in.seed;
  o.verbose = in.verbose;
  return bench::runMbm(o);
}

}  // namespace fiore::apps
