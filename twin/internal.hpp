#pragma once
// Internal to fiore_twin: the Bullet side of Twin (not for other modules).

#include <btBulletDynamicsCommon.h>

#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyFixedConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointLimitConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointMotor.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "twin/twin.hpp"

namespace fiore::twin {

// Collision filter groups (bits); masks are chosen per kind in twin.cpp.
enum Group : int {
  kGroupStatic = btBroadphaseProxy::StaticFilter,  // greenhouse, stems (rigid, immovable)
  kGroupArm = 64,                                  // arm links and fingers (dynamic)
  kGroupBase = 128,                                // platform, wheels, box, pedestal (kinematic)
  kGroupBlade = 256,                               // blade: passes through peduncles
  kGroupFlowerAttached = 512,                      // hanging flowers
  kGroupFlowerFree = 1024,                         // cut or torn flowers
  kGroupLeaf = 2048,                               // leaves: detect, no response
};

inline btVector3 toBt(const Vec3& v) {
  return btVector3(btScalar(v.x()), btScalar(v.y()), btScalar(v.z()));
}
inline Vec3 fromBt(const btVector3& v) {
  return Vec3(v.x(), v.y(), v.z());
}
inline btQuaternion toBt(const Quat& q) {
  return btQuaternion(btScalar(q.x()), btScalar(q.y()), btScalar(q.z()), btScalar(q.w()));
}
inline btTransform toBt(const Pose& X) {
  btTransform t;
  t.setOrigin(toBt(Vec3(X.translation())));
  t.setRotation(toBt(Quat(X.linear())));
  return t;
}
inline Pose fromBt(const btTransform& t) {
  Pose X = Pose::Identity();
  const btQuaternion q = t.getRotation();
  X.linear() = Quat(q.w(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
  X.translation() = fromBt(t.getOrigin());
  return X;
}

// Platform-independent normal deviates from raw mt19937_64 bits (Box-Muller), so a seed gives
// the same noise with every standard library.
class Noise {
 public:
  explicit Noise(std::uint64_t seed) : rng_(seed) {}
  double uniform01() { return (rng_() >> 11) * (1.0 / 9007199254740992.0); }
  double gaussian() {
    if (hasSpare_) {
      hasSpare_ = false;
      return spare_;
    }
    double u = 0;
    do
      u = uniform01();
    while (u <= 0.0);
    const double v = uniform01();
    const double r = std::sqrt(-2.0 * std::log(u));
    spare_ = r * std::sin(2.0 * M_PI * v);
    hasSpare_ = true;
    return r * std::cos(2.0 * M_PI * v);
  }

 private:
  std::mt19937_64 rng_;
  bool hasSpare_ = false;
  double spare_ = 0;
};

// Closest distance between segments [p0, p1] and [q0, q1]; s, t: parameters of the closest
// points in [0, 1].
double segmentSegmentDistance(const Vec3& p0, const Vec3& p1, const Vec3& q0, const Vec3& q1,
                              double* s = nullptr, double* t = nullptr);

}  // namespace fiore::twin
