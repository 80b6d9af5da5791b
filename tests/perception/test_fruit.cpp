// Fruit cue (fruit.hpp, refine.hpp): a bloom cut by the image border gets no size verdict, so
// a female is told by the green fruit (a ~3 cm cylinder) leaving its base. Synthetic frames:
// a flower-coloured disc cut by the left border, with a fruit-, peduncle- or stem-like green bar
// beside it at a known depth; colour and depth share one camera.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "perception/fruit.hpp"
#include "perception/localization.hpp"
#include "perception/pipeline.hpp"
#include "perception/refine.hpp"
#include "synthetic.hpp"

namespace fiore::perception {
namespace {

using test::expectError;

constexpr int kW = 320, kH = 240;
constexpr double kF = 300.0;
constexpr float kBloomZ = 0.5f;
const cv::Scalar kFruit(31, 115, 56);  // BGR of the twin's fruit material (0.22, 0.45, 0.12)

// Bloom: disc of radius r_px centred at (cx, 120), at kBloomZ; background leaves at 2 m. A green
// bar (width_px high, from the disc's right edge, 60 px long) at depth bar_z when width_px > 0.
RgbdFrame frame(int cx, int r_px, int width_px, float bar_z) {
  RgbdFrame f;
  f.color = test::image(kW, kH);
  f.depth = cv::Mat(kH, kW, CV_32F, cv::Scalar(2.0f));
  f.color_intrinsics = f.depth_intrinsics = test::intrinsics(kW, kH, kF);
  if (width_px > 0) {
    const cv::Rect bar(cx + r_px - 2, 120 - width_px / 2, 60, width_px);
    f.color(bar).setTo(kFruit);
    f.depth(bar).setTo(bar_z);
  }
  const cv::Mat m = test::discMask({kW, kH}, {cx, 120}, r_px);
  f.color.setTo(test::kFlower, m);
  f.depth.setTo(kBloomZ, m);
  return f;
}

std::vector<LocatedDetection> run(const RgbdFrame& f, bool cue = true) {
  FlowerDetector det(PipelineConfig::fiore());
  auto r = det.detect(f.color, View::kClose);
  RefineParams rp;
  rp.fruit_cue = cue;
  return refineDetections(std::move(r.detections), f, det.config().localization, rp, true);
}

TEST(FruitCue, BorderCutBloomWithFruitIsFemale) {
  // 18 px at 0.52 m: a 31 mm wide fruit, inscribed radius 9 px = 15.6 mm.
  const auto out = run(frame(10, 30, 18, 0.52f));
  ASSERT_EQ(out.size(), 1u);
  const LocatedDetection& d = out[0];
  ASSERT_TRUE(d.location);
  EXPECT_TRUE(d.truncated);
  ASSERT_TRUE(d.fruit);
  EXPECT_TRUE(d.fruit->found);
  EXPECT_NEAR(d.fruit->radius, 9.0 * 0.52 / kF, 1.0 * 0.52 / kF);
  EXPECT_NEAR(d.fruit->depth_gap, 0.02, 1e-3);
  EXPECT_EQ(d.detection.type, FlowerType::kSmall);
  EXPECT_FALSE(d.detection.ripe);
  // With the cue off the same bloom stays ripe (no size verdict at the border).
  const auto off = run(frame(10, 30, 18, 0.52f), false);
  ASSERT_EQ(off.size(), 1u);
  EXPECT_FALSE(off[0].fruit);
  EXPECT_TRUE(off[0].detection.ripe);
}

TEST(FruitCue, BorderCutBloomWithPeduncleOrNothingStaysRipe) {
  for (int width : {0, 5}) {  // nothing; a 5 px = 8.7 mm peduncle (inscribed 2.5 px = 4.3 mm)
    const auto out = run(frame(10, 30, width, 0.51f));
    ASSERT_EQ(out.size(), 1u) << width;
    ASSERT_TRUE(out[0].fruit) << width;
    EXPECT_FALSE(out[0].fruit->found) << width;
    EXPECT_LT(out[0].fruit->radius, 0.006) << width;
    if (width == 0) {
      EXPECT_EQ(out[0].fruit->radius, 0.0);
    }
    EXPECT_TRUE(out[0].detection.ripe) << width;
    EXPECT_EQ(out[0].detection.type, FlowerType::kOpen) << width;
  }
}

TEST(FruitCue, ThickGreenFarBehindOrInFrontIsNotAFruit) {
  // The stem seen 8 cm behind the bloom (tuning seeds: 79-80 mm) or green nearer than the
  // bloom by more than max_in_front: depth says it is not the bloom's fruit.
  for (float z : {0.58f, 0.45f}) {
    const auto out = run(frame(10, 30, 18, z));
    ASSERT_EQ(out.size(), 1u) << z;
    ASSERT_TRUE(out[0].fruit) << z;
    EXPECT_FALSE(out[0].fruit->found) << z;
    EXPECT_TRUE(out[0].detection.ripe) << z;
  }
}

TEST(FruitCue, RandomizedFruitWidthsSplitAtMinRadius) {
  // Bar widths at random; found iff the inscribed radius (width / 2 px at the bar's depth)
  // reaches min_radius (9 mm = 5.2 px at 0.52 m), with a 1 px band of discretisation left out.
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> w(3, 24);
  const double minPx = FruitParams{}.min_radius * kF / 0.52;
  for (int i = 0; i < 8; ++i) {
    const int width = w(rng);
    if (std::abs(width / 2.0 - minPx) < 1.0) continue;
    const auto out = run(frame(10, 30, width, 0.52f));
    ASSERT_EQ(out.size(), 1u) << width;
    ASSERT_TRUE(out[0].fruit) << width;
    EXPECT_EQ(out[0].fruit->found, width / 2.0 > minPx) << width;
    EXPECT_EQ(out[0].detection.ripe, !(width / 2.0 > minPx)) << width;
  }
}

TEST(FruitCue, BloomInsideTheImageIsJudgedBySizeOnly) {
  // Not cut by the border: the size verdict applies (a 10 cm disc is a male) and the fruit
  // cue is not consulted.
  const auto out = run(frame(120, 30, 18, 0.52f));
  ASSERT_EQ(out.size(), 1u);
  EXPECT_FALSE(out[0].truncated);
  EXPECT_FALSE(out[0].fruit);
  EXPECT_TRUE(out[0].detection.ripe);
}

TEST(FruitCue, MalformedInputThrows) {
  const RgbdFrame f = frame(10, 30, 18, 0.52f);
  FlowerDetector det(PipelineConfig::fiore());
  auto r = det.detect(f.color, View::kClose);
  ASSERT_EQ(r.detections.size(), 1u);
  const Detection& d = r.detections[0];
  const cv::Mat map = depthToColorMap(f);
  const DepthRoiIndex index(map);
  FlowerLocation loc;
  loc.p_Camera_Flower = Vec3(0, 0, kBloomZ);
  FruitParams bad;
  bad.hue_min = 60;
  bad.hue_max = 50;
  expectError([&] { findFruit(d, loc, f, map, index, bad); }, ErrorCode::kInvalidArgument,
              "hue_min");
  bad = {};
  bad.min_radius = -1;
  expectError([&] { findFruit(d, loc, f, map, index, bad); }, ErrorCode::kInvalidArgument,
              "min_radius");
  expectError([&] { findFruit(d, loc, f, cv::Mat(), index, {}); }, ErrorCode::kInvalidArgument,
              "map");
  Detection outside = d;
  outside.bbox.x = kW - 2;
  expectError([&] { findFruit(outside, loc, f, map, index, {}); }, ErrorCode::kInvalidArgument,
              "detection");
  RefineParams rp;
  rp.fruit_cue = true;  // (off by default since session 8: fruit parameters checked when on)
  rp.fruit.max_behind = std::nan("");
  expectError([&] { refineDetections({d}, f, det.config().localization, rp, true); },
              ErrorCode::kInvalidArgument, "max_behind");
  // A location without a usable depth finds nothing rather than failing.
  loc.p_Camera_Flower = Vec3(0, 0, 0);
  EXPECT_FALSE(findFruit(d, loc, f, map, index, {}).found);
}

}  // namespace
}  // namespace fiore::perception
