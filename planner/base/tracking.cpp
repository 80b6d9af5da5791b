#include "planner/base/tracking.hpp"

#include <algorithm>
#include <cmath>

#include "core/error.hpp"

namespace fiore::planner {

TrackingCommand trackingControl(const TrajectorySample& ref, const Pose2& X, const Vec2& v_Map,
                                const TrackingOptions& o) {
  if (!(std::isfinite(X.x + X.y + X.theta) && v_Map.allFinite() &&
        std::isfinite(ref.pose.x + ref.pose.y + ref.pose.theta)))
    throw Error(ErrorCode::kInvalidArgument, "tracking", "state or reference", "is not finite");
  if (!(o.c1 > 0.0 && o.c2 > 0.0 && o.c3 > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "tracking", "gains", "c1, c2, c3 must be > 0");
  TrackingCommand cmd;
  const double ex = ref.pose.x - X.x, ey = ref.pose.y - X.y;  // 3.8
  const double ux = ref.velocity.x() + o.c1 * ex, uy = ref.velocity.y() + o.c2 * ey;
  const double u2 = ux * ux + uy * uy;
  cmd.v = std::sqrt(u2);  // 3.10
  robots::BaseTwist tw;
  const double c = std::cos(X.theta), s = std::sin(X.theta);
  if (o.law == TrackingLaw::kThesis) {
    if (u2 > 1e-12) {
      cmd.alpha = std::atan2(uy, ux);  // 3.11
      const double uxd = ref.acceleration.x() + o.c1 * (ref.velocity.x() - v_Map.x());
      const double uyd = ref.acceleration.y() + o.c2 * (ref.velocity.y() - v_Map.y());
      const double alphaDot = (ux * uyd - uy * uxd) / u2;
      cmd.omega = alphaDot + o.c3 * wrapAngle(cmd.alpha - X.theta);  // 3.12
      tw.vx = cmd.v;
    } else {
      cmd.alpha = ref.pose.theta;
      cmd.omega = o.c3 * wrapAngle(ref.pose.theta - X.theta);
    }
  } else {
    cmd.alpha = u2 > 1e-12 ? std::atan2(uy, ux) : ref.pose.theta;
    cmd.omega = ref.yawRate + o.c3 * wrapAngle(ref.pose.theta - X.theta);
    tw.vx = c * ux + s * uy;
    tw.vy = -s * ux + c * uy;
  }
  tw.wz = cmd.omega;
  // Limits: one common scale keeps the direction of the twist.
  double scale = 1.0;
  const double speed = std::hypot(tw.vx, tw.vy);
  if (speed > o.limits.maxSpeed) scale = std::min(scale, o.limits.maxSpeed / speed);
  if (std::abs(tw.wz) > o.limits.maxYawRate)
    scale = std::min(scale, o.limits.maxYawRate / std::abs(tw.wz));
  auto wheels = robots::mecanumInverse(o.mecanum, tw);
  const double wmax =
      o.maxWheelSpeed > 0.0 ? o.maxWheelSpeed : o.limits.maxSpeed / o.mecanum.wheelRadius;
  for (double w : wheels)
    if (std::abs(w) * scale > wmax) scale = std::min(scale, wmax / std::abs(w));
  if (scale < 1.0) {
    cmd.saturated = true;
    tw.vx *= scale;
    tw.vy *= scale;
    tw.wz *= scale;
    for (double& w : wheels)
      w *= scale;
  }
  cmd.twist = tw;
  cmd.wheels = wheels;
  return cmd;
}

Pose2 integrateTwist(const Pose2& X, const robots::BaseTwist& t, double dt) {
  const double dth = t.wz * dt;
  double ax, ay;  // body displacement
  if (std::abs(dth) < 1e-9) {
    ax = t.vx * dt;
    ay = t.vy * dt;
  } else {
    const double sn = std::sin(dth), cs = 1.0 - std::cos(dth);
    ax = (t.vx * sn - t.vy * cs) / t.wz;
    ay = (t.vx * cs + t.vy * sn) / t.wz;
  }
  const double c = std::cos(X.theta), s = std::sin(X.theta);
  return {X.x + c * ax - s * ay, X.y + s * ax + c * ay, wrapAngle(X.theta + dth)};
}

SimulationResult simulateTracking(const BaseTrajectory& traj, const TrackingOptions& tracking,
                                  const SimulationOptions& o) {
  if (!(std::isfinite(o.dt) && o.dt > 0.0 && o.settleTime >= 0.0 && o.wheelSlip >= 0.0 &&
        o.wheelSlip < 1.0))
    throw Error(ErrorCode::kInvalidArgument, "tracking simulation", "options",
                "dt > 0, settleTime >= 0, wheelSlip in [0, 1)");
  SimulationResult r;
  Pose2 X = o.X_MapStart;
  Vec2 v = Vec2::Zero();
  const double T = traj.duration() + o.settleTime;
  const std::size_t n = static_cast<std::size_t>(std::ceil(T / o.dt));
  for (std::size_t k = 0; k <= n; ++k) {
    const double t = std::min(T, k * o.dt);
    const TrajectorySample ref = traj.sample(t);
    r.t.push_back(t);
    r.poses.push_back(X);
    r.positionError.push_back(std::hypot(ref.pose.x - X.x, ref.pose.y - X.y));
    r.finalPositionError = r.positionError.back();
    r.finalHeadingError = std::abs(wrapAngle(ref.pose.theta - X.theta));
    if (k == n) break;
    const TrackingCommand cmd = trackingControl(ref, X, v, tracking);
    robots::WheelSpeeds w = cmd.wheels;
    for (double& x : w)
      x *= (1.0 - o.wheelSlip);
    r.wheels.push_back(w);
    for (double x : w)
      r.maxWheelSpeed = std::max(r.maxWheelSpeed, std::abs(x));
    const robots::BaseTwist tw = robots::mecanumForward(tracking.mecanum, w);  // 3.4
    r.maxSpeed = std::max(r.maxSpeed, std::hypot(tw.vx, tw.vy));
    r.maxYawRate = std::max(r.maxYawRate, std::abs(tw.wz));
    const double c = std::cos(X.theta), s = std::sin(X.theta);
    v = Vec2(c * tw.vx - s * tw.vy, s * tw.vx + c * tw.vy);
    X = integrateTwist(X, tw, o.dt);
  }
  return r;
}

}  // namespace fiore::planner
