#pragma once
// Trapezoidal time law s(t) on a path of length l (thesis 4.4.1, eqs. 4.57-4.61, re-derived).
//
// Rest to rest with |s'| <= V and |s''| <= A. With T_s = V / A the ramps cover V^2 / A in
// total, so when l >= V^2 / A (trapezoid):
//   T = l / V + V / A = (l A + V^2) / (A V)                                        (4.59)
//   s(t) = A t^2 / 2                          0 <= t <= T_s
//        = V t - V^2 / (2 A)                  T_s < t < T - T_s
//        = l - A (T - t)^2 / 2                T - T_s <= t <= T                    (4.60)
// (the thesis' last branch, V T - V^2 / A - A (t - T)^2 / 2, is the same since V T - V^2/A = l).
// When l < V^2 / A the cruise phase vanishes (triangle): peak V' = sqrt(l A), T_s = V' / A,
// T = 2 T_s. The normalized abscissa is s_hat = s / l in [0, 1]; the thesis' 4.57
// (s = s_hat / l) has it inverted.
// Two laws (position and orientation) are synchronized by stretching the shorter one to the
// common duration T at the same A: its cruise speed solves T = l / V' + V' / A, i.e.
//   V' = (A T - sqrt(A^2 T^2 - 4 l A)) / 2.

#include <algorithm>
#include <cmath>

namespace fiore::planner {

class TrapezoidLaw {
 public:
  TrapezoidLaw() = default;
  // l >= 0, v > 0, a > 0.
  static TrapezoidLaw fastest(double l, double v, double a) {
    TrapezoidLaw law;
    law.l_ = std::max(0.0, l);
    law.a_ = a;
    if (law.l_ <= 0) return law;
    law.v_ = std::min(v, std::sqrt(law.l_ * a));
    law.ts_ = law.v_ / a;
    law.t_ = law.l_ / law.v_ + law.ts_;
    return law;
  }
  // The same path stretched to duration T >= fastest(l, v, a).duration() at acceleration a.
  static TrapezoidLaw withDuration(double l, double a, double T) {
    TrapezoidLaw law;
    law.l_ = std::max(0.0, l);
    law.a_ = a;
    law.t_ = T;
    if (law.l_ <= 0 || T <= 0) return law;
    const double disc = std::max(0.0, a * a * T * T - 4 * law.l_ * a);
    law.v_ = (a * T - std::sqrt(disc)) / 2;
    law.ts_ = law.v_ / a;
    return law;
  }
  double duration() const { return t_; }
  double length() const { return l_; }
  double peakVelocity() const { return v_; }
  double rampTime() const { return ts_; }

  double s(double t) const {
    if (l_ <= 0 || t <= 0) return 0;
    if (t >= t_) return l_;
    if (t <= ts_) return 0.5 * a_ * t * t;
    if (t < t_ - ts_) return v_ * t - 0.5 * v_ * ts_;
    const double r = t_ - t;
    return l_ - 0.5 * a_ * r * r;
  }
  double sd(double t) const {
    if (l_ <= 0 || t <= 0 || t >= t_) return 0;
    if (t <= ts_) return a_ * t;
    if (t < t_ - ts_) return v_;
    return a_ * (t_ - t);
  }
  double sdd(double t) const {
    if (l_ <= 0 || t < 0 || t > t_) return 0;
    if (t < ts_) return a_;
    if (t <= t_ - ts_) return 0;
    return -a_;
  }

 private:
  double l_ = 0, v_ = 0, a_ = 1, ts_ = 0, t_ = 0;
};

}  // namespace fiore::planner
