#include "planner/arm/arm_planner.hpp"

#include <chrono>
#include <cmath>
#include <random>

#include "core/error.hpp"
#include "planner/arm/time_law.hpp"

#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/goals/GoalState.h>
#include <ompl/base/goals/GoalStates.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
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

using Clock = std::chrono::steady_clock;

// Validity of a group configuration: the rest of the robot stays as in the start state.
class GroupValidity final : public ob::StateValidityChecker {
 public:
  GroupValidity(const ob::SpaceInformationPtr& si, CollisionWorkspace& ws, RobotState base,
                std::vector<int> qIndex, QueryOptions options)
      : ob::StateValidityChecker(si),
        ws_(ws),
        scratch_(std::move(base)),
        qIndex_(std::move(qIndex)),
        options_(options) {}
  bool isValid(const ob::State* s) const override {
    const double* v = s->as<ob::RealVectorStateSpace::StateType>()->values;
    for (std::size_t i = 0; i < qIndex_.size(); ++i)
      scratch_.q[qIndex_[i]] = v[i];
    return !ws_.inCollision(scratch_, options_);
  }

 private:
  CollisionWorkspace& ws_;
  mutable RobotState scratch_;
  std::vector<int> qIndex_;
  QueryOptions options_;
};

ob::PlannerPtr makePlanner(const std::string& id, const ob::SpaceInformationPtr& si, double range) {
  ob::PlannerPtr p;
  if (id == "RRTConnect" || id.empty()) {
    auto r = std::make_shared<og::RRTConnect>(si);
    if (range > 0) r->setRange(range);
    p = r;
  } else if (id == "RRT") {
    auto r = std::make_shared<og::RRT>(si);
    if (range > 0) r->setRange(range);
    p = r;
  } else if (id == "RRTstar") {
    auto r = std::make_shared<og::RRTstar>(si);
    if (range > 0) r->setRange(range);
    p = r;
  } else if (id == "LazyRRT") {
    p = std::make_shared<og::LazyRRT>(si);
  } else if (id == "TRRT") {
    p = std::make_shared<og::TRRT>(si);
  } else if (id == "BiTRRT") {
    p = std::make_shared<og::BiTRRT>(si);
  } else if (id == "PRM") {
    p = std::make_shared<og::PRM>(si);
  } else if (id == "LazyPRM") {
    p = std::make_shared<og::LazyPRM>(si);
  } else if (id == "KPIECE1") {
    p = std::make_shared<og::KPIECE1>(si);
  } else if (id == "BKPIECE1") {
    p = std::make_shared<og::BKPIECE1>(si);
  } else if (id == "LBKPIECE1") {
    p = std::make_shared<og::LBKPIECE1>(si);
  } else if (id == "EST") {
    p = std::make_shared<og::EST>(si);
  } else if (id == "BiEST") {
    p = std::make_shared<og::BiEST>(si);
  } else if (id == "SBL") {
    p = std::make_shared<og::SBL>(si);
  }
  return p;
}

struct GroupInfo {
  std::vector<int> joints;  // model joint indices
  std::vector<int> qIndex;
  std::vector<std::string> names;
  Eigen::VectorXd lower, upper, vmax, amax;
  int chainBase = -1, tip = -1;  // model link indices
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

  // --- group -------------------------------------------------------------------------------
  const PlanningGroup* group = S.srdf().findGroup(req.group_name);
  if (!group) {
    return fail(PlanErrorCode::kInvalidGroupName, "no group '" + req.group_name + "'", t0);
  }
  GroupInfo g;
  try {
    g.joints = groupJointIndices(M, S.srdf(), req.group_name);
  } catch (const Error& e) {
    return fail(PlanErrorCode::kInvalidGroupName, e.what(), t0);
  }
  if (g.joints.empty()) {
    return fail(PlanErrorCode::kInvalidGroupName, "group '" + req.group_name + "' has no joints",
                t0);
  }
  const int n = static_cast<int>(g.joints.size());
  g.lower.resize(n);
  g.upper.resize(n);
  g.vmax.resize(n);
  g.amax.resize(n);
  for (int i = 0; i < n; ++i) {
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
  AllowedCollisions allowed = req.allowed;
  const AllowedCollisions ground = groundContacts(S);
  for (const auto& e : ground.entries())
    allowed.allow(e.first, e.second);
  const AllowedMatrix acm(S, allowed);
  QueryOptions qo;
  qo.allowed = &acm;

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
  auto valid = [&](const Eigen::VectorXd& q) {
    for (int i = 0; i < n; ++i)
      probe.q[g.qIndex[i]] = q[i];
    return !ws.inCollision(probe, qo);
  };
  auto inBounds = [&](const Eigen::VectorXd& q) {
    return ((q - g.lower).array() >= -1e-9).all() && ((q - g.upper).array() <= 1e-9).all();
  };

  // --- goals -------------------------------------------------------------------------------
  std::vector<Eigen::VectorXd> goals;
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
    for (int k = 0; k <= options_.tolerance_samples && goals.empty(); ++k) {
      Pose X_MapTip = G.X_MapTip;
      if (k > 0) {  // inside the tolerance box / cone, only when the exact pose gives nothing
        X_MapTip.translation() +=
            G.positionTolerance * Vec3(u(rng), u(rng), u(rng)) / std::sqrt(3.0);
        const Vec3 axis = Vec3(u(rng), u(rng), u(rng)).normalized();
        X_MapTip.linear() =
            Eigen::AngleAxisd(G.orientationTolerance * std::abs(u(rng)), axis) * X_MapTip.linear();
      }
      for (const Eigen::VectorXd& q : ik_(X_MapChainBase.inverse() * X_MapTip)) {
        if (q.size() != n || !inBounds(q)) continue;
        ++solutions;
        if (valid(q)) goals.push_back(q);
      }
    }
    if (solutions == 0)
      return fail(PlanErrorCode::kNoIkSolution, "no IK solution for the goal pose", t0);
    if (goals.empty()) {
      return fail(PlanErrorCode::kGoalInCollision, "every IK solution is in collision", t0);
    }
  }

  // --- OMPL --------------------------------------------------------------------------------
  auto space = std::make_shared<ob::RealVectorStateSpace>(n);
  ob::RealVectorBounds bounds(n);
  for (int i = 0; i < n; ++i) {
    bounds.setLow(i, g.lower[i]);
    bounds.setHigh(i, g.upper[i]);
  }
  space->setBounds(bounds);
  auto si = std::make_shared<ob::SpaceInformation>(space);
  si->setStateValidityChecker(
      std::make_shared<GroupValidity>(si, ws, req.start_state, g.qIndex, qo));
  // Edge states every edge_resolution (L2, rad): OMPL counts segments as a fraction of the
  // space's largest extent.
  si->setStateValidityCheckingResolution(
      std::min(1.0, options_.edge_resolution / space->getMaximumExtent()));
  si->setup();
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
  MotionPlanResponse best;
  best.error_code = PlanErrorCode::kTimedOut;
  best.message = "no solution within allowed_planning_time";
  const auto deadline = t0 + std::chrono::duration_cast<Clock::duration>(
                                 std::chrono::duration<double>(req.allowed_planning_time));
  for (int attempt = 0; attempt < req.num_planning_attempts; ++attempt) {
    const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
    if (left <= 0) break;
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
    ob::PlannerPtr planner = makePlanner(req.planner_id, si, options_.range);
    if (!planner) {
      return fail(PlanErrorCode::kPlanningFailed, "unknown planner_id '" + req.planner_id + "'",
                  t0);
    }
    planner->setProblemDefinition(pdef);
    planner->setup();
    const double budget = left / (req.num_planning_attempts - attempt);
    const ob::PlannerStatus status = planner->solve(budget);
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
    og::PathGeometric path(*pg);
    if (options_.simplify) {
      og::PathSimplifier ps(si);
      ps.reduceVertices(path);
      // Greedy shortcut: from each kept waypoint jump to the farthest one reachable straight.
      std::vector<ob::State*>& s = path.getStates();
      std::vector<ob::State*> kept{s.front()};
      std::size_t i = 0;
      while (i + 1 < s.size()) {
        std::size_t j = s.size() - 1;
        while (j > i + 1 && !si->checkMotion(s[i], s[j]))
          --j;
        kept.push_back(s[j]);
        i = j;
      }
      std::vector<Eigen::VectorXd> wp;
      for (auto* k : kept)
        wp.push_back(fromState(k));
      best.path = wp;
    } else {
      best.path.clear();
      for (auto* k : path.getStates())
        best.path.push_back(fromState(k));
    }
    const double len = pathLength(best.path);
    if (best.error_code != PlanErrorCode::kSuccess || len < best.path_length) {
      best.error_code = PlanErrorCode::kSuccess;
      best.message.clear();
      best.path_length = len;
    }
    if (req.num_planning_attempts == 1) break;
  }
  best.goal_states = static_cast<int>(goals.size());
  if (best.error_code == PlanErrorCode::kSuccess) {
    best.trajectory =
        timeParametrize(best.path, g.names, g.vmax, g.amax, sv, sa, options_.trajectory_period);
  } else {
    best.path.clear();
  }
  best.planning_time = std::chrono::duration<double>(Clock::now() - t0).count();
  return best;
}

JointTrajectory timeParametrize(const std::vector<Eigen::VectorXd>& path,
                                const std::vector<std::string>& names, const Eigen::VectorXd& vmax,
                                const Eigen::VectorXd& amax, double sv, double sa, double period) {
  JointTrajectory traj;
  traj.joint_names = names;
  if (path.empty()) return traj;
  const int n = static_cast<int>(path.front().size());
  auto push = [&](const Eigen::VectorXd& q, const Eigen::VectorXd& v, const Eigen::VectorXd& a,
                  double t) {
    JointTrajectoryPoint p;
    p.positions.assign(q.data(), q.data() + n);
    p.velocities.assign(v.data(), v.data() + n);
    p.accelerations.assign(a.data(), a.data() + n);
    p.time_from_start = t;
    traj.points.push_back(std::move(p));
  };
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n);
  push(path.front(), zero, zero, 0.0);
  double t0 = 0.0;
  for (std::size_t k = 1; k < path.size(); ++k) {
    const Eigen::VectorXd d = path[k] - path[k - 1];
    // Path parameter s in [0, 1]: q = q_k-1 + s d; joint j moves at |d_j| s'.
    double V = std::numeric_limits<double>::infinity(), A = V;
    for (int j = 0; j < n; ++j) {
      if (std::abs(d[j]) < 1e-12) continue;
      V = std::min(V, vmax[j] * sv / std::abs(d[j]));
      A = std::min(A, amax[j] * sa / std::abs(d[j]));
    }
    if (!std::isfinite(V)) continue;  // repeated waypoint
    const TrapezoidLaw law = TrapezoidLaw::fastest(1.0, V, A);
    const double T = law.duration();
    const int steps = std::max(1, static_cast<int>(std::ceil(T / period)));
    for (int i = 1; i <= steps; ++i) {
      const double t = (i == steps) ? T : i * period;
      push(path[k - 1] + law.s(t) * d, law.sd(t) * d, law.sdd(t) * d, t0 + t);
    }
    t0 += T;
  }
  return traj;
}

}  // namespace fiore::planner
