#pragma once
// Collision scene: the robot and the greenhouse, built from the same core Models as the twin.
//
// Pinocchio-style split: a CollisionScene is immutable once built and is shared by every worker
// (std::shared_ptr<const CollisionScene>); updates (objects added / moved / removed) return a
// new scene and leave the old one valid for queries still running on it. Backends compile a
// scene into a CollisionChecker (checker.hpp); each worker queries through its own workspace.
//
// Names: a robot link is named by its URDF link name ("arm_link_4"); an environment object is
// named "<model>/<link>" (e.g. "b0_p03/b0_p03_f1"), one object per link with collision geometry.
// Frames: every pose is in `map` unless the name says otherwise (X_MapObject, X_MapBase).

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/model.hpp"
#include "core/srdf.hpp"

namespace fiore::worlds {
struct LoadedWorld;
}

namespace fiore::planner {

// The full robot configuration: where the base stands and every movable joint of the Model.
struct RobotState {
  Pose X_MapBase = Pose::Identity();
  Eigen::VectorXd q;  // Model::nq() entries, in Model q order
};

// A rigid environment object (one link of a world model) with its collision geometry.
struct SceneObject {
  std::string name;                  // unique in the scene
  std::vector<Geometry> geometries;  // poses in the object frame (Geometry::X_LinkGeom)
  Pose X_MapObject = Pose::Identity();
};

// A robot link that carries collision geometry.
struct RobotCollisionLink {
  std::string name;
  int link = -1;  // index into Model::links
  std::vector<Geometry> geometries;
};

// Flat, allocation-free forward kinematics of a Model (compiled once; MuJoCo style).
class RobotKinematics {
 public:
  RobotKinematics() = default;
  explicit RobotKinematics(const Model& model);
  int nq() const { return nq_; }
  int numLinks() const { return numLinks_; }
  // X_MapLink for every link (indexed like Model::links). out must hold numLinks() poses.
  // Preconditions (not checked here, see CollisionScene::validate): q.size() == nq().
  void linkPoses(const RobotState& state, Pose* out) const;

 private:
  struct Step {
    int parentLink, childLink, type, qIndex, mimicOf;  // mimicOf: qIndex of the leader or -1
    double mimicMul, mimicOff;
    Pose X_ParentJoint;
    Vec3 axis;
  };
  std::vector<Step> steps_;
  int nq_ = 0, numLinks_ = 0, root_ = 0;
};

// Names of pairs allowed to touch, MoveIt's AllowedCollisionMatrix reduced to what we need.
// A name is a robot link or a scene object name; "*" on one side matches everything.
class AllowedCollisions {
 public:
  void allow(const std::string& a, const std::string& b);
  // Every link and object whose name starts with prefix (e.g. a whole plant "b0_p03/").
  void allowPrefix(const std::string& robotLink, const std::string& objectPrefix);
  const std::vector<std::pair<std::string, std::string>>& entries() const { return entries_; }
  const std::vector<std::pair<std::string, std::string>>& prefixEntries() const {
    return prefixes_;
  }

 private:
  std::vector<std::pair<std::string, std::string>> entries_, prefixes_;
};

class CollisionScene;

// An AllowedCollisions resolved against one scene version: dense flags, no strings, so the
// checkers test it in their hot loops. Compile once per request; immutable and shareable.
class AllowedMatrix {
 public:
  AllowedMatrix() = default;
  AllowedMatrix(const CollisionScene& scene, const AllowedCollisions& allowed);
  bool robotObject(int robotLink, int object) const {
    return !env_.empty() && env_[static_cast<std::size_t>(robotLink) * numObjects_ + object];
  }
  bool robotRobot(int a, int b) const {
    return !self_.empty() && self_[static_cast<std::size_t>(a) * numLinks_ + b];
  }
  bool empty() const { return !any_; }
  // Unique per constructed matrix (copies share it; the content never changes): lets a
  // workspace cache results computed under one matrix. 0 for a default-constructed one.
  std::uint64_t id() const { return id_; }

 private:
  std::vector<std::uint8_t> env_, self_;
  std::uint64_t id_ = 0;
  int numObjects_ = 0, numLinks_ = 0;
  bool any_ = false;
};

class CollisionScene {
 public:
  // Robot links with collision geometry become RobotCollisionLinks; SRDF disabled pairs and
  // pairs of links on one rigid body are never checked. Throws fiore::Error: kDuplicateName
  // (two objects with one name), kUnknownLink (a disabled pair naming a missing link),
  // kInvalidArgument (non-finite pose).
  static std::shared_ptr<const CollisionScene> create(std::shared_ptr<const Model> robot,
                                                      const Srdf& srdf,
                                                      std::vector<SceneObject> objects);
  // Every link with collision geometry of every world model, at its map pose (joints at 0).
  static std::vector<SceneObject> objectsFromWorld(const worlds::LoadedWorld& world);

  // Updates return a new scene (the old one stays valid). Throws kDuplicateName /
  // kInvalidArgument (unknown name for move/remove).
  std::shared_ptr<const CollisionScene> withObject(SceneObject object) const;
  std::shared_ptr<const CollisionScene> withObjectPose(const std::string& name,
                                                       const Pose& X_MapObject) const;
  std::shared_ptr<const CollisionScene> withoutObject(const std::string& name) const;

  const Model& robot() const { return *robot_; }
  std::shared_ptr<const Model> robotPtr() const { return robot_; }
  const Srdf& srdf() const { return srdf_; }
  const RobotKinematics& kinematics() const { return kin_; }
  const std::vector<RobotCollisionLink>& robotLinks() const { return links_; }
  const std::vector<SceneObject>& objects() const { return objects_; }
  // Robot-link pairs (indices into robotLinks()) that self-collision checks, a < b.
  const std::vector<std::pair<int, int>>& selfPairs() const { return selfPairs_; }
  std::optional<int> findObject(const std::string& name) const;
  std::optional<int> findRobotLink(const std::string& linkName) const;
  // Increases with every update; checkers compiled from an older version are stale.
  std::uint64_t version() const { return version_; }

  // A state with the Model's zero configuration (wrong sizes are a caller bug).
  RobotState defaultState() const;
  // Throws kInvalidArgument when q has the wrong size or any entry is non-finite.
  void validate(const RobotState& state, const std::string& source) const;

 private:
  CollisionScene() = default;
  void build();
  std::shared_ptr<const Model> robot_;
  Srdf srdf_;
  RobotKinematics kin_;
  std::vector<RobotCollisionLink> links_;
  std::vector<SceneObject> objects_;
  std::vector<std::pair<int, int>> selfPairs_;
  std::uint64_t version_ = 0;
};

using ScenePtr = std::shared_ptr<const CollisionScene>;

// Wheels stand on the floor: allow the child links of the SRDF group `group` (its joints'
// links, e.g. the wheels) to touch `groundObject`. Missing group or object: no entries.
AllowedCollisions groundContacts(const CollisionScene& scene,
                                 const std::string& groundObject = "greenhouse/floor",
                                 const std::string& group = "base");

}  // namespace fiore::planner
