#include "perception/localization.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "core/error.hpp"

namespace fiore::perception {

namespace {

bool validDepth(float z, const LocalizationParams& p) {
  return std::isfinite(z) && z > 0 && z >= p.min_depth && z <= p.max_depth;
}

double medianOf(std::vector<double>& v) {
  const std::size_t n = v.size();
  std::nth_element(v.begin(), v.begin() + n / 2, v.end());
  const double hi = v[n / 2];
  if (n % 2) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + n / 2));
}

void validateParams(const LocalizationParams& p) {
  if (!std::isfinite(p.min_depth) || !std::isfinite(p.max_depth) || p.min_depth < 0 ||
      p.max_depth <= p.min_depth)
    throw Error(ErrorCode::kInvalidArgument, "LocalizationParams", "min_depth/max_depth",
                "need 0 <= min_depth < max_depth, both finite");
  if (!(std::isfinite(p.centre_depth_offset) && p.centre_depth_offset >= 0))
    throw Error(ErrorCode::kInvalidArgument, "LocalizationParams", "centre_depth_offset",
                "must be finite and >= 0");
  if (!(p.mad_k > 0) || !(p.mad_floor >= 0) || p.erode_px < 0)
    throw Error(ErrorCode::kInvalidArgument, "LocalizationParams", "mad_k/mad_floor/erode_px",
                "need mad_k > 0, mad_floor >= 0, erode_px >= 0");
}

}  // namespace

Vec3 backProject(const CameraIntrinsics& k, const cv::Point2d& px, double z) {
  return {(px.x - k.cx) * z / k.fx, (px.y - k.cy) * z / k.fy, z};
}

cv::Point2d project(const CameraIntrinsics& k, const Vec3& p) {
  return {k.fx * p.x() / p.z() + k.cx, k.fy * p.y() / p.z() + k.cy};
}

cv::Mat depthToColorMap(const RgbdFrame& f) {
  validateFrame(f);
  const CameraIntrinsics& kc = f.color_intrinsics;
  const CameraIntrinsics& kd = f.depth_intrinsics;
  cv::Mat map(f.depth.size(), CV_32SC2);
  cv::Mat zc(f.depth.size(), CV_32F, cv::Scalar(0));  // colour-frame z of valid returns
  const Mat3 R = f.X_ColorDepth.linear();
  const Vec3 t = f.X_ColorDepth.translation();
  // R * backProject(u, v, z) + t = z * (a(u) + b(v)) + t with the ray parts per column / row.
  std::vector<Vec3> a(static_cast<std::size_t>(map.cols));
  for (int u = 0; u < map.cols; ++u)
    a[static_cast<std::size_t>(u)] = R.col(0) * ((u - kd.cx) / kd.fx);
  for (int v = 0; v < map.rows; ++v) {
    const float* zr = f.depth.ptr<float>(v);
    auto* out = map.ptr<cv::Vec2i>(v);
    float* zo = zc.ptr<float>(v);
    const Vec3 b = R.col(1) * ((v - kd.cy) / kd.fy) + R.col(2);
    for (int u = 0; u < map.cols; ++u) {
      const bool valid = std::isfinite(zr[u]) && zr[u] > 0;
      const double z = valid ? zr[u] : 1.0;
      const Vec3 pc = z * (a[static_cast<std::size_t>(u)] + b) + t;
      if (!(pc.z() > 0)) {
        out[u] = cv::Vec2i(-1, -1);
        continue;
      }
      const cv::Point2d px = project(kc, pc);
      const bool inside =
          px.x > -0.5 && px.y > -0.5 && px.x < kc.width - 0.5 && px.y < kc.height - 0.5;
      out[u] = inside ? cv::Vec2i(static_cast<int>(std::lround(px.x)),
                                  static_cast<int>(std::lround(px.y)))
                      : cv::Vec2i(-1, -1);
      if (inside && valid) zo[u] = static_cast<float>(pc.z());
    }
  }
  // Occlusion: with a baseline between the sensors, the depth camera sees background beside a
  // near object's edge that the colour camera sees hidden behind it. Those returns land on the
  // near object's colour pixels; a z-buffer over cells a little larger than one depth pixel's
  // footprint in the colour image keeps the nearest surface and unmaps returns behind it.
  if (!f.X_ColorDepth.translation().isZero(0.0)) {
    const double ratio = std::max(kc.fx / kd.fx, kc.fy / kd.fy);
    const int cell = std::max(1, static_cast<int>(std::ceil(1.25 * ratio)));
    const int gw = kc.width / cell + 1, gh = kc.height / cell + 1;
    cv::Mat zbuf(gh, gw, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));
    for (int v = 0; v < map.rows; ++v) {
      const auto* m = map.ptr<cv::Vec2i>(v);
      const float* zo = zc.ptr<float>(v);
      for (int u = 0; u < map.cols; ++u) {
        if (zo[u] <= 0) continue;
        float& b = zbuf.at<float>(m[u][1] / cell, m[u][0] / cell);
        b = std::min(b, zo[u]);
      }
    }
    for (int v = 0; v < map.rows; ++v) {
      auto* m = map.ptr<cv::Vec2i>(v);
      const float* zo = zc.ptr<float>(v);
      for (int u = 0; u < map.cols; ++u) {
        if (zo[u] <= 0) continue;
        const float near = zbuf.at<float>(m[u][1] / cell, m[u][0] / cell);
        if (zo[u] > near + 0.02f + 0.01f * near * near) m[u] = cv::Vec2i(-1, -1);
      }
    }
  }
  return map;
}

cv::Mat registerMask(const Detection& d, const RgbdFrame& f, Registration mode,
                     const cv::Mat* map) {
  if (d.mask.empty() || d.mask.type() != CV_8U || d.mask.size() != d.bbox.size())
    throw Error(ErrorCode::kInvalidArgument, "registerMask", "detection.mask",
                "mask must be a non-empty CV_8U of the bbox size");
  const CameraIntrinsics& kc = f.color_intrinsics;
  const CameraIntrinsics& kd = f.depth_intrinsics;
  cv::Mat out = cv::Mat::zeros(f.depth.size(), CV_8U);
  auto inMask = [&](long uc, long vc) {
    const long x = uc - d.bbox.x, y = vc - d.bbox.y;
    return x >= 0 && y >= 0 && x < d.bbox.width && y < d.bbox.height &&
           d.mask.at<std::uint8_t>(static_cast<int>(y), static_cast<int>(x)) != 0;
  };
  if (mode == Registration::kScale) {
    // Centre-aligned nearest-neighbour shrink (pixel centres map to pixel centres).
    const double sx = static_cast<double>(kc.width) / kd.width;
    const double sy = static_cast<double>(kc.height) / kd.height;
    for (int v = 0; v < out.rows; ++v)
      for (int u = 0; u < out.cols; ++u)
        if (inMask(std::lround(std::floor((u + 0.5) * sx)),
                   std::lround(std::floor((v + 0.5) * sy))))
          out.at<std::uint8_t>(v, u) = 255;
    return out;
  }
  cv::Mat own;
  if (!map || map->size() != f.depth.size() || map->type() != CV_32SC2) {
    if (map)
      throw Error(ErrorCode::kInvalidArgument, "registerMask", "map",
                  "depth-to-colour map must be CV_32SC2 of the depth image's size");
    own = depthToColorMap(f);
    map = &own;
  }
  for (int v = 0; v < out.rows; ++v) {
    const auto* m = map->ptr<cv::Vec2i>(v);
    auto* o = out.ptr<std::uint8_t>(v);
    for (int u = 0; u < out.cols; ++u)
      if (inMask(m[u][0], m[u][1])) o[u] = 255;
  }
  return out;
}

DepthRoiIndex::DepthRoiIndex(const cv::Mat& map) {
  if (map.empty() || map.type() != CV_32SC2)
    throw Error(ErrorCode::kInvalidArgument, "DepthRoiIndex", "map",
                "depth-to-colour map must be a non-empty CV_32SC2 image");
  size_ = map.size();
  rowMinY_.assign(static_cast<std::size_t>(map.rows), std::numeric_limits<int>::max());
  rowMaxY_.assign(static_cast<std::size_t>(map.rows), -1);
  colMinX_.assign(static_cast<std::size_t>(map.cols), std::numeric_limits<int>::max());
  colMaxX_.assign(static_cast<std::size_t>(map.cols), -1);
  for (int v = 0; v < map.rows; ++v) {
    const auto* m = map.ptr<cv::Vec2i>(v);
    int lo = std::numeric_limits<int>::max(), hi = -1;
    for (int u = 0; u < map.cols; ++u) {
      if (m[u][0] < 0) continue;
      lo = std::min(lo, m[u][1]);
      hi = std::max(hi, m[u][1]);
      auto& cl = colMinX_[static_cast<std::size_t>(u)];
      auto& ch = colMaxX_[static_cast<std::size_t>(u)];
      cl = std::min(cl, m[u][0]);
      ch = std::max(ch, m[u][0]);
    }
    rowMinY_[static_cast<std::size_t>(v)] = lo;
    rowMaxY_[static_cast<std::size_t>(v)] = hi;
  }
}

cv::Rect DepthRoiIndex::roi(const cv::Rect& box, int pad) const {
  if (box.area() <= 0 || size_.area() <= 0) return {};
  const int x0 = box.x, x1 = box.x + box.width - 1, y0 = box.y, y1 = box.y + box.height - 1;
  int v0 = -1, v1 = -1, u0 = -1, u1 = -1;
  for (int v = 0; v < size_.height; ++v) {
    const auto k = static_cast<std::size_t>(v);
    if (rowMaxY_[k] < y0 || rowMinY_[k] > y1) continue;
    if (v0 < 0) v0 = v;
    v1 = v;
  }
  for (int u = 0; u < size_.width; ++u) {
    const auto k = static_cast<std::size_t>(u);
    if (colMaxX_[k] < x0 || colMinX_[k] > x1) continue;
    if (u0 < 0) u0 = u;
    u1 = u;
  }
  if (v0 < 0 || u0 < 0) return {};
  pad = std::max(pad, 0);
  return cv::Rect(cv::Point(u0 - pad, v0 - pad), cv::Point(u1 + pad + 1, v1 + pad + 1)) &
         cv::Rect(0, 0, size_.width, size_.height);
}

cv::Mat registerMaskRoi(const Detection& d, const cv::Mat& map, const cv::Rect& roi) {
  if (d.mask.empty() || d.mask.type() != CV_8U || d.mask.size() != d.bbox.size())
    throw Error(ErrorCode::kInvalidArgument, "registerMaskRoi", "detection.mask",
                "mask must be a non-empty CV_8U of the bbox size");
  if (map.empty() || map.type() != CV_32SC2)
    throw Error(ErrorCode::kInvalidArgument, "registerMaskRoi", "map",
                "depth-to-colour map must be a non-empty CV_32SC2 image");
  if ((roi & cv::Rect(0, 0, map.cols, map.rows)) != roi)
    throw Error(ErrorCode::kInvalidArgument, "registerMaskRoi", "roi",
                "window must lie inside the depth image");
  cv::Mat out = cv::Mat::zeros(roi.size(), CV_8U);
  const int bx = d.bbox.x, by = d.bbox.y, bw = d.bbox.width, bh = d.bbox.height;
  for (int y = 0; y < roi.height; ++y) {
    const auto* m = map.ptr<cv::Vec2i>(roi.y + y) + roi.x;
    auto* o = out.ptr<std::uint8_t>(y);
    for (int x = 0; x < roi.width; ++x) {
      const int cx = m[x][0] - bx, cy = m[x][1] - by;
      if (m[x][0] >= 0 && cx >= 0 && cy >= 0 && cx < bw && cy < bh &&
          d.mask.at<std::uint8_t>(cy, cx))
        o[x] = 255;
    }
  }
  return out;
}

DepthStats robustDepth(const cv::Mat& depth, const cv::Mat& mask, const LocalizationParams& p) {
  validateParams(p);
  if (depth.empty() || depth.type() != CV_32FC1)
    throw Error(ErrorCode::kInvalidArgument, "robustDepth", "depth",
                "depth must be a non-empty CV_32FC1 image in metres");
  if (mask.size() != depth.size() || mask.type() != CV_8U)
    throw Error(ErrorCode::kInvalidArgument, "robustDepth", "mask",
                "mask must be CV_8U of the depth image's size");
  std::vector<double> z;
  for (int v = 0; v < depth.rows; ++v) {
    const float* zr = depth.ptr<float>(v);
    const auto* m = mask.ptr<std::uint8_t>(v);
    for (int u = 0; u < depth.cols; ++u)
      if (m[u] && validDepth(zr[u], p)) z.push_back(zr[u]);
  }
  if (z.empty())
    throw Error(ErrorCode::kNoSolution, "robustDepth", "depth",
                "no valid depth return inside the flower mask (all 0, NaN or out of range)");
  DepthStats s;
  s.valid = static_cast<int>(z.size());
  std::vector<double> work = z;
  const double med = medianOf(work);
  for (double& w : work)
    w = std::abs(w - med);
  std::vector<double> dev = work;
  const double tol = std::max(p.mad_k * 1.4826 * medianOf(dev), p.mad_floor);
  std::vector<double> in;
  for (double zi : z)
    if (std::abs(zi - med) <= tol) in.push_back(zi);
  s.inliers = static_cast<int>(in.size());  // >= 1: the median's neighbours are always within
  s.depth = medianOf(in);
  return s;
}

// The depth estimate and back-projection shared by the windowed and the whole-image paths:
// `reg` is the registered mask over `depth` (the whole depth image or a window of it);
// out.centroid_depth is in whole-image pixels.
static void finishLocation(FlowerLocation& out, cv::Mat reg, const cv::Mat& depth,
                           const RgbdFrame& f, const LocalizationParams& p) {
  if (p.depth == DepthEstimate::kCentroidPixel) {
    const int u = static_cast<int>(std::lround(out.centroid_depth.x));
    const int v = static_cast<int>(std::lround(out.centroid_depth.y));
    if (u < 0 || v < 0 || u >= f.depth.cols || v >= f.depth.rows)
      throw Error(ErrorCode::kNoSolution, "localize", "centroid_depth",
                  "the centroid falls outside the depth image");
    const float z = f.depth.at<float>(v, u);
    if (!validDepth(z, p))
      throw Error(ErrorCode::kNoSolution, "localize", "depth",
                  "no valid depth return at the flower centroid (0, NaN or out of range)");
    out.depth = {z, 1, 1};
  } else {
    if (p.erode_px > 0) {
      cv::Mat eroded;
      const cv::Mat k = cv::getStructuringElement(cv::MORPH_ELLIPSE,
                                                  cv::Size(2 * p.erode_px + 1, 2 * p.erode_px + 1));
      cv::erode(reg, eroded, k);
      if (cv::countNonZero(eroded) > 0) reg = eroded;  // tiny masks keep their pixels
    }
    out.depth = robustDepth(depth, reg, p);
  }
  out.p_Camera_Flower =
      f.X_ColorDepth * backProject(f.depth_intrinsics, out.centroid_depth, out.depth.depth);
  out.p_Camera_Centre = out.p_Camera_Flower;
  if (p.centre_depth_offset > 0 && out.p_Camera_Flower.norm() > 0)
    out.p_Camera_Centre += p.centre_depth_offset * out.p_Camera_Flower.normalized();
}

FlowerLocation localize(const Detection& d, const RgbdFrame& f, const LocalizationParams& p,
                        const cv::Mat* map) {
  return localize(d, f, p, map, nullptr);
}

FlowerLocation localize(const Detection& d, const RgbdFrame& f, const LocalizationParams& p,
                        const cv::Mat* map, const DepthRoiIndex* index) {
  validateFrame(f);
  validateParams(p);
  if (index && map && p.registration == Registration::kReproject) {
    if (map->size() != f.depth.size() || map->type() != CV_32SC2)
      throw Error(ErrorCode::kInvalidArgument, "localize", "map",
                  "depth-to-colour map must be CV_32SC2 of the depth image's size");
    if (index->size() != map->size())
      throw Error(ErrorCode::kInvalidArgument, "localize", "index",
                  "DepthRoiIndex must be built from the frame's depth-to-colour map");
    // The window holds every registered pixel plus erode_px of background around it, so the
    // erosion, moments and depth statistics equal those over the whole image.
    const cv::Rect roi = index->roi(d.bbox, p.erode_px + 1);
    cv::Mat reg = roi.area() > 0 ? registerMaskRoi(d, *map, roi) : cv::Mat();
    if (reg.empty() || cv::countNonZero(reg) == 0)
      throw Error(ErrorCode::kNoSolution, "localize", "detection",
                  "the mask falls outside the depth image");
    FlowerLocation out;
    const cv::Moments m = cv::moments(reg, true);
    // Binary moments are exact integers: shifted to the image origin before the division, the
    // centroid is bit-identical to the whole-image one.
    out.centroid_depth =
        cv::Point2d((m.m10 + roi.x * m.m00) / m.m00, (m.m01 + roi.y * m.m00) / m.m00);
    finishLocation(out, reg, f.depth(roi), f, p);
    return out;
  }
  cv::Mat reg = registerMask(d, f, p.registration, map);
  if (cv::countNonZero(reg) == 0)
    throw Error(ErrorCode::kNoSolution, "localize", "detection",
                "the mask falls outside the depth image");
  FlowerLocation out;
  if (p.registration == Registration::kScale) {
    // Thesis: the shrunk centroid (centre-aligned scaling).
    const double sx = static_cast<double>(f.depth_intrinsics.width) / f.color_intrinsics.width;
    const double sy = static_cast<double>(f.depth_intrinsics.height) / f.color_intrinsics.height;
    out.centroid_depth =
        cv::Point2d((d.centroid_color.x + 0.5) * sx - 0.5, (d.centroid_color.y + 0.5) * sy - 0.5);
  } else {
    const cv::Moments m = cv::moments(reg, true);
    out.centroid_depth = cv::Point2d(m.m10 / m.m00, m.m01 / m.m00);
  }

  finishLocation(out, reg, f.depth, f, p);
  return out;
}

std::vector<std::optional<FlowerLocation>> localizeAll(std::vector<Detection>& detections,
                                                       const RgbdFrame& f,
                                                       const LocalizationParams& p) {
  return localizeAll(detections, f, p, nullptr);
}

std::vector<std::optional<FlowerLocation>> localizeAll(std::vector<Detection>& detections,
                                                       const RgbdFrame& f,
                                                       const LocalizationParams& p,
                                                       const cv::Mat* given) {
  return localizeAll(detections, f, p, given, nullptr);
}

std::vector<std::optional<FlowerLocation>> localizeAll(std::vector<Detection>& detections,
                                                       const RgbdFrame& f,
                                                       const LocalizationParams& p,
                                                       const cv::Mat* given,
                                                       const DepthRoiIndex* index) {
  validateFrame(f);
  validateParams(p);
  if (given && (given->size() != f.depth.size() || given->type() != CV_32SC2))
    throw Error(ErrorCode::kInvalidArgument, "localizeAll", "map",
                "depth-to-colour map must be CV_32SC2 of the depth image's size");
  cv::Mat own;
  const cv::Mat* map = nullptr;
  if (p.registration == Registration::kReproject && !detections.empty()) {
    if (!given) own = depthToColorMap(f);
    map = given ? given : &own;
  }
  DepthRoiIndex ownIndex;
  if (map && !index) {
    ownIndex = DepthRoiIndex(*map);
    index = &ownIndex;
  }
  std::vector<std::optional<FlowerLocation>> out;
  out.reserve(detections.size());
  for (Detection& d : detections) {
    try {
      FlowerLocation loc = localize(d, f, p, map, map ? index : nullptr);
      d.centroid_depth = loc.centroid_depth;
      out.emplace_back(std::move(loc));
    } catch (const Error& e) {
      if (e.code() != ErrorCode::kNoSolution) throw;
      out.emplace_back(std::nullopt);
    }
  }
  return out;
}

ApproachPose preApproach(const Vec3& P, double eta, OffsetMode offset, ApproachRoll roll) {
  if (!P.allFinite() || !(P.z() > 0))
    throw Error(ErrorCode::kInvalidArgument, "preApproach", "p_Camera_Flower",
                "flower point must be finite and in front of the camera (z > 0)");
  if (!std::isfinite(eta) || eta < 0)
    throw Error(ErrorCode::kInvalidArgument, "preApproach", "eta", "must be finite and >= 0");
  const double r = P.norm();
  ApproachPose a;
  a.p_Camera_Flower = P;
  a.theta = std::atan2(std::hypot(P.x(), P.y()), P.z());  // polar angle from +z
  // On the optical axis the azimuth is undefined; 0 makes R the identity there.
  a.phi = (P.x() == 0 && P.y() == 0) ? 0.0 : std::atan2(P.y(), P.x());
  a.psi = roll == ApproachRoll::kMinimal ? -a.phi : 0.0;
  const Mat3 R =
      (Eigen::AngleAxisd(a.phi, Vec3::UnitZ()) * Eigen::AngleAxisd(a.theta, Vec3::UnitY()) *
       Eigen::AngleAxisd(a.psi, Vec3::UnitZ()))
          .toRotationMatrix();
  Vec3 origin;
  if (offset == OffsetMode::kViewingRay) {
    if (!(r > eta))
      throw Error(ErrorCode::kNoSolution, "preApproach", "eta",
                  "the flower is not farther than eta from the camera");
    origin = P * ((r - eta) / r);
  } else {
    // Eq. 4.41-4.43: the ray point at depth z - eta.
    if (!(P.z() > eta))
      throw Error(ErrorCode::kNoSolution, "preApproach", "eta",
                  "the flower depth is not larger than eta");
    origin = P * ((P.z() - eta) / P.z());
  }
  a.X_Camera_PreApproach.setIdentity();
  a.X_Camera_PreApproach.linear() = R;
  a.X_Camera_PreApproach.translation() = origin;
  return a;
}

MapApproach toMap(const Pose& X_Map_Camera, const ApproachPose& a) {
  if (!allFinite(X_Map_Camera))
    throw Error(ErrorCode::kInvalidArgument, "toMap", "X_Map_Camera", "pose must be finite");
  return {X_Map_Camera * a.X_Camera_PreApproach, X_Map_Camera * a.p_Camera_Flower};
}

}  // namespace fiore::perception
