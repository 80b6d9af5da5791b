#pragma once
// The picking mission: the state machine of the thesis' chapter 2 flow chart (blocks 1-22),
// against core's RobotInterface only (never the twin).
//
//   start (1) -> for each plant stop, serpentine along the aisles:
//     drive along the roadmap path (2): time law + tracking controller closed around the
//       Localizer's estimate (odometry predicted every control step, laser corrections at
//       ~7 Hz); the laser's unexplained points inside the path corridor mean a blocked aisle:
//       the obstacle goes into the mission's copy of the floor map, the roadmap is rebuilt and
//       the leg re-planned; an unreachable stop is skipped with its reason;
//     survey (3-5): the camera looks at the plant from >= 2 viewpoints;
//     flowers seen? (6) -> lateral approach (8) -> harvest each (7, 9-18) -> retreat;
//     next plant (19), next row (20);
//   battery low (the charge needed to get back to the dock from the next stop, measured
//     consumption, safety factor) -> return to the dock, recharge, resume where it stopped;
//   return to the dock (21), safe state (arm home, gripper and cutter open, base stopped) (22).
//
// Every transition, stop, flower outcome and pose is written to the Journal as it happens;
// run() on a journal holding a running mission (MissionOptions::resume) continues it with the
// unvisited stops only. No ground truth steers it: the world it is given has its flowers
// removed before anything sees it; the optional Referee is asked only to score.

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "coordinator/harvest/harvester.hpp"
#include "coordinator/journal/journal.hpp"
#include "coordinator/journal/referee.hpp"
#include "coordinator/localization/localizer.hpp"
#include "coordinator/mission/mission_plan.hpp"
#include "core/geometry.hpp"
#include "core/robot_interface.hpp"

namespace fiore::robots {
struct RobotDescription;
}
namespace fiore::worlds {
struct LoadedWorld;
}

namespace fiore::coordinator {

struct MissionOptions {
  int maxPlants = 0;    // 0 = every plant of the world; else the first N plants in visiting order
  bool resume = false;  // continue the journal's running mission (error when there is none)
  std::string backend = "twin";
  std::string configJson = "{}";  // journaled with the mission
  Pose X_Base_Laser = Pose(Eigen::Translation3d(0.42, 0.0, 0.30));

  // ---- base control
  double controlPeriod = 0.05;  // s, tracking controller + odometry prediction
  double laserPeriod = 0.15;    // s between laser corrections (~7 Hz)
  double posePeriod = 1.0;      // s between journaled pose samples
  double cruiseSpeed = 0.0;     // m/s; <= 0: the robot description's cruise speed
  // m/s on roadmap legs whose platform clearance allows it (legSpeed: cruise below 0.25 m of
  // clearance, this from 0.45 m); <= 0: 0.9 x the description's maximum speed (the tracking
  // law keeps the rest to correct errors). Set it to the cruise speed to never exceed it.
  double fastSpeed = 0.0;
  // m/s for the lateral approach and retreat (about 0.6 m: the base's acceleration limit, not
  // this speed, bounds their time; 0.25 took 0.75 s longer each way).
  double approachSpeed = 0.5;
  // After the harvest, leave the bed straight for the next stop of the same aisle (one
  // diagonal move) instead of retreating to the aisle line and driving on from there, when
  // canLeaveBedForNext allows it (the platform never gets closer to an obstacle than at the bed;
  // the detected obstacles are in the map it checks). The leg checks its corridor; a face seen
  // on it is boxed along the face (corridorBlocked), not in the leg's diagonal frame, whose box
  // jutted out over the robot and made the return to the dock unreachable
  // (MissionScenario.BlockedAisleIsDetectedAndReplanned, when this was first turned on).
  bool leaveBedDirect = true;
  double turnRateFraction = 0.9;      // of the maximum yaw rate for turns in place (was 0.6)
  double positionTolerance = 0.03;    // m at the end of a leg
  double headingTolerance = 0.03;     // rad
  double settleTimeout = 6.0;         // s after the time law ends
  double maxTrackingError = 0.6;      // m: beyond it the leg is aborted and re-planned
  int maxLegAttempts = 4;             // re-plans per leg (blocked aisle, divergence, timeout)
  bool turnToTravelDirection = true;  // heading 0 / pi along the aisle (laser sees ahead)
  // One stop (one leg, lateral approach and retreat) for two neighbouring plants of a bed whose
  // stems are at most this far apart (groupStops); 0: one stop per plant and aisle.
  double pairPlantsWithin = 0.6;
  // m: arrival tolerance of the lateral approach, the retreat and the leg from the bed side
  // (where the base ends there only sets where the arm works from, read from the estimate).
  double approachTolerance = 0.05;
  // m kept between the platform side and the tub at the end of the lateral approach
  // (planner::LateralApproachOptions::standOff; the canopy is passable). Config key
  // "approach_stand_off". Session 8: 0.20 instead of the planner's 0.10 (full missions, default
  // world and seeds 1, 2: 201 instead of 191 of 272 ripe in the box, 0 wrong, fewer flowers
  // knocked off; docs/MISSION.md).
  double approachStandOff = 0.20;
  // ---- safety interlock
  // rad: before any base motion (every roadmap leg, approach, retreat, turn, escape) each
  // measured arm joint must be within this of the SRDF "home" state; else the mission calls
  // Harvester::safeState() (journaled "arm_not_stowed") and, when the arm is still out, the
  // motion is refused ("base_motion_refused"; fiore::Error kUnsupported for that step).
  double stowedTolerance = 0.05;
  // ---- retries from a shifted base pose
  // Flowers whose attempt from the stop's bed-side pose ended with one of retryReasons are
  // retried once, per plant, from a pose moved along the bed (shiftAlongBed: the shoulder
  // abreast of them, |shift| in [retryMinShift, retryMaxShift] m); the harvester then attempts
  // only the flowers within retryRadius of where they were perceived. Off by default: in the
  // default greenhouse (one run) 0 of 29 retried flowers reached the box, while the retries
  // cost 6 s of mission per harvested flower and knocked more flowers off (docs/MISSION.md).
  bool retryShifted = false;
  std::vector<std::string> retryReasons{"approach_blocked", "plan_failed", "no_ik", "plan_timeout",
                                        "unreachable"};
  double retryMinShift = 0.12, retryMaxShift = 0.30, retryRadius = 0.06;

  // ---- battery
  double lowBattery = 0.20;             // state of charge to keep in reserve when back at the dock
  double resumeBattery = 0.95;          // charge to this before resuming
  double batterySafety = 2.0;           // factor on the estimated return charge
  double priorSocPerSecond = 1.5e-4;    // consumption assumed until measured (1/s)
  double chargeTimeout = 6.0 * 3600.0;  // s of robot time waiting at the dock

  HarvestOptions harvest;
  CorridorOptions corridor;
  LocalizerOptions localizer;
};

struct MissionProgress {
  std::string state;
  int stopsDone = 0, stopsTotal = 0;
  int plantsDone = 0, plantsTotal = 0;
  int harvested = 0, attempted = 0, failed = 0;
  double simTime = 0;   // mission sim seconds (over sessions)
  double wallTime = 0;  // this session, s
  double battery = 0;
};

struct MissionHooks {
  // Called at every journaled transition (and at least once per simulated second of driving).
  std::function<void(const MissionProgress&)> progress;
  // Called at every transition with its state name and the stop it concerns (nullptr when
  // none): apps uses it to inject twin-side faults at the right moment (a blocked aisle).
  std::function<void(const std::string& state, const StopTask* stop)> onTransition;
  // Polled at every transition and step boundary (before a stop, before its survey, approach
  // and harvest, while charging): once it returns true the mission starts nothing new, retreats
  // from the bed if it approached it, returns to the dock and puts the robot in its safe state
  // (MissionResult::cancelled, journal status "cancelled"). A harvest under way finishes first.
  std::function<bool()> cancelRequested;
};

struct MissionResult {
  std::int64_t mission = 0;
  std::string status;  // "finished", "cancelled" or "... away from the dock: <why>"
  bool atDock = false;
  bool cancelled = false;  // MissionHooks::cancelRequested stopped it early
  int stopsVisited = 0, stopsSkipped = 0;
  int harvestedBelieved = 0, attempted = 0;
  int recharges = 0, replans = 0, obstaclesAdded = 0;
  double simSeconds = 0, wallSeconds = 0;
  std::vector<std::string> overlays;
  HarvestStats harvest;
  std::vector<std::pair<std::string, std::string>> skipped;  // stop key, reason
};

class Mission {
 public:
  // world: the greenhouse (its truth.flowers are discarded here). Throws fiore::Error for bad
  // options or an unusable map (kInvalidArgument), a resume without a running mission.
  Mission(RobotInterface& robot, const robots::RobotDescription& description,
          const worlds::LoadedWorld& world, Journal& journal, const Referee* referee,
          MissionOptions options, MissionHooks hooks = {});
  ~Mission();
  Mission(const Mission&) = delete;
  Mission& operator=(const Mission&) = delete;

  // Runs to the end (always back at the dock in a safe state unless the robot fails).
  MissionResult run();

  // The visiting plan (after construction): stops in order, with skip reasons.
  const std::vector<StopTask>& plan() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fiore::coordinator
