// Crushed flowers: a free flower pressed between the kinematic platform and the floor is
// crushed at TwinOptions::flowerCrushForce / flowerCrushDepth (twin/README.md, "Crushed
// flowers") instead of reading the hundreds of N a kinematic body squeezing a rigid one into a
// static floor gives; a light touch of the platform leaves it whole.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "core/error.hpp"
#include "robots/kinematics/arm_kinematics.hpp"
#include "tests/twin/cut_util.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {
namespace {

using testing::robotDescription;
using testing::smallWorld;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kSpeed = 0.3;     // m/s, forward
constexpr double kDistance = 2.0;  // m commanded at kSpeed (v t)
constexpr double kOffset = 0.15;   // m, flower left of the base's centreline (under the body)

TwinOptions neverCrushed() {
  TwinOptions o;
  o.flowerCrushForce = o.flowerCrushDepth = kInf;
  return o;
}

// The first aisle-0 flower of the small world that, released alone, comes to rest on the
// aisle floor where the platform can drive over it (lower body beneath, tubs clear).
std::string floorFlower() {
  const auto& world = smallWorld();
  const auto& aisle = world.data.floorMap.aisles.front();
  for (const auto& f : world.data.truth.flowers) {
    if (f.aisle != 0) continue;
    Twin twin(robotDescription(), world);
    twin.releaseFlower(f.id);
    twin.advance(3.0);
    const Vec3 p = twin.flowers()[twin.flowerIndex(f.id)].X_Map_Flower.translation();
    const double y = p.y() - kOffset;
    if (p.z() < 0.06 && y - 0.30 > aisle.driveYMin && y + 0.30 < aisle.driveYMax) return f.id;
  }
  return "";
}

const std::string& theFloorFlower() {
  static const std::string id = floorFlower();
  return id;
}

struct DriveOver {
  FlowerState before, after;    // on the floor before the drive, at the end
  Vec3 atCrush = Vec3::Zero();  // the flower where it was crushed (map)
  double peak = 0;              // N, the platform's contacts with the flower
  double depth = 0;             // m
  std::string link;             // the robot link of the peak
  Pose2D start, end;            // base
  bool bumped = false;
  double time = 0;
  std::vector<ContactRecord> contacts;
};

// Drops the flower, lets it settle on the floor, then drives the base over it: kDistance at
// kSpeed along +x, the flower kOffset left of the centreline (under the lower body).
DriveOver driveOver(const TwinOptions& o, const std::string& id) {
  Twin twin(robotDescription(), smallWorld(), o);
  const int i = twin.flowerIndex(id);
  twin.releaseFlower(id);
  twin.advance(3.0);
  DriveOver r;
  r.before = twin.flowers()[i];
  const Vec3 p = r.before.X_Map_Flower.translation();
  r.start = {p.x() - 1.0, p.y() - kOffset, 0.0};
  twin.setBasePose(r.start);
  twin.commandTwist({kSpeed, 0.0, 0.0});
  const auto n = static_cast<int>(std::lround(kDistance / kSpeed / o.timeStep));
  for (int k = 0; k < n; ++k) {
    const bool was = twin.flowers()[i].crushed;
    twin.step();
    if (!was && twin.flowers()[i].crushed) r.atCrush = twin.flowers()[i].X_Map_Flower.translation();
  }
  twin.commandTwist({0.0, 0.0, 0.0});
  twin.advance(1.0);
  r.after = twin.flowers()[i];
  r.end = twin.basePose();
  r.bumped = twin.baseBumped();
  r.time = twin.time();
  r.contacts = twin.contacts();
  const auto& M = robotDescription().model;
  for (const auto& c : r.contacts) {
    if (c.object != id) continue;
    const auto l = M.findLink(c.robotLink);
    EXPECT_TRUE(l.has_value()) << c.robotLink;
    if (c.maxForce > r.peak) r.link = c.robotLink;
    r.peak = std::max(r.peak, c.maxForce);
    r.depth = std::max(r.depth, c.maxPenetration);
  }
  return r;
}

TEST(TwinCrush, BadCrushOptionsAreRejected) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (double bad : {0.0, -1.0, nan}) {
    TwinOptions a, b;
    a.flowerCrushForce = bad;
    b.flowerCrushDepth = bad;
    for (const auto& o : {a, b}) {
      try {
        Twin twin(robotDescription(), smallWorld(), o);
        ADD_FAILURE() << "accepted " << bad;
      } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
        EXPECT_NE(std::string(e.what()).find("crush"), std::string::npos) << e.what();
      }
    }
  }
}

// The mission's artefact: a fallen flower under the 5 cm ground clearance of the kinematic
// chassis read 273-1557 N. Crushed at the bound, it reads at most the bound and the base
// drives on as commanded.
TEST(TwinCrush, AFlowerDrivenOverOnTheFloorIsCrushedAndTheBaseDrivesOn) {
  const std::string& id = theFloorFlower();
  ASSERT_FALSE(id.empty()) << "no flower of the small world falls onto the aisle floor";
  const TwinOptions real;
  const DriveOver r = driveOver(real, id);
  EXPECT_LT(r.before.X_Map_Flower.translation().z(), 0.06) << "not on the floor";
  EXPECT_FALSE(r.before.crushed);
  EXPECT_TRUE(r.after.crushed);
  EXPECT_GT(r.after.crushedAt, 3.0);
  EXPECT_LT(r.after.crushedAt, r.time);
  EXPECT_EQ(r.after.status, FlowerStatus::kFree) << "the status stays (cut, on the floor)";
  EXPECT_TRUE(r.after.cut);
  EXPECT_EQ(r.link, "base_link");
  EXPECT_GT(r.peak, 1.0) << "the platform never pressed the flower";
  EXPECT_LE(r.peak, real.flowerCrushForce);
  // Flattened where it was crushed: no kick out of the squeeze, no fall through the floor.
  EXPECT_LT((r.after.X_Map_Flower.translation() - r.atCrush).norm(), 0.03);
  EXPECT_GT(r.after.X_Map_Flower.translation().z(), -0.005);
  EXPECT_LT(r.after.X_Map_Flower.translation().z(), 0.06);
  // The base drove on as commanded: v t (the start ramp loses v^2 / (2 a), the stop ramp
  // after it gains as much back).
  EXPECT_FALSE(r.bumped);
  EXPECT_NEAR(r.end.x - r.start.x, kDistance, 0.01);
  EXPECT_NEAR(r.end.y, r.start.y, 1e-9);
  // Without the crush model the same drive reads the solver's unbounded squeeze.
  const DriveOver rigid = driveOver(neverCrushed(), id);
  EXPECT_FALSE(rigid.after.crushed);
  EXPECT_GT(rigid.peak, 100.0) << "the drive does not squeeze the flower";
}

// The depth bound alone (force unbounded): a platform staying deeper than it in the flower
// crushes it.
TEST(TwinCrush, ThePlatformStayingDeepInAFlowerCrushesIt) {
  const std::string& id = theFloorFlower();
  ASSERT_FALSE(id.empty());
  TwinOptions o;
  o.flowerCrushForce = kInf;
  o.flowerCrushDepth = 0.002;
  const DriveOver r = driveOver(o, id);
  EXPECT_TRUE(r.after.crushed);
  EXPECT_GT(r.depth, o.flowerCrushDepth);
  EXPECT_LT(r.depth, 0.01);
}

// A light touch: a flower dropped onto the deck stays on it while the base drives and stops;
// the platform carries its weight and drags it, far below the crush bound.
TEST(TwinCrush, AFlowerCarriedOnTheDeckStaysWhole) {
  const auto& world = smallWorld();
  const worlds::FlowerTruth* pick = testing::highOpenMaleInAisle0(world);
  ASSERT_NE(pick, nullptr);
  Twin twin(robotDescription(), world);
  const Vec3 com = 0.5 * (pick->peduncleStart + pick->center);
  const Vec3 deck(0.02, 0.22, 0.40);  // a free patch of the deck (plants_test.cpp)
  twin.setBasePose({com.x() - deck.x(), com.y() - deck.y(), 0.0});
  twin.releaseFlower(pick->id);
  twin.advance(3.0);
  const int i = twin.flowerIndex(pick->id);
  ASSERT_NEAR(twin.flowers()[i].X_Map_Flower.translation().z(), 0.42, 0.06) << "not on the deck";
  const double x0 = twin.basePose().x;
  twin.commandTwist({0.2, 0.0, 0.0});  // along the aisle, accelerating, then braking
  twin.advance(1.5);
  twin.commandTwist({0.0, 0.0, 0.0});
  twin.advance(1.0);
  const FlowerState& st = twin.flowers()[i];
  EXPECT_FALSE(st.crushed);
  EXPECT_LT(st.crushedAt, 0.0);
  EXPECT_FALSE(twin.baseBumped());
  EXPECT_GT(twin.basePose().x - x0, 0.3);
  EXPECT_NEAR(st.X_Map_Flower.translation().z(), 0.42, 0.06) << "fell off the deck";
  double peak = 0, last = -1;
  for (const auto& c : twin.contacts())
    if (c.object == pick->id) {
      peak = std::max(peak, c.maxForce);
      last = std::max(last, c.lastTime);
    }
  EXPECT_GE(last, twin.time() - 1e-9) << "the deck does not carry the flower";
  EXPECT_GT(peak, 0.0);
  EXPECT_LT(peak, 0.2 * twin.options().flowerCrushForce);
}

TEST(TwinCrush, DrivingOverAFlowerIsDeterministic) {
  const std::string& id = theFloorFlower();
  ASSERT_FALSE(id.empty());
  const TwinOptions o;
  const DriveOver a = driveOver(o, id), b = driveOver(o, id);
  ASSERT_TRUE(a.after.crushed);
  EXPECT_EQ(a.after.crushedAt, b.after.crushedAt);
  const Vec3 pa = a.after.X_Map_Flower.translation(), pb = b.after.X_Map_Flower.translation();
  EXPECT_EQ(std::memcmp(pa.data(), pb.data(), sizeof(double) * 3), 0);
  EXPECT_EQ(a.end.x, b.end.x);
  ASSERT_EQ(a.contacts.size(), b.contacts.size());
  for (std::size_t k = 0; k < a.contacts.size(); ++k) {
    EXPECT_EQ(a.contacts[k].object, b.contacts[k].object);
    EXPECT_EQ(a.contacts[k].maxForce, b.contacts[k].maxForce);
    EXPECT_EQ(a.contacts[k].steps, b.contacts[k].steps);
  }
}

// A peduncle stub left on the stem is as strong as the peduncle: the wrist pressed into it
// (tool moved 5 cm towards the bed after the cut) bends it off at peduncleBreakForce; a stub
// as rigid as the stem (unbreakable peduncle) holds the wrist's motors, reading far more.
TEST(TwinCrush, AStubPressedByTheArmBendsOffAtThePeduncleStrength) {
  using namespace testing::cut;
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Pose X_Map_Tool = cutToolPose(*f, kOnTarget);
  X_Map_Tool.translation() += 0.05 * X_Map_Tool.linear().col(2);
  const auto sols = armSolutionsAt(*on, X_Map_Tool);
  ASSERT_FALSE(sols.empty());
  struct Pressed {
    double peak = 0;
    int steps = 0;
    bool stubVisible = false;
  };
  auto press = [&](const TwinOptions& o) {
    Twin twin(robotDescription(), smallWorld(), o);
    placeAt(twin, *on);
    twin.advance(0.2);
    twin.commandCutter(true);
    twin.advance(0.6);
    EXPECT_TRUE(twin.cutEvents().back().success);
    twin.commandCutter(false);
    twin.advance(0.3);
    twin.commandArmPositions(sols.front().q);
    twin.advance(1.5);
    Pressed p;
    for (const auto& c : twin.contacts())
      if (c.object == f->id + "_stub") {
        p.peak = std::max(p.peak, c.maxForce);
        p.steps += c.steps;
      }
    const double cutAt = twin.flowers()[twin.flowerIndex(f->id)].cutAt;
    for (const auto& v : twin.visualItems())
      if (v.instance == f->peduncleLink && v.visible &&
          std::abs(v.geometry->shape.length - cutAt) < 1e-9)
        p.stubVisible = true;
    return p;
  };
  const TwinOptions real;
  const Pressed bent = press(real);
  EXPECT_GT(bent.steps, 0) << "the wrist never touched the stub";
  EXPECT_LE(bent.peak, real.peduncleBreakForce);
  EXPECT_GT(bent.peak, 0.5 * real.peduncleBreakForce);
  EXPECT_FALSE(bent.stubVisible) << "the stub bent off but is still drawn";
  TwinOptions rigid;
  rigid.peduncleBreakForce = rigid.peduncleBreakTorque = kInf;
  const Pressed held = press(rigid);
  EXPECT_TRUE(held.stubVisible);
  EXPECT_GT(held.peak, 4.0 * real.peduncleBreakForce) << "the wrist does not press the stub";
}

}  // namespace
}  // namespace fiore::twin
