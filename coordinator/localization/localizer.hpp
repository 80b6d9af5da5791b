#pragma once
// Localization of the Mecanum base (thesis section 3.2): an extended Kalman filter on SE(2) that
// predicts with wheel odometry and corrects with 2-D laser scans matched against the known floor
// map. The mission navigates on estimate(), never on ground truth.
//
// Frames (REP-105): map (fixed, origin at the dock) -> odom (drifts) -> base_link. The filter
// state is X_Map_Base = (x, y, yaw) with its 3x3 covariance (order x, y, yaw; the yaw error is
// the angle of a small rotation, the position error is expressed in map axes).
//
// What the scanner sees. The default scanner is 0.30 m above the floor (twin LaserOptions). In a
// generated greenhouse that plane cuts the walls (2.5 m), the dock station (0.6 m), spec
// obstacles (crates, 0.4 m) but only grazes the tubs (0.30 m tall: in the twin they return
// nothing there). It does not cut the plant canopy (leaves start a few cm above the tub top),
// but the bottom of every stem stands on the tub top at 0.30 m (a few grazing returns), and
// dropped flowers, leaves or anything left in an aisle can return. The matcher therefore builds
// its likelihood field from the map polygons whose kind is in LocalizerOptions::visibleKinds
// and rises above the scan plane (kindTopHeights), treats points inside the polygons of
// clutterKinds (the canopy: stems, leaves, flowers, tubs) as known clutter, and everything else
// the map does not explain as an outlier (robust loss), reported by unexplainedPoints().
//
// The matcher (scan_matcher.hpp): a 2 cm signed distance field of the visible edges (the walls'
// outer faces excluded: outside the map bounds is solid), Levenberg-Marquardt on a Cauchy loss
// with an annealed scale (converges from ~0.2 m / 5 degrees), points on faces turned away from
// the scanner treated as outliers (else a pose shifted by a tub or wall thickness fits too),
// covariance = inflation x sigma^2 x H^-1 with unconstrained eigen-directions set to
// degenerateVariance (a featureless corridor leaves x to odometry).
//
// Use: predict(robot.base().odometry()) every control tick, correct(robot.laser().scan()) at
// 5-10 Hz right after a predict() (scan and odometry are taken as simultaneous). Measured on the
// twin (bench/localization, tests): 0.18 ms CPU per 541-beam correction, error <= 4 mm and
// 0.05 degrees over 24-32 m drives with 5-15 % wheel slip, where odometry alone drifts 1.3-5.8 m.
//
// Not thread-safe; one Localizer per robot. Implementation: localizer.cpp, scan_matcher.hpp,
// motion_model.hpp.

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/robot_interface.hpp"
#include "worlds/world.hpp"

namespace fiore::coordinator {

struct LocalizerOptions {
  // ---- process noise (prediction). Standard deviations accumulated over one metre / one radian
  // of odometry travel; variances grow linearly with the distance and the rotation travelled (a
  // random walk), so the result does not depend on how often predict() is called. They must
  // cover wheel slip between two corrections (10 % slip over 0.1 m = 1 cm).
  double translationSigmaPerMetre = 0.05;   // m / sqrt(m), along and across the motion
  double translationSigmaPerRadian = 0.01;  // m / sqrt(rad), Mecanum scrub while turning
  double yawSigmaPerMetre = 0.02;           // rad / sqrt(m)
  double yawSigmaPerRadian = 0.05;          // rad / sqrt(rad)

  // ---- laser model
  double rangeSigma = 0.01;  // m, range noise of one beam
  // Map polygon kinds the scan plane cuts (matched) and kinds whose interior holds known clutter
  // (points there are neither matched nor unexplained). Any other kind is ignored.
  std::vector<std::string> visibleKinds = {"wall", "tub", "dock", "obstacle"};
  std::vector<std::string> clutterKinds = {"canopy"};
  // Top heights (m above the floor) of visible kinds that may be lower than the scan plane: a
  // kind listed here is matched only when its top is at least minTopClearance above the
  // scanner (the z of X_Base_Laser). Measured in the twin: with the default scanner at 0.30 m
  // and 0.30 m tubs the beams graze the tub tops and return nothing, so tubs are not matched
  // (what they might return falls inside the canopy polygon: clutter). Set "tub" from the
  // world spec (beds.tubHeight); kinds not listed count as taller than the scanner.
  std::map<std::string, double> kindTopHeights = {{"tub", 0.30}};
  double minTopClearance = 0.02;  // m
  double clutterMargin = 0.05;    // m, a point this close to a clutter polygon is clutter too

  // ---- likelihood field (precomputed once from the map)
  double fieldResolution = 0.02;  // m per cell, [0.005, 0.2]
  double fieldMargin = 1.0;       // m of field beyond the map bounds
  double maxFieldDistance = 0.5;  // m, distances are clamped here (far points carry no gradient)

  // ---- scan matching (Gauss-Newton / Levenberg-Marquardt with a robust loss)
  int beamStride = 1;               // use every n-th beam (1 = all)
  int maxIterations = 15;           // per correction
  double robustScale = 0.05;        // m, Cauchy loss scale of the point-to-map distance
  double outlierDistance = 0.15;    // m: a point farther than this from visible geometry after the
                                    // fit is not "explained by the map"
  double minMatchedFraction = 0.3;  // of the usable returns, else the match is rejected
  // unexplainedPoints() keeps a point only when it is part of a run of at least this many
  // neighbouring beams (consecutive usable returns within unexplainedLinkDistance of each
  // other): real objects return runs, grazing / mixed-pixel artefacts single beams.
  int minUnexplainedRun = 2;
  double unexplainedLinkDistance = 0.15;  // m
  int minPoints = 30;                     // usable returns needed, else rejected
  // The Hessian covariance treats the beams as independent, which they are not (map errors,
  // model errors): it is multiplied by this factor and floored by the sigmas below.
  double measurementInflation = 4.0;
  double minMeasurementSigmaXY = 0.003;   // m
  double minMeasurementSigmaYaw = 0.002;  // rad
  // Directions the scan does not constrain (eigenvalues of the information below this, in 1/m^2
  // or 1/rad^2 after scaling) get this variance instead: the fusion then leaves them alone.
  double degenerateVariance = 100.0;

  // ---- fusion
  // Mahalanobis gate on the innovation (3 dof): 16.27 = chi-square 99.9 %.
  double gateChi2 = 16.27;
  // After this many consecutive gated-out matches that explain the scan well (matched fraction
  // >= reacquireMatchedFraction), the covariance is inflated so the filter can re-acquire
  // (e.g. after unmodelled slip). 0 disables.
  int reacquireAfterRejections = 5;
  double reacquireMatchedFraction = 0.7;

  // ---- initial state (until reset()): the map's dock pose with these sigmas
  double initialSigmaXY = 0.05;   // m
  double initialSigmaYaw = 0.02;  // rad
};

struct LocalizationUpdate {
  bool accepted = false;       // the scan match was fused
  double matchedFraction = 0;  // share of usable beams explained by the map
  double mahalanobis = 0;      // innovation distance of the match (sqrt of the chi-square)
  std::string reason;          // why rejected ("" when accepted)
  // Diagnostics.
  Pose2D measured;        // the matcher's X_Map_Base (valid when a fit was made)
  int usableBeams = 0;    // finite returns within [rangeMin, rangeMax] used by the matcher
  int skippedBeams = 0;   // NaN, negative, out-of-range or +inf beams
  int clutterPoints = 0;  // returns inside known clutter (canopy)
  int iterations = 0;     // Gauss-Newton iterations
  double seconds = 0;     // wall time of correct()
};

class Localizer {
 public:
  // X_Base_Laser: the scanner's pose on the platform (3-D; its yaw/x/y matter). Throws
  // fiore::Error(kInvalidArgument) for bad options (non-finite, non-positive sigmas, resolution
  // out of range, ...), a non-finite laser pose, or a map without visible polygons.
  Localizer(const worlds::FloorMap& map, const Pose& X_Base_Laser,
            const LocalizerOptions& options = {});
  ~Localizer();
  Localizer(Localizer&&) noexcept;
  Localizer& operator=(Localizer&&) noexcept;
  Localizer(const Localizer&) = delete;
  Localizer& operator=(const Localizer&) = delete;

  // Sets the estimate. Throws kInvalidArgument (state unchanged) for a non-finite pose or a
  // covariance that is not symmetric positive definite. Does not touch the odometry latch.
  void reset(const Pose2D& X_MapBase, const Eigen::Matrix3d& covariance);

  // Odometry increments since the last call (the first call only latches). The increment
  // inv(X_Odom_Base_prev) * X_Odom_Base is composed in the body frame. Throws kInvalidArgument
  // (state unchanged) for a non-finite odometry pose.
  void predict(const Odometry& odom);

  // Matches the scan against the map from the current estimate and fuses it when it is good
  // and passes the gate. Never throws for bad scan content: an empty scan, inconsistent angles /
  // sizes, too few usable returns, a poor match or a gated innovation come back as
  // accepted = false with a reason, and the state is unchanged.
  LocalizationUpdate correct(const LaserScan& scan);

  Pose2D estimate() const;             // base_link in map
  Eigen::Matrix3d covariance() const;  // x, y, yaw
  Pose2D mapToOdom() const;            // X_Map_Odom (REP-105), from the last predict()'s odometry
  // Scan points (map frame) of the last correction that the map does not explain and that are
  // not known clutter: the mission uses them to detect an obstacle dropped in an aisle. Filled
  // by every correction that got as far as a fit (accepted or not), else cleared.
  const std::vector<Vec2>& unexplainedPoints() const;

  const LocalizerOptions& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// ---- SE(2) helpers (exposed for the mission and for tests)
// a (+) b: b expressed in a's frame composed onto a; the yaw is wrapped to (-pi, pi].
Pose2D compose(const Pose2D& a, const Pose2D& b);
Pose2D inverse(const Pose2D& a);
// inv(a) * b
Pose2D between(const Pose2D& a, const Pose2D& b);
double wrapAngle(double a);  // to (-pi, pi]

}  // namespace fiore::coordinator
