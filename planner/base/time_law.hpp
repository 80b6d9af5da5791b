#pragma once
// Time law along a base path (thesis 3.3.2) with the trapezoidal speed profile of 4.4.1.
//
// The 1-D law itself (derivation of 4.57-4.61, triangle case) is planner/common/trapezoid.hpp,
// shared with the arm planner; this file adds the polyline, heading and corner limits.

#include <vector>

#include "planner/base/base_types.hpp"
#include "planner/common/trapezoid.hpp"

namespace fiore::planner {

// The shared trapezoid (planner/common/trapezoid.hpp) with validated inputs.
class TrapezoidalProfile : public Trapezoid {
 public:
  // Throws fiore::Error(kInvalidArgument) unless length >= 0 and speed, acceleration > 0
  // (all finite).
  TrapezoidalProfile(double length, double speed, double acceleration);
  double peakSpeed() const { return peakVelocity(); }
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
