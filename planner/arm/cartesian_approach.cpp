#include "planner/arm/cartesian_approach.hpp"

#include <algorithm>
#include <cmath>
#include <set>

#include "core/error.hpp"
#include "planner/common/trapezoid.hpp"
#include "robots/kinematics/euler_zyz.hpp"

namespace fiore::planner {

using robots::Joints6;
using robots::Mat6;
using Vec6 = Eigen::Matrix<double, 6, 1>;

const char* toString(OrientationPath p) {
  return p == OrientationPath::kZyz ? "zyz" : "axis_angle";
}

namespace {

double wrapPi(double a) {
  return std::remainder(a, 2.0 * M_PI);
}

// Rotation vector (axis * angle) of R; the angle in [0, pi].
Vec3 rotationLog(const Mat3& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() < 1e-12 ? Vec3::Zero() : Vec3(aa.axis() * aa.angle());
}

double segmentDistance(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 d = b - a;
  const double l2 = d.squaredNorm();
  const double u = l2 > 0 ? std::clamp((p - a).dot(d) / l2, 0.0, 1.0) : 0.0;
  return (p - (a + u * d)).norm();
}

CartesianApproachResponse fail(CartesianApproachResponse r, PlanErrorCode code, std::string msg) {
  r.error_code = code;
  r.message = std::move(msg);
  return r;
}

}  // namespace

CartesianApproach::CartesianApproach(CheckerPtr checker, robots::ArmKinematics kinematics,
                                     CartesianApproachOptions options)
    : checker_(std::move(checker)), kin_(std::move(kinematics)), options_(options) {
  if (!checker_) throw Error(ErrorCode::kInvalidArgument, "cartesian approach", "checker", "null");
  const auto& o = options_;
  for (double v :
       {o.maxToolSpeed, o.maxToolAcceleration, o.maxOrientationRate, o.maxOrientationAcceleration,
        o.controlRate, o.manipulabilityThreshold, o.positionTolerance, o.orientationTolerance}) {
    if (!(std::isfinite(v) && v > 0))
      throw Error(ErrorCode::kInvalidArgument, "cartesian approach", "options",
                  "limits, rate, threshold and tolerances must be finite and > 0");
  }
  if (!(o.positionGain >= 0 && o.orientationGain >= 0 && o.maxDamping >= 0 && o.settleTime >= 0))
    throw Error(ErrorCode::kInvalidArgument, "cartesian approach", "options",
                "gains, damping and settleTime must be >= 0");
}

CartesianApproachResponse CartesianApproach::plan(const CartesianApproachRequest& req) const {
  auto ws = checker_->makeWorkspace();
  return plan(req, *ws);
}

CartesianApproachResponse CartesianApproach::plan(const CartesianApproachRequest& req,
                                                  CollisionWorkspace& ws) const {
  CartesianApproachResponse res;
  const CollisionScene& S = checker_->scene();
  const Model& M = S.robot();
  const CartesianApproachOptions& o = options_;

  // --- group: a 6-joint chain whose base / tip are DH frames 0 / 6 --------------------------
  const PlanningGroup* group = S.srdf().findGroup(req.group_name);
  if (!group || group->chains.empty())
    return fail(std::move(res), PlanErrorCode::kInvalidGroupName,
                "no chain group '" + req.group_name + "'");
  std::vector<int> joints;
  try {
    joints = groupJointIndices(M, S.srdf(), req.group_name);
  } catch (const Error& e) {
    return fail(std::move(res), PlanErrorCode::kInvalidGroupName, e.what());
  }
  if (joints.size() != 6)
    return fail(std::move(res), PlanErrorCode::kInvalidGroupName,
                "group '" + req.group_name + "' does not have the arm's 6 joints");
  const int chainBase = M.linkIndex(group->chains.front().first);

  // --- request -----------------------------------------------------------------------------
  try {
    S.validate(req.start_state, "cartesian approach start_state");
  } catch (const Error& e) {
    return fail(std::move(res), PlanErrorCode::kInvalidRobotState, e.what());
  }
  const double sv = req.max_velocity_scaling_factor, sa = req.max_acceleration_scaling_factor;
  if (!(sv > 0 && sv <= 1) || !(sa > 0 && sa <= 1))
    return fail(std::move(res), PlanErrorCode::kInvalidMotionPlan,
                "scaling factors must be in (0, 1]");
  if (!allFinite(req.X_MapGoal))
    return fail(std::move(res), PlanErrorCode::kInvalidGoalConstraints, "non-finite goal pose");

  Joints6 q, lower, upper, vlim;
  std::array<int, 6> qIndex{};
  res.trajectory.joint_names.resize(6);
  for (int i = 0; i < 6; ++i) {
    const Joint& j = M.joints[joints[i]];
    qIndex[i] = j.qIndex;
    res.trajectory.joint_names[i] = j.name;
    q[i] = req.start_state.q[j.qIndex];
    lower[i] = j.limits.hasPosition ? j.limits.lower : -M_PI;
    upper[i] = j.limits.hasPosition ? j.limits.upper : M_PI;
    vlim[i] = (j.limits.velocity > 0 ? j.limits.velocity : 1.0) * sv;
  }
  if ((q - lower).minCoeff() < -1e-9 || (upper - q).minCoeff() < -1e-9)
    return fail(std::move(res), PlanErrorCode::kInvalidRobotState,
                "start: arm outside its joint limits");

  std::vector<Pose> X(M.links.size());
  S.kinematics().linkPoses(req.start_state, X.data());
  const Pose X_MapArm = X[chainBase];
  const Pose X_ArmGoal = X_MapArm.inverse() * req.X_MapGoal;
  if (kin_.inverse(X_ArmGoal).empty())
    return fail(std::move(res), PlanErrorCode::kNoIkSolution,
                "goal pose: " + kin_.explainNoSolution(X_ArmGoal));

  // --- path (4.52, 4.54) and time law (4.57-4.61) -------------------------------------------
  const Pose X_ArmStart = kin_.forward(q);
  const Vec3 p_i = X_ArmStart.translation(), p_g = X_ArmGoal.translation();
  const Mat3 R_i = X_ArmStart.linear(), R_g = X_ArmGoal.linear();
  const Vec3 dp = p_g - p_i;
  res.path_length = dp.norm();
  res.orientation_angle = rotationLog(R_g * R_i.transpose()).norm();
  robots::Zyz zi = robots::zyzFromRotation(R_i), zg = robots::zyzFromRotation(R_g);
  auto nearSingular = [&](const robots::Zyz& z) {
    return std::min(std::abs(z.theta), std::abs(M_PI - z.theta)) < o.zyzSingularMargin;
  };
  Vec3 dPhi = Vec3::Zero(), axis = Vec3::UnitZ();
  double orientationLength = 0;
  if (nearSingular(zi) || nearSingular(zg)) {
    res.orientation_path = OrientationPath::kAxisAngle;
    const Vec3 r = rotationLog(R_g * R_i.transpose());
    orientationLength = r.norm();
    if (orientationLength > 0) axis = r / orientationLength;
  } else {
    res.orientation_path = OrientationPath::kZyz;
    // Nearest copy of the goal angles: theta stays in (0, pi) on the positive branch.
    dPhi = Vec3(wrapPi(zg.phi - zi.phi), zg.theta - zi.theta, wrapPi(zg.psi - zi.psi));
    orientationLength = dPhi.norm();
  }
  const double lengths[2] = {res.path_length, orientationLength};
  const double vmax[2] = {o.maxToolSpeed * sv, o.maxOrientationRate * sv};
  const double amax[2] = {o.maxToolAcceleration * sa, o.maxOrientationAcceleration * sa};
  const Trapezoid law = Trapezoid::synchronized(lengths, vmax, amax);
  const double T = law.duration();
  res.duration = T;

  // --- control loop (4.36, Fig. 4.23) -------------------------------------------------------
  AllowedCollisions allowed = req.allowed;
  const AllowedCollisions ground = groundContacts(S);
  for (const auto& e : ground.entries())
    allowed.allow(e.first, e.second);
  const AllowedMatrix acm(S, allowed);
  QueryOptions qo;
  qo.allowed = &acm;
  RobotState state = req.start_state;

  const double dt = 1.0 / o.controlRate;
  const double vTool = o.maxToolSpeed * sv;
  const double w0 = o.manipulabilityThreshold, lmax2 = o.maxDamping * o.maxDamping;
  const std::size_t expected = static_cast<std::size_t>((T + o.settleTime) / dt) + 2;
  res.trajectory.points.reserve(expected);
  res.min_manipulability = std::numeric_limits<double>::infinity();
  Joints6 qdPrev = Joints6::Zero();
  double shPrev = 0;
  for (std::size_t k = 0;; ++k) {
    const double t = static_cast<double>(k) * dt;
    // Desired pose and twist at t.
    const double sh = law.length() > 0 ? law.s(t) : 1.0, shd = law.sd(t);
    const Vec3 p_d = p_i + sh * dp, v_d = shd * dp;
    Mat3 R_d;
    Vec3 w_d;
    if (res.orientation_path == OrientationPath::kZyz) {
      const robots::Zyz z{zi.phi + sh * dPhi.x(), zi.theta + sh * dPhi.y(), zi.psi + sh * dPhi.z()};
      R_d = robots::rotationFromZyz(z);
      w_d = robots::zyzRateToAngularVelocity(z) * (shd * dPhi);
    } else {
      R_d = Eigen::AngleAxisd(sh * orientationLength, axis).toRotationMatrix() * R_i;
      w_d = axis * (shd * orientationLength);
    }
    // Measured pose (the encoders' q through the forward kinematics).
    const auto F = kin_.frames(q);
    const Vec3 p = F[6].translation();
    const Mat3 R = F[6].linear();
    const Vec3 e_p = p_d - p, e_o = rotationLog(R_d * R.transpose());
    res.max_path_deviation = std::max(res.max_path_deviation, segmentDistance(p, p_i, p_g));

    for (int i = 0; i < 6; ++i)
      state.q[qIndex[i]] = q[i];
    if (o.checkCollisions && ws.inCollision(state, qo)) {
      ws.collidingPairs(state, res.contacts, qo);
      const std::string who = res.contacts.empty() ? "" : ": " + describe(S, res.contacts.front());
      res.fraction = shPrev;
      if (k == 0)
        return fail(std::move(res), PlanErrorCode::kStartStateInCollision,
                    "start in collision" + who);
      if (sh >= 1.0 - 1e-9)
        return fail(std::move(res), PlanErrorCode::kGoalInCollision,
                    "grasp pose in collision" + who);
      return fail(std::move(res), PlanErrorCode::kInvalidMotionPlan,
                  "approach blocked at " + std::to_string(static_cast<int>(100 * shPrev)) +
                      " % of the path" + who);
    }
    shPrev = sh;

    const double ep = e_p.norm(), eo = e_o.norm();
    const bool done = t >= T && ep <= o.positionTolerance && eo <= o.orientationTolerance;
    Vec6 v;
    v << v_d + o.positionGain * e_p, w_d + o.orientationGain * e_o;
    const double lin = v.head<3>().norm();
    if (lin > vTool) v *= vTool / lin;  // feedback must not push the tool over its limit

    Mat6 J;
    for (int i = 0; i < 6; ++i) {
      const Vec3 zax = F[i].linear().col(2);
      J.block<3, 1>(0, i) = zax.cross(p - F[i].translation());
      J.block<3, 1>(3, i) = zax;
    }
    const double w = std::abs(J.determinant());
    res.min_manipulability = std::min(res.min_manipulability, w);
    Joints6 qd = Joints6::Zero();
    if (!done) {
      if (w < w0) {
        const double lambda2 = lmax2 * (1 - w / w0) * (1 - w / w0);
        res.max_damping = std::max(res.max_damping, std::sqrt(lambda2));
        qd = J.transpose() * (J * J.transpose() + lambda2 * Mat6::Identity()).ldlt().solve(v);
      } else {
        qd = J.partialPivLu().solve(v);
      }
      const double over = (qd.cwiseAbs().array() / vlim.array()).maxCoeff();
      if (over > 1) qd /= over;  // keep the direction, slow the whole step
      if (!qd.allFinite()) qd.setZero();
    }
    res.max_tool_speed = std::max(res.max_tool_speed, (J.topRows<3>() * qd).norm());

    JointTrajectoryPoint pt;
    pt.positions.assign(q.data(), q.data() + 6);
    pt.velocities.assign(qd.data(), qd.data() + 6);
    const Joints6 acc = k == 0 ? Joints6::Zero() : Joints6((qd - qdPrev) / dt);
    pt.accelerations.assign(acc.data(), acc.data() + 6);
    pt.time_from_start = t;
    res.trajectory.points.push_back(std::move(pt));
    qdPrev = qd;

    if (done) {
      res.final_position_error = ep;
      res.final_orientation_error = eo;
      res.fraction = 1.0;
      res.error_code = PlanErrorCode::kSuccess;
      return res;
    }
    if (t > T + o.settleTime) {
      res.final_position_error = ep;
      res.final_orientation_error = eo;
      res.fraction = sh;
      return fail(std::move(res), PlanErrorCode::kTimedOut,
                  "goal tolerance not reached " + std::to_string(o.settleTime) +
                      " s after the time law ended (position error " + std::to_string(ep) +
                      " m, orientation error " + std::to_string(eo) + " rad)");
    }
    // The low-level joint controller as an integrator.
    const Joints6 next = q + qd * dt;
    for (int i = 0; i < 6; ++i) {
      if (next[i] < lower[i] - 1e-9 || next[i] > upper[i] + 1e-9) {
        res.fraction = sh;
        return fail(std::move(res), PlanErrorCode::kInvalidMotionPlan,
                    "joint '" + res.trajectory.joint_names[i] + "' would leave its limits at " +
                        std::to_string(static_cast<int>(100 * sh)) + " % of the path");
      }
    }
    q = next;
  }
}

AllowedCollisions graspAllowedCollisions(const CollisionScene& scene,
                                         const std::vector<std::string>& targetObjects,
                                         const std::string& gripperGroup) {
  AllowedCollisions out;
  const Model& M = scene.robot();
  // The end-effector as one rigid body: the gripper joints' links, the link they are mounted
  // on, and everything fixed to those (the blade's edge, tool0, the wrist flange, the camera).
  // The bloom sits beyond the cut point, so at the grasp it reaches the flange and camera too.
  std::set<int> links;
  for (int j : groupJointIndices(M, scene.srdf(), gripperGroup)) {
    links.insert(M.joints[j].childLink);
    links.insert(M.joints[j].parentLink);
  }
  for (bool grew = true; grew;) {
    grew = false;
    for (const Joint& j : M.joints) {
      if (j.type != JointType::kFixed) continue;
      const bool p = links.count(j.parentLink) > 0, c = links.count(j.childLink) > 0;
      if (p != c) {
        links.insert(p ? j.childLink : j.parentLink);
        grew = true;
      }
    }
  }
  for (int l : links)
    for (const auto& obj : targetObjects)
      out.allow(M.links[l].name, obj);
  return out;
}

}  // namespace fiore::planner
