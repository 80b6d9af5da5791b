#pragma once
// `fiore twin ...` subcommands: render one RGB-D view, run a scripted simulation. Parsing lives
// in main.cpp; these take plain options.
#include <cstdint>
#include <string>
#include <vector>

namespace fiore::apps {

struct TwinWorldOptions {
  std::string worldDir;     // generated world directory; empty with useDefault
  bool useDefault = false;  // the embedded default world (generated into outDir/world)
};

struct TwinRenderOptions {
  TwinWorldOptions world;
  std::vector<double> pose;    // 7: camera optical frame in map, x y z qx qy qz qw
  std::vector<double> base;    // 3: base_link x y yaw in map (robot's own camera)
  std::vector<double> joints;  // 6 arm joints (default: SRDF "home")
  std::string outDir = "out/render";
  bool noise = true;  // depth noise model on
  std::uint64_t seed = 1;
};
// Writes color.png, depth.png (false colour), depth.f32 (raw float32 metres, row-major,
// top-down) + depth.json (size, intrinsics, pose), instances.png + instances.json.
int twinRender(const TwinRenderOptions& options);

struct TwinStepOptions {
  TwinWorldOptions world;
  std::string scriptPath;  // JSON script (see docs in twin_commands.cpp)
  std::string outDir = "out/step";
  std::uint64_t seed = 1;
};
// Runs the script; writes trajectory.csv and summary.json; prints the summary.
int twinStep(const TwinStepOptions& options);

}  // namespace fiore::apps
