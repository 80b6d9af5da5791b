#include <gtest/gtest.h>

#include "perception/color.hpp"
#include "synthetic.hpp"

namespace fiore::perception {
namespace {

using test::expectError;

// Boundaries of 4.3.2: R > 220, G in [180, 240], B in [0, 80], R - G > 15.
TEST(RgbRange, IdentificationBoundaries) {
  const RgbRange id = RgbRange::identification();
  EXPECT_TRUE(id.contains(255, 220, 0));   // the thesis' flower colour (Fig. 4.7)
  EXPECT_FALSE(id.contains(220, 190, 0));  // R = 220 is not > 220
  EXPECT_TRUE(id.contains(221, 190, 0));
  EXPECT_TRUE(id.contains(255, 180, 0));  // G = 180 included
  EXPECT_FALSE(id.contains(255, 179, 0));
  EXPECT_TRUE(id.contains(255, 239, 80));  // G = 239 (R - G = 16), B = 80 included
  EXPECT_FALSE(id.contains(255, 220, 81));
  EXPECT_FALSE(id.contains(255, 241, 0));  // G above 240
  EXPECT_FALSE(id.contains(240, 225, 0));  // R - G = 15 is not > 15
  EXPECT_TRUE(id.contains(240, 224, 0));   // R - G = 16
  EXPECT_FALSE(id.contains(255, 250, 0));  // plain yellow: G too high
}

// Boundaries of 4.3.3: R > 240, G in [180, 255], B in [0, 40], no R - G constraint.
TEST(RgbRange, RipenessBoundaries) {
  const RgbRange ripe = RgbRange::ripeness();
  EXPECT_TRUE(ripe.contains(255, 220, 0));
  EXPECT_FALSE(ripe.contains(240, 220, 0));  // R = 240 is not > 240
  EXPECT_TRUE(ripe.contains(241, 220, 0));
  EXPECT_TRUE(ripe.contains(241, 180, 40));  // G = 180, B = 40 included
  EXPECT_FALSE(ripe.contains(241, 179, 0));
  EXPECT_FALSE(ripe.contains(241, 200, 41));
  EXPECT_TRUE(ripe.contains(245, 255, 0));    // G above R is fine when R is this high
  EXPECT_FALSE(ripe.contains(230, 200, 60));  // the pale flower: identified, not ripe
  EXPECT_TRUE(RgbRange::identification().contains(230, 200, 60));
}

TEST(RgbRange, MaskAndFraction) {
  cv::Mat img = test::image(10, 10);
  img(cv::Rect(0, 0, 5, 10)).setTo(test::kFlower);
  const cv::Mat m = rangeMask(img, RgbRange::ripeness());
  EXPECT_EQ(cv::countNonZero(m), 50);
  cv::Mat all(img.size(), CV_8U, cv::Scalar(255));
  EXPECT_DOUBLE_EQ(rangeFraction(img, all, RgbRange::ripeness()), 0.5);
  EXPECT_DOUBLE_EQ(rangeFraction(img, cv::Mat::zeros(img.size(), CV_8U), RgbRange::ripeness()),
                   0.0);
}

TEST(MeanRgbRule, ListingB1) {
  const MeanRgbRule rule;
  EXPECT_TRUE(rule.accepts(255, 220, 0));
  EXPECT_FALSE(rule.accepts(210, 200, 0));   // meanR > 210 strict
  EXPECT_FALSE(rule.accepts(230, 160, 0));   // 160 < meanG strict
  EXPECT_FALSE(rule.accepts(230, 240, 0));   // meanG < 240 strict
  EXPECT_FALSE(rule.accepts(230, 200, 80));  // meanB < 80 strict
}

// A plant-like scene: leaves (green), flowers (yellow), soil and a grey pot (brown / grey).
cv::Mat plantScene() {
  cv::Mat img = test::image(320, 240);
  img(cv::Rect(0, 180, 320, 60)).setTo(test::kSoil);
  img(cv::Rect(250, 120, 60, 60)).setTo(test::kGrey);
  test::disc(img, {60, 60}, 15, test::kFlower);
  test::disc(img, {160, 90}, 20, test::kFlower);
  test::disc(img, {240, 50}, 12, test::kFlower);
  return img;
}

void expectFlowerClusterIsYellow(const KmeansParams& params) {
  const cv::Mat img = plantScene();
  const Clustering c = clusterAb(img, abPlane(img), params, RgbRange::identification());
  ASSERT_EQ(c.centres.size(), 3u);
  const std::vector<int> flowers = flowerClusters(c, MeanRgbRule{});
  ASSERT_EQ(flowers.size(), 1u);
  const int k = flowers[0];
  EXPECT_NEAR(c.mean_bgr[k][0], 0, 1e-9);
  EXPECT_NEAR(c.mean_bgr[k][1], 220, 1e-9);
  EXPECT_NEAR(c.mean_bgr[k][2], 255, 1e-9);
  EXPECT_DOUBLE_EQ(c.identified_fraction[k], 1.0);
  // The flower cluster is exactly the yellow pixels.
  const cv::Mat yellow = rangeMask(img, RgbRange::ripeness());
  EXPECT_EQ(cv::countNonZero((c.labels == k) != yellow), 0);
}

TEST(Kmeans, ThesisFullFitChoosesTheYellowCluster) {
  KmeansParams p;  // K = 3, 3 attempts, every pixel
  expectFlowerClusterIsYellow(p);
}

TEST(Kmeans, SubsampleFitChoosesTheYellowCluster) {
  KmeansParams p;
  p.fit_samples = 2000;
  expectFlowerClusterIsYellow(p);
}

TEST(Kmeans, ReusedCentresGiveTheSamePartition) {
  const cv::Mat img = plantScene();
  const cv::Mat ab = abPlane(img);
  KmeansParams p;
  p.fit_samples = 2000;
  const Clustering first = clusterAb(img, ab, p, RgbRange::identification());
  const Clustering again = clusterAb(img, ab, p, RgbRange::identification(), first.centres);
  EXPECT_EQ(cv::countNonZero(first.labels != again.labels), 0);
  for (std::size_t k = 0; k < first.centres.size(); ++k) {
    EXPECT_NEAR(first.centres[k][0], again.centres[k][0], 1e-3);
    EXPECT_NEAR(first.centres[k][1], again.centres[k][1], 1e-3);
  }
}

TEST(Kmeans, NoFlowerClusterInAPlainPlant) {
  cv::Mat img = test::image(64, 48);
  img(cv::Rect(0, 30, 64, 18)).setTo(test::kSoil);
  img(cv::Rect(40, 0, 24, 30)).setTo(test::kGrey);
  const Clustering c = clusterAb(img, abPlane(img), KmeansParams{}, RgbRange::identification());
  EXPECT_TRUE(flowerClusters(c, MeanRgbRule{}).empty());
}

TEST(Kmeans, RejectsBadParameters) {
  const cv::Mat img = plantScene();
  const cv::Mat ab = abPlane(img);
  KmeansParams p;
  p.clusters = 1;
  expectError([&] { clusterAb(img, ab, p, RgbRange::identification()); },
              ErrorCode::kInvalidArgument, "K must be in [2, 255]");
  p = KmeansParams{};
  p.attempts = 0;
  expectError([&] { clusterAb(img, ab, p, RgbRange::identification()); },
              ErrorCode::kInvalidArgument, "attempts");
  expectError([&] { abPlane(cv::Mat()); }, ErrorCode::kInvalidArgument, "image is empty");
  expectError([&] { abPlane(cv::Mat(4, 4, CV_8UC1)); }, ErrorCode::kInvalidArgument, "CV_8UC3");
  expectError(
      [&] { clusterAb(img, ab, KmeansParams{}, RgbRange::identification(), {cv::Vec2f(0, 0)}); },
      ErrorCode::kInvalidArgument, "initial centres must number K");
}

}  // namespace
}  // namespace fiore::perception

namespace fiore::perception {
namespace {

TEST(Color, NormalizeBrightnessKeepsHueAndDropsTheLightLevel) {
  cv::Mat img(1, 4, CV_8UC3);
  img.at<cv::Vec3b>(0, 0) = cv::Vec3b(0, 110, 128);  // a shaded ripe petal (BGR)
  img.at<cv::Vec3b>(0, 1) = cv::Vec3b(0, 220, 255);  // already at full brightness
  img.at<cv::Vec3b>(0, 2) = cv::Vec3b(5, 4, 10);     // too dark for a hue
  img.at<cv::Vec3b>(0, 3) = cv::Vec3b(64, 64, 64);   // grey stays neutral
  const cv::Mat n = normalizeBrightness(img, 20);
  EXPECT_EQ(n.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 219, 255));  // 110 * 255 / 128 = 219.1
  EXPECT_EQ(n.at<cv::Vec3b>(0, 1), cv::Vec3b(0, 220, 255));
  EXPECT_EQ(n.at<cv::Vec3b>(0, 2), cv::Vec3b(0, 0, 0));
  EXPECT_EQ(n.at<cv::Vec3b>(0, 3), cv::Vec3b(255, 255, 255));
  EXPECT_THROW(normalizeBrightness(img, 0), Error);
  EXPECT_THROW(normalizeBrightness(cv::Mat(), 20), Error);
}

}  // namespace
}  // namespace fiore::perception
