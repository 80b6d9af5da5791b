#include <gtest/gtest.h>

#include <algorithm>

#include "perception/segmentation.hpp"
#include "synthetic.hpp"

namespace fiore::perception {
namespace {

using test::expectError;

cv::Mat blank(int w = 200, int h = 120) {
  return cv::Mat::zeros(h, w, CV_8U);
}

TEST(Segmentation, LabelsGiveExactCentroidsAndAreas) {
  cv::Mat bw = blank();
  bw(cv::Rect(10, 20, 20, 10)).setTo(255);  // x 10..29, y 20..29
  bw(cv::Rect(100, 50, 7, 31)).setTo(255);  // x 100..106, y 50..80
  const cv::Mat d = test::discMask(bw.size(), {160, 60}, 18);
  bw |= d;
  const std::vector<Region> r = labelRegions(bw);
  ASSERT_EQ(r.size(), 3u);
  EXPECT_EQ(r[0].area, 200);
  EXPECT_DOUBLE_EQ(r[0].centroid.x, 19.5);
  EXPECT_DOUBLE_EQ(r[0].centroid.y, 24.5);
  EXPECT_EQ(r[0].bbox, cv::Rect(10, 20, 20, 10));
  // Labels are in scan order of each region's first pixel: the disc (top y = 42) comes
  // before the bar (top y = 50).
  EXPECT_EQ(r[1].area, cv::countNonZero(d));
  EXPECT_NEAR(r[1].centroid.x, 160.0, 1e-9);
  EXPECT_NEAR(r[1].centroid.y, 60.0, 1e-9);
  EXPECT_EQ(r[2].area, 7 * 31);
  EXPECT_DOUBLE_EQ(r[2].centroid.x, 103.0);
  EXPECT_DOUBLE_EQ(r[2].centroid.y, 65.0);
  EXPECT_EQ(cv::countNonZero(r[2].mask), r[2].area);
  EXPECT_EQ(r[2].mask.size(), r[2].bbox.size());
}

TEST(Segmentation, SmallAreasAreRemoved) {
  cv::Mat bw = blank();
  bw(cv::Rect(10, 10, 5, 4)).setTo(255);   // 20 px: kept (bwareaopen keeps area >= P)
  bw(cv::Rect(50, 10, 19, 1)).setTo(255);  // 19 px: removed
  bw(cv::Rect(80, 10, 3, 3)).setTo(255);   // 9 px: removed
  bw.at<uchar>(30, 30) = 255;
  bw.at<uchar>(31, 31) = 255;  // 8-connected pair: 2 px, removed
  const cv::Mat out = removeSmallAreas(bw, 20);
  EXPECT_EQ(cv::countNonZero(out), 20);
  EXPECT_EQ(out.at<uchar>(10, 10), 255);
  // Diagonal neighbours belong together (8-connectivity): 2 x 10 diagonal px survive at 20.
  cv::Mat diag = blank();
  for (int i = 0; i < 20; ++i)
    diag.at<uchar>(40 + i, 40 + i) = 255;
  EXPECT_EQ(cv::countNonZero(removeSmallAreas(diag, 20)), 20);
}

TEST(Segmentation, HolesAreFilledButOpenBaysAreNot) {
  cv::Mat bw = blank();
  const cv::Mat full = test::discMask(bw.size(), {50, 60}, 25);
  bw |= full;
  bw.setTo(0, test::discMask(bw.size(), {50, 60}, 8));  // a hole
  // A U shape touching the image border: its inside is connected to the border, no hole.
  bw(cv::Rect(150, 0, 5, 40)).setTo(255);
  bw(cv::Rect(170, 0, 5, 40)).setTo(255);
  bw(cv::Rect(150, 40, 25, 5)).setTo(255);
  const cv::Mat filled = fillHoles(bw);
  EXPECT_EQ(cv::countNonZero(filled(cv::Rect(0, 0, 120, 120)) != full(cv::Rect(0, 0, 120, 120))),
            0);
  EXPECT_EQ(filled.at<uchar>(20, 160), 0);
  // A hole touching its region only diagonally (4-connected background) is still a hole.
  cv::Mat ring = blank(20, 20);
  ring(cv::Rect(5, 5, 5, 5)).setTo(255);
  ring.at<uchar>(7, 7) = 0;
  EXPECT_EQ(fillHoles(ring).at<uchar>(7, 7), 255);
}

TEST(Segmentation, CloseDiskZeroIsIdentity) {
  cv::Mat bw = blank();
  bw(cv::Rect(10, 10, 10, 10)).setTo(255);
  bw.at<uchar>(15, 15) = 0;
  EXPECT_EQ(cv::countNonZero(closeDisk(bw, 0) != bw), 0);
  EXPECT_EQ(closeDisk(bw, 1).at<uchar>(15, 15), 255);
}

cv::Mat touchingDiscs(cv::Size s, cv::Point a, cv::Point b, int r) {
  return test::discMask(s, a, r) | test::discMask(s, b, r);
}

TEST(Segmentation, TouchingDiscsAreSplitInTwo) {
  const cv::Mat bw = touchingDiscs({240, 120}, {100, 60}, {136, 60}, 20);
  const std::vector<Region> r = labelRegions(bw);
  ASSERT_EQ(r.size(), 1u);  // one region for the thesis' separation
  std::vector<Region> pieces = splitTouching(r[0], SplitParams{});
  ASSERT_EQ(pieces.size(), 2u);
  std::sort(pieces.begin(), pieces.end(),
            [](const Region& a, const Region& b) { return a.centroid.x < b.centroid.x; });
  EXPECT_EQ(pieces[0].area + pieces[1].area, r[0].area);  // no pixel lost to watershed lines
  EXPECT_NEAR(pieces[0].centroid.x + pieces[1].centroid.x, 236.0, 1.0);  // symmetric
  EXPECT_NEAR(pieces[0].centroid.x, 100.0, 2.0);
  EXPECT_NEAR(pieces[1].centroid.x, 136.0, 2.0);
  EXPECT_NEAR(pieces[0].centroid.y, 60.0, 0.5);
  EXPECT_NEAR(std::abs(pieces[0].area - pieces[1].area), 0, 0.03 * r[0].area);
}

TEST(Segmentation, ThreeTouchingDiscsAreSplitInThree) {
  cv::Mat bw = touchingDiscs({300, 120}, {60, 60}, {96, 60}, 20);
  bw |= test::discMask(bw.size(), {132, 60}, 20);
  const std::vector<Region> r = labelRegions(bw);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(splitTouching(r[0], SplitParams{}).size(), 3u);
}

TEST(Segmentation, SingleDiscAndEllipseAreNotSplit) {
  cv::Mat bw = test::discMask({200, 120}, {60, 60}, 25);
  cv::ellipse(bw, cv::Point(150, 60), cv::Size(40, 15), 20, 0, 360, cv::Scalar(255), cv::FILLED);
  const std::vector<Region> r = labelRegions(bw);
  ASSERT_EQ(r.size(), 2u);
  for (const Region& region : r)
    EXPECT_EQ(splitTouching(region, SplitParams{}).size(), 1u);
}

TEST(Segmentation, RejectsMalformedInput) {
  expectError([] { labelRegions(cv::Mat()); }, ErrorCode::kInvalidArgument,
              "binary image is empty");
  expectError([] { fillHoles(cv::Mat(4, 4, CV_32F)); }, ErrorCode::kInvalidArgument, "CV_8U");
  expectError([] { removeSmallAreas(cv::Mat::zeros(4, 4, CV_8U), -1); },
              ErrorCode::kInvalidArgument, "min_area");
  expectError([] { binarizeOtsu(cv::Mat(4, 4, CV_8UC3), cv::Mat::zeros(5, 4, CV_8U)); },
              ErrorCode::kInvalidArgument, "mask must be CV_8U of the image's size");
  Region bad;
  bad.bbox = cv::Rect(0, 0, 3, 3);
  bad.mask = cv::Mat::zeros(2, 2, CV_8U);
  expectError([&] { splitTouching(bad, SplitParams{}); }, ErrorCode::kInvalidArgument, "bbox size");
}

}  // namespace
}  // namespace fiore::perception
