#pragma once
// Fault injection for the picking mission (issue 7, item 6).
//
// A FaultPlan says which faults a run injects and how hard. It is parsed from the command line
// (`--fault grasp-slip:0.5`, one fault per flag) or from the "faults" array of a mission config
// JSON. Who applies what:
// - camera faults (frame drop, false positive) are decorators of core's CameraInterface here,
//   so perception really sees a dropped frame (capture throws) or a painted blob;
// - planner timeouts go into HarvestOptions::forcedPlannerTimeouts;
// - twin-side faults (grasp slip, cut failure, odometry drift = wheel slip, a blocked aisle =
//   an obstacle dropped on the catwalk during the mission) are applied by apps through the twin.

#include <cstdint>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/robot_interface.hpp"

namespace fiore::coordinator {

struct FaultPlan {
  double graspSlip = 0.0;         // probability a grasped flower slips out of the jaws
  double cutFailure = 0.0;        // probability a blade closure does not cut
  double falsePositive = 0.0;     // probability per capture of a flower-coloured blob on a leaf
  double frameDrop = 0.0;         // probability a capture fails (throws)
  double odometrySlip = 0.0;      // wheel slip fraction, [0, 0.5] (odometry drifts)
  bool blockedAisle = false;      // an obstacle dropped on a catwalk during the mission
  std::optional<Vec2> blockedAt;  // map x, y of the obstacle (default: chosen from the route)
  int plannerTimeouts = 0;        // the first N arm plans time out
  // > 0: the arm obeys its first N trajectories, then ignores every motion command and stays
  // where it is (out of home): the safety interlock must keep the base from moving (StuckArm).
  int armStuckAfter = 0;

  bool empty() const;
  // e.g. "grasp-slip:0.5 frame-drop:0.2" ("none" when empty).
  std::string describe() const;
};

// Default strengths when a fault is named without a value.
inline constexpr double kDefaultGraspSlip = 0.5;
inline constexpr double kDefaultCutFailure = 0.5;
inline constexpr double kDefaultFalsePositive = 0.3;
inline constexpr double kDefaultFrameDrop = 0.2;
inline constexpr double kDefaultOdometrySlip = 0.05;
inline constexpr int kDefaultPlannerTimeouts = 3;
inline constexpr int kDefaultArmStuckAfter = 2;

// Adds one fault "name[:value]" to plan. Names: grasp-slip[:p], cut-failure[:p],
// false-positive[:p], frame-drop[:p] (p in [0, 1]), odometry-drift[:slip] (slip in [0, 0.5]),
// blocked-aisle[:x,y] (map metres), planner-timeout[:n] (n in [0, 1000]), arm-stuck[:n] (the
// arm freezes after its first n trajectories, n in [1, 100000]); "none" adds
// nothing (on `fiore run --resume` it replaces the journaled faults by none). Throws
// fiore::Error(kInvalidArgument) naming the fault string and what is wrong (unknown name with
// the known ones, a malformed or out-of-range value, a fault given twice).
void addFault(FaultPlan& plan, const std::string& text, const std::string& source = "--fault");
FaultPlan parseFaults(const std::vector<std::string>& texts, const std::string& source = "--fault");

// Mission configuration file (JSON):
// {
//   "faults": ["grasp-slip:0.5", "blocked-aisle:4.0,0.0"],   // as on the command line
//   "max_plants": 4,                                           // 0 = all
//   "battery": {"capacity_wh": 480, "initial_state_of_charge": 1.0},
//   "low_battery": 0.25,                                       // state of charge reserve
//   "seed": 7,
//   "pair_plants_within": 0.6,   // MissionOptions::pairPlantsWithin (0: one stop per plant)
//   "retry_shifted": true,       // MissionOptions::retryShifted
//   "approach_stand_off": 0.10   // MissionOptions::approachStandOff, m in [0.02, 0.5]
// }
// Every key is optional; unknown keys are errors (named with the known ones).
struct MissionConfig {
  FaultPlan faults;
  std::vector<std::string> faultTexts;
  std::optional<int> maxPlants;
  std::optional<double> batteryCapacityWh;
  std::optional<double> initialStateOfCharge;
  std::optional<double> lowBattery;
  std::optional<std::uint64_t> seed;
  std::optional<double> pairPlantsWithin;  // m, [0, 2]
  std::optional<bool> retryShifted;
  std::optional<double> approachStandOff;  // m, [0.02, 0.5]
};
// Throws kFileNotFound, kParseError (malformed JSON) or kInvalidArgument (a bad field).
MissionConfig parseMissionConfigFile(const std::string& path);
MissionConfig parseMissionConfigText(const std::string& text, const std::string& source);

// A camera that fails or lies. Frame drop: capture() throws fiore::Error(kNoSolution)
// "frame dropped (fault injection)" with probability frameDrop. False positive:
// with probability falsePositive a filled flower-yellow disc (RGB about 250/215/15, the apparent
// size of a bloom at the depth there) is painted on a leaf-green region of the colour image;
// depth is left as it is, so perception localizes the "flower" on the leaf.
class FaultyCamera final : public CameraInterface {
 public:
  FaultyCamera(CameraInterface& inner, double frameDrop, double falsePositive, std::uint64_t seed);
  CameraIntrinsics colorIntrinsics() const override { return inner_.colorIntrinsics(); }
  CameraIntrinsics depthIntrinsics() const override { return inner_.depthIntrinsics(); }
  RgbdImage capture() override;

  int dropped() const { return dropped_; }
  int painted() const { return painted_; }

 private:
  CameraInterface& inner_;
  double frameDrop_, falsePositive_;
  std::mt19937_64 rng_;
  int dropped_ = 0, painted_ = 0;
};

// Paints one flower-coloured disc on a leaf-green region of img (pure; used by FaultyCamera and
// tested on its own). Returns false (image unchanged) when no green region large enough exists.
bool paintFalseFlower(RgbdImage& img, std::mt19937_64& rng, Vec2* centerPx = nullptr,
                      double* radiusPx = nullptr);

// An arm that stops obeying (fault injection, FaultPlan::armStuckAfter): the first
// `obeyTrajectories` executeTrajectory calls (and any position / velocity commands before the
// last of them) pass through; once they have, every motion command is ignored, so the arm holds
// where that trajectory left it, and trajectoryActive() is false. Measurements and stop() pass
// through (the joints show the arm out).
class StuckArm final : public ArmInterface {
 public:
  StuckArm(ArmInterface& inner, int obeyTrajectories) : inner_(inner), obey_(obeyTrajectories) {}
  std::vector<std::string> jointNames() const override { return inner_.jointNames(); }
  JointState jointState() const override { return inner_.jointState(); }
  void commandPositions(const std::vector<double>& positions) override;
  void commandVelocities(const std::vector<double>& velocities) override;
  void executeTrajectory(const JointTrajectory& trajectory) override;
  bool trajectoryActive() const override { return !stuck() && inner_.trajectoryActive(); }
  void stop() override { inner_.stop(); }

  bool stuck() const { return executed_ >= obey_ && ignored_ > 0; }
  int ignored() const { return ignored_; }  // motion commands dropped so far

 private:
  ArmInterface& inner_;
  int obey_;
  int executed_ = 0, ignored_ = 0;
};

// The same robot with another camera and/or arm (nullptr: the inner robot's).
class DeviceOverrideRobot final : public RobotInterface {
 public:
  DeviceOverrideRobot(RobotInterface& inner, CameraInterface* camera, ArmInterface* arm)
      : inner_(inner), camera_(camera), arm_(arm) {}
  RobotClock& clock() override { return inner_.clock(); }
  BaseInterface& base() override { return inner_.base(); }
  ArmInterface& arm() override { return arm_ ? *arm_ : inner_.arm(); }
  GripperInterface& gripper() override { return inner_.gripper(); }
  CutterInterface& cutter() override { return inner_.cutter(); }
  CameraInterface& camera() override { return camera_ ? *camera_ : inner_.camera(); }
  LaserInterface& laser() override { return inner_.laser(); }
  BatteryInterface& battery() override { return inner_.battery(); }

 private:
  RobotInterface& inner_;
  CameraInterface* camera_;
  ArmInterface* arm_;
};

// The same robot with another camera (a decorator of the whole RobotInterface).
class CameraOverrideRobot final : public RobotInterface {
 public:
  CameraOverrideRobot(RobotInterface& inner, CameraInterface& camera)
      : inner_(inner), camera_(camera) {}
  RobotClock& clock() override { return inner_.clock(); }
  BaseInterface& base() override { return inner_.base(); }
  ArmInterface& arm() override { return inner_.arm(); }
  GripperInterface& gripper() override { return inner_.gripper(); }
  CutterInterface& cutter() override { return inner_.cutter(); }
  CameraInterface& camera() override { return camera_; }
  LaserInterface& laser() override { return inner_.laser(); }
  BatteryInterface& battery() override { return inner_.battery(); }

 private:
  RobotInterface& inner_;
  CameraInterface& camera_;
};

}  // namespace fiore::coordinator
