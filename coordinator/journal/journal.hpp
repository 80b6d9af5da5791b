#pragma once
// The mission journal: every transition and every flower outcome of a picking mission, written
// to a SQLite database the moment it happens, so that `fiore run --resume` after a kill -9
// continues the same mission without re-visiting finished plants or losing a recorded outcome.
//
// Plain structs only (no sqlite3 or JSON here). Each record call is one committed statement
// (prepared once, autocommit, no long transactions): when record*() returns, the row survives a
// crash of the process (see JournalOptions::durability for power loss). Times: `simTime` is the
// mission's clock in seconds (the robot clock, plus whatever offset the mission applies after a
// resume so that it keeps increasing); `wall` columns are stamped by the journal itself (Unix
// seconds, system clock).
//
// Sessions: beginMission() opens session 1 of a new mission; resumeMission() opens the next
// session of an existing one (a process that continues after a crash). Every row carries the
// session it was written in, which the report uses for wall time and the referee's view.
//
// Errors are fiore::Error naming the journal path and SQLite's message: kFileNotFound (cannot
// open or create: missing directory, a directory, permissions), kParseError (not a SQLite
// database, or a SQLite database that is not a fiore journal), kUnsupported (a journal written
// by a newer fiore: schema version higher than this build knows), kInvalidArgument (read-only
// file or location, database locked beyond the busy timeout, a write that failed, an unknown
// mission id, a bad argument such as an empty plant id).
//
// A Journal is movable, not copyable, and safe to call from several threads (one mutex).

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "coordinator/journal/referee.hpp"
#include "core/geometry.hpp"
#include "core/robot_interface.hpp"

namespace fiore::coordinator {

// Schema version written to PRAGMA user_version. A journal with a higher version is refused.
inline constexpr int kJournalSchemaVersion = 1;
// PRAGMA application_id of a fiore journal ("FIOR"): another program's database is refused.
inline constexpr std::int32_t kJournalApplicationId = 0x46494f52;

enum class JournalDurability {
  // WAL + synchronous=NORMAL: a commit is in the WAL file (write(2) done) before the call
  // returns, so killing the process (kill -9, abort, segfault) loses at most the statement in
  // flight; the WAL is fsync'ed only at checkpoints, so a power cut may lose the last commits.
  // The twin's default: a process crash is the failure we resume from, and a commit costs
  // microseconds instead of an fsync.
  kProcessCrash,
  // WAL + synchronous=FULL: every commit is fsync'ed, so it survives power loss too (live
  // hardware, whose battery can die) at the price of one fsync per record.
  kPowerLoss,
};

struct JournalOptions {
  JournalDurability durability = JournalDurability::kProcessCrash;
  int busyTimeoutMs = 5000;  // waits this long for another connection's lock, then errors
  bool readOnly = false;     // open an existing journal for reading (report, inspection)
};

struct MissionInfo {
  std::string worldName;
  std::uint64_t worldSeed = 0;
  std::string configJson = "{}";  // the mission options as JSON text (faults, limits, ...)
  std::string backend;            // "twin", "ros", ...
  double startedWall = 0;         // Unix seconds; 0 = stamped by the journal
};

struct MissionRow {
  std::int64_t id = 0;
  MissionInfo info;
  std::string status;       // "running", "finished", "aborted" (any text finishMission was given)
  double finishedWall = 0;  // 0 while running
  std::string summaryJson;  // from finishMission ("" while running)
  int sessions = 1;         // 1 + number of resumes
};

// One transition of the mission state machine (thesis ch. 2 flow chart).
struct JournalEvent {
  double simTime = 0;
  std::string state;        // state / flow-chart block name, e.g. "drive_to_stop"
  int block = 0;            // thesis flow-chart block 1-22 (0 = none)
  std::string plantId;      // "" when not about a plant
  std::string flowerLabel;  // "" when not about a flower
  std::string detail;       // free text or JSON text
  // Filled by the journal on read:
  std::int64_t id = 0;
  int session = 0;
  double wall = 0;
};

// The visit of one plant stop; recordPlant() upserts by (mission, plantId): the latest wins.
struct PlantRecord {
  std::string plantId;
  int order = 0;                   // visiting order in the mission plan
  std::string status = "pending";  // "pending", "visiting", "visited", "skipped"
  std::string reason;              // why skipped (or a note)
  bool hasStop = false;
  Pose2D stop;                  // where the base stopped (estimate, map)
  bool approached = false;      // the lateral approach was performed
  double approachDistance = 0;  // m, lateral approach travel
  int viewpoints = 0;           // camera viewpoints taken of the plant
  int flowersDetected = 0;
  double arrivedSim = 0, leftSim = 0;  // s
  double driveSeconds = 0;   // sim s of base motion for this stop (drive, approach, retreat)
  double surveySeconds = 0;  // sim s pointing the camera at the plant
  // Filled by the journal on read:
  int session = 0;
  double wall = 0;
};

// One flower the robot acted on (one row per recordFlower call; several rows with the same
// label are successive outcomes, the last one counts).
struct FlowerRecord {
  std::string label;          // the robot's own label, e.g. "b0_p03#2"
  std::string plantId;        // plant stop it was seen from
  Vec3 p_Map = Vec3::Zero();  // estimated flower centre
  bool hasCutPoint = false;
  Vec3 cutPoint_Map = Vec3::Zero();  // estimated peduncle cut point
  bool believedRipe = false;
  double confidence = 0;
  std::string result;  // "harvested", "failed", "skipped"
  std::string reason;  // why failed or skipped ("" when harvested)
  int attempts = 0;    // grasp/cut attempts made (0 when skipped before trying)
  double startSim = 0, endSim = 0;
  double armSeconds = 0;  // sim s the arm spent on this flower (plan, approach, cut, box)
  double perceptionMs = 0, planningMs = 0;  // wall ms spent for this flower
  int contacts = 0;            // plant/greenhouse contacts that began during the attempt
  double maxContactForce = 0;  // N
  // Referee's judgement right after the attempt (trueId "" and judged false without referee;
  // judged true and trueId "" = no real flower there: a false detection).
  bool judged = false;
  std::string trueId, trueType;
  bool trueRipe = false;
  std::string trueStatus;  // RefereeFlower::status after the attempt
  // Filled by the journal on read:
  std::int64_t id = 0;
  int session = 0;
  double wall = 0;
};

struct PoseSample {
  double simTime = 0;
  Pose2D estimate;  // map, from localization
  bool hasTruth = false;
  Pose2D truth;              // map, referee (twin only)
  double odomDistance = 0;   // m driven since the mission began (monotone)
  double battery = 0;        // state of charge [0, 1]
  double positionSigma = 0;  // m, localization's own 1-sigma position uncertainty (0 unknown)
  // Filled by the journal on read:
  int session = 0;
  double wall = 0;
};

struct MetricSample {
  std::string name;  // dotted, e.g. "planner.arm_ms", "perception.survey_ms"
  double value = 0;
  double simTime = 0;
  // Filled by the journal on read:
  int session = 0;
  double wall = 0;
};

// A journaled referee contact (recordContacts upserts per session, robotLink, object,
// firstTime: the referee's merged contacts can be recorded again as they grow).
struct ContactRow {
  int session = 0;
  RefereeContact contact;
};

// What a process needs to continue a mission.
struct ResumeState {
  std::int64_t mission = 0;
  std::string status;                         // mission status ("running" for a resumable one)
  int sessions = 0;                           // sessions so far
  std::map<std::string, PlantRecord> plants;  // by plant id
  std::vector<std::string> plantsDone;        // visited or skipped, in visiting order
  // The last record per flower label, in recording order.
  std::vector<FlowerRecord> flowers;
  int flowersHarvested = 0, flowersFailed = 0, flowersSkipped = 0;  // over `flowers`
  std::optional<PoseSample> lastPose;                               // estimate and truth
  double lastSimTime = 0;  // latest sim time of any event, pose, flower or metric
  double battery = 0;      // from the last pose (0 when none)
  std::optional<JournalEvent> lastEvent;
  std::int64_t eventCount = 0;
  std::map<std::string, std::string> values;  // putValue() store
};

class Journal {
 public:
  // Creates the file and schema, or reopens an existing journal (creation is idempotent).
  static Journal open(const std::string& path, const JournalOptions& options = {});

  Journal(Journal&&) noexcept;
  Journal& operator=(Journal&&) noexcept;
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;
  ~Journal();

  const std::string& path() const;

  // --- missions and sessions
  std::int64_t beginMission(const MissionInfo& info);
  // The latest mission whose status is "running" (not finished), if any.
  std::optional<std::int64_t> resumableMission() const;
  // Starts the next session of `mission` (throws for a finished or unknown mission) and
  // returns its state; records an event "resume".
  ResumeState resumeMission(std::int64_t mission);
  ResumeState resumeState(std::int64_t mission) const;
  void finishMission(std::int64_t mission, const std::string& status,
                     const std::string& summaryJson = "{}");
  std::vector<MissionRow> missions() const;
  MissionRow mission(std::int64_t mission) const;
  // The session new records of `mission` get from this Journal (the latest one otherwise).
  int currentSession(std::int64_t mission) const;

  // --- records, each committed before the call returns
  std::int64_t recordEvent(std::int64_t mission, const JournalEvent& event);
  void recordPlant(std::int64_t mission, const PlantRecord& plant);
  std::int64_t recordFlower(std::int64_t mission, const FlowerRecord& flower);
  void recordPose(std::int64_t mission, const PoseSample& pose);
  void recordMetric(std::int64_t mission, const std::string& name, double value,
                    double simTime = 0);
  void recordContacts(std::int64_t mission, const std::vector<RefereeContact>& contacts);
  // A small key/value store per mission (counters, the mission's own resume data).
  void putValue(std::int64_t mission, const std::string& key, const std::string& value);
  std::optional<std::string> value(std::int64_t mission, const std::string& key) const;

  // --- readers (in recording order; plants in visiting order)
  std::vector<JournalEvent> events(std::int64_t mission) const;
  std::vector<PlantRecord> plants(std::int64_t mission) const;
  std::vector<FlowerRecord> flowers(std::int64_t mission) const;
  std::vector<PoseSample> poses(std::int64_t mission) const;
  std::vector<MetricSample> metrics(std::int64_t mission) const;
  std::vector<ContactRow> contacts(std::int64_t mission) const;
  // Wall-clock start of each session of `mission` (index 0 = session 1).
  std::vector<double> sessionStarts(std::int64_t mission) const;

 private:
  struct Impl;
  explicit Journal(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace fiore::coordinator
