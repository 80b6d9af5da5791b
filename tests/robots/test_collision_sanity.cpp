// Coarse geometric checks of the collision model by point sampling (no collision library in
// robots/): named states free of self-collision, and the SRDF's "Never" pairs indeed never
// overlap over random configurations.
#include <gtest/gtest.h>

#include <random>
#include <set>

#include "robots/robot_description.hpp"

namespace fiore::robots {
namespace {

const RobotDescription& robot() {
  static const RobotDescription d = loadRobotDescription();
  return d;
}

// Sample points in a primitive's own frame: a grid through the volume including its surface.
std::vector<Vec3> samples(const Shape& s) {
  std::vector<Vec3> pts;
  const int n = 5;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k) {
        const Vec3 u(2.0 * i / (n - 1) - 1.0, 2.0 * j / (n - 1) - 1.0, 2.0 * k / (n - 1) - 1.0);
        if (s.type == ShapeType::kBox) {
          pts.push_back(0.5 * s.size.cwiseProduct(u));
        } else if (s.type == ShapeType::kCylinder) {
          if (u.head<2>().norm() <= 1.0 + 1e-12 || (i == 0 || i == n - 1 || j == 0 || j == n - 1)) {
            const Vec2 r =
                u.head<2>().norm() > 1.0 ? Vec2(u.head<2>().normalized()) : Vec2(u.head<2>());
            pts.push_back(Vec3(s.radius * r.x(), s.radius * r.y(), 0.5 * s.length * u.z()));
          }
        } else if (s.type == ShapeType::kSphere) {
          if (u.norm() > 0) pts.push_back(s.radius * u.normalized() * std::min(1.0, u.norm()));
        }
      }
  return pts;
}

// Strictly inside (a 2 mm skin is allowed: parts mounted face to face touch).
bool inside(const Shape& s, const Vec3& p) {
  const double skin = 0.002;
  switch (s.type) {
    case ShapeType::kBox:
      return (p.cwiseAbs() - (0.5 * s.size - Vec3::Constant(skin))).maxCoeff() < 0.0;
    case ShapeType::kCylinder:
      return p.head<2>().norm() < s.radius - skin && std::abs(p.z()) < 0.5 * s.length - skin;
    case ShapeType::kSphere: return p.norm() < s.radius - skin;
    default: return false;
  }
}

bool overlap(const Model& M, const std::vector<Pose>& poses, int a, int b) {
  for (const auto& ga : M.links[a].collisions) {
    const Pose Xa = poses[a] * ga.X_LinkGeom;
    for (const auto& gb : M.links[b].collisions) {
      const Pose Xb = poses[b] * gb.X_LinkGeom;
      const Pose X_b_a = Xb.inverse() * Xa;
      for (const Vec3& p : samples(ga.shape)) {
        if (inside(gb.shape, X_b_a * p)) return true;
      }
      const Pose X_a_b = X_b_a.inverse();
      for (const Vec3& p : samples(gb.shape)) {
        if (inside(ga.shape, X_a_b * p)) return true;
      }
    }
  }
  return false;
}

std::set<std::pair<int, int>> disabled(const RobotDescription& d, const std::string& reason) {
  std::set<std::pair<int, int>> out;
  for (const auto& p : d.srdf.disabledCollisions) {
    if (!reason.empty() && p.reason != reason) continue;
    const int a = d.model.linkIndex(p.link1), b = d.model.linkIndex(p.link2);
    out.insert(std::minmax(a, b));
  }
  return out;
}

TEST(CollisionSanity, NamedArmStatesAreSelfCollisionFree) {
  const auto& d = robot();
  const auto& M = d.model;
  const auto arm = groupJointIndices(M, d.srdf, "arm");
  const auto grip = groupJointIndices(M, d.srdf, "gripper");
  const auto off = disabled(d, "");
  for (const char* state : {"home", "stow", "look_left", "look_right", "drop"}) {
    for (const char* g : {"open", "closed", "cut"}) {
      Eigen::VectorXd q = Eigen::VectorXd::Zero(M.nq());
      const Eigen::VectorXd qa = namedStatePositions(M, d.srdf, state, arm);
      const Eigen::VectorXd qg = namedStatePositions(M, d.srdf, g, grip);
      for (size_t i = 0; i < arm.size(); ++i)
        q[M.joints[arm[i]].qIndex] = qa[i];
      for (size_t i = 0; i < grip.size(); ++i)
        q[M.joints[grip[i]].qIndex] = qg[i];
      const auto poses = linkPoses(M, q);
      for (int a = 0; a < static_cast<int>(M.links.size()); ++a) {
        for (int b = a + 1; b < static_cast<int>(M.links.size()); ++b) {
          if (off.count({a, b})) continue;
          EXPECT_FALSE(overlap(M, poses, a, b))
              << state << "/" << g << ": " << M.links[a].name << " vs " << M.links[b].name;
        }
      }
    }
  }
}

TEST(CollisionSanity, NeverPairsNeverOverlap) {
  const auto& d = robot();
  const auto& M = d.model;
  const auto never = disabled(d, "Never");
  std::mt19937 rng(21);
  for (int k = 0; k < 3000; ++k) {
    Eigen::VectorXd q(M.nq());
    for (int i = 0; i < M.nq(); ++i) {
      const auto& lim = M.joints[M.movableJoints()[i]].limits;
      q[i] = lim.hasPosition ? std::uniform_real_distribution<>(lim.lower, lim.upper)(rng)
                             : std::uniform_real_distribution<>(-M_PI, M_PI)(rng);
    }
    const auto poses = linkPoses(M, q);
    for (const auto& [a, b] : never) {
      ASSERT_FALSE(overlap(M, poses, a, b))
          << M.links[a].name << " vs " << M.links[b].name << " at q = " << q.transpose();
    }
  }
}

}  // namespace
}  // namespace fiore::robots
