#pragma once
// MotionBenchMaker (Panda, 7 scenes x 100 problems) through fiore's MoveIt input: our default
// planner (planner/moveit/sphere_rrt.hpp: RRT-Connect over the chain sphere checker, robot side
// built once per run, edges certified continuously) and the OMPL RRTConnect + FCL
// baseline configured as MoveIt would, on every problem in the same run. Every returned path is
// re-checked densely with FCL against the exact meshes; a colliding path is a failure, printed
// loudly. Shared by the fiore_bench_mbm executable and `fiore bench mbm`.

#include <cstdint>
#include <string>
#include <vector>

namespace fiore::bench {

struct MbmOptions {
  std::string dataDir = "/work/shared/benchmarks/mbm-panda";  // problems.tar.bz2, panda.*
  std::string cacheDir = "build/mbm-cache";                   // problems/ extracted here
  std::string outDir = "out/bench";                           // OMPL benchmark logs
  std::vector<std::string> scenes;  // empty = all seven; names with or without "_panda"
  int limit = 0;                    // problems per scene, 0 = all
  double timeLimit = 1.0;           // s per problem and planner
  double cpuTimeLimit = 0.0;        // ours: s of planning thread CPU (0: off; A/B under load)
  bool baseline = true;             // also run OMPL RRTConnect + FCL
  // Shared by both planners (the comparison is about collision checking, not tuning).
  double edgeResolution = 0.01;       // rad, L2 joint step between checked edge states
  double range = 0.0;                 // RRTConnect range, 0 = OMPL's default (MoveIt's too)
  double recheckResolution = 0.0025;  // rad, dense FCL re-check step (finer than certify)
  // Ours only (the baseline runs as MoveIt does): try the straight edge before sampling, and
  // certify the returned path at this resolution (rad; 0 = off) with repair.
  bool directConnect = true;
  double certifyResolution = 0.005;
  // The OMPL planner with planner/collision's sphere checker (surface covers, clusters, exact
  // FCL confirmation; planner/moveit/tight_sphere_checker.hpp), run with withTight.
  double sphereResolution = 0.03;   // m, surface cover voxel
  double clusterResolution = 0.08;  // m, cluster voxel
  // Also run the same sphere checker without the exact confirmation (spheres alone).
  bool withSphereChecker = false;
  // Our default planner: RRT-Connect over the chain sphere checker (planner/moveit/
  // sphere_rrt.hpp; robot side built once, edges certified continuously). The OMPL planner
  // with the tight sphere checker (above) runs too when withTight is set.
  bool withTight = false;
  double fastCell = 0.01;         // m, mesh cover voxel of the chain sphere checker
  double fastClusterCell = 0.08;  // m, its cluster voxel
  // Its edge sample groups, short retries of blocked extensions and exact pair-table bounds
  // (ChainSphereOptions::edgeBlock / tableExact, SphereRrtOptions::retry_fraction; -1: the
  // library's default).
  int edgeBlock = -1;
  int exactCacheSlots = -1;  // ChainSphereOptions::exactCacheSlots, -1: default
  double fineCell = -1;      // ChainSphereOptions::fineCell (m), -1: default, 0: off
  double retryFraction = -1;
  double rootRetryFraction = -1;  // SphereRrtOptions::root_retry_fraction, -1: default
  double pocketMinScale = -1;     // SphereRrtOptions::pocket_min_scale, -1: default, 0: off
  int pocketFailures = -1;        // SphereRrtOptions::pocket_failures, -1: default
  int pocketConnect = -1;         // SphereRrtOptions::pocket_connect, -1: default, 0 / 1
  bool tableExact = true;
  bool hullBounds = true;  // ChainSphereOptions::hullBounds
  int hullPieces = -1;     // ChainSphereOptions::hullMaxPieces, -1: default, 0: off
  std::uint64_t seed = 1;
  bool verbose = false;  // one line per problem
};

// Returns 0 when every planner's returned paths were collision-free, 1 when any path collided
// (or a problem file could not be read), after printing the tables.
int runMbm(const MbmOptions& options);

}  // namespace fiore::bench
