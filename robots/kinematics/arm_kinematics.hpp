#pragma once
// Kinematics of the 6-DOF anthropomorphic arm with spherical wrist (thesis Table 4.1):
//   link  a    alpha   d    theta
//   1     0    +pi/2   0    q1
//   2     a2   0       0    q2
//   3     0    +pi/2   0    q3
//   4     0    -pi/2   d4   q4
//   5     0    +pi/2   0    q5
//   6     0    0       d6   q6
// Standard DH: A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i). Frame 0 = arm_base_link,
// frame 6 = tool0 (tool centre point, z = approach). All poses are X_ArmBase_*.

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/geometry.hpp"

namespace fiore::robots {

using Joints6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

struct DhRow {
  double a = 0, alpha = 0, d = 0, thetaOffset = 0;
};

struct ArmJointLimits {
  Joints6 lower = Joints6::Constant(-M_PI);
  Joints6 upper = Joints6::Constant(M_PI);
  Joints6 velocity = Joints6::Constant(1.4);      // rad/s
  Joints6 acceleration = Joints6::Constant(3.0);  // rad/s^2
};

struct ArmParameters {
  double a2 = 0.40, d4 = 0.40, d6 = 0.15;  // fiore_mm (shared DESIGN.md section 4)
  ArmJointLimits limits;
};

// One inverse-kinematics solution with the branch that produced it.
struct IkSolution {
  Joints6 q;
  bool shoulderFront = true;  // theta1 = atan2(py, px) (true) or the back solution
  // Elbow above the shoulder-wrist-centre line: with Table 4.1's q3, c3 > 0 for the front
  // shoulder and c3 < 0 for the back one (s3' < 0 in the thesis' Table 4.2 angle q3 - pi/2).
  bool elbowUp = true;
  bool wristFlip = false;  // theta5 < 0 branch
};

struct IkQuery {
  bool filterLimits = true;     // drop solutions outside the joint limits
  std::optional<Joints6> seed;  // sort by distance to it (nearest first)
  double wrapTolerance = 1e-9;  // a solution may be shifted by 2*pi to fit limits
};

class ArmKinematics {
 public:
  explicit ArmKinematics(ArmParameters params = {});

  const ArmParameters& parameters() const { return params_; }
  const std::array<DhRow, 6>& dh() const { return dh_; }

  // X_0_6 (tool0 in arm_base_link).
  Pose forward(const Joints6& q) const;
  // All frames: result[i] = X_0_i for i = 0..6 (result[0] = identity).
  std::array<Pose, 7> frames(const Joints6& q) const;

  // Every closed-form solution (up to 8: 2 shoulder x 2 elbow x 2 wrist), each verified by
  // forward kinematics, shifted by 2*pi into limits where possible, filtered and sorted per
  // the query. An empty result means no solution (never NaN). Non-finite input throws
  // fiore::Error(kInvalidArgument). The wrist-singular case (theta5 = 0) returns q4 = previous
  // seed's q4 (or 0) and puts the remaining rotation into q6.
  std::vector<IkSolution> inverse(const Pose& X_0_6, const IkQuery& query = {}) const;
  // Why inverse() is empty: "out of reach: wrist centre 0.93 m from the shoulder, max 0.80 m",
  // "all 8 solutions violate joint limits (q2 ...)", or "" when solutions exist.
  std::string explainNoSolution(const Pose& X_0_6, const IkQuery& query = {}) const;

  // Geometric Jacobian J (6x6): [v; omega] of tool0 in frame 0 = J(q) qdot.
  Mat6 geometricJacobian(const Joints6& q) const;
  // Analytic Jacobian for x = [p; phi theta psi] (ZYZ Euler angles of R_0_6):
  // J_A = T_A(phi_e)^-1 J. Throws kNoSolution at the Euler singularity (sin theta = 0).
  Mat6 analyticJacobian(const Joints6& q) const;

  bool withinLimits(const Joints6& q, double tolerance = 1e-9) const;

 private:
  ArmParameters params_;
  std::array<DhRow, 6> dh_;
};

// A_i for one DH row at joint value q.
Pose dhTransform(const DhRow& row, double q);

}  // namespace fiore::robots
