#include "planner/moveit/moveit_io.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <initializer_list>
#include <set>
#include <sstream>

#include "core/error.hpp"

namespace fiore::planner::moveit {

namespace {

// A YAML node with its path and source, so every check can name where it failed.
class Field {
 public:
  Field(YAML::Node node, std::string path, const std::string* source)
      : node_(std::move(node)), path_(std::move(path)), source_(source) {}

  [[noreturn]] void fail(const std::string& reason,
                         ErrorCode code = ErrorCode::kInvalidArgument) const {
    throw Error(code, *source_, path_.empty() ? "(document)" : path_, reason);
  }
  const std::string& path() const { return path_; }
  bool isNull() const { return !node_.IsDefined() || node_.IsNull(); }

  Field child(const std::string& key) const {
    return Field(node_[key], path_.empty() ? key : path_ + "." + key, source_);
  }
  Field at(std::size_t i) const {
    return Field(node_[i], path_ + "[" + std::to_string(i) + "]", source_);
  }
  bool has(const std::string& key) const {
    const YAML::Node n = node_[key];
    return n.IsDefined() && !n.IsNull();
  }

  // A mapping whose keys are all in `known` (MoveIt's field names); anything else is a typo
  // or a feature we would silently drop.
  void requireMap(std::initializer_list<const char*> known) const {
    if (!node_.IsMap()) fail("must be a mapping");
    for (const auto& kv : node_) {
      const std::string key = kv.first.as<std::string>();
      bool ok = false;
      for (const char* k : known)
        ok = ok || key == k;
      if (!ok) {
        std::string list;
        for (const char* k : known)
          list += std::string(list.empty() ? "" : ", ") + k;
        Field(kv.second, path_.empty() ? key : path_ + "." + key, source_)
            .fail("unknown field (expected one of: " + list + ")");
      }
    }
  }
  Field required(const std::string& key) const {
    if (!has(key)) child(key).fail("missing field");
    return child(key);
  }
  // A sequence (an absent / null field is an empty one, as in ROS messages).
  std::size_t seqSize() const {
    if (isNull()) return 0;
    if (!node_.IsSequence()) fail("must be a list");
    return node_.size();
  }

  double number() const {
    if (isNull() || !node_.IsScalar()) fail("must be a finite number");
    double v = 0;
    try {
      v = node_.as<double>();
    } catch (const YAML::Exception&) {
      fail("must be a finite number");
    }
    if (!std::isfinite(v)) fail("must be a finite number");
    return v;
  }
  int integer() const {
    const double v = number();
    if (v != std::floor(v) || std::abs(v) > 1e9) fail("must be an integer");
    return static_cast<int>(v);
  }
  bool boolean() const {
    if (isNull() || !node_.IsScalar()) fail("must be true or false");
    try {
      return node_.as<bool>();
    } catch (const YAML::Exception&) {
      fail("must be true or false");
    }
  }
  std::string string() const {
    if (node_.IsNull()) return "";  // "name: " (empty) is how ROS writes an empty string
    if (!node_.IsDefined() || !node_.IsScalar()) fail("must be a string");
    return node_.as<std::string>();
  }
  std::vector<double> numbers() const {
    std::vector<double> v(seqSize());
    for (std::size_t i = 0; i < v.size(); ++i)
      v[i] = at(i).number();
    return v;
  }
  std::vector<std::string> strings() const {
    std::vector<std::string> v(seqSize());
    for (std::size_t i = 0; i < v.size(); ++i)
      v[i] = at(i).string();
    return v;
  }

  // A fixed-size vector either as a list [x, y, z] or as a mapping {x: .., y: ..}.
  std::vector<double> components(std::initializer_list<const char*> names) const {
    std::vector<double> v;
    if (node_.IsSequence()) {
      if (node_.size() != names.size()) {
        fail("must have " + std::to_string(names.size()) + " numbers, has " +
             std::to_string(node_.size()));
      }
      v = numbers();
    } else if (node_.IsMap()) {
      requireMap(names);
      for (const char* n : names)
        v.push_back(required(n).number());
    } else {
      fail("must be a list of " + std::to_string(names.size()) + " numbers");
    }
    return v;
  }
  Vec3 vec3() const {
    const auto v = components({"x", "y", "z"});
    return Vec3(v[0], v[1], v[2]);
  }
  Eigen::Quaterniond quaternion() const {
    const auto v = components({"x", "y", "z", "w"});
    Eigen::Quaterniond q(v[3], v[0], v[1], v[2]);
    const double n = q.norm();
    if (!(n > 1e-9)) fail("quaternion has zero norm");
    q.coeffs() /= n;
    return q;
  }

 private:
  YAML::Node node_;
  std::string path_;
  const std::string* source_;
};

Pose makePose(const Vec3& p, const Eigen::Quaterniond& q) {
  Pose X = Pose::Identity();
  X.linear() = q.toRotationMatrix();
  X.translation() = p;
  return X;
}

// geometry_msgs/Pose: position + orientation (both optional, as in ROS defaults).
Pose parsePose(const Field& f) {
  f.requireMap({"position", "orientation"});
  Vec3 p = Vec3::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  if (f.has("position")) p = f.child("position").vec3();
  if (f.has("orientation")) q = f.child("orientation").quaternion();
  return makePose(p, q);
}

// geometry_msgs/Transform: translation + rotation.
Pose parseTransform(const Field& f) {
  f.requireMap({"translation", "rotation"});
  Vec3 p = Vec3::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  if (f.has("translation")) p = f.child("translation").vec3();
  if (f.has("rotation")) q = f.child("rotation").quaternion();
  return makePose(p, q);
}

std::string parseHeaderFrame(const Field& f) {
  if (f.isNull()) return "";
  f.requireMap({"frame_id", "stamp", "seq"});
  return f.has("frame_id") ? f.child("frame_id").string() : "";
}

void requireEmpty(const Field& f, const std::string& what) {
  if (f.seqSize() != 0) f.fail(what + " are not supported", ErrorCode::kUnsupported);
}

RobotStateMsg parseRobotState(const Field& f) {
  RobotStateMsg s;
  s.path = f.path();
  f.requireMap({"joint_state", "multi_dof_joint_state", "attached_collision_objects", "is_diff"});
  if (f.has("joint_state")) {
    const Field js = f.child("joint_state");
    js.requireMap({"header", "name", "position", "velocity", "effort"});
    s.joint_state.name = js.child("name").strings();
    s.joint_state.position = js.child("position").numbers();
    if (s.joint_state.position.size() != s.joint_state.name.size()) {
      js.child("position")
          .fail("has " + std::to_string(s.joint_state.position.size()) + " entries but name has " +
                std::to_string(s.joint_state.name.size()));
    }
    std::set<std::string> seen;
    for (std::size_t i = 0; i < s.joint_state.name.size(); ++i) {
      if (!seen.insert(s.joint_state.name[i]).second)
        js.child("name").at(i).fail("joint '" + s.joint_state.name[i] + "' listed twice");
    }
  }
  if (f.has("multi_dof_joint_state")) {
    const Field md = f.child("multi_dof_joint_state");
    md.requireMap({"header", "joint_names", "transforms", "twist", "wrench"});
    const auto names = md.child("joint_names").strings();
    const Field tf = md.child("transforms");
    const std::size_t n = tf.seqSize();
    if (n != names.size()) {
      tf.fail("has " + std::to_string(n) + " entries but joint_names has " +
              std::to_string(names.size()));
    }
    // fiore models one floating root placement (MoveIt's virtual joint).
    if (n > 1) tf.fail("more than one multi-DOF joint is not supported", ErrorCode::kUnsupported);
    if (n == 1) s.X_WorldRoot = parseTransform(tf.at(0));
  }
  if (f.has("attached_collision_objects"))
    requireEmpty(f.child("attached_collision_objects"), "attached collision objects");
  return s;
}

SolidPrimitiveMsg parsePrimitive(const Field& f) {
  f.requireMap({"type", "dimensions"});
  SolidPrimitiveMsg p;
  const Field t = f.required("type");
  std::string type = t.string();
  for (auto& c : type)
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  // shape_msgs/SolidPrimitive: BOX=1, SPHERE=2, CYLINDER=3, CONE=4 (numbers or names).
  std::size_t expected = 0;
  if (type == "box" || type == "1") {
    p.type = PrimitiveType::kBox;
    expected = 3;
  } else if (type == "sphere" || type == "2") {
    p.type = PrimitiveType::kSphere;
    expected = 1;
  } else if (type == "cylinder" || type == "3") {
    p.type = PrimitiveType::kCylinder;
    expected = 2;
  } else if (type == "cone" || type == "4") {
    t.fail("cone primitives are not supported", ErrorCode::kUnsupported);
  } else {
    t.fail("unknown primitive type '" + t.string() + "' (expected box, sphere or cylinder)");
  }
  const Field d = f.required("dimensions");
  p.dimensions = d.numbers();
  if (p.dimensions.size() != expected) {
    d.fail("must have " + std::to_string(expected) + " numbers for a " + type + ", has " +
           std::to_string(p.dimensions.size()));
  }
  for (std::size_t i = 0; i < expected; ++i) {
    if (!(p.dimensions[i] > 0)) d.at(i).fail("must be positive");
  }
  return p;
}

CollisionObjectMsg parseCollisionObject(const Field& f) {
  f.requireMap({"header", "id", "pose", "type", "primitives", "primitive_poses", "meshes",
                "mesh_poses", "planes", "plane_poses", "subframe_names", "subframe_poses",
                "operation"});
  CollisionObjectMsg o;
  o.path = f.path();
  o.id = f.required("id").string();
  if (o.id.empty()) f.child("id").fail("must not be empty");
  o.frame_id = parseHeaderFrame(f.child("header"));
  if (f.has("pose")) o.pose = parsePose(f.child("pose"));
  if (f.has("operation")) {
    // moveit_msgs/CollisionObject: ADD = 0. A scene file describes objects, not edits.
    const std::string op = f.child("operation").string();
    if (op != "0" && op != "ADD" && op != "add")
      f.child("operation").fail("only ADD (0) is supported", ErrorCode::kUnsupported);
  }
  const Field prims = f.child("primitives");
  const Field poses = f.child("primitive_poses");
  const std::size_t n = prims.seqSize();
  if (poses.seqSize() != n) {
    poses.fail("has " + std::to_string(poses.seqSize()) + " entries but primitives has " +
               std::to_string(n));
  }
  for (std::size_t i = 0; i < n; ++i) {
    o.primitives.push_back(parsePrimitive(prims.at(i)));
    o.primitive_poses.push_back(parsePose(poses.at(i)));
  }
  requireEmpty(f.child("meshes"), "mesh shapes");
  requireEmpty(f.child("planes"), "plane shapes");
  if (n == 0) f.fail("object has no primitives");
  return o;
}

AllowedCollisionMatrixMsg parseAcm(const Field& f) {
  f.requireMap({"entry_names", "entry_values", "default_entry_names", "default_entry_values"});
  AllowedCollisionMatrixMsg m;
  m.entry_names = f.child("entry_names").strings();
  const Field values = f.child("entry_values");
  const std::size_t n = m.entry_names.size();
  if (values.seqSize() != n) {
    values.fail("has " + std::to_string(values.seqSize()) + " rows but entry_names has " +
                std::to_string(n));
  }
  for (std::size_t i = 0; i < n; ++i) {
    Field row = values.at(i);
    // ROS writes the AllowedCollisionEntry as {enabled: [...]} or (MBM) as a bare list.
    if (row.has("enabled")) {
      row.requireMap({"enabled"});
      row = row.child("enabled");
    }
    if (row.seqSize() != n) {
      row.fail("has " + std::to_string(row.seqSize()) + " entries, expected " + std::to_string(n));
    }
    std::vector<bool> r(n);
    for (std::size_t j = 0; j < n; ++j)
      r[j] = row.at(j).boolean();
    m.entry_values.push_back(std::move(r));
  }
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < i; ++j) {
      if (m.entry_values[i][j] != m.entry_values[j][i])
        values.at(i).at(j).fail("matrix is not symmetric");
    }
  }
  m.default_entry_names = f.child("default_entry_names").strings();
  const Field dv = f.child("default_entry_values");
  if (dv.seqSize() != m.default_entry_names.size())
    dv.fail("must have one value per default_entry_names entry");
  for (std::size_t i = 0; i < m.default_entry_names.size(); ++i)
    m.default_entry_values.push_back(dv.at(i).boolean());
  return m;
}

YAML::Node parseText(const std::string& text, const std::string& source) {
  try {
    YAML::Node root = YAML::Load(text);
    if (!root.IsMap()) throw Error(ErrorCode::kParseError, source, "", "document is not a mapping");
    return root;
  } catch (const YAML::ParserException& e) {
    throw Error(ErrorCode::kParseError, source, "line " + std::to_string(e.mark.line + 1), e.msg);
  }
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(ErrorCode::kFileNotFound, path, "", "cannot open file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

PlanningSceneMsg parsePlanningScene(const std::string& text, const std::string& source) {
  PlanningSceneMsg s;
  s.source = source;
  const Field root(parseText(text, source), "", &s.source);
  try {
    root.requireMap({"name", "robot_model_name", "robot_state", "fixed_frame_transforms",
                     "allowed_collision_matrix", "link_padding", "link_scale", "object_colors",
                     "world", "is_diff"});
    if (root.has("name")) s.name = root.child("name").string();
    if (root.has("robot_model_name")) s.robot_model_name = root.child("robot_model_name").string();
    if (root.has("is_diff") && root.child("is_diff").boolean())
      root.child("is_diff").fail("diff scenes are not supported", ErrorCode::kUnsupported);
    if (root.has("robot_state")) s.robot_state = parseRobotState(root.child("robot_state"));
    const Field ff = root.child("fixed_frame_transforms");
    for (std::size_t i = 0; i < ff.seqSize(); ++i) {
      const Field t = ff.at(i);
      t.requireMap({"header", "child_frame_id", "transform"});
      // The parent must be the planning frame; we have no other frame to chain from.
      const std::string parent = parseHeaderFrame(t.child("header"));
      FixedFrameMsg m;
      m.child_frame_id = t.required("child_frame_id").string();
      if (t.has("transform")) m.X_WorldFrame = parseTransform(t.child("transform"));
      if (!parent.empty() && parent != m.child_frame_id && parent != "world")
        t.child("header").fail("fixed frames must be given in the planning frame",
                               ErrorCode::kUnsupported);
      s.fixed_frame_transforms.push_back(m);
    }
    if (root.has("allowed_collision_matrix"))
      s.allowed_collision_matrix = parseAcm(root.child("allowed_collision_matrix"));
    for (const char* k : {"link_padding", "link_scale"}) {
      const Field lp = root.child(k);
      for (std::size_t i = 0; i < lp.seqSize(); ++i) {
        const Field e = lp.at(i);
        e.requireMap({"link_name", "padding", "scale"});
        const bool isPad = std::string(k) == "link_padding";
        const Field v = e.child(isPad ? "padding" : "scale");
        if (!v.isNull() && v.number() != (isPad ? 0.0 : 1.0))
          v.fail("link padding / scaling is not supported", ErrorCode::kUnsupported);
      }
    }
    if (root.has("world")) {
      const Field w = root.child("world");
      w.requireMap({"collision_objects", "octomap"});
      if (w.has("octomap")) {
        const Field om = w.child("octomap");
        if (om.has("octomap") && om.child("octomap").has("data") &&
            om.child("octomap").child("data").seqSize() > 0)
          om.fail("octomaps are not supported", ErrorCode::kUnsupported);
      }
      const Field objs = w.child("collision_objects");
      std::set<std::string> ids;
      for (std::size_t i = 0; i < objs.seqSize(); ++i) {
        s.collision_objects.push_back(parseCollisionObject(objs.at(i)));
        if (!ids.insert(s.collision_objects.back().id).second) {
          objs.at(i).child("id").fail("object '" + s.collision_objects.back().id + "' twice",
                                      ErrorCode::kDuplicateName);
        }
      }
    }
  } catch (const YAML::Exception& e) {
    // Conversions are guarded above; anything else from yaml-cpp is a malformed document.
    throw Error(ErrorCode::kParseError, source, "", e.what());
  }
  return s;
}

MotionPlanRequestMsg parseMotionPlanRequest(const std::string& text, const std::string& source) {
  MotionPlanRequestMsg r;
  r.source = source;
  const Field root(parseText(text, source), "", &r.source);
  try {
    root.requireMap({"workspace_parameters", "start_state", "goal_constraints", "path_constraints",
                     "trajectory_constraints", "reference_trajectories", "pipeline_id",
                     "planner_id", "group_name", "num_planning_attempts", "allowed_planning_time",
                     "max_velocity_scaling_factor", "max_acceleration_scaling_factor",
                     "cartesian_speed_limited_link", "max_cartesian_speed"});
    if (root.has("start_state")) r.start_state = parseRobotState(root.child("start_state"));
    r.group_name = root.required("group_name").string();
    if (r.group_name.empty()) root.child("group_name").fail("must not be empty");
    if (root.has("planner_id")) r.planner_id = root.child("planner_id").string();
    if (root.has("pipeline_id")) r.pipeline_id = root.child("pipeline_id").string();
    if (root.has("num_planning_attempts")) {
      r.num_planning_attempts = root.child("num_planning_attempts").integer();
      if (r.num_planning_attempts <= 0) r.num_planning_attempts = 1;  // MoveIt's rule
    }
    if (root.has("allowed_planning_time")) {
      r.allowed_planning_time = root.child("allowed_planning_time").number();
      if (r.allowed_planning_time <= 0) r.allowed_planning_time = 5.0;
    }
    for (const char* k : {"max_velocity_scaling_factor", "max_acceleration_scaling_factor"}) {
      if (!root.has(k)) continue;
      double v = root.child(k).number();
      if (v < 0 || v > 1) root.child(k).fail("must be in [0, 1] (0 = default 1.0)");
      if (v == 0) v = 1.0;
      (std::string(k) == "max_velocity_scaling_factor" ? r.max_velocity_scaling_factor
                                                       : r.max_acceleration_scaling_factor) = v;
    }
    const Field goals = root.required("goal_constraints");
    if (goals.seqSize() == 0) goals.fail("must hold at least one goal");
    for (std::size_t i = 0; i < goals.seqSize(); ++i) {
      const Field g = goals.at(i);
      g.requireMap({"name", "joint_constraints", "position_constraints", "orientation_constraints",
                    "visibility_constraints"});
      requireEmpty(g.child("position_constraints"), "position constraints");
      requireEmpty(g.child("orientation_constraints"), "orientation constraints");
      requireEmpty(g.child("visibility_constraints"), "visibility constraints");
      ConstraintsMsg c;
      if (g.has("name")) c.name = g.child("name").string();
      const Field jc = g.required("joint_constraints");
      if (jc.seqSize() == 0) jc.fail("must hold at least one joint constraint");
      std::set<std::string> seen;
      for (std::size_t k = 0; k < jc.seqSize(); ++k) {
        const Field e = jc.at(k);
        e.requireMap({"joint_name", "position", "tolerance_above", "tolerance_below", "weight"});
        JointConstraintMsg m;
        m.joint_name = e.required("joint_name").string();
        m.position = e.required("position").number();
        if (e.has("tolerance_above")) m.tolerance_above = e.child("tolerance_above").number();
        if (e.has("tolerance_below")) m.tolerance_below = e.child("tolerance_below").number();
        if (e.has("weight")) m.weight = e.child("weight").number();
        if (m.tolerance_above < 0) e.child("tolerance_above").fail("must not be negative");
        if (m.tolerance_below < 0) e.child("tolerance_below").fail("must not be negative");
        if (!seen.insert(m.joint_name).second)
          e.child("joint_name").fail("joint '" + m.joint_name + "' constrained twice");
        c.joint_constraints.push_back(m);
      }
      r.goal_constraints.push_back(std::move(c));
    }
    for (const char* k : {"path_constraints", "trajectory_constraints"}) {
      if (!root.has(k)) continue;
      const Field pc = root.child(k);
      if (!pc.isNull() && pc.seqSize() == 0) {
        // A Constraints / TrajectoryConstraints mapping: every list in it must be empty.
        pc.requireMap({"name", "joint_constraints", "position_constraints",
                       "orientation_constraints", "visibility_constraints", "constraints"});
        for (const char* l : {"joint_constraints", "position_constraints",
                              "orientation_constraints", "visibility_constraints", "constraints"})
          requireEmpty(pc.child(l), std::string(k) == "path_constraints"
                                        ? "path constraints"
                                        : "trajectory constraints");
      }
    }
    requireEmpty(root.child("reference_trajectories"), "reference trajectories");
  } catch (const YAML::Exception& e) {
    throw Error(ErrorCode::kParseError, source, "", e.what());
  }
  return r;
}

PlanningSceneMsg loadPlanningSceneFile(const std::string& path) {
  return parsePlanningScene(readFile(path), path);
}

MotionPlanRequestMsg loadMotionPlanRequestFile(const std::string& path) {
  return parseMotionPlanRequest(readFile(path), path);
}

// ------------------------------------------------------------------------------ conversion

std::vector<SceneObject> toSceneObjects(const PlanningSceneMsg& scene, const Model& robot) {
  std::vector<SceneObject> out;
  const std::string rootLink = robot.links.at(robot.rootLink).name;
  for (const CollisionObjectMsg& o : scene.collision_objects) {
    Pose X_MapFrame = Pose::Identity();
    if (!o.frame_id.empty() && o.frame_id != "world" && o.frame_id != "/world" &&
        o.frame_id != rootLink) {
      bool found = false;
      for (const FixedFrameMsg& f : scene.fixed_frame_transforms) {
        if (f.child_frame_id == o.frame_id) {
          X_MapFrame = f.X_WorldFrame;
          found = true;
        }
      }
      if (!found) {
        throw Error(ErrorCode::kUnsupported, scene.source, o.path + ".header.frame_id",
                    "frame '" + o.frame_id +
                        "' is not the planning frame, the robot root or a fixed frame");
      }
    } else if (o.frame_id == rootLink && scene.robot_state && scene.robot_state->X_WorldRoot) {
      X_MapFrame = *scene.robot_state->X_WorldRoot;
    }
    SceneObject so;
    so.name = o.id;
    so.X_MapObject = X_MapFrame * o.pose;
    for (std::size_t i = 0; i < o.primitives.size(); ++i) {
      const SolidPrimitiveMsg& p = o.primitives[i];
      Geometry g;
      g.name = o.id + "#" + std::to_string(i);
      g.X_LinkGeom = o.primitive_poses[i];
      switch (p.type) {
        case PrimitiveType::kBox:
          g.shape.type = ShapeType::kBox;
          g.shape.size = Vec3(p.dimensions[0], p.dimensions[1], p.dimensions[2]);
          break;
        case PrimitiveType::kSphere:
          g.shape.type = ShapeType::kSphere;
          g.shape.radius = p.dimensions[0];
          break;
        case PrimitiveType::kCylinder:  // MoveIt: [height, radius], axis z, centred
          g.shape.type = ShapeType::kCylinder;
          g.shape.length = p.dimensions[0];
          g.shape.radius = p.dimensions[1];
          break;
      }
      so.geometries.push_back(std::move(g));
    }
    out.push_back(std::move(so));
  }
  return out;
}

AllowedCollisions toAllowedCollisions(const PlanningSceneMsg& scene) {
  AllowedCollisions a;
  const auto& m = scene.allowed_collision_matrix;
  for (std::size_t i = 0; i < m.entry_names.size(); ++i) {
    for (std::size_t j = i + 1; j < m.entry_names.size(); ++j) {
      if (m.entry_values[i][j]) a.allow(m.entry_names[i], m.entry_names[j]);
    }
  }
  for (std::size_t i = 0; i < m.default_entry_names.size(); ++i) {
    if (m.default_entry_values[i]) a.allow(m.default_entry_names[i], "*");
  }
  return a;
}

RobotState applyRobotState(const RobotStateMsg& msg, const CollisionScene& scene, RobotState base,
                           const std::string& source) {
  const Model& M = scene.robot();
  for (std::size_t i = 0; i < msg.joint_state.name.size(); ++i) {
    const std::string& name = msg.joint_state.name[i];
    const std::string field = msg.path + ".joint_state.name[" + std::to_string(i) + "]";
    const auto j = M.findJoint(name);
    if (!j) {
      throw Error(ErrorCode::kUnknownJoint, source, field,
                  "robot '" + M.name + "' has no joint '" + name + "'");
    }
    const Joint& joint = M.joints[*j];
    if (joint.qIndex < 0) continue;  // fixed or mimic: nothing to set
    base.q[joint.qIndex] = msg.joint_state.position[i];
  }
  if (msg.X_WorldRoot) base.X_MapBase = *msg.X_WorldRoot;
  return base;
}

MotionPlanRequest toPlanRequest(const MotionPlanRequestMsg& r, const CollisionScene& scene,
                                const PlanningSceneMsg* ps, const RequestConversionOptions& opt) {
  const Model& M = scene.robot();
  const Srdf& srdf = scene.srdf();
  if (!srdf.findGroup(r.group_name)) {
    std::string groups;
    for (const auto& g : srdf.groups)
      groups += (groups.empty() ? "" : ", ") + g.name;
    throw Error(
        ErrorCode::kUnknownGroup, r.source, "group_name",
        "robot '" + M.name + "' has no SRDF group '" + r.group_name + "' (" +
            (groups.empty() ? std::string("its SRDF defines no groups") : "groups: " + groups) +
            ")");
  }
  const std::vector<int> groupJoints = groupJointIndices(M, srdf, r.group_name);

  MotionPlanRequest out;
  out.group_name = r.group_name;
  out.start_state = scene.defaultState();
  if (ps && ps->robot_state)
    out.start_state = applyRobotState(*ps->robot_state, scene, out.start_state, ps->source);
  if (r.start_state)
    out.start_state = applyRobotState(*r.start_state, scene, out.start_state, r.source);

  if (r.goal_constraints.size() > 1) {
    throw Error(ErrorCode::kUnsupported, r.source, "goal_constraints",
                "only one goal is supported, got " + std::to_string(r.goal_constraints.size()));
  }
  const ConstraintsMsg& goal = r.goal_constraints.front();
  out.goal.kind = PlanGoal::Kind::kJoints;
  for (std::size_t k = 0; k < goal.joint_constraints.size(); ++k) {
    const JointConstraintMsg& c = goal.joint_constraints[k];
    const std::string field = "goal_constraints[0].joint_constraints[" + std::to_string(k) + "]";
    const auto j = M.findJoint(c.joint_name);
    if (!j) {
      throw Error(ErrorCode::kUnknownJoint, r.source, field + ".joint_name",
                  "robot '" + M.name + "' has no joint '" + c.joint_name + "'");
    }
    bool inGroup = false;
    for (int gj : groupJoints)
      inGroup = inGroup || gj == *j;
    if (!inGroup) {
      throw Error(ErrorCode::kUnknownJoint, r.source, field + ".joint_name",
                  "joint '" + c.joint_name + "' is not in group '" + r.group_name + "'");
    }
    const JointLimits& lim = M.joints[*j].limits;
    if (lim.hasPosition && (c.position < lim.lower - 1e-9 || c.position > lim.upper + 1e-9)) {
      throw Error(ErrorCode::kInvalidArgument, r.source, field + ".position",
                  "outside the joint limits [" + std::to_string(lim.lower) + ", " +
                      std::to_string(lim.upper) + "]");
    }
    out.goal.joints[c.joint_name] = c.position;
  }
  for (int gj : groupJoints) {
    if (!out.goal.joints.count(M.joints[gj].name)) {
      throw Error(ErrorCode::kInvalidArgument, r.source, "goal_constraints[0].joint_constraints",
                  "no constraint for group joint '" + M.joints[gj].name + "'");
    }
  }
  out.planner_id = opt.planner_id.value_or(r.planner_id);
  out.allowed_planning_time = opt.allowed_planning_time.value_or(r.allowed_planning_time);
  out.num_planning_attempts = opt.num_planning_attempts.value_or(r.num_planning_attempts);
  out.max_velocity_scaling_factor = r.max_velocity_scaling_factor;
  out.max_acceleration_scaling_factor = r.max_acceleration_scaling_factor;
  if (ps) out.allowed = toAllowedCollisions(*ps);
  return out;
}

RobotDescription loadRobotDescription(const std::string& urdfPath, const std::string& srdfPath) {
  auto model = std::make_shared<Model>(loadUrdfFile(urdfPath));
  RobotDescription d;
  d.srdf = loadSrdfFile(srdfPath, model.get());
  d.model = std::move(model);
  return d;
}

ScenePtr makeCollisionScene(const RobotDescription& robot, const PlanningSceneMsg& scene) {
  return CollisionScene::create(robot.model, robot.srdf, toSceneObjects(scene, *robot.model));
}

}  // namespace fiore::planner::moveit
