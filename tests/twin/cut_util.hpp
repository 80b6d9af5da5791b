#pragma once
// Tool placements for cutting and grasping tests: inverse kinematics onto a flower's peduncle.
#include <optional>

#include "robots/kinematics/arm_kinematics.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/twin.hpp"

namespace fiore::twin::testing::cut {

struct CutPose {
  Pose2D base;
  robots::Joints6 q;
};

// The peduncle crosses the blade plane (tool0 y = 0.02) here, in tool0 coordinates.
// kOnTarget: the tool point, between the jaws and inside the blade's swept sector
// (pivot (0.03, -0.04) in x-z, edge reach 0.080 m, 0.95 rad). kOff: 2 cm beyond the blade
// tip's reach (0.106 m from the pivot along the same direction), ahead of the jaw tips.
inline const Vec3 kOnTarget(0.0, 0.02, 0.0);
inline const Vec3 kOff(0.03 - 0.106 * 0.6, 0.02, -0.04 + 0.106 * 0.8);

// Tool pose that runs the peduncle along tool0 -y (blade side toward the stem), crossing the
// blade plane at pTool, with a horizontal approach from the aisle.
inline Pose cutToolPose(const worlds::FlowerTruth& f, const Vec3& pTool) {
  const Vec3 y = -f.peduncleAxis;
  Vec3 z0 = f.aisle == f.bed ? Vec3(0, 1, 0) : Vec3(0, -1, 0);  // from the aisle to the bed
  Vec3 z = (z0 - z0.dot(y) * y).normalized();
  Pose X = Pose::Identity();
  X.linear().col(0) = y.cross(z);
  X.linear().col(1) = y;
  X.linear().col(2) = z;
  // The jaws centre on the ground-truth cut point; the blade then crosses 2 cm nearer the stem
  // (centring the blade on it would put the jaws into the bloom's collision cylinder).
  X.translation() = f.cutPoint - X.linear() * Vec3(pTool.x(), 0.0, pTool.z());
  return X;
}

inline std::optional<CutPose> solveCut(const worlds::FlowerTruth& f, const Vec3& pTool) {
  const auto& R = robotDescription();
  robots::ArmKinematics kin(R.arm);
  const Pose X_Map_Tool = cutToolPose(f, pTool);
  const double side = f.aisle == f.bed ? 1.0 : -1.0;  // bed lies at +y of its lower aisle
  for (double by : {0.55, 0.5, 0.45, 0.6}) {
    for (double dx : {0.0, -0.05, 0.05, -0.1, 0.1}) {
      CutPose c;
      c.base = {f.cutPoint.x() - R.X_Base_ArmBase.translation().x() + dx,
                f.cutPoint.y() - side * by, 0.0};
      Pose X_Map_Base = Pose::Identity();
      X_Map_Base.translation() = Vec3(c.base.x, c.base.y, 0);
      const Pose X_Arm_Tool = (X_Map_Base * R.X_Base_ArmBase).inverse() * X_Map_Tool;
      robots::IkQuery q;
      q.seed = robots::Joints6(0, 1.4, -0.7, 0, 0.87, 1.57);
      const auto sols = kin.inverse(X_Arm_Tool, q);
      if (!sols.empty()) {
        c.q = sols.front().q;
        return c;
      }
    }
  }
  return std::nullopt;
}

// First male-open flower of the small world the arm can reach for a cut.
inline const worlds::FlowerTruth* reachableFlower(std::optional<CutPose>* pose) {
  for (const auto& f : smallWorld().data.truth.flowers) {
    if (f.type != worlds::FlowerType::kMaleOpen) continue;
    *pose = solveCut(f, kOnTarget);
    if (*pose && solveCut(f, kOff)) return &f;
  }
  return nullptr;
}

// Arm solutions that put tool0 at X_Map_Tool with the base where `c` puts it (seeded at c.q).
inline std::vector<robots::IkSolution> armSolutionsAt(const CutPose& c, const Pose& X_Map_Tool) {
  const auto& R = robotDescription();
  Pose X_Map_Base = Pose::Identity();
  X_Map_Base.translation() = Vec3(c.base.x, c.base.y, 0);
  robots::IkQuery query;
  query.seed = c.q;
  return robots::ArmKinematics(R.arm).inverse(
      (X_Map_Base * R.X_Base_ArmBase).inverse() * X_Map_Tool, query);
}

inline void placeAt(Twin& twin, const CutPose& c) {
  twin.setBasePose(c.base);
  twin.setArmPositions(c.q);
  twin.commandArmPositions(c.q);
}

}  // namespace fiore::twin::testing::cut
