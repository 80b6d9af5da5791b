#pragma once
// Synthetic scenes for the perception tests: flat colours, exact shapes, known answers.

#include <gtest/gtest.h>

#include <functional>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "core/error.hpp"
#include "perception/types.hpp"

namespace fiore::perception::test {

// BGR colours of the scene (thesis 4.3.2: a ripe flower is about RGB 255/220/0).
inline const cv::Scalar kFlower(0, 220, 255);
inline const cv::Scalar kPaleFlower(60, 200, 230);  // identification range, not ripeness
inline const cv::Scalar kLeaf(50, 150, 60);
inline const cv::Scalar kSoil(60, 90, 120);
inline const cv::Scalar kGrey(128, 128, 128);

inline cv::Mat image(int w = 320, int h = 240, const cv::Scalar& bg = kLeaf) {
  return cv::Mat(h, w, CV_8UC3, bg);
}

inline void disc(cv::Mat& img, cv::Point c, int r, const cv::Scalar& colour) {
  cv::circle(img, c, r, colour, cv::FILLED, cv::LINE_8);
}

// Mask and centroid of one drawn shape, as ground truth.
inline cv::Point2d centroidOf(const cv::Mat& mask) {
  const cv::Moments m = cv::moments(mask, true);
  return {m.m10 / m.m00, m.m01 / m.m00};
}
inline cv::Mat discMask(cv::Size s, cv::Point c, int r) {
  cv::Mat m = cv::Mat::zeros(s, CV_8U);
  cv::circle(m, c, r, cv::Scalar(255), cv::FILLED, cv::LINE_8);
  return m;
}

inline CameraIntrinsics intrinsics(int w, int h, double f) {
  return {w, h, f, f, (w - 1) / 2.0, (h - 1) / 2.0};
}

// Expects fn() to throw fiore::Error with `code` and a what() containing `text`.
inline void expectError(const std::function<void()>& fn, ErrorCode code, const std::string& text) {
  try {
    fn();
    ADD_FAILURE() << "expected fiore::Error containing '" << text << "'";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), code) << e.what();
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

}  // namespace fiore::perception::test
