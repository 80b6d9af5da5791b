#pragma once
// Generalized Voronoi diagram roadmap of a floor map (thesis 3.3.1): the ridge of the
// clearance gamma(q) (eq. 3.6) where the nearest set N(q) (eq. 3.7) holds two distinct
// obstacle points, thinned to one cell and extracted as a graph. Queries retract start and goal
// onto it by gradient ascent of gamma, run A* and smooth the result.
//
// Inflation. The roadmap lives in the configuration space of a disc of radius
// inscribedRadius + safetyMargin (0.28 + 0.05 m), not the circumscribed 0.49 m: the platform
// is holonomic and keeps its heading along the aisles, so its long side never swings across an
// aisle, and the circumscribed disc would close the docking pose (0.45 m from the charging
// station) and forbid the lateral approach. The disc under-approximates the rectangle along
// its long axis, so every planned path is then checked with the exact oriented rectangle
// (footprintClearance) at the heading it will be driven with. Inflation by a disc leaves the
// Voronoi ridge itself unchanged (all distances shrink by the same radius), so the ridge is
// computed on the raw obstacles and cut where gamma < radius.

#include <cstdint>
#include <string>
#include <vector>

#include "planner/base/base_types.hpp"
#include "planner/base/clearance_grid.hpp"
#include "worlds/world.hpp"

namespace fiore::planner {

struct RoadmapOptions {
  double resolution = 0.05;  // m per grid cell
  PlatformFootprint footprint;
  double safetyMargin = 0.05;  // m added to the inscribed radius for the roadmap
  // Two nearest obstacle cells of one component count as distinct (eq. 3.7) only when their
  // directions from the two neighbouring query cells differ by at least this angle; this keeps
  // the ridges of U-shaped obstacles and drops raster staircase noise.
  double sameObstacleMinAngle = 70.0 * 3.14159265358979323846 / 180.0;  // rad
  double spurPruneLength = 0.30;  // m: dead-end branches shorter than this are raster noise
  // Exact-footprint check of planned paths: the rectangle must keep this clearance, m.
  double footprintMargin = 0.0;
};

struct RoadmapNode {
  Vec2 position = Vec2::Zero();
  double clearance = 0.0;
  int cell = -1;
  std::vector<int> edges;
  int component = 0;  // connected component of the graph
};

struct RoadmapEdge {
  int a = -1, b = -1;             // node indices; polyline runs from a to b
  std::vector<int> cells;         // grid cells, a's cell first, b's cell last
  std::vector<Vec2> polyline;     // their centres
  std::vector<double> arcLength;  // cumulative, arcLength[0] = 0
  double length = 0.0;
  double minClearance = 0.0;
};

// A point where a query joins the roadmap.
struct RoadmapAnchor {
  int node = -1;  // >= 0 when it is a node
  int edge = -1;  // else edge and index into its polyline
  int index = 0;
  Vec2 position = Vec2::Zero();
};

struct Retraction {
  std::vector<Vec2> path;          // q, then cell centres of the ascent, ending on the roadmap
  std::vector<double> clearances;  // gamma along path
  RoadmapAnchor anchor;
};

enum class Smoothing { kNone, kMovingAverage, kShortcut };

struct PlanOptions {
  Smoothing smoothing = Smoothing::kMovingAverage;
  double movingAverageWindow = 0.6;  // m, window of the moving average (rounds corners)
  // Shortcutting keeps this much clearance beyond the inflation radius, m, so it does not give
  // up the Voronoi path's safety entirely.
  double shortcutExtraClearance = 0.25;
  double simplifyTolerance = 0.01;  // m, Douglas-Peucker tolerance of the output polyline
  double heading = 0.0;             // rad, heading the path is driven with (footprint check)
  bool checkFootprint = true;
};

struct BasePath {
  std::vector<Vec2> points;  // start ... goal, map
  double length = 0.0;
  double minClearance = 0.0;  // gamma of the centre along the path
  double minFootprintClearance = 0.0;
  std::vector<int> nodes;  // roadmap nodes visited, in order
  Retraction startRetraction, goalRetraction;
  double roadmapLength = 0.0;  // length of the part on the roadmap
};

class VoronoiRoadmap {
 public:
  // Throws fiore::Error(kInvalidArgument) for bad options or a map the grid rejects.
  VoronoiRoadmap(const worlds::FloorMap& map, const RoadmapOptions& options = {});

  const RoadmapOptions& options() const { return options_; }
  const ClearanceGrid& grid() const { return grid_; }
  const worlds::FloorMap& map() const { return map_; }
  double inflationRadius() const { return radius_; }
  const std::vector<RoadmapNode>& nodes() const { return nodes_; }
  const std::vector<RoadmapEdge>& edges() const { return edges_; }
  int componentCount() const { return components_; }
  // Cells of the final skeleton (roadmap), for drawing and tests.
  bool onRoadmap(int cell) const { return cellEdge_[cell] >= 0 || cellNode_[cell] >= 0; }
  // Raw ridge before inflation cut / thinning (for drawing).
  const std::vector<std::uint8_t>& ridge() const { return ridge_; }

  // Why q cannot be used ("" if it can): outside the map, inside an obstacle, or clearance
  // below the inflation radius; names the obstacle.
  std::string checkPoint(const Vec2& q) const;

  // Steepest ascent of gamma from q to the roadmap (r(q) = q when q is on it). Throws
  // fiore::Error(kNoSolution) naming q and the reason when q is unusable; what names the point
  // in the message ("start", "goal").
  Retraction retract(const Vec2& q, const std::string& what = "point") const;

  // Shortest roadmap route between two anchors (A*, Euclidean heuristic): anchor positions and
  // node path; returns the polyline along the roadmap. Throws kNoSolution when the anchors lie
  // in different components.
  std::vector<Vec2> roadmapRoute(const RoadmapAnchor& from, const RoadmapAnchor& to,
                                 std::vector<int>* nodePath = nullptr,
                                 double* length = nullptr) const;

  // Start -> retraction -> roadmap -> retraction -> goal, smoothed. Throws kNoSolution
  // (unusable point, disconnected, footprint collision) or kInvalidArgument (non-finite input).
  BasePath plan(const Vec2& start, const Vec2& goal, const PlanOptions& options = {}) const;

  // Clearance of the platform rectangle at a pose (min gamma over its outline sampled at half a
  // cell; negative for a rectangle whose outline is inside an obstacle cell).
  double footprintClearance(const Pose2& X_MapBase, Vec2* worstPoint = nullptr) const;
  // Min gamma of the centre along segment a-b (sampled at half a cell).
  double segmentClearance(const Vec2& a, const Vec2& b) const;

 private:
  void buildRidge();
  void thin(std::vector<std::uint8_t>& sk) const;
  void extractGraph(std::vector<std::uint8_t>& sk);
  void pruneSpurs();
  void mergeDegreeTwo();
  void finalizeGraph();
  RoadmapAnchor anchorAt(int cell) const;

  RoadmapOptions options_;
  worlds::FloorMap map_;
  ClearanceGrid grid_;
  double radius_ = 0.0;
  std::vector<std::uint8_t> ridge_;
  std::vector<RoadmapNode> nodes_;
  std::vector<RoadmapEdge> edges_;
  std::vector<std::int32_t> cellEdge_, cellIndex_, cellNode_;
  int components_ = 0;
};

// Polyline helpers.
double polylineLength(const std::vector<Vec2>& pts);
// Douglas-Peucker simplification.
std::vector<Vec2> simplifyPolyline(const std::vector<Vec2>& pts, double tolerance);

}  // namespace fiore::planner
