// The pure parts of the harvest skill against independent checks (brute force, closed forms).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <random>

#include "coordinator/harvest/harvest_geometry.hpp"
#include "core/error.hpp"
#include "planner/arm/arm_planner.hpp"

namespace fiore::coordinator {
namespace {

planner::JointTrajectory plannerTrajectory(int points) {
  planner::JointTrajectory t;
  t.joint_names = {"a", "b"};
  for (int i = 0; i < points; ++i) {
    planner::JointTrajectoryPoint p;
    p.positions = {0.1 * i, -0.2 * i};
    p.velocities = {0.1, -0.2};
    p.time_from_start = 0.5 * i;
    t.points.push_back(p);
  }
  return t;
}

TEST(HarvestGeometry, TrajectoryConversionCopiesJointsPointsAndTimes) {
  const planner::JointTrajectory t = plannerTrajectory(4);
  const JointTrajectory c = toCoreTrajectory(t);
  ASSERT_EQ(c.jointNames, t.joint_names);
  ASSERT_EQ(c.points.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(c.points[i].positions, t.points[i].positions);
    EXPECT_EQ(c.points[i].velocities, t.points[i].velocities);
    EXPECT_DOUBLE_EQ(c.points[i].timeFromStart, t.points[i].time_from_start);
  }
}

TEST(HarvestGeometry, TrajectoryConversionDropsRepeatedJoinsAndRejectsBadInput) {
  planner::JointTrajectory t = plannerTrajectory(3);
  // The planner repeats a segment end: same time, same positions -> dropped.
  t.points.insert(t.points.begin() + 2, t.points[1]);
  EXPECT_EQ(toCoreTrajectory(t).points.size(), 3u);
  // Same time, other positions: malformed.
  planner::JointTrajectory bad = t;
  bad.points[2].positions[0] += 0.1;
  EXPECT_THROW(toCoreTrajectory(bad), Error);
  planner::JointTrajectory back = plannerTrajectory(3);
  back.points[2].time_from_start = 0.1;
  EXPECT_THROW(toCoreTrajectory(back), Error);
  planner::JointTrajectory wide = plannerTrajectory(2);
  wide.points[1].positions.push_back(0.0);
  EXPECT_THROW(toCoreTrajectory(wide), Error);
  EXPECT_THROW(toCoreTrajectory(planner::JointTrajectory{}), Error);
  // A single point at t = 0 (start == goal) becomes a valid hold.
  const JointTrajectory one = toCoreTrajectory(plannerTrajectory(1));
  ASSERT_EQ(one.points.size(), 2u);
  EXPECT_GT(one.points[1].timeFromStart, one.points[0].timeFromStart);
  EXPECT_EQ(one.points[1].positions, one.points[0].positions);
}

TEST(HarvestGeometry, LookAtIsAnOpticalFrameOnTheTarget) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Vec3 eye(U(rng), U(rng), 0.5 + U(rng) * 0.4);
    Vec3 target = eye + Vec3(U(rng), U(rng), 0.5 * U(rng));
    if ((target - eye).head<2>().norm() < 0.05) continue;
    const Pose X = lookAtOptical(eye, target);
    const Mat3 R = X.linear();
    EXPECT_NEAR((R.transpose() * R - Mat3::Identity()).norm(), 0.0, 1e-12);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
    // The target lies on the optical axis, in front.
    const Vec3 p = X.inverse() * target;
    EXPECT_NEAR(p.x(), 0.0, 1e-12);
    EXPECT_NEAR(p.y(), 0.0, 1e-12);
    EXPECT_NEAR(p.z(), (target - eye).norm(), 1e-12);
    // Image x is horizontal, image y points down (no roll).
    EXPECT_NEAR(R.col(0).z(), 0.0, 1e-12);
    EXPECT_LT(R.col(1).z(), 0.0);
  }
  EXPECT_THROW(lookAtOptical(Vec3(0, 0, 1), Vec3(0, 0, 1)), Error);
  EXPECT_THROW(lookAtOptical(Vec3(0, 0, 1), Vec3(0, 0, 0)), Error);  // straight down
}

TEST(HarvestGeometry, PlantViewpointsLookAtTheStemFromTheBaseSide) {
  const Vec3 stem(2.0, 1.2, 0.3);
  for (int side : {1, -1}) {
    // The plant on the left of a base heading +x lies at +y: the base is at lower y.
    const Pose2D base{2.0, side > 0 ? 0.5 : 1.9, 0.0};
    ViewpointSpec spec;
    const auto views = plantViewpoints(base, stem, side, 5, spec);
    ASSERT_EQ(views.size(), 5u);
    for (std::size_t i = 0; i < views.size(); ++i) {
      const Vec3 eye = views[i].translation();
      EXPECT_NEAR((eye - stem).head<2>().norm(), spec.distance, 1e-12);
      // On the base's side of the stem.
      EXPECT_LT((eye.y() - stem.y()) * side, 0.0) << i;
      // Looking at the stem axis: the optical axis passes through the vertical line of the stem.
      const Vec3 z = views[i].linear().col(2);
      const Vec2 toStem = (stem - eye).head<2>();
      EXPECT_NEAR(z.head<2>().normalized().dot(toStem.normalized()), 1.0, 1e-9);
    }
    // Views differ (other azimuths or heights).
    for (std::size_t i = 1; i < views.size(); ++i)
      EXPECT_GT((views[i].translation() - views[0].translation()).norm(), 0.05);
  }
  EXPECT_THROW(plantViewpoints({}, stem, 0, 2), Error);
  EXPECT_THROW(plantViewpoints({}, stem, 1, 0), Error);
}

TEST(HarvestGeometry, GraspFrameRunsThePeduncleAlongToolMinusYAndApproachesClosestToTheHint) {
  std::mt19937 rng(9);
  std::normal_distribution<double> N(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Vec3 axis = Vec3(N(rng), N(rng), N(rng)).normalized();
    const Vec3 hint = Vec3(N(rng), N(rng), N(rng)).normalized();
    if (std::abs(axis.dot(hint)) > 0.95) continue;
    const Vec3 cut(N(rng), N(rng), N(rng));
    const Pose G = graspFrame(cut, axis, hint);
    const Mat3 R = G.linear();
    EXPECT_NEAR((R.transpose() * R - Mat3::Identity()).norm(), 0.0, 1e-9);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-9);
    EXPECT_NEAR((R.col(1) + axis).norm(), 0.0, 1e-9);
    EXPECT_NEAR(R.col(2).dot(axis), 0.0, 1e-9);
    EXPECT_NEAR((G.translation() - cut).norm(), 0.0, 1e-12);
    // Brute force over the circle of approach directions: none is closer to the hint.
    double best = -2;
    for (int k = 0; k < 3600; ++k) {
      const Pose Gk = graspFrame(cut, axis, hint, 0.1 * k);
      best = std::max(best, Gk.linear().col(2).dot(hint));
    }
    EXPECT_GE(R.col(2).dot(hint), best - 1e-6);
    // A roll turns the approach about the axis by that angle.
    const Pose G90 = graspFrame(cut, axis, hint, 90.0);
    EXPECT_NEAR(G90.linear().col(2).dot(R.col(2)), 0.0, 1e-9);
    EXPECT_NEAR((G90.linear().col(1) - R.col(1)).norm(), 0.0, 1e-9);
  }
  EXPECT_THROW(graspFrame(Vec3::Zero(), Vec3::Zero(), Vec3::UnitX()), Error);
  EXPECT_THROW(graspFrame(Vec3::Zero(), Vec3::UnitX(), Vec3::UnitX()), Error);
}

TEST(HarvestGeometry, BranchChoiceIsTheNearestUsablePair) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-3.0, 3.0);
  std::bernoulli_distribution B(0.6);
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<Eigen::VectorXd> pre(8), grasp(5);
    std::vector<bool> usable(8);
    for (auto& q : pre)
      q = Eigen::VectorXd::NullaryExpr(6, [&](Eigen::Index) { return U(rng); });
    for (auto& q : grasp)
      q = Eigen::VectorXd::NullaryExpr(6, [&](Eigen::Index) { return U(rng); });
    for (std::size_t i = 0; i < usable.size(); ++i)
      usable[i] = B(rng);
    const BranchChoice b = chooseBranch(pre, usable, grasp);
    double best = 1e18;
    int bi = -1, bj = -1;
    for (std::size_t i = 0; i < pre.size(); ++i) {
      if (!usable[i]) continue;
      for (std::size_t j = 0; j < grasp.size(); ++j) {
        const double d = (pre[i] - grasp[j]).norm();
        if (d < best) {
          best = d;
          bi = static_cast<int>(i);
          bj = static_cast<int>(j);
        }
      }
    }
    EXPECT_EQ(b.pre, bi);
    EXPECT_EQ(b.grasp, bj);
    if (bi >= 0) {
      EXPECT_NEAR(b.distance, best, 1e-12);
    }
  }
  // Nothing usable, nothing to grasp: no choice.
  EXPECT_EQ(chooseBranch({Eigen::VectorXd::Zero(6)}, {false}, {Eigen::VectorXd::Zero(6)}).pre, -1);
  EXPECT_EQ(chooseBranch({Eigen::VectorXd::Zero(6)}, {true}, {}).pre, -1);
}

TEST(HarvestGeometry, MatchingAcrossViewsRecoversEachFlowerOnce) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::normal_distribution<double> N(0.0, 0.006);
  for (int trial = 0; trial < 50; ++trial) {
    // Flowers at least 0.09 m apart (two open blooms touching), seen in 3 views with 6 mm noise,
    // each view missing some.
    std::vector<Vec3> flowers;
    while (flowers.size() < 6) {
      const Vec3 p(U(rng) * 0.4, 1.0 + U(rng) * 0.2, 0.4 + U(rng) * 0.8);
      bool ok = true;
      for (const Vec3& f : flowers)
        ok = ok && (f - p).norm() >= 0.09;
      if (ok) flowers.push_back(p);
    }
    std::vector<Observation> obs;
    std::vector<int> truthOf;
    std::vector<int> seen(flowers.size(), 0);
    for (int v = 0; v < 3; ++v)
      for (std::size_t f = 0; f < flowers.size(); ++f) {
        if (U(rng) < 0.2) continue;
        obs.push_back({flowers[f] + Vec3(N(rng), N(rng), N(rng)), f % 2 == 0, 0.5, v});
        truthOf.push_back(static_cast<int>(f));
        ++seen[f];
      }
    const auto cands = matchAcrossViews(obs, 0.045);
    int expected = 0;
    for (int s : seen)
      expected += s > 0;
    EXPECT_EQ(static_cast<int>(cands.size()), expected);
    for (const auto& c : cands) {
      // One flower per candidate, at most one member per view, near the truth.
      const int f = truthOf[static_cast<std::size_t>(c.members.front())];
      std::vector<int> views;
      for (int m : c.members) {
        EXPECT_EQ(truthOf[static_cast<std::size_t>(m)], f);
        views.push_back(obs[static_cast<std::size_t>(m)].view);
      }
      std::sort(views.begin(), views.end());
      EXPECT_EQ(std::adjacent_find(views.begin(), views.end()), views.end());
      EXPECT_EQ(c.views, static_cast<int>(c.members.size()));
      EXPECT_LT((c.p_Map - flowers[static_cast<std::size_t>(f)]).norm(), 0.04);
      EXPECT_EQ(c.ripeVotes, f % 2 == 0 ? c.views : 0);
    }
  }
  EXPECT_TRUE(matchAcrossViews({}, 0.05).empty());
}

// The chain's dynamic programme against brute force over every combination, random stages and a
// non-metric cost (the trapezoid times are not a metric either).
TEST(CheapestChain, MatchesBruteForce) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> U(-3.0, 3.0);
  std::uniform_int_distribution<int> nStages(1, 4), nCand(1, 5);
  const MoveCost cost = [](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
    return (a - b).cwiseAbs().maxCoeff() + 0.3 * std::abs(a[0] - b[0]) * std::abs(a[1]);
  };
  auto rnd = [&] {
    Eigen::VectorXd q(3);
    q << U(rng), U(rng), U(rng);
    return q;
  };
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::VectorXd start = rnd();
    std::vector<std::vector<Eigen::VectorXd>> stages(static_cast<std::size_t>(nStages(rng)));
    for (auto& st : stages) {
      const int m = nCand(rng);
      for (int k = 0; k < m; ++k)
        st.push_back(rnd());
    }
    const bool withEnd = trial % 2 == 0;
    const std::optional<Eigen::VectorXd> end =
        withEnd ? std::optional<Eigen::VectorXd>(rnd()) : std::nullopt;
    auto total = [&](const std::vector<int>& pick) {
      double c = 0;
      Eigen::VectorXd x = start;
      for (std::size_t s = 0; s < stages.size(); ++s) {
        const Eigen::VectorXd& y = stages[s][static_cast<std::size_t>(pick[s])];
        c += cost(x, y);
        x = y;
      }
      return c + (end ? cost(x, *end) : 0.0);
    };
    // Brute force: every index combination (odometer).
    double best = std::numeric_limits<double>::infinity();
    std::vector<int> idx(stages.size(), 0);
    for (;;) {
      best = std::min(best, total(idx));
      std::size_t s = 0;
      while (s < stages.size() && ++idx[s] == static_cast<int>(stages[s].size()))
        idx[s++] = 0;
      if (s == stages.size()) break;
    }
    const std::vector<int> pick = cheapestChain(start, stages, end, cost);
    ASSERT_EQ(pick.size(), stages.size());
    for (std::size_t s = 0; s < stages.size(); ++s) {
      ASSERT_GE(pick[s], 0);
      ASSERT_LT(pick[s], static_cast<int>(stages[s].size()));
    }
    EXPECT_NEAR(total(pick), best, 1e-9) << "trial " << trial;
  }
}

TEST(CheapestChain, EmptyStagesGiveNothing) {
  const MoveCost cost = [](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
    return (a - b).norm();
  };
  const Eigen::VectorXd q = Eigen::VectorXd::Zero(2);
  EXPECT_TRUE(cheapestChain(q, {}, std::nullopt, cost).empty());
  EXPECT_TRUE(cheapestChain(q, {{q}, {}}, q, cost).empty());
  // An end far on one side picks the candidate on that side although the other is nearer.
  Eigen::VectorXd a(2), b(2), e(2);
  a << 1, 0;
  b << -0.5, 0;
  e << 10, 0;
  EXPECT_EQ(cheapestChain(q, {{a, b}}, std::nullopt, cost), std::vector<int>{1});
  EXPECT_EQ(cheapestChain(q, {{a, b}}, e, cost), std::vector<int>{0});
  // Infinite costs everywhere still give a valid choice.
  const MoveCost inf = [](const Eigen::VectorXd&, const Eigen::VectorXd&) {
    return std::numeric_limits<double>::infinity();
  };
  const std::vector<int> p = cheapestChain(q, {{a, b}, {a}}, e, inf);
  ASSERT_EQ(p.size(), 2u);
  EXPECT_GE(p[0], 0);
  EXPECT_EQ(p[1], 0);
}

}  // namespace
}  // namespace fiore::coordinator
