#pragma once
// Robot backends for `fiore run`: the one place that creates the robot the mission drives
// (createBackend). "twin" is the Bullet digital twin; a live-hardware backend ("ros") is added
// here later. Fault injection that lives on the robot side (grasp slip, cut failure, odometry
// drift, a blocked aisle) and the camera fault decorators are applied here.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "coordinator/mission/faults.hpp"
#include "core/geometry.hpp"
#include "core/robot_interface.hpp"

namespace fiore::robots {
struct RobotDescription;
}
namespace fiore::worlds {
struct LoadedWorld;
}
namespace fiore::coordinator {
class Referee;
struct StopTask;
}  // namespace fiore::coordinator

namespace fiore::apps {

struct BackendOptions {
  std::string kind = "twin";
  const robots::RobotDescription* description = nullptr;
  const worlds::LoadedWorld* world = nullptr;  // the twin's world (with ground truth)
  std::uint64_t seed = 1;
  coordinator::FaultPlan faults;
  std::optional<double> batteryCapacityWh, initialStateOfCharge;
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string name() const = 0;
  // The robot the mission drives (camera fault decorators applied).
  virtual RobotInterface& robot() = 0;
  // Scoring only; nullptr on hardware.
  virtual const coordinator::Referee* referee() const = 0;
  // The laser's pose on the platform.
  virtual Pose X_Base_Laser() const = 0;
  // Resume: puts the world back as the journal recorded it (twin: the base where it truly was,
  // the flowers already harvested back in the box). Unknown flower ids are errors.
  virtual void restore(const std::optional<Pose2D>& truePose,
                       const std::vector<std::string>& flowersInBox) = 0;
  // Mission transitions (faults scheduled on them, e.g. the blocked aisle).
  virtual void onTransition(const std::string& state, const coordinator::StopTask* stop) = 0;
  // What was injected so far (for the report / terminal).
  virtual std::vector<std::string> injected() const = 0;
};

// Throws fiore::Error(kInvalidArgument) for an unknown kind (names the known ones) or missing
// description/world; the backend's own errors otherwise.
std::unique_ptr<Backend> createBackend(const BackendOptions& options);

}  // namespace fiore::apps
