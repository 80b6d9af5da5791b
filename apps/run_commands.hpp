#pragma once
// `fiore run`: the picking mission on a robot backend (the twin by default). Parsing lives in
// main.cpp; this takes plain options.
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace fiore::coordinator {
struct MissionProgress;
}

namespace fiore::apps {

struct RunOptions {
  std::string worldDir;  // a generated world directory, or
  std::string specPath;  // a spec to generate into outDir/world; neither: the embedded default
  std::optional<std::uint64_t> seed;  // world (spec) seed and twin noise seed
  std::string outDir = "out/run";     // journal.sqlite, report.json, report.txt, run.png, overlays/
  bool resume = false;                // continue the running mission of outDir/journal.sqlite
  std::vector<std::string> faults;    // "grasp-slip:0.5", ... (see coordinator/mission/faults.hpp)
  std::string configPath;             // optional mission config JSON
  int maxPlants = 0;                  // 0 = all
  std::string backend = "twin";
  bool progress = true;  // live progress on stderr
  bool overlays = true;  // close-view overlay PNGs
  // In-process callers (the server's mission service, apps/mission_service.hpp):
  bool printSummary = true;  // the report text and the file list on stdout
  std::function<void(const coordinator::MissionProgress&)> onProgress;  // every transition
  std::function<bool()> cancelRequested;  // polled by the mission at its step boundaries
};

// What a finished (or cancelled) mission left behind.
struct RunOutcome {
  std::int64_t mission = 0;  // journal id
  std::string status;        // coordinator::MissionResult::status
  bool atDock = false, cancelled = false;
  int stopsVisited = 0, stopsSkipped = 0, harvestedBelieved = 0, attempted = 0;
  double simSeconds = 0, wallSeconds = 0;
  std::string worldDir, reportJsonPath, reportTextPath, reportText;
};

// runMission without the exit code: throws fiore::Error for bad input.
RunOutcome executeMission(const RunOptions& options);

// Runs the mission to the end; prints the summary on stdout. Exit: 0 when the mission finished
// at the dock, 1 when it ended away from it; fiore::Error for bad input (caller maps codes).
int runMission(const RunOptions& options);

}  // namespace fiore::apps
