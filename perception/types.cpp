#include "perception/types.hpp"

#include <cmath>
#include <string>

#include "core/error.hpp"

namespace fiore::perception {

namespace {

std::string sizeText(int w, int h) {
  return std::to_string(w) + "x" + std::to_string(h);
}

}  // namespace

void validateIntrinsics(const CameraIntrinsics& k, std::string_view element) {
  const std::string el(element);
  if (k.width <= 0 || k.height <= 0)
    throw Error(ErrorCode::kInvalidArgument, "CameraIntrinsics", el,
                "width and height must be positive, got " + sizeText(k.width, k.height));
  if (!std::isfinite(k.fx) || !std::isfinite(k.fy) || !std::isfinite(k.cx) || !std::isfinite(k.cy))
    throw Error(ErrorCode::kInvalidArgument, "CameraIntrinsics", el,
                "fx, fy, cx and cy must be finite");
  if (k.fx <= 0 || k.fy <= 0)
    throw Error(ErrorCode::kInvalidArgument, "CameraIntrinsics", el,
                "focal lengths fx and fy must be positive");
}

void validateColor(const cv::Mat& bgr, const CameraIntrinsics* k) {
  if (bgr.empty()) throw Error(ErrorCode::kInvalidArgument, "RgbdFrame", "color", "image is empty");
  if (bgr.type() != CV_8UC3)
    throw Error(ErrorCode::kInvalidArgument, "RgbdFrame", "color",
                "image must be CV_8UC3 (BGR8), got type " + std::to_string(bgr.type()));
  if (k) {
    validateIntrinsics(*k, "color_intrinsics");
    if (bgr.cols != k->width || bgr.rows != k->height)
      throw Error(ErrorCode::kInvalidArgument, "RgbdFrame", "color",
                  "image is " + sizeText(bgr.cols, bgr.rows) + " but color_intrinsics say " +
                      sizeText(k->width, k->height));
  }
}

void validateFrame(const RgbdFrame& f) {
  validateColor(f.color, &f.color_intrinsics);
  if (f.depth.empty())
    throw Error(ErrorCode::kInvalidArgument, "RgbdFrame", "depth", "image is empty");
  if (f.depth.type() != CV_32FC1)
    throw Error(ErrorCode::kInvalidArgument, "RgbdFrame", "depth",
                "image must be CV_32FC1 in metres, got type " + std::to_string(f.depth.type()));
  validateIntrinsics(f.depth_intrinsics, "depth_intrinsics");
  if (f.depth.cols != f.depth_intrinsics.width || f.depth.rows != f.depth_intrinsics.height)
    throw Error(ErrorCode::kInvalidArgument, "RgbdFrame", "depth",
                "image is " + sizeText(f.depth.cols, f.depth.rows) + " but depth_intrinsics say " +
                    sizeText(f.depth_intrinsics.width, f.depth_intrinsics.height));
  if (!allFinite(f.X_ColorDepth))
    throw Error(ErrorCode::kInvalidArgument, "RgbdFrame", "X_ColorDepth", "pose must be finite");
}

cv::Mat fullMask(const Detection& d, cv::Size size) {
  cv::Mat out = cv::Mat::zeros(size, CV_8U);
  const cv::Rect inside = d.bbox & cv::Rect(0, 0, size.width, size.height);
  if (!d.mask.empty() && inside.area() > 0) d.mask(inside - d.bbox.tl()).copyTo(out(inside));
  return out;
}

}  // namespace fiore::perception
