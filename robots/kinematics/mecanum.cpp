#include "robots/kinematics/mecanum.hpp"

namespace fiore::robots {

// Rollers at 45 degrees. A roller spins freely about its own axis g, so the contact slips freely
// across g and the wheel imposes only the velocity component along g: v_c . g = w r (x . g).
// Eqs. 3.4 / 3.5 as printed follow for contact-roller axes g along (1, -1) at FL and RR and
// (1, 1) at FR and RL (perpendicular to the line to the platform centre), with a positive wheel
// speed rolling forward (joint axis +y of base_link); lx + ly is then every wheel's lever arm.

BaseTwist mecanumForward(const MecanumParameters& p, const WheelSpeeds& w) {
  const double k = p.wheelRadius / 4.0;
  const double l = p.halfWheelbase + p.halfTrack;
  BaseTwist t;
  t.vx = k * (w[0] + w[1] + w[2] + w[3]);
  t.vy = k * (-w[0] + w[1] + w[2] - w[3]);
  t.wz = k * (-w[0] + w[1] - w[2] + w[3]) / l;
  return t;
}

WheelSpeeds mecanumInverse(const MecanumParameters& p, const BaseTwist& t) {
  const double inv = 1.0 / p.wheelRadius;
  const double lw = (p.halfWheelbase + p.halfTrack) * t.wz;
  return {inv * (t.vx - t.vy - lw), inv * (t.vx + t.vy + lw), inv * (t.vx + t.vy - lw),
          inv * (t.vx - t.vy + lw)};
}

}  // namespace fiore::robots
