#include "planner/arm/arm_planner.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <random>

#include "core/error.hpp"
#include "planner/arm/blended_timing.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "planner/common/trapezoid.hpp"

#include <ompl/base/MotionValidator.h>
#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/goals/GoalState.h>
#include <ompl/base/goals/GoalStates.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/planners/est/BiEST.h>
#include <ompl/geometric/planners/est/EST.h>
#include <ompl/geometric/planners/kpiece/BKPIECE1.h>
#include <ompl/geometric/planners/kpiece/KPIECE1.h>
#include <ompl/geometric/planners/kpiece/LBKPIECE1.h>
#include <ompl/geometric/planners/prm/LazyPRM.h>
#include <ompl/geometric/planners/prm/PRM.h>
#include <ompl/geometric/planners/rrt/BiTRRT.h>
#include <ompl/geometric/planners/rrt/LazyRRT.h>
#include <ompl/geometric/planners/rrt/RRT.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/geometric/planners/rrt/TRRT.h>
#include <ompl/geometric/planners/sbl/SBL.h>
#include <ompl/util/Console.h>

namespace fiore::planner {

namespace ob = ompl::base;
namespace og = ompl::geometric;

const char* toString(PlanErrorCode c) {
  switch (c) {
    case PlanErrorCode::kSuccess: return "SUCCESS";
    case PlanErrorCode::kPlanningFailed: return "PLANNING_FAILED";
    case PlanErrorCode::kInvalidMotionPlan: return "INVALID_MOTION_PLAN";
    case PlanErrorCode::kTimedOut: return "TIMED_OUT";
    case PlanErrorCode::kPreempted: return "PREEMPTED";
    case PlanErrorCode::kStartStateInCollision: return "START_STATE_IN_COLLISION";
    case PlanErrorCode::kStartStateViolatesPathConstraints:
      return "START_STATE_VIOLATES_PATH_CONSTRAINTS";
    case PlanErrorCode::kGoalInCollision: return "GOAL_IN_COLLISION";
    case PlanErrorCode::kGoalViolatesPathConstraints: return "GOAL_VIOLATES_PATH_CONSTRAINTS";
    case PlanErrorCode::kInvalidGroupName: return "INVALID_GROUP_NAME";
    case PlanErrorCode::kInvalidGoalConstraints: return "INVALID_GOAL_CONSTRAINTS";
    case PlanErrorCode::kInvalidRobotState: return "INVALID_ROBOT_STATE";
    case PlanErrorCode::kNoIkSolution: return "NO_IK_SOLUTION";
  }
  return "UNKNOWN";
}

namespace {

// A tool pose drawn inside the goal's tolerances: position in the box of half-width
// positionTolerance / sqrt(3) per axis, orientation within orientationTolerance about a random
// axis.
Pose withinTolerance(const PlanGoal& G, std::mt19937_64& rng,
                     std::uniform_real_distribution<double>& u) {
  Pose X = G.X_MapTip;
  X.translation() += G.positionTolerance * Vec3(u(rng), u(rng), u(rng)) / std::sqrt(3.0);
  const Vec3 axis = Vec3(u(rng), u(rng), u(rng)).normalized();
  X.linear() = Eigen::AngleAxisd(G.orientationTolerance * std::abs(u(rng)), axis) * X.linear();
  return X;
}

using Clock = std::chrono::steady_clock;

// Validity of a group configuration: the rest of the robot stays as in the start state. The
// request's workspace, start state and allowed matrix are re-bound per request (reset()), so
// one instance serves every request of a cached OMPL context.
class GroupValidity final : public ob::StateValidityChecker {
 public:
  GroupValidity(const ob::SpaceInformationPtr& si, std::vector<int> qIndex)
      : ob::StateValidityChecker(si), qIndex_(std::move(qIndex)) {}
  void reset(CollisionWorkspace& ws, const RobotState& base, const QueryOptions& options) {
    ws_ = &ws;
    scratch_.X_MapBase = base.X_MapBase;
    scratch_.q = base.q;  // same size every request: no allocation after the first
    options_ = options;
    checks_ = 0;
  }
  bool isValid(const ob::State* s) const override {
    const double* v = s->as<ob::RealVectorStateSpace::StateType>()->values;
    for (std::size_t i = 0; i < qIndex_.size(); ++i)
      scratch_.q[qIndex_[i]] = v[i];
    ++checks_;
    return !ws_->inCollision(scratch_, options_);
  }
  long checks() const { return checks_; }

 private:
  mutable long checks_ = 0;
  CollisionWorkspace* ws_ = nullptr;
  mutable RobotState scratch_;
  std::vector<int> qIndex_;
  QueryOptions options_;
};

// Lipschitz bounds of the group's motion: rate(l, j) bounds how far any point of robot link l
// (its checker spheres) moves per unit of joint j (rad or m), in every configuration: the
// distance from joint j's origin to the point is at most the joint offsets down the chain
// (plus the full stroke of prismatic joints on the way) plus the link's bounding sphere.
// Empty when a joint of the chain mimics a group joint (its motion would be missed).
std::vector<std::vector<double>> motionRates(const CollisionChecker& checker,
                                             const std::vector<int>& groupJoints) {
  const CollisionScene& S = checker.scene();
  const Model& M = S.robot();
  const auto& links = S.robotLinks();
  std::vector<std::vector<double>> rate(links.size(), std::vector<double>(groupJoints.size(), 0));
  for (std::size_t l = 0; l < links.size(); ++l) {
    double bound = 0;
    for (const Sphere& sp : robotLinkSpheres(checker, static_cast<int>(l)))
      bound = std::max(bound, sp.center.norm() + sp.radius);
    // Walk up from the link: reach = distance bound from the current joint's origin.
    double reach = bound;
    for (int j = M.links[links[l].link].parentJoint; j >= 0;
         j = M.links[M.joints[j].parentLink].parentJoint) {
      const Joint& J = M.joints[j];
      for (std::size_t g = 0; g < groupJoints.size(); ++g) {
        if (groupJoints[g] != j) continue;
        rate[l][g] = J.type == JointType::kPrismatic ? 1.0 : reach;
      }
      // A joint mimicking a group joint moves with it, which these rates do not model; one
      // mimicking a joint outside the group (the Panda's second finger) stays put.
      if (J.mimicJoint) {
        const auto leader = M.findJoint(*J.mimicJoint);
        if (!leader ||
            std::find(groupJoints.begin(), groupJoints.end(), *leader) != groupJoints.end())
          return {};
      }
      reach += J.X_ParentJoint.translation().norm();
      if (J.type == JointType::kPrismatic)
        reach += std::max(std::abs(J.limits.lower), std::abs(J.limits.upper));
    }
  }
  return rate;
}

// Conservative advancement along a straight joint-space edge: at each checked state the sphere
// checker certifies per-link clearances, and the next state is as far as the Lipschitz bounds
// allow (never closer than edge_resolution, never farther than the end). Every state it skips
// is certified collision-free for the checker's spheres, so the edge is at least as densely
// checked as OMPL's DiscreteMotionValidator at edge_resolution.
class ClearanceMotionValidator final : public ob::MotionValidator {
 public:
  ClearanceMotionValidator(const ob::SpaceInformationPtr& si, std::vector<std::vector<double>> rate,
                           std::vector<std::pair<int, int>> pairs, std::vector<int> qIndex,
                           double resolution)
      : ob::MotionValidator(si),
        rate_(std::move(rate)),
        pairs_(std::move(pairs)),
        qIndex_(std::move(qIndex)),
        resolution_(resolution),
        clearance_(rate_.size()),
        linkRate_(rate_.size()),
        pairClearance_(pairs_.size()),
        pairRate_(pairs_.size()) {}
  void reset(CollisionWorkspace& ws, const RobotState& base, const QueryOptions& options) {
    ws_ = &ws;
    scratch_.X_MapBase = base.X_MapBase;
    scratch_.q = base.q;
    options_ = options;
    checks_ = 0;
  }
  long checks() const { return checks_; }
  // checkMotion at another resolution (rad, L2): the final path's certification.
  bool checkMotionAt(const ob::State* s1, const ob::State* s2, double resolution) const {
    const double* a = s1->as<ob::RealVectorStateSpace::StateType>()->values;
    const double* b = s2->as<ob::RealVectorStateSpace::StateType>()->values;
    return bisect(a, b, prepare(a, b, resolution));
  }
  // Bisection order (as OMPL's discrete validator: a colliding edge is found early): check the
  // middle of an uncertified interval, certify its clearance radius around it, recurse on what
  // is left while longer than edge_resolution.
  bool checkMotion(const ob::State* s1, const ob::State* s2) const override {
    const double* a = s1->as<ob::RealVectorStateSpace::StateType>()->values;
    const double* b = s2->as<ob::RealVectorStateSpace::StateType>()->values;
    return bisect(a, b, prepare(a, b, resolution_));
  }
  bool checkMotion(const ob::State* s1, const ob::State* s2,
                   std::pair<ob::State*, double>& lastValid) const override {
    double t = 0;
    const bool ok = walk(s1, s2, t);
    if (!ok) {
      if (lastValid.first) si_->getStateSpace()->interpolate(s1, s2, t, lastValid.first);
      lastValid.second = t;
    }
    return ok;
  }

 private:
  bool bisect(const double* a, const double* b, double minStep) const {
    double r = 0;
    if (!check(a, b, 1.0, r)) return false;  // s2 first, as OMPL does
    queue_.clear();
    if (1.0 - r > minStep) queue_.emplace_back(0.0, 1.0 - r);
    for (std::size_t k = 0; k < queue_.size(); ++k) {
      const auto [lo, hi] = queue_[k];
      const double mid = 0.5 * (lo + hi);
      if (!check(a, b, mid, r)) return false;
      if (mid - r - lo > minStep) queue_.emplace_back(lo, mid - r);
      if (hi - (mid + r) > minStep) queue_.emplace_back(mid + r, hi);
    }
    ++valid_;
    return true;
  }
  // Per-link rates along a -> b; returns the parameter step of `resolution`.
  double prepare(const double* a, const double* b, double resolution) const {
    const std::size_t n = qIndex_.size();
    double len2 = 0;
    for (std::size_t i = 0; i < n; ++i)
      len2 += (b[i] - a[i]) * (b[i] - a[i]);
    for (std::size_t l = 0; l < rate_.size(); ++l) {
      double r = 0;
      for (std::size_t i = 0; i < n; ++i)
        r += rate_[l][i] * std::abs(b[i] - a[i]);
      linkRate_[l] = r;
    }
    // A pair moves relative to itself only through joints that are not ancestors of both.
    for (std::size_t k = 0; k < pairs_.size(); ++k) {
      const auto [pa, pb] = pairs_[k];
      double r = 0;
      for (std::size_t i = 0; i < n; ++i) {
        const double ra = rate_[pa][i], rb = rate_[pb][i];
        if (ra > 0 && rb > 0) continue;
        r += (ra + rb) * std::abs(b[i] - a[i]);
      }
      pairRate_[k] = r;
    }
    const double len = std::sqrt(len2);
    minStep_ = len > 0 ? std::min(1.0, resolution / len) : 1.0;
    return minStep_;
  }
  // Is the state at parameter u free; radius: the parameter distance certified around it.
  bool check(const double* a, const double* b, double u, double& radius) const {
    for (std::size_t i = 0; i < qIndex_.size(); ++i)
      scratch_.q[qIndex_[i]] = a[i] + u * (b[i] - a[i]);
    ++checks_;
    // The checker computes the certified radius itself, refining only what can lower it and
    // stopping once it is below one edge_resolution step (the step taken anyway).
    if (ws_->inCollisionWithRadius(scratch_, linkRate_, pairRate_, minStep_, radius, options_)) {
      ++invalid_;
      return false;
    }
    return true;
  }
  // Linear walk; on failure `t` is the last parameter known valid (the prefix is free).
  bool walk(const ob::State* s1, const ob::State* s2, double& t) const {
    const double* a = s1->as<ob::RealVectorStateSpace::StateType>()->values;
    const double* b = s2->as<ob::RealVectorStateSpace::StateType>()->values;
    const double minStep = prepare(a, b, resolution_);
    double u = 0, r = 0;
    t = 0;
    while (true) {
      if (!check(a, b, u, r)) return false;
      t = u;
      if (u >= 1.0) break;
      u = std::min(1.0, u + std::max(minStep, r));
    }
    ++valid_;
    return true;
  }

  std::vector<std::vector<double>> rate_;
  std::vector<std::pair<int, int>> pairs_;  // scene().selfPairs()
  std::vector<int> qIndex_;
  double resolution_;
  CollisionWorkspace* ws_ = nullptr;
  mutable RobotState scratch_;
  QueryOptions options_;
  mutable std::vector<float> clearance_;
  mutable std::vector<double> linkRate_;
  mutable std::vector<float> pairClearance_;
  mutable std::vector<double> pairRate_;
  mutable double minStep_ = 1.0;
  mutable std::vector<std::pair<double, double>> queue_;  // reused: no allocation per edge
  mutable long checks_ = 0;
};

// splitmix64: well-spread 32-bit seeds from (request seed, stream index).
std::uint_fast32_t mixSeed(std::uint64_t seed, std::uint64_t stream) {
  std::uint64_t z = seed + 0x9E3779B97F4A7C15ull * (stream + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return static_cast<std::uint_fast32_t>((z ^ (z >> 31)) & 0xFFFFFFFFu);
}

// The seed of the request being planned in a context: samplers reseed themselves when they see
// a new generation (whether or not the planner kept them across clear()).
struct SamplerSeed {
  bool seeded = false;
  std::uint64_t seed = 0, generation = 0, nextStream = 0;
};

// OMPL's uniform sampler of a real vector space, reseeded per seeded request. Stream k of a
// request (the k-th sampler to draw in it; the order is the planner's, deterministic) uses
// mixSeed(seed, k + 1).
class SeededSampler final : public ob::RealVectorStateSampler {
 public:
  SeededSampler(const ob::StateSpace* space, std::shared_ptr<SamplerSeed> seed)
      : ob::RealVectorStateSampler(space), seed_(std::move(seed)) {}
  void sampleUniform(ob::State* state) override {
    sync();
    ob::RealVectorStateSampler::sampleUniform(state);
  }
  void sampleUniformNear(ob::State* state, const ob::State* near, double distance) override {
    sync();
    ob::RealVectorStateSampler::sampleUniformNear(state, near, distance);
  }
  void sampleGaussian(ob::State* state, const ob::State* mean, double stdDev) override {
    sync();
    ob::RealVectorStateSampler::sampleGaussian(state, mean, stdDev);
  }

 private:
  void sync() {
    if (!seed_->seeded || seen_ == seed_->generation) return;
    seen_ = seed_->generation;
    rng_.setLocalSeed(mixSeed(seed_->seed, ++seed_->nextStream));
  }
  std::shared_ptr<SamplerSeed> seed_;
  std::uint64_t seen_ = 0;
};

// A planner whose own RNG (goal bias, tree selection, ...) can be reseeded: OMPL keeps it in the
// protected member rng_ of most geometric planners.
template <class P>
class Reseedable final : public P {
 public:
  explicit Reseedable(const ob::SpaceInformationPtr& si) : P(si) {}
  void reseed(std::uint_fast32_t s) { this->rng_.setLocalSeed(s); }
};

// The planner and how to reseed its own RNG (empty for planners without one).
struct MadePlanner {
  ob::PlannerPtr planner;
  std::function<void(std::uint_fast32_t)> reseed;
};

template <class P>
MadePlanner makeReseedable(const ob::SpaceInformationPtr& si, double range, bool hasRange) {
  auto r = std::make_shared<Reseedable<P>>(si);
  if constexpr (requires(P & q) { q.setRange(1.0); }) {
    if (hasRange && range > 0) r->setRange(range);
  }
  Reseedable<P>* raw = r.get();
  return {r, [raw](std::uint_fast32_t s) { raw->reseed(s); }};
}

MadePlanner makePlanner(const std::string& id, const ob::SpaceInformationPtr& si, double range) {
  if (id == "RRTConnect" || id.empty()) return makeReseedable<og::RRTConnect>(si, range, true);
  if (id == "RRT") return makeReseedable<og::RRT>(si, range, true);
  if (id == "RRTstar") return makeReseedable<og::RRTstar>(si, range, true);
  if (id == "LazyRRT") return makeReseedable<og::LazyRRT>(si, range, false);
  if (id == "TRRT") return makeReseedable<og::TRRT>(si, range, false);
  if (id == "BiTRRT") return {std::make_shared<og::BiTRRT>(si), {}};
  if (id == "PRM") return makeReseedable<og::PRM>(si, range, false);
  if (id == "LazyPRM") return {std::make_shared<og::LazyPRM>(si), {}};
  if (id == "KPIECE1") return makeReseedable<og::KPIECE1>(si, range, false);
  if (id == "BKPIECE1") return makeReseedable<og::BKPIECE1>(si, range, false);
  if (id == "LBKPIECE1") return makeReseedable<og::LBKPIECE1>(si, range, false);
  if (id == "EST") return makeReseedable<og::EST>(si, range, false);
  if (id == "BiEST") return makeReseedable<og::BiEST>(si, range, false);
  if (id == "SBL") return makeReseedable<og::SBL>(si, range, false);
  return {};
}

// OMPL objects built once per (checker, scene version, group, planner, options) and reused by
// later requests on the same thread (planner->clear() between): building the state space,
// SpaceInformation (default projections, RNG seeding) and planner per request was measurable.
// thread_local keeps plan() thread-safe without locks.
struct OmplContext {
  std::weak_ptr<const CollisionChecker> checker;
  std::uint64_t sceneVersion = 0;
  std::string group, plannerId;
  double range = 0, edgeResolution = 0;
  bool clearanceSteps = false;
  std::shared_ptr<ob::RealVectorStateSpace> space;
  ob::SpaceInformationPtr si;
  std::shared_ptr<GroupValidity> validity;
  std::shared_ptr<ClearanceMotionValidator> motion;  // sphere checker only
  // The final path's certification by conservative advancement (= motion; null otherwise:
  // certification is then discrete).
  std::shared_ptr<ClearanceMotionValidator> certifier;
  ob::PlannerPtr planner;
  std::function<void(std::uint_fast32_t)> reseedPlanner;  // empty: the planner has no own RNG
  std::shared_ptr<SamplerSeed> seed = std::make_shared<SamplerSeed>();
};

struct GroupInfo {
  std::vector<int> joints;  // model joint indices
  std::vector<int> qIndex;
  std::vector<std::string> names;
  Eigen::VectorXd lower, upper, vmax, amax;
  int chainBase = -1, tip = -1;  // model link indices
};

struct GroupCacheEntry {
  std::weak_ptr<const CollisionChecker> checker;
  std::uint64_t sceneVersion = 0;
  std::string group;
  GroupInfo info;
};

struct AcmCacheEntry {
  std::weak_ptr<const CollisionChecker> checker;
  std::uint64_t sceneVersion = 0;
  std::vector<std::pair<std::string, std::string>> entries, prefixes;  // the request's
  std::shared_ptr<const AllowedMatrix> matrix;
};

MotionPlanResponse fail(PlanErrorCode code, std::string msg, Clock::time_point t0) {
  MotionPlanResponse r;
  r.error_code = code;
  r.message = std::move(msg);
  r.planning_time = std::chrono::duration<double>(Clock::now() - t0).count();
  return r;
}

double pathLength(const std::vector<Eigen::VectorXd>& p) {
  double l = 0;
  for (std::size_t i = 1; i < p.size(); ++i)
    l += (p[i] - p[i - 1]).norm();
  return l;
}

}  // namespace

ArmPlanner::ArmPlanner(CheckerPtr checker, ArmPlannerOptions options, IkFunction ik)
    : checker_(std::move(checker)), options_(options), ik_(std::move(ik)) {
  if (!checker_) throw Error(ErrorCode::kInvalidArgument, "arm planner", "checker", "null");
  static const bool quiet = [] {
    ompl::msg::setLogLevel(ompl::msg::LOG_WARN);
    return true;
  }();
  (void)quiet;
}

std::vector<std::string> ArmPlanner::plannerIds() {
  return {"RRTConnect", "RRT",     "RRTstar",  "LazyRRT",   "TRRT", "BiTRRT", "PRM",
          "LazyPRM",    "KPIECE1", "BKPIECE1", "LBKPIECE1", "EST",  "BiEST",  "SBL"};
}

MotionPlanResponse ArmPlanner::plan(const MotionPlanRequest& req) const {
  auto ws = checker_->makeWorkspace();
  return plan(req, *ws);
}

MotionPlanResponse ArmPlanner::plan(const MotionPlanRequest& req, CollisionWorkspace& ws) const {
  const auto t0 = Clock::now();
  const CollisionScene& S = checker_->scene();
  const Model& M = S.robot();
  const bool cancellable = req.cancel_flag || req.cancel;
  auto cancelled = [&req] {
    return (req.cancel_flag && req.cancel_flag->load(std::memory_order_relaxed)) ||
           (req.cancel && req.cancel());
  };
  auto preempted = [&](const char* stage) {
    return fail(PlanErrorCode::kPreempted, std::string("planning cancelled by the caller ") + stage,
                t0);
  };
  if (cancellable && cancelled()) return preempted("before it started");

  // --- group -------------------------------------------------------------------------------
  const PlanningGroup* group = S.srdf().findGroup(req.group_name);
  if (!group) {
    return fail(PlanErrorCode::kInvalidGroupName, "no group '" + req.group_name + "'", t0);
  }
  // Group data depends only on (checker, scene version, group): cached per thread.
  thread_local std::vector<GroupCacheEntry> groupCache;
  const GroupInfo* gp = nullptr;
  for (const auto& e : groupCache) {
    if (e.checker.lock().get() == checker_.get() && e.sceneVersion == S.version() &&
        e.group == req.group_name) {
      gp = &e.info;
      break;
    }
  }
  if (!gp) {
    GroupCacheEntry e;
    GroupInfo& g = e.info;
    try {
      g.joints = groupJointIndices(M, S.srdf(), req.group_name);
    } catch (const Error& err) {
      return fail(PlanErrorCode::kInvalidGroupName, err.what(), t0);
    }
    if (g.joints.empty()) {
      return fail(PlanErrorCode::kInvalidGroupName, "group '" + req.group_name + "' has no joints",
                  t0);
    }
    const int gn = static_cast<int>(g.joints.size());
    g.lower.resize(gn);
    g.upper.resize(gn);
    g.vmax.resize(gn);
    g.amax.resize(gn);
    for (int i = 0; i < gn; ++i) {
      const Joint& j = M.joints[g.joints[i]];
      g.qIndex.push_back(j.qIndex);
      g.names.push_back(j.name);
      g.lower[i] = j.limits.hasPosition ? j.limits.lower : -M_PI;
      g.upper[i] = j.limits.hasPosition ? j.limits.upper : M_PI;
      g.vmax[i] = j.limits.velocity > 0 ? j.limits.velocity : 1.0;
      // No acceleration limit known: assume one second to full speed.
      g.amax[i] = j.limits.acceleration > 0 ? j.limits.acceleration : g.vmax[i];
    }
    if (!group->chains.empty()) {
      g.chainBase = M.linkIndex(group->chains.front().first);
      g.tip = M.linkIndex(group->chains.front().second);
    } else {
      g.chainBase = M.joints[g.joints.front()].parentLink;
      g.tip = M.joints[g.joints.back()].childLink;
    }
    std::erase_if(groupCache, [](const GroupCacheEntry& c) { return c.checker.expired(); });
    if (groupCache.size() >= 8) groupCache.erase(groupCache.begin());
    e.checker = checker_;
    e.sceneVersion = S.version();
    e.group = req.group_name;
    groupCache.push_back(std::move(e));
    gp = &groupCache.back().info;
  }
  const GroupInfo& g = *gp;
  const int n = static_cast<int>(g.joints.size());

  // --- request -----------------------------------------------------------------------------
  try {
    S.validate(req.start_state, "plan request start_state");
  } catch (const Error& e) {
    return fail(PlanErrorCode::kInvalidRobotState, e.what(), t0);
  }
  const double sv = req.max_velocity_scaling_factor, sa = req.max_acceleration_scaling_factor;
  if (!(sv > 0 && sv <= 1) || !(sa > 0 && sa <= 1)) {
    return fail(PlanErrorCode::kInvalidMotionPlan, "scaling factors must be in (0, 1]", t0);
  }
  if (!(req.allowed_planning_time > 0) || req.num_planning_attempts < 1) {
    return fail(PlanErrorCode::kInvalidMotionPlan,
                "allowed_planning_time must be > 0 and num_planning_attempts >= 1", t0);
  }
  // The compiled matrix (request pairs + ground contacts) is cached per thread by (checker,
  // scene version, request pairs): compiling it walks links x objects, and reusing one matrix
  // (one id) also keeps the workspace's base-pose cache valid across requests.
  thread_local std::vector<AcmCacheEntry> acmCache;
  const AllowedMatrix* acm = nullptr;
  for (auto& e : acmCache) {
    if (e.checker.lock().get() == checker_.get() && e.sceneVersion == S.version() &&
        e.entries == req.allowed.entries() && e.prefixes == req.allowed.prefixEntries()) {
      acm = e.matrix.get();
      break;
    }
  }
  if (!acm) {
    AllowedCollisions allowed = req.allowed;
    const AllowedCollisions ground = groundContacts(S);
    for (const auto& e : ground.entries())
      allowed.allow(e.first, e.second);
    std::erase_if(acmCache, [](const AcmCacheEntry& c) { return c.checker.expired(); });
    if (acmCache.size() >= 8) acmCache.erase(acmCache.begin());
    AcmCacheEntry e;
    e.checker = checker_;
    e.sceneVersion = S.version();
    e.entries = req.allowed.entries();
    e.prefixes = req.allowed.prefixEntries();
    e.matrix = std::make_shared<const AllowedMatrix>(S, allowed);
    acm = e.matrix.get();
    acmCache.push_back(std::move(e));
  }
  QueryOptions qo;
  qo.allowed = acm;

  Eigen::VectorXd start(n);
  for (int i = 0; i < n; ++i)
    start[i] = req.start_state.q[g.qIndex[i]];
  for (int i = 0; i < n; ++i) {
    if (start[i] < g.lower[i] - 1e-9 || start[i] > g.upper[i] + 1e-9) {
      return fail(PlanErrorCode::kInvalidRobotState,
                  "start: joint '" + g.names[i] + "' outside its limits", t0);
    }
  }
  RobotState probe = req.start_state;
  std::vector<CollisionPair> pairs;
  if (ws.inCollision(probe, qo)) {
    ws.collidingPairs(probe, pairs, qo);
    return fail(PlanErrorCode::kStartStateInCollision,
                "start state in collision" +
                    (pairs.empty() ? std::string() : ": " + describe(S, pairs.front())),
                t0);
  }
  const auto tValidated = Clock::now();
  long preChecks = 1;  // the start state
  auto valid = [&](const Eigen::VectorXd& q) {
    for (int i = 0; i < n; ++i)
      probe.q[g.qIndex[i]] = q[i];
    ++preChecks;
    return !ws.inCollision(probe, qo);
  };
  auto inBounds = [&](const Eigen::VectorXd& q) {
    return ((q - g.lower).array() >= -1e-9).all() && ((q - g.upper).array() <= 1e-9).all();
  };

  // --- goals -------------------------------------------------------------------------------
  std::vector<Eigen::VectorXd> goals, deferred;
  std::function<void()> sampleTolerance;
  const PlanGoal& G = req.goal;
  if (G.kind == PlanGoal::Kind::kJoints || G.kind == PlanGoal::Kind::kNamedState) {
    Eigen::VectorXd q(n);
    if (G.kind == PlanGoal::Kind::kJoints) {
      for (int i = 0; i < n; ++i) {
        auto it = G.joints.find(g.names[i]);
        if (it == G.joints.end() || !std::isfinite(it->second)) {
          return fail(PlanErrorCode::kInvalidGoalConstraints,
                      "goal: no finite value for joint '" + g.names[i] + "'", t0);
        }
        q[i] = it->second;
      }
    } else {
      try {
        q = namedStatePositions(M, S.srdf(), G.namedState, g.joints);
      } catch (const Error& e) {
        return fail(PlanErrorCode::kInvalidGoalConstraints, e.what(), t0);
      }
    }
    if (!inBounds(q)) {
      return fail(PlanErrorCode::kInvalidGoalConstraints, "goal outside the joint limits", t0);
    }
    if (!valid(q)) {
      ws.collidingPairs(probe, pairs, qo);
      return fail(
          PlanErrorCode::kGoalInCollision,
          "goal in collision" + (pairs.empty() ? std::string() : ": " + describe(S, pairs.front())),
          t0);
    }
    goals.push_back(q);
  } else {
    if (!ik_) {
      return fail(PlanErrorCode::kNoIkSolution, "no IK solver for group '" + req.group_name + "'",
                  t0);
    }
    if (!allFinite(G.X_MapTip)) {
      return fail(PlanErrorCode::kInvalidGoalConstraints, "non-finite goal pose", t0);
    }
    std::vector<Pose> X(M.links.size());
    S.kinematics().linkPoses(req.start_state, X.data());
    const Pose X_MapChainBase = X[g.chainBase];
    std::mt19937_64 rng(12345);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int solutions = 0;
    // With the straight edge on, the exact pose's solutions are checked lazily (deferred): the
    // nearest free one whose straight edge is free ends the request before the others are
    // checked. Tolerance samples are drawn only if none of them is free (below).
    const bool lazy = options_.direct_connect;
    for (int k = 0; k <= options_.tolerance_samples && goals.empty(); ++k) {
      if (k == 1 && lazy) break;  // the deferred ones first
      if (cancellable && cancelled()) return preempted("while solving the goal pose's IK");
      // Inside the tolerance box / cone, only when the exact pose gives nothing.
      const Pose X_MapTip = k > 0 ? withinTolerance(G, rng, u) : G.X_MapTip;
      for (const Eigen::VectorXd& q : ik_(X_MapChainBase.inverse() * X_MapTip)) {
        if (q.size() != n || !inBounds(q)) continue;
        ++solutions;
        if (k == 0 && lazy)
          deferred.push_back(q);
        else if (valid(q))
          goals.push_back(q);
      }
    }
    if (solutions == 0)
      return fail(PlanErrorCode::kNoIkSolution, "no IK solution for the goal pose", t0);
    sampleTolerance = [&, X_MapChainBase, rng, u]() mutable {
      for (int k = 1; k <= options_.tolerance_samples && goals.empty(); ++k) {
        const Pose X_MapTip = withinTolerance(G, rng, u);
        for (const Eigen::VectorXd& q : ik_(X_MapChainBase.inverse() * X_MapTip)) {
          if (q.size() == n && inBounds(q) && valid(q)) goals.push_back(q);
        }
      }
    };
    if (goals.empty() && deferred.empty()) {
      return fail(PlanErrorCode::kGoalInCollision, "every IK solution is in collision", t0);
    }
  }
  // Deferred IK solutions are checked when first needed; `resolveGoals` checks the rest and,
  // when none is free, draws the tolerance samples (as the eager path does).
  std::vector<signed char> deferredFree(deferred.size(), -1);  // -1 unchecked, 0 / 1
  auto deferredValid = [&](std::size_t k) {
    if (deferredFree[k] < 0) deferredFree[k] = valid(deferred[k]) ? 1 : 0;
    return deferredFree[k] == 1;
  };
  auto resolveGoals = [&] {
    for (std::size_t k = 0; k < deferred.size(); ++k) {
      if (deferredValid(k)) goals.push_back(deferred[k]);
    }
    deferred.clear();
    deferredFree.clear();
    if (goals.empty() && sampleTolerance) sampleTolerance();
    return !goals.empty();
  };

  // --- OMPL --------------------------------------------------------------------------------
  const auto tGoals = Clock::now();
  PlanProfile prof;
  prof.validation = std::chrono::duration<double>(tValidated - t0).count();
  prof.goals = std::chrono::duration<double>(tGoals - tValidated).count();
  thread_local std::vector<OmplContext> contexts;
  OmplContext* ctx = nullptr;
  for (auto& c : contexts) {
    const auto live = c.checker.lock();
    if (live.get() == checker_.get() && c.sceneVersion == S.version() &&
        c.group == req.group_name && c.plannerId == req.planner_id && c.range == options_.range &&
        c.edgeResolution == options_.edge_resolution &&
        c.clearanceSteps == options_.clearance_steps) {
      ctx = &c;
      break;
    }
  }
  if (!ctx) {
    // Drop contexts whose checker is gone, keep a handful per thread.
    std::erase_if(contexts, [](const OmplContext& c) { return c.checker.expired(); });
    if (contexts.size() >= 8) contexts.erase(contexts.begin());
    OmplContext c;
    c.checker = checker_;
    c.sceneVersion = S.version();
    c.group = req.group_name;
    c.plannerId = req.planner_id;
    c.range = options_.range;
    c.edgeResolution = options_.edge_resolution;
    c.clearanceSteps = options_.clearance_steps;
    c.space = std::make_shared<ob::RealVectorStateSpace>(n);
    ob::RealVectorBounds bounds(n);
    for (int i = 0; i < n; ++i) {
      bounds.setLow(i, g.lower[i]);
      bounds.setHigh(i, g.upper[i]);
    }
    c.space->setBounds(bounds);
    c.si = std::make_shared<ob::SpaceInformation>(c.space);
    c.validity = std::make_shared<GroupValidity>(c.si, g.qIndex);
    c.si->setStateValidityChecker(c.validity);
    // Edge states every edge_resolution (L2, rad): OMPL counts segments as a fraction of the
    // space's largest extent.
    c.si->setStateValidityCheckingResolution(
        std::min(1.0, options_.edge_resolution / c.space->getMaximumExtent()));
    // Conservative advancement (planner edges and the final certification) only when asked
    // for: on mesh arms with many spheres its clearance bounds cost more than they skip.
    if (options_.clearance_steps && checker_->backendName() == "spheres") {
      auto rate = motionRates(*checker_, g.joints);
      if (!rate.empty()) {
        c.motion = std::make_shared<ClearanceMotionValidator>(c.si, std::move(rate), S.selfPairs(),
                                                              g.qIndex, options_.edge_resolution);
        c.certifier = c.motion;
        c.si->setMotionValidator(c.motion);
      }
    }
    // Seeded requests reseed the space's samplers (every planner's samples come from them).
    c.space->setStateSamplerAllocator([seed = c.seed](const ob::StateSpace* space) {
      return std::make_shared<SeededSampler>(space, seed);
    });
    c.si->setup();
    MadePlanner made = makePlanner(req.planner_id, c.si, options_.range);
    c.planner = std::move(made.planner);
    c.reseedPlanner = std::move(made.reseed);
    if (!c.planner) {
      return fail(PlanErrorCode::kPlanningFailed, "unknown planner_id '" + req.planner_id + "'",
                  t0);
    }
    contexts.push_back(std::move(c));
    ctx = &contexts.back();
    prof.context_built = true;
  }
  ctx->validity->reset(ws, req.start_state, qo);
  if (ctx->certifier) ctx->certifier->reset(ws, req.start_state, qo);
  {
    SamplerSeed& sd = *ctx->seed;
    ++sd.generation;
    sd.seeded = req.seed.has_value();
    sd.seed = req.seed.value_or(0);
    sd.nextStream = 0;
    if (sd.seeded && ctx->reseedPlanner) ctx->reseedPlanner(mixSeed(sd.seed, 0));
  }
  const auto& space = ctx->space;
  const auto& si = ctx->si;
  const ob::MotionValidatorPtr& mv = si->getMotionValidator();
  mv->resetMotionCounter();
  auto toState = [&](const Eigen::VectorXd& q, ob::State* s) {
    for (int i = 0; i < n; ++i)
      s->as<ob::RealVectorStateSpace::StateType>()->values[i] = q[i];
  };
  auto fromState = [&](const ob::State* s) {
    Eigen::VectorXd q(n);
    for (int i = 0; i < n; ++i)
      q[i] = s->as<ob::RealVectorStateSpace::StateType>()->values[i];
    return q;
  };
  // Two scratch states for edge checks on Eigen waypoints.
  ob::ScopedState<> ea(space), eb(space);
  auto edgeFree = [&](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
    toState(a, ea.get());
    toState(b, eb.get());
    return si->checkMotion(ea.get(), eb.get());
  };
  // Certification of one edge at certify_resolution (both ends known free): conservative
  // advancement on the sphere checker, otherwise every state at that step in bisection order.
  const double certRes = options_.certify_resolution;
  auto certified = [&](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
    if (ctx->certifier) {
      toState(a, ea.get());
      toState(b, eb.get());
      return ctx->certifier->checkMotionAt(ea.get(), eb.get(), certRes);
    }
    // Every edge handed here passed OMPL's discrete validator, which checked the states j / nd
    // (nd = the space's validSegmentCount, edge_resolution apart): only the states between
    // them on the finer grid of nd * k steps (k = edge_resolution / certify_resolution,
    // rounded up) are new.
    toState(a, ea.get());
    toState(b, eb.get());
    const int nd = static_cast<int>(space->validSegmentCount(ea.get(), eb.get()));
    const int k =
        std::max(1, static_cast<int>(std::ceil(options_.edge_resolution / certRes - 1e-9)));
    const double steps = static_cast<double>(nd) * k;
    for (int m = 1; m < k; ++m) {
      for (int j = 0; j < nd; ++j) {
        if (!valid(a + (b - a) * ((j * k + m) / steps))) return false;
      }
    }
    return true;
  };
  // The greedy shortcut (from each kept waypoint jump to the farthest one reachable straight)
  // over `raw`, then the certification of the kept segments with repair: a shortcut that fails
  // is replaced by the raw waypoints it skipped. Returns false when a raw edge itself fails
  // certification (the path is not returned).
  auto finish = [&](const std::vector<Eigen::VectorXd>& raw, std::vector<Eigen::VectorXd>& out) {
    const auto ts = Clock::now();
    prof.initial_length = pathLength(raw);
    prof.initial_waypoints = static_cast<int>(raw.size());
    std::vector<std::size_t> kept{0};
    if (options_.simplify && raw.size() > 2) {
      const auto budgetEnd = ts + std::chrono::duration_cast<Clock::duration>(
                                      std::chrono::duration<double>(options_.simplify_budget));
      std::size_t i = 0;
      while (i + 1 < raw.size()) {
        std::size_t j = raw.size() - 1;
        if (options_.simplify_budget > 0 && Clock::now() > budgetEnd) {
          j = i + 1;  // out of budget: keep the remaining waypoints as they are
        } else {
          while (j > i + 1 && !edgeFree(raw[i], raw[j]))
            --j;
        }
        kept.push_back(j);
        i = j;
      }
    } else {
      for (std::size_t i = 1; i < raw.size(); ++i)
        kept.push_back(i);
    }
    const auto tc = Clock::now();
    prof.simplify += std::chrono::duration<double>(tc - ts).count();
    out.clear();
    out.push_back(raw.front());
    bool ok = true;
    for (std::size_t k = 1; k < kept.size() && ok; ++k) {
      const std::size_t a = kept[k - 1], b = kept[k];
      if (certRes <= 0 || certified(raw[a], raw[b])) {
        out.push_back(raw[b]);
        continue;
      }
      if (b == a + 1) {
        ok = false;
        break;
      }
      ++prof.repairs;
      for (std::size_t m = a + 1; m <= b; ++m) {
        if (!certified(raw[m - 1], raw[m])) {
          ok = false;
          break;
        }
        out.push_back(raw[m]);
      }
    }
    prof.certify += std::chrono::duration<double>(Clock::now() - tc).count();
    return ok;
  };
  MotionPlanResponse best;
  best.error_code = PlanErrorCode::kTimedOut;
  best.message = "no solution within allowed_planning_time";
  const auto deadline = t0 + std::chrono::duration_cast<Clock::duration>(
                                 std::chrono::duration<double>(req.allowed_planning_time));
  const auto tSetup = Clock::now();
  prof.setup = std::chrono::duration<double>(tSetup - tGoals).count();

  // Straight edges first: nearest goal first; a free one is the shortest path to that goal.
  bool direct = false;
  if (options_.direct_connect) {
    // Candidates: the checked goals (index k) and the deferred IK solutions (goals.size() + k).
    const std::size_t ng = goals.size();
    auto cand = [&](std::size_t k) -> const Eigen::VectorXd& {
      return k < ng ? goals[k] : deferred[k - ng];
    };
    std::vector<std::size_t> order(ng + deferred.size());
    for (std::size_t k = 0; k < order.size(); ++k)
      order[k] = k;
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return (cand(a) - start).squaredNorm() < (cand(b) - start).squaredNorm();
    });
    for (std::size_t c : order) {
      if (cancellable && cancelled()) return preempted("while trying the straight edge");
      if (c >= ng && !deferredValid(c - ng)) continue;
      const Eigen::VectorXd& goalQ = cand(c);
      // With conservative-advancement certification, the finer check alone (it relies on no
      // earlier check); discrete certification adds the states between the edge check's.
      const bool finer = ctx->certifier && certRes > 0 && certRes <= options_.edge_resolution;
      if (!finer && !edgeFree(start, goalQ)) continue;
      std::vector<Eigen::VectorXd> out;
      if (!finish({start, goalQ}, out)) continue;
      best.path = std::move(out);
      best.error_code = PlanErrorCode::kSuccess;
      best.message.clear();
      best.path_length = pathLength(best.path);
      direct = true;
      break;
    }
  }
  if (!direct && !resolveGoals()) {
    ctx->planner->clear();
    return fail(PlanErrorCode::kGoalInCollision, "every IK solution is in collision", t0);
  }
  const auto tDirect = Clock::now();
  prof.direct = std::chrono::duration<double>(tDirect - tSetup).count() - prof.certify;
  prof.solved_direct = direct;
  double solveTime = 0;
  int retries = 0;  // extra attempts after a path failed certification
  // max_state_checks: the collision queries made from here on (OMPL's search, every attempt).
  auto searchChecks = [&] {
    return ctx->validity->checks() + (ctx->certifier ? ctx->certifier->checks() : 0);
  };
  const long checksAtSearch = searchChecks();
  bool budgetHit = false;
  auto checksOverBudget = [&] {
    if (searchChecks() - checksAtSearch < req.max_state_checks) return false;
    budgetHit = true;
    return true;
  };
  for (int attempt = 0; !direct && attempt < req.num_planning_attempts; ++attempt) {
    if (cancellable && cancelled()) {
      ctx->planner->clear();
      return preempted(attempt == 0 ? "before the OMPL search" : "between planning attempts");
    }
    const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
    if (left <= 0 || budgetHit) break;
    const auto tSolve = Clock::now();
    auto pdef = std::make_shared<ob::ProblemDefinition>(si);
    ob::ScopedState<> st(space);
    toState(start, st.get());
    pdef->addStartState(st);
    if (goals.size() == 1) {
      auto goal = std::make_shared<ob::GoalState>(si);
      ob::ScopedState<> gs(space);
      toState(goals.front(), gs.get());
      goal->setState(gs);
      pdef->setGoal(goal);
    } else {
      auto goal = std::make_shared<ob::GoalStates>(si);
      for (const auto& q : goals) {
        ob::ScopedState<> gs(space);
        toState(q, gs.get());
        goal->addState(gs);
      }
      pdef->setGoal(goal);
    }
    const ob::PlannerPtr& planner = ctx->planner;
    planner->clear();
    planner->setProblemDefinition(pdef);
    if (!planner->isSetup()) planner->setup();
    const double budget = left / (req.num_planning_attempts - attempt);
    // The caller's cancellation is polled inside OMPL's loop through the termination condition
    // (evaluated on this thread at every iteration; no helper thread).
    ob::PlannerTerminationCondition ptc = ob::timedPlannerTerminationCondition(budget);
    if (cancellable)
      ptc = ob::plannerOrTerminationCondition(ptc, ob::PlannerTerminationCondition(cancelled));
    if (req.max_state_checks > 0) {
      ptc = ob::plannerOrTerminationCondition(
          ptc, ob::PlannerTerminationCondition([&] { return checksOverBudget(); }));
    }
    const ob::PlannerStatus status = planner->solve(ptc);
    solveTime += std::chrono::duration<double>(Clock::now() - tSolve).count();
    // A cancelled request wants no answer, not even one found just before the stop.
    if (cancellable && cancelled()) {
      planner->clear();
      return preempted("during the OMPL search");
    }
    if (status != ob::PlannerStatus::EXACT_SOLUTION) {
      if (status == ob::PlannerStatus::TIMEOUT ||
          status == ob::PlannerStatus::APPROXIMATE_SOLUTION) {
        continue;
      }
      best.error_code = PlanErrorCode::kPlanningFailed;
      best.message = "planner reported " + status.asString();
      continue;
    }
    auto* pg = pdef->getSolutionPath()->as<og::PathGeometric>();
    std::vector<Eigen::VectorXd> raw, out;
    raw.reserve(pg->getStateCount());
    for (const ob::State* k : pg->getStates())
      raw.push_back(fromState(k));
    if (!finish(raw, out)) {
      // An edge the planner accepted failed the finer re-check: never returned. Plan again
      // while time is left (a fresh tree), at most a few times.
      if (retries < 4) {
        ++retries;
        --attempt;
      }
      if (best.error_code != PlanErrorCode::kSuccess) {
        best.error_code = PlanErrorCode::kPlanningFailed;
        best.message = "every path found failed the re-check at certify_resolution";
      }
      continue;
    }
    const double len = pathLength(out);
    if (best.error_code != PlanErrorCode::kSuccess || len < best.path_length) {
      best.path = std::move(out);
      best.error_code = PlanErrorCode::kSuccess;
      best.message.clear();
      best.path_length = len;
    }
    if (req.num_planning_attempts == 1) break;
  }
  ctx->planner->clear();  // drop the trees now, not at the next request
  if (budgetHit && best.error_code == PlanErrorCode::kTimedOut)
    best.message = "no solution within max_state_checks (" + std::to_string(req.max_state_checks) +
                   " collision queries)";
  prof.solve = std::max(0.0, solveTime);
  // Goal states known free: the checked goals and the deferred IK solutions found free.
  best.goal_states =
      static_cast<int>(goals.size() + std::count(deferredFree.begin(), deferredFree.end(), 1));
  const auto tp = Clock::now();
  if (best.error_code == PlanErrorCode::kSuccess) {
    if (options_.blend_waypoints) {
      // Through the waypoints without stopping; blends that leave the free space become stops.
      BlendedTimingLimits lim;
      lim.maxVelocity = g.vmax;
      lim.maxAcceleration = g.amax;
      lim.velocityScaling = sv;
      lim.accelerationScaling = sa;
      lim.period = options_.trajectory_period;
      best.trajectory = blendedParametrizeChecked(best.path, g.names, lim, valid,
                                                  std::max(1e-3, 0.5 * options_.edge_resolution));
    } else {
      best.trajectory =
          timeParametrize(best.path, g.names, g.vmax, g.amax, sv, sa, options_.trajectory_period);
    }
  } else {
    best.path.clear();
  }
  const auto tEnd = Clock::now();
  prof.parametrize = std::chrono::duration<double>(tEnd - tp).count();
  prof.state_checks =
      preChecks + ctx->validity->checks() + (ctx->certifier ? ctx->certifier->checks() : 0);
  prof.motion_checks = static_cast<long>(mv->getValidMotionCount() + mv->getInvalidMotionCount());
  best.profile = prof;
  best.planning_time = std::chrono::duration<double>(tEnd - t0).count();
  return best;
}

JointTrajectory timeParametrize(const std::vector<Eigen::VectorXd>& path,
                                const std::vector<std::string>& names, const Eigen::VectorXd& vmax,
                                const Eigen::VectorXd& amax, double sv, double sa, double period) {
  JointTrajectory traj;
  traj.joint_names = names;
  if (path.empty()) return traj;
  const std::size_t n = static_cast<std::size_t>(path.front().size());
  // One law per segment, computed first so the points are allocated once (the points' own
  // vectors are the output format's; no temporaries beyond them).
  std::vector<double> len(n), vlim(n), alim(n);
  std::vector<Trapezoid> laws(path.size());
  std::size_t count = 1;
  for (std::size_t k = 1; k < path.size(); ++k) {
    // Path parameter s in [0, 1]: q = q_k-1 + s d; joint j moves at |d_j| s'.
    for (std::size_t j = 0; j < n; ++j) {
      len[j] = std::abs(path[k][j] - path[k - 1][j]);
      vlim[j] = vmax[j] * sv;
      alim[j] = amax[j] * sa;
    }
    laws[k] = Trapezoid::synchronized(len, vlim, alim);
    if (laws[k].length() > 0)
      count += std::max<std::size_t>(1, std::ceil(laws[k].duration() / period));
  }
  traj.points.resize(count);
  auto fill = [&](JointTrajectoryPoint& p, std::size_t k, double s, double sd, double sdd,
                  double t) {
    p.positions.resize(n);
    p.velocities.resize(n);
    p.accelerations.resize(n);
    for (std::size_t j = 0; j < n; ++j) {
      const double a = path[k - 1][j], d = path[k][j] - a;
      p.positions[j] = a + s * d;
      p.velocities[j] = sd * d;
      p.accelerations[j] = sdd * d;
    }
    p.time_from_start = t;
  };
  traj.points[0].positions.assign(path.front().data(), path.front().data() + n);
  traj.points[0].velocities.assign(n, 0.0);
  traj.points[0].accelerations.assign(n, 0.0);
  std::size_t out = 1;
  double t0 = 0.0;
  for (std::size_t k = 1; k < path.size(); ++k) {
    const Trapezoid& law = laws[k];
    if (law.length() <= 0) continue;  // repeated waypoint
    const double T = law.duration();
    const int steps = std::max(1, static_cast<int>(std::ceil(T / period)));
    for (int i = 1; i <= steps; ++i) {
      const double t = (i == steps) ? T : i * period;
      double s, sd, sdd;
      law.sample(t, s, sd, sdd);
      fill(traj.points[out++], k, s, sd, sdd, t0 + t);
    }
    t0 += T;
  }
  traj.points.resize(out);
  return traj;
}

JointTrajectory reversed(const JointTrajectory& t) {
  JointTrajectory r;
  r.joint_names = t.joint_names;
  if (t.points.empty()) return r;
  const double T = t.points.back().time_from_start;
  r.points.reserve(t.points.size());
  for (auto it = t.points.rbegin(); it != t.points.rend(); ++it) {
    JointTrajectoryPoint p = *it;
    p.time_from_start = T - it->time_from_start;
    for (double& v : p.velocities)
      v = -v;
    r.points.push_back(std::move(p));
  }
  return r;
}

}  // namespace fiore::planner
