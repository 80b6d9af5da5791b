#pragma once
// Flower-approach planning problems from the default world's ground truth (tests and benches).
// For every ripe flower and eta in {0.30, 0.35, 0.40} m the goal is the pre-grasp tool pose eta
// in front of the cut point along the approach from its aisle (horizontal, toward the bed,
// camera above the jaws); the grasp pose is the same orientation at the cut point.
// Base placement (lateral approach, heading +x): candidates over the stand-off from the tub
// (the closest allowed, platform side 0.10 m from the tub, then up to 0.25 m further) and the
// shoulder's x offset from the cut point (0, +-0.1, +-0.2, +-0.3 m), cheapest first; the first
// where the start is free, the pre-grasp has a collision-free IK solution and the grasp has an
// in-limit IK solution wins. Flowers with no such base are counted, not generated.
// Start: the SRDF "home" arm state, gripper open.

#include <algorithm>
#include <vector>

#include "planner/arm/arm_planner.hpp"
#include "tests/planner/collision/test_world.hpp"

namespace fiore::planner::testing {

struct ApproachProblem {
  std::string flowerId;
  double eta = 0.3;
  MotionPlanRequest request;
  Pose X_MapGrasp = Pose::Identity();  // tool0 at the cut point
};

struct ApproachProblemSet {
  std::vector<ApproachProblem> problems;
  int unplaced = 0;  // (flower, eta) with no base candidate meeting the rule
};

inline ApproachProblemSet approachProblemSet(const TestWorld& w, const IkFunction& ik,
                                             CollisionWorkspace& ws) {
  ApproachProblemSet out;
  const Model& M = w.scene->robot();
  const auto& srdf = w.scene->srdf();
  const auto arm = groupJointIndices(M, srdf, "arm");
  const auto grip = groupJointIndices(M, srdf, "gripper");
  const auto& spec = w.world.data.spec;
  const double halfWidth = 0.28;  // platform half width (DESIGN.md section 4)
  const Pose X_BaseArm = w.robot.X_Base_ArmBase;
  RobotState home = w.scene->defaultState();
  const Eigen::VectorXd look = namedStatePositions(M, srdf, "home", arm);
  for (std::size_t i = 0; i < arm.size(); ++i)
    home.q[M.joints[arm[i]].qIndex] = look[i];
  const Eigen::VectorXd open = namedStatePositions(M, srdf, "open", grip);
  for (std::size_t i = 0; i < grip.size(); ++i)
    home.q[M.joints[grip[i]].qIndex] = open[i];
  struct Candidate {
    double dx, extra;
  };
  std::vector<Candidate> cands;
  for (double dx : {0.0, -0.1, 0.1, -0.2, 0.2, -0.3, 0.3}) {
    for (double extra : {0.0, 0.05, 0.10, 0.15, 0.20, 0.25})
      cands.push_back({dx, extra});
  }
  std::stable_sort(cands.begin(), cands.end(), [](const Candidate& a, const Candidate& b) {
    return std::abs(a.dx) + a.extra < std::abs(b.dx) + b.extra;
  });
  QueryOptions o;
  o.allowed = &w.ground;
  for (const auto& f : w.world.data.truth.flowers) {
    if (!f.ripe) continue;
    const worlds::PlantTruth* plant = nullptr;
    for (const auto& p : w.world.data.truth.plants) {
      if (p.id == f.plantId) plant = &p;
    }
    if (!plant) continue;
    const auto& aisle = w.world.data.floorMap.aisles.at(static_cast<std::size_t>(f.aisle));
    const double side = aisle.yCenter > plant->base.y() ? 1.0 : -1.0;
    const double closest = plant->base.y() + side * (0.5 * spec.beds.tubWidth + 0.10 + halfWidth);
    const Vec3 u(0, -side, 0);  // from the robot toward the bed
    Mat3 R;
    R.col(2) = u;
    R.col(1) = -Vec3::UnitZ();
    R.col(0) = R.col(1).cross(R.col(2));
    Pose X_MapGrasp = Pose::Identity();
    X_MapGrasp.linear() = R;
    X_MapGrasp.translation() = f.cutPoint;
    for (double eta : {0.30, 0.35, 0.40}) {
      Pose X_MapPre = X_MapGrasp;
      X_MapPre.translation() = f.cutPoint - eta * u;
      bool placed = false;
      for (const Candidate& c : cands) {
        RobotState s = home;
        s.X_MapBase.translation() =
            Vec3(f.cutPoint.x() - X_BaseArm.translation().x() + c.dx, closest + side * c.extra, 0);
        const double y = s.X_MapBase.translation().y();
        if (y < aisle.yMin + halfWidth || y > aisle.yMax - halfWidth)
          continue;  // the platform must stay on the aisle floor
        if (ws.inCollision(s, o)) continue;
        const Pose X_MapArm = s.X_MapBase * X_BaseArm;
        if (ik(X_MapArm.inverse() * X_MapGrasp).empty()) continue;
        bool freeGoal = false;
        for (const Eigen::VectorXd& q : ik(X_MapArm.inverse() * X_MapPre)) {
          RobotState g = s;
          for (std::size_t i = 0; i < arm.size(); ++i)
            g.q[M.joints[arm[i]].qIndex] = q[static_cast<Eigen::Index>(i)];
          if (!ws.inCollision(g, o)) {
            freeGoal = true;
            break;
          }
        }
        if (!freeGoal) continue;
        ApproachProblem pr;
        pr.flowerId = f.id;
        pr.eta = eta;
        pr.X_MapGrasp = X_MapGrasp;
        MotionPlanRequest& r = pr.request;
        r.start_state = s;
        r.goal.kind = PlanGoal::Kind::kToolPose;
        r.goal.X_MapTip = X_MapPre;
        r.allowed_planning_time = 1.0;
        out.problems.push_back(pr);
        placed = true;
        break;
      }
      out.unplaced += !placed;
    }
  }
  return out;
}

// Re-check a planned path densely (joint step `step`, L2) with an exact workspace.
inline bool denselyFree(const MotionPlanRequest& req, const MotionPlanResponse& res,
                        const std::vector<int>& qIndex, CollisionWorkspace& exact,
                        const AllowedMatrix& acm, double step = 0.002) {
  QueryOptions o;
  o.allowed = &acm;
  RobotState s = req.start_state;
  for (std::size_t k = 1; k < res.path.size(); ++k) {
    const Eigen::VectorXd d = res.path[k] - res.path[k - 1];
    const int n = std::max(1, static_cast<int>(std::ceil(d.norm() / step)));
    for (int i = 0; i <= n; ++i) {
      const Eigen::VectorXd q = res.path[k - 1] + (static_cast<double>(i) / n) * d;
      for (std::size_t j = 0; j < qIndex.size(); ++j)
        s.q[qIndex[j]] = q[j];
      if (exact.inCollision(s, o)) return false;
    }
  }
  return true;
}

}  // namespace fiore::planner::testing
