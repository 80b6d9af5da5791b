#include "planner/moveit/convex_distance.hpp"

#include <algorithm>
#include <cmath>

namespace fiore::planner::moveit {

Vec3 ConvexShape::support(const Vec3& d) const {
  const Vec3 l = R.transpose() * d;  // direction in the local frame
  Vec3 s = Vec3::Zero();
  switch (type) {
    case Type::kPoints: {
      if (count <= 0) return t;
      int best = 0;
      double bd = px[0] * l.x() + py[0] * l.y() + pz[0] * l.z();
      for (int i = 1; i < count; ++i) {
        const double v = px[i] * l.x() + py[i] * l.y() + pz[i] * l.z();
        if (v > bd) {
          bd = v;
          best = i;
        }
      }
      s = Vec3(px[best], py[best], pz[best]);
      break;
    }
    case Type::kBox:
      s = Vec3(l.x() >= 0 ? half.x() : -half.x(), l.y() >= 0 ? half.y() : -half.y(),
               l.z() >= 0 ? half.z() : -half.z());
      break;
    case Type::kSphere: {
      const double n = l.norm();
      if (n > 0) s = l * (half.x() / n);
      break;
    }
    case Type::kCylinder:
    case Type::kCapsule: {
      const double n = std::hypot(l.x(), l.y());
      if (type == Type::kCylinder) {
        if (n > 0) s = Vec3(l.x() * half.x() / n, l.y() * half.x() / n, 0.0);
      } else {
        const double m = l.norm();
        if (m > 0) s = l * (half.x() / m);
      }
      s.z() += l.z() >= 0 ? half.z() : -half.z();
      break;
    }
  }
  return R * s + t;
}

namespace {

// The closest point to the origin of the simplex W[0..n) (n = 1..4); W is reduced in place to
// the vertices that support it. Returns false when the origin lies inside the tetrahedron.
// Region tests after Ericson, Real-Time Collision Detection (2005), ch. 5.1, for the query
// point at the origin.
struct Simplex {
  Vec3 w[4];
  int n = 0;
};

Vec3 closestSegment(Simplex& S) {
  const Vec3 a = S.w[0], b = S.w[1];
  const Vec3 ab = b - a;
  const double L = ab.squaredNorm();
  const double t = L > 0 ? -a.dot(ab) / L : 0.0;
  if (t <= 0) {
    S.n = 1;
    return a;
  }
  if (t >= 1) {
    S.w[0] = b;
    S.n = 1;
    return b;
  }
  return a + t * ab;
}

Vec3 closestTriangle(Simplex& S) {
  const Vec3 a = S.w[0], b = S.w[1], c = S.w[2];
  const Vec3 ab = b - a, ac = c - a, ap = -a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) {
    S.n = 1;
    return a;
  }
  const Vec3 bp = -b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) {
    S.w[0] = b;
    S.n = 1;
    return b;
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    S.n = 2;  // a, b
    return a + v * ab;
  }
  const Vec3 cp = -c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) {
    S.w[0] = c;
    S.n = 1;
    return c;
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    S.w[1] = c;
    S.n = 2;  // a, c
    return a + w * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    S.w[0] = b;
    S.w[1] = c;
    S.n = 2;  // b, c
    return b + w * (c - b);
  }
  const double sum = va + vb + vc;
  if (!(sum > 0)) {  // degenerate (collinear) triangle: its longest edge
    const double lab = ab.squaredNorm(), lac = ac.squaredNorm(), lbc = (c - b).squaredNorm();
    if (lab >= lac && lab >= lbc) {
      S.w[1] = b;
    } else if (lac >= lbc) {
      S.w[1] = c;
    } else {
      S.w[0] = b;
      S.w[1] = c;
    }
    S.n = 2;
    return closestSegment(S);
  }
  const double v = vb / sum, w = vc / sum;
  return a + ab * v + ac * w;
}

bool closestTetrahedron(Simplex& S, Vec3& out) {
  const Vec3 a = S.w[0], b = S.w[1], c = S.w[2], d = S.w[3];
  const int faces[4][4] = {{0, 1, 2, 3}, {0, 2, 3, 1}, {0, 3, 1, 2}, {1, 3, 2, 0}};
  const double scale = (b - a).norm() * (c - a).norm() * (d - a).norm();
  bool any = false;
  double best = INFINITY;
  Vec3 bestW[3] = {Vec3::Zero(), Vec3::Zero(), Vec3::Zero()};
  int bestN = 0;
  Vec3 bestP = Vec3::Zero();
  for (const auto& f : faces) {
    const Vec3& p0 = S.w[f[0]];
    const Vec3 n = (S.w[f[1]] - p0).cross(S.w[f[2]] - p0);
    const double sp = (-p0).dot(n), sd = (S.w[f[3]] - p0).dot(n);
    // The origin on the far side of the face from the fourth vertex (or a flat tetrahedron).
    const bool flat = std::abs(sd) <= 1e-12 * scale;
    if (!(flat || sp * sd < 0)) continue;
    any = true;
    Simplex T;  // w[3] unused
    T.w[3] = Vec3::Zero();
    T.n = 3;
    T.w[0] = S.w[f[0]];
    T.w[1] = S.w[f[1]];
    T.w[2] = S.w[f[2]];
    const Vec3 p = closestTriangle(T);
    const double dd = p.squaredNorm();
    if (dd < best) {
      best = dd;
      bestN = T.n;
      for (int k = 0; k < T.n; ++k)
        bestW[k] = T.w[k];
      bestP = p;
    }
  }
  if (!any) return false;
  S.n = bestN;
  for (int k = 0; k < bestN; ++k)
    S.w[k] = bestW[k];
  out = bestP;
  return true;
}

}  // namespace

ConvexBounds convexDistance(const ConvexShape& A, const ConvexShape& B, double decideAbove,
                            double decideBelow, int maxIterations, Vec3* warm) {
  ConvexBounds out;
  if ((A.type == ConvexShape::Type::kPoints && A.count <= 0) ||
      (B.type == ConvexShape::Type::kPoints && B.count <= 0))
    return out;
  // Support of D = A - B.
  auto sup = [&](const Vec3& d) -> Vec3 { return A.support(d) - B.support(-d); };
  constexpr double kRound = 1e-9;  // m: the bound's slack for floating-point rounding
  double lower = 0.0;
  Simplex S;
  S.n = 0;
  if (warm && warm->squaredNorm() > 0) {
    // The previous separating direction: one support point decides most repeated questions.
    const Vec3 v0 = *warm;
    const Vec3 w0 = sup(-v0);
    lower = std::max(lower, v0.dot(w0) / v0.norm() - kRound);
    out.iterations = 1;
    if (lower > decideAbove) {
      out.lower = lower;
      return out;
    }
    S.w[0] = w0;  // GJK starts from that support point
    S.n = 1;
  }
  if (S.n == 0) {
    Vec3 dir = B.t - A.t;
    if (!(dir.squaredNorm() > 0)) dir = Vec3::UnitX();
    S.w[0] = sup(dir);
    S.n = 1;
  }
  Vec3 v = S.w[0];
  for (int it = 0; it < maxIterations; ++it) {
    ++out.iterations;
    const double vv = v.squaredNorm();
    if (!(vv > 1e-24)) {  // the origin on the simplex: touching or overlapping
      out.upper = 0.0;
      break;
    }
    const double vn = std::sqrt(vv);
    out.upper = std::min(out.upper, vn);
    const Vec3 w = sup(-v);
    const double vw = v.dot(w);
    lower = std::max(lower, vw / vn - kRound);
    if (lower > decideAbove || out.upper <= decideBelow) break;
    // Converged: the support point adds nothing along v.
    if (vv - vw <= 1e-12 * vv + 1e-18) break;
    bool dup = false;
    for (int k = 0; k < S.n; ++k)
      dup |= (S.w[k] - w).squaredNorm() <= 1e-24;
    if (dup) break;
    S.w[S.n++] = w;
    switch (S.n) {
      case 2: v = closestSegment(S); break;
      case 3: v = closestTriangle(S); break;
      default:
        if (!closestTetrahedron(S, v)) {
          out.upper = 0.0;  // the origin inside: the sets overlap
          out.lower = 0.0;
          return out;
        }
        break;
    }
  }
  if (warm && v.squaredNorm() > 1e-24) *warm = v;
  out.lower = std::max(0.0, lower);
  out.upper = std::max(out.upper, out.lower);
  return out;
}

std::vector<int> hullVertexSubset(const double* px, const double* py, const double* pz, int count) {
  std::vector<char> keep(static_cast<std::size_t>(std::max(count, 0)), 0);
  if (count <= 4) {
    std::vector<int> all(static_cast<std::size_t>(std::max(count, 0)));
    for (int i = 0; i < count; ++i)
      all[i] = i;
    return all;
  }
  // Supports over a Fibonacci sphere of directions: hull vertices for sure.
  const int dirs = 512;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int k = 0; k < dirs; ++k) {
    const double z = 1.0 - 2.0 * (k + 0.5) / dirs;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double a = golden * k;
    const Vec3 d(r * std::cos(a), r * std::sin(a), z);
    int best = 0;
    double bd = px[0] * d.x() + py[0] * d.y() + pz[0] * d.z();
    for (int i = 1; i < count; ++i) {
      const double v = px[i] * d.x() + py[i] * d.y() + pz[i] * d.z();
      if (v > bd) {
        bd = v;
        best = i;
      }
    }
    keep[best] = 1;
  }
  // Every other point: dropped only when proven inside the kept hull (adding points later only
  // grows that hull, so the proofs stay valid).
  std::vector<double> kx, ky, kz;
  for (int i = 0; i < count; ++i) {
    if (!keep[i]) continue;
    kx.push_back(px[i]);
    ky.push_back(py[i]);
    kz.push_back(pz[i]);
  }
  const double zero = 0.0;
  for (int i = 0; i < count; ++i) {
    if (keep[i]) continue;
    ConvexShape hull;
    hull.px = kx.data();
    hull.py = ky.data();
    hull.pz = kz.data();
    hull.count = static_cast<int>(kx.size());
    ConvexShape pt;
    pt.t = Vec3(px[i], py[i], pz[i]);
    pt.px = pt.py = pt.pz = &zero;
    pt.count = 1;
    if (convexDistance(hull, pt, 1e300, -1.0, 128).upper <= 0.0) continue;
    keep[i] = 1;
    kx.push_back(px[i]);
    ky.push_back(py[i]);
    kz.push_back(pz[i]);
  }
  std::vector<int> out;
  for (int i = 0; i < count; ++i)
    if (keep[i]) out.push_back(i);
  return out;
}

double triangleSetConcavity(const std::vector<Vec3>& V,
                            const std::vector<std::array<std::uint32_t, 3>>& T,
                            const std::vector<int>& subset) {
  std::vector<std::uint32_t> used;
  used.reserve(subset.size() * 3);
  for (int t : subset)
    used.insert(used.end(), T[t].begin(), T[t].end());
  std::sort(used.begin(), used.end());
  used.erase(std::unique(used.begin(), used.end()), used.end());
  double worst = 0.0;
  for (int t : subset) {
    const Vec3 &a = V[T[t][0]], &b = V[T[t][1]], &c = V[T[t][2]];
    Vec3 n = (b - a).cross(c - a);
    const double len = n.norm();
    if (!(len > 1e-15)) continue;
    n /= len;
    const double plane = n.dot(a + b + c) / 3.0;
    double top = plane;
    for (std::uint32_t v : used)
      top = std::max(top, n.dot(V[v]));
    worst = std::max(worst, top - plane);
  }
  return worst;
}

std::vector<std::vector<int>> splitIntoConvexPieces(
    const std::vector<Vec3>& V, const std::vector<std::array<std::uint32_t, 3>>& T,
    double tolerance, int maxPieces) {
  std::vector<int> all(T.size());
  for (std::size_t i = 0; i < T.size(); ++i)
    all[i] = static_cast<int>(i);
  std::vector<std::vector<int>> groups{all};
  std::vector<double> conc{triangleSetConcavity(V, T, all)};
  auto centroid = [&](int t) { return (V[T[t][0]] + V[T[t][1]] + V[T[t][2]]) / 3.0; };
  while (static_cast<int>(groups.size()) < maxPieces) {
    int g = -1;
    for (std::size_t i = 0; i < groups.size(); ++i) {
      if (conc[i] > tolerance && groups[i].size() >= 2 && (g < 0 || conc[i] > conc[g]))
        g = static_cast<int>(i);
    }
    if (g < 0) break;
    // Axis of largest centroid spread; split at the median.
    Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
    for (int t : groups[g]) {
      lo = lo.cwiseMin(centroid(t));
      hi = hi.cwiseMax(centroid(t));
    }
    int axis = 0;
    (hi - lo).maxCoeff(&axis);
    std::vector<int> sorted = groups[g];
    std::sort(sorted.begin(), sorted.end(),
              [&](int a, int b) { return centroid(a)[axis] < centroid(b)[axis]; });
    const std::size_t half = sorted.size() / 2;
    std::vector<int> left(sorted.begin(), sorted.begin() + static_cast<long>(half));
    std::vector<int> right(sorted.begin() + static_cast<long>(half), sorted.end());
    conc[g] = triangleSetConcavity(V, T, left);
    groups[g] = std::move(left);
    conc.push_back(triangleSetConcavity(V, T, right));
    groups.push_back(std::move(right));
  }
  return groups;
}

}  // namespace fiore::planner::moveit
