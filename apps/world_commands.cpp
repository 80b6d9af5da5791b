// `fiore world ...`: generate, describe and print the default spec.
#include "apps/world_commands.hpp"

#include <cstdio>
#include <filesystem>

#include "apps/exit_codes.hpp"
#include "core/error.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::apps {

int worldGenerate(const WorldGenerateOptions& o) {
  worlds::GreenhouseSpec spec =
      o.specPath.empty() ? worlds::defaultSpec() : worlds::parseSpecFile(o.specPath);
  if (o.seed) spec.seed = *o.seed;
  const worlds::GeneratedWorld world = worlds::generateWorld(spec);
  worlds::writeWorld(world, o.outDir);
  const std::string png = (std::filesystem::path(o.outDir) / "map.png").string();
  worlds::renderMapPng(world.data, png, o.mapPixelsPerMetre);
  std::fputs(worlds::summaryText(worlds::summarize(world.data)).c_str(), stdout);
  std::printf("  written   %s (world.json, %zu models, map.png)\n", o.outDir.c_str(),
              world.data.models.size());
  return kExitOk;
}

int worldDescribe(const WorldDescribeOptions& o) {
  worlds::WorldData data;
  if (!o.specPath.empty() && std::filesystem::is_directory(o.specPath)) {
    data = worlds::loadWorld(o.specPath).data;  // loads every URDF: validates the directory too
  } else {
    const worlds::GreenhouseSpec spec =
        o.specPath.empty() ? worlds::defaultSpec() : worlds::parseSpecFile(o.specPath);
    data = worlds::generateWorld(spec).data;
  }
  const worlds::WorldSummary s = worlds::summarize(data);
  std::fputs((o.json ? worlds::summaryJson(s) : worlds::summaryText(s)).c_str(), stdout);
  if (!o.mapPng.empty()) worlds::renderMapPng(data, o.mapPng, o.mapPixelsPerMetre);
  return kExitOk;
}

int worldDefaultSpec() {
  std::fputs(worlds::defaultSpecText().c_str(), stdout);
  return kExitOk;
}

}  // namespace fiore::apps
