// refineDetections (refine.hpp): pieces of one bloom cut apart by a thin thing in front are
// merged, two blooms with background between them are not, and a bloom too near for the depth
// sensor (only background returns through it) is left unlocated rather than cut. Synthetic
// frames with known answers; colour and depth share one camera.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "perception/localization.hpp"
#include "perception/pipeline.hpp"
#include "perception/refine.hpp"
#include "synthetic.hpp"

namespace fiore::perception {
namespace {

constexpr int kW = 320, kH = 240;
constexpr double kF = 300.0;
const cv::Scalar kStem(30, 80, 30);  // dark green (BGR): never flower-coloured

RgbdFrame leaves(float background = 2.0f) {
  RgbdFrame f;
  f.color = test::image(kW, kH);
  f.depth = cv::Mat(kH, kW, CV_32F, cv::Scalar(background));
  f.color_intrinsics = f.depth_intrinsics = test::intrinsics(kW, kH, kF);
  return f;
}

void addDisc(RgbdFrame& f, cv::Point c, int r, float z) {
  const cv::Mat m = test::discMask({kW, kH}, c, r);
  f.color.setTo(test::kFlower, m);
  f.depth.setTo(z, m);
}

// A vertical stem (width w px, centred on column x) in front at depth z over the whole height.
cv::Mat addStem(RgbdFrame& f, int x, int w, float z) {
  cv::Mat m = cv::Mat::zeros(kH, kW, CV_8U);
  m(cv::Rect(x - w / 2, 0, w, kH)).setTo(255);
  f.color.setTo(kStem, m);
  f.depth.setTo(z, m);
  return m;
}

std::vector<LocatedDetection> run(const RgbdFrame& f, const RefineParams& rp = {}) {
  FlowerDetector det(PipelineConfig::fiore());
  auto r = det.detect(f.color, View::kClose);
  return refineDetections(std::move(r.detections), f, det.config().localization, rp, true);
}

RefineParams noStemMerge() {
  RefineParams rp;
  rp.merge_union_axis = 0;
  return rp;
}

TEST(Merge, BloomCutByAThinStemInFrontIsOneDetection) {
  // A 9 cm bloom (r = 45 px at 0.3 m) behind a 3 cm stem 5 cm nearer: two colour regions
  // whose centres lie farther apart than merge_distance.
  RgbdFrame f = leaves();
  const cv::Point c(160, 120);
  addDisc(f, c, 45, 0.30f);
  const cv::Mat stem = addStem(f, 160, 30, 0.25f);
  const cv::Mat visible = test::discMask({kW, kH}, c, 45) & ~stem;

  const auto apart = run(f, noStemMerge());
  ASSERT_EQ(apart.size(), 2u);  // what the stem does without the merge
  ASSERT_TRUE(apart[0].location && apart[1].location);
  const double gap =
      (apart[0].location->p_Camera_Flower - apart[1].location->p_Camera_Flower).norm();
  EXPECT_GT(gap, RefineParams{}.merge_distance);  // the 3-D distance rule alone cannot join them

  const auto one = run(f);
  ASSERT_EQ(one.size(), 1u);
  const LocatedDetection& d = one[0];
  const cv::Point2d truth = test::centroidOf(visible);
  EXPECT_NEAR(d.detection.centroid_color.x, truth.x, 0.5);
  EXPECT_NEAR(d.detection.centroid_color.y, truth.y, 0.5);
  EXPECT_NEAR(d.detection.area, cv::countNonZero(visible), 0.03 * cv::countNonZero(visible));
  EXPECT_TRUE(d.detection.ripe);
  ASSERT_TRUE(d.location);
  EXPECT_NEAR(d.location->p_Camera_Flower.z(), 0.30, 1e-3);
  EXPECT_NEAR(d.location->p_Camera_Flower.x(), (truth.x - (kW - 1) / 2.0) * 0.30 / kF, 1e-3);
  // The union's size (4 sqrt of the largest second moment, refine.hpp): that of the visible
  // part of the disc (the missing strip widens it beyond the disc's 9 cm).
  const cv::Moments mo = cv::moments(visible, true);
  const double a = mo.mu20 / mo.m00, b = mo.mu11 / mo.m00, cc = mo.mu02 / mo.m00;
  const double lmax = 0.5 * (a + cc) + std::sqrt(0.25 * (a - cc) * (a - cc) + b * b);
  EXPECT_NEAR(d.major_axis, 4 * std::sqrt(lmax) * 0.30 / kF, 1e-3);
}

TEST(Merge, TwoBloomsWithBackgroundBetweenStayTwo) {
  // Two 3.6 cm blooms 5.6 cm apart at 0.3 m, a 2 cm gap between them showing leaves at 2 m:
  // within merge_reach and short enough together, but nothing is in front of the gap.
  RgbdFrame f = leaves();
  addDisc(f, {132, 120}, 18, 0.30f);
  addDisc(f, {188, 120}, 18, 0.30f);
  EXPECT_EQ(run(f).size(), 2u);
  // The same pair with a stem in front of the gap reads as one bloom cut by it.
  addStem(f, 160, 16, 0.25f);
  EXPECT_EQ(run(f).size(), 1u);
  EXPECT_EQ(run(f, noStemMerge()).size(), 2u);
  // A leaf touching the blooms (1 cm in front) is in front too.
  addStem(f, 160, 16, 0.29f);
  EXPECT_EQ(run(f).size(), 1u);
}

TEST(Merge, PiecesAtDifferentDepthsOrTooLongTogetherStayApart) {
  // Behind one stem: one half at 0.30 m, the other 5 cm farther (two blooms, not one).
  RgbdFrame f = leaves();
  addDisc(f, {160, 120}, 45, 0.30f);
  const cv::Mat right = test::discMask({kW, kH}, {160, 120}, 45);
  cv::Mat half = cv::Mat::zeros(kH, kW, CV_8U);
  half(cv::Rect(160, 0, kW - 160, kH)).setTo(255);
  f.depth.setTo(0.35f, right & half);
  addStem(f, 160, 30, 0.25f);
  EXPECT_EQ(run(f).size(), 2u);
  // Two 9 cm blooms side by side behind one stem: together 18 cm, longer than one bloom.
  RgbdFrame g = leaves();
  addDisc(g, {112, 120}, 45, 0.30f);
  addDisc(g, {208, 120}, 45, 0.30f);
  addStem(g, 160, 14, 0.25f);
  RefineParams rp;
  rp.max_major_axis = 0;  // keep the oversize cut out of this case
  EXPECT_EQ(run(g, rp).size(), 2u);
}

TEST(Merge, BloomTooNearForTheDepthSensorIsLeftUnlocatedNotCut) {
  // A bloom filling most of the view nearer than the sensor's range: no returns on it except
  // the background at 2 m through a sparse grid of gaps (1 in 16 pixels). At 2 m its size
  // reads 1.3 m: cut by the oversize rule into pieces without the coverage check.
  RgbdFrame f = leaves();
  const cv::Mat m = test::discMask({kW, kH}, {160, 120}, 100);
  f.color.setTo(test::kFlower, m);
  f.depth.setTo(0.0f, m);
  for (int y = 0; y < kH; y += 4)
    for (int x = 0; x < kW; x += 4)
      if (m.at<std::uint8_t>(y, x)) f.depth.at<float>(y, x) = 2.0f;
  RefineParams off;
  off.min_depth_coverage = 0;
  EXPECT_GE(run(f, off).size(), 2u);
  const auto r = run(f);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_FALSE(r[0].location.has_value());
  EXPECT_EQ(r[0].detection.area, cv::countNonZero(m));
  // With returns on the bloom (a large bloom group at a true depth), the cut still happens.
  RgbdFrame g = leaves();
  addDisc(g, {160, 120}, 100, 0.30f);
  EXPECT_GE(run(g).size(), 2u);
}

TEST(Merge, ParametersAreValidated) {
  RgbdFrame f = leaves();
  addDisc(f, {160, 120}, 30, 0.3f);
  for (auto set : {+[](RefineParams& p) { p.merge_reach = -1; },
                   +[](RefineParams& p) { p.merge_depth_step = std::nan(""); },
                   +[](RefineParams& p) { p.merge_union_axis = -0.1; },
                   +[](RefineParams& p) { p.min_depth_coverage = 1.5; }}) {
    RefineParams rp;
    set(rp);
    test::expectError([&] { run(f, rp); }, ErrorCode::kInvalidArgument, "RefineParams");
  }
}

}  // namespace
}  // namespace fiore::perception
