#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "perception/pipeline.hpp"
#include "synthetic.hpp"

namespace fiore::perception {
namespace {

using test::expectError;

struct Blob {
  cv::Point centre;
  int radius;
};

// Leaves, soil, a grey pot, three flowers, one flower with a leaf-coloured hole and a 3x3
// flower-coloured speck under the area threshold.
struct Scene {
  cv::Mat img;
  std::vector<Blob> flowers;
};

Scene plantScene() {
  Scene s;
  s.img = test::image(320, 240);
  s.img(cv::Rect(0, 200, 320, 40)).setTo(test::kSoil);
  s.img(cv::Rect(270, 140, 50, 60)).setTo(test::kGrey);
  s.flowers = {{{50, 50}, 15}, {{150, 60}, 20}, {{250, 40}, 12}, {{90, 140}, 25}};
  for (const Blob& b : s.flowers)
    test::disc(s.img, b.centre, b.radius, test::kFlower);
  test::disc(s.img, {90, 140}, 8, test::kLeaf);  // the hole
  s.img(cv::Rect(200, 150, 3, 3)).setTo(test::kFlower);
  return s;
}

// Detections sorted by x, for comparison with the scene's flower list.
std::vector<Detection> byX(std::vector<Detection> d) {
  std::sort(d.begin(), d.end(), [](const Detection& a, const Detection& b) {
    return a.centroid_color.x < b.centroid_color.x;
  });
  return d;
}

void expectSceneDetections(const PipelineConfig& config, bool exactArea) {
  const Scene s = plantScene();
  FlowerDetector det(config);
  const DetectionResult r = det.detect(s.img, View::kClose);
  EXPECT_TRUE(r.flowers_present);
  ASSERT_EQ(r.detections.size(), 4u) << config.name;  // the 3x3 speck is gone
  const std::vector<Detection> d = byX(r.detections);
  std::vector<Blob> f = s.flowers;
  std::sort(f.begin(), f.end(),
            [](const Blob& a, const Blob& b) { return a.centre.x < b.centre.x; });
  for (std::size_t i = 0; i < f.size(); ++i) {
    const cv::Mat truth = test::discMask(s.img.size(), f[i].centre, f[i].radius);
    const cv::Point2d c = test::centroidOf(truth);
    EXPECT_NEAR(d[i].centroid_color.x, c.x, 1e-9) << config.name << " flower " << i;
    EXPECT_NEAR(d[i].centroid_color.y, c.y, 1e-9) << config.name << " flower " << i;
    // The holed flower is whole again: its area is the full disc's.
    if (exactArea) {
      EXPECT_EQ(d[i].area, cv::countNonZero(truth)) << config.name << " flower " << i;
      EXPECT_EQ(cv::countNonZero(fullMask(d[i], s.img.size()) != truth), 0);
    } else {
      EXPECT_NEAR(d[i].area, cv::countNonZero(truth), 0.05 * cv::countNonZero(truth));
    }
    EXPECT_TRUE(d[i].ripe);
    EXPECT_EQ(d[i].type, FlowerType::kOpen);
    EXPECT_GT(d[i].confidence, 0.8);
    EXPECT_LE(d[i].confidence, 1.0);
  }
}

TEST(Pipeline, ThesisConfigFindsTheFlowers) {
  expectSceneDetections(PipelineConfig::thesis(), true);
}

TEST(Pipeline, FioreConfigFindsTheFlowers) {
  expectSceneDetections(PipelineConfig::fiore(), false);
}

TEST(Pipeline, TouchingFlowersOneForThesisTwoForFiore) {
  cv::Mat img = test::image(240, 160);
  img(cv::Rect(0, 130, 240, 30)).setTo(test::kSoil);
  img(cv::Rect(200, 0, 40, 130)).setTo(test::kGrey);
  test::disc(img, {80, 60}, 20, test::kFlower);
  test::disc(img, {116, 60}, 20, test::kFlower);
  FlowerDetector thesis(PipelineConfig::thesis());
  EXPECT_EQ(thesis.detect(img).detections.size(), 1u);
  FlowerDetector fiore(PipelineConfig::fiore());
  const std::vector<Detection> d = byX(fiore.detect(img).detections);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_NEAR(d[0].centroid_color.x, 80, 2.0);
  EXPECT_NEAR(d[1].centroid_color.x, 116, 2.0);
  EXPECT_NEAR(d[0].centroid_color.x + d[1].centroid_color.x, 196, 1.0);
}

cv::Mat ripeAndPaleScene() {
  cv::Mat img = test::image(320, 240);
  img(cv::Rect(0, 190, 320, 50)).setTo(test::kSoil);
  test::disc(img, {80, 90}, 22, test::kFlower);
  test::disc(img, {220, 90}, 22, test::kPaleFlower);
  return img;
}

TEST(Pipeline, CloseViewTellsRipeFromPale) {
  PipelineConfig c = PipelineConfig::fiore();
  c.kmeans.clusters = 4;  // leaves, soil, ripe, pale
  FlowerDetector det(c);
  const std::vector<Detection> d = byX(det.detect(ripeAndPaleScene(), View::kClose).detections);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_TRUE(d[0].ripe);
  EXPECT_EQ(d[0].type, FlowerType::kOpen);
  EXPECT_DOUBLE_EQ(d[0].ripe_fraction, 1.0);
  EXPECT_FALSE(d[1].ripe);
  EXPECT_EQ(d[1].type, FlowerType::kClosed);
  EXPECT_DOUBLE_EQ(d[1].ripe_fraction, 0.0);
  EXPECT_DOUBLE_EQ(d[1].identified_fraction, 1.0);
}

TEST(Pipeline, FarViewIdentifiesWithoutJudgingRipeness) {
  PipelineConfig c = PipelineConfig::fiore();
  c.kmeans.clusters = 4;
  FlowerDetector det(c);
  const DetectionResult r = det.detect(ripeAndPaleScene(), View::kFar);
  EXPECT_TRUE(r.flowers_present);
  ASSERT_EQ(r.detections.size(), 2u);
  for (const Detection& d : r.detections) {
    EXPECT_FALSE(d.ripe);
    EXPECT_EQ(d.type, FlowerType::kUnknown);
  }
}

TEST(Pipeline, NoFlowersNoDetections) {
  cv::Mat img = test::image(160, 120);
  img(cv::Rect(0, 90, 160, 30)).setTo(test::kSoil);
  img(cv::Rect(120, 0, 40, 90)).setTo(test::kGrey);
  for (const PipelineConfig& c : {PipelineConfig::thesis(), PipelineConfig::fiore()}) {
    FlowerDetector det(c);
    const DetectionResult r = det.detect(img);
    EXPECT_FALSE(r.flowers_present);
    EXPECT_TRUE(r.detections.empty());
  }
}

TEST(Pipeline, CentresAreReusedAcrossFrames) {
  const Scene s = plantScene();
  PipelineConfig c = PipelineConfig::fiore();
  c.colour_stage = ColourStage::kKmeans;  // fiore's k-means path
  FlowerDetector det(c);
  EXPECT_TRUE(det.centres().empty());
  const DetectionResult first = det.detect(s.img);
  ASSERT_EQ(det.centres().size(), static_cast<std::size_t>(det.config().kmeans.clusters));
  const DetectionResult second = det.detect(s.img);
  ASSERT_EQ(second.detections.size(), first.detections.size());
  EXPECT_EQ(cv::countNonZero(first.flower_mask != second.flower_mask), 0);
  // A frame without flowers under old centres falls back to a fresh fit and still says none.
  cv::Mat plain = test::image(320, 240);
  plain(cv::Rect(0, 200, 320, 40)).setTo(test::kGrey);
  EXPECT_FALSE(det.detect(plain).flowers_present);
  det.resetCentres();
  EXPECT_TRUE(det.centres().empty());
}

TEST(Pipeline, DetectThenLocalizeOnAPlane) {
  const Scene s = plantScene();
  RgbdFrame f;
  f.color = s.img;
  f.color_intrinsics = test::intrinsics(320, 240, 300);
  f.depth_intrinsics = test::intrinsics(160, 120, 150);
  f.depth = cv::Mat(120, 160, CV_32F, cv::Scalar(0.875f));
  for (const PipelineConfig& c : {PipelineConfig::thesis(), PipelineConfig::fiore()}) {
    FlowerDetector det(c);
    for (const Detection& d : det.detect(f.color).detections) {
      const FlowerLocation loc = localize(d, f, c.localization);
      EXPECT_DOUBLE_EQ(loc.p_Camera_Flower.z(), 0.875) << c.name;
      // Same ray as the colour centroid (thesis: shrink exact; fiore: within a depth pixel).
      const Vec3 ray = backProject(f.color_intrinsics, d.centroid_color, 0.875);
      EXPECT_NEAR((loc.p_Camera_Flower - ray).norm(), 0, c.name == "thesis" ? 1e-12 : 0.004);
      const ApproachPose a = preApproach(loc.p_Camera_Flower, c.localization.eta,
                                         c.localization.offset, c.localization.roll);
      const Vec3 z = a.X_Camera_PreApproach.linear().col(2);
      EXPECT_NEAR((z - loc.p_Camera_Flower.normalized()).norm(), 0, 1e-12);
    }
  }
}

TEST(Pipeline, LocalizeAllSkipsFlowersWithoutDepth) {
  const Scene s = plantScene();
  RgbdFrame f;
  f.color = s.img;
  f.color_intrinsics = test::intrinsics(320, 240, 300);
  f.depth_intrinsics = test::intrinsics(160, 120, 150);
  f.depth = cv::Mat(120, 160, CV_32F, cv::Scalar(0.625f));
  f.depth(cv::Rect(0, 0, 50, 50)).setTo(0.0f);  // no return around the flower at (50, 50)
  for (const PipelineConfig& c : {PipelineConfig::thesis(), PipelineConfig::fiore()}) {
    FlowerDetector det(c);
    std::vector<Detection> d = byX(det.detect(f.color).detections);
    ASSERT_EQ(d.size(), 4u);
    const auto loc = localizeAll(d, f, c.localization);
    ASSERT_EQ(loc.size(), 4u);
    EXPECT_FALSE(loc[0].has_value()) << c.name;  // x = 50
    for (std::size_t i = 1; i < 4; ++i) {
      ASSERT_TRUE(loc[i].has_value()) << c.name << " " << i;
      EXPECT_DOUBLE_EQ(loc[i]->p_Camera_Flower.z(), 0.625);
      EXPECT_EQ(d[i].centroid_depth, loc[i]->centroid_depth);
    }
    EXPECT_TRUE(std::isnan(d[0].centroid_depth.x));
  }
  f.depth_intrinsics.fx = 0;
  std::vector<Detection> none;
  expectError([&] { localizeAll(none, f, LocalizationParams{}); }, ErrorCode::kInvalidArgument,
              "focal lengths");
}

TEST(Pipeline, MalformedInputIsRejected) {
  FlowerDetector det(PipelineConfig::thesis());
  expectError([&] { det.detect(cv::Mat()); }, ErrorCode::kInvalidArgument, "color: image is empty");
  expectError([&] { det.detect(cv::Mat(10, 10, CV_8UC4)); }, ErrorCode::kInvalidArgument,
              "CV_8UC3");
  PipelineConfig c = PipelineConfig::fiore();
  c.kmeans.clusters = 1;
  expectError([&] { FlowerDetector bad(c); }, ErrorCode::kInvalidArgument,
              "PipelineConfig 'fiore': kmeans.clusters: K must be in [2, 255]");
  c = PipelineConfig::thesis();
  c.localization.eta = -0.3;
  expectError([&] { FlowerDetector bad(c); }, ErrorCode::kInvalidArgument, "localization.eta");
  c = PipelineConfig::thesis();
  c.ripe_fraction = 1.5;
  expectError([&] { FlowerDetector bad(c); }, ErrorCode::kInvalidArgument, "ripe_fraction");
}

TEST(Pipeline, ConfidenceFavoursCompactFlowerColouredBlobs) {
  Detection disc;
  disc.mask = test::discMask({41, 41}, {20, 20}, 20);
  disc.bbox = cv::Rect(0, 0, 41, 41);
  disc.area = cv::countNonZero(disc.mask);
  disc.identified_fraction = 1.0;
  Detection ell = disc;  // an L-shaped blob of the same colour
  ell.mask = cv::Mat::zeros(41, 41, CV_8U);
  ell.mask(cv::Rect(0, 0, 6, 41)).setTo(255);
  ell.mask(cv::Rect(0, 35, 41, 6)).setTo(255);
  ell.area = cv::countNonZero(ell.mask);
  const double cd = computeConfidence(disc, 20), cl = computeConfidence(ell, 20);
  EXPECT_GT(cd, 0.95);
  EXPECT_LT(cl, cd - 0.15);
  Detection dull = disc;
  dull.identified_fraction = 0.2;
  EXPECT_LT(computeConfidence(dull, 20), cd - 0.3);
}

}  // namespace
}  // namespace fiore::perception
