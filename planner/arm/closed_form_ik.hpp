#pragma once
// Adapter: fiore_mm's closed-form IK (robots/kinematics) as the planner's IkFunction. The only
// place in planner/arm that knows the arm has six joints.

#include "planner/arm/arm_planner.hpp"
#include "robots/kinematics/arm_kinematics.hpp"

namespace fiore::planner {

// X_ChainBaseTip = X_ArmBase_Tool0; returns every in-limit solution (up to 8).
inline IkFunction closedFormIk(const robots::ArmKinematics& kinematics) {
  return [kinematics](const Pose& X) {
    std::vector<Eigen::VectorXd> out;
    for (const auto& s : kinematics.inverse(X))
      out.push_back(Eigen::VectorXd(s.q));
    return out;
  };
}

}  // namespace fiore::planner
