#include "planner/base/time_law.hpp"

#include <algorithm>
#include <cmath>

#include "core/error.hpp"

namespace fiore::planner {

TrapezoidalProfile::TrapezoidalProfile(double length, double speed, double acceleration) {
  if (!(std::isfinite(length) && length >= 0.0))
    throw Error(ErrorCode::kInvalidArgument, "time law", "length", "must be finite and >= 0 m");
  if (!(std::isfinite(speed) && speed > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "time law", "cruise speed", "must be finite and > 0");
  if (!(std::isfinite(acceleration) && acceleration > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "time law", "acceleration", "must be finite and > 0");
  static_cast<Trapezoid&>(*this) = Trapezoid::fastest(length, speed, acceleration);
}

namespace {
double pathLength(const std::vector<Vec2>& p) {
  double L = 0.0;
  for (std::size_t k = 1; k < p.size(); ++k)
    L += (p[k] - p[k - 1]).norm();
  return L;
}
}  // namespace

BaseTrajectory::BaseTrajectory(const std::vector<Vec2>& path, const TimeLawOptions& options)
    : options_(options),
      profile_(path.empty() ? 0.0 : pathLength(path), options.cruiseSpeed,
               options.maxAcceleration) {
  if (path.empty()) throw Error(ErrorCode::kInvalidArgument, "time law", "path", "has no points");
  for (std::size_t k = 0; k < path.size(); ++k)
    if (!path[k].allFinite())
      throw Error(ErrorCode::kInvalidArgument, "time law", "path point " + std::to_string(k),
                  "is not finite");
  if (!std::isfinite(options.heldHeading))
    throw Error(ErrorCode::kInvalidArgument, "time law", "heldHeading", "is not finite");
  // Zero-length segments carry no tangent: drop them.
  pts_.push_back(path.front());
  for (std::size_t k = 1; k < path.size(); ++k)
    if ((path[k] - pts_.back()).norm() > 1e-12) pts_.push_back(path[k]);
  cum_.assign(1, 0.0);
  for (std::size_t k = 1; k < pts_.size(); ++k)
    cum_.push_back(cum_.back() + (pts_[k] - pts_[k - 1]).norm());
  double prev = 0.0;
  for (std::size_t k = 1; k < pts_.size(); ++k) {
    const Vec2 d = pts_[k] - pts_[k - 1];
    double a = std::atan2(d.y(), d.x());
    if (k > 1) a = prev + wrapAngle(a - prev);  // unwrap so theta(s) has no 2 pi jumps
    segTheta_.push_back(a);
    prev = a;
  }
  if (!options.limitCorners || pts_.size() < 3) return;
  if (!(options.maxLateralAcceleration > 0.0 && options.maxYawRate > 0.0 &&
        options.profileStep > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "time law", "corner limits",
                "maxLateralAcceleration, maxYawRate and profileStep must be > 0");
  // Speed caps at the vertices.
  const double L = cum_.back();
  const std::size_t N =
      std::max<std::size_t>(2, static_cast<std::size_t>(std::ceil(L / options.profileStep)));
  const double ds = L / N;
  std::vector<double> cap(N + 1, options.cruiseSpeed);
  bool active = false;
  for (std::size_t k = 1; k + 1 < pts_.size(); ++k) {
    const double turn = std::abs(segTheta_[k] - segTheta_[k - 1]);
    if (turn < 1e-9) continue;
    const double l0 = cum_[k] - cum_[k - 1], l1 = cum_[k + 1] - cum_[k];
    double v = std::sqrt(options.maxLateralAcceleration * 0.5 * (l0 + l1) / turn);
    if (options.heading == HeadingMode::kTangent)
      v = std::min(v, options.maxYawRate * 0.5 * (l0 + l1) / turn);
    // Both knots around the vertex: v^2 is linear in s between knots, so the vertex is capped.
    const std::size_t i0 = std::min(N, static_cast<std::size_t>(std::floor(cum_[k] / ds)));
    for (std::size_t i : {i0, std::min(N, i0 + 1)})
      if (v < cap[i]) {
        cap[i] = v;
        active = true;
      }
  }
  if (!active) return;
  numeric_ = true;
  const double A = options.maxAcceleration;
  v_.assign(N + 1, 0.0);
  for (std::size_t i = 1; i < N; ++i)
    v_[i] = std::min(cap[i], std::sqrt(v_[i - 1] * v_[i - 1] + 2 * A * ds));
  v_[N] = 0.0;
  for (std::size_t i = N; i-- > 1;)
    v_[i] = std::min(v_[i], std::sqrt(v_[i + 1] * v_[i + 1] + 2 * A * ds));
  s_.resize(N + 1);
  t_.assign(N + 1, 0.0);
  for (std::size_t i = 0; i <= N; ++i)
    s_[i] = i * ds;
  s_[N] = L;
  // Constant acceleration inside each interval: dt = 2 ds / (v_i + v_i+1).
  for (std::size_t i = 0; i < N; ++i)
    t_[i + 1] = t_[i] + 2.0 * (s_[i + 1] - s_[i]) / (v_[i] + v_[i + 1]);
}

double BaseTrajectory::speedAt(double s) const {
  const double L = profile_.length(), A = options_.maxAcceleration;
  if (s <= 0.0 || s >= L) return 0.0;
  if (!numeric_)
    return std::min({profile_.peakSpeed(), std::sqrt(2 * A * s), std::sqrt(2 * A * (L - s))});
  const std::size_t i = std::min<std::size_t>(
      s_.size() - 2,
      static_cast<std::size_t>(std::upper_bound(s_.begin(), s_.end(), s) - s_.begin()) - 1);
  const double a = (v_[i + 1] * v_[i + 1] - v_[i] * v_[i]) / (2.0 * (s_[i + 1] - s_[i]));
  return std::sqrt(std::max(0.0, v_[i] * v_[i] + 2 * a * (s - s_[i])));
}

double BaseTrajectory::peakLateralAcceleration() const {
  double worst = 0.0;
  for (std::size_t k = 1; k + 1 < pts_.size(); ++k) {
    const double turn = std::abs(segTheta_[k] - segTheta_[k - 1]);
    const double l = 0.5 * (cum_[k + 1] - cum_[k - 1]);
    const double v = speedAt(cum_[k]);
    worst = std::max(worst, v * v * turn / l);
  }
  return worst;
}

void BaseTrajectory::arcLaw(double t, double& s, double& sd, double& sdd) const {
  if (!numeric_) {
    s = profile_.s(t);
    sd = profile_.sd(t);
    sdd = profile_.sdd(t);
    return;
  }
  if (t <= 0.0 || t >= t_.back()) {
    s = t <= 0.0 ? 0.0 : s_.back();
    sd = 0.0;
    sdd = 0.0;
    return;
  }
  const std::size_t i = std::min<std::size_t>(
      t_.size() - 2,
      static_cast<std::size_t>(std::upper_bound(t_.begin(), t_.end(), t) - t_.begin()) - 1);
  const double tau = t - t_[i];
  const double a = (v_[i + 1] * v_[i + 1] - v_[i] * v_[i]) / (2.0 * (s_[i + 1] - s_[i]));
  s = std::min(s_[i + 1], s_[i] + v_[i] * tau + 0.5 * a * tau * tau);
  sd = std::max(0.0, v_[i] + a * tau);
  sdd = a;
}

TrajectorySample BaseTrajectory::sample(double t) const {
  TrajectorySample r;
  r.t = t;
  arcLaw(t, r.s, r.sd, r.sdd);
  if (pts_.size() == 1) {
    r.pose = {pts_[0].x(), pts_[0].y(), options_.heldHeading};
    return r;
  }
  const std::size_t seg = std::min<std::size_t>(
      pts_.size() - 2,
      static_cast<std::size_t>(std::upper_bound(cum_.begin(), cum_.end(), r.s) - cum_.begin()) - 1);
  const double segLen = cum_[seg + 1] - cum_[seg];
  const Vec2 tangent = (pts_[seg + 1] - pts_[seg]) / segLen;
  // The ends are returned exactly (the goal must be reached, not approximated).
  const Vec2 p = r.s >= cum_.back() ? pts_.back()
                 : r.s <= 0.0       ? pts_.front()
                                    : Vec2(pts_[seg] + tangent * (r.s - cum_[seg]));
  r.pose.x = p.x();
  r.pose.y = p.y();
  r.velocity = tangent * r.sd;
  r.acceleration = tangent * r.sdd;
  if (options_.heading == HeadingMode::kHold) {
    r.pose.theta = options_.heldHeading;
  } else {
    // theta(s): linear between the tangent angles of neighbouring segment midpoints, so the
    // heading turns smoothly through a vertex instead of jumping.
    const double mid = 0.5 * (cum_[seg] + cum_[seg + 1]);
    std::size_t k0 = seg, k1 = seg;
    if (r.s < mid && seg > 0) k0 = seg - 1;
    if (r.s >= mid && seg + 1 < segTheta_.size()) k1 = seg + 1;
    const double m0 = 0.5 * (cum_[k0] + cum_[k0 + 1]), m1 = 0.5 * (cum_[k1] + cum_[k1 + 1]);
    double dth = 0.0, th = segTheta_[seg];
    if (k1 != k0) {
      dth = (segTheta_[k1] - segTheta_[k0]) / (m1 - m0);
      th = segTheta_[k0] + dth * (r.s - m0);
    }
    r.pose.theta = wrapAngle(th);
    r.yawRate = dth * r.sd;
    r.yawAcceleration = dth * r.sdd;
  }
  return r;
}

std::vector<TrajectorySample> BaseTrajectory::sampleUniform(double dt) const {
  if (!(std::isfinite(dt) && dt > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "time law", "dt", "must be finite and > 0 s");
  std::vector<TrajectorySample> out;
  const double T = duration();
  const std::size_t n = static_cast<std::size_t>(std::floor(T / dt + 1e-9));
  for (std::size_t k = 0; k <= n; ++k)
    out.push_back(sample(k * dt));
  if (out.back().t < T - 1e-12) out.push_back(sample(T));
  return out;
}

}  // namespace fiore::planner
