#pragma once
// `fiore world ...` subcommands. Parsing lives in main.cpp; these take plain options.
#include <cstdint>
#include <optional>
#include <string>

namespace fiore::apps {

struct WorldGenerateOptions {
  std::string specPath;  // JSON greenhouse spec; empty = the embedded default world
  std::string outDir = "out/world";
  std::optional<std::uint64_t> seed;  // overrides the spec's seed
  double mapPixelsPerMetre = 50.0;
};
// Writes the URDFs, meshes, ground truth, floor map and map.png into outDir. Returns an exit code.
int worldGenerate(const WorldGenerateOptions& options);

struct WorldDescribeOptions {
  std::string specPath;  // spec file, or a generated world directory; empty = default world
  std::string mapPng;    // write the top-down map here when non-empty
  bool json = false;     // machine-readable summary on stdout
  double mapPixelsPerMetre = 50.0;
};
int worldDescribe(const WorldDescribeOptions& options);

// Prints the embedded default spec (a starting point for custom worlds).
int worldDefaultSpec();

}  // namespace fiore::apps
