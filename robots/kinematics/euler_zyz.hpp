#pragma once
// ZYZ Euler angles (thesis appendix A.1): R = Rz(phi) Ry(theta) Rz(psi), angles about the
// current axes. Derived from the definition (the printed A.1 matrix carries sign typos).

#include "core/geometry.hpp"

namespace fiore::robots {

struct Zyz {
  double phi = 0, theta = 0, psi = 0;
};

Mat3 rotationFromZyz(const Zyz& angles);

// Branch with theta in [0, pi] (positiveTheta) or in [-pi, 0]. At the singularity
// (theta = 0 or pi) only phi + psi (resp. phi - psi) is defined: psi is set to 0 and the whole
// rotation about z goes into phi, so rotationFromZyz(zyzFromRotation(R)) == R always.
Zyz zyzFromRotation(const Mat3& R, bool positiveTheta = true);

// T(phi, theta) mapping ZYZ rates to angular velocity: omega = T * [phi' theta' psi']'.
Mat3 zyzRateToAngularVelocity(const Zyz& angles);

}  // namespace fiore::robots
