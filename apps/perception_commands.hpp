#pragma once
// `fiore perception ...` subcommands. Parsing lives in main.cpp; these take plain options.
#include <cstdint>
#include <string>

namespace fiore::apps {

struct PerceptionEvalOptions {
  int views = 24;
  std::uint64_t seed = 1;
  std::string seeds;  // "tune" (1-5), "test" (held-out 101-105), "A-B", "a,b,c"; "" = seed
  std::string outDir = "out/perception_eval";
  std::string config = "both";  // thesis | fiore | both
  bool overlays = true;
};
// Renders randomized views of small generated worlds (one per lighting mode), runs the chosen
// configurations, prints the thesis-vs-fiore table and writes one overlay PNG per view.
int perceptionEval(const PerceptionEvalOptions& options);

}  // namespace fiore::apps
