#include "planner/collision/scene.hpp"

#include <algorithm>
#include <atomic>
#include <map>
#include <set>

#include "core/error.hpp"
#include "worlds/world.hpp"

namespace fiore::planner {

namespace {
std::atomic<std::uint64_t> g_nextVersion{1};
std::atomic<std::uint64_t> g_nextAllowedId{1};

bool matches(const std::string& pattern, const std::string& name) {
  return pattern == "*" || pattern == name;
}
}  // namespace

// ---------------------------------------------------------------------------- kinematics

RobotKinematics::RobotKinematics(const Model& model) {
  nq_ = model.nq();
  numLinks_ = static_cast<int>(model.links.size());
  root_ = model.rootLink;
  for (int j : model.topologicalJoints()) {
    const Joint& jt = model.joints[j];
    Step s;
    s.parentLink = jt.parentLink;
    s.childLink = jt.childLink;
    s.type = static_cast<int>(jt.type);
    s.qIndex = jt.qIndex;
    s.mimicOf = -1;
    s.mimicMul = jt.mimicMultiplier;
    s.mimicOff = jt.mimicOffset;
    if (jt.qIndex < 0 && jt.mimicJoint) {
      if (auto leader = model.findJoint(*jt.mimicJoint)) s.mimicOf = model.joints[*leader].qIndex;
    }
    s.X_ParentJoint = jt.X_ParentJoint;
    s.axis = jt.axis;
    steps_.push_back(s);
  }
}

void RobotKinematics::linkPoses(const RobotState& state, Pose* out) const {
  out[root_] = state.X_MapBase;
  for (const Step& s : steps_) {
    double v = 0.0;
    if (s.qIndex >= 0) {
      v = state.q[s.qIndex];
    } else if (s.mimicOf >= 0) {
      v = s.mimicMul * state.q[s.mimicOf] + s.mimicOff;
    }
    Pose& X = out[s.childLink];
    X = out[s.parentLink] * s.X_ParentJoint;
    switch (static_cast<JointType>(s.type)) {
      case JointType::kRevolute:
      case JointType::kContinuous:
        X.linear() = X.linear() * Eigen::AngleAxisd(v, s.axis).toRotationMatrix();
        break;
      case JointType::kPrismatic: X.translation() += X.linear() * (s.axis * v); break;
      default: break;  // fixed (floating / planar joints carry no q in core's Model)
    }
  }
}

// ---------------------------------------------------------------------------- allowed

void AllowedCollisions::allow(const std::string& a, const std::string& b) {
  entries_.emplace_back(a, b);
}

void AllowedCollisions::allowPrefix(const std::string& robotLink, const std::string& objectPrefix) {
  prefixes_.emplace_back(robotLink, objectPrefix);
}

AllowedMatrix::AllowedMatrix(const CollisionScene& scene, const AllowedCollisions& allowed)
    : id_(g_nextAllowedId++) {
  numLinks_ = static_cast<int>(scene.robotLinks().size());
  numObjects_ = static_cast<int>(scene.objects().size());
  env_.assign(static_cast<std::size_t>(numLinks_) * numObjects_, 0);
  self_.assign(static_cast<std::size_t>(numLinks_) * numLinks_, 0);
  const auto& links = scene.robotLinks();
  const auto& objects = scene.objects();
  auto mark = [&](const std::string& a, const std::string& b) {
    for (int l = 0; l < numLinks_; ++l) {
      const bool la = matches(a, links[l].name), lb = matches(b, links[l].name);
      if (!la && !lb) continue;
      for (int o = 0; o < numObjects_; ++o) {
        if ((la && matches(b, objects[o].name)) || (lb && matches(a, objects[o].name))) {
          env_[static_cast<std::size_t>(l) * numObjects_ + o] = 1;
          any_ = true;
        }
      }
      for (int m = 0; m < numLinks_; ++m) {
        if ((la && matches(b, links[m].name)) || (lb && matches(a, links[m].name))) {
          self_[static_cast<std::size_t>(l) * numLinks_ + m] = 1;
          self_[static_cast<std::size_t>(m) * numLinks_ + l] = 1;
          any_ = true;
        }
      }
    }
  };
  for (const auto& [a, b] : allowed.entries())
    mark(a, b);
  for (const auto& [link, prefix] : allowed.prefixEntries()) {
    for (int l = 0; l < numLinks_; ++l) {
      if (!matches(link, links[l].name)) continue;
      for (int o = 0; o < numObjects_; ++o) {
        if (objects[o].name.compare(0, prefix.size(), prefix) == 0) {
          env_[static_cast<std::size_t>(l) * numObjects_ + o] = 1;
          any_ = true;
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------- scene

ScenePtr CollisionScene::create(std::shared_ptr<const Model> robot, const Srdf& srdf,
                                std::vector<SceneObject> objects) {
  if (!robot) throw Error(ErrorCode::kInvalidArgument, "collision scene", "robot", "null model");
  std::shared_ptr<CollisionScene> s(new CollisionScene());
  s->robot_ = std::move(robot);
  s->srdf_ = srdf;
  s->objects_ = std::move(objects);
  s->build();
  return s;
}

void CollisionScene::build() {
  version_ = g_nextVersion++;
  kin_ = RobotKinematics(*robot_);
  links_.clear();
  const Model& M = *robot_;
  for (int i = 0; i < static_cast<int>(M.links.size()); ++i) {
    if (M.links[i].collisions.empty()) continue;
    links_.push_back({M.links[i].name, i, M.links[i].collisions});
  }
  std::set<std::string> names;
  for (const auto& o : objects_) {
    if (!names.insert(o.name).second) {
      throw Error(ErrorCode::kDuplicateName, "collision scene", "object '" + o.name + "'",
                  "two objects with one name");
    }
    if (!allFinite(o.X_MapObject)) {
      throw Error(ErrorCode::kInvalidArgument, "collision scene", "object '" + o.name + "'",
                  "non-finite pose");
    }
  }
  // Rigid body of each link: walk up while the parent joint is fixed.
  std::vector<int> body(M.links.size());
  for (int i = 0; i < static_cast<int>(M.links.size()); ++i) {
    int l = i;
    while (M.links[l].parentJoint >= 0 &&
           M.joints[M.links[l].parentJoint].type == JointType::kFixed)
      l = M.joints[M.links[l].parentJoint].parentLink;
    body[i] = l;
  }
  std::set<std::pair<std::string, std::string>> disabled;
  for (const auto& d : srdf_.disabledCollisions) {
    if (!M.findLink(d.link1) || !M.findLink(d.link2)) {
      throw Error(ErrorCode::kUnknownLink, "collision scene",
                  "disable_collisions " + d.link1 + " / " + d.link2, "link not in the robot model");
    }
    disabled.insert({d.link1, d.link2});
    disabled.insert({d.link2, d.link1});
  }
  selfPairs_.clear();
  for (int a = 0; a < static_cast<int>(links_.size()); ++a) {
    for (int b = a + 1; b < static_cast<int>(links_.size()); ++b) {
      if (body[links_[a].link] == body[links_[b].link]) continue;
      if (disabled.count({links_[a].name, links_[b].name})) continue;
      selfPairs_.emplace_back(a, b);
    }
  }
}

std::vector<SceneObject> CollisionScene::objectsFromWorld(const worlds::LoadedWorld& world) {
  std::vector<SceneObject> out;
  for (std::size_t m = 0; m < world.models.size() && m < world.data.models.size(); ++m) {
    const Model& model = world.models[m];
    const auto poses =
        fiore::linkPoses(model, Eigen::VectorXd::Zero(model.nq()), world.data.models[m].X_MapModel);
    for (std::size_t l = 0; l < model.links.size(); ++l) {
      if (model.links[l].collisions.empty()) continue;
      out.push_back({world.data.models[m].name + "/" + model.links[l].name,
                     model.links[l].collisions, poses[l]});
    }
  }
  return out;
}

ScenePtr CollisionScene::withObject(SceneObject object) const {
  std::shared_ptr<CollisionScene> s(new CollisionScene(*this));
  auto it = std::find_if(s->objects_.begin(), s->objects_.end(),
                         [&](const SceneObject& o) { return o.name == object.name; });
  if (it != s->objects_.end()) {
    *it = std::move(object);  // replace: the MoveIt "apply collision object" semantics
  } else {
    s->objects_.push_back(std::move(object));
  }
  s->build();
  return s;
}

ScenePtr CollisionScene::withObjectPose(const std::string& name, const Pose& X_MapObject) const {
  auto i = findObject(name);
  if (!i) {
    throw Error(ErrorCode::kInvalidArgument, "collision scene", "object '" + name + "'",
                "no such object");
  }
  std::shared_ptr<CollisionScene> s(new CollisionScene(*this));
  s->objects_[*i].X_MapObject = X_MapObject;
  s->build();
  return s;
}

ScenePtr CollisionScene::withoutObject(const std::string& name) const {
  auto i = findObject(name);
  if (!i) {
    throw Error(ErrorCode::kInvalidArgument, "collision scene", "object '" + name + "'",
                "no such object");
  }
  std::shared_ptr<CollisionScene> s(new CollisionScene(*this));
  s->objects_.erase(s->objects_.begin() + *i);
  s->build();
  return s;
}

std::optional<int> CollisionScene::findObject(const std::string& name) const {
  for (int i = 0; i < static_cast<int>(objects_.size()); ++i) {
    if (objects_[i].name == name) return i;
  }
  return std::nullopt;
}

std::optional<int> CollisionScene::findRobotLink(const std::string& linkName) const {
  for (int i = 0; i < static_cast<int>(links_.size()); ++i) {
    if (links_[i].name == linkName) return i;
  }
  return std::nullopt;
}

RobotState CollisionScene::defaultState() const {
  RobotState s;
  s.q = Eigen::VectorXd::Zero(robot_->nq());
  return s;
}

void CollisionScene::validate(const RobotState& state, const std::string& source) const {
  if (state.q.size() != robot_->nq()) {
    throw Error(ErrorCode::kInvalidArgument, source, "q",
                "expected " + std::to_string(robot_->nq()) + " joint positions, got " +
                    std::to_string(state.q.size()));
  }
  if (!state.q.allFinite()) throw Error(ErrorCode::kInvalidArgument, source, "q", "non-finite");
  if (!allFinite(state.X_MapBase)) {
    throw Error(ErrorCode::kInvalidArgument, source, "X_MapBase", "non-finite pose");
  }
}

AllowedCollisions groundContacts(const CollisionScene& scene, const std::string& groundObject,
                                 const std::string& group) {
  AllowedCollisions out;
  if (!scene.findObject(groundObject) || !scene.srdf().findGroup(group)) return out;
  for (int j : groupJointIndices(scene.robot(), scene.srdf(), group)) {
    out.allow(scene.robot().links[scene.robot().joints[j].childLink].name, groundObject);
  }
  return out;
}

}  // namespace fiore::planner
