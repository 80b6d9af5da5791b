#pragma once
// Debug picture of a roadmap over its floor map (y up): obstacles, inflated region, raw ridge,
// roadmap edges and nodes, optional paths and poses.

#include <string>
#include <vector>

#include "planner/base/voronoi_roadmap.hpp"

namespace fiore::planner {

struct RoadmapDrawing {
  std::vector<std::vector<Vec2>> paths;  // drawn in red
  std::vector<Pose2> poses;              // footprints drawn in blue
  int pixelsPerCell = 2;
};

// Throws fiore::Error(kInvalidArgument) when the file cannot be written.
void writeRoadmapPng(const VoronoiRoadmap& roadmap, const std::string& path,
                     const RoadmapDrawing& extra = {});

}  // namespace fiore::planner
