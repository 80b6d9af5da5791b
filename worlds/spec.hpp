#pragma once
// Greenhouse spec: the JSON file a world is generated from (docs/WORLD_SPEC.md lists every
// field with its unit, default and range). Parsing validates everything and throws
// fiore::Error(kInvalidSpec) naming the JSON path, e.g. "beds.count: must be an integer in
// [1, 50], got 0". JSON stays an implementation detail: no JSON types in this header.

#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry.hpp"

namespace fiore::worlds {

struct Range {
  double min = 0.0;
  double max = 0.0;
};
struct IntRange {
  int min = 0;
  int max = 0;
};

enum class LightingMode { kFlash, kAmbient, kDim };
const char* toString(LightingMode mode);

// An extra static box on the floor (e.g. a crate blocking an aisle), in the map frame.
struct BoxObstacle {
  std::string name;
  Vec2 center = Vec2::Zero();       // m, map frame (x, y) of the box centre
  Vec3 size = Vec3(0.6, 0.4, 0.4);  // m, full extents; the box stands on the floor
  double yaw = 0.0;                 // rad about z
};

struct GreenhouseSpec {
  std::string name;
  std::uint64_t seed = 1;

  struct Beds {
    int count = 4;              // parallel rows of tubs (along x), side by side in y
    int segments = 1;           // sections per row along x, separated by cross aisles (D_x)
    int plantsPerBed = 10;      // plants per section
    double plantSpacing = 0.5;  // m between plants along x
    double endMargin = 0.25;    // m of tub beyond the first and last plant
    double tubWidth = 0.30;     // m (y)
    double tubHeight = 0.30;    // m
    double aisleWidth = 2.0;    // m, D_y: free floor between neighbouring tubs / tub and side wall
    double crossAisleWidth = 1.5;  // m, D_x: gap between sections of a row
  } beds;

  struct Catwalks {
    bool enabled = true;
    double width = 1.2;       // m, centred in every aisle
    double thickness = 0.01;  // m
  } catwalks;

  struct Plants {
    Range height{1.0, 1.2};        // m above the floor (top of the stem)
    double stemRadius = 0.012;     // m
    IntRange leaves{6, 9};         // per plant
    Range leafLength{0.16, 0.24};  // m, petiole base to leaf tip
    double lateralSpread = 0.24;   // m, no plant geometry farther than this from the stem in y
    double stringHeight = 1.6;     // m above the floor, top of the support string
  } plants;

  struct Flowers {
    IntRange perPlant{3, 6};
    double maleOpen = 0.5;  // relative weights of the three kinds
    double maleClosed = 0.3;
    double female = 0.2;
    Range peduncleLength{0.08, 0.15};  // m
    double peduncleRadius = 0.004;     // m
    Range band{0.4, 1.2};              // m, heights of flower centres above the floor
    Range elevationDeg{10.0, 45.0};    // peduncle elevation above horizontal, degrees
    double azimuthSpreadDeg = 55.0;    // max deviation of the peduncle from the aisle normal
    double cutFromFlower = 0.03;       // m, cut point distance from the flower end of the peduncle
    double touchingFraction = 0.15;    // probability per plant (>= 2 flowers) of a touching pair
  } flowers;

  struct Lighting {
    LightingMode mode = LightingMode::kFlash;
    double ambient = 0.15;  // [0, 1] ambient light level
    double flash = 1.0;     // [0, 1] camera flash intensity (used when mode == flash)
  } lighting;

  struct Dock {
    int aisle = 0;                              // aisle index (0 = the outer aisle at the lowest y)
    double wallGap = 0.75;                      // m, front wall inner face to the dock origin (-x)
    Vec3 stationSize = Vec3(0.30, 0.70, 0.60);  // m, the charging station box against the wall
  } dock;

  struct Walls {
    double height = 2.5;       // m
    double thickness = 0.10;   // m
    double frontMargin = 2.5;  // m, front wall (dock side) to the start of the beds
    double backMargin = 1.5;   // m, end of the beds to the back wall
    double sideMargin = 2.0;   // m, outer tub edge to side wall (the outer aisles)
  } walls;

  std::vector<BoxObstacle> obstacles;
};

// Throw fiore::Error: kFileNotFound (unreadable file), kParseError (malformed JSON),
// kInvalidSpec (a field of the wrong type, out of range, unknown or missing).
GreenhouseSpec parseSpecFile(const std::string& path);
GreenhouseSpec parseSpecText(const std::string& text, const std::string& sourceName);

// The embedded default world (worlds/default_world.json compiled into the library).
GreenhouseSpec defaultSpec();
const std::string& defaultSpecText();

// Normalized JSON of a spec (every field explicit); parseSpecText(specToJson(s)) == s.
std::string specToJson(const GreenhouseSpec& spec);

}  // namespace fiore::worlds
