// Counts and triangle budgets of a world.
#include <cstdio>
#include <nlohmann/json.hpp>

#include "worlds/reach.hpp"
#include "worlds/world.hpp"

namespace fiore::worlds {

std::size_t renderTriangles(const Shape& shape) {
  switch (shape.type) {
    case ShapeType::kBox: return 12;
    case ShapeType::kCylinder: return 60;  // 16 sides (32) + two 14-triangle caps
    case ShapeType::kSphere: return 224;   // 16 x 8 UV sphere, poles as fans
    case ShapeType::kCapsule: return 256;
    case ShapeType::kMesh: return shape.mesh ? shape.mesh->triangles.size() : 0;
  }
  return 0;
}

std::size_t renderTriangles(const Model& model) {
  std::size_t n = 0;
  for (const auto& l : model.links)
    for (const auto& v : l.visuals)
      n += renderTriangles(v.shape);
  return n;
}

WorldSummary summarize(const WorldData& w) {
  WorldSummary s;
  s.name = w.name;
  s.seed = w.seed;
  s.rows = w.spec.beds.count;
  s.beds = w.spec.beds.count * w.spec.beds.segments;
  s.plants = static_cast<int>(w.truth.plants.size());
  for (const auto& f : w.truth.flowers) {
    ++s.flowers;
    if (f.type == FlowerType::kMaleOpen) ++s.maleOpen;
    if (f.type == FlowerType::kMaleClosed) ++s.maleClosed;
    if (f.type == FlowerType::kFemale) ++s.female;
    if (f.ripe) ++s.ripe;
    if (!f.touching.empty()) ++s.touchingPairs;
  }
  s.touchingPairs /= 2;
  s.models = static_cast<int>(w.models.size());
  s.boundsMin = w.floorMap.boundsMin;
  s.boundsMax = w.floorMap.boundsMax;
  s.aisleWidth = w.spec.beds.aisleWidth;
  for (const auto& [name, n] : w.triangles) {
    s.triangles += n;
    if (name == "greenhouse")
      s.greenhouseTriangles = n;
    else
      s.maxPlantTriangles = std::max(s.maxPlantTriangles, n);
  }
  s.lighting = toString(w.spec.lighting.mode);
  const auto reach = flowerReach(w);
  s.minCenterlineReach = reach.empty() ? 0.0 : 1e9;
  for (const auto& r : reach) {
    s.minCenterlineReach = std::min(s.minCenterlineReach, r.fromCenterline);
    s.maxApproachWrist = std::max(s.maxApproachWrist, r.wristAfterApproach);
    s.reachableFromCenterline += r.reachableFromCenterline;
    s.reachableAfterApproach += r.reachableAfterApproach;
  }
  return s;
}

std::string summaryText(const WorldSummary& s) {
  char buf[1024];
  std::snprintf(buf, sizeof buf,
                "world %s (seed %llu)\n"
                "  beds      %d (%d rows), aisles %.2f m wide\n"
                "  plants    %d\n"
                "  flowers   %d: %d male open (ripe), %d male closed, %d female; %d ripe, "
                "%d touching pairs\n"
                "  bounds    x [%.2f, %.2f] m, y [%.2f, %.2f] m (map frame, dock at origin)\n"
                "  models    %d, render triangles %zu (greenhouse %zu, largest plant %zu)\n"
                "  lighting  %s\n"
                "  reach     from aisle centre: %d/%d cut points reachable (closest %.3f m > "
                "0.95 m means none);\n"
                "            after lateral approach: %d/%d (wrist at most %.3f m of 0.80 m)\n",
                s.name.c_str(), static_cast<unsigned long long>(s.seed), s.beds, s.rows,
                s.aisleWidth, s.plants, s.flowers, s.maleOpen, s.maleClosed, s.female, s.ripe,
                s.touchingPairs, s.boundsMin.x(), s.boundsMax.x(), s.boundsMin.y(), s.boundsMax.y(),
                s.models, s.triangles, s.greenhouseTriangles, s.maxPlantTriangles,
                s.lighting.c_str(), s.reachableFromCenterline, s.flowers, s.minCenterlineReach,
                s.reachableAfterApproach, s.flowers, s.maxApproachWrist);
  return buf;
}

std::string summaryJson(const WorldSummary& s) {
  nlohmann::ordered_json j;
  j["name"] = s.name;
  j["seed"] = s.seed;
  j["beds"] = s.beds;
  j["rows"] = s.rows;
  j["plants"] = s.plants;
  j["flowers"] = {
      {"total", s.flowers}, {"male_open", s.maleOpen}, {"male_closed", s.maleClosed},
      {"female", s.female}, {"ripe", s.ripe},          {"touching_pairs", s.touchingPairs}};
  j["bounds"] = {{"min", {s.boundsMin.x(), s.boundsMin.y()}},
                 {"max", {s.boundsMax.x(), s.boundsMax.y()}}};
  j["aisle_width"] = s.aisleWidth;
  j["models"] = s.models;
  j["triangles"] = {{"total", s.triangles},
                    {"greenhouse", s.greenhouseTriangles},
                    {"max_plant", s.maxPlantTriangles}};
  j["lighting"] = s.lighting;
  j["reach"] = {{"reachable_from_centerline", s.reachableFromCenterline},
                {"reachable_after_approach", s.reachableAfterApproach},
                {"min_centerline_distance", s.minCenterlineReach},
                {"max_approach_wrist_distance", s.maxApproachWrist}};
  return j.dump(2) + "\n";
}

}  // namespace fiore::worlds
