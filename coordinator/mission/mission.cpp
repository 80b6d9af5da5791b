#include "coordinator/mission/mission.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "core/error.hpp"
#include "core/log.hpp"
#include "planner/base/stops.hpp"
#include "planner/base/time_law.hpp"
#include "planner/base/tracking.hpp"
#include "planner/base/voronoi_roadmap.hpp"
#include "robots/robot_description.hpp"
#include "worlds/world.hpp"

namespace fiore::coordinator {

namespace {

constexpr double kPi = 3.14159265358979323846;
using json = nlohmann::json;

std::string fmt(double v, int precision = 2) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(precision);
  os << v;
  return os.str();
}

planner::Pose2 toPose2(const Pose2D& p) {
  return {p.x, p.y, p.yaw};
}

enum class FollowResult { kArrived, kBlocked, kDiverged, kTimeout };
const char* toString(FollowResult r) {
  switch (r) {
    case FollowResult::kArrived: return "arrived";
    case FollowResult::kBlocked: return "blocked";
    case FollowResult::kDiverged: return "tracking error too large";
    case FollowResult::kTimeout: return "did not settle in time";
  }
  return "?";
}

struct LegResult {
  bool ok = false;
  std::string reason;
};

}  // namespace

struct Mission::Impl {
  RobotInterface& robot;
  const robots::RobotDescription& desc;
  worlds::LoadedWorld known;  // truth.flowers cleared
  worlds::FloorMap map;       // the mission's copy (obstacles it detects are added)
  Journal& journal;
  const Referee* referee;
  MissionOptions opt;
  MissionHooks hooks;

  planner::RoadmapOptions roadmapOptions;
  std::unique_ptr<planner::VoronoiRoadmap> roadmap;
  std::unique_ptr<Localizer> localizer;
  std::unique_ptr<Harvester> harvester;
  planner::TrackingOptions tracking;
  planner::PlatformFootprint footprint;
  double armOffsetX = 0;
  double cruise = 0.5;
  double fast = 0.72;  // m/s on roadmap legs with room (legSpeed)

  std::vector<StopTask> stops;                  // in visiting order
  std::map<std::string, std::string> stopDone;  // key -> "visited" / "skipped: ..."
  std::map<std::string, PlantRecord> plants;
  std::map<std::string, std::vector<std::string>> stopsOfPlant;
  std::vector<std::vector<Vec2>> addedObstacles;

  std::int64_t mission = 0;
  int session = 1;
  double simOffset = 0;
  std::chrono::steady_clock::time_point wallStart = std::chrono::steady_clock::now();
  double lastLaser = -1e9, lastPoseRecord = -1e9, lastProgress = -1e9;
  std::string state = "init";
  bool haveOdom = false;
  Odometry lastOdom;
  double odomDistance = 0;
  int harvested = 0, attempted = 0, failed = 0;
  int recharges = 0, replans = 0;
  int laserCorrections = 0, laserAccepted = 0;
  double stopSecondsSum = 0;
  int stopsTimed = 0;
  // Battery consumption measurement since the last charge.
  double socRef = -1, timeRef = 0;
  std::vector<std::string> overlays;
  std::vector<std::pair<std::string, std::string>> skipped;
  // Key of the next stop when the base left the bed straight for it (canLeaveBedForNext).
  std::string leftBedFor;

  // Where the simulated time goes: robot-clock seconds per phase, booked as they pass and
  // flushed to the journal as "time.<phase>" metric deltas at every finished stop, after a
  // recharge and at the end (a kill loses at most the unfinished stop's share).
  std::map<std::string, double> phaseTotal, phaseFlushed;
  // The harvester's per-phase arm seconds already journaled ("arm_time.<phase>" deltas).
  std::map<std::string, double> armPhaseFlushed;
  // Safety interlock: the arm joints' SRDF home; trips (arm found out before a base motion),
  // refusals (still out after the safe state), the largest deviation seen when stowed.
  std::vector<std::pair<std::string, double>> homeJoints;
  int interlockTrips = 0, interlockRefusals = 0;
  double stowedDeviationMax = 0;
  std::string phase = "other";
  std::string legContext;  // "" or the phase all base motion is booked to (battery trip, dock)
  double phaseSince = 0;

  Impl(RobotInterface& r, const robots::RobotDescription& d, const worlds::LoadedWorld& w,
       Journal& j, const Referee* ref, MissionOptions o, MissionHooks h)
      : robot(r),
        desc(d),
        known(w),
        journal(j),
        referee(ref),
        opt(std::move(o)),
        hooks(std::move(h)) {
    // No ground truth steers the mission: the flowers of the world files are gone from here on.
    known.data.truth.flowers.clear();
    for (auto& p : known.data.truth.plants)
      p.flowerIds.clear();
    map = known.data.floorMap;
    if (!(opt.controlPeriod > 0 && opt.laserPeriod > 0 && opt.posePeriod > 0 &&
          opt.approachSpeed > 0 && opt.positionTolerance > 0 && opt.approachTolerance > 0 &&
          opt.stowedTolerance > 0 && std::isfinite(opt.stowedTolerance) &&
          opt.approachStandOff >= 0 && opt.approachStandOff <= 1 && opt.pairPlantsWithin >= 0 &&
          opt.retryMinShift > 0 && opt.retryMaxShift >= opt.retryMinShift && opt.retryRadius > 0 &&
          opt.retryRadius <= 1 && opt.maxLegAttempts >= 1 && opt.turnRateFraction > 0 &&
          opt.turnRateFraction <= 1 && opt.lowBattery >= 0 && opt.lowBattery < opt.resumeBattery &&
          opt.resumeBattery <= 1 && opt.batterySafety >= 1 && opt.maxPlants >= 0))
      throw Error(ErrorCode::kInvalidArgument, "mission", "options",
                  "periods, speeds and tolerances (stowedTolerance too) must be > 0, "
                  "0 <= approachStandOff <= 1, pairPlantsWithin >= 0, "
                  "0 < retryMinShift <= retryMaxShift, 0 < retryRadius <= 1, maxLegAttempts >= 1, "
                  "0 < turnRateFraction <= 1, "
                  "0 <= lowBattery < resumeBattery <= 1, batterySafety >= 1, maxPlants >= 0");
    footprint = planner::footprintOf(desc);
    roadmapOptions.footprint = footprint;
    roadmap = std::make_unique<planner::VoronoiRoadmap>(map, roadmapOptions);
    localizer = std::make_unique<Localizer>(map, opt.X_Base_Laser, opt.localizer);
    tracking.mecanum = desc.mecanum;
    tracking.limits = desc.base;
    cruise = opt.cruiseSpeed > 0 ? opt.cruiseSpeed : desc.base.cruiseSpeed;
    fast = std::max(cruise, opt.fastSpeed > 0 ? opt.fastSpeed : 0.9 * desc.base.maxSpeed);
    armOffsetX = desc.X_Base_ArmBase.translation().x();
    const NamedState* home = desc.srdf.findState("home", "arm");
    if (!home)
      throw Error(ErrorCode::kInvalidModel, "mission", "SRDF state 'home' of group 'arm'",
                  "missing: the safety interlock needs the stowed arm pose");
    for (const auto& name : desc.armJointNames) {
      const auto it = home->jointValues.find(name);
      if (it == home->jointValues.end())
        throw Error(ErrorCode::kInvalidModel, "mission", "SRDF state 'home' joint '" + name + "'",
                    "missing: the safety interlock needs every arm joint's stowed value");
      homeJoints.emplace_back(name, it->second);
    }
    harvester = std::make_unique<Harvester>(robot, desc, known, opt.harvest,
                                            [this] { return localizer->estimate(); });
    buildPlan();
  }

  // ------------------------------------------------------------------ plan
  void buildPlan() {
    std::vector<StopTask> all = planStops(*roadmap, known.data, armOffsetX);
    if (opt.pairPlantsWithin > 0) all = groupStops(*roadmap, all, armOffsetX, opt.pairPlantsWithin);
    const std::vector<int> order = orderStops(all, map, armOffsetX);
    std::vector<std::string> plantOrder;
    for (int i : order)
      for (const auto& id : all[i].plantIds)
        if (std::find(plantOrder.begin(), plantOrder.end(), id) == plantOrder.end())
          plantOrder.push_back(id);
    if (opt.maxPlants > 0 && static_cast<int>(plantOrder.size()) > opt.maxPlants)
      plantOrder.resize(opt.maxPlants);
    const std::set<std::string> keep(plantOrder.begin(), plantOrder.end());
    for (int i : order) {
      // A pair stop with one plant beyond the limit serves the kept one only.
      StopTask s = all[i];
      std::vector<std::string> ids;
      std::vector<Vec3> stems;
      for (std::size_t k = 0; k < s.plantIds.size(); ++k)
        if (keep.count(s.plantIds[k])) {
          ids.push_back(s.plantIds[k]);
          stems.push_back(s.stems[k]);
        }
      if (ids.empty()) continue;
      if (ids.size() < s.plantIds.size()) {
        s.plantIds = ids;
        s.stems = stems;
        s.plantId = ids.front();
        s.stem = stems.front();
      }
      stops.push_back(s);
    }
    for (std::size_t k = 0; k < stops.size(); ++k)
      for (const auto& id : stops[k].plantIds) {
        stopsOfPlant[id].push_back(stops[k].key);
        if (!plants.count(id)) {
          PlantRecord r;
          r.plantId = id;
          r.order = static_cast<int>(plants.size());
          plants[r.plantId] = r;
        }
      }
  }

  // ------------------------------------------------------------------ time, journal
  double now() const { return robot.clock().now() + simOffset; }
  double wall() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - wallStart).count();
  }

  int plantsDone() const {
    int n = 0;
    for (const auto& [id, r] : plants)
      n += r.status == "visited" || r.status == "skipped";
    return n;
  }

  void progress() {
    if (!hooks.progress) return;
    MissionProgress p;
    p.state = state;
    p.stopsTotal = static_cast<int>(stops.size());
    p.stopsDone = static_cast<int>(stopDone.size());
    p.plantsTotal = static_cast<int>(plants.size());
    p.plantsDone = plantsDone();
    p.harvested = harvested;
    p.attempted = attempted;
    p.failed = failed;
    p.simTime = now();
    p.wallTime = wall();
    p.battery = robot.battery().battery().stateOfCharge;
    hooks.progress(p);
  }

  void recordPose() {
    PoseSample s;
    s.simTime = now();
    s.estimate = localizer->estimate();
    if (referee) {
      s.hasTruth = true;
      s.truth = referee->trueBasePose();
    }
    s.odomDistance = odomDistance;
    s.battery = robot.battery().battery().stateOfCharge;
    const Eigen::Matrix3d P = localizer->covariance();
    s.positionSigma = std::sqrt(std::max(0.0, P(0, 0) + P(1, 1)));
    journal.recordPose(mission, s);
    lastPoseRecord = s.simTime;
  }

  void transition(const std::string& name, int block, const StopTask* stop,
                  const std::string& detail = "") {
    state = name;
    JournalEvent e;
    e.simTime = now();
    e.state = name;
    e.block = block;
    e.plantId = stop ? stop->plantId : "";
    e.detail = detail.empty() && stop ? json{{"stop", stop->key}}.dump() : detail;
    journal.recordEvent(mission, e);
    log::debug("mission: " + name + (stop ? " " + stop->key : "") +
               (detail.empty() ? "" : " " + detail));
    recordPose();
    if (hooks.onTransition) hooks.onTransition(name, stop);
    progress();
    cancelNow();
  }

  // MissionHooks::cancelRequested, latched: true from the first time it says so.
  bool cancelled = false;
  bool cancelNow() {
    if (!cancelled && hooks.cancelRequested && hooks.cancelRequested()) {
      cancelled = true;
      note("cancel_requested", nullptr, json::object());
    }
    return cancelled;
  }

  void note(const std::string& name, const StopTask* stop, const json& detail) {
    JournalEvent e;
    e.simTime = now();
    e.state = name;
    e.plantId = stop ? stop->plantId : "";
    json d = detail;
    if (stop) d["stop"] = stop->key;
    e.detail = d.dump();
    journal.recordEvent(mission, e);
    log::info("mission: " + name + " " + e.detail);
  }

  // ------------------------------------------------------------------ time per phase
  void enterPhase(const std::string& next) {
    const double t = robot.clock().now();
    if (t > phaseSince) phaseTotal[phase] += t - phaseSince;
    phaseSince = t;
    phase = next;
  }
  // Books the time of a scope to a phase and restores the previous one (also on exceptions).
  struct PhaseScope {
    Impl& m;
    std::string previous;
    PhaseScope(Impl& impl, const std::string& p) : m(impl), previous(impl.phase) {
      m.enterPhase(p);
    }
    ~PhaseScope() { m.enterPhase(previous); }
    PhaseScope(const PhaseScope&) = delete;
    PhaseScope& operator=(const PhaseScope&) = delete;
  };
  // A motion phase, unless the whole leg is booked to its purpose (battery trip, dock).
  std::string motion(const char* kind) const { return legContext.empty() ? kind : legContext; }
  void flushPhases() {
    enterPhase(phase);
    for (const auto& [name, total] : phaseTotal) {
      const double d = total - phaseFlushed[name];
      if (d <= 1e-9) continue;
      journal.recordMetric(mission, "time." + name, d, now());
      phaseFlushed[name] = total;
    }
    // Where the arm's time went (the harvester's phases), as deltas too.
    for (const auto& [name, total] : harvester->stats().phaseSeconds) {
      const double d = total - armPhaseFlushed[name];
      if (!(d > 1e-9)) continue;
      journal.recordMetric(mission, "arm_time." + name, d, now());
      armPhaseFlushed[name] = total;
    }
  }

  // ------------------------------------------------------------------ safety interlock
  // Largest |measured - home| over the arm joints (rad) and its joint; infinite when a joint is
  // not measured (unknown means not stowed).
  double homeDeviation(std::string* worst) const {
    const JointState js = robot.arm().jointState();
    double dev = 0;
    for (const auto& [name, q0] : homeJoints) {
      const auto it = std::find(js.names.begin(), js.names.end(), name);
      const auto k = static_cast<std::size_t>(it - js.names.begin());
      if (it == js.names.end() || k >= js.positions.size() || !std::isfinite(js.positions[k])) {
        *worst = name + " (not measured)";
        return std::numeric_limits<double>::infinity();
      }
      const double d = std::abs(js.positions[k] - q0);
      if (d > dev) {
        dev = d;
        *worst = name;
      }
    }
    return dev;
  }

  // Before every base motion: the arm must be stowed (measured joints near home). If not, the
  // harvester's safe state is called; if the arm is still out, the motion is refused (throws
  // kUnsupported; the base is not commanded).
  void requireArmStowed(const char* kind) {
    std::string worst;
    double dev = homeDeviation(&worst);
    if (dev <= opt.stowedTolerance) {
      stowedDeviationMax = std::max(stowedDeviationMax, dev);
      return;
    }
    ++interlockTrips;
    robot.base().stop();
    note("arm_not_stowed", nullptr,
         {{"before", kind},
          {"joint", worst},
          {"deviation_rad", std::isfinite(dev) ? json(dev) : json("unknown")},
          {"tolerance_rad", opt.stowedTolerance}});
    safeArm();
    dev = homeDeviation(&worst);
    if (dev <= opt.stowedTolerance) {
      stowedDeviationMax = std::max(stowedDeviationMax, dev);
      note("arm_stowed", nullptr, {{"before", kind}, {"by", "safe_state"}, {"deviation_rad", dev}});
      return;
    }
    ++interlockRefusals;
    const std::string why = worst + " is " + (std::isfinite(dev) ? fmt(dev, 3) : "unknown") +
                            " rad from home (tolerance " + fmt(opt.stowedTolerance, 3) +
                            ") after the safe state";
    note("base_motion_refused", nullptr, {{"before", kind}, {"why", why}});
    throw Error(ErrorCode::kUnsupported, "mission", std::string("base motion '") + kind + "'",
                "the arm is not stowed: " + why + "; the base does not move with the arm out");
  }

  // ------------------------------------------------------------------ localization
  void predict() {
    const Odometry od = robot.base().odometry();
    if (haveOdom)
      odomDistance += std::hypot(od.pose.x - lastOdom.pose.x, od.pose.y - lastOdom.pose.y);
    lastOdom = od;
    haveOdom = true;
    localizer->predict(od);
  }

  // Laser correction when due; returns true when one was made (unexplained points fresh).
  bool correctIfDue(bool force = false) {
    const double t = robot.clock().now();
    if (!force && t - lastLaser < opt.laserPeriod - 1e-9) return false;
    lastLaser = t;
    const LocalizationUpdate u = localizer->correct(robot.laser().scan());
    ++laserCorrections;
    laserAccepted += u.accepted;
    return true;
  }

  Vec2 velocityMap() const {
    const Pose2D e = localizer->estimate();
    const double c = std::cos(e.yaw), s = std::sin(e.yaw);
    const Twist2D& tw = lastOdom.twist;
    return Vec2(c * tw.vx - s * tw.vy, s * tw.vx + c * tw.vy);
  }

  void tick() {
    robot.clock().sleep(opt.controlPeriod);
    predict();
    if (now() - lastPoseRecord >= opt.posePeriod) {
      recordPose();
      progress();
    }
  }

  void stopBase() {
    PhaseScope ph(*this, motion("settle"));
    robot.base().stop();
    // Let it come to rest while keeping the filter fed: until the odometry says it stands
    // (the time law ends at zero speed, so usually one control period), at most 3 periods.
    for (int k = 0; k < 3; ++k) {
      tick();
      const Twist2D& tw = lastOdom.twist;
      if (std::hypot(tw.vx, tw.vy) < 0.01 && std::abs(tw.wz) < 0.01) break;
    }
  }

  // ------------------------------------------------------------------ base motion
  // Follows a polyline at a held heading with the tracking law closed around the estimate.
  // kind: the phase its time is booked to ("drive", "approach", ...; after the time law:
  // "settle").
  FollowResult follow(const std::vector<Vec2>& points, double heading, double speed,
                      bool corridorCheck, std::optional<CorridorBlock>* block, const char* kind,
                      double tolerance = 0) {
    planner::TimeLawOptions tl;
    tl.cruiseSpeed = speed;
    tl.maxAcceleration = desc.base.maxAcceleration;
    tl.heading = planner::HeadingMode::kHold;
    tl.heldHeading = heading;
    tl.maxYawRate = desc.base.maxYawRate;
    const planner::BaseTrajectory traj(points, tl);
    return track([&](double t) { return traj.sample(std::min(t, traj.duration())); },
                 traj.duration(), corridorCheck ? &points : nullptr, block, kind,
                 tolerance > 0 ? tolerance : opt.positionTolerance);
  }

  // Rotation in place at the current position to `yaw` (trapezoid on the yaw angle).
  FollowResult rotateTo(double yaw) {
    const Pose2D e = localizer->estimate();
    const double d = planner::wrapAngle(yaw - e.yaw);
    const double rate = opt.turnRateFraction * desc.base.maxYawRate;
    const planner::TrapezoidalProfile prof(std::abs(d), rate, desc.base.maxYawAcceleration);
    const double sign = d >= 0 ? 1.0 : -1.0;
    return track(
        [&](double t) {
          planner::TrajectorySample s;
          const double tc = std::min(t, prof.duration());
          s.t = tc;
          s.pose = {e.x, e.y, e.yaw + sign * prof.s(tc)};
          s.yawRate = sign * prof.sd(tc);
          s.yawAcceleration = sign * prof.sdd(tc);
          return s;
        },
        prof.duration(), nullptr, nullptr, "turn", opt.positionTolerance);
  }

  template <class Ref>
  FollowResult track(const Ref& reference, double duration, const std::vector<Vec2>* corridor,
                     std::optional<CorridorBlock>* block, const char* kind, double tolerance) {
    requireArmStowed(kind);  // every base motion goes through here
    PhaseScope ph(*this, motion(kind));
    const std::string settle = motion("settle");
    double t = 0;
    predict();
    correctIfDue(true);
    while (true) {
      if (t >= duration && phase != settle) enterPhase(settle);
      const planner::TrajectorySample ref = reference(t);
      if (correctIfDue() && corridor) {
        const Pose2D now2 = localizer->estimate();
        auto b = corridorBlocked(localizer->unexplainedPoints(), *corridor, Vec2(now2.x, now2.y),
                                 opt.corridor, addedObstacles);
        if (b) {
          stopBase();
          if (block) *block = b;
          return FollowResult::kBlocked;
        }
      }
      const Pose2D e = localizer->estimate();
      const double err = std::hypot(ref.pose.x - e.x, ref.pose.y - e.y);
      const double yawErr = std::abs(planner::wrapAngle(ref.pose.theta - e.yaw));
      if (err > opt.maxTrackingError) {
        stopBase();
        return FollowResult::kDiverged;
      }
      if (t >= duration && err < tolerance && yawErr < opt.headingTolerance) {
        stopBase();
        return FollowResult::kArrived;
      }
      if (t > duration + opt.settleTimeout) {
        stopBase();
        return FollowResult::kTimeout;
      }
      const planner::TrackingCommand cmd =
          planner::trackingControl(ref, toPose2(e), velocityMap(), tracking);
      robot.base().commandWheelSpeeds(std::vector<double>(cmd.wheels.begin(), cmd.wheels.end()));
      tick();
      t += opt.controlPeriod;
    }
  }

  bool canRotateHere(double toYaw) const {
    const Pose2D e = localizer->estimate();
    return canRotateAt(Vec2(e.x, e.y), e.yaw, toYaw);
  }
  bool canRotateAt(const Vec2& p, double fromYaw, double toYaw) const {
    const double d = planner::wrapAngle(toYaw - fromYaw);
    const int n = std::max(2, static_cast<int>(std::ceil(std::abs(d) / (5.0 * kPi / 180.0))));
    for (int k = 0; k <= n; ++k) {
      const planner::Pose2 X{p.x(), p.y(), fromYaw + d * k / n};
      if (roadmap->footprintClearance(X) <= 0.02) return false;
    }
    return true;
  }

  void addObstacle(const CorridorBlock& b, const StopTask* stop) {
    worlds::MapPolygon poly;
    poly.name = "detected_obstacle_" + std::to_string(addedObstacles.size() + 1);
    poly.kind = "obstacle";
    poly.vertices = b.polygon;
    map.obstacles.push_back(poly);
    // Points on its faces are known from now on (a little margin for the range noise).
    std::vector<Vec2> grown = b.polygon;
    for (auto& v : grown)
      v += 0.14 * (v - b.center).normalized();  // about 0.1 m on each side of the box
    addedObstacles.push_back(grown);
    const auto t0 = std::chrono::steady_clock::now();
    roadmap = std::make_unique<planner::VoronoiRoadmap>(map, roadmapOptions);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    json d{{"obstacle", poly.name},    {"points", b.points},
           {"ahead_m", b.alongPath},   {"center", {b.center.x(), b.center.y()}},
           {"polygon", json::array()}, {"roadmap_rebuild_ms", ms}};
    for (const auto& v : b.polygon)
      d["polygon"].push_back({v.x(), v.y()});
    note("obstacle_detected", stop, d);
    journal.recordMetric(mission, "base.roadmap_rebuild_ms", ms, now());
  }

  // Gets off a pose the roadmap cannot start from (e.g. after a resume next to a bed): straight
  // sideways to the roadmap line of this column.
  void escapeIfNeeded(const StopTask* stop) {
    const Pose2D e = localizer->estimate();
    const std::string why = roadmap->checkPoint(Vec2(e.x, e.y));
    if (why.empty()) return;
    const auto& g = roadmap->grid();
    const int i = static_cast<int>(std::floor((e.x - g.origin().x()) / g.resolution()));
    int best = -1;
    double bestD = 1e9;
    for (int j = 0; j < g.height(); ++j) {
      if (!g.inside(i, j)) continue;
      const int c = g.index(i, j);
      if (!roadmap->onRoadmap(c)) continue;
      const double d = std::abs(g.cellCenter(c).y() - e.y);
      if (d < bestD) {
        bestD = d;
        best = c;
      }
    }
    if (best < 0 || bestD > 1.5) return;
    const Vec2 target(e.x, g.cellCenter(best).y());
    note("escape", stop, {{"why", why}, {"to", {target.x(), target.y()}}});
    follow({Vec2(e.x, e.y), target}, e.yaw, opt.approachSpeed, false, nullptr, "escape");
  }

  // The heading to hold on a roadmap path: the way its first stretch along x goes (0 or pi; the
  // laser at the front bumper then sees what lies ahead), `fallback` when it never moves 0.3 m
  // along x.
  static double travelHeading(const std::vector<Vec2>& points, double fallback) {
    for (std::size_t k = 1; k < points.size(); ++k) {
      const double dx = points[k].x() - points.front().x();
      if (std::abs(dx) > 0.3) return dx > 0 ? 0.0 : kPi;
    }
    return fallback;
  }

  // Drives to goal (position and heading) along the roadmap, re-planning around what it finds.
  // The base holds the heading of its travel direction (travelHeading; turning in place at the
  // start where the footprint clears) and turns to the goal's heading at the goal: a leg to the
  // next aisle that first runs on along this one is driven facing forward, not backwards with a
  // crate dropped ahead in the laser's blind cone.
  LegResult driveLeg(const planner::Pose2& goal, const StopTask* stop) {
    std::string last;
    escapeIfNeeded(stop);
    for (int attempt = 0; attempt < opt.maxLegAttempts; ++attempt) {
      const Pose2D e = localizer->estimate();
      double heading = e.yaw;
      planner::PlanOptions po;
      po.heading = goal.theta;
      planner::BasePath path;
      try {
        path = roadmap->plan(Vec2(e.x, e.y), goal.position(), po);
      } catch (const Error& err) {
        if (err.code() != ErrorCode::kNoSolution) throw;
        return {false, "unreachable: " + err.reason()};
      }
      if (opt.turnToTravelDirection) {
        // Facing the travel direction only when the base can turn to the goal's heading there
        // (not at the dock against the wall): else the goal's heading from the start.
        double want = travelHeading(path.points, goal.theta);
        if (std::abs(planner::wrapAngle(want - goal.theta)) > opt.headingTolerance &&
            !canRotateAt(goal.position(), want, goal.theta))
          want = goal.theta;
        if (std::abs(planner::wrapAngle(want - e.yaw)) > opt.headingTolerance &&
            canRotateHere(want)) {
          const FollowResult r = rotateTo(want);
          if (r != FollowResult::kArrived) {
            last = std::string("turn: ") + toString(r);
            continue;
          }
          heading = want;
        }
      } else {
        heading = goal.theta;
      }
      const Pose2D s = localizer->estimate();
      po.heading = heading;
      try {
        path = roadmap->plan(Vec2(s.x, s.y), goal.position(), po);
      } catch (const Error& err) {
        if (err.code() != ErrorCode::kNoSolution) throw;
        return {false, "unreachable: " + err.reason()};
      }
      std::optional<CorridorBlock> block;
      const double speed = legSpeed(path.minFootprintClearance, cruise, fast);
      const FollowResult r = follow(path.points, heading, speed, true, &block, "drive");
      if (r == FollowResult::kBlocked && block) {
        ++replans;
        addObstacle(*block, stop);
        last = "blocked";
        continue;
      }
      if (r != FollowResult::kArrived) {
        ++replans;
        last = toString(r);
        note("leg_retry", stop, {{"attempt", attempt + 1}, {"why", last}});
        continue;
      }
      if (opt.turnToTravelDirection &&
          std::abs(planner::wrapAngle(goal.theta - localizer->estimate().yaw)) >
              opt.headingTolerance) {
        if (!canRotateHere(goal.theta))
          return {false, "cannot turn to heading " + fmt(goal.theta) + " at the stop"};
        const FollowResult rt = rotateTo(goal.theta);
        if (rt != FollowResult::kArrived) {
          last = std::string("turn: ") + toString(rt);
          continue;
        }
      }
      return {true, ""};
    }
    return {false, "gave up after " + std::to_string(opt.maxLegAttempts) +
                       " attempts (last: " + last + ")"};
  }

  // ------------------------------------------------------------------ battery
  double socPerSecond() const {
    const double soc = robot.battery().battery().stateOfCharge;
    const double dt = robot.clock().now() - timeRef;
    if (socRef >= 0 && dt > 30.0 && socRef - soc > 1e-6) return (socRef - soc) / dt;
    return opt.priorSocPerSecond;
  }

  void resetConsumption() {
    socRef = robot.battery().battery().stateOfCharge;
    timeRef = robot.clock().now();
  }

  double pathLengthToDock(const planner::Pose2& from) const {
    const Vec2 dock = map.X_MapDock.translation().head<2>();
    try {
      return roadmap->plan(from.position(), dock).length;
    } catch (const Error&) {
      return 1.5 * (from.position() - dock).norm();
    }
  }

  // Before a stop: enough charge for it and the way home from it?
  void checkBattery(const StopTask& next) {
    const double soc = robot.battery().battery().stateOfCharge;
    const double rate = socPerSecond();
    const double stopSeconds = stopsTimed > 0 ? stopSecondsSum / stopsTimed : 60.0;
    const double need =
        returnChargeNeeded(pathLengthToDock(next.X_MapStop), 0.0, rate, cruise, opt.batterySafety) +
        opt.batterySafety * rate * stopSeconds;
    if (soc - need >= opt.lowBattery) return;
    note("battery_low", &next,
         {{"state_of_charge", soc},
          {"needed", need},
          {"reserve", opt.lowBattery},
          {"soc_per_second", rate}});
    recharge(&next);
  }

  void recharge(const StopTask* next) {
    transition("return_to_charge", 21, next);
    leftBedFor.clear();
    legContext = "battery_trip";
    const LegResult r = driveLeg(dockPose(), nullptr);
    legContext.clear();
    if (!r.ok) {
      note("charge_failed", next, {{"why", "cannot reach the dock: " + r.reason}});
      return;
    }
    transition("charging", 0, nullptr);
    PhaseScope ph(*this, "charging");
    const double t0 = robot.clock().now();
    bool charging = false;
    while (robot.clock().now() - t0 < opt.chargeTimeout) {
      robot.clock().sleep(2.0);
      predict();
      const BatteryState b = robot.battery().battery();
      charging = charging || b.charging;
      if (b.stateOfCharge >= opt.resumeBattery) break;
      if (!charging && robot.clock().now() - t0 > 10.0) break;
      if (cancelNow()) break;
      if (now() - lastPoseRecord >= 30.0) {
        recordPose();
        progress();
      }
    }
    ++recharges;
    journal.putValue(mission, "recharges", std::to_string(recharges));
    const double soc = robot.battery().battery().stateOfCharge;
    note(charging ? "charged" : "charge_failed", nullptr,
         {{"state_of_charge", soc},
          {"seconds", robot.clock().now() - t0},
          {"why", charging ? "" : "the dock does not charge"}});
    resetConsumption();
    flushPhases();
    transition("resume_after_charge", 2, next);
  }

  planner::Pose2 dockPose() const {
    const Vec3 t = map.X_MapDock.translation();
    const Vec3 x = map.X_MapDock.linear().col(0);
    return {t.x(), t.y(), std::atan2(x.y(), x.x())};
  }

  // ------------------------------------------------------------------ plants and flowers
  void finishStop(const StopTask& s, const std::string& status, const std::string& reason,
                  double t0) {
    stopDone[s.key] = status == "visited" ? "visited" : "skipped: " + reason;
    journal.putValue(mission, "stop:" + s.key, stopDone[s.key]);
    if (status != "visited") skipped.emplace_back(s.key, reason);
    for (const auto& id : s.plantIds) {
      PlantRecord& r = plants[id];
      r.leftSim = now();
      bool all = true, anyVisited = false;
      for (const auto& k : stopsOfPlant[id]) {
        const auto it = stopDone.find(k);
        if (it == stopDone.end())
          all = false;
        else if (it->second == "visited")
          anyVisited = true;
      }
      if (status != "visited" && r.reason.empty()) r.reason = s.key + ": " + reason;
      r.status = all ? (anyVisited ? "visited" : "skipped") : "visiting";
      journal.recordPlant(mission, r);
    }
    if (referee) {
      // Scoring side only (a resumed twin puts these back into the box); never read here.
      journal.recordContacts(mission, referee->contacts());
      json inBox = json::array();
      for (const auto& f : referee->flowers())
        if (f.status == "in_box") inBox.push_back(f.id);
      journal.putValue(mission, "referee_in_box", inBox.dump());
    }
    stopSecondsSum += robot.clock().now() - t0;
    ++stopsTimed;
    flushPhases();
  }

  // retry: an attempt from the shifted pose ("/s1r" instead of "/s1").
  std::string labelFor(const StopTask& s, const std::string& harvesterLabel,
                       bool retry = false) const {
    const std::string sess = "/s" + std::to_string(session) + (retry ? "r" : "");
    if (s.plantIds.size() > 1) return s.key + sess + "/" + harvesterLabel;
    const auto h = harvesterLabel.find('#');
    return s.key + sess + "#" +
           (h == std::string::npos ? harvesterLabel : harvesterLabel.substr(h + 1));
  }

  // Scoring only: the referee's flowers as they were before the attempt being recorded (taken
  // before each harvest and after each recorded attempt), so that an outcome is matched to the
  // flower the attempt really cut, not to whichever true flower is nearest to the perceived
  // position (a perceived bloom 9 cm off, or nearer to a neighbour, matched none or the wrong one:
  // flowers in the box without their harvested record).
  std::map<std::string, RefereeFlower> refBefore;
  void snapshotReferee() {
    refBefore.clear();
    if (!referee) return;
    for (const auto& f : referee->flowers())
      refBefore[f.id] = f;
  }
  std::string attributeAttempt(const FlowerAttempt& a) const {
    const Vec3 p = a.p_Map_Cut.squaredNorm() > 0 ? a.p_Map_Cut : a.p_Map_Flower;
    if (a.result == "harvested" || a.result == "failed") {
      // A flower attached before the attempt and cut (free, held, in the box) after it, nearest
      // (where it was before) to what perception saw; within 0.2 m of it.
      std::string best;
      double bestD = 0.2;
      for (const auto& f : referee->flowers()) {
        if (f.status != "in_box" && f.status != "free" && f.status != "held") continue;
        const auto it = refBefore.find(f.id);
        if (it == refBefore.end() || it->second.status != "attached") continue;
        const double d =
            std::min((it->second.center - a.p_Map_Flower).norm(), (it->second.center - p).norm());
        if (d < bestD) {
          bestD = d;
          best = f.id;
        }
      }
      if (!best.empty()) return best;
    }
    std::string id = referee->flowerNear(a.p_Map_Flower, 0.08);
    if (id.empty()) id = referee->flowerNear(p, 0.08);
    return id;
  }

  void recordAttempt(const StopTask& s, const FlowerAttempt& a, bool retry = false) {
    FlowerRecord r;
    r.label = labelFor(s, a.label, retry);
    r.plantId = a.plantId.empty() ? s.plantId : a.plantId;
    r.p_Map = a.p_Map_Flower;
    r.hasCutPoint = a.p_Map_Cut.squaredNorm() > 0;
    r.cutPoint_Map = a.p_Map_Cut;
    r.believedRipe = a.believedRipe;
    r.confidence = a.confidence;
    r.result = a.result;
    r.reason = a.reason;
    r.attempts = a.attempts;
    r.startSim = a.startTime + simOffset;
    r.endSim = a.endTime + simOffset;
    r.armSeconds = std::max(0.0, a.endTime - a.startTime);
    r.perceptionMs = a.perceptionMs;
    r.planningMs = a.planningMs;
    if (referee) {
      for (const auto& c : referee->contacts())
        if (c.firstTime >= a.startTime - 1e-6 && c.firstTime <= a.endTime + 1e-6) {
          ++r.contacts;
          r.maxContactForce = std::max(r.maxContactForce, c.maxForce);
        }
      r.judged = true;
      r.trueId = attributeAttempt(a);
      for (const auto& f : referee->flowers())
        if (f.id == r.trueId) {
          r.trueType = f.type;
          r.trueRipe = f.ripe;
          r.trueStatus = f.status;
        }
      snapshotReferee();
    }
    journal.recordFlower(mission, r);
    recordPose();  // the charge used so far, for a resume after a kill
    for (const auto& o : a.overlays)
      overlays.push_back(o);
    if (a.attempts > 0) ++attempted;
    if (a.result == "harvested") ++harvested;
    if (a.result == "failed") ++failed;
    progress();
  }

  // Drives from the bed side of the previous stop straight to s (canLeaveBedForNext said so);
  // the roadmap leg (which first escapes to the aisle line) when that does not arrive.
  LegResult leaveBedTo(const StopTask& s) {
    const Pose2D e = localizer->estimate();
    std::optional<CorridorBlock> block;
    const FollowResult r = follow({Vec2(e.x, e.y), s.X_MapStop.position()}, s.X_MapStop.theta,
                                  cruise, true, &block, "leave_bed", opt.approachTolerance);
    if (r == FollowResult::kArrived) return {true, ""};
    ++replans;
    if (r == FollowResult::kBlocked && block)
      addObstacle(*block, &s);
    else
      note("leg_retry", &s, {{"attempt", 0}, {"why", std::string("leave bed: ") + toString(r)}});
    return driveLeg(s.X_MapStop, &s);
  }

  // next: the stop visited after s (nullptr for the last one).
  void visitStop(const StopTask& s, const StopTask* next) {
    const double t0 = robot.clock().now();
    const double share = 1.0 / static_cast<double>(s.plantIds.size());
    for (const auto& id : s.plantIds) {
      PlantRecord& rec = plants[id];
      rec.status = "visiting";
      if (rec.arrivedSim == 0) rec.arrivedSim = now();
      journal.recordPlant(mission, rec);
    }
    // Base time of the stop, shared by its plants.
    auto bookDrive = [&](double seconds) {
      for (const auto& id : s.plantIds)
        plants[id].driveSeconds += share * seconds;
    };
    if (!s.skipReason.empty()) {
      transition("stop_skipped", 19, &s, json{{"stop", s.key}, {"why", s.skipReason}}.dump());
      finishStop(s, "skipped", s.skipReason, t0);
      return;
    }
    const bool fromBed = leftBedFor == s.key;
    leftBedFor.clear();
    transition("drive_to_stop", 2, &s,
               fromBed ? json{{"stop", s.key}, {"from_bed", true}}.dump() : std::string());
    const double tDrive = robot.clock().now();
    const LegResult leg = fromBed ? leaveBedTo(s) : driveLeg(s.X_MapStop, &s);
    bookDrive(robot.clock().now() - tDrive);
    if (!leg.ok) {
      transition("stop_skipped", 19, &s, json{{"stop", s.key}, {"why", leg.reason}}.dump());
      finishStop(s, "skipped", leg.reason, t0);
      return;
    }
    for (const auto& id : s.plantIds) {
      plants[id].hasStop = true;
      plants[id].stop = localizer->estimate();
    }
    if (cancelNow()) {
      finishStop(s, "skipped", "mission cancelled", t0);
      return;
    }
    // Survey every plant of the stop (blocks 3-5).
    std::vector<std::string> withFlowers;
    int surveyed = 0;
    std::string surveyFailure;
    // The plants of a pair stop: the arm goes from the last view of one plant straight to the
    // first of the next (endAtHome = false; the base does not move in between), home after the
    // last one. Whenever the loop ends with the arm out (an error, a cancel), safeArm below.
    bool armOut = false;
    for (std::size_t k = 0; k < s.plantIds.size(); ++k) {
      const std::string& id = s.plantIds[k];
      const bool endAtHome = k + 1 == s.plantIds.size();
      PlantRecord& rec = plants[id];
      transition("survey", 3, &s,
                 s.plantIds.size() > 1 ? json{{"stop", s.key}, {"plant", id}}.dump() : "");
      const double tSurvey = robot.clock().now();
      PlantSurvey sv;
      try {
        PhaseScope ph(*this, "survey");
        armOut = true;
        sv = harvester->survey(id, s.side, endAtHome);
        armOut = !endAtHome;
      } catch (const Error& e) {
        sv.failure = e.what();
      }
      rec.surveySeconds += robot.clock().now() - tSurvey;
      rec.viewpoints += sv.views;
      rec.flowersDetected += static_cast<int>(sv.p_Map_Candidates.size());
      json d{{"views", sv.views},
             {"detections", sv.detections},
             {"candidates", sv.p_Map_Candidates.size()},
             {"failure", sv.failure}};
      if (s.plantIds.size() > 1) d["plant"] = id;
      note("survey_result", &s, d);
      if (!sv.failure.empty() && sv.views == 0) {
        surveyFailure = sv.failure;
        continue;
      }
      ++surveyed;
      if (sv.flowersSeen) withFlowers.push_back(id);
      if (cancelNow()) break;
    }
    if (armOut) safeArm();
    if (surveyed == 0) {
      safeArm();
      const std::string why = "survey failed: " + surveyFailure;
      transition("stop_skipped", 19, &s, json{{"stop", s.key}, {"why", why}}.dump());
      finishStop(s, "skipped", why, t0);
      return;
    }
    if (withFlowers.empty()) {
      transition("no_flowers", 6, &s);
      finishStop(s, "visited", "", t0);
      return;
    }
    if (cancelNow()) {
      safeArm();
      finishStop(s, "skipped", "mission cancelled", t0);
      return;
    }
    // Lateral approach (block 8).
    transition("lateral_approach", 8, &s);
    const double tApproach = robot.clock().now();
    const Pose2D e = localizer->estimate();
    const planner::Pose2 start{e.x, e.y, s.X_MapStop.theta};
    bool approached = false;
    std::vector<Vec2> back;
    const int refusalsBefore = interlockRefusals;
    try {
      planner::LateralApproachOptions lo;
      lo.standOff = opt.approachStandOff;
      const planner::LateralApproach la =
          planner::lateralApproach(map, footprint, start, s.side, lo);
      std::vector<Vec2> pts{start.position(), la.X_MapApproach.position()};
      const FollowResult r = follow(pts, s.X_MapStop.theta, opt.approachSpeed, false, nullptr,
                                    "approach", opt.approachTolerance);
      approached = r == FollowResult::kArrived;
      for (const auto& id : s.plantIds) {
        plants[id].approached = plants[id].approached || approached;
        plants[id].approachDistance = la.travel;
      }
      back = {Vec2(localizer->estimate().x, localizer->estimate().y), start.position()};
      if (!approached) note("approach_incomplete", &s, {{"why", toString(r)}});
    } catch (const Error& err) {
      // The interlock refused the move (the arm is out and the safe state could not stow it):
      // no harvest from the aisle line; the stop ends as an error (run's handler).
      if (interlockRefusals > refusalsBefore) throw;
      note("approach_failed", &s, {{"why", err.reason()}});
    }
    bookDrive(robot.clock().now() - tApproach);
    // Harvest (blocks 7, 9-18) each plant with flowers, unless cancelled.
    bool skipHarvest = false;
    std::map<std::string, std::vector<Vec3>> retryTargets;  // plant -> perceived flowers
    auto wantsRetry = [&](const FlowerAttempt& a) {
      return opt.retryShifted && a.result != "harvested" &&
             std::find(opt.retryReasons.begin(), opt.retryReasons.end(), a.reason) !=
                 opt.retryReasons.end() &&
             a.p_Map_Flower.allFinite();
    };
    for (const auto& id : withFlowers) {
      if (cancelNow()) {
        skipHarvest = true;
        safeArm();
        break;
      }
      transition("harvest", 7, &s,
                 s.plantIds.size() > 1 ? json{{"stop", s.key}, {"plant", id}}.dump() : "");
      snapshotReferee();
      try {
        PhaseScope ph(*this, "harvest");
        harvester->harvest(id, s.side, [&](const FlowerAttempt& a) {
          recordAttempt(s, a);
          if (wantsRetry(a)) retryTargets[id].push_back(a.p_Map_Flower);
        });
      } catch (const Error& err) {
        note("harvest_error", &s, {{"why", err.what()}, {"plant", id}});
        safeArm();
      }
    }
    // Retries from a base pose shifted along the bed (once per plant), then back in line.
    bool shifted = false;
    if (approached && !skipHarvest)
      for (std::size_t k = 0; k < s.plantIds.size(); ++k) {
        const auto it = retryTargets.find(s.plantIds[k]);
        if (it == retryTargets.end() || it->second.empty()) continue;
        if (cancelNow()) break;
        shifted =
            retryFromShiftedPose(s, s.plantIds[k], s.stems[k], it->second, bookDrive) || shifted;
      }
    if (shifted && !back.empty()) {
      // Back to the aisle line abreast of where the base is now (straight sideways), unless
      // that comes closer to an obstacle than the diagonal to the stop.
      const Pose2D here = localizer->estimate();
      const Vec2 along(std::cos(s.X_MapStop.theta), std::sin(s.X_MapStop.theta));
      const Vec2 cur(here.x, here.y);
      const Vec2 line = start.position() + (cur - start.position()).dot(along) * along;
      const double side = segmentFootprintDistance(map, footprint, cur, line, s.X_MapStop.theta);
      const double diag =
          segmentFootprintDistance(map, footprint, cur, start.position(), s.X_MapStop.theta);
      back = {cur, side >= diag - 0.005 ? line : start.position()};
    }
    // Retreat to the aisle line, or leave the bed straight for the next stop of this aisle.
    if (!back.empty()) {
      const Pose2D here = localizer->estimate();
      std::string why;
      if (opt.leaveBedDirect && next && !skipHarvest && !cancelNow() &&
          canLeaveBedForNext(map, footprint, s, {here.x, here.y, here.yaw}, *next, 1.5, 0.005,
                             &why)) {
        transition("retreat", 8, &s, json{{"stop", s.key}, {"into_drive_to", next->key}}.dump());
        leftBedFor = next->key;
      } else {
        transition("retreat", 8, &s, why.empty() ? "" : json{{"stop", s.key}, {"why", why}}.dump());
        const double tRetreat = robot.clock().now();
        const FollowResult r = follow(back, s.X_MapStop.theta, opt.approachSpeed, false, nullptr,
                                      "retreat", opt.approachTolerance);
        if (r != FollowResult::kArrived) note("retreat_incomplete", &s, {{"why", toString(r)}});
        bookDrive(robot.clock().now() - tRetreat);
      }
    }
    if (skipHarvest)
      finishStop(s, "skipped", "mission cancelled", t0);
    else
      finishStop(s, "visited", "", t0);
  }

  // From the bed side after the first harvest of `plantId`: moves along the bed (shiftAlongBed)
  // and harvests only the flowers near `targets` (where perception saw those that failed).
  // Returns true when the base moved.
  template <class Book>
  bool retryFromShiftedPose(const StopTask& s, const std::string& plantId, const Vec3& stem,
                            const std::vector<Vec3>& targets, const Book& bookDrive) {
    const Pose2D e = localizer->estimate();
    std::string why;
    const auto sh = shiftAlongBed(map, footprint, {e.x, e.y, s.X_MapStop.theta}, armOffsetX, stem,
                                  targets, opt.retryMinShift, opt.retryMaxShift, 0.005, &why);
    json targetsJson = json::array();
    for (const auto& t : targets)
      targetsJson.push_back({t.x(), t.y(), t.z()});
    if (!sh) {
      note("retry_unusable", &s, {{"plant", plantId}, {"why", why}, {"targets", targetsJson}});
      return false;
    }
    transition("retry_shift", 8, &s,
               json{{"stop", s.key},
                    {"plant", plantId},
                    {"shift", sh->shift},
                    {"targets", targetsJson},
                    {"to", {sh->pose.x, sh->pose.y, sh->pose.theta}}}
                   .dump());
    const double t0 = robot.clock().now();
    const FollowResult r =
        follow({Vec2(e.x, e.y), sh->pose.position()}, s.X_MapStop.theta, opt.approachSpeed, false,
               nullptr, "retry_shift", opt.approachTolerance);
    bookDrive(robot.clock().now() - t0);
    if (r != FollowResult::kArrived) {
      note("retry_shift_incomplete", &s, {{"plant", plantId}, {"why", toString(r)}});
      return true;
    }
    transition("harvest", 7, &s, json{{"stop", s.key}, {"plant", plantId}, {"retry", true}}.dump());
    snapshotReferee();
    try {
      PhaseScope ph(*this, "harvest");
      harvester->harvest(
          plantId, s.side, [&](const FlowerAttempt& a) { recordAttempt(s, a, true); }, targets,
          opt.retryRadius);
    } catch (const Error& err) {
      note("harvest_error", &s, {{"why", err.what()}, {"plant", plantId}, {"retry", true}});
      safeArm();
    }
    return true;
  }

  void safeArm() {
    PhaseScope ph(*this, "arm_safe");
    try {
      harvester->safeState();
    } catch (const Error& e) {
      note("safe_state_error", nullptr, {{"why", e.what()}});
      robot.arm().stop();
      robot.gripper().open();
      robot.cutter().open();
    }
  }

  // ------------------------------------------------------------------ run
  void start() {
    MissionInfo info;
    info.worldName = known.data.name;
    info.worldSeed = known.data.seed;
    info.configJson = opt.configJson;
    info.backend = opt.backend;
    Eigen::Matrix3d P = Eigen::Matrix3d::Zero();
    if (opt.resume) {
      const auto id = journal.resumableMission();
      if (!id)
        throw Error(ErrorCode::kInvalidArgument, journal.path(), "--resume",
                    "the journal holds no running mission to resume");
      mission = *id;
      const ResumeState rs = journal.resumeMission(mission);
      session = journal.currentSession(mission);
      simOffset = rs.lastSimTime;
      for (const auto& [k, v] : rs.values)
        if (k.rfind("stop:", 0) == 0) stopDone[k.substr(5)] = v;
      if (rs.values.count("recharges")) recharges = std::stoi(rs.values.at("recharges"));
      for (const auto& [id2, pr] : rs.plants)
        if (plants.count(id2)) {
          PlantRecord keep = pr;
          keep.order = plants[id2].order;
          plants[id2] = keep;
        }
      for (const auto& f : rs.flowers) {
        if (f.attempts > 0) ++attempted;
        if (f.result == "harvested") ++harvested;
        if (f.result == "failed") ++failed;
      }
      Pose2D est = rs.lastPose ? rs.lastPose->estimate : Pose2D{};
      if (!rs.lastPose) {
        const auto d = dockPose();
        est = {d.x, d.y, d.theta};
      }
      odomDistance = rs.lastPose ? rs.lastPose->odomDistance : 0;
      P.diagonal() << 0.05 * 0.05, 0.05 * 0.05, 0.03 * 0.03;
      localizer->reset(est, P);
      transition("resume", 1, nullptr,
                 json{{"session", session},
                      {"stops_done", stopDone.size()},
                      {"sim_offset", simOffset},
                      {"estimate", {est.x, est.y, est.yaw}}}
                     .dump());
    } else {
      mission = journal.beginMission(info);
      const auto d = dockPose();
      P.diagonal() << 0.02 * 0.02, 0.02 * 0.02, 0.01 * 0.01;
      localizer->reset({d.x, d.y, d.theta}, P);
      json plan = json::array();
      for (const auto& s : stops)
        plan.push_back({{"stop", s.key},
                        {"pose", {s.X_MapStop.x, s.X_MapStop.y, s.X_MapStop.theta}},
                        {"side", s.side},
                        {"skip", s.skipReason}});
      journal.putValue(mission, "plan", plan.dump());
      for (const auto& [id, r] : plants)
        journal.recordPlant(mission, r);
      transition("start", 1, nullptr,
                 json{{"stops", stops.size()}, {"plants", plants.size()}}.dump());
    }
    phaseSince = robot.clock().now();
    {
      PhaseScope ph(*this, "localize");
      predict();
      for (int k = 0; k < 3; ++k) {
        robot.clock().sleep(opt.laserPeriod);
        predict();
        correctIfDue(true);
      }
    }
    resetConsumption();
  }

  MissionResult run() {
    start();
    for (std::size_t i = 0; i < stops.size(); ++i) {
      const StopTask& s = stops[i];
      if (stopDone.count(s.key)) continue;
      if (cancelNow()) break;
      const StopTask* next = nullptr;
      for (std::size_t k = i + 1; k < stops.size() && !next; ++k)
        if (!stopDone.count(stops[k].key)) next = &stops[k];
      try {
        if (s.skipReason.empty()) checkBattery(s);
        visitStop(s, next);
      } catch (const Error& e) {
        // A step that failed beyond its own recovery: record, make safe, go on.
        note("stop_error", &s, {{"why", e.what()}});
        leftBedFor.clear();  // where the base is now is for the next leg to find out
        legContext.clear();
        robot.base().stop();
        safeArm();
        if (!stopDone.count(s.key))
          finishStop(s, "skipped", std::string("error: ") + e.what(), robot.clock().now());
      }
    }
    // Back to the dock (21) and a safe state (22).
    transition("return_to_dock", 21, nullptr);
    leftBedFor.clear();
    legContext = "return_to_dock";
    LegResult home;
    try {
      home = driveLeg(dockPose(), nullptr);
    } catch (const Error& e) {
      home = {false, e.what()};
    }
    legContext.clear();
    if (!home.ok) note("return_failed", nullptr, {{"why", home.reason}});
    safeArm();
    robot.base().stop();
    robot.gripper().open();
    robot.cutter().open();
    robot.clock().sleep(0.5);
    predict();
    flushPhases();
    const Pose2D e = localizer->estimate();
    const auto d = dockPose();
    MissionResult res;
    res.mission = mission;
    res.atDock = std::hypot(e.x - d.x, e.y - d.y) < 0.15;
    if (referee) {
      const Pose2D tr = referee->trueBasePose();
      res.atDock = std::hypot(tr.x - d.x, tr.y - d.y) < 0.15;
    }
    const HarvestStats hs = harvester->stats();
    auto metric = [&](const std::string& n, double v) {
      journal.recordMetric(mission, n, v, now());
    };
    metric("planner.arm_plans", hs.plans);
    metric("planner.arm_plan_failures", hs.planFailures);
    metric("planner.arm_plan_timeouts", hs.planTimeouts);
    metric("planner.arm_replans", hs.replans);
    metric("planner.arm_planning_ms_total", hs.planningMs);
    metric("perception.captures", hs.captures);
    metric("perception.frame_drops", hs.frameDrops);
    metric("perception.ms_total", hs.perceptionMs);
    metric("perception.reobservations", hs.reobservations);
    metric("harvest.regrasps", hs.regrasps);
    metric("harvest.cut_retries", hs.cutRetries);
    metric("harvest.home_retraces", hs.homeRetraces);
    metric("harvest.arm_seconds", hs.armSeconds);
    metric("base.replans", replans);
    metric("base.obstacles_detected", static_cast<double>(addedObstacles.size()));
    metric("base.recharges", recharges);
    metric("base.interlock_trips", interlockTrips);
    metric("base.interlock_refusals", interlockRefusals);
    metric("base.interlock_stowed_deviation_max_rad", stowedDeviationMax);
    metric("localization.corrections", laserCorrections);
    metric("localization.accepted_fraction",
           laserCorrections > 0 ? static_cast<double>(laserAccepted) / laserCorrections : 0.0);
    res.cancelled = cancelled;
    const std::string ended = cancelled ? "cancelled" : "finished";
    res.status = res.atDock ? ended : ended + " away from the dock: " + home.reason;
    transition("done", 22, nullptr,
               json{{"at_dock", res.atDock}, {"harvested_believed", harvested}}.dump());
    for (const auto& [k, v] : stopDone)
      (v == "visited" ? res.stopsVisited : res.stopsSkipped)++;
    res.harvestedBelieved = harvested;
    res.attempted = attempted;
    res.recharges = recharges;
    res.replans = replans;
    res.obstaclesAdded = static_cast<int>(addedObstacles.size());
    res.simSeconds = now();
    res.wallSeconds = wall();
    res.overlays = overlays;
    res.harvest = hs;
    res.skipped = skipped;
    if (referee) journal.recordContacts(mission, referee->contacts());
    journal.finishMission(mission, ended,
                          json{{"at_dock", res.atDock},
                               {"cancelled", cancelled},
                               {"stops_visited", res.stopsVisited},
                               {"stops_skipped", res.stopsSkipped},
                               {"harvested_believed", harvested},
                               {"recharges", recharges},
                               {"replans", replans}}
                              .dump());
    return res;
  }
};

Mission::Mission(RobotInterface& robot, const robots::RobotDescription& description,
                 const worlds::LoadedWorld& world, Journal& journal, const Referee* referee,
                 MissionOptions options, MissionHooks hooks)
    : impl_(std::make_unique<Impl>(robot, description, world, journal, referee, std::move(options),
                                   std::move(hooks))) {}

Mission::~Mission() = default;

MissionResult Mission::run() {
  return impl_->run();
}

const std::vector<StopTask>& Mission::plan() const {
  return impl_->stops;
}

}  // namespace fiore::coordinator
