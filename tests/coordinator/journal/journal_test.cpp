// The SQLite mission journal: schema, exact round trips, crash safety (a child process killed
// with SIGKILL while writing), resume after the crash, and clear errors for bad files.
#include <signal.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "coordinator/journal/journal.hpp"
#include "core/error.hpp"
#include "gtest/gtest.h"

namespace fs = std::filesystem;
using namespace fiore;
using namespace fiore::coordinator;

namespace {

fs::path scratchDir() {
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("fiore_journal_test_" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

// Removes the scratch directory after the tests (FIORE_KEEP_TEST_FILES=1 keeps it, e.g. to
// look at the PNGs). Forked children leave through _exit and never get here.
class ScratchCleanup : public ::testing::Environment {
 public:
  void TearDown() override {
    if (!std::getenv("FIORE_KEEP_TEST_FILES")) {
      std::error_code ec;
      fs::remove_all(scratchDir(), ec);
    }
  }
};
[[maybe_unused]] const auto* const kCleanup =
    ::testing::AddGlobalTestEnvironment(new ScratchCleanup);

std::string freshPath(const std::string& name) {
  const fs::path p = scratchDir() / (name + ".db");
  fs::remove(p);
  fs::remove(p.string() + "-wal");
  fs::remove(p.string() + "-shm");
  return p.string();
}

// Bitwise equality for doubles (NaN == NaN, -0 != +0), so "exact" means exact.
bool same(double a, double b) {
  if (std::isnan(a) && std::isnan(b)) return true;
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}
#define EXPECT_SAME(a, b) EXPECT_TRUE(same((a), (b))) << #a " = " << (a) << ", " #b " = " << (b)

// Raw SQLite access, independent of the Journal, to inspect and to tamper.
struct Raw {
  sqlite3* db = nullptr;
  explicit Raw(const std::string& path) {
    EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    sqlite3_busy_timeout(db, 2000);
  }
  ~Raw() { sqlite3_close(db); }
  std::string one(const std::string& sql) {
    sqlite3_stmt* st = nullptr;
    std::string out;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) != SQLITE_OK)
      return "ERROR " + std::string(sqlite3_errmsg(db));
    if (sqlite3_step(st) == SQLITE_ROW && sqlite3_column_text(st, 0))
      out = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    sqlite3_finalize(st);
    return out;
  }
  int exec(const std::string& sql) {
    return sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr);
  }
};

MissionInfo info(const std::string& world = "test_world") {
  MissionInfo i;
  i.worldName = world;
  i.worldSeed = 42;
  i.configJson = R"({"faults":[]})";
  i.backend = "twin";
  return i;
}

template <class F>
Error expectError(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e;
  }
  ADD_FAILURE() << "no fiore::Error thrown";
  return Error(ErrorCode::kInternal, "", "", "none");
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

}  // namespace

// ------------------------------------------------------------------ schema

TEST(Schema, CreatesWalJournalAndReopensIdempotently) {
  const std::string path = freshPath("schema");
  std::int64_t id = 0;
  {
    Journal j = Journal::open(path);
    EXPECT_EQ(j.path(), path);
    EXPECT_TRUE(j.missions().empty());
    EXPECT_FALSE(j.resumableMission().has_value());
    id = j.beginMission(info());
  }
  {
    Raw raw(path);
    EXPECT_EQ(raw.one("PRAGMA user_version"), std::to_string(kJournalSchemaVersion));
    EXPECT_EQ(raw.one("PRAGMA application_id"), std::to_string(kJournalApplicationId));
    EXPECT_EQ(raw.one("PRAGMA journal_mode"), "wal");
    for (const char* t : {"missions", "sessions", "events", "plants", "flowers", "poses", "metrics",
                          "contacts", "kv"})
      EXPECT_EQ(raw.one(std::string("SELECT count(*) FROM sqlite_master WHERE type='table' AND "
                                    "name='") +
                        t + "'"),
                "1")
          << t;
  }
  const std::string schemaBefore =
      Raw(path).one("SELECT group_concat(sql, ';') FROM sqlite_master");
  for (int k = 0; k < 3; ++k) {
    Journal j = Journal::open(path);
    ASSERT_EQ(j.missions().size(), 1u);
    EXPECT_EQ(j.missions()[0].id, id);
    EXPECT_EQ(j.resumableMission(), id);
  }
  EXPECT_EQ(Raw(path).one("SELECT group_concat(sql, ';') FROM sqlite_master"), schemaBefore);
  // Read-only opening reads but refuses to write.
  Journal ro = Journal::open(path, JournalOptions{.readOnly = true});
  EXPECT_EQ(ro.mission(id).info.worldName, "test_world");
  const Error e = expectError([&] { ro.recordEvent(id, JournalEvent{}); });
  EXPECT_TRUE(contains(e.what(), path)) << e.what();
  EXPECT_TRUE(contains(e.what(), "read")) << e.what();
}

TEST(Schema, BothDurabilityModesWorkAndReportTheirCost) {
  for (auto mode : {JournalDurability::kProcessCrash, JournalDurability::kPowerLoss}) {
    const std::string path = freshPath(mode == JournalDurability::kPowerLoss ? "full" : "normal");
    Journal j = Journal::open(path, JournalOptions{.durability = mode});
    EXPECT_EQ(Raw(path).one("PRAGMA journal_mode"), "wal");
    const auto id = j.beginMission(info());
    const int n = 300;
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < n; ++i) {
      JournalEvent e;
      e.simTime = i;
      e.state = "drive";
      j.recordEvent(id, e);
    }
    const double us =
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() /
        n;
    EXPECT_EQ(j.events(id).size(), static_cast<std::size_t>(n));
    std::printf("[ figures  ] synchronous=%s: %.1f us per committed event\n",
                mode == JournalDurability::kPowerLoss ? "FULL" : "NORMAL", us);
  }
}

// ------------------------------------------------------------------ round trips

namespace {

struct Gen {
  std::mt19937_64 rng;
  explicit Gen(std::uint64_t seed) : rng(seed) {}
  double real() {
    // Mix ordinary values with the awkward ones SQLite must carry exactly.
    switch (rng() % 10) {
      case 0: return std::numeric_limits<double>::quiet_NaN();
      case 1: return std::numeric_limits<double>::infinity();
      case 2: return -0.0;
      case 3: return std::numeric_limits<double>::denorm_min();
      case 4: return 1e300 * (rng() % 2 ? 1 : -1);
      default: return std::uniform_real_distribution<double>(-1e4, 1e4)(rng);
    }
  }
  int integer() { return static_cast<int>(rng() % 2001) - 1000; }
  bool flag() { return rng() % 2; }
  std::string text() {
    static const std::vector<std::string> parts{"b0_p03",
                                                "it's",
                                                "\"quoted\"",
                                                "Zucchini-Blüte 🌼",
                                                "{\"json\": [1, 2]}",
                                                "",
                                                std::string("nul\0inside", 10),
                                                "line\nbreak",
                                                "; DROP TABLE events; --"};
    std::string s;
    const int n = static_cast<int>(rng() % 3);
    for (int i = 0; i < n; ++i)
      s += parts[rng() % parts.size()];
    return s;
  }
};

}  // namespace

TEST(RoundTrip, EveryRecordTypeComesBackBitForBit) {
  const std::string path = freshPath("roundtrip");
  Gen g(20261213);
  MissionInfo mi = info("Serra \"Nord\" 🌼");
  mi.worldSeed = std::numeric_limits<std::uint64_t>::max();  // beyond int64: stored bit-exact
  mi.startedWall = 1.7e9 + 0.123456789;
  std::vector<JournalEvent> events;
  std::vector<PlantRecord> plants;
  std::vector<FlowerRecord> flowers;
  std::vector<PoseSample> poses;
  std::vector<MetricSample> metrics;
  std::vector<RefereeContact> contacts;
  std::int64_t id = 0;
  {
    Journal j = Journal::open(path);
    id = j.beginMission(mi);
    for (int i = 0; i < 60; ++i) {
      JournalEvent e;
      e.simTime = g.real();
      e.state = g.text();
      e.block = g.integer();
      e.plantId = g.text();
      e.flowerLabel = g.text();
      e.detail = g.text();
      const auto rowId = j.recordEvent(id, e);
      EXPECT_GT(rowId, 0);
      events.push_back(e);

      PlantRecord p;
      p.plantId = "plant_" + std::to_string(i) + g.text();
      p.order = g.integer();
      p.status = std::vector<std::string>{"pending", "visiting", "visited", "skipped"}[i % 4];
      p.reason = g.text();
      p.hasStop = g.flag();
      p.stop = {g.real(), g.real(), g.real()};
      p.approached = g.flag();
      p.approachDistance = g.real();
      p.viewpoints = g.integer();
      p.flowersDetected = g.integer();
      p.arrivedSim = g.real();
      p.leftSim = g.real();
      p.driveSeconds = g.real();
      p.surveySeconds = g.real();
      j.recordPlant(id, p);
      plants.push_back(p);

      FlowerRecord f;
      f.label = "f" + std::to_string(i) + g.text();
      f.plantId = g.text();
      f.p_Map = Vec3(g.real(), g.real(), g.real());
      f.hasCutPoint = g.flag();
      f.cutPoint_Map = Vec3(g.real(), g.real(), g.real());
      f.believedRipe = g.flag();
      f.confidence = g.real();
      f.result = std::vector<std::string>{"harvested", "failed", "skipped"}[i % 3];
      f.reason = g.text();
      f.attempts = g.integer();
      f.startSim = g.real();
      f.endSim = g.real();
      f.armSeconds = g.real();
      f.perceptionMs = g.real();
      f.planningMs = g.real();
      f.contacts = g.integer();
      f.maxContactForce = g.real();
      f.judged = g.flag();
      f.trueId = g.text();
      f.trueType = g.text();
      f.trueRipe = g.flag();
      f.trueStatus = g.text();
      f.id = j.recordFlower(id, f);
      flowers.push_back(f);

      PoseSample s;
      s.simTime = g.real();
      s.estimate = {g.real(), g.real(), g.real()};
      s.hasTruth = g.flag();
      s.truth = {g.real(), g.real(), g.real()};
      s.odomDistance = g.real();
      s.battery = g.real();
      s.positionSigma = g.real();
      j.recordPose(id, s);
      poses.push_back(s);

      MetricSample mtr;
      mtr.name = "planner.x" + g.text();
      mtr.value = g.real();
      mtr.simTime = g.real();
      j.recordMetric(id, mtr.name, mtr.value, mtr.simTime);
      metrics.push_back(mtr);

      RefereeContact c;
      c.robotLink = "arm_link_" + std::to_string(i);
      c.object = g.text();
      c.firstTime = i + 0.25;
      c.lastTime = g.real();
      c.maxForce = g.real();
      c.maxPenetration = g.real();
      contacts.push_back(c);
    }
    j.recordContacts(id, contacts);
    j.putValue(id, "next_plant", "b1_p02");
    j.putValue(id, std::string("k\0ey", 4), std::string("v\0al", 4));
    j.putValue(id, "next_plant", "b1_p03");  // replaces
  }
  Journal j = Journal::open(path);
  const MissionRow m = j.mission(id);
  EXPECT_EQ(m.info.worldName, mi.worldName);
  EXPECT_EQ(m.info.worldSeed, mi.worldSeed);
  EXPECT_EQ(m.info.configJson, mi.configJson);
  EXPECT_EQ(m.info.backend, mi.backend);
  EXPECT_SAME(m.info.startedWall, mi.startedWall);
  EXPECT_EQ(m.status, "running");
  EXPECT_EQ(m.sessions, 1);

  const auto ev = j.events(id);
  ASSERT_EQ(ev.size(), events.size());
  for (std::size_t i = 0; i < ev.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_SAME(ev[i].simTime, events[i].simTime);
    EXPECT_EQ(ev[i].state, events[i].state);
    EXPECT_EQ(ev[i].block, events[i].block);
    EXPECT_EQ(ev[i].plantId, events[i].plantId);
    EXPECT_EQ(ev[i].flowerLabel, events[i].flowerLabel);
    EXPECT_EQ(ev[i].detail, events[i].detail);
    EXPECT_EQ(ev[i].session, 1);
    EXPECT_GT(ev[i].wall, 1.6e9);
    if (i) {
      EXPECT_GT(ev[i].id, ev[i - 1].id);
    }
  }
  auto pl = j.plants(id);
  ASSERT_EQ(pl.size(), plants.size());
  std::sort(plants.begin(), plants.end(), [](const PlantRecord& a, const PlantRecord& b) {
    return a.order != b.order ? a.order < b.order : a.plantId < b.plantId;
  });
  for (std::size_t i = 0; i < pl.size(); ++i) {
    SCOPED_TRACE(i);
    const auto &a = pl[i], &b = plants[i];
    EXPECT_EQ(a.plantId, b.plantId);
    EXPECT_EQ(a.order, b.order);
    EXPECT_EQ(a.status, b.status);
    EXPECT_EQ(a.reason, b.reason);
    EXPECT_EQ(a.hasStop, b.hasStop);
    EXPECT_SAME(a.stop.x, b.stop.x);
    EXPECT_SAME(a.stop.y, b.stop.y);
    EXPECT_SAME(a.stop.yaw, b.stop.yaw);
    EXPECT_EQ(a.approached, b.approached);
    EXPECT_SAME(a.approachDistance, b.approachDistance);
    EXPECT_EQ(a.viewpoints, b.viewpoints);
    EXPECT_EQ(a.flowersDetected, b.flowersDetected);
    EXPECT_SAME(a.arrivedSim, b.arrivedSim);
    EXPECT_SAME(a.leftSim, b.leftSim);
    EXPECT_SAME(a.driveSeconds, b.driveSeconds);
    EXPECT_SAME(a.surveySeconds, b.surveySeconds);
  }
  const auto fl = j.flowers(id);
  ASSERT_EQ(fl.size(), flowers.size());
  for (std::size_t i = 0; i < fl.size(); ++i) {
    SCOPED_TRACE(i);
    const auto &a = fl[i], &b = flowers[i];
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(a.label, b.label);
    EXPECT_EQ(a.plantId, b.plantId);
    for (int k = 0; k < 3; ++k) {
      EXPECT_SAME(a.p_Map[k], b.p_Map[k]);
      EXPECT_SAME(a.cutPoint_Map[k], b.cutPoint_Map[k]);
    }
    EXPECT_EQ(a.hasCutPoint, b.hasCutPoint);
    EXPECT_EQ(a.believedRipe, b.believedRipe);
    EXPECT_SAME(a.confidence, b.confidence);
    EXPECT_EQ(a.result, b.result);
    EXPECT_EQ(a.reason, b.reason);
    EXPECT_EQ(a.attempts, b.attempts);
    EXPECT_SAME(a.startSim, b.startSim);
    EXPECT_SAME(a.endSim, b.endSim);
    EXPECT_SAME(a.armSeconds, b.armSeconds);
    EXPECT_SAME(a.perceptionMs, b.perceptionMs);
    EXPECT_SAME(a.planningMs, b.planningMs);
    EXPECT_EQ(a.contacts, b.contacts);
    EXPECT_SAME(a.maxContactForce, b.maxContactForce);
    EXPECT_EQ(a.judged, b.judged);
    EXPECT_EQ(a.trueId, b.trueId);
    EXPECT_EQ(a.trueType, b.trueType);
    EXPECT_EQ(a.trueRipe, b.trueRipe);
    EXPECT_EQ(a.trueStatus, b.trueStatus);
    EXPECT_EQ(a.session, 1);
  }
  const auto ps = j.poses(id);
  ASSERT_EQ(ps.size(), poses.size());
  for (std::size_t i = 0; i < ps.size(); ++i) {
    SCOPED_TRACE(i);
    const auto &a = ps[i], &b = poses[i];
    EXPECT_SAME(a.simTime, b.simTime);
    EXPECT_SAME(a.estimate.x, b.estimate.x);
    EXPECT_SAME(a.estimate.y, b.estimate.y);
    EXPECT_SAME(a.estimate.yaw, b.estimate.yaw);
    EXPECT_EQ(a.hasTruth, b.hasTruth);
    EXPECT_SAME(a.truth.x, b.truth.x);
    EXPECT_SAME(a.truth.y, b.truth.y);
    EXPECT_SAME(a.truth.yaw, b.truth.yaw);
    EXPECT_SAME(a.odomDistance, b.odomDistance);
    EXPECT_SAME(a.battery, b.battery);
    EXPECT_SAME(a.positionSigma, b.positionSigma);
  }
  const auto ms = j.metrics(id);
  ASSERT_EQ(ms.size(), metrics.size());
  for (std::size_t i = 0; i < ms.size(); ++i) {
    EXPECT_EQ(ms[i].name, metrics[i].name);
    EXPECT_SAME(ms[i].value, metrics[i].value);
    EXPECT_SAME(ms[i].simTime, metrics[i].simTime);
  }
  const auto cs = j.contacts(id);
  ASSERT_EQ(cs.size(), contacts.size());
  for (std::size_t i = 0; i < cs.size(); ++i) {  // ordered by first time = recording order
    const auto &a = cs[i].contact, &b = contacts[i];
    EXPECT_EQ(a.robotLink, b.robotLink);
    EXPECT_EQ(a.object, b.object);
    EXPECT_SAME(a.firstTime, b.firstTime);
    EXPECT_SAME(a.lastTime, b.lastTime);
    EXPECT_SAME(a.maxForce, b.maxForce);
    EXPECT_SAME(a.maxPenetration, b.maxPenetration);
  }
  EXPECT_EQ(j.value(id, "next_plant"), "b1_p03");
  EXPECT_EQ(j.value(id, std::string("k\0ey", 4)), std::string("v\0al", 4));
  EXPECT_FALSE(j.value(id, "absent").has_value());
}

TEST(RoundTrip, PlantUpsertKeepsTheLatestAndContactsGrowInPlace) {
  const std::string path = freshPath("upsert");
  Journal j = Journal::open(path);
  const auto id = j.beginMission(info());
  for (int k = 0; k < 3; ++k) {
    PlantRecord p;
    p.plantId = "b0_p0" + std::to_string(k);
    p.order = k;
    j.recordPlant(id, p);
  }
  PlantRecord p;
  p.plantId = "b0_p01";
  p.order = 1;
  p.status = "visited";
  p.flowersDetected = 3;
  j.recordPlant(id, p);
  const auto pl = j.plants(id);
  ASSERT_EQ(pl.size(), 3u);
  EXPECT_EQ(pl[0].plantId, "b0_p00");
  EXPECT_EQ(pl[1].plantId, "b0_p01");
  EXPECT_EQ(pl[1].status, "visited");
  EXPECT_EQ(pl[1].flowersDetected, 3);
  EXPECT_EQ(pl[2].status, "pending");

  RefereeContact c{"arm_link_5", "b0_p01_leaves", 1.0, 1.5, 2.0, 0.01};
  j.recordContacts(id, {c});
  c.lastTime = 3.0;
  c.maxForce = 5.0;
  j.recordContacts(id, {c});  // the same merged contact, grown
  const auto cs = j.contacts(id);
  ASSERT_EQ(cs.size(), 1u);
  EXPECT_EQ(cs[0].contact.lastTime, 3.0);
  EXPECT_EQ(cs[0].contact.maxForce, 5.0);
}

// ------------------------------------------------------------------ crash safety

namespace {

// Deterministic record i of the crash stream (so the parent can check content, not only count).
JournalEvent streamEvent(int i) {
  JournalEvent e;
  e.simTime = 0.1 * i;
  e.state = "state_" + std::to_string(i % 22);
  e.block = i % 22 + 1;
  e.plantId = "b0_p" + std::to_string(i / 50);
  e.detail = "{\"i\":" + std::to_string(i) + "}";
  return e;
}
FlowerRecord streamFlower(int i) {
  FlowerRecord f;
  f.label = "flower_" + std::to_string(i);
  f.plantId = "b0_p" + std::to_string(i / 50);
  f.p_Map = Vec3(i, -i, 0.5 + 1e-3 * i);
  f.result = i % 3 ? "harvested" : "failed";
  f.attempts = 1 + i % 2;
  f.armSeconds = 3.0 + 0.01 * i;
  return f;
}

// Child: writes records forever (events, flowers, poses in turn), reporting after each commit
// the total committed so far through the pipe; the parent kills it with SIGKILL.
[[noreturn]] void crashChild(const std::string& path, int fd, bool selfKillAt) {
  try {
    Journal j = Journal::open(path);
    const auto id = j.beginMission(info("crash"));
    std::int32_t total = 0;
    for (int i = 0;; ++i) {
      switch (i % 3) {
        case 0: j.recordEvent(id, streamEvent(i / 3)); break;
        case 1: j.recordFlower(id, streamFlower(i / 3)); break;
        default: {
          PoseSample s;
          s.simTime = 0.1 * (i / 3);
          s.estimate = {0.01 * i, 0.02 * i, 0.001 * i};
          s.odomDistance = 0.01 * i;
          j.recordPose(id, s);
        }
      }
      ++total;
      if (::write(fd, &total, sizeof total) != sizeof total) ::_exit(3);
      if (selfKillAt && total == 1500) ::raise(SIGKILL);  // dies without closing anything
    }
  } catch (...) {
    ::_exit(2);
  }
}

}  // namespace

TEST(Crash, EveryCommittedRecordSurvivesSigkillMidStream) {
  for (bool selfKill : {false, true}) {
    SCOPED_TRACE(selfKill ? "child kills itself" : "parent kills the child mid-write");
    const std::string path = freshPath(selfKill ? "crash_self" : "crash");
    int fds[2];
    ASSERT_EQ(::pipe(fds), 0);
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      ::close(fds[0]);
      crashChild(path, fds[1], selfKill);
    }
    ::close(fds[1]);
    std::int32_t acked = 0, v = 0;
    bool killed = false;
    while (::read(fds[0], &v, sizeof v) == sizeof v) {
      acked = v;
      if (!selfKill && !killed && acked >= 1200) {  // kill it while it keeps writing
        ::kill(pid, SIGKILL);
        killed = true;
      }
    }
    ::close(fds[0]);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFSIGNALED(status)) << "child exit status " << status;
    EXPECT_EQ(WTERMSIG(status), SIGKILL);
    ASSERT_GE(acked, 1200);

    Journal j = Journal::open(path);
    const auto id = j.resumableMission();
    ASSERT_TRUE(id.has_value());
    const auto ev = j.events(*id);
    const auto fl = j.flowers(*id);
    const auto ps = j.poses(*id);
    const std::int64_t found = static_cast<std::int64_t>(ev.size() + fl.size() + ps.size());
    // Everything acknowledged is there; at most the one record committed but not yet acked.
    EXPECT_GE(found, acked);
    EXPECT_LE(found, acked + 1);
    if (selfKill) {
      EXPECT_EQ(found, 1500);
    }
    for (std::size_t i = 0; i < ev.size(); ++i) {
      const JournalEvent want = streamEvent(static_cast<int>(i));
      ASSERT_EQ(ev[i].detail, want.detail);
      ASSERT_EQ(ev[i].state, want.state);
      ASSERT_EQ(ev[i].simTime, want.simTime);
    }
    for (std::size_t i = 0; i < fl.size(); ++i) {
      const FlowerRecord want = streamFlower(static_cast<int>(i));
      ASSERT_EQ(fl[i].label, want.label);
      ASSERT_EQ(fl[i].p_Map, want.p_Map);
      ASSERT_EQ(fl[i].armSeconds, want.armSeconds);
    }
    std::printf("[ figures  ] %s: %d acknowledged, %lld found after SIGKILL\n",
                selfKill ? "self-kill" : "parent kill", acked, static_cast<long long>(found));
  }
}

TEST(Crash, ResumeContinuesTheSameMissionAfterSigkill) {
  const std::string path = freshPath("resume");
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    try {
      Journal j = Journal::open(path);
      j.beginMission(info("first"));  // an older mission, finished
      j.finishMission(1, "finished");
      const auto id = j.beginMission(info("resume"));
      for (int k = 0; k < 4; ++k) {
        PlantRecord p;
        p.plantId = "b0_p0" + std::to_string(k);
        p.order = k;
        j.recordPlant(id, p);
      }
      for (int k = 0; k < 3; ++k) {
        PlantRecord p;
        p.plantId = "b0_p0" + std::to_string(k);
        p.order = k;
        p.status = k == 1 ? "skipped" : k == 2 ? "visiting" : "visited";
        p.reason = k == 1 ? "blocked aisle" : "";
        j.recordPlant(id, p);
        PoseSample s;
        s.simTime = 10.0 * (k + 1);
        s.estimate = {1.0 * k, 0.5, 0.1};
        s.hasTruth = true;
        s.truth = {1.0 * k + 0.02, 0.49, 0.11};
        s.battery = 0.9 - 0.1 * k;
        j.recordPose(id, s);
      }
      FlowerRecord f = streamFlower(0);
      f.result = "harvested";
      f.endSim = 31.5;
      j.recordFlower(id, f);
      f.result = "failed";  // a second record of another label
      f.label = "flower_1";
      f.reason = "cut failed";
      j.recordFlower(id, f);
      j.putValue(id, "box", "1");
      JournalEvent e;
      e.simTime = 32.0;
      e.state = "approach";
      e.plantId = "b0_p02";
      j.recordEvent(id, e);
      ::raise(SIGKILL);
    } catch (...) {
    }
    ::_exit(2);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status));

  Journal j = Journal::open(path);
  const auto id = j.resumableMission();
  ASSERT_EQ(id, 2);
  const ResumeState s = j.resumeState(*id);
  EXPECT_EQ(s.status, "running");
  EXPECT_EQ(s.sessions, 1);
  EXPECT_EQ(s.plantsDone, (std::vector<std::string>{"b0_p00", "b0_p01"}));
  ASSERT_EQ(s.plants.size(), 4u);
  EXPECT_EQ(s.plants.at("b0_p01").reason, "blocked aisle");
  EXPECT_EQ(s.plants.at("b0_p02").status, "visiting");
  EXPECT_EQ(s.plants.at("b0_p03").status, "pending");
  ASSERT_EQ(s.flowers.size(), 2u);
  EXPECT_EQ(s.flowers[0].label, "flower_0");
  EXPECT_EQ(s.flowers[1].reason, "cut failed");
  EXPECT_EQ(s.flowersHarvested, 1);
  EXPECT_EQ(s.flowersFailed, 1);
  ASSERT_TRUE(s.lastPose.has_value());
  EXPECT_EQ(s.lastPose->estimate.x, 2.0);
  EXPECT_EQ(s.lastPose->truth.x, 2.02);
  EXPECT_DOUBLE_EQ(s.battery, 0.7);
  EXPECT_EQ(s.lastSimTime, 32.0);
  ASSERT_TRUE(s.lastEvent.has_value());
  EXPECT_EQ(s.lastEvent->state, "approach");
  EXPECT_EQ(s.eventCount, 1);
  EXPECT_EQ(s.values.at("box"), "1");

  const ResumeState r = j.resumeMission(*id);
  EXPECT_EQ(r.sessions, 2);
  EXPECT_EQ(j.currentSession(*id), 2);
  ASSERT_TRUE(r.lastEvent.has_value());
  EXPECT_EQ(r.lastEvent->state, "resume");
  EXPECT_EQ(r.lastEvent->session, 2);
  EXPECT_EQ(r.lastEvent->simTime, 32.0);
  EXPECT_EQ(j.sessionStarts(*id).size(), 2u);
  j.recordFlower(*id, streamFlower(7));
  EXPECT_EQ(j.flowers(*id).back().session, 2);
  j.finishMission(*id, "finished", R"({"harvested": 2})");
  EXPECT_FALSE(j.resumableMission().has_value());
  EXPECT_EQ(j.mission(*id).summaryJson, R"({"harvested": 2})");
  EXPECT_GT(j.mission(*id).finishedWall, 0);
  const Error e = expectError([&] { j.resumeMission(*id); });
  EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
  EXPECT_TRUE(contains(e.what(), "finished")) << e.what();
}

// ------------------------------------------------------------------ errors

TEST(Errors, NotADatabase) {
  const std::string path = freshPath("garbage");
  {
    std::ofstream(path) << "this is a text file, certainly not SQLite, but long enough to have a "
                           "header of a hundred bytes: xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx\n";
  }
  const Error e = expectError([&] { Journal::open(path); });
  EXPECT_EQ(e.code(), ErrorCode::kParseError);
  EXPECT_TRUE(contains(e.what(), path)) << e.what();
  EXPECT_TRUE(contains(e.what(), "not a SQLite database")) << e.what();
  EXPECT_TRUE(contains(e.what(), "file is not a database")) << e.what();  // SQLite's own words
}

TEST(Errors, ForeignSqliteDatabase) {
  const std::string path = freshPath("foreign");
  {
    Raw raw(path);
    raw.exec("CREATE TABLE recipes(name TEXT)");
  }
  const Error e = expectError([&] { Journal::open(path); });
  EXPECT_EQ(e.code(), ErrorCode::kParseError);
  EXPECT_TRUE(contains(e.what(), "not a fiore journal")) << e.what();
  EXPECT_TRUE(contains(e.what(), "recipes")) << e.what();
}

TEST(Errors, DirectoryMissingDirectoryAndUnwritableLocation) {
  const fs::path dir = scratchDir() / "a_directory";
  fs::create_directories(dir);
  Error e = expectError([&] { Journal::open(dir.string()); });
  EXPECT_EQ(e.code(), ErrorCode::kFileNotFound);
  EXPECT_TRUE(contains(e.what(), "directory")) << e.what();

  const std::string missing = (scratchDir() / "no" / "such" / "j.db").string();
  e = expectError([&] { Journal::open(missing); });
  EXPECT_EQ(e.code(), ErrorCode::kFileNotFound);
  EXPECT_TRUE(contains(e.what(), missing)) << e.what();
  EXPECT_TRUE(contains(e.what(), "does not exist")) << e.what();

  // /proc refuses new files even to root: SQLite's own "unable to open" comes through.
  e = expectError([] { Journal::open("/proc/fiore_journal_test.db"); });
  EXPECT_EQ(e.code(), ErrorCode::kFileNotFound);
  EXPECT_TRUE(contains(e.what(), "/proc/fiore_journal_test.db")) << e.what();
  EXPECT_TRUE(contains(e.what(), "unable to open")) << e.what();

  e = expectError([&] { Journal::open(freshPath("absent"), JournalOptions{.readOnly = true}); });
  EXPECT_EQ(e.code(), ErrorCode::kFileNotFound);
}

TEST(Errors, ReadOnlyFile) {
  const std::string path = freshPath("readonly");
  { Journal::open(path).beginMission(info()); }
  fs::permissions(path, fs::perms::owner_read | fs::perms::group_read | fs::perms::others_read);
  const Error e = expectError([&] { Journal::open(path); });
  EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
  EXPECT_TRUE(contains(e.what(), path)) << e.what();
  EXPECT_TRUE(contains(e.what(), "read-only")) << e.what();
  // It can still be read.
  Journal ro = Journal::open(path, JournalOptions{.readOnly = true});
  EXPECT_EQ(ro.missions().size(), 1u);
  fs::permissions(path, fs::perms::owner_all);
}

TEST(Errors, JournalFromANewerSchema) {
  const std::string path = freshPath("newer");
  { Journal::open(path).beginMission(info()); }
  {
    Raw raw(path);
    ASSERT_EQ(raw.exec("PRAGMA user_version=" + std::to_string(kJournalSchemaVersion + 1)),
              SQLITE_OK);
  }
  for (bool ro : {false, true}) {
    const Error e = expectError([&] { Journal::open(path, JournalOptions{.readOnly = ro}); });
    EXPECT_EQ(e.code(), ErrorCode::kUnsupported);
    EXPECT_TRUE(contains(e.what(), "newer")) << e.what();
    EXPECT_TRUE(contains(e.what(), std::to_string(kJournalSchemaVersion + 1))) << e.what();
  }
}

TEST(Errors, LockedByAnotherConnection) {
  const std::string path = freshPath("locked");
  Journal j = Journal::open(path, JournalOptions{.busyTimeoutMs = 50});
  const auto id = j.beginMission(info());
  Raw other(path);
  ASSERT_EQ(other.exec("BEGIN EXCLUSIVE"), SQLITE_OK);
  const auto t0 = std::chrono::steady_clock::now();
  const Error e = expectError([&] { j.recordEvent(id, JournalEvent{}); });
  const double waited =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
  EXPECT_TRUE(contains(e.what(), "locked")) << e.what();
  EXPECT_GE(waited, 40.0);  // the busy timeout was honoured
  other.exec("COMMIT");
  j.recordEvent(id, JournalEvent{});  // usable again once the lock is gone
  EXPECT_EQ(j.events(id).size(), 1u);
}

TEST(Errors, BadArgumentsAndUnknownMissions) {
  Journal j = Journal::open(freshPath("args"));
  const auto id = j.beginMission(info());
  auto code = [](auto&& f) { return expectError(f).code(); };
  EXPECT_EQ(code([&] { j.recordEvent(id + 7, JournalEvent{}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(code([&] { j.mission(id + 7); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(code([&] { j.finishMission(id + 7, "finished"); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(code([&] { j.finishMission(id, "running"); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(code([&] { j.recordPlant(id, PlantRecord{}); }), ErrorCode::kInvalidArgument);
  PlantRecord p;
  p.plantId = "b0_p00";
  p.status = "done";
  const Error e = expectError([&] { j.recordPlant(id, p); });
  EXPECT_TRUE(contains(e.what(), "'done'")) << e.what();
  FlowerRecord f;
  f.label = "x";
  f.result = "picked";
  EXPECT_EQ(code([&] { j.recordFlower(id, f); }), ErrorCode::kInvalidArgument);
  f.label = "";
  f.result = "failed";
  EXPECT_EQ(code([&] { j.recordFlower(id, f); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(code([&] { j.recordMetric(id, "", 1.0); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(code([&] { j.putValue(id + 7, "k", "v"); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(code([] { Journal::open(""); }), ErrorCode::kInvalidArgument);
  // Nothing half-written by the failed calls.
  EXPECT_TRUE(j.plants(id).empty());
  EXPECT_TRUE(j.flowers(id).empty());
}

TEST(Concurrency, AReaderSeesEveryCommitWhileTheMissionWrites) {
  const std::string path = freshPath("reader");
  Journal writer = Journal::open(path);
  const auto id = writer.beginMission(info());
  const Journal reader = Journal::open(path, JournalOptions{.readOnly = true});
  for (int i = 1; i <= 50; ++i) {
    writer.recordEvent(id, streamEvent(i));
    ASSERT_EQ(reader.events(id).size(), static_cast<std::size_t>(i));  // WAL: no blocking
  }
  // Two writer threads through one Journal: every record lands once.
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t)
    threads.emplace_back([&, t] {
      for (int i = 0; i < 100; ++i)
        writer.recordMetric(id, t ? "thread_b" : "thread_a", i);
    });
  for (auto& th : threads)
    th.join();
  EXPECT_EQ(reader.metrics(id).size(), 200u);
}

TEST(Errors, TruncatedJournalIsAnErrorNotACrash) {
  const std::string path = freshPath("truncated");
  {
    Journal j = Journal::open(path);
    const auto id = j.beginMission(info());
    for (int i = 0; i < 400; ++i)
      j.recordEvent(id, streamEvent(i));
  }  // closing checkpoints the WAL into the main file
  ASSERT_FALSE(fs::exists(path + "-wal") && fs::file_size(path + "-wal") > 0);
  const auto size = fs::file_size(path);
  ASSERT_GT(size, 8192u);
  fs::resize_file(path, size / 2);
  const Error e = expectError([&] {
    Journal j = Journal::open(path);
    for (const auto& m : j.missions())
      j.events(m.id);
  });
  EXPECT_TRUE(contains(e.what(), path)) << e.what();
  EXPECT_EQ(e.code(), ErrorCode::kParseError) << e.what();
}
