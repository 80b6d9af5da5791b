#pragma once
// The server's contract with whoever can run a picking mission (mission.start / mission.status /
// mission.cancel, docs/PROTOCOL.md). The server cannot build a robot backend itself (it never
// depends on twin, hardware or apps): `fiore serve` passes an implementation in
// (apps/mission_service.hpp, the twin backend); without one the mission.* methods answer a
// domain error. Plain structs only: no JSON or asio here.

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace fiore::server {

struct MissionStartRequest {
  // The world: a generated world directory, or a greenhouse spec (JSON object text), or neither
  // (the embedded default world).
  std::string worldDir;
  std::string specJson;
  std::optional<std::uint64_t> seed;  // world (spec) seed and robot noise seed
  int maxPlants = 0;                  // 0 = every plant
  std::vector<std::string> faults;    // as `fiore run --fault` ("grasp-slip:0.5", ...)
  std::string outDir;                 // "" = the implementation picks a fresh directory
};

struct MissionStatus {
  std::string id;
  // "preparing" (world, backend), "running", "cancelling" (cancel requested, still moving),
  // "finished", "cancelled", "failed" (an error ended it: see error).
  std::string state;
  std::string phase;      // the mission's state machine state ("survey", "harvest", ...), "" before
  bool finished = false;  // state is finished, cancelled or failed: nothing will change any more
  bool cancelRequested = false;
  int plantsDone = 0, plantsTotal = 0, stopsDone = 0, stopsTotal = 0;
  int harvested = 0, attempted = 0, failed = 0;
  double simTime = 0, wallTime = 0;  // s
  double battery = 0;                // state of charge [0, 1]
  std::string outDir;
  // When finished (not failed):
  std::string resultStatus;  // "finished", "cancelled", "... away from the dock: <why>"
  bool atDock = false;
  int stopsVisited = 0, stopsSkipped = 0;
  std::string reportJsonPath, reportTextPath;
  std::string error;  // state "failed": what went wrong
};

// start() while a mission is still running (one at a time per server).
class MissionBusy : public std::runtime_error {
 public:
  MissionBusy(const std::string& message, std::string running)
      : std::runtime_error(message), runningId(std::move(running)) {}
  std::string runningId;
};

class MissionControl {
 public:
  virtual ~MissionControl() = default;
  // Validates the request (fiore::Error(kInvalidArgument / kFileNotFound / kParseError) naming
  // the field: "faults[1]", "dir", "spec.beds.count", "out_dir"), starts the mission in the
  // background and returns its id at once. Throws MissionBusy while another one runs.
  virtual std::string start(const MissionStartRequest& request) = 0;
  // nullopt: no mission with that id. id "" = the most recent mission (nullopt when none).
  virtual std::optional<MissionStatus> status(const std::string& id) const = 0;
  // Requests the stop at the mission's next step boundary (it still returns to the dock and a
  // safe state); returns at once with the status after the request. nullopt: unknown id. A
  // finished mission is left as it is. id "" = the most recent mission.
  virtual std::optional<MissionStatus> cancel(const std::string& id) = 0;
};

}  // namespace fiore::server
