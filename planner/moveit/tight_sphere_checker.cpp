#include "planner/moveit/tight_sphere_checker.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>

#include "core/error.hpp"
#include "planner/collision/fcl_geometry.hpp"
#include "planner/collision/sphere_checker.hpp"
#include "planner/moveit/sphere_model.hpp"

#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>
#include <fcl/narrowphase/collision.h>

namespace fiore::planner::moveit {

namespace {

enum PrimKind { kBoxP, kCylinderP, kSphereP, kCapsuleP };

using FclGeom = FclGeometryPtr;

struct ExactPart {
  FclGeom geom;
  Pose X = Pose::Identity();  // link frame (robot) or map (environment)
};

struct Cluster {
  Vec3 c;
  double r;
  int begin, end;  // fine spheres [begin, end) of the link
};

struct LinkSpheres {
  int modelLink = -1;
  Vec3 bc = Vec3::Zero();  // bounding sphere, link frame
  double br = -1;          // < 0: no geometry
  std::vector<Cluster> clusters;
  std::vector<Sphere> fine;  // link frame, ordered by cluster
  std::vector<ExactPart> exact;
};

struct Prim {
  int kind = kBoxP;
  int object = -1;
  Vec3 c = Vec3::Zero();
  Mat3 RT = Mat3::Identity();  // map -> primitive frame
  Vec3 half = Vec3::Zero();    // box half extents
  double radius = 0, halfLength = 0;
  ExactPart exact;
};

// Exact: does the sphere (p, r) touch the primitive?
inline bool touches(const Prim& q, const Vec3& p, double r) {
  if (q.kind == kSphereP) return (p - q.c).squaredNorm() <= (r + q.radius) * (r + q.radius);
  const Vec3 l = q.RT * (p - q.c);
  switch (q.kind) {
    case kBoxP: return (l.cwiseAbs() - q.half).cwiseMax(0.0).squaredNorm() <= r * r;
    case kCylinderP: {
      const double dr = std::max(std::hypot(l.x(), l.y()) - q.radius, 0.0);
      const double dz = std::max(std::abs(l.z()) - q.halfLength, 0.0);
      return dr * dr + dz * dz <= r * r;
    }
    default: {  // capsule along z
      const double z = std::clamp(l.z(), -q.halfLength, q.halfLength);
      const double rr = r + q.radius;
      return (l - Vec3(0, 0, z)).squaredNorm() <= rr * rr;
    }
  }
}

// Sphere around a set of spheres: box-centred, radius reaching every member's far side.
Sphere around(const std::vector<Sphere>& s, int begin, int end) {
  Vec3 lo = s[begin].center, hi = lo;
  for (int i = begin; i < end; ++i) {
    lo = lo.cwiseMin(s[i].center);
    hi = hi.cwiseMax(s[i].center);
  }
  Sphere out{(lo + hi) / 2, 0.0};
  for (int i = begin; i < end; ++i)
    out.radius = std::max(out.radius, (s[i].center - out.center).norm() + s[i].radius);
  return out;
}

class TightChecker;

class TightWorkspace final : public CollisionWorkspace {
 public:
  explicit TightWorkspace(std::shared_ptr<const TightChecker> c);
  bool inCollision(const RobotState& state, const QueryOptions& o) override {
    return run(state, o, nullptr);
  }
  void collidingPairs(const RobotState& state, std::vector<CollisionPair>& out,
                      const QueryOptions& o) override {
    out.clear();
    run(state, o, &out);
  }
  double minDistance(const RobotState&, const QueryOptions&, CollisionPair*) override {
    throw Error(ErrorCode::kUnsupported, "tight sphere checker", "minDistance",
                "not offered (use FCL or the sphere checker)");
  }

 private:
  bool run(const RobotState& state, const QueryOptions& o, std::vector<CollisionPair>* out);
  // Narrow phase on a pair the spheres flagged: the exact answer (FCL's).
  bool exactEnv(int l, const Prim& p) const;
  bool exactSelf(int a, int b) const;
  const Vec3* fine(int l);  // world centres of link l's fine spheres, computed on demand
  std::shared_ptr<const TightChecker> c_;
  std::vector<Pose> X_;                     // per model link
  std::vector<Vec3> bc_;                    // per robot link, world
  std::vector<std::vector<Vec3>> cc_, fc_;  // cluster / fine centres, world
  std::vector<std::uint64_t> fineStamp_;
  std::uint64_t stamp_ = 0;
};

class TightChecker final : public CollisionChecker,
                           public std::enable_shared_from_this<TightChecker> {
 public:
  TightChecker(ScenePtr scene, const TightSphereOptions& opt)
      : scene_(std::move(scene)), exact_(opt.exactConfirm) {
    FclMeshCache fclMeshes;  // one BVH per mesh, shared by every link that uses it
    const auto& links = scene_->robotLinks();
    links_.resize(links.size());
    for (std::size_t l = 0; l < links.size(); ++l) {
      LinkSpheres& L = links_[l];
      L.modelLink = links[l].link;
      std::vector<Sphere> all;
      for (const Geometry& g : links[l].geometries) {
        std::vector<Sphere> s;
        if (g.shape.type == ShapeType::kMesh) {
          s = tightMeshSpheres(g, opt.cell);
        } else {
          SphereCheckerOptions so;
          so.resolution = opt.cell;
          so.maxSpheresPerGeometry = 4096;
          s = enclosingSpheres(g, so);
        }
        all.insert(all.end(), s.begin(), s.end());
        if (opt.exactConfirm)
          L.exact.push_back({makeFclGeometry(g.shape, fclMeshes), g.X_LinkGeom});
      }
      if (all.empty()) continue;
      std::map<std::tuple<int, int, int>, std::vector<Sphere>> groups;
      for (const Sphere& s : all) {
        groups[{static_cast<int>(std::floor(s.center.x() / opt.clusterCell)),
                static_cast<int>(std::floor(s.center.y() / opt.clusterCell)),
                static_cast<int>(std::floor(s.center.z() / opt.clusterCell))}]
            .push_back(s);
      }
      for (const auto& [key, members] : groups) {
        const int b = static_cast<int>(L.fine.size());
        L.fine.insert(L.fine.end(), members.begin(), members.end());
        const Sphere cs = around(L.fine, b, static_cast<int>(L.fine.size()));
        L.clusters.push_back({cs.center, cs.radius, b, static_cast<int>(L.fine.size())});
      }
      const Sphere bs = around(L.fine, 0, static_cast<int>(L.fine.size()));
      L.bc = bs.center;
      L.br = bs.radius;
    }
    const auto& objs = scene_->objects();
    for (std::size_t o = 0; o < objs.size(); ++o) {
      for (const Geometry& g : objs[o].geometries) {
        const Pose X = objs[o].X_MapObject * g.X_LinkGeom;
        Prim p;
        p.object = static_cast<int>(o);
        p.c = X.translation();
        p.RT = X.linear().transpose();
        switch (g.shape.type) {
          case ShapeType::kBox:
            p.kind = kBoxP;
            p.half = g.shape.size / 2;
            break;
          case ShapeType::kCylinder:
            p.kind = kCylinderP;
            p.radius = g.shape.radius;
            p.halfLength = g.shape.length / 2;
            break;
          case ShapeType::kSphere:
            p.kind = kSphereP;
            p.radius = g.shape.radius;
            break;
          case ShapeType::kCapsule:
            p.kind = kCapsuleP;
            p.radius = g.shape.radius;
            p.halfLength = g.shape.length / 2;
            break;
          case ShapeType::kMesh:
            throw Error(ErrorCode::kUnsupported, "tight sphere checker",
                        "object '" + objs[o].name + "'",
                        "environment meshes are not supported (use FCL or the sphere checker)");
        }
        if (opt.exactConfirm) p.exact = {makeFclGeometry(g.shape, fclMeshes), X};
        prims_.push_back(p);
      }
    }
  }
  std::string_view backendName() const override { return "tight-spheres"; }
  const CollisionScene& scene() const override { return *scene_; }
  std::unique_ptr<CollisionWorkspace> makeWorkspace() const override {
    return std::make_unique<TightWorkspace>(shared_from_this());
  }
  const std::vector<LinkSpheres>& links() const { return links_; }
  const std::vector<Prim>& prims() const { return prims_; }
  bool exact() const { return exact_; }

 private:
  ScenePtr scene_;
  bool exact_ = true;
  std::vector<LinkSpheres> links_;
  std::vector<Prim> prims_;
};

TightWorkspace::TightWorkspace(std::shared_ptr<const TightChecker> c) : c_(std::move(c)) {
  X_.resize(c_->scene().robot().links.size());
  const auto& L = c_->links();
  bc_.resize(L.size());
  cc_.resize(L.size());
  fc_.resize(L.size());
  fineStamp_.assign(L.size(), 0);
  for (std::size_t l = 0; l < L.size(); ++l) {
    cc_[l].resize(L[l].clusters.size());
    fc_[l].resize(L[l].fine.size());
  }
}

const Vec3* TightWorkspace::fine(int l) {
  if (fineStamp_[l] != stamp_) {
    const Pose& X = X_[c_->links()[l].modelLink];
    const auto& f = c_->links()[l].fine;
    for (std::size_t i = 0; i < f.size(); ++i)
      fc_[l][i] = X * f[i].center;
    fineStamp_[l] = stamp_;
  }
  return fc_[l].data();
}

bool TightWorkspace::exactEnv(int l, const Prim& p) const {
  const LinkSpheres& L = c_->links()[l];
  const Pose& X = X_[L.modelLink];
  fcl::CollisionRequestd req;
  for (const ExactPart& g : L.exact) {
    fcl::CollisionResultd res;
    if (fcl::collide(g.geom.get(), X * g.X, p.exact.geom.get(), p.exact.X, req, res) > 0)
      return true;
  }
  return false;
}

bool TightWorkspace::exactSelf(int a, int b) const {
  const LinkSpheres& A = c_->links()[a];
  const LinkSpheres& B = c_->links()[b];
  fcl::CollisionRequestd req;
  for (const ExactPart& ga : A.exact) {
    for (const ExactPart& gb : B.exact) {
      fcl::CollisionResultd res;
      if (fcl::collide(ga.geom.get(), X_[A.modelLink] * ga.X, gb.geom.get(), X_[B.modelLink] * gb.X,
                       req, res) > 0)
        return true;
    }
  }
  return false;
}

bool TightWorkspace::run(const RobotState& state, const QueryOptions& o,
                         std::vector<CollisionPair>* out) {
  const CollisionScene& S = c_->scene();
  const auto& L = c_->links();
  S.kinematics().linkPoses(state, X_.data());
  ++stamp_;
  for (std::size_t l = 0; l < L.size(); ++l) {
    if (L[l].br < 0) continue;
    const Pose& X = X_[L[l].modelLink];
    bc_[l] = X * L[l].bc;
    for (std::size_t k = 0; k < L[l].clusters.size(); ++k)
      cc_[l][k] = X * L[l].clusters[k].c;
  }
  bool any = false;
  const AllowedMatrix* acm = (o.allowed && !o.allowed->empty()) ? o.allowed : nullptr;
  if (o.checkEnvironment) {
    const auto& prims = c_->prims();
    for (int l = 0; l < static_cast<int>(L.size()); ++l) {
      if (L[l].br < 0) continue;
      int reported = -1;
      for (const Prim& p : prims) {
        if (p.object == reported) continue;
        if (acm && acm->robotObject(l, p.object)) continue;
        if (!touches(p, bc_[l], L[l].br)) continue;
        bool hit = false;
        for (std::size_t k = 0; k < L[l].clusters.size() && !hit; ++k) {
          const Cluster& cl = L[l].clusters[k];
          if (!touches(p, cc_[l][k], cl.r)) continue;
          const Vec3* f = fine(l);
          for (int i = cl.begin; i < cl.end && !hit; ++i)
            hit = touches(p, f[i], L[l].fine[i].radius);
        }
        if (!hit) continue;
        if (c_->exact() && !exactEnv(l, p)) continue;
        if (!out) return true;
        any = true;
        reported = p.object;
        CollisionPair cp;
        cp.link = l;
        cp.object = p.object;
        if (std::find(out->begin(), out->end(), cp) == out->end()) out->push_back(cp);
      }
    }
  }
  if (o.checkSelf) {
    for (const auto& [a, b] : S.selfPairs()) {
      if (L[a].br < 0 || L[b].br < 0) continue;
      if (acm && acm->robotRobot(a, b)) continue;
      const double rb = L[a].br + L[b].br;
      if ((bc_[a] - bc_[b]).squaredNorm() > rb * rb) continue;
      bool hit = false;
      for (std::size_t ka = 0; ka < L[a].clusters.size() && !hit; ++ka) {
        const Cluster& ca = L[a].clusters[ka];
        const double ra = ca.r + L[b].br;
        if ((cc_[a][ka] - bc_[b]).squaredNorm() > ra * ra) continue;
        for (std::size_t kb = 0; kb < L[b].clusters.size() && !hit; ++kb) {
          const Cluster& cb = L[b].clusters[kb];
          const double r = ca.r + cb.r;
          if ((cc_[a][ka] - cc_[b][kb]).squaredNorm() > r * r) continue;
          const Vec3* fa = fine(a);
          const Vec3* fb = fine(b);
          for (int i = ca.begin; i < ca.end && !hit; ++i) {
            for (int j = cb.begin; j < cb.end && !hit; ++j) {
              const double rr = L[a].fine[i].radius + L[b].fine[j].radius;
              hit = (fa[i] - fb[j]).squaredNorm() <= rr * rr;
            }
          }
        }
      }
      if (!hit) continue;
      if (c_->exact() && !exactSelf(a, b)) continue;
      if (!out) return true;
      any = true;
      CollisionPair cp;
      cp.link = a;
      cp.otherLink = b;
      out->push_back(cp);
    }
  }
  return any;
}

}  // namespace

CheckerPtr makeTightSphereChecker(ScenePtr scene, const TightSphereOptions& options) {
  if (!scene) throw Error(ErrorCode::kInvalidArgument, "tight sphere checker", "scene", "null");
  if (!(options.cell > 0) || !(options.clusterCell > 0))
    throw Error(ErrorCode::kInvalidArgument, "tight sphere checker", "options",
                "cells must be positive");
  return std::make_shared<TightChecker>(std::move(scene), options);
}

std::vector<Sphere> tightCheckerLinkSpheres(const CollisionChecker& checker, int link) {
  const auto* t = dynamic_cast<const TightChecker*>(&checker);
  if (!t) throw Error(ErrorCode::kInvalidArgument, "tight sphere checker", "checker", "other type");
  return t->links().at(static_cast<std::size_t>(link)).fine;
}

}  // namespace fiore::planner::moveit
