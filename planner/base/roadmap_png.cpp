#include "planner/base/roadmap_png.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"

namespace fiore::planner {

void writeRoadmapPng(const VoronoiRoadmap& roadmap, const std::string& path,
                     const RoadmapDrawing& extra) {
  const ClearanceGrid& g = roadmap.grid();
  const int s = std::max(1, extra.pixelsPerCell);
  cv::Mat img(g.height() * s, g.width() * s, CV_8UC3, cv::Scalar(255, 255, 255));
  auto px = [&](const Vec2& p) {
    const double u = (p.x() - g.origin().x()) / g.resolution() * s;
    const double v = (p.y() - g.origin().y()) / g.resolution() * s;
    return cv::Point(static_cast<int>(u), static_cast<int>(g.height() * s - 1 - v));
  };
  for (int j = 0; j < g.height(); ++j)
    for (int i = 0; i < g.width(); ++i) {
      const int c = g.index(i, j);
      cv::Scalar col(255, 255, 255);
      if (g.occupied(c))
        col = cv::Scalar(60, 60, 60);
      else if (g.clearance(c) < roadmap.inflationRadius())
        col = cv::Scalar(200, 200, 200);
      else if (roadmap.ridge()[c])
        col = cv::Scalar(200, 230, 200);
      cv::rectangle(img, cv::Rect(i * s, (g.height() - 1 - j) * s, s, s), col, cv::FILLED);
    }
  for (const auto& e : roadmap.edges())
    for (std::size_t k = 1; k < e.polyline.size(); ++k)
      cv::line(img, px(e.polyline[k - 1]), px(e.polyline[k]), cv::Scalar(40, 140, 0), 1);
  for (const auto& n : roadmap.nodes())
    cv::circle(img, px(n.position), 2 * s, cv::Scalar(0, 120, 255), cv::FILLED);
  for (const auto& p : extra.paths)
    for (std::size_t k = 1; k < p.size(); ++k)
      cv::line(img, px(p[k - 1]), px(p[k]), cv::Scalar(0, 0, 230), 1);
  for (const auto& X : extra.poses) {
    const auto c = roadmap.options().footprint.corners(X);
    for (int k = 0; k < 4; ++k)
      cv::line(img, px(c[k]), px(c[(k + 1) % 4]), cv::Scalar(200, 60, 0), 1);
  }
  if (!cv::imwrite(path, img))
    throw Error(ErrorCode::kInvalidArgument, path, "roadmap png", "cannot be written");
}

}  // namespace fiore::planner
