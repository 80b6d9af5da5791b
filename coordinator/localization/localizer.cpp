#include "coordinator/localization/localizer.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include "coordinator/localization/motion_model.hpp"
#include "coordinator/localization/scan_matcher.hpp"
#include "core/error.hpp"

namespace fiore::coordinator {

double wrapAngle(double a) {
  double r = std::remainder(a, 2.0 * M_PI);
  if (r <= -M_PI) r += 2.0 * M_PI;
  return r;
}

Pose2D compose(const Pose2D& a, const Pose2D& b) {
  return motionModel(a, b);
}

Pose2D inverse(const Pose2D& a) {
  const double c = std::cos(a.yaw), s = std::sin(a.yaw);
  return {-(c * a.x + s * a.y), s * a.x - c * a.y, wrapAngle(-a.yaw)};
}

Pose2D between(const Pose2D& a, const Pose2D& b) {
  return compose(inverse(a), b);
}

namespace {

const char* kWho = "Localizer";

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

bool finite(const Pose2D& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.yaw);
}

void validate(const LocalizerOptions& o) {
  auto need = [](bool ok, const char* field, const std::string& why) {
    if (!ok) throw Error(ErrorCode::kInvalidArgument, kWho, field, why);
  };
  auto nonneg = [&](double v, const char* field) {
    need(std::isfinite(v) && v >= 0, field, "must be finite and >= 0, got " + num(v));
  };
  auto pos = [&](double v, const char* field) {
    need(std::isfinite(v) && v > 0, field, "must be finite and > 0, got " + num(v));
  };
  nonneg(o.translationSigmaPerMetre, "translationSigmaPerMetre");
  nonneg(o.translationSigmaPerRadian, "translationSigmaPerRadian");
  nonneg(o.yawSigmaPerMetre, "yawSigmaPerMetre");
  nonneg(o.yawSigmaPerRadian, "yawSigmaPerRadian");
  pos(o.rangeSigma, "rangeSigma");
  nonneg(o.clutterMargin, "clutterMargin");
  nonneg(o.minTopClearance, "minTopClearance");
  for (const auto& [kind, h] : o.kindTopHeights)
    need(std::isfinite(h), "kindTopHeights", "height of '" + kind + "' is not finite");
  need(std::isfinite(o.fieldResolution) && o.fieldResolution >= 0.005 && o.fieldResolution <= 0.2,
       "fieldResolution", "must be in [0.005, 0.2] m, got " + num(o.fieldResolution));
  nonneg(o.fieldMargin, "fieldMargin");
  pos(o.maxFieldDistance, "maxFieldDistance");
  need(o.maxFieldDistance >= 2 * o.fieldResolution, "maxFieldDistance",
       "must be at least two field cells");
  need(o.beamStride >= 1, "beamStride", "must be >= 1, got " + std::to_string(o.beamStride));
  need(o.maxIterations >= 1 && o.maxIterations <= 1000, "maxIterations",
       "must be in [1, 1000], got " + std::to_string(o.maxIterations));
  pos(o.robustScale, "robustScale");
  pos(o.outlierDistance, "outlierDistance");
  need(
      std::isfinite(o.minMatchedFraction) && o.minMatchedFraction >= 0 && o.minMatchedFraction <= 1,
      "minMatchedFraction", "must be in [0, 1], got " + num(o.minMatchedFraction));
  need(o.minUnexplainedRun >= 1, "minUnexplainedRun", "must be >= 1");
  pos(o.unexplainedLinkDistance, "unexplainedLinkDistance");
  need(o.minPoints >= 3, "minPoints", "must be >= 3, got " + std::to_string(o.minPoints));
  need(std::isfinite(o.measurementInflation) && o.measurementInflation >= 1, "measurementInflation",
       "must be >= 1, got " + num(o.measurementInflation));
  nonneg(o.minMeasurementSigmaXY, "minMeasurementSigmaXY");
  nonneg(o.minMeasurementSigmaYaw, "minMeasurementSigmaYaw");
  pos(o.degenerateVariance, "degenerateVariance");
  pos(o.gateChi2, "gateChi2");
  need(o.reacquireAfterRejections >= 0, "reacquireAfterRejections", "must be >= 0");
  need(std::isfinite(o.reacquireMatchedFraction) && o.reacquireMatchedFraction >= 0 &&
           o.reacquireMatchedFraction <= 1,
       "reacquireMatchedFraction", "must be in [0, 1]");
  pos(o.initialSigmaXY, "initialSigmaXY");
  pos(o.initialSigmaYaw, "initialSigmaYaw");
}

bool contains(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

}  // namespace

struct Localizer::Impl {
  LocalizerOptions opt;
  Pose X_Base_Laser;
  LikelihoodField field;
  Pose2D x;
  Eigen::Matrix3d P;
  bool latched = false;
  Pose2D lastOdom;
  std::vector<Vec2> unexplained;
  int rejectedInARow = 0;
};

Localizer::Localizer(const worlds::FloorMap& map, const Pose& X_Base_Laser,
                     const LocalizerOptions& options)
    : impl_(std::make_unique<Impl>()) {
  validate(options);
  if (!allFinite(X_Base_Laser))
    throw Error(ErrorCode::kInvalidArgument, kWho, "X_Base_Laser", "non-finite laser pose");
  auto& I = *impl_;
  I.opt = options;
  I.X_Base_Laser = X_Base_Laser;
  std::vector<std::vector<Vec2>> visible, clutter;
  Vec2 lo = map.boundsMin, hi = map.boundsMax;
  bool anyFinite = lo.allFinite() && hi.allFinite();
  const double scanZ = X_Base_Laser.translation().z();
  for (const auto& poly : map.obstacles) {
    bool vis = contains(options.visibleKinds, poly.kind);
    if (const auto h = options.kindTopHeights.find(poly.kind); h != options.kindTopHeights.end())
      vis = vis && h->second >= scanZ + options.minTopClearance;
    const bool clu = contains(options.clutterKinds, poly.kind);
    if (!vis && !clu) continue;
    bool ok = poly.vertices.size() >= 3;
    for (const auto& v : poly.vertices)
      ok = ok && v.allFinite();
    if (!ok)
      throw Error(ErrorCode::kInvalidArgument, kWho, "map polygon '" + poly.name + "'",
                  "needs at least 3 finite vertices");
    (vis ? visible : clutter).push_back(poly.vertices);
    if (vis)
      for (const auto& v : poly.vertices) {
        lo = anyFinite ? lo.cwiseMin(v) : v;
        hi = anyFinite ? hi.cwiseMax(v) : v;
        anyFinite = true;
      }
  }
  if (visible.empty())
    throw Error(ErrorCode::kInvalidArgument, kWho, "map",
                "no obstacle polygon of a visible kind (LocalizerOptions::visibleKinds, above "
                "the scan plane per kindTopHeights): nothing to match a scan against");
  const Vec2 m = Vec2::Constant(options.fieldMargin + options.fieldResolution);
  I.field = LikelihoodField(visible, clutter, lo - m, hi + m, options.fieldResolution,
                            options.maxFieldDistance, options.clutterMargin, map.boundsMin,
                            map.boundsMax);
  const Eigen::Vector3d t = map.X_MapDock.translation();
  const Eigen::Matrix3d R = map.X_MapDock.linear();
  I.x = {t.x(), t.y(), std::atan2(R(1, 0), R(0, 0))};
  if (!finite(I.x)) I.x = {};
  I.P = Eigen::Vector3d(options.initialSigmaXY * options.initialSigmaXY,
                        options.initialSigmaXY * options.initialSigmaXY,
                        options.initialSigmaYaw * options.initialSigmaYaw)
            .asDiagonal();
}

Localizer::~Localizer() = default;
Localizer::Localizer(Localizer&&) noexcept = default;
Localizer& Localizer::operator=(Localizer&&) noexcept = default;

void Localizer::reset(const Pose2D& X_MapBase, const Eigen::Matrix3d& covariance) {
  if (!finite(X_MapBase))
    throw Error(ErrorCode::kInvalidArgument, kWho, "reset pose", "non-finite pose");
  if (!covariance.allFinite() || (covariance - covariance.transpose()).cwiseAbs().maxCoeff() >
                                     1e-9 * std::max(1.0, covariance.cwiseAbs().maxCoeff()))
    throw Error(ErrorCode::kInvalidArgument, kWho, "reset covariance",
                "must be finite and symmetric");
  Eigen::LLT<Eigen::Matrix3d> llt(covariance);
  if (llt.info() != Eigen::Success)
    throw Error(ErrorCode::kInvalidArgument, kWho, "reset covariance", "must be positive definite");
  impl_->x = {X_MapBase.x, X_MapBase.y, wrapAngle(X_MapBase.yaw)};
  impl_->P = covariance;
  impl_->rejectedInARow = 0;
}

void Localizer::predict(const Odometry& odom) {
  auto& I = *impl_;
  if (!finite(odom.pose))
    throw Error(ErrorCode::kInvalidArgument, kWho, "odometry",
                "non-finite odometry pose (" + num(odom.pose.x) + ", " + num(odom.pose.y) + ", " +
                    num(odom.pose.yaw) + ")");
  if (!I.latched) {
    I.latched = true;
    I.lastOdom = odom.pose;
    return;
  }
  const Pose2D u = between(I.lastOdom, odom.pose);
  Eigen::Matrix3d F, G;
  I.x = motionModel(I.x, u, &F, &G);
  I.P = F * I.P * F.transpose() + G * incrementNoise(u, I.opt) * G.transpose();
  I.P = 0.5 * (I.P + I.P.transpose()).eval();
  I.lastOdom = odom.pose;
}

namespace {

// Points (map frame, at pose x) neither within outlierDistance of visible geometry nor in
// clutter, kept when they form runs of >= minUnexplainedRun neighbouring beams.
void unexplainedAt(const LikelihoodField& field, const LocalizerOptions& o,
                   const std::vector<Vec2>& pts, const std::vector<std::size_t>& beams,
                   const Pose2D& x, std::vector<Vec2>& out) {
  out.clear();
  const double c = std::cos(x.yaw), s = std::sin(x.yaw);
  std::vector<Vec2> run;
  std::size_t lastBeam = 0;
  auto flush = [&] {
    if (static_cast<int>(run.size()) >= o.minUnexplainedRun)
      out.insert(out.end(), run.begin(), run.end());
    run.clear();
  };
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Vec2& p = pts[i];
    const Vec2 q(x.x + c * p.x() - s * p.y(), x.y + s * p.x() + c * p.y());
    if (std::abs(field.distance(q)) <= o.outlierDistance || field.isClutter(q)) {
      flush();
      continue;
    }
    const bool linked = !run.empty() &&
                        beams[i] - lastBeam <= static_cast<std::size_t>(o.beamStride) &&
                        (q - run.back()).norm() <= o.unexplainedLinkDistance;
    if (!linked) flush();
    run.push_back(q);
    lastBeam = beams[i];
  }
  flush();
}

}  // namespace

LocalizationUpdate Localizer::correct(const LaserScan& scan) {
  const auto t0 = std::chrono::steady_clock::now();
  auto& I = *impl_;
  const auto& o = I.opt;
  LocalizationUpdate u;
  auto done = [&](std::string reason) {
    u.reason = std::move(reason);
    u.accepted = u.reason.empty();
    u.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return u;
  };
  I.unexplained.clear();
  const std::size_t n = scan.ranges.size();
  if (n == 0) return done("empty scan: no ranges");
  if (!std::isfinite(scan.angleMin) || !std::isfinite(scan.angleMax) ||
      !std::isfinite(scan.angleIncrement))
    return done("scan angles are not finite");
  if (n > 1) {
    if (scan.angleIncrement == 0)
      return done("scan angleIncrement is 0 with " + std::to_string(n) + " ranges");
    const double beams = (scan.angleMax - scan.angleMin) / scan.angleIncrement + 1.0;
    if (std::abs(beams - static_cast<double>(n)) > 0.5 + 1e-6 * n)
      return done("scan has " + std::to_string(n) + " ranges but its angles [" +
                  num(scan.angleMin) + ", " + num(scan.angleMax) + "] step " +
                  num(scan.angleIncrement) + " give " + num(beams) + " beams");
  }
  if (!std::isfinite(scan.rangeMin) || scan.rangeMin < 0 || !(scan.rangeMax > scan.rangeMin))
    return done("scan range limits [" + num(scan.rangeMin) + ", " + num(scan.rangeMax) +
                "] are invalid");

  std::vector<Vec2> pts;
  std::vector<std::size_t> beams;  // beam index of each point
  pts.reserve(n / static_cast<std::size_t>(o.beamStride) + 1);
  beams.reserve(pts.capacity());
  int nan = 0;
  for (std::size_t k = 0; k < n; k += static_cast<std::size_t>(o.beamStride)) {
    const double r = scan.ranges[k];
    if (std::isnan(r)) ++nan;
    if (!std::isfinite(r) || r < scan.rangeMin || r > scan.rangeMax || r <= 0) {
      ++u.skippedBeams;
      continue;
    }
    const double a = scan.angleMin + static_cast<double>(k) * scan.angleIncrement;
    const Vec3 pb = I.X_Base_Laser * Vec3(r * std::cos(a), r * std::sin(a), 0.0);
    pts.emplace_back(pb.x(), pb.y());
    beams.push_back(k);
  }
  u.usableBeams = static_cast<int>(pts.size());
  if (u.usableBeams < o.minPoints)
    return done("only " + std::to_string(u.usableBeams) + " usable returns (" +
                std::to_string(nan) + " NaN), need " + std::to_string(o.minPoints));

  MatchOptions mo;
  mo.maxIterations = o.maxIterations;
  mo.robustScale = o.robustScale;
  const double sp = std::sqrt(std::max(I.P(0, 0), I.P(1, 1)));
  mo.initialScale = std::clamp(3.0 * sp, o.robustScale, 0.5 * o.maxFieldDistance);
  mo.outlierDistance = o.outlierDistance;
  mo.pointSigma = o.rangeSigma;
  mo.inflation = o.measurementInflation;
  mo.minSigmaXY = o.minMeasurementSigmaXY;
  mo.minSigmaYaw = o.minMeasurementSigmaYaw;
  mo.degenerateVariance = o.degenerateVariance;
  const MatchResult m =
      matchScan(I.field, pts, Vec2(I.X_Base_Laser.translation().head<2>()), I.x, mo);
  u.iterations = m.iterations;
  u.measured = m.pose;
  u.clutterPoints = m.clutter;
  u.matchedFraction = static_cast<double>(m.matched) / static_cast<double>(pts.size());
  unexplainedAt(I.field, o, pts, beams, m.pose, I.unexplained);
  if (!finite(m.pose) || !m.covariance.allFinite()) return done("scan match diverged");
  if (u.matchedFraction < o.minMatchedFraction)
    return done("only " + num(100 * u.matchedFraction) + " % of " + std::to_string(u.usableBeams) +
                " returns match the map (need " + num(100 * o.minMatchedFraction) + " %)");

  const Eigen::Vector3d nu(m.pose.x - I.x.x, m.pose.y - I.x.y, wrapAngle(m.pose.yaw - I.x.yaw));
  const Eigen::Matrix3d S = I.P + m.covariance;
  const Eigen::LDLT<Eigen::Matrix3d> Sl(S);
  const double d2 = nu.dot(Sl.solve(nu));
  u.mahalanobis = std::sqrt(std::max(0.0, d2));
  if (!(d2 <= o.gateChi2)) {
    ++I.rejectedInARow;
    std::string why = "innovation (" + num(nu.x()) + " m, " + num(nu.y()) + " m, " + num(nu.z()) +
                      " rad) is " + num(u.mahalanobis) + " sigma, beyond the gate " +
                      num(std::sqrt(o.gateChi2));
    if (o.reacquireAfterRejections > 0 && I.rejectedInARow >= o.reacquireAfterRejections &&
        u.matchedFraction >= o.reacquireMatchedFraction) {
      // The map explains the scan well at the fitted pose: trust it enough to re-acquire.
      I.P += nu.cwiseAbs2().asDiagonal();
      I.rejectedInARow = 0;
      why += "; covariance inflated to re-acquire";
    }
    return done(why);
  }
  I.rejectedInARow = 0;
  const Eigen::Matrix3d K = Sl.solve(I.P).transpose();  // P S^-1 (both symmetric)
  const Eigen::Vector3d dx = K * nu;
  I.x = {I.x.x + dx.x(), I.x.y + dx.y(), wrapAngle(I.x.yaw + dx.z())};
  const Eigen::Matrix3d IK = Eigen::Matrix3d::Identity() - K;
  I.P = IK * I.P * IK.transpose() + K * m.covariance * K.transpose();  // Joseph form
  I.P = 0.5 * (I.P + I.P.transpose()).eval();
  unexplainedAt(I.field, o, pts, beams, I.x,
                I.unexplained);  // what the map does not explain at the fused estimate
  return done("");
}

Pose2D Localizer::estimate() const {
  return impl_->x;
}
Eigen::Matrix3d Localizer::covariance() const {
  return impl_->P;
}
Pose2D Localizer::mapToOdom() const {
  if (!impl_->latched) return impl_->x;
  return compose(impl_->x, inverse(impl_->lastOdom));
}
const std::vector<Vec2>& Localizer::unexplainedPoints() const {
  return impl_->unexplained;
}
const LocalizerOptions& Localizer::options() const {
  return impl_->opt;
}

}  // namespace fiore::coordinator
