#pragma once
// Time law along a base path (thesis 3.3.2) with the trapezoidal speed profile of 4.4.1.
//
// Derivation (the thesis' 4.57-4.61 with its typos fixed). Path length L, cruise speed V,
// acceleration A. Accelerate for Ts = V / A over V^2 / (2A), cruise, decelerate symmetrically:
// L = V^2 / A + V (T - 2 Ts)  =>  T = L / V + V / A = (L A + V^2) / (A V)        (4.58, 4.59)
//   s(t) = A t^2 / 2                      0 <= t <= Ts
//   s(t) = V t - V^2 / (2A)               Ts < t < T - Ts
//   s(t) = L - A (T - t)^2 / 2            T - Ts <= t <= T                      (4.60)
// (the thesis writes the last piece as -A (t-T)^2/2 + V T - V^2/A, equal since V T - V^2/A = L;
// its 4.57 "s = s_hat / l" is s = l s_hat). When L < V^2 / A the cruise phase vanishes: the
// profile is triangular with peak speed sqrt(L A), Ts = sqrt(L / A), T = 2 Ts.

#include <vector>

#include "planner/base/base_types.hpp"

namespace fiore::planner {

class TrapezoidalProfile {
 public:
  // Throws fiore::Error(kInvalidArgument) unless length >= 0 and speed, acceleration > 0
  // (all finite).
  TrapezoidalProfile(double length, double speed, double acceleration);
  double length() const { return L_; }
  double peakSpeed() const { return v_; }
  double acceleration() const { return a_; }
  double rampTime() const { return ts_; }  // Ts
  double duration() const { return T_; }   // T
  bool triangular() const { return triangular_; }
  // s, ds/dt, d2s/dt2 at t (clamped to [0, T]).
  double s(double t) const;
  double sd(double t) const;
  double sdd(double t) const;

 private:
  double L_, v_, a_, ts_, T_;
  bool triangular_;
};

enum class HeadingMode {
  kHold,     // constant heading (the holonomic choice; along the aisle for the approach)
  kTangent,  // theta = atan2(dy, dx) of the path (thesis 3.3.2 flat outputs)
};

struct TimeLawOptions {
  double cruiseSpeed = 0.5;      // m/s (BaseLimits::cruiseSpeed)
  double maxAcceleration = 0.5;  // m/s^2 (BaseLimits::maxAcceleration)
  HeadingMode heading = HeadingMode::kHold;
  double heldHeading = 0.0;  // rad, for kHold
  // The thesis' trapezoid limits only the tangential acceleration. At a polyline corner
  // (turn angle phi between segments of mean length l, curvature ~ phi / l) the cruise speed
  // can ask for far more than maxAcceleration sideways, and in kTangent mode for more than the
  // yaw rate limit. With limitCorners the speed is capped there (v^2 kappa <= aLat,
  // |dtheta/ds| v <= maxYawRate) and the profile becomes the time-optimal one of forward and
  // backward passes at +/- maxAcceleration, sampled every profileStep of arc length. It equals
  // the analytic trapezoid wherever no cap is active; a path without active caps uses the
  // analytic law itself.
  bool limitCorners = true;
  double maxLateralAcceleration = 0.5;  // m/s^2
  double maxYawRate = 1.0;              // rad/s (kTangent)
  double profileStep = 0.01;            // m
};

struct TrajectorySample {
  double t = 0.0;
  double s = 0.0, sd = 0.0, sdd = 0.0;  // arc length and its derivatives
  Pose2 pose;                           // x_r, y_r, theta_r
  Vec2 velocity = Vec2::Zero();         // map frame
  Vec2 acceleration = Vec2::Zero();     // map frame (tangential part; corners are vertices)
  double yawRate = 0.0, yawAcceleration = 0.0;
};

class BaseTrajectory {
 public:
  // path: polyline in map with at least one point (one point or zero length = stand still).
  // Throws kInvalidArgument for non-finite points or bad options.
  BaseTrajectory(const std::vector<Vec2>& path, const TimeLawOptions& options = {});
  double duration() const { return numeric_ ? t_.back() : profile_.duration(); }
  double length() const { return profile_.length(); }
  // The analytic thesis law over the whole length (what the trajectory follows unless
  // cornerLimited()).
  const TrapezoidalProfile& profile() const { return profile_; }
  bool cornerLimited() const { return numeric_; }
  // Speed of the time law at arc length s.
  double speedAt(double s) const;
  // max over the polyline's inner vertices of v(s_k)^2 phi_k / l_k (the corner estimate above).
  double peakLateralAcceleration() const;
  TrajectorySample sample(double t) const;
  // Samples at t = 0, dt, ..., and exactly T last.
  std::vector<TrajectorySample> sampleUniform(double dt) const;

 private:
  std::vector<Vec2> pts_;
  std::vector<double> cum_;
  std::vector<double> segTheta_;  // unwrapped tangent angle per segment
  TimeLawOptions options_;
  TrapezoidalProfile profile_;
  bool numeric_ = false;
  std::vector<double> s_, v_, t_;  // numeric profile: arc length, speed, time at the knots
  void arcLaw(double t, double& s, double& sd, double& sdd) const;
};

}  // namespace fiore::planner
