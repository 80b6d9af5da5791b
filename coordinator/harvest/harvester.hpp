#pragma once
// coordinator/harvest: the arm + camera skills of the picking mission (thesis chapter 2 flow
// chart, blocks "look" ... "go home"; sections 4.3-4.4). Survey a plant from the aisle stop,
// then, after the lateral approach, harvest its ripe flowers into the collection box.
//
// Nothing here is steered by ground truth: every target comes from the RGB-D camera through
// perception; the camera pose in map is the coordinator's base estimate composed with the arm's
// forward kinematics (joint states) and the camera mount. The planner's collision scene holds the
// greenhouse and the plants' stems and leaves as map geometry, never the flowers from the world
// files (perceived flowers are added instead). The robot is reached only through
// core/robot_interface.hpp. Bullet/OMPL/OpenCV stay behind the pimpl.

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/robot_interface.hpp"

namespace fiore::robots {
struct RobotDescription;
}
namespace fiore::worlds {
struct LoadedWorld;
}

namespace fiore::coordinator {

struct HarvestOptions {
  double eta = 0.35;         // m, pre-approach offset (thesis 0.30-0.40)
  int surveyViewpoints = 2;  // far views per plant at the stop (>= 2, thesis block "look")
  int maxReobserve = 1, maxReplan = 2, maxRegrasp = 1, maxCutRetries = 1;  // bounded retries
  double stepTimeout = 20.0;  // s of robot time per step before it is abandoned
  std::string plannerId = "RRTConnect";
  double planningTime = 30.0;  // s, wall-clock backstop of the planningChecks budget (below)
  double velocityScaling = 1.0, accelerationScaling = 1.0;
  int forcedPlannerTimeouts = 0;  // fault injection: the first N arm plans get 1e-4 s (a real
                                  // OMPL timeout)
  // Fault injection: the first N plans home of a safe state (end of harvest(), safeState())
  // fail as timeouts, so the arm retraces its moves since home instead.
  int forcedSafeStatePlanFailures = 0;
  std::string overlayDir;  // close-view overlay PNGs written here ("" = none)
  // Additions beyond the published minimum (defaults keep the contract's behaviour).
  double cutFromFlower = 0.05;  // m, grasp point behind the bloom along the peduncle axis
  bool allowLeafContactOnApproach = true;  // leaves are flexible: contacts are measured damage
  // When the close views see a ripe bloom but never its peduncle: estimate the axis from the
  // stem (map geometry) toward the flower at the world's middle peduncle elevation.
  bool peduncleFallback = true;
  // m: the grasp frame (tool0, the jaw tips; jaws span tool z -0.045 .. +0.010) lies this far
  // beyond the cut point along the approach. 0.02 (peduncle mid-jaw) measured worse: the open
  // blade, reaching 0.04 past the tips, then hits the stem on short peduncles. A re-grasp after
  // a miss adds +0.012, then -0.012 m.
  double graspDepth = 0.0;
  // Pre-grasp candidates (approach directions whose straight approach is clear) tried in turn
  // when planning to one fails (>= 1).
  int preGraspCandidates = 3;
  // Seeds the arm planner: the n-th plan request of this harvester samples from (seed, n)
  // (MotionPlanRequest::seed), so the same world, seed and options repeat the same plans as
  // long as no search ends on the wall clock (a planning timeout under load still can).
  unsigned seed = 1;
  // Close views from pre-approach poses (tool in the grasp orientation expected from the stem,
  // flower in view; see harvester.cpp alignedViews), the eta viewpoints only when none is
  // reachable. false: the eta viewpoints looking at the flower centre.
  bool alignedCloseView = true;
  // N, the jaws' force limit while closing on a peduncle still on its stem, then after the cut.
  // The linked jaws centre on the tool axis: the first jaw to touch pushes the peduncle sideways
  // with up to this force, loading the stem joint (twin: peduncle break force 5 N, moment
  // 0.3 N m). Measured on the scenario worlds, OMPL seeds 1-3: 15 N tore 2-4 flowers per plant
  // in the jaws (2-3 of 6 harvested), 2.5 N 4 of 6, 1.5 N 5 of 6.
  double graspForce = 1.5;
  double holdForce = 15.0;
  // When the straight joint move to the box (or a close view) collides: two straight moves
  // through a via configuration (a subset of the joints moved first) before a sampled plan.
  bool viaMoves = true;
  // The survey's small (not ripe) blooms become obstacles in the planner's scene (4 cm spheres
  // like the perceived targets'), never targets. Measured on the scenario worlds, OMPL seeds
  // 1-7: flowers torn off 14 instead of 18 (the unripe b0_p02_f2 of seed 23 no longer, 4 of 7
  // runs before), ripe in the box 32 instead of 34 of 42 (2 more dropped in transit). Off until
  // measured on the default mission.
  bool smallBloomsAsObstacles = false;
  // The collision checker of the planner's scene: false = FCL; true = the sphere checker with
  // every flagged pair confirmed by FCL (the same answers) whose clearance bounds let the
  // planner skip edge states certified free (planner/collision/sphere_checker.hpp). Scenario
  // worlds (seeds 11, 23): arm planning 142 + 225 ms wall instead of 2931 + 4699 ms, the same
  // outcomes; but the default mission ran 3x slower in wall time (x0.9 real time after 4 of 40
  // plants): the checker is rebuilt with every scene change (2-3 per flower) and its world
  // distance field spans the greenhouse. Session 7: the fields now span the arm's reach and are
  // reused across scene changes (planner/collision README); default mission (20000-query
  // budget): planning 23 s wall instead of 441 s, 4.7x instead of 2.0x real time, 75 instead
  // of 79 of 102 ripe in the box (one run each, loaded machine); the lead's quiet runs of the
  // same tree: 76 and 76 of 102, 26.2x instead of 14.0x real time, planning 4 s instead of 73 s
  // wall; but generated world seed 5: 51 against 56 of 79 (sum of the four pairs measured: 202
  // against 211). Off until several seeds show the harvest equal
  // (FIORE_HARVEST_SPHERE_CHECKER=1 turns it on).
  bool sphereChecker = false;
  // > 0: every arm plan's OMPL search also ends after this many collision queries
  // (MotionPlanRequest::max_state_checks; reported as a timeout, re-planned as one), with
  // planningTime kept as a wall-clock backstop. With a budget that binds before the clock,
  // seeded harvests repeat even on a loaded machine. 0: the clock (planningTime) alone.
  // Session 7 default 20000 (with the 30 s backstop): the default mission repeated bit for bit
  // under load and harvested as the 1 s clock did (79 of 102 both; planning wall time 338-441 s
  // instead of 193 s on a machine loaded 8-12 on 2 cores, where a search checks 8000-12000
  // states per second). The clock alone as before: planningChecks = 0, planningTime = 1.
  long planningChecks = 20000;
  // Session 7: the move home (end of harvest(), safeState()) and to the pre-grasp as the
  // straight joint edge when free, else two straight moves through a via (viaMoves), before a
  // sampled plan (false: planned directly, the planner's own straight edge first).
  bool fastHome = true;
  bool fastPreGrasp = true;
  // The straight moves along the approach line (approach, retreats) may leave a stem contact
  // the arm is already in (a blade left on the stem after a failed cut: before, every later
  // plan of that flower failed with the start state in collision).
  bool leaveStemContact = true;
  // Session 8: every bloom the camera has seen (survey, sweep and close views; any plant, any
  // type, ripe or not), merged across views in map frame, is a bloomRadius sphere
  // ("bloom/<n>") in the planner's scene while within reach, until it is cut. Before, only the
  // current plant's ripe candidates were ("perceived/<n>"): the moves to close views, pre-grasps,
  // the box and home swept through the neighbours' and the unripe blooms and tore them off.
  // Like the perceived targets they are passable only on the last pass of an approach search
  // and on the last re-plan of a joint move (FIORE_HARVEST_BLOOM_MEMORY=0|1 overrides).
  bool bloomMemory = false;
  double bloomRadius = 0.04;  // m, about the visible surface's centre (in (0, 0.1])
};

struct FlowerAttempt {
  std::string label;  // the coordinator's own id, e.g. "b0_p03#2"
  std::string plantId;
  Vec3 p_Map_Flower = Vec3::Zero();  // where perception put the flower
  Vec3 p_Map_Cut = Vec3::Zero();     // refined cut point (close view)
  bool believedRipe = false;
  double confidence = 0;
  std::string result;  // "harvested" | "failed" | "skipped"
  std::string reason;  // "" or e.g. "not_ripe", "no_ik", "plan_failed", "plan_timeout",
                       // "approach_blocked", "grasp_missed", "cut_failed", "dropped",
                       // "frame_dropped", "not_confirmed", "timeout"
  int attempts = 0;
  double startTime = 0, endTime = 0;        // robot clock
  double perceptionMs = 0, planningMs = 0;  // wall
  std::vector<std::string> overlays;        // PNG paths
};

struct PlantSurvey {
  int views = 0;
  int detections = 0;
  bool flowersSeen = false;
  std::vector<Vec3> p_Map_Candidates;  // flowers merged across views, map frame
  std::string failure;                 // "" or why the survey could not run
};

struct HarvestStats {
  int surveys = 0, surveyViews = 0;
  int flowersSeen = 0, attempted = 0, harvested = 0, failed = 0, skipped = 0;
  int captures = 0, frameDrops = 0;
  int plans = 0, planFailures = 0, planTimeouts = 0, replans = 0;
  int reobservations = 0, regrasps = 0, cutRetries = 0;
  // Safe states reached by running the moves since home backwards (planning home had failed).
  int homeRetraces = 0;
  double planningMs = 0, perceptionMs = 0;  // wall, summed
  double armSeconds = 0;                    // robot clock spent in survey/harvest/safeState
  double harvestArmSeconds = 0;             // robot clock inside harvest() only
  // Robot-clock seconds per phase of the arm's work (survey, sweep, close_view, pre_grasp,
  // approach, grasp, cut, retreat, to_box, release, home, other): where the cycle time goes.
  std::map<std::string, double> phaseSeconds;
};

class Harvester {
 public:
  // world: the greenhouse as the robot knows it (models for the collision scene, floor map); its
  // truth.flowers may be empty and is never used. basePose: the coordinator's localization
  // estimate of base_link in map (the base does not move during a call).
  Harvester(RobotInterface& robot, const robots::RobotDescription& description,
            const worlds::LoadedWorld& world, HarvestOptions options,
            std::function<Pose2D()> basePose);
  ~Harvester();
  Harvester(const Harvester&) = delete;
  Harvester& operator=(const Harvester&) = delete;

  // At the aisle stop: far views from >= surveyViewpoints viewpoints; the arm ends at a safe pose
  // (home). side: +1 the plant is on the base's left (+y of base_link), -1 on its right.
  // endAtHome = false: the arm stays at the last view (it must not drive like that); the next
  // survey() or harvest() call starts from the current joints, so two plants of one stop are
  // surveyed without the move home between them. The views' order, rolls and IK branches are
  // chosen for the shortest chain of moves from the current joints (through home when
  // endAtHome).
  PlantSurvey survey(const std::string& plantId, int side, bool endAtHome = true);

  // After the lateral approach: every flower of the plant seen from here is attempted (believed
  // ripe) or skipped (not ripe); onAttempt is called as each outcome is known.
  std::vector<FlowerAttempt> harvest(const std::string& plantId, int side,
                                     const std::function<void(const FlowerAttempt&)>& onAttempt);

  // As above, but only the flowers near the listed map points (for a retry from a shifted base
  // pose): a flower perceived (survey, sweep or a close view on the way) farther than `radius`
  // from every point of p_Map_OnlyNear is neither attempted nor reported; an empty list attempts
  // nothing (and does not move the arm). radius must be in (0, 1] m.
  std::vector<FlowerAttempt> harvest(const std::string& plantId, int side,
                                     const std::function<void(const FlowerAttempt&)>& onAttempt,
                                     const std::vector<Vec3>& p_Map_OnlyNear, double radius = 0.06);

  // Arm to home (planned, collision-free), gripper open, cutter open.
  void safeState();

  HarvestStats stats() const;

  // Session 8 (HarvestOptions::bloomMemory): the blooms perceived so far and still on their
  // plants as far as the harvester knows (map frame; empty with the option off).
  std::vector<Vec3> rememberedBlooms() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fiore::coordinator
