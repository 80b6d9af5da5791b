// Top-down PNG of a world (y up), drawn with OpenCV; OpenCV stays out of the public headers.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"
#include "worlds/map_drawing.hpp"
#include "worlds/world.hpp"

namespace fiore::worlds {

namespace {

using namespace drawing;
using View = MapView;

const cv::Scalar kPeduncle = rgb(60, 150, 40);
const cv::Scalar kMaleOpen = rgb(255, 220, 0);
const cv::Scalar kMaleClosed = rgb(205, 215, 110);
const cv::Scalar kFemale = rgb(255, 120, 0);
const cv::Scalar kRipe = rgb(220, 0, 0);

}  // namespace

void renderMapPng(const WorldData& w, const std::string& path, double ppm) {
  if (!(ppm >= 5.0 && ppm <= 400.0))
    throw Error(ErrorCode::kInvalidArgument, path, "pixelsPerMetre",
                "must be in [5, 400], got " + std::to_string(ppm));
  const FloorMap& m = w.floorMap;
  const double margin = 0.6;
  const int legendW = 250, titleH = 34;
  View v;
  v.ppm = ppm;
  v.x0 = m.boundsMin.x() - margin;
  v.y1 = m.boundsMax.y() + margin;
  v.ox = 0;
  v.oy = titleH;
  const int mapW =
      static_cast<int>(std::ceil((m.boundsMax.x() - m.boundsMin.x() + 2 * margin) * ppm));
  const int mapH =
      static_cast<int>(std::ceil((m.boundsMax.y() - m.boundsMin.y() + 2 * margin) * ppm));
  const int width = mapW + legendW, height = std::max(mapH + titleH + 40, 420);
  if (static_cast<double>(width) * height > 64e6)
    throw Error(ErrorCode::kInvalidArgument, path, "pixelsPerMetre",
                "image would exceed 64 Mpixel");
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(245, 245, 245));

  drawFloor(img, v, m);
  // Plants and flowers.
  const int plantR = std::max(2, static_cast<int>(std::lround(0.04 * ppm)));
  const int flowerR = std::max(3, static_cast<int>(std::lround(0.035 * ppm)));
  for (const auto& p : w.truth.plants)
    cv::circle(img, v.px(p.base.x(), p.base.y()), plantR, kPlant, cv::FILLED, cv::LINE_AA);
  for (const auto& f : w.truth.flowers) {
    const Vec2 c(f.center.x(), f.center.y());
    cv::line(img, v.px(f.peduncleStart.x(), f.peduncleStart.y()), v.px(c), kPeduncle, 1,
             cv::LINE_AA);
    const cv::Scalar col = f.type == FlowerType::kMaleOpen     ? kMaleOpen
                           : f.type == FlowerType::kMaleClosed ? kMaleClosed
                                                               : kFemale;
    if (f.type == FlowerType::kFemale) {  // squares: a fruit, never picked
      const cv::Point q = v.px(c), e(flowerR, flowerR);
      cv::rectangle(img, q - e, q + e, col, cv::FILLED, cv::LINE_AA);
      cv::rectangle(img, q - e, q + e, kPeduncle, 1, cv::LINE_AA);
    } else {
      cv::circle(img, v.px(c), flowerR, col, cv::FILLED, cv::LINE_AA);
      cv::circle(img, v.px(c), flowerR, f.ripe ? kRipe : rgb(60, 60, 60), 1, cv::LINE_AA);
    }
  }
  // Docked robot footprint (0.80 x 0.56 m) and the map frame axes at the dock.
  const Pose& D = m.X_MapDock;
  const Vec2 d0(D.translation().x(), D.translation().y());
  cv::rectangle(img, v.px(d0.x() - 0.40, d0.y() + 0.28), v.px(d0.x() + 0.40, d0.y() - 0.28), kDock,
                2, cv::LINE_AA);
  cv::arrowedLine(img, v.px(d0), v.px(d0.x() + 0.7, d0.y()), rgb(220, 0, 0), 2, cv::LINE_AA, 0,
                  0.2);
  cv::arrowedLine(img, v.px(d0), v.px(d0.x(), d0.y() + 0.7), rgb(0, 160, 0), 2, cv::LINE_AA, 0,
                  0.2);
  drawText(img, "x", v.px(d0.x() + 0.75, d0.y() - 0.05), 0.45, rgb(220, 0, 0));
  drawText(img, "y", v.px(d0.x() + 0.05, d0.y() + 0.75), 0.45, rgb(0, 160, 0));
  drawText(img, "dock", v.px(d0.x() - 0.35, d0.y() - 0.45), 0.45, kDock, 1);

  // Title.
  int nOpen = 0, nClosed = 0, nFemale = 0;
  for (const auto& f : w.truth.flowers)
    (f.type == FlowerType::kMaleOpen     ? nOpen
     : f.type == FlowerType::kMaleClosed ? nClosed
                                         : nFemale)++;
  char title[160];
  std::snprintf(title, sizeof title, "%s (seed %llu)", w.name.c_str(),
                static_cast<unsigned long long>(w.seed));
  drawText(img, title, cv::Point(8, 22), 0.55, kText, 1);
  std::snprintf(title, sizeof title, "%zu plants, %zu flowers:", w.truth.plants.size(),
                w.truth.flowers.size());
  drawText(img, title, cv::Point(mapW + 12, height - 46), 0.42);
  std::snprintf(title, sizeof title, "%d open, %d closed, %d female", nOpen, nClosed, nFemale);
  drawText(img, title, cv::Point(mapW + 12, height - 26), 0.42);

  // Scale bar: the largest of 0.5/1/2/5 m that fits in a fifth of the map width.
  double bar = 0.5;
  for (double c : {1.0, 2.0, 5.0, 10.0})
    if (c * ppm <= mapW / 5.0) bar = c;
  const int bx = 12, by = titleH + mapH + 22, bl = static_cast<int>(std::lround(bar * ppm));
  cv::rectangle(img, cv::Point(bx, by - 5), cv::Point(bx + bl / 2, by), kText, cv::FILLED);
  cv::rectangle(img, cv::Point(bx, by - 5), cv::Point(bx + bl, by), kText, 1);
  char sb[32];
  std::snprintf(sb, sizeof sb, "%g m", bar);
  drawText(img, sb, cv::Point(bx + bl + 6, by), 0.45);

  // Legend.
  const int lx = mapW + 12;
  int ly = titleH + 20;
  drawText(img, "Legend", cv::Point(lx, ly), 0.55, kText, 1);
  ly += 10;
  auto swatch = [&](const cv::Scalar& c, const std::string& label, int shape) {
    ly += 22;
    const cv::Point p(lx + 10, ly - 5);
    if (shape == 0)
      cv::rectangle(img, cv::Point(lx, ly - 12), cv::Point(lx + 20, ly + 2), c, cv::FILLED);
    if (shape == 1) cv::circle(img, p, 6, c, cv::FILLED, cv::LINE_AA);
    if (shape == 2) {
      cv::circle(img, p, 6, c, cv::FILLED, cv::LINE_AA);
      cv::circle(img, p, 6, kRipe, 1, cv::LINE_AA);
    }
    if (shape == 4) {
      cv::rectangle(img, p - cv::Point(5, 5), p + cv::Point(5, 5), c, cv::FILLED);
      cv::rectangle(img, p - cv::Point(5, 5), p + cv::Point(5, 5), kPeduncle, 1);
    }
    if (shape == 3) {
      cv::circle(img, p, 6, c, cv::FILLED, cv::LINE_AA);
      cv::circle(img, p, 6, rgb(60, 60, 60), 1, cv::LINE_AA);
    }
    drawText(img, label, cv::Point(lx + 30, ly), 0.42);
  };
  swatch(kSoil, "floor (soil)", 0);
  swatch(kCatwalk, "catwalk plates", 0);
  swatch(kWall, "walls", 0);
  swatch(kTub, "hydroponic tubs", 0);
  swatch(rgb(170, 200, 150), "plant canopy", 0);
  swatch(kPlant, "plant stem", 1);
  swatch(kMaleOpen, "male open (ripe)", 2);
  swatch(kMaleClosed, "male closed (unripe)", 3);
  swatch(kFemale, "female (never picked)", 4);
  swatch(kDock, "dock station", 0);
  swatch(kObstacle, "extra obstacle", 0);
  ly += 26;
  drawText(img, "- - aisle centreline", cv::Point(lx, ly), 0.42);
  ly += 20;
  char dims[96];
  std::snprintf(dims, sizeof dims, "%.1f x %.1f m, aisles %.2f m",
                m.boundsMax.x() - m.boundsMin.x(), m.boundsMax.y() - m.boundsMin.y(),
                w.spec.beds.aisleWidth);
  drawText(img, dims, cv::Point(lx, ly), 0.4);

  writePng(img, path);
}

}  // namespace fiore::worlds
