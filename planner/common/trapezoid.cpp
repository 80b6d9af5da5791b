#include "planner/common/trapezoid.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace fiore::planner {

Trapezoid Trapezoid::fastest(double l, double v, double a) {
  Trapezoid law;
  law.l_ = std::max(0.0, l);
  law.a_ = a;
  if (law.l_ <= 0) return law;
  law.triangular_ = law.l_ < v * v / a;
  law.v_ = law.triangular_ ? std::sqrt(law.l_ * a) : v;
  law.ts_ = law.v_ / a;
  law.t_ = law.triangular_ ? 2.0 * law.ts_ : law.l_ / law.v_ + law.ts_;
  return law;
}

Trapezoid Trapezoid::withDuration(double l, double a, double T) {
  Trapezoid law;
  law.l_ = std::max(0.0, l);
  law.a_ = a;
  if (law.l_ <= 0) {
    law.t_ = std::max(0.0, T);
    return law;
  }
  law.t_ = std::max(T, 2.0 * std::sqrt(law.l_ / a));
  const double disc = std::max(0.0, a * a * law.t_ * law.t_ - 4 * law.l_ * a);
  law.v_ = (a * law.t_ - std::sqrt(disc)) / 2;
  law.ts_ = law.v_ / a;
  law.triangular_ = disc <= 0.0;
  return law;
}

Trapezoid Trapezoid::synchronized(std::span<const double> lengths, std::span<const double> vmax,
                                  std::span<const double> amax) {
  double V = std::numeric_limits<double>::infinity(), A = V;
  for (std::size_t i = 0; i < lengths.size(); ++i) {
    const double d = std::abs(lengths[i]);
    if (d < 1e-12) continue;
    V = std::min(V, vmax[i] / d);
    A = std::min(A, amax[i] / d);
  }
  if (!std::isfinite(V)) return Trapezoid{};
  return fastest(1.0, V, A);
}

double Trapezoid::s(double t) const {
  if (l_ <= 0 || t <= 0) return 0;
  if (t >= t_) return l_;
  if (t <= ts_) return 0.5 * a_ * t * t;
  if (t >= t_ - ts_) return l_ - 0.5 * a_ * (t_ - t) * (t_ - t);
  return v_ * t - 0.5 * v_ * ts_;
}

double Trapezoid::sd(double t) const {
  if (l_ <= 0 || t <= 0 || t >= t_) return 0;
  if (t <= ts_) return a_ * t;
  if (t >= t_ - ts_) return a_ * (t_ - t);
  return v_;
}

double Trapezoid::sdd(double t) const {
  if (l_ <= 0 || t < 0 || t > t_) return 0;
  if (t < ts_) return a_;
  if (t > t_ - ts_) return -a_;
  return 0;
}

void Trapezoid::sample(double t, double& s_, double& sd_, double& sdd_) const {
  s_ = s(t);
  sd_ = sd(t);
  sdd_ = sdd(t);
}

}  // namespace fiore::planner
