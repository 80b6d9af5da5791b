#pragma once
// The fiore service: every JSON-RPC method of docs/PROTOCOL.md on top of the planner,
// kinematics, perception and world modules, without any transport. Server (server.hpp) runs it
// behind a socket with a worker pool; Service::call runs it in-process (benchmarks, tests).
// No JSON or asio type appears here.

#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace fiore::server {

class MissionControl;  // server/mission_control.hpp

struct ServiceOptions {
  std::string robotDirectory;              // "" = robots::defaultRobotDirectory()
  bool loadDefaultWorld = false;           // generate and load the embedded default world at start
  double maxPlanningTime = 60.0;           // s, upper bound of plan.arm allowed_planning_time
  std::size_t maxCollisionStates = 10000;  // per collision.check request
  std::size_t maxImagePixels = std::size_t{1} << 24;  // per perception.detect image
  // mission.start / mission.status / mission.cancel run on it; null: they answer a domain
  // error (-32010, data.reason "no_mission_control").
  std::shared_ptr<MissionControl> missions;
};

namespace detail {
class ServiceCore;
}

class Service {
 public:
  // Loads the robot description (throws fiore::Error when it is broken).
  explicit Service(ServiceOptions options = {});
  ~Service();
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  // One JSON-RPC message (single or batch) in, its response text out without a newline; ""
  // when nothing is to be sent (notifications). Runs on the caller's thread, no deadline.
  std::string call(std::string_view message);

  // Names of the methods the service implements (the server adds server.*, cancel, auth).
  std::vector<std::string> methods() const;

  detail::ServiceCore& core() { return *core_; }

 private:
  std::unique_ptr<detail::ServiceCore> core_;
};

}  // namespace fiore::server
