// The method implementations. State model: the robot description is loaded once; the world and
// its collision scene live in an immutable Snapshot that requests hold by shared_ptr, so a
// world.load or scene.* call swaps in a new snapshot while running requests finish on the old
// one. Each worker thread keeps its own collision workspaces (thread_local cache below).
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <deque>
#include <filesystem>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"
#include "perception/pipeline.hpp"
#include "planner/arm/arm_planner.hpp"
#include "planner/arm/closed_form_ik.hpp"
#include "planner/base/stops.hpp"
#include "planner/base/voronoi_roadmap.hpp"
#include "planner/collision/checker.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "robots/robot_description.hpp"
#include "server/detail/params.hpp"
#include "server/detail/service_core.hpp"
#include "server/mission_control.hpp"
#include "worlds/reach.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::server {
namespace detail {

using rpc::json;
using rpc::RpcError;

void CallContext::checkpoint() const {
  if (cancelled && cancelled->load(std::memory_order_relaxed))
    throw RpcError(rpc::kCancelled, "request cancelled");
  if (Clock::now() > deadline)
    throw rpc::RpcError(rpc::kTimedOut, "deadline exceeded",
                        json{{"moveit_error_code", {{"val", -6}, {"name", "TIMED_OUT"}}}});
}

double CallContext::remainingSeconds() const {
  if (deadline == Clock::time_point::max()) return 1e9;
  return std::chrono::duration<double>(deadline - Clock::now()).count();
}

namespace {

constexpr int kMoveItFailure = 99999;  // moveit_msgs FAILURE: a precondition not met

RpcError noWorld() {
  return rpc::domainError(kMoveItFailure, "FAILURE", "no world loaded: call world.load first");
}

// fiore::Error from a module -> the JSON-RPC error the client sees.
RpcError translate(const fiore::Error& e, const std::string& fieldPrefix = "") {
  std::string where = e.element();
  if (!fieldPrefix.empty()) where = where.empty() ? fieldPrefix : fieldPrefix + "." + where;
  const std::string msg = (where.empty() ? "" : where + ": ") + e.reason();
  json data{{"fiore_error", std::string(toString(e.code()))}};
  if (!where.empty()) data["field"] = where;
  switch (e.code()) {
    case ErrorCode::kNoSolution: return rpc::domainError(-1, "PLANNING_FAILED", msg, data);
    case ErrorCode::kInternal: return RpcError(rpc::kInternalError, "internal error: " + msg, data);
    default: return RpcError(rpc::kInvalidParams, msg, data);
  }
}

json poseJson(const Pose& X) {
  const Quat q(X.linear());
  const auto a = xyzwFromQuat(q.normalized());
  return {{"position", {X.translation().x(), X.translation().y(), X.translation().z()}},
          {"orientation", {a[0], a[1], a[2], a[3]}}};
}

json vecJson(const Eigen::VectorXd& v) {
  json a = json::array();
  for (int i = 0; i < v.size(); ++i)
    a.push_back(v[i]);
  return a;
}

double yawOf(const Pose& X) {
  return std::atan2(X.linear()(1, 0), X.linear()(0, 0));
}

json missionStatusJson(const MissionStatus& s) {
  json out{{"id", s.id},
           {"state", s.state},
           {"phase", s.phase},
           {"finished", s.finished},
           {"cancel_requested", s.cancelRequested},
           {"plants", {{"done", s.plantsDone}, {"total", s.plantsTotal}}},
           {"stops", {{"done", s.stopsDone}, {"total", s.stopsTotal}}},
           {"harvested", s.harvested},
           {"attempted", s.attempted},
           {"failed", s.failed},
           {"sim_time", s.simTime},
           {"wall_time", s.wallTime},
           {"battery", s.battery},
           {"out_dir", s.outDir}};
  if (s.finished && s.state != "failed") {
    out["result"] = {{"status", s.resultStatus},        {"at_dock", s.atDock},
                     {"stops_visited", s.stopsVisited}, {"stops_skipped", s.stopsSkipped},
                     {"harvested", s.harvested},        {"attempted", s.attempted},
                     {"sim_seconds", s.simTime},        {"wall_seconds", s.wallTime},
                     {"report_json", s.reportJsonPath}, {"report_text", s.reportTextPath}};
  }
  if (!s.error.empty()) out["error"] = s.error;
  return out;
}

RpcError noMissionControl(const std::string& method) {
  return rpc::domainError(kMoveItFailure, "FAILURE",
                          method +
                              ": this server runs no missions (it was built without a robot "
                              "backend; `fiore serve` provides one)",
                          json{{"reason", "no_mission_control"}});
}

RpcError unknownMission(const std::string& id) {
  if (id.empty())
    return rpc::domainError(kMoveItFailure, "FAILURE", "no mission has been started on this server",
                            json{{"reason", "no_mission"}});
  return RpcError(rpc::kInvalidParams, "params.id: no mission '" + id + "' on this server",
                  json{{"field", "params.id"}});
}

}  // namespace

// ---- state ------------------------------------------------------------------------------------

struct Snapshot {
  std::shared_ptr<const worlds::LoadedWorld> world;  // null until world.load
  std::string source = "none";
  planner::ScenePtr scene;

  // Built on first use, shared by every request on this snapshot.
  mutable std::mutex lazy;
  mutable std::map<std::string, planner::CheckerPtr> checkers;
  mutable std::shared_ptr<const planner::VoronoiRoadmap> roadmap;
  mutable std::shared_ptr<const std::vector<planner::PlantStop>> stops;

  planner::CheckerPtr checker(const std::string& backend) const {
    std::lock_guard lock(lazy);
    auto& c = checkers[backend];
    if (!c) {
      if (backend == "fcl")
        c = planner::makeFclChecker(scene);
      else if (backend == "bullet")
        c = planner::makeBulletChecker(scene);
      else
        c = planner::makeSphereChecker(scene);
    }
    return c;
  }
  std::shared_ptr<const planner::VoronoiRoadmap> baseRoadmap() const {
    if (!world) throw noWorld();
    std::lock_guard lock(lazy);
    if (!roadmap) roadmap = std::make_shared<planner::VoronoiRoadmap>(world->data.floorMap);
    return roadmap;
  }
};

struct ServiceCore::State {
  std::shared_ptr<const robots::RobotDescription> robot;
  std::shared_ptr<const Model> model;
  robots::ArmKinematics kin;

  std::mutex mutex;  // guards snapshot and robotState (both small to copy)
  std::shared_ptr<const Snapshot> snapshot;
  planner::RobotState robotState;
  std::mutex writer;  // serializes world.load / scene.* (each builds a new snapshot)

  std::shared_ptr<const Snapshot> current() {
    std::lock_guard lock(mutex);
    return snapshot;
  }
  planner::RobotState currentRobot() {
    std::lock_guard lock(mutex);
    return robotState;
  }
  void publish(std::shared_ptr<const Snapshot> s) {
    std::lock_guard lock(mutex);
    snapshot = std::move(s);
  }
};

namespace {

// Workspaces are per thread: each worker owns one per backend in use. Entries keep their
// checker alive; the least recently created one goes when a fourth backend/scene appears.
struct WorkspaceEntry {
  planner::CheckerPtr checker;
  std::unique_ptr<planner::CollisionWorkspace> workspace;
};
thread_local std::deque<WorkspaceEntry> tlsWorkspaces;

planner::CollisionWorkspace& workspaceFor(const planner::CheckerPtr& checker) {
  for (auto& e : tlsWorkspaces) {
    if (e.checker == checker) return *e.workspace;
  }
  if (tlsWorkspaces.size() >= 3) tlsWorkspaces.pop_front();
  tlsWorkspaces.push_back({checker, checker->makeWorkspace()});
  return *tlsWorkspaces.back().workspace;
}

// Applies a state override onto `s`, naming the offending field on any problem.
void applyState(const Model& M, const StateDecoded& d, planner::RobotState& s) {
  if (d.base) s.X_MapBase = *d.base;
  if (!d.joints) return;
  for (std::size_t i = 0; i < d.joints->names.size(); ++i) {
    const std::string& name = d.joints->names[i];
    const std::string path = d.joints->path + "." + name;
    const auto j = M.findJoint(name);
    if (!j) {
      throw RpcError(rpc::kInvalidParams, path + ": unknown joint of robot '" + M.name + "'",
                     json{{"field", path}});
    }
    const Joint& joint = M.joints[static_cast<std::size_t>(*j)];
    if (joint.qIndex < 0) {
      throw RpcError(rpc::kInvalidParams, path + ": not a movable joint (fixed or mimic)",
                     json{{"field", path}});
    }
    const double v = d.joints->values[i];
    if (joint.limits.hasPosition &&
        (v < joint.limits.lower - 1e-9 || v > joint.limits.upper + 1e-9)) {
      throw RpcError(rpc::kInvalidParams,
                     path + ": " + std::to_string(v) + " outside the joint limits [" +
                         std::to_string(joint.limits.lower) + ", " +
                         std::to_string(joint.limits.upper) + "]",
                     json{{"field", path}});
    }
    s.q[joint.qIndex] = v;
  }
}

json stateJson(const Model& M, const planner::RobotState& s) {
  json joints = json::object();
  for (int i = 0; i < M.nq(); ++i)
    joints[M.joints[static_cast<std::size_t>(M.movableJoints()[static_cast<std::size_t>(i)])]
               .name] = s.q[i];
  json base = poseJson(s.X_MapBase);
  base["x"] = s.X_MapBase.translation().x();
  base["y"] = s.X_MapBase.translation().y();
  base["yaw"] = yawOf(s.X_MapBase);
  return {{"base", base}, {"joints", joints}};
}

// AllowedCollisions from the request, every name checked against the scene.
planner::AllowedCollisions buildAllowed(const planner::CollisionScene& scene,
                                        const AllowedDecoded& a, bool ground,
                                        const std::string& path) {
  planner::AllowedCollisions out =
      ground ? planner::groundContacts(scene) : planner::AllowedCollisions{};
  auto known = [&](const std::string& n) {
    return n == "*" || scene.findRobotLink(n).has_value() || scene.findObject(n).has_value();
  };
  for (std::size_t i = 0; i < a.pairs.size(); ++i) {
    for (int k = 0; k < 2; ++k) {
      const std::string& n = k == 0 ? a.pairs[i].first : a.pairs[i].second;
      if (!known(n)) {
        const std::string f = path + "[" + std::to_string(i) + "][" + std::to_string(k) + "]";
        throw RpcError(rpc::kInvalidParams, f + ": unknown robot link or scene object '" + n + "'",
                       json{{"field", f}});
      }
    }
    out.allow(a.pairs[i].first, a.pairs[i].second);
  }
  for (std::size_t i = 0; i < a.prefixes.size(); ++i) {
    if (!scene.findRobotLink(a.prefixes[i].first) && a.prefixes[i].first != "*") {
      const std::string f = path + ".prefixes[" + std::to_string(i) + "][0]";
      throw RpcError(rpc::kInvalidParams, f + ": unknown robot link '" + a.prefixes[i].first + "'",
                     json{{"field", f}});
    }
    out.allowPrefix(a.prefixes[i].first, a.prefixes[i].second);
  }
  return out;
}

}  // namespace

// ---- core -------------------------------------------------------------------------------------

ServiceCore::ServiceCore(ServiceOptions options) : options_(std::move(options)) {
  state_ = std::make_unique<State>();
  auto robot = std::make_shared<robots::RobotDescription>(robots::loadRobotDescription(
      options_.robotDirectory.empty() ? robots::defaultRobotDirectory() : options_.robotDirectory));
  state_->robot = robot;
  state_->model = std::make_shared<Model>(robot->model);
  state_->kin = robots::ArmKinematics(robot->arm);
  auto snap = std::make_shared<Snapshot>();
  snap->scene = planner::CollisionScene::create(state_->model, robot->srdf, {});
  state_->robotState = snap->scene->defaultState();
  state_->snapshot = snap;
  registerBuiltins();
  if (options_.loadDefaultWorld) dispatch("world.load", json::object(), CallContext{});
}

ServiceCore::~ServiceCore() = default;

void ServiceCore::registerMethod(std::string name, Handler handler) {
  methods_[std::move(name)] = std::move(handler);
}

std::vector<std::string> ServiceCore::methods() const {
  std::vector<std::string> out;
  for (const auto& [name, _] : methods_)
    out.push_back(name);
  return out;
}

bool ServiceCore::worldLoaded() const {
  return state_->current()->world != nullptr;
}

std::optional<double> ServiceCore::deadlineHint(const std::string& method,
                                                const json& params) const {
  if (method != "plan.arm" || !params.is_object()) return std::nullopt;
  double t = 1.0;
  if (const auto it = params.find("allowed_planning_time"); it != params.end() && it->is_number())
    t = it->get<double>();
  if (!std::isfinite(t) || t <= 0) return std::nullopt;  // the decoder reports it
  // allowed_planning_time covers all attempts (MoveIt); validation, IK and the time
  // parametrization get two more seconds.
  return std::min(t, options_.maxPlanningTime) + 2.0;
}

json ServiceCore::dispatch(const std::string& method, const json& params, const CallContext& ctx) {
  const auto it = methods_.find(method);
  if (it == methods_.end())
    throw RpcError(rpc::kMethodNotFound, "method not found: '" + method + "'");
  try {
    return it->second(params, ctx);
  } catch (const RpcError&) {
    throw;
  } catch (const fiore::Error& e) {
    throw translate(e);
  } catch (const json::exception& e) {
    throw RpcError(rpc::kInternalError, std::string("internal error: ") + e.what());
  } catch (const cv::Exception& e) {
    throw RpcError(rpc::kInvalidParams,
                   std::string("image processing rejected the input: ") + e.err);
  } catch (const std::bad_alloc&) {
    throw RpcError(rpc::kInternalError, "internal error: out of memory");
  } catch (const std::exception& e) {
    throw RpcError(rpc::kInternalError, std::string("internal error: ") + e.what());
  }
}

void ServiceCore::registerBuiltins() {
  State& S = *state_;

  // -- world ------------------------------------------------------------------------------------
  registerMethod("world.load", [&S](const json& params, const CallContext& ctx) {
    const WorldLoadParams p = decodeWorldLoad(params);
    std::lock_guard writer(S.writer);
    auto world = std::make_shared<worlds::LoadedWorld>();
    std::string source;
    if (p.kind == WorldLoadParams::Kind::kDirectory) {
      if (!std::filesystem::is_directory(p.directory))
        throw RpcError(rpc::kInvalidParams, "params.dir: not a directory: '" + p.directory + "'",
                       json{{"field", "params.dir"}});
      try {
        *world = worlds::loadWorld(p.directory);
      } catch (const fiore::Error& e) {
        throw translate(e, "params.dir");
      }
      source = "dir:" + p.directory;
    } else {
      worlds::GreenhouseSpec spec;
      try {
        spec = p.kind == WorldLoadParams::Kind::kSpec
                   ? worlds::parseSpecText(p.specText, "params.spec")
                   : worlds::defaultSpec();
      } catch (const fiore::Error& e) {
        throw translate(e, "params.spec");
      }
      if (p.seed) spec.seed = *p.seed;
      ctx.checkpoint();
      const auto generated = worlds::generateWorld(spec);
      // loadWorld reads files (URDFs, meshes): write them to a private scratch directory.
      static std::atomic<int> counter{0};
      const auto dir =
          std::filesystem::temp_directory_path() /
          ("fiore_server_world_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
      try {
        worlds::writeWorld(generated, dir.string());
        *world = worlds::loadWorld(dir.string());
      } catch (...) {
        std::error_code ec;
        std::filesystem::remove_all(dir, ec);
        throw;
      }
      std::error_code ec;
      std::filesystem::remove_all(dir, ec);
      source = p.kind == WorldLoadParams::Kind::kSpec ? "spec" : "default";
    }
    ctx.checkpoint();
    auto snap = std::make_shared<Snapshot>();
    snap->world = world;
    snap->source = source;
    snap->scene = planner::CollisionScene::create(
        S.model, S.robot->srdf, planner::CollisionScene::objectsFromWorld(*world));
    S.publish(snap);
    {
      // The robot starts docked in a new world (joints kept).
      std::lock_guard lock(S.mutex);
      S.robotState.X_MapBase = world->data.floorMap.X_MapDock;
    }
    const auto summary = worlds::summarize(world->data);
    return json{{"source", source},         {"name", world->data.name},
                {"seed", world->data.seed}, {"objects", snap->scene->objects().size()},
                {"plants", summary.plants}, {"flowers", summary.flowers},
                {"ripe", summary.ripe}};
  });

  registerMethod("world.describe", [&S](const json& params, const CallContext&) {
    const WorldDescribeParams p = decodeWorldDescribe(params);
    const auto snap = S.current();
    json out{{"loaded", snap->world != nullptr},
             {"source", snap->source},
             {"scene_version", snap->scene->version()},
             {"scene_objects", snap->scene->objects().size()}};
    if (p.objects) {
      json names = json::array();
      for (const auto& o : snap->scene->objects())
        names.push_back(o.name);
      out["object_names"] = names;
    }
    if (!snap->world) {
      if (p.flowers || p.plants) throw noWorld();
      return out;
    }
    const auto& data = snap->world->data;
    out["summary"] = json::parse(worlds::summaryJson(worlds::summarize(data)));
    if (p.plants) {
      json plants = json::array();
      for (const auto& pl : data.truth.plants) {
        plants.push_back({{"id", pl.id},
                          {"bed", pl.bed},
                          {"base", {pl.base.x(), pl.base.y(), pl.base.z()}},
                          {"height", pl.height},
                          {"flowers", pl.flowerIds}});
      }
      out["plants"] = plants;
    }
    if (p.flowers) {
      const auto reach = worlds::flowerReach(data);
      json flowers = json::array();
      for (std::size_t i = 0; i < data.truth.flowers.size(); ++i) {
        const auto& f = data.truth.flowers[i];
        json fj{{"id", f.id},
                {"plant_id", f.plantId},
                {"type", worlds::toString(f.type)},
                {"ripe", f.ripe},
                {"aisle", f.aisle},
                {"center", {f.center.x(), f.center.y(), f.center.z()}},
                {"cut_point", {f.cutPoint.x(), f.cutPoint.y(), f.cutPoint.z()}},
                {"peduncle_axis", {f.peduncleAxis.x(), f.peduncleAxis.y(), f.peduncleAxis.z()}}};
        for (const auto& r : reach) {
          if (r.flowerId != f.id) continue;
          fj["reachable_after_approach"] = r.reachableAfterApproach;
          fj["approach_base"] = {r.approachBase.x(), r.approachBase.y()};
        }
        flowers.push_back(fj);
      }
      out["flowers"] = flowers;
    }
    return out;
  });

  // -- robot state --------------------------------------------------------------------------------
  registerMethod("robot.set_state", [&S](const json& params, const CallContext&) {
    const StateDecoded d = decodeSetState(params);
    std::lock_guard lock(S.mutex);
    planner::RobotState s = S.robotState;
    applyState(*S.model, d, s);
    S.robotState = s;
    return stateJson(*S.model, s);
  });
  registerMethod("robot.get_state", [&S](const json& params, const CallContext&) {
    decodeNoParams(params);
    return stateJson(*S.model, S.currentRobot());
  });

  // -- scene
  // ----------------------------------------------------------------------------------------
  auto swapScene = [&S](const std::function<planner::ScenePtr(const planner::CollisionScene&)>& f) {
    std::lock_guard writer(S.writer);
    const auto old = S.current();
    auto snap = std::make_shared<Snapshot>();
    snap->world = old->world;
    snap->source = old->source;
    snap->scene = f(*old->scene);
    S.publish(snap);
    return json{{"scene_version", snap->scene->version()},
                {"scene_objects", snap->scene->objects().size()}};
  };
  registerMethod("scene.add_object", [swapScene](const json& params, const CallContext&) {
    AddObjectParams p = decodeAddObject(params);
    return swapScene([&](const planner::CollisionScene& scene) {
      if (scene.findObject(p.name))
        throw RpcError(rpc::kInvalidParams,
                       "params.name: an object named '" + p.name + "' is already in the scene",
                       json{{"field", "params.name"}});
      planner::SceneObject o;
      o.name = p.name;
      o.geometries = p.shapes;
      o.X_MapObject = p.pose;
      return scene.withObject(std::move(o));
    });
  });
  auto requireObject = [](const planner::CollisionScene& scene, const std::string& name) {
    if (!scene.findObject(name))
      throw RpcError(rpc::kInvalidParams,
                     "params.name: no object named '" + name + "' in the scene",
                     json{{"field", "params.name"}});
  };
  registerMethod("scene.move_object",
                 [swapScene, requireObject](const json& params, const CallContext&) {
                   const MoveObjectParams p = decodeMoveObject(params);
                   return swapScene([&](const planner::CollisionScene& scene) {
                     requireObject(scene, p.name);
                     return scene.withObjectPose(p.name, p.pose);
                   });
                 });
  registerMethod("scene.remove_object",
                 [swapScene, requireObject](const json& params, const CallContext&) {
                   const std::string name = decodeRemoveObject(params);
                   return swapScene([&](const planner::CollisionScene& scene) {
                     requireObject(scene, name);
                     return scene.withoutObject(name);
                   });
                 });

  // -- kinematics
  // -----------------------------------------------------------------------------------
  registerMethod("kin.fk", [&S](const json& params, const CallContext&) {
    const FkParams p = decodeFk(params);
    robots::Joints6 q;
    for (int i = 0; i < 6; ++i)
      q[i] = p.q[static_cast<std::size_t>(i)];
    const Pose X = S.kin.forward(q);
    const planner::RobotState rs = S.currentRobot();
    json out{{"frame", "arm_base_link"}, {"pose", poseJson(X)}};
    out["pose_map"] = poseJson(rs.X_MapBase * S.robot->X_Base_ArmBase * X);
    out["within_limits"] = S.kin.withinLimits(q);
    return out;
  });
  registerMethod("kin.ik", [&S](const json& params, const CallContext&) {
    const IkParams p = decodeIk(params);
    robots::IkQuery query;
    query.filterLimits = !p.ignoreLimits;
    if (p.seed) {
      robots::Joints6 s;
      for (int i = 0; i < 6; ++i)
        s[i] = (*p.seed)[static_cast<std::size_t>(i)];
      query.seed = s;
    }
    const auto sols = S.kin.inverse(p.pose, query);
    if (sols.empty())
      throw rpc::domainError(-31, "NO_IK_SOLUTION", S.kin.explainNoSolution(p.pose, query));
    json out = json::array();
    for (const auto& s : sols) {
      out.push_back({{"joints", vecJson(s.q)},
                     {"shoulder_front", s.shoulderFront},
                     {"elbow_up", s.elbowUp},
                     {"wrist_flip", s.wristFlip}});
    }
    return json{
        {"frame", "arm_base_link"}, {"joint_names", S.robot->armJointNames}, {"solutions", out}};
  });

  // -- collision
  // ------------------------------------------------------------------------------------
  registerMethod("collision.check", [&S, this](const json& params, const CallContext& ctx) {
    const CollisionCheckParams p = decodeCollisionCheck(params, options_.maxCollisionStates);
    const auto snap = S.current();
    const planner::CollisionScene& scene = *snap->scene;
    const planner::RobotState base = S.currentRobot();
    std::vector<planner::RobotState> states(p.states.size(), base);
    for (std::size_t i = 0; i < p.states.size(); ++i) {
      applyState(scene.robot(), p.states[i], states[i]);
      scene.validate(states[i], p.states[i].path);
    }
    const auto allowed =
        buildAllowed(scene, p.allowed, p.groundContacts, "params.allowed_collisions");
    const planner::AllowedMatrix acm(scene, allowed);
    planner::QueryOptions q;
    q.allowed = &acm;
    const auto checker = snap->checker(p.backend);
    auto& ws = workspaceFor(checker);
    json results = json::array();
    std::vector<planner::CollisionPair> pairs;
    int colliding = 0;
    for (std::size_t i = 0; i < states.size(); ++i) {
      if (i % 64 == 0) ctx.checkpoint();
      const bool hit = ws.inCollision(states[i], q);
      colliding += hit;
      json r{{"in_collision", hit}};
      if (p.contacts && hit) {
        ws.collidingPairs(states[i], pairs, q);
        json pj = json::array();
        for (const auto& pr : pairs)
          pj.push_back(planner::describe(scene, pr));
        r["contacts"] = pj;
      }
      if (p.distance) {
        try {
          r["distance"] = ws.minDistance(states[i], q);
        } catch (const fiore::Error& e) {
          throw RpcError(rpc::kInvalidParams,
                         "params.distance: backend '" + p.backend + "' cannot: " + e.reason(),
                         json{{"field", "params.distance"}});
        }
      }
      results.push_back(std::move(r));
    }
    return json{{"backend", p.backend}, {"colliding", colliding}, {"results", results}};
  });

  // -- arm planning
  // ---------------------------------------------------------------------------------
  registerMethod("plan.arm", [&S, this](const json& params, const CallContext& ctx) {
    const PlanArmParams p = decodePlanArm(params, options_.maxPlanningTime);
    const auto snap = S.current();
    const planner::CollisionScene& scene = *snap->scene;
    const Model& M = scene.robot();
    planner::MotionPlanRequest req;
    req.start_state = S.currentRobot();
    applyState(M, p.start, req.start_state);
    scene.validate(req.start_state, p.start.path);
    req.group_name = p.group;
    if (!scene.srdf().findGroup(p.group))
      throw rpc::domainError(-15, "INVALID_GROUP_NAME",
                             "params.group_name: no planning group '" + p.group + "' in the SRDF",
                             json{{"field", "params.group_name"}});
    const auto groupJoints = groupJointIndices(M, scene.srdf(), p.group);
    switch (p.goalKind) {
      case PlanArmParams::GoalKind::kJoints: {
        req.goal.kind = planner::PlanGoal::Kind::kJoints;
        const JointValues& jv = p.goalJoints;
        if (!jv.byName()) {
          if (jv.values.size() != groupJoints.size()) {
            std::string names;
            for (int j : groupJoints)
              names += (names.empty() ? "" : ", ") + M.joints[static_cast<std::size_t>(j)].name;
            throw RpcError(rpc::kInvalidParams,
                           jv.path + ": expected " + std::to_string(groupJoints.size()) +
                               " values for group '" + p.group + "' (" + names + "), got " +
                               std::to_string(jv.values.size()),
                           json{{"field", jv.path}});
          }
          for (std::size_t i = 0; i < groupJoints.size(); ++i)
            req.goal.joints[M.joints[static_cast<std::size_t>(groupJoints[i])].name] = jv.values[i];
        } else {
          for (std::size_t i = 0; i < jv.names.size(); ++i) {
            const auto j = M.findJoint(jv.names[i]);
            const std::string f = jv.path + "." + jv.names[i];
            if (!j) throw RpcError(rpc::kInvalidParams, f + ": unknown joint", json{{"field", f}});
            if (std::find(groupJoints.begin(), groupJoints.end(), *j) == groupJoints.end())
              throw RpcError(rpc::kInvalidParams, f + ": not a joint of group '" + p.group + "'",
                             json{{"field", f}});
            req.goal.joints[jv.names[i]] = jv.values[i];
          }
          if (req.goal.joints.size() != groupJoints.size()) {
            for (int j : groupJoints) {
              const auto& n = M.joints[static_cast<std::size_t>(j)].name;
              if (!req.goal.joints.count(n))
                throw RpcError(rpc::kInvalidParams, jv.path + ": missing joint '" + n + "'",
                               json{{"field", jv.path}});
            }
          }
        }
        break;
      }
      case PlanArmParams::GoalKind::kNamedState:
        req.goal.kind = planner::PlanGoal::Kind::kNamedState;
        req.goal.namedState = p.namedState;
        if (!scene.srdf().findState(p.namedState, p.group))
          throw RpcError(rpc::kInvalidParams,
                         "params.goal.named_state: no state '" + p.namedState + "' for group '" +
                             p.group + "'",
                         json{{"field", "params.goal.named_state"}});
        break;
      case PlanArmParams::GoalKind::kPose:
        req.goal.kind = planner::PlanGoal::Kind::kToolPose;
        req.goal.X_MapTip = p.goalPose;
        break;
    }
    req.goal.positionTolerance = p.positionTolerance;
    req.goal.orientationTolerance = p.orientationTolerance;
    req.planner_id = p.plannerId;
    const auto ids = planner::ArmPlanner::plannerIds();
    if (std::find(ids.begin(), ids.end(), p.plannerId) == ids.end()) {
      std::string list;
      for (const auto& id : ids)
        list += (list.empty() ? "" : ", ") + id;
      throw RpcError(
          rpc::kInvalidParams,
          "params.planner_id: unknown planner '" + p.plannerId + "' (known: " + list + ")",
          json{{"field", "params.planner_id"}});
    }
    // A cancel request stops OMPL within a fraction of a millisecond; the deadline also bounds
    // the planning time so a plan never outlives its request.
    req.cancel_flag = ctx.cancelled;
    const double left = ctx.remainingSeconds() - 0.2;
    if (left <= 0) ctx.checkpoint();
    req.allowed_planning_time = std::max(1e-3, std::min(p.allowedPlanningTime, left));
    req.num_planning_attempts = p.attempts;
    req.max_velocity_scaling_factor = p.velocityScaling;
    req.max_acceleration_scaling_factor = p.accelerationScaling;
    req.allowed = buildAllowed(scene, p.allowed, p.groundContacts, "params.allowed_collisions");
    const auto checker = snap->checker(p.backend);
    const planner::ArmPlanner planner(checker, {}, planner::closedFormIk(S.kin));
    const auto res = planner.plan(req, workspaceFor(checker));
    ctx.checkpoint();
    if (res.error_code != planner::PlanErrorCode::kSuccess) {
      throw rpc::domainError(
          static_cast<int>(res.error_code), planner::toString(res.error_code), res.message,
          json{{"planning_time", res.planning_time}, {"goal_states", res.goal_states}});
    }
    json out{{"error_code", {{"val", 1}, {"name", "SUCCESS"}}},
             {"planning_time", res.planning_time},
             {"path_length", res.path_length},
             {"goal_states", res.goal_states},
             {"message", res.message}};
    json path = json::array();
    for (const auto& w : res.path)
      path.push_back(vecJson(w));
    out["path"] = path;
    if (p.includeTrajectory) {
      json pts = json::array();
      for (const auto& pt : res.trajectory.points) {
        pts.push_back({{"positions", pt.positions},
                       {"velocities", pt.velocities},
                       {"accelerations", pt.accelerations},
                       {"time_from_start", pt.time_from_start}});
      }
      out["trajectory"] = {{"joint_names", res.trajectory.joint_names}, {"points", pts}};
    }
    return out;
  });

  // -- base planning
  // --------------------------------------------------------------------------------
  registerMethod("plan.base", [&S](const json& params, const CallContext& ctx) {
    const PlanBaseParams p = decodePlanBase(params);
    const auto snap = S.current();
    if (!snap->world) throw noWorld();
    const auto roadmap = snap->baseRoadmap();
    ctx.checkpoint();
    const planner::RobotState rs = S.currentRobot();
    const Vec2 start = p.start ? *p.start : Vec2(rs.X_MapBase.translation().head<2>());
    planner::PlanOptions opt;
    opt.heading = p.heading;
    opt.smoothing = p.smoothing == "none"       ? planner::Smoothing::kNone
                    : p.smoothing == "shortcut" ? planner::Smoothing::kShortcut
                                                : planner::Smoothing::kMovingAverage;
    Vec2 goal = p.goal ? *p.goal : Vec2::Zero();
    json out = json::object();
    const planner::PlantStop* stop = nullptr;
    std::shared_ptr<const std::vector<planner::PlantStop>> stops;
    if (!p.plantId.empty()) {
      const auto& plants = snap->world->data.truth.plants;
      if (std::none_of(plants.begin(), plants.end(),
                       [&](const auto& pl) { return pl.id == p.plantId; }))
        throw RpcError(rpc::kInvalidParams, "params.plant_id: unknown plant '" + p.plantId + "'",
                       json{{"field", "params.plant_id"}});
      {
        std::lock_guard lock(snap->lazy);
        if (!snap->stops) {
          planner::StopPointOptions so;
          so.armOffsetX = S.robot->X_Base_ArmBase.translation().x();
          snap->stops = std::make_shared<std::vector<planner::PlantStop>>(
              planner::plantStopPoints(*roadmap, snap->world->data, so));
        }
        stops = snap->stops;
      }
      double best = 1e300;
      for (const auto& s : *stops) {
        if (s.plantId != p.plantId) continue;
        const double d = (s.X_MapBase.position() - start).norm();
        if (d < best) best = d, stop = &s;
      }
      if (!stop)
        throw rpc::domainError(-1, "PLANNING_FAILED",
                               "plant '" + p.plantId + "' has no stop point");
      goal = stop->X_MapBase.position();
      opt.heading = stop->X_MapBase.theta;
      out["stop"] = {{"x", stop->X_MapBase.x},
                     {"y", stop->X_MapBase.y},
                     {"theta", stop->X_MapBase.theta},
                     {"aisle", stop->aisle},
                     {"side", stop->side},
                     {"flowers_facing", stop->flowersFacing}};
    }
    const planner::BasePath path = roadmap->plan(start, goal, opt);
    json pts = json::array();
    for (const auto& q : path.points)
      pts.push_back({q.x(), q.y()});
    out["path"] = pts;
    out["length"] = path.length;
    out["min_clearance"] = path.minClearance;
    out["min_footprint_clearance"] = path.minFootprintClearance;
    out["heading"] = opt.heading;
    if (p.approach && stop) {
      planner::PlatformFootprint fp;
      fp.length = S.robot->footprintLength;
      fp.width = S.robot->footprintWidth;
      const auto a =
          planner::lateralApproach(snap->world->data.floorMap, fp, stop->X_MapBase, stop->side);
      out["approach"] = {
          {"end",
           {{"x", a.X_MapApproach.x}, {"y", a.X_MapApproach.y}, {"theta", a.X_MapApproach.theta}}},
          {"travel", a.travel},
          {"clearance", a.clearance},
          {"limiting_obstacle", a.limitingObstacle}};
    }
    return out;
  });

  // -- missions (server/mission_control.hpp) ----------------------------------------------------
  const std::shared_ptr<MissionControl> missions = options_.missions;
  registerMethod("mission.start", [missions](const json& params, const CallContext&) {
    const MissionStartParams p = decodeMissionStart(params);
    if (!missions) throw noMissionControl("mission.start");
    MissionStartRequest r;
    r.worldDir = p.directory;
    r.specJson = p.specText;
    r.seed = p.seed;
    r.maxPlants = p.maxPlants;
    r.faults = p.faults;
    r.outDir = p.outDir;
    std::string id;
    try {
      id = missions->start(r);
    } catch (const MissionBusy& e) {
      throw rpc::domainError(kMoveItFailure, "FAILURE", e.what(),
                             json{{"reason", "mission_running"}, {"running", e.runningId}});
    } catch (const fiore::Error& e) {
      throw translate(e, "params");
    }
    const auto s = missions->status(id);
    json out{{"id", id}};
    if (s) out["status"] = missionStatusJson(*s);
    return out;
  });
  registerMethod("mission.status", [missions](const json& params, const CallContext&) {
    const std::string id = decodeMissionId(params);
    if (!missions) throw noMissionControl("mission.status");
    const auto s = missions->status(id);
    if (!s) throw unknownMission(id);
    return missionStatusJson(*s);
  });
  registerMethod("mission.cancel", [missions](const json& params, const CallContext&) {
    const std::string id = decodeMissionId(params);
    if (!missions) throw noMissionControl("mission.cancel");
    const auto s = missions->cancel(id);
    if (!s) throw unknownMission(id);
    return missionStatusJson(*s);
  });

  // -- perception
  // -----------------------------------------------------------------------------------
  registerMethod("perception.detect", [this](const json& params, const CallContext& ctx) {
    const DetectParams p = decodeDetect(params, options_.maxImagePixels);
    cv::Mat bgr;
    const auto& c = p.color;
    if (c.encoding == ImageDecoded::Encoding::kPng) {
      static constexpr std::uint8_t kMagic[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
      if (c.bytes.size() < 24 || !std::equal(kMagic, kMagic + 8, c.bytes.begin()))
        throw RpcError(rpc::kInvalidParams, "params.color.data: not a PNG image",
                       json{{"field", "params.color.data"}});
      // Read the IHDR size before decoding so a tiny file cannot expand to gigabytes.
      auto be32 = [&](std::size_t o) {
        return (std::uint32_t{c.bytes[o]} << 24) | (std::uint32_t{c.bytes[o + 1]} << 16) |
               (std::uint32_t{c.bytes[o + 2]} << 8) | std::uint32_t{c.bytes[o + 3]};
      };
      const std::uint64_t w = be32(16), h = be32(20);
      if (w != static_cast<std::uint64_t>(p.colorIntrinsics.width) ||
          h != static_cast<std::uint64_t>(p.colorIntrinsics.height))
        throw RpcError(rpc::kInvalidParams,
                       "params.color.data: PNG is " + std::to_string(w) + "x" + std::to_string(h) +
                           ", color_intrinsics say " + std::to_string(p.colorIntrinsics.width) +
                           "x" + std::to_string(p.colorIntrinsics.height),
                       json{{"field", "params.color.data"}});
      bgr = cv::imdecode(cv::Mat(1, static_cast<int>(c.bytes.size()), CV_8U,
                                 const_cast<std::uint8_t*>(c.bytes.data())),
                         cv::IMREAD_COLOR);
      if (bgr.empty())
        throw RpcError(rpc::kInvalidParams, "params.color.data: PNG could not be decoded",
                       json{{"field", "params.color.data"}});
    } else {
      if (c.width != p.colorIntrinsics.width || c.height != p.colorIntrinsics.height)
        throw RpcError(rpc::kInvalidParams, "params.color: size differs from color_intrinsics",
                       json{{"field", "params.color"}});
      cv::Mat raw(c.height, c.width, CV_8UC3, const_cast<std::uint8_t*>(c.bytes.data()));
      if (c.encoding == ImageDecoded::Encoding::kRgb8)
        cv::cvtColor(raw, bgr, cv::COLOR_RGB2BGR);
      else
        bgr = raw.clone();
    }
    ctx.checkpoint();
    perception::PipelineConfig config = p.config == "thesis" ? perception::PipelineConfig::thesis()
                                                             : perception::PipelineConfig::fiore();
    config.localization.eta = p.eta;
    perception::FlowerDetector detector(config);
    auto result =
        detector.detect(bgr, p.view == "far" ? perception::View::kFar : perception::View::kClose);
    ctx.checkpoint();
    auto intr = [](const IntrinsicsDecoded& k) {
      perception::CameraIntrinsics o;
      o.width = k.width, o.height = k.height, o.fx = k.fx, o.fy = k.fy, o.cx = k.cx, o.cy = k.cy;
      return o;
    };
    std::vector<std::optional<perception::FlowerLocation>> locations;
    if (p.depth) {
      perception::RgbdFrame frame;
      frame.color = bgr;
      frame.color_intrinsics = intr(p.colorIntrinsics);
      frame.depth =
          cv::Mat(p.depthHeight, p.depthWidth, CV_32FC1, const_cast<float*>(p.depth->data()))
              .clone();
      frame.depth_intrinsics = intr(p.depthIntrinsics);
      frame.X_ColorDepth = p.X_ColorDepth;
      locations = perception::localizeAll(result.detections, frame, config.localization);
    }
    json dets = json::array();
    for (std::size_t i = 0; i < result.detections.size(); ++i) {
      const auto& d = result.detections[i];
      const char* type = d.type == perception::FlowerType::kOpen     ? "open"
                         : d.type == perception::FlowerType::kClosed ? "closed"
                                                                     : "unknown";
      json dj{{"bbox", {d.bbox.x, d.bbox.y, d.bbox.width, d.bbox.height}},
              {"centroid", {d.centroid_color.x, d.centroid_color.y}},
              {"area", d.area},
              {"ripe", d.ripe},
              {"type", type},
              {"confidence", d.confidence},
              {"identified_fraction", d.identified_fraction},
              {"ripe_fraction", d.ripe_fraction}};
      if (i < locations.size() && locations[i]) {
        const auto& L = *locations[i];
        json lj{{"p_camera", {L.p_Camera_Flower.x(), L.p_Camera_Flower.y(), L.p_Camera_Flower.z()}},
                {"depth", L.depth.depth},
                {"valid_depth_pixels", L.depth.valid},
                {"inliers", L.depth.inliers}};
        try {
          const auto a = perception::preApproach(
              L.p_Camera_Flower, p.eta, config.localization.offset, config.localization.roll);
          lj["pre_approach_camera"] = poseJson(a.X_Camera_PreApproach);
          if (p.X_MapCamera) {
            const auto m = perception::toMap(*p.X_MapCamera, a);
            lj["pre_approach_map"] = poseJson(m.X_Map_PreApproach);
            lj["p_map"] = {m.p_Map_Flower.x(), m.p_Map_Flower.y(), m.p_Map_Flower.z()};
          }
        } catch (const fiore::Error& e) {
          lj["pre_approach_error"] = e.reason();
        }
        dj["location"] = lj;
      } else if (p.depth) {
        dj["location"] = nullptr;  // no usable depth inside the mask
      }
      dets.push_back(std::move(dj));
    }
    return json{
        {"flowers_present", result.flowers_present}, {"config", config.name}, {"detections", dets}};
  });
}

}  // namespace detail

// ---- in-process facade ------------------------------------------------------------------------

Service::Service(ServiceOptions options)
    : core_(std::make_unique<detail::ServiceCore>(std::move(options))) {}
Service::~Service() = default;

std::vector<std::string> Service::methods() const {
  return core_->methods();
}

std::string Service::call(std::string_view message) {
  using rpc::json;
  const rpc::Message msg = rpc::parseMessage(message);
  if (!msg.errorResponse.is_null()) return msg.errorResponse.dump();
  json responses = json::array();
  for (const auto& item : msg.items) {
    if (!item.request) {
      responses.push_back(item.errorResponse);
      continue;
    }
    const auto& r = *item.request;
    json response;
    try {
      response = rpc::makeResult(r.id, core_->dispatch(r.method, r.params, detail::CallContext{}));
    } catch (const rpc::RpcError& e) {
      response = rpc::makeError(r.id, e);
    }
    if (!r.notification) responses.push_back(std::move(response));
  }
  if (responses.empty()) return "";
  if (!msg.batch) return responses[0].dump();
  return responses.dump();
}

}  // namespace fiore::server
