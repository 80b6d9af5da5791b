#pragma once
// TwinRobot: core's RobotInterface on the Bullet twin, so the coordinator drives the twin and
// (later) live hardware through the same code. The clock is simulated: sleep() steps physics.
// The camera (and its GL context) is created on the first capture.

#include <memory>

#include "core/robot_interface.hpp"
#include "twin/camera.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {

class TwinRobot final : public RobotInterface {
 public:
  explicit TwinRobot(Twin& twin, const CameraOptions& cameraOptions = {});
  ~TwinRobot() override;

  RobotClock& clock() override;
  BaseInterface& base() override;
  ArmInterface& arm() override;
  GripperInterface& gripper() override;
  CutterInterface& cutter() override;
  CameraInterface& camera() override;
  LaserInterface& laser() override;
  BatteryInterface& battery() override;

  Twin& twin() { return twin_; }
  TwinCamera& twinCamera();  // creates the renderer on first use

  struct Parts;

 private:
  Twin& twin_;
  CameraOptions cameraOptions_;
  std::unique_ptr<TwinCamera> camera_;
  std::unique_ptr<Parts> parts_;
};

}  // namespace fiore::twin
