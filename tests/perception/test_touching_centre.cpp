// Touching blooms at one depth (refine.hpp: oversized detections are cut, segmentation.hpp
// splitInto) and the bloom-centre estimate (FlowerLocation::p_Camera_Centre, flowerCentre):
// synthetic frames with known answers.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "perception/localization.hpp"
#include "perception/peduncle.hpp"
#include "perception/pipeline.hpp"
#include "perception/refine.hpp"
#include "perception/segmentation.hpp"
#include "synthetic.hpp"

namespace fiore::perception {
namespace {

using test::expectError;

constexpr int kW = 320, kH = 240;
constexpr double kF = 300.0;

// Flower-coloured discs on leaves, all at depth z (one flat surface: no depth jump to cut
// along), background at 2 m; colour and depth share one camera.
RgbdFrame flatDiscs(const std::vector<std::pair<cv::Point, int>>& discs, float z) {
  RgbdFrame f;
  f.color = test::image(kW, kH);
  f.depth = cv::Mat(kH, kW, CV_32F, cv::Scalar(2.0f));
  f.color_intrinsics = f.depth_intrinsics = test::intrinsics(kW, kH, kF);
  for (const auto& [c, r] : discs) {
    const cv::Mat m = test::discMask({kW, kH}, c, r);
    f.color.setTo(test::kFlower, m);
    f.depth.setTo(z, m);
  }
  return f;
}

std::vector<LocatedDetection> run(const RgbdFrame& f, const RefineParams& rp = {}) {
  FlowerDetector det(PipelineConfig::fiore());
  auto r = det.detect(f.color, View::kClose);
  return refineDetections(std::move(r.detections), f, det.config().localization, rp, true);
}

Region regionOf(const cv::Mat& full) {
  const std::vector<Region> r = labelRegions(full);
  EXPECT_EQ(r.size(), 1u);
  return r.at(0);
}

TEST(SplitInto, CutsTwoDiscsWithAWideNeckWhereSplitTouchingCannot) {
  // Discs r = 30 with centres 40 px apart: the neck (2 x 22 px) is wider than 0.7 r, so the
  // distance transform has one plateau; the k-means seeds cut at the neck.
  const cv::Mat a = test::discMask({200, 120}, {70, 60}, 30);
  const cv::Mat b = test::discMask({200, 120}, {110, 60}, 30);
  const Region r = regionOf(a | b);
  ASSERT_EQ(splitTouching(r, SplitParams{}).size(), 1u);
  std::vector<Region> p = splitInto(r, 2, 20);
  ASSERT_EQ(p.size(), 2u);
  std::sort(p.begin(), p.end(),
            [](const Region& x, const Region& y) { return x.centroid.x < y.centroid.x; });
  EXPECT_EQ(p[0].area + p[1].area, r.area);  // no watershed lines: the areas add up
  // By symmetry the cut is the line x = 90: each piece is the disc minus its lens half.
  const cv::Mat left = (a | b) & test::discMask({200, 120}, {70, 60}, 30);
  cv::Mat half = cv::Mat::zeros(120, 200, CV_8U);
  half(cv::Rect(0, 0, 90, 120)).setTo(255);
  const cv::Point2d cl = test::centroidOf(left & half);
  EXPECT_NEAR(p[0].centroid.x, cl.x, 1.0);
  EXPECT_NEAR(p[0].centroid.y, 60.0, 0.5);
  EXPECT_NEAR(p[1].centroid.x, 180.0 - cl.x, 1.0);
  EXPECT_NEAR(p[0].area, p[1].area, 0.02 * r.area);
}

TEST(SplitInto, TinyRegionsAndBadArgumentsAreHandled) {
  cv::Mat bw = cv::Mat::zeros(20, 20, CV_8U);
  bw(cv::Rect(5, 5, 2, 1)).setTo(255);
  const Region r = regionOf(bw);
  EXPECT_EQ(splitInto(r, 2, 1).size(), 1u);  // 2 px cannot make 2 pieces of >= 2 px
  EXPECT_EQ(splitInto(regionOf(test::discMask({80, 80}, {40, 40}, 10)), 2, 400).size(), 1u);
  expectError([&] { splitInto(r, 1, 1); }, ErrorCode::kInvalidArgument, "pieces");
  Region bad = r;
  bad.mask = cv::Mat();
  expectError([&] { splitInto(bad, 2, 1); }, ErrorCode::kInvalidArgument, "region");
}

TEST(Refine, TouchingBloomsAtOneDepthAreCut) {
  // Two 9 cm blooms at 0.5 m (27 px radius) whose centres are 6 cm (36 px) apart: one colour
  // region without a neck, one flat depth surface; 15 cm long, so more than one bloom.
  const RgbdFrame f = flatDiscs({{{130, 120}, 27}, {{166, 120}, 27}}, 0.5f);
  RefineParams off;
  off.max_major_axis = 0;
  ASSERT_EQ(run(f, off).size(), 1u);  // the failure this pins: one detection for two blooms
  auto out = run(f);
  ASSERT_EQ(out.size(), 2u);
  std::sort(out.begin(), out.end(), [](const auto& x, const auto& y) {
    return x.detection.centroid_color.x < y.detection.centroid_color.x;
  });
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE(out[i].location);
    EXPECT_TRUE(out[i].detection.ripe);
    EXPECT_NE(out[i].detection.type, FlowerType::kSmall);
    EXPECT_NEAR(out[i].location->p_Camera_Flower.z(), 0.5, 1e-3);
  }
  // Each piece's centre lies on its own bloom's side (true centres x = -0.05, +0.01 m at
  // 0.5 m: (130 - 159.5) / 600, (166 - 159.5) / 600), pulled toward the cut by the lens.
  const double xl = out[0].location->p_Camera_Flower.x(), xr = out[1].location->p_Camera_Flower.x();
  EXPECT_LT(xl, -0.045);
  EXPECT_GT(xl, -0.060);
  EXPECT_GT(xr, 0.005);
  EXPECT_LT(xr, 0.020);
}

TEST(Refine, OneLargeBloomIsNotCut) {
  // A single 10 cm bloom at 0.5 m (30 px radius): major axis 0.1 m < 0.12 m.
  const auto out = run(flatDiscs({{{160, 120}, 30}}, 0.5f));
  ASSERT_EQ(out.size(), 1u);
  EXPECT_NEAR(out[0].major_axis, 0.10, 0.005);
}

TEST(Refine, SharedMapGivesTheSameResultAndIsChecked) {
  const RgbdFrame f = flatDiscs({{{100, 100}, 25}, {{220, 140}, 25}}, 0.6f);
  FlowerDetector det(PipelineConfig::fiore());
  auto r = det.detect(f.color, View::kClose);
  const auto a = refineDetections(r.detections, f, det.config().localization, {}, true);
  const auto b =
      refineDetections(r.detections, f, det.config().localization, {}, true, depthToColorMap(f));
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i)
    EXPECT_EQ((a[i].location->p_Camera_Flower - b[i].location->p_Camera_Flower).norm(), 0.0);
  expectError(
      [&] {
        refineDetections(r.detections, f, det.config().localization, {}, true,
                         cv::Mat(3, 3, CV_32SC2));
      },
      ErrorCode::kInvalidArgument, "map");
  RefineParams bad;
  bad.max_major_axis = -1;
  expectError([&] { refineDetections(r.detections, f, det.config().localization, bad, true); },
              ErrorCode::kInvalidArgument, "max_major_axis");
}

TEST(Centre, PushedAlongTheViewingRayByTheOffset) {
  // A bloom off the optical axis: the centre lies centre_depth_offset beyond the measured
  // surface point, on the same ray (the correction keeps the bearing, adds depth).
  const RgbdFrame f = flatDiscs({{{240, 60}, 20}}, 0.4f);
  FlowerDetector det(PipelineConfig::fiore());
  auto r = det.detect(f.color, View::kClose);
  LocalizationParams lp = det.config().localization;
  auto locs = localizeAll(r.detections, f, lp);
  ASSERT_EQ(locs.size(), 1u);
  ASSERT_TRUE(locs[0]);
  const Vec3 s = locs[0]->p_Camera_Flower, c = locs[0]->p_Camera_Centre;
  EXPECT_NEAR((c - s).norm(), lp.centre_depth_offset, 1e-9);
  EXPECT_GT(lp.centre_depth_offset, 0.0);
  EXPECT_NEAR((c - s).normalized().dot(s.normalized()), 1.0, 1e-12);
  EXPECT_NEAR(s.z(), 0.4, 1e-6);  // p_Camera_Flower keeps its meaning: the visible surface
  lp.centre_depth_offset = 0;
  locs = localizeAll(r.detections, f, lp);
  EXPECT_EQ((locs[0]->p_Camera_Centre - locs[0]->p_Camera_Flower).norm(), 0.0);
  lp.centre_depth_offset = -0.01;
  expectError([&] { localizeAll(r.detections, f, lp); }, ErrorCode::kInvalidArgument,
              "centre_depth_offset");
}

TEST(Centre, FromThePeduncleWhenFoundElseFromTheRay) {
  FlowerLocation loc;
  loc.p_Camera_Flower = Vec3(0, 0, 0.5);
  loc.p_Camera_Centre = Vec3(0, 0, 0.53);
  PeduncleResult ped;  // not found
  ped.p_Camera_Centre = Vec3(0.01, 0, 0.52);
  EXPECT_EQ((flowerCentre(loc, ped) - loc.p_Camera_Centre).norm(), 0.0);
  ped.status = PeduncleStatus::kFound;
  EXPECT_EQ((flowerCentre(loc, ped) - ped.p_Camera_Centre).norm(), 0.0);
}

}  // namespace
}  // namespace fiore::perception
