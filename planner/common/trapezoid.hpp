#pragma once
// The one 1-D trapezoidal time law of fiore (thesis 4.4.1, eqs. 4.57-4.61, re-derived), used by
// the base planner (3.3.2), the arm's joint-path parametrization and the Cartesian approach.
//
// Rest to rest over a length l with |s'| <= V and |s''| <= A. With T_s = V / A the two ramps
// cover V^2 / A, so when l >= V^2 / A (trapezoid):
//   T_s = V / A                                                                   (4.58)
//   T   = l / V + V / A = (l A + V^2) / (A V)                                     (4.59)
//   s(t) = A t^2 / 2                          0 <= t <= T_s
//        = V t - V^2 / (2 A)                  T_s < t < T - T_s
//        = l - A (T - t)^2 / 2                T - T_s <= t <= T                   (4.60)
// and s'(t) = A t, V, A (T - t) on the same pieces (4.61). The thesis writes the last piece as
// V T - V^2 / A - A (t - T)^2 / 2, equal since V T - V^2 / A = l; its 4.57 "s = s_hat / l" is
// s = l s_hat. When l < V^2 / A the cruise phase vanishes (triangle): peak V' = sqrt(l A),
// T_s = V' / A, T = 2 T_s.
//
// Synchronized segments: several coordinates moving along one straight segment (joints of a
// joint-space edge, position and orientation of a Cartesian line) share one normalized law
// s_hat in [0, 1]; coordinate i then moves l_i s_hat, so s_hat is bounded by min_i(V_i / l_i)
// and min_i(A_i / l_i) (synchronized()). A law may also be stretched to a longer duration T at
// the same A (withDuration()): its cruise speed solves T = l / V' + V' / A, i.e.
//   V' = (A T - sqrt(A^2 T^2 - 4 l A)) / 2.
//
// Plain value type, no allocation, no throwing (callers validate their inputs).

#include <span>

namespace fiore::planner {

class Trapezoid {
 public:
  Trapezoid() = default;  // zero length: s = 0, duration 0
  // Fastest law. Preconditions: v > 0, a > 0 (finite); l < 0 is treated as 0.
  static Trapezoid fastest(double l, double v, double a);
  // The same length stretched to duration T at acceleration a. T shorter than the
  // acceleration-limited minimum 2 sqrt(l / a) is raised to it.
  static Trapezoid withDuration(double l, double a, double T);
  // The normalized law (length 1) of a segment along which coordinate i moves lengths[i] with
  // limits vmax[i], amax[i]; coordinates with |lengths[i]| < 1e-12 impose nothing. All three
  // spans have one size. No coordinate moves: the zero-length law.
  static Trapezoid synchronized(std::span<const double> lengths, std::span<const double> vmax,
                                std::span<const double> amax);

  double length() const { return l_; }
  double peakVelocity() const { return v_; }
  double acceleration() const { return a_; }
  double rampTime() const { return ts_; }  // T_s
  double duration() const { return t_; }   // T
  bool triangular() const { return triangular_; }

  // s, s', s'' at t, clamped to [0, T] (s = l and s' = 0 from T on).
  double s(double t) const;
  double sd(double t) const;
  double sdd(double t) const;
  // All three at once.
  void sample(double t, double& s, double& sd, double& sdd) const;

 private:
  double l_ = 0, v_ = 0, a_ = 1, ts_ = 0, t_ = 0;
  bool triangular_ = true;
};

}  // namespace fiore::planner
