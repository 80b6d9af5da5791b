#pragma once
// Everything fiore knows about the robot fiore_mm, loaded from one directory (default: the
// source tree's robots/): fiore_mm.urdf (geometry, inertia, joint positions/velocities/efforts),
// fiore_mm.srdf (groups, named states, collision filter), fiore_mm.limits.json (accelerations,
// tool and base speeds, DH lengths) and fiore_mm.camera.json (intrinsics, depth noise).
// Every file is validated; inconsistencies between them are errors, not warnings.

#include <array>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/model.hpp"
#include "core/srdf.hpp"
#include "robots/kinematics/arm_kinematics.hpp"
#include "robots/kinematics/mecanum.hpp"

namespace fiore::robots {

// Pinhole camera, pixels; (cx, cy) measured from the top-left pixel corner. No distortion.
struct PinholeIntrinsics {
  std::string frame;  // optical frame in the URDF (z forward, x right, y down)
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  double fps = 0;
};

// Depth noise: sigma_z(z) = sigma0 + k z^2, per-pixel dropout probability, quantisation step.
struct DepthNoiseModel {
  std::string model = "stereo_quadratic";
  double sigma0 = 0, k = 0, dropout = 0, quantizationStep = 0;
  double sigmaAt(double z) const { return sigma0 + k * z * z; }
};

struct CameraParameters {
  PinholeIntrinsics color, depth;
  double colorNear = 0.05, colorFar = 10.0;     // rendering clip planes, m
  double depthMinRange = 0, depthMaxRange = 0;  // valid depth returns, m
  DepthNoiseModel depthNoise;
  double flashThresholdLux = 0, flashIntensity = 0;
};

struct BaseLimits {
  double cruiseSpeed = 0.5, maxSpeed = 0.8, maxYawRate = 1.0;  // m/s, m/s, rad/s
  double maxAcceleration = 0.5, maxYawAcceleration = 1.0;      // m/s^2, rad/s^2
};

struct RobotDescription {
  std::string directory;
  Model model;  // joint limits carry the accelerations of the limits file
  Srdf srdf;

  ArmParameters arm;  // DH lengths + arm joint limits (positions/velocities from the URDF)
  std::array<std::string, 6> armJointNames;
  std::array<int, 6> armJointIndices{};  // into model.joints
  double maxToolSpeed = 0.5, maxToolAcceleration = 1.0;

  MecanumParameters mecanum;
  BaseLimits base;
  // Platform outline in base_link, centred: length along x, width along y (m). Equal to the
  // x/y extent of base_link's collision boxes (checked), so planners inflate by the real body.
  double footprintLength = 0.80, footprintWidth = 0.56;
  std::array<std::string, 4> wheelJointNames;  // FL, FR, RL, RR

  CameraParameters camera;

  // Fixed transforms read off the URDF.
  Pose X_Base_ArmBase = Pose::Identity();
  Pose X_Tool0_CameraColor = Pose::Identity();  // pure translation (0, y_c, z_c)
  Pose X_Tool0_CameraDepth = Pose::Identity();

  // The collection box opening (inside volume) in base_link: axis-aligned min / max corners.
  Vec3 collectionBoxInsideMin = Vec3::Zero(), collectionBoxInsideMax = Vec3::Zero();
};

// FIORE_SOURCE_DIR "/robots".
std::string defaultRobotDirectory();

// Loads and cross-checks the four files. Throws fiore::Error: kFileNotFound, kParseError (bad
// XML/JSON), kInvalidModel (missing or out-of-range field, a URDF arm chain that does not
// reproduce the DH table, a camera offset that is not a pure translation, files that disagree),
// plus the URDF/SRDF loaders' own codes.
RobotDescription loadRobotDescription(const std::string& directory = defaultRobotDirectory(),
                                      const UrdfLoadOptions& options = {});

}  // namespace fiore::robots
