#pragma once
// Mecanum platform kinematics (thesis eqs. 3.4, 3.5), rollers at 45 degrees, wheel order
// FL, FR, RL, RR. lx = half wheelbase, ly = half track (the thesis' d_x, d_y as the distances
// of the wheel centres from the platform centre). Twist in the base frame: x forward, y left.

#include <array>

namespace fiore::robots {

struct MecanumParameters {
  double wheelRadius = 0.10;
  double halfWheelbase = 0.30;  // lx
  double halfTrack = 0.24;      // ly
};

struct BaseTwist {
  double vx = 0, vy = 0, wz = 0;  // m/s, m/s, rad/s in base_link
};

using WheelSpeeds = std::array<double, 4>;  // rad/s: FL, FR, RL, RR

// Eq. 3.4: twist from wheel speeds.
BaseTwist mecanumForward(const MecanumParameters& p, const WheelSpeeds& w);
// Eq. 3.5: wheel speeds realizing a twist.
WheelSpeeds mecanumInverse(const MecanumParameters& p, const BaseTwist& t);

}  // namespace fiore::robots
