// The Localizer: contract and malformed input on synthetic maps, then the EKF on the twin (real
// ray-cast scans, drifting wheel odometry) in a small generated greenhouse.
#include <gtest/gtest.h>
#include <time.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <random>

#include "coordinator/localization/localizer.hpp"
#include "core/error.hpp"
#include "robots/robot_description.hpp"
#include "tests/coordinator/localization/synthetic.hpp"
#include "twin/twin.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::coordinator {
namespace {

using testing::box;
using testing::corridorMap;
using testing::rayCast;
using testing::roomMap;

const Pose kLaser = Pose(Eigen::Translation3d(0.42, 0.0, 0.30));
constexpr double kDeg = M_PI / 180.0;

Eigen::Matrix3d diag(double sxy, double syaw) {
  return Eigen::Vector3d(sxy * sxy, sxy * sxy, syaw * syaw).asDiagonal();
}

double posError(const Pose2D& a, const Pose2D& b) {
  return std::hypot(a.x - b.x, a.y - b.y);
}

void expectSameState(const Localizer& L, const Pose2D& x, const Eigen::Matrix3d& P) {
  EXPECT_EQ(L.estimate().x, x.x);
  EXPECT_EQ(L.estimate().y, x.y);
  EXPECT_EQ(L.estimate().yaw, x.yaw);
  EXPECT_EQ(L.covariance(), P);
}

// ------------------------------------------------------------------ contract, malformed input

TEST(Localizer, RejectsBadConstruction) {
  const worlds::FloorMap m = roomMap();
  EXPECT_NO_THROW(Localizer(m, kLaser));
  worlds::FloorMap empty;
  try {
    Localizer L(empty, kLaser);
    ADD_FAILURE() << "an empty map must throw";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("nothing to match"), std::string::npos) << e.what();
  }
  worlds::FloorMap onlyCanopy;
  onlyCanopy.obstacles.push_back(box("c", "canopy", 0, 0, 1, 1));
  EXPECT_THROW(Localizer(onlyCanopy, kLaser), Error);
  worlds::FloorMap badPoly = roomMap();
  badPoly.obstacles[0].vertices.resize(2);
  EXPECT_THROW(Localizer(badPoly, kLaser), Error);
  Pose nanLaser = kLaser;
  nanLaser.translation().x() = std::nan("");
  EXPECT_THROW(Localizer(m, nanLaser), Error);
  auto bad = [&](auto mutate) {
    LocalizerOptions o;
    mutate(o);
    EXPECT_THROW(Localizer(m, kLaser, o), Error);
  };
  bad([](LocalizerOptions& o) { o.translationSigmaPerMetre = -1; });
  bad([](LocalizerOptions& o) { o.rangeSigma = 0; });
  bad([](LocalizerOptions& o) { o.fieldResolution = 0.001; });
  bad([](LocalizerOptions& o) { o.fieldResolution = std::nan(""); });
  bad([](LocalizerOptions& o) { o.maxIterations = 0; });
  bad([](LocalizerOptions& o) { o.beamStride = 0; });
  bad([](LocalizerOptions& o) { o.minMatchedFraction = 1.5; });
  bad([](LocalizerOptions& o) { o.gateChi2 = -1; });
  bad([](LocalizerOptions& o) { o.measurementInflation = 0.5; });
  bad([](LocalizerOptions& o) { o.minPoints = 1; });
}

TEST(Localizer, ResetAndPredictValidateWithoutTouchingTheState) {
  Localizer L(roomMap(), kLaser);
  const Pose2D x0{1.0, 0.5, 0.3};
  L.reset(x0, diag(0.1, 0.05));
  const Eigen::Matrix3d P0 = L.covariance();
  EXPECT_THROW(L.reset({std::nan(""), 0, 0}, diag(0.1, 0.1)), Error);
  Eigen::Matrix3d notPd = diag(0.1, 0.1);
  notPd(2, 2) = -1;
  EXPECT_THROW(L.reset({0, 0, 0}, notPd), Error);
  Eigen::Matrix3d asym = diag(0.1, 0.1);
  asym(0, 1) = 0.001;
  EXPECT_THROW(L.reset({0, 0, 0}, asym), Error);
  expectSameState(L, x0, P0);

  Odometry o;
  o.pose = {5.0, -2.0, 1.0};
  L.predict(o);  // latches only
  expectSameState(L, x0, P0);
  Odometry bad = o;
  bad.pose.yaw = std::numeric_limits<double>::infinity();
  EXPECT_THROW(L.predict(bad), Error);
  expectSameState(L, x0, P0);
  // A body-frame increment of (1, 0.2, 0.1) in odom lands as the same increment in map.
  const Pose2D inc{1.0, 0.2, 0.1};
  o.pose = compose(o.pose, inc);
  L.predict(o);
  const Pose2D want = compose(x0, inc);
  EXPECT_NEAR(L.estimate().x, want.x, 1e-12);
  EXPECT_NEAR(L.estimate().y, want.y, 1e-12);
  EXPECT_NEAR(L.estimate().yaw, want.yaw, 1e-12);
  EXPECT_GT(L.covariance().determinant(), P0.determinant());
  // REP-105: X_Map_Base = X_Map_Odom * X_Odom_Base.
  const Pose2D back = compose(L.mapToOdom(), o.pose);
  EXPECT_NEAR(back.x, L.estimate().x, 1e-12);
  EXPECT_NEAR(back.y, L.estimate().y, 1e-12);
  EXPECT_NEAR(wrapAngle(back.yaw - L.estimate().yaw), 0.0, 1e-12);
}

TEST(Localizer, MalformedScansAreRejectedWithAReasonAndChangeNothing) {
  const worlds::FloorMap m = roomMap();
  Localizer L(m, kLaser);
  const Pose2D truth{2.0, 0.2, 0.1};
  L.reset(truth, diag(0.05, 0.02));
  const Pose2D x0 = L.estimate();
  const Eigen::Matrix3d P0 = L.covariance();
  const LaserScan good = rayCast(m, truth, kLaser, 0.01, 1);
  auto rejected = [&](const LaserScan& s, const std::string& needle) {
    const LocalizationUpdate u = L.correct(s);
    EXPECT_FALSE(u.accepted) << needle;
    EXPECT_NE(u.reason.find(needle), std::string::npos) << "reason: " << u.reason;
    expectSameState(L, x0, P0);
    EXPECT_TRUE(L.unexplainedPoints().empty());
  };
  LaserScan s = good;
  s.ranges.clear();
  rejected(s, "empty scan");
  s = good;
  s.ranges.pop_back();
  rejected(s, "540 ranges");
  s = good;
  s.angleIncrement = 0;
  rejected(s, "angleIncrement is 0");
  s = good;
  s.angleMax = std::nan("");
  rejected(s, "not finite");
  s = good;
  s.rangeMax = -1;
  rejected(s, "range limits");
  s = good;
  for (auto& r : s.ranges)
    r = std::numeric_limits<float>::quiet_NaN();
  rejected(s, "541 NaN");
  s = good;
  for (auto& r : s.ranges)
    r = std::numeric_limits<float>::infinity();
  rejected(s, "0 usable returns");
  s = good;
  for (auto& r : s.ranges)
    r = -1.0f;
  rejected(s, "0 usable returns");
  // Some NaN beams: skipped, the rest still localizes.
  s = good;
  for (std::size_t k = 0; k < s.ranges.size(); k += 3)
    s.ranges[k] = std::nanf("");
  const LocalizationUpdate u = L.correct(s);
  EXPECT_TRUE(u.accepted) << u.reason;
  EXPECT_EQ(u.skippedBeams, 181);
  EXPECT_LT(posError(L.estimate(), truth), 0.01);
}

TEST(Localizer, GatesAMatchFarOutsideTheCovariance) {
  const worlds::FloorMap m = roomMap();
  LocalizerOptions o;
  o.reacquireAfterRejections = 3;
  Localizer L(m, kLaser, o);
  const Pose2D truth{2.5, 0.0, 0.0};
  // The filter believes it is 0.25 m off with 1 cm confidence.
  const Pose2D wrong{2.5, 0.25, 0.0};
  L.reset(wrong, diag(0.01, 0.005));
  const LaserScan s = rayCast(m, truth, kLaser, 0.01, 2);
  for (int i = 0; i < 2; ++i) {
    const LocalizationUpdate u = L.correct(s);
    EXPECT_FALSE(u.accepted);
    EXPECT_GT(u.mahalanobis, 4.0);
    EXPECT_NE(u.reason.find("beyond the gate"), std::string::npos) << u.reason;
    EXPECT_EQ(L.estimate().y, wrong.y);
    EXPECT_NEAR(u.measured.y, truth.y, 0.01);  // the matcher itself found the truth
  }
  // The third good match in a row inflates the covariance; the next is accepted.
  const LocalizationUpdate u3 = L.correct(s);
  EXPECT_FALSE(u3.accepted);
  EXPECT_NE(u3.reason.find("re-acquire"), std::string::npos) << u3.reason;
  const LocalizationUpdate u4 = L.correct(s);
  EXPECT_TRUE(u4.accepted) << u4.reason;
  EXPECT_LT(posError(L.estimate(), truth), 0.01);
}

TEST(Localizer, ConvergesFromAnInitialErrorAndShrinksItsCovariance) {
  const worlds::FloorMap m = roomMap();
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 10; ++trial) {
    Localizer L(m, kLaser);
    const Pose2D truth{1.0 + 4.0 * (0.5 + 0.5 * u(rng)), 0.5 * u(rng), M_PI * u(rng)};
    const double ang = M_PI * u(rng);
    const Pose2D start{truth.x + 0.2 * std::cos(ang), truth.y + 0.2 * std::sin(ang),
                       truth.yaw + (trial % 2 ? 5.0 : -5.0) * kDeg};
    L.reset(start, diag(0.2, 5.0 * kDeg));
    const LocalizationUpdate up = L.correct(rayCast(m, truth, kLaser, 0.01, 50 + trial));
    EXPECT_TRUE(up.accepted) << up.reason;
    EXPECT_LT(posError(L.estimate(), truth), 0.01) << trial;
    EXPECT_LT(std::abs(wrapAngle(L.estimate().yaw - truth.yaw)), 0.3 * kDeg) << trial;
    EXPECT_LT(std::sqrt(L.covariance()(0, 0)), 0.02);
    EXPECT_LT(std::sqrt(L.covariance()(1, 1)), 0.02);
    EXPECT_LT(std::sqrt(L.covariance()(2, 2)), 0.5 * kDeg);
    EXPECT_GT(up.matchedFraction, 0.95);
  }
}

TEST(Localizer, InACorridorOnlyTheConstrainedDirectionsAreCorrected) {
  const worlds::FloorMap m = corridorMap();
  Localizer L(m, kLaser);
  const Pose2D truth{0.0, 0.1, 0.02};
  const Pose2D start{0.3, -0.05, 0.06};  // 0.3 m ahead, 0.15 m right, 2.3 degrees
  L.reset(start, diag(0.2, 0.05));
  const LocalizationUpdate u = L.correct(rayCast(m, truth, kLaser, 0.01, 3));
  ASSERT_TRUE(u.accepted) << u.reason;
  EXPECT_NEAR(L.estimate().y, truth.y, 0.01);
  EXPECT_NEAR(L.estimate().yaw, truth.yaw, 0.2 * kDeg);
  // x is not observable here: the filter keeps (nearly) its prior and its prior variance.
  EXPECT_NEAR(L.estimate().x, start.x, 0.02);
  EXPECT_GT(std::sqrt(L.covariance()(0, 0)), 0.19);
  EXPECT_LT(std::sqrt(L.covariance()(1, 1)), 0.01);
}

TEST(Localizer, UnknownBoxIsReportedAndDoesNotCorruptTheEstimate) {
  const worlds::FloorMap m = roomMap();
  Localizer L(m, kLaser);
  const Pose2D truth{1.0, 0.0, 0.0};
  L.reset({1.08, 0.06, -0.03}, diag(0.1, 0.05));
  const auto crate = box("crate", "obstacle", 3.3, -0.4, 3.7, 0.2);
  const LocalizationUpdate u = L.correct(rayCast(m, truth, kLaser, 0.01, 8, {crate}));
  ASSERT_TRUE(u.accepted) << u.reason;
  EXPECT_LT(posError(L.estimate(), truth), 0.01);
  ASSERT_GT(L.unexplainedPoints().size(), 20u);
  for (const auto& q : L.unexplainedPoints()) {
    EXPECT_GT(q.x(), 3.25);
    EXPECT_LT(q.x(), 3.75);
    EXPECT_GT(q.y(), -0.45);
    EXPECT_LT(q.y(), 0.25);
  }
  // The next scan without the crate: nothing unexplained.
  EXPECT_TRUE(L.correct(rayCast(m, truth, kLaser, 0.01, 9)).accepted);
  EXPECT_LT(L.unexplainedPoints().size(), 3u);
}

TEST(Localizer, PointsInKnownClutterAreNotUnexplained) {
  const worlds::FloorMap m = roomMap();
  Localizer L(m, kLaser);
  const Pose2D truth{2.0, 0.0, 0.5};
  L.reset(truth, diag(0.02, 0.01));
  // A wide canopy strip south of tub_b with "stems" in it more than outlierDistance from any
  // visible edge: clutter, not unexplained.
  worlds::FloorMap withCanopy = m;
  withCanopy.obstacles.push_back(box("canopy_b", "canopy", 1.0, -1.4, 6.0, -0.6));
  Localizer L2(withCanopy, kLaser);
  L2.reset(truth, diag(0.02, 0.01));
  std::vector<worlds::MapPolygon> stems;
  for (double x = 1.25; x < 6.0; x += 0.5)
    stems.push_back(box("stem", "stem", x - 0.012, -0.75, x + 0.012, -0.726));
  const LaserScan scan = rayCast(m, truth, kLaser, 0.01, 4, stems);
  const LocalizationUpdate u = L2.correct(scan);
  ASSERT_TRUE(u.accepted) << u.reason;
  EXPECT_GT(u.clutterPoints, 5);
  EXPECT_LT(L2.unexplainedPoints().size(), 3u);
  EXPECT_LT(posError(L2.estimate(), truth), 0.01);
  // Without the canopy polygon the same returns are unexplained.
  const LocalizationUpdate u1 = L.correct(scan);
  ASSERT_TRUE(u1.accepted) << u1.reason;
  EXPECT_EQ(u1.clutterPoints, 0);
  // (Stems hit by a single beam are dropped as artefacts: minUnexplainedRun = 2.)
  EXPECT_GE(static_cast<int>(L.unexplainedPoints().size()), u.clutterPoints / 2);
  EXPECT_GT(L.unexplainedPoints().size(), 5u);
  for (const auto& q : L.unexplainedPoints())
    EXPECT_NEAR(q.y(), -0.738, 0.04);
}

// ------------------------------------------------------------------ the twin

const robots::RobotDescription& robot() {
  static const robots::RobotDescription r = robots::loadRobotDescription();
  return r;
}

worlds::LoadedWorld makeWorld(const worlds::GreenhouseSpec& spec, const std::string& tag) {
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("fiore_localization_test_" + tag + "_" + std::to_string(::getpid())))
                              .string();
  worlds::writeWorld(worlds::generateWorld(spec), dir);
  worlds::LoadedWorld w = worlds::loadWorld(dir);
  std::filesystem::remove_all(dir);
  return w;
}

// Two beds of four plants: aisle 0 (the dock's) between the side wall and bed 0.
worlds::GreenhouseSpec smallSpec() {
  worlds::GreenhouseSpec s = worlds::defaultSpec();
  s.name = "localization_small";
  s.beds.count = 2;
  s.beds.plantsPerBed = 4;
  s.obstacles.clear();
  return s;
}

const worlds::LoadedWorld& smallWorld() {
  static const worlds::LoadedWorld w = makeWorld(smallSpec(), "small");
  return w;
}

double threadSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

struct DriveStats {
  double maxError = 0, maxYawError = 0, rmsError = 0;
  double maxOdomError = 0;  // odometry (X_Map_Odom fixed at the start) against the truth
  double finalOdomError = 0;
  double maxMs = 0, meanMs = 0;
  int corrections = 0, accepted = 0;
};

// Closed loop on the ESTIMATE (never the truth): drive along the aisle to x = xFar and back,
// with a proportional controller toward waypoints, correcting at 10 Hz.
DriveStats drive(twin::Twin& t, Localizer& L, double xFar, double y) {
  DriveStats st;
  const Odometry o0 = t.odometry();
  const Pose2D mapOdom0 = compose(t.basePose(), inverse(o0.pose));  // odometry alone
  L.predict(o0);
  const std::vector<Pose2D> waypoints = {{xFar, y, 0.0}, {xFar, y, M_PI}, {0.5, y, M_PI}};
  double sum2 = 0;
  int samples = 0;
  for (const auto& wp : waypoints) {
    for (int step = 0; step < 400; ++step) {
      const Pose2D e = between(L.estimate(), wp);
      if (std::hypot(e.x, e.y) < 0.02 && std::abs(e.yaw) < 0.02) break;
      robots::BaseTwist cmd{std::clamp(1.5 * e.x, -0.5, 0.5), std::clamp(1.5 * e.y, -0.3, 0.3),
                            std::clamp(1.5 * e.yaw, -0.8, 0.8)};
      t.commandTwist(cmd);
      t.advance(0.1);
      L.predict(t.odometry());
      const LaserScan scan = t.laserScan();
      const double c0 = threadSeconds();
      const LocalizationUpdate u = L.correct(scan);
      const double ms = 1e3 * (threadSeconds() - c0);  // CPU: the machine may be shared
      ++st.corrections;
      st.accepted += u.accepted;
      st.maxMs = std::max(st.maxMs, ms);
      st.meanMs += ms;
      const Pose2D truth = t.basePose();
      const double err = posError(L.estimate(), truth);
      st.maxError = std::max(st.maxError, err);
      st.maxYawError = std::max(st.maxYawError, std::abs(wrapAngle(L.estimate().yaw - truth.yaw)));
      sum2 += err * err;
      ++samples;
      const Pose2D odomOnly = compose(mapOdom0, t.odometry().pose);
      st.finalOdomError = posError(odomOnly, truth);
      st.maxOdomError = std::max(st.maxOdomError, st.finalOdomError);
    }
  }
  t.commandTwist({0, 0, 0});
  st.rmsError = std::sqrt(sum2 / std::max(1, samples));
  st.meanMs /= std::max(1, st.corrections);
  return st;
}

// Which map polygon (by kind) each return of a noise-free twin scan lies on, at the true pose.
std::map<std::string, int> returnsByKind(const LaserScan& s, const Pose2D& base, const Pose& X_BL,
                                         const worlds::FloorMap& m) {
  std::map<std::string, int> n;
  for (std::size_t k = 0; k < s.ranges.size(); ++k) {
    const double r = s.ranges[k];
    if (!std::isfinite(r)) {
      ++n["(no return)"];
      continue;
    }
    const double a = s.angleMin + k * s.angleIncrement;
    const Vec3 pb = X_BL * Vec3(r * std::cos(a), r * std::sin(a), 0);
    const Vec2 q = Vec2(base.x, base.y) + Eigen::Rotation2Dd(base.yaw) * Vec2(pb.x(), pb.y());
    std::string kind = "(unmapped)";
    double best = 0.03;
    for (const auto& p : m.obstacles)
      for (std::size_t e = 0; e < p.vertices.size(); ++e) {
        const Vec2 a0 = p.vertices[e], a1 = p.vertices[(e + 1) % p.vertices.size()];
        const double t = std::clamp((q - a0).dot(a1 - a0) / (a1 - a0).squaredNorm(), 0.0, 1.0);
        const double d = (q - a0 - t * (a1 - a0)).norm();
        if (d < best && p.kind != "canopy") best = d, kind = p.kind;
      }
    if (kind == "(unmapped)") {
      for (const auto& p : m.obstacles)
        if (p.kind == "canopy") {
          const Vec2 lo = p.vertices[0], hi = p.vertices[2];
          if (q.x() >= lo.x() && q.x() <= hi.x() && q.y() >= lo.y() && q.y() <= hi.y())
            kind = "(canopy)";
        }
    }
    ++n[kind];
  }
  return n;
}

// At 0.30 m the scan plane grazes the 0.30 m tubs (no returns in the twin); a scanner mounted
// lower sees them. Either way the localizer matches what the scanner sees.
TEST(LocalizerTwin, TheScanPlaneSeesWhatTheLocalizerMatches) {
  const auto& map = smallWorld().data.floorMap;
  for (const double z : {0.30, 0.15}) {
    twin::TwinOptions o;
    o.laser.rangeNoise = 0.0;
    o.laser.X_Base_Laser = Pose(Eigen::Translation3d(0.42, 0.0, z));
    o.loadFlowers = false;
    twin::Twin t(robot(), smallWorld(), o);
    // Between the two beds looking along the aisle toward the dock wall, and in the dock aisle.
    for (const Pose2D truth : {Pose2D{2.5, map.aisles.at(1).yCenter, 2.8}, Pose2D{1.5, 0.0, 0.3}}) {
      t.setBasePose(truth);
      const LaserScan s = t.laserScan();
      const auto kinds = returnsByKind(s, truth, o.laser.X_Base_Laser, map);
      std::printf("[ twin scan ] laser z %.2f at (%.2f, %.2f, %.2f):", z, truth.x, truth.y,
                  truth.yaw);
      for (const auto& [k, c] : kinds)
        std::printf(" %s %d", k.c_str(), c);
      auto count = [&](const char* k) { return kinds.count(k) ? kinds.at(k) : 0; };
      EXPECT_GT(count("wall"), 50);
      EXPECT_EQ(count("(unmapped)"), 0);
      if (z < 0.25) {
        EXPECT_GT(count("tub"), 50);  // below the tub tops
      }
      Localizer L(map, o.laser.X_Base_Laser);
      L.reset(truth, diag(0.01, 0.005));
      const LocalizationUpdate u = L.correct(s);
      std::printf("; localizer: usable %d, matched %.1f %%, clutter %d, unexplained %zu\n",
                  u.usableBeams, 100 * u.matchedFraction, u.clutterPoints,
                  L.unexplainedPoints().size());
      ASSERT_TRUE(u.accepted) << u.reason;
      EXPECT_GT(u.usableBeams, 400);
      EXPECT_GT(u.matchedFraction, 0.9);
      EXPECT_EQ(u.clutterPoints + static_cast<int>(L.unexplainedPoints().size()) +
                    static_cast<int>(std::lround(u.matchedFraction * u.usableBeams)),
                u.usableBeams);
      EXPECT_TRUE(L.unexplainedPoints().empty());
      EXPECT_LT(posError(L.estimate(), truth), 0.005);
    }
  }
}

TEST(LocalizerTwin, DriveAlongTheAisleAndBackWithSlipStaysLocalized) {
  twin::TwinOptions o;
  o.loadFlowers = false;
  o.seed = 3;
  o.base.wheelSlip = 0.08;     // odometry overestimates every distance by 8.7 %
  o.base.wheelNoise = 0.3;     // rad/s per wheel: heading random walk
  o.base.encoderNoise = 0.05;  // rad/s
  twin::Twin t(robot(), smallWorld(), o);
  const Pose2D start{0.0, 0.0, 0.0};  // docked
  t.setBasePose(start);
  Localizer L(smallWorld().data.floorMap, o.laser.X_Base_Laser);
  L.reset(start, diag(0.02, 0.01));
  const auto& aisle = smallWorld().data.floorMap.aisles.at(0);
  const DriveStats st = drive(t, L, aisle.xMax - 1.2, aisle.yCenter);
  std::printf(
      "[ twin drive ] %d corrections (%d accepted): EKF max %.1f mm rms %.1f mm, yaw max %.2f "
      "deg; odometry-only max %.0f mm; correction CPU mean %.3f ms max %.3f ms\n",
      st.corrections, st.accepted, 1e3 * st.maxError, 1e3 * st.rmsError, st.maxYawError / kDeg,
      1e3 * st.maxOdomError, st.meanMs, st.maxMs);
  EXPECT_GT(st.corrections, 50);
  EXPECT_GT(st.accepted, 0.95 * st.corrections);
  // Measured 2.4 mm / 0.04 deg (noise-free map, 1 cm range noise, 541 beams); the bounds leave
  // 4x / 7x margin and are still well inside what the lateral approach needs (a few cm).
  EXPECT_LT(st.maxError, 0.01);
  EXPECT_LT(st.maxYawError, 0.3 * kDeg);
  EXPECT_GT(st.maxOdomError, 5 * st.maxError);
  EXPECT_LT(st.meanMs, 3.0);
}

TEST(LocalizerTwin, ConvergesFromAnInitialErrorInTheGreenhouse) {
  twin::TwinOptions o;
  o.loadFlowers = false;
  twin::Twin t(robot(), smallWorld(), o);
  const auto& map = smallWorld().data.floorMap;
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 6; ++trial) {
    const int aisle = trial % 3;
    const Pose2D truth{1.0 + 2.5 * (0.5 + 0.5 * u(rng)), map.aisles.at(aisle).yCenter,
                       M_PI * u(rng)};
    t.setBasePose(truth);
    const double dir = M_PI * u(rng);
    const Pose2D start{truth.x + 0.2 * std::cos(dir), truth.y + 0.2 * std::sin(dir),
                       truth.yaw + (trial % 2 ? 5.0 : -5.0) * kDeg};
    Localizer L(map, o.laser.X_Base_Laser);
    L.reset(start, diag(0.2, 5.0 * kDeg));
    LocalizationUpdate up;
    for (int k = 0; k < 2; ++k)
      up = L.correct(t.laserScan());
    EXPECT_TRUE(up.accepted) << up.reason;
    EXPECT_LT(posError(L.estimate(), truth), 0.01) << "trial " << trial;
    EXPECT_LT(std::abs(wrapAngle(L.estimate().yaw - truth.yaw)), 0.3 * kDeg) << "trial " << trial;
  }
}

// An unmapped crate in the dock aisle (the twin's runtime obstacle): its returns show up in
// unexplainedPoints() while the base approaches it, and the estimate stays on the truth.
TEST(LocalizerTwin, UnknownCrateInTheAisleIsReportedWhileDriving) {
  twin::TwinOptions o;
  o.loadFlowers = false;
  o.base.wheelSlip = 0.05;
  o.base.wheelNoise = 0.2;
  twin::Twin t(robot(), smallWorld(), o);
  const Vec2 crateCentre(3.2, 0.15), half(0.3, 0.2);
  t.addObstacle("crate", Pose(Eigen::Translation3d(crateCentre.x(), crateCentre.y(), 0.2)),
                Vec3(half.x(), half.y(), 0.2));
  t.setBasePose({0.0, 0.0, 0.0});
  Localizer L(smallWorld().data.floorMap, o.laser.X_Base_Laser);
  L.reset({0.0, 0.0, 0.0}, diag(0.02, 0.01));
  L.predict(t.odometry());
  double maxErr = 0;
  std::size_t maxUnexplained = 0;
  int offCrate = 0;
  while (t.basePose().x < 1.8) {
    t.commandTwist({0.4, 0, 0});
    t.advance(0.1);
    L.predict(t.odometry());
    const LocalizationUpdate u = L.correct(t.laserScan());
    ASSERT_TRUE(u.accepted) << u.reason;
    maxErr = std::max(maxErr, posError(L.estimate(), t.basePose()));
    maxUnexplained = std::max(maxUnexplained, L.unexplainedPoints().size());
    for (const auto& q : L.unexplainedPoints()) {
      const Vec2 d = (q - crateCentre).cwiseAbs() - half;
      offCrate += d.maxCoeff() > 0.05;
    }
    ASSERT_LT(t.time(), 20.0);
  }
  std::printf("[ twin crate ] max error %.1f mm, up to %zu unexplained points, %d off the crate\n",
              1e3 * maxErr, maxUnexplained, offCrate);
  EXPECT_LT(maxErr, 0.01);
  EXPECT_GT(maxUnexplained, 20u);
  EXPECT_EQ(offCrate, 0);
  EXPECT_FALSE(t.baseBumped());
}

}  // namespace
}  // namespace fiore::coordinator
