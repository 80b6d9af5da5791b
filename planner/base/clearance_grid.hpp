#pragma once
// Occupancy raster of a floor map and its exact Euclidean distance transform with the feature
// transform (nearest obstacle cell of every cell) and obstacle component labels. This is the
// clearance gamma(q) of thesis eq. 3.6 and the nearest set N(q) of eq. 3.7 on a grid.

#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "worlds/world.hpp"

namespace fiore::planner {

struct ClearanceGridOptions {
  double resolution = 0.05;  // m per cell
  // Obstacle kinds left out of the raster (e.g. "canopy" for the lateral approach, which may
  // push leaves aside); regions (catwalks) are always drivable.
  std::vector<std::string> ignoreKinds;
};

class ClearanceGrid {
 public:
  // Rasterizes every obstacle polygon (cell centre inside) plus everything outside the map
  // bounds (the walls' inner faces), then runs the distance transform. Throws
  // fiore::Error(kInvalidArgument) for a non-positive/non-finite resolution, empty bounds or a
  // grid over 20 million cells.
  ClearanceGrid(const worlds::FloorMap& map, const ClearanceGridOptions& options = {});

  int width() const { return width_; }
  int height() const { return height_; }
  double resolution() const { return resolution_; }
  Vec2 origin() const { return origin_; }  // map coordinates of cell (0, 0)'s lower-left corner
  int index(int i, int j) const { return j * width_ + i; }
  int cellI(int idx) const { return idx % width_; }
  int cellJ(int idx) const { return idx / width_; }
  bool inside(int i, int j) const { return i >= 0 && j >= 0 && i < width_ && j < height_; }
  Vec2 cellCenter(int idx) const;
  // Cell containing p, or -1 when p lies outside the grid.
  int cellAt(const Vec2& p) const;

  bool occupied(int idx) const { return occupied_[idx] != 0; }
  // Clearance of a free cell centre, m: distance to the nearest obstacle cell centre minus half
  // a cell (the obstacle boundary lies on average half a cell outside the obstacle centres).
  // 0 for obstacle cells.
  double clearance(int idx) const { return clearance_[idx]; }
  // Bilinear interpolation of the cell clearances; 0 outside the grid.
  double clearanceAt(const Vec2& p) const;
  int nearestObstacle(int idx) const { return nearest_[idx]; }
  int label(int obstacleIdx) const { return label_[obstacleIdx]; }
  int labelCount() const { return labelCount_; }
  // Name of the map polygon an obstacle cell came from ("outside the map bounds" for the
  // border), for error messages.
  std::string obstacleName(int obstacleIdx) const;
  // The polygon name nearest to p ("" when the grid has no obstacle).
  std::string nearestObstacleName(const Vec2& p) const;

  // Raw buffers for fast loops.
  const std::vector<float>& clearances() const { return clearance_; }

 private:
  int width_ = 0, height_ = 0;
  double resolution_ = 0.05;
  Vec2 origin_ = Vec2::Zero();
  std::vector<std::uint8_t> occupied_;
  std::vector<float> clearance_;
  std::vector<std::int32_t> nearest_;
  std::vector<std::int32_t> label_;
  std::vector<std::int32_t> owner_;  // polygon index of an obstacle cell, -1 for the border
  std::vector<std::string> names_;
  int labelCount_ = 0;
};

// Exact 2-D squared Euclidean distance transform with feature transform (Felzenszwalb &
// Huttenlocher's lower envelope of parabolas, run over columns then rows). Cells with
// seed[idx] != 0 are sources. Outputs the squared distance in cells^2 and the index of a
// nearest source (-1 where there is no source at all).
void euclideanFeatureTransform(int width, int height, const std::vector<std::uint8_t>& seed,
                               std::vector<float>& squaredDistance,
                               std::vector<std::int32_t>& nearest);

}  // namespace fiore::planner
