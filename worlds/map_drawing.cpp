// Drawing support of the top-down PNGs (see map_drawing.hpp).
#include "worlds/map_drawing.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"

namespace fiore::worlds::drawing {

cv::Point MapView::px(double x, double y) const {
  return cv::Point(ox + static_cast<int>(std::lround((x - x0) * ppm)),
                   oy + static_cast<int>(std::lround((y1 - y) * ppm)));
}

std::vector<cv::Point> toPixels(const MapView& v, const std::vector<Vec2>& pts) {
  std::vector<cv::Point> out;
  out.reserve(pts.size());
  for (const auto& p : pts)
    out.push_back(v.px(p));
  return out;
}

void fillPolygon(cv::Mat& img, const MapView& v, const std::vector<Vec2>& pts,
                 const cv::Scalar& c) {
  const std::vector<std::vector<cv::Point>> ps{toPixels(v, pts)};
  cv::fillPoly(img, ps, c, cv::LINE_AA);
}

void drawText(cv::Mat& img, const std::string& s, cv::Point at, double scale, const cv::Scalar& c,
              int thick) {
  cv::putText(img, s, at, cv::FONT_HERSHEY_SIMPLEX, scale, c, thick, cv::LINE_AA);
}

void drawFloor(cv::Mat& img, const MapView& v, const FloorMap& m) {
  fillPolygon(img, v,
              {m.boundsMin, Vec2(m.boundsMax.x(), m.boundsMin.y()), m.boundsMax,
               Vec2(m.boundsMin.x(), m.boundsMax.y())},
              kSoil);
  for (const auto& r : m.regions)
    fillPolygon(img, v, r.vertices, kCatwalk);
  for (const auto& a : m.aisles) {  // dashed centrelines: where the base drives by default
    for (double x = a.xMin + 0.2; x < a.xMax - 0.2; x += 0.5)
      cv::line(img, v.px(x, a.yCenter), v.px(std::min(x + 0.25, a.xMax - 0.2), a.yCenter),
               rgb(255, 255, 255), 1, cv::LINE_AA);
    char label[16];  // snprintf: GCC 12 -Wrestrict misfires on "A" + std::to_string here
    std::snprintf(label, sizeof label, "A%d", a.index);
    drawText(img, label, v.px(a.xMax - 0.9, a.yCenter + 0.08), 0.4, rgb(60, 60, 60));
  }
  {
    cv::Mat overlay = img.clone();
    for (const auto& o : m.obstacles)
      if (o.kind == "canopy") fillPolygon(overlay, v, o.vertices, kCanopy);
    cv::addWeighted(overlay, 0.35, img, 0.65, 0.0, img);
  }
  for (const auto& o : m.obstacles) {
    if (o.kind == "tub")
      fillPolygon(img, v, o.vertices, kTub);
    else if (o.kind == "wall")
      fillPolygon(img, v, o.vertices, kWall);
    else if (o.kind == "dock")
      fillPolygon(img, v, o.vertices, kDock);
    else if (o.kind == "obstacle") {
      fillPolygon(img, v, o.vertices, kObstacle);
      const auto p = toPixels(v, o.vertices);
      if (p.size() < 4) continue;
      cv::line(img, p[0], p[2], kText, 1, cv::LINE_AA);
      cv::line(img, p[1], p[3], kText, 1, cv::LINE_AA);
    }
  }
}

void writePng(const cv::Mat& img, const std::string& path) {
  bool ok = false;
  try {
    ok = cv::imwrite(path, img);
  } catch (const cv::Exception& e) {
    throw Error(ErrorCode::kInvalidArgument, path, "",
                std::string("cannot write the PNG: ") + e.what());
  }
  if (!ok) throw Error(ErrorCode::kInvalidArgument, path, "", "cannot write the PNG");
}

}  // namespace fiore::worlds::drawing
