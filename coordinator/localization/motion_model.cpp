#include "coordinator/localization/motion_model.hpp"

#include <cmath>

#include "coordinator/localization/localizer.hpp"

namespace fiore::coordinator {

Pose2D motionModel(const Pose2D& x, const Pose2D& u, Eigen::Matrix3d* F, Eigen::Matrix3d* G) {
  const double c = std::cos(x.yaw), s = std::sin(x.yaw);
  Pose2D out{x.x + c * u.x - s * u.y, x.y + s * u.x + c * u.y, wrapAngle(x.yaw + u.yaw)};
  if (F) {
    *F << 1, 0, -s * u.x - c * u.y,  //
        0, 1, c * u.x - s * u.y,     //
        0, 0, 1;
  }
  if (G) {
    *G << c, -s, 0,  //
        s, c, 0,     //
        0, 0, 1;
  }
  return out;
}

Eigen::Matrix3d incrementNoise(const Pose2D& u, const LocalizerOptions& o) {
  const double d = std::hypot(u.x, u.y), r = std::abs(u.yaw);
  const double vt = o.translationSigmaPerMetre * o.translationSigmaPerMetre * d +
                    o.translationSigmaPerRadian * o.translationSigmaPerRadian * r;
  const double vr =
      o.yawSigmaPerMetre * o.yawSigmaPerMetre * d + o.yawSigmaPerRadian * o.yawSigmaPerRadian * r;
  return Eigen::Vector3d(vt, vt, vr).asDiagonal();
}

}  // namespace fiore::coordinator
