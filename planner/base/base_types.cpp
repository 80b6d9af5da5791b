#include "planner/base/base_types.hpp"

#include "robots/robot_description.hpp"

namespace fiore::planner {

bool pointInPolygon(const Vec2& p, const std::vector<Vec2>& poly) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Vec2& a = poly[i];
    const Vec2& b = poly[j];
    if ((a.y() > p.y()) != (b.y() > p.y()) &&
        p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x())
      in = !in;
  }
  return in;
}

PlatformFootprint footprintOf(const robots::RobotDescription& robot) {
  return PlatformFootprint{robot.footprintLength, robot.footprintWidth};
}

std::vector<Vec2> PlatformFootprint::corners(const Pose2& X_MapBase) const {
  const double c = std::cos(X_MapBase.theta), s = std::sin(X_MapBase.theta);
  const double hx = 0.5 * length, hy = 0.5 * width;
  const double px[4] = {-hx, hx, hx, -hx}, py[4] = {-hy, -hy, hy, hy};
  std::vector<Vec2> out;
  out.reserve(4);
  for (int k = 0; k < 4; ++k)
    out.emplace_back(X_MapBase.x + c * px[k] - s * py[k], X_MapBase.y + s * px[k] + c * py[k]);
  return out;
}

double wrapAngle(double a) {
  const double twoPi = 2.0 * 3.14159265358979323846;
  a = std::fmod(a + 3.14159265358979323846, twoPi);
  if (a <= 0.0) a += twoPi;
  return a - 3.14159265358979323846;
}

}  // namespace fiore::planner
