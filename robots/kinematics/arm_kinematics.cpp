#include "robots/kinematics/arm_kinematics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <utility>

#include "core/error.hpp"
#include "robots/kinematics/euler_zyz.hpp"

namespace fiore::robots {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;
// Closed-form answers are checked against forward kinematics with these bounds; a solution
// failing them indicates a numerical breakdown and is dropped rather than returned.
constexpr double kFkPositionTol = 1e-6;  // m
constexpr double kFkRotationTol = 1e-6;  // rad
// Below these the shoulder (wrist centre on the z0 axis) and the wrist (theta5 = 0 or pi)
// angles are undetermined and we take the free angle from the seed.
constexpr double kShoulderSingular = 1e-12;  // m
constexpr double kWristSingular = 1e-10;     // |sin theta5|
constexpr double kDuplicateTol = 1e-6;       // rad, per joint: one solution, not two

double wrapPi(double a) {
  a = std::remainder(a, kTwoPi);  // [-pi, pi]
  return a <= -M_PI ? a + kTwoPi : a;
}

// Pose difference used to verify solutions: position error and rotation angle.
std::pair<double, double> poseError(const Pose& A, const Pose& B) {
  const double dp = (A.translation() - B.translation()).norm();
  const Eigen::AngleAxisd aa(Mat3(A.linear().transpose() * B.linear()));
  return {dp, std::abs(aa.angle())};
}

struct RawSolution {
  Joints6 q;
  bool shoulderFront, elbowUp, wristFlip;
};

}  // namespace

Pose dhTransform(const DhRow& row, double q) {
  const double th = q + row.thetaOffset;
  const double ct = std::cos(th), st = std::sin(th);
  const double ca = std::cos(row.alpha), sa = std::sin(row.alpha);
  Pose A = Pose::Identity();
  // Rz(theta) Tz(d) Tx(a) Rx(alpha), multiplied out.
  A.matrix() << ct, -st * ca, st * sa, row.a * ct,  //
      st, ct * ca, -ct * sa, row.a * st,            //
      0.0, sa, ca, row.d,                           //
      0.0, 0.0, 0.0, 1.0;
  return A;
}

ArmKinematics::ArmKinematics(ArmParameters params) : params_(std::move(params)) {
  const auto bad = [](double v) { return !std::isfinite(v) || v <= 0.0; };
  if (bad(params_.a2) || bad(params_.d4) || !std::isfinite(params_.d6) || params_.d6 < 0.0) {
    throw Error(ErrorCode::kInvalidArgument, "", "ArmParameters",
                "a2 and d4 must be positive and d6 non-negative");
  }
  const auto& L = params_.limits;
  for (int i = 0; i < 6; ++i) {
    if (!std::isfinite(L.lower[i]) || !std::isfinite(L.upper[i]) || L.lower[i] > L.upper[i]) {
      throw Error(ErrorCode::kInvalidArgument, "",
                  "ArmParameters.limits joint " + std::to_string(i + 1),
                  "lower must be <= upper and both finite");
    }
  }
  const double h = M_PI / 2.0;
  dh_ = {DhRow{0.0, h, 0.0, 0.0}, DhRow{params_.a2, 0.0, 0.0, 0.0},
         DhRow{0.0, h, 0.0, 0.0}, DhRow{0.0, -h, params_.d4, 0.0},
         DhRow{0.0, h, 0.0, 0.0}, DhRow{0.0, 0.0, params_.d6, 0.0}};
}

std::array<Pose, 7> ArmKinematics::frames(const Joints6& q) const {
  std::array<Pose, 7> T;
  T[0] = Pose::Identity();
  for (int i = 0; i < 6; ++i)
    T[i + 1] = T[i] * dhTransform(dh_[i], q[i]);
  return T;
}

Pose ArmKinematics::forward(const Joints6& q) const {
  return frames(q)[6];
}

bool ArmKinematics::withinLimits(const Joints6& q, double tolerance) const {
  const auto& L = params_.limits;
  for (int i = 0; i < 6; ++i) {
    if (!(q[i] >= L.lower[i] - tolerance && q[i] <= L.upper[i] + tolerance)) return false;
  }
  return true;
}

namespace {

// The closed-form branches for one pose, before any limit handling. `why` receives the reason
// when the wrist centre is out of reach.
std::vector<RawSolution> rawSolutions(const ArmKinematics& kin, const Pose& X, const Joints6& ref,
                                      std::string* why) {
  const ArmParameters& P = kin.parameters();
  const Vec3 p = X.translation();
  const Mat3 R = X.linear();
  const Vec3 pw = p - P.d6 * R.col(2);  // eq. 4.9: wrist centre

  // Law of cosines with Table 4.1's theta3: |pw|^2 = a2^2 + d4^2 + 2 a2 d4 sin(q3) (the forearm
  // is perpendicular to the upper arm at q3 = 0, so eq. 4.15's cosine becomes a sine here).
  const double r = pw.norm();
  const double s3 = (r * r - P.a2 * P.a2 - P.d4 * P.d4) / (2.0 * P.a2 * P.d4);
  if (std::abs(s3) > 1.0 + 1e-12) {
    if (why) {
      std::ostringstream os;
      os.precision(3);
      os << std::fixed;
      if (s3 > 0) {
        os << "out of reach: wrist centre " << r << " m from the shoulder, max " << P.a2 + P.d4
           << " m";
      } else {
        os << "too close: wrist centre " << r << " m from the shoulder, min "
           << std::abs(P.a2 - P.d4) << " m";
      }
      *why = os.str();
    }
    return {};
  }
  const double s3c = std::clamp(s3, -1.0, 1.0);
  const double c3abs = std::sqrt(std::max(0.0, 1.0 - s3c * s3c));

  const double rho = std::hypot(pw.x(), pw.y());
  const double q1front = rho < kShoulderSingular ? ref[0] : std::atan2(pw.y(), pw.x());  // eq. 4.26

  std::vector<RawSolution> out;
  for (int shoulder = 0; shoulder < 2; ++shoulder) {
    const bool front = shoulder == 0;
    const double q1 = wrapPi(front ? q1front : q1front + M_PI);  // eq. 4.27
    const double u = front ? rho : -rho;  // wrist centre along x1's horizontal direction
    for (int elbow = 0; elbow < 2; ++elbow) {
      // Elbow above the shoulder-wrist line: c3 > 0 reaching forward, c3 < 0 reaching back.
      const bool up = elbow == 0;
      const double c3 = (up == front) ? c3abs : -c3abs;
      const double q3 = std::atan2(s3c, c3);
      // Planar 2-link problem in (u, z): upper arm at q2, forearm at q2 + q3 - pi/2, so
      // q2 = atan2(z, u) - atan2(d4 sin(q3 - pi/2), a2 + d4 cos(q3 - pi/2)). This replaces the
      // printed eqs. 4.21-4.22, which are wrong (a3 for d4, missing signs).
      const double q2 = std::atan2(pw.z(), u) - std::atan2(-P.d4 * c3, P.a2 + P.d4 * s3c);
      // Orientation left for the wrist: R_3^6 = Rz(q4) Ry(q5) Rz(q6), a ZYZ rotation.
      Joints6 q = Joints6::Zero();
      q[0] = q1;
      q[1] = wrapPi(q2);
      q[2] = q3;
      const auto T = kin.frames(q);
      const Mat3 R36 = T[3].linear().transpose() * R;
      const bool singular = std::hypot(R36(0, 2), R36(1, 2)) < kWristSingular;
      for (int wrist = 0; wrist < 2; ++wrist) {
        const bool flip = wrist == 1;
        const Zyz e = zyzFromRotation(R36, !flip);
        Joints6 qq = q;
        if (singular) {
          // theta5 = 0: only q4 + q6 is defined; theta5 = pi: only q4 - q6. Keep the seed's q4.
          // R36 = Rz(phi) Ry(theta) Rz(psi): psi is 0 only below zyzFromRotation's own
          // threshold (1e-12), so it counts here: q4 + q6 = phi + psi, or q4 - q6 = phi - psi.
          qq[3] = ref[3];
          qq[4] = e.theta;
          qq[5] = std::abs(e.theta) < 1.0 ? e.phi + e.psi - ref[3] : ref[3] - e.phi + e.psi;
          if (flip) qq[4] = -e.theta;
        } else {
          qq[3] = e.phi;
          qq[4] = e.theta;
          qq[5] = e.psi;
        }
        for (int k = 3; k < 6; ++k)
          qq[k] = wrapPi(qq[k]);
        out.push_back({qq, front, up, flip});
      }
    }
  }
  return out;
}

// Chooses, joint by joint, the 2*pi shift that fits the limits and lies nearest the reference.
// Returns false (and the failing joint) when some joint fits in no shift.
bool shiftIntoLimits(Joints6& q, const ArmJointLimits& L, const Joints6& ref, double tol,
                     int* failedJoint) {
  bool ok = true;
  for (int i = 0; i < 6; ++i) {
    double best = q[i];
    double bestDist = std::numeric_limits<double>::infinity();
    bool found = false;
    for (int k = -3; k <= 3; ++k) {
      const double c = q[i] + k * kTwoPi;
      if (c < L.lower[i] - tol || c > L.upper[i] + tol) continue;
      const double d = std::abs(c - ref[i]);
      if (d < bestDist) {
        bestDist = d;
        best = c;
        found = true;
      }
    }
    if (found) {
      q[i] = best;
    } else {
      // Outside every shift: keep the representative nearest the reference for reporting.
      q[i] = ref[i] + wrapPi(q[i] - ref[i]);
      if (ok && failedJoint) *failedJoint = i;
      ok = false;
    }
  }
  return ok;
}

struct IkRun {
  std::vector<IkSolution> solutions;
  std::string reason;
};

IkRun solve(const ArmKinematics& kin, const Pose& X, const IkQuery& query) {
  if (!allFinite(X)) {
    throw Error(ErrorCode::kInvalidArgument, "", "ik target pose", "has a non-finite entry");
  }
  if (query.seed && !query.seed->allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, "", "ik seed", "has a non-finite entry");
  }
  if (!std::isfinite(query.wrapTolerance) || query.wrapTolerance < 0.0) {
    throw Error(ErrorCode::kInvalidArgument, "", "ik wrapTolerance", "must be finite and >= 0");
  }
  const Mat3 R = X.linear();
  if ((R.transpose() * R - Mat3::Identity()).norm() > 1e-6 || R.determinant() < 0.0) {
    throw Error(ErrorCode::kInvalidArgument, "", "ik target pose", "rotation is not orthonormal");
  }
  const Joints6 ref = query.seed.value_or(Joints6::Zero());
  IkRun run;
  auto raw = rawSolutions(kin, X, ref, &run.reason);
  if (raw.empty()) return run;

  std::array<int, 6> violations{};
  int verifiedCount = 0;
  for (auto& s : raw) {
    const auto [dp, dr] = poseError(kin.forward(s.q), X);
    if (!(dp < kFkPositionTol && dr < kFkRotationTol)) continue;
    ++verifiedCount;
    Joints6 q = s.q;
    int failed = -1;
    const bool fits =
        shiftIntoLimits(q, kin.parameters().limits, ref, query.wrapTolerance, &failed);
    if (!fits) {
      for (int i = 0; i < 6; ++i) {
        const auto& L = kin.parameters().limits;
        bool any = false;
        for (int k = -3; k <= 3 && !any; ++k) {
          const double c = s.q[i] + k * kTwoPi;
          any = c >= L.lower[i] - query.wrapTolerance && c <= L.upper[i] + query.wrapTolerance;
        }
        if (!any) ++violations[i];
      }
      if (query.filterLimits) continue;
    }
    // Distinct branches can coincide (elbow stretched, wrist singular): keep one of each. Near
    // the stretched elbow the two elbow branches differ by ~sqrt(rounding) in q2, q3 (1e-8
    // rad), so "the same" means within kDuplicateTol on every joint.
    const bool duplicate =
        std::any_of(run.solutions.begin(), run.solutions.end(), [&](const IkSolution& o) {
          for (int i = 0; i < 6; ++i) {
            if (std::abs(wrapPi(o.q[i] - q[i])) > kDuplicateTol) return false;
          }
          return true;
        });
    if (duplicate) continue;
    run.solutions.push_back({q, s.shoulderFront, s.elbowUp, s.wristFlip});
  }
  if (query.seed) {
    std::stable_sort(run.solutions.begin(), run.solutions.end(),
                     [&](const IkSolution& a, const IkSolution& b) {
                       return (a.q - ref).squaredNorm() < (b.q - ref).squaredNorm();
                     });
  }
  if (run.solutions.empty()) {
    std::ostringstream os;
    if (verifiedCount == 0) {
      os << "numerical failure: no closed-form branch reproduced the pose";
    } else {
      os << "all " << verifiedCount << " solutions violate joint limits (";
      bool first = true;
      for (int i = 0; i < 6; ++i) {
        if (!violations[i]) continue;
        os << (first ? "" : ", ") << "q" << i + 1 << " in " << violations[i];
        first = false;
      }
      os << ")";
    }
    run.reason = os.str();
  }
  return run;
}

}  // namespace

std::vector<IkSolution> ArmKinematics::inverse(const Pose& X_0_6, const IkQuery& query) const {
  return solve(*this, X_0_6, query).solutions;
}

std::string ArmKinematics::explainNoSolution(const Pose& X_0_6, const IkQuery& query) const {
  auto run = solve(*this, X_0_6, query);
  return run.solutions.empty() ? run.reason : std::string();
}

Mat6 ArmKinematics::geometricJacobian(const Joints6& q) const {
  const auto T = frames(q);
  const Vec3 pe = T[6].translation();
  Mat6 J;
  for (int i = 0; i < 6; ++i) {
    const Vec3 z = T[i].linear().col(2);
    J.block<3, 1>(0, i) = z.cross(pe - T[i].translation());
    J.block<3, 1>(3, i) = z;
  }
  return J;
}

Mat6 ArmKinematics::analyticJacobian(const Joints6& q) const {
  const Pose X = forward(q);
  const Zyz e = zyzFromRotation(X.linear(), true);
  if (std::abs(std::sin(e.theta)) < 1e-8) {
    throw Error(ErrorCode::kNoSolution, "", "analyticJacobian",
                "ZYZ Euler singularity (sin theta = 0): T_A is not invertible");
  }
  Mat6 TA = Mat6::Identity();
  TA.block<3, 3>(3, 3) = zyzRateToAngularVelocity(e).inverse();
  return TA * geometricJacobian(q);
}

}  // namespace fiore::robots
