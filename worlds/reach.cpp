#include "worlds/reach.hpp"

#include <cmath>

namespace fiore::worlds {

bool reachableAnyOrientation(const ReachModel& m, const Vec3& shoulder, const Vec3& target) {
  return (target - shoulder).norm() <= m.wristReach + m.toolOffset;
}

bool reachableHorizontal(const ReachModel& m, const Vec3& shoulder, const Vec3& target,
                         const Vec3& u) {
  const Vec3 wrist = target - m.toolOffset * u.normalized();
  return (wrist - shoulder).norm() <= m.wristReach;
}

std::vector<FlowerReach> flowerReach(const WorldData& w, const ReachModel& m) {
  std::vector<FlowerReach> out;
  const auto& b = w.spec.beds;
  std::map<std::string, const PlantTruth*> plants;
  for (const auto& p : w.truth.plants)
    plants[p.id] = &p;
  for (const auto& f : w.truth.flowers) {
    FlowerReach r;
    r.flowerId = f.id;
    const Aisle& aisle = w.floorMap.aisles.at(static_cast<std::size_t>(f.aisle));
    // Centreline, shoulder x free: the nearest shoulder position is level with the cut point.
    const double sy = aisle.yCenter + m.shoulderOffset.y();
    Vec3 shoulder(f.cutPoint.x(), sy, m.shoulderHeight);
    r.fromCenterline = (f.cutPoint - shoulder).norm();
    r.reachableFromCenterline = reachableAnyOrientation(m, shoulder, f.cutPoint);
    // Lateral approach toward the bed the flower grows on.
    const PlantTruth* p = plants.at(f.plantId);
    const double bedY = p->base.y();
    const double side = aisle.yCenter > bedY ? 1.0 : -1.0;  // aisle side of the bed
    const double baseY = bedY + side * (0.5 * b.tubWidth + m.tubClearance + 0.5 * m.platformWidth);
    r.approachBase = Vec2(p->base.x() - m.shoulderOffset.x(), baseY);
    shoulder = Vec3(p->base.x(), baseY + m.shoulderOffset.y(), m.shoulderHeight);
    const Vec3 u(0.0, -side, 0.0);
    r.wristAfterApproach = (f.cutPoint - m.toolOffset * u - shoulder).norm();
    r.reachableAfterApproach = reachableHorizontal(m, shoulder, f.cutPoint, u);
    out.push_back(r);
  }
  return out;
}

}  // namespace fiore::worlds
