#include "planner/arm/blended_timing.hpp"

#include <algorithm>
#include <cmath>

#include "core/error.hpp"

namespace fiore::planner {
namespace {

const char* kSrc = "planner/arm/blended_timing";

// One rest-to-rest piece: waypoints q[0..N], nominal times t[k], blend durations tb[k], segment
// velocities v[k] (v[0] = v[N+1] = 0).
struct Piece {
  std::vector<Eigen::VectorXd> q, v;
  std::vector<double> t, tb;
  double start() const { return t.front() - 0.5 * tb.front(); }
  double end() const { return t.back() + 0.5 * tb.back(); }
};

Piece buildPiece(const std::vector<Eigen::VectorXd>& q, const Eigen::VectorXd& vlim,
                 const Eigen::VectorXd& alim) {
  Piece p;
  p.q = q;
  const std::size_t N = q.size() - 1;
  const Eigen::Index n = q.front().size();
  std::vector<double> T(N + 1, 0.0);
  for (std::size_t k = 1; k <= N; ++k)
    T[k] = std::max(((q[k] - q[k - 1]).cwiseAbs().array() / vlim.array()).maxCoeff(), 1e-9);
  p.v.assign(N + 2, Eigen::VectorXd::Zero(n));
  p.tb.assign(N + 1, 0.0);
  auto update = [&] {
    for (std::size_t k = 1; k <= N; ++k)
      p.v[k] = (q[k] - q[k - 1]) / T[k];
    for (std::size_t k = 0; k <= N; ++k)
      p.tb[k] = ((p.v[k + 1] - p.v[k]).cwiseAbs().array() / alim.array()).maxCoeff();
  };
  update();
  // Stretch segments whose blends overlap. Stretching T_k lowers |v_k|, which bounds the
  // blends on either side by the neighbours' speeds while T_k grows: this terminates.
  for (int iter = 0; iter < 10000; ++iter) {
    bool changed = false;
    for (std::size_t k = 1; k <= N; ++k) {
      const double need = 0.5 * (p.tb[k - 1] + p.tb[k]);
      if (T[k] < need * (1.0 - 1e-12)) {
        // For an isolated segment the fixed point is T^2 = need * T (need ~ 1/T): move a
        // geometric step toward it rather than by a fixed factor.
        T[k] = std::max(T[k] * 1.01, std::sqrt(T[k] * need));
        changed = true;
      }
    }
    if (!changed) break;
    update();
  }
  p.t.assign(N + 1, 0.0);
  p.t[0] = 0.5 * p.tb[0];
  for (std::size_t k = 1; k <= N; ++k)
    p.t[k] = p.t[k - 1] + T[k];
  return p;
}

// State at time t in [start, end] of the piece.
void samplePiece(const Piece& p, double t, Eigen::VectorXd& q, Eigen::VectorXd& qd,
                 Eigen::VectorXd& qdd) {
  const std::size_t N = p.q.size() - 1;
  t = std::clamp(t, p.start(), p.end());
  // The blend or segment holding t: blends are [t_k - tb_k/2, t_k + tb_k/2].
  for (std::size_t k = 0; k <= N; ++k) {
    const double b0 = p.t[k] - 0.5 * p.tb[k], b1 = p.t[k] + 0.5 * p.tb[k];
    if (t <= b1 || k == N) {
      if (t >= b0 || k == 0) {
        const double tau = std::max(0.0, t - b0);
        const Eigen::VectorXd a = p.tb[k] > 0
                                      ? Eigen::VectorXd((p.v[k + 1] - p.v[k]) / p.tb[k])
                                      : Eigen::VectorXd(Eigen::VectorXd::Zero(p.q[k].size()));
        q = p.q[k] - 0.5 * p.tb[k] * p.v[k] + tau * p.v[k] + 0.5 * tau * tau * a;
        qd = p.v[k] + tau * a;
        qdd = a;
      } else {
        // Linear part of segment k (between blends k-1 and k).
        q = p.q[k - 1] + (t - p.t[k - 1]) * p.v[k];
        qd = p.v[k];
        qdd = Eigen::VectorXd::Zero(p.q[k].size());
      }
      return;
    }
  }
}

struct Prepared {
  std::vector<Eigen::VectorXd> q;
  std::vector<std::size_t> original;  // index into the caller's path per kept waypoint
  Eigen::VectorXd vlim, alim;
};

Prepared prepare(const std::vector<Eigen::VectorXd>& path, const std::vector<std::string>& names,
                 const BlendedTimingLimits& L) {
  Prepared P;
  if (path.empty()) return P;
  const Eigen::Index n = path.front().size();
  if (static_cast<std::size_t>(n) != names.size())
    throw Error(ErrorCode::kInvalidArgument, kSrc, "path",
                "waypoints have " + std::to_string(n) + " joints, " + std::to_string(names.size()) +
                    " names given");
  if (L.maxVelocity.size() != n || L.maxAcceleration.size() != n)
    throw Error(ErrorCode::kInvalidArgument, kSrc, "limits",
                "need one velocity and acceleration limit per joint");
  if (!(L.velocityScaling > 0 && L.velocityScaling <= 1) ||
      !(L.accelerationScaling > 0 && L.accelerationScaling <= 1) || !(L.period > 0))
    throw Error(ErrorCode::kInvalidArgument, kSrc, "limits",
                "scaling factors must lie in (0, 1] and the period must be positive");
  P.vlim = L.maxVelocity * L.velocityScaling;
  P.alim = L.maxAcceleration * L.accelerationScaling;
  if (!(P.vlim.array() > 0).all() || !(P.alim.array() > 0).all() || !P.vlim.allFinite() ||
      !P.alim.allFinite())
    throw Error(ErrorCode::kInvalidArgument, kSrc, "limits",
                "velocity and acceleration limits must be positive and finite");
  for (std::size_t i = 0; i < path.size(); ++i) {
    if (path[i].size() != n || !path[i].allFinite())
      throw Error(ErrorCode::kInvalidArgument, kSrc, "path",
                  "waypoint " + std::to_string(i) + " has the wrong size or a non-finite value");
    if (!P.q.empty() && (path[i] - P.q.back()).cwiseAbs().maxCoeff() < 1e-12) continue;
    P.q.push_back(path[i]);
    P.original.push_back(i);
  }
  return P;
}

// Pieces split at the stops (indices into P.q).
std::vector<Piece> buildPieces(const Prepared& P, const std::vector<bool>& stop) {
  std::vector<Piece> pieces;
  std::vector<Eigen::VectorXd> cur{P.q.front()};
  for (std::size_t i = 1; i < P.q.size(); ++i) {
    cur.push_back(P.q[i]);
    if (stop[i] || i + 1 == P.q.size()) {
      pieces.push_back(buildPiece(cur, P.vlim, P.alim));
      cur = {P.q[i]};
    }
  }
  return pieces;
}

JointTrajectory sampleAll(const std::vector<Piece>& pieces, const std::vector<std::string>& names,
                          const Eigen::VectorXd& q0, double period) {
  JointTrajectory traj;
  traj.joint_names = names;
  const std::size_t n = static_cast<std::size_t>(q0.size());
  auto push = [&](const Eigen::VectorXd& q, const Eigen::VectorXd& qd, const Eigen::VectorXd& qdd,
                  double t) {
    JointTrajectoryPoint p;
    p.positions.assign(q.data(), q.data() + n);
    p.velocities.assign(qd.data(), qd.data() + n);
    p.accelerations.assign(qdd.data(), qdd.data() + n);
    p.time_from_start = t;
    traj.points.push_back(std::move(p));
  };
  std::size_t count = 1;
  for (const Piece& p : pieces)
    count += static_cast<std::size_t>(std::ceil((p.end() - p.start()) / period)) + 1;
  traj.points.reserve(count);
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(q0.size());
  push(q0, zero, zero, 0.0);
  double offset = 0;
  Eigen::VectorXd q, qd, qdd;
  for (const Piece& p : pieces) {
    const double T = p.end() - p.start();
    const int steps = std::max(1, static_cast<int>(std::ceil(T / period - 1e-9)));
    for (int i = 1; i <= steps; ++i) {
      const double t = i == steps ? T : i * period;
      samplePiece(p, p.start() + t, q, qd, qdd);
      if (i == steps) {
        q = p.q.back();  // exactly on the waypoint, at rest
        qd.setZero();
        qdd.setZero();
      }
      push(q, qd, qdd, offset + t);
    }
    offset += T;
  }
  return traj;
}

}  // namespace

JointTrajectory blendedParametrize(const std::vector<Eigen::VectorXd>& path,
                                   const std::vector<std::string>& names,
                                   const BlendedTimingLimits& limits,
                                   const std::vector<bool>* stopAt) {
  const Prepared P = prepare(path, names, limits);
  if (P.q.empty()) {
    JointTrajectory t;
    t.joint_names = names;
    return t;
  }
  if (stopAt && stopAt->size() != path.size())
    throw Error(ErrorCode::kInvalidArgument, kSrc, "stopAt", "needs one flag per waypoint");
  std::vector<bool> stop(P.q.size(), false);
  if (stopAt)
    for (std::size_t i = 0; i < P.q.size(); ++i)
      stop[i] = (*stopAt)[P.original[i]];
  if (P.q.size() == 1) return sampleAll({}, names, P.q.front(), limits.period);
  return sampleAll(buildPieces(P, stop), names, P.q.front(), limits.period);
}

JointTrajectory blendedParametrizeChecked(const std::vector<Eigen::VectorXd>& path,
                                          const std::vector<std::string>& names,
                                          const BlendedTimingLimits& limits,
                                          const std::function<bool(const Eigen::VectorXd&)>& isFree,
                                          double resolution, int* stops) {
  if (!(resolution > 0))
    throw Error(ErrorCode::kInvalidArgument, kSrc, "resolution", "must be positive");
  const Prepared P = prepare(path, names, limits);
  if (stops) *stops = 0;
  if (P.q.size() <= 1) return blendedParametrize(path, names, limits);
  std::vector<bool> stop(P.q.size(), false);
  for (;;) {
    const std::vector<Piece> pieces = buildPieces(P, stop);
    // Interior blends of every piece, mapped back to indices of P.q.
    bool added = false;
    std::size_t base = 0;
    Eigen::VectorXd q, qd, qdd;
    for (const Piece& p : pieces) {
      const std::size_t N = p.q.size() - 1;
      for (std::size_t k = 1; k < N; ++k) {
        if (p.tb[k] <= 0) continue;
        const double vmax =
            std::max(p.v[k].cwiseAbs().maxCoeff(), p.v[k + 1].cwiseAbs().maxCoeff());
        const int steps = std::max(2, static_cast<int>(std::ceil(p.tb[k] * vmax / resolution)) + 1);
        bool free = true;
        for (int i = 0; i <= steps && free; ++i) {
          samplePiece(p, p.t[k] - 0.5 * p.tb[k] + p.tb[k] * i / steps, q, qd, qdd);
          free = isFree(q);
        }
        if (!free) {
          stop[base + k] = true;
          added = true;
          if (stops) ++*stops;
        }
      }
      base += N;
    }
    if (!added) return sampleAll(pieces, names, P.q.front(), limits.period);
  }
}

}  // namespace fiore::planner
