#include "coordinator/localization/scan_matcher.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/error.hpp"

namespace fiore::coordinator {
namespace {

double segmentDistance(const Vec2& p, const Vec2& a, const Vec2& b) {
  const Vec2 ab = b - a;
  const double l2 = ab.squaredNorm();
  double t = l2 > 0 ? (p - a).dot(ab) / l2 : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  return (p - (a + t * ab)).norm();
}

bool insidePolygon(const Vec2& p, const std::vector<Vec2>& v) {
  bool in = false;
  for (std::size_t i = 0, j = v.size() - 1; i < v.size(); j = i++) {
    if ((v[i].y() > p.y()) != (v[j].y() > p.y()) &&
        p.x() < (v[j].x() - v[i].x()) * (p.y() - v[i].y()) / (v[j].y() - v[i].y()) + v[i].x())
      in = !in;
  }
  return in;
}

// Liang-Barsky: clips segment [a, b] to the box [lo, hi]; false when nothing is left.
bool clipToBox(Vec2& a, Vec2& b, const Vec2& lo, const Vec2& hi) {
  double t0 = 0, t1 = 1;
  const Vec2 d = b - a;
  for (int k = 0; k < 2; ++k) {
    const double p[2] = {-d(k), d(k)}, q[2] = {a(k) - lo(k), hi(k) - a(k)};
    for (int s = 0; s < 2; ++s) {
      if (p[s] == 0) {
        if (q[s] < 0) return false;
        continue;
      }
      const double t = q[s] / p[s];
      if (p[s] < 0)
        t0 = std::max(t0, t);
      else
        t1 = std::min(t1, t);
    }
  }
  if (t0 > t1) return false;
  const Vec2 a0 = a;
  a = a0 + t0 * d;
  b = a0 + t1 * d;
  return (b - a).squaredNorm() > 1e-18;
}

}  // namespace

LikelihoodField::LikelihoodField(const std::vector<std::vector<Vec2>>& polygons,
                                 const std::vector<std::vector<Vec2>>& clutter, const Vec2& lo,
                                 const Vec2& hi, double resolution, double maxDistance,
                                 double clutterMargin, const Vec2& freeLo, const Vec2& freeHi)
    : origin_(lo), resolution_(resolution), maxDistance_(maxDistance) {
  const bool bounded = freeLo.allFinite() && freeHi.allFinite() && freeHi.x() > freeLo.x() &&
                       freeHi.y() > freeLo.y();
  const Vec2 tol = Vec2::Constant(1e-6);
  if (!(resolution > 0) || !(maxDistance > 0) || !lo.allFinite() || !hi.allFinite() ||
      !(hi.x() > lo.x()) || !(hi.y() > lo.y()))
    throw Error(ErrorCode::kInvalidArgument, "LikelihoodField", "resolution / bounds",
                "need a positive resolution and maximum distance and bounds with hi > lo");
  const double cellsX = std::ceil((hi.x() - lo.x()) / resolution) + 1;
  const double cellsY = std::ceil((hi.y() - lo.y()) / resolution) + 1;
  if (cellsX * cellsY > 64e6)
    throw Error(ErrorCode::kInvalidArgument, "LikelihoodField", "grid",
                "the field would have " + std::to_string(cellsX * cellsY) +
                    " cells (> 64 M): raise the resolution");
  nx_ = static_cast<int>(cellsX);
  ny_ = static_cast<int>(cellsY);
  const std::size_t n = static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_);
  dist_.assign(n, static_cast<float>(maxDistance));
  clutter_.assign(n, 0);
  std::vector<std::uint8_t> inside(n, 0);

  auto cellRange = [&](double a0, double a1, double o, int count, int& i0, int& i1) {
    i0 = std::max(0, static_cast<int>(std::floor((a0 - o) / resolution)));
    i1 = std::min(count - 1, static_cast<int>(std::ceil((a1 - o) / resolution)));
  };
  auto centre = [&](int i, int j) {
    return Vec2(origin_.x() + i * resolution_, origin_.y() + j * resolution_);
  };
  int edges = 0;
  for (const auto& poly : polygons) {
    if (poly.size() < 2) continue;
    Vec2 bmin = poly[0], bmax = poly[0];
    for (const auto& v : poly) {
      bmin = bmin.cwiseMin(v);
      bmax = bmax.cwiseMax(v);
    }
    if (poly.size() >= 3) {  // interior for the sign
      int i0, i1, j0, j1;
      cellRange(bmin.x(), bmax.x(), origin_.x(), nx_, i0, i1);
      cellRange(bmin.y(), bmax.y(), origin_.y(), ny_, j0, j1);
      for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i)
          if (insidePolygon(centre(i, j), poly)) inside[static_cast<std::size_t>(j) * nx_ + i] = 1;
    }
    const std::size_t m = poly.size() >= 3 ? poly.size() : 1;
    for (std::size_t e = 0; e < m; ++e) {
      Vec2 a = poly[e];
      Vec2 b = poly[(e + 1) % poly.size()];
      if (bounded && !clipToBox(a, b, freeLo - tol, freeHi + tol)) continue;
      ++edges;
      int i0, i1, j0, j1;
      cellRange(std::min(a.x(), b.x()) - maxDistance, std::max(a.x(), b.x()) + maxDistance,
                origin_.x(), nx_, i0, i1);
      cellRange(std::min(a.y(), b.y()) - maxDistance, std::max(a.y(), b.y()) + maxDistance,
                origin_.y(), ny_, j0, j1);
      for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i) {
          float& d = dist_[static_cast<std::size_t>(j) * nx_ + i];
          d = std::min(d, static_cast<float>(segmentDistance(centre(i, j), a, b)));
        }
    }
  }
  if (edges == 0)
    throw Error(ErrorCode::kInvalidArgument, "LikelihoodField", "polygons",
                "no visible polygon with at least 2 vertices to match against");
  if (bounded)
    for (int j = 0; j < ny_; ++j)
      for (int i = 0; i < nx_; ++i) {
        const Vec2 c = centre(i, j);
        if (c.x() < freeLo.x() || c.y() < freeLo.y() || c.x() > freeHi.x() || c.y() > freeHi.y())
          inside[static_cast<std::size_t>(j) * nx_ + i] = 1;
      }
  for (std::size_t k = 0; k < n; ++k)
    if (inside[k]) dist_[k] = -dist_[k];

  for (const auto& poly : clutter) {
    if (poly.size() < 3) continue;
    Vec2 bmin = poly[0], bmax = poly[0];
    for (const auto& v : poly) {
      bmin = bmin.cwiseMin(v);
      bmax = bmax.cwiseMax(v);
    }
    int i0, i1, j0, j1;
    cellRange(bmin.x() - clutterMargin, bmax.x() + clutterMargin, origin_.x(), nx_, i0, i1);
    cellRange(bmin.y() - clutterMargin, bmax.y() + clutterMargin, origin_.y(), ny_, j0, j1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        const Vec2 c = centre(i, j);
        bool hit = insidePolygon(c, poly);
        for (std::size_t e = 0; !hit && e < poly.size(); ++e)
          hit = segmentDistance(c, poly[e], poly[(e + 1) % poly.size()]) <= clutterMargin;
        if (hit) clutter_[static_cast<std::size_t>(j) * nx_ + i] = 1;
      }
  }
}

double LikelihoodField::distance(const Vec2& p, Vec2* grad) const {
  const double u = (p.x() - origin_.x()) / resolution_, v = (p.y() - origin_.y()) / resolution_;
  if (!(u >= 0) || !(v >= 0) || u >= nx_ - 1 || v >= ny_ - 1) {
    if (grad) grad->setZero();
    return maxDistance_;
  }
  const int i = static_cast<int>(u), j = static_cast<int>(v);
  const double fu = u - i, fv = v - j;
  const std::size_t k = static_cast<std::size_t>(j) * nx_ + i;
  const double d00 = dist_[k], d10 = dist_[k + 1], d01 = dist_[k + nx_], d11 = dist_[k + nx_ + 1];
  if (grad) {
    grad->x() = ((d10 - d00) * (1 - fv) + (d11 - d01) * fv) / resolution_;
    grad->y() = ((d01 - d00) * (1 - fu) + (d11 - d10) * fu) / resolution_;
  }
  return (d00 * (1 - fu) + d10 * fu) * (1 - fv) + (d01 * (1 - fu) + d11 * fu) * fv;
}

bool LikelihoodField::isClutter(const Vec2& p) const {
  const long i = std::lround((p.x() - origin_.x()) / resolution_);
  const long j = std::lround((p.y() - origin_.y()) / resolution_);
  if (!(i >= 0 && j >= 0 && i < nx_ && j < ny_)) return false;
  return clutter_[static_cast<std::size_t>(j) * nx_ + static_cast<std::size_t>(i)] != 0;
}

namespace {

struct Accum {
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  double cost = 0;
  int used = 0;
};

// Cauchy loss rho(r) = s^2/2 log(1 + (r/s)^2), IRLS weight 1 / (1 + (r/s)^2). Points beyond the
// field's reach and clutter points far from the map carry nothing.
Accum accumulate(const LikelihoodField& field, const std::vector<Vec2>& pts, const Vec2& sensor,
                 const Pose2D& x, double scale, double outlier, bool withDerivatives) {
  Accum A;
  const double c = std::cos(x.yaw), s = std::sin(x.yaw);
  const double far = 0.999 * field.maxDistance();
  const double backCost = 0.5 * scale * scale * std::log1p(outlier * outlier / (scale * scale));
  for (const auto& p : pts) {
    const Vec2 q(x.x + c * p.x() - s * p.y(), x.y + s * p.x() + c * p.y());
    Vec2 gr;
    const double d = field.distance(q, &gr);
    // The field's gradient is the outward normal of the nearest face; a beam reaching that
    // face travels against it. Along it: the far side of a solid.
    const Vec2 beam = p - sensor;
    const double along =
        gr.x() * (c * beam.x() - s * beam.y()) + gr.y() * (s * beam.x() + c * beam.y());
    if (along > 0.3 * beam.norm() * gr.norm() && std::abs(d) < far) {
      A.cost += backCost;
      continue;
    }
    // Points out of reach or in clutter cost a constant, so costs at two poses compare.
    if (std::abs(d) >= far) {
      A.cost += 0.5 * scale * scale * std::log1p(far * far / (scale * scale));
      continue;
    }
    if (std::abs(d) > outlier && field.isClutter(q)) {
      A.cost += backCost;
      continue;
    }
    const double z = d / scale;
    A.cost += 0.5 * scale * scale * std::log1p(z * z);
    ++A.used;
    if (!withDerivatives) continue;
    const double w = 1.0 / (1.0 + z * z);
    const Eigen::Vector3d J(gr.x(), gr.y(),
                            gr.x() * (-s * p.x() - c * p.y()) + gr.y() * (c * p.x() - s * p.y()));
    A.H.noalias() += w * J * J.transpose();
    A.g.noalias() += w * d * J;
  }
  return A;
}

}  // namespace

MatchResult matchScan(const LikelihoodField& field, const std::vector<Vec2>& pts,
                      const Vec2& sensor, const Pose2D& initial, const MatchOptions& o) {
  MatchResult r;
  r.points = static_cast<int>(pts.size());
  Pose2D x = initial;
  double lambda = 1e-3;
  const double s0 = std::max(o.initialScale, o.robustScale);
  for (int it = 0; it < o.maxIterations; ++it) {
    const double scale = std::max(o.robustScale, s0 * std::pow(0.5, it));
    const Accum A = accumulate(field, pts, sensor, x, scale, o.outlierDistance, true);
    r.iterations = it + 1;
    if (A.used < 3) break;
    bool stepped = false, small = false;
    for (int tries = 0; tries < 8; ++tries) {
      Eigen::Matrix3d M = A.H;
      const double tik = 1e-9 * std::max(1.0, A.H.diagonal().maxCoeff());
      for (int k = 0; k < 3; ++k)
        M(k, k) += lambda * A.H(k, k) + tik;
      const Eigen::Vector3d d = M.ldlt().solve(-A.g);
      if (!d.allFinite()) break;
      const Pose2D xn{x.x + d.x(), x.y + d.y(), x.yaw + d.z()};
      const Accum B = accumulate(field, pts, sensor, xn, scale, o.outlierDistance, false);
      if (B.cost <= A.cost) {
        x = xn;
        lambda = std::max(1e-7, lambda * 0.3);
        stepped = true;
        small = d.head<2>().norm() < 1e-5 && std::abs(d.z()) < 1e-5;
        break;
      }
      lambda *= 8;
    }
    if ((!stepped || small) && scale <= o.robustScale * 1.0000001) {
      r.converged = true;
      break;
    }
  }
  x.yaw = std::remainder(x.yaw, 2.0 * M_PI);
  r.pose = x;

  // Covariance from the Hessian at the fit: info = H / sigma^2; directions with too little
  // information get degenerateVariance.
  const Accum A = accumulate(field, pts, sensor, x, o.robustScale, o.outlierDistance, true);
  const Eigen::Matrix3d info = A.H / (o.pointSigma * o.pointSigma);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(info);
  Eigen::Vector3d var;
  for (int k = 0; k < 3; ++k) {
    const double l = es.eigenvalues()(k);
    var(k) = l > 1.0 / o.degenerateVariance ? 1.0 / l : o.degenerateVariance;
  }
  r.covariance = o.inflation * es.eigenvectors() * var.asDiagonal() * es.eigenvectors().transpose();
  r.covariance(0, 0) += o.minSigmaXY * o.minSigmaXY;
  r.covariance(1, 1) += o.minSigmaXY * o.minSigmaXY;
  r.covariance(2, 2) += o.minSigmaYaw * o.minSigmaYaw;
  r.covariance = 0.5 * (r.covariance + r.covariance.transpose()).eval();

  const double c = std::cos(x.yaw), s = std::sin(x.yaw);
  for (const auto& p : pts) {
    const Vec2 q(x.x + c * p.x() - s * p.y(), x.y + s * p.x() + c * p.y());
    if (std::abs(field.distance(q)) <= o.outlierDistance)
      ++r.matched;
    else if (field.isClutter(q))
      ++r.clutter;
    else
      r.unexplained.push_back(q);
  }
  return r;
}

}  // namespace fiore::coordinator
