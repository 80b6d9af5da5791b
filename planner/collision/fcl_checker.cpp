// FCL backend, set up as MoveIt's FCL plugin does: one CollisionObject per collision geometry,
// environment objects in a DynamicAABBTree manager (built once, shared read-only by every
// workspace), robot objects in a per-workspace manager updated on every query.

#include <algorithm>
#include <deque>
#include <limits>
#include <map>

#include "core/error.hpp"
#include "planner/collision/checker.hpp"
#include "planner/collision/fcl_geometry.hpp"

#include <fcl/broadphase/broadphase_dynamic_AABB_tree.h>
#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/distance.h>

namespace fiore::planner {

namespace {

using GeomPtr = FclGeometryPtr;

struct Tag {
  int link = -1;    // robot link index
  int object = -1;  // environment object index
};

class FclChecker;

class FclWorkspace final : public CollisionWorkspace {
 public:
  explicit FclWorkspace(std::shared_ptr<const FclChecker> checker);
  bool inCollision(const RobotState& state, const QueryOptions& options) override;
  void collidingPairs(const RobotState& state, std::vector<CollisionPair>& out,
                      const QueryOptions& options) override;
  double minDistance(const RobotState& state, const QueryOptions& options,
                     CollisionPair* closest) override;

 private:
  struct CollideData {
    FclWorkspace* self;
    const QueryOptions* options;
    std::vector<CollisionPair>* out;  // null: stop at the first contact
    bool hit = false;
  };
  struct DistanceData {
    FclWorkspace* self;
    const QueryOptions* options;
    double best = std::numeric_limits<double>::infinity();
    CollisionPair pair;
  };
  void update(const RobotState& state);
  bool pairChecked(const Tag& a, const Tag& b, const QueryOptions& o) const;
  static bool collideCallback(fcl::CollisionObjectd* o1, fcl::CollisionObjectd* o2, void* data);
  static bool distanceCallback(fcl::CollisionObjectd* o1, fcl::CollisionObjectd* o2, void* data,
                               double& dist);
  void run(const RobotState& state, const QueryOptions& options, CollideData& data);

  std::shared_ptr<const FclChecker> keep_;
  const FclChecker& checker_;
  std::vector<Pose> linkPoses_;
  std::deque<Tag> tags_;
  std::vector<std::unique_ptr<fcl::CollisionObjectd>> objects_;
  std::vector<std::pair<int, Pose>> objectLinkGeom_;  // (robot link index, X_LinkGeom)
  fcl::DynamicAABBTreeCollisionManagerd robotManager_;
  fcl::CollisionRequestd request_;
  fcl::CollisionResultd result_;
};

// Workspaces hold a shared_ptr to their checker, so they may outlive the caller's.
class FclChecker final : public CollisionChecker, public std::enable_shared_from_this<FclChecker> {
 public:
  explicit FclChecker(ScenePtr scene) : scene_(std::move(scene)) {
    const auto& S = *scene_;
    for (std::size_t l = 0; l < S.robotLinks().size(); ++l) {
      std::vector<GeomPtr> g;
      for (const auto& geom : S.robotLinks()[l].geometries) {
        g.push_back(makeFclGeometry(geom.shape, meshCache_));
      }
      robotGeoms_.push_back(std::move(g));
    }
    const int nObj = static_cast<int>(S.objects().size());
    envTags_.resize(nObj);
    for (int o = 0; o < nObj; ++o) {
      envTags_[o].object = o;
      for (const auto& geom : S.objects()[o].geometries) {
        auto obj = std::make_unique<fcl::CollisionObjectd>(
            makeFclGeometry(geom.shape, meshCache_), S.objects()[o].X_MapObject * geom.X_LinkGeom);
        obj->setUserData(&envTags_[o]);
        obj->computeAABB();
        envObjects_.push_back(std::move(obj));
      }
    }
    std::vector<fcl::CollisionObjectd*> raw;
    for (auto& o : envObjects_)
      raw.push_back(o.get());
    envManager_.registerObjects(raw);
    envManager_.setup();
    const int nl = static_cast<int>(S.robotLinks().size());
    selfChecked_.assign(static_cast<std::size_t>(nl) * nl, 0);
    for (auto [a, b] : S.selfPairs()) {
      selfChecked_[a * nl + b] = selfChecked_[b * nl + a] = 1;
    }
  }
  std::string_view backendName() const override { return "fcl"; }
  const CollisionScene& scene() const override { return *scene_; }
  std::unique_ptr<CollisionWorkspace> makeWorkspace() const override {
    return std::make_unique<FclWorkspace>(shared_from_this());
  }

  ScenePtr scene_;
  FclMeshCache meshCache_;
  std::vector<std::vector<GeomPtr>> robotGeoms_;
  std::vector<Tag> envTags_;
  std::vector<std::unique_ptr<fcl::CollisionObjectd>> envObjects_;
  // Queries on a set-up manager only read it; workspaces share it.
  mutable fcl::DynamicAABBTreeCollisionManagerd envManager_;
  std::vector<std::uint8_t> selfChecked_;
};

FclWorkspace::FclWorkspace(std::shared_ptr<const FclChecker> keep)
    : keep_(std::move(keep)), checker_(*keep_) {
  const FclChecker& checker = *keep_;
  const auto& S = checker.scene();
  linkPoses_.resize(S.kinematics().numLinks());
  std::vector<fcl::CollisionObjectd*> raw;
  for (std::size_t l = 0; l < S.robotLinks().size(); ++l) {
    tags_.push_back(Tag{static_cast<int>(l), -1});
    for (std::size_t g = 0; g < S.robotLinks()[l].geometries.size(); ++g) {
      objects_.push_back(std::make_unique<fcl::CollisionObjectd>(checker.robotGeoms_[l][g]));
      objects_.back()->setUserData(&tags_.back());
      objectLinkGeom_.emplace_back(static_cast<int>(l), S.robotLinks()[l].geometries[g].X_LinkGeom);
      raw.push_back(objects_.back().get());
    }
  }
  robotManager_.registerObjects(raw);
  robotManager_.setup();
}

void FclWorkspace::update(const RobotState& state) {
  const auto& S = checker_.scene();
  S.kinematics().linkPoses(state, linkPoses_.data());
  for (std::size_t i = 0; i < objects_.size(); ++i) {
    const auto& [l, X_LinkGeom] = objectLinkGeom_[i];
    objects_[i]->setTransform(linkPoses_[S.robotLinks()[l].link] * X_LinkGeom);
    objects_[i]->computeAABB();
  }
  robotManager_.update();
}

bool FclWorkspace::pairChecked(const Tag& a, const Tag& b, const QueryOptions& o) const {
  const std::size_t nl = checker_.scene().robotLinks().size();
  if (a.link >= 0 && b.link >= 0) {
    if (!o.checkSelf || a.link == b.link || !checker_.selfChecked_[a.link * nl + b.link])
      return false;
    return !(o.allowed && o.allowed->robotRobot(a.link, b.link));
  }
  if (a.link < 0 && b.link < 0) return false;
  if (!o.checkEnvironment) return false;
  const Tag& r = a.link >= 0 ? a : b;
  const Tag& e = a.link >= 0 ? b : a;
  return !(o.allowed && o.allowed->robotObject(r.link, e.object));
}

bool FclWorkspace::collideCallback(fcl::CollisionObjectd* o1, fcl::CollisionObjectd* o2,
                                   void* data) {
  auto* d = static_cast<CollideData*>(data);
  const Tag& a = *static_cast<const Tag*>(o1->getUserData());
  const Tag& b = *static_cast<const Tag*>(o2->getUserData());
  if (!d->self->pairChecked(a, b, *d->options)) return false;
  CollisionPair p;
  if (a.link >= 0 && b.link >= 0) {
    p.link = std::min(a.link, b.link);
    p.otherLink = std::max(a.link, b.link);
  } else {
    p.link = a.link >= 0 ? a.link : b.link;
    p.object = a.link >= 0 ? b.object : a.object;
  }
  if (d->out && std::find(d->out->begin(), d->out->end(), p) != d->out->end()) return false;
  d->self->result_.clear();
  fcl::collide(o1, o2, d->self->request_, d->self->result_);
  if (!d->self->result_.isCollision()) return false;
  d->hit = true;
  if (!d->out) return true;  // stop
  d->out->push_back(p);
  return false;
}

void FclWorkspace::run(const RobotState& state, const QueryOptions& options, CollideData& data) {
  update(state);
  if (options.checkEnvironment) {
    checker_.envManager_.collide(&robotManager_, &data, &FclWorkspace::collideCallback);
    if (data.hit && !data.out) return;
  }
  if (options.checkSelf) robotManager_.collide(&data, &FclWorkspace::collideCallback);
}

bool FclWorkspace::inCollision(const RobotState& state, const QueryOptions& options) {
  CollideData data{this, &options, nullptr, false};
  run(state, options, data);
  return data.hit;
}

void FclWorkspace::collidingPairs(const RobotState& state, std::vector<CollisionPair>& out,
                                  const QueryOptions& options) {
  out.clear();
  CollideData data{this, &options, &out, false};
  run(state, options, data);
}

bool FclWorkspace::distanceCallback(fcl::CollisionObjectd* o1, fcl::CollisionObjectd* o2,
                                    void* data, double& dist) {
  auto* d = static_cast<DistanceData*>(data);
  const Tag& a = *static_cast<const Tag*>(o1->getUserData());
  const Tag& b = *static_cast<const Tag*>(o2->getUserData());
  if (!d->self->pairChecked(a, b, *d->options)) {
    dist = d->best;
    return false;
  }
  fcl::DistanceRequestd req;
  req.enable_signed_distance = true;
  fcl::DistanceResultd res;
  fcl::distance(o1, o2, req, res);
  if (res.min_distance < d->best) {
    d->best = res.min_distance;
    if (a.link >= 0 && b.link >= 0) {
      d->pair = CollisionPair{std::min(a.link, b.link), std::max(a.link, b.link), -1};
    } else {
      d->pair = CollisionPair{a.link >= 0 ? a.link : b.link, -1, a.link >= 0 ? b.object : a.object};
    }
  }
  dist = d->best;
  return false;
}

double FclWorkspace::minDistance(const RobotState& state, const QueryOptions& options,
                                 CollisionPair* closest) {
  update(state);
  DistanceData data{this, &options, std::numeric_limits<double>::infinity(), {}};
  if (options.checkEnvironment) {
    checker_.envManager_.distance(&robotManager_, &data, &FclWorkspace::distanceCallback);
  }
  if (options.checkSelf) robotManager_.distance(&data, &FclWorkspace::distanceCallback);
  if (closest) *closest = data.pair;
  return data.best;
}

}  // namespace

bool CollisionWorkspace::inCollisionWithClearance(const RobotState& state,
                                                  std::span<float> linkClearance,
                                                  std::span<float> pairClearance,
                                                  const QueryOptions& options) {
  std::fill(linkClearance.begin(), linkClearance.end(), 0.0f);
  std::fill(pairClearance.begin(), pairClearance.end(), 0.0f);
  return inCollision(state, options);
}

bool CollisionWorkspace::inCollisionWithRadius(const RobotState& state,
                                               std::span<const double> linkRate,
                                               std::span<const double> pairRate, double floor,
                                               double& radius, const QueryOptions& options) {
  thread_local std::vector<float> lc, pc;
  lc.resize(linkRate.size());
  pc.resize(pairRate.size());
  radius = 0;
  if (inCollisionWithClearance(state, lc, pc, options)) return true;
  double r = std::numeric_limits<double>::infinity();
  for (std::size_t l = 0; l < lc.size(); ++l) {
    if (linkRate[l] > 0) r = std::min(r, lc[l] / linkRate[l]);
  }
  for (std::size_t k = 0; k < pc.size(); ++k) {
    if (pairRate[k] > 0) r = std::min(r, pc[k] / pairRate[k]);
  }
  radius = r <= floor ? 0.0 : r;
  return false;
}

void CollisionWorkspace::inCollisionBatch(std::span<const RobotState> states,
                                          std::span<std::uint8_t> out,
                                          const QueryOptions& options) {
  if (out.size() != states.size()) {
    throw Error(ErrorCode::kInvalidArgument, "collision batch", "out", "size differs from states");
  }
  for (std::size_t i = 0; i < states.size(); ++i)
    out[i] = inCollision(states[i], options) ? 1 : 0;
}

std::string describe(const CollisionScene& scene, const CollisionPair& p) {
  std::string s = p.link >= 0 ? scene.robotLinks()[p.link].name : "?";
  s += " -- ";
  if (p.otherLink >= 0) {
    s += scene.robotLinks()[p.otherLink].name;
  } else if (p.object >= 0) {
    s += scene.objects()[p.object].name;
  } else {
    s += "?";
  }
  return s;
}

CheckerPtr makeFclChecker(ScenePtr scene) {
  if (!scene) throw Error(ErrorCode::kInvalidArgument, "fcl checker", "scene", "null");
  return std::make_shared<FclChecker>(std::move(scene));
}

}  // namespace fiore::planner
