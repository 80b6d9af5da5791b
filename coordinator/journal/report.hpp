#pragma once
// The end-of-mission report, built from the journal (so it covers every session of a resumed
// mission) plus what only the running mission knows at the end (the referee's final view of the
// world). JSON for machines, a plain-text summary for the grower, and a top-down PNG of the run.
//
// Judged figures (harvested in the box, missed, wrongly picked, false detections, damage)
// need a referee; without one (live hardware) `judged` is false and the text and JSON say
// "not judged" instead of a number.
//
// Definitions (all times simulated seconds unless named wall):
// - harvested: ripe-or-not flowers whose final referee status is "in_box", plus flowers the
//   journal recorded "in_box" in an earlier session (a restarted twin no longer knows them).
// - attempted: flower labels with a record of attempts > 0; detected: distinct labels.
// - missed: ripe flowers not harvested, grouped by reason: the last record's reason when the
//   robot acted on the flower, "lost after cut (<status>)" when believed harvested but not in
//   the box, "knocked off (<status>)", "plant skipped: <reason>", "plant not visited" (still
//   pending), "plant not in the mission plan", else "not detected".
// - wrongly picked: non-ripe flowers that ended cut (free, held or in the box) after an attempt
//   on them, or in the box at all.
// - knocked off: flowers no attempt targeted that ended "free" or "torn" (plant damage).
// - time per harvested flower: arm = FlowerRecord::armSeconds; including base = arm + the
//   plant stop's driveSeconds + surveySeconds shared equally by the flowers harvested there.
//   Only robot-harvested records count (and, when judged, only those the referee put in the box).
// - time by phase: the mission books every simulated second to one phase and journals the
//   sums as "time.<phase>" metric deltas (coordinator/mission): drive (roadmap legs, time law),
//   leave_bed (from the bed side straight to the next stop), retry_shift (along the bed side
//   for a retry), settle (after a time law until
//   within tolerance, coming to rest), turn, approach, retreat, escape, survey, harvest,
//   arm_safe, localize, battery_trip (legs to the charger), charging, return_to_dock, other.
//   "unaccounted" = sim time minus their sum (a killed session's unfinished stop). Groups:
//   arm = survey + harvest + arm_safe; base = the motion phases; battery = battery_trip +
//   charging; per harvested = seconds / harvested flowers counted in the time per flower.
// - p95: nearest rank (the ceil(0.95 n)-th smallest value).
// - localization error: |estimate - truth| in the plane over pose samples with truth.
// - wall time: per session, first session start to the last row written in it (the finish
//   time for the last session when finished, or ReportInputs::wallSeconds); sim time: per session,
//   latest minus earliest sim time of its events and pose samples; real-time factor = sim / wall.

#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "coordinator/journal/journal.hpp"
#include "coordinator/journal/referee.hpp"
#include "core/geometry.hpp"
#include "worlds/world.hpp"

namespace fiore::coordinator {

// What only the mission knows at the end.
struct ReportInputs {
  bool judged = false;                      // a referee existed
  std::vector<RefereeFlower> worldFlowers;  // referee's flowers at the end (final status)
  std::vector<RefereeContact> contacts;     // referee's contacts of the current session
  int flowersInBox = -1;                    // referee's count (-1 unknown)
  double wallSeconds = 0;  // > 0: replaces the journal-derived wall time of the last session
  // Extra metric samples not journaled (merged with the journal's metrics by name).
  std::vector<MetricSample> extraMetrics;
  std::vector<std::string> overlayImages;  // close-view overlay images written by the mission
};

struct Stat {
  int count = 0;
  double mean = 0, p95 = 0, max = 0, min = 0, sum = 0;
};
Stat statOf(std::vector<double> values);  // all zero when empty; nearest-rank p95

struct MissedGroup {
  std::string reason;
  std::vector<std::string> flowerIds;
};

struct ContactKindStats {
  // "stem", "leaves", "flower", "greenhouse", "obstacle", "robot" (self), "other"
  std::string kind;
  int count = 0;
  double maxForce = 0;        // N
  double maxPenetration = 0;  // m
};
// Kind of a referee contact object name ("b0_p03_leaves" -> "leaves", "greenhouse/..." ->
// "greenhouse", "b0_p03_f1", "..._peduncle" and a cut peduncle's "..._stub" -> "flower",
// "_stem"/"_base"/"_string" -> "stem", "obstacle/..." (dropped at run time) -> "obstacle",
// "fiore_mm/..." -> "robot").
std::string contactKind(const std::string& object);

struct PhaseTime {
  std::string phase;
  double seconds = 0;
};
// The group of a time phase: "arm", "base", "battery", "localization" or "other".
std::string phaseGroup(const std::string& phase);

struct MetricSummary {
  std::string name;
  Stat stat;
  double last = 0;
};

// One flower on the map with its outcome.
struct FlowerOutcome {
  std::string id;     // ground-truth id ("" for a false detection or when not judged)
  std::string label;  // robot's label of the last record about it ("" when never detected)
  std::string plantId;
  std::string type;  // ground-truth type ("" when not judged)
  bool ripe = false;
  // "harvested", "failed", "missed", "wrongly_picked", "not_ripe", "knocked_off",
  // "false_detection"; not judged: the robot's own result "harvested", "failed", "skipped"
  std::string outcome;
  std::string reason;
  bool hasTruthCenter = false;
  Vec3 truthCenter = Vec3::Zero();  // referee's centre at the end
  bool hasEstimate = false;
  Vec3 estimate = Vec3::Zero();  // robot's estimate
  // Harvested flowers counted in the time per harvested flower: their arm and including-base
  // seconds (NaN otherwise).
  double armSeconds = NAN, totalSeconds = NAN;
};

// One visit of a plant stop: where the base stood when its first survey began (the pose sample
// journaled with the "survey" transition). A plant served from both aisles has two; a stop of
// two plants one.
struct StopVisit {
  std::string stop;  // the stop's key ("b0_p00+b0_p01@a0")
  int session = 0;
  double simTime = 0;
  Pose2D estimate;
};

struct MissionReport {
  std::int64_t mission = 0;
  std::string worldName;
  std::uint64_t worldSeed = 0;
  std::string backend;
  std::string status;
  int sessions = 0;
  bool judged = false;

  // World (judged only).
  int flowersInWorld = 0, ripeInWorld = 0;
  std::map<std::string, int> flowersByType;
  // The robot's view.
  int plantsPlanned = 0, plantsVisited = 0, plantsSkipped = 0;
  std::vector<std::pair<std::string, std::string>> skippedPlants;  // id, reason
  int detected = 0, attempted = 0, harvestedBelieved = 0, failed = 0, skipped = 0;
  std::map<std::string, int> failedByReason, skippedByReason;  // robot's reasons
  // Judged.
  int harvested = 0;          // in the box (ripe or not)
  int harvestedRipe = 0;      // ripe flowers in the box
  double harvestSuccess = 0;  // harvested ripe / ripe in world
  int falseDetections = 0;
  int missed = 0;
  std::vector<MissedGroup> missedByReason;  // most frequent first
  std::vector<std::string> wronglyPicked;
  std::vector<std::string> knockedOff;
  int knockedOffRipe = 0;  // of knockedOff: ripe ones (also counted in missed)
  // Flowers the robot crushed (RefereeFlower::crushed).
  std::vector<std::string> crushed;
  // Retries from a shifted base pose (labels "<stop>/s<n>r..."): records made, and of them
  // harvested (the robot's belief). They are not counted again in detected / attempted.
  int retried = 0, retriedHarvested = 0;
  int refereeFlowersInBox = -1;
  // Contacts and damage.
  int contactCount = 0;
  double maxContactForce = 0;
  std::vector<ContactKindStats> contactsByKind;
  // Time and motion.
  Stat armSecondsPerHarvest, totalSecondsPerHarvest;
  double missionSecondsPerHarvest = 0;  // sim seconds / harvested (0 when none)
  double simSeconds = 0, wallSeconds = 0, realTimeFactor = 0;
  std::vector<PhaseTime> timeByPhase;         // largest first (see time by phase above)
  std::map<std::string, double> timeByGroup;  // arm, base, battery, localization, other
  // Where the arm's time went: the harvester's robot-clock seconds per phase of its work
  // (HarvestStats::phaseSeconds: survey, sweep, close_view, pre_grasp, approach, grasp, cut,
  // retreat, to_box, release, home, other), journaled by the mission as "arm_time.<phase>"
  // metric deltas at every finished stop; summed over sessions, largest first. armTimeTotal is
  // their sum; per harvested flower = seconds / armSecondsPerHarvest.count.
  std::vector<PhaseTime> armTimeByPhase;
  double armTimeTotal = 0;
  double distanceDriven = 0;             // m
  Stat localizationError, headingError;  // m, rad
  // Metrics: "planner.*", "perception.*", and the rest.
  std::vector<MetricSummary> planner, perception, otherMetrics;
  double perceptionMsTotal = 0, planningMsTotal = 0;  // from the flower records
  // For the PNG.
  std::vector<FlowerOutcome> flowers;
  std::vector<PoseSample> path;
  std::vector<PlantRecord> plants;
  std::vector<StopVisit> stopVisits;  // every visit, in order (from the journal's events)
  std::vector<std::string> overlayImages;
};

// Whether a flower label is a retry's from a shifted base pose (coordinator/mission writes
// "<stop>/s<session>r#<n>" or "<stop>/s<session>r/<plant>#<n>").
bool isRetryLabel(const std::string& label);

MissionReport buildReport(const Journal& journal, std::int64_t mission, const ReportInputs& inputs);
std::string reportJson(const MissionReport& report);  // pretty JSON object
std::string reportText(const MissionReport& report);  // readable summary, one fact per line

// Top-down PNG: the floor map (worlds' colours; 80 px/m by default so flowers 0.1 m apart stay
// apart), estimated and true robot paths,
// plant stops, every flower coloured by outcome, a legend and a scale bar. Throws
// kInvalidArgument when the file cannot be written or pixelsPerMetre is outside [5, 400].
void renderRunPng(const MissionReport& report, const worlds::WorldData& world,
                  const std::string& path, double pixelsPerMetre = 80.0);

// Layout of renderRunPng: map point (x, y) is at column lround((x - (boundsMin.x - margin)) *
// ppm) and row kRunPngTitleHeight + lround((boundsMax.y + margin - y) * ppm); the legend is to
// the right of the map.
inline constexpr int kRunPngTitleHeight = 52;
inline constexpr double kRunPngMargin = 0.6;  // m of border around the walls

// Colours of the outcomes in renderRunPng (RGB), for tests and legends elsewhere.
struct Rgb {
  int r = 0, g = 0, b = 0;
};
Rgb outcomeColor(const std::string& outcome);
Rgb estimatedPathColor();
Rgb truePathColor();

}  // namespace fiore::coordinator
