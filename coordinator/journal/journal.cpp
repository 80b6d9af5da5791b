// The SQLite mission journal. One connection, prepared statements cached per SQL text, every
// record its own autocommit statement (no open transaction is ever left behind), WAL mode.
#include "coordinator/journal/journal.hpp"

#include <sqlite3.h>
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <mutex>
#include <set>
#include <unordered_map>
#include <utility>

#include "core/error.hpp"

namespace fiore::coordinator {

namespace {

double wallNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Schema version 1. Every statement is idempotent (IF NOT EXISTS), so creating it on an
// existing journal of the same version changes nothing. Columns holding doubles are declared
// without a type (BLOB affinity): a REAL-affinity column would store an integral double as an
// integer and lose -0.0; untyped, every double comes back bit for bit. They may hold NULL:
// SQLite binds a NaN as NULL, and the reader turns NULL back into NaN.
const char* const kSchemaV1 = R"sql(
CREATE TABLE IF NOT EXISTS missions(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  world_name TEXT NOT NULL, world_seed INTEGER NOT NULL, config_json TEXT NOT NULL,
  backend TEXT NOT NULL, started_wall, status TEXT NOT NULL,
  finished_wall, summary_json TEXT NOT NULL DEFAULT '',
  sessions INTEGER NOT NULL DEFAULT 1);
CREATE TABLE IF NOT EXISTS sessions(
  mission INTEGER NOT NULL REFERENCES missions(id), idx INTEGER NOT NULL,
  started_wall, PRIMARY KEY(mission, idx));
CREATE TABLE IF NOT EXISTS events(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  mission INTEGER NOT NULL REFERENCES missions(id), session INTEGER NOT NULL, wall,
  sim_time, state TEXT NOT NULL, block INTEGER NOT NULL, plant TEXT NOT NULL,
  flower TEXT NOT NULL, detail TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS events_mission ON events(mission, id);
CREATE TABLE IF NOT EXISTS plants(
  mission INTEGER NOT NULL REFERENCES missions(id), plant_id TEXT NOT NULL,
  session INTEGER NOT NULL, wall, ord INTEGER NOT NULL, status TEXT NOT NULL,
  reason TEXT NOT NULL, has_stop INTEGER NOT NULL, stop_x, stop_y, stop_yaw,
  approached INTEGER NOT NULL, approach_distance, viewpoints INTEGER NOT NULL,
  flowers_detected INTEGER NOT NULL, arrived_sim, left_sim, drive_seconds,
  survey_seconds, PRIMARY KEY(mission, plant_id));
CREATE TABLE IF NOT EXISTS flowers(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  mission INTEGER NOT NULL REFERENCES missions(id), session INTEGER NOT NULL, wall,
  label TEXT NOT NULL, plant TEXT NOT NULL, px, py, pz,
  has_cut INTEGER NOT NULL, cx, cy, cz, believed_ripe INTEGER NOT NULL,
  confidence, result TEXT NOT NULL, reason TEXT NOT NULL, attempts INTEGER NOT NULL,
  start_sim, end_sim, arm_seconds, perception_ms, planning_ms,
  contacts INTEGER NOT NULL, max_contact_force, judged INTEGER NOT NULL,
  true_id TEXT NOT NULL, true_type TEXT NOT NULL, true_ripe INTEGER NOT NULL,
  true_status TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS flowers_mission ON flowers(mission, id);
CREATE TABLE IF NOT EXISTS poses(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  mission INTEGER NOT NULL REFERENCES missions(id), session INTEGER NOT NULL, wall,
  sim_time, ex, ey, eyaw, has_truth INTEGER NOT NULL, tx, ty,
  tyaw, odom_distance, battery, sigma);
CREATE INDEX IF NOT EXISTS poses_mission ON poses(mission, id);
CREATE TABLE IF NOT EXISTS metrics(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  mission INTEGER NOT NULL REFERENCES missions(id), session INTEGER NOT NULL, wall,
  name TEXT NOT NULL, value, sim_time);
CREATE INDEX IF NOT EXISTS metrics_mission ON metrics(mission, id);
CREATE TABLE IF NOT EXISTS contacts(
  mission INTEGER NOT NULL REFERENCES missions(id), session INTEGER NOT NULL,
  robot_link TEXT NOT NULL, object TEXT NOT NULL, first_time NOT NULL, last_time,
  max_force, max_penetration,
  PRIMARY KEY(mission, session, robot_link, object, first_time));
CREATE TABLE IF NOT EXISTS kv(
  mission INTEGER NOT NULL REFERENCES missions(id), key TEXT NOT NULL, value TEXT NOT NULL,
  PRIMARY KEY(mission, key));
)sql";

std::string quote(const std::string& s) {
  return "'" + s + "'";
}

// The connection and what every helper needs (Journal::Impl is private to Journal).
struct Db {
  std::string path;
  JournalOptions options;
  sqlite3* db = nullptr;
  mutable std::mutex mu;
  std::map<std::int64_t, int> session;  // sessions begun or resumed through this object
  mutable std::unordered_map<std::string, sqlite3_stmt*> cache;

  Db() = default;
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;
  ~Db() {
    for (auto& [sql, st] : cache)
      sqlite3_finalize(st);
    if (db) sqlite3_close_v2(db);
  }

  [[noreturn]] void fail(ErrorCode code, const std::string& element,
                         const std::string& reason) const {
    throw Error(code, path, element, reason);
  }
  [[noreturn]] void failDb(const std::string& element, int rc) const {
    const std::string msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    const int primary = rc & 0xff;
    if (primary == SQLITE_NOTADB)
      fail(ErrorCode::kParseError, element, "not a SQLite database (" + msg + ")");
    if (primary == SQLITE_CANTOPEN)
      fail(ErrorCode::kFileNotFound, element, "cannot open the journal (" + msg + ")");
    if (primary == SQLITE_BUSY || primary == SQLITE_LOCKED)
      fail(ErrorCode::kInvalidArgument, element,
           "the journal is locked by another connection (" + msg + ", waited " +
               std::to_string(options.busyTimeoutMs) + " ms)");
    if (primary == SQLITE_READONLY)
      fail(ErrorCode::kInvalidArgument, element, "the journal is read-only (" + msg + ")");
    if (primary == SQLITE_CORRUPT)
      fail(ErrorCode::kParseError, element, "the journal is corrupt (" + msg + ")");
    fail(ErrorCode::kInvalidArgument, element, "SQLite error: " + msg);
  }

  void exec(const char* sql, const std::string& element) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db, sql, nullptr, nullptr, &err);
    if (err) sqlite3_free(err);
    if (rc != SQLITE_OK) failDb(element, rc);
  }
};

// A cached prepared statement in use: reset and unbound on construction and destruction.
class Stmt {
 public:
  Stmt(const Db& j, const char* sql, std::string element) : j_(j), element_(std::move(element)) {
    auto it = j.cache.find(sql);
    if (it == j.cache.end()) {
      sqlite3_stmt* st = nullptr;
      const int rc = sqlite3_prepare_v3(j.db, sql, -1, SQLITE_PREPARE_PERSISTENT, &st, nullptr);
      if (rc != SQLITE_OK) j.failDb(element_, rc);
      it = j.cache.emplace(sql, st).first;
    }
    st_ = it->second;
    sqlite3_reset(st_);
    sqlite3_clear_bindings(st_);
  }
  ~Stmt() {
    sqlite3_reset(st_);
    sqlite3_clear_bindings(st_);
  }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;

  Stmt& bind(double v) {
    const int rc = std::isnan(v) ? sqlite3_bind_null(st_, ++n_) : sqlite3_bind_double(st_, ++n_, v);
    check(rc);
    return *this;
  }
  Stmt& bind(std::int64_t v) {
    check(sqlite3_bind_int64(st_, ++n_, v));
    return *this;
  }
  Stmt& bind(int v) { return bind(static_cast<std::int64_t>(v)); }
  Stmt& bind(bool v) { return bind(static_cast<std::int64_t>(v ? 1 : 0)); }
  Stmt& bind(const std::string& v) {
    check(sqlite3_bind_text(st_, ++n_, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
    return *this;
  }
  Stmt& bind(const char* v) { return bind(std::string(v)); }

  // true while a row is available.
  bool step() {
    const int rc = sqlite3_step(st_);
    if (rc == SQLITE_ROW) {
      col_ = 0;
      return true;
    }
    if (rc == SQLITE_DONE) return false;
    if (rc == SQLITE_CONSTRAINT_FOREIGNKEY)
      j_.fail(ErrorCode::kInvalidArgument, element_, "unknown mission id (no such mission)");
    j_.failDb(element_, rc);
  }
  void run() {
    while (step()) {
    }
  }

  double real() {
    const int c = col_++;
    if (sqlite3_column_type(st_, c) == SQLITE_NULL) return std::numeric_limits<double>::quiet_NaN();
    return sqlite3_column_double(st_, c);
  }
  std::int64_t integer() { return sqlite3_column_int64(st_, col_++); }
  int int32() { return static_cast<int>(integer()); }
  bool boolean() { return integer() != 0; }
  std::string text() {
    const int c = col_++;
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st_, c));
    const int len = sqlite3_column_bytes(st_, c);
    return p ? std::string(p, static_cast<std::size_t>(len)) : std::string();
  }
  bool isNull() const { return sqlite3_column_type(st_, col_) == SQLITE_NULL; }

 private:
  void check(int rc) {
    if (rc != SQLITE_OK) j_.failDb(element_, rc);
  }
  const Db& j_;
  std::string element_;
  sqlite3_stmt* st_ = nullptr;
  int n_ = 0;
  int col_ = 0;
};

// A short write transaction (BEGIN IMMEDIATE ... COMMIT), rolled back when left by an error.
class Tx {
 public:
  explicit Tx(Db& j, std::string element) : j_(j), element_(std::move(element)) {
    j_.exec("BEGIN IMMEDIATE", element_);
  }
  void commit() {
    j_.exec("COMMIT", element_);
    done_ = true;
  }
  ~Tx() {
    if (!done_) sqlite3_exec(j_.db, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  Tx(const Tx&) = delete;
  Tx& operator=(const Tx&) = delete;

 private:
  Db& j_;
  std::string element_;
  bool done_ = false;
};

std::string missionElement(std::int64_t m) {
  return "mission " + std::to_string(m);
}

}  // namespace

struct Journal::Impl : Db {};

Journal::Journal(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Journal::Journal(Journal&&) noexcept = default;
Journal& Journal::operator=(Journal&&) noexcept = default;
Journal::~Journal() = default;

Journal Journal::open(const std::string& path, const JournalOptions& options) {
  auto j = std::make_unique<Impl>();
  j->path = path;
  j->options = options;
  namespace fs = std::filesystem;
  if (path.empty()) j->fail(ErrorCode::kInvalidArgument, "path", "empty journal path");
  if (options.busyTimeoutMs < 0)
    j->fail(ErrorCode::kInvalidArgument, "busyTimeoutMs", "must be >= 0");
  std::error_code ec;
  const auto st = fs::status(path, ec);
  const bool exists = !ec && fs::exists(st);
  if (exists && fs::is_directory(st))
    j->fail(ErrorCode::kFileNotFound, "", "is a directory, not a journal file");
  if (!exists) {
    if (options.readOnly) j->fail(ErrorCode::kFileNotFound, "", "no such journal file");
    const fs::path parent = fs::path(path).parent_path();
    if (!parent.empty() && !fs::is_directory(parent, ec))
      j->fail(ErrorCode::kFileNotFound, "",
              "its directory '" + parent.string() + "' does not exist");
  }
  if (exists && !options.readOnly &&
      (st.permissions() & (fs::perms::owner_write | fs::perms::group_write |
                           fs::perms::others_write)) == fs::perms::none)
    j->fail(ErrorCode::kInvalidArgument, "",
            "the journal file is read-only (no write permission); open it with readOnly to "
            "read it");

  const int flags =
      (options.readOnly ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
      SQLITE_OPEN_NOMUTEX;
  int rc = sqlite3_open_v2(path.c_str(), &j->db, flags, nullptr);
  if (rc != SQLITE_OK) {
    const std::string msg = j->db ? sqlite3_errmsg(j->db) : sqlite3_errstr(rc);
    j->fail(ErrorCode::kFileNotFound, "", "cannot open the journal (" + msg + ")");
  }
  sqlite3_extended_result_codes(j->db, 1);
  sqlite3_busy_timeout(j->db, options.busyTimeoutMs);
  if (!options.readOnly && sqlite3_db_readonly(j->db, "main") == 1)
    j->fail(ErrorCode::kInvalidArgument, "", "the journal can only be opened read-only");

  // Reading the header: a file that is not SQLite fails here with SQLITE_NOTADB.
  int version = 0, appId = 0;
  std::vector<std::string> tables;
  {
    Stmt s(*j, "PRAGMA user_version", "PRAGMA user_version");
    if (s.step()) version = s.int32();
  }
  {
    Stmt s(*j, "PRAGMA application_id", "PRAGMA application_id");
    if (s.step()) appId = s.int32();
  }
  {
    Stmt s(*j, "SELECT name FROM sqlite_master WHERE type='table' ORDER BY name", "sqlite_master");
    while (s.step())
      tables.push_back(s.text());
  }
  if (version > kJournalSchemaVersion)
    j->fail(ErrorCode::kUnsupported, "PRAGMA user_version",
            "journal schema version " + std::to_string(version) + " was written by a newer " +
                "fiore; this build knows versions up to " + std::to_string(kJournalSchemaVersion));
  if (appId != kJournalApplicationId && !(appId == 0 && tables.empty())) {
    std::string list;
    for (const auto& t : tables)
      list += (list.empty() ? "" : ", ") + t;
    j->fail(ErrorCode::kParseError, "PRAGMA application_id",
            "a SQLite database but not a fiore journal (application_id " + std::to_string(appId) +
                ", tables: " + (list.empty() ? "none" : list) + ")");
  }
  if (options.readOnly) {
    if (tables.empty()) j->fail(ErrorCode::kParseError, "", "empty file: not a fiore journal");
  } else {
    // WAL: a commit appends to the -wal file; readers never block the writer. synchronous:
    // see JournalDurability (NORMAL survives a process kill, FULL survives power loss too).
    {
      Stmt s(*j, "PRAGMA journal_mode=WAL", "PRAGMA journal_mode");
      std::string mode;
      if (s.step()) mode = s.text();
      if (mode != "wal")
        j->fail(ErrorCode::kInvalidArgument, "PRAGMA journal_mode",
                "cannot switch the journal to WAL mode (got '" + mode + "')");
    }
    j->exec(options.durability == JournalDurability::kPowerLoss ? "PRAGMA synchronous=FULL"
                                                                : "PRAGMA synchronous=NORMAL",
            "PRAGMA synchronous");
    if (version < kJournalSchemaVersion) {
      Tx tx(*j, "schema");
      j->exec(kSchemaV1, "schema");
      j->exec(("PRAGMA application_id=" + std::to_string(kJournalApplicationId)).c_str(),
              "PRAGMA application_id");
      j->exec(("PRAGMA user_version=" + std::to_string(kJournalSchemaVersion)).c_str(),
              "PRAGMA user_version");
      tx.commit();
    }
  }
  j->exec("PRAGMA foreign_keys=ON", "PRAGMA foreign_keys");
  return Journal(std::move(j));
}

const std::string& Journal::path() const {
  return impl_->path;
}

// ------------------------------------------------------------------ missions and sessions

std::int64_t Journal::beginMission(const MissionInfo& info) {
  std::lock_guard lock(impl_->mu);
  Impl& j = *impl_;
  const double wall = info.startedWall > 0 ? info.startedWall : wallNow();
  Tx tx(j, "beginMission");
  {
    Stmt s(j,
           "INSERT INTO missions(world_name, world_seed, config_json, backend, started_wall, "
           "status, sessions) VALUES(?,?,?,?,?,'running',1)",
           "beginMission");
    s.bind(info.worldName)
        .bind(static_cast<std::int64_t>(info.worldSeed))
        .bind(info.configJson)
        .bind(info.backend)
        .bind(wall)
        .run();
  }
  const std::int64_t id = sqlite3_last_insert_rowid(j.db);
  {
    Stmt s(j, "INSERT INTO sessions(mission, idx, started_wall) VALUES(?,1,?)", "beginMission");
    s.bind(id).bind(wall).run();
  }
  tx.commit();
  j.session[id] = 1;
  return id;
}

std::optional<std::int64_t> Journal::resumableMission() const {
  std::lock_guard lock(impl_->mu);
  Stmt s(*impl_, "SELECT id FROM missions WHERE status='running' ORDER BY id DESC LIMIT 1",
         "resumableMission");
  if (s.step()) return s.integer();
  return std::nullopt;
}

namespace {

MissionRow readMission(Stmt& s) {
  MissionRow r;
  r.id = s.integer();
  r.info.worldName = s.text();
  r.info.worldSeed = static_cast<std::uint64_t>(s.integer());
  r.info.configJson = s.text();
  r.info.backend = s.text();
  r.info.startedWall = s.real();
  r.status = s.text();
  const bool noFinish = s.isNull();
  r.finishedWall = s.real();
  if (noFinish) r.finishedWall = 0;
  r.summaryJson = s.text();
  r.sessions = s.int32();
  return r;
}

const char* const kMissionCols =
    "SELECT id, world_name, world_seed, config_json, backend, started_wall, status, "
    "finished_wall, summary_json, sessions FROM missions ";

std::optional<MissionRow> findMission(const Db& j, std::int64_t id) {
  static const std::string sql = std::string(kMissionCols) + "WHERE id=?";
  Stmt s(j, sql.c_str(), missionElement(id));
  s.bind(id);
  if (s.step()) return readMission(s);
  return std::nullopt;
}

MissionRow requireMission(const Db& j, std::int64_t id) {
  auto m = findMission(j, id);
  if (!m) j.fail(ErrorCode::kInvalidArgument, missionElement(id), "no such mission");
  return *m;
}

int sessionOf(const Db& j, std::int64_t mission) {
  auto it = j.session.find(mission);
  if (it != j.session.end()) return it->second;
  return requireMission(j, mission).sessions;
}

}  // namespace

std::vector<MissionRow> Journal::missions() const {
  std::lock_guard lock(impl_->mu);
  static const std::string sql = std::string(kMissionCols) + "ORDER BY id";
  Stmt s(*impl_, sql.c_str(), "missions");
  std::vector<MissionRow> out;
  while (s.step())
    out.push_back(readMission(s));
  return out;
}

MissionRow Journal::mission(std::int64_t id) const {
  std::lock_guard lock(impl_->mu);
  return requireMission(*impl_, id);
}

int Journal::currentSession(std::int64_t mission) const {
  std::lock_guard lock(impl_->mu);
  return sessionOf(*impl_, mission);
}

ResumeState Journal::resumeMission(std::int64_t mission) {
  int next = 0;
  {
    std::lock_guard lock(impl_->mu);
    Impl& j = *impl_;
    const MissionRow m = requireMission(j, mission);
    if (m.status != "running")
      j.fail(ErrorCode::kInvalidArgument, missionElement(mission),
             "cannot resume a mission whose status is '" + m.status + "'");
    next = m.sessions + 1;
    const double wall = wallNow();
    Tx tx(j, "resumeMission");
    {
      Stmt s(j, "UPDATE missions SET sessions=? WHERE id=?", "resumeMission");
      s.bind(next).bind(mission).run();
    }
    {
      Stmt s(j, "INSERT INTO sessions(mission, idx, started_wall) VALUES(?,?,?)", "resumeMission");
      s.bind(mission).bind(next).bind(wall).run();
    }
    tx.commit();
    j.session[mission] = next;
  }
  const ResumeState before = resumeState(mission);
  JournalEvent e;
  e.simTime = before.lastSimTime;
  e.state = "resume";
  e.detail =
      "session " + std::to_string(next) + " after " + std::to_string(before.eventCount) + " events";
  recordEvent(mission, e);
  return resumeState(mission);
}

void Journal::finishMission(std::int64_t mission, const std::string& status,
                            const std::string& summaryJson) {
  std::lock_guard lock(impl_->mu);
  Impl& j = *impl_;
  if (status.empty() || status == "running")
    j.fail(ErrorCode::kInvalidArgument, missionElement(mission),
           "finish status must be non-empty and not 'running'");
  Stmt s(j, "UPDATE missions SET status=?, finished_wall=?, summary_json=? WHERE id=?",
         "finishMission");
  s.bind(status).bind(wallNow()).bind(summaryJson).bind(mission).run();
  if (sqlite3_changes(j.db) != 1)
    j.fail(ErrorCode::kInvalidArgument, missionElement(mission), "no such mission");
}

std::vector<double> Journal::sessionStarts(std::int64_t mission) const {
  std::lock_guard lock(impl_->mu);
  Stmt s(*impl_, "SELECT started_wall FROM sessions WHERE mission=? ORDER BY idx", "sessionStarts");
  s.bind(mission);
  std::vector<double> out;
  while (s.step())
    out.push_back(s.real());
  return out;
}

// ------------------------------------------------------------------ records

std::int64_t Journal::recordEvent(std::int64_t mission, const JournalEvent& e) {
  std::lock_guard lock(impl_->mu);
  Impl& j = *impl_;
  const int session = sessionOf(j, mission);
  Stmt s(j,
         "INSERT INTO events(mission, session, wall, sim_time, state, block, plant, flower, "
         "detail) VALUES(?,?,?,?,?,?,?,?,?)",
         "recordEvent");
  s.bind(mission)
      .bind(session)
      .bind(wallNow())
      .bind(e.simTime)
      .bind(e.state)
      .bind(e.block)
      .bind(e.plantId)
      .bind(e.flowerLabel)
      .bind(e.detail)
      .run();
  return sqlite3_last_insert_rowid(j.db);
}

void Journal::recordPlant(std::int64_t mission, const PlantRecord& p) {
  std::lock_guard lock(impl_->mu);
  Impl& j = *impl_;
  if (p.plantId.empty()) j.fail(ErrorCode::kInvalidArgument, "recordPlant", "empty plant id");
  static const std::set<std::string> kStatus{"pending", "visiting", "visited", "skipped"};
  if (!kStatus.count(p.status))
    j.fail(ErrorCode::kInvalidArgument, "recordPlant " + quote(p.plantId),
           "status must be pending, visiting, visited or skipped, got " + quote(p.status));
  const int session = sessionOf(j, mission);
  Stmt s(j,
         "INSERT OR REPLACE INTO plants(mission, plant_id, session, wall, ord, status, reason, "
         "has_stop, stop_x, stop_y, stop_yaw, approached, approach_distance, viewpoints, "
         "flowers_detected, arrived_sim, left_sim, drive_seconds, survey_seconds) "
         "VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
         "recordPlant");
  s.bind(mission)
      .bind(p.plantId)
      .bind(session)
      .bind(wallNow())
      .bind(p.order)
      .bind(p.status)
      .bind(p.reason)
      .bind(p.hasStop)
      .bind(p.stop.x)
      .bind(p.stop.y)
      .bind(p.stop.yaw)
      .bind(p.approached)
      .bind(p.approachDistance)
      .bind(p.viewpoints)
      .bind(p.flowersDetected)
      .bind(p.arrivedSim)
      .bind(p.leftSim)
      .bind(p.driveSeconds)
      .bind(p.surveySeconds)
      .run();
}

std::int64_t Journal::recordFlower(std::int64_t mission, const FlowerRecord& f) {
  std::lock_guard lock(impl_->mu);
  Impl& j = *impl_;
  if (f.label.empty()) j.fail(ErrorCode::kInvalidArgument, "recordFlower", "empty label");
  if (f.result != "harvested" && f.result != "failed" && f.result != "skipped")
    j.fail(ErrorCode::kInvalidArgument, "recordFlower " + quote(f.label),
           "result must be harvested, failed or skipped, got " + quote(f.result));
  const int session = sessionOf(j, mission);
  Stmt s(j,
         "INSERT INTO flowers(mission, session, wall, label, plant, px, py, pz, has_cut, cx, "
         "cy, cz, believed_ripe, confidence, result, reason, attempts, start_sim, end_sim, "
         "arm_seconds, perception_ms, planning_ms, contacts, max_contact_force, judged, "
         "true_id, true_type, true_ripe, true_status) "
         "VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
         "recordFlower");
  s.bind(mission)
      .bind(session)
      .bind(wallNow())
      .bind(f.label)
      .bind(f.plantId)
      .bind(f.p_Map.x())
      .bind(f.p_Map.y())
      .bind(f.p_Map.z())
      .bind(f.hasCutPoint)
      .bind(f.cutPoint_Map.x())
      .bind(f.cutPoint_Map.y())
      .bind(f.cutPoint_Map.z())
      .bind(f.believedRipe)
      .bind(f.confidence)
      .bind(f.result)
      .bind(f.reason)
      .bind(f.attempts)
      .bind(f.startSim)
      .bind(f.endSim)
      .bind(f.armSeconds)
      .bind(f.perceptionMs)
      .bind(f.planningMs)
      .bind(f.contacts)
      .bind(f.maxContactForce)
      .bind(f.judged)
      .bind(f.trueId)
      .bind(f.trueType)
      .bind(f.trueRipe)
      .bind(f.trueStatus)
      .run();
  return sqlite3_last_insert_rowid(j.db);
}

void Journal::recordPose(std::int64_t mission, const PoseSample& p) {
  std::lock_guard lock(impl_->mu);
  Impl& j = *impl_;
  const int session = sessionOf(j, mission);
  Stmt s(j,
         "INSERT INTO poses(mission, session, wall, sim_time, ex, ey, eyaw, has_truth, tx, ty, "
         "tyaw, odom_distance, battery, sigma) VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
         "recordPose");
  s.bind(mission)
      .bind(session)
      .bind(wallNow())
      .bind(p.simTime)
      .bind(p.estimate.x)
      .bind(p.estimate.y)
      .bind(p.estimate.yaw)
      .bind(p.hasTruth)
      .bind(p.truth.x)
      .bind(p.truth.y)
      .bind(p.truth.yaw)
      .bind(p.odomDistance)
      .bind(p.battery)
      .bind(p.positionSigma)
      .run();
}

void Journal::recordMetric(std::int64_t mission, const std::string& name, double value,
                           double simTime) {
  std::lock_guard lock(impl_->mu);
  Impl& j = *impl_;
  if (name.empty()) j.fail(ErrorCode::kInvalidArgument, "recordMetric", "empty metric name");
  const int session = sessionOf(j, mission);
  Stmt s(j,
         "INSERT INTO metrics(mission, session, wall, name, value, sim_time) "
         "VALUES(?,?,?,?,?,?)",
         "recordMetric");
  s.bind(mission).bind(session).bind(wallNow()).bind(name).bind(value).bind(simTime).run();
}

void Journal::recordContacts(std::int64_t mission, const std::vector<RefereeContact>& cs) {
  if (cs.empty()) return;
  std::lock_guard lock(impl_->mu);
  Impl& j = *impl_;
  const int session = sessionOf(j, mission);
  Tx tx(j, "recordContacts");  // one commit for the batch: all of it or nothing
  for (const auto& c : cs) {
    Stmt s(j,
           "INSERT OR REPLACE INTO contacts(mission, session, robot_link, object, first_time, "
           "last_time, max_force, max_penetration) VALUES(?,?,?,?,?,?,?,?)",
           "recordContacts");
    s.bind(mission)
        .bind(session)
        .bind(c.robotLink)
        .bind(c.object)
        .bind(c.firstTime)
        .bind(c.lastTime)
        .bind(c.maxForce)
        .bind(c.maxPenetration)
        .run();
  }
  tx.commit();
}

void Journal::putValue(std::int64_t mission, const std::string& key, const std::string& value) {
  std::lock_guard lock(impl_->mu);
  Impl& j = *impl_;
  if (key.empty()) j.fail(ErrorCode::kInvalidArgument, "putValue", "empty key");
  Stmt s(j, "INSERT OR REPLACE INTO kv(mission, key, value) VALUES(?,?,?)", "putValue");
  s.bind(mission).bind(key).bind(value).run();
}

std::optional<std::string> Journal::value(std::int64_t mission, const std::string& key) const {
  std::lock_guard lock(impl_->mu);
  Stmt s(*impl_, "SELECT value FROM kv WHERE mission=? AND key=?", "value");
  s.bind(mission).bind(key);
  if (s.step()) return s.text();
  return std::nullopt;
}

// ------------------------------------------------------------------ readers

namespace {

std::vector<JournalEvent> readEvents(const Db& j, std::int64_t mission) {
  Stmt s(j,
         "SELECT id, session, wall, sim_time, state, block, plant, flower, detail FROM events "
         "WHERE mission=? ORDER BY id",
         "events");
  s.bind(mission);
  std::vector<JournalEvent> out;
  while (s.step()) {
    JournalEvent e;
    e.id = s.integer();
    e.session = s.int32();
    e.wall = s.real();
    e.simTime = s.real();
    e.state = s.text();
    e.block = s.int32();
    e.plantId = s.text();
    e.flowerLabel = s.text();
    e.detail = s.text();
    out.push_back(std::move(e));
  }
  return out;
}

std::vector<PlantRecord> readPlants(const Db& j, std::int64_t mission) {
  Stmt s(j,
         "SELECT plant_id, session, wall, ord, status, reason, has_stop, stop_x, stop_y, "
         "stop_yaw, approached, approach_distance, viewpoints, flowers_detected, arrived_sim, "
         "left_sim, drive_seconds, survey_seconds FROM plants WHERE mission=? "
         "ORDER BY ord, plant_id",
         "plants");
  s.bind(mission);
  std::vector<PlantRecord> out;
  while (s.step()) {
    PlantRecord p;
    p.plantId = s.text();
    p.session = s.int32();
    p.wall = s.real();
    p.order = s.int32();
    p.status = s.text();
    p.reason = s.text();
    p.hasStop = s.boolean();
    p.stop.x = s.real();
    p.stop.y = s.real();
    p.stop.yaw = s.real();
    p.approached = s.boolean();
    p.approachDistance = s.real();
    p.viewpoints = s.int32();
    p.flowersDetected = s.int32();
    p.arrivedSim = s.real();
    p.leftSim = s.real();
    p.driveSeconds = s.real();
    p.surveySeconds = s.real();
    out.push_back(std::move(p));
  }
  return out;
}

std::vector<FlowerRecord> readFlowers(const Db& j, std::int64_t mission) {
  Stmt s(j,
         "SELECT id, session, wall, label, plant, px, py, pz, has_cut, cx, cy, cz, "
         "believed_ripe, confidence, result, reason, attempts, start_sim, end_sim, arm_seconds, "
         "perception_ms, planning_ms, contacts, max_contact_force, judged, true_id, true_type, "
         "true_ripe, true_status FROM flowers WHERE mission=? ORDER BY id",
         "flowers");
  s.bind(mission);
  std::vector<FlowerRecord> out;
  while (s.step()) {
    FlowerRecord f;
    f.id = s.integer();
    f.session = s.int32();
    f.wall = s.real();
    f.label = s.text();
    f.plantId = s.text();
    f.p_Map.x() = s.real();
    f.p_Map.y() = s.real();
    f.p_Map.z() = s.real();
    f.hasCutPoint = s.boolean();
    f.cutPoint_Map.x() = s.real();
    f.cutPoint_Map.y() = s.real();
    f.cutPoint_Map.z() = s.real();
    f.believedRipe = s.boolean();
    f.confidence = s.real();
    f.result = s.text();
    f.reason = s.text();
    f.attempts = s.int32();
    f.startSim = s.real();
    f.endSim = s.real();
    f.armSeconds = s.real();
    f.perceptionMs = s.real();
    f.planningMs = s.real();
    f.contacts = s.int32();
    f.maxContactForce = s.real();
    f.judged = s.boolean();
    f.trueId = s.text();
    f.trueType = s.text();
    f.trueRipe = s.boolean();
    f.trueStatus = s.text();
    out.push_back(std::move(f));
  }
  return out;
}

PoseSample readPose(Stmt& s) {
  PoseSample p;
  p.session = s.int32();
  p.wall = s.real();
  p.simTime = s.real();
  p.estimate.x = s.real();
  p.estimate.y = s.real();
  p.estimate.yaw = s.real();
  p.hasTruth = s.boolean();
  p.truth.x = s.real();
  p.truth.y = s.real();
  p.truth.yaw = s.real();
  p.odomDistance = s.real();
  p.battery = s.real();
  p.positionSigma = s.real();
  return p;
}

const char* const kPoseCols =
    "SELECT session, wall, sim_time, ex, ey, eyaw, has_truth, tx, ty, tyaw, odom_distance, "
    "battery, sigma FROM poses WHERE mission=? ";

}  // namespace

std::vector<JournalEvent> Journal::events(std::int64_t mission) const {
  std::lock_guard lock(impl_->mu);
  return readEvents(*impl_, mission);
}

std::vector<PlantRecord> Journal::plants(std::int64_t mission) const {
  std::lock_guard lock(impl_->mu);
  return readPlants(*impl_, mission);
}

std::vector<FlowerRecord> Journal::flowers(std::int64_t mission) const {
  std::lock_guard lock(impl_->mu);
  return readFlowers(*impl_, mission);
}

std::vector<PoseSample> Journal::poses(std::int64_t mission) const {
  std::lock_guard lock(impl_->mu);
  static const std::string sql = std::string(kPoseCols) + "ORDER BY id";
  Stmt s(*impl_, sql.c_str(), "poses");
  s.bind(mission);
  std::vector<PoseSample> out;
  while (s.step())
    out.push_back(readPose(s));
  return out;
}

std::vector<MetricSample> Journal::metrics(std::int64_t mission) const {
  std::lock_guard lock(impl_->mu);
  Stmt s(*impl_,
         "SELECT session, wall, name, value, sim_time FROM metrics WHERE mission=? ORDER BY id",
         "metrics");
  s.bind(mission);
  std::vector<MetricSample> out;
  while (s.step()) {
    MetricSample m;
    m.session = s.int32();
    m.wall = s.real();
    m.name = s.text();
    m.value = s.real();
    m.simTime = s.real();
    out.push_back(std::move(m));
  }
  return out;
}

std::vector<ContactRow> Journal::contacts(std::int64_t mission) const {
  std::lock_guard lock(impl_->mu);
  Stmt s(*impl_,
         "SELECT session, robot_link, object, first_time, last_time, max_force, "
         "max_penetration FROM contacts WHERE mission=? ORDER BY session, first_time, "
         "robot_link, object",
         "contacts");
  s.bind(mission);
  std::vector<ContactRow> out;
  while (s.step()) {
    ContactRow r;
    r.session = s.int32();
    r.contact.robotLink = s.text();
    r.contact.object = s.text();
    r.contact.firstTime = s.real();
    r.contact.lastTime = s.real();
    r.contact.maxForce = s.real();
    r.contact.maxPenetration = s.real();
    out.push_back(std::move(r));
  }
  return out;
}

ResumeState Journal::resumeState(std::int64_t mission) const {
  std::lock_guard lock(impl_->mu);
  const Impl& j = *impl_;
  const MissionRow m = requireMission(j, mission);
  ResumeState r;
  r.mission = mission;
  r.status = m.status;
  r.sessions = m.sessions;
  for (auto& p : readPlants(j, mission)) {
    if (p.status == "visited" || p.status == "skipped") r.plantsDone.push_back(p.plantId);
    r.plants[p.plantId] = std::move(p);
  }
  // The last record per label, ordered by that record.
  std::map<std::string, FlowerRecord> last;
  for (auto& f : readFlowers(j, mission))
    last[f.label] = std::move(f);
  for (auto& [label, f] : last)
    r.flowers.push_back(std::move(f));
  std::sort(r.flowers.begin(), r.flowers.end(),
            [](const FlowerRecord& a, const FlowerRecord& b) { return a.id < b.id; });
  for (const auto& f : r.flowers) {
    if (f.result == "harvested") ++r.flowersHarvested;
    if (f.result == "failed") ++r.flowersFailed;
    if (f.result == "skipped") ++r.flowersSkipped;
  }
  {
    static const std::string sql = std::string(kPoseCols) + "ORDER BY id DESC LIMIT 1";
    Stmt s(j, sql.c_str(), "resumeState");
    s.bind(mission);
    if (s.step()) {
      r.lastPose = readPose(s);
      r.battery = r.lastPose->battery;
    }
  }
  {
    Stmt s(j,
           "SELECT max(t) FROM (SELECT max(sim_time) AS t FROM events WHERE mission=?1 "
           "UNION ALL SELECT max(sim_time) FROM poses WHERE mission=?1 "
           "UNION ALL SELECT max(end_sim) FROM flowers WHERE mission=?1 "
           "UNION ALL SELECT max(sim_time) FROM metrics WHERE mission=?1)",
           "resumeState");
    s.bind(mission);
    if (s.step()) {
      const double t = s.real();
      r.lastSimTime = std::isnan(t) ? 0.0 : t;
    }
  }
  {
    Stmt s(j, "SELECT count(*) FROM events WHERE mission=?", "resumeState");
    s.bind(mission);
    if (s.step()) r.eventCount = s.integer();
  }
  {
    Stmt s(j,
           "SELECT id, session, wall, sim_time, state, block, plant, flower, detail FROM events "
           "WHERE mission=? ORDER BY id DESC LIMIT 1",
           "resumeState");
    s.bind(mission);
    if (s.step()) {
      JournalEvent e;
      e.id = s.integer();
      e.session = s.int32();
      e.wall = s.real();
      e.simTime = s.real();
      e.state = s.text();
      e.block = s.int32();
      e.plantId = s.text();
      e.flowerLabel = s.text();
      e.detail = s.text();
      r.lastEvent = std::move(e);
    }
  }
  {
    Stmt s(j, "SELECT key, value FROM kv WHERE mission=? ORDER BY key", "resumeState");
    s.bind(mission);
    while (s.step()) {
      std::string k = s.text();
      r.values[k] = s.text();
    }
  }
  return r;
}

}  // namespace fiore::coordinator
