#pragma once
// The digital twin: fiore_mm in a generated greenhouse, simulated with Bullet at a fixed step.
//
// - The robot is one btMultiBody built from the core Model (links at their centre-of-mass
//   frames, joint limits as constraints, SRDF-disabled pairs filtered in the broadphase). Its
//   base is kinematic: a twist from the wheel speeds through Mecanum forward kinematics, with
//   slip and noise, moves the (fixed-base) multibody every step. Wheels are rigid in Bullet;
//   their angles are integrated for the encoders.
// - The arm, fingers and blade are driven by btMultiBodyJointMotor (max impulse = force x dt).
// - The greenhouse and the plants' stems are static; leaves detect contacts without pushing back
//   (they are flexible); every flower (peduncle + bloom) is a rigid body hanging from its stem by
//   a spring joint until the blade cuts its peduncle, or until its load exceeds the peduncle's
//   break force or moment and it tears off.
// Bullet stays behind the pimpl: this header includes no Bullet.

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/robot_interface.hpp"
#include "robots/robot_description.hpp"
#include "worlds/world.hpp"

namespace fiore::twin {

struct BaseOptions {
  double wheelSlip = 0.0;     // fraction of the wheel surface speed lost on the ground, [0, 0.5]
  double wheelNoise = 0.0;    // rad/s, sigma of white noise on each wheel's ground speed
  double encoderNoise = 0.0;  // rad/s, sigma of white noise on each encoder's speed reading
  // Tractive limit of the wheels as a fraction of the platform's weight (mu m g): when an arm
  // link's contact with rigid structure needs more force than that, the drives stall as at
  // the bumper (the kinematic platform would otherwise drag a wedged arm through a stem with
  // any force). Infinity disables it.
  double tractionCoefficient = 0.5;
};

struct LaserOptions {
  // Front bumper, 0.30 m up. Left at this default, the twin takes the pose of the robot model's
  // laser_link (when it has one); any other value overrides the model.
  Pose X_Base_Laser = Pose(Eigen::Translation3d(0.42, 0.0, 0.30));
  double angleMin = -2.35619449, angleMax = 2.35619449;  // 270 degrees
  int beams = 541;
  double rangeMin = 0.05, rangeMax = 10.0;
  double rangeNoise = 0.01;  // m, sigma
};

struct BatteryOptions {
  double capacityWh = 480.0;  // 24 V x 20 Ah
  double nominalVoltage = 24.0;
  double idlePowerW = 40.0;      // computer, sensors
  double basePowerW = 120.0;     // at maximum speed (scales with |v|/vmax + |w|/wmax)
  double armPowerPerWatt = 1.6;  // electrical watts per mechanical watt of the arm joints
  double chargePowerW = 300.0;
  double dockRadius = 0.15;  // m: charging when base_link is this close to the dock
  double initialStateOfCharge = 1.0;
};

struct TwinOptions {
  double timeStep = 1.0 / 240.0;  // fixed, one substep (TOOLCHAIN: Bullet facts)
  int solverIterations = 50;
  double collisionMargin = 0.001;  // m
  double contactErp = 0.5;         // contact position correction per step, (0, 1]
  double gravity = 9.81;
  std::uint64_t seed = 1;
  BaseOptions base;
  LaserOptions laser;
  BatteryOptions battery;
  double armPositionGain = 12.0;  // 1/s, position loop around the joint velocity motors
  double leafStiffness = 200.0;   // N/m: leaves do not push back; the force is estimated
  // Peduncle strength at the stem joint (twin/README.md, "Peduncle break"): a hanging flower
  // whose peduncle carries more than this force (tension, compression or shear, N) or bending
  // moment (N m, about the peduncle's origin on the stem), as a mean over 50 ms, tears off:
  // status kTorn (FlowerState::torn), freed, and contact forces on it stay physical.
  double peduncleBreakForce = 5.0;   // N
  double peduncleBreakTorque = 0.3;  // N m: 3 N on the bloom 0.1 m out
  // Bending stiffness of an attached peduncle at the stem, N m / rad (the bloom springs back).
  double peduncleBendStiffness = 0.8;
  // Crushing of a free flower (cut, torn or knocked off, not held) pressed by the robot into
  // the floor or structure (twin/README.md, "Crushed flowers"): when a robot link other than
  // the jaws (the kinematic platform, an arm link) presses it with more than flowerCrushForce
  // (N, mean over 50 ms) or stays more than flowerCrushDepth (m) inside it for 3 steps, the
  // flower is crushed (FlowerState::crushed, crushedAt), the contact reads at most
  // flowerCrushForce and the flower collides with the robot no more. Infinity: never.
  // A peduncle stub left on the stem by a cut bends off (gone) when a robot link presses it
  // with more than peduncleBreakForce; that contact reads at most peduncleBreakForce.
  double flowerCrushForce = 20.0;  // N
  double flowerCrushDepth = 0.01;  // m
  bool loadFlowers = true;
};

enum class FlowerStatus { kAttached, kFree, kHeld, kInBox, kTorn };
const char* toString(FlowerStatus s);

struct FlowerState {
  std::string id;
  FlowerStatus status = FlowerStatus::kAttached;
  bool cut = false;
  Pose X_Map_Peduncle = Pose::Identity();  // peduncle frame: origin at the stem, z to the bloom
  Pose X_Map_Flower = Pose::Identity();    // flower link frame (ground truth centre = origin)
  double peduncleLength = 0, peduncleRadius = 0;
  // Where the blade severed the peduncle, m from its origin along z (0 when not cut by the
  // blade): the part above rides with the flower, the stub [0, cutAt] stays on the stem.
  double cutAt = 0;
  // The peduncle's load at the stem while attached (N, N m; means over the last 50 ms, 0 for
  // a dormant flower) and their peaks so far. Above TwinOptions::peduncleBreakForce/Torque the
  // flower tears off: torn = true (also when it tore off inside the jaws), tornAt = time.
  double peduncleForce = 0, peduncleTorque = 0;
  double maxPeduncleForce = 0, maxPeduncleTorque = 0;
  bool torn = false;
  double tornAt = -1;
  // Crushed by the robot (TwinOptions::flowerCrushForce / flowerCrushDepth): damaged
  // wherever it lies; the status stays kFree / kTorn. crushedAt = time, -1 when not crushed.
  bool crushed = false;
  double crushedAt = -1;
};

// Injected faults (mission robustness tests). Each draw comes from the twin's seeded noise
// stream, so a seed still gives one trajectory; with both at 0 nothing is drawn.
struct TwinFaults {
  // Per grasp of a flower: the cut flower slips out of the jaws during the carry (physically
  // released at a random time 0.2-1.5 s after the cut, it falls wherever it is).
  double graspSlipProbability = 0;
  // Per cut attempt: the blade closes but does not sever the peduncle (CutEvent::reason).
  double cutFailureProbability = 0;
};

// One cut attempt: the blade closed; success iff its edge crossed a peduncle.
struct CutEvent {
  double time = 0;
  bool success = false;
  std::string flowerId;  // the flower freed ("" when none)
  double clearance = 0;  // m, closest blade edge to any peduncle surface (inf: none within 0.35 m)
  Vec3 point = Vec3::Zero();  // map, where the blade crossed
  // Why it failed ("" on success): "missed" (no peduncle crossed), "fault" (injected cut
  // failure: the blade crossed a peduncle and did not sever it).
  std::string reason;
};

// Contact of a robot link with a plant part (or the greenhouse), merged over time per pair.
struct ContactRecord {
  std::string robotLink;
  // e.g. "b0_p03_leaves", "b0_p03_stem", "b0_p03_f1", "greenhouse/tub_b0", and for
  // self-collisions (pairs the SRDF does not disable) "fiore_mm/<link>".
  std::string object;
  double firstTime = 0, lastTime = 0;
  // N. Rigid contacts: the contact impulse per step averaged over the last 50 ms (a rigid
  // solver's per-step impulse / dt has no physical peak: it holds the position correction of
  // the penetration and an impact's whole momentum in one 4 ms step; over a window the
  // momentum balance makes the mean exact, e.g. m g for a resting mass). Leaves: stiffness x
  // penetration. Platform bumper: mass x speed / 0.1 s.
  double maxForce = 0;
  double maxPenetration = 0;  // m
  int steps = 0;
  double force = 0;  // N, the same estimate at lastTime
};

// What the renderer needs to draw one visual: geometry + colour + instance, anchored to a
// body whose pose the twin reports each frame.
struct VisualItem {
  const Geometry* geometry = nullptr;  // owned by the twin's models
  Vec4 rgba = Vec4(0.7, 0.7, 0.7, 1.0);
  std::string instance;  // e.g. "fiore_mm/arm_link_2", "b0_p03_f1"
  int anchor = 0;        // for anchorPose()
  Pose X_Anchor_Geom = Pose::Identity();
  bool visible = true;  // false: removed (obstacles, the whole peduncle of a cut flower)
};

class Twin {
 public:
  // Throws fiore::Error: kInvalidModel (a model Bullet cannot represent: a moving concave mesh,
  // a planar/floating joint), kMissingInertial / kInvalidInertial (moving links), kUnknownLink
  // (a ground-truth flower without its links), kInvalidArgument (bad options).
  Twin(const robots::RobotDescription& robot, const worlds::LoadedWorld& world,
       const TwinOptions& options = {});
  ~Twin();
  Twin(const Twin&) = delete;
  Twin& operator=(const Twin&) = delete;

  const TwinOptions& options() const;
  const robots::RobotDescription& robot() const;
  const worlds::LoadedWorld& world() const;

  // ----------------------------------------------------------------- time
  void step();                   // one fixed step
  void advance(double seconds);  // whole steps, rounded to the nearest
  double time() const;
  std::int64_t stepCount() const;

  // ----------------------------------------------------------------- base (kinematic)
  void setBasePose(const Pose2D& X_Map_Base);  // teleport (resets odometry to it as well)
  void commandWheelSpeeds(const robots::WheelSpeeds& speeds);
  void commandTwist(const robots::BaseTwist& twist);  // through Mecanum inverse kinematics
  Pose2D basePose() const;                            // ground truth, map
  robots::BaseTwist baseTwist() const;                // ground truth, base_link
  Odometry odometry() const;                          // from the encoders: drifts
  WheelEncoders encoders() const;

  // ----------------------------------------------------------------- arm
  const std::array<std::string, 6>& armJointNames() const;
  void setArmPositions(const robots::Joints6& q);  // teleport, holds there
  void commandArmPositions(const robots::Joints6& q);
  void commandArmVelocities(const robots::Joints6& qd);
  // Throws kInvalidArgument: unknown joint names, sizes, times not increasing from >= 0.
  void executeTrajectory(const JointTrajectory& trajectory);
  bool trajectoryActive() const;
  void stopArm();
  robots::Joints6 armPositions() const;
  robots::Joints6 armVelocities() const;
  robots::Joints6 armEfforts() const;  // N m, from the motor impulses
  JointState jointState() const;       // arm + fingers + blade

  // ----------------------------------------------------------------- end effector
  void commandGripper(double opening, double maxForce);  // m between jaw faces, N
  double gripperOpening() const;
  // Set once the jaws stall closing on an object; latched while they stay on it (jitter in a
  // fast carry does not clear it); cleared by an opening command, by the object leaving the
  // jaws (no jaw contact and, for a held flower, its peduncle out of the jaw region for 0.1 s)
  // or by the jaws reaching their commanded opening (nothing left between them).
  bool gripperHolding() const;
  std::string heldFlower() const;  // "" when none
  void commandCutter(bool close);
  double bladeAngle() const;  // rad, 0 = open
  bool bladeClosed() const;
  const std::vector<CutEvent>& cutEvents() const;

  // ----------------------------------------------------------------- plants
  const std::vector<FlowerState>& flowers() const;  // updated every step
  int flowerIndex(const std::string& id) const;     // -1 when unknown
  // Detaches a hanging flower as if its peduncle had been cut (scripted scenarios, tests).
  // Throws kInvalidArgument for an unknown id.
  void releaseFlower(const std::string& id);
  // An external force on a flower's centre of mass (map frame, N), applied every step until
  // changed (zero ends it): a snag, a tug, a gust. It wakes a dormant flower; a hanging one
  // may tear off, a held one may be pulled out of the jaws. Ignored while in the box.
  // Throws kInvalidArgument for an unknown id or a non-finite force.
  void applyFlowerForce(const std::string& id, const Vec3& force);
  int flowersInBox() const;
  // Puts a flower into the collection box as if harvested before (resuming a mission after a
  // crash): cut, in the box, riding with the platform, counted. No-op when already in the box.
  // Throws kInvalidArgument for an unknown id.
  void restoreFlowerInBox(const std::string& id);
  const std::vector<ContactRecord>& contacts() const;

  // ----------------------------------------------------------------- faults
  // Throws kInvalidArgument for probabilities outside [0, 1] (or NaN).
  void setFaults(const TwinFaults& faults);
  const TwinFaults& faults() const;

  // ----------------------------------------------------------------- runtime obstacles
  // A static box in the map: seen by the laser, rendered by the camera (visual items, colour
  // of the world's obstacles), rigid for the arm and the platform (contacts as
  // "obstacle/<name>"). addObstacle throws kDuplicateName (name in use) and kInvalidArgument
  // (empty name, non-finite pose, half extents not positive and finite); removeObstacle
  // throws kInvalidArgument for an unknown name.
  void addObstacle(const std::string& name, const Pose& X_Map_Box, const Vec3& halfExtents);
  void removeObstacle(const std::string& name);
  std::vector<std::string> obstacleNames() const;

  // ----------------------------------------------------------------- bumper
  // True while the platform (base_link, wheels, the box and the arm pedestal on it) is blocked
  // by rigid geometry: the last step's base motion would have pushed it into a wall, tub,
  // stem, the dock station or an obstacle, so the base stopped (twist zeroed) and a contact
  // was recorded. Leaves only brush it (recorded, not blocking).
  bool baseBumped() const;

  // ----------------------------------------------------------------- poses
  Pose robotLinkPose(const std::string& link) const;  // map; throws kUnknownLink
  Pose X_Map_ColorOptical() const;
  Pose X_Map_DepthOptical() const;

  // ----------------------------------------------------------------- sensors
  // Ray-cast 2-D scan (robot bodies excluded) with seeded range noise.
  LaserScan laserScan();
  BatteryState battery() const;

  // ----------------------------------------------------------------- rendering support
  const std::vector<VisualItem>& visualItems() const;
  // Changes whenever items are appended or their visibility changes (renderers resync).
  std::uint64_t visualsRevision() const;
  Pose anchorPose(int anchor) const;
  // Rendering lighting level from the world spec: ambient, flash, dim.
  const worlds::GreenhouseSpec::Lighting& lighting() const;

  // Random numbers of the twin's noise models (seeded by options.seed).
  double gaussian();
  double uniform01();

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace fiore::twin
