#pragma once
// MoveIt formats in: a PlanningScene and a MotionPlanRequest (moveit_msgs, as MoveIt writes them
// to YAML, e.g. the MotionBenchMaker problems) parsed into plain message structs, then converted
// into fiore's CollisionScene objects and the arm planner's MotionPlanRequest.
//
// Two steps on purpose: parse*() checks syntax, types and field names only (no robot needed),
// to*() checks names and values against the robot. The parse functions take TEXT: YAML, or JSON
// (JSON is YAML's flow syntax, so the server can hand a JSON-RPC params object, serialized, to
// the same function and get the same checks and messages). yaml-cpp stays inside the .cpp.
//
// Errors are fiore::Error with source = the file (or request) name and element = the YAML path,
// e.g. "request0001.yaml: goal_constraints[0].joint_constraints[2].position: must be a finite
// number". Codes: kParseError (bad syntax), kInvalidArgument (wrong type, bad value, unknown or
// missing field), kUnsupported (a valid MoveIt feature fiore does not model: meshes, planes,
// octomaps, cones, attached objects, position / orientation constraints, diff scenes),
// kUnknownJoint / kUnknownLink / kUnknownGroup (names the robot does not have).
//
// Semantics follow MoveIt: an object's pose is in its header frame, each primitive pose is
// relative to the object's pose (an object without `pose` uses identity, as old messages did);
// quaternions are (x, y, z, w) and are normalized (zero norm is an error); a scaling factor of 0
// means "default" (1.0), num_planning_attempts <= 0 means 1, allowed_planning_time <= 0 means
// MoveIt's default of 5 s. Accepted but ignored: headers' stamps, workspace_parameters,
// object_colors, joint velocities / efforts, twists / wrenches, joint tolerances and weights
// (the goal is the exact joint position, which lies inside any tolerance).

#include <optional>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "planner/arm/arm_planner.hpp"
#include "planner/collision/scene.hpp"

namespace fiore::planner::moveit {

struct JointStateMsg {
  std::vector<std::string> name;
  std::vector<double> position;
};

struct RobotStateMsg {
  JointStateMsg joint_state;
  // multi_dof_joint_state: the transform of the virtual joint (world -> robot root), if given.
  std::optional<Pose> X_WorldRoot;
  std::string path;  // YAML path of this state ("start_state"), for messages
};

enum class PrimitiveType { kBox, kSphere, kCylinder };

struct SolidPrimitiveMsg {
  PrimitiveType type = PrimitiveType::kBox;
  // box: x, y, z (full extents); sphere: radius; cylinder: height, radius (MoveIt's order).
  std::vector<double> dimensions;
};

struct CollisionObjectMsg {
  std::string id;
  std::string frame_id;  // header.frame_id; "" = the planning frame
  Pose pose = Pose::Identity();
  std::vector<SolidPrimitiveMsg> primitives;
  std::vector<Pose> primitive_poses;  // relative to `pose`, one per primitive
  std::string path;                   // "world.collision_objects[3]"
};

struct AllowedCollisionMatrixMsg {
  std::vector<std::string> entry_names;
  std::vector<std::vector<bool>> entry_values;  // square, symmetric, true = allowed to touch
  std::vector<std::string> default_entry_names;
  std::vector<bool> default_entry_values;
};

struct FixedFrameMsg {
  std::string child_frame_id;
  Pose X_WorldFrame = Pose::Identity();
};

struct PlanningSceneMsg {
  std::string source;  // file / request name used in messages
  std::string name, robot_model_name;
  std::optional<RobotStateMsg> robot_state;
  std::vector<FixedFrameMsg> fixed_frame_transforms;
  AllowedCollisionMatrixMsg allowed_collision_matrix;
  std::vector<CollisionObjectMsg> collision_objects;
};

struct JointConstraintMsg {
  std::string joint_name;
  double position = 0.0;
  double tolerance_above = 0.0, tolerance_below = 0.0, weight = 1.0;
};

struct ConstraintsMsg {
  std::string name;
  std::vector<JointConstraintMsg> joint_constraints;
};

struct MotionPlanRequestMsg {
  std::string source;
  std::optional<RobotStateMsg> start_state;
  std::vector<ConstraintsMsg> goal_constraints;
  std::string group_name, planner_id, pipeline_id;
  int num_planning_attempts = 1;
  double allowed_planning_time = 5.0;  // s
  double max_velocity_scaling_factor = 1.0;
  double max_acceleration_scaling_factor = 1.0;
};

// --- parsing (text: YAML or JSON) ------------------------------------------------------------
PlanningSceneMsg parsePlanningScene(const std::string& text, const std::string& source);
MotionPlanRequestMsg parseMotionPlanRequest(const std::string& text, const std::string& source);
// Read the file and parse it; source = path. Missing file: kFileNotFound.
PlanningSceneMsg loadPlanningSceneFile(const std::string& path);
MotionPlanRequestMsg loadMotionPlanRequestFile(const std::string& path);

// --- conversion against a robot ----------------------------------------------------------------
// World objects in fiore's `map` (= MoveIt's planning frame, the world the robot root is placed
// in). Accepted frame_ids: "", "world", the robot's root link, any fixed_frame_transforms
// child. Object ids become SceneObject names.
std::vector<SceneObject> toSceneObjects(const PlanningSceneMsg& scene, const Model& robot);
// The scene's ACM as allowed pairs (true entries; default entries allow a name with "*").
// fiore always applies the SRDF's disabled pairs too, so a `false` cannot re-enable them.
AllowedCollisions toAllowedCollisions(const PlanningSceneMsg& scene);
// `base` with the message's joints and root placement applied. Joints the model has as fixed
// (the MBM Panda's fingers) are skipped, as are mimic joints; any other unknown name throws.
RobotState applyRobotState(const RobotStateMsg& msg, const CollisionScene& scene, RobotState base,
                           const std::string& source);

struct RequestConversionOptions {
  std::optional<std::string> planner_id;  // override the request's (MBM names MoveIt configs)
  std::optional<double> allowed_planning_time;
  std::optional<int> num_planning_attempts;
};

// The planner request: start = scene robot_state (if any) overridden by request start_state;
// the one joint goal (every group joint, none outside the group); the scene's ACM as allowed.
MotionPlanRequest toPlanRequest(const MotionPlanRequestMsg& request, const CollisionScene& scene,
                                const PlanningSceneMsg* planningScene = nullptr,
                                const RequestConversionOptions& options = {});

// --- robots given as URDF + SRDF --------------------------------------------------------------
struct RobotDescription {
  std::shared_ptr<const Model> model;
  Srdf srdf;
};
// Loads the URDF with the default (strict) options and the SRDF checked against it.
RobotDescription loadRobotDescription(const std::string& urdfPath, const std::string& srdfPath);
// The planning scene: robot + objects of a parsed PlanningScene.
ScenePtr makeCollisionScene(const RobotDescription& robot, const PlanningSceneMsg& scene);

}  // namespace fiore::planner::moveit
