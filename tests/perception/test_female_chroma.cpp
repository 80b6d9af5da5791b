// Female petal chroma (color.hpp: femaleChroma; refine.hpp: RefineParams::female_chroma).
// Pixels are made the way the twin's renderer makes them, independently of the code under
// test: material colour times a scalar light level, clamped at 1, rounded to 8 bits. A male
// petal (RGB 1.0 / 0.863 / 0.0) keeps B = 0 at every light level; a female one (1.0 / 0.80 /
// 0.05) keeps B / R = 0.05 until R clips, more after.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "perception/color.hpp"
#include "perception/pipeline.hpp"
#include "perception/refine.hpp"
#include "synthetic.hpp"

namespace fiore::perception {
namespace {

using test::expectError;

// BGR8 pixel of material (r, g, b) in [0, 1] under light level `lit`.
cv::Vec3b lit(double r, double g, double b, double level) {
  auto q = [&](double c) {
    return static_cast<std::uint8_t>(std::lround(255.0 * std::min(1.0, c * level)));
  };
  return {q(b), q(g), q(r)};
}
cv::Vec3b male(double level) {
  return lit(1.0, 220.0 / 255.0, 0.0, level);
}
cv::Vec3b female(double level) {
  return lit(1.0, 0.80, 0.05, level);
}

TEST(FemaleChroma, MaleNeverFemaleAlwaysOverLightLevels) {
  // Light levels from the dimmest pixel the stage reads (R >= 20: level 0.08) to strong
  // over-exposure (level 3: R and G clip). Every level on its own one-pixel-per-level image.
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> level(0.08, 3.0);
  const FemaleChromaParams p;
  for (int trial = 0; trial < 200; ++trial) {
    const double l = level(rng);
    cv::Mat img(4, 4, CV_8UC3, cv::Scalar::all(0));
    img.setTo(cv::Scalar(male(l)[0], male(l)[1], male(l)[2]));
    const cv::Mat all(4, 4, CV_8U, cv::Scalar(255));
    const ChromaShare m = femaleChroma(img, all, p);
    EXPECT_EQ(m.petal, 16) << l;
    EXPECT_EQ(m.blue, 0) << l;
    EXPECT_FALSE(m.female) << l;
    img.setTo(cv::Scalar(female(l)[0], female(l)[1], female(l)[2]));
    const ChromaShare f = femaleChroma(img, all, p);
    EXPECT_EQ(f.petal, 16) << l;
    EXPECT_EQ(f.blue, 16) << l;
    EXPECT_DOUBLE_EQ(f.share, 1.0) << l;
    EXPECT_TRUE(f.female) << l;
  }
}

TEST(FemaleChroma, ShareCountsOnlyPetalPixelsInsideTheMask) {
  // 10 x 10 image: 30 female pixels, 50 male pixels, 10 leaf, 5 grey, 5 too dark; the mask
  // leaves out 10 of the female pixels. Expected petal 20 + 50, blue 20.
  cv::Mat img(10, 10, CV_8UC3);
  cv::Mat mask(10, 10, CV_8U, cv::Scalar(255));
  int k = 0;
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10; ++x, ++k) {
      cv::Vec3b& px = img.at<cv::Vec3b>(y, x);
      if (k < 30) {
        px = female(0.6);
        if (k < 10) mask.at<std::uint8_t>(y, x) = 0;
      } else if (k < 80) {
        px = male(0.6);
      } else if (k < 90) {
        px = lit(0.18, 0.48, 0.16, 1.0);  // leaf: green is the largest channel
      } else if (k < 95) {
        px = cv::Vec3b(128, 128, 128);  // grey: normalized B above b_max
      } else {
        px = female(0.05);  // R = 13 < min_value
      }
    }
  const ChromaShare c = femaleChroma(img, mask, FemaleChromaParams{});
  EXPECT_EQ(c.petal, 70);
  EXPECT_EQ(c.blue, 20);
  EXPECT_NEAR(c.share, 20.0 / 70.0, 1e-12);
  EXPECT_FALSE(c.female);
  FemaleChromaParams low;
  low.female_share = 0.25;
  EXPECT_TRUE(femaleChroma(img, mask, low).female);
  // Too few petal pixels: no verdict.
  FemaleChromaParams many;
  many.min_pixels = 71;
  many.female_share = 0.1;
  EXPECT_FALSE(femaleChroma(img, mask, many).female);
}

TEST(FemaleChroma, MalformedInputThrows) {
  const cv::Mat img(8, 8, CV_8UC3, cv::Scalar(0, 200, 255));
  const cv::Mat mask(8, 8, CV_8U, cv::Scalar(255));
  expectError([&] { femaleChroma(cv::Mat(), mask, {}); }, ErrorCode::kInvalidArgument, "empty");
  expectError([&] { femaleChroma(img, cv::Mat(7, 8, CV_8U, cv::Scalar(255)), {}); },
              ErrorCode::kInvalidArgument, "mask");
  expectError([&] { femaleChroma(img, cv::Mat(8, 8, CV_32F, cv::Scalar(1)), {}); },
              ErrorCode::kInvalidArgument, "mask");
  expectError([&] { femaleChroma(cv::Mat(8, 8, CV_8UC1, cv::Scalar(9)), mask, {}); },
              ErrorCode::kInvalidArgument, "CV_8UC3");
  FemaleChromaParams p;
  p.blue_min = 0;
  expectError([&] { femaleChroma(img, mask, p); }, ErrorCode::kInvalidArgument, "blue_min");
  p = {};
  p.female_share = 1.5;
  expectError([&] { femaleChroma(img, mask, p); }, ErrorCode::kInvalidArgument, "female_share");
  RefineParams rp;
  rp.female_chroma = true;  // (off by default: its parameters are checked when on)
  rp.chroma.min_pixels = 0;
  expectError([&] { rp.validate(); }, ErrorCode::kInvalidArgument, "min_pixels");
}

// A male-sized bloom (9 cm across at 0.5 m) in the female's colour: the size verdict lets it
// through, the chroma marks it; the male colour stays ripe; with the test off both are ripe.
// Also without any depth (unlocated): the chroma needs no location.
TEST(FemaleChroma, RefineMarksFemaleColouredBloomsAtAnySize) {
  constexpr int kW = 320, kH = 240;
  constexpr double kF = 300.0;
  for (int withDepth = 0; withDepth < 2; ++withDepth)
    for (int isFemale = 0; isFemale < 2; ++isFemale)
      for (int on = 0; on < 2; ++on) {
        RgbdFrame f;
        f.color = test::image(kW, kH);
        f.depth = cv::Mat(kH, kW, CV_32F, cv::Scalar(withDepth ? 2.0f : 0.0f));
        f.color_intrinsics = f.depth_intrinsics = test::intrinsics(kW, kH, kF);
        const cv::Mat m = test::discMask({kW, kH}, {160, 120}, 27);  // 54 px = 9 cm at 0.5 m
        const cv::Vec3b c = isFemale ? female(0.7) : male(0.7);
        f.color.setTo(cv::Scalar(c[0], c[1], c[2]), m);
        if (withDepth) f.depth.setTo(0.5f, m);
        FlowerDetector det(PipelineConfig::fiore());
        auto r = det.detect(f.color, View::kClose);
        ASSERT_EQ(r.detections.size(), 1u);
        ASSERT_TRUE(r.detections[0].ripe);  // both pass the ripeness range after normalization
        RefineParams rp;
        rp.female_chroma = on;
        const auto out =
            refineDetections(std::move(r.detections), f, det.config().localization, rp, true);
        ASSERT_EQ(out.size(), 1u);
        const LocatedDetection& d = out[0];
        EXPECT_EQ(d.location.has_value(), withDepth == 1);
        EXPECT_EQ(d.chroma.has_value(), on == 1);
        const bool marked = on && isFemale;
        EXPECT_EQ(d.detection.ripe, !marked) << withDepth << isFemale << on;
        EXPECT_EQ(d.detection.type == FlowerType::kSmall, marked) << withDepth << isFemale << on;
        if (d.chroma) {
          EXPECT_EQ(d.chroma->petal, cv::countNonZero(d.detection.mask));
          EXPECT_DOUBLE_EQ(d.chroma->share, isFemale ? 1.0 : 0.0);
        }
      }
}

}  // namespace
}  // namespace fiore::perception

namespace fiore::perception {
namespace {

// Session 8 speed: the fused colour test equals normalizing first, bit for bit, on random
// images (every value of the largest channel, dark pixels included) and on shaded petals.
TEST(NormalizedRangeMask, EqualsNormalizeThenRangeMask) {
  std::mt19937 rng(88);
  for (int trial = 0; trial < 20; ++trial) {
    cv::Mat img(37, 53, CV_8UC3);
    cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(256));
    if (trial % 2)  // shaded flower colours: the range's boundaries are crossed often
      for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x)
          img.at<cv::Vec3b>(y, x) =
              lit(1.0, 0.7 + 0.3 * ((x * 7 + y) % 31) / 30.0, ((x + y) % 9) / 30.0,
                  0.02 + ((x * 13 + y * 5) % 97) / 40.0);
    for (int mv : {1, 20, 200}) {
      for (const RgbRange& r : {RgbRange::identification(), RgbRange::ripeness()}) {
        const cv::Mat a = normalizedRangeMask(img, mv, r);
        const cv::Mat b = rangeMask(normalizeBrightness(img, mv), r);
        EXPECT_EQ(cv::countNonZero(a != b), 0) << trial << " " << mv;
      }
    }
  }
  expectError([] { normalizedRangeMask(cv::Mat(4, 4, CV_8UC3), 0, RgbRange::identification()); },
              ErrorCode::kInvalidArgument, "min_value");
  expectError([] { normalizedRangeMask(cv::Mat(), 20, RgbRange::identification()); },
              ErrorCode::kInvalidArgument, "empty");
}

}  // namespace
}  // namespace fiore::perception
