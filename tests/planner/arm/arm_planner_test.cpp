// Arm planner: error codes, dense FCL re-check of planned paths, joint / velocity /
// acceleration limits along trajectories, time law properties, flower-approach problems.

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <random>
#include <thread>

#include "planner/arm/closed_form_ik.hpp"
#include "planner/arm/time_law.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "tests/planner/arm/approach_problems.hpp"

namespace fiore::planner {
namespace {

using testing::testWorld;

struct Fixture {
  CheckerPtr spheres, fcl;
  ArmPlanner planner;
  std::vector<int> armQ;
  AllowedMatrix ground;
};

const Fixture& fixture() {
  static const Fixture f = [] {
    const auto& w = testWorld();
    auto sp = makeSphereChecker(w.scene);
    Fixture x{sp,
              makeFclChecker(w.scene),
              ArmPlanner(sp, {}, closedFormIk(robots::ArmKinematics(w.robot.arm))),
              {},
              w.ground};
    for (int j : groupJointIndices(w.scene->robot(), w.scene->srdf(), "arm"))
      x.armQ.push_back(w.scene->robot().joints[j].qIndex);
    return x;
  }();
  return f;
}

const std::vector<testing::ApproachProblem>& problems() {
  static const std::vector<testing::ApproachProblem> p = [] {
    const auto& w = testWorld();
    auto ws = fixture().spheres->makeWorkspace();
    auto set =
        testing::approachProblemSet(w, closedFormIk(robots::ArmKinematics(w.robot.arm)), *ws);
    std::printf("approach problems: %zu placed, %d (flower, eta) without a base placement\n",
                set.problems.size(), set.unplaced);
    return set.problems;
  }();
  return p;
}

void expectTrajectoryWithinLimits(const MotionPlanResponse& r, double sv, double sa) {
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  ASSERT_FALSE(r.trajectory.points.empty());
  for (std::size_t j = 0; j < r.trajectory.joint_names.size(); ++j) {
    const Joint& jt = M.joints[M.jointIndex(r.trajectory.joint_names[j])];
    for (std::size_t k = 0; k < r.trajectory.points.size(); ++k) {
      const auto& p = r.trajectory.points[k];
      EXPECT_GE(p.positions[j], jt.limits.lower - 1e-9);
      EXPECT_LE(p.positions[j], jt.limits.upper + 1e-9);
      EXPECT_LE(std::abs(p.velocities[j]), jt.limits.velocity * sv + 1e-9);
      EXPECT_LE(std::abs(p.accelerations[j]), jt.limits.acceleration * sa + 1e-9);
      if (k > 0) {
        const auto& q = r.trajectory.points[k - 1];
        const double dt = p.time_from_start - q.time_from_start;
        ASSERT_GT(dt, 0.0);
        // Finite differences agree with the stated velocity bound.
        EXPECT_LE(std::abs(p.positions[j] - q.positions[j]) / dt, jt.limits.velocity * sv + 1e-6);
      }
    }
  }
}

TEST(TimeLaw, TrapezoidAndTriangle) {
  const auto law = TrapezoidLaw::fastest(1.0, 0.5, 1.0);
  EXPECT_NEAR(law.duration(), (1.0 * 1.0 + 0.25) / (1.0 * 0.5), 1e-12);  // eq. 4.59
  EXPECT_NEAR(law.s(law.duration()), 1.0, 1e-12);
  EXPECT_NEAR(law.s(law.rampTime()), 0.5 * 1.0 * 0.25, 1e-12);
  double prev = 0;
  for (double t = 0; t <= law.duration(); t += 1e-3) {
    EXPECT_LE(law.sd(t), 0.5 + 1e-12);
    EXPECT_GE(law.s(t), prev - 1e-12);
    prev = law.s(t);
  }
  const auto tri = TrapezoidLaw::fastest(0.1, 0.5, 1.0);  // 0.1 < V^2 / A = 0.25
  EXPECT_NEAR(tri.peakVelocity(), std::sqrt(0.1), 1e-12);
  EXPECT_NEAR(tri.duration(), 2 * std::sqrt(0.1), 1e-12);
  EXPECT_NEAR(tri.s(tri.duration() / 2), 0.05, 1e-12);
  const auto stretched = TrapezoidLaw::withDuration(0.3, 1.0, 2.0);
  EXPECT_NEAR(stretched.s(2.0), 0.3, 1e-12);
  EXPECT_NEAR(stretched.s(1.0), 0.15, 1e-9);
}

TEST(ArmPlanner, PlansHomeToStowCollisionFreeWithinLimits) {
  const auto& f = fixture();
  ASSERT_FALSE(problems().empty());
  MotionPlanRequest req = problems().front().request;
  req.goal = PlanGoal{};
  req.goal.kind = PlanGoal::Kind::kNamedState;
  req.goal.namedState = "stow";
  req.max_velocity_scaling_factor = 0.5;
  req.max_acceleration_scaling_factor = 0.3;
  const auto r = f.planner.plan(req);
  ASSERT_EQ(r.error_code, PlanErrorCode::kSuccess) << r.message;
  ASSERT_GE(r.path.size(), 2u);
  auto fclWs = f.fcl->makeWorkspace();
  EXPECT_TRUE(testing::denselyFree(req, r, f.armQ, *fclWs, f.ground));
  expectTrajectoryWithinLimits(r, 0.5, 0.3);
  EXPECT_EQ(r.trajectory.joint_names.size(), 6u);
  EXPECT_GT(r.trajectory.points.back().time_from_start, 0.0);
  for (const char* id : {"RRT", "KPIECE1", "BiEST"}) {
    req.planner_id = id;
    EXPECT_EQ(f.planner.plan(req).error_code, PlanErrorCode::kSuccess) << id;
  }
}

TEST(ArmPlanner, ErrorCodes) {
  const auto& f = fixture();
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  MotionPlanRequest base = problems().front().request;
  auto code = [&](const MotionPlanRequest& r) { return f.planner.plan(r).error_code; };
  MotionPlanRequest r = base;
  r.group_name = "tentacle";
  EXPECT_EQ(code(r), PlanErrorCode::kInvalidGroupName);
  r = base;
  r.start_state.X_MapBase.translation() =
      Vec3(w.world.data.truth.plants[0].base.x(), w.world.data.truth.plants[0].base.y(), 0);
  EXPECT_EQ(code(r), PlanErrorCode::kStartStateInCollision);
  r = base;
  r.goal.X_MapTip.translation() += Vec3(0, 0, 3.0);  // far above the reach
  EXPECT_EQ(code(r), PlanErrorCode::kNoIkSolution);
  r = base;
  r.goal = PlanGoal{};
  r.goal.kind = PlanGoal::Kind::kJoints;
  // Elbow folded into the upper arm and the tool pointing into the deck.
  const auto arm = groupJointIndices(M, w.scene->srdf(), "arm");
  const double goalQ[6] = {0.0, -0.3, 0.0, 0.0, 0.0, 0.0};
  for (int i = 0; i < 6; ++i)
    r.goal.joints[M.joints[arm[i]].name] = goalQ[i];
  const auto gc = f.planner.plan(r);
  EXPECT_TRUE(gc.error_code == PlanErrorCode::kGoalInCollision ||
              gc.error_code == PlanErrorCode::kInvalidGoalConstraints)
      << toString(gc.error_code);
  r.goal.joints.erase(r.goal.joints.begin());
  EXPECT_EQ(code(r), PlanErrorCode::kInvalidGoalConstraints);
  r = base;
  r.max_velocity_scaling_factor = 0;
  EXPECT_EQ(code(r), PlanErrorCode::kInvalidMotionPlan);
  r = base;
  r.goal = PlanGoal{};
  r.goal.namedState = "stow";
  r.planner_id = "NoSuchPlanner";
  EXPECT_EQ(code(r), PlanErrorCode::kPlanningFailed);
  r = base;
  r.start_state.q.resize(2);
  EXPECT_EQ(code(r), PlanErrorCode::kInvalidRobotState);
  EXPECT_STREQ(toString(PlanErrorCode::kNoIkSolution), "NO_IK_SOLUTION");
}

// Cooperative cancellation: polled before the search and inside OMPL's solve() through its
// termination condition; a cancelled request returns PREEMPTED and no path, whatever the search
// had found.
TEST(ArmPlanner, CancellationStopsPlanningWithPreempted) {
  const auto& f = fixture();
  // home -> stow is free in a straight line: with the straight edge on (off by default), no
  // search would run.
  ArmPlannerOptions searchOnly;
  searchOnly.direct_connect = false;
  const ArmPlanner planner(f.spheres, searchOnly);
  MotionPlanRequest base = problems().front().request;
  base.goal = PlanGoal{};
  base.goal.kind = PlanGoal::Kind::kNamedState;
  base.goal.namedState = "stow";

  // Never cancelling changes nothing.
  MotionPlanRequest r = base;
  int polls = 0;
  r.cancel = [&polls] {
    ++polls;
    return false;
  };
  const auto ok = planner.plan(r);
  EXPECT_EQ(ok.error_code, PlanErrorCode::kSuccess) << ok.message;
  EXPECT_GE(polls, 3);  // before the search, then inside OMPL's loop

  // Cancelled before anything: immediate PREEMPTED.
  std::atomic<bool> flag{true};
  r = base;
  r.cancel_flag = &flag;
  auto res = planner.plan(r);
  EXPECT_EQ(res.error_code, PlanErrorCode::kPreempted);
  EXPECT_STREQ(toString(res.error_code), "PREEMPTED");
  EXPECT_NE(res.message.find("before it started"), std::string::npos) << res.message;
  EXPECT_TRUE(res.path.empty());
  EXPECT_TRUE(res.trajectory.points.empty());

  // Cancelled at the first evaluation of OMPL's termination condition (the stages before the
  // search poll twice for a named-state goal): the search itself stops.
  r = base;
  int calls = 0;
  r.cancel = [&calls] { return ++calls > 2; };
  res = planner.plan(r);
  EXPECT_EQ(res.error_code, PlanErrorCode::kPreempted);
  EXPECT_NE(res.message.find("during the OMPL search"), std::string::npos) << res.message;
  EXPECT_TRUE(res.path.empty());

  // From another thread while RRT* (which uses all its time) plans with a 60 s budget: the
  // plan returns long before the budget.
  flag = false;
  r = base;
  r.planner_id = "RRTstar";
  r.allowed_planning_time = 60.0;
  r.cancel_flag = &flag;
  std::thread canceller([&flag] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    flag = true;
  });
  res = planner.plan(r);
  canceller.join();
  EXPECT_EQ(res.error_code, PlanErrorCode::kPreempted) << res.message;
  EXPECT_LT(res.planning_time, 30.0);

  // The planner stays usable after a cancellation (its cached OMPL context was cleared).
  const auto again = planner.plan(base);
  EXPECT_EQ(again.error_code, PlanErrorCode::kSuccess) << again.message;
}

TEST(ArmPlanner, FlowerApproachProblems) {
  const auto& f = fixture();
  const auto& all = problems();
  ASSERT_GE(all.size(), 200u);
  auto fclWs = f.fcl->makeWorkspace();
  auto ws = f.spheres->makeWorkspace();
  int ok = 0, tried = 0, dense = 0, badGoal = 0;
  for (std::size_t i = 0; i < all.size(); i += 7) {
    const auto& p = all[i];
    const auto r = f.planner.plan(p.request, *ws);
    ++tried;
    if (r.error_code == PlanErrorCode::kNoIkSolution ||
        r.error_code == PlanErrorCode::kGoalInCollision) {
      ++badGoal;  // the generated pre-grasp itself is unreachable or blocked: not a planner miss
      continue;
    }
    if (r.error_code != PlanErrorCode::kSuccess) {
      std::printf("  %s eta %.2f: %s %s\n", p.flowerId.c_str(), p.eta, toString(r.error_code),
                  r.message.c_str());
      continue;
    }
    ++ok;
    dense += testing::denselyFree(p.request, r, f.armQ, *fclWs, f.ground);
    expectTrajectoryWithinLimits(r, 1.0, 1.0);
  }
  std::printf(
      "flower approaches: %d problems, %d with no valid goal (IK / goal collision), %d / %d "
      "others solved, %d densely FCL-free\n",
      tried, badGoal, ok, tried - badGoal, dense);
  EXPECT_EQ(dense, ok);
  EXPECT_GE(ok, (tried - badGoal) * 95 / 100);
}

}  // namespace
}  // namespace fiore::planner

namespace fiore::planner {
namespace {

// The straight edge first: when it is taken the path is exactly start -> goal, densely free
// for FCL; without it OMPL searches (and the profile says so). Profile counts are real counts.
TEST(ArmPlanner, StraightEdgeFirstAndProfile) {
  const auto& f = fixture();
  auto fclWs = f.fcl->makeWorkspace();
  const IkFunction ik = closedFormIk(robots::ArmKinematics(testWorld().robot.arm));
  ArmPlannerOptions on, off;
  on.direct_connect = true;
  on.certify_resolution = 0.005;
  off.direct_connect = false;
  EXPECT_FALSE(ArmPlannerOptions{}.direct_connect) << "default: OMPL alone, as MoveIt";
  const ArmPlanner straight(f.spheres, on, ik), search(f.spheres, off, ik);
  int direct = 0;
  for (std::size_t i = 0; i < problems().size(); i += 25) {
    const auto& req = problems()[i].request;
    const auto r = straight.plan(req);
    ASSERT_EQ(r.error_code, PlanErrorCode::kSuccess) << r.message;
    EXPECT_TRUE(testing::denselyFree(req, r, f.armQ, *fclWs, f.ground)) << i;
    EXPECT_GT(r.profile.state_checks, 0);
    EXPECT_GE(r.goal_states, 1);
    if (r.profile.solved_direct) {
      ++direct;
      ASSERT_EQ(r.path.size(), 2u);
      for (std::size_t k = 0; k < f.armQ.size(); ++k)
        EXPECT_EQ(r.path.front()[static_cast<Eigen::Index>(k)], req.start_state.q[f.armQ[k]]);
      EXPECT_EQ(r.profile.solve, 0.0);
    }
    const auto s = search.plan(req);
    ASSERT_EQ(s.error_code, PlanErrorCode::kSuccess) << s.message;
    EXPECT_FALSE(s.profile.solved_direct);
    EXPECT_GT(s.profile.solve, 0.0);
    EXPECT_GT(s.profile.motion_checks, 0);
    EXPECT_TRUE(testing::denselyFree(req, s, f.armQ, *fclWs, f.ground)) << i;
    // The stages are disjoint parts of planning_time.
    for (const MotionPlanResponse* x : {&r, &s}) {
      const PlanProfile& p = x->profile;
      const double sum = p.validation + p.goals + p.setup + p.direct + p.solve + p.simplify +
                         p.certify + p.parametrize;
      EXPECT_LE(sum, x->planning_time + 1e-6);
      EXPECT_GE(sum, 0.5 * x->planning_time);
      EXPECT_GE(p.initial_length, x->path_length - 1e-9) << "simplification lengthened it";
    }
  }
  EXPECT_GT(direct, 0);
}

// Certification with repair: with edges checked only at their ends (edge_resolution 10 rad,
// on purpose) a straight edge between two free states can cut through an obstacle. Random
// joint-goal pairs at a flower stop whose ends are free and whose midpoint collides (FCL):
// without certification the planner returns the straight edge (colliding: counted and
// required, so the test exercises the certification); with certify_resolution = 2 mrad the
// returned paths must be densely FCL-free (or the plan fails).
TEST(ArmPlanner, CertificationCatchesWhatCoarseEdgesMiss) {
  const auto& f = fixture();
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  ArmPlannerOptions coarse;
  coarse.edge_resolution = 10.0;
  coarse.clearance_steps = false;
  coarse.direct_connect = true;
  ArmPlannerOptions certified = coarse;
  certified.certify_resolution = 0.002;
  const ArmPlanner loose(f.spheres, coarse), checked(f.spheres, certified);
  auto fclWs = f.fcl->makeWorkspace();
  const auto arm = groupJointIndices(M, w.scene->srdf(), "arm");
  std::mt19937_64 rng(7);
  QueryOptions qo;
  qo.allowed = &f.ground;
  int pairs = 0, looseColliding = 0, checkedSolved = 0;
  for (int trial = 0; trial < 4000 && pairs < 6; ++trial) {
    MotionPlanRequest req = problems()[static_cast<std::size_t>(trial) % 50].request;
    Eigen::VectorXd qa(static_cast<Eigen::Index>(arm.size())), qb = qa;
    for (std::size_t k = 0; k < arm.size(); ++k) {
      const auto& L = M.joints[arm[k]].limits;
      std::uniform_real_distribution<double> u(L.lower, L.upper);
      qa[static_cast<Eigen::Index>(k)] = u(rng);
      qb[static_cast<Eigen::Index>(k)] = u(rng);
    }
    auto at = [&](const Eigen::VectorXd& q) {
      RobotState st = req.start_state;
      for (std::size_t k = 0; k < arm.size(); ++k)
        st.q[M.joints[arm[k]].qIndex] = q[static_cast<Eigen::Index>(k)];
      return st;
    };
    if (fclWs->inCollision(at(qa), qo) || fclWs->inCollision(at(qb), qo) ||
        !fclWs->inCollision(at(0.5 * (qa + qb)), qo)) {
      continue;
    }
    // The sphere checker must see the ends free too (it is conservative: it may not).
    auto sphWs = f.spheres->makeWorkspace();
    if (sphWs->inCollision(at(qa), qo) || sphWs->inCollision(at(qb), qo)) continue;
    ++pairs;
    req.start_state = at(qa);
    req.goal = PlanGoal{};
    req.goal.kind = PlanGoal::Kind::kJoints;
    for (std::size_t k = 0; k < arm.size(); ++k)
      req.goal.joints[M.joints[arm[k]].name] = qb[static_cast<Eigen::Index>(k)];
    const auto x = loose.plan(req);
    if (x.error_code == PlanErrorCode::kSuccess)
      looseColliding += !testing::denselyFree(req, x, f.armQ, *fclWs, f.ground, 0.004);
    const auto y = checked.plan(req);
    if (y.error_code != PlanErrorCode::kSuccess) continue;
    ++checkedSolved;
    EXPECT_FALSE(y.profile.solved_direct);
    EXPECT_TRUE(testing::denselyFree(req, y, f.armQ, *fclWs, f.ground, 0.004)) << trial;
  }
  std::printf(
      "%d free pairs with a colliding midpoint: %d colliding paths without "
      "certification, %d certified plans (all densely free)\n",
      pairs, looseColliding, checkedSolved);
  ASSERT_GT(pairs, 0);
  EXPECT_GT(looseColliding, 0);
  EXPECT_GT(checkedSolved, 0);
}

}  // namespace
}  // namespace fiore::planner

namespace fiore::planner {
namespace {

bool samePath(const MotionPlanResponse& a, const MotionPlanResponse& b) {
  if (a.path.size() != b.path.size()) return false;
  for (std::size_t k = 0; k < a.path.size(); ++k) {
    if (a.path[k] != b.path[k]) return false;  // bit-identical, not approximately equal
  }
  return true;
}

// MotionPlanRequest::seed: the same seeded request gives the bit-identical path whatever was
// planned in between (unseeded and other-seed requests on the same cached OMPL context, which
// keeps its planner and samplers), for RRTConnect; other seeds give other searches. The search
// (OMPL, no straight edge) must really sample: problems whose raw path has more than two waypoints
// are counted and required.
TEST(ArmPlanner, SeededRequestsRepeatBitIdentically) {
  const auto& f = fixture();
  const ArmPlanner search(f.spheres, ArmPlannerOptions{},
                          closedFormIk(robots::ArmKinematics(testWorld().robot.arm)));
  auto ws = f.spheres->makeWorkspace();
  // KPIECE1 also repeated in two runs but differed in a third (arm_planner.hpp): not asserted.
  for (const char* id : {"RRTConnect"}) {
    int sampled = 0, differs = 0;
    for (std::size_t i = 3; i < problems().size() && sampled < 6; i += 11) {
      MotionPlanRequest req = problems()[i].request;
      req.planner_id = id;
      req.allowed_planning_time = 5.0;  // far beyond what these need: no search hits the clock
      req.seed = 1234 + i;
      const auto a = search.plan(req, *ws);
      if (a.error_code != PlanErrorCode::kSuccess || a.profile.initial_waypoints <= 2) continue;
      ++sampled;
      MotionPlanRequest other = req;
      other.seed.reset();
      (void)search.plan(other, *ws);  // advances the process-wide stream and the samplers
      other.seed = 99 + i;
      const auto c = search.plan(other, *ws);
      const auto b = search.plan(req, *ws);
      ASSERT_EQ(b.error_code, PlanErrorCode::kSuccess) << id << " " << i << ": " << b.message;
      EXPECT_TRUE(samePath(a, b)) << id << " problem " << i << ": same seed, other path";
      EXPECT_EQ(a.profile.initial_waypoints, b.profile.initial_waypoints) << id << " " << i;
      EXPECT_EQ(a.profile.initial_length, b.profile.initial_length) << id << " " << i;
      EXPECT_EQ(a.profile.state_checks, b.profile.state_checks) << id << " " << i;
      if (c.error_code != PlanErrorCode::kSuccess || !samePath(a, c) ||
          c.profile.state_checks != a.profile.state_checks)
        ++differs;
    }
    EXPECT_GE(sampled, 3) << id << ": too few problems needed a sampled search";
    EXPECT_GE(differs, 1) << id << ": another seed never changed the search";
  }
}

// max_state_checks: the search stops after that many collision queries with TIMED_OUT and a
// message naming the budget, long before the clock; the same seed and budget repeat the same
// outcome; a generous budget changes nothing against no budget (same seed). RRT with a short
// extension range, so the searches take many iterations (the budget is polled between them).
TEST(ArmPlanner, StateCheckBudgetStopsTheSearchReproducibly) {
  const auto& f = fixture();
  ArmPlannerOptions o;
  o.range = 0.05;
  const ArmPlanner search(f.spheres, o, closedFormIk(robots::ArmKinematics(testWorld().robot.arm)));
  auto ws = f.spheres->makeWorkspace();
  int sampled = 0;
  long most = 0;
  for (std::size_t i = 0; i < problems().size() && sampled < 4; i += 3) {
    MotionPlanRequest req = problems()[i].request;
    req.allowed_planning_time = 10.0;
    req.planner_id = "RRT";
    req.seed = 7 + i;
    const auto free = search.plan(req, *ws);
    if (free.error_code != PlanErrorCode::kSuccess) continue;
    most = std::max(most, free.profile.state_checks);
    if (free.profile.state_checks < 1000) continue;
    ++sampled;
    MotionPlanRequest roomy = req;
    roomy.max_state_checks = 100 * free.profile.state_checks;
    const auto r = search.plan(roomy, *ws);
    ASSERT_EQ(r.error_code, PlanErrorCode::kSuccess) << r.message;
    EXPECT_TRUE(samePath(free, r)) << i;
    MotionPlanRequest tight = req;
    tight.max_state_checks = free.profile.state_checks / 10;
    const auto t1 = search.plan(tight, *ws);
    const auto t2 = search.plan(tight, *ws);
    EXPECT_EQ(t1.error_code, PlanErrorCode::kTimedOut) << i;
    EXPECT_NE(t1.message.find("max_state_checks"), std::string::npos) << t1.message;
    EXPECT_LT(t1.planning_time, 2.0);
    EXPECT_EQ(t1.error_code, t2.error_code);
    EXPECT_EQ(t1.profile.state_checks, t2.profile.state_checks);
    // The budget binds within one OMPL iteration: a handful of edges past it at most.
    EXPECT_LT(t1.profile.state_checks, free.profile.state_checks / 2);
  }
  EXPECT_GE(sampled, 2) << "searches needed at most " << most << " collision queries";
}

// A reversed trajectory retraces the path backwards in the same time: its velocities agree with
// its own positions' finite differences (independent of how it was built), and reversing twice
// gives the original back.
TEST(ArmPlanner, ReversedTrajectoryRetracesThePathBackwards) {
  std::vector<Eigen::VectorXd> path(3, Eigen::VectorXd::Zero(6));
  path[1] << 0.4, -0.3, 0.2, 0.0, 0.5, -0.1;
  path[2] << 0.9, -0.1, 0.6, 0.3, 0.2, 0.4;
  const std::vector<std::string> names = {"j1", "j2", "j3", "j4", "j5", "j6"};
  const Eigen::VectorXd vmax = Eigen::VectorXd::Constant(6, 1.5);
  const Eigen::VectorXd amax = Eigen::VectorXd::Constant(6, 3.0);
  const JointTrajectory t = timeParametrize(path, names, vmax, amax, 1.0, 1.0, 0.001);
  ASSERT_GT(t.points.size(), 100u);
  const JointTrajectory r = reversed(t);
  ASSERT_EQ(r.points.size(), t.points.size());
  EXPECT_EQ(r.joint_names, names);
  EXPECT_DOUBLE_EQ(r.points.front().time_from_start, 0.0);
  EXPECT_DOUBLE_EQ(r.points.back().time_from_start, t.points.back().time_from_start);
  for (int j = 0; j < 6; ++j) {
    EXPECT_DOUBLE_EQ(r.points.front().positions[j], path[2][j]);
    EXPECT_DOUBLE_EQ(r.points.back().positions[j], path[0][j]);
  }
  double worst = 0;
  for (std::size_t k = 1; k < r.points.size(); ++k) {
    const auto& a = r.points[k - 1];
    const auto& b = r.points[k];
    const double dt = b.time_from_start - a.time_from_start;
    ASSERT_GT(dt, 0.0) << "point " << k;
    if (dt < 1e-4) continue;  // segment ends sampled twice
    for (int j = 0; j < 6; ++j) {
      const double fd = (b.positions[j] - a.positions[j]) / dt;
      worst = std::max(worst, std::abs(fd - 0.5 * (a.velocities[j] + b.velocities[j])));
    }
  }
  EXPECT_LT(worst, 0.01);  // rad/s, 1 ms samples of a 3 rad/s^2 law
  const JointTrajectory back = reversed(r);
  for (std::size_t k = 0; k < t.points.size(); ++k) {
    EXPECT_NEAR(back.points[k].time_from_start, t.points[k].time_from_start, 1e-12);
    for (int j = 0; j < 6; ++j) {
      EXPECT_EQ(back.points[k].positions[j], t.points[k].positions[j]);
      EXPECT_EQ(back.points[k].velocities[j], t.points[k].velocities[j]);
    }
  }
  EXPECT_TRUE(reversed(JointTrajectory{}).points.empty());
}

}  // namespace
}  // namespace fiore::planner
