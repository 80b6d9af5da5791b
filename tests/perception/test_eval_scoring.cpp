// The evaluation's scoring on hand-built cases with known TP / FP / FN (no rendering).
#include <gtest/gtest.h>

#include "apps/perception_eval.hpp"
#include "core/error.hpp"

namespace fiore::apps::eval {
namespace {

TruthFlower flower(const std::string& id, bool ripe, int px, const Vec3& c, double dist = 0.4) {
  TruthFlower t;
  t.id = id;
  t.ripe = ripe;
  t.visiblePx = px;
  t.center = c;
  t.cut = c - Vec3(0, 0, 0.065);
  t.axis = Vec3::UnitZ();
  t.distance = dist;
  return t;
}

ScoredDetection det(const std::string& id, bool positive, bool ripe) {
  ScoredDetection d;
  d.matchedId = id;
  d.positive = positive;
  d.ripe = ripe;
  return d;
}

TEST(EvalScoring, CountsTpFpFnByTheRules) {
  // View 0 (close): ripe a (found twice: TP + duplicate FP), ripe b (missed: FN), female c
  // (detected as ripe: FP), ripe d barely visible (detected: ignored), one detection on nothing.
  ViewCase v0;
  v0.close = true;
  v0.truth = {flower("a", true, 5000, Vec3(1, 0, 1)), flower("b", true, 900, Vec3(2, 0, 1)),
              flower("c", false, 3000, Vec3(3, 0, 1)), flower("d", true, 100, Vec3(4, 0, 1))};
  ScoredDetection a1 = det("a", true, true);
  a1.center = Vec3(1.003, 0, 1.004);                // 5 mm
  a1.cut = v0.truth[0].cut + Vec3(0, 0.002, 0);     // 2 mm
  a1.axis = Vec3(0, std::sin(0.1), std::cos(0.1));  // 5.73 deg
  v0.detections = {a1, det("a", true, true), det("c", true, true), det("d", true, true),
                   det("", true, true)};
  // View 1 (far): ripe e detected (TP, centre 10 mm), ripe f detected as not positive (FN),
  // closed g not positive (nothing).
  ViewCase v1;
  v1.close = false;
  v1.truth = {flower("e", true, 2000, Vec3(0, 1, 1)), flower("f", true, 2000, Vec3(0, 2, 1)),
              flower("g", false, 2000, Vec3(0, 3, 1))};
  ScoredDetection e = det("e", true, false);
  e.center = Vec3(0, 1.01, 1);
  v1.detections = {e, det("f", false, false), det("g", false, false)};

  const Metrics m = score({v0, v1});
  EXPECT_EQ(m.views, 2);
  EXPECT_EQ(m.tp, 2);
  EXPECT_EQ(m.fp, 3);
  EXPECT_EQ(m.fpDuplicate, 1);
  EXPECT_EQ(m.fpNotRipe, 1);
  EXPECT_EQ(m.fpNoFlower, 1);
  EXPECT_EQ(m.fn, 2);  // b, f
  EXPECT_DOUBLE_EQ(m.precision, 2.0 / 5.0);
  EXPECT_DOUBLE_EQ(m.recall, 2.0 / 4.0);
  EXPECT_DOUBLE_EQ(m.f1, 2 * 0.4 * 0.5 / 0.9);
  // Ripeness: close-view matched detections a, a, c, d: c is wrong (female said ripe).
  EXPECT_EQ(m.ripenessTotal, 4);
  EXPECT_EQ(m.ripenessCorrect, 3);
  EXPECT_EQ(m.centerErrMm.count, 2);
  EXPECT_NEAR(m.centerErrMm.median, 7.5, 1e-9);  // (5 + 10) / 2
  EXPECT_EQ(m.cutTargets, 1);
  EXPECT_EQ(m.cutFound, 1);
  EXPECT_NEAR(m.cutErrMm.median, 2.0, 1e-9);
  EXPECT_NEAR(m.axisErrDeg.median, 0.1 * 180.0 / M_PI, 1e-9);
}

TEST(EvalScoring, CutTargetsOnlyAtCloseRange) {
  ViewCase v;
  v.close = true;
  v.truth = {flower("near", true, 5000, Vec3(0, 0, 1), 0.3),
             flower("far", true, 5000, Vec3(1, 0, 1), 0.9)};
  v.detections = {det("near", true, true), det("far", true, true)};
  const Metrics m = score({v});
  EXPECT_EQ(m.tp, 2);
  EXPECT_EQ(m.cutTargets, 1);
  EXPECT_EQ(m.cutFound, 0);
  EXPECT_EQ(m.cutErrMm.count, 0);
}

TEST(EvalScoring, FlowersOutOfWorkingRangeAreIgnored) {
  ViewCase v;
  v.truth = {flower("ripeFar", true, 5000, Vec3(0, 0, 1), 3.0),
             flower("femaleFar", false, 5000, Vec3(1, 0, 1), 3.0),
             flower("missedFar", true, 5000, Vec3(2, 0, 1), 3.0)};
  v.detections = {det("ripeFar", true, false), det("femaleFar", true, false)};
  const Metrics m = score({v});
  EXPECT_EQ(m.tp + m.fp + m.fn, 0);
}

TEST(EvalScoring, CentreAgainstTheVisibleSurfaceWhenKnown) {
  // Flower a: link origin at (0, 0, 1), visible surface centroid 2 cm nearer the camera;
  // flower b: no visible-surface truth (the origin is used for both figures).
  ViewCase v;
  v.close = true;
  v.truth = {flower("a", true, 5000, Vec3(0, 0, 1)), flower("b", true, 5000, Vec3(1, 0, 1))};
  v.truth[0].visibleCenter = Vec3(0, 0, 0.98);
  ScoredDetection da = det("a", true, true), db = det("b", true, true);
  da.center = Vec3(0.003, 0, 0.976);  // 5 mm from the surface centroid (3-4-5)
  db.center = Vec3(1, 0, 1.007);      // 7 mm from b's origin
  v.detections = {da, db};
  const Metrics m = score({v});
  ASSERT_EQ(m.centerErrMm.count, 2);
  EXPECT_NEAR(m.centerErrMm.median, 6.0, 1e-9);  // (5 + 7) / 2
  ASSERT_EQ(m.centerOriginErrMm.count, 2);
  const double toOrigin = 1000.0 * Vec3(0.003, 0, -0.024).norm();
  EXPECT_NEAR(m.centerOriginErrMm.median, 0.5 * (toOrigin + 7.0), 1e-9);
}

TEST(EvalScoring, CorrectedCentreAgainstTheLinkOrigin) {
  ViewCase v;
  v.close = true;
  v.truth = {flower("a", true, 5000, Vec3(0, 0, 1)), flower("b", true, 5000, Vec3(1, 0, 1))};
  ScoredDetection da = det("a", true, true), db = det("b", true, true), dn = det("", true, true);
  da.centreCorrected = Vec3(0, 0.004, 1.003);  // 5 mm (3-4-5)
  dn.centreCorrected = Vec3(0, 0, 0);          // an FP: not scored
  v.detections = {da, db, dn};                 // b: no estimate, not counted
  const Metrics m = score({v});
  ASSERT_EQ(m.centreCorrectedErrMm.count, 1);
  EXPECT_NEAR(m.centreCorrectedErrMm.median, 5.0, 1e-9);
}

TEST(EvalScoring, UnlocatedPositivesCountByTheirImageMatch) {
  // Ripe a: found only by an unlocated detection (TP; an FN when located-only). Ripe b: a
  // located TP plus an unlocated duplicate (FP; dropped when located-only). Female c: an
  // unlocated FP. An unlocated detection on nothing: FP. Ripe d missed: FN in both counts.
  ViewCase v;
  v.close = true;
  v.truth = {flower("a", true, 5000, Vec3(0, 0, 1)), flower("b", true, 5000, Vec3(1, 0, 1)),
             flower("c", false, 5000, Vec3(2, 0, 1)), flower("d", true, 5000, Vec3(3, 0, 1))};
  auto unlocated = [](ScoredDetection d) {
    d.located = false;
    return d;
  };
  v.detections = {unlocated(det("a", true, true)), det("b", true, true),
                  unlocated(det("b", true, true)), unlocated(det("c", true, true)),
                  unlocated(det("", true, true)),  unlocated(det("d", false, true))};
  const Metrics m = score({v});
  EXPECT_EQ(m.tp, 2);
  EXPECT_EQ(m.fp, 3);
  EXPECT_EQ(m.fn, 1);
  EXPECT_EQ(m.positives, 5);
  EXPECT_EQ(m.positivesLocated, 1);
  EXPECT_DOUBLE_EQ(m.locatedRate, 0.2);
  EXPECT_EQ(m.tpUnlocated, 1);
  EXPECT_EQ(m.fpUnlocated, 3);
  EXPECT_DOUBLE_EQ(m.f1, 2.0 * 2 / (2.0 * 2 + 3 + 1));
  EXPECT_EQ(m.tpLocatedOnly, 1);
  EXPECT_EQ(m.fpLocatedOnly, 0);
  EXPECT_EQ(m.fnLocatedOnly, 2);  // a and d
  EXPECT_DOUBLE_EQ(m.f1LocatedOnly, 2.0 * 1 / (2.0 * 1 + 0 + 2));
}

TEST(EvalScoring, SeedSetsAndTheSplitLabel) {
  EXPECT_EQ(parseSeeds("tune"), kTuningSeeds);
  EXPECT_EQ(parseSeeds("test"), kHeldOutSeeds);
  EXPECT_EQ(parseSeeds("101-103"), (std::vector<std::uint64_t>{101, 102, 103}));
  EXPECT_EQ(parseSeeds("7,3"), (std::vector<std::uint64_t>{7, 3}));
  EXPECT_EQ(parseSeeds("42"), (std::vector<std::uint64_t>{42}));
  for (const char* bad : {"", "x", "5-2", "1,,2", "-3", "1-", "0-5000"})
    EXPECT_THROW(parseSeeds(bad), Error) << bad;
  EXPECT_EQ(seedSplitLabel({101, 105}), "held-out (101,105)");
  EXPECT_EQ(seedSplitLabel(kTuningSeeds), "tuning (1,2,3,4,5)");
  EXPECT_EQ(seedSplitLabel({1, 101}), "other (1,101)");
}

TEST(EvalScoring, EmptyAndStats) {
  const Metrics m = score({});
  EXPECT_EQ(m.tp + m.fp + m.fn, 0);
  EXPECT_DOUBLE_EQ(m.precision, 1.0);
  EXPECT_DOUBLE_EQ(m.recall, 1.0);
  const Stats s = statsOf({5, 1, 3, 2, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20});
  EXPECT_DOUBLE_EQ(s.median, 10.5);
  EXPECT_DOUBLE_EQ(s.p95, 19.0);  // nearest rank: ceil(0.95 * 20) = 19th value
  EXPECT_EQ(statsOf({}).count, 0);
}

TEST(EvalScoring, UnknownMatchIdThrows) {
  ViewCase v;
  v.truth = {flower("a", true, 5000, Vec3(0, 0, 1))};
  v.detections = {det("zz", true, true)};
  EXPECT_THROW(score({v}), Error);
}

TEST(EvalScoring, BadOptionsThrow) {
  EvalOptions o;
  o.views = 0;
  EXPECT_THROW(runEval(o), Error);
  o = {};
  o.thesis = o.fiore = false;
  EXPECT_THROW(runEval(o), Error);
}

}  // namespace
}  // namespace fiore::apps::eval
