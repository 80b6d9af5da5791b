// Fault plan parsing, the mission config file and the camera fault decorators.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <random>
#include <sstream>

#include "coordinator/mission/faults.hpp"
#include "core/error.hpp"

using namespace fiore;
using namespace fiore::coordinator;

namespace {

ErrorCode codeOf(const std::function<void()>& f, std::string* what = nullptr) {
  try {
    f();
  } catch (const Error& e) {
    if (what) *what = e.what();
    return e.code();
  }
  ADD_FAILURE() << "no fiore::Error thrown";
  return ErrorCode::kInternal;
}

std::vector<std::string> words(const std::string& s) {
  std::istringstream is(s);
  std::vector<std::string> out;
  for (std::string w; is >> w;)
    out.push_back(w);
  return out;
}

// A camera returning a fixed image: left half leaf green, right half grey wall; depth 0.6 m.
class FakeCamera final : public CameraInterface {
 public:
  FakeCamera() {
    img.colorIntrinsics = {320, 240, 300, 300, 160, 120};
    img.depthIntrinsics = {160, 120, 150, 150, 80, 60};
    img.color.resize(320 * 240 * 3);
    for (int v = 0; v < 240; ++v)
      for (int u = 0; u < 320; ++u) {
        std::uint8_t* p = &img.color[(v * 320 + u) * 3];
        if (u < 160) {
          p[0] = 40, p[1] = 120, p[2] = 35;
        } else {
          p[0] = p[1] = p[2] = 128;
        }
      }
    img.depth.assign(160 * 120, 0.6f);
  }
  CameraIntrinsics colorIntrinsics() const override { return img.colorIntrinsics; }
  CameraIntrinsics depthIntrinsics() const override { return img.depthIntrinsics; }
  RgbdImage capture() override {
    ++captures;
    return img;
  }
  RgbdImage img;
  int captures = 0;
};

bool yellow(const std::uint8_t* p) {
  return p[0] > 200 && p[1] > 170 && p[2] < 60;
}

}  // namespace

TEST(Faults, EachFaultWithDefaultsAndValues) {
  FaultPlan p = parseFaults({"grasp-slip", "cut-failure:0.25", "false-positive:1", "frame-drop:0.1",
                             "odometry-drift", "blocked-aisle:4.5,-1.25", "planner-timeout:7"});
  EXPECT_DOUBLE_EQ(p.graspSlip, kDefaultGraspSlip);
  EXPECT_DOUBLE_EQ(p.cutFailure, 0.25);
  EXPECT_DOUBLE_EQ(p.falsePositive, 1.0);
  EXPECT_DOUBLE_EQ(p.frameDrop, 0.1);
  EXPECT_DOUBLE_EQ(p.odometrySlip, kDefaultOdometrySlip);
  ASSERT_TRUE(p.blockedAisle);
  ASSERT_TRUE(p.blockedAt.has_value());
  EXPECT_DOUBLE_EQ(p.blockedAt->x(), 4.5);
  EXPECT_DOUBLE_EQ(p.blockedAt->y(), -1.25);
  EXPECT_EQ(p.plannerTimeouts, 7);
  EXPECT_FALSE(p.empty());
  EXPECT_TRUE(parseFaults({}).empty());
  EXPECT_EQ(parseFaults({}).describe(), "none");
  const FaultPlan b = parseFaults({"blocked-aisle"});
  EXPECT_TRUE(b.blockedAisle);
  EXPECT_FALSE(b.blockedAt.has_value());
  EXPECT_EQ(parseFaults({"planner-timeout"}).plannerTimeouts, kDefaultPlannerTimeouts);
  // "none" adds nothing (`fiore run --resume --fault none` clears the journaled faults).
  EXPECT_TRUE(parseFaults({"none"}).empty());
  EXPECT_EQ(parseFaults({" none "}).describe(), "none");
  const FaultPlan n = parseFaults({"none", "grasp-slip:0.2"});
  EXPECT_DOUBLE_EQ(n.graspSlip, 0.2);
}

TEST(Faults, DescribeRoundTrips) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.01, 1.0);
  for (int k = 0; k < 50; ++k) {
    FaultPlan p;
    if (rng() % 2) p.graspSlip = u(rng);
    if (rng() % 2) p.cutFailure = u(rng);
    if (rng() % 2) p.falsePositive = u(rng);
    if (rng() % 2) p.frameDrop = u(rng);
    if (rng() % 2) p.odometrySlip = 0.5 * u(rng);
    if (rng() % 2) p.plannerTimeouts = 1 + static_cast<int>(rng() % 20);
    if (rng() % 2) {
      p.blockedAisle = true;
      if (rng() % 2) p.blockedAt = Vec2(10 * u(rng), -u(rng));
    }
    std::vector<std::string> w = words(p.describe());
    if (p.empty()) {
      EXPECT_EQ(w, std::vector<std::string>{"none"});
      w.clear();
    }
    const FaultPlan q = parseFaults(w);
    EXPECT_NEAR(q.graspSlip, p.graspSlip, 1e-5);
    EXPECT_NEAR(q.cutFailure, p.cutFailure, 1e-5);
    EXPECT_NEAR(q.falsePositive, p.falsePositive, 1e-5);
    EXPECT_NEAR(q.frameDrop, p.frameDrop, 1e-5);
    EXPECT_NEAR(q.odometrySlip, p.odometrySlip, 1e-5);
    EXPECT_EQ(q.plannerTimeouts, p.plannerTimeouts);
    EXPECT_EQ(q.blockedAisle, p.blockedAisle);
    EXPECT_EQ(q.blockedAt.has_value(), p.blockedAt.has_value());
    if (p.blockedAt) {
      EXPECT_NEAR((*q.blockedAt - *p.blockedAt).norm(), 0.0, 1e-4);
    }
  }
}

TEST(Faults, MalformedStringsAreNamedErrors) {
  std::string what;
  EXPECT_EQ(codeOf([] { parseFaults({"gravity"}); }, &what), ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("unknown fault 'gravity'"), std::string::npos) << what;
  EXPECT_NE(what.find("grasp-slip"), std::string::npos) << what;  // lists the known ones
  EXPECT_EQ(codeOf([] { parseFaults({"grasp-slip:abc"}); }, &what), ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("not a number"), std::string::npos) << what;
  EXPECT_EQ(codeOf([] { parseFaults({"grasp-slip:1.5"}); }, &what), ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("(0, 1]"), std::string::npos) << what;
  EXPECT_EQ(codeOf([] { parseFaults({"cut-failure:0"}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseFaults({"frame-drop:"}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseFaults({"frame-drop:0.2x"}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseFaults({"false-positive:nan"}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseFaults({"odometry-drift:0.9"}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseFaults({"blocked-aisle:3"}); }, &what), ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("x,y"), std::string::npos) << what;
  EXPECT_EQ(codeOf([] { parseFaults({"blocked-aisle:3,b"}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseFaults({"planner-timeout:2.5"}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseFaults({"planner-timeout:0"}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf(
                [] {
                  parseFaults({"grasp-slip", "grasp-slip:0.2"});
                },
                &what),
            ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("twice"), std::string::npos) << what;
  EXPECT_EQ(codeOf([] { parseFaults({""}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseFaults({"none:1"}); }, &what), ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("'none' takes no value"), std::string::npos) << what;
}

TEST(MissionConfig, ParsesAndRejects) {
  const MissionConfig c = parseMissionConfigText(
      R"({"faults": ["grasp-slip:0.4", "blocked-aisle"], "max_plants": 3,
          "battery": {"capacity_wh": 5, "initial_state_of_charge": 0.4},
          "low_battery": 0.3, "seed": 9})",
      "cfg.json");
  EXPECT_DOUBLE_EQ(c.faults.graspSlip, 0.4);
  EXPECT_TRUE(c.faults.blockedAisle);
  EXPECT_EQ(c.faultTexts.size(), 2u);
  EXPECT_EQ(*c.maxPlants, 3);
  EXPECT_DOUBLE_EQ(*c.batteryCapacityWh, 5.0);
  EXPECT_DOUBLE_EQ(*c.initialStateOfCharge, 0.4);
  EXPECT_DOUBLE_EQ(*c.lowBattery, 0.3);
  EXPECT_EQ(*c.seed, 9u);
  EXPECT_FALSE(parseMissionConfigText("{}", "empty").maxPlants.has_value());
  std::string what;
  EXPECT_EQ(codeOf([] { parseMissionConfigText("{\"faults\": [", "x.json"); }),
            ErrorCode::kParseError);
  EXPECT_EQ(codeOf([] { parseMissionConfigText(R"({"fautls": []})", "x.json"); }, &what),
            ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("fautls"), std::string::npos);
  EXPECT_NE(what.find("known"), std::string::npos);
  EXPECT_EQ(codeOf([] { parseMissionConfigText(R"({"faults": ["warp:1"]})", "x.json"); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseMissionConfigText(R"({"faults": "grasp-slip"})", "x.json"); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseMissionConfigText(R"({"max_plants": -1})", "x.json"); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseMissionConfigText(R"({"battery": {"capacity": 1}})", "x.json"); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseMissionConfigText(R"({"low_battery": 0.95})", "x.json"); }),
            ErrorCode::kInvalidArgument);
  const MissionConfig m =
      parseMissionConfigText(R"({"pair_plants_within": 0, "retry_shifted": false})", "m.json");
  EXPECT_DOUBLE_EQ(*m.pairPlantsWithin, 0.0);
  EXPECT_FALSE(*m.retryShifted);
  EXPECT_FALSE(parseMissionConfigText("{}", "empty").pairPlantsWithin.has_value());
  EXPECT_EQ(codeOf([] { parseMissionConfigText(R"({"pair_plants_within": -0.1})", "x.json"); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseMissionConfigText(R"({"pair_plants_within": "0.6"})", "x.json"); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseMissionConfigText(R"({"retry_shifted": 1})", "x.json"); }),
            ErrorCode::kInvalidArgument);
  EXPECT_DOUBLE_EQ(
      *parseMissionConfigText(R"({"approach_stand_off": 0.2})", "s.json").approachStandOff, 0.2);
  EXPECT_FALSE(parseMissionConfigText("{}", "empty").approachStandOff.has_value());
  for (const char* bad : {R"({"approach_stand_off": 0.01})", R"({"approach_stand_off": 0.51})",
                          R"({"approach_stand_off": "0.2"})", R"({"approach_stand_off": null})"})
    EXPECT_EQ(codeOf([bad] { parseMissionConfigText(bad, "x.json"); }), ErrorCode::kInvalidArgument)
        << bad;
  EXPECT_EQ(codeOf([] { parseMissionConfigText("[1, 2]", "x.json"); }),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(codeOf([] { parseMissionConfigFile("/nonexistent/fiore_mission.json"); }),
            ErrorCode::kFileNotFound);
}

TEST(FaultyCamera, FrameDropRateMatchesProbability) {
  FakeCamera inner;
  for (double p : {0.0, 0.2, 1.0}) {
    FaultyCamera cam(inner, p, 0.0, 42);
    int dropped = 0;
    const int n = 2000;
    for (int k = 0; k < n; ++k) {
      try {
        cam.capture();
      } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kNoSolution);
        ++dropped;
      }
    }
    EXPECT_EQ(cam.dropped(), dropped);
    // Binomial: 5 sigma.
    const double sigma = std::sqrt(n * p * (1 - p));
    EXPECT_NEAR(dropped, n * p, 5 * sigma + 1e-9) << p;
  }
  EXPECT_EQ(codeOf([&] { FaultyCamera c(inner, 1.5, 0, 1); }), ErrorCode::kInvalidArgument);
}

TEST(FaultyCamera, FalseFlowerIsPaintedOnLeafOnly) {
  FakeCamera inner;
  FaultyCamera cam(inner, 0.0, 1.0, 5);
  for (int k = 0; k < 20; ++k) {
    const RgbdImage img = cam.capture();
    int yellowPx = 0, yellowOnWall = 0;
    for (int v = 0; v < 240; ++v)
      for (int u = 0; u < 320; ++u)
        if (yellow(&img.color[(v * 320 + u) * 3])) {
          ++yellowPx;
          if (u >= 160) ++yellowOnWall;
        }
    // A bloom of 4 cm at 0.6 m with fx 300: radius 20 px -> about pi 20^2 = 1257 px, of which
    // the outer rim may fall off the leaf (the probes need 10 of 12 rim points on the leaf).
    EXPECT_GT(yellowPx, 600) << k;
    EXPECT_LT(yellowPx, 1400) << k;
    EXPECT_LT(yellowOnWall, yellowPx / 4) << k;
    EXPECT_EQ(img.depth, inner.img.depth);  // depth untouched: localized on the leaf
  }
  EXPECT_EQ(cam.painted(), 20);
}

TEST(FaultyCamera, NoLeafNoBlob) {
  FakeCamera inner;
  for (std::size_t i = 0; i < inner.img.color.size(); ++i)
    inner.img.color[i] = 128;
  std::mt19937_64 rng(1);
  RgbdImage img = inner.img;
  EXPECT_FALSE(paintFalseFlower(img, rng));
  EXPECT_EQ(img.color, inner.img.color);
  RgbdImage empty;
  EXPECT_FALSE(paintFalseFlower(empty, rng));
}

// ------------------------------------------------------------------ arm-stuck (interlock fault)

TEST(Faults, ArmStuckParsesRoundTripsAndRejectsBadValues) {
  EXPECT_EQ(parseFaults({"arm-stuck"}).armStuckAfter, kDefaultArmStuckAfter);
  const FaultPlan p = parseFaults({"arm-stuck:17", "grasp-slip:0.25"});
  EXPECT_EQ(p.armStuckAfter, 17);
  EXPECT_FALSE(p.empty());
  EXPECT_FALSE(parseFaults({"arm-stuck:1"}).empty());
  const FaultPlan q = parseFaults(words(p.describe()));
  EXPECT_EQ(q.armStuckAfter, 17);
  EXPECT_DOUBLE_EQ(q.graspSlip, 0.25);
  EXPECT_EQ(q.describe(), p.describe());
  std::string what;
  for (const char* bad : {"arm-stuck:0", "arm-stuck:-3", "arm-stuck:2.5", "arm-stuck:x",
                          "arm-stuck:100001", "arm-stuck:"})
    EXPECT_EQ(codeOf([&] { parseFaults({bad}); }), ErrorCode::kInvalidArgument) << bad;
  EXPECT_EQ(codeOf(
                [] {
                  parseFaults({"arm-stuck", "arm-stuck:3"});
                },
                &what),
            ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("twice"), std::string::npos) << what;
  EXPECT_EQ(codeOf([] { parseFaults({"arm-stick"}); }, &what), ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("arm-stuck"), std::string::npos) << "the known names list it: " << what;
}

namespace {
// An arm that records what reaches it.
class RecordingArm final : public ArmInterface {
 public:
  std::vector<std::string> jointNames() const override { return {"a", "b"}; }
  JointState jointState() const override {
    JointState s;
    s.names = jointNames();
    s.positions = q;
    return s;
  }
  void commandPositions(const std::vector<double>& p) override {
    q = p;
    ++positions;
  }
  void commandVelocities(const std::vector<double>&) override { ++velocities; }
  void executeTrajectory(const JointTrajectory& t) override {
    if (!t.points.empty()) q = t.points.back().positions;
    ++trajectories;
    active = true;
  }
  bool trajectoryActive() const override { return active; }
  void stop() override {
    active = false;
    ++stops;
  }
  std::vector<double> q{0.0, 0.0};
  int positions = 0, velocities = 0, trajectories = 0, stops = 0;
  bool active = false;
};
JointTrajectory to(double a, double b) {
  JointTrajectory t;
  t.jointNames = {"a", "b"};
  JointTrajectoryPoint p;
  p.positions = {a, b};
  t.points.push_back(p);
  return t;
}
}  // namespace

TEST(Faults, StuckArmObeysTheFirstTrajectoriesThenHoldsWhereItIs) {
  std::mt19937 rng(5);
  for (int n = 1; n <= 6; ++n) {
    RecordingArm inner;
    StuckArm arm(inner, n);
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<double> last;
    for (int k = 0; k < n; ++k) {
      const double a = u(rng), b = u(rng);
      if (k == 0) arm.commandPositions({b, a});  // obeyed too before the n-th trajectory
      arm.executeTrajectory(to(a, b));
      last = {a, b};
      EXPECT_TRUE(arm.trajectoryActive()) << "trajectory " << k << " of " << n << " passes";
      arm.stop();
    }
    EXPECT_FALSE(arm.stuck());
    EXPECT_EQ(inner.trajectories, n);
    // From now on nothing moves it.
    arm.executeTrajectory(to(2.0, 2.0));
    arm.commandPositions({3.0, 3.0});
    arm.commandVelocities({1.0, 1.0});
    EXPECT_TRUE(arm.stuck());
    EXPECT_FALSE(arm.trajectoryActive());
    EXPECT_EQ(arm.ignored(), 3);
    EXPECT_EQ(inner.trajectories, n);
    EXPECT_EQ(inner.positions, 1);
    EXPECT_EQ(inner.velocities, 0);
    EXPECT_EQ(arm.jointState().positions, last) << "measurements show where it stays";
    arm.stop();
    EXPECT_EQ(inner.stops, n + 1) << "stop always passes";
  }
}
