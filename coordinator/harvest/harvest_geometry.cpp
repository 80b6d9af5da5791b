#include "coordinator/harvest/harvest_geometry.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.hpp"
#include "planner/arm/arm_planner.hpp"

namespace fiore::coordinator {
namespace {
constexpr double kPi = 3.14159265358979323846;
const char* kSource = "coordinator/harvest";
}  // namespace

JointTrajectory toCoreTrajectory(const planner::JointTrajectory& t) {
  if (t.joint_names.empty() || t.points.empty())
    throw Error(ErrorCode::kInvalidArgument, kSource, "trajectory", "empty trajectory");
  const std::size_t n = t.joint_names.size();
  JointTrajectory out;
  out.jointNames = t.joint_names;
  for (std::size_t k = 0; k < t.points.size(); ++k) {
    const auto& p = t.points[k];
    if (p.positions.size() != n || (!p.velocities.empty() && p.velocities.size() != n) ||
        (!p.accelerations.empty() && p.accelerations.size() != n))
      throw Error(ErrorCode::kInvalidArgument, kSource, "trajectory point " + std::to_string(k),
                  "expected " + std::to_string(n) + " values per row");
    if (!std::isfinite(p.time_from_start))
      throw Error(ErrorCode::kInvalidArgument, kSource, "trajectory point " + std::to_string(k),
                  "non-finite time_from_start");
    if (!out.points.empty()) {
      const double prev = out.points.back().timeFromStart;
      if (p.time_from_start < prev)
        throw Error(ErrorCode::kInvalidArgument, kSource, "trajectory point " + std::to_string(k),
                    "time_from_start decreases");
      if (p.time_from_start == prev) {
        double d = 0;
        for (std::size_t j = 0; j < n; ++j)
          d = std::max(d, std::abs(p.positions[j] - out.points.back().positions[j]));
        if (d > 1e-9)
          throw Error(ErrorCode::kInvalidArgument, kSource, "trajectory point " + std::to_string(k),
                      "repeated time_from_start with different positions");
        continue;
      }
    }
    JointTrajectoryPoint q;
    q.positions = p.positions;
    q.velocities = p.velocities;
    q.accelerations = p.accelerations;
    q.timeFromStart = p.time_from_start;
    out.points.push_back(std::move(q));
  }
  // The robot interface wants strictly increasing times from a first point at t >= 0; a single
  // point at t = 0 (start == goal) gets a short hold so it is still a valid trajectory.
  if (out.points.size() == 1 && out.points.front().timeFromStart <= 0) {
    JointTrajectoryPoint q = out.points.front();
    q.timeFromStart = 0.01;
    if (!q.velocities.empty()) std::fill(q.velocities.begin(), q.velocities.end(), 0.0);
    out.points.push_back(q);
  }
  return out;
}

Pose lookAtOptical(const Vec3& eye, const Vec3& target, const Vec3& up) {
  const Vec3 d = target - eye;
  if (!(d.norm() > 1e-9) || !eye.allFinite() || !target.allFinite())
    throw Error(ErrorCode::kInvalidArgument, kSource, "lookAtOptical",
                "eye and target must be distinct finite points");
  const Vec3 z = d.normalized();
  Vec3 x = z.cross(up);
  if (x.norm() < 1e-6)
    throw Error(ErrorCode::kInvalidArgument, kSource, "lookAtOptical",
                "viewing direction parallel to the up vector");
  x.normalize();
  const Vec3 y = z.cross(x);
  Pose X = Pose::Identity();
  X.linear().col(0) = x;
  X.linear().col(1) = y;
  X.linear().col(2) = z;
  X.translation() = eye;
  return X;
}

std::vector<Pose> plantViewpoints(const Pose2D& X_Map_Base, const Vec3& p_Map_Stem, int side, int n,
                                  const ViewpointSpec& spec) {
  if (n < 1)
    throw Error(ErrorCode::kInvalidArgument, kSource, "viewpoints",
                "need at least one, got " + std::to_string(n));
  if (side != 1 && side != -1)
    throw Error(ErrorCode::kInvalidArgument, kSource, "side",
                "must be +1 or -1, got " + std::to_string(side));
  // From the stem toward the base: -side * (base y axis in map).
  const Vec2 yb(-std::sin(X_Map_Base.yaw), std::cos(X_Map_Base.yaw));
  const Vec2 normal = -static_cast<double>(side) * yb;
  const double a0 = std::atan2(normal.y(), normal.x());
  std::vector<Pose> out;
  for (int i = 0; i < n; ++i) {
    // 0, +1, -1, +2, -2, ...
    const int k = (i + 1) / 2 * (i % 2 ? 1 : -1);
    const double a = a0 + k * spec.spreadDeg * kPi / 180.0;
    const int hk = i % 3 == 0 ? 0 : (i % 3 == 1 ? 1 : -1);
    const double h = spec.height + hk * spec.heightStep;
    const Vec3 eye(p_Map_Stem.x() + spec.distance * std::cos(a),
                   p_Map_Stem.y() + spec.distance * std::sin(a), h);
    const Vec3 target(p_Map_Stem.x(), p_Map_Stem.y(),
                      spec.targetHeight + 0.5 * hk * spec.heightStep);
    out.push_back(lookAtOptical(eye, target));
  }
  return out;
}

Pose graspFrame(const Vec3& p_Map_Cut, const Vec3& axis, const Vec3& approachHint, double rollDeg) {
  if (!(axis.norm() > 1e-9) || !axis.allFinite() || !p_Map_Cut.allFinite())
    throw Error(ErrorCode::kInvalidArgument, kSource, "graspFrame", "zero or non-finite axis");
  const Vec3 y = -axis.normalized();
  Vec3 z = approachHint - approachHint.dot(y) * y;
  if (!(z.norm() > 1e-6))
    throw Error(ErrorCode::kInvalidArgument, kSource, "graspFrame",
                "approach hint parallel to the peduncle axis");
  z.normalize();
  if (rollDeg != 0.0) z = Eigen::AngleAxisd(rollDeg * kPi / 180.0, y) * z;
  Pose X = Pose::Identity();
  X.linear().col(0) = y.cross(z);
  X.linear().col(1) = y;
  X.linear().col(2) = z;
  X.translation() = p_Map_Cut;
  return X;
}

BranchChoice chooseBranch(const std::vector<Eigen::VectorXd>& pre, const std::vector<bool>& usable,
                          const std::vector<Eigen::VectorXd>& grasp) {
  BranchChoice best;
  best.distance = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < pre.size(); ++i) {
    if (i < usable.size() && !usable[i]) continue;
    for (std::size_t j = 0; j < grasp.size(); ++j) {
      if (grasp[j].size() != pre[i].size()) continue;
      const double d = (pre[i] - grasp[j]).norm();
      if (d < best.distance) {
        best.distance = d;
        best.pre = static_cast<int>(i);
        best.grasp = static_cast<int>(j);
      }
    }
  }
  if (best.pre < 0) best.distance = 0;
  return best;
}

std::vector<FlowerCandidate> matchAcrossViews(const std::vector<Observation>& obs, double radius) {
  std::vector<FlowerCandidate> out;
  std::vector<std::vector<int>> viewsOf;
  for (std::size_t i = 0; i < obs.size(); ++i) {
    const Observation& o = obs[i];
    if (!o.p_Map.allFinite()) continue;
    int best = -1;
    double bestD = radius;
    for (std::size_t c = 0; c < out.size(); ++c) {
      if (std::find(viewsOf[c].begin(), viewsOf[c].end(), o.view) != viewsOf[c].end()) continue;
      const double d = (out[c].p_Map - o.p_Map).norm();
      if (d < bestD) {
        bestD = d;
        best = static_cast<int>(c);
      }
    }
    if (best < 0) {
      out.push_back({});
      viewsOf.emplace_back();
      best = static_cast<int>(out.size()) - 1;
    }
    FlowerCandidate& c = out[static_cast<std::size_t>(best)];
    const double m = static_cast<double>(c.members.size());
    c.p_Map = (c.p_Map * m + o.p_Map) / (m + 1);
    c.members.push_back(static_cast<int>(i));
    viewsOf[static_cast<std::size_t>(best)].push_back(o.view);
    c.views = static_cast<int>(viewsOf[static_cast<std::size_t>(best)].size());
    c.ripeVotes += o.ripe ? 1 : 0;
    c.confidence = std::max(c.confidence, o.confidence);
  }
  return out;
}

std::vector<int> cheapestChain(const Eigen::VectorXd& start,
                               const std::vector<std::vector<Eigen::VectorXd>>& stages,
                               const std::optional<Eigen::VectorXd>& end, const MoveCost& cost) {
  if (stages.empty()) return {};
  for (const auto& st : stages)
    if (st.empty()) return {};
  // best[s][j]: the cheapest chain from start to candidate j of stage s; from[s][j] its
  // predecessor in stage s - 1.
  std::vector<std::vector<double>> best(stages.size());
  std::vector<std::vector<int>> from(stages.size());
  for (std::size_t s = 0; s < stages.size(); ++s) {
    best[s].assign(stages[s].size(), std::numeric_limits<double>::infinity());
    from[s].assign(stages[s].size(), -1);
    for (std::size_t j = 0; j < stages[s].size(); ++j) {
      if (s == 0) {
        best[0][j] = cost(start, stages[0][j]);
        continue;
      }
      for (std::size_t i = 0; i < stages[s - 1].size(); ++i) {
        const double c = best[s - 1][i] + cost(stages[s - 1][i], stages[s][j]);
        if (c < best[s][j] || from[s][j] < 0) {  // always a predecessor, even at infinite cost
          best[s][j] = c;
          from[s][j] = static_cast<int>(i);
        }
      }
    }
  }
  const std::size_t last = stages.size() - 1;
  int j = -1;
  double bestTotal = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < stages[last].size(); ++k) {
    const double c = best[last][k] + (end ? cost(stages[last][k], *end) : 0.0);
    if (j < 0 || c < bestTotal) {
      bestTotal = c;
      j = static_cast<int>(k);
    }
  }
  std::vector<int> out(stages.size());
  for (std::size_t s = last + 1; s-- > 0;) {
    out[s] = j;
    if (s > 0) j = from[s][static_cast<std::size_t>(j)];
  }
  return out;
}

}  // namespace fiore::coordinator
