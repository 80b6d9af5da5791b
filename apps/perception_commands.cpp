#include "apps/perception_commands.hpp"

#include <cstdio>

#include "apps/exit_codes.hpp"
#include "apps/perception_eval.hpp"
#include "core/error.hpp"

namespace fiore::apps {

int perceptionEval(const PerceptionEvalOptions& o) {
  eval::EvalOptions e;
  e.views = o.views;
  e.seed = o.seed;
  if (!o.seeds.empty()) e.seeds = eval::parseSeeds(o.seeds);
  e.outDir = o.outDir;
  e.overlays = o.overlays;
  if (o.config == "thesis") {
    e.fiore = false;
  } else if (o.config == "fiore") {
    e.thesis = false;
  } else if (o.config != "both") {
    throw Error(ErrorCode::kInvalidArgument, "fiore perception eval", "--config",
                "must be thesis, fiore or both, got '" + o.config + "'");
  }
  const eval::EvalReport r = eval::runEval(e);
  std::fputs(eval::reportTable(r).c_str(), stdout);
  return kExitOk;
}

}  // namespace fiore::apps
