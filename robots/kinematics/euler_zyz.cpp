#include "robots/kinematics/euler_zyz.hpp"

#include <cmath>

namespace fiore::robots {

namespace {
// Below this |sin theta| the direction of the y' axis (hence phi) is numerical noise.
constexpr double kSingularSin = 1e-12;
}  // namespace

Mat3 rotationFromZyz(const Zyz& a) {
  // Composed from the definition, not copied from the printed A.1 (whose r12, r21, r22 signs
  // are wrong): Rz(phi) Ry(theta) Rz(psi).
  return (Eigen::AngleAxisd(a.phi, Vec3::UnitZ()) * Eigen::AngleAxisd(a.theta, Vec3::UnitY()) *
          Eigen::AngleAxisd(a.psi, Vec3::UnitZ()))
      .toRotationMatrix();
}

Zyz zyzFromRotation(const Mat3& R, bool positiveTheta) {
  Zyz out;
  const double sinTheta = std::hypot(R(0, 2), R(1, 2));
  if (sinTheta > kSingularSin) {
    const double sign = positiveTheta ? 1.0 : -1.0;
    out.phi = std::atan2(sign * R(1, 2), sign * R(0, 2));
    out.theta = std::atan2(sign * sinTheta, R(2, 2));
    // psi = atan2(r32, -r31) (eq. A.5) loses precision when sin theta is small; taking it from
    // the residual Rz(psi) = (Rz(phi) Ry(theta))^T R keeps the round trip exact there too.
    const Mat3 M =
        (Eigen::AngleAxisd(out.phi, Vec3::UnitZ()) * Eigen::AngleAxisd(out.theta, Vec3::UnitY()))
            .toRotationMatrix()
            .transpose() *
        R;
    out.psi = std::atan2(M(1, 0) - M(0, 1), M(0, 0) + M(1, 1));
    return out;
  }
  out.psi = 0.0;
  if (R(2, 2) > 0.0) {  // theta = 0: R = Rz(phi + psi)
    out.theta = 0.0;
    out.phi = std::atan2(R(1, 0), R(0, 0));
  } else {  // theta = +-pi: R = Rz(phi - psi) Ry(pi), first column = -(c, s, 0)
    out.theta = positiveTheta ? M_PI : -M_PI;
    out.phi = std::atan2(-R(1, 0), -R(0, 0));
  }
  return out;
}

Mat3 zyzRateToAngularVelocity(const Zyz& a) {
  // omega = phi' z + theta' y' + psi' z'', with y' = Rz(phi) y and z'' = Rz(phi) Ry(theta) z.
  const double cp = std::cos(a.phi), sp = std::sin(a.phi);
  const double ct = std::cos(a.theta), st = std::sin(a.theta);
  Mat3 T;
  T << 0.0, -sp, cp * st,  //
      0.0, cp, sp * st,    //
      1.0, 0.0, ct;
  return T;
}

}  // namespace fiore::robots
