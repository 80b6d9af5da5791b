#include "planner/collision/sphere_checker.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>
#include <type_traits>

#include "core/error.hpp"
#include "planner/collision/fcl_geometry.hpp"

#include <fcl/narrowphase/collision.h>

namespace fiore::planner {

namespace {

// Added to every robot sphere: covers float rounding of map coordinates (~2e-6 m at 20 m) and
// the narrow-phase tolerances of FCL/libccd, so "touching" in FCL is "touching" here too.
constexpr double kSlack = 1e-4;

// ----------------------------------------------------------------------- sphere covers

double rectDiskMaxDistance(double x0, double x1, double y0, double y1, double rho, double cx,
                           double cy, bool& intersects) {
  // Closest point of the rectangle to the disk centre decides whether they meet at all.
  const double qx = std::clamp(0.0, x0, x1), qy = std::clamp(0.0, y0, y1);
  intersects = qx * qx + qy * qy <= rho * rho;
  if (!intersects) return 0.0;
  const double c = std::hypot(cx, cy);
  double best = 0.0;
  auto consider = [&](double px, double py) {
    best = std::max(best, std::hypot(px - cx, py - cy));
  };
  const double xs[2] = {x0, x1}, ys[2] = {y0, y1};
  for (double x : xs) {
    for (double y : ys) {
      if (x * x + y * y <= rho * rho) consider(x, y);
    }
  }
  for (double x : xs) {  // vertical edges against the circle
    if (std::abs(x) > rho) continue;
    const double h = std::sqrt(rho * rho - x * x);
    for (double y : {h, -h}) {
      if (y >= y0 && y <= y1) consider(x, y);
    }
  }
  for (double y : ys) {
    if (std::abs(y) > rho) continue;
    const double h = std::sqrt(rho * rho - y * y);
    for (double x : {h, -h}) {
      if (x >= x0 && x <= x1) consider(x, y);
    }
  }
  if (c < 1e-12) {
    // Every circle point is rho away: the region lies within the disk and within the rectangle.
    double corner = 0.0;
    for (double x : xs) {
      for (double y : ys)
        corner = std::max(corner, std::hypot(x - cx, y - cy));
    }
    return std::min(rho, corner);
  }
  const double fx = -rho * cx / c, fy = -rho * cy / c;  // farthest circle point from (cx, cy)
  if (fx >= x0 && fx <= x1 && fy >= y0 && fy <= y1) consider(fx, fy);
  return best;
}

// Grid cover at target cell edge `cell`; column: 0 automatic (thin cylinders), 1 force one column
// of spheres along a cylinder's axis, 2 force the grid.
std::vector<Sphere> coverOnce(const Shape& s, double cell, int columnMode = 0) {
  std::vector<Sphere> out;
  Vec3 lo = Vec3::Zero(), hi = Vec3::Zero();
  bool column = false;
  switch (s.type) {
    case ShapeType::kBox:
      lo = -s.size / 2;
      hi = s.size / 2;
      break;
    case ShapeType::kCylinder:
      lo = Vec3(-s.radius, -s.radius, -s.length / 2);
      hi = -lo;
      column = columnMode == 1 || (columnMode == 0 && 2 * s.radius <= 3 * cell);
      break;
    case ShapeType::kMesh:
      lo = s.mesh->boundsMin();
      hi = s.mesh->boundsMax();
      break;
    default: return out;
  }
  const Vec3 ext = hi - lo;
  int n[3];
  for (int i = 0; i < 3; ++i)
    n[i] = std::max(1, static_cast<int>(std::ceil(ext[i] / cell - 1e-9)));
  if (column) n[0] = n[1] = 1;
  const Vec3 c(ext.x() / n[0], ext.y() / n[1], ext.z() / n[2]);
  std::vector<std::pair<Vec3, Vec3>> triBoxes;
  if (s.type == ShapeType::kMesh) {
    for (const auto& t : s.mesh->triangles) {
      const Vec3& a = s.mesh->vertices[t[0]];
      const Vec3& b = s.mesh->vertices[t[1]];
      const Vec3& d = s.mesh->vertices[t[2]];
      triBoxes.emplace_back(a.cwiseMin(b).cwiseMin(d), a.cwiseMax(b).cwiseMax(d));
    }
  }
  for (int ix = 0; ix < n[0]; ++ix) {
    for (int iy = 0; iy < n[1]; ++iy) {
      for (int iz = 0; iz < n[2]; ++iz) {
        const Vec3 c0 = lo + Vec3(ix * c.x(), iy * c.y(), iz * c.z());
        const Vec3 c1 = c0 + c;
        const Vec3 mid = (c0 + c1) / 2;
        double r = c.norm() / 2;
        if (s.type == ShapeType::kCylinder) {
          bool meets = false;
          const double rxy = rectDiskMaxDistance(c0.x(), c1.x(), c0.y(), c1.y(), s.radius, mid.x(),
                                                 mid.y(), meets);
          if (!meets) continue;
          r = std::hypot(rxy, c.z() / 2);
        } else if (s.type == ShapeType::kMesh) {
          bool meets = false;
          for (const auto& [tlo, thi] : triBoxes) {
            if ((tlo.array() <= c1.array() + 1e-12).all() &&
                (thi.array() >= c0.array() - 1e-12).all()) {
              meets = true;
              break;
            }
          }
          if (!meets) continue;
        }
        out.push_back({mid, r});
      }
    }
  }
  return out;
}

// Is p (shape frame) inside the solid box / cylinder.
bool insideSolid(const Shape& s, const Vec3& p) {
  if (s.type == ShapeType::kBox) return (p.cwiseAbs().array() <= (s.size / 2).array()).all();
  return std::abs(p.z()) <= s.length / 2 && p.x() * p.x() + p.y() * p.y() <= s.radius * s.radius;
}

// Volume of (union of spheres) minus the solid, Monte Carlo with a fixed seed (deterministic).
double excessVolume(const Shape& s, const std::vector<Sphere>& cover) {
  Vec3 lo = Vec3::Constant(1e30), hi = Vec3::Constant(-1e30);
  for (const auto& sp : cover) {
    lo = lo.cwiseMin(sp.center - Vec3::Constant(sp.radius));
    hi = hi.cwiseMax(sp.center + Vec3::Constant(sp.radius));
  }
  std::uint64_t state = 0x9E3779B97F4A7C15ull;
  auto uniform = [&state] {  // splitmix64 -> [0, 1)
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return static_cast<double>((z ^ (z >> 31)) >> 11) * 0x1.0p-53;
  };
  constexpr int kSamples = 20000;
  int excess = 0;
  const Vec3 ext = hi - lo;
  for (int k = 0; k < kSamples; ++k) {
    const Vec3 p = lo + Vec3(uniform() * ext.x(), uniform() * ext.y(), uniform() * ext.z());
    if (insideSolid(s, p)) continue;
    for (const auto& sp : cover) {
      if ((p - sp.center).squaredNorm() <= sp.radius * sp.radius) {
        ++excess;
        break;
      }
    }
  }
  return ext.prod() * excess / kSamples;
}

// Finer grids (and, for cylinders, both the column and the grid layout) within a sphere budget
// of a few times the default cover: keeps the candidate with the least excess volume (outside
// the solid) times sqrt(sphere count), so twice the spheres must cut the excess by ~30 %, and
// never more excess than the default. Every candidate is a complete cover.
std::vector<Sphere> tightestCover(const Shape& s, std::vector<Sphere> best, int cap, double growth,
                                  double resolution) {
  const int budget = std::min(cap, std::max(8, static_cast<int>(growth * best.size())));
  const double baseExcess = excessVolume(s, best);
  double bestScore = baseExcess * std::sqrt(static_cast<double>(best.size()));
  const double start =
      s.type == ShapeType::kBox ? s.size.maxCoeff() : std::max(2 * s.radius, s.length);
  const Vec3 ext = s.type == ShapeType::kBox
                       ? Vec3(s.size)
                       : Vec3(2 * s.radius, 2 * s.radius, std::max(s.length, 1e-9));
  for (double cell = start; cell >= 0.25 * resolution; cell *= 0.85) {
    for (int mode = 1; mode <= (s.type == ShapeType::kCylinder ? 2 : 1); ++mode) {
      // Upper bound of the candidate's size without building it.
      double count = 1;
      for (int i = (s.type == ShapeType::kCylinder && mode == 1) ? 2 : 0; i < 3; ++i)
        count *= std::max(1.0, std::ceil(ext[i] / cell - 1e-9));
      if (count > 2.0 * budget) continue;
      std::vector<Sphere> c = coverOnce(s, cell, mode);
      if (c.empty() || static_cast<int>(c.size()) > budget) continue;
      const double excess = excessVolume(s, c);
      const double e = excess * std::sqrt(static_cast<double>(c.size()));
      if (excess <= baseExcess && e < bestScore) {
        best = std::move(c);
        bestScore = e;
      }
    }
  }
  return best;
}

// kSurface cover of a mesh in its own frame (see MeshCover).
std::vector<Sphere> surfaceCover(const TriangleMesh& m, double cell) {
  // Longest-edge bisection until every edge is at most half a cell, so a triangle assigned to a
  // voxel (by its centroid) reaches at most half a cell outside it.
  const double maxEdge = cell / 2;
  std::map<std::tuple<int, int, int>, std::vector<Vec3>> groups;
  std::vector<std::array<Vec3, 3>> stack;
  for (const auto& t : m.triangles) {
    stack.push_back({m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]});
    while (!stack.empty()) {
      const std::array<Vec3, 3> tri = stack.back();
      stack.pop_back();
      int k = 0;
      double longest = -1;
      for (int i = 0; i < 3; ++i) {
        const double l = (tri[(i + 1) % 3] - tri[i]).norm();
        if (l > longest) {
          longest = l;
          k = i;
        }
      }
      if (longest > maxEdge) {
        const Vec3 mid = (tri[k] + tri[(k + 1) % 3]) / 2;
        stack.push_back({tri[k], mid, tri[(k + 2) % 3]});
        stack.push_back({mid, tri[(k + 1) % 3], tri[(k + 2) % 3]});
        continue;
      }
      const Vec3 c = (tri[0] + tri[1] + tri[2]) / 3;
      auto& pts = groups[{static_cast<int>(std::floor(c.x() / cell)),
                          static_cast<int>(std::floor(c.y() / cell)),
                          static_cast<int>(std::floor(c.z() / cell))}];
      pts.insert(pts.end(), tri.begin(), tri.end());
    }
  }
  std::vector<Sphere> out;
  out.reserve(groups.size());
  for (const auto& [key, pts] : groups) {
    Vec3 lo = pts.front(), hi = pts.front();
    for (const Vec3& p : pts) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    const Vec3 c = (lo + hi) / 2;
    double r = 0;
    for (const Vec3& p : pts)
      r = std::max(r, (p - c).norm());
    out.push_back({c, r + 1e-6});  // a hair more: float rounding must not uncover a vertex
  }
  return out;
}

}  // namespace

std::vector<Sphere> surfaceMeshSpheres(const Geometry& g, double cell) {
  if (!(cell > 0))
    throw Error(ErrorCode::kInvalidArgument, "sphere cover", "cell", "must be positive");
  if (g.shape.type != ShapeType::kMesh || !g.shape.mesh) {
    throw Error(ErrorCode::kUnsupported, "sphere cover", "geometry '" + g.name + "'",
                "not a loaded mesh");
  }
  std::vector<Sphere> out = surfaceCover(*g.shape.mesh, cell);
  for (auto& sp : out)
    sp.center = g.X_LinkGeom * sp.center;
  return out;
}

std::vector<Sphere> enclosingSpheres(const Geometry& g, const SphereCheckerOptions& options) {
  const Shape& s = g.shape;
  std::vector<Sphere> local;
  if (s.type == ShapeType::kMesh && !s.mesh) {
    throw Error(ErrorCode::kUnsupported, "sphere checker", "mesh '" + s.meshPath + "'",
                "mesh not loaded (load models with loadMeshes = true)");
  }
  const int cap = std::max(1, options.maxSpheresPerGeometry);
  if (s.type == ShapeType::kSphere) {
    local.push_back({Vec3::Zero(), s.radius});
  } else if (s.type == ShapeType::kCapsule) {
    // Centres along the segment including both ends: a capsule point is within radius of its
    // closest segment point p, and p is within h/2 (along the axis) of a centre.
    int k = std::max(1, static_cast<int>(std::ceil(s.length / std::max(s.radius, 1e-6))));
    k = std::min(k, cap - 1);
    if (s.length <= 0) k = 0;
    const double h = k > 0 ? s.length / k : 0.0;
    const double r = std::hypot(s.radius, h / 2);
    for (int i = 0; i <= k; ++i)
      local.push_back({Vec3(0, 0, -s.length / 2 + i * h), r});
  } else if (s.type == ShapeType::kMesh && options.meshCover == MeshCover::kSurface) {
    double cell = std::max(options.resolution, 1e-3);
    for (int iter = 0; iter < 60; ++iter) {
      local = surfaceCover(*s.mesh, cell);
      if (static_cast<int>(local.size()) <= cap) break;
      cell *= 1.2;
    }
  } else {
    // The tight covers of boxes and cylinders (a Monte Carlo volume per candidate: ~60 % of a
    // checker's robot-side build) are a function of the shape and the cover options alone:
    // kept per process, so the checkers a harvester or server builds per scene reuse them.
    const bool tight =
        options.tightCovers && (s.type == ShapeType::kBox || s.type == ShapeType::kCylinder);
    using Key = std::array<double, 9>;
    static std::mutex cacheMutex;
    static std::map<Key, std::vector<Sphere>> cache;
    const Key key = {static_cast<double>(s.type),
                     s.size.x(),
                     s.size.y(),
                     s.size.z(),
                     s.radius,
                     s.length,
                     options.resolution,
                     static_cast<double>(cap),
                     options.coverGrowth};
    if (tight) {
      std::lock_guard<std::mutex> lock(cacheMutex);
      if (auto it = cache.find(key); it != cache.end()) local = it->second;
    }
    if (local.empty()) {
      double cell = std::max(options.resolution, 1e-3);
      for (int iter = 0; iter < 60; ++iter) {
        local = coverOnce(s, cell);
        if (static_cast<int>(local.size()) <= cap) break;
        cell *= 1.2;
      }
      if (tight) {
        local = tightestCover(s, local, cap, options.coverGrowth, cell);
        std::lock_guard<std::mutex> lock(cacheMutex);
        if (cache.size() > 4096) cache.clear();  // bounded: many distinct shapes
        cache.emplace(key, local);
      }
    }
  }
  for (auto& sp : local)
    sp.center = g.X_LinkGeom * sp.center;
  return local;
}

// ----------------------------------------------------------------------- checker

namespace {

enum PrimType : int { kPBox, kPCylinder, kPSphere, kPCapsule, kPTriangle };

// An environment primitive in map coordinates (float: the hot loops run in single precision).
struct Prim {
  int type = 0;
  int object = 0;
  float bc[3] = {0, 0, 0};  // bounding sphere
  float br = 0;
  float c[3] = {0, 0, 0};  // centre (box, cylinder, sphere, capsule) or triangle vertex a
  float a[9] = {};         // box: rows of R_MapBox^T; cylinder/capsule: axis in a[0..2];
                           // triangle: vertices b (a[0..2]) and c (a[3..5])
  float h[3] = {0, 0, 0};  // box half extents; cylinder/capsule: radius h[0], half length h[1];
                           // sphere: radius h[0]
};

struct Aabb {
  Vec3 lo, hi;
};

Aabb primAabb(const Prim& p) {
  Vec3 c(p.c[0], p.c[1], p.c[2]);
  Vec3 e = Vec3::Zero();
  switch (p.type) {
    case kPBox:
      for (int i = 0; i < 3; ++i) {
        // Row k of a = box axis k in map; extent along map axis i = sum_k |axis_k[i]| h_k.
        e[i] = std::abs(p.a[0 + i]) * p.h[0] + std::abs(p.a[3 + i]) * p.h[1] +
               std::abs(p.a[6 + i]) * p.h[2];
      }
      break;
    case kPCylinder:
      for (int i = 0; i < 3; ++i) {
        const double ai = p.a[i];
        e[i] = std::abs(ai) * p.h[1] + p.h[0] * std::sqrt(std::max(0.0, 1 - ai * ai));
      }
      break;
    case kPCapsule:
      for (int i = 0; i < 3; ++i)
        e[i] = std::abs(p.a[i]) * p.h[1] + p.h[0];
      break;
    case kPSphere: e.setConstant(p.h[0]); break;
    case kPTriangle: {
      const Vec3 b(p.a[0], p.a[1], p.a[2]), d(p.a[3], p.a[4], p.a[5]);
      return {c.cwiseMin(b).cwiseMin(d), c.cwiseMax(b).cwiseMax(d)};
    }
  }
  return {c - e, c + e};
}

// Closest point on triangle abc to p (Ericson, Real-Time Collision Detection, 5.1.5).
inline void closestOnTriangle(const float* p, const float* a, const float* b, const float* c,
                              float* out) {
  float ab[3], ac[3], ap[3];
  for (int i = 0; i < 3; ++i) {
    ab[i] = b[i] - a[i];
    ac[i] = c[i] - a[i];
    ap[i] = p[i] - a[i];
  }
  auto dot = [](const float* u, const float* v) { return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]; };
  const float d1 = dot(ab, ap), d2 = dot(ac, ap);
  auto set = [&](float u, float v) {  // out = a + u ab + v ac
    for (int i = 0; i < 3; ++i)
      out[i] = a[i] + u * ab[i] + v * ac[i];
  };
  if (d1 <= 0 && d2 <= 0) return set(0, 0);
  float bp[3];
  for (int i = 0; i < 3; ++i)
    bp[i] = p[i] - b[i];
  const float d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return set(1, 0);
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return set(d1 / (d1 - d3), 0);
  float cp[3];
  for (int i = 0; i < 3; ++i)
    cp[i] = p[i] - c[i];
  const float d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return set(0, 1);
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return set(0, d2 / (d2 - d6));
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const float w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    for (int i = 0; i < 3; ++i)
      out[i] = b[i] + w * (c[i] - b[i]);
    return;
  }
  const float denom = 1.0f / (va + vb + vc);
  if (!std::isfinite(denom)) return set(0, 0);  // degenerate triangle: its vertex a
  set(vb * denom, vc * denom);
}

// Squared distance from a point to the primitive (0 inside a solid).
inline float primDist2(const Prim& p, float x, float y, float z) {
  const float dx = x - p.c[0], dy = y - p.c[1], dz = z - p.c[2];
  switch (p.type) {
    case kPBox: {
      const float lx = std::abs(p.a[0] * dx + p.a[1] * dy + p.a[2] * dz) - p.h[0];
      const float ly = std::abs(p.a[3] * dx + p.a[4] * dy + p.a[5] * dz) - p.h[1];
      const float lz = std::abs(p.a[6] * dx + p.a[7] * dy + p.a[8] * dz) - p.h[2];
      const float ex = std::max(lx, 0.0f), ey = std::max(ly, 0.0f), ez = std::max(lz, 0.0f);
      return ex * ex + ey * ey + ez * ez;
    }
    case kPCylinder: {
      const float t = p.a[0] * dx + p.a[1] * dy + p.a[2] * dz;
      const float w2 = std::max(dx * dx + dy * dy + dz * dz - t * t, 0.0f);
      const float er = std::max(std::sqrt(w2) - p.h[0], 0.0f);
      const float ea = std::max(std::abs(t) - p.h[1], 0.0f);
      return er * er + ea * ea;
    }
    case kPCapsule: {
      const float t = std::clamp(p.a[0] * dx + p.a[1] * dy + p.a[2] * dz, -p.h[1], p.h[1]);
      const float qx = dx - t * p.a[0], qy = dy - t * p.a[1], qz = dz - t * p.a[2];
      const float e = std::max(std::sqrt(qx * qx + qy * qy + qz * qz) - p.h[0], 0.0f);
      return e * e;
    }
    case kPSphere: {
      const float e = std::max(std::sqrt(dx * dx + dy * dy + dz * dz) - p.h[0], 0.0f);
      return e * e;
    }
    default: {
      const float q[3] = {x, y, z};
      float cl[3];
      closestOnTriangle(q, p.c, p.a, p.a + 3, cl);
      const float ex = x - cl[0], ey = y - cl[1], ez = z - cl[2];
      return ex * ex + ey * ey + ez * ez;
    }
  }
}

// primDist2 for a box (the large boxes), inlined.
[[gnu::always_inline]] inline float boxDist2(const Prim& p, float x, float y, float z) {
  const float dx = x - p.c[0], dy = y - p.c[1], dz = z - p.c[2];
  const float ex = std::max(std::abs(p.a[0] * dx + p.a[1] * dy + p.a[2] * dz) - p.h[0], 0.0f);
  const float ey = std::max(std::abs(p.a[3] * dx + p.a[4] * dy + p.a[5] * dz) - p.h[1], 0.0f);
  const float ez = std::max(std::abs(p.a[6] * dx + p.a[7] * dy + p.a[8] * dz) - p.h[2], 0.0f);
  return ex * ex + ey * ey + ez * ez;
}

// Separating-axis test of two boxes (centre c, axes as the rows of a, half extents h), in double,
// A's half extents grown by `grow` (negative: shrunk): true when one of the 15 axes separates
// them. The epsilon on |R| keeps near-parallel edge axes from claiming a separation.
bool boxesSeparated(const Prim& A, const Prim& B, double grow) {
  double R[3][3], AbsR[3][3], T[3], ea[3], eb[3];
  const double t[3] = {double(B.c[0]) - A.c[0], double(B.c[1]) - A.c[1], double(B.c[2]) - A.c[2]};
  for (int i = 0; i < 3; ++i) {
    ea[i] = A.h[i] + grow;
    eb[i] = B.h[i];
    T[i] = t[0] * A.a[3 * i] + t[1] * A.a[3 * i + 1] + t[2] * A.a[3 * i + 2];
    for (int j = 0; j < 3; ++j) {
      R[i][j] = double(A.a[3 * i]) * B.a[3 * j] + double(A.a[3 * i + 1]) * B.a[3 * j + 1] +
                double(A.a[3 * i + 2]) * B.a[3 * j + 2];
      AbsR[i][j] = std::abs(R[i][j]) + 1e-6;
    }
  }
  for (int i = 0; i < 3; ++i) {
    const double rb = eb[0] * AbsR[i][0] + eb[1] * AbsR[i][1] + eb[2] * AbsR[i][2];
    if (std::abs(T[i]) > ea[i] + rb) return true;
  }
  for (int j = 0; j < 3; ++j) {
    const double ra = ea[0] * AbsR[0][j] + ea[1] * AbsR[1][j] + ea[2] * AbsR[2][j];
    if (std::abs(T[0] * R[0][j] + T[1] * R[1][j] + T[2] * R[2][j]) > ra + eb[j]) return true;
  }
  for (int i = 0; i < 3; ++i) {
    const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
    for (int j = 0; j < 3; ++j) {
      const int j1 = (j + 1) % 3, j2 = (j + 2) % 3;
      // Axis a_i x b_j.
      const double ra = ea[i1] * AbsR[i2][j] + ea[i2] * AbsR[i1][j];
      const double rb = eb[j1] * AbsR[i][j2] + eb[j2] * AbsR[i][j1];
      const double d = T[i2] * R[i1][j] - T[i1] * R[i2][j];
      if (std::abs(d) > ra + rb) return true;
    }
  }
  return false;
}

// A box enclosing a cylinder or capsule primitive (same centre, its axis as the third axis).
Prim enclosingBox(const Prim& p) {
  Prim b = p;
  b.type = kPBox;
  const Vec3 w(p.a[0], p.a[1], p.a[2]);
  const Vec3 u = w.unitOrthogonal(), v = w.cross(u);
  for (int i = 0; i < 3; ++i) {
    b.a[i] = static_cast<float>(u[i]);
    b.a[3 + i] = static_cast<float>(v[i]);
    b.a[6 + i] = p.a[i];
  }
  // Float axes: a micrometre more so the rounded box still encloses the solid.
  b.h[0] = b.h[1] = p.h[0] + 1e-6f;
  b.h[2] = p.h[1] + (p.type == kPCapsule ? p.h[0] : 0.0f) + 1e-6f;
  return b;
}

// Any sphere i in [0, n) within its radius of the primitive. Branch-free loops per type so the
// compiler vectorizes them over the SoA arrays.
bool anyHit(const Prim& p, const float* __restrict x, const float* __restrict y,
            const float* __restrict z, const float* __restrict r, int n) {
  const float cx = p.c[0], cy = p.c[1], cz = p.c[2];
  int hit = 0;
  switch (p.type) {
    case kPBox: {
      const float a0 = p.a[0], a1 = p.a[1], a2 = p.a[2], a3 = p.a[3], a4 = p.a[4], a5 = p.a[5],
                  a6 = p.a[6], a7 = p.a[7], a8 = p.a[8], hx = p.h[0], hy = p.h[1], hz = p.h[2];
      for (int i = 0; i < n; ++i) {
        const float dx = x[i] - cx, dy = y[i] - cy, dz = z[i] - cz;
        const float ex = std::max(std::abs(a0 * dx + a1 * dy + a2 * dz) - hx, 0.0f);
        const float ey = std::max(std::abs(a3 * dx + a4 * dy + a5 * dz) - hy, 0.0f);
        const float ez = std::max(std::abs(a6 * dx + a7 * dy + a8 * dz) - hz, 0.0f);
        hit |= (ex * ex + ey * ey + ez * ez <= r[i] * r[i]);
      }
      break;
    }
    case kPCylinder: {
      const float ax = p.a[0], ay = p.a[1], az = p.a[2], rho = p.h[0], hl = p.h[1];
      for (int i = 0; i < n; ++i) {
        const float dx = x[i] - cx, dy = y[i] - cy, dz = z[i] - cz;
        const float t = ax * dx + ay * dy + az * dz;
        const float w2 = std::max(dx * dx + dy * dy + dz * dz - t * t, 0.0f);
        const float er = std::max(std::sqrt(w2) - rho, 0.0f);
        const float ea = std::max(std::abs(t) - hl, 0.0f);
        hit |= (er * er + ea * ea <= r[i] * r[i]);
      }
      break;
    }
    case kPSphere: {
      const float rho = p.h[0];
      for (int i = 0; i < n; ++i) {
        const float dx = x[i] - cx, dy = y[i] - cy, dz = z[i] - cz;
        const float rr = r[i] + rho;
        hit |= (dx * dx + dy * dy + dz * dz <= rr * rr);
      }
      break;
    }
    default:
      for (int i = 0; i < n; ++i) {
        // Cheap reject against the primitive's bounding sphere first (triangles are scalar).
        const float dx = x[i] - p.bc[0], dy = y[i] - p.bc[1], dz = z[i] - p.bc[2];
        const float rr = r[i] + p.br;
        if (dx * dx + dy * dy + dz * dz > rr * rr) continue;
        if (primDist2(p, x[i], y[i], z[i]) <= r[i] * r[i]) return true;
      }
      break;
  }
  return hit != 0;
}

// ----------------------------------------------------------------------- fast path helpers

// Four floats in one SIMD register (GCC / Clang vector extension; SSE2 on x86-64, NEON on
// arm64, scalar code elsewhere): no intrinsics, no run-time CPU dispatch.
typedef float V4 __attribute__((vector_size(16)));

// Rigid transform in float, three 16-byte rows (r_i0, r_i1, r_i2, t_i): x' = r x + t. The FK
// chain computes and stores whole rows (no scalar stores per step).
struct alignas(16) F34 {
  float m[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  float r(int i, int k) const { return m[4 * i + k]; }
  float t(int i) const { return m[4 * i + 3]; }
};

F34 toF34(const Pose& X) {
  F34 f;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j)
      f.m[4 * i + j] = static_cast<float>(X.linear()(i, j));
    f.m[4 * i + 3] = static_cast<float>(X.translation()[i]);
  }
  return f;
}

[[gnu::always_inline]] inline void apply(const F34& X, const float* p, float* o) {
  o[0] = X.m[0] * p[0] + X.m[1] * p[1] + X.m[2] * p[2] + X.m[3];
  o[1] = X.m[4] * p[0] + X.m[5] * p[1] + X.m[6] * p[2] + X.m[7];
  o[2] = X.m[8] * p[0] + X.m[9] * p[1] + X.m[10] * p[2] + X.m[11];
}

// C = A * B, a row of C at a time: C_i = A_i0 B_0 + A_i1 B_1 + A_i2 B_2 + (0, 0, 0, A_i3), the
// sums in the order of the scalar formula (so the same floats).
inline void compose(const F34& A, const F34& B, F34& C) {
  V4 b[3];
  for (int k = 0; k < 3; ++k)
    std::memcpy(&b[k], B.m + 4 * k, sizeof(V4));
  for (int i = 0; i < 3; ++i) {
    const float* a = A.m + 4 * i;
    const V4 t = {0, 0, 0, a[3]};
    const V4 r = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + t;
    std::memcpy(C.m + 4 * i, &r, sizeof r);
  }
}

// out = X * local for points [b, e) of SoA arrays: the one sphere/cluster transform loop of
// both query paths (vectorizes: no aliasing, unit stride).
inline void transformPoints(const F34& X, const float* __restrict lx, const float* __restrict ly,
                            const float* __restrict lz, float* __restrict x, float* __restrict y,
                            float* __restrict z, int b, int e) {
  const float r0 = X.m[0], r1 = X.m[1], r2 = X.m[2], r3 = X.m[4], r4 = X.m[5], r5 = X.m[6],
              r6 = X.m[8], r7 = X.m[9], r8 = X.m[10], t0 = X.m[3], t1 = X.m[7], t2 = X.m[11];
  for (int i = b; i < e; ++i) {
    x[i] = r0 * lx[i] + r1 * ly[i] + r2 * lz[i] + t0;
    y[i] = r3 * lx[i] + r4 * ly[i] + r5 * lz[i] + t1;
    z[i] = r6 * lx[i] + r7 * ly[i] + r8 * lz[i] + t2;
  }
}

// Exact test of two geometry sets (FCL narrow phase).
bool exactCollide(const std::vector<std::pair<FclGeometryPtr, Pose>>& A, const Pose& XA,
                  const std::vector<std::pair<FclGeometryPtr, Pose>>& B, const Pose& XB) {
  fcl::CollisionRequestd req;
  for (const auto& [ga, Xa] : A) {
    for (const auto& [gb, Xb] : B) {
      fcl::CollisionResultd res;
      if (fcl::collide(ga.get(), XA * Xa, gb.get(), XB * Xb, req, res) > 0) return true;
    }
  }
  return false;
}

// A primitive expressed in another frame: q = X * p (centre, axes; bounding sphere follows).
inline void transformPrim(const F34& X, const Prim& p, Prim& q) {
  apply(X, p.c, q.c);
  if (p.type == kPBox) {
    for (int k = 0; k < 3; ++k) {  // rows of a are the box axes
      const float* ax = p.a + 3 * k;
      for (int i = 0; i < 3; ++i)
        q.a[3 * k + i] = X.r(i, 0) * ax[0] + X.r(i, 1) * ax[1] + X.r(i, 2) * ax[2];
    }
  } else if (p.type == kPCylinder || p.type == kPCapsule) {
    for (int i = 0; i < 3; ++i)
      q.a[i] = X.r(i, 0) * p.a[0] + X.r(i, 1) * p.a[1] + X.r(i, 2) * p.a[2];
  } else if (p.type == kPTriangle) {
    apply(X, p.a, q.a);
    apply(X, p.a + 3, q.a + 3);
  }
  apply(X, p.bc, q.bc);
}

// A conservative distance field: for every point p of cell k, the distance from p to the
// geometry it was built from is at least value[k] * unit. Outside the grid the distance to the
// geometry's bounding box is the bound. One byte per cell keeps the world field cache-friendly.
// Built in the linear layout (value), then pack()ed into 4x4x4 bricks of one 64-byte cache line
// each: the spheres of one link (a few cm apart) then read one or two lines instead of one line
// (and often one page) per sphere, which is what the linear layout cost on a 10 MB world field.
struct DistanceField {
  float lo[3] = {0, 0, 0}, inv = 1, h = 1, unit = 1;
  int dims[3] = {0, 0, 0};
  float gLo[3] = {0, 0, 0}, gHi[3] = {0, 0, 0};  // bounding box of the geometry
  std::vector<std::uint8_t> value;               // linear layout (before pack())
  std::vector<std::uint8_t> storage;             // bricks (after pack()), 64-byte aligned
  const std::uint8_t* bricks = nullptr;          // into storage
  int nb[3] = {0, 0, 0};                         // bricks per axis
  bool clipped = false;  // spans a region only (values clamped to the grid's faces' distance)

  DistanceField() = default;
  DistanceField(const DistanceField& o) { *this = o; }
  DistanceField& operator=(const DistanceField& o) {
    if (this == &o) return *this;
    std::copy(o.lo, o.lo + 3, lo);
    inv = o.inv;
    h = o.h;
    unit = o.unit;
    std::copy(o.dims, o.dims + 3, dims);
    std::copy(o.gLo, o.gLo + 3, gLo);
    std::copy(o.gHi, o.gHi + 3, gHi);
    std::copy(o.nb, o.nb + 3, nb);
    clipped = o.clipped;
    value = o.value;
    storage = o.storage;
    bricks = o.bricks ? storage.data() + (o.bricks - o.storage.data()) : nullptr;
    return *this;
  }
  DistanceField(DistanceField&& o) noexcept { *this = o; }
  DistanceField& operator=(DistanceField&& o) noexcept { return *this = o; }

  bool empty() const { return value.empty() && !bricks; }
  [[gnu::always_inline]] float lowerBound(const float* p) const {
    const float fx = (p[0] - lo[0]) * inv, fy = (p[1] - lo[1]) * inv, fz = (p[2] - lo[2]) * inv;
    if (fx >= 0 && fy >= 0 && fz >= 0 && fx < dims[0] && fy < dims[1] && fz < dims[2]) {
      const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
      if (bricks) return bricks[brickIndex(ix, iy, iz)] * unit;
      return value[index(ix, iy, iz)] * unit;
    }
    float d2 = 0;  // NaN ends up here and yields NaN: every "bound >= r" test then fails
    for (int i = 0; i < 3; ++i) {
      const float e = std::max(std::max(gLo[i] - p[i], p[i] - gHi[i]), 0.0f);
      d2 += e * e;
    }
    return std::sqrt(d2) * (1 - 1e-6f);
  }
  std::size_t brickIndex(int ix, int iy, int iz) const {
    const std::size_t b =
        (static_cast<std::size_t>(ix >> 2) * nb[1] + static_cast<std::size_t>(iy >> 2)) * nb[2] +
        static_cast<std::size_t>(iz >> 2);
    return b * 64 + static_cast<std::size_t>(((ix & 3) << 4) | ((iy & 3) << 2) | (iz & 3));
  }
  // Linear -> bricked layout (the linear array is released).
  void pack() {
    if (value.empty()) return;
    for (int i = 0; i < 3; ++i)
      nb[i] = (dims[i] + 3) / 4;
    const std::size_t n = static_cast<std::size_t>(nb[0]) * nb[1] * nb[2] * 64;
    storage.assign(n + 64, 0);
    const auto addr = reinterpret_cast<std::uintptr_t>(storage.data());
    bricks = storage.data() + ((64 - addr % 64) % 64);
    std::uint8_t* out = storage.data() + (bricks - storage.data());
    for (int ix = 0; ix < dims[0]; ++ix)
      for (int iy = 0; iy < dims[1]; ++iy)
        for (int iz = 0; iz < dims[2]; ++iz)
          out[brickIndex(ix, iy, iz)] = value[index(ix, iy, iz)];
    value.clear();
    value.shrink_to_fit();
  }
  void setup(const Vec3& geomLo, const Vec3& geomHi, double cell, double margin) {
    h = static_cast<float>(cell);
    inv = static_cast<float>(1.0 / cell);
    for (int i = 0; i < 3; ++i) {
      gLo[i] = static_cast<float>(geomLo[i]);
      gHi[i] = static_cast<float>(geomHi[i]);
      lo[i] = static_cast<float>(geomLo[i] - margin);
      dims[i] =
          std::max(1, static_cast<int>(std::ceil((geomHi[i] - geomLo[i] + 2 * margin) / cell)));
    }
    value.assign(static_cast<std::size_t>(dims[0]) * dims[1] * dims[2], 0);
  }
  // The same bound on cells `factor` times larger (the minimum over the cells each covers):
  // small enough to stay in cache for the per-link tests.
  DistanceField coarsened(int factor) const {
    DistanceField C;
    C.unit = unit;
    C.h = h * factor;
    C.inv = 1.0f / C.h;
    for (int i = 0; i < 3; ++i) {
      C.lo[i] = lo[i];
      C.gLo[i] = gLo[i];
      C.gHi[i] = gHi[i];
      C.dims[i] = (dims[i] + factor - 1) / factor;
    }
    C.value.assign(static_cast<std::size_t>(C.dims[0]) * C.dims[1] * C.dims[2], 255);
    for (int ix = 0; ix < dims[0]; ++ix)
      for (int iy = 0; iy < dims[1]; ++iy)
        for (int iz = 0; iz < dims[2]; ++iz) {
          std::uint8_t& c = C.value[C.index(ix / factor, iy / factor, iz / factor)];
          c = std::min(c, value[index(ix, iy, iz)]);
        }
    // Coarse cells reaching past the fine grid also cover points outside it, where the bound
    // is the distance to the geometry's box: that is at least the fine grid's margin h.
    const std::uint8_t outside = static_cast<std::uint8_t>(std::min(255.0f, std::floor(h / unit)));
    for (int ix = 0; ix < C.dims[0]; ++ix)
      for (int iy = 0; iy < C.dims[1]; ++iy)
        for (int iz = 0; iz < C.dims[2]; ++iz) {
          if ((ix + 1) * factor > dims[0] || (iy + 1) * factor > dims[1] ||
              (iz + 1) * factor > dims[2]) {
            std::uint8_t& c = C.value[C.index(ix, iy, iz)];
            c = std::min(c, outside);
          }
        }
    return C;
  }
  std::size_t index(int ix, int iy, int iz) const {
    return (static_cast<std::size_t>(ix) * dims[1] + iy) * dims[2] + iz;
  }
  Vec3 center(int ix, int iy, int iz) const {
    return Vec3(lo[0] + (ix + 0.5) * h, lo[1] + (iy + 0.5) * h, lo[2] + (iz + 0.5) * h);
  }
  void store(std::size_t k, double bound) {
    const double q = std::floor(std::max(0.0, bound) * (1 - 1e-6) / unit);
    value[k] = static_cast<std::uint8_t>(std::min(255.0, q));
  }
};

// A distance field as a brick map (the fast path's layout): one 32-bit entry per 4x4x4 brick,
// holding the brick's minimum value (low byte) and, for bricks near the geometry, the index + 1
// of its 64 fine values in a pool (high 24 bits; 0: not stored). Bricks whose minimum is at
// least `keep` (m) are not stored: a sphere of radius r <= minimum is cleared by the entry
// alone, a larger one gets the minimum, which is still a lower bound (only less tight). The
// entries of the arm's working region (a few thousand bricks) take a few kB instead of the
// ~150 kB of a dense field around it, and a fine brick is read only where the entry cannot
// decide: far fewer cache lines per query. The values and the outside-the-grid rule are those
// of the DistanceField it is made from, so every decision is at least as conservative.
struct SparseField {
  float lo[3] = {0, 0, 0}, inv = 1, unit = 1;
  int dims[3] = {0, 0, 0}, nb[3] = {0, 0, 0};
  float fdims[3] = {0, 0, 0};  // dims as floats (no int -> float conversion per lookup)
  float gLo[3] = {0, 0, 0}, gHi[3] = {0, 0, 0};
  std::vector<std::uint32_t> table;
  std::vector<std::uint8_t> storage;  // fine bricks, 64-byte aligned from poolOffset
  std::size_t poolOffset = 0, fineBricks = 0;

  bool empty() const { return table.empty(); }
  [[gnu::always_inline]] float outside(const float* p) const {
    float d2 = 0;  // NaN ends up here and yields NaN: every "bound >= r" test then fails
    for (int i = 0; i < 3; ++i) {
      const float e = std::max(std::max(gLo[i] - p[i], p[i] - gHi[i]), 0.0f);
      d2 += e * e;
    }
    return std::sqrt(d2) * (1 - 1e-6f);
  }
  // Is the field's lower bound at p at least r (reads the fine brick only when needed).
  [[gnu::always_inline]] bool clears(const float* p, float r) const {
    const float fx = (p[0] - lo[0]) * inv, fy = (p[1] - lo[1]) * inv, fz = (p[2] - lo[2]) * inv;
    if (fx >= 0 && fy >= 0 && fz >= 0 && fx < fdims[0] && fy < fdims[1] && fz < fdims[2]) {
      const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
      const std::uint32_t e = table[entry(ix, iy, iz)];
      if (static_cast<float>(e & 255u) * unit >= r) return true;
      if (e < 256u) return false;
      return static_cast<float>(fine(e, ix, iy, iz)) * unit >= r;
    }
    return outside(p) >= r;
  }
  // clears() for a point already in grid coordinates g = (p - lo) * inv (the fast path maps
  // sphere centres straight into them) and a radius given as its threshold byte t (the least
  // v with v * unit >= r: threshold()), so v * unit >= r is the integer test v >= t. Outside
  // the grid: false (the caller then asks clears() at the point in the map frame).
  [[gnu::always_inline]] bool clearsGrid(float fx, float fy, float fz, std::uint32_t t,
                                         bool& inside) const {
    inside = fx >= 0 && fy >= 0 && fz >= 0 && fx < fdims[0] && fy < fdims[1] && fz < fdims[2];
    if (!inside) return false;
    const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
    const std::uint32_t e = table[entry(ix, iy, iz)];
    if ((e & 255u) >= t) return true;
    if (e < 256u) return false;
    return fine(e, ix, iy, iz) >= t;
  }
  // clearsGrid() for a point known to be inside the grid.
  [[gnu::always_inline]] bool clearsGridInside(float fx, float fy, float fz,
                                               std::uint32_t t) const {
    const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
    const std::uint32_t e = table[entry(ix, iy, iz)];
    if ((e & 255u) >= t) return true;
    if (e < 256u) return false;
    return fine(e, ix, iy, iz) >= t;
  }
  // Does the ball of radius rg (grid units) about g lie inside the grid, one cell to spare on
  // every face (far more than the float error of a centre computed another way)?
  bool ballInside(const float* g, float rg) const {
    return g[0] - rg >= 1 && g[1] - rg >= 1 && g[2] - rg >= 1 && g[0] + rg + 1 < fdims[0] &&
           g[1] + rg + 1 < fdims[1] && g[2] + rg + 1 < fdims[2];
  }
  // The least integer v in [0, 256] with static_cast<float>(v) * unit >= r (256: none).
  std::uint32_t threshold(float r) const {
    std::uint32_t v = 0;
    while (v < 256u && !(static_cast<float>(v) * unit >= r))
      ++v;
    return v;
  }
  // The brick minimum only (the coarse test: one entry, never a fine brick).
  [[gnu::always_inline]] bool clearsCoarse(const float* p, float r) const {
    const float fx = (p[0] - lo[0]) * inv, fy = (p[1] - lo[1]) * inv, fz = (p[2] - lo[2]) * inv;
    if (fx >= 0 && fy >= 0 && fz >= 0 && fx < fdims[0] && fy < fdims[1] && fz < fdims[2]) {
      const std::uint32_t e =
          table[entry(static_cast<int>(fx), static_cast<int>(fy), static_cast<int>(fz))];
      return static_cast<float>(e & 255u) * unit >= r;
    }
    return outside(p) >= r;
  }
  float lowerBound(const float* p) const {
    const float fx = (p[0] - lo[0]) * inv, fy = (p[1] - lo[1]) * inv, fz = (p[2] - lo[2]) * inv;
    if (fx >= 0 && fy >= 0 && fz >= 0 && fx < fdims[0] && fy < fdims[1] && fz < fdims[2]) {
      const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
      const std::uint32_t e = table[entry(ix, iy, iz)];
      return static_cast<float>(e < 256u ? e : fine(e, ix, iy, iz)) * unit;
    }
    return outside(p);
  }
  std::size_t entry(int ix, int iy, int iz) const {
    return (static_cast<std::size_t>(ix >> 2) * nb[1] + static_cast<std::size_t>(iy >> 2)) * nb[2] +
           static_cast<std::size_t>(iz >> 2);
  }
  std::uint8_t fine(std::uint32_t e, int ix, int iy, int iz) const {
    return storage[poolOffset + (static_cast<std::size_t>(e >> 8) - 1) * 64 +
                   static_cast<std::size_t>(((ix & 3) << 4) | ((iy & 3) << 2) | (iz & 3))];
  }

  // From a field in its linear layout (before DistanceField::pack()).
  static SparseField from(const DistanceField& F, double keep) {
    SparseField S;
    if (F.empty()) return S;
    const bool packed = F.value.empty();  // bricked layout (a reused, patched field)
    std::copy(F.lo, F.lo + 3, S.lo);
    S.inv = F.inv;
    S.unit = F.unit;
    std::copy(F.dims, F.dims + 3, S.dims);
    for (int i = 0; i < 3; ++i)
      S.fdims[i] = static_cast<float>(F.dims[i]);
    std::copy(F.gLo, F.gLo + 3, S.gLo);
    std::copy(F.gHi, F.gHi + 3, S.gHi);
    for (int i = 0; i < 3; ++i)
      S.nb[i] = (F.dims[i] + 3) / 4;
    S.table.assign(static_cast<std::size_t>(S.nb[0]) * S.nb[1] * S.nb[2], 0);
    std::vector<char> store(S.table.size(), 0);
    auto forBrick = [&](int bx, int by, int bz, auto&& f) {
      for (int ix = 4 * bx; ix < std::min(4 * bx + 4, F.dims[0]); ++ix)
        for (int iy = 4 * by; iy < std::min(4 * by + 4, F.dims[1]); ++iy)
          for (int iz = 4 * bz; iz < std::min(4 * bz + 4, F.dims[2]); ++iz)
            f(ix, iy, iz,
              packed ? F.bricks[F.brickIndex(ix, iy, iz)] : F.value[F.index(ix, iy, iz)]);
    };
    for (int bx = 0; bx < S.nb[0]; ++bx)
      for (int by = 0; by < S.nb[1]; ++by)
        for (int bz = 0; bz < S.nb[2]; ++bz) {
          std::uint8_t mn = 255, mx = 0;
          forBrick(bx, by, bz, [&](int, int, int, std::uint8_t v) {
            mn = std::min(mn, v);
            mx = std::max(mx, v);
          });
          const std::size_t k = S.entry(4 * bx, 4 * by, 4 * bz);
          S.table[k] = mn;
          if (mx > mn && mn * static_cast<double>(F.unit) < keep) {
            store[k] = 1;
            ++S.fineBricks;
          }
        }
    if (S.fineBricks >= (1u << 24) - 1) {
      throw Error(
          ErrorCode::kInvalidArgument, "sphere checker", "distance field",
          "too many fine bricks (" + std::to_string(S.fineBricks) + "): use a larger fieldCell");
    }
    S.storage.assign(S.fineBricks * 64 + 64, 255);
    const auto addr = reinterpret_cast<std::uintptr_t>(S.storage.data());
    S.poolOffset = (64 - addr % 64) % 64;
    std::uint32_t next = 0;
    for (int bx = 0; bx < S.nb[0]; ++bx)
      for (int by = 0; by < S.nb[1]; ++by)
        for (int bz = 0; bz < S.nb[2]; ++bz) {
          const std::size_t k = S.entry(4 * bx, 4 * by, 4 * bz);
          if (!store[k]) continue;
          S.table[k] |= (next + 1) << 8;
          std::uint8_t* out = S.storage.data() + S.poolOffset + std::size_t(next) * 64;
          forBrick(bx, by, bz, [&](int ix, int iy, int iz, std::uint8_t v) {
            out[((ix & 3) << 4) | ((iy & 3) << 2) | (iz & 3)] = v;
          });
          ++next;
        }
    return S;
  }
};

// 1-D squared Euclidean distance transform (Felzenszwalb & Huttenlocher's lower envelope of
// parabolas) of f[0..n) with stride, in place; v, z, d are scratch of size n, n + 1, n.
void edt1d(float* f, int n, std::size_t stride, std::vector<int>& v, std::vector<float>& z,
           std::vector<float>& d) {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  int k = 0;
  v[0] = 0;
  z[0] = -kInf;
  z[1] = kInf;
  for (int q = 1; q < n; ++q) {
    const float fq = f[q * stride] + float(q) * q;
    float s = 0;
    for (;;) {  // z[0] = -inf ends the loop: every s is finite (f <= 1e20, not infinity)
      const int p = v[k];
      s = (fq - (f[p * stride] + float(p) * p)) / (2.0f * (q - p));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = s;
    z[k + 1] = kInf;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[k + 1] < q)
      ++k;
    const float dq = float(q - v[k]);
    d[q] = dq * dq + f[v[k] * stride];
  }
  for (int q = 0; q < n; ++q)
    f[q * stride] = d[q];
}

// World field from primitives: mark every cell whose box may meet a primitive (its centre
// within the half diagonal), dilate by one cell and take the Euclidean distance transform of
// the centres. For cells A and B at integer offset D the distance between their boxes is
// h |max(|D| - 1, 0)|, which equals the smallest centre distance from A to the 3x3x3
// dilation of B: so the transform of the dilated marks bounds the distance from any point of
// A to any geometry point (whose cell is marked) from below, with no half-diagonal loss on A.
//
// region (SphereCheckerOptions::fieldRegionLo / Hi): the grid spans only that box (clipped to
// the geometry's box plus a cell). Geometry outside the grid leaves no marks, so every cell's
// value is also clamped to the distance from the cell to the grid's faces (a point of the
// cell is at least that far from anything behind them); outside the grid the bound stays the
// distance to the box of all the geometry (usually 0 there: exact tests decide).
DistanceField buildWorldField(const std::vector<Prim>& prims, double cell,
                              const SphereCheckerOptions* region = nullptr) {
  DistanceField F;
  if (prims.empty()) return F;
  Vec3 lo = Vec3::Constant(1e30), hi = Vec3::Constant(-1e30);
  for (const Prim& p : prims) {
    const Aabb b = primAabb(p);
    lo = lo.cwiseMin(b.lo);
    hi = hi.cwiseMax(b.hi);
  }
  F.unit = static_cast<float>(cell / 8);
  const bool clipped = region && region->hasFieldRegion();
  if (clipped) {
    Vec3 glo = (lo - Vec3::Constant(cell)).cwiseMax(region->fieldRegionLo);
    Vec3 ghi = (hi + Vec3::Constant(cell)).cwiseMin(region->fieldRegionHi);
    for (int i = 0; i < 3; ++i) {
      if (glo[i] > ghi[i]) {  // the box misses the geometry on this axis: one layer of cells
        glo[i] = std::clamp(region->fieldRegionLo[i], lo[i] - cell, hi[i] + cell);
        ghi[i] = glo[i];
      }
    }
    F.setup(glo, ghi, cell, 0.0);
    F.clipped = true;
    for (int i = 0; i < 3; ++i) {
      F.gLo[i] = static_cast<float>(lo[i]);
      F.gHi[i] = static_cast<float>(hi[i]);
    }
  } else {
    F.setup(lo, hi, cell, cell);
  }
  const int nx = F.dims[0], ny = F.dims[1], nz = F.dims[2];
  const std::size_t n = F.value.size();
  std::vector<std::uint8_t> occ(n, 0);
  const double hd = 0.5 * std::sqrt(3.0) * cell + 1e-4;
  const float hd2 = static_cast<float>(hd * hd);
  for (const Prim& p : prims) {
    const Aabb b = primAabb(p);
    if (clipped) {
      bool away = false;
      for (int i = 0; i < 3; ++i)
        away |= b.hi[i] + hd < F.lo[i] || b.lo[i] - hd > F.lo[i] + F.dims[i] * cell;
      if (away) continue;
    }
    int i0[3], i1[3];
    for (int i = 0; i < 3; ++i) {
      i0[i] = std::clamp(static_cast<int>(std::floor((b.lo[i] - hd - F.lo[i]) / cell)), 0,
                         F.dims[i] - 1);
      i1[i] = std::clamp(static_cast<int>(std::floor((b.hi[i] + hd - F.lo[i]) / cell)), 0,
                         F.dims[i] - 1);
    }
    for (int ix = i0[0]; ix <= i1[0]; ++ix)
      for (int iy = i0[1]; iy <= i1[1]; ++iy)
        for (int iz = i0[2]; iz <= i1[2]; ++iz) {
          const std::size_t k = F.index(ix, iy, iz);
          if (occ[k]) continue;
          const Vec3 c = F.center(ix, iy, iz);
          if (primDist2(p, static_cast<float>(c.x()), static_cast<float>(c.y()),
                        static_cast<float>(c.z())) <= hd2)
            occ[k] = 1;
        }
  }
  // Dilation by one cell, separably along z, y, x.
  std::vector<std::uint8_t> tmp(n);
  const std::size_t stride[3] = {static_cast<std::size_t>(ny) * nz, static_cast<std::size_t>(nz),
                                 1};
  for (int axis = 2; axis >= 0; --axis) {
    const int len = F.dims[axis];
    for (std::size_t k = 0; k < n; ++k) {
      const int idx = static_cast<int>((k / stride[axis]) % len);
      std::uint8_t m = occ[k];
      if (idx > 0) m |= occ[k - stride[axis]];
      if (idx + 1 < len) m |= occ[k + stride[axis]];
      tmp[k] = m;
    }
    occ.swap(tmp);
  }
  std::vector<float> f(n);
  for (std::size_t k = 0; k < n; ++k)
    f[k] = occ[k] ? 0.0f : 1e20f;
  const int maxDim = std::max({nx, ny, nz});
  std::vector<int> v(maxDim);
  std::vector<float> z(maxDim + 1), d(maxDim);
  for (int ix = 0; ix < nx; ++ix)  // along z
    for (int iy = 0; iy < ny; ++iy)
      edt1d(f.data() + F.index(ix, iy, 0), nz, 1, v, z, d);
  for (int ix = 0; ix < nx; ++ix)  // along y
    for (int iz = 0; iz < nz; ++iz)
      edt1d(f.data() + F.index(ix, 0, iz), ny, stride[1], v, z, d);
  for (int iy = 0; iy < ny; ++iy)  // along x
    for (int iz = 0; iz < nz; ++iz)
      edt1d(f.data() + F.index(0, iy, iz), nx, stride[0], v, z, d);
  for (std::size_t k = 0; k < n; ++k)
    F.store(k, cell * std::sqrt(static_cast<double>(f[k])));
  if (clipped) {
    // Clamp to the distance to the grid's faces (in whole cells: from the cell's box). The
    // last layer of cells may reach past the region's face: measured from the grid's own.
    for (int ix = 0; ix < nx; ++ix)
      for (int iy = 0; iy < ny; ++iy)
        for (int iz = 0; iz < nz; ++iz) {
          const int c = std::min({ix, nx - 1 - ix, iy, ny - 1 - iy, iz, nz - 1 - iz});
          const double q = std::floor(c * cell * (1 - 1e-6) / F.unit);
          std::uint8_t& val = F.value[F.index(ix, iy, iz)];
          val = std::min(val, static_cast<std::uint8_t>(std::min(255.0, q)));
        }
  }
  return F;
}

// Small field around a handful of primitives (robot links fixed on the base), exact per cell
// centre minus the half diagonal; outside it the bounding-box distance applies.
DistanceField buildLocalField(const std::vector<Prim>& prims, double cell, double margin) {
  DistanceField F;
  if (prims.empty()) return F;
  Vec3 lo = Vec3::Constant(1e30), hi = Vec3::Constant(-1e30);
  for (const Prim& p : prims) {
    const Aabb b = primAabb(p);
    lo = lo.cwiseMin(b.lo);
    hi = hi.cwiseMax(b.hi);
  }
  F.unit = static_cast<float>(cell / 8);
  F.setup(lo, hi, cell, margin);
  const double hd = 0.5 * std::sqrt(3.0) * cell + 1e-5;
  for (int ix = 0; ix < F.dims[0]; ++ix)
    for (int iy = 0; iy < F.dims[1]; ++iy)
      for (int iz = 0; iz < F.dims[2]; ++iz) {
        const Vec3 c = F.center(ix, iy, iz);
        float best = 1e30f;
        for (const Prim& p : prims)
          best = std::min(best, primDist2(p, static_cast<float>(c.x()), static_cast<float>(c.y()),
                                          static_cast<float>(c.z())));
        F.store(F.index(ix, iy, iz), std::sqrt(static_cast<double>(best)) - hd);
      }
  return F;
}

struct Sphere4 {
  float c[3] = {0, 0, 0};
  float r = 0;
};

// Forward kinematics of the links that move relative to the base, float, base frame.
struct FkStep {
  int parent = -1, child = -1;  // model links
  int type = 0, qIndex = -1, mimicOf = -1;
  double mimicMul = 1, mimicOff = 0;
  // X_ParentJoint * (joint motion) = J0 + c Jc + s Js, rows (r_k0, r_k1, r_k2, t_k): revolute
  // R(a, v) = a a^T + cos v (I - a a^T) + sin v [a]x, so c = cos v, s = sin v; prismatic
  // t += v R a, so Jc = 0, s = v; fixed Jc = Js = 0. One 4-wide multiply-add per row and term.
  V4 J0[3] = {}, Jc[3] = {}, Js[3] = {};
};

// sin and cos of an angle (rad). Reduced to [-pi/4, pi/4] in double (round-to-nearest by the
// 1.5 * 2^52 trick: no libm call, no rounding-mode dependence beyond the default), so a large
// continuous-joint angle keeps its precision, then Cephes' single-precision minimax polynomials
// (error ~1e-7, far below the 1e-4 m slack of the float pipeline). |x| >= 2^40 rad or non-finite:
// NaN (every later field test then fails, as with std::sin of a non-finite angle).
[[gnu::always_inline]] inline void sinCos(double x, float& sn, float& cs) {
  constexpr double kRound = 6755399441055744.0;  // 1.5 * 2^52
  const double y = x * (2.0 / M_PI);
  if (!(std::abs(y) < 1099511627776.0)) {  // 2^40; also NaN
    sn = cs = std::numeric_limits<float>::quiet_NaN();
    return;
  }
  const double k = (y + kRound) - kRound;
  const double red = (x - k * 1.5707963267948966) - k * 6.123233995736766e-17;
  const int q = static_cast<int>(static_cast<long long>(k) & 3);
  const float r = static_cast<float>(red), r2 = r * r;
  const float sp =
      r + r * r2 * (-1.6666654611e-1f + r2 * (8.3321608736e-3f + r2 * -1.9515295891e-4f));
  const float cp =
      1.0f - 0.5f * r2 +
      r2 * r2 *
          (4.166664568298827e-2f + r2 * (-1.388731625493765e-3f + r2 * 2.443315711809948e-5f));
  const float s0 = (q & 1) ? cp : sp, c0 = (q & 1) ? sp : cp;
  sn = (q & 2) ? -s0 : s0;
  cs = ((q + 1) & 2) ? -c0 : c0;
}

class SphereChecker;

class SphereWorkspace final : public CollisionWorkspace {
 public:
  explicit SphereWorkspace(std::shared_ptr<const SphereChecker> checker);
  bool inCollision(const RobotState& state, const QueryOptions& options) override;
  void collidingPairs(const RobotState& state, std::vector<CollisionPair>& out,
                      const QueryOptions& options) override;
  double minDistance(const RobotState& state, const QueryOptions& options,
                     CollisionPair* closest) override;
  bool inCollisionWithClearance(const RobotState& state, std::span<float> linkClearance,
                                std::span<float> pairClearance,
                                const QueryOptions& options) override;
  bool inCollisionWithRadius(const RobotState& state, std::span<const double> linkRate,
                             std::span<const double> pairRate, double floor, double& radius,
                             const QueryOptions& options) override;

 private:
  void update(const RobotState& state);
  // Returns true on the first hit when out is null; else appends every pair.
  bool envLink(int link, const QueryOptions& o, std::vector<CollisionPair>* out);
  bool selfPair(int a, int b) const;
  // Fast path (inCollision): per-base-pose cache of the fixed links, field lookups per link
  // bounding sphere, then per sphere, exact primitive tests only where the fields are unsure.
  void refreshBase(const RobotState& state, const QueryOptions& o);
  bool sphereHitsEnv(const float* m, float r, int l, const QueryOptions& o,
                     std::vector<CollisionPair>* out = nullptr);
  // A fixed link with a fine cover, base at X: a coarse sphere touching the world refined by
  // the fine spheres meeting it (the same test on the fast and the general path).
  bool fixedLinkHitsEnv(int l, const F34& X, const QueryOptions& o, const std::vector<int>& large,
                        std::vector<CollisionPair>* out = nullptr);
  // The large boxes kept out of the world fields (floor, walls, tubs): true when the sphere
  // (map frame) is farther than r from every one in `large` that link l may touch.
  bool largeClear(const float* m, float r, int l, const QueryOptions& o,
                  const std::vector<int>& large) const;
  // Fixed link l (exact primitives) against the active large boxes at the cached base pose,
  // exactly: kLargeClear (no box within reach), kLargeHit (a box penetrates a primitive by more
  // than the slack: FCL reports it too) or kLargeUnsure (decided by the sphere path).
  enum LargeStage { kLargeClear, kLargeHit, kLargeUnsure };
  LargeStage fixedLargeStage(int l, const float* boundCenter, float boundRadius,
                             const QueryOptions& o);
  bool skipLarge_ = false;  // sphereHitsEnv ignores the large boxes (settled by the stage above)

  void ensureSpheres(int l);
  void ensureClusters(int l);
  void ensurePrims(int l);
  // exactConfirm: FCL on the exact geometry at the query's exact (double) link poses; pairs
  // found free are remembered for the rest of the query.
  void beginQuery(const RobotState& state);
  const Pose& exactPose(int l);
  bool confirmEnv(int l, int object);
  bool confirmSelf(int a, int b);
  bool fastEnvLink(int l, const QueryOptions& o);
  // fastEnvLink's first test: link l's bounding sphere cleared by the world field (inside its
  // grid; outside, false: fastEnvLink decides). G_MapBase_ as four columns (one multiply-add
  // per column, the same float operations in the same order as apply()).
  inline bool envBoundClears(int l) const;
  bool fastFixedSelf(int l, const QueryOptions& o);
  bool fastMovingPair(int a, int b);
  // Lower bound of the distance field F (frame: X * base frame, X null = base frame) minus the
  // spheres of link l, descending into the clusters within `refine`.
  float refinedClearance(int l, const DistanceField& F, const F34* X, float refine);
  // Lower bound of the distance between moving links a and b (as fastMovingPair tests them).
  float refinedPairClearance(int a, int b, float refine);

  std::shared_ptr<const SphereChecker> keep_;
  const SphereChecker& ck_;
  std::vector<Pose> linkPoses_;
  std::vector<float> x_, y_, z_, r_;
  std::vector<float> bx_, by_, bz_;           // link bounding-sphere centres in map
  std::vector<std::vector<Prim>> linkPrims_;  // robot link primitives in map (this query)
  std::vector<std::uint32_t> stamp_;
  std::uint32_t tick_ = 0;
  // Fast path state. x_, y_, z_ hold base-frame sphere centres there (map in the slow path).
  std::vector<F34> F_;                        // base-frame link poses
  std::vector<Sphere4> bRoot_;                // link bounding-sphere centres, base frame
  std::vector<std::vector<Prim>> rootPrims_;  // moving links' primitives, base frame
  std::vector<std::uint32_t> sphereTick_, primTick_, clusterTick_;
  std::vector<float> qx_, qy_, qz_;  // cluster centres, base frame
  // The fast-path tests that found the last collisions, most recent first (tried first by the
  // next query, in this order; a hit moves its test to the front). Queries come in coherent
  // streams: the same few tests (the arm's lower links against the chassis and box, the wrist
  // against the forearm) find most collisions of a stop.
  static constexpr int kHintFixed = 0, kHintEnv = 1, kHintPair = 2;
  static constexpr int kHints = 1;  // 2 and 4 measured no faster (session 6)
  struct Hint {
    int kind = -1, link = -1, a = -1, b = -1;  // pairs: (a, b), link = the later of the two
    int pair = -1;                             // pairs: the movingPairs_ index
    int code = -1;  // the test as one integer (hintCode): what the chain compares
  };
  // kind, link and pair as one integer: fixed-self link l -> l, env l -> L + l, pair k -> 2L + k
  // (L = number of links), so the chain's "was this test run as a hint" is one compare.
  int hintCode(int kind, int l, int pair) const {
    const int L = static_cast<int>(bRoot_.size());
    return kind == kHintPair ? 2 * L + pair : kind == kHintEnv ? L + l : l;
  }
  Hint hints_[kHints];
  std::uint32_t queryTick_ = 0;
  const RobotState* state_ = nullptr;
  std::vector<Pose> exactPoses_;
  bool exactPosesValid_ = false;
  std::vector<std::pair<int, int>> exactFree_;  // (link, link) or (link, -1 - object)
  F34 X_MapBase_;
  // The fast path's world lookups: X_MapBase_ followed by the map -> grid coordinates of
  // envSparse_ ((p - lo) * inv), and every radius as its threshold byte in envSparse_
  // (SparseField::threshold): spheres, clusters, link bounding spheres.
  F34 G_MapBase_;
  V4 Gcol_[4] = {};  // G_MapBase_'s columns (lane 3: 0)
  std::vector<std::uint32_t> envThrSphere_, envThrCluster_, envThrBound_;
  std::vector<float> gx_, gy_, gz_;  // sphere centres in grid coordinates (fastEnvLink)
  F34 updateBase_;                   // X_MapBase of the last update()
  Eigen::Matrix4d baseKey_ = Eigen::Matrix4d::Zero();
  std::uint64_t baseAllowedId_ = 0;
  bool baseValid_ = false, baseEnvHit_ = false;
  std::vector<int> activeLarge_;  // large boxes near a fixed link at the cached base pose
  // Joint tables: usable under the allowed matrix tableAllowedId_ (a table whose pair the
  // matrix allows is not read), and the query in which each said "free".
  std::vector<char> tableOk_;
  std::uint64_t tableAllowedId_ = ~std::uint64_t{0};
  std::vector<std::uint32_t> tableFree_;
  std::vector<int> axisCell_;  // per SphereChecker::tableAxes_ entry: this query's cell
  bool tableSaysFree(int t) const { return t >= 0 && tableFree_[t] == queryTick_; }
};

// Workspaces hold a shared_ptr to their checker, so they may outlive the caller's.
class SphereChecker final : public CollisionChecker,
                            public std::enable_shared_from_this<SphereChecker> {
 public:
  SphereChecker(ScenePtr scene, const SphereCheckerOptions& opt,
                const SphereChecker* previous = nullptr);
  std::string_view backendName() const override { return "spheres"; }
  const CollisionScene& scene() const override { return *scene_; }
  std::unique_ptr<CollisionWorkspace> makeWorkspace() const override {
    return std::make_unique<SphereWorkspace>(shared_from_this());
  }

  ScenePtr scene_;
  SphereCheckerOptions opt_;
  // Robot spheres, link frame, SoA; link l owns [begin_[l], begin_[l + 1]).
  std::vector<float> lx_, ly_, lz_, lr_;
  std::vector<int> begin_;
  // Clusters, link frame: link l owns clusters [clBegin_[l], clBegin_[l + 1]); cluster k holds
  // spheres [cs_[k], ce_[k]) and encloses them (centre cx/cy/cz, radius cr incl. padding).
  std::vector<int> clBegin_, cs_, ce_;
  std::vector<float> cx_, cy_, cz_, cr_;
  int numClusters(int l) const { return clBegin_[l + 1] - clBegin_[l]; }
  // exactConfirm: FCL geometry of every robot link (link frame) and object (map frame).
  std::vector<std::vector<std::pair<FclGeometryPtr, Pose>>> robotExact_, objectExact_;
  std::vector<Vec3> boundCenter_;  // link frame
  std::vector<float> boundRadius_;
  std::vector<int> modelLink_;
  // Exact primitives of each robot link in its link frame (empty when a link has a mesh): self
  // pairs test one link's spheres against the other's exact shapes, halving the padding.
  std::vector<std::vector<Prim>> linkPrims_;
  // Environment.
  std::vector<Prim> prims_;
  Vec3 gridLo_ = Vec3::Zero();
  int dims_[3] = {0, 0, 0};
  double cell_ = 0.1;
  std::vector<std::uint32_t> cellStart_, cellItems_;

  // World-field reuse (makeSphereChecker with a previous checker): the checker whose fields
  // compileFast copies (null: built), the prims_ indices of the objects it does not have.
  const SphereChecker* reuseFrom_ = nullptr;
  std::vector<int> addedPrims_;
  bool fieldsReused_ = false;
  void planFieldReuse(const SphereChecker& prev);
  // Lowers a packed field's values around primitive p (exact distance from each cell centre
  // minus the half diagonal), and grows its geometry box to hold p.
  static void lowerAround(DistanceField& F, const Prim& p);

  // Fast path (compileFast).
  void compileFast();
  // Joint tables (SphereCheckerOptions::jointTableCells), built at the end of compileFast.
  enum : std::uint8_t { kCellUnsure = 0, kCellFree = 1, kCellHit = 2 };
  struct JointTable {
    int link = -1;              // fixed-self test of this moving link, or -1
    int pair = -1;              // else this movingPairs_ index
    std::vector<int> partners;  // links whose allowed entries void the table (l's or b)
    int dims = 0, q[2] = {-1, -1}, n[2] = {1, 1};
    double lo[2] = {0, 0}, inv[2] = {1, 1};
    // Row-major over (q[0], q[1]), two bits per cell (four cells a byte: the tables of a robot
    // stay within a few kB of L1, the reads are random).
    std::vector<std::uint8_t> bits;
    std::size_t cells = 0;
    std::size_t decided = 0;
    // The cell of configuration q, kCellUnsure outside the joint limits (or NaN).
    std::uint8_t lookup(const Eigen::VectorXd& qv) const {
      std::size_t idx = 0;
      for (int d = 0; d < dims; ++d) {
        const double f = (qv[q[d]] - lo[d]) * inv[d];
        if (!(f >= 0 && f <= n[d])) return kCellUnsure;
        idx = idx * static_cast<std::size_t>(n[d]) +
              static_cast<std::size_t>(std::min(static_cast<int>(f), n[d] - 1));
      }
      return (bits[idx >> 2] >> ((idx & 3) * 2)) & 3u;
    }
    void set(std::size_t idx, std::uint8_t v) {
      bits[idx >> 2] = static_cast<std::uint8_t>(bits[idx >> 2] | (v << ((idx & 3) * 2)));
    }
  };
  void buildJointTables();
  std::vector<JointTable> jointTables_;
  std::vector<int> fixedTable_;  // moving link -> jointTables_ index of its fixed-self test, -1
  std::vector<int> pairTable_;   // movingPairs_ index -> jointTables_ index, -1
  double jointTableMs_ = 0;
  bool jointTablesShared_ = false;
  std::vector<std::vector<int>> pairsAtIdx_;  // movingPairs_ indices, parallel to pairsAt_
  // The moving-pair tests of inCollision, flat per link (parallel to pairsAt_): the two links,
  // the movingPairs_ index, its joint table (-1: none) and the squared sum of the bounding
  // radii (float, as the test computes it).
  struct PairTest {
    int a, b, pair, table;
    float rr2;
  };
  std::vector<std::vector<PairTest>> pairTests_;
  // The joint tables' axes, deduplicated (tables over the same joint share its cells), so a
  // query computes each joint's cell once; per table its axes (a1 = -1: one joint) and the
  // second axis' cell count. Built with pairTests_.
  struct TableAxis {
    int q;
    double lo, inv;
    int n;
  };
  std::vector<TableAxis> tableAxes_;
  struct TableRef {
    int a0, a1, n1;
  };
  std::vector<TableRef> tableRefs_;
  // inCollision's chain of tests, flat, in its order: after FK step k the tests of the links it
  // places (linksAtStep_[k]), per link its fixed-self test (when it has partners), its world
  // test, then its pairs (pairTests_). Per test: the step it needs placed, the link, the joint
  // table (-1: none), its hint code (SphereWorkspace::hintCode); pairs: the two links, the
  // movingPairs_ index and the squared sum of the bounding radii. Built with pairTests_.
  enum { kTestFixed = 0, kTestEnv = 1, kTestPair = 2 };
  struct ChainTest {
    int kind, step, link, table, code, a, b, pair;
    float rr2;
  };
  std::vector<ChainTest> chain_;
  void buildPairTests();
  // Step s: child = parent * (J0 + c Jc + sn Js) (see FkStep), into rows and F.
  void fkStep(const FkStep& s, float c, float sn, F34* F) const;
  // Lazy order of the fast path: after FK step k, test the moving links it places
  // (linksAtStep_[k]) and, after link l, its pairs with links placed before (pairsAt_[l]); a
  // collision found early skips the rest of the chain.
  std::vector<std::vector<int>> linksAtStep_;
  std::vector<std::vector<std::pair<int, int>>> pairsAt_;
  std::vector<int> stepOf_;  // moving link -> fk_ index that places it (-1: fixed link)
  std::vector<char> fixed_;  // per robot link: geometry constant in the base frame
  std::vector<int> moving_, fixedLinks_;  // robot link indices
  std::vector<FkStep> fk_;
  std::vector<F34> constPose_;           // base-frame poses of frame-fixed links
  std::vector<Sphere4> boundC_;          // link bounding spheres, link frame
  std::vector<Sphere4> fixedRootBound_;  // fixed links' bounding spheres, base frame
  std::vector<std::vector<Sphere4>> fixedRootSpheres_;
  // Fixed links: a fine cover (base frame) and, per sphere of fixedRootSpheres_, the fine
  // spheres that meet it (they cover the link's geometry inside it): a coarse sphere touching
  // the world is refined once per base pose before the base counts as colliding.
  std::vector<std::vector<Sphere4>> fixedFineSpheres_;
  std::vector<std::vector<std::vector<std::uint32_t>>> fixedChildren_;
  std::vector<std::vector<Prim>> fixedRootPrims_;  // exact shapes (or spheres), base frame
  std::vector<std::vector<int>> partners_;         // moving link -> fixed links it may hit
  std::vector<int> partnerField_;                  // moving link -> partnerFields_ index or -1
  std::vector<DistanceField> partnerFields_;       // base frame (clearances)
  std::vector<Sphere4> partnerBall_;  // per partnerFields_ entry: a ball holding its primitives
  std::vector<SparseField> partnerSparse_;  // the same, brick map (inCollision)
  std::vector<std::pair<int, int>> fixedSelfHits_, movingPairs_;
  std::vector<int> movingPairSlot_;  // movingPairs_[k] is scene().selfPairs()[slot]
  DistanceField envField_;           // map frame (clearances, general path)
  SparseField envSparse_;            // the same values as a brick map (inCollision)
  double keep_ = 0;                  // sparseKeep() as resolved
  // The links fixed on the base (tested once per base pose) use a second field without the large
  // boxes (floor, walls, tubs: an extent of 1 m or more), which would mark every cell near them
  // as "near something" (the floor under all the chassis' spheres); those boxes are tested
  // exactly instead. The moving links keep envField_ (one lookup, no per-box tests: measured
  // faster than this field plus exact tests against the large boxes near the arm).
  std::vector<int> large_;              // prims_ indices
  std::vector<char> isLarge_;           // per prims_ entry
  SparseField baseSparse_;              // empty when there are no large boxes (then envSparse_)
  DistanceField baseField_;             // the same values, packed (kept for field reuse)
  const SparseField* small_ = nullptr;  // baseSparse_ or envSparse_; null: no small primitive
  std::vector<std::vector<Sphere4>> fixedRootClusters_;  // fixed links, base frame
  Sphere4 fixedUnion_;  // encloses every fixed link's bounding sphere, base frame
  bool baseClears(const float* m, float r) const { return !small_ || small_->clears(m, r); }
  bool baseClearsCoarse(const float* m, float r) const {
    return !small_ || small_->clearsCoarse(m, r);
  }
  // Bricks whose minimum reaches this are kept out of the sparse fields' pools (m): the
  // largest radius the fast path tests against them.
  // automatic: the largest radius itself, whatever opt_.sparseKeep says.
  double sparseKeep(bool automatic = false) const;
  // Near the geometry (cells whose bound is below reach, m), raises F's values to the distance
  // from the cell centre to the nearest primitive (exact, through the grid) minus the cell's
  // half diagonal: a lower bound for every point of the cell too, often centimetres above the
  // transform's (whose marks and dilation each cost up to a cell). skipLarge: F was built
  // without the large boxes. Fewer "unsure" lookups, so fewer exact primitive tests.
  void tightenField(DistanceField& F, double reach, bool skipLarge) const;
};

SphereChecker::SphereChecker(ScenePtr scene, const SphereCheckerOptions& opt,
                             const SphereChecker* previous)
    : scene_(std::move(scene)), opt_(opt) {
  const auto& S = *scene_;
  begin_.push_back(0);
  clBegin_.push_back(0);
  for (const auto& link : S.robotLinks()) {
    std::vector<Sphere> all;
    for (const auto& g : link.geometries) {
      auto s = enclosingSpheres(g, opt_);
      all.insert(all.end(), s.begin(), s.end());
    }
    // Clusters: voxel groups of the spheres, contiguous in the SoA arrays (one cluster, the
    // whole link, when the link has few spheres).
    std::vector<std::pair<int, int>> groupRanges;  // [begin, end) into `all` after reordering
    if (static_cast<int>(all.size()) > opt_.clusterMinSpheres && opt_.clusterCell > 0) {
      std::map<std::tuple<int, int, int>, std::vector<Sphere>> groups;
      for (const Sphere& sp : all) {
        groups[{static_cast<int>(std::floor(sp.center.x() / opt_.clusterCell)),
                static_cast<int>(std::floor(sp.center.y() / opt_.clusterCell)),
                static_cast<int>(std::floor(sp.center.z() / opt_.clusterCell))}]
            .push_back(sp);
      }
      all.clear();
      for (const auto& [key, members] : groups) {
        const int b = static_cast<int>(all.size());
        all.insert(all.end(), members.begin(), members.end());
        groupRanges.emplace_back(b, static_cast<int>(all.size()));
      }
    } else if (!all.empty()) {
      groupRanges.emplace_back(0, static_cast<int>(all.size()));
    }
    auto boundOf = [&](int b, int e, Vec3& c) {
      Vec3 lo = Vec3::Constant(1e30), hi = Vec3::Constant(-1e30);
      for (int i = b; i < e; ++i) {
        lo = lo.cwiseMin(all[i].center);
        hi = hi.cwiseMax(all[i].center);
      }
      c = b < e ? Vec3((lo + hi) / 2) : Vec3::Zero();
      double r = 0;
      for (int i = b; i < e; ++i)
        r = std::max(r, (all[i].center - c).norm() + all[i].radius + opt_.padding + kSlack);
      return r + kSlack;
    };
    Vec3 mid;
    const double br = boundOf(0, static_cast<int>(all.size()), mid);
    const int sphereBase = static_cast<int>(lx_.size());
    for (const auto& s : all) {
      const double r = s.radius + opt_.padding + kSlack;
      lx_.push_back(static_cast<float>(s.center.x()));
      ly_.push_back(static_cast<float>(s.center.y()));
      lz_.push_back(static_cast<float>(s.center.z()));
      lr_.push_back(static_cast<float>(r));
    }
    for (auto [b, e] : groupRanges) {
      Vec3 c;
      const double r = groupRanges.size() == 1 ? br : boundOf(b, e, c);
      if (groupRanges.size() == 1) c = mid;
      cx_.push_back(static_cast<float>(c.x()));
      cy_.push_back(static_cast<float>(c.y()));
      cz_.push_back(static_cast<float>(c.z()));
      cr_.push_back(static_cast<float>(r));
      cs_.push_back(sphereBase + b);
      ce_.push_back(sphereBase + e);
    }
    clBegin_.push_back(static_cast<int>(cx_.size()));
    boundCenter_.push_back(mid);
    boundRadius_.push_back(static_cast<float>(br));
    std::vector<Prim> lp;
    bool exact = true;
    for (const auto& g : link.geometries) {
      Prim p;
      const Mat3 R = g.X_LinkGeom.linear();
      const Vec3 t = g.X_LinkGeom.translation();
      for (int i = 0; i < 3; ++i)
        p.c[i] = static_cast<float>(t[i]);
      const Shape& sh = g.shape;
      if (sh.type == ShapeType::kBox) {
        p.type = kPBox;
        for (int k = 0; k < 3; ++k) {
          for (int i = 0; i < 3; ++i)
            p.a[3 * k + i] = static_cast<float>(R(i, k));
          p.h[k] = static_cast<float>(sh.size[k] / 2);
        }
      } else if (sh.type == ShapeType::kCylinder || sh.type == ShapeType::kCapsule) {
        p.type = sh.type == ShapeType::kCylinder ? kPCylinder : kPCapsule;
        for (int i = 0; i < 3; ++i)
          p.a[i] = static_cast<float>(R(i, 2));
        p.h[0] = static_cast<float>(sh.radius);
        p.h[1] = static_cast<float>(sh.length / 2);
      } else if (sh.type == ShapeType::kSphere) {
        p.type = kPSphere;
        p.h[0] = static_cast<float>(sh.radius);
      } else {
        exact = false;
      }
      lp.push_back(p);
    }
    linkPrims_.push_back(exact ? lp : std::vector<Prim>{});
    begin_.push_back(static_cast<int>(lx_.size()));
    modelLink_.push_back(link.link);
  }

  // Environment primitives in map coordinates.
  for (int o = 0; o < static_cast<int>(S.objects().size()); ++o) {
    const auto& obj = S.objects()[o];
    for (const auto& g : obj.geometries) {
      const Pose X = obj.X_MapObject * g.X_LinkGeom;
      const Mat3 R = X.linear();
      const Vec3 t = X.translation();
      Prim p;
      p.object = o;
      for (int i = 0; i < 3; ++i)
        p.c[i] = static_cast<float>(t[i]);
      const Shape& s = g.shape;
      switch (s.type) {
        case ShapeType::kBox:
          p.type = kPBox;
          for (int k = 0; k < 3; ++k) {
            for (int i = 0; i < 3; ++i)
              p.a[3 * k + i] = static_cast<float>(R(i, k));
            p.h[k] = static_cast<float>(s.size[k] / 2);
          }
          break;
        case ShapeType::kCylinder:
        case ShapeType::kCapsule:
          p.type = s.type == ShapeType::kCylinder ? kPCylinder : kPCapsule;
          for (int i = 0; i < 3; ++i)
            p.a[i] = static_cast<float>(R(i, 2));
          p.h[0] = static_cast<float>(s.radius);
          p.h[1] = static_cast<float>(s.length / 2);
          break;
        case ShapeType::kSphere:
          p.type = kPSphere;
          p.h[0] = static_cast<float>(s.radius);
          break;
        case ShapeType::kMesh:
          if (!s.mesh) {
            throw Error(ErrorCode::kUnsupported, "sphere checker", "mesh '" + s.meshPath + "'",
                        "mesh not loaded (load models with loadMeshes = true)");
          }
          for (const auto& tri : s.mesh->triangles) {
            Prim q;
            q.type = kPTriangle;
            q.object = o;
            const Vec3 va = X * s.mesh->vertices[tri[0]], vb = X * s.mesh->vertices[tri[1]],
                       vc = X * s.mesh->vertices[tri[2]];
            for (int i = 0; i < 3; ++i) {
              q.c[i] = static_cast<float>(va[i]);
              q.a[i] = static_cast<float>(vb[i]);
              q.a[3 + i] = static_cast<float>(vc[i]);
            }
            prims_.push_back(q);
          }
          continue;
      }
      prims_.push_back(p);
    }
  }
  if (opt_.exactConfirm || opt_.exactFixedLinks) {
    FclMeshCache meshes;
    for (const auto& link : S.robotLinks()) {
      auto& v = robotExact_.emplace_back();
      for (const auto& g : link.geometries)
        v.emplace_back(makeFclGeometry(g.shape, meshes), g.X_LinkGeom);
    }
    for (const auto& obj : S.objects()) {
      auto& v = objectExact_.emplace_back();
      for (const auto& g : obj.geometries)
        v.emplace_back(makeFclGeometry(g.shape, meshes), obj.X_MapObject * g.X_LinkGeom);
    }
  }
  // Bounding spheres from the AABBs; the grid spans their union.
  Vec3 lo = Vec3::Constant(1e30), hi = Vec3::Constant(-1e30);
  std::vector<Aabb> boxes;
  for (auto& p : prims_) {
    const Aabb b = primAabb(p);
    boxes.push_back(b);
    lo = lo.cwiseMin(b.lo);
    hi = hi.cwiseMax(b.hi);
    const Vec3 m = (b.lo + b.hi) / 2;
    for (int i = 0; i < 3; ++i)
      p.bc[i] = static_cast<float>(m[i]);
    p.br = static_cast<float>((b.hi - b.lo).norm() / 2 + 1e-5);
  }
  if (previous) planFieldReuse(*previous);
  if (prims_.empty()) {
    compileFast();
    return;
  }
  cell_ = std::max(opt_.gridCell, 1e-3);
  for (;;) {
    long total = 1;
    for (int i = 0; i < 3; ++i) {
      dims_[i] = std::max(1, static_cast<int>(std::ceil((hi[i] - lo[i]) / cell_)) + 1);
      total *= dims_[i];
    }
    if (total <= (1 << 22)) break;  // 4M cells at most; coarsen very large worlds
    cell_ *= 1.5;
  }
  gridLo_ = lo - Vec3::Constant(cell_ / 2);
  const std::size_t nCells = static_cast<std::size_t>(dims_[0]) * dims_[1] * dims_[2];
  std::vector<std::uint32_t> count(nCells + 1, 0);
  auto forCells = [&](const Aabb& b, auto&& fn) {
    int i0[3], i1[3];
    for (int i = 0; i < 3; ++i) {
      i0[i] =
          std::clamp(static_cast<int>(std::floor((b.lo[i] - gridLo_[i]) / cell_)), 0, dims_[i] - 1);
      i1[i] =
          std::clamp(static_cast<int>(std::floor((b.hi[i] - gridLo_[i]) / cell_)), 0, dims_[i] - 1);
    }
    for (int ix = i0[0]; ix <= i1[0]; ++ix)
      for (int iy = i0[1]; iy <= i1[1]; ++iy)
        for (int iz = i0[2]; iz <= i1[2]; ++iz)
          fn((static_cast<std::size_t>(ix) * dims_[1] + iy) * dims_[2] + iz);
  };
  for (const auto& b : boxes)
    forCells(b, [&](std::size_t c) { ++count[c + 1]; });
  for (std::size_t c = 0; c < nCells; ++c)
    count[c + 1] += count[c];
  cellStart_ = count;
  cellItems_.resize(count[nCells]);
  std::vector<std::uint32_t> fill(count.begin(), count.end() - 1);
  for (std::uint32_t p = 0; p < boxes.size(); ++p) {
    forCells(boxes[p], [&](std::size_t c) { cellItems_[fill[c]++] = p; });
  }
  compileFast();
}

void SphereChecker::planFieldReuse(const SphereChecker& prev) {
  // Only between checkers of one robot and the same field options (the fields' cells, region
  // and the robot-side radii they were tightened for); the objects compared by name, pose and
  // geometry.
  const SphereCheckerOptions& a = opt_;
  const SphereCheckerOptions& b = prev.opt_;
  // Regions: the previous one is kept when each face is within kRegionSlack of the one asked
  // for (the same stop, the base estimate a few cm off): outside the fields' box the exact
  // tests decide, so any box gives the same answers; a few cm at its faces are only slower.
  constexpr double kRegionSlack = 0.1;
  if (&prev.scene().robot() != &scene().robot() || a.fieldCell != b.fieldCell ||
      a.sparseKeep != b.sparseKeep || a.hasFieldRegion() != b.hasFieldRegion() ||
      (a.hasFieldRegion() &&
       !((a.fieldRegionLo - b.fieldRegionLo).cwiseAbs().maxCoeff() <= kRegionSlack &&
         (a.fieldRegionHi - b.fieldRegionHi).cwiseAbs().maxCoeff() <= kRegionSlack)))
    return;
  auto sameShape = [](const Shape& x, const Shape& y) {
    return x.type == y.type && x.size == y.size && x.radius == y.radius && x.length == y.length &&
           x.mesh == y.mesh && x.meshScale == y.meshScale;
  };
  const auto& objs = scene().objects();
  std::vector<char> added(objs.size(), 0);
  int numAdded = 0;
  for (std::size_t o = 0; o < objs.size(); ++o) {
    const auto k = prev.scene().findObject(objs[o].name);
    bool same = k.has_value();
    if (same) {
      const SceneObject& q = prev.scene().objects()[static_cast<std::size_t>(*k)];
      same = q.X_MapObject.matrix() == objs[o].X_MapObject.matrix() &&
             q.geometries.size() == objs[o].geometries.size();
      for (std::size_t g = 0; same && g < q.geometries.size(); ++g) {
        same = sameShape(q.geometries[g].shape, objs[o].geometries[g].shape) &&
               q.geometries[g].X_LinkGeom.matrix() == objs[o].geometries[g].X_LinkGeom.matrix();
      }
    }
    if (!same) {
      added[o] = 1;
      ++numAdded;
    }
  }
  std::vector<int> prims;
  for (int i = 0; i < static_cast<int>(prims_.size()); ++i) {
    if (added[static_cast<std::size_t>(prims_[i].object)]) prims.push_back(i);
  }
  // A few small objects (perceived flowers): lowering the fields around each costs about a
  // metre-sized block of cells; beyond that a fresh build is as cheap.
  if (numAdded > 32 || prims.size() > 64) return;
  for (int i : prims) {
    const Aabb bb = primAabb(prims_[i]);
    if ((bb.hi - bb.lo).maxCoeff() >= 1.0) return;
  }
  reuseFrom_ = &prev;
  addedPrims_ = std::move(prims);
}

void SphereChecker::lowerAround(DistanceField& F, const Prim& p) {
  const Aabb b = primAabb(p);
  for (int i = 0; i < 3; ++i) {
    F.gLo[i] = std::min(F.gLo[i], static_cast<float>(b.lo[i]));
    F.gHi[i] = std::max(F.gHi[i], static_cast<float>(b.hi[i]));
  }
  if (!F.bricks) return;
  const double h = F.h;
  const double hd = 0.5 * std::sqrt(3.0) * h + 1e-4;
  const double reachD = 255.0 * F.unit + hd;  // farther, the stored maximum is a bound anyway
  int i0[3], i1[3];
  for (int i = 0; i < 3; ++i) {
    i0[i] = std::max(0, static_cast<int>(std::floor((b.lo[i] - reachD - F.lo[i]) / h)));
    i1[i] = std::min(F.dims[i] - 1, static_cast<int>(std::floor((b.hi[i] + reachD - F.lo[i]) / h)));
    if (i0[i] > i1[i]) return;  // the block misses the grid
  }
  std::uint8_t* out = F.storage.data() + (F.bricks - F.storage.data());
  for (int ix = i0[0]; ix <= i1[0]; ++ix)
    for (int iy = i0[1]; iy <= i1[1]; ++iy)
      for (int iz = i0[2]; iz <= i1[2]; ++iz) {
        const Vec3 c = F.center(ix, iy, iz);
        const double d = std::sqrt(static_cast<double>(primDist2(p, static_cast<float>(c.x()),
                                                                 static_cast<float>(c.y()),
                                                                 static_cast<float>(c.z())))) *
                             (1 - 1e-6) -
                         hd;
        const double q = std::floor(std::max(0.0, d) * (1 - 1e-6) / F.unit);
        std::uint8_t& v = out[F.brickIndex(ix, iy, iz)];
        v = std::min(v, static_cast<std::uint8_t>(std::min(255.0, q)));
      }
}

// Links whose collision geometry is constant in the base frame ("fixed": the chassis, the box,
// the pedestal, and wheels, whose cylinders are symmetric about their spin axes) are checked
// against the world once per base pose; the rest move with q and get a float FK program.
void SphereChecker::compileFast() {
  const CollisionScene& S = *scene_;
  const Model& M = S.robot();
  const int nml = static_cast<int>(M.links.size());
  const int nl = static_cast<int>(S.robotLinks().size());
  // frameFixed: the link frame is constant in the base frame.
  std::vector<char> frameFixed(nml, 0);
  frameFixed[M.rootLink] = 1;
  for (int j : M.topologicalJoints()) {
    const Joint& jt = M.joints[j];
    frameFixed[jt.childLink] = frameFixed[jt.parentLink] && jt.type == JointType::kFixed;
  }
  std::vector<Pose> X0(nml);  // base-frame link poses at q = 0
  {
    RobotState s = S.defaultState();
    S.kinematics().linkPoses(s, X0.data());
  }
  boundC_.assign(nl, Sphere4{});
  for (int l = 0; l < nl; ++l) {
    for (int i = 0; i < 3; ++i)
      boundC_[l].c[i] = static_cast<float>(boundCenter_[l][i]);
    boundC_[l].r = boundRadius_[l];
    for (Prim& p : linkPrims_[l]) {  // bounding spheres (anyHit's generic path, transforms)
      std::copy(p.c, p.c + 3, p.bc);
      const float h0 = p.h[0], h1 = p.h[1], h2 = p.h[2];
      p.br = p.type == kPBox       ? std::sqrt(h0 * h0 + h1 * h1 + h2 * h2)
             : p.type == kPSphere  ? h0
             : p.type == kPCapsule ? h0 + h1
                                   : std::sqrt(h0 * h0 + h1 * h1);
    }
  }
  fixed_.assign(nl, 0);
  std::vector<char> needFrame(nml, 0);
  for (int l = 0; l < nl; ++l) {
    const RobotCollisionLink& link = S.robotLinks()[l];
    bool fixed = frameFixed[link.link] != 0;
    const int pj = M.links[link.link].parentJoint;
    if (!fixed && pj >= 0) {
      const Joint& jt = M.joints[pj];
      const bool spin = (jt.type == JointType::kRevolute || jt.type == JointType::kContinuous) &&
                        frameFixed[jt.parentLink] && !jt.mimicJoint;
      bool symmetric = spin && !link.geometries.empty();
      const Vec3 a = jt.axis.normalized();
      for (const auto& g : link.geometries) {
        if (!symmetric) break;
        const Vec3 t = g.X_LinkGeom.translation();
        const bool onAxis = (t - t.dot(a) * a).norm() < 1e-9;
        const ShapeType ty = g.shape.type;
        if (ty == ShapeType::kSphere) {
          symmetric = onAxis;
        } else if (ty == ShapeType::kCylinder || ty == ShapeType::kCapsule) {
          symmetric = onAxis && g.X_LinkGeom.linear().col(2).cross(a).norm() < 1e-9;
        } else {
          symmetric = false;
        }
      }
      fixed = symmetric;
    }
    fixed_[l] = fixed;
    if (!fixed) {
      for (int k = link.link; k >= 0 && !frameFixed[k];) {
        needFrame[k] = 1;
        const int j = M.links[k].parentJoint;
        k = j >= 0 ? M.joints[j].parentLink : -1;
      }
    }
  }
  constPose_.assign(nml, F34{});
  for (int k = 0; k < nml; ++k) {
    if (frameFixed[k]) constPose_[k] = toF34(X0[k]);
  }
  fk_.clear();
  for (int j : M.topologicalJoints()) {
    const Joint& jt = M.joints[j];
    if (!needFrame[jt.childLink]) continue;
    FkStep s;
    s.parent = jt.parentLink;
    s.child = jt.childLink;
    s.type = static_cast<int>(jt.type);
    s.qIndex = jt.qIndex;
    s.mimicMul = jt.mimicMultiplier;
    s.mimicOff = jt.mimicOffset;
    if (jt.qIndex < 0 && jt.mimicJoint) {
      if (auto leader = M.findJoint(*jt.mimicJoint)) s.mimicOf = M.joints[*leader].qIndex;
    }
    {
      const Mat3 R = jt.X_ParentJoint.linear();
      const Vec3 t = jt.X_ParentJoint.translation();
      const Vec3 a = jt.axis.norm() > 0 ? Vec3(jt.axis.normalized()) : Vec3::UnitZ();
      Mat3 A0 = R, Ac = Mat3::Zero(), As = Mat3::Zero();
      Vec3 t0 = t, ts = Vec3::Zero();
      if (jt.type == JointType::kRevolute || jt.type == JointType::kContinuous) {
        Mat3 cross;
        cross << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
        A0 = R * (a * a.transpose());
        Ac = R * (Mat3::Identity() - a * a.transpose());
        As = R * cross;
      } else if (jt.type == JointType::kPrismatic) {
        ts = R * jt.axis;  // as the scene's kinematics: t += v R axis
      }
      for (int k = 0; k < 3; ++k) {
        s.J0[k] = V4{static_cast<float>(A0(k, 0)), static_cast<float>(A0(k, 1)),
                     static_cast<float>(A0(k, 2)), static_cast<float>(t0[k])};
        s.Jc[k] = V4{static_cast<float>(Ac(k, 0)), static_cast<float>(Ac(k, 1)),
                     static_cast<float>(Ac(k, 2)), 0.0f};
        s.Js[k] = V4{static_cast<float>(As(k, 0)), static_cast<float>(As(k, 1)),
                     static_cast<float>(As(k, 2)), static_cast<float>(ts[k])};
      }
    }
    fk_.push_back(s);
  }
  moving_.clear();
  fixedLinks_.clear();
  for (int l = 0; l < nl; ++l)
    (fixed_[l] ? fixedLinks_ : moving_).push_back(l);

  // Base-frame representation of the fixed links: exact primitives, else their spheres.
  fixedRootPrims_.assign(nl, {});
  fixedRootSpheres_.assign(nl, {});
  fixedFineSpheres_.assign(nl, {});
  fixedChildren_.assign(nl, {});
  fixedRootBound_.assign(nl, Sphere4{});
  fixedRootClusters_.assign(nl, {});
  for (int l : fixedLinks_) {
    const F34 X = toF34(X0[S.robotLinks()[l].link]);
    for (const Prim& p : linkPrims_[l]) {
      Prim q = p;
      transformPrim(X, p, q);
      fixedRootPrims_[l].push_back(q);
    }
    if (linkPrims_[l].empty()) {
      for (int i = begin_[l]; i < begin_[l + 1]; ++i) {
        Prim q;
        q.type = kPSphere;
        const float c[3] = {lx_[i], ly_[i], lz_[i]};
        apply(X, c, q.c);
        q.h[0] = lr_[i];
        for (int k = 0; k < 3; ++k)
          q.bc[k] = q.c[k];
        q.br = lr_[i];
        fixedRootPrims_[l].push_back(q);
      }
    }
    for (int i = begin_[l]; i < begin_[l + 1]; ++i) {
      const float c[3] = {lx_[i], ly_[i], lz_[i]};
      Sphere4 s;
      apply(X, c, s.c);
      s.r = lr_[i];
      fixedRootSpheres_[l].push_back(s);
    }
    if (opt_.fixedFineResolution > 0 && !opt_.exactFixedLinks) {
      SphereCheckerOptions fine = opt_;
      fine.resolution = opt_.fixedFineResolution;
      fine.maxSpheresPerGeometry = 1 << 20;
      fine.tightCovers = false;
      std::vector<Sphere4>& fs = fixedFineSpheres_[l];
      for (const auto& g : S.robotLinks()[l].geometries) {
        for (const Sphere& sp : enclosingSpheres(g, fine)) {
          const Vec3 c = X0[S.robotLinks()[l].link] * sp.center;
          Sphere4 f;
          for (int k = 0; k < 3; ++k)
            f.c[k] = static_cast<float>(c[k]);
          f.r = static_cast<float>(sp.radius + opt_.padding + kSlack);
          fs.push_back(f);
        }
      }
      auto& ch = fixedChildren_[l];
      ch.resize(fixedRootSpheres_[l].size());
      for (std::size_t i = 0; i < ch.size(); ++i) {
        const Sphere4& P = fixedRootSpheres_[l][i];
        for (std::uint32_t j = 0; j < fs.size(); ++j) {
          const float dx = fs[j].c[0] - P.c[0], dy = fs[j].c[1] - P.c[1], dz = fs[j].c[2] - P.c[2],
                      rr = fs[j].r + P.r + 1e-5f;
          if (dx * dx + dy * dy + dz * dz <= rr * rr) ch[i].push_back(j);
        }
      }
    }
    for (int k = clBegin_[l]; k < clBegin_[l + 1]; ++k) {
      const float c[3] = {cx_[k], cy_[k], cz_[k]};
      Sphere4 s;
      apply(X, c, s.c);
      s.r = cr_[k];
      fixedRootClusters_[l].push_back(s);
    }
    Sphere4 b;
    const float bc[3] = {static_cast<float>(boundCenter_[l].x()),
                         static_cast<float>(boundCenter_[l].y()),
                         static_cast<float>(boundCenter_[l].z())};
    apply(X, bc, b.c);
    b.r = boundRadius_[l];
    fixedRootBound_[l] = b;
  }
  {
    Vec3 lo = Vec3::Constant(1e30), hi = Vec3::Constant(-1e30);
    for (int l : fixedLinks_) {
      const Sphere4& b = fixedRootBound_[l];
      lo = lo.cwiseMin(Vec3(b.c[0] - b.r, b.c[1] - b.r, b.c[2] - b.r));
      hi = hi.cwiseMax(Vec3(b.c[0] + b.r, b.c[1] + b.r, b.c[2] + b.r));
    }
    const Vec3 c = fixedLinks_.empty() ? Vec3::Zero() : Vec3((lo + hi) / 2);
    float r = 0;
    for (int l : fixedLinks_) {
      const Sphere4& b = fixedRootBound_[l];
      r = std::max(r, static_cast<float>((Vec3(b.c[0], b.c[1], b.c[2]) - c).norm()) + b.r);
    }
    for (int i = 0; i < 3; ++i)
      fixedUnion_.c[i] = static_cast<float>(c[i]);
    fixedUnion_.r = r * 1.001f + 1e-4f;
  }

  // Self pairs: fixed-fixed (constant), moving-fixed (one field per distinct set of fixed
  // partners), moving-moving (bounding spheres, then spheres against exact shapes).
  partners_.assign(nl, {});
  fixedSelfHits_.clear();
  movingPairs_.clear();
  for (auto [a, b] : S.selfPairs()) {
    if (fixed_[a] && fixed_[b]) {
      bool hit = false;
      for (const Prim& p : fixedRootPrims_[a]) {
        for (const Sphere4& s : fixedRootSpheres_[b])
          hit |= primDist2(p, s.c[0], s.c[1], s.c[2]) <= s.r * s.r;
      }
      if (hit && (opt_.exactConfirm || opt_.exactFixedLinks)) {
        hit = exactCollide(robotExact_[a], X0[S.robotLinks()[a].link], robotExact_[b],
                           X0[S.robotLinks()[b].link]);
      }
      if (hit) fixedSelfHits_.emplace_back(a, b);
    } else if (fixed_[a] != fixed_[b]) {
      const int m = fixed_[a] ? b : a, f = fixed_[a] ? a : b;
      partners_[m].push_back(f);
    } else {
      movingPairs_.emplace_back(a, b);
    }
  }
  movingPairSlot_.clear();
  for (const auto& mp : movingPairs_) {
    const auto& sp = S.selfPairs();
    movingPairSlot_.push_back(static_cast<int>(std::find(sp.begin(), sp.end(), mp) - sp.begin()));
  }
  std::vector<int>& stepOf = stepOf_;
  stepOf.assign(nl, -1);
  linksAtStep_.assign(fk_.size(), {});
  for (int l : moving_) {
    for (std::size_t k = 0; k < fk_.size(); ++k) {
      if (fk_[k].child == S.robotLinks()[l].link) stepOf[l] = static_cast<int>(k);
    }
    linksAtStep_[stepOf[l]].push_back(l);
  }
  pairsAt_.assign(nl, {});
  pairsAtIdx_.assign(nl, {});
  for (std::size_t k = 0; k < movingPairs_.size(); ++k) {
    const auto [a, b] = movingPairs_[k];
    pairsAt_[stepOf[a] > stepOf[b] ? a : b].emplace_back(a, b);
    pairsAtIdx_[stepOf[a] > stepOf[b] ? a : b].push_back(static_cast<int>(k));
  }
  partnerField_.assign(nl, -1);
  std::vector<std::vector<int>> sets;
  for (int l : moving_) {
    if (partners_[l].empty()) continue;
    std::vector<int> set = partners_[l];
    std::sort(set.begin(), set.end());
    auto it = std::find(sets.begin(), sets.end(), set);
    if (it == sets.end()) {
      std::vector<Prim> prims;
      for (int f : set)
        prims.insert(prims.end(), fixedRootPrims_[f].begin(), fixedRootPrims_[f].end());
      partnerFields_.push_back(buildLocalField(prims, opt_.selfFieldCell, 0.3));
      // A ball holding every primitive of the set (their boxes, padded 0.1 mm for the float
      // shapes): a moving link's bounding sphere apart from it cannot meet any of them.
      Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
      for (const Prim& p : prims) {
        const Aabb b = primAabb(p);
        lo = lo.cwiseMin(b.lo);
        hi = hi.cwiseMax(b.hi);
      }
      Sphere4 ball;
      const Vec3 c = 0.5 * (lo + hi);
      for (int i = 0; i < 3; ++i)
        ball.c[i] = static_cast<float>(c[i]);
      ball.r = static_cast<float>(0.5 * (hi - lo).norm() * (1 + 1e-6) + 1e-4);
      if (prims.empty()) ball = Sphere4{{0, 0, 0}, 1e30f};  // never skips: the field decides
      partnerBall_.push_back(ball);
      sets.push_back(set);
      it = sets.end() - 1;
    }
    partnerField_[l] = static_cast<int>(it - sets.begin());
  }
  const double keep = keep_ = sparseKeep();
  const double reach = sparseKeep(true);  // tightening beyond the largest radius gains nothing
  for (DistanceField& F : partnerFields_) {
    partnerSparse_.push_back(SparseField::from(F, keep));
    F.pack();
  }
  large_.clear();
  isLarge_.assign(prims_.size(), 0);
  std::vector<Prim> small;
  for (int i = 0; i < static_cast<int>(prims_.size()); ++i) {
    const Prim& p = prims_[i];
    const Aabb b = primAabb(p);
    if (p.type == kPBox && (b.hi - b.lo).maxCoeff() >= 1.0 && large_.size() < 16) {
      large_.push_back(i);
      isLarge_[i] = 1;
    } else {
      small.push_back(p);
    }
  }
  const bool needBase = !small.empty() && !large_.empty();
  if (const SphereChecker* prev = reuseFrom_) {
    // The previous scene's fields bound the distance to a superset of the objects kept here
    // (removed ones only make them less tight), lowered around the objects added since.
    bool ok = !prims_.empty() && !prev->envField_.empty() && prev->keep_ == keep &&
              prev->large_.size() == large_.size() && (!needBase || !prev->baseField_.empty());
    for (std::size_t k = 0; ok && k < large_.size(); ++k) {
      const Prim &a = prims_[large_[k]], &b = prev->prims_[prev->large_[k]];
      ok = std::memcmp(a.c, b.c, sizeof a.c) == 0 && std::memcmp(a.a, b.a, sizeof a.a) == 0 &&
           std::memcmp(a.h, b.h, sizeof a.h) == 0;
    }
    for (int pi : addedPrims_)
      ok = ok && !isLarge_[pi];
    if (ok) {
      envField_ = prev->envField_;
      for (int pi : addedPrims_)
        lowerAround(envField_, prims_[pi]);
      envSparse_ = SparseField::from(envField_, keep);
      if (needBase) {
        baseField_ = prev->baseField_;
        for (int pi : addedPrims_)
          lowerAround(baseField_, prims_[pi]);
        baseSparse_ = SparseField::from(baseField_, keep);
        small_ = &baseSparse_;
      } else if (!small.empty()) {
        small_ = &envSparse_;
      }
      fieldsReused_ = true;
      opt_.fieldRegionLo = prev->opt_.fieldRegionLo;  // the region the fields span
      opt_.fieldRegionHi = prev->opt_.fieldRegionHi;
      reuseFrom_ = nullptr;
      buildJointTables();
      buildPairTests();
      return;
    }
    reuseFrom_ = nullptr;
  }
  if (!prims_.empty()) {
    envField_ = buildWorldField(prims_, opt_.fieldCell, &opt_);
    tightenField(envField_, reach, false);
    envSparse_ = SparseField::from(envField_, keep);
    envField_.pack();
  }
  if (needBase) {
    baseField_ = buildWorldField(small, opt_.fieldCell, &opt_);
    tightenField(baseField_, reach, true);
    baseSparse_ = SparseField::from(baseField_, keep);
    baseField_.pack();
    small_ = &baseSparse_;
  } else if (!small.empty()) {
    small_ = &envSparse_;  // no large boxes: the same field
  }                        // else no small primitives: the bound is infinite (null)
  buildJointTables();
  buildPairTests();
}

void SphereChecker::buildPairTests() {
  tableAxes_.clear();
  tableRefs_.clear();
  for (const JointTable& T : jointTables_) {
    int ax[2] = {-1, -1};
    for (int d = 0; d < T.dims; ++d) {
      const TableAxis A{T.q[d], T.lo[d], T.inv[d], T.n[d]};
      auto same = [&](const TableAxis& B) {
        return B.q == A.q && B.lo == A.lo && B.inv == A.inv && B.n == A.n;
      };
      const auto it = std::find_if(tableAxes_.begin(), tableAxes_.end(), same);
      ax[d] = static_cast<int>(it - tableAxes_.begin());
      if (it == tableAxes_.end()) tableAxes_.push_back(A);
    }
    tableRefs_.push_back({ax[0], ax[1], T.dims > 1 ? T.n[1] : 1});
  }
  pairTests_.assign(pairsAt_.size(), {});
  for (std::size_t l = 0; l < pairsAt_.size(); ++l) {
    for (std::size_t m = 0; m < pairsAt_[l].size(); ++m) {
      const auto [a, b] = pairsAt_[l][m];
      const int pk = pairsAtIdx_[l][m];
      const float rr = boundRadius_[a] + boundRadius_[b];
      pairTests_[l].push_back({a, b, pk, pairTable_[pk], rr * rr});
    }
  }
  chain_.clear();
  const int L = static_cast<int>(boundRadius_.size());
  for (int k = 0; k < static_cast<int>(fk_.size()); ++k) {
    for (int l : linksAtStep_[k]) {
      if (partnerField_[l] >= 0)
        chain_.push_back({kTestFixed, k, l, fixedTable_[l], l, -1, -1, -1, 0.0f});
      chain_.push_back({kTestEnv, k, l, -1, L + l, -1, -1, -1, 0.0f});
      for (const PairTest& pt : pairTests_[l])
        chain_.push_back({kTestPair, k, l, pt.table, 2 * L + pt.pair, pt.a, pt.b, pt.pair, pt.rr2});
    }
  }
}

namespace {

// Every input of SphereChecker::buildJointTables, as bytes: the tables depend only on the robot
// side (its spheres and shapes, joints, fixed-link partners), never on the environment, so
// checkers of one robot share them. The harvester and the server build a checker on every
// scene change, and building the tables costs 0.3-0.5 s.
struct JointTableInputs {
  std::vector<unsigned char> bytes;
  template <class T>
  void add(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    const auto* b = reinterpret_cast<const unsigned char*>(&v);
    bytes.insert(bytes.end(), b, b + sizeof(T));
  }
  template <class T>
  void add(const std::vector<T>& v) {
    add(v.size());
    for (const T& x : v)
      add(x);
  }
  template <class A, class B>
  void add(const std::pair<A, B>& v) {
    add(v.first);
    add(v.second);
  }
  void add(const Pose& X) {
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        add(X.matrix()(r, c));
  }
};

struct SharedJointTables {
  std::vector<unsigned char> inputs;
  std::shared_ptr<const void> tables;  // the checker's tables (type private to the checker)
};

std::mutex jointTableCacheMutex;
std::vector<SharedJointTables> jointTableCache;  // newest last, a few robots at most
constexpr std::size_t kJointTableCacheSize = 4;

}  // namespace

void SphereChecker::buildJointTables() {
  jointTables_.clear();
  const int nl = static_cast<int>(boundRadius_.size());
  fixedTable_.assign(nl, -1);
  pairTable_.assign(movingPairs_.size(), -1);
  if (opt_.jointTableCells <= 0) return;
  const auto t0 = std::chrono::steady_clock::now();
  struct Timer {  // records the build time on every exit
    std::chrono::steady_clock::time_point t0;
    double& ms;
    ~Timer() {
      ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    }
  } timer{t0, jointTableMs_};
  struct Built {
    std::vector<JointTable> tables;
    std::vector<int> fixedTable, pairTable;
  };
  JointTableInputs in;
  {
    const CollisionScene& S = *scene_;
    const Model& M = S.robot();
    in.add(opt_.jointTableCells);
    in.add(M.rootLink);
    for (const auto& L : M.links)
      in.add(L.parentJoint);
    for (const Joint& j : M.joints) {
      in.add(j.type);
      in.add(j.qIndex);
      in.add(j.parentLink);
      in.add(j.mimicJoint.has_value());
      in.add(j.limits.hasPosition);
      in.add(j.limits.lower);
      in.add(j.limits.upper);
      in.add(j.axis.x());
      in.add(j.axis.y());
      in.add(j.axis.z());
      in.add(j.X_ParentJoint);
    }
    for (const auto& l : S.robotLinks())
      in.add(l.link);
    in.add(S.defaultState().q.size());
    for (Eigen::Index k = 0; k < S.defaultState().q.size(); ++k)
      in.add(S.defaultState().q[k]);
    in.add(moving_);
    in.add(movingPairs_);
    in.add(modelLink_);
    in.add(begin_);
    in.add(lx_);
    in.add(ly_);
    in.add(lz_);
    in.add(lr_);
    in.add(partners_.size());
    for (const auto& v : partners_)
      in.add(v);
    in.add(fixedRootPrims_.size());
    for (const auto& v : fixedRootPrims_)
      in.add(v);
    in.add(linkPrims_.size());
    for (const auto& v : linkPrims_)
      in.add(v);
  }
  {
    std::lock_guard<std::mutex> lock(jointTableCacheMutex);
    for (const auto& c : jointTableCache) {
      if (c.inputs != in.bytes) continue;
      const auto& b = *static_cast<const Built*>(c.tables.get());
      jointTables_ = b.tables;
      fixedTable_ = b.fixedTable;
      pairTable_ = b.pairTable;
      jointTablesShared_ = true;
      return;
    }
  }
  // Sphere tests per cell above which a table is not built (mesh links with hundreds of
  // spheres: the build would cost seconds, and their pairs are not the fast path's hot tests).
  constexpr std::size_t kMaxTestsPerCell = 2048;
  const CollisionScene& S = *scene_;
  const Model& M = S.robot();
  // The movable joints between model link `root` and its descendant `tip` (root side first);
  // false when root is not an ancestor of tip or a joint cannot be tabulated (mimic, no limits).
  auto pathJoints = [&](int root, int tip, std::vector<int>& out) {
    out.clear();
    for (int k = tip; k != root;) {
      const int j = M.links[k].parentJoint;
      if (j < 0) return false;
      const Joint& jt = M.joints[j];
      if (jt.type != JointType::kFixed) {
        const bool kind = jt.type == JointType::kRevolute || jt.type == JointType::kPrismatic;
        if (!kind || jt.qIndex < 0 || jt.mimicJoint || !jt.limits.hasPosition ||
            !(jt.limits.upper > jt.limits.lower) || !std::isfinite(jt.limits.lower) ||
            !std::isfinite(jt.limits.upper))
          return false;
        out.push_back(j);
      }
      k = jt.parentLink;
    }
    std::reverse(out.begin(), out.end());
    return true;
  };
  // Any other joint moving a link of the test (a mimic joint elsewhere) would void the table:
  // the path covers every joint between the two sides, and the root side is rigid in its frame.
  constexpr double kEps = 5e-5;  // m: far above the float pipeline's rounding (~1e-6 m)
  struct Element {               // a moving sphere centre or shape (bounding sphere)
    Vec3 c;
    double extra;  // how far the element's points reach beyond c (0 for a sphere centre)
  };
  RobotState st = S.defaultState();
  st.X_MapBase = Pose::Identity();
  std::vector<Pose> P(static_cast<std::size_t>(S.kinematics().numLinks()));
  auto build = [&](JointTable& T, const std::vector<int>& joints, auto&& distances) {
    T.dims = static_cast<int>(joints.size());
    std::size_t total = 1;
    for (int d = 0; d < T.dims; ++d) {
      const Joint& jt = M.joints[joints[d]];
      T.q[d] = jt.qIndex;
      T.lo[d] = jt.limits.lower;
      T.n[d] = std::clamp(static_cast<int>(std::ceil((jt.limits.upper - jt.limits.lower) / 0.005)),
                          1, opt_.jointTableCells);
      T.inv[d] = T.n[d] / (jt.limits.upper - jt.limits.lower);
      total *= static_cast<std::size_t>(T.n[d]);
    }
    T.cells = total;
    T.bits.assign((total + 3) / 4, 0);          // kCellUnsure
    std::vector<std::pair<double, Element>> d;  // signed clearance of a sphere test, its mover
    for (std::size_t idx = 0; idx < total; ++idx) {
      double delta[2] = {0, 0};
      std::size_t rest = idx;
      for (int k = T.dims - 1; k >= 0; --k) {
        const int i = static_cast<int>(rest % static_cast<std::size_t>(T.n[k]));
        rest /= static_cast<std::size_t>(T.n[k]);
        st.q[T.q[k]] = T.lo[k] + (i + 0.5) / T.inv[k];
        // Half a cell, plus the rounding of the runtime's cell index at a cell boundary.
        delta[k] = 0.5 / T.inv[k] * (1 + 1e-6) + 1e-9;
      }
      S.kinematics().linkPoses(st, P.data());
      // The joints' axes at the cell centre.
      Vec3 o[2], a[2];
      bool revolute[2] = {false, false};
      for (int k = 0; k < T.dims; ++k) {
        const Joint& jt = M.joints[joints[k]];
        const Pose X = P[jt.parentLink] * jt.X_ParentJoint;
        o[k] = X.translation();
        a[k] = (X.linear() * jt.axis).normalized();
        revolute[k] = jt.type == JointType::kRevolute;
      }
      // How far a point of element e can move within the cell: the joint nearer the tip first
      // (its axis is where it is at the centre while the root-side joint stays), then the
      // root-side one, whose lever arm grew by at most the first displacement.
      auto reach = [&](const Element& e) {
        double D = 0;
        for (int k = T.dims - 1; k >= 0; --k) {
          if (!revolute[k]) {
            D += delta[k];
            continue;
          }
          const Vec3 v = e.c - o[k];
          const double rho = (v - v.dot(a[k]) * a[k]).norm() + e.extra;
          D += (rho + D) * delta[k];
        }
        return D;
      };
      d.clear();
      distances(P, d);
      bool free = true, hit = false;
      for (const auto& [g, e] : d) {
        const double D = reach(e);
        if (g - D <= kEps) free = false;
        if (g + D < -kEps) hit = true;
      }
      T.set(idx, hit ? kCellHit : (free ? kCellFree : kCellUnsure));
      T.decided += hit || free;
    }
  };
  auto sphereCentre = [&](const Pose& X, int i) { return Vec3(X * Vec3(lx_[i], ly_[i], lz_[i])); };
  std::vector<int> joints;
  // Moving links against the links fixed on the base (fastFixedSelf: l's spheres against the
  // partners' base-frame shapes).
  for (int l : moving_) {
    if (partners_[l].empty()) continue;
    if (!pathJoints(M.rootLink, S.robotLinks()[l].link, joints)) continue;
    if (joints.empty() || joints.size() > 2) continue;
    std::size_t tests = 0;
    for (int f : partners_[l])
      tests += fixedRootPrims_[f].size() * static_cast<std::size_t>(begin_[l + 1] - begin_[l]);
    if (tests > kMaxTestsPerCell) continue;
    JointTable T;
    T.link = l;
    T.partners = partners_[l];
    build(T, joints, [&](const std::vector<Pose>& Q, std::vector<std::pair<double, Element>>& d) {
      const Pose& X = Q[modelLink_[l]];
      for (int i = begin_[l]; i < begin_[l + 1]; ++i) {
        const Vec3 c = sphereCentre(X, i);
        const float cf[3] = {static_cast<float>(c.x()), static_cast<float>(c.y()),
                             static_cast<float>(c.z())};
        double g = 1e30;
        for (int f : partners_[l]) {
          for (const Prim& q : fixedRootPrims_[f])
            g = std::min(g, std::sqrt(static_cast<double>(primDist2(q, cf[0], cf[1], cf[2]))));
        }
        d.push_back({g - lr_[i], Element{c, 0.0}});
      }
    });
    fixedTable_[l] = static_cast<int>(jointTables_.size());
    jointTables_.push_back(std::move(T));
  }
  // Pairs of moving links, one the other's ancestor (fastMovingPair: one link's spheres against
  // the other's exact shapes where it has them, else sphere against sphere).
  for (std::size_t k = 0; k < movingPairs_.size(); ++k) {
    const auto [a, b] = movingPairs_[k];
    int A = a, B = b;  // A: the ancestor (its frame is the pair's root)
    if (!pathJoints(S.robotLinks()[A].link, S.robotLinks()[B].link, joints)) {
      std::swap(A, B);
      if (!pathJoints(S.robotLinks()[A].link, S.robotLinks()[B].link, joints)) continue;
    }
    if (joints.empty() || joints.size() > 2) continue;
    const int e = !linkPrims_[b].empty() ? b : (!linkPrims_[a].empty() ? a : -1);
    auto spheres = [&](int x) { return static_cast<std::size_t>(begin_[x + 1] - begin_[x]); };
    const std::size_t tests =
        e >= 0 ? linkPrims_[e].size() * spheres(e == b ? a : b) : spheres(a) * spheres(b);
    if (tests > kMaxTestsPerCell) continue;
    JointTable T;
    T.pair = static_cast<int>(k);
    T.partners = {b};
    build(T, joints, [&](const std::vector<Pose>& Q, std::vector<std::pair<double, Element>>& d) {
      if (e >= 0) {
        const int s = e == b ? a : b;
        const F34 Xe = toF34(Q[modelLink_[e]]);
        const Pose& Xs = Q[modelLink_[s]];
        for (const Prim& src : linkPrims_[e]) {
          Prim p = src;
          transformPrim(Xe, src, p);
          const Vec3 pc(p.c[0], p.c[1], p.c[2]);
          for (int i = begin_[s]; i < begin_[s + 1]; ++i) {
            const Vec3 c = sphereCentre(Xs, i);
            const double g = std::sqrt(static_cast<double>(primDist2(p, static_cast<float>(c.x()),
                                                                     static_cast<float>(c.y()),
                                                                     static_cast<float>(c.z())))) -
                             lr_[i];
            // The mover is B: its spheres, or its shape (every point within br of the centre).
            d.push_back({g, s == B ? Element{c, 0.0} : Element{pc, static_cast<double>(src.br)}});
          }
        }
        return;
      }
      const Pose& XA = Q[modelLink_[A]];
      const Pose& XB = Q[modelLink_[B]];
      for (int j = begin_[B]; j < begin_[B + 1]; ++j) {
        const Vec3 cb = sphereCentre(XB, j);
        for (int i = begin_[A]; i < begin_[A + 1]; ++i)
          d.push_back({(sphereCentre(XA, i) - cb).norm() - lr_[i] - lr_[j], Element{cb, 0.0}});
      }
    });
    T.partners = {a, b};
    pairTable_[k] = static_cast<int>(jointTables_.size());
    jointTables_.push_back(std::move(T));
  }
  // Keep only tables that decide a useful share of their cells (each costs a read per query).
  std::vector<JointTable> kept;
  std::vector<int> remap(jointTables_.size(), -1);
  for (std::size_t t = 0; t < jointTables_.size(); ++t) {
    if (jointTables_[t].decided * 4 < jointTables_[t].cells) continue;
    remap[t] = static_cast<int>(kept.size());
    kept.push_back(std::move(jointTables_[t]));
  }
  jointTables_ = std::move(kept);
  for (int& t : fixedTable_)
    t = t >= 0 ? remap[t] : -1;
  for (int& t : pairTable_)
    t = t >= 0 ? remap[t] : -1;
  auto built = std::make_shared<Built>();
  built->tables = jointTables_;
  built->fixedTable = fixedTable_;
  built->pairTable = pairTable_;
  std::lock_guard<std::mutex> lock(jointTableCacheMutex);
  if (jointTableCache.size() >= kJointTableCacheSize)
    jointTableCache.erase(jointTableCache.begin());
  jointTableCache.push_back({std::move(in.bytes), std::move(built)});
}

void SphereChecker::tightenField(DistanceField& F, double reach, bool skipLarge) const {
  if (F.value.empty() || prims_.empty() || !(reach > 0)) return;
  const double hd = 0.5 * std::sqrt(3.0) * F.h + 1e-4;  // + float rounding of map coordinates
  const double R = reach + hd;
  std::vector<std::uint32_t> stamp(prims_.size(), 0);
  std::uint32_t tick = 0;
  for (int ix = 0; ix < F.dims[0]; ++ix)
    for (int iy = 0; iy < F.dims[1]; ++iy)
      for (int iz = 0; iz < F.dims[2]; ++iz) {
        const std::size_t k = F.index(ix, iy, iz);
        const double v = F.value[k] * static_cast<double>(F.unit);
        if (v >= reach) continue;
        // A region's field: the cells within reach of its faces keep their clamped values
        // (the arm's reach stays inside by the region's margin; exact tests decide there).
        if (F.clipped &&
            std::min({ix, F.dims[0] - 1 - ix, iy, F.dims[1] - 1 - iy, iz, F.dims[2] - 1 - iz}) *
                    static_cast<double>(F.h) <
                reach)
          continue;
        const Vec3 c = F.center(ix, iy, iz);
        const float cx = static_cast<float>(c.x()), cy = static_cast<float>(c.y()),
                    cz = static_cast<float>(c.z());
        // Stop as soon as a primitive is as close as the bound already says (most cells).
        const double stop = v + hd + F.unit;
        const float stop2 = static_cast<float>(stop * stop);
        float best2 = static_cast<float>(R * R);
        bool done = false;
        if (!skipLarge) {
          for (int pi : large_) {
            best2 = std::min(best2, primDist2(prims_[pi], cx, cy, cz));
            if (best2 <= stop2) break;
          }
          done = best2 <= stop2;
        }
        int i0[3], i1[3];
        for (int i = 0; i < 3 && !done; ++i) {
          i0[i] = std::clamp(static_cast<int>(std::floor((c[i] - R - gridLo_[i]) / cell_)), 0,
                             dims_[i] - 1);
          i1[i] = std::clamp(static_cast<int>(std::floor((c[i] + R - gridLo_[i]) / cell_)), 0,
                             dims_[i] - 1);
        }
        if (++tick == 0) {
          std::fill(stamp.begin(), stamp.end(), 0);
          tick = 1;
        }
        for (int gx = i0[0]; gx <= i1[0] && !done; ++gx)
          for (int gy = i0[1]; gy <= i1[1] && !done; ++gy) {
            const std::size_t row = (static_cast<std::size_t>(gx) * dims_[1] + gy) * dims_[2];
            for (std::uint32_t q = cellStart_[row + i0[2]]; q < cellStart_[row + i1[2] + 1]; ++q) {
              const std::uint32_t pi = cellItems_[q];
              if (stamp[pi] == tick) continue;
              stamp[pi] = tick;
              if (isLarge_[pi]) continue;  // tested above, or not in F
              const Prim& p = prims_[pi];
              const float dx = cx - p.bc[0], dy = cy - p.bc[1], dz = cz - p.bc[2];
              const float far = std::sqrt(best2) + p.br;
              if (dx * dx + dy * dy + dz * dz > far * far) continue;
              best2 = std::min(best2, primDist2(p, cx, cy, cz));
              if (best2 <= stop2) {
                done = true;
                break;
              }
            }
          }
        if (done) continue;
        const double bound = std::sqrt(static_cast<double>(best2)) * (1 - 1e-6) - hd;
        const double q = std::floor(std::max(0.0, bound) * (1 - 1e-6) / F.unit);
        F.value[k] = std::max(F.value[k], static_cast<std::uint8_t>(std::min(255.0, q)));
      }
}

double SphereChecker::sparseKeep(bool automatic) const {
  if (!automatic && opt_.sparseKeep >= 0) return opt_.sparseKeep;
  float r = 0;
  for (float v : lr_)
    r = std::max(r, v);
  const int nl = static_cast<int>(boundRadius_.size());
  for (int l = 0; l < nl; ++l) {  // a single cluster is the link bound (coarse test only)
    for (int k = clBegin_[l]; numClusters(l) > 1 && k < clBegin_[l + 1]; ++k)
      r = std::max(r, cr_[k]);
  }
  for (const auto& cl : fixedRootClusters_) {
    for (const Sphere4& c : cl)
      r = cl.size() > 1 ? std::max(r, c.r) : r;
  }
  return r;
}

SphereWorkspace::SphereWorkspace(std::shared_ptr<const SphereChecker> keep)
    : keep_(std::move(keep)), ck_(*keep_) {
  const SphereChecker& checker = *keep_;
  linkPoses_.resize(checker.scene().kinematics().numLinks());
  const std::size_t n = checker.lx_.size();
  x_.resize(n);
  y_.resize(n);
  z_.resize(n);
  r_ = checker.lr_;
  gx_.resize(n);
  gy_.resize(n);
  gz_.resize(n);
  const SparseField& S = checker.envSparse_;
  for (float r : checker.lr_)
    envThrSphere_.push_back(S.threshold(r));
  for (float r : checker.cr_)
    envThrCluster_.push_back(S.threshold(r));
  for (float r : checker.boundRadius_)
    envThrBound_.push_back(S.threshold(r));
  const std::size_t nl = checker.boundRadius_.size();
  bx_.resize(nl);
  by_.resize(nl);
  bz_.resize(nl);
  stamp_.assign(checker.prims_.size(), 0);
  linkPrims_ = checker.linkPrims_;
  F_ = checker.constPose_;
  bRoot_.resize(nl);
  rootPrims_ = checker.linkPrims_;
  sphereTick_.assign(nl, 0);
  primTick_.assign(nl, 0);
  clusterTick_.assign(nl, 0);
  qx_.resize(checker.cx_.size());
  qy_.resize(checker.cx_.size());
  qz_.resize(checker.cx_.size());
  exactPoses_.resize(checker.scene().kinematics().numLinks());
  axisCell_.assign(checker.tableAxes_.size(), -1);
}

void SphereWorkspace::update(const RobotState& state) {
  updateBase_ = toF34(state.X_MapBase);
  ck_.scene().kinematics().linkPoses(state, linkPoses_.data());
  const int nl = static_cast<int>(ck_.boundRadius_.size());
  for (int l = 0; l < nl; ++l) {
    const Pose& X = linkPoses_[ck_.modelLink_[l]];
    transformPoints(toF34(X), ck_.lx_.data(), ck_.ly_.data(), ck_.lz_.data(), x_.data(), y_.data(),
                    z_.data(), ck_.begin_[l], ck_.begin_[l + 1]);
    const auto& src = ck_.linkPrims_[l];
    for (std::size_t k = 0; k < src.size(); ++k) {
      const Prim& p = src[k];
      Prim& q = linkPrims_[l][k];
      const Vec3 c = X * Vec3(p.c[0], p.c[1], p.c[2]);
      for (int i = 0; i < 3; ++i)
        q.c[i] = static_cast<float>(c[i]);
      if (p.type == kPBox) {
        for (int r = 0; r < 3; ++r) {
          const Vec3 ax = X.linear() * Vec3(p.a[3 * r], p.a[3 * r + 1], p.a[3 * r + 2]);
          for (int i = 0; i < 3; ++i)
            q.a[3 * r + i] = static_cast<float>(ax[i]);
        }
      } else if (p.type == kPCylinder || p.type == kPCapsule) {
        const Vec3 ax = X.linear() * Vec3(p.a[0], p.a[1], p.a[2]);
        for (int i = 0; i < 3; ++i)
          q.a[i] = static_cast<float>(ax[i]);
      }
      // The triangle path of anyHit rejects by bounding sphere: keep it valid for capsules.
      const float br = p.type == kPCapsule ? p.h[0] + p.h[1] : 0.0f;
      for (int i = 0; i < 3; ++i)
        q.bc[i] = q.c[i];
      q.br = br;
    }
    const Vec3 b = X * ck_.boundCenter_[l];
    bx_[l] = static_cast<float>(b.x());
    by_[l] = static_cast<float>(b.y());
    bz_[l] = static_cast<float>(b.z());
  }
}

bool SphereWorkspace::envLink(int l, const QueryOptions& o, std::vector<CollisionPair>* out) {
  if (ck_.prims_.empty() || ck_.begin_[l] == ck_.begin_[l + 1]) return false;
  if (static_cast<std::size_t>(l) < ck_.fixedChildren_.size() && !ck_.fixedChildren_[l].empty())
    return fixedLinkHitsEnv(l, updateBase_, o, ck_.large_, out);
  const float br = ck_.boundRadius_[l];
  const float bc[3] = {bx_[l], by_[l], bz_[l]};
  int i0[3], i1[3];
  for (int i = 0; i < 3; ++i) {
    const double lo = (bc[i] - br - ck_.gridLo_[i]) / ck_.cell_;
    const double hi = (bc[i] + br - ck_.gridLo_[i]) / ck_.cell_;
    if (hi < 0 || lo >= ck_.dims_[i]) return false;  // entirely outside the environment
    i0[i] = std::max(0, static_cast<int>(std::floor(lo)));
    i1[i] = std::min(ck_.dims_[i] - 1, static_cast<int>(std::floor(hi)));
  }
  if (++tick_ == 0) {  // wrapped: reset stamps so no primitive looks visited
    std::fill(stamp_.begin(), stamp_.end(), 0);
    tick_ = 1;
  }
  const int b = ck_.begin_[l], n = ck_.begin_[l + 1] - b;
  bool any = false;
  for (int ix = i0[0]; ix <= i1[0]; ++ix) {
    for (int iy = i0[1]; iy <= i1[1]; ++iy) {
      const std::size_t row = (static_cast<std::size_t>(ix) * ck_.dims_[1] + iy) * ck_.dims_[2];
      const std::uint32_t s0 = ck_.cellStart_[row + i0[2]], s1 = ck_.cellStart_[row + i1[2] + 1];
      for (std::uint32_t k = s0; k < s1; ++k) {
        const std::uint32_t pi = ck_.cellItems_[k];
        if (stamp_[pi] == tick_) continue;
        stamp_[pi] = tick_;
        const Prim& p = ck_.prims_[pi];
        const float dx = bc[0] - p.bc[0], dy = bc[1] - p.bc[1], dz = bc[2] - p.bc[2];
        const float rr = br + p.br;
        if (dx * dx + dy * dy + dz * dz > rr * rr) continue;
        if (o.allowed && o.allowed->robotObject(l, p.object)) continue;
        if (!anyHit(p, x_.data() + b, y_.data() + b, z_.data() + b, r_.data() + b, n)) continue;
        if ((ck_.opt_.exactConfirm || (ck_.opt_.exactFixedLinks && ck_.fixed_[l])) &&
            !confirmEnv(l, p.object))
          continue;
        if (!out) return true;
        const CollisionPair cp{l, -1, p.object};
        if (std::find(out->begin(), out->end(), cp) == out->end()) out->push_back(cp);
        any = true;
      }
    }
  }
  return any;
}

bool SphereWorkspace::selfPair(int a, int b) const {
  const float dx = bx_[a] - bx_[b], dy = by_[a] - by_[b], dz = bz_[a] - bz_[b];
  const float rr = ck_.boundRadius_[a] + ck_.boundRadius_[b];
  if (dx * dx + dy * dy + dz * dz > rr * rr) return false;
  // Spheres of the link with the exact geometry of the other where available.
  // A link fixed on the base keeps its exact shapes (as the fast path does).
  int e = !linkPrims_[b].empty() ? b : (!linkPrims_[a].empty() ? a : -1);
  if (ck_.fixed_[a] && !ck_.fixed_[b] && !linkPrims_[a].empty()) e = a;
  if (e >= 0) {
    const int s = e == b ? a : b;
    const int n = ck_.begin_[s + 1] - ck_.begin_[s], o = ck_.begin_[s];
    for (const Prim& p : linkPrims_[e]) {
      if (anyHit(p, x_.data() + o, y_.data() + o, z_.data() + o, r_.data() + o, n)) return true;
    }
    return false;
  }
  const int b0 = ck_.begin_[b], b1 = ck_.begin_[b + 1];
  for (int i = ck_.begin_[a]; i < ck_.begin_[a + 1]; ++i) {
    const float xi = x_[i], yi = y_[i], zi = z_[i], ri = r_[i];
    int hit = 0;
    for (int j = b0; j < b1; ++j) {
      const float ex = x_[j] - xi, ey = y_[j] - yi, ez = z_[j] - zi, rr2 = r_[j] + ri;
      hit |= (ex * ex + ey * ey + ez * ez <= rr2 * rr2);
    }
    if (hit) return true;
  }
  return false;
}

// ----------------------------------------------------------------------- fast inCollision

void SphereChecker::fkStep(const FkStep& s, float c, float sn, F34* F) const {
  V4 J[3];
  for (int k = 0; k < 3; ++k)
    J[k] = s.J0[k] + c * s.Jc[k] + sn * s.Js[k];
  const float* P = F[s.parent].m;
  float* C = F[s.child].m;
  for (int i = 0; i < 3; ++i) {
    V4 p;
    std::memcpy(&p, P + 4 * i, sizeof p);
    const V4 t = {0, 0, 0, p[3]};
    const V4 r = p[0] * J[0] + p[1] * J[1] + p[2] * J[2] + t;
    std::memcpy(C + 4 * i, &r, sizeof r);
  }
}

void SphereWorkspace::refreshBase(const RobotState& state, const QueryOptions& o) {
  const std::uint64_t aid = o.allowed ? o.allowed->id() : 0;
  // Bitwise: the same bits, the same cached answers (-0.0 against 0.0 only recomputes).
  if (baseValid_ && aid == baseAllowedId_) {
    // Branch-free over the 16 words, two at a time (inlined; memcmp was a library call).
    typedef std::uint64_t U2 __attribute__((vector_size(16)));
    const double* w = state.X_MapBase.matrix().data();
    const double* k = baseKey_.data();
    U2 diff = {0, 0};
    for (int i = 0; i < 16; i += 2) {
      U2 a, b;
      std::memcpy(&a, w + i, sizeof a);
      std::memcpy(&b, k + i, sizeof b);
      diff |= a ^ b;
    }
    if ((diff[0] | diff[1]) == 0) return;
  }
  baseValid_ = true;
  baseAllowedId_ = aid;
  baseKey_ = state.X_MapBase.matrix();
  X_MapBase_ = toF34(state.X_MapBase);
  {
    const SparseField& S = ck_.envSparse_;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j)
        G_MapBase_.m[4 * i + j] = X_MapBase_.m[4 * i + j] * S.inv;
      G_MapBase_.m[4 * i + 3] = (X_MapBase_.m[4 * i + 3] - S.lo[i]) * S.inv;
    }
    for (int j = 0; j < 4; ++j)
      Gcol_[j] = V4{G_MapBase_.m[j], G_MapBase_.m[4 + j], G_MapBase_.m[8 + j], 0.0f};
  }
  baseEnvHit_ = false;
  // The large boxes near the union of the fixed links' bounding spheres.
  activeLarge_.clear();
  float u[3];
  apply(X_MapBase_, ck_.fixedUnion_.c, u);
  for (int pi : ck_.large_) {
    const float r = ck_.fixedUnion_.r;
    if (!(primDist2(ck_.prims_[pi], u[0], u[1], u[2]) > r * r)) activeLarge_.push_back(pi);
  }
  for (int l : ck_.fixedLinks_) {
    float m[3];
    const Sphere4& b = ck_.fixedRootBound_[l];
    apply(X_MapBase_, b.c, m);
    if (ck_.baseClearsCoarse(m, b.r) && largeClear(m, b.r, l, o, activeLarge_)) continue;
    const LargeStage large = fixedLargeStage(l, m, b.r, o);
    if (large == kLargeHit) {
      baseEnvHit_ = true;
      return;
    }
    if (large == kLargeClear) {
      // Only the plants and small objects are left: the small-primitive field (coarse first),
      // then the spheres it does not clear, without the large boxes.
      if (ck_.baseClearsCoarse(m, b.r)) continue;
      static const std::vector<int> kNone;
      skipLarge_ = true;
      const bool hit = fixedLinkHitsEnv(l, X_MapBase_, o, kNone);
      skipLarge_ = false;
      if (hit) {
        baseEnvHit_ = true;
        return;
      }
      continue;
    }
    if (fixedLinkHitsEnv(l, X_MapBase_, o, activeLarge_)) {
      baseEnvHit_ = true;
      return;
    }
  }
}

SphereWorkspace::LargeStage SphereWorkspace::fixedLargeStage(int l, const float* boundCenter,
                                                             float boundRadius,
                                                             const QueryOptions& o) {
  if (!ck_.opt_.exactFixedLinks || ck_.linkPrims_[l].empty()) return kLargeUnsure;
  // Exact shapes farther apart than the slack are apart for FCL as well; a box penetrating by
  // more than the slack collides for FCL as well.
  constexpr double kMargin = 1e-4;
  LargeStage result = kLargeClear;
  bool placed = false;
  Prim mp[8];
  const auto& src = ck_.fixedRootPrims_[l];
  if (src.size() > 8) return kLargeUnsure;
  for (int pi : activeLarge_) {
    const Prim& B = ck_.prims_[pi];
    if (o.allowed && o.allowed->robotObject(l, B.object)) continue;
    if (boxDist2(B, boundCenter[0], boundCenter[1], boundCenter[2]) > boundRadius * boundRadius)
      continue;
    if (!placed) {
      for (std::size_t k = 0; k < src.size(); ++k) {
        mp[k] = src[k];  // type and extents; transformPrim places centre and axes
        transformPrim(X_MapBase_, src[k], mp[k]);
      }
      placed = true;
    }
    for (std::size_t k = 0; k < src.size(); ++k) {
      const Prim& p = mp[k];
      if (p.type == kPSphere) {
        const double d = std::sqrt(static_cast<double>(boxDist2(B, p.c[0], p.c[1], p.c[2])));
        if (d > p.h[0] + kMargin) continue;
        if (d + kMargin < p.h[0]) return kLargeHit;
        result = kLargeUnsure;
        continue;
      }
      const Prim box = p.type == kPBox ? p : enclosingBox(p);
      if (boxesSeparated(box, B, kMargin)) continue;
      if (p.type == kPBox && box.h[0] > kMargin && box.h[1] > kMargin && box.h[2] > kMargin &&
          !boxesSeparated(box, B, -kMargin))
        return kLargeHit;
      result = kLargeUnsure;
    }
  }
  return result;
}

bool SphereWorkspace::fixedLinkHitsEnv(int l, const F34& X, const QueryOptions& o,
                                       const std::vector<int>& large,
                                       std::vector<CollisionPair>* out) {
  const auto& coarse = ck_.fixedRootSpheres_[l];
  const auto& children = ck_.fixedChildren_[l];
  const auto& clusters = ck_.fixedRootClusters_[l];
  auto clear = [&](const float* p, float r) {
    return ck_.baseClears(p, r) && largeClear(p, r, l, o, large);
  };
  bool any = false;
  float m[3];
  const int nc = static_cast<int>(clusters.size());
  for (int kc = 0; kc < nc; ++kc) {
    if (nc > 1) {  // cluster sphere first: most of a chassis is far from everything
      apply(X, clusters[kc].c, m);
      if (clear(m, clusters[kc].r)) continue;
    }
    const int k = ck_.clBegin_[l] + kc;
    for (int g = ck_.cs_[k]; g < ck_.ce_[k]; ++g) {
      const std::size_t i = static_cast<std::size_t>(g - ck_.begin_[l]);
      const Sphere4& s = coarse[i];
      apply(X, s.c, m);
      if (clear(m, s.r)) continue;
      if (children.empty()) {
        if (sphereHitsEnv(m, s.r, l, o, out)) {
          if (!out) return true;
          any = true;
        }
        continue;
      }
      if (!sphereHitsEnv(m, s.r, l, o)) continue;
      // The fine spheres meeting s cover the geometry inside s: refine before reporting.
      for (std::uint32_t j : children[i]) {
        const Sphere4& f = ck_.fixedFineSpheres_[l][j];
        apply(X, f.c, m);
        if (clear(m, f.r)) continue;
        if (sphereHitsEnv(m, f.r, l, o, out)) {
          if (!out) return true;
          any = true;
        }
      }
    }
  }
  return any;
}

bool SphereWorkspace::largeClear(const float* m, float r, int l, const QueryOptions& o,
                                 const std::vector<int>& large) const {
  const float r2 = r * r;
  for (int pi : large) {
    const Prim& p = ck_.prims_[pi];
    if (primDist2(p, m[0], m[1], m[2]) > r2) continue;
    if (o.allowed && o.allowed->robotObject(l, p.object)) continue;
    return false;
  }
  return true;
}

bool SphereWorkspace::sphereHitsEnv(const float* m, float r, int l, const QueryOptions& o,
                                    std::vector<CollisionPair>* out) {
  int i0[3], i1[3];
  for (int i = 0; i < 3; ++i) {
    const double lo = (m[i] - r - ck_.gridLo_[i]) / ck_.cell_;
    const double hi = (m[i] + r - ck_.gridLo_[i]) / ck_.cell_;
    if (!(hi >= 0) || !(lo < ck_.dims_[i])) return false;  // outside every primitive's box
    i0[i] = std::max(0, static_cast<int>(std::floor(lo)));
    i1[i] = std::min(ck_.dims_[i] - 1, static_cast<int>(std::floor(hi)));
  }
  if (++tick_ == 0) {
    std::fill(stamp_.begin(), stamp_.end(), 0);
    tick_ = 1;
  }
  const float r2 = r * r;
  const bool confirm = ck_.opt_.exactConfirm || (ck_.opt_.exactFixedLinks && ck_.fixed_[l]);
  bool hit = false;
  for (int ix = i0[0]; ix <= i1[0]; ++ix) {
    for (int iy = i0[1]; iy <= i1[1]; ++iy) {
      const std::size_t row = (static_cast<std::size_t>(ix) * ck_.dims_[1] + iy) * ck_.dims_[2];
      const std::uint32_t s0 = ck_.cellStart_[row + i0[2]], s1 = ck_.cellStart_[row + i1[2] + 1];
      for (std::uint32_t k = s0; k < s1; ++k) {
        const std::uint32_t pi = ck_.cellItems_[k];
        if (stamp_[pi] == tick_) continue;
        stamp_[pi] = tick_;
        if (skipLarge_ && ck_.isLarge_[pi]) continue;
        const Prim& p = ck_.prims_[pi];
        const float dx = m[0] - p.bc[0], dy = m[1] - p.bc[1], dz = m[2] - p.bc[2];
        const float rr = r + p.br;
        if (dx * dx + dy * dy + dz * dz > rr * rr) continue;
        if (o.allowed && o.allowed->robotObject(l, p.object)) continue;
        if (primDist2(p, m[0], m[1], m[2]) > r2) continue;
        if (confirm && !confirmEnv(l, p.object)) continue;
        if (!out) return true;
        const CollisionPair cp{l, -1, p.object};
        if (std::find(out->begin(), out->end(), cp) == out->end()) out->push_back(cp);
        hit = true;
      }
    }
  }
  return hit;
}

void SphereWorkspace::ensureSpheres(int l) {
  if (sphereTick_[l] == queryTick_) return;
  sphereTick_[l] = queryTick_;
  transformPoints(F_[ck_.modelLink_[l]], ck_.lx_.data(), ck_.ly_.data(), ck_.lz_.data(), x_.data(),
                  y_.data(), z_.data(), ck_.begin_[l], ck_.begin_[l + 1]);
}

void SphereWorkspace::ensureClusters(int l) {
  if (clusterTick_[l] == queryTick_) return;
  clusterTick_[l] = queryTick_;
  transformPoints(F_[ck_.modelLink_[l]], ck_.cx_.data(), ck_.cy_.data(), ck_.cz_.data(), qx_.data(),
                  qy_.data(), qz_.data(), ck_.clBegin_[l], ck_.clBegin_[l + 1]);
}

void SphereWorkspace::beginQuery(const RobotState& state) {
  state_ = &state;
  exactPosesValid_ = false;
  exactFree_.clear();
}

const Pose& SphereWorkspace::exactPose(int l) {
  if (!exactPosesValid_) {
    ck_.scene().kinematics().linkPoses(*state_, exactPoses_.data());
    exactPosesValid_ = true;
  }
  return exactPoses_[ck_.modelLink_[l]];
}

bool SphereWorkspace::confirmEnv(int l, int object) {
  const std::pair<int, int> key{l, -1 - object};
  if (std::find(exactFree_.begin(), exactFree_.end(), key) != exactFree_.end()) return false;
  if (exactCollide(ck_.robotExact_[l], exactPose(l), ck_.objectExact_[object], Pose::Identity()))
    return true;
  exactFree_.push_back(key);
  return false;
}

bool SphereWorkspace::confirmSelf(int a, int b) {
  const std::pair<int, int> key{a, b};
  if (std::find(exactFree_.begin(), exactFree_.end(), key) != exactFree_.end()) return false;
  if (exactCollide(ck_.robotExact_[a], exactPose(a), ck_.robotExact_[b], exactPose(b))) return true;
  exactFree_.push_back(key);
  return false;
}

void SphereWorkspace::ensurePrims(int l) {
  if (primTick_[l] == queryTick_) return;
  primTick_[l] = queryTick_;
  const F34& X = F_[ck_.modelLink_[l]];
  const auto& src = ck_.linkPrims_[l];
  for (std::size_t k = 0; k < src.size(); ++k)
    transformPrim(X, src[k], rootPrims_[l][k]);
}

inline bool SphereWorkspace::envBoundClears(int l) const {
  const float* c = bRoot_[l].c;
  const V4 g = Gcol_[0] * c[0] + Gcol_[1] * c[1] + Gcol_[2] * c[2] + Gcol_[3];
  bool inside = false;
  return ck_.envSparse_.clearsGrid(g[0], g[1], g[2], envThrBound_[l], inside);
}

bool SphereWorkspace::fastEnvLink(int l, const QueryOptions& o) {
  // Centres go straight from the link frame into envSparse_'s grid coordinates (one composed
  // transform per link, the spheres of a cluster in one vectorized loop); the map-frame point
  // is formed only for the spheres the field does not clear (exact tests) or outside its grid.
  const SparseField& S = ck_.envSparse_;
  float g[3], m[3];
  bool inside = false;
  apply(G_MapBase_, bRoot_[l].c, g);
  if (S.clearsGrid(g[0], g[1], g[2], envThrBound_[l], inside)) return false;
  if (!inside) {
    apply(X_MapBase_, bRoot_[l].c, m);
    if (S.clears(m, ck_.boundRadius_[l])) return false;
  }
  // Every sphere of the link inside the grid (its bounding sphere is, a cell to spare): the
  // per-sphere lookups skip the bounds tests.
  const bool allInside = inside && S.ballInside(g, ck_.boundRadius_[l] * S.inv);
  F34 GL;
  compose(G_MapBase_, F_[ck_.modelLink_[l]], GL);
  const bool many = ck_.numClusters(l) > 1;
  for (int k = ck_.clBegin_[l]; k < ck_.clBegin_[l + 1]; ++k) {
    if (many) {
      const float c[3] = {ck_.cx_[k], ck_.cy_[k], ck_.cz_[k]};
      apply(GL, c, g);
      if (S.clearsGrid(g[0], g[1], g[2], envThrCluster_[k], inside)) continue;
      if (!inside) {
        ensureClusters(l);
        const float q[3] = {qx_[k], qy_[k], qz_[k]};
        apply(X_MapBase_, q, m);
        if (S.clears(m, ck_.cr_[k])) continue;
      }
    }
    const int b = ck_.cs_[k], e = ck_.ce_[k];
    transformPoints(GL, ck_.lx_.data(), ck_.ly_.data(), ck_.lz_.data(), gx_.data(), gy_.data(),
                    gz_.data(), b, e);
    for (int i = b; i < e; ++i) {
      if (allInside) {
        if (S.clearsGridInside(gx_[i], gy_[i], gz_[i], envThrSphere_[i])) continue;
        inside = true;
      } else if (S.clearsGrid(gx_[i], gy_[i], gz_[i], envThrSphere_[i], inside))
        continue;
      ensureSpheres(l);
      const float p[3] = {x_[i], y_[i], z_[i]};
      apply(X_MapBase_, p, m);
      if (!inside && S.clears(m, r_[i])) continue;
      if (sphereHitsEnv(m, r_[i], l, o)) return true;
    }
  }
  return false;
}

bool SphereWorkspace::fastFixedSelf(int l, const QueryOptions& o) {
  const SparseField& F = ck_.partnerSparse_[ck_.partnerField_[l]];
  if (F.clears(bRoot_[l].c, ck_.boundRadius_[l])) return false;
  ensureSpheres(l);
  const bool many = ck_.numClusters(l) > 1;
  if (many) ensureClusters(l);
  const bool confirm = ck_.opt_.exactConfirm;
  for (int k = ck_.clBegin_[l]; k < ck_.clBegin_[l + 1]; ++k) {
    if (many) {
      const float c[3] = {qx_[k], qy_[k], qz_[k]};
      if (F.clears(c, ck_.cr_[k])) continue;
    }
    for (int i = ck_.cs_[k]; i < ck_.ce_[k]; ++i) {
      const float p[3] = {x_[i], y_[i], z_[i]};
      if (F.clears(p, r_[i])) continue;
      const float r2 = r_[i] * r_[i];
      for (int f : ck_.partners_[l]) {
        if (o.allowed && o.allowed->robotRobot(l, f)) continue;
        for (const Prim& q : ck_.fixedRootPrims_[f]) {
          if (primDist2(q, p[0], p[1], p[2]) > r2) continue;
          if (!confirm || confirmSelf(std::min(l, f), std::max(l, f))) return true;
          break;  // confirmed free: the next partner
        }
      }
    }
  }
  return false;
}

bool SphereWorkspace::fastMovingPair(int a, int b) {
  const float dx = bRoot_[a].c[0] - bRoot_[b].c[0], dy = bRoot_[a].c[1] - bRoot_[b].c[1],
              dz = bRoot_[a].c[2] - bRoot_[b].c[2];
  const float rr = ck_.boundRadius_[a] + ck_.boundRadius_[b];
  if (dx * dx + dy * dy + dz * dz > rr * rr) return false;
  auto flagged = [&] { return !ck_.opt_.exactConfirm || confirmSelf(a, b); };
  const int e = !ck_.linkPrims_[b].empty() ? b : (!ck_.linkPrims_[a].empty() ? a : -1);
  if (e >= 0) {
    const int s = e == b ? a : b;
    ensureSpheres(s);
    ensurePrims(e);
    const bool many = ck_.numClusters(s) > 1;
    if (many) ensureClusters(s);
    for (const Prim& p : rootPrims_[e]) {
      for (int k = ck_.clBegin_[s]; k < ck_.clBegin_[s + 1]; ++k) {
        if (many && primDist2(p, qx_[k], qy_[k], qz_[k]) > ck_.cr_[k] * ck_.cr_[k]) continue;
        const int o = ck_.cs_[k], n = ck_.ce_[k] - o;
        if (anyHit(p, x_.data() + o, y_.data() + o, z_.data() + o, r_.data() + o, n))
          return flagged();
      }
    }
    return false;
  }
  ensureSpheres(a);
  ensureSpheres(b);
  ensureClusters(a);
  ensureClusters(b);
  for (int ka = ck_.clBegin_[a]; ka < ck_.clBegin_[a + 1]; ++ka) {
    for (int kb = ck_.clBegin_[b]; kb < ck_.clBegin_[b + 1]; ++kb) {
      const float cx = qx_[ka] - qx_[kb], cy = qy_[ka] - qy_[kb], cz = qz_[ka] - qz_[kb],
                  cr = ck_.cr_[ka] + ck_.cr_[kb];
      if (cx * cx + cy * cy + cz * cz > cr * cr) continue;
      const int j0 = ck_.cs_[kb], j1 = ck_.ce_[kb];
      for (int i = ck_.cs_[ka]; i < ck_.ce_[ka]; ++i) {
        const float xi = x_[i], yi = y_[i], zi = z_[i], ri = r_[i];
        int hit = 0;
        for (int j = j0; j < j1; ++j) {
          const float ex = x_[j] - xi, ey = y_[j] - yi, ez = z_[j] - zi, r2 = r_[j] + ri;
          hit |= (ex * ex + ey * ey + ez * ez <= r2 * r2);
        }
        if (hit) return flagged();
      }
    }
  }
  return false;
}

bool SphereWorkspace::inCollision(const RobotState& state, const QueryOptions& o) {
  beginQuery(state);
  refreshBase(state, o);
  if (o.checkEnvironment && baseEnvHit_) return true;
  if (o.checkSelf) {
    for (auto [a, b] : ck_.fixedSelfHits_) {
      if (!(o.allowed && o.allowed->robotRobot(a, b))) return true;
    }
  }
  if (++queryTick_ == 0) {
    std::fill(sphereTick_.begin(), sphereTick_.end(), 0);
    std::fill(primTick_.begin(), primTick_.end(), 0);
    std::fill(clusterTick_.begin(), clusterTick_.end(), 0);
    queryTick_ = 1;
  }
  const bool env = o.checkEnvironment && !ck_.envField_.empty();
  // Joint tables: one byte per table, before any FK; "hit" ends the query, "free" skips a test.
  if (o.checkSelf && !ck_.jointTables_.empty()) {
    const std::uint64_t aid = o.allowed ? o.allowed->id() : 0;
    if (aid != tableAllowedId_) {
      tableAllowedId_ = aid;
      const std::size_t nt = ck_.jointTables_.size();
      tableOk_.assign(nt, 1);
      tableFree_.assign(nt, 0);
      for (std::size_t t = 0; t < nt && o.allowed; ++t) {
        const auto& T = ck_.jointTables_[t];
        for (int f : T.partners) {
          const int l = T.link >= 0 ? T.link : T.partners[0];
          if (f != l && o.allowed->robotRobot(l, f)) tableOk_[t] = 0;
        }
      }
    }
    const bool hitOk = !ck_.opt_.exactConfirm;
    // JointTable::lookup, each axis' cell once (-1: outside the limits or NaN: unsure).
    const std::size_t na = ck_.tableAxes_.size();
    for (std::size_t x = 0; x < na; ++x) {
      const SphereChecker::TableAxis& A = ck_.tableAxes_[x];
      const double f = (state.q[A.q] - A.lo) * A.inv;
      axisCell_[x] = (f >= 0 && f <= A.n) ? std::min(static_cast<int>(f), A.n - 1) : -1;
    }
    for (std::size_t t = 0; t < ck_.jointTables_.size(); ++t) {
      if (!tableOk_[t]) continue;
      const SphereChecker::TableRef& R = ck_.tableRefs_[t];
      int c = axisCell_[R.a0];
      if (c < 0) continue;
      if (R.a1 >= 0) {
        const int c1 = axisCell_[R.a1];
        if (c1 < 0) continue;
        c = c * R.n1 + c1;
      }
      const std::size_t idx = static_cast<std::size_t>(c);
      const std::uint8_t v = (ck_.jointTables_[t].bits[idx >> 2] >> ((idx & 3) * 2)) & 3u;
      if (v == SphereChecker::kCellHit && hitOk) return true;
      if (v == SphereChecker::kCellFree) tableFree_[t] = queryTick_;
    }
  }

  const int nSteps = static_cast<int>(ck_.fk_.size());
  const Eigen::VectorXd& q = state.q;

  int placed = 0;  // FK steps done (and their links' bounding spheres placed)
  auto placeUpTo = [&](int last) {
    for (; placed <= last; ++placed) {
      const FkStep& st = ck_.fk_[placed];
      const JointType type = static_cast<JointType>(st.type);
      // The step's joint value (mimic joints resolved), only for the steps this query reaches.
      const double v = st.qIndex >= 0
                           ? q[st.qIndex]
                           : (st.mimicOf >= 0 ? st.mimicMul * q[st.mimicOf] + st.mimicOff : 0.0);
      float c = 0, sn = 0;
      if (type == JointType::kRevolute || type == JointType::kContinuous) {
        sinCos(v, sn, c);
      } else if (type == JointType::kPrismatic) {
        sn = static_cast<float>(v);
      }
      ck_.fkStep(st, c, sn, F_.data());
      for (int l : ck_.linksAtStep_[placed])
        apply(F_[ck_.modelLink_[l]], ck_.boundC_[l].c, bRoot_[l].c);
    }
  };
  // The tests that found the last collisions first (queries come in coherent streams: the same
  // link meets the same plant or the same part of the base again); each costs the FK up to its
  // link, which the chain order below would compute anyway. A test run here is not repeated.
  int ran = 0;  // hints_[0, ran) were run (and found free)
  for (; ran < kHints && hints_[ran].kind >= 0; ++ran) {
    const Hint& h = hints_[ran];
    const bool enabled = h.kind == kHintEnv ? env
                         : h.kind == kHintFixed
                             ? o.checkSelf
                             : o.checkSelf && !(o.allowed && o.allowed->robotRobot(h.a, h.b));
    if (!enabled) continue;  // skipped, not run: the chain leaves it out all the same
    if (tableSaysFree(h.kind == kHintFixed  ? ck_.fixedTable_[h.link]
                      : h.kind == kHintPair ? ck_.pairTable_[h.pair]
                                            : -1))
      continue;  // free by its table: the chain skips it as well
    placeUpTo(ck_.stepOf_[h.link]);
    if (h.kind == kHintFixed ? fastFixedSelf(h.link, o)
        : h.kind == kHintEnv ? fastEnvLink(h.link, o)
                             : fastMovingPair(h.a, h.b)) {
      std::rotate(hints_, hints_ + ran, hints_ + ran + 1);  // to the front
      return true;
    }
  }
  auto skip = [&](int code) {
    for (int i = 0; i < ran; ++i) {
      if (hints_[i].code == code) return true;
    }
    return false;
  };
  auto found = [&](int kind, int l, int a = -1, int b = -1, int pair = -1) {
    std::copy_backward(hints_, hints_ + kHints - 1, hints_ + kHints);
    hints_[0] = Hint{kind, l, a, b, pair, hintCode(kind, l, pair)};
    return true;
  };
  // The chain (SphereChecker::chain_): the tests in FK order, the steps placed as they are
  // needed. The bounding-sphere rejections of the fixed-self and world tests inline (most calls
  // end there); the calls repeat them, which costs only the calls that go on.
  static_assert(SphereChecker::kTestFixed == kHintFixed && SphereChecker::kTestEnv == kHintEnv &&
                SphereChecker::kTestPair == kHintPair);
  for (const SphereChecker::ChainTest& t : ck_.chain_) {
    if (t.step >= placed) placeUpTo(t.step);
    const int l = t.link;
    if (t.kind == kHintPair) {
      if (!o.checkSelf || tableSaysFree(t.table)) continue;
      // Bounding spheres apart (most pairs): decided here, before the allowed-matrix lookup
      // and the call (fastMovingPair starts with the same test, in the same float order).
      V4 ca, cb;
      std::memcpy(&ca, &bRoot_[t.a], sizeof ca);
      std::memcpy(&cb, &bRoot_[t.b], sizeof cb);
      V4 d = ca - cb;
      d *= d;
      if (d[0] + d[1] + d[2] > t.rr2) continue;
      if (o.allowed && o.allowed->robotRobot(t.a, t.b)) continue;
      if (!skip(t.code) && fastMovingPair(t.a, t.b)) return found(kHintPair, l, t.a, t.b, t.pair);
    } else if (t.kind == kHintFixed) {
      if (!o.checkSelf || skip(t.code) || tableSaysFree(t.table)) continue;
      // The partners' ball first (a sphere test), then their field.
      const int pf = ck_.partnerField_[l];
      V4 cl, cp;
      std::memcpy(&cl, &bRoot_[l], sizeof cl);
      std::memcpy(&cp, &ck_.partnerBall_[pf], sizeof cp);
      V4 d = cl - cp;
      d *= d;
      const float rr = ck_.boundRadius_[l] + ck_.partnerBall_[pf].r;
      if (d[0] + d[1] + d[2] > rr * rr) continue;
      if (ck_.partnerSparse_[pf].clears(bRoot_[l].c, ck_.boundRadius_[l])) continue;
      if (fastFixedSelf(l, o)) return found(kHintFixed, l);
    } else {
      if (!env || skip(t.code) || envBoundClears(l)) continue;
      if (fastEnvLink(l, o)) return found(kHintEnv, l);
    }
  }
  placeUpTo(nSteps - 1);  // a free query has placed every moving link (the clearance queries)
  return false;
}

void SphereWorkspace::collidingPairs(const RobotState& state, std::vector<CollisionPair>& out,
                                     const QueryOptions& o) {
  out.clear();
  beginQuery(state);
  update(state);
  const int nl = static_cast<int>(ck_.boundRadius_.size());
  if (o.checkEnvironment) {
    for (int l = 0; l < nl; ++l)
      envLink(l, o, &out);
  }
  if (o.checkSelf) {
    for (auto [a, b] : ck_.scene().selfPairs()) {
      if (o.allowed && o.allowed->robotRobot(a, b)) continue;
      if (selfPair(a, b) && (!ck_.opt_.exactConfirm || confirmSelf(a, b)))
        out.push_back({a, b, -1});
    }
  }
}

float SphereWorkspace::refinedClearance(int l, const DistanceField& F, const F34* X, float refine) {
  auto bound = [&](const float* p) { return F.lowerBound(p); };
  ensureSpheres(l);
  const bool many = ck_.numClusters(l) > 1;
  if (many) ensureClusters(l);
  float d = 1e30f, m[3];
  for (int k = ck_.clBegin_[l]; k < ck_.clBegin_[l + 1]; ++k) {
    if (many) {
      const float c[3] = {qx_[k], qy_[k], qz_[k]};
      if (X) {
        apply(*X, c, m);
      } else {
        std::copy(c, c + 3, m);
      }
      const float dk = bound(m) - ck_.cr_[k];
      if (dk >= refine) {
        d = std::min(d, dk);
        continue;
      }
    }
    for (int i = ck_.cs_[k]; i < ck_.ce_[k]; ++i) {
      const float p[3] = {x_[i], y_[i], z_[i]};
      if (X) {
        apply(*X, p, m);
      } else {
        std::copy(p, p + 3, m);
      }
      d = std::min(d, bound(m) - r_[i]);
    }
  }
  return d;
}

float SphereWorkspace::refinedPairClearance(int a, int b, float kRefine) {
  constexpr float kBig = 1e30f;
  float d = kBig;

  // As fastMovingPair tests the pair: one link's spheres against the other's exact
  // shapes where it has them (neighbours' spheres overlap), else sphere to sphere.
  const int e = !ck_.linkPrims_[b].empty() ? b : (!ck_.linkPrims_[a].empty() ? a : -1);
  // Clusters first: a cluster (pair) farther than kRefine bounds all its spheres.
  if (e >= 0) {
    const int sl = e == b ? a : b;
    ensureSpheres(sl);
    ensureClusters(sl);
    ensurePrims(e);
    for (const Prim& p : rootPrims_[e]) {
      for (int kc = ck_.clBegin_[sl]; kc < ck_.clBegin_[sl + 1]; ++kc) {
        const float dk = std::sqrt(primDist2(p, qx_[kc], qy_[kc], qz_[kc])) - ck_.cr_[kc];
        if (dk >= kRefine) {
          d = std::min(d, dk);
          continue;
        }
        for (int i = ck_.cs_[kc]; i < ck_.ce_[kc]; ++i)
          d = std::min(d, std::sqrt(primDist2(p, x_[i], y_[i], z_[i])) - r_[i]);
      }
    }
  } else {
    ensureSpheres(a);
    ensureSpheres(b);
    ensureClusters(a);
    ensureClusters(b);
    for (int ka = ck_.clBegin_[a]; ka < ck_.clBegin_[a + 1]; ++ka) {
      for (int kb = ck_.clBegin_[b]; kb < ck_.clBegin_[b + 1]; ++kb) {
        const float cx = qx_[ka] - qx_[kb], cy = qy_[ka] - qy_[kb], cz = qz_[ka] - qz_[kb];
        const float dk = std::sqrt(cx * cx + cy * cy + cz * cz) - ck_.cr_[ka] - ck_.cr_[kb];
        if (dk >= kRefine) {
          d = std::min(d, dk);
          continue;
        }
        for (int i = ck_.cs_[ka]; i < ck_.ce_[ka]; ++i) {
          for (int j = ck_.cs_[kb]; j < ck_.ce_[kb]; ++j) {
            const float ex = x_[j] - x_[i], ey = y_[j] - y_[i], ez = z_[j] - z_[i];
            d = std::min(d, std::sqrt(ex * ex + ey * ey + ez * ez) - r_[i] - r_[j]);
          }
        }
      }
    }
  }
  return d;
}

bool SphereWorkspace::inCollisionWithRadius(const RobotState& state,
                                            std::span<const double> linkRate,
                                            std::span<const double> pairRate, double floor,
                                            double& radius, const QueryOptions& o) {
  radius = 0;
  if (inCollision(state, o)) return true;
  // As inCollisionWithClearance, with the rates at hand: a link or pair is refined only when its
  // coarse bound could lower the running minimum, and the query stops once that is at most floor.
  constexpr float kRefine = 0.05f, kMargin = 1e-4f;
  double R = std::numeric_limits<double>::infinity();
  auto limits = [&](float d, double rate) { return (d - kMargin) / rate < R; };
  const bool env = o.checkEnvironment && !ck_.prims_.empty();
  for (int l : ck_.moving_) {
    const double rate = linkRate[l];
    if (!(rate > 0)) continue;
    float d = 1e30f;
    if (env) {
      float m[3];
      apply(X_MapBase_, bRoot_[l].c, m);
      float e = ck_.envField_.lowerBound(m) - ck_.boundRadius_[l];
      if (e < kRefine && limits(e, rate))
        e = refinedClearance(l, ck_.envField_, &X_MapBase_, kRefine);
      d = std::min(d, e);
    }
    if (o.checkSelf && ck_.partnerField_[l] >= 0) {
      const DistanceField& F = ck_.partnerFields_[ck_.partnerField_[l]];
      float e = F.lowerBound(bRoot_[l].c) - ck_.boundRadius_[l];
      if (e < kRefine && limits(e, rate)) e = refinedClearance(l, F, nullptr, kRefine);
      d = std::min(d, e);
    }
    R = std::min(R, std::max(0.0f, d - kMargin) / rate);
    if (R <= floor) return false;  // radius 0: nothing certified beyond the state
  }
  if (o.checkSelf) {
    for (std::size_t k = 0; k < ck_.movingPairs_.size(); ++k) {
      const double rate = pairRate[ck_.movingPairSlot_[k]];
      if (!(rate > 0)) continue;
      const auto [a, b] = ck_.movingPairs_[k];
      const float dx = bRoot_[a].c[0] - bRoot_[b].c[0], dy = bRoot_[a].c[1] - bRoot_[b].c[1],
                  dz = bRoot_[a].c[2] - bRoot_[b].c[2];
      float d = std::sqrt(dx * dx + dy * dy + dz * dz) - ck_.boundRadius_[a] - ck_.boundRadius_[b];
      if (d < kRefine && limits(d, rate)) d = refinedPairClearance(a, b, kRefine);
      R = std::min(R, std::max(0.0f, d - kMargin) / rate);
      if (R <= floor) return false;
    }
  }
  radius = R;
  return false;
}

bool SphereWorkspace::inCollisionWithClearance(const RobotState& state, std::span<float> c,
                                               std::span<float> pc, const QueryOptions& o) {
  if (inCollision(state, o)) return true;
  // A free fast-path query has placed every moving link (F_, bRoot_). Bounding spheres first;
  // per-sphere bounds only where the bounding sphere is within kRefine of something.
  constexpr float kBig = 1e30f, kRefine = 0.05f;
  std::fill(c.begin(), c.end(), kBig);
  std::fill(pc.begin(), pc.end(), kBig);
  const bool env = o.checkEnvironment && !ck_.prims_.empty();
  for (int l : ck_.moving_) {
    float m[3];
    if (env) {
      apply(X_MapBase_, bRoot_[l].c, m);
      float d = ck_.envField_.lowerBound(m) - ck_.boundRadius_[l];
      if (d < kRefine) d = refinedClearance(l, ck_.envField_, &X_MapBase_, kRefine);
      c[l] = std::min(c[l], d);
    }
    if (o.checkSelf && ck_.partnerField_[l] >= 0) {
      const DistanceField& F = ck_.partnerFields_[ck_.partnerField_[l]];
      float d = F.lowerBound(bRoot_[l].c) - ck_.boundRadius_[l];
      if (d < kRefine) d = refinedClearance(l, F, nullptr, kRefine);
      c[l] = std::min(c[l], d);
    }
  }
  if (o.checkSelf) {
    for (std::size_t k = 0; k < ck_.movingPairs_.size(); ++k) {
      const auto [a, b] = ck_.movingPairs_[k];
      const float dx = bRoot_[a].c[0] - bRoot_[b].c[0], dy = bRoot_[a].c[1] - bRoot_[b].c[1],
                  dz = bRoot_[a].c[2] - bRoot_[b].c[2];
      float d = std::sqrt(dx * dx + dy * dy + dz * dz) - ck_.boundRadius_[a] - ck_.boundRadius_[b];
      if (d < kRefine) d = refinedPairClearance(a, b, kRefine);
      pc[ck_.movingPairSlot_[k]] = d;
    }
  }
  // Float round-off and the fields' own rounding: keep a small margin, never negative.
  for (float& v : c)
    v = std::max(0.0f, v - 1e-4f);
  for (float& v : pc)
    v = std::max(0.0f, v - 1e-4f);
  return false;
}

double SphereWorkspace::minDistance(const RobotState& state, const QueryOptions& o,
                                    CollisionPair* closest) {
  // Spheres enclose the links, so the distance between spheres and a primitive is a lower
  // bound of the true distance. Brute force with bounding-sphere culling (not a hot path).
  update(state);
  double best = std::numeric_limits<double>::infinity();
  CollisionPair bp;
  const int nl = static_cast<int>(ck_.boundRadius_.size());
  for (int l = 0; l < nl && o.checkEnvironment; ++l) {
    for (const Prim& p : ck_.prims_) {
      const float dx = bx_[l] - p.bc[0], dy = by_[l] - p.bc[1], dz = bz_[l] - p.bc[2];
      const double lb = std::sqrt(dx * dx + dy * dy + dz * dz) - ck_.boundRadius_[l] - p.br;
      if (lb >= best) continue;
      if (o.allowed && o.allowed->robotObject(l, p.object)) continue;
      for (int i = ck_.begin_[l]; i < ck_.begin_[l + 1]; ++i) {
        const double d = std::sqrt(primDist2(p, x_[i], y_[i], z_[i])) - r_[i];
        if (d < best) {
          best = d;
          bp = {l, -1, p.object};
        }
      }
    }
  }
  if (o.checkSelf) {
    for (auto [a, b] : ck_.scene().selfPairs()) {
      if (o.allowed && o.allowed->robotRobot(a, b)) continue;
      for (int i = ck_.begin_[a]; i < ck_.begin_[a + 1]; ++i) {
        for (int j = ck_.begin_[b]; j < ck_.begin_[b + 1]; ++j) {
          const double d = std::sqrt(double(x_[i] - x_[j]) * (x_[i] - x_[j]) +
                                     double(y_[i] - y_[j]) * (y_[i] - y_[j]) +
                                     double(z_[i] - z_[j]) * (z_[i] - z_[j])) -
                           r_[i] - r_[j];
          if (d < best) {
            best = d;
            bp = {a, b, -1};
          }
        }
      }
    }
  }
  if (closest) *closest = bp;
  return best;
}

}  // namespace

CheckerPtr makeSphereChecker(ScenePtr scene, const SphereCheckerOptions& options) {
  if (!scene) throw Error(ErrorCode::kInvalidArgument, "sphere checker", "scene", "null");
  return std::make_shared<SphereChecker>(std::move(scene), options);
}

CheckerPtr makeSphereChecker(ScenePtr scene, const SphereCheckerOptions& options,
                             const CollisionChecker* previous) {
  if (!scene) throw Error(ErrorCode::kInvalidArgument, "sphere checker", "scene", "null");
  const auto* prev = dynamic_cast<const SphereChecker*>(previous);
  if (previous && !prev) {
    throw Error(ErrorCode::kInvalidArgument, "sphere checker", "previous",
                "not a sphere checker (backend '" + std::string(previous->backendName()) + "')");
  }
  return std::make_shared<SphereChecker>(std::move(scene), options, prev);
}

SphereFieldStats sphereFieldStats(const CollisionChecker& checker) {
  const auto* s = dynamic_cast<const SphereChecker*>(&checker);
  if (!s) throw Error(ErrorCode::kInvalidArgument, "sphereFieldStats", "checker", "not spheres");
  auto bytes = [](const SparseField& F) {
    return F.table.size() * sizeof(std::uint32_t) + F.fineBricks * 64;
  };
  SphereFieldStats st;
  st.sparseKeep = s->keep_;
  st.denseBytes = s->envField_.storage.size();
  st.sparseBytes = bytes(s->envSparse_);
  st.bricks = s->envSparse_.table.size();
  st.fineBricks = s->envSparse_.fineBricks;
  st.baseSparseBytes = bytes(s->baseSparse_);
  for (const SparseField& F : s->partnerSparse_)
    st.selfSparseBytes += bytes(F);
  st.jointTables = s->jointTables_.size();
  st.jointTableBuildMs = s->jointTableMs_;
  st.jointTablesShared = s->jointTablesShared_;
  st.fieldCells =
      static_cast<std::size_t>(s->envField_.dims[0]) * s->envField_.dims[1] * s->envField_.dims[2];
  st.fieldRegion = s->opt_.hasFieldRegion();
  st.fieldsReused = s->fieldsReused_;
  st.fieldObjectsAddedPrims = s->fieldsReused_ ? s->addedPrims_.size() : 0;
  for (const auto& T : s->jointTables_) {
    st.jointTableCells += T.cells;
    st.jointTableDecided += T.decided;
  }
  return st;
}

std::pair<Vec3, Vec3> robotReachRegion(const CollisionScene& scene, const Pose& X_MapBase,
                                       double margin) {
  if (!(margin >= 0) || !std::isfinite(margin)) {
    throw Error(ErrorCode::kInvalidArgument, "robotReachRegion", "margin",
                "must be finite and >= 0, got " + std::to_string(margin));
  }
  if (!X_MapBase.matrix().allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, "robotReachRegion", "X_MapBase", "non-finite pose");
  }
  const Model& M = scene.robot();
  // reach[k]: an upper bound of |p| for the origin p of link k's frame in the base frame.
  std::vector<double> reach(M.links.size(), 0.0);
  for (int j : M.topologicalJoints()) {
    const Joint& jt = M.joints[j];
    double travel = 0;
    if (jt.type == JointType::kPrismatic) {
      const Joint* lim = &jt;
      double mul = 1, off = 0;
      if (jt.qIndex < 0 && jt.mimicJoint) {
        if (auto leader = M.findJoint(*jt.mimicJoint)) lim = &M.joints[*leader];
        mul = jt.mimicMultiplier;
        off = jt.mimicOffset;
      }
      if (!lim->limits.hasPosition) {
        throw Error(ErrorCode::kUnsupported, "robotReachRegion", "joint '" + jt.name + "'",
                    "prismatic joint without position limits: the reach is unbounded");
      }
      travel = jt.axis.norm() *
               (std::abs(mul) * std::max(std::abs(lim->limits.lower), std::abs(lim->limits.upper)) +
                std::abs(off));
    }
    reach[jt.childLink] = reach[jt.parentLink] + jt.X_ParentJoint.translation().norm() + travel;
  }
  double r = 0;
  for (const RobotCollisionLink& link : scene.robotLinks()) {
    for (const Geometry& g : link.geometries) {
      const Shape& sh = g.shape;
      double ext = 0;  // |point - geometry origin| over the geometry
      switch (sh.type) {
        case ShapeType::kBox: ext = sh.size.norm() / 2; break;
        case ShapeType::kSphere: ext = sh.radius; break;
        case ShapeType::kCylinder: ext = std::hypot(sh.radius, sh.length / 2); break;
        case ShapeType::kCapsule: ext = sh.radius + sh.length / 2; break;
        case ShapeType::kMesh:
          if (!sh.mesh) {
            throw Error(ErrorCode::kUnsupported, "robotReachRegion", "mesh '" + sh.meshPath + "'",
                        "mesh not loaded (load models with loadMeshes = true)");
          }
          for (const Vec3& v : sh.mesh->vertices)
            ext = std::max(ext, v.norm());
          break;
      }
      r = std::max(r, reach[link.link] + g.X_LinkGeom.translation().norm() + ext);
    }
  }
  r = r * (1 + 1e-9) + margin + 1e-6;
  const Vec3 c = X_MapBase.translation();
  return {c - Vec3::Constant(r), c + Vec3::Constant(r)};
}

std::vector<Sphere> robotLinkSpheres(const CollisionChecker& checker, int link) {
  const auto* s = dynamic_cast<const SphereChecker*>(&checker);
  if (!s) throw Error(ErrorCode::kInvalidArgument, "robotLinkSpheres", "checker", "not spheres");
  std::vector<Sphere> out;
  for (int i = s->begin_[link]; i < s->begin_[link + 1]; ++i) {
    out.push_back({Vec3(s->lx_[i], s->ly_[i], s->lz_[i]), s->lr_[i]});
  }
  return out;
}

}  // namespace fiore::planner
