// `fiore kin fk|ik`: arm kinematics of fiore_mm (limits from robots/), JSON on stdout.
#include "apps/kin_commands.hpp"

#include <cmath>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "apps/exit_codes.hpp"
#include "core/error.hpp"
#include "core/geometry.hpp"
#include "robots/kinematics/arm_kinematics.hpp"
#include "robots/kinematics/euler_zyz.hpp"
#include "robots/robot_description.hpp"

namespace fiore::apps {

namespace {

using nlohmann::json;
using robots::Joints6;

void checkVector(const std::vector<double>& v, size_t n, const std::string& what) {
  if (v.size() != n) {
    throw Error(ErrorCode::kInvalidArgument, "fiore kin", what,
                "needs " + std::to_string(n) + " values, got " + std::to_string(v.size()));
  }
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) {
      throw Error(ErrorCode::kInvalidArgument, "fiore kin", what + "[" + std::to_string(i) + "]",
                  "must be finite");
    }
  }
}

Joints6 toJoints(const std::vector<double>& v) {
  Joints6 q;
  for (int i = 0; i < 6; ++i)
    q[i] = v[i];
  return q;
}

json vec(const Eigen::VectorXd& v) {
  return std::vector<double>(v.data(), v.data() + v.size());
}

json poseJson(const Pose& X) {
  const Quat q(X.linear());
  const auto xyzw = xyzwFromQuat(q.normalized());
  const robots::Zyz e = robots::zyzFromRotation(X.linear());
  return {{"position", vec(X.translation())},
          {"quaternion_xyzw", xyzw},
          {"rpy", vec(rpyFromRotation(X.linear()))},
          {"zyz", {e.phi, e.theta, e.psi}}};
}

json jointNames(const robots::RobotDescription& d) {
  return std::vector<std::string>(d.armJointNames.begin(), d.armJointNames.end());
}

}  // namespace

int kinFk(const KinFkOptions& options) {
  checkVector(options.q, 6, "q");
  const auto d = robots::loadRobotDescription();
  const robots::ArmKinematics kin(d.arm);
  const Joints6 q = toJoints(options.q);
  json out = {{"frame", "arm_base_link"},
              {"joint_names", jointNames(d)},
              {"q", options.q},
              {"within_limits", kin.withinLimits(q)},
              {"tool0", poseJson(kin.forward(q))}};
  std::cout << out.dump(2) << "\n";
  return kExitOk;
}

int kinIk(const KinIkOptions& options) {
  checkVector(options.position, 3, "xyz");
  Pose X = Pose::Identity();
  X.translation() = Vec3(options.position[0], options.position[1], options.position[2]);
  if (!options.quaternion.empty()) {
    checkVector(options.quaternion, 4, "quat");
    X.linear() = quatFromXyzw({options.quaternion[0], options.quaternion[1], options.quaternion[2],
                               options.quaternion[3]})
                     .toRotationMatrix();
  } else {
    checkVector(options.rpy, 3, "rpy");
    X.linear() = rotationFromRpy(options.rpy[0], options.rpy[1], options.rpy[2]);
  }
  robots::IkQuery query;
  query.filterLimits = !options.ignoreLimits;
  if (!options.seed.empty()) {
    checkVector(options.seed, 6, "seed");
    query.seed = toJoints(options.seed);
  }
  const auto d = robots::loadRobotDescription();
  const robots::ArmKinematics kin(d.arm);
  const auto solutions = kin.inverse(X, query);
  if (solutions.empty()) {
    std::fprintf(stderr, "fiore: no IK solution: %s\n", kin.explainNoSolution(X, query).c_str());
    return kExitNoSolution;
  }
  json list = json::array();
  for (const auto& s : solutions) {
    const Pose Y = kin.forward(s.q);
    const double dp = (Y.translation() - X.translation()).norm();
    const double dr = Eigen::AngleAxisd(Mat3(Y.linear().transpose() * X.linear())).angle();
    list.push_back({{"q", vec(s.q)},
                    {"shoulder", s.shoulderFront ? "front" : "back"},
                    {"elbow", s.elbowUp ? "up" : "down"},
                    {"wrist_flip", s.wristFlip},
                    {"within_limits", kin.withinLimits(s.q)},
                    {"fk_position_error", dp},
                    {"fk_rotation_error", dr}});
  }
  json out = {{"frame", "arm_base_link"},  {"joint_names", jointNames(d)},
              {"target", poseJson(X)},     {"limits_applied", query.filterLimits},
              {"count", solutions.size()}, {"solutions", list}};
  std::cout << out.dump(2) << "\n";
  return kExitOk;
}

}  // namespace fiore::apps
