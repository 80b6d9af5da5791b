#pragma once
// Geometric reachability of flowers for the layout check (DESIGN.md section 4). This is a
// bound on the arm's workspace, not inverse kinematics: it says whether a world's aisles force
// the lateral approach. The planner does the real IK.

#include "worlds/world.hpp"

namespace fiore::worlds {

struct ReachModel {
  double platformLength = 0.80;           // m along base_link x
  double platformWidth = 0.56;            // m along base_link y
  double shoulderHeight = 0.75;           // m above the floor
  Vec2 shoulderOffset = Vec2(0.22, 0.0);  // m, shoulder in base_link (robots/fiore_mm.urdf)
  double wristReach = 0.80;               // a2 + d4: wrist centre within this of the shoulder
  double toolOffset = 0.15;               // d6: tool point beyond the wrist centre
  double tubClearance = 0.10;             // m kept between platform side and tub after the approach
};

// Best case over all orientations: the tool point can be at most wristReach + toolOffset away.
bool reachableAnyOrientation(const ReachModel& m, const Vec3& shoulder, const Vec3& target);
// Horizontal approach along unit u (pointing from the robot toward the target): the wrist
// centre sits toolOffset behind the target.
bool reachableHorizontal(const ReachModel& m, const Vec3& shoulder, const Vec3& target,
                         const Vec3& u);

struct FlowerReach {
  std::string flowerId;
  double fromCenterline = 0.0;      // m, closest shoulder-to-cut distance from the aisle centreline
  double wristAfterApproach = 0.0;  // m, shoulder-to-wrist after the lateral approach
  bool reachableFromCenterline = false;
  bool reachableAfterApproach = false;
  Vec2 approachBase = Vec2::Zero();  // base_link (x, y) in map after the approach (stop at plant x)
};

// For every flower: the base heads along +x; on the centreline of the aisle the flower faces,
// the shoulder may be anywhere along x (best case). After the lateral approach the base stops
// at the plant's x with its side tubClearance from the tub, and the tool comes in horizontally
// perpendicular to the bed.
std::vector<FlowerReach> flowerReach(const WorldData& world, const ReachModel& m = {});

}  // namespace fiore::worlds
