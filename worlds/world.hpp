#pragma once
// Generated greenhouse worlds: URDF models, ground truth and the 2-D floor map.
//
// Frames (DESIGN.md section 3): everything is in `map` (origin at the docking station, z up,
// x along the aisles) unless a name says otherwise. Poses are X_AB (frame B in frame A).
// A world directory holds world.json (the manifest), models/*.urdf + models/meshes/*.obj,
// ground_truth.json, floor_map.json and, from `fiore world generate`, map.png.

#include <cstddef>
#include <map>
#include <string>
#include <vector>

#include "core/mesh.hpp"
#include "core/model.hpp"
#include "worlds/spec.hpp"

namespace fiore::worlds {

enum class FlowerType { kMaleOpen, kMaleClosed, kFemale };
const char* toString(FlowerType type);  // "male_open", "male_closed", "female"

struct FlowerTruth {
  std::string id;       // e.g. "b0_p03_f1"
  std::string plantId;  // e.g. "b0_p03"
  FlowerType type = FlowerType::kMaleOpen;
  bool ripe = false;                  // true exactly for male_open: the only kind to pick
  int bed = 0;                        // bed (row) index, 0 at the lowest y
  int section = 0;                    // section of the row along x
  int aisle = 0;                      // index of the aisle the flower faces (approach from there)
  Vec3 center = Vec3::Zero();         // map: origin of the flower link (bloom / fruit centre)
  Vec3 cutPoint = Vec3::Zero();       // map: on the peduncle axis, cutFromFlower before its end
  Vec3 peduncleAxis = Vec3::UnitZ();  // map, unit, from the stem toward the flower
  Vec3 peduncleStart = Vec3::Zero();  // map: where the peduncle leaves the stem surface
  double peduncleLength = 0.0;        // m
  double peduncleRadius = 0.0;        // m
  std::string model;                  // model name (= plantId) in the manifest
  std::string link;                   // flower link (= id); peduncle link is id + "_peduncle"
  std::string peduncleLink;
  std::string touching;  // id of the flower it touches, "" if none
};

struct PlantTruth {
  std::string id;
  int bed = 0, section = 0, index = 0;
  Vec3 base = Vec3::Zero();  // map: stem base on the tub top (the plant model's root)
  double height = 0.0;       // m above the floor, top of the stem
  std::vector<std::string> flowerIds;
};

struct GroundTruth {
  std::vector<PlantTruth> plants;
  std::vector<FlowerTruth> flowers;
};

// A closed polygon in the map plane, counter-clockwise, last vertex != first.
struct MapPolygon {
  std::string name;
  std::string kind;  // "wall", "tub", "canopy", "dock", "obstacle" (obstacles); "catwalk" (region)
  std::vector<Vec2> vertices;
};

struct Aisle {
  int index = 0;
  double yCenter = 0.0;           // centreline
  double yMin = 0.0, yMax = 0.0;  // free floor between tubs (or tub and wall)
  double xMin = 0.0, xMax = 0.0;  // wall to wall
  // Strip the platform may occupy: the aisle minus the plant canopy overhang on bed sides.
  double driveYMin = 0.0, driveYMax = 0.0;
};

struct FloorMap {
  Vec2 boundsMin = Vec2::Zero();  // inner faces of the walls
  Vec2 boundsMax = Vec2::Zero();
  std::vector<MapPolygon> obstacles;  // everything the base must not overlap
  std::vector<MapPolygon> regions;    // drivable surfaces drawn on the map (catwalks)
  std::vector<Aisle> aisles;          // along x, sorted by y
  Pose X_MapDock = Pose::Identity();  // docked base_link pose (identity by construction)
};

struct ModelEntry {
  std::string name;
  std::string urdf;                    // path relative to the world directory
  Pose X_MapModel = Pose::Identity();  // pose of the model's root link in map
  bool isStatic = true;                // root welded to the world (flowers may be freed later)
};

// Everything a world is, apart from the model files themselves.
struct WorldData {
  std::string name;
  std::uint64_t seed = 0;
  GreenhouseSpec spec;  // normalized spec the world was generated from
  std::vector<ModelEntry> models;
  GroundTruth truth;
  FloorMap floorMap;
  // Render triangles per model (meshes: their triangles; primitives: the estimate below).
  std::map<std::string, std::size_t> triangles;
};

struct GeneratedWorld {
  WorldData data;
  std::map<std::string, std::string> textFiles;   // relative path -> content (URDF, JSON)
  std::map<std::string, TriangleMesh> meshFiles;  // relative path -> mesh (written as OBJ)
};

struct LoadedWorld {
  std::string directory;
  WorldData data;
  std::vector<Model> models;  // parallel to data.models
};

// Deterministic: the same spec (and seed) gives byte-identical files on every platform that
// has IEEE doubles (random numbers are mapped from raw mt19937_64 bits by fiore itself).
// Throws kInvalidSpec for spec combinations only detectable with the layout (an obstacle
// outside the walls, the dock aisle out of range).
GeneratedWorld generateWorld(const GreenhouseSpec& spec);

// Creates dir (and subdirectories) and writes every file. Throws kInvalidArgument when dir
// cannot be created or written.
void writeWorld(const GeneratedWorld& world, const std::string& dir);

// Reads dir/world.json, loads every model with core's loadUrdfFile, and reads ground truth
// and floor map. Throws kFileNotFound, kParseError, kInvalidSpec (bad manifest content) or
// the loader's errors.
LoadedWorld loadWorld(const std::string& dir, const UrdfLoadOptions& options = {});

// Render triangles of one geometry: a mesh's own count; primitives as tessellated with
// 16 segments (box 12, cylinder 60, sphere 224, capsule 256).
std::size_t renderTriangles(const Shape& shape);
// Visual triangles of a loaded model.
std::size_t renderTriangles(const Model& model);

struct WorldSummary {
  std::string name;
  std::uint64_t seed = 0;
  int beds = 0;  // bed sections (count x segments)
  int rows = 0;
  int plants = 0;
  int flowers = 0, maleOpen = 0, maleClosed = 0, female = 0, ripe = 0, touchingPairs = 0;
  int models = 0;
  Vec2 boundsMin = Vec2::Zero(), boundsMax = Vec2::Zero();
  double aisleWidth = 0.0;
  std::size_t triangles = 0;  // whole world
  std::size_t greenhouseTriangles = 0;
  std::size_t maxPlantTriangles = 0;
  std::string lighting;
  // Layout check against fiore_mm (worlds/reach.hpp, default ReachModel): the closest a cut
  // point gets to the shoulder from an aisle centreline (> 0.95 m: out of reach), and the
  // farthest wrist centre after the lateral approach (<= 0.80 m: in reach).
  double minCenterlineReach = 0.0;
  double maxApproachWrist = 0.0;
  int reachableFromCenterline = 0;
  int reachableAfterApproach = 0;
};
WorldSummary summarize(const WorldData& world);
std::string summaryText(const WorldSummary& s);
std::string summaryJson(const WorldSummary& s);

// Top-down map (y up) with walls, catwalks, tubs, canopy, plants, flowers by kind and
// ripeness, the dock, obstacles, a scale bar and a legend. Throws kInvalidArgument when the
// file cannot be written or pixelsPerMetre is outside [5, 400].
void renderMapPng(const WorldData& world, const std::string& path, double pixelsPerMetre = 50.0);

}  // namespace fiore::worlds
