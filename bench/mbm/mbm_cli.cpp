#include "bench/mbm/mbm_cli.hpp"

#include <CLI/CLI.hpp>

#include "bench/mbm/mbm_runner.hpp"

namespace fiore::bench {

void addMbmOptions(CLI::App& c, MbmOptions& o) {
  c.add_option("--data", o.dataDir, "Dir with problems.tar.bz2, panda.urdf/.srdf")
      ->capture_default_str();
  c.add_option("--cache", o.cacheDir, "Where problems are extracted")->capture_default_str();
  c.add_option("--out", o.outDir, "OMPL benchmark logs (Planner Arena)")->capture_default_str();
  c.add_option("--scene", o.scenes, "Scene(s) to run, e.g. box (default: all seven)");
  c.add_option("--limit", o.limit, "Problems per scene (0 = all 100)")
      ->capture_default_str()
      ->check(CLI::Range(0, 100));
  c.add_option("--time-limit", o.timeLimit, "Seconds per problem and planner")
      ->capture_default_str()
      ->check(CLI::Range(0.001, 600.0));
  c.add_option("--cpu-time-limit", o.cpuTimeLimit,
               "Ours: also stop at this planning thread CPU time (s; 0 = off; A/B under load)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 600.0));
  c.add_option("--seed", o.seed, "Random seed of both planners")->capture_default_str();
  c.add_flag("!--no-baseline", o.baseline, "Skip OMPL RRTConnect + FCL");
  c.add_flag("--per-problem,--verbose", o.verbose, "One line per problem and planner");

  // Shared by both planners: the comparison is about collision checking, not tuning.
  c.add_option("--edge-resolution", o.edgeResolution, "Edge check step (rad), both planners")
      ->capture_default_str()
      ->check(CLI::Range(1e-4, 1.0));
  c.add_option("--range", o.range, "RRTConnect range (0 = OMPL default), both planners")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 100.0));
  c.add_option("--recheck-resolution", o.recheckResolution, "Dense FCL re-check step (rad)")
      ->capture_default_str()
      ->check(CLI::Range(1e-5, 1.0));

  // Our planner (RRT-Connect over the chain sphere checker).
  c.add_flag("!--no-direct", o.directConnect, "Do not try the straight edge before sampling");
  c.add_option("--certify-resolution", o.certifyResolution,
               "Certify returned paths at this step (rad; 0 = off)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  c.add_option("--fast-cell", o.fastCell, "Mesh cover voxel of the chain sphere checker (m)")
      ->capture_default_str()
      ->check(CLI::Range(1e-4, 1.0));
  c.add_option("--fast-cluster-cell", o.fastClusterCell, "Its cluster voxel (m)")
      ->capture_default_str()
      ->check(CLI::Range(1e-4, 1.0));
  c.add_option("--edge-block", o.edgeBlock, "Edge samples tested as one group (-1 = default)")
      ->capture_default_str()
      ->check(CLI::Range(-1, 1024));
  c.add_option("--retry-fraction", o.retryFraction,
               "Retry blocked extensions at this step fraction (-1 = default, 0 = off)")
      ->capture_default_str()
      ->check(CLI::Range(-1.0, 1.0));
  c.add_option("--root-retry-fraction", o.rootRetryFraction,
               "Retry blocked extensions of a root-only tree at this step fraction (-1 = "
               "default, 0 = off)")
      ->capture_default_str()
      ->check(CLI::Range(-1.0, 1.0));
  c.add_option("--pocket-min-scale", o.pocketMinScale,
               "Pocket escape: smallest per-node step scale (-1 = default, 0 = off)")
      ->capture_default_str()
      ->check(CLI::Range(-1.0, 1.0));
  c.add_option("--pocket-failures", o.pocketFailures,
               "Pocket escape: blocked extensions before a node's step halves (-1 = default)")
      ->capture_default_str()
      ->check(CLI::Range(-1, 1000));
  c.add_option("--pocket-connect", o.pocketConnect,
               "Pocket escape: blocked connection steps count too (-1 = default, 0 / 1)")
      ->capture_default_str()
      ->check(CLI::Range(-1, 1));
  c.add_option("--exact-cache-slots", o.exactCacheSlots,
               "Remembered FCL distances per pair (-1 = default)")
      ->capture_default_str()
      ->check(CLI::Range(-1, 1 << 16));
  c.add_option("--fine-cell", o.fineCell, "Fine cover voxel (m; -1 = default, 0 = off)")
      ->capture_default_str()
      ->check(CLI::Range(-1.0, 1.0));
  c.add_flag("!--no-table-exact", o.tableExact, "Self-pair tables without exact FCL bounds");
  c.add_flag("!--no-hull", o.hullBounds, "Ours without the convex-hull GJK tier");
  c.add_option("--hull-pieces", o.hullPieces,
               "Convex pieces of non-convex link meshes (-1 = default, 0 = off)")
      ->capture_default_str()
      ->check(CLI::Range(-1, 4096));

  // Sessions 1-3's OMPL planner over planner/collision-style tight sphere checkers.
  c.add_flag("--with-tight", o.withTight,
             "Also run OMPL RRTConnect over the tight sphere checker (sessions 1-3's planner)");
  c.add_flag("--with-sphere-checker", o.withSphereChecker,
             "Also run OMPL over the tight sphere checker without exact FCL confirmation");
  c.add_option("--sphere-resolution", o.sphereResolution, "Tight checker surface voxel (m)")
      ->capture_default_str()
      ->check(CLI::Range(1e-4, 1.0));
  c.add_option("--cluster-resolution", o.clusterResolution, "Tight checker cluster voxel (m)")
      ->capture_default_str()
      ->check(CLI::Range(1e-4, 1.0));
}

}  // namespace fiore::bench
