#include "coordinator/harvest/harvester.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <regex>
#include <tuple>

#include "coordinator/harvest/harvest_geometry.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "perception/peduncle.hpp"
#include "perception/pipeline.hpp"
#include "perception/refine.hpp"
#include "planner/arm/arm_planner.hpp"
#include "planner/arm/cartesian_approach.hpp"
#include "planner/arm/closed_form_ik.hpp"
#include "planner/collision/checker.hpp"
#include "planner/collision/scene.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "robots/robot_description.hpp"
#include "worlds/world.hpp"

namespace fiore::coordinator {
namespace {

using WallClock = std::chrono::steady_clock;
double msSince(WallClock::time_point t0) {
  return std::chrono::duration<double, std::milli>(WallClock::now() - t0).count();
}

const char* kSrc = "coordinator/harvest";

// A flower link or its peduncle: "<plant>_f<n>" / "<plant>_f<n>_peduncle" (worlds' naming).
// They are removed from the planner's scene: flowers come from perception only.
bool isFlowerLink(const std::string& objectName) {
  static const std::regex re(R"(^[^/]+/.+_f[0-9]+(_peduncle)?$)");
  return std::regex_match(objectName, re);
}

Pose poseFrom2D(const Pose2D& p) {
  Pose X = Pose::Identity();
  X.linear() = Eigen::AngleAxisd(p.yaw, Vec3::UnitZ()).toRotationMatrix();
  X.translation() = Vec3(p.x, p.y, 0.0);
  return X;
}

perception::CameraIntrinsics toPerception(const CameraIntrinsics& k) {
  perception::CameraIntrinsics o;
  o.width = k.width;
  o.height = k.height;
  o.fx = k.fx;
  o.fy = k.fy;
  o.cx = k.cx;
  o.cy = k.cy;
  return o;
}

// One captured view, with the camera pose computed from the base estimate and joint states.
struct View {
  perception::RgbdFrame frame;
  Pose X_Map_Color = Pose::Identity();
  std::vector<perception::LocatedDetection> detections;
  std::vector<Vec3> p_Map;  // per detection (NaN when no depth)
};

// A flower the harvester will try: from the survey or from views at the approach pose.
struct Target {
  std::string object;  // its sphere in the planner's scene ("perceived/<n>")
  Vec3 p_Map = Vec3::Zero();
  int views = 0;
  double confidence = 0;
  bool done = false;
};

}  // namespace

struct Harvester::Impl {
  RobotInterface& robot;
  const robots::RobotDescription& R;
  const worlds::LoadedWorld& world;
  HarvestOptions opt;
  std::function<Pose2D()> basePose;

  std::shared_ptr<const Model> model;
  robots::ArmKinematics kin;
  planner::ScenePtr baseScene, scene;
  planner::CheckerPtr checker;
  bool checkerIsSphere = false;
  std::unique_ptr<planner::CollisionWorkspace> ws;
  std::unique_ptr<planner::ArmPlanner> armPlanner, searchOnlyPlanner;
  std::unique_ptr<planner::CartesianApproach> approach;
  std::array<int, 6> armQ{};
  std::map<std::string, int> qOfJoint;
  perception::FlowerDetector detector{perception::PipelineConfig::fiore()};
  perception::RefineParams refineParams;
  perception::PeduncleParams pedParams;
  Pose X_ColorDepth = Pose::Identity();
  std::map<std::string, Vec3> stems;  // plant id -> stem base (map), from the world models
  std::map<std::string, std::vector<Vec3>> surveyed;  // plant id -> survey candidates
  // Plant id -> the survey's small (not ripe) blooms: never targets, obstacles in the scene
  // (left out, the moves to close views and to the box tore them off their stems).
  std::map<std::string, std::vector<Vec3>> surveyedSmall;
  std::map<std::string, int> labelCount;
  Eigen::VectorXd qHome, qDrop;
  // The trajectories executed since the arm was last at home, to retrace them backwards when
  // planning home fails (the base must never drive with the arm out among the plants).
  std::vector<planner::JointTrajectory> sinceHome;
  bool sinceHomeComplete = false;  // the record starts at home (false: not yet, or a move broke)
  bool retracing = false;
  HarvestStats st;
  int forcedLeft = 0;
  int forcedSafeLeft = 0;         // HarvestOptions::forcedSafeStatePlanFailures still to inject
  std::uint64_t planCounter = 0;  // arm plans requested: with opt.seed, each plan's OMPL seed
  std::string currentPlant;
  std::string lastPlanFailure;
  std::vector<planner::SceneObject> mapObjects;  // the greenhouse without flowers
  int perceivedCount = 0;
  // harvest(..., p_Map_OnlyNear, radius): only flowers near these points (null = every flower).
  const std::vector<Vec3>* onlyNear_ = nullptr;
  double onlyRadius_ = 0.06;
  bool wanted(const Vec3& p) const {
    if (!onlyNear_) return true;
    for (const Vec3& q : *onlyNear_)
      if ((p - q).norm() <= onlyRadius_) return true;
    return false;
  }
  // Phase accounting: robot time since the last switch goes to the phase that was running.
  std::string phase;  // "" = not the arm's work (driving)
  double phaseMark = -1;
  void setPhase(const std::string& next) {
    const double now = robot.clock().now();
    if (phaseMark >= 0 && !phase.empty()) st.phaseSeconds[phase] += now - phaseMark;
    phaseMark = now;
    if (next != phase) log::debug("harvest: phase [" + next + "] from t=" + std::to_string(now));
    phase = next;
  }

  // The scene for the current base pose: map objects (plants farther than 2.5 m from the base
  // left out: the arm cannot reach them) plus the perceived flowers as spheres.
  void rebuildScene(const std::vector<Target>& flowers) {
    const Vec2 b(basePose().x, basePose().y);
    std::vector<planner::SceneObject> objs;
    for (const auto& o : mapObjects) {
      const std::string model = o.name.substr(0, o.name.find('/'));
      auto it = stems.find(model);
      if (it != stems.end() && model.find("_p") != std::string::npos &&
          (it->second.head<2>() - b).norm() > 2.5)
        continue;
      objs.push_back(o);
    }
    for (const auto& f : flowers) {
      if (f.done) continue;
      objs.push_back(flowerObject(f));
    }
    if (opt.bloomMemory)
      for (std::size_t i = 0; i < blooms.size(); ++i) {
        const Bloom& m = blooms[i];
        if (m.gone || (m.p.head<2>() - b).norm() > 1.6) continue;  // cut, or out of reach
        bool target = false;  // already in the scene as a perceived target
        for (const auto& f : flowers)
          target = target || (!f.done && (f.p_Map - m.p).norm() < kBloomMerge);
        if (!target) objs.push_back(bloomObject(i));
      }
    if (opt.bloomMemory)
      log::debug("harvest: scene with " + std::to_string(objs.size()) + " objects, " +
                 std::to_string(blooms.size()) + " blooms remembered");
    setScene(planner::CollisionScene::create(model, R.srdf, std::move(objs)));
  }

  // Session 8: every bloom perceived so far (map frame), an obstacle until it is cut.
  struct Bloom {
    Vec3 p = Vec3::Zero();  // mean of the views' positions
    int views = 0;
    bool gone = false;  // cut (held by the jaws since): no longer on its plant
  };
  static constexpr double kBloomMerge = 0.06;  // m, views of one bloom (as matchAcrossViews)
  std::vector<Bloom> blooms;
  static std::string bloomName(std::size_t i) { return "bloom/" + std::to_string(i); }
  planner::SceneObject bloomObject(std::size_t i) const {
    planner::SceneObject o;
    o.name = bloomName(i);
    Geometry g;
    g.shape.type = ShapeType::kSphere;
    g.shape.radius = opt.bloomRadius;
    o.geometries.push_back(g);
    o.X_MapObject = Pose::Identity();
    o.X_MapObject.translation() = blooms[i].p;
    return o;
  }
  // Adds a view's detections to the memory (new blooms also to the current scene).
  void rememberBlooms(const View& v) {
    if (!opt.bloomMemory) return;
    for (std::size_t k = 0; k < v.detections.size(); ++k) {
      const Vec3& p = v.p_Map[k];
      if (!v.detections[k].location || !p.allFinite()) continue;
      std::size_t best = blooms.size();
      double bestD = kBloomMerge;
      for (std::size_t i = 0; i < blooms.size(); ++i) {
        const double d = (blooms[i].p - p).norm();
        if (!blooms[i].gone && d < bestD) {
          bestD = d;
          best = i;
        }
      }
      if (best < blooms.size()) {
        Bloom& m = blooms[best];
        m.p = (m.p * m.views + p) / (m.views + 1);
        ++m.views;
        continue;  // (its sphere stays where it was put for this scene)
      }
      blooms.push_back({p, 1, false});
      if (scene) setScene(scene->withObject(bloomObject(blooms.size() - 1)));
    }
  }
  // The remembered blooms passable for every robot link but the jaws and the blade: the arm may
  // brush one, the jaws must never close on it (measured, generated world seed 1: with the
  // blooms passable for every link, a grasp on the last pass closed on a neighbouring unripe
  // bud with the target's peduncle and carried both into the box).
  void allowBloomsBesideTheJaws(planner::AllowedCollisions& a) const {
    for (const auto& l : scene->robotLinks())
      if (l.name.find("finger") == std::string::npos && l.name.find("blade") == std::string::npos)
        a.allowPrefix(l.name, "bloom/");
  }
  // The remembered blooms within r of p that are in the current scene (the target's own).
  std::vector<std::string> bloomsNear(const Vec3& p, double r) const {
    std::vector<std::string> out;
    for (std::size_t i = 0; i < blooms.size(); ++i)
      if (!blooms[i].gone && (blooms[i].p - p).norm() < r && scene->findObject(bloomName(i)))
        out.push_back(bloomName(i));
    return out;
  }
  // The flower near p was cut: out of the memory and the scene.
  void forgetBloomsNear(const Vec3& p, double r) {
    for (std::size_t i = 0; i < blooms.size(); ++i)
      if (!blooms[i].gone && (blooms[i].p - p).norm() < r) {
        blooms[i].gone = true;
        removeObject(bloomName(i));
      }
  }
  static planner::SceneObject flowerObject(const Target& f) {
    planner::SceneObject o;
    o.name = f.object;
    Geometry g;
    g.shape.type = ShapeType::kSphere;
    g.shape.radius = 0.04;
    o.geometries.push_back(g);
    o.X_MapObject = Pose::Identity();
    o.X_MapObject.translation() = f.p_Map;
    return o;
  }
  void removeObject(const std::string& name) {
    if (name.empty() || !scene->findObject(name)) return;
    setScene(scene->withoutObject(name));
  }

  Impl(RobotInterface& r, const robots::RobotDescription& d, const worlds::LoadedWorld& w,
       HarvestOptions o, std::function<Pose2D()> bp)
      : robot(r), R(d), world(w), opt(std::move(o)), basePose(std::move(bp)), kin(d.arm) {
    if (!basePose)
      throw Error(ErrorCode::kInvalidArgument, kSrc, "basePose", "a base pose callback is needed");
    if (!(opt.eta > 0.05 && opt.eta < 0.8))
      throw Error(ErrorCode::kInvalidArgument, kSrc, "eta",
                  "must be in (0.05, 0.8) m, got " + std::to_string(opt.eta));
    if (opt.surveyViewpoints < 1 || opt.maxReobserve < 0 || opt.maxReplan < 0 ||
        opt.maxRegrasp < 0 || opt.maxCutRetries < 0 || !(opt.stepTimeout > 0) ||
        !(opt.planningTime > 0) || !(opt.velocityScaling > 0 && opt.velocityScaling <= 1) ||
        !(opt.accelerationScaling > 0 && opt.accelerationScaling <= 1) ||
        opt.preGraspCandidates < 1 || !(std::abs(opt.graspDepth) <= 0.05) ||
        !(opt.graspForce > 0 && opt.graspForce <= 40) ||
        !(opt.holdForce > 0 && opt.holdForce <= 40) || opt.planningChecks < 0 ||
        opt.forcedSafeStatePlanFailures < 0 || !(opt.bloomRadius > 0 && opt.bloomRadius <= 0.1))
      throw Error(
          ErrorCode::kInvalidArgument, kSrc, "options",
          "viewpoints >= 1, retries >= 0, timeouts > 0, scalings in (0, 1], "
          "preGraspCandidates >= 1, |graspDepth| <= 0.05 m, grasp/hold forces in (0, 40] N, "
          "planningChecks >= 0, forcedSafeStatePlanFailures >= 0, bloomRadius in (0, 0.1] m");
    applyEnvironmentOverrides(opt);
    forcedLeft = opt.forcedPlannerTimeouts;
    forcedSafeLeft = opt.forcedSafeStatePlanFailures;
    pedParams.cut_from_flower = opt.cutFromFlower;
    model = std::make_shared<const Model>(R.model);
    for (auto& obj : planner::CollisionScene::objectsFromWorld(world))
      if (!isFlowerLink(obj.name)) mapObjects.push_back(std::move(obj));
    for (const auto& m : world.data.models)
      stems[m.name] = m.X_MapModel.translation();
    rebuildScene({});
    for (int k = 0; k < 6; ++k)
      armQ[static_cast<std::size_t>(k)] =
          R.model.joints[static_cast<std::size_t>(R.armJointIndices[static_cast<std::size_t>(k)])]
              .qIndex;
    for (const auto& j : R.model.joints)
      if (j.qIndex >= 0) qOfJoint[j.name] = j.qIndex;
    qHome = named("home");
    qDrop = named("drop");
    X_ColorDepth = R.X_Tool0_CameraColor.inverse() * R.X_Tool0_CameraDepth;
  }

  // Measurement hooks (documented in README.md): FIORE_HARVEST_PLANNING_CHECKS=<n>,
  // FIORE_HARVEST_PLANNING_TIME=<s>, FIORE_HARVEST_SPHERE_CHECKER=0|1,
  // FIORE_HARVEST_LEAVE_STEM=0|1, FIORE_HARVEST_FAST_HOME=0|1, FIORE_HARVEST_FAST_PRE_GRASP=0|1,
  // FIORE_HARVEST_BLOOM_MEMORY=0|1 override the options of every harvester of the process (e.g.
  // `fiore run`). A malformed value is an error.
  static void applyEnvironmentOverrides(HarvestOptions& o) {
    auto get = [](const char* name) -> std::optional<std::string> {
      const char* e = std::getenv(name);
      if (!e) return std::nullopt;
      return std::string(e);
    };
    auto flag = [&](const char* name, bool& v) {
      if (auto e = get(name)) {
        if (*e != "0" && *e != "1")
          throw Error(ErrorCode::kInvalidArgument, kSrc, name, "must be 0 or 1, got '" + *e + "'");
        v = *e == "1";
      }
    };
    // The whole value must be a number that `accept` takes; else an error naming `what`.
    auto number = [&](const char* name, auto accept, const char* what) -> std::optional<double> {
      auto e = get(name);
      if (!e) return std::nullopt;
      std::size_t used = 0;
      double v = 0;
      try {
        v = std::stod(*e, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != e->size() || !accept(v))
        throw Error(ErrorCode::kInvalidArgument, kSrc, name,
                    std::string("must be ") + what + ", got '" + *e + "'");
      return v;
    };
    if (auto n = number(
            "FIORE_HARVEST_PLANNING_CHECKS",
            [](double v) { return v >= 0 && v == std::floor(v) && v < 1e15; }, "a count >= 0"))
      o.planningChecks = static_cast<long>(*n);
    if (auto t = number(
            "FIORE_HARVEST_PLANNING_TIME", [](double v) { return v > 0 && std::isfinite(v); },
            "seconds > 0"))
      o.planningTime = *t;
    flag("FIORE_HARVEST_SPHERE_CHECKER", o.sphereChecker);
    flag("FIORE_HARVEST_LEAVE_STEM", o.leaveStemContact);
    flag("FIORE_HARVEST_FAST_HOME", o.fastHome);
    flag("FIORE_HARVEST_FAST_PRE_GRASP", o.fastPreGrasp);
    flag("FIORE_HARVEST_BLOOM_MEMORY", o.bloomMemory);
  }

  Eigen::VectorXd named(const std::string& state) const {
    const NamedState* s = R.srdf.findState(state, "arm");
    if (!s)
      throw Error(ErrorCode::kInvalidModel, kSrc, "SRDF state '" + state + "'",
                  "missing in group 'arm'");
    Eigen::VectorXd q(6);
    for (int k = 0; k < 6; ++k)
      q[k] = s->jointValues.at(R.armJointNames[static_cast<std::size_t>(k)]);
    return q;
  }

  void setScene(planner::ScenePtr s) {
    scene = std::move(s);
    if (opt.sphereChecker) {
      // FCL's answers (every flagged pair confirmed on the exact geometry), the spheres'
      // clearance bounds for the planner's edges (conservative advancement).
      // World fields over the arm's reach only, taken from the previous scene's checker when
      // the scenes differ by flowers (planner/collision README: per-scene builds).
      planner::SphereCheckerOptions so;
      so.exactConfirm = true;
      std::tie(so.fieldRegionLo, so.fieldRegionHi) =
          planner::robotReachRegion(*scene, poseFrom2D(basePose()));
      const bool sphere = checker && checkerIsSphere;
      checker = planner::makeSphereChecker(scene, so, sphere ? checker.get() : nullptr);
      checkerIsSphere = true;
    } else {
      checker = planner::makeFclChecker(scene);
      checkerIsSphere = false;
    }
    ws = checker->makeWorkspace();
    // The straight joint edge first: when free it is also the fastest motion to the goal.
    planner::ArmPlannerOptions po;
    po.direct_connect = true;
    armPlanner = std::make_unique<planner::ArmPlanner>(checker, po, planner::closedFormIk(kin));
    // Forced planner timeouts (fault injection) must reach OMPL's search: no straight edge.
    po.direct_connect = false;
    searchOnlyPlanner =
        std::make_unique<planner::ArmPlanner>(checker, po, planner::closedFormIk(kin));
    planner::CartesianApproachOptions co;
    co.maxToolSpeed = R.maxToolSpeed;
    co.maxToolAcceleration = R.maxToolAcceleration;
    co.settleTime = 0.3;
    approach = std::make_unique<planner::CartesianApproach>(checker, kin, co);
  }

  // ------------------------------------------------------------------ robot state
  planner::RobotState state() const {
    planner::RobotState s = scene->defaultState();
    s.X_MapBase = poseFrom2D(basePose());
    const JointState js = robot.arm().jointState();
    for (std::size_t i = 0; i < js.names.size() && i < js.positions.size(); ++i)
      if (auto it = qOfJoint.find(js.names[i]); it != qOfJoint.end())
        s.q[it->second] = js.positions[i];
    // Measured joints may sit a hair outside a limit: clamp into the planner's range.
    for (int k = 0; k < 6; ++k) {
      const auto& L = R.arm.limits;
      double& v = s.q[armQ[static_cast<std::size_t>(k)]];
      v = std::clamp(v, L.lower[k] + 1e-6, L.upper[k] - 1e-6);
    }
    return s;
  }
  Eigen::VectorXd armOf(const planner::RobotState& s) const {
    Eigen::VectorXd q(6);
    for (int k = 0; k < 6; ++k)
      q[k] = s.q[armQ[static_cast<std::size_t>(k)]];
    return q;
  }
  planner::RobotState withArm(planner::RobotState s, const Eigen::VectorXd& q) const {
    for (int k = 0; k < 6; ++k)
      s.q[armQ[static_cast<std::size_t>(k)]] = q[k];
    return s;
  }
  Pose X_Map_ArmBase() const { return poseFrom2D(basePose()) * R.X_Base_ArmBase; }
  // Camera pose in map: base estimate x arm FK (joint states) x camera mount.
  Pose cameraPose(const planner::RobotState& s) const {
    robots::Joints6 q = armOf(s);
    return s.X_MapBase * R.X_Base_ArmBase * kin.forward(q) * R.X_Tool0_CameraColor;
  }
  Pose toolForCamera(const Pose& X_Map_Camera) const {
    return X_Map_Camera * R.X_Tool0_CameraColor.inverse();
  }

  // The wheels-on-the-floor contacts every query allows, plus `extra`.
  planner::AllowedCollisions withGroundContacts(const planner::AllowedCollisions& extra) const {
    planner::AllowedCollisions a = planner::groundContacts(*scene);
    for (const auto& e : extra.entries())
      a.allow(e.first, e.second);
    for (const auto& e : extra.prefixEntries())
      a.allowPrefix(e.first, e.second);
    return a;
  }

  bool inCollision(const planner::RobotState& s, const planner::AllowedCollisions& extra) {
    const planner::AllowedMatrix m(*scene, withGroundContacts(extra));
    planner::QueryOptions qo;
    qo.allowed = &m;
    return ws->inCollision(s, qo);
  }

  // Pairs of the state touching yielding things (leaves, perceived flowers): allowed for a motion
  // that starts there, so the arm can leave a contact it is already in. stems: also a stem the
  // state touches (for the straight moves backing out along the approach: measured in the
  // default mission, a blade left touching the stem after a failed cut made every later plan of
  // the flower fail, START_STATE_IN_COLLISION, 45 plans at two plants).
  void allowStartContacts(const planner::RobotState& s, planner::AllowedCollisions& a,
                          bool stems = false) {
    const planner::AllowedMatrix m(*scene, withGroundContacts(a));
    planner::QueryOptions qo;
    qo.allowed = &m;
    std::vector<planner::CollisionPair> pairs;
    ws->collidingPairs(s, pairs, qo);
    for (const auto& p : pairs) {
      if (p.object < 0) continue;
      const std::string& obj = scene->objects()[static_cast<std::size_t>(p.object)].name;
      if (obj.rfind("perceived/", 0) == 0 || obj.rfind("bloom/", 0) == 0 ||
          obj.ends_with("_leaves") || (stems && obj.ends_with("_stem")))
        a.allow(scene->robotLinks()[static_cast<std::size_t>(p.link)].name, obj);
    }
  }

  // True when the straight joint segment from s0 to q is collision-free with `extra` allowed
  // (plus the contacts s0 is already in): the planner's direct edge, the fastest motion to q,
  // will be taken instead of a longer sampled path. States every 0.02 rad of the largest joint
  // step.
  bool straightEdgeFree(const planner::RobotState& s0, const Eigen::VectorXd& q,
                        const planner::AllowedCollisions& extra, std::string* hit = nullptr) {
    planner::AllowedCollisions a = extra;
    allowStartContacts(s0, a);
    const planner::AllowedMatrix m(*scene, withGroundContacts(a));
    planner::QueryOptions qo;
    qo.allowed = &m;
    const Eigen::VectorXd q0 = armOf(s0);
    const int n = std::max(1, static_cast<int>(std::ceil((q - q0).cwiseAbs().maxCoeff() / 0.02)));
    for (int i = 1; i <= n; ++i) {
      const planner::RobotState si = withArm(s0, q0 + (q - q0) * (static_cast<double>(i) / n));
      if (ws->inCollision(si, qo)) {
        if (hit) {
          std::vector<planner::CollisionPair> pairs;
          ws->collidingPairs(si, pairs, qo);
          *hit = std::to_string(100 * i / n) + " %";
          for (const auto& p : pairs)
            *hit += " " + scene->robotLinks()[static_cast<std::size_t>(p.link)].name + "--" +
                    (p.object >= 0 ? scene->objects()[static_cast<std::size_t>(p.object)].name
                                   : std::string("self"));
        }
        return false;
      }
    }
    return true;
  }

  // Two straight joint moves through a via configuration when the straight edge to any of the
  // goals collides (OMPL's sampled paths around the plant measured 2-3x the time of the
  // straight move): vias that move a subset of the joints to the goal first (2^6 masks) and the
  // SRDF home state, ranked by the summed rest-to-rest move time; the cheapest whose both edges
  // are free. goals: (cost offset, configuration). Returns {via, goal index} or nothing.
  std::optional<std::pair<Eigen::VectorXd, std::size_t>> viaMove(
      const planner::RobotState& s0, const std::vector<std::pair<double, Eigen::VectorXd>>& goals,
      const planner::AllowedCollisions& allowed, int maxChecks) {
    const Eigen::VectorXd q0 = armOf(s0);
    struct Option {
      double cost;
      Eigen::VectorXd via;
      std::size_t goal;
    };
    std::vector<Option> opts;
    for (std::size_t g = 0; g < goals.size() && g < 12; ++g) {
      const Eigen::VectorXd& qg = goals[g].second;
      const double offset = goals[g].first - moveTime(q0, qg);
      for (int mask = 1; mask < 63; ++mask) {
        Eigen::VectorXd v = q0;
        for (int k = 0; k < 6; ++k)
          if (mask & (1 << k)) v[k] = qg[k];
        opts.push_back({offset + moveTime(q0, v) + moveTime(v, qg), v, g});
      }
      opts.push_back({offset + moveTime(q0, qHome) + moveTime(qHome, qg), qHome, g});
    }
    std::stable_sort(opts.begin(), opts.end(),
                     [](const Option& x, const Option& y) { return x.cost < y.cost; });
    int checks = 0;
    for (const Option& o : opts) {
      if (checks >= maxChecks) break;
      ++checks;
      if (inCollision(withArm(s0, o.via), allowed)) continue;
      if (!straightEdgeFree(s0, o.via, allowed)) continue;
      if (!straightEdgeFree(withArm(s0, o.via), goals[o.goal].second, allowed)) continue;
      log::debug("harvest: via move of " + std::to_string(o.cost) + " s (checked " +
                 std::to_string(checks) + ")");
      return std::make_pair(o.via, o.goal);
    }
    return std::nullopt;
  }

  planner::AllowedCollisions leavesOf(const std::string& plant) const {
    planner::AllowedCollisions a;
    if (!plant.empty()) a.allow("*", plant + "/" + plant + "_leaves");
    return a;
  }

  // ------------------------------------------------------------------ motion
  bool waitArm(double timeout) {
    const double t0 = robot.clock().now();
    while (robot.arm().trajectoryActive()) {
      if (robot.clock().now() - t0 > timeout) {
        robot.arm().stop();
        return false;
      }
      robot.clock().sleep(0.02);
    }
    robot.clock().sleep(0.04);  // let the joint controllers settle before measuring / imaging
    return true;
  }

  // What the next executed trajectory is (the debug log's kind=): "edge" (the planner's straight
  // joint edge), "plan" (a sampled path), "via" (a leg through a via), "line" (a straight tool
  // line), "retrace"; reset by every execute().
  std::string moveKind;
  bool execute(const planner::JointTrajectory& t) {
    const std::string kind = moveKind.empty() ? std::string("?") : moveKind;
    moveKind.clear();
    if (t.points.empty()) return true;
    const double t0 = robot.clock().now();
    robot.arm().executeTrajectory(toCoreTrajectory(t));
    const double dur = t.points.back().time_from_start;
    const bool ok = waitArm(std::min(opt.stepTimeout, dur + 2.0));
    if (!retracing) {
      constexpr std::size_t kMaxRetrace = 256;  // moves; far more than one plant's work
      auto isHome = [&](const std::vector<double>& q) {
        bool home = q.size() == 6;
        for (std::size_t k = 0; home && k < 6; ++k)
          home = std::abs(q[k] - qHome[static_cast<Eigen::Index>(k)]) < 0.01;  // rad
        return home;
      };
      if (isHome(t.points.front().positions)) {  // a record starts at home
        sinceHome.clear();
        sinceHomeComplete = true;
      }
      if (ok && isHome(t.points.back().positions)) {
        sinceHome.clear();
        sinceHomeComplete = true;
      } else if (ok && sinceHomeComplete && sinceHome.size() < kMaxRetrace) {
        sinceHome.push_back(t);
      } else {
        sinceHome.clear();
        sinceHomeComplete = false;
      }
    }
    {
      std::string d;
      const auto& a = t.points.front().positions;
      const auto& b = t.points.back().positions;
      for (std::size_t j = 0; j < a.size(); ++j)
        d += " " + std::to_string(b[j] - a[j]).substr(0, 5);
      log::debug("harvest: [" + phase + "] trajectory of " + std::to_string(dur) + " s (" +
                 std::to_string(t.points.size()) + " points, joint deltas" + d + ") took " +
                 std::to_string(robot.clock().now() - t0) + " s, t=" + std::to_string(t0) + ".." +
                 std::to_string(robot.clock().now()) + " kind=" + kind);
    }
    return ok;
  }

  // Plans from the current state to `goal` and executes it. Returns "" or the failure reason.
  std::string moveTo(const planner::PlanGoal& goal, const planner::AllowedCollisions& allowed,
                     double* planningMs) {
    std::string reason;
    double planningTime = opt.planningTime;
    long planningChecks = opt.planningChecks;
    for (int attempt = 0; attempt <= opt.maxReplan; ++attempt) {
      planner::MotionPlanRequest req;
      req.start_state = state();
      req.goal = goal;
      req.planner_id = opt.plannerId;
      req.allowed_planning_time = planningTime;
      req.max_velocity_scaling_factor = opt.velocityScaling;
      req.max_acceleration_scaling_factor = opt.accelerationScaling;
      req.allowed = allowed;
      // Reproducible: the n-th plan of a harvester seeded with s samples from (s, n).
      req.seed = (static_cast<std::uint64_t>(opt.seed) << 32) + planCounter++;
      req.max_state_checks = planningChecks;
      if (attempt > 0 && !currentPlant.empty()) {
        // Re-plan with the current plant's leaves passable: they yield in the greenhouse, the
        // contact is recorded as plant damage.
        const planner::AllowedCollisions lv = leavesOf(currentPlant);
        for (const auto& e : lv.entries())
          req.allowed.allow(e.first, e.second);
        ++st.replans;
        // The last re-plan: the remembered blooms passable too (as the approach's last pass).
        if (attempt == opt.maxReplan) allowBloomsBesideTheJaws(req.allowed);
      }
      allowStartContacts(req.start_state, req.allowed);
      bool forced = false;
      if (forcedLeft > 0) {
        --forcedLeft;
        req.allowed_planning_time = 1e-4;
        forced = true;
      }
      const auto t0 = WallClock::now();
      const planner::MotionPlanResponse res = (forced ? searchOnlyPlanner : armPlanner)->plan(req);
      const double ms = msSince(t0);
      st.planningMs += ms;
      if (planningMs) *planningMs += ms;
      ++st.plans;
      if (res.error_code == planner::PlanErrorCode::kSuccess) {
        if (moveKind.empty()) moveKind = res.path.size() <= 2 ? "edge" : "plan";
        if (!execute(res.trajectory)) return "timeout";
        return "";
      }
      ++st.planFailures;
      lastPlanFailure = res.message;
      switch (res.error_code) {
        case planner::PlanErrorCode::kTimedOut:
          ++st.planTimeouts;
          reason = "plan_timeout";
          planningTime *= 2;    // a narrow passage: the re-plan gets twice the time (wall only)
          planningChecks *= 2;  // and twice the collision-query budget
          break;
        case planner::PlanErrorCode::kNoIkSolution: reason = "no_ik"; break;
        default: reason = "plan_failed"; break;
      }
      log::debug("harvest: plan attempt " + std::to_string(attempt) +
                 " failed: " + planner::toString(res.error_code) + " " + res.message + " (" +
                 std::to_string(res.profile.state_checks) + " collision queries, " +
                 std::to_string(ms) + " ms)");
    }
    return reason;
  }

  std::string moveToJoints(const Eigen::VectorXd& q, const planner::AllowedCollisions& allowed,
                           double* planningMs) {
    planner::PlanGoal g;
    g.kind = planner::PlanGoal::Kind::kJoints;
    for (int k = 0; k < 6; ++k)
      g.joints[R.armJointNames[static_cast<std::size_t>(k)]] = q[k];
    return moveTo(g, allowed, planningMs);
  }

  // To q: the straight joint edge when free, else two straight moves through a via (viaMove),
  // else a sampled plan.
  std::string moveJointsFast(const Eigen::VectorXd& q, const planner::AllowedCollisions& allowed,
                             double* planningMs) {
    const planner::RobotState s0 = state();
    if (opt.viaMoves && !straightEdgeFree(s0, q, allowed)) {
      if (auto v = viaMove(s0, {{moveTime(armOf(s0), q), q}}, allowed, 63)) {
        moveKind = "via";
        const std::string r = moveToJoints(v->first, allowed, planningMs);
        moveKind.clear();  // (when that plan failed, nothing was executed)
        if (!r.empty()) return r;
      }
    }
    return moveToJoints(q, allowed, planningMs);
  }

  std::string moveToNamed(const std::string& name, double* planningMs) {
    planner::PlanGoal g;
    g.kind = planner::PlanGoal::Kind::kNamedState;
    g.namedState = name;
    return moveTo(g, {}, planningMs);
  }

  // Backs out along the moves since home, one move at a time, planning home again after each
  // (a wedged arm is usually free after a move or two; retracing everything would re-enter the
  // plant). Returns the moves retraced, or -1 when the moves are unknown or do not start where
  // the arm is (nothing moved) or one of them did not finish.
  int retraceHome() {
    if (!sinceHomeComplete || sinceHome.empty()) return -1;
    const Eigen::VectorXd q = armOf(state());
    const auto& last = sinceHome.back().points.back().positions;
    for (int k = 0; k < 6; ++k)
      if (!(std::abs(q[k] - last[static_cast<std::size_t>(k)]) < 0.05)) return -1;
    int moves = 0;
    while (!sinceHome.empty()) {
      const planner::JointTrajectory back = planner::reversed(sinceHome.back());
      sinceHome.pop_back();
      retracing = true;
      moveKind = "retrace";
      const bool ok = execute(back);
      retracing = false;
      if (!ok) {
        sinceHome.clear();
        sinceHomeComplete = false;
        return -1;
      }
      ++moves;
      if (sinceHome.empty()) return moves;  // the record started at home
      std::vector<planner::JointTrajectory> rest = std::move(sinceHome);
      if (moveToNamed("home", nullptr).empty()) return moves;
      sinceHome = std::move(rest);  // the failed plan moved nothing
    }
    return moves;
  }

  // Collision-free IK solution for a tool pose nearest to the current arm (or none).
  std::optional<Eigen::VectorXd> toolIk(const Pose& X_Map_Tool,
                                        const planner::AllowedCollisions& a) {
    const Pose X = X_Map_ArmBase().inverse() * X_Map_Tool;
    robots::IkQuery q;
    const planner::RobotState s = state();
    q.seed = robots::Joints6(armOf(s));
    for (const auto& sol : kin.inverse(X, q)) {
      if (!inCollision(withArm(s, sol.q), a)) return Eigen::VectorXd(sol.q);
    }
    return std::nullopt;
  }

  // The camera's roll about its optical axis is free for perception (colour rules, blob
  // geometry and the peduncle search do not depend on image orientation): among the rolls and
  // their IK solutions, the collision-free one the arm reaches soonest from its current joints.
  std::optional<Eigen::VectorXd> cameraIk(const Pose& X_Map_Camera,
                                          const planner::AllowedCollisions& a) {
    const planner::RobotState s = state();
    const Eigen::VectorXd qNow = armOf(s);
    const Pose X_ArmMap = X_Map_ArmBase().inverse();
    std::optional<Eigen::VectorXd> best;
    double bestT = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 12; ++k) {
      const double roll = (k % 2 ? 1 : -1) * ((k + 1) / 2) * M_PI / 6;  // 0, 30, -30, 60, ...
      Pose X = X_Map_Camera;
      X.linear() =
          X_Map_Camera.linear() * Eigen::AngleAxisd(roll, Vec3::UnitZ()).toRotationMatrix();
      for (const auto& sol : kin.inverse(X_ArmMap * toolForCamera(X))) {
        const double t = moveTime(qNow, sol.q);
        if (t >= bestT || inCollision(withArm(s, sol.q), a)) continue;
        bestT = t;
        best = Eigen::VectorXd(sol.q);
      }
    }
    return best;
  }

  // Straight line of the tool to X_MapGoal (thesis 4.4.1-4.4.2), executed. "" or the reason.
  // With `from`: planned from that state and not executed (a feasibility check).
  std::string straightTo(const Pose& X_MapGoal, const planner::AllowedCollisions& allowed,
                         double* planningMs, bool retryWithLeaves,
                         const planner::RobotState* from = nullptr, int* passUsed = nullptr) {
    // Pass 0: as asked; 1: the plant's leaves passable (they yield); 2: also the other perceived
    // flowers (spheres about their visible surface, biased toward the camera). A brushed bloom
    // can tear off its stem (the twin's peduncle break force): flowers only when leaves are not
    // enough.
    for (int pass = 0; pass < 3; ++pass) {
      planner::CartesianApproachRequest req;
      req.start_state = from ? *from : state();
      req.X_MapGoal = X_MapGoal;
      req.allowed = allowed;
      if (pass >= 1) {
        const planner::AllowedCollisions lv = leavesOf(currentPlant);
        for (const auto& e : lv.entries())
          req.allowed.allow(e.first, e.second);
      }
      if (pass == 2) {
        req.allowed.allowPrefix("*", "perceived/");
        allowBloomsBesideTheJaws(req.allowed);
      }
      allowStartContacts(req.start_state, req.allowed, opt.leaveStemContact);
      const auto t0 = WallClock::now();
      const planner::CartesianApproachResponse r = approach->plan(req, *ws);
      const double ms = msSince(t0);
      st.planningMs += ms;
      if (planningMs) *planningMs += ms;
      if (r.error_code == planner::PlanErrorCode::kSuccess ||
          (r.error_code == planner::PlanErrorCode::kTimedOut && r.final_position_error < 0.004)) {
        if (passUsed) *passUsed = pass;
        if (from) return "";
        moveKind = "line";
        if (!execute(r.trajectory)) return "timeout";
        return "";
      }
      lastPlanFailure = r.message;
      log::debug("harvest: straight approach pass " + std::to_string(pass) + ": " +
                 planner::toString(r.error_code) + " " + r.message);
      if (r.error_code == planner::PlanErrorCode::kNoIkSolution) return "no_ik";
      if (!retryWithLeaves) return "approach_blocked";
    }
    return "approach_blocked";
  }

  // ------------------------------------------------------------------ perception
  std::optional<View> capture(perception::View kind, double* perceptionMs) {
    std::optional<RgbdImage> img;
    for (int attempt = 0; attempt < 3 && !img; ++attempt) {
      try {
        ++st.captures;
        img = robot.camera().capture();
      } catch (const Error& e) {
        ++st.frameDrops;
        log::debug(std::string("harvest: capture failed (") + e.what() + "), retrying");
        robot.clock().sleep(0.05);
      }
    }
    if (!img) return std::nullopt;
    const auto t0 = WallClock::now();
    View v;
    v.X_Map_Color = cameraPose(state());
    cv::Mat rgb(img->colorIntrinsics.height, img->colorIntrinsics.width, CV_8UC3,
                img->color.data());
    cv::cvtColor(rgb, v.frame.color, cv::COLOR_RGB2BGR);
    v.frame.color_intrinsics = toPerception(img->colorIntrinsics);
    v.frame.depth =
        cv::Mat(img->depthIntrinsics.height, img->depthIntrinsics.width, CV_32F, img->depth.data())
            .clone();
    v.frame.depth_intrinsics = toPerception(img->depthIntrinsics);
    v.frame.X_ColorDepth = X_ColorDepth;
    v.frame.stamp = img->stamp;
    detector.resetCentres();
    perception::DetectionResult dr = detector.detect(v.frame.color, kind);
    v.detections = perception::refineDetections(std::move(dr.detections), v.frame,
                                                detector.config().localization, refineParams,
                                                kind == perception::View::kClose);
    for (const auto& d : v.detections)
      v.p_Map.push_back(d.location ? Vec3(v.X_Map_Color * d.location->p_Camera_Flower)
                                   : Vec3::Constant(std::numeric_limits<double>::quiet_NaN()));
    const double ms = msSince(t0);
    st.perceptionMs += ms;
    if (perceptionMs) *perceptionMs += ms;
    rememberBlooms(v);
    return v;
  }

  // The plant a map point belongs to: the nearest stem (horizontal distance), "" when far.
  std::string plantOf(const Vec3& p) const {
    std::string best;
    double bestD = 0.40;
    for (const auto& [id, s] : stems) {
      if (s.z() < 0.05) continue;  // floor-level models (greenhouse, dock) are no plants
      const double d = (p.head<2>() - s.head<2>()).norm();
      if (d < bestD && id != "greenhouse") {
        bestD = d;
        best = id;
      }
    }
    return best;
  }

  Vec3 stemOf(const std::string& plantId) const {
    auto it = stems.find(plantId);
    if (it == stems.end())
      throw Error(ErrorCode::kInvalidArgument, kSrc, "plant '" + plantId + "'",
                  "not a model of the world");
    return it->second;
  }

  // Camera viewpoints: looking at `target` from `distance`, from the base's side, at azimuths
  // about the aisle normal.
  Pose viewFrom(const Vec3& target, double distance, double azimuthDeg, double elevationDeg,
                int side) const {
    const Pose2D b = basePose();
    const Vec2 yb(-std::sin(b.yaw), std::cos(b.yaw));
    const Vec2 n2 = -static_cast<double>(side) * yb;  // from the plant toward the base
    const double a = std::atan2(n2.y(), n2.x()) + azimuthDeg * M_PI / 180.0;
    const double e = elevationDeg * M_PI / 180.0;
    const Vec3 dir(std::cos(a) * std::cos(e), std::sin(a) * std::cos(e), std::sin(e));
    return lookAtOptical(target + distance * dir, target);
  }

  // Moves the camera to X_Map_Camera (a tool-pose goal through the closed-form IK).
  std::string moveCamera(const Pose& X_Map_Camera, double* planningMs) {
    const Pose X_Tool = toolForCamera(X_Map_Camera);
    const std::optional<Eigen::VectorXd> q = cameraIk(X_Map_Camera, leavesOf(currentPlant));
    if (!q) {
      const Pose X = X_Map_ArmBase().inverse() * X_Tool;
      const std::string e = kin.explainNoSolution(X);
      log::debug("harvest: camera pose at (" + std::to_string(X_Map_Camera.translation().x()) +
                 ", " + std::to_string(X_Map_Camera.translation().y()) + ", " +
                 std::to_string(X_Map_Camera.translation().z()) +
                 "): " + (e.empty() ? std::string("every IK solution collides") : e));
      return "no_ik";
    }
    return moveToJoints(*q, {}, planningMs);
  }

  void writeOverlay(const View& v, const std::vector<perception::PeduncleResult>* peds,
                    const std::string& name, FlowerAttempt* a) {
    if (opt.overlayDir.empty()) return;
    try {
      std::filesystem::create_directories(opt.overlayDir);
      cv::Mat img = v.frame.color.clone();
      for (std::size_t i = 0; i < v.detections.size(); ++i) {
        const auto& d = v.detections[i].detection;
        std::vector<std::vector<cv::Point>> contours;
        cv::findContours(d.mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE,
                         d.bbox.tl());
        cv::drawContours(img, contours, -1,
                         d.ripe ? cv::Scalar(255, 255, 0) : cv::Scalar(0, 128, 255), 2);
        if (peds && i < peds->size() && (*peds)[i].found()) {
          const auto& p = (*peds)[i];
          const cv::Point2d c = perception::project(v.frame.color_intrinsics, p.p_Camera_Cut);
          const cv::Point2d e =
              perception::project(v.frame.color_intrinsics, p.p_Camera_Cut + 0.04 * p.axis_Camera);
          cv::circle(img, c, 6, cv::Scalar(0, 0, 255), 2);
          cv::line(img, c, e, cv::Scalar(0, 0, 255), 2);
        }
      }
      const std::string path = (std::filesystem::path(opt.overlayDir) / (name + ".png")).string();
      if (cv::imwrite(path, img) && a) a->overlays.push_back(path);
    } catch (const std::exception& e) {
      log::warn("harvest: overlay " + name + " not written: " + e.what());
    }
  }

  // ------------------------------------------------------------------ survey
  // Every IK solution of a camera pose over its 12 rolls about the optical axis (unchecked).
  std::vector<Eigen::VectorXd> cameraSolutions(const Pose& X_Map_Camera) const {
    std::vector<Eigen::VectorXd> out;
    const Pose X_ArmMap = X_Map_ArmBase().inverse();
    for (int k = 0; k < 12; ++k) {
      const double roll = (k % 2 ? 1 : -1) * ((k + 1) / 2) * M_PI / 6;
      Pose X = X_Map_Camera;
      X.linear() =
          X_Map_Camera.linear() * Eigen::AngleAxisd(roll, Vec3::UnitZ()).toRotationMatrix();
      for (const auto& sol : kin.inverse(X_ArmMap * toolForCamera(X)))
        out.push_back(Eigen::VectorXd(sol.q));
    }
    return out;
  }

  // ------------------------------------------------------------------ survey
  PlantSurvey survey(const std::string& plantId, int side, bool endAtHome) {
    if (side != 1 && side != -1)
      throw Error(ErrorCode::kInvalidArgument, kSrc, "side", "must be +1 or -1");
    const double t0 = robot.clock().now();
    setPhase("survey");
    currentPlant = plantId;
    ++st.surveys;
    PlantSurvey out;
    const Vec3 stem = stemOf(plantId);
    rebuildScene({});
    const Vec3 shoulder = X_Map_ArmBase().translation();
    const double dStem = (shoulder.head<2>() - stem.head<2>()).norm();
    // Camera about 0.45 m from the shoulder toward the plant (the look_* states' reach).
    const double dist = std::max(0.45, dStem - 0.45);
    const auto& band = world.data.spec.flowers.band;
    const double lo = band.min + 0.1, hi = band.max - 0.1;
    std::vector<Observation> obs, small;
    const int n = std::max(2, opt.surveyViewpoints);
    std::vector<Pose> cams;
    std::vector<std::vector<Eigen::VectorXd>> sols;
    for (int i = 0; i < n; ++i) {
      const double h = n == 1 ? 0.5 * (lo + hi) : lo + (hi - lo) * i / (n - 1);
      const double az = (i % 2 ? 1.0 : -1.0) * 12.0;
      const Vec3 target(stem.x(), stem.y(), h);
      // Camera at shoulder height-ish, tilted toward the target height.
      const Vec3 eyeDir = viewFrom(target, dist, az, 0.0, side).translation() - target;
      Vec3 eye = target + eyeDir;
      eye.z() = std::clamp(0.5 * (h + shoulder.z()) + 0.05, 0.5, 1.15);
      cams.push_back(lookAtOptical(eye, target));
      sols.push_back(cameraSolutions(cams.back()));
    }
    // The views' order and each view's roll and IK branch: the cheapest chain of straight joint
    // moves from the current joints through the remaining views (and home when the survey ends
    // there), re-chosen from the measured joints after every move. Goals are checked for
    // collisions lazily (the chain's next goal only; a colliding one is dropped and the chain
    // re-chosen).
    const planner::AllowedCollisions leaves = leavesOf(currentPlant), none;
    const std::optional<Eigen::VectorXd> end =
        endAtHome ? std::optional<Eigen::VectorXd>(qHome) : std::nullopt;
    const MoveCost cost = [this](const Eigen::VectorXd& x, const Eigen::VectorXd& y) {
      return moveTime(x, y);
    };
    std::vector<int> order;
    {
      std::vector<int> fwd(static_cast<std::size_t>(n)), rev;
      for (int i = 0; i < n; ++i)
        fwd[static_cast<std::size_t>(i)] = i;
      rev.assign(fwd.rbegin(), fwd.rend());
      const Eigen::VectorXd q0 = armOf(state());
      auto chainCost = [&](const std::vector<int>& ord) {
        std::vector<std::vector<Eigen::VectorXd>> stages;
        for (int i : ord)
          stages.push_back(sols[static_cast<std::size_t>(i)]);
        const std::vector<int> pick = cheapestChain(q0, stages, end, cost);
        if (pick.empty()) return std::numeric_limits<double>::infinity();
        double c = 0;
        const Eigen::VectorXd* x = &q0;
        for (std::size_t k = 0; k < pick.size(); ++k) {
          const Eigen::VectorXd* y = &stages[k][static_cast<std::size_t>(pick[k])];
          c += moveTime(*x, *y);
          x = y;
        }
        return c + (end ? moveTime(*x, *end) : 0.0);
      };
      order = chainCost(rev) < chainCost(fwd) ? rev : fwd;
    }
    for (std::size_t oi = 0; oi < order.size(); ++oi) {
      const int i = order[oi];
      const planner::RobotState s = state();
      const Eigen::VectorXd qNow = armOf(s);
      std::optional<Eigen::VectorXd> goal;
      while (!goal && !sols[static_cast<std::size_t>(i)].empty()) {
        std::vector<std::vector<Eigen::VectorXd>> stages;
        for (std::size_t k = oi; k < order.size(); ++k)
          stages.push_back(sols[static_cast<std::size_t>(order[k])]);
        std::vector<int> pick = cheapestChain(qNow, stages, end, cost);
        // Later views without any candidate left: the next view alone.
        if (pick.empty()) pick = cheapestChain(qNow, {stages.front()}, std::nullopt, cost);
        auto& cand = sols[static_cast<std::size_t>(i)];
        const std::size_t j = static_cast<std::size_t>(pick.front());
        if (inCollision(withArm(s, cand[j]), leaves))
          cand.erase(cand.begin() + static_cast<std::ptrdiff_t>(j));
        else
          goal = cand[j];
      }
      std::string why = "no_ik";
      if (goal) {
        // A goal brushing the leaves was accepted as such: the move may brush them too.
        const bool touches = inCollision(withArm(s, *goal), none);
        why = moveJointsFast(*goal, touches ? leaves : none, nullptr);
      } else {
        const Pose X = X_Map_ArmBase().inverse() * toolForCamera(cams[static_cast<std::size_t>(i)]);
        const std::string e = kin.explainNoSolution(X);
        log::debug("harvest: survey view " + std::to_string(i) + ": " +
                   (e.empty() ? std::string("every IK solution collides") : e));
      }
      if (!why.empty()) {
        // Fallback: the SRDF look state of that side (one view).
        if (oi == 0) why = moveToNamed(side > 0 ? "look_left" : "look_right", nullptr);
        if (!why.empty()) {
          out.failure = why;
          continue;
        }
      }
      auto v = capture(perception::View::kFar, nullptr);
      if (!v) {
        out.failure = "frame_dropped";
        continue;
      }
      ++out.views;
      ++st.surveyViews;
      for (std::size_t k = 0; k < v->detections.size(); ++k) {
        const auto& d = v->detections[k];
        if (d.location && d.detection.type == perception::FlowerType::kSmall &&
            v->p_Map[k].allFinite() && plantOf(v->p_Map[k]) == plantId)
          small.push_back({v->p_Map[k], false, d.detection.confidence, i});
        if (!d.location || d.detection.type == perception::FlowerType::kSmall) continue;
        ++out.detections;
        if (plantOf(v->p_Map[k]) != plantId) continue;
        obs.push_back({v->p_Map[k], false, d.detection.confidence, i});
      }
      writeOverlay(*v, nullptr, plantId + "_survey" + std::to_string(i), nullptr);
    }
    for (const auto& c : matchAcrossViews(obs, 0.06))
      out.p_Map_Candidates.push_back(c.p_Map);
    out.flowersSeen = !out.p_Map_Candidates.empty();
    if (out.views > 0) out.failure.clear();
    surveyed[plantId] = out.p_Map_Candidates;
    auto& smallOf = surveyedSmall[plantId];
    smallOf.clear();
    for (const auto& c : matchAcrossViews(small, 0.06)) {
      bool near = false;
      for (const Vec3& q : out.p_Map_Candidates)
        near = near || (q - c.p_Map).norm() < 0.06;
      if (!near) smallOf.push_back(c.p_Map);
    }
    if (endAtHome) {
      const std::string why = moveJointsFast(qHome, {}, nullptr);
      if (!why.empty() && out.failure.empty()) out.failure = "home: " + why;
    }
    st.armSeconds += robot.clock().now() - t0;
    setPhase("");
    return out;
  }

  // ------------------------------------------------------------------ harvest
  // onlyNear: null = every flower of the plant; else only those within `radius` of a point.
  std::vector<FlowerAttempt> harvest(const std::string& plantId, int side,
                                     const std::function<void(const FlowerAttempt&)>& onAttempt,
                                     const std::vector<Vec3>* onlyNear = nullptr,
                                     double radius = 0.06) {
    if (side != 1 && side != -1)
      throw Error(ErrorCode::kInvalidArgument, kSrc, "side", "must be +1 or -1");
    if (onlyNear) {
      if (!(radius > 0 && radius <= 1.0))
        throw Error(ErrorCode::kInvalidArgument, kSrc, "radius",
                    "must be in (0, 1] m, got " + std::to_string(radius));
      for (const Vec3& q : *onlyNear)
        if (!q.allFinite())
          throw Error(ErrorCode::kInvalidArgument, kSrc, "p_Map_OnlyNear",
                      "every point must be finite");
      stemOf(plantId);  // an unknown plant is an error even with nothing to do
      if (onlyNear->empty()) return {};
    }
    onlyNear_ = onlyNear;
    onlyRadius_ = radius;
    struct Reset {
      const std::vector<Vec3>*& p;
      ~Reset() { p = nullptr; }
    } reset{onlyNear_};
    const double tStart = robot.clock().now();
    setPhase("sweep");
    currentPlant = plantId;
    const Vec3 stem = stemOf(plantId);
    std::vector<FlowerAttempt> out;
    robot.gripper().open();
    robot.cutter().open();

    std::vector<Target> targets;
    auto addTarget = [&](const Vec3& p, double conf) {
      for (auto& t : targets)
        if ((t.p_Map - p).norm() < 0.06) {
          t.views += 1;
          return;
        }
      targets.push_back({"perceived/" + std::to_string(perceivedCount++), p, 1, conf, false});
    };
    if (auto it = surveyed.find(plantId); it != surveyed.end())
      for (const Vec3& p : it->second)
        addTarget(p, 0.5);
    if (targets.empty()) {
      // Not surveyed (or nothing seen from the stop): sweep the band from here, each height
      // from the first reachable viewpoint.
      const auto& band = world.data.spec.flowers.band;
      for (int i = 0; i < 3; ++i) {
        const double h = band.max - 0.15 - (band.max - band.min - 0.3) * i / 2.0;
        const Vec3 target(stem.x(), stem.y(), h);
        std::optional<Pose> cam;
        for (double d : {0.45, 0.40, 0.55, 0.35})
          for (double el : {20.0, 35.0, 5.0, 50.0}) {
            if (cam) break;
            for (double az : {0.0, 25.0, -25.0}) {
              const Pose X = viewFrom(target, d, az, el, side);
              if (cameraIk(X, leavesOf(currentPlant))) {
                cam = X;
                break;
              }
            }
          }
        if (!cam || !moveCamera(*cam, nullptr).empty()) continue;
        auto v = capture(perception::View::kFar, nullptr);
        if (!v) continue;
        for (std::size_t k = 0; k < v->detections.size(); ++k) {
          const auto& d = v->detections[k];
          if (!d.location || d.detection.type == perception::FlowerType::kSmall) continue;
          if (plantOf(v->p_Map[k]) == plantId) addTarget(v->p_Map[k], d.detection.confidence);
        }
        writeOverlay(*v, nullptr, plantId + "_sweep" + std::to_string(i), nullptr);
      }
    }
    {
      // The survey's small blooms as obstacles (spheres like the targets', never attempted).
      std::vector<Target> sceneFlowers = targets;
      if (auto it = surveyedSmall.find(plantId);
          opt.smallBloomsAsObstacles && it != surveyedSmall.end())
        for (const Vec3& p : it->second)
          sceneFlowers.push_back({"perceived/" + std::to_string(perceivedCount++), p, 1, 0, false});
      rebuildScene(sceneFlowers);
    }
    // Top to bottom: short moves between neighbours.
    std::stable_sort(targets.begin(), targets.end(),
                     [](const Target& a, const Target& b) { return a.p_Map.z() > b.p_Map.z(); });
    std::vector<Vec3> handled;  // flowers already decided (close-view positions)
    for (std::size_t ti = 0; ti < targets.size(); ++ti) {
      const Vec3 p0 = targets[ti].p_Map;
      bool dup = false;
      for (const Vec3& h : handled)
        dup = dup || (h - p0).norm() < 0.05;
      if (dup || !wanted(p0)) continue;
      FlowerAttempt a;
      a.plantId = plantId;
      a.label = plantId + "#" + std::to_string(labelCount[plantId]++);
      a.p_Map_Flower = p0;
      a.startTime = robot.clock().now();
      const std::string object = targets[ti].object;
      attemptFlower(a, p0, object, side, targets, handled);
      a.endTime = robot.clock().now();
      handled.push_back(a.p_Map_Flower);
      if (a.result.empty()) continue;  // the close view put it outside the chosen flowers
      if (a.result == "harvested")
        ++st.harvested;
      else if (a.result == "skipped")
        ++st.skipped;
      else
        ++st.failed;
      ++st.flowersSeen;
      if (onAttempt) onAttempt(a);
      out.push_back(std::move(a));
    }
    setPhase("home");
    safeStateImpl();
    setPhase("");
    const double dt = robot.clock().now() - tStart;
    st.armSeconds += dt;
    st.harvestArmSeconds += dt;
    return out;
  }

  // Close view of the flower near p (camera eta in front of it). Fills the best detection.
  struct Close {
    View view;
    int index = -1;
  };
  // The peduncle axis expected before it is seen: peduncles leave the stem (known map geometry)
  // toward the flower, rising at the world's middle elevation.
  Vec3 stemAxis(const std::string& plantId, const Vec3& p) const {
    const Vec3 stem = stemOf(plantId);
    Vec2 h = (p - stem).head<2>();
    if (h.norm() < 1e-3) h = Vec2(1, 0);
    h.normalize();
    const double e =
        0.5 *
        (world.data.spec.flowers.elevationDeg.min + world.data.spec.flowers.elevationDeg.max) *
        M_PI / 180.0;
    return Vec3(h.x() * std::cos(e), h.y() * std::cos(e), std::sin(e));
  }

  // Close views taken AT a pre-approach pose (thesis ch. 2: plan to the pre-grasp at eta, close
  // view, refine, straight approach): the tool already in the grasp orientation expected from
  // the stem's peduncle axis (tool y = -axis, approach perpendicular to it), on the approach line
  // of the expected cut point, with the flower inside the camera's field of view. The pre-grasp
  // chosen after the refinement is then a short move on the same IK branch instead of a second
  // large one. Sorted by the trapezoidal move time from the current joints; one per approach
  // direction (12 rolls about the axis).
  struct AlignedView {
    Eigen::VectorXd q;
    Vec3 z = Vec3::UnitZ();
    double cost = 0;
  };
  std::vector<AlignedView> alignedViews(const Vec3& p, const std::string& plantId) {
    std::vector<AlignedView> out;
    const planner::RobotState s = state();
    const Eigen::VectorXd qNow = armOf(s);
    const Pose X_MapArm = X_Map_ArmBase();
    const Pose X_ArmMap = X_MapArm.inverse();
    const Vec3 shoulder = X_MapArm.translation();
    const Vec3 axis = stemAxis(plantId, p);
    const Vec3 ray = (p - shoulder).normalized();
    const Vec3 cut = p + 0.02 * ray - (0.05 + opt.cutFromFlower) * axis;
    const Vec3 u = (cut - shoulder).normalized();
    const planner::AllowedCollisions allowed = leavesOf(currentPlant);
    for (int k = 0; k < 12; ++k) {
      Pose G;
      try {
        G = graspFrame(cut, axis, u, -180.0 + 30.0 * k);
      } catch (const Error&) {
        continue;
      }
      const Vec3 z = G.linear().col(2);
      if (z.dot(u) < -0.3) continue;  // toward the robot (as the grasp search)
      std::optional<Eigen::VectorXd> best;
      double bestT = std::numeric_limits<double>::infinity();
      for (double d : {opt.eta - 0.12, opt.eta - 0.06, opt.eta - 0.18}) {
        if (d < 0.12) continue;
        const Pose T = Eigen::Translation3d(-d * z) * G;
        const Vec3 pc = (T * R.X_Tool0_CameraColor).inverse() * p;
        // In view with a margin (the colour camera spans about +-26 x +-15 deg) and in depth
        // range.
        if (pc.z() < 0.2 || pc.z() > 0.5 || std::abs(pc.x()) > 0.35 * pc.z() ||
            std::abs(pc.y()) > 0.2 * pc.z())
          continue;
        for (const auto& sol : kin.inverse(X_ArmMap * T)) {
          const double t = moveTime(qNow, sol.q);
          if (t >= bestT || inCollision(withArm(s, sol.q), allowed)) continue;
          bestT = t;
          best = Eigen::VectorXd(sol.q);
        }
      }
      if (best) out.push_back({*best, z, bestT});
    }
    std::stable_sort(out.begin(), out.end(),
                     [](const AlignedView& x, const AlignedView& y) { return x.cost < y.cost; });
    // A view the straight joint edge cannot reach costs a sampled path (measured about twice
    // the straight move): the cheapest few are checked and re-ranked.
    for (std::size_t i = 0; i < out.size() && i < 6; ++i)
      if (!straightEdgeFree(s, out[i].q, allowed)) out[i].cost = 2.0 * out[i].cost + 0.5;
    std::stable_sort(out.begin(), out.end(),
                     [](const AlignedView& x, const AlignedView& y) { return x.cost < y.cost; });
    return out;
  }

  std::optional<Close> closeView(const Vec3& p, int side, int viewIndex, FlowerAttempt& a,
                                 std::string* why) {
    std::optional<Eigen::VectorXd> qAligned;
    if (opt.alignedCloseView) {
      // The viewIndex-th aligned view whose approach differs by >= 25 deg from the earlier ones.
      const auto views = alignedViews(p, a.plantId);
      std::vector<Vec3> used;
      for (const auto& v : views) {
        bool distinct = true;
        for (const Vec3& z : used)
          distinct = distinct && z.dot(v.z) < std::cos(25.0 * M_PI / 180.0);
        if (!distinct) continue;
        if (static_cast<int>(used.size()) == viewIndex) {
          qAligned = v.q;
          break;
        }
        used.push_back(v.z);
      }
      if (!qAligned) viewIndex -= static_cast<int>(used.size());
    }
    if (qAligned) {
      // Leaves brushed at the view pose were accepted when it was chosen: plan with them
      // passable at once when the goal touches them.
      const planner::AllowedCollisions none;
      const bool touches = inCollision(withArm(state(), *qAligned), none);
      *why = moveJointsFast(*qAligned, touches ? leavesOf(currentPlant) : none, &a.planningMs);
      if (!why->empty()) return std::nullopt;
      return captureClose(p, a, why);
    }
    // Viewpoints at eta from the flower, cheapest first; the viewIndex-th reachable one (so a
    // re-observation comes from another direction).
    struct Cand {
      double az, el, cost;
    };
    std::vector<Cand> cands;
    for (double el : {15.0, 30.0, 0.0, 45.0, -15.0, 60.0})
      for (double az : {0.0, 20.0, -20.0, 40.0, -40.0})
        cands.push_back({az, el, std::abs(az) + std::abs(el - 15.0)});
    std::stable_sort(cands.begin(), cands.end(),
                     [](const Cand& x, const Cand& y) { return x.cost < y.cost; });
    std::optional<Pose> cam;
    int feasible = 0;
    double lastAz = 1e9, lastEl = 1e9;
    for (const Cand& c : cands) {
      Pose X;
      try {
        X = viewFrom(p, opt.eta, c.az, c.el, side);
      } catch (const Error&) {
        continue;
      }
      if (!cameraIk(X, leavesOf(currentPlant))) continue;
      // Consecutive re-observations differ by at least 20 deg.
      if (feasible > 0 && std::abs(c.az - lastAz) + std::abs(c.el - lastEl) < 20.0) continue;
      lastAz = c.az;
      lastEl = c.el;
      if (feasible++ == viewIndex) {
        cam = X;
        break;
      }
    }
    if (!cam) {
      *why = "no_ik";
      return std::nullopt;
    }
    *why = moveCamera(*cam, &a.planningMs);
    if (!why->empty()) return std::nullopt;
    return captureClose(p, a, why);
  }

  // Captures a close view and picks the detection nearest p (within 8 cm).
  std::optional<Close> captureClose(const Vec3& p, FlowerAttempt& a, std::string* why) {
    auto v = capture(perception::View::kClose, &a.perceptionMs);
    if (!v) {
      *why = "frame_dropped";
      return std::nullopt;
    }
    Close c;
    double best = 0.08;
    for (std::size_t i = 0; i < v->detections.size(); ++i) {
      if (!v->detections[i].location) continue;
      const double d = (v->p_Map[i] - p).norm();
      if (d < best) {
        best = d;
        c.index = static_cast<int>(i);
      }
    }
    c.view = std::move(*v);
    if (c.index < 0) *why = "not_confirmed";
    return c;
  }

  // firstView > 0: a second look after the jaws missed (other viewpoints than the first's).
  void attemptFlower(FlowerAttempt& a, const Vec3& p0, const std::string& object, int side,
                     std::vector<Target>& targets, std::vector<Vec3>& handled, int firstView = 0) {
    a.result = "failed";
    Vec3 p = p0;
    std::optional<Close> cv;
    std::optional<perception::PeduncleResult> ped;
    std::string why;
    // 1. Close view at eta, re-observed from other viewpoints when the flower or its peduncle is
    //    not seen.
    for (int view = firstView; view <= firstView + opt.maxReobserve + 1; ++view) {
      setPhase("close_view");
      if (view > 0) ++st.reobservations;
      cv = closeView(p, side, view, a, &why);
      if (!cv && why == "no_ik" && opt.bloomMemory) {
        // Every close view collides with remembered blooms (or the way there): once more with
        // them out of the scene (measured: 3 ripe flowers of the default world lost as no_ik).
        const planner::ScenePtr withBlooms = scene;
        planner::ScenePtr without = scene;
        for (std::size_t i = 0; i < blooms.size(); ++i)
          if (without->findObject(bloomName(i))) without = without->withoutObject(bloomName(i));
        if (without != withBlooms) {
          log::debug("harvest: " + a.label + " close view: no pose clear of the remembered blooms");
          const std::size_t known = blooms.size();
          setScene(without);
          cv = closeView(p, side, view, a, &why);
          planner::ScenePtr back = withBlooms;  // plus the blooms this view saw first
          for (std::size_t i = known; i < blooms.size(); ++i)
            back = back->withObject(bloomObject(i));
          setScene(back);
        }
      }
      if (!cv) continue;
      // New flowers of this plant seen on the way are queued.
      for (std::size_t i = 0; i < cv->view.detections.size(); ++i) {
        const auto& d = cv->view.detections[i];
        if (static_cast<int>(i) == cv->index || !d.location ||
            d.detection.type == perception::FlowerType::kSmall)
          continue;
        const Vec3 q = cv->view.p_Map[i];
        if (plantOf(q) != a.plantId) continue;
        bool known = false;
        for (const auto& t : targets)
          known = known || (t.p_Map - q).norm() < 0.06;
        for (const auto& h : handled)
          known = known || (h - q).norm() < 0.06;
        if (!known) {
          targets.push_back({"perceived/" + std::to_string(perceivedCount++), q, 1,
                             d.detection.confidence, false});
          setScene(scene->withObject(flowerObject(targets.back())));
        }
      }
      if (cv->index < 0) continue;
      const auto& d = cv->view.detections[static_cast<std::size_t>(cv->index)];
      p = cv->view.p_Map[static_cast<std::size_t>(cv->index)];
      if (firstView == 0 && !wanted(p)) {
        // Seen closer, it is not one of the chosen flowers: neither attempted nor reported.
        a.result.clear();
        a.reason.clear();
        a.p_Map_Flower = p;
        return;
      }
      a.p_Map_Flower = p;
      a.confidence = d.detection.confidence;
      a.believedRipe = d.detection.ripe && d.detection.type != perception::FlowerType::kSmall;
      if (!a.believedRipe) {
        std::vector<perception::PeduncleResult> none;
        writeOverlay(cv->view, &none, a.label, &a);
        a.result = "skipped";
        a.reason = "not_ripe";
        return;
      }
      const auto t0 = WallClock::now();
      const cv::Mat map = perception::depthToColorMap(cv->view.frame);
      perception::PeduncleResult pr =
          perception::findPeduncle(d.detection, cv->view.frame, pedParams, &map);
      a.perceptionMs += msSince(t0);
      std::vector<perception::PeduncleResult> peds(cv->view.detections.size());
      peds[static_cast<std::size_t>(cv->index)] = pr;
      writeOverlay(cv->view, &peds, a.label + "_v" + std::to_string(view), &a);
      if (pr.found()) {
        ped = pr;
        break;
      }
      why = "peduncle_not_visible";
    }
    Vec3 axis, base;
    if (!cv || cv->index < 0 || !a.believedRipe) {
      a.reason = why.empty() || why == "peduncle_not_visible" ? "not_confirmed" : why;
      return;
    }
    const Pose X_MC = cv->view.X_Map_Color;
    if (ped) {
      axis = (X_MC.linear() * ped->axis_Camera).normalized();
      base = X_MC * ped->p_Camera_Base;
    } else if (opt.peduncleFallback) {
      // The bloom is seen and ripe but its peduncle hides behind it: the axis expected from the
      // stem.
      axis = stemAxis(a.plantId, p);
      // The perceived centre lies on the visible surface, about a bloom radius nearer the
      // camera than the centre; the base is ~0.05 m behind the centre along the axis.
      const Vec3 ray = (p - X_MC.translation()).normalized();
      base = p + 0.02 * ray - 0.05 * axis;
      log::debug("harvest: " + a.label + " peduncle not visible: axis from the stem");
    } else {
      a.reason = "not_confirmed";
      return;
    }
    const Vec3 cut = base - opt.cutFromFlower * axis;
    a.p_Map_Cut = cut;
    log::debug("harvest: " + a.label + " cut (" + std::to_string(cut.x()) + ", " +
               std::to_string(cut.y()) + ", " + std::to_string(cut.z()) + ") axis (" +
               std::to_string(axis.x()) + ", " + std::to_string(axis.y()) + ", " +
               std::to_string(axis.z()) + ") conf " + std::to_string(ped->confidence));
    const Vec3 viewDir = (cut - X_MC.translation()).normalized();

    // 2. Grasp pose (tool y along -axis, approach perpendicular to it) and the pre-grasp on the
    //    same IK branch.
    for (int grasp = 0; grasp <= opt.maxRegrasp; ++grasp) {
      if (grasp > 0) ++st.regrasps;
      ++a.attempts;
      ++st.attempted;
      // A re-grasp after a miss reaches deeper, then shallower: the jaws missed the peduncle in
      // the approach direction (the close view's depth error), nothing else changed.
      static constexpr double kRegraspDepth[] = {0.0, 0.012, -0.012};
      const double depth = opt.graspDepth + kRegraspDepth[grasp % 3];
      std::string r = graspAndCut(a, cut, axis, viewDir, object, depth, 0.08);
      // Every 8 cm straight approach blocked (a leaf-free line is rarely the issue: stems, tubs
      // and other blooms are): a pre-grasp half as far out needs half the free line.
      if (r == "approach_blocked") r = graspAndCut(a, cut, axis, viewDir, object, depth, 0.04);
      if (r.empty()) {
        a.result = "harvested";
        a.reason.clear();
        return;
      }
      a.reason = r;
      if (r != "grasp_missed") break;
    }
    // The jaws kept missing: the cut point is off. Look again from other viewpoints (a new
    // peduncle estimate) and grasp once more. (Doing the same after cut_failed measured no
    // better: the second look rarely confirms the flower.)
    if (firstView == 0 && a.reason == "grasp_missed") {
      log::debug("harvest: " + a.label + " missed: looking again from other viewpoints");
      attemptFlower(a, a.p_Map_Flower, object, side, targets, handled, opt.maxReobserve + 2);
    }
  }

  // One grasp-cut-drop cycle from a pre-grasp dPre behind the grasp. "" on success, else the
  // reason.
  std::string graspAndCut(FlowerAttempt& a, const Vec3& cut, const Vec3& axis, const Vec3& viewDir,
                          const std::string& object, double depth, double dPre) {
    const planner::RobotState s0 = state();
    const Pose X_MapArm = X_Map_ArmBase();
    const Vec3 shoulder = X_MapArm.translation();
    planner::AllowedCollisions leaves = leavesOf(a.plantId);
    planner::AllowedCollisions none;
    struct PreCand {
      Eigen::VectorXd q;
      Pose X_Grasp;
      int pass;
      double cost;
    };
    std::vector<PreCand> pres;
    bool anyIk = false;
    const Eigen::VectorXd qNow = armOf(s0);
    const Vec3 u = (cut - shoulder).normalized();
    // The target: its perceived sphere and the remembered bloom(s) where the close view saw it.
    std::vector<std::string> targetObjects = bloomsNear(a.p_Map_Flower, kBloomMerge);
    if (scene->findObject(object)) targetObjects.push_back(object);
    planner::AllowedCollisions targetOnly;
    if (!targetObjects.empty()) targetOnly = planner::graspAllowedCollisions(*scene, targetObjects);
    planner::AllowedCollisions targetLeaves = targetOnly;
    for (const auto& e : leaves.entries())
      targetLeaves.allow(e.first, e.second);
    // Pass 2: the other perceived flowers passable too (4 cm spheres about their visible
    // surface, larger than the blooms; a brushed bloom yields like a leaf).
    planner::AllowedCollisions targetLeavesFlowers = targetLeaves;
    targetLeavesFlowers.allowPrefix("*", "perceived/");
    allowBloomsBesideTheJaws(targetLeavesFlowers);
    planner::AllowedCollisions leavesFlowers = leaves;
    leavesFlowers.allowPrefix("*", "perceived/");
    allowBloomsBesideTheJaws(leavesFlowers);
    const planner::AllowedCollisions* passAllowed[] = {&targetOnly, &targetLeaves,
                                                       &targetLeavesFlowers};
    const planner::AllowedCollisions* moveAllowed[] = {&none, &leaves, &leavesFlowers};
    for (int pass = 0; pass < 3; ++pass) {
      if (pass == 2 && !pres.empty()) break;
      std::vector<PreCand> found;
      int backward = 0, noIk = 0, noBranch = 0;
      for (int k = 0; k < 12; ++k) {
        const double roll = -180.0 + 30.0 * k;
        Pose G;
        try {
          G = graspFrame(cut, axis, viewDir, roll);
        } catch (const Error&) {
          continue;
        }
        const Vec3 z = G.linear().col(2);
        if (z.dot(u) < -0.3) {  // toward the robot: the arm would reach around it
          ++backward;
          continue;
        }
        G = Eigen::Translation3d(depth * z) * G;
        const Pose P = Eigen::Translation3d(-dPre * z) * G;
        const auto gs = kin.inverse(X_MapArm.inverse() * G);
        const auto ps = kin.inverse(X_MapArm.inverse() * P);
        if (gs.empty() || ps.empty()) {
          ++noIk;
          continue;
        }
        anyIk = true;
        std::vector<Eigen::VectorXd> pre, grs;
        std::vector<bool> usable;
        for (const auto& sol : ps) {
          pre.push_back(sol.q);
          usable.push_back(!inCollision(withArm(s0, sol.q), *passAllowed[pass]));
        }
        for (const auto& sol : gs)
          grs.push_back(sol.q);
        // Every usable pre-grasp with a grasp solution on its branch (the straight approach
        // stays near it in joint space) is a candidate, ranked by the time to get there.
        bool any = false;
        for (std::size_t i = 0; i < pre.size(); ++i) {
          if (!usable[i]) continue;
          const BranchChoice b = chooseBranch({pre[i]}, {true}, grs);
          if (b.pre < 0 || b.distance > 1.0) continue;
          const Eigen::VectorXd& q = pre[i];
          bool known = false;
          for (const auto& c : pres)
            known = known || (c.q - q).norm() < 1e-3;
          for (const auto& c : found)
            known = known || (c.q - q).norm() < 1e-3;
          if (known) continue;
          any = true;
          found.push_back({q, G, pass, moveTime(q, qNow) - 0.5 * z.dot(u)});
        }
        if (!any) ++noBranch;
      }
      std::stable_sort(found.begin(), found.end(),
                       [](const PreCand& x, const PreCand& y) { return x.cost < y.cost; });
      log::debug("harvest: " + a.label + " grasp pass " + std::to_string(pass) + ": " +
                 std::to_string(found.size()) + " feasible approach directions (rejected: " +
                 std::to_string(backward) + " toward the robot, " + std::to_string(noIk) +
                 " no IK, " + std::to_string(noBranch) + " no free pre-grasp on the branch)");
      for (auto& c : found)
        pres.push_back(std::move(c));
    }
    if (pres.empty()) return anyIk ? "plan_failed" : "no_ik";
    robot.gripper().open();
    const planner::AllowedCollisions& target = targetOnly;
    // Candidates whose straight approach is blocked (stem, tub, other flowers) are dropped
    // before the arm moves: checked from the candidate's pre-grasp.
    // Among the clear ones, those whose line touches nothing come first, then those brushing
    // leaves, then those brushing other flowers (measured: the camera brushing a neighbour's
    // bloom on the approach tore it off its stem).
    {
      std::vector<std::pair<int, PreCand>> clear;
      std::string blocked;
      int clean = 0;
      for (auto& c : pres) {
        if (clean >= opt.preGraspCandidates || clear.size() >= 8) break;
        const planner::RobotState from = withArm(s0, c.q);
        int pass = 0;
        const std::string why = straightTo(c.X_Grasp, target, &a.planningMs,
                                           opt.allowLeafContactOnApproach, &from, &pass);
        if (why.empty()) {
          clean += pass == 0;
          clear.push_back({pass, std::move(c)});
        } else {
          blocked = why;
        }
      }
      std::stable_sort(clear.begin(), clear.end(),
                       [](const auto& x, const auto& y) { return x.first < y.first; });
      std::vector<PreCand> open;
      for (auto& [pass, c] : clear)
        if (static_cast<int>(open.size()) < opt.preGraspCandidates) open.push_back(std::move(c));
      log::debug("harvest: " + a.label + " " + std::to_string(open.size()) + " of " +
                 std::to_string(pres.size()) + " approach directions clear");
      if (open.empty()) return blocked;
      pres = std::move(open);
    }
    std::string r;
    Pose X_Grasp = Pose::Identity();
    const int maxReplan = opt.maxReplan;
    setPhase("pre_grasp");
    for (std::size_t i = 0; i < pres.size() && static_cast<int>(i) < opt.preGraspCandidates; ++i) {
      // One plan per candidate (plus the leaves re-plan of the last): a pocket the planner cannot
      // reach in time is better left for another approach direction than retried.
      opt.maxReplan =
          i + 1 < pres.size() && static_cast<int>(i) + 1 < opt.preGraspCandidates ? 0 : maxReplan;
      r = opt.fastPreGrasp ? moveJointsFast(pres[i].q, *moveAllowed[pres[i].pass], &a.planningMs)
                           : moveToJoints(pres[i].q, *moveAllowed[pres[i].pass], &a.planningMs);
      opt.maxReplan = maxReplan;
      if (r.empty()) {
        X_Grasp = pres[i].X_Grasp;
        break;
      }
      if (r == "timeout") return r;
    }
    if (!r.empty()) return r;
    // 3. Straight approach to the grasp.
    setPhase("approach");
    r = straightTo(X_Grasp, target, &a.planningMs, opt.allowLeafContactOnApproach);
    if (!r.empty()) return r;
    // 4. Grasp.
    setPhase("grasp");
    robot.gripper().close(opt.graspForce);
    {
      const double t0 = robot.clock().now();
      while (!robot.gripper().holdingObject() && robot.gripper().opening() > 0.002 &&
             robot.clock().now() - t0 < 1.2)
        robot.clock().sleep(0.02);
      robot.clock().sleep(0.05);
    }
    log::debug("harvest: " + a.label + " jaws at " + std::to_string(robot.gripper().opening()) +
               " m, holding " + std::to_string(robot.gripper().holdingObject()));
    if (!robot.gripper().holdingObject()) {
      setPhase("miss_retreat");
      robot.gripper().open();
      robot.clock().sleep(0.2);
      straightTo(Eigen::Translation3d(-dPre * X_Grasp.linear().col(2)) * X_Grasp, leaves, nullptr,
                 false);
      return "grasp_missed";
    }
    removeObject(object);  // in the jaws now: no longer an obstacle
    forgetBloomsNear(a.p_Map_Flower, kBloomMerge);
    // 5. Cut (retried once).
    setPhase("cut");
    bool cutOk = false;
    for (int c = 0; c <= opt.maxCutRetries && !cutOk; ++c) {
      if (c > 0) ++st.cutRetries;
      const int before = robot.cutter().cutCount();
      robot.cutter().close();
      const double t0 = robot.clock().now();
      while (robot.cutter().cutCount() == before && !robot.cutter().closed() &&
             robot.clock().now() - t0 < 1.0)
        robot.clock().sleep(0.02);
      robot.clock().sleep(0.05);
      cutOk = robot.cutter().cutCount() > before;
      robot.cutter().open();
      // A blade stopped short of its closed stop (stalled on the severed stub) reports the cut
      // only once it is opened: count again before calling the cut failed.
      robot.clock().sleep(0.02);
      cutOk = cutOk || robot.cutter().cutCount() > before;
      if (!cutOk) robot.clock().sleep(0.15);
    }
    // No cut, yet the jaws still hold the flower: it may already be off its stem (torn on the
    // approach or by the closing jaws: the blade then finds no peduncle; measured in the default
    // mission: every cut_failed flower lay on the floor at the end, released by the jaws). Back
    // out with the gentle grasp: a flower still on its stem slips out of the jaws (or tears
    // off, and is carried like a cut one); one still held after the retreat is free.
    bool freeInJaws = false;
    if (!cutOk && robot.gripper().holdingObject()) {
      setPhase("retreat");
      straightTo(Eigen::Translation3d(-dPre * X_Grasp.linear().col(2)) * X_Grasp, leaves, nullptr,
                 false);
      freeInJaws = robot.gripper().holdingObject();
      log::debug(
          "harvest: " + a.label + " cut not seen, jaws " +
          (freeInJaws ? "still holding after the retreat: carried" : "empty after the retreat"));
      cutOk = freeInJaws;
    }
    // Severed: the flower hangs on the jaws alone, squeezing harder can no longer load its stem.
    if (cutOk) {
      robot.gripper().close(opt.holdForce);
      // Let the jaws tighten before the arm moves: over a real driver (ROS) the new force
      // arrives with latency, and the 1.5 N grasp alone lets the flower slip on the retreat.
      robot.clock().sleep(0.1);
    }
    if (!cutOk) {
      setPhase("miss_retreat");
      robot.gripper().open();
      robot.clock().sleep(0.2);
      straightTo(Eigen::Translation3d(-dPre * X_Grasp.linear().col(2)) * X_Grasp, leaves, nullptr,
                 false);
      return "cut_failed";
    }
    // 6. Back out along the approach, carry to the box, release.
    setPhase("retreat");
    // Back out farther than the pre-grasp when the line is free: from 8 cm the first steps of
    // any joint move toward the box swing the blade into the plant's leaves or stem, so the
    // move could not be the straight joint edge (measured: a sampled path about twice as long).
    // (A flower found free after a failed cut is already at the pre-grasp.)
    if (!straightTo(Eigen::Translation3d(-(dPre + 0.12) * X_Grasp.linear().col(2)) * X_Grasp,
                    leaves, nullptr, false)
             .empty() &&
        !freeInJaws)
      straightTo(Eigen::Translation3d(-dPre * X_Grasp.linear().col(2)) * X_Grasp, leaves, nullptr,
                 false);

    setPhase("to_box");
    // Where the bloom rides in the jaws (tool frame): the cut point is between the jaws and the
    // bloom's centre lies beyond it along the peduncle (the visible surface seen, plus about a
    // bloom radius). The release pose keeps it, not only the jaws, over the box.
    Vec3 p_Tool_Bloom =
        X_Grasp.inverse() * (a.p_Map_Flower + 0.02 * (a.p_Map_Flower - shoulder).normalized());
    if (!p_Tool_Bloom.allFinite() || p_Tool_Bloom.norm() > 0.25) p_Tool_Bloom = Vec3(0, -0.10, 0);
    r = moveToBox(&a.planningMs, p_Tool_Bloom);
    if (!r.empty() && !toolOverBox()) {
      // Still holding it: try the drop once more after going home.
      if (moveToNamed("home", &a.planningMs).empty()) r = moveToNamed("drop", &a.planningMs);
      // A move that stopped (timed out) with the jaws over the opening still drops it in the
      // box: released there and claimed (it used to be opened later, wherever the arm was, and
      // not claimed although the box held it).
      if (!r.empty() && !toolOverBox()) return r;
    }
    // The gripper's holding flag latches while the jaws stay stalled on the object (twin and
    // hardware alike): not holding on arrival means the flower fell out in transit. Reported
    // as such, never claimed (the box does not hold it).
    const bool holding = robot.gripper().holdingObject();
    log::debug("harvest: " + a.label + " over the box, holding " + std::to_string(holding));
    setPhase("release");
    robot.gripper().open();
    if (!holding) {
      robot.clock().sleep(0.2);
      return "dropped";
    }
    {
      // Fall clear of the jaws: wide open, then a moment for the bloom to drop below them.
      const double t0 = robot.clock().now();
      while (robot.gripper().opening() < 0.03 && robot.clock().now() - t0 < 0.6)
        robot.clock().sleep(0.02);
      robot.clock().sleep(0.1);
    }
    return "";
  }

  // The jaws (tool0, measured joints) above the collection box's opening, inside its walls.
  bool toolOverBox() const {
    const Eigen::VectorXd q = armOf(state());
    const Vec3 p = (R.X_Base_ArmBase * kin.forward(robots::Joints6(q))).translation();
    const Vec3 lo = R.collectionBoxInsideMin, hi = R.collectionBoxInsideMax;
    return p.x() > lo.x() + 0.02 && p.x() < hi.x() - 0.02 && p.y() > lo.y() + 0.02 &&
           p.y() < hi.y() - 0.02 && p.z() > hi.z() && p.z() < hi.z() + 0.45;
  }

  // Rest-to-rest time of the straight joint move between two configurations (synchronized:
  // the slowest joint's trapezoid at its velocity and acceleration limits).
  double moveTime(const Eigen::VectorXd& a, const Eigen::VectorXd& b) const {
    double t = 0;
    for (int k = 0; k < 6; ++k) {
      const double d = std::abs(a[k] - b[k]), v = R.arm.limits.velocity[k],
                   acc = R.arm.limits.acceleration[k];
      t = std::max(t, d >= v * v / acc ? d / v + v / acc : 2 * std::sqrt(d / acc));
    }
    return t;
  }

  // Over the collection box, tool pointing down, wherever over its opening the arm gets soonest
  // from the current configuration: drop points spread over the opening, tool yaws, IK branches,
  // keeping both the jaws and the bloom they hold (p_Tool_Bloom, tool frame: about 10 cm to the
  // side of the jaws along the peduncle) inside the walls with a margin for the bloom's size.
  // (Only the jaws were kept inside before: at a yaw pointing the bloom outward it hung over the
  // rim and fell beside the box.) The box lies behind the shoulder where joint 1 cannot turn
  // (|q1| <= 3.05 rad): points toward the plant's side of the opening keep the arm on the branch
  // it harvests with instead of flipping over the top (the SRDF "drop" state, the fallback).
  std::string moveToBox(double* planningMs, const Vec3& p_Tool_Bloom) {
    const planner::RobotState s0 = state();
    const Eigen::VectorXd qNow = armOf(s0);
    const Vec3 lo = R.collectionBoxInsideMin, hi = R.collectionBoxInsideMax;
    const double toolMargin = 0.03, bloomMargin = 0.05;
    auto inside = [&](const Vec3& p, double m) {
      return p.x() > lo.x() + m && p.x() < hi.x() - m && p.y() > lo.y() + m && p.y() < hi.y() - m;
    };
    planner::AllowedCollisions none;
    // Every collision-free drop configuration with its move time (the SRDF state preferred
    // unless clearly slower).
    std::vector<std::pair<double, Eigen::VectorXd>> cands;
    {
      const Pose X = R.X_Base_ArmBase * kin.forward(robots::Joints6(qDrop));
      if (inside(X.translation(), toolMargin) && inside(X * p_Tool_Bloom, bloomMargin) &&
          !inCollision(withArm(s0, qDrop), none))
        cands.push_back({moveTime(qNow, qDrop) - 0.2, qDrop});
    }
    const Pose X_ArmBase = R.X_Base_ArmBase.inverse();
    int rejectedBloom = 0;
    for (int ix = 0; ix < 5; ++ix)
      for (int iy = 0; iy < 5; ++iy) {
        const double x =
            lo.x() + toolMargin + ix / 4.0 * std::max(0.0, hi.x() - lo.x() - 2 * toolMargin);
        const double y =
            lo.y() + toolMargin + iy / 4.0 * std::max(0.0, hi.y() - lo.y() - 2 * toolMargin);
        for (int k = 0; k < 12; ++k) {
          const double yaw = k * M_PI / 6;
          Pose X_BaseTool = Pose::Identity();
          X_BaseTool.linear() = Eigen::AngleAxisd(yaw, Vec3::UnitZ()).toRotationMatrix() *
                                Eigen::AngleAxisd(M_PI, Vec3::UnitX()).toRotationMatrix();
          X_BaseTool.translation() = Vec3(x, y, hi.z() + 0.18);
          if (!inside(X_BaseTool * p_Tool_Bloom, bloomMargin)) {
            ++rejectedBloom;
            continue;
          }
          for (const auto& sol : kin.inverse(X_ArmBase * X_BaseTool)) {
            if (inCollision(withArm(s0, sol.q), none)) continue;
            cands.push_back({moveTime(qNow, sol.q), Eigen::VectorXd(sol.q)});
          }
        }
      }
    log::debug("harvest: box: bloom at (" + std::to_string(p_Tool_Bloom.x()) + ", " +
               std::to_string(p_Tool_Bloom.y()) + ", " + std::to_string(p_Tool_Bloom.z()) +
               ") in the tool frame; " + std::to_string(rejectedBloom) +
               " drop poses rejected with the bloom over the rim");
    std::stable_sort(cands.begin(), cands.end(),
                     [](const auto& x, const auto& y) { return x.first < y.first; });
    // The fastest whose straight joint edge is free (a sampled path around the plant measured
    // about twice as long as the straight move); else the fastest, planned.
    // (Letting that edge brush the plant's leaves was tried and dropped: the default world's run
    // with it had 2 unripe flowers knocked into the box, plausibly by the sweep through the
    // foliage.)
    std::optional<Eigen::VectorXd> best;
    std::size_t checked = 0;
    std::string hit;
    for (; checked < cands.size() && checked < 24 && !best; ++checked)
      if (straightEdgeFree(s0, cands[checked].second, none, checked == 0 ? &hit : nullptr))
        best = cands[checked].second;
    log::debug("harvest: box: " + std::to_string(cands.size()) + " drop configurations, " +
               (best ? "straight edge free at rank " + std::to_string(checked)
                     : std::string("no straight edge free (fastest: ") + hit + ")"));
    if (!best && opt.viaMoves) {
      // Two straight moves through a via when that is faster than a sampled path would be.
      if (auto v = viaMove(s0, cands, none, 250)) {
        const double t0 = robot.clock().now();
        moveKind = "via";
        if (moveToJoints(v->first, {}, planningMs).empty() &&
            (moveKind = "via", moveToJoints(cands[v->second].second, {}, planningMs).empty())) {
          log::debug("harvest: box reached through a via in " +
                     std::to_string(robot.clock().now() - t0) + " s");
          return "";
        }
        moveKind.clear();  // (a leg's plan failed: nothing executed with that tag)
      }
    }
    if (!best && !cands.empty()) best = cands.front().second;
    if (best) {
      const std::string r = moveToJoints(*best, {}, planningMs);
      if (r.empty()) return r;
    }
    return moveToNamed("drop", planningMs);
  }

  void safeStateImpl() {
    robot.gripper().open();
    robot.cutter().open();
    std::string r;
    if (forcedSafeLeft > 0) {
      --forcedSafeLeft;
      r = "plan_timeout (forced)";
    } else if (opt.fastHome) {
      // The straight joint edge, else two straight moves through a via, else a sampled plan.
      r = moveJointsFast(qHome, {}, nullptr);
    } else {
      r = moveToNamed("home", nullptr);
    }
    if (!r.empty()) {
      if (const int moves = retraceHome(); moves >= 0) {
        ++st.homeRetraces;
        log::warn("harvest: safe state: planning home failed (" + r + "); backed out along " +
                  std::to_string(moves) + " of the arm's moves, then home");
      } else {
        log::warn("harvest: safe state: planning home failed (" + r +
                  ") and the moves since home cannot be retraced: the arm is not stowed");
      }
    }
    robot.clock().sleep(0.1);
  }
};

Harvester::Harvester(RobotInterface& robot, const robots::RobotDescription& description,
                     const worlds::LoadedWorld& world, HarvestOptions options,
                     std::function<Pose2D()> basePose)
    : impl_(std::make_unique<Impl>(robot, description, world, std::move(options),
                                   std::move(basePose))) {}
Harvester::~Harvester() = default;

PlantSurvey Harvester::survey(const std::string& plantId, int side, bool endAtHome) {
  return impl_->survey(plantId, side, endAtHome);
}
std::vector<FlowerAttempt> Harvester::harvest(
    const std::string& plantId, int side,
    const std::function<void(const FlowerAttempt&)>& onAttempt) {
  return impl_->harvest(plantId, side, onAttempt);
}
std::vector<FlowerAttempt> Harvester::harvest(
    const std::string& plantId, int side,
    const std::function<void(const FlowerAttempt&)>& onAttempt,
    const std::vector<Vec3>& p_Map_OnlyNear, double radius) {
  return impl_->harvest(plantId, side, onAttempt, &p_Map_OnlyNear, radius);
}
void Harvester::safeState() {
  const double t0 = impl_->robot.clock().now();
  impl_->currentPlant.clear();
  impl_->setPhase("home");
  impl_->safeStateImpl();
  impl_->setPhase("");
  impl_->st.armSeconds += impl_->robot.clock().now() - t0;
}
HarvestStats Harvester::stats() const {
  return impl_->st;
}
std::vector<Vec3> Harvester::rememberedBlooms() const {
  std::vector<Vec3> out;
  for (const auto& b : impl_->blooms)
    if (!b.gone) out.push_back(b.p);
  return out;
}

}  // namespace fiore::coordinator
