// The peduncle's strength: a hanging flower carries a load at its stem joint up to the break
// force / moment (TwinOptions), above it tears off; the measured load matches statics; a
// flower pressed by the arm tears before its recorded contact force leaves a physical range.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <optional>
#include <random>

#include "core/error.hpp"
#include "tests/twin/cut_util.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {
namespace {

using testing::robotDescription;
using testing::smallWorld;
using namespace testing::cut;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Centre of mass of a flower (peduncle + bloom links) in its peduncle frame, from the plant
// model's inertials alone (independent of the twin's bodies).
Vec3 comInPeduncleFrame(const worlds::FlowerTruth& f, const FlowerState& st, double* mass) {
  const auto& world = smallWorld();
  const Pose X_Ped_Flower = st.X_Map_Peduncle.inverse() * st.X_Map_Flower;
  double m = 0;
  Vec3 mc = Vec3::Zero();
  for (std::size_t i = 0; i < world.models.size(); ++i) {
    if (world.data.models[i].name != f.model) continue;
    for (const auto& l : world.models[i].links) {
      if (!l.inertial) continue;
      if (l.name == f.peduncleLink) {
        m += l.inertial->mass;
        mc += l.inertial->mass * l.inertial->X_LinkInertia.translation();
      } else if (l.name == f.link) {
        m += l.inertial->mass;
        mc += l.inertial->mass * (X_Ped_Flower * l.inertial->X_LinkInertia.translation());
      }
    }
  }
  if (mass) *mass = m;
  return mc / m;
}

// Male open flowers of the small world, shuffled under a fixed seed.
std::vector<const worlds::FlowerTruth*> someFlowers(std::size_t n, unsigned seed) {
  std::vector<const worlds::FlowerTruth*> all;
  for (const auto& f : smallWorld().data.truth.flowers)
    if (f.type == worlds::FlowerType::kMaleOpen) all.push_back(&f);
  std::mt19937 rng(seed);
  std::shuffle(all.begin(), all.end(), rng);
  if (all.size() > n) all.resize(n);
  return all;
}

struct PullResult {
  FlowerState state;
  Vec3 force = Vec3::Zero();   // applied, map
  Vec3 moment = Vec3::Zero();  // expected at the stem from statics: (c - p) x F
};

// Pulls flower f at its centre of mass with `magnitude` N along `dir(state)`, ramped up over
// 0.3 s (quasi-static: no overshoot of the bending spring) and held until `seconds`, the arm
// parked at home (nothing else touches it).
template <class Dir>
PullResult pull(const TwinOptions& options, const worlds::FlowerTruth& f, double magnitude, Dir dir,
                double seconds) {
  Twin twin(robotDescription(), smallWorld(), options);
  const int i = twin.flowerIndex(f.id);
  const Vec3 F = magnitude * dir(twin.flowers()[i]);
  const int ramp = 72;
  for (int k = 1; k <= ramp; ++k) {
    twin.applyFlowerForce(f.id, (double(k) / ramp) * F);
    twin.step();
  }
  twin.advance(seconds - ramp * twin.options().timeStep);
  PullResult r;
  r.state = twin.flowers()[i];
  r.force = F;
  const Vec3 c = r.state.X_Map_Peduncle * comInPeduncleFrame(f, r.state, nullptr);
  r.moment = (c - r.state.X_Map_Peduncle.translation()).cross(F);
  return r;
}

Vec3 alongPeduncle(const FlowerState& s) {
  return s.X_Map_Peduncle.linear().col(2);
}
Vec3 acrossPeduncle(const FlowerState& s) {
  const Vec3 z = s.X_Map_Peduncle.linear().col(2);
  return z.cross(Vec3::UnitZ()).normalized();
}

TEST(TwinPeduncle, BadStrengthOptionsAreRejected) {
  for (auto set : {+[](TwinOptions& o) { o.peduncleBreakForce = 0; },
                   +[](TwinOptions& o) { o.peduncleBreakForce = NAN; },
                   +[](TwinOptions& o) { o.peduncleBreakTorque = -1; },
                   +[](TwinOptions& o) { o.peduncleBendStiffness = 0; },
                   +[](TwinOptions& o) { o.peduncleBendStiffness = kInf; }}) {
    TwinOptions o;
    o.loadFlowers = false;
    set(o);
    EXPECT_THROW(Twin(robotDescription(), smallWorld(), o), Error);
  }
  TwinOptions never;
  never.loadFlowers = false;
  never.peduncleBreakForce = never.peduncleBreakTorque = kInf;  // an unbreakable peduncle
  EXPECT_NO_THROW(Twin(robotDescription(), smallWorld(), never));
}

// Tension along the peduncle: the stem joint carries exactly the pull (statics, |F|) up to the
// break force; above it the flower tears off. The moment test is off (infinite) here.
TEST(TwinPeduncle, APullBelowTheBreakForceHoldsAndAboveItTears) {
  TwinOptions o;
  o.peduncleBreakTorque = kInf;
  for (const auto* f : someFlowers(2, 7)) {
    SCOPED_TRACE(f->id);
    const PullResult hold = pull(o, *f, 0.7 * o.peduncleBreakForce, alongPeduncle, 0.6);
    EXPECT_EQ(hold.state.status, FlowerStatus::kAttached);
    EXPECT_FALSE(hold.state.torn);
    EXPECT_NEAR(hold.state.peduncleForce, hold.force.norm(), 0.03 * hold.force.norm());
    EXPECT_LT(hold.state.maxPeduncleForce, o.peduncleBreakForce);
    const PullResult tear = pull(o, *f, 1.3 * o.peduncleBreakForce, alongPeduncle, 0.6);
    EXPECT_EQ(tear.state.status, FlowerStatus::kTorn);
    EXPECT_TRUE(tear.state.torn);
    // It tears as the ramp passes the break force (1/1.3 of the way, 0.23 s) plus at most
    // the 50 ms the mean lags.
    EXPECT_GT(tear.state.tornAt, 0.3 / 1.3);
    EXPECT_LT(tear.state.tornAt, 0.3 / 1.3 + 0.06);
    EXPECT_LT(tear.state.maxPeduncleForce, 1.1 * o.peduncleBreakForce);
    EXPECT_FALSE(tear.state.cut);
    // Pulled away from the stem once free.
    const Vec3 moved = tear.state.X_Map_Peduncle.translation() - f->peduncleStart;
    EXPECT_GT(moved.dot(f->peduncleAxis), 0.05);
  }
}

// A pull across the peduncle bends it: the moment at the stem is (c - p) x F (statics, from
// the model's inertials), and the flower tears once that exceeds the break moment.
TEST(TwinPeduncle, BendingBelowTheBreakMomentHoldsAndAboveItTears) {
  TwinOptions o;
  o.peduncleBreakForce = kInf;
  for (const auto* f : someFlowers(2, 11)) {
    SCOPED_TRACE(f->id);
    FlowerState s0;
    {
      Twin twin(robotDescription(), smallWorld(), o);
      s0 = twin.flowers()[twin.flowerIndex(f->id)];
    }
    const double lever = comInPeduncleFrame(*f, s0, nullptr).norm();
    ASSERT_GT(lever, 0.02);
    const double fBreak = o.peduncleBreakTorque / lever;
    const PullResult hold = pull(o, *f, 0.6 * fBreak, acrossPeduncle, 1.0);
    EXPECT_EQ(hold.state.status, FlowerStatus::kAttached);
    EXPECT_NEAR(hold.state.peduncleTorque, hold.moment.norm(), 0.03 * hold.moment.norm());
    // The force at the joint balances the pull as well.
    EXPECT_NEAR(hold.state.peduncleForce, hold.force.norm(), 0.03 * hold.force.norm());
    // Bent by the spring: M = k theta within the joint's elastic range.
    const double bend = std::acos(
        std::clamp(hold.state.X_Map_Peduncle.linear().col(2).dot(s0.X_Map_Peduncle.linear().col(2)),
                   -1.0, 1.0));
    EXPECT_NEAR(bend, hold.state.peduncleTorque / o.peduncleBendStiffness, 0.1 * bend);
    const PullResult tear = pull(o, *f, 1.5 * fBreak, acrossPeduncle, 1.0);
    EXPECT_EQ(tear.state.status, FlowerStatus::kTorn);
    EXPECT_TRUE(tear.state.torn);
    EXPECT_LE(tear.state.maxPeduncleTorque, 1.1 * o.peduncleBreakTorque);
  }
}

// The arm, its open jaws around a hanging peduncle, draws the tool 6 cm out along the peduncle:
// the jaws catch the bloom and pull. An unbreakable peduncle holds the flower against the
// arm's motors; a real one tears at a few N, so the force recorded on the attached flower
// stays within the break force (the point joint's clamp, up to sqrt(3) x 5 N) plus the
// correction of the jaws' penetration.
TEST(TwinPeduncle, APressedFlowerTearsBeforeItsContactForceLeavesAPhysicalRange) {
  std::optional<CutPose> on;
  const worlds::FlowerTruth* f = reachableFlower(&on);
  ASSERT_NE(f, nullptr);
  Pose X_Map_Tool = cutToolPose(*f, kOnTarget);
  X_Map_Tool.translation() += 0.06 * f->peduncleAxis;
  const auto sols = armSolutionsAt(*on, X_Map_Tool);
  ASSERT_FALSE(sols.empty());
  auto sweep = [&](const TwinOptions& o, FlowerState* st) {
    Twin twin(robotDescription(), smallWorld(), o);
    placeAt(twin, *on);
    twin.advance(0.2);
    twin.commandArmPositions(sols.front().q);
    // Until the flower tears off (what it carried attached; once free it is an ordinary body).
    const int i = twin.flowerIndex(f->id);
    for (int k = 0; k < 360 && !twin.flowers()[i].torn; ++k)
      twin.step();
    *st = twin.flowers()[i];
    double peak = 0;
    for (const auto& c : twin.contacts())
      if (c.object == f->id) peak = std::max(peak, c.maxForce);
    return peak;
  };
  TwinOptions strong;
  strong.peduncleBreakForce = strong.peduncleBreakTorque = kInf;
  FlowerState s;
  const double pinned = sweep(strong, &s);
  EXPECT_EQ(s.status, FlowerStatus::kAttached);
  const TwinOptions real;
  const double peak = sweep(real, &s);
  EXPECT_TRUE(s.torn);
  EXPECT_EQ(s.status, FlowerStatus::kTorn);
  EXPECT_GT(peak, 0.5) << "the jaws never pressed the flower";
  EXPECT_LT(peak, 2.0 * real.peduncleBreakForce) << "an unbreakable peduncle read " << pinned;
  EXPECT_GT(pinned, 4.0 * real.peduncleBreakForce) << "the sweep does not load the peduncle";
}

// A torn flower pushed down into the floor far harder than its weight (as under the chassis,
// which drove a fallen flower 2.6 cm deep into the 5 cm floor slab in a mission and expelled it
// through the floor) is held by the floor and, released, rests on its top face (z = 0).
TEST(TwinPeduncle, AFlowerPressedIntoTheFloorStaysAboveIt) {
  const worlds::FlowerTruth& f = *someFlowers(1, 5).front();
  TwinOptions o;
  Twin twin(robotDescription(), smallWorld(), o);
  const int i = twin.flowerIndex(f.id);
  for (int k = 0; k < 240 * 2; ++k) {  // torn off and pressed down with 500 N for 2 s
    twin.applyFlowerForce(f.id, Vec3(0, 0, -500));
    twin.step();
  }
  const double pressedZ = twin.flowers()[i].X_Map_Flower.translation().z();
  twin.applyFlowerForce(f.id, Vec3::Zero());
  twin.advance(2.0);
  const FlowerState& st = twin.flowers()[i];
  EXPECT_TRUE(st.torn);
  EXPECT_GT(pressedZ, -0.10) << "pressed through the floor";
  EXPECT_GT(st.X_Map_Flower.translation().z(), -0.005) << "below the floor after release";
  EXPECT_LT(st.X_Map_Flower.translation().z(), 0.15) << "not resting on the floor";
}

}  // namespace
}  // namespace fiore::twin
