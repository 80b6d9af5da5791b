#pragma once
// Scan matching against the floor map (internal to coordinator/localization; exposed for tests
// and the bench). A likelihood field holds, on a regular grid, the distance from each cell
// centre to the nearest edge of the visible map polygons (clamped at maxDistance), plus a mask
// of the known-clutter polygons. The matcher fits the pose X_Map_Base that brings the scan
// points (base frame) onto the edges: Gauss-Newton / Levenberg-Marquardt on
// sum rho(d(X p_i)) with a Cauchy loss rho, and returns the pose with its covariance from the
// Hessian (eigen-directions the points do not constrain get a large variance).

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/geometry.hpp"
#include "core/robot_interface.hpp"

namespace fiore::coordinator {

class LikelihoodField {
 public:
  LikelihoodField() = default;
  // polygons: closed (last vertex != first) vertex lists of visible geometry; clutter: polygons
  // whose interior (grown by clutterMargin) is known clutter. The field covers [lo, hi].
  // [freeLo, freeHi] is the region the scanner can be in (the walls' inner faces): outside it
  // everything counts as solid, so the outer faces of the walls are no edges (a scan shifted by
  // one wall thickness would fit them as well as the inner faces). Pass freeHi <= freeLo to
  // use every edge. Throws fiore::Error(kInvalidArgument) for a resolution <= 0, an empty or
  // huge grid (> 64 M cells), or no visible edge.
  LikelihoodField(const std::vector<std::vector<Vec2>>& polygons,
                  const std::vector<std::vector<Vec2>>& clutter, const Vec2& lo, const Vec2& hi,
                  double resolution, double maxDistance, double clutterMargin,
                  const Vec2& freeLo = Vec2::Zero(), const Vec2& freeHi = Vec2::Zero());

  // Distance (bilinear in the grid) to the nearest visible edge, clamped at maxDistance; the
  // gradient when grad != nullptr (zero outside the grid, where the distance is maxDistance).
  double distance(const Vec2& p, Vec2* grad = nullptr) const;
  bool isClutter(const Vec2& p) const;  // nearest cell in the clutter mask
  double maxDistance() const { return maxDistance_; }
  double resolution() const { return resolution_; }
  int width() const { return nx_; }
  int height() const { return ny_; }

 private:
  Vec2 origin_ = Vec2::Zero();  // centre of cell (0, 0)
  double resolution_ = 0.02, maxDistance_ = 0.5;
  int nx_ = 0, ny_ = 0;
  std::vector<float> dist_;
  std::vector<std::uint8_t> clutter_;
};

struct MatchOptions {
  int maxIterations = 15;
  double robustScale = 0.05;      // m, final Cauchy scale
  double initialScale = 0.05;     // m, first-iteration scale (annealed down to robustScale)
  double outlierDistance = 0.15;  // m
  double pointSigma = 0.01;       // m, sigma of one point-to-edge distance
  double inflation = 4.0;         // covariance multiplier
  double minSigmaXY = 0.003, minSigmaYaw = 0.002;
  double degenerateVariance = 100.0;
};

struct MatchResult {
  Pose2D pose;                                           // fitted X_Map_Base
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // x, y, yaw
  int iterations = 0;
  int points = 0;                 // points given
  int matched = 0;                // within outlierDistance after the fit
  int clutter = 0;                // not matched, in the clutter mask
  std::vector<Vec2> unexplained;  // map frame: neither matched nor clutter
  bool converged = false;
};

// Points in the base frame, seen from sensorBase (the scanner's position in the base frame);
// the fit starts from `initial`. A point that would lie on a face turned away from the scanner
// (the far side of a tub or wall, which no beam can reach) is treated as an outlier: without
// that, a pose shifted by a tub's width fits as well as the true one.
MatchResult matchScan(const LikelihoodField& field, const std::vector<Vec2>& pointsBase,
                      const Vec2& sensorBase, const Pose2D& initial, const MatchOptions& options);

}  // namespace fiore::coordinator
