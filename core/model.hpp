#pragma once
// The in-memory robot / world description every module shares (Pinocchio-style "Model":
// constant after loading; algorithms are free functions). Loaded from URDF with urdfdom,
// validated once, so the twin and the planner build from the very same geometry.

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/mesh.hpp"

namespace fiore {

enum class ShapeType { kBox, kCylinder, kSphere, kCapsule, kMesh };

struct Shape {
  ShapeType type = ShapeType::kBox;
  Vec3 size = Vec3::Zero();  // box: full extents along x, y, z
  double radius = 0.0;       // cylinder, sphere, capsule
  double length = 0.0;       // cylinder, capsule: along local z (capsule: between cap centres)
  std::string meshPath;      // mesh: resolved absolute path
  Vec3 meshScale = Vec3::Ones();
  std::shared_ptr<const TriangleMesh> mesh;  // mesh: loaded, scaled (null if loadMeshes=false)
};

struct Geometry {
  std::string name;                    // URDF name attribute, may be empty
  Pose X_LinkGeom = Pose::Identity();  // origin of the geometry in its link frame
  Shape shape;
  std::optional<Vec4> rgba;  // visuals: colour from the material (inline or by name)
  std::string materialName;
};

struct Inertial {
  double mass = 0.0;
  // Principal frame: origin at the centre of mass, axes along the principal axes (the URDF
  // tensor, if it had off-diagonal terms, is diagonalized into this frame).
  Pose X_LinkInertia = Pose::Identity();
  Vec3 principalMoments = Vec3::Zero();
  Mat3 inertiaAtCom = Mat3::Zero();  // the URDF tensor about the COM in the URDF origin axes
};

struct Link {
  std::string name;
  std::optional<Inertial> inertial;
  std::vector<Geometry> visuals;
  std::vector<Geometry> collisions;
  int parentJoint = -1;  // index into Model::joints, -1 for the root
  std::vector<int> childJoints;
};

enum class JointType { kFixed, kRevolute, kContinuous, kPrismatic, kFloating, kPlanar };

struct JointLimits {
  bool hasPosition = false;  // revolute/prismatic: true; continuous: false
  double lower = 0.0, upper = 0.0;
  double velocity = 0.0;  // > 0 for movable joints (URDF requires it for revolute/prismatic)
  double effort = 0.0;
  double acceleration = 0.0;  // not in URDF; 0 = unknown (set from a limits file)
};

struct Joint {
  std::string name;
  JointType type = JointType::kFixed;
  int parentLink = -1;
  int childLink = -1;
  Pose X_ParentJoint = Pose::Identity();  // joint frame in the parent link frame (= child at q=0)
  Vec3 axis = Vec3::UnitZ();              // unit, in the joint frame
  JointLimits limits;
  double damping = 0.0;
  double friction = 0.0;
  std::optional<std::string> mimicJoint;  // joint this one mimics: q = multiplier * q_m + offset
  double mimicMultiplier = 1.0, mimicOffset = 0.0;
  int qIndex = -1;  // index into the configuration vector for 1-DOF movable joints, else -1
};

struct Material {
  std::string name;
  Vec4 rgba = Vec4(0.7, 0.7, 0.7, 1.0);
};

class Model {
 public:
  std::string name;
  std::string sourcePath;  // file it was loaded from ("" for strings)
  std::vector<Link> links;
  std::vector<Joint> joints;
  std::map<std::string, Material> materials;
  int rootLink = 0;

  // Number of 1-DOF movable joints (revolute, continuous, prismatic, not mimic): size of q.
  int nq() const { return nq_; }
  // Movable joints in q order: movableJoints()[i] is the joint index whose qIndex == i.
  const std::vector<int>& movableJoints() const { return movable_; }
  // Joints ordered so every joint comes after the joint of its parent link (root first).
  const std::vector<int>& topologicalJoints() const { return topo_; }

  // Lookups; the throwing variants raise kUnknownLink / kUnknownJoint naming the model.
  std::optional<int> findLink(const std::string& linkName) const;
  std::optional<int> findJoint(const std::string& jointName) const;
  int linkIndex(const std::string& linkName) const;
  int jointIndex(const std::string& jointName) const;

  // Rebuilds name maps, q indices and the topological order; validates the tree.
  // Called by the loaders; call it again after editing links/joints by hand.
  void finalize();

 private:
  int nq_ = 0;
  std::vector<int> movable_;
  std::vector<int> topo_;
  std::map<std::string, int> linkByName_;
  std::map<std::string, int> jointByName_;
};

struct UrdfLoadOptions {
  // package://NAME/rest resolves to packageDirs[NAME]/rest; when NAME is not listed it resolves
  // to <directory of the URDF>/NAME/rest, then <directory of the URDF>/rest.
  std::map<std::string, std::string> packageDirs;
  // false: mesh paths are resolved (Shape::meshPath) and extensions checked, but files are not
  // opened and Shape::mesh stays null. When true, meshes are shared process-wide per
  // (path, scale, file size, mtime), so models loaded twice share their TriangleMesh objects.
  bool loadMeshes = true;
  // Every moving rigid body (a link whose parent joint is not fixed, together with the links
  // fixed below it) must have positive mass: a body without any <inertial>, or whose inertials
  // sum to zero mass, is an error (Bullet would invent mass 1). Massless frame links fixed to a
  // massive link (tool0, optical frames, the Panda's link8) are fine. Planning-only users
  // (collision, kinematics) may relax the rule; negative mass and non-physical tensors are
  // always errors.
  bool requireInertials = true;
};

// Load and validate. Throws fiore::Error naming file, element and reason: kFileNotFound,
// kParseError (bad XML), kInvalidModel, kMissingInertial, kInvalidInertial, kUnknownMesh,
// kKinematicCycle, kUnknownLink (a joint naming a missing link), kDuplicateName,
// kUnknownJoint (a <mimic> naming a missing joint). The element is named like
// "joint 'elbow'" or "link 'forearm' <inertial>"; the reason ends with "(line N)".
// <limit> is required for revolute and prismatic joints (as in URDF), optional for continuous
// ones (then limits.velocity = 0, unknown). Materials: an inline <color> wins, else the named
// material (top-level or defined inline in any visual); an undefined name gives no rgba.
Model loadUrdfFile(const std::string& path, const UrdfLoadOptions& options = {});
// sourceName is used in messages; baseDir resolves relative mesh paths.
Model loadUrdfString(const std::string& xml, const std::string& sourceName,
                     const std::string& baseDir, const UrdfLoadOptions& options = {});

// Forward kinematics of the whole tree: pose of every link (indexed like Model::links) in
// the frame of the root link placed at X_WRoot. q has Model::nq() entries (mimic joints follow
// their leader). Throws kInvalidArgument on a wrong size or a non-finite entry.
std::vector<Pose> linkPoses(const Model& model, const Eigen::VectorXd& q,
                            const Pose& X_WRoot = Pose::Identity());

// Local transform of a joint at position qj: X_ParentChild = X_ParentJoint * motion(qj).
Pose jointTransform(const Joint& joint, double qj);

}  // namespace fiore
