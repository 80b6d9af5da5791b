// Geometry helpers of the twin's sensors and cutter.
#include <algorithm>
#include <cmath>

#include "twin/internal.hpp"

namespace fiore::twin {

// Closest points of two segments (the clamped-parameter method of Ericson, Real-Time
// Collision Detection, 5.1.9), handling degenerate segments.
double segmentSegmentDistance(const Vec3& p0, const Vec3& p1, const Vec3& q0, const Vec3& q1,
                              double* sOut, double* tOut) {
  const Vec3 d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  double s = 0, t = 0;
  constexpr double eps = 1e-15;
  if (a <= eps && e <= eps) {
    s = t = 0;
  } else if (a <= eps) {
    t = std::clamp(f / e, 0.0, 1.0);
  } else {
    const double c = d1.dot(r);
    if (e <= eps) {
      s = std::clamp(-c / a, 0.0, 1.0);
    } else {
      const double b = d1.dot(d2), denom = a * e - b * b;
      s = denom > eps ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0;
        s = std::clamp(-c / a, 0.0, 1.0);
      } else if (t > 1) {
        t = 1;
        s = std::clamp((b - c) / a, 0.0, 1.0);
      }
    }
  }
  if (sOut) *sOut = s;
  if (tOut) *tOut = t;
  return ((p0 + s * d1) - (q0 + t * d2)).norm();
}

}  // namespace fiore::twin
