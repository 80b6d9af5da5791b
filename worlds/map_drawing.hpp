#pragma once
// Drawing support shared by the top-down PNGs of a world (worlds/map_png.cpp) and of a mission
// run (coordinator/journal/report_png.cpp): one palette, one map-to-pixel view (y up), the floor
// drawn back to front, and PNG writing with fiore errors. For drawing code only: it includes
// OpenCV's core header, which worlds' other headers keep out.

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "worlds/world.hpp"

namespace fiore::worlds::drawing {

inline cv::Scalar rgb(int r, int g, int b) {
  return cv::Scalar(b, g, r);
}

inline const cv::Scalar kSoil = rgb(150, 120, 88);
inline const cv::Scalar kWall = rgb(70, 70, 75);
inline const cv::Scalar kCatwalk = rgb(185, 185, 180);
inline const cv::Scalar kTub = rgb(140, 190, 235);
inline const cv::Scalar kCanopy = rgb(70, 140, 60);
inline const cv::Scalar kPlant = rgb(25, 90, 25);
inline const cv::Scalar kDock = rgb(40, 75, 180);
inline const cv::Scalar kObstacle = rgb(200, 110, 40);
inline const cv::Scalar kText = rgb(20, 20, 20);

// Map metres -> image pixels.
struct MapView {
  double ppm = 50.0;
  double x0 = 0.0, y1 = 0.0;  // map coordinates of the map area's top-left corner
  int ox = 0, oy = 0;         // pixel offset of the map area
  cv::Point px(double x, double y) const;
  cv::Point px(const Vec2& p) const { return px(p.x(), p.y()); }
};

std::vector<cv::Point> toPixels(const MapView& v, const std::vector<Vec2>& pts);
void fillPolygon(cv::Mat& img, const MapView& v, const std::vector<Vec2>& pts, const cv::Scalar& c);
void drawText(cv::Mat& img, const std::string& s, cv::Point at, double scale = 0.45,
              const cv::Scalar& c = kText, int thick = 1);

// Soil, catwalks, dashed aisle centrelines with their labels, translucent canopy, tubs, walls,
// dock station and (crossed) obstacles, back to front.
void drawFloor(cv::Mat& img, const MapView& v, const FloorMap& m);

// Throws fiore::Error(kInvalidArgument) naming the path when OpenCV cannot write it.
void writePng(const cv::Mat& img, const std::string& path);

}  // namespace fiore::worlds::drawing
