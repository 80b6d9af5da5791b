#pragma once
// `fiore bench ...` subcommands. Parsing lives in main.cpp; these take plain options.
#include <cstdint>
#include <string>
#include <vector>

namespace fiore::apps {

struct BenchMbmOptions {
  std::string dataDir = "/work/shared/benchmarks/mbm-panda";  // problems.tar.bz2 + panda.*
  std::string cacheDir = "build/mbm-cache";                   // extracted problems
  std::string outDir = "out/bench";                           // OMPL benchmark logs
  std::vector<std::string> scenes;                            // empty = all seven
  int limit = 0;                                              // problems per scene, 0 = all
  double timeLimit = 1.0;                                     // s per problem and planner
  bool noBaseline = false;                                    // skip OMPL + FCL
  bool withSphereChecker = false;  // also planner/collision's sphere checker
  bool withTight = false;          // also sessions 1-3's OMPL planner + tight sphere checker
  double edgeResolution = 0.01;    // rad
  double range = 0.0;              // RRTConnect range, 0 = OMPL default
  std::uint64_t seed = 1;
  bool verbose = false;
};
// MotionBenchMaker (Panda): our planner vs OMPL RRTConnect + FCL; tables on stdout, OMPL logs
// in outDir. Exit 0, or 1 when a returned path collided or a problem could not be read.
int benchMbm(const BenchMbmOptions& options);

}  // namespace fiore::apps
