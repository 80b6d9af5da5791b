#pragma once
// Vocabulary of the perception module: camera intrinsics, one RGB-D frame, one detection.
// Only images, depth and camera parameters come in, so the same code runs on a real camera.
//
// Pixel convention (OpenCV / ROS): pixel (u, v) covers [u - 0.5, u + 0.5] x [v - 0.5, v + 0.5],
// so its centre is the integer coordinate itself and the principal point cx, cy uses the same
// origin. Camera optical frame: z forward, x right, y down (REP-103).

#include <limits>
#include <opencv2/core.hpp>
#include <string_view>

#include "core/geometry.hpp"

namespace fiore::perception {

// Pinhole intrinsics of one stream (no distortion: frames are expected rectified).
struct CameraIntrinsics {
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0;  // px
  double cx = 0, cy = 0;  // px
};

// Throws fiore::Error(kInvalidArgument) naming `element` (e.g. "color_intrinsics") when a size
// is not positive or a focal length / principal point is non-finite or a focal length <= 0.
void validateIntrinsics(const CameraIntrinsics& k, std::string_view element);

struct RgbdFrame {
  cv::Mat color;  // CV_8UC3, BGR, color_intrinsics.width x height
  CameraIntrinsics color_intrinsics;
  cv::Mat depth;  // CV_32FC1, metres along the optical axis; 0 or NaN = no return (REP-118)
  CameraIntrinsics depth_intrinsics;
  // Pose of the depth optical frame in the colour optical frame (p_Color = X_ColorDepth *
  // p_Depth). Identity when the device already registers depth to the colour viewpoint.
  Pose X_ColorDepth = Pose::Identity();
  double stamp = 0;  // s
};

// Checks what the colour stage needs (colour image and its intrinsics).
void validateColor(const cv::Mat& bgr, const CameraIntrinsics* k);
// Checks the whole frame: colour, depth, both intrinsics, the extrinsic.
void validateFrame(const RgbdFrame& frame);

// Colour-only guess of what a detection is; shape-based female/male discrimination is future
// work, so only the open/closed distinction the thesis' colour ranges support is made.
enum class FlowerType {
  kUnknown,
  kOpen,    // ripe colours (close-view ripeness range): an open male flower, ready to pick
  kClosed,  // flower colours but not ripe ones: closed, unripe or seen from afar
  kSmall,   // not a male to pick (refine.hpp): the female's petal chroma, or too small
};

struct Detection {
  cv::Mat mask;                // CV_8U 0/255, the size of bbox (crop of the colour image)
  cv::Rect bbox;               // in colour pixels
  cv::Point2d centroid_color;  // colour px, mean of the mask pixels
  cv::Point2d centroid_depth{std::numeric_limits<double>::quiet_NaN(),
                             std::numeric_limits<double>::quiet_NaN()};  // set by localization
  int area = 0;                                                          // colour px
  double identified_fraction = 0;  // share of mask pixels inside the identification range
  double ripe_fraction = 0;        // share of mask pixels inside the ripeness range
  bool ripe = false;
  FlowerType type = FlowerType::kUnknown;
  double confidence = 0;  // [0, 1], see computeConfidence() in pipeline.cpp
};

// The detection's mask pasted into a full image of `size` (CV_8U 0/255).
cv::Mat fullMask(const Detection& d, cv::Size size);

}  // namespace fiore::perception
