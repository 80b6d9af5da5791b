#pragma once
// Internal to fiore_worlds (not installed, not for other modules): serialization of the world
// files. Text in, text out, so JSON types stay inside the .cpp files.

#include <string>

#include "worlds/world.hpp"

namespace fiore::worlds::detail {

// Values written to files are rounded to 1e-6 (m, rad) so files stay short and diffable.
double round6(double v);

std::string manifestToJson(const WorldData& world);
std::string truthToJson(const GroundTruth& truth);
std::string floorMapToJson(const FloorMap& map);

// `source` names the file in error messages.
WorldData manifestFromJson(const std::string& text, const std::string& source);
GroundTruth truthFromJson(const std::string& text, const std::string& source);
FloorMap floorMapFromJson(const std::string& text, const std::string& source);

// Stable number formatting for URDF text: fixed 6 decimals, trailing zeros trimmed.
std::string num(double v);

}  // namespace fiore::worlds::detail
