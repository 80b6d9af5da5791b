// Cartesian approach (thesis 4.4.1 path + trapezoid, 4.4.2 kinematic control): goal accuracy,
// straightness, joint / velocity limits, tool speed, the ZYZ singularity, a blocked approach,
// a near-singular goal under damped least squares, the flower approaches of the default world.

#include <gtest/gtest.h>

#include <cstdio>

#include "planner/arm/cartesian_approach.hpp"
#include "planner/arm/closed_form_ik.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "robots/kinematics/euler_zyz.hpp"
#include "tests/planner/arm/approach_problems.hpp"

namespace fiore::planner {
namespace {

using robots::Joints6;
using testing::testWorld;

struct Setup {
  CheckerPtr fcl, spheres;
  robots::ArmKinematics kin;
  std::vector<int> armQ;
  int armBase = -1;
};

const Setup& setup() {
  static const Setup s = [] {
    const auto& w = testWorld();
    Setup x{makeFclChecker(w.scene),
            makeSphereChecker(w.scene),
            robots::ArmKinematics(w.robot.arm),
            {},
            w.scene->robot().linkIndex("arm_base_link")};
    for (int j : groupJointIndices(w.scene->robot(), w.scene->srdf(), "arm"))
      x.armQ.push_back(w.scene->robot().joints[j].qIndex);
    return x;
  }();
  return s;
}

CartesianApproachOptions toolLimits() {
  CartesianApproachOptions o;
  o.maxToolSpeed = testWorld().robot.maxToolSpeed;
  o.maxToolAcceleration = testWorld().robot.maxToolAcceleration;
  return o;
}

Pose armBaseInMap(const RobotState& s) {
  std::vector<Pose> X(testWorld().scene->robot().links.size());
  testWorld().scene->kinematics().linkPoses(s, X.data());
  return X[setup().armBase];
}

Joints6 armQ(const std::vector<double>& v) {
  return Joints6(Eigen::Map<const Joints6>(v.data()));
}

// Checks every property the approach promises on a successful response.
void expectGoodApproach(const CartesianApproachRequest& req, const CartesianApproachResponse& r,
                        double speedLimit) {
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  ASSERT_EQ(r.error_code, PlanErrorCode::kSuccess) << r.message;
  ASSERT_GE(r.trajectory.points.size(), 2u);
  const Pose X_MapArm = armBaseInMap(req.start_state);
  const Pose X_ArmGoal = X_MapArm.inverse() * req.X_MapGoal;
  const auto& pts = r.trajectory.points;
  const Vec3 a = setup().kin.forward(armQ(pts.front().positions)).translation();
  const Vec3 b = X_ArmGoal.translation();
  // Goal within 1 mm / 0.5 deg.
  const Pose X_end = setup().kin.forward(armQ(pts.back().positions));
  EXPECT_LE((X_end.translation() - b).norm(), 1e-3);
  EXPECT_LE(Eigen::AngleAxisd(X_end.linear().transpose() * X_ArmGoal.linear()).angle(),
            0.5 * M_PI / 180);
  Vec3 prev = a;
  for (std::size_t k = 0; k < pts.size(); ++k) {
    const Vec3 p = setup().kin.forward(armQ(pts[k].positions)).translation();
    // Straight within 1 mm: distance from the segment a-b.
    const Vec3 d = b - a;
    const double u =
        d.squaredNorm() > 0 ? std::clamp((p - a).dot(d) / d.squaredNorm(), 0.0, 1.0) : 0.0;
    EXPECT_LE((p - (a + u * d)).norm(), 1e-3) << "step " << k;
    for (int j = 0; j < 6; ++j) {
      const Joint& jt = M.joints[M.jointIndex(r.trajectory.joint_names[j])];
      EXPECT_GE(pts[k].positions[j], jt.limits.lower - 1e-9);
      EXPECT_LE(pts[k].positions[j], jt.limits.upper + 1e-9);
      EXPECT_LE(std::abs(pts[k].velocities[j]),
                jt.limits.velocity * req.max_velocity_scaling_factor + 1e-9);
      ASSERT_TRUE(std::isfinite(pts[k].velocities[j]));
    }
    if (k > 0) {
      const double dt = pts[k].time_from_start - pts[k - 1].time_from_start;
      ASSERT_GT(dt, 0.0);
      // Tool speed from the recorded positions (finite differences) within the limit.
      EXPECT_LE((p - prev).norm() / dt, speedLimit * 1.01) << "step " << k;
    }
    prev = p;
  }
  EXPECT_LE(r.max_tool_speed, speedLimit * 1.01);
}

// An arm configuration of the home base pose of the first approach problem.
CartesianApproachRequest requestFrom(const Joints6& q, const Pose& X_ArmGoal) {
  static const RobotState base = [] {
    return testing::approachProblemSet(testWorld(), closedFormIk(setup().kin),
                                       *setup().spheres->makeWorkspace())
        .problems.front()
        .request.start_state;
  }();
  CartesianApproachRequest req;
  req.start_state = base;
  for (int i = 0; i < 6; ++i)
    req.start_state.q[setup().armQ[i]] = q[i];
  req.X_MapGoal = armBaseInMap(req.start_state) * X_ArmGoal;
  return req;
}

TEST(CartesianApproach, TranslationAndRotationOnTheZyzPath) {
  const Joints6 q0 = (Joints6() << 0.0, 1.4, -0.7, 0.2, 0.87, 1.2).finished();
  Pose X_goal = setup().kin.forward(q0);
  X_goal.translation() += Vec3(0.12, -0.05, 0.04);
  X_goal.linear() = Eigen::AngleAxisd(0.4, Vec3(1, 2, -1).normalized()) * X_goal.linear();
  const CartesianApproachRequest req = requestFrom(q0, X_goal);
  const CartesianApproach ap(setup().fcl, setup().kin, toolLimits());
  const auto r = ap.plan(req);
  EXPECT_EQ(r.orientation_path, OrientationPath::kZyz);
  expectGoodApproach(req, r, 0.5);
  EXPECT_NEAR(r.path_length, std::sqrt(0.12 * 0.12 + 0.05 * 0.05 + 0.04 * 0.04), 1e-9);
  EXPECT_NEAR(r.orientation_angle, 0.4, 1e-9);
  // Slower when scaled.
  CartesianApproachRequest slow = req;
  slow.max_velocity_scaling_factor = 0.3;
  const auto rs = ap.plan(slow);
  expectGoodApproach(slow, rs, 0.15);
  EXPECT_GT(rs.duration, r.duration);
}

TEST(CartesianApproach, ZyzSingularGoalUsesAxisAngle) {
  // With q4 = 0 the approach axis tilts by q2 + q3 + q5 from straight down (the stow pose):
  // start 0.3 rad off, goal exactly down (theta = pi in ZYZ, the Euler singularity).
  const Joints6 qa = (Joints6() << 0.0, 1.4, -0.7, 0.0, -0.4, 1.5707963267948966).finished();
  const Pose Xa = setup().kin.forward(qa);
  const Vec3 za = Xa.linear().col(2);
  ASSERT_GT(za.dot(-Vec3::UnitZ()), std::cos(0.35));
  Pose goal = Xa;
  goal.linear() =
      Eigen::AngleAxisd(std::acos(za.dot(-Vec3::UnitZ())), za.cross(-Vec3::UnitZ()).normalized()) *
      Xa.linear();
  goal.translation() += Vec3(0.05, 0.02, -0.05);
  ASSERT_NEAR(robots::zyzFromRotation(goal.linear()).theta, M_PI, 1e-6);
  const CartesianApproachRequest req = requestFrom(qa, goal);
  CartesianApproachOptions o = toolLimits();
  o.checkCollisions = false;  // a kinematic case: the tool may dip into the deck's spheres
  const CartesianApproach ap(setup().fcl, setup().kin, o);
  const auto r = ap.plan(req);
  EXPECT_EQ(r.orientation_path, OrientationPath::kAxisAngle) << toString(r.orientation_path);
  expectGoodApproach(req, r, 0.5);
}

TEST(CartesianApproach, BlockedApproachNamesTheObstacle) {
  const Joints6 q0 = (Joints6() << 0.0, 1.4, -0.7, 0.0, 0.87, 1.5707963267948966).finished();
  Pose X_goal = setup().kin.forward(q0);
  const Vec3 dir = X_goal.linear().col(2);  // along the approach axis
  X_goal.translation() += 0.25 * dir;
  CartesianApproachRequest req = requestFrom(q0, X_goal);
  const Pose X_MapArm = armBaseInMap(req.start_state);
  SceneObject box;
  box.name = "test/crate";
  Geometry g;
  g.shape.type = ShapeType::kBox;
  g.shape.size = Vec3(0.06, 0.06, 0.06);
  box.geometries.push_back(g);
  box.X_MapObject = Pose::Identity();
  box.X_MapObject.translation() =
      X_MapArm * (setup().kin.forward(q0).translation() + 0.15 * dir + Vec3(0, 0, 0));
  const auto scene = testWorld().scene->withObject(box);
  const CartesianApproach ap(makeFclChecker(scene), setup().kin, toolLimits());
  const auto r = ap.plan(req);
  EXPECT_EQ(r.error_code, PlanErrorCode::kInvalidMotionPlan) << r.message;
  ASSERT_FALSE(r.contacts.empty());
  EXPECT_EQ(r.contacts.front().object, *scene->findObject("test/crate"));
  EXPECT_NE(r.message.find("test/crate"), std::string::npos) << r.message;
  EXPECT_GT(r.fraction, 0.1);
  EXPECT_LT(r.fraction, 0.9);
  // Allowed for the whole arm and gripper: the same approach goes through.
  for (const auto& l : testWorld().scene->robotLinks())
    req.allowed.allow(l.name, "test/crate");
  EXPECT_EQ(ap.plan(req).error_code, PlanErrorCode::kSuccess);
  // Out of reach and a bad group.
  CartesianApproachRequest far = req;
  far.X_MapGoal.translation() += Vec3(0, 0, 2.0);
  EXPECT_EQ(ap.plan(far).error_code, PlanErrorCode::kNoIkSolution);
  far = req;
  far.group_name = "gripper";
  EXPECT_EQ(ap.plan(far).error_code, PlanErrorCode::kInvalidGroupName);
}

TEST(CartesianApproach, NearSingularGoalUsesDampingWithoutBlowUp) {
  // Wrist singularity: q5 -> 0 puts joint axes 4 and 6 in line.
  const Joints6 q0 = (Joints6() << 0.1, 1.3, -0.6, 0.4, 0.3, 1.0).finished();
  const Joints6 qs = (Joints6() << 0.1, 1.3, -0.6, 0.4, 0.001, 1.0).finished();
  const Pose X_goal = setup().kin.forward(qs);
  const CartesianApproachRequest req = requestFrom(q0, X_goal);
  const CartesianApproach ap(setup().fcl, setup().kin, toolLimits());
  const auto r = ap.plan(req);
  std::printf(
      "near-singular: %s, min |det J| %.2e, max lambda %.3f, final errors %.2e m %.2e rad\n",
      toString(r.error_code), r.min_manipulability, r.max_damping, r.final_position_error,
      r.final_orientation_error);
  EXPECT_GT(r.max_damping, 0.0);
  EXPECT_LT(r.min_manipulability, 0.1 * std::abs(setup().kin.geometricJacobian(q0).determinant()));
  expectGoodApproach(req, r, 0.5);
}

TEST(CartesianApproach, FlowerApproachesOfTheDefaultWorld) {
  const auto& w = testWorld();
  const Model& M = w.scene->robot();
  const IkFunction ik = closedFormIk(setup().kin);
  auto placeWs = setup().spheres->makeWorkspace();
  const auto set = testing::approachProblemSet(w, ik, *placeWs);
  const CartesianApproach ap(setup().fcl, setup().kin, toolLimits());
  auto ws = setup().fcl->makeWorkspace();
  QueryOptions o;
  o.allowed = &w.ground;
  int tried = 0, ok = 0, blocked = 0, jointLimited = 0, other = 0;
  for (std::size_t i = 0; i < set.problems.size(); i += 5) {
    const auto& p = set.problems[i];
    CartesianApproachRequest req;
    req.start_state = p.request.start_state;
    const Pose X_MapArm = armBaseInMap(req.start_state);
    // Start at the pre-grasp on the grasp's IK branch: the collision-free pre-grasp solution
    // nearest to any in-limit grasp solution (another branch may hit the joint limits on the
    // way in).
    const auto graspQ = ik(X_MapArm.inverse() * p.X_MapGrasp);
    bool found = false;
    double best = 1e9;
    RobotState start = req.start_state;
    for (const auto& q : ik(X_MapArm.inverse() * p.request.goal.X_MapTip)) {
      RobotState s = req.start_state;
      for (int k = 0; k < 6; ++k)
        s.q[setup().armQ[k]] = q[k];
      if (ws->inCollision(s, o)) continue;
      for (const auto& g : graspQ) {
        if ((q - g).norm() >= best) continue;
        best = (q - g).norm();
        start = s;
        found = true;
      }
    }
    if (!found) continue;
    req.start_state = start;
    req.X_MapGoal = p.X_MapGrasp;
    const std::string plant = p.flowerId.substr(0, p.flowerId.rfind('_'));
    req.allowed = graspAllowedCollisions(
        *w.scene, {plant + "/" + p.flowerId, plant + "/" + p.flowerId + "_peduncle"});
    ++tried;
    const auto r = ap.plan(req, *ws);
    if (r.error_code == PlanErrorCode::kSuccess) {
      ++ok;
      expectGoodApproach(req, r, 0.5);
    } else if (!r.contacts.empty()) {
      ++blocked;  // a leaf or stem on the line: named, and the fraction is reported
      if (blocked <= 8) std::printf("  blocked: %s\n", r.message.c_str());
      EXPECT_NE(r.message.find(" -- "), std::string::npos) << r.message;
    } else if (r.error_code == PlanErrorCode::kInvalidMotionPlan &&
               r.message.find("limits") != std::string::npos) {
      ++jointLimited;  // the straight line leaves the joint range: reported, not executed
    } else {
      ++other;
      std::printf("  %s eta %.2f: %s %s\n", p.flowerId.c_str(), p.eta, toString(r.error_code),
                  r.message.c_str());
    }
  }
  (void)M;
  std::printf(
      "flower approaches: %d tried, %d reached the grasp, %d blocked by the plant, %d leave the "
      "joint limits, %d other\n",
      tried, ok, blocked, jointLimited, other);
  EXPECT_GT(tried, 30);
  EXPECT_EQ(other, 0);
  EXPECT_LE(jointLimited, tried / 10);
  // About half the straight approaches of the default world brush a leaf mesh (rigid here,
  // flexible in the greenhouse): they are reported with the leaf named, not executed.
  EXPECT_GE(ok, tried / 3);
}

}  // namespace
}  // namespace fiore::planner
