#include "perception/fruit.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "core/error.hpp"

namespace fiore::perception {

void FruitParams::validate() const {
  auto bad = [](const char* field, const char* why) {
    throw Error(ErrorCode::kInvalidArgument, "FruitParams", field, why);
  };
  if (hue_min < 0 || hue_max > 180 || hue_min > hue_max)
    bad("hue_min/hue_max", "need 0 <= hue_min <= hue_max <= 180");
  if (sat_min < 0 || sat_min > 255) bad("sat_min", "must be in [0, 255]");
  if (val_min < 0 || val_min > 255) bad("val_min", "must be in [0, 255]");
  if (!(std::isfinite(search) && search > 0 && search < 1)) bad("search", "must be in (0, 1) m");
  if (touch_px < 1 || touch_px > 50) bad("touch_px", "must be in [1, 50]");
  if (!(std::isfinite(min_radius) && min_radius > 0)) bad("min_radius", "must be finite and > 0");
  if (!(std::isfinite(max_in_front) && max_in_front >= 0))
    bad("max_in_front", "must be finite and >= 0");
  if (!(std::isfinite(max_behind) && max_behind >= 0)) bad("max_behind", "must be finite and >= 0");
  if (min_depth_px < 1) bad("min_depth_px", "must be >= 1");
}

FruitResult findFruit(const Detection& d, const FlowerLocation& loc, const RgbdFrame& f,
                      const cv::Mat& map, const DepthRoiIndex& index, const FruitParams& p) {
  p.validate();
  const cv::Rect image(0, 0, f.color.cols, f.color.rows);
  if (d.mask.type() != CV_8U || d.mask.size() != d.bbox.size() || (d.bbox & image) != d.bbox ||
      d.bbox.empty())
    throw Error(ErrorCode::kInvalidArgument, "findFruit", "detection",
                "mask must be CV_8U of the bbox's size and the bbox inside the colour image");
  if (map.size() != f.depth.size() || map.type() != CV_32SC2 || index.size() != map.size())
    throw Error(ErrorCode::kInvalidArgument, "findFruit", "map",
                "depth-to-colour map must be CV_32SC2 of the depth image's size, with its index");
  FruitResult out;
  const double z = loc.p_Camera_Flower.z();
  if (!(std::isfinite(z) && z > 0)) return out;
  const int pad = static_cast<int>(std::ceil(p.search * f.color_intrinsics.fx / z));
  const cv::Rect win =
      cv::Rect(d.bbox.x - pad, d.bbox.y - pad, d.bbox.width + 2 * pad, d.bbox.height + 2 * pad) &
      image;
  cv::Mat bloom = cv::Mat::zeros(win.size(), CV_8U);
  d.mask.copyTo(bloom(cv::Rect(d.bbox.tl() - win.tl(), d.bbox.size())));

  // Green tissue in the window, off the bloom.
  cv::Mat hsv, green;
  cv::cvtColor(f.color(win), hsv, cv::COLOR_BGR2HSV);
  cv::inRange(hsv, cv::Scalar(p.hue_min, p.sat_min, p.val_min), cv::Scalar(p.hue_max, 255, 255),
              green);
  green.setTo(0, bloom);
  if (cv::countNonZero(green) == 0) return out;

  // Registered depth of the window's colour pixels (nearest return per pixel).
  cv::Mat zc = cv::Mat::zeros(win.size(), CV_32F);
  const cv::Rect droi = index.roi(win);
  for (int y = droi.y; y < droi.br().y; ++y) {
    const cv::Vec2i* m = map.ptr<cv::Vec2i>(y);
    const float* dz = f.depth.ptr<float>(y);
    for (int x = droi.x; x < droi.br().x; ++x) {
      const float v = dz[x];
      if (!(std::isfinite(v) && v > 0)) continue;
      const int u = m[x][0] - win.x, w = m[x][1] - win.y;
      if (u < 0 || w < 0 || u >= win.width || w >= win.height) continue;
      float& c = zc.at<float>(w, u);
      if (c == 0 || v < c) c = v;
    }
  }

  cv::Mat labels, dist, near;
  const int n = cv::connectedComponents(green, labels, 8, CV_32S);
  cv::distanceTransform(green, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  const int k = 2 * p.touch_px + 1;
  cv::dilate(bloom, near, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k)));
  std::vector<char> adjacent(static_cast<std::size_t>(n), 0);
  std::vector<float> maxDist(static_cast<std::size_t>(n), 0.f);
  std::vector<int> count(static_cast<std::size_t>(n), 0);
  std::vector<std::vector<float>> depths(static_cast<std::size_t>(n));
  for (int y = 0; y < win.height; ++y) {
    const int* l = labels.ptr<int>(y);
    const float* dt = dist.ptr<float>(y);
    const uchar* nr = near.ptr<uchar>(y);
    const float* zz = zc.ptr<float>(y);
    for (int x = 0; x < win.width; ++x) {
      const auto c = static_cast<std::size_t>(l[x]);
      if (c == 0) continue;
      if (nr[x]) adjacent[c] = 1;
      maxDist[c] = std::max(maxDist[c], dt[x]);
      ++count[c];
      if (zz[x] > 0) depths[c].push_back(zz[x]);
    }
  }
  for (std::size_t c = 1; c < static_cast<std::size_t>(n); ++c) {
    if (!adjacent[c] || static_cast<int>(depths[c].size()) < p.min_depth_px) continue;
    auto& ds = depths[c];
    std::nth_element(ds.begin(), ds.begin() + static_cast<std::ptrdiff_t>(ds.size() / 2), ds.end());
    const double med = ds[ds.size() / 2];
    const double gap = med - z;
    if (gap < -p.max_in_front || gap > p.max_behind) continue;
    // Inscribed radius at the region's own depth.
    const double radius = maxDist[c] * med / f.color_intrinsics.fx;
    if (radius > out.radius) {
      out.radius = radius;
      out.depth_gap = gap;
      out.pixels = count[c];
    }
  }
  out.found = out.radius >= p.min_radius;
  return out;
}

}  // namespace fiore::perception
