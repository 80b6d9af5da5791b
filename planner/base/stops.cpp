#include "planner/base/stops.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <sstream>

#include "core/error.hpp"

namespace fiore::planner {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string fmtPoint(const Vec2& p) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << "(" << p.x() << ", " << p.y() << ")";
  return os.str();
}

std::string fmtNum(double v) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << v;
  return os.str();
}

double cross(const Vec2& a, const Vec2& b) {
  return a.x() * b.y() - a.y() * b.x();
}

double pointSegment(const Vec2& p, const Vec2& a, const Vec2& b) {
  const Vec2 d = b - a;
  const double L2 = d.squaredNorm();
  const double t = L2 > 0.0 ? std::clamp((p - a).dot(d) / L2, 0.0, 1.0) : 0.0;
  return (p - (a + t * d)).norm();
}

bool segmentsIntersect(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& d) {
  const double d1 = cross(b - a, c - a), d2 = cross(b - a, d - a);
  const double d3 = cross(d - c, a - c), d4 = cross(d - c, b - c);
  return ((d1 > 0) != (d2 > 0)) && ((d3 > 0) != (d4 > 0)) && d1 != 0 && d2 != 0 && d3 != 0 &&
         d4 != 0;
}

Pose2 shifted(const Pose2& X, const Vec2& u, double t) {
  return {X.x + t * u.x(), X.y + t * u.y(), X.theta};
}

}  // namespace

double polygonDistance(const std::vector<Vec2>& a, const std::vector<Vec2>& b) {
  if (a.empty() || b.empty()) return kInf;
  if (pointInPolygon(a.front(), b) || pointInPolygon(b.front(), a)) return 0.0;
  double m = kInf;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Vec2& p0 = a[i];
    const Vec2& p1 = a[(i + 1) % a.size()];
    for (std::size_t j = 0; j < b.size(); ++j) {
      const Vec2& q0 = b[j];
      const Vec2& q1 = b[(j + 1) % b.size()];
      if (segmentsIntersect(p0, p1, q0, q1)) return 0.0;
      m = std::min({m, pointSegment(p0, q0, q1), pointSegment(p1, q0, q1), pointSegment(q0, p0, p1),
                    pointSegment(q1, p0, p1)});
    }
  }
  return m;
}

std::vector<PlantStop> plantStopPoints(const VoronoiRoadmap& roadmap,
                                       const worlds::WorldData& world,
                                       const StopPointOptions& options) {
  const auto& map = world.floorMap;
  const ClearanceGrid& g = roadmap.grid();
  std::map<std::string, std::map<int, int>> facing;  // plant -> aisle -> flowers
  for (const auto& f : world.truth.flowers)
    ++facing[f.plantId][f.aisle];
  std::vector<PlantStop> out;
  for (const auto& plant : world.truth.plants) {
    std::vector<int> aisles;
    const auto it = facing.find(plant.id);
    for (int a : {plant.bed, plant.bed + 1}) {
      const int n = it == facing.end() ? 0 : (it->second.count(a) ? it->second.at(a) : 0);
      if (options.bothSides || n > 0 || it == facing.end()) aisles.push_back(a);
    }
    for (int a : aisles) {
      const auto ai = std::find_if(map.aisles.begin(), map.aisles.end(),
                                   [&](const worlds::Aisle& x) { return x.index == a; });
      const std::string what = "stop of plant '" + plant.id + "' in aisle " + std::to_string(a);
      if (ai == map.aisles.end())
        throw Error(ErrorCode::kNoSolution, "base planner", what,
                    "the floor map has no such aisle");
      const double x = plant.base.x() - options.armOffsetX;
      // The roadmap cell of this column inside the aisle's drive strip with the most clearance:
      // the aisle's Voronoi line (Fig. 3.9).
      const int i = static_cast<int>(std::floor((x - g.origin().x()) / g.resolution()));
      int best = -1;
      for (int j = 0; j < g.height(); ++j) {
        if (!g.inside(i, j)) continue;
        const int c = g.index(i, j);
        const double y = g.cellCenter(c).y();
        if (y < ai->driveYMin || y > ai->driveYMax || !roadmap.onRoadmap(c)) continue;
        if (best < 0 || g.clearance(c) > g.clearance(best)) best = c;
      }
      if (best < 0)
        throw Error(
            ErrorCode::kNoSolution, "base planner", what,
            "the roadmap does not cross x = " + fmtNum(x) + " inside the aisle's drive strip");
      PlantStop s;
      s.plantId = plant.id;
      s.bed = plant.bed;
      s.aisle = a;
      s.flowersFacing = it == facing.end() ? 0 : (it->second.count(a) ? it->second.at(a) : 0);
      s.X_MapBase = {x, g.cellCenter(best).y(), 0.0};
      s.side = plant.base.y() > s.X_MapBase.y ? 1 : -1;
      s.clearance = g.clearanceAt(s.X_MapBase.position());
      const std::string why = roadmap.checkPoint(s.X_MapBase.position());
      if (!why.empty()) throw Error(ErrorCode::kNoSolution, "base planner", what, why);
      Vec2 worst;
      const double fc = roadmap.footprintClearance(s.X_MapBase, &worst);
      if (fc <= roadmap.options().footprintMargin)
        throw Error(ErrorCode::kNoSolution, "base planner", what,
                    "the platform at " + fmtPoint(s.X_MapBase.position()) + " comes within " +
                        fmtNum(fc) + " m of '" + g.nearestObstacleName(worst) + "'");
      s.anchor = roadmap.retract(s.X_MapBase.position(), what).anchor;
      out.push_back(s);
    }
  }
  return out;
}

LateralApproach lateralApproach(const worlds::FloorMap& map, const PlatformFootprint& footprint,
                                const Pose2& X_MapStop, int side,
                                const LateralApproachOptions& options) {
  if (side != 1 && side != -1)
    throw Error(ErrorCode::kInvalidArgument, "lateral approach", "side",
                "must be +1 (left) or -1 (right), got " + std::to_string(side));
  if (!(options.standOff >= 0.0 && options.maxTravel > 0.0 && options.step > 0.0 &&
        std::isfinite(options.standOff + options.maxTravel + options.step)))
    throw Error(ErrorCode::kInvalidArgument, "lateral approach", "options",
                "standOff must be >= 0, maxTravel and step > 0");
  if (!std::isfinite(X_MapStop.x + X_MapStop.y + X_MapStop.theta))
    throw Error(ErrorCode::kInvalidArgument, "lateral approach", "stop pose", "is not finite");
  std::vector<const worlds::MapPolygon*> solid;
  for (const auto& p : map.obstacles)
    if (std::find(options.passableKinds.begin(), options.passableKinds.end(), p.kind) ==
        options.passableKinds.end())
      solid.push_back(&p);
  auto distance = [&](const Pose2& X, std::string* name) {
    const auto rect = footprint.corners(X);
    double m = kInf;
    for (const auto* p : solid) {
      const double d = polygonDistance(rect, p->vertices);
      if (d < m) {
        m = d;
        if (name) *name = p->name;
      }
    }
    return m;
  };
  const Vec2 u = side * Vec2(-std::sin(X_MapStop.theta), std::cos(X_MapStop.theta));
  const std::string what = "lateral approach from " + fmtPoint(X_MapStop.position());
  std::string name;
  double d = distance(X_MapStop, &name);
  if (d < options.standOff - 1e-9)
    throw Error(ErrorCode::kNoSolution, "base planner", what,
                "the platform is already " + fmtNum(d) + " m from '" + name +
                    "', closer than the stand-off " + fmtNum(options.standOff) + " m");
  // Sphere tracing: the rectangle moves at unit speed, so the distance cannot drop faster than
  // the travel; stepping by the remaining gap never jumps past the stand-off.
  double t = 0.0;
  for (int iter = 0; iter < 10000 && d - options.standOff > 1e-7; ++iter) {
    t += d - options.standOff;
    if (t > options.maxTravel)
      throw Error(ErrorCode::kNoSolution, "base planner", what,
                  "nothing within " + fmtNum(options.maxTravel) + " m " +
                      (side > 0 ? "to the left" : "to the right") + " to approach");
    d = distance(shifted(X_MapStop, u, t), &name);
  }
  LateralApproach r;
  r.X_MapStop = X_MapStop;
  r.X_MapApproach = shifted(X_MapStop, u, t);
  r.travel = t;
  r.clearance = d;
  r.limitingObstacle = name;
  const int n = std::max(1, static_cast<int>(std::ceil(t / options.step)));
  for (int k = 0; k <= n; ++k)
    r.approach.push_back(shifted(X_MapStop, u, t * k / n));
  r.retreat.assign(r.approach.rbegin(), r.approach.rend());
  return r;
}

BasePath validateHandWrittenPath(const VoronoiRoadmap& roadmap, const std::vector<Vec2>& waypoints,
                                 const HandWrittenPathOptions& options) {
  const std::string src = "hand-written path";
  if (waypoints.size() < 2)
    throw Error(ErrorCode::kInvalidArgument, src, "waypoints",
                "needs at least 2 waypoints, got " + std::to_string(waypoints.size()));
  if (!std::isfinite(options.heading) || !std::isfinite(options.footprintMargin))
    throw Error(ErrorCode::kInvalidArgument, src, "options", "heading and margin must be finite");
  const auto& map = roadmap.map();
  for (std::size_t k = 0; k < waypoints.size(); ++k) {
    const Vec2& p = waypoints[k];
    const std::string el = "waypoint " + std::to_string(k);
    if (!p.allFinite()) throw Error(ErrorCode::kInvalidArgument, src, el, "is not finite");
    if (p.x() < map.boundsMin.x() || p.y() < map.boundsMin.y() || p.x() > map.boundsMax.x() ||
        p.y() > map.boundsMax.y())
      throw Error(ErrorCode::kInvalidArgument, src, el + " " + fmtPoint(p),
                  "lies outside the map bounds [" + fmtPoint(map.boundsMin) + ", " +
                      fmtPoint(map.boundsMax) + "]");
    if (k > 0 && (p - waypoints[k - 1]).norm() < 1e-6)
      throw Error(ErrorCode::kInvalidArgument, src, el + " " + fmtPoint(p),
                  "repeats waypoint " + std::to_string(k - 1));
  }
  const ClearanceGrid& g = roadmap.grid();
  BasePath out;
  out.points = waypoints;
  out.length = polylineLength(waypoints);
  out.minClearance = kInf;
  out.minFootprintClearance = kInf;
  const double step = 0.5 * g.resolution();
  for (std::size_t k = 0; k + 1 < waypoints.size(); ++k) {
    const Vec2 a = waypoints[k], b = waypoints[k + 1];
    out.minClearance = std::min(out.minClearance, roadmap.segmentClearance(a, b));
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step)));
    for (int s = 0; s <= n; ++s) {
      const Vec2 p = a + (b - a) * (double(s) / n);
      Vec2 worst = p;
      const double fc = roadmap.footprintClearance({p.x(), p.y(), options.heading}, &worst);
      out.minFootprintClearance = std::min(out.minFootprintClearance, fc);
      if (fc <= options.footprintMargin) {
        const std::string el = "segment " + std::to_string(k) + " (waypoint " + std::to_string(k) +
                               " " + fmtPoint(a) + " to " + std::to_string(k + 1) + " " +
                               fmtPoint(b) + ")";
        throw Error(ErrorCode::kNoSolution, src, el,
                    fc < 0 ? "the platform at " + fmtPoint(p) + " overlaps '" +
                                 g.nearestObstacleName(worst) + "'"
                           : "the platform at " + fmtPoint(p) + " comes within " + fmtNum(fc) +
                                 " m of '" + g.nearestObstacleName(worst) + "' (margin " +
                                 fmtNum(options.footprintMargin) + " m)");
      }
    }
  }
  return out;
}

}  // namespace fiore::planner
