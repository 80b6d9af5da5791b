// The end-of-mission report: figures from the journal (every session) and the referee's final
// view; JSON and a plain-text summary. Definitions are in report.hpp.
#include "coordinator/journal/report.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <tuple>

#include "core/error.hpp"

namespace fiore::coordinator {

namespace {

bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

double finiteOr(double v, double fallback) {
  return std::isfinite(v) ? v : fallback;
}

double wrapAngle(double a) {
  a = std::fmod(a + M_PI, 2.0 * M_PI);
  if (a < 0) a += 2.0 * M_PI;
  return a - M_PI;
}

bool isCutStatus(const std::string& s) {
  return s == "free" || s == "held" || s == "in_box";
}

}  // namespace

Stat statOf(std::vector<double> values) {
  values.erase(
      std::remove_if(values.begin(), values.end(), [](double v) { return !std::isfinite(v); }),
      values.end());
  Stat s;
  if (values.empty()) return s;
  std::sort(values.begin(), values.end());
  s.count = static_cast<int>(values.size());
  for (double v : values)
    s.sum += v;
  s.mean = s.sum / s.count;
  s.min = values.front();
  s.max = values.back();
  // Nearest rank: the ceil(0.95 n)-th smallest (1-based).
  const auto rank = static_cast<std::size_t>(std::ceil(0.95 * static_cast<double>(s.count)));
  s.p95 = values[std::max<std::size_t>(rank, 1) - 1];
  return s;
}

std::string contactKind(const std::string& object) {
  if (object.rfind("greenhouse/", 0) == 0) return "greenhouse";
  if (object.rfind("fiore_mm/", 0) == 0) return "robot";
  if (endsWith(object, "_leaves")) return "leaves";
  if (endsWith(object, "_stem") || endsWith(object, "_base") || endsWith(object, "_string"))
    return "stem";
  if (endsWith(object, "_peduncle")) return "flower";
  // The piece of a cut peduncle left on the plant ("<flower>_stub"): was "other", which the
  // blocked-aisle test took for the crate.
  if (endsWith(object, "_stub")) return "flower";
  // Obstacles dropped into the twin at run time (the blocked-aisle crate: "obstacle/<name>").
  if (object.rfind("obstacle/", 0) == 0) return "obstacle";
  // A flower link: "<plant>_f<digits>".
  const auto pos = object.rfind("_f");
  if (pos != std::string::npos && pos + 2 < object.size() &&
      std::all_of(object.begin() + static_cast<std::ptrdiff_t>(pos) + 2, object.end(),
                  [](char c) { return c >= '0' && c <= '9'; }))
    return "flower";
  return "other";
}

std::string phaseGroup(const std::string& phase) {
  static const std::set<std::string> arm{"survey", "harvest", "arm_safe"};
  static const std::set<std::string> base{"drive",  "leave_bed",      "settle",
                                          "turn",   "approach",       "retreat",
                                          "escape", "return_to_dock", "retry_shift"};
  if (arm.count(phase)) return "arm";
  if (base.count(phase)) return "base";
  if (phase == "battery_trip" || phase == "charging") return "battery";
  if (phase == "localize") return "localization";
  return "other";
}

// A record of a retry from a shifted base pose: "<stop>/s<digits>r" then "#" or "/".
bool isRetryLabel(const std::string& label) {
  for (std::size_t k = label.find("/s"); k != std::string::npos; k = label.find("/s", k + 1)) {
    std::size_t i = k + 2;
    while (i < label.size() && std::isdigit(static_cast<unsigned char>(label[i])))
      ++i;
    if (i > k + 2 && i + 1 < label.size() && label[i] == 'r' &&
        (label[i + 1] == '#' || label[i + 1] == '/'))
      return true;
  }
  return false;
}

MissionReport buildReport(const Journal& journal, std::int64_t missionId, const ReportInputs& in) {
  const MissionRow m = journal.mission(missionId);
  const auto plants = journal.plants(missionId);
  const auto records = journal.flowers(missionId);
  const auto poses = journal.poses(missionId);
  const auto events = journal.events(missionId);
  auto metrics = journal.metrics(missionId);
  const auto contactRows = journal.contacts(missionId);
  const auto sessionStarts = journal.sessionStarts(missionId);

  MissionReport r;
  r.mission = missionId;
  r.worldName = m.info.worldName;
  r.worldSeed = m.info.worldSeed;
  r.backend = m.info.backend;
  r.status = m.status;
  r.sessions = m.sessions;
  r.judged = in.judged;
  r.overlayImages = in.overlayImages;
  r.refereeFlowersInBox = in.flowersInBox;
  r.path = poses;
  r.plants = plants;

  // ---------------------------------------------------------------- stop visits
  {
    std::set<std::pair<int, std::string>> seen;
    for (const auto& e : events) {
      if (e.state != "survey") continue;
      const auto d = nlohmann::json::parse(e.detail, nullptr, false);
      if (!d.is_object() || !d.contains("stop") || !d["stop"].is_string()) continue;
      const std::string key = d["stop"].get<std::string>();
      if (!seen.insert({e.session, key}).second) continue;
      // The pose sample journaled with the transition (same session and sim time).
      const auto it = std::lower_bound(poses.begin(), poses.end(), e.simTime - 1e-6,
                                       [](const PoseSample& p, double t) { return p.simTime < t; });
      for (auto q = it; q != poses.end() && q->simTime <= e.simTime + 0.5; ++q)
        if (q->session == e.session) {
          r.stopVisits.push_back({key, e.session, e.simTime, q->estimate});
          break;
        }
    }
  }

  // ---------------------------------------------------------------- plants
  std::map<std::string, const PlantRecord*> plantById;
  for (const auto& p : plants) {
    plantById[p.plantId] = &p;
    ++r.plantsPlanned;
    if (p.status == "visited") ++r.plantsVisited;
    if (p.status == "skipped") {
      ++r.plantsSkipped;
      r.skippedPlants.emplace_back(p.plantId, p.reason);
    }
  }

  // ---------------------------------------------------------------- the robot's view
  std::map<std::string, std::size_t> lastByLabel;  // label -> index into records
  std::map<std::string, int> maxAttempts;
  for (std::size_t i = 0; i < records.size(); ++i) {
    lastByLabel[records[i].label] = i;
    maxAttempts[records[i].label] = std::max(maxAttempts[records[i].label], records[i].attempts);
    r.perceptionMsTotal += finiteOr(records[i].perceptionMs, 0);
    r.planningMsTotal += finiteOr(records[i].planningMs, 0);
  }
  std::vector<std::size_t> last;  // last record per label, in recording order
  for (const auto& [label, i] : lastByLabel)
    last.push_back(i);
  std::sort(last.begin(), last.end());
  for (std::size_t i : last) {
    const FlowerRecord& f = records[i];
    if (isRetryLabel(f.label)) {
      ++r.retried;
      r.retriedHarvested += f.result == "harvested";
    } else {
      ++r.detected;
      if (maxAttempts[f.label] > 0) ++r.attempted;
    }
    if (f.result == "harvested") ++r.harvestedBelieved;
    if (f.result == "failed") {
      ++r.failed;
      ++r.failedByReason[f.reason.empty() ? "no reason recorded" : f.reason];
    }
    if (f.result == "skipped") {
      ++r.skipped;
      ++r.skippedByReason[f.reason.empty() ? "no reason recorded" : f.reason];
    }
  }

  // ---------------------------------------------------------------- judged
  std::set<std::string> harvestedIds;
  if (in.judged) {
    const int current = m.sessions;
    for (const auto& f : in.worldFlowers) {
      ++r.flowersInWorld;
      if (f.ripe) ++r.ripeInWorld;
      ++r.flowersByType[f.type];
      if (f.status == "in_box") harvestedIds.insert(f.id);
    }
    for (const auto& f : records)
      if (f.judged && f.session < current && f.trueStatus == "in_box" && !f.trueId.empty())
        harvestedIds.insert(f.trueId);
    r.harvested = static_cast<int>(harvestedIds.size());

    // Records about each true flower: the last one, and whether any attempt targeted it.
    std::map<std::string, std::size_t> lastByTrue;
    std::set<std::string> attemptedTrue;
    for (std::size_t i = 0; i < records.size(); ++i) {
      const auto& f = records[i];
      if (!f.judged || f.trueId.empty()) continue;
      lastByTrue[f.trueId] = i;
      if (f.attempts > 0) attemptedTrue.insert(f.trueId);
    }
    for (std::size_t i : last) {
      const auto& f = records[i];
      // A retry's record of a false detection repeats its first attempt's (counted there).
      if (f.judged && f.trueId.empty() && !isRetryLabel(f.label)) {
        ++r.falseDetections;
        FlowerOutcome o;
        o.label = f.label;
        o.plantId = f.plantId;
        o.outcome = "false_detection";
        o.reason = f.result + (f.reason.empty() ? "" : ": " + f.reason);
        o.hasEstimate = true;
        o.estimate = f.p_Map;
        r.flowers.push_back(std::move(o));
      }
    }
    std::map<std::string, std::vector<std::string>> missed;
    int ripeHarvested = 0;
    for (const auto& w : in.worldFlowers) {
      FlowerOutcome o;
      o.id = w.id;
      o.plantId = w.plantId;
      o.type = w.type;
      o.ripe = w.ripe;
      o.hasTruthCenter = true;
      o.truthCenter = w.center;
      const auto it = lastByTrue.find(w.id);
      const FlowerRecord* rec = it == lastByTrue.end() ? nullptr : &records[it->second];
      if (rec) {
        o.label = rec->label;
        o.hasEstimate = true;
        o.estimate = rec->p_Map;
      }
      const bool targeted = attemptedTrue.count(w.id) > 0;
      const bool inBox = harvestedIds.count(w.id) > 0;
      const bool offPlant = w.status == "free" || w.status == "torn";
      if (inBox) {
        o.outcome = w.ripe ? "harvested" : "wrongly_picked";
        if (w.ripe) ++ripeHarvested;
      } else if (!w.ripe) {
        if (targeted && (isCutStatus(w.status) || w.status == "torn")) {
          o.outcome = "wrongly_picked";
          o.reason = "ended " + w.status;
        } else if (offPlant) {
          o.outcome = "knocked_off";
          o.reason = "ended " + w.status;
        } else {
          o.outcome = "not_ripe";
        }
      } else {
        // A ripe flower that is not in the box.
        if (rec && targeted) {
          o.outcome = "failed";
          if (rec->result == "harvested")
            o.reason = "lost after cut (" + w.status + ")";
          else
            o.reason = rec->reason.empty() ? rec->result + " (no reason recorded)" : rec->reason;
        } else {
          o.outcome = "missed";
          if (rec)
            o.reason = rec->reason.empty() ? rec->result + " (no reason recorded)" : rec->reason;
          else if (offPlant)
            o.reason = "knocked off (" + w.status + ")";
          else if (auto p = plantById.find(w.plantId);
                   p != plantById.end() && p->second->status == "skipped")
            o.reason = "plant skipped: " + p->second->reason;
          else if (p == plantById.end())
            o.reason = "plant not in the mission plan";
          else if (p->second->status == "pending")
            o.reason = "plant not visited";
          else
            o.reason = "not detected";
        }
        missed[o.reason].push_back(w.id);
      }
      if (o.outcome == "wrongly_picked") r.wronglyPicked.push_back(w.id);
      if (w.crushed) r.crushed.push_back(w.id);
      if (o.outcome == "knocked_off" || (o.outcome == "missed" && !targeted && offPlant)) {
        r.knockedOff.push_back(w.id);
        r.knockedOffRipe += w.ripe;
      }
      r.flowers.push_back(std::move(o));
    }
    for (auto& [reason, ids] : missed) {
      r.missed += static_cast<int>(ids.size());
      r.missedByReason.push_back({reason, ids});
    }
    std::stable_sort(r.missedByReason.begin(), r.missedByReason.end(),
                     [](const MissedGroup& a, const MissedGroup& b) {
                       return a.flowerIds.size() > b.flowerIds.size();
                     });
    r.harvestedRipe = ripeHarvested;
    r.harvestSuccess = r.ripeInWorld > 0 ? static_cast<double>(ripeHarvested) / r.ripeInWorld : 0;
  } else {
    for (std::size_t i : last) {
      const auto& f = records[i];
      FlowerOutcome o;
      o.label = f.label;
      o.plantId = f.plantId;
      o.outcome = f.result;
      o.reason = f.reason;
      o.hasEstimate = true;
      o.estimate = f.p_Map;
      r.flowers.push_back(std::move(o));
    }
  }

  // ---------------------------------------------------------------- contacts
  {
    using Key = std::tuple<int, std::string, std::string, double>;
    std::map<Key, RefereeContact> all;
    for (const auto& c : contactRows)
      all[{c.session, c.contact.robotLink, c.contact.object, c.contact.firstTime}] = c.contact;
    for (const auto& c : in.contacts)
      all[{m.sessions, c.robotLink, c.object, c.firstTime}] = c;
    std::map<std::string, ContactKindStats> byKind;
    for (const auto& [k, c] : all) {
      const std::string kind = contactKind(c.object);
      auto& s = byKind[kind];
      s.kind = kind;
      ++s.count;
      s.maxForce = std::max(s.maxForce, finiteOr(c.maxForce, 0));
      s.maxPenetration = std::max(s.maxPenetration, finiteOr(c.maxPenetration, 0));
      if (kind != "robot") {
        ++r.contactCount;
        r.maxContactForce = std::max(r.maxContactForce, finiteOr(c.maxForce, 0));
      }
    }
    for (const char* kind :
         {"stem", "leaves", "flower", "greenhouse", "obstacle", "other", "robot"}) {
      auto it = byKind.find(kind);
      r.contactsByKind.push_back(it != byKind.end() ? it->second
                                                    : ContactKindStats{kind, 0, 0.0, 0.0});
    }
  }

  // ---------------------------------------------------------------- time per harvested flower
  {
    std::vector<std::size_t> counted;
    std::map<std::string, int> perPlant;
    for (std::size_t i : last) {
      const auto& f = records[i];
      if (f.result != "harvested") continue;
      if (in.judged && (f.trueId.empty() || !harvestedIds.count(f.trueId))) continue;
      counted.push_back(i);
      ++perPlant[f.plantId];
    }
    std::vector<double> arm, total;
    for (std::size_t i : counted) {
      const auto& f = records[i];
      double base = 0;
      if (auto p = plantById.find(f.plantId); p != plantById.end())
        base = (finiteOr(p->second->driveSeconds, 0) + finiteOr(p->second->surveySeconds, 0)) /
               perPlant[f.plantId];
      arm.push_back(f.armSeconds);
      total.push_back(f.armSeconds + base);
      for (auto& o : r.flowers)
        if (in.judged ? o.id == f.trueId : o.label == f.label) {
          o.armSeconds = f.armSeconds;
          o.totalSeconds = f.armSeconds + base;
        }
    }
    r.armSecondsPerHarvest = statOf(arm);
    r.totalSecondsPerHarvest = statOf(total);
  }

  // ---------------------------------------------------------------- sim and wall time
  {
    struct Span {
      double simMin = std::numeric_limits<double>::infinity();
      double simMax = -std::numeric_limits<double>::infinity();
      double wallMax = 0;
    };
    std::map<int, Span> spans;
    auto add = [&](int session, double sim, double wall) {
      Span& s = spans[session];
      if (std::isfinite(sim)) {
        s.simMin = std::min(s.simMin, sim);
        s.simMax = std::max(s.simMax, sim);
      }
      if (std::isfinite(wall)) s.wallMax = std::max(s.wallMax, wall);
    };
    for (const auto& e : events)
      add(e.session, e.simTime, e.wall);
    for (const auto& p : poses)
      add(p.session, p.simTime, p.wall);
    // Flowers, plants and metrics only add wall stamps: their sim fields default to 0 when a
    // caller leaves them unset, which would stretch a resumed session back to 0.
    for (const auto& f : records)
      add(f.session, NAN, f.wall);
    for (const auto& x : metrics)
      add(x.session, NAN, x.wall);
    for (const auto& p : plants)
      add(p.session, NAN, p.wall);
    for (int s = 1; s <= m.sessions; ++s) {
      Span& sp = spans[s];
      if (sp.simMax >= sp.simMin) r.simSeconds += sp.simMax - sp.simMin;
      const double start =
          s - 1 < static_cast<int>(sessionStarts.size()) ? sessionStarts[s - 1] : 0.0;
      double end = sp.wallMax;
      if (s == m.sessions && m.finishedWall > 0) end = std::max(end, m.finishedWall);
      double wall = start > 0 && end > start ? end - start : 0.0;
      if (s == m.sessions && in.wallSeconds > 0) wall = in.wallSeconds;
      r.wallSeconds += wall;
    }
    r.realTimeFactor = r.wallSeconds > 0 ? r.simSeconds / r.wallSeconds : 0.0;
    const int n = r.armSecondsPerHarvest.count;
    r.missionSecondsPerHarvest = n > 0 ? r.simSeconds / n : 0.0;
  }

  // ---------------------------------------------------------------- distance, localization
  {
    double odom = 0, pathLength = 0;
    bool anyOdom = false;
    for (std::size_t i = 0; i < poses.size(); ++i) {
      const auto& p = poses[i];
      const double d = finiteOr(p.odomDistance, 0);
      if (d > 0) anyOdom = true;
      if (i == 0) {
        odom = d;
      } else if (poses[i - 1].session == p.session) {
        odom += std::max(0.0, d - finiteOr(poses[i - 1].odomDistance, 0));
        pathLength += std::hypot(p.estimate.x - poses[i - 1].estimate.x,
                                 p.estimate.y - poses[i - 1].estimate.y);
      }
    }
    r.distanceDriven = anyOdom ? odom : pathLength;
    std::vector<double> err, yaw;
    for (const auto& p : poses) {
      if (!p.hasTruth) continue;
      err.push_back(std::hypot(p.estimate.x - p.truth.x, p.estimate.y - p.truth.y));
      yaw.push_back(std::abs(wrapAngle(p.estimate.yaw - p.truth.yaw)));
    }
    r.localizationError = statOf(err);
    r.headingError = statOf(yaw);
  }

  // ---------------------------------------------------------------- metrics
  {
    metrics.insert(metrics.end(), in.extraMetrics.begin(), in.extraMetrics.end());
    std::map<std::string, std::vector<double>> byName;
    std::map<std::string, double> lastValue;
    for (const auto& x : metrics) {
      byName[x.name].push_back(x.value);
      lastValue[x.name] = x.value;
    }
    constexpr const char* kTime = "time.";
    constexpr const char* kArmTime = "arm_time.";
    double booked = 0;
    for (auto& [name, values] : byName) {
      if (name.rfind(kArmTime, 0) == 0) {
        PhaseTime p{name.substr(9), 0.0};
        for (double v : values)
          p.seconds += finiteOr(v, 0);
        r.armTimeTotal += p.seconds;
        r.armTimeByPhase.push_back(p);
        continue;
      }
      if (name.rfind(kTime, 0) == 0) {
        PhaseTime p{name.substr(5), 0.0};
        for (double v : values)
          p.seconds += finiteOr(v, 0);
        booked += p.seconds;
        r.timeByPhase.push_back(p);
        continue;
      }
      MetricSummary s{name, statOf(values), lastValue[name]};
      if (name.rfind("planner.", 0) == 0)
        r.planner.push_back(std::move(s));
      else if (name.rfind("perception.", 0) == 0)
        r.perception.push_back(std::move(s));
      else
        r.otherMetrics.push_back(std::move(s));
    }
    if (!r.timeByPhase.empty() && r.simSeconds - booked > 0.5)
      r.timeByPhase.push_back({"unaccounted", r.simSeconds - booked});
    std::stable_sort(r.timeByPhase.begin(), r.timeByPhase.end(),
                     [](const PhaseTime& a, const PhaseTime& b) { return a.seconds > b.seconds; });
    for (const auto& p : r.timeByPhase)
      r.timeByGroup[phaseGroup(p.phase)] += p.seconds;
    std::stable_sort(r.armTimeByPhase.begin(), r.armTimeByPhase.end(),
                     [](const PhaseTime& a, const PhaseTime& b) { return a.seconds > b.seconds; });
  }
  return r;
}

// ------------------------------------------------------------------ JSON

namespace {

using Json = nlohmann::ordered_json;

Json statJson(const Stat& s) {
  return Json{{"count", s.count}, {"mean", s.mean}, {"p95", s.p95},
              {"max", s.max},     {"min", s.min},   {"sum", s.sum}};
}

Json metricsJson(const std::vector<MetricSummary>& ms) {
  Json j = Json::object();
  for (const auto& x : ms) {
    Json s = statJson(x.stat);
    s["last"] = x.last;
    j[x.name] = s;
  }
  return j;
}

const char* const kNotJudged = "not judged";

}  // namespace

std::string reportJson(const MissionReport& r) {
  Json j;
  j["mission"] = r.mission;
  j["world"] = {{"name", r.worldName}, {"seed", r.worldSeed}};
  j["backend"] = r.backend;
  j["status"] = r.status;
  j["sessions"] = r.sessions;
  j["judged"] = r.judged;
  auto judged = [&](Json v) { return r.judged ? v : Json(kNotJudged); };
  Json byType = Json::object();
  for (const auto& [t, n] : r.flowersByType)
    byType[t] = n;
  j["world_flowers"] = {{"total", judged(r.flowersInWorld)},
                        {"ripe", judged(r.ripeInWorld)},
                        {"by_type", judged(byType)}};
  Json skippedPlants = Json::array();
  for (const auto& [id, reason] : r.skippedPlants)
    skippedPlants.push_back({{"plant", id}, {"reason", reason}});
  j["plants"] = {{"planned", r.plantsPlanned},
                 {"visited", r.plantsVisited},
                 {"skipped", r.plantsSkipped},
                 {"skipped_plants", skippedPlants}};
  j["robot"] = {{"detected", r.detected},
                {"attempted", r.attempted},
                {"harvested_believed", r.harvestedBelieved},
                {"failed", r.failed},
                {"skipped", r.skipped},
                {"failed_by_reason", r.failedByReason},
                {"skipped_by_reason", r.skippedByReason},
                {"retried", r.retried},
                {"retried_harvested", r.retriedHarvested}};
  Json missed = Json::array();
  for (const auto& g : r.missedByReason)
    missed.push_back(
        {{"reason", g.reason}, {"count", g.flowerIds.size()}, {"flowers", g.flowerIds}});
  j["harvested"] = judged(r.harvested);
  j["harvested_ripe"] = judged(r.harvestedRipe);
  j["harvest_success"] = judged(r.harvestSuccess);
  j["false_detections"] = judged(r.falseDetections);
  j["missed"] = judged(r.missed);
  j["missed_by_reason"] = judged(missed);
  j["wrongly_picked"] = judged(r.wronglyPicked.size());
  j["wrongly_picked_flowers"] = judged(r.wronglyPicked);
  j["knocked_off"] = judged(r.knockedOff.size());
  j["knocked_off_flowers"] = judged(r.knockedOff);
  j["knocked_off_ripe"] = judged(r.knockedOffRipe);
  j["crushed"] = judged(r.crushed.size());
  j["crushed_flowers"] = judged(r.crushed);
  j["referee_flowers_in_box"] =
      r.judged && r.refereeFlowersInBox >= 0 ? Json(r.refereeFlowersInBox) : Json(kNotJudged);
  Json kinds = Json::object();
  for (const auto& k : r.contactsByKind)
    kinds[k.kind] = {
        {"count", k.count}, {"max_force", k.maxForce}, {"max_penetration", k.maxPenetration}};
  j["contacts"] =
      judged(Json{{"count", r.contactCount}, {"max_force", r.maxContactForce}, {"by_kind", kinds}});
  j["time_per_harvested_flower"] = {{"arm", statJson(r.armSecondsPerHarvest)},
                                    {"including_base", statJson(r.totalSecondsPerHarvest)},
                                    {"mission_per_harvested", r.missionSecondsPerHarvest}};
  {
    const int n = r.armSecondsPerHarvest.count;
    const double total = std::max(r.simSeconds, 1e-9);
    Json phases = Json::object(), groups = Json::object();
    for (const auto& p : r.timeByPhase)
      phases[p.phase] = {{"seconds", p.seconds},
                         {"fraction", p.seconds / total},
                         {"per_harvested", n > 0 ? Json(p.seconds / n) : Json(nullptr)}};
    for (const auto& [g, sec] : r.timeByGroup)
      groups[g] = {{"seconds", sec},
                   {"fraction", sec / total},
                   {"per_harvested", n > 0 ? Json(sec / n) : Json(nullptr)}};
    j["time_by_phase"] = phases;
    j["time_by_group"] = groups;
    // Where the arm's time went (the harvester's phases), largest first.
    Json arm = Json::object();
    for (const auto& p : r.armTimeByPhase)
      arm[p.phase] = {{"seconds", p.seconds},
                      {"fraction", r.armTimeTotal > 0 ? p.seconds / r.armTimeTotal : 0.0},
                      {"per_harvested", n > 0 ? Json(p.seconds / n) : Json(nullptr)}};
    j["arm_time_by_phase"] = arm;
    j["arm_time_total"] = {{"seconds", r.armTimeTotal},
                           {"per_harvested", n > 0 ? Json(r.armTimeTotal / n) : Json(nullptr)}};
  }
  j["sim_seconds"] = r.simSeconds;
  j["wall_seconds"] = r.wallSeconds;
  j["real_time_factor"] = r.realTimeFactor;
  j["distance_driven"] = r.distanceDriven;
  j["localization_error"] = r.localizationError.count > 0
                                ? Json{{"position_m", statJson(r.localizationError)},
                                       {"heading_rad", statJson(r.headingError)}}
                                : Json(kNotJudged);
  j["planner"] = metricsJson(r.planner);
  j["perception"] = metricsJson(r.perception);
  j["metrics"] = metricsJson(r.otherMetrics);
  j["flower_ms_totals"] = {{"perception", r.perceptionMsTotal}, {"planning", r.planningMsTotal}};
  Json flowers = Json::array();
  for (const auto& f : r.flowers) {
    Json o{{"id", f.id},     {"label", f.label},     {"plant", f.plantId}, {"type", f.type},
           {"ripe", f.ripe}, {"outcome", f.outcome}, {"reason", f.reason}};
    if (f.hasEstimate) o["estimate"] = {f.estimate.x(), f.estimate.y(), f.estimate.z()};
    if (f.hasTruthCenter)
      o["truth_center"] = {f.truthCenter.x(), f.truthCenter.y(), f.truthCenter.z()};
    if (std::isfinite(f.armSeconds)) o["arm_seconds"] = f.armSeconds;
    if (std::isfinite(f.totalSeconds)) o["total_seconds"] = f.totalSeconds;
    flowers.push_back(o);
  }
  j["flowers"] = flowers;
  j["overlay_images"] = r.overlayImages;
  // JSON has no NaN/inf: nlohmann writes null for them, which is what we want.
  return j.dump(2) + "\n";
}

// ------------------------------------------------------------------ text

namespace {

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

std::string statLine(const Stat& s, const char* unit, const char* f = "%.2f") {
  if (s.count == 0) return "none";
  return "mean " + fmt(f, s.mean) + " " + unit + ", p95 " + fmt(f, s.p95) + " " + unit + ", max " +
         fmt(f, s.max) + " " + unit + " (" + std::to_string(s.count) + ")";
}

}  // namespace

std::string reportText(const MissionReport& r) {
  std::ostringstream o;
  const std::string nj = kNotJudged;
  auto judgedInt = [&](int v) { return r.judged ? std::to_string(v) : nj; };
  o << "Mission " << r.mission << " on " << r.worldName << " (seed " << r.worldSeed << ", "
    << r.backend << "): " << r.status;
  if (r.sessions > 1) o << ", resumed " << (r.sessions - 1) << "x";
  o << "\n";
  o << "Plants: " << r.plantsVisited << " of " << r.plantsPlanned << " visited";
  if (r.plantsSkipped) o << ", " << r.plantsSkipped << " skipped";
  o << "\n";
  for (const auto& [id, reason] : r.skippedPlants)
    o << "  skipped " << id << ": " << reason << "\n";
  if (r.judged) {
    o << "Flowers in the greenhouse: " << r.flowersInWorld << ", ripe " << r.ripeInWorld;
    std::string types;
    for (const auto& [t, n] : r.flowersByType)
      types += (types.empty() ? "" : ", ") + t + " " + std::to_string(n);
    if (!types.empty()) o << " (" << types << ")";
    o << "\n";
  } else {
    o << "Flowers in the greenhouse: " << nj << "\n";
  }
  o << "Harvested (in the box): " << judgedInt(r.harvestedRipe);
  if (r.judged && r.ripeInWorld > 0)
    o << " of " << r.ripeInWorld << " ripe = " << fmt("%.1f", 100.0 * r.harvestSuccess) << " %";
  if (r.judged && r.harvested > r.harvestedRipe)
    o << ", plus " << (r.harvested - r.harvestedRipe) << " not ripe";
  o << "\n";
  o << "The robot saw " << r.detected << " flowers, tried " << r.attempted << ", believes it "
    << "harvested " << r.harvestedBelieved << "; " << r.failed << " failed, " << r.skipped
    << " skipped\n";
  if (r.retried > 0)
    o << "  retried from a shifted base pose: " << r.retried << " (" << r.retriedHarvested
      << " harvested; failed/skipped above count every record, the first attempts too)\n";
  for (const auto& [reason, n] : r.failedByReason)
    o << "  failed: " << reason << " (" << n << ")\n";
  for (const auto& [reason, n] : r.skippedByReason)
    o << "  skipped: " << reason << " (" << n << ")\n";
  o << "Missed ripe flowers: " << judgedInt(r.missed) << "\n";
  for (const auto& g : r.missedByReason) {
    o << "  " << g.reason << ": " << g.flowerIds.size() << " (";
    for (std::size_t i = 0; i < g.flowerIds.size(); ++i)
      o << (i ? ", " : "") << g.flowerIds[i];
    o << ")\n";
  }
  o << "Wrongly picked (not ripe): " << judgedInt(static_cast<int>(r.wronglyPicked.size()));
  for (std::size_t i = 0; i < r.wronglyPicked.size(); ++i)
    o << (i ? ", " : " (") << r.wronglyPicked[i] << (i + 1 == r.wronglyPicked.size() ? ")" : "");
  o << "\n";
  o << "False detections: " << judgedInt(r.falseDetections) << "\n";
  o << "Flowers knocked off the plants: " << judgedInt(static_cast<int>(r.knockedOff.size()));
  if (r.judged && r.knockedOffRipe > 0)
    o << " (" << r.knockedOff.size() - r.knockedOffRipe << " not ripe, " << r.knockedOffRipe
      << " ripe: counted in missed)";
  o << "\n";
  o << "Flowers crushed by the robot: " << judgedInt(static_cast<int>(r.crushed.size())) << "\n";
  if (r.judged) {
    o << "Contacts with plants and greenhouse: " << r.contactCount << ", strongest "
      << fmt("%.1f", r.maxContactForce) << " N";
    std::string kinds;
    for (const auto& k : r.contactsByKind)
      if (k.count > 0 && k.kind != "robot")
        kinds += (kinds.empty() ? "" : ", ") + k.kind + " " + std::to_string(k.count) + " (max " +
                 fmt("%.1f", k.maxForce) + " N)";
    if (!kinds.empty()) o << ": " << kinds;
    o << "\n";
  } else {
    o << "Contacts with plants and greenhouse: " << nj << "\n";
  }
  o << "Time per harvested flower (simulated): arm " << statLine(r.armSecondsPerHarvest, "s")
    << "\n";
  o << "  including driving and looking: " << statLine(r.totalSecondsPerHarvest, "s") << "\n";
  if (r.missionSecondsPerHarvest > 0)
    o << "  whole mission: " << fmt("%.1f", r.missionSecondsPerHarvest)
      << " s per harvested flower\n";
  if (!r.timeByPhase.empty()) {
    const int n = r.armSecondsPerHarvest.count;
    const double total = std::max(r.simSeconds, 1e-9);
    o << "Where the simulated time went:";
    for (const char* g : {"arm", "base", "battery", "localization", "other"}) {
      const auto it = r.timeByGroup.find(g);
      if (it == r.timeByGroup.end()) continue;
      o << " " << g << " " << fmt("%.0f", it->second) << " s ("
        << fmt("%.0f", 100 * it->second / total) << " %"
        << (n > 0 ? ", " + fmt("%.1f", it->second / n) + " s/flower" : std::string()) << ")";
    }
    o << "\n ";
    for (const auto& p : r.timeByPhase)
      o << " " << p.phase << " " << fmt("%.1f", p.seconds) << " s";
    o << "\n";
  }
  if (!r.armTimeByPhase.empty()) {
    const int n = r.armSecondsPerHarvest.count;
    o << "Where the arm's time went: " << fmt("%.0f", r.armTimeTotal) << " s";
    if (n > 0) o << " (" << fmt("%.1f", r.armTimeTotal / n) << " s per harvested flower)";
    o << "\n ";
    for (const auto& p : r.armTimeByPhase) {
      o << " " << p.phase << " " << fmt("%.1f", p.seconds) << " s";
      if (n > 0) o << " (" << fmt("%.2f", p.seconds / n) << ")";
    }
    o << "\n";
  }
  o << "Distance driven: " << fmt("%.1f", r.distanceDriven) << " m\n";
  o << "Localization error: "
    << (r.localizationError.count ? statLine(r.localizationError, "m", "%.3f") : nj) << "\n";
  if (r.headingError.count) {
    Stat deg = r.headingError;
    for (double* v : {&deg.mean, &deg.p95, &deg.max, &deg.min})
      *v *= 180.0 / M_PI;
    o << "  heading: " << statLine(deg, "deg", "%.2f") << "\n";
  }
  auto metricLines = [&](const char* title, const std::vector<MetricSummary>& ms) {
    if (ms.empty()) return;
    o << title << ":\n";
    for (const auto& x : ms) {
      if (x.stat.count == 1)  // a counter or total recorded once
        o << "  " << x.name << ": " << fmt("%.4g", x.stat.sum) << "\n";
      else
        o << "  " << x.name << ": " << x.stat.count << " samples, mean " << fmt("%.4g", x.stat.mean)
          << ", p95 " << fmt("%.4g", x.stat.p95) << ", max " << fmt("%.4g", x.stat.max)
          << ", total " << fmt("%.4g", x.stat.sum) << "\n";
    }
  };
  metricLines("Planner", r.planner);
  metricLines("Perception", r.perception);
  metricLines("Other metrics", r.otherMetrics);
  o << "Simulated time " << fmt("%.1f", r.simSeconds) << " s, wall time "
    << fmt("%.1f", r.wallSeconds) << " s";
  if (r.realTimeFactor > 0) o << ", " << fmt("%.1f", r.realTimeFactor) << "x real time";
  o << "\n";
  if (!r.overlayImages.empty()) {
    const std::string& first = r.overlayImages.front();
    const auto slash = first.rfind('/');
    o << "Close-view images: " << r.overlayImages.size();
    if (slash != std::string::npos) o << " in " << first.substr(0, slash);
    o << "\n";
  }
  return o.str();
}

}  // namespace fiore::coordinator
