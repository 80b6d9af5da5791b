// Bullet backend: environment objects live in a btCollisionWorld (btDbvtBroadphase) per
// workspace (contactTest is not const); shapes are built once and shared. Robot geometries are
// kept out of the world and tested with contactTest / contactPairTest, which keep no persistent
// manifolds, so a query never sees contacts left over from the previous state.

#include <algorithm>
#include <deque>
#include <map>

#include "core/error.hpp"
#include "planner/collision/checker.hpp"

#include <btBulletCollisionCommon.h>

namespace fiore::planner {

namespace {

// Bullet's default 0.04 m margin rounds box corners visibly; 1 mm keeps shapes near exact.
constexpr btScalar kMargin = 0.001;

btTransform toBt(const Pose& X) {
  const Mat3 R = X.linear();
  const Vec3 p = X.translation();
  return btTransform(
      btMatrix3x3(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)),
      btVector3(p.x(), p.y(), p.z()));
}

struct SharedShapes {
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<std::unique_ptr<btTriangleMesh>> meshes;
  std::map<const TriangleMesh*, btCollisionShape*> meshCache;

  btCollisionShape* make(const Shape& s) {
    btCollisionShape* out = nullptr;
    switch (s.type) {
      case ShapeType::kBox:
        out = new btBoxShape(btVector3(s.size.x() / 2, s.size.y() / 2, s.size.z() / 2));
        break;
      case ShapeType::kCylinder:
        out = new btCylinderShapeZ(btVector3(s.radius, s.radius, s.length / 2));
        break;
      case ShapeType::kSphere: out = new btSphereShape(s.radius); break;
      case ShapeType::kCapsule: out = new btCapsuleShapeZ(s.radius, s.length); break;
      case ShapeType::kMesh: {
        if (!s.mesh) {
          throw Error(ErrorCode::kUnsupported, "bullet checker", "mesh '" + s.meshPath + "'",
                      "mesh not loaded (load models with loadMeshes = true)");
        }
        auto it = meshCache.find(s.mesh.get());
        if (it != meshCache.end()) return it->second;
        auto tm = std::make_unique<btTriangleMesh>();
        for (const auto& t : s.mesh->triangles) {
          const auto& a = s.mesh->vertices[t[0]];
          const auto& b = s.mesh->vertices[t[1]];
          const auto& c = s.mesh->vertices[t[2]];
          tm->addTriangle(btVector3(a.x(), a.y(), a.z()), btVector3(b.x(), b.y(), b.z()),
                          btVector3(c.x(), c.y(), c.z()));
        }
        // Concave meshes are fine here: they never move (TOOLCHAIN.md).
        out = new btBvhTriangleMeshShape(tm.get(), true);
        meshes.push_back(std::move(tm));
        shapes.emplace_back(out);
        meshCache[s.mesh.get()] = out;
        return out;
      }
    }
    if (s.type != ShapeType::kSphere && s.type != ShapeType::kCapsule) out->setMargin(kMargin);
    shapes.emplace_back(out);
    return out;
  }
};

class BulletChecker;

class BulletWorkspace final : public CollisionWorkspace {
 public:
  explicit BulletWorkspace(std::shared_ptr<const BulletChecker> checker);
  ~BulletWorkspace() override;
  bool inCollision(const RobotState& state, const QueryOptions& options) override;
  void collidingPairs(const RobotState& state, std::vector<CollisionPair>& out,
                      const QueryOptions& options) override;
  double minDistance(const RobotState&, const QueryOptions&, CollisionPair*) override {
    throw Error(ErrorCode::kUnsupported, "bullet checker", "minDistance",
                "btCollisionWorld reports contacts only; use the fcl or sphere backend");
  }

 private:
  struct Callback final : btCollisionWorld::ContactResultCallback {
    const QueryOptions* options = nullptr;
    int link = -1;
    bool hit = false;
    int hitObject = -1;
    bool needsCollision(btBroadphaseProxy* proxy) const override {
      const auto* obj = static_cast<const btCollisionObject*>(proxy->m_clientObject);
      const int o = obj->getUserIndex();
      if (o < 0) return false;
      return !(options->allowed && options->allowed->robotObject(link, o));
    }
    btScalar addSingleResult(btManifoldPoint& cp, const btCollisionObjectWrapper* w0, int, int,
                             const btCollisionObjectWrapper* w1, int, int) override {
      if (cp.getDistance() <= 0) {
        hit = true;
        const int o0 = w0->getCollisionObject()->getUserIndex();
        const int o1 = w1->getCollisionObject()->getUserIndex();
        hitObject = o0 >= 0 ? o0 : o1;
      }
      return 0;
    }
  };
  void update(const RobotState& state);
  void run(const RobotState& state, const QueryOptions& options, std::vector<CollisionPair>* out);

  std::shared_ptr<const BulletChecker> keep_;
  const BulletChecker& checker_;
  std::unique_ptr<btDefaultCollisionConfiguration> config_;
  std::unique_ptr<btCollisionDispatcher> dispatcher_;
  std::unique_ptr<btDbvtBroadphase> broadphase_;
  std::unique_ptr<btCollisionWorld> world_;
  std::vector<std::unique_ptr<btCollisionObject>> envObjects_;
  std::vector<std::unique_ptr<btCollisionObject>> robotObjects_;
  std::vector<int> robotObjectLink_;
  std::vector<Pose> robotObjectGeom_;
  std::vector<std::vector<int>> objectsOfLink_;
  std::vector<btVector3> aabbMin_, aabbMax_;
  std::vector<Pose> linkPoses_;
  bool hitFlag_ = false;
};

// Workspaces hold a shared_ptr to their checker, so they may outlive the caller's.
class BulletChecker final : public CollisionChecker,
                            public std::enable_shared_from_this<BulletChecker> {
 public:
  explicit BulletChecker(ScenePtr scene) : scene_(std::move(scene)) {
    for (const auto& l : scene_->robotLinks()) {
      std::vector<btCollisionShape*> v;
      for (const auto& g : l.geometries)
        v.push_back(shapes_.make(g.shape));
      robotShapes_.push_back(v);
    }
    for (const auto& o : scene_->objects()) {
      std::vector<btCollisionShape*> v;
      for (const auto& g : o.geometries)
        v.push_back(shapes_.make(g.shape));
      envShapes_.push_back(v);
    }
  }
  std::string_view backendName() const override { return "bullet"; }
  const CollisionScene& scene() const override { return *scene_; }
  std::unique_ptr<CollisionWorkspace> makeWorkspace() const override {
    return std::make_unique<BulletWorkspace>(shared_from_this());
  }

  ScenePtr scene_;
  SharedShapes shapes_;
  std::vector<std::vector<btCollisionShape*>> robotShapes_, envShapes_;
};

BulletWorkspace::BulletWorkspace(std::shared_ptr<const BulletChecker> keep)
    : keep_(std::move(keep)), checker_(*keep_) {
  const BulletChecker& checker = *keep_;
  config_ = std::make_unique<btDefaultCollisionConfiguration>();
  dispatcher_ = std::make_unique<btCollisionDispatcher>(config_.get());
  broadphase_ = std::make_unique<btDbvtBroadphase>();
  world_ = std::make_unique<btCollisionWorld>(dispatcher_.get(), broadphase_.get(), config_.get());
  world_->setForceUpdateAllAabbs(false);
  const auto& S = checker.scene();
  for (std::size_t o = 0; o < S.objects().size(); ++o) {
    for (std::size_t g = 0; g < S.objects()[o].geometries.size(); ++g) {
      auto obj = std::make_unique<btCollisionObject>();
      obj->setCollisionShape(checker.envShapes_[o][g]);
      obj->setWorldTransform(
          toBt(S.objects()[o].X_MapObject * S.objects()[o].geometries[g].X_LinkGeom));
      obj->setUserIndex(static_cast<int>(o));
      obj->setCollisionFlags(btCollisionObject::CF_STATIC_OBJECT);
      world_->addCollisionObject(obj.get(), btBroadphaseProxy::StaticFilter,
                                 btBroadphaseProxy::AllFilter ^ btBroadphaseProxy::StaticFilter);
      envObjects_.push_back(std::move(obj));
    }
  }
  world_->updateAabbs();
  objectsOfLink_.resize(S.robotLinks().size());
  for (std::size_t l = 0; l < S.robotLinks().size(); ++l) {
    for (std::size_t g = 0; g < S.robotLinks()[l].geometries.size(); ++g) {
      auto obj = std::make_unique<btCollisionObject>();
      obj->setCollisionShape(checker.robotShapes_[l][g]);
      obj->setUserIndex(-1);
      objectsOfLink_[l].push_back(static_cast<int>(robotObjects_.size()));
      robotObjects_.push_back(std::move(obj));
      robotObjectLink_.push_back(static_cast<int>(l));
      robotObjectGeom_.push_back(S.robotLinks()[l].geometries[g].X_LinkGeom);
    }
  }
  aabbMin_.resize(robotObjects_.size());
  aabbMax_.resize(robotObjects_.size());
  linkPoses_.resize(S.kinematics().numLinks());
}

BulletWorkspace::~BulletWorkspace() {
  for (auto& o : envObjects_)
    world_->removeCollisionObject(o.get());
}

void BulletWorkspace::update(const RobotState& state) {
  const auto& S = checker_.scene();
  S.kinematics().linkPoses(state, linkPoses_.data());
  for (std::size_t i = 0; i < robotObjects_.size(); ++i) {
    const btTransform T =
        toBt(linkPoses_[S.robotLinks()[robotObjectLink_[i]].link] * robotObjectGeom_[i]);
    robotObjects_[i]->setWorldTransform(T);
    robotObjects_[i]->getCollisionShape()->getAabb(T, aabbMin_[i], aabbMax_[i]);
  }
}

void BulletWorkspace::run(const RobotState& state, const QueryOptions& options,
                          std::vector<CollisionPair>* out) {
  update(state);
  const auto& S = checker_.scene();
  if (options.checkEnvironment) {
    for (std::size_t i = 0; i < robotObjects_.size(); ++i) {
      Callback cb;
      cb.options = &options;
      cb.link = robotObjectLink_[i];
      world_->contactTest(robotObjects_[i].get(), cb);
      if (!cb.hit) continue;
      if (!out) {
        hitFlag_ = true;
        return;
      }
      // contactTest reports the first penetrating object per call; collect the others with
      // pairwise tests so collidingPairs lists every object.
      for (std::size_t e = 0; e < envObjects_.size(); ++e) {
        const int o = envObjects_[e]->getUserIndex();
        if (options.allowed && options.allowed->robotObject(cb.link, o)) continue;
        CollisionPair p{cb.link, -1, o};
        if (std::find(out->begin(), out->end(), p) != out->end()) continue;
        btVector3 mn, mx;
        envObjects_[e]->getCollisionShape()->getAabb(envObjects_[e]->getWorldTransform(), mn, mx);
        if (!TestAabbAgainstAabb2(mn, mx, aabbMin_[i], aabbMax_[i])) continue;
        Callback pc;
        pc.options = &options;
        pc.link = cb.link;
        world_->contactPairTest(robotObjects_[i].get(), envObjects_[e].get(), pc);
        if (pc.hit) out->push_back(p);
      }
    }
  }
  if (options.checkSelf) {
    for (auto [a, b] : S.selfPairs()) {
      if (options.allowed && options.allowed->robotRobot(a, b)) continue;
      CollisionPair p{a, b, -1};
      bool hit = false;
      for (int ia : objectsOfLink_[a]) {
        for (int ib : objectsOfLink_[b]) {
          if (!TestAabbAgainstAabb2(aabbMin_[ia], aabbMax_[ia], aabbMin_[ib], aabbMax_[ib]))
            continue;
          Callback pc;
          pc.options = &options;
          world_->contactPairTest(robotObjects_[ia].get(), robotObjects_[ib].get(), pc);
          if (pc.hit) {
            hit = true;
            break;
          }
        }
        if (hit) break;
      }
      if (!hit) continue;
      if (!out) {
        hitFlag_ = true;
        return;
      }
      out->push_back(p);
    }
  }
}

bool BulletWorkspace::inCollision(const RobotState& state, const QueryOptions& options) {
  hitFlag_ = false;
  run(state, options, nullptr);
  return hitFlag_;
}

void BulletWorkspace::collidingPairs(const RobotState& state, std::vector<CollisionPair>& out,
                                     const QueryOptions& options) {
  out.clear();
  run(state, options, &out);
}

}  // namespace

CheckerPtr makeBulletChecker(ScenePtr scene) {
  if (!scene) throw Error(ErrorCode::kInvalidArgument, "bullet checker", "scene", "null");
  return std::make_shared<BulletChecker>(std::move(scene));
}

}  // namespace fiore::planner
