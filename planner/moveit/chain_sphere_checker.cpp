#include "planner/moveit/chain_sphere_checker.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <map>
#include <numbers>
#include <tuple>

#include "core/error.hpp"
#include "core/srdf.hpp"
#include "planner/collision/fcl_geometry.hpp"

#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/narrowphase/distance.h>

namespace fiore::planner::moveit {

struct ChainSphereExact {
  struct Part {
    FclGeometryPtr geometry;
    Pose X = Pose::Identity();  // geometry in its link (links) or in map (primitives)
    // Links with a mesh: one vertex per connected piece of the mesh (geometry frame).
    bool mesh = false;
    std::vector<Vec3> pieces;
    // Boxes and cylinders: the solid's surface as a triangle BVH (FCL then fits no bounding
    // volume per query, which was most of a mesh-vs-primitive distance), the solid itself
    // for the containment test (a mesh piece entirely inside it); cylinders: the enclosing
    // prism (circumradius `half.x()`), so distances to it never exceed the cylinder's.
    // Built on first use (a problem's own primitives: one SphereProblem, one thread).
    mutable FclGeometryPtr surface;
    int solid = -1;  // 0 box (half extents), 2 prism (radius, -, half length)
    Vec3 half = Vec3::Zero();
    Pose Xinv = Pose::Identity();  // X^-1
  };
  std::vector<std::vector<Part>> parts;
  // Links: every mesh vertex in the link frame (float SoA), points of the link's geometry: the
  // distance from one of them to an object bounds the link's distance from above, so a vertex
  // within the inflation decides "not free" without FCL.
  struct Vertices {
    std::vector<float> x, y, z;
  };
  std::vector<Vertices> vertices;
};

namespace {

const char* kSource = "chain sphere checker";

// Smallest FCL distance between two part lists (defined below); containment (optional) counts
// the queries the containment test decided.
double partsDistance(const std::vector<ChainSphereExact::Part>& A, const Pose& XA,
                     const std::vector<ChainSphereExact::Part>& B, const Pose& XB,
                     long* containment = nullptr);

// One vertex per connected piece (triangles sharing vertex indices) of a mesh.
std::vector<Vec3> meshPieces(const TriangleMesh& m) {
  std::vector<std::uint32_t> up(m.vertices.size());
  for (std::size_t i = 0; i < up.size(); ++i)
    up[i] = static_cast<std::uint32_t>(i);
  auto find = [&](std::uint32_t x) {
    while (up[x] != x) {
      up[x] = up[up[x]];
      x = up[x];
    }
    return x;
  };
  std::vector<char> used(m.vertices.size(), 0);
  for (const auto& t : m.triangles) {
    for (int k = 0; k < 3; ++k)
      used[t[k]] = 1;
    up[find(t[1])] = find(t[0]);
    up[find(t[2])] = find(t[0]);
  }
  std::vector<Vec3> out;
  for (std::size_t i = 0; i < up.size(); ++i) {
    if (used[i] && find(static_cast<std::uint32_t>(i)) == i) out.push_back(m.vertices[i]);
  }
  return out;
}

// The surface of a box (half extents h) or of the prism of `sides` sides around a cylinder
// (radius r = h.x(), half length h.z()), circumscribed: its faces touch the cylinder.
FclGeometryPtr solidSurface(int solid, const Vec3& h) {
  auto bvh = std::make_shared<fcl::BVHModel<fcl::OBBRSSd>>();
  std::vector<Vec3> v;
  std::vector<std::array<int, 3>> t;
  if (solid == 0) {
    for (int i = 0; i < 8; ++i)
      v.emplace_back((i & 1 ? 1 : -1) * h.x(), (i & 2 ? 1 : -1) * h.y(), (i & 4 ? 1 : -1) * h.z());
    const int f[6][4] = {{0, 1, 3, 2}, {4, 6, 7, 5}, {0, 4, 5, 1},
                         {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 5, 7, 3}};
    for (const auto& q : f) {
      t.push_back({q[0], q[1], q[2]});
      t.push_back({q[0], q[2], q[3]});
    }
  } else {
    constexpr int kSides = 32;
    const double R = h.x() / std::cos(std::numbers::pi / kSides);
    for (int i = 0; i < kSides; ++i) {
      const double a = 2 * std::numbers::pi * i / kSides;
      v.emplace_back(R * std::cos(a), R * std::sin(a), -h.z());
      v.emplace_back(R * std::cos(a), R * std::sin(a), h.z());
    }
    v.emplace_back(0, 0, -h.z());
    v.emplace_back(0, 0, h.z());
    const int c0 = 2 * kSides, c1 = 2 * kSides + 1;
    for (int i = 0; i < kSides; ++i) {
      const int j = (i + 1) % kSides;
      t.push_back({2 * i, 2 * j, 2 * j + 1});
      t.push_back({2 * i, 2 * j + 1, 2 * i + 1});
      t.push_back({c0, 2 * j, 2 * i});
      t.push_back({c1, 2 * i + 1, 2 * j + 1});
    }
  }
  bvh->beginModel(static_cast<int>(t.size()), static_cast<int>(v.size()));
  for (const auto& x : t)
    bvh->addTriangle(v[x[0]], v[x[1]], v[x[2]]);
  bvh->endModel();
  bvh->computeLocalAABB();
  return bvh;
}

// Cluster / bound sphere enclosing member spheres: centre at the centre of their centres' box.
void encloseSpheres(const std::vector<Sphere>& s, Vec3& c, double& r) {
  Vec3 lo = s.front().center, hi = lo;
  for (const Sphere& x : s) {
    lo = lo.cwiseMin(x.center);
    hi = hi.cwiseMax(x.center);
  }
  c = 0.5 * (lo + hi);
  r = 0;
  for (const Sphere& x : s)
    r = std::max(r, (x.center - c).norm() + x.radius);
  r += 1e-6;  // float rounding must not uncover a member
}

using SphereGroups = std::map<std::tuple<long, long, long>, std::vector<Sphere>>;

void addToGroup(SphereGroups& groups, const Sphere& s, double cell) {
  const Vec3 k = (s.center / cell).array().floor();
  groups[{static_cast<long>(k.x()), static_cast<long>(k.y()), static_cast<long>(k.z())}].push_back(
      s);
}

// One cluster per group (its enclosing sphere over the range of its members), appended to a
// cover's cluster list and float SoA sphere arrays.
void appendClusters(const SphereGroups& groups, std::vector<SphereRobot::Cluster>& clusters,
                    std::vector<float>& x, std::vector<float>& y, std::vector<float>& z,
                    std::vector<float>& r) {
  for (const auto& [key, members] : groups) {
    Vec3 cc;
    double cr;
    encloseSpheres(members, cc, cr);
    SphereRobot::Cluster c{static_cast<float>(cc.x()), static_cast<float>(cc.y()),
                           static_cast<float>(cc.z()), static_cast<float>(cr),
                           static_cast<int>(x.size()), 0};
    for (const Sphere& s : members) {
      x.push_back(static_cast<float>(s.center.x()));
      y.push_back(static_cast<float>(s.center.y()));
      z.push_back(static_cast<float>(s.center.z()));
      r.push_back(static_cast<float>(s.radius));
    }
    c.end = static_cast<int>(x.size());
    clusters.push_back(c);
  }
}

}  // namespace

std::shared_ptr<const SphereRobot> SphereRobot::build(std::shared_ptr<const Model> model,
                                                      const Srdf& srdf, const std::string& group,
                                                      const ChainSphereOptions& options) {
  if (!model) throw Error(ErrorCode::kInvalidArgument, kSource, "model", "null");
  if (!(options.cell > 0) || !(options.primitiveCell > 0) || !(options.clusterCell > 0) ||
      !(options.padding >= 0) || options.exactCacheSlots < 0 || options.exactCacheSlots > 1024 ||
      options.edgeBlock < 1 || options.edgeBlock > 1024 || !(options.hullPieceTolerance > 0) ||
      options.hullMaxPieces < 0 || options.hullMaxPieces > 4096) {
    throw Error(ErrorCode::kInvalidArgument, kSource, "options",
                "cells must be positive, padding non-negative, exactCacheSlots in [0, 1024], "
                "edgeBlock in [1, 1024], hullPieceTolerance positive and hullMaxPieces in "
                "[0, 4096]");
  }
  std::shared_ptr<SphereRobot> out(new SphereRobot());
  SphereRobot& R = *out;
  R.model_ = model;
  R.group_ = group;
  R.options_ = options;
  const Model& m = *model;
  R.jointIndex_ = groupJointIndices(m, srdf, group);  // kUnknownGroup
  if (R.jointIndex_.empty())
    throw Error(ErrorCode::kInvalidArgument, kSource, "group '" + group + "'", "has no joints");
  std::vector<int> dofOfJoint(m.joints.size(), -1);
  for (std::size_t k = 0; k < R.jointIndex_.size(); ++k) {
    const Joint& j = m.joints[R.jointIndex_[k]];
    if (j.type != JointType::kRevolute && j.type != JointType::kContinuous &&
        j.type != JointType::kPrismatic) {
      throw Error(ErrorCode::kInvalidArgument, kSource, "joint '" + j.name + "'",
                  "group joints must be revolute, continuous or prismatic");
    }
    dofOfJoint[R.jointIndex_[k]] = static_cast<int>(k);
    R.qIndex_.push_back(j.qIndex);
    if (j.limits.hasPosition) {
      R.lower_.push_back(j.limits.lower);
      R.upper_.push_back(j.limits.upper);
    } else {
      R.lower_.push_back(-std::numbers::pi);
      R.upper_.push_back(std::numbers::pi);
    }
  }
  // Links the group moves, and the FK program over them (topological order).
  R.movingLink_.assign(m.links.size(), 0);
  for (int ji : m.topologicalJoints()) {
    const Joint& j = m.joints[ji];
    if (dofOfJoint[ji] >= 0 || R.movingLink_[j.parentLink]) {
      R.movingLink_[j.childLink] = 1;
      Step s;
      s.child = j.childLink;
      s.parent = j.parentLink;
      s.dofIndex = dofOfJoint[ji];
      s.joint = ji;
      s.prismatic = j.type == JointType::kPrismatic;
      s.axis = j.axis.normalized();
      s.axisZ = (s.axis - Vec3::UnitZ()).norm() < 1e-12;
      s.X_ParentJoint = j.X_ParentJoint;
      R.steps_.push_back(s);
    }
  }
  // Sphere covers, clusters, bounds.
  SphereCheckerOptions prim;
  prim.resolution = options.primitiveCell;
  prim.maxSpheresPerGeometry = 4096;
  R.coverOfLink_.assign(m.links.size(), -1);
  for (std::size_t li = 0; li < m.links.size(); ++li) {
    const Link& link = m.links[li];
    if (link.collisions.empty()) continue;
    std::vector<Sphere> spheres;
    for (const Geometry& g : link.collisions) {
      std::vector<Sphere> s = g.shape.type == ShapeType::kMesh ? surfaceMeshSpheres(g, options.cell)
                                                               : enclosingSpheres(g, prim);
      spheres.insert(spheres.end(), s.begin(), s.end());
    }
    if (spheres.empty()) continue;
    LinkCover cover;
    cover.modelLink = static_cast<int>(li);
    cover.moving = R.movingLink_[li] != 0;
    Vec3 bc;
    double br;
    encloseSpheres(spheres, bc, br);
    cover.bx = static_cast<float>(bc.x());
    cover.by = static_cast<float>(bc.y());
    cover.bz = static_cast<float>(bc.z());
    cover.br = static_cast<float>(br);
    SphereGroups groups;
    for (const Sphere& s : spheres)
      addToGroup(groups, s, options.clusterCell);
    cover.clusterBegin = static_cast<int>(R.cl_.size());
    appendClusters(groups, R.cl_, R.x_, R.y_, R.z_, R.r_);
    cover.clusterEnd = static_cast<int>(R.cl_.size());
    if (options.fineCell > 0) {
      SphereCheckerOptions fp = prim;
      fp.resolution = options.fineCell;
      fp.maxSpheresPerGeometry = 1 << 20;
      SphereGroups fg;
      for (const Geometry& g : link.collisions)
        for (const Sphere& s : g.shape.type == ShapeType::kMesh
                                   ? surfaceMeshSpheres(g, options.fineCell)
                                   : enclosingSpheres(g, fp))
          addToGroup(fg, s, options.fineClusterCell);
      Level& F = R.fine_;
      cover.fineBegin = static_cast<int>(F.cl.size());
      appendClusters(fg, F.cl, F.x, F.y, F.z, F.r);
      cover.fineEnd = static_cast<int>(F.cl.size());
    }
    // Lipschitz bound: path of steps root -> link; for each group joint k on it, R_k bounds
    // |d centre / d q_k| (revolute: distance from the joint origin; prismatic: 1).
    if (cover.moving) {
      // Farthest point of the spheres (so of the geometry they enclose, which the exact
      // fallback tests) from the link origin.
      double maxCentre = 0;
      for (const Sphere& s : spheres)
        maxCentre = std::max(maxCentre, s.center.norm() + s.radius);
      std::vector<const Step*> path;  // tip -> root
      int cur = static_cast<int>(li);
      while (cur >= 0 && R.movingLink_[cur]) {
        const Step* found = nullptr;
        for (const Step& s : R.steps_) {
          if (s.child == cur) found = &s;
        }
        if (!found) break;
        path.push_back(found);
        cur = found->parent;
      }
      // below[k] = sum of offsets (and prismatic travel) of steps after path[k] (toward tip).
      double tail = maxCentre, sumSq = 0;
      for (const Step* s : path) {  // tip first
        double Rk = 0;
        if (s->dofIndex >= 0) {
          Rk = s->prismatic ? 1.0 : tail;
          sumSq += Rk * Rk;
        }
        cover.pathChild.push_back(s->child);
        cover.pathDof.push_back(s->dofIndex);
        cover.pathParent.push_back(s->parent);
        cover.pathR.push_back(Rk);
        tail += s->X_ParentJoint.translation().norm();
        if (s->prismatic) {
          const Joint& j = m.joints[s->joint];
          tail += std::max(std::abs(j.limits.lower), std::abs(j.limits.upper));
        }
      }
      cover.lipschitz = std::sqrt(sumSq);
    }
    R.coverOfLink_[li] = static_cast<int>(R.covers_.size());
    R.covers_.push_back(cover);
  }
  R.hulls_.resize(R.covers_.size());
  for (std::size_t c = 0; options.hullBounds && c < R.covers_.size(); ++c) {
    const Link& link = m.links[R.covers_[c].modelLink];
    std::vector<std::array<double, 3>> pts;
    std::vector<Vec3> verts;  // link frame, all meshes
    std::vector<std::array<std::uint32_t, 3>> tris;
    bool meshes = true;
    for (const Geometry& g : link.collisions) {
      if (g.shape.type != ShapeType::kMesh || !g.shape.mesh) {
        meshes = false;
        break;
      }
      const auto offset = static_cast<std::uint32_t>(verts.size());
      for (const Vec3& v : g.shape.mesh->vertices) {
        const Vec3 w = g.X_LinkGeom * v;
        pts.push_back({w.x(), w.y(), w.z()});
        verts.push_back(w);
      }
      // A mirroring geometry pose flips the winding; keep the normals outward.
      const bool flip = g.X_LinkGeom.linear().determinant() < 0;
      for (const auto& t : g.shape.mesh->triangles) {
        tris.push_back(
            {t[0] + offset, (flip ? t[2] : t[1]) + offset, (flip ? t[1] : t[2]) + offset});
      }
    }
    if (!meshes || pts.empty()) continue;
    std::sort(pts.begin(), pts.end());
    pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
    HullPoints& H = R.hulls_[c];
    {
      // Only the hull's vertices: the same hull, a shorter support scan (link6: 965 points).
      std::vector<double> ax, ay, az;
      for (const auto& p : pts) {
        ax.push_back(p[0]);
        ay.push_back(p[1]);
        az.push_back(p[2]);
      }
      for (int i : hullVertexSubset(ax.data(), ay.data(), az.data(), static_cast<int>(ax.size()))) {
        H.x.push_back(ax[i]);
        H.y.push_back(ay[i]);
        H.z.push_back(az[i]);
      }
    }
    if (options.hullMaxPieces < 2 || tris.empty()) continue;
    std::vector<int> all(tris.size());
    for (std::size_t t = 0; t < tris.size(); ++t)
      all[t] = static_cast<int>(t);
    H.concavity = triangleSetConcavity(verts, tris, all);
    if (!(H.concavity > options.hullPieceTolerance)) continue;
    const auto groups =
        splitIntoConvexPieces(verts, tris, options.hullPieceTolerance, options.hullMaxPieces);
    for (const std::vector<int>& grp : groups) {
      std::vector<std::uint32_t> used;
      for (int t : grp)
        used.insert(used.end(), tris[t].begin(), tris[t].end());
      std::sort(used.begin(), used.end());
      used.erase(std::unique(used.begin(), used.end()), used.end());
      H.begin.push_back(static_cast<int>(H.px.size()));
      for (std::uint32_t v : used) {
        H.px.push_back(verts[v].x());
        H.py.push_back(verts[v].y());
        H.pz.push_back(verts[v].z());
      }
    }
    H.begin.push_back(static_cast<int>(H.px.size()));
  }
  if (options.exactFallback) {
    auto ex = std::make_shared<ChainSphereExact>();
    FclMeshCache cache;
    for (const LinkCover& cv : R.covers_) {
      std::vector<ChainSphereExact::Part> parts;
      ChainSphereExact::Vertices verts;
      for (const Geometry& g : m.links[cv.modelLink].collisions) {
        ChainSphereExact::Part part;
        part.geometry = makeFclGeometry(g.shape, cache);
        part.X = g.X_LinkGeom;
        if (g.shape.type == ShapeType::kMesh && g.shape.mesh) {
          part.mesh = true;
          part.pieces = meshPieces(*g.shape.mesh);
          for (const Vec3& v : g.shape.mesh->vertices) {
            const Vec3 w = g.X_LinkGeom * v;
            verts.x.push_back(static_cast<float>(w.x()));
            verts.y.push_back(static_cast<float>(w.y()));
            verts.z.push_back(static_cast<float>(w.z()));
          }
        }
        parts.push_back(std::move(part));
      }
      ex->parts.push_back(std::move(parts));
      ex->vertices.push_back(std::move(verts));
    }
    R.exact_ = std::move(ex);
  }
  // Distance fields for the root-side link of every pair the SRDF leaves checked.
  R.fieldOfCover_.assign(R.covers_.size(), -1);
  auto disabled = [&](const std::string& a, const std::string& b) {
    for (const DisabledCollision& d : srdf.disabledCollisions) {
      if ((d.link1 == a && d.link2 == b) || (d.link1 == b && d.link2 == a)) return true;
    }
    return false;
  };
  for (std::size_t i = 0; i < R.covers_.size(); ++i) {
    for (std::size_t j = i + 1; j < R.covers_.size(); ++j) {
      const LinkCover &A = R.covers_[i], &B = R.covers_[j];
      if (!A.moving && !B.moving) continue;
      if (disabled(m.links[A.modelLink].name, m.links[B.modelLink].name)) continue;
      const int f = static_cast<int>(R.fieldSideOf(static_cast<int>(i), static_cast<int>(j)));
      if (R.fieldOfCover_[f] >= 0) continue;
      R.fieldOfCover_[f] = static_cast<int>(R.fields_.size());
      // The coarse field's margin must exceed the cluster radii, or every cluster lookup
      // would descend; the fine field only serves fine spheres (a few mm).
      float maxCluster = 0;
      for (const Cluster& k : R.cl_)
        maxCluster = std::max(maxCluster, k.r);
      const Level coarse{R.cl_, R.x_, R.y_, R.z_, R.r_};
      R.fields_.push_back(
          buildField(coarse, R.covers_[f].clusterBegin, R.covers_[f].clusterEnd,
                     static_cast<float>(options.fieldCell),
                     std::max(static_cast<float>(options.fieldMargin), maxCluster + 0.02f)));
      if (R.covers_[f].fineEnd > R.covers_[f].fineBegin) {
        R.fineFields_.push_back(buildField(R.fine_, R.covers_[f].fineBegin, R.covers_[f].fineEnd,
                                           static_cast<float>(options.fineFieldCell), 0.02f));
      } else {
        R.fineFields_.emplace_back();
      }
    }
  }
  if (options.tableStep > 0) R.buildTables(srdf);
  return out;
}

void SphereRobot::buildTables(const Srdf& srdf) {
  const Model& m = *model_;
  auto disabled = [&](const std::string& a, const std::string& b) {
    for (const DisabledCollision& d : srdf.disabledCollisions) {
      if ((d.link1 == a && d.link2 == b) || (d.link1 == b && d.link2 == a)) return true;
    }
    return false;
  };
  auto stepOf = [&](int child) -> const Step* {
    for (const Step& s : steps_) {
      if (s.child == child) return &s;
    }
    return nullptr;
  };
  // Pose of `link` in `anc` with the given group values (others 0); false if a non-group
  // movable joint lies between.
  auto relPose = [&](int link, int anc, const std::vector<double>& q, Pose& out) {
    out = Pose::Identity();
    for (int l = link; l != anc;) {
      const Step* s = stepOf(l);
      if (!s) return false;
      const Joint& j = m.joints[s->joint];
      if (s->dofIndex < 0 && j.type != JointType::kFixed) return false;
      Pose T = s->X_ParentJoint;
      if (s->dofIndex >= 0) {
        const double v = q[s->dofIndex];
        if (s->prismatic) {
          T.translation() += T.linear() * (s->axis * v);
        } else {
          T.linear() = T.linear() * Eigen::AngleAxisd(v, s->axis).toRotationMatrix();
        }
      }
      out = T * out;
      l = s->parent;
    }
    return true;
  };
  auto dofsBetween = [&](int link, int anc, std::vector<int>& d) {
    for (int l = link; l != anc;) {
      const Step* s = stepOf(l);
      if (!s) return false;
      if (s->dofIndex >= 0) d.push_back(s->dofIndex);
      l = s->parent;
    }
    return true;
  };
  for (std::size_t i = 0; i < covers_.size(); ++i) {
    for (std::size_t j = i + 1; j < covers_.size(); ++j) {
      if (!covers_[i].moving || !covers_[j].moving) continue;
      const int ci = static_cast<int>(i), cj = static_cast<int>(j);
      if (disabled(m.links[covers_[i].modelLink].name, m.links[covers_[j].modelLink].name))
        continue;
      const int fc = fieldSideOf(ci, cj), pc = fc == ci ? cj : ci;
      if (fieldOfCover_[fc] < 0) continue;
      const int anc = commonAncestor(covers_[fc].modelLink, covers_[pc].modelLink);
      std::vector<int> d;
      if (!dofsBetween(covers_[fc].modelLink, anc, d) ||
          !dofsBetween(covers_[pc].modelLink, anc, d))
        continue;
      if (d.empty() || d.size() > 2) continue;
      PairTable T;
      T.fieldCover = fc;
      T.probeCover = pc;
      T.d0 = d[0];
      T.d1 = d.size() > 1 ? d[1] : -1;
      T.step = options_.tableStep;
      T.lo0 = lower_[T.d0];
      T.hi0 = upper_[T.d0];
      T.n0 = std::max(1, static_cast<int>(std::ceil((T.hi0 - T.lo0) / T.step)));
      if (T.d1 >= 0) {
        T.lo1 = lower_[T.d1];
        T.hi1 = upper_[T.d1];
        T.n1 = std::max(1, static_cast<int>(std::ceil((T.hi1 - T.lo1) / T.step)));
      }
      T.margin = static_cast<float>(options_.tableMargin);
      const double L = lipschitzBelow(fc, anc) + lipschitzBelow(pc, anc);
      // Every configuration of a cell is within step * sqrt(dims) / 2 of its centre.
      const double reach = T.step * std::sqrt(T.d1 >= 0 ? 2.0 : 1.0) / 2;
      const float h = static_cast<float>(L * reach * (1 + 1e-6)) + T.margin +
                      2 * static_cast<float>(options_.padding);
      T.free.assign(static_cast<std::size_t>(T.n0) * T.n1, 0);
      // Exact bounds: |d(q) - d(centre)| <= sum_k rate_k |q_k - centre_k| (rate_k: R_k of both
      // links' paths below the common ancestor), and |q_k - centre_k| <= step / 2 in a cell.
      const bool exact =
          options_.tableExact && exact_ && !exact_->parts[fc].empty() && !exact_->parts[pc].empty();
      double cellReach = 0;
      if (exact) {
        T.lower.assign(T.free.size(), 0.0f);
        T.upper.assign(T.free.size(), INFINITY);
        for (int c : {fc, pc}) {
          const LinkCover& cv = covers_[c];
          for (std::size_t k = 0; k < cv.pathChild.size() && cv.pathChild[k] != anc; ++k) {
            if (cv.pathDof[k] == T.d0 || (T.d1 >= 0 && cv.pathDof[k] == T.d1))
              cellReach += cv.pathR[k] * T.step / 2;
          }
        }
        cellReach = cellReach * (1 + 1e-6) + 1e-7;
      }
      std::vector<double> q(jointIndex_.size(), 0.0);
      long tests = 0;
      for (int a = 0; a < T.n0; ++a) {
        q[T.d0] = T.lo0 + (a + 0.5) * T.step;
        for (int b = 0; b < T.n1; ++b) {
          if (T.d1 >= 0) q[T.d1] = T.lo1 + (b + 0.5) * T.step;
          Pose Xf, Xp;
          if (!relPose(covers_[fc].modelLink, anc, q, Xf) ||
              !relPose(covers_[pc].modelLink, anc, q, Xp))
            continue;
          const Pose X = Xf.inverse() * Xp;
          float Rr[9], tr[3];
          for (int u = 0; u < 3; ++u) {
            for (int v = 0; v < 3; ++v)
              Rr[3 * u + v] = static_cast<float>(X.linear()(u, v));
            tr[u] = static_cast<float>(X.translation()(u));
          }
          const std::size_t cell = static_cast<std::size_t>(a) * T.n1 + b;
          T.free[cell] = probeLevels(fc, pc, Rr, tr, h, tests);
          if (!exact) continue;
          if (T.free[cell]) {  // the spheres clear by the margin over the whole cell
            T.lower[cell] = T.margin;
            continue;
          }
          // FCL reports contact as 0 or a negative flag: the distance is 0 then.
          const double dc =
              std::max(0.0, partsDistance(exact_->parts[fc], Xf, exact_->parts[pc], Xp));
          // float rounding toward the conservative side on both bounds.
          T.lower[cell] = static_cast<float>(std::max(0.0, dc - cellReach) * (1 - 1e-6));
          T.upper[cell] = static_cast<float>((dc + cellReach) * (1 + 1e-6) + 1e-7);
        }
      }
      tables_.push_back(std::move(T));
    }
  }
}

int SphereRobot::fieldSideOf(int a, int b) const {
  // The link nearer the root (fewer joints above it); ties: the lower link index.
  auto depth = [&](int c) {
    int d = 0;
    for (int l = covers_[c].modelLink; model_->links[l].parentJoint >= 0;
         l = model_->joints[model_->links[l].parentJoint].parentLink)
      ++d;
    return d;
  };
  const int da = depth(a), db = depth(b);
  if (da != db) return da < db ? a : b;
  return covers_[a].modelLink < covers_[b].modelLink ? a : b;
}

SphereRobot::Field SphereRobot::buildField(const Level& L, int kb, int ke, float cell,
                                           float margin) {
  Field f;
  f.cell = cell;
  f.margin = margin;
  f.slack = f.cell * 0.8660254f * 1.0001f;
  float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  std::vector<int> idx;
  for (int k = kb; k < ke; ++k) {
    for (int i = L.cl[k].begin; i < L.cl[k].end; ++i) {
      idx.push_back(i);
      const float p[3] = {L.x[i], L.y[i], L.z[i]};
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], p[a] - L.r[i]);
        hi[a] = std::max(hi[a], p[a] + L.r[i]);
      }
    }
  }
  for (int a = 0; a < 3; ++a) {
    lo[a] -= f.margin;
    hi[a] += f.margin;
  }
  f.ox = lo[0];
  f.oy = lo[1];
  f.oz = lo[2];
  f.nx = static_cast<int>(std::ceil((hi[0] - lo[0]) / f.cell)) + 1;
  f.ny = static_cast<int>(std::ceil((hi[1] - lo[1]) / f.cell)) + 1;
  f.nz = static_cast<int>(std::ceil((hi[2] - lo[2]) / f.cell)) + 1;
  f.v.assign(static_cast<std::size_t>(f.nx) * f.ny * f.nz, f.margin);
  // Splat: each sphere lowers the nodes within margin of its surface (exact per node).
  for (int i : idx) {
    const float reach = L.r[i] + f.margin;
    const int x0 = std::max(0, static_cast<int>(std::floor((L.x[i] - reach - f.ox) / f.cell)));
    const int x1 =
        std::min(f.nx - 1, static_cast<int>(std::ceil((L.x[i] + reach - f.ox) / f.cell)));
    const int y0 = std::max(0, static_cast<int>(std::floor((L.y[i] - reach - f.oy) / f.cell)));
    const int y1 =
        std::min(f.ny - 1, static_cast<int>(std::ceil((L.y[i] + reach - f.oy) / f.cell)));
    const int z0 = std::max(0, static_cast<int>(std::floor((L.z[i] - reach - f.oz) / f.cell)));
    const int z1 =
        std::min(f.nz - 1, static_cast<int>(std::ceil((L.z[i] + reach - f.oz) / f.cell)));
    for (int z = z0; z <= z1; ++z) {
      const float dz = f.oz + z * f.cell - L.z[i];
      for (int y = y0; y <= y1; ++y) {
        const float dy = f.oy + y * f.cell - L.y[i];
        float* row = f.v.data() + (static_cast<std::size_t>(z) * f.ny + y) * f.nx;
        for (int x = x0; x <= x1; ++x) {
          const float dx = f.ox + x * f.cell - L.x[i];
          const float d = std::sqrt(dx * dx + dy * dy + dz * dz) - L.r[i];
          row[x] = std::min(row[x], d);
        }
      }
    }
  }
  return f;
}

std::vector<Sphere> SphereRobot::linkSpheres(int modelLink) const {
  std::vector<Sphere> out;
  if (modelLink < 0 || modelLink >= static_cast<int>(coverOfLink_.size())) return out;
  const int c = coverOfLink_[modelLink];
  if (c < 0) return out;
  for (int k = covers_[c].clusterBegin; k < covers_[c].clusterEnd; ++k) {
    for (int i = cl_[k].begin; i < cl_[k].end; ++i)
      out.push_back({Vec3(x_[i], y_[i], z_[i]), r_[i]});
  }
  return out;
}

double SphereRobot::lipschitzBelow(int c, int ancestor) const {
  const LinkCover& cv = covers_[c];
  double sumSq = 0;
  for (std::size_t k = 0; k < cv.pathChild.size(); ++k) {
    if (cv.pathChild[k] == ancestor) break;
    sumSq += cv.pathR[k] * cv.pathR[k];
  }
  return std::sqrt(sumSq);
}

int SphereRobot::commonAncestor(int a, int b) const {
  const Model& m = *model_;
  std::vector<char> up(m.links.size(), 0);
  for (int l = a; l >= 0;) {
    up[l] = 1;
    const int j = m.links[l].parentJoint;
    l = j < 0 ? -1 : m.joints[j].parentLink;
  }
  for (int l = b; l >= 0;) {
    if (up[l]) return l;
    const int j = m.links[l].parentJoint;
    l = j < 0 ? -1 : m.joints[j].parentLink;
  }
  return -1;
}

long SphereRobot::PairTable::cellOf(double v0, double v1) const {
  if (!(v0 >= lo0 && v0 <= hi0)) return -1;
  if (d1 >= 0 && !(v1 >= lo1 && v1 <= hi1)) return -1;
  const int i0 = std::min(n0 - 1, static_cast<int>((v0 - lo0) / step));
  const int i1 = d1 < 0 ? 0 : std::min(n1 - 1, static_cast<int>((v1 - lo1) / step));
  return static_cast<long>(i0) * n1 + i1;
}

std::vector<std::vector<Vec3>> SphereRobot::hullPieces(int modelLink) const {
  std::vector<std::vector<Vec3>> out;
  if (modelLink < 0 || modelLink >= static_cast<int>(coverOfLink_.size())) return out;
  const int c = coverOfLink_[modelLink];
  if (c < 0 || c >= static_cast<int>(hulls_.size())) return out;
  const HullPoints& H = hulls_[c];
  for (std::size_t k = 0; k + 1 < H.begin.size(); ++k) {
    out.emplace_back();
    for (int i = H.begin[k]; i < H.begin[k + 1]; ++i)
      out.back().emplace_back(H.px[i], H.py[i], H.pz[i]);
  }
  return out;
}

double SphereRobot::hullConcavity(int modelLink) const {
  if (modelLink < 0 || modelLink >= static_cast<int>(coverOfLink_.size())) return 0.0;
  const int c = coverOfLink_[modelLink];
  if (c < 0 || c >= static_cast<int>(hulls_.size())) return 0.0;
  return hulls_[c].concavity;
}

int SphereRobot::hullPointCount(int modelLink) const {
  if (modelLink < 0 || modelLink >= static_cast<int>(coverOfLink_.size())) return 0;
  const int c = coverOfLink_[modelLink];
  if (c < 0 || c >= static_cast<int>(hulls_.size())) return 0;
  return static_cast<int>(hulls_[c].x.size());
}

std::pair<int, int> SphereRobot::pairTableLinks(int t) const {
  if (t < 0 || t >= static_cast<int>(tables_.size())) return {-1, -1};
  return {covers_[tables_[t].fieldCover].modelLink, covers_[tables_[t].probeCover].modelLink};
}

bool SphereRobot::pairTableBounds(int t, const double* q, double& lower, double& upper) const {
  if (t < 0 || t >= static_cast<int>(tables_.size()) || !q) return false;
  const PairTable& T = tables_[t];
  const long cell = T.cellOf(q[T.d0], T.d1 >= 0 ? q[T.d1] : 0.0);
  if (cell < 0) return false;
  if (!T.lower.empty()) {
    lower = T.lower[cell];
    upper = T.upper[cell];
  } else {
    lower = T.free[cell] ? T.margin : 0.0;
    upper = INFINITY;
  }
  return true;
}

double SphereRobot::lipschitz(int modelLink) const {
  if (modelLink < 0 || modelLink >= static_cast<int>(coverOfLink_.size())) return 0;
  const int c = coverOfLink_[modelLink];
  return c < 0 ? 0.0 : covers_[c].lipschitz;
}

// ---------------------------------------------------------------------------------------------

SphereProblem::SphereProblem(std::shared_ptr<const SphereRobot> robot, const CollisionScene& scene,
                             const RobotState& base, const AllowedMatrix* allowed)
    : robot_(std::move(robot)) {
  if (!robot_) throw Error(ErrorCode::kInvalidArgument, kSource, "robot", "null");
  const SphereRobot& R = *robot_;
  const Model& m = R.model();
  bool same = scene.robot().links.size() == m.links.size() &&
              scene.robot().joints.size() == m.joints.size();
  for (std::size_t i = 0; same && i < m.links.size(); ++i)
    same = scene.robot().links[i].name == m.links[i].name;
  if (!same) {
    throw Error(ErrorCode::kInvalidArgument, kSource, "scene",
                "its robot is not the model the sphere robot was built for");
  }
  scene.validate(base, kSource);
  X_.resize(m.links.size());
  scene.kinematics().linkPoses(base, X_.data());
  stepConst_.reserve(R.steps_.size());
  for (const SphereRobot::Step& s : R.steps_) {
    Pose T = s.X_ParentJoint;
    if (s.dofIndex < 0) {  // constant motion: non-group movable joints at the base state
      const Joint& j = m.joints[s.joint];
      if (j.qIndex >= 0 || j.mimicJoint) {
        // The scene's kinematics already resolved it: X_parent^-1 * X_child at the base state.
        T = X_[s.parent].inverse() * X_[s.child];
      }
    }
    stepConst_.push_back(T);
  }
  // Environment primitives.
  std::shared_ptr<ChainSphereExact> exactPrims;
  FclMeshCache fclCache;
  if (R.exact_) exactPrims = std::make_shared<ChainSphereExact>();
  for (std::size_t o = 0; o < scene.objects().size(); ++o) {
    const SceneObject& obj = scene.objects()[o];
    objectNames_.push_back(obj.name);
    for (const Geometry& g : obj.geometries) {
      const Pose X = obj.X_MapObject * g.X_LinkGeom;
      Prim p;
      p.object = static_cast<int>(o);
      p.cx = static_cast<float>(X.translation().x());
      p.cy = static_cast<float>(X.translation().y());
      p.cz = static_cast<float>(X.translation().z());
      const Mat3 Rm = X.linear();
      float* rr[9] = {&p.r00, &p.r01, &p.r02, &p.r10, &p.r11, &p.r12, &p.r20, &p.r21, &p.r22};
      for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b)
          *rr[3 * a + b] = static_cast<float>(Rm(a, b));
      }
      const Shape& sh = g.shape;
      switch (sh.type) {
        case ShapeType::kBox:
          p.type = 0;
          p.hx = static_cast<float>(sh.size.x() / 2);
          p.hy = static_cast<float>(sh.size.y() / 2);
          p.hz = static_cast<float>(sh.size.z() / 2);
          p.bound = static_cast<float>(sh.size.norm() / 2);
          break;
        case ShapeType::kSphere:
          p.type = 1;
          p.hx = p.hy = p.hz = static_cast<float>(sh.radius);
          p.bound = static_cast<float>(sh.radius);
          break;
        case ShapeType::kCylinder:
        case ShapeType::kCapsule:
          p.type = sh.type == ShapeType::kCylinder ? 2 : 3;
          p.hx = p.hy = static_cast<float>(sh.radius);
          p.hz = static_cast<float>(sh.length / 2);
          p.bound = static_cast<float>(std::hypot(sh.radius, sh.length / 2) +
                                       (p.type == 3 ? sh.radius : 0.0));
          break;
        case ShapeType::kMesh:
          throw Error(ErrorCode::kUnsupported, kSource, "object '" + obj.name + "'",
                      "environment meshes are not modelled by the fast checker (primitives only)");
      }
      p.bound = p.bound * 1.0001f + 1e-5f;
      prims_.push_back(p);
      {
        ConvexShape cs;
        cs.R = X.linear();
        cs.t = X.translation();
        switch (sh.type) {
          case ShapeType::kBox:
            cs.type = ConvexShape::Type::kBox;
            cs.half = sh.size / 2;
            break;
          case ShapeType::kSphere:
            cs.type = ConvexShape::Type::kSphere;
            cs.half = Vec3(sh.radius, sh.radius, sh.radius);
            break;
          default:
            cs.type = sh.type == ShapeType::kCylinder ? ConvexShape::Type::kCylinder
                                                      : ConvexShape::Type::kCapsule;
            cs.half = Vec3(sh.radius, sh.radius, sh.length / 2);
            break;
        }
        primShapes_.push_back(cs);
      }
      if (exactPrims) {
        ChainSphereExact::Part part;
        part.geometry = makeFclGeometry(sh, fclCache);
        part.X = X;
        part.Xinv = X.inverse();
        if (sh.type == ShapeType::kBox) {
          part.solid = 0;
          part.half = sh.size / 2;
        } else if (sh.type == ShapeType::kCylinder) {
          part.solid = 2;
          part.half = Vec3(sh.radius, sh.radius, sh.length / 2);
        }
        exactPrims->parts.push_back({std::move(part)});
      }
    }
  }
  exactPrims_ = std::move(exactPrims);
  // Checked pairs.
  auto sceneLink = [&](int modelLink) { return scene.findRobotLink(m.links[modelLink].name); };
  linkPrims_.resize(R.covers_.size());
  for (std::size_t c = 0; c < R.covers_.size(); ++c) {
    if (!R.covers_[c].moving) continue;
    movingCovers_.push_back(static_cast<int>(c));
    const auto sl = sceneLink(R.covers_[c].modelLink);
    for (std::size_t p = 0; p < prims_.size(); ++p) {
      if (sl && allowed && allowed->robotObject(*sl, prims_[p].object)) continue;
      linkPrims_[c].push_back(static_cast<int>(p));
    }
  }
  for (const auto& [a, b] : scene.selfPairs()) {
    int ca = R.coverOfLink_[scene.robotLinks()[a].link];
    int cb = R.coverOfLink_[scene.robotLinks()[b].link];
    if (ca < 0 || cb < 0) continue;
    if (!R.covers_[ca].moving) std::swap(ca, cb);
    if (!R.covers_[ca].moving) continue;  // constant pair: the start state's exact check
    if (allowed && allowed->robotRobot(a, b)) continue;
    // Joints above the common ancestor move both links rigidly: only the ones below count.
    const int anc = R.commonAncestor(R.covers_[ca].modelLink, R.covers_[cb].modelLink);
    const float la = static_cast<float>(R.lipschitzBelow(ca, anc));
    const float lb = R.covers_[cb].moving ? static_cast<float>(R.lipschitzBelow(cb, anc)) : 0.0f;
    // Probe the link without a field against the one with a field.
    int probe = ca, fieldSide = cb;
    if (R.fieldOfCover_[fieldSide] < 0 && R.fieldOfCover_[probe] >= 0) std::swap(probe, fieldSide);
    const bool useField = R.fieldOfCover_[fieldSide] >= 0;
    int table = -1;
    for (std::size_t t = 0; t < R.tables_.size(); ++t) {
      if (R.tables_[t].fieldCover == fieldSide && R.tables_[t].probeCover == probe)
        table = static_cast<int>(t);
    }
    // Per group joint k below anc: R_k of both links summed (the pair's distance changes by at
    // most sum_k rate_k |dq_k|).
    std::map<int, double> rateOf;
    for (int c : {probe, fieldSide}) {
      const SphereRobot::LinkCover& cv = R.covers_[c];
      for (std::size_t k = 0; k < cv.pathChild.size() && cv.pathChild[k] != anc; ++k) {
        if (cv.pathDof[k] >= 0) rateOf[cv.pathDof[k]] += cv.pathR[k];
      }
    }
    std::vector<int> dofs;
    std::vector<double> rates;
    for (const auto& [k, r] : rateOf) {
      dofs.push_back(k);
      rates.push_back(r);
    }
    selfPairs_.push_back(
        {probe, fieldSide, useField, la, lb, table, anc, std::move(dofs), std::move(rates)});
  }
  ls_.resize(R.covers_.size());
  for (std::size_t c = 0; c < R.covers_.size(); ++c) {
    if (R.covers_[c].moving) continue;
    const Pose& P = X_[R.covers_[c].modelLink];
    LinkState& s = ls_[c];
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b)
        s.R[3 * a + b] = static_cast<float>(P.linear()(a, b));
      s.t[a] = static_cast<float>(P.translation()(a));
    }
  }
  sampleScratch_.resize(static_cast<std::size_t>(R.dof()));
  coverDofs_.resize(R.covers_.size());
  coverRates_.resize(R.covers_.size());
  for (std::size_t c = 0; c < R.covers_.size(); ++c) {
    const SphereRobot::LinkCover& cv = R.covers_[c];
    for (std::size_t k = 0; k < cv.pathDof.size(); ++k) {
      if (cv.pathDof[k] < 0) continue;
      coverDofs_[c].push_back(cv.pathDof[k]);
      coverRates_[c].push_back(cv.pathR[k]);
    }
  }
  primWarm_.assign(R.covers_.size() * prims_.size(), Vec3::Zero());
  pairWarm_.assign(selfPairs_.size(), Vec3::Zero());
  if (R.options_.exactCacheSlots > 0) {
    primMemory_.resize(R.covers_.size() * prims_.size());
    pairMemory_.resize(R.covers_.size() * R.covers_.size());
  }
  setDirection(nullptr);
}

void SphereProblem::setDirection(const double* u) {
  const SphereRobot& R = *robot_;
  coverRate_.assign(R.covers_.size(), 0.0f);
  pairRate_.assign(selfPairs_.size(), 0.0f);
  // sum over the group joints on the path (below `anc`) of R_k |u_k|; L2 bound without u.
  auto rate = [&](int c, int anc) {
    if (!u) return R.lipschitzBelow(c, anc);
    const SphereRobot::LinkCover& cv = R.covers_[c];
    double r = 0;
    for (std::size_t k = 0; k < cv.pathChild.size(); ++k) {
      if (cv.pathChild[k] == anc) break;
      const int d = cv.pathDof[k];
      if (d >= 0) r += cv.pathR[k] * std::abs(u[d]);
    }
    return r;
  };
  for (int c : movingCovers_)
    coverRate_[c] = static_cast<float>(rate(c, -1) * (1 + 1e-6));
  for (std::size_t i = 0; i < selfPairs_.size(); ++i) {
    const SelfPair& sp = selfPairs_[i];
    double r = rate(sp.a, sp.anc);
    if (R.covers_[sp.b].moving) r += rate(sp.b, sp.anc);
    pairRate_[i] = static_cast<float>(r * (1 + 1e-6));
  }
}

void SphereProblem::computePoses(const double* q) {
  const SphereRobot& R = *robot_;
  for (std::size_t i = 0; i < R.steps_.size(); ++i) {
    const SphereRobot::Step& s = R.steps_[i];
    Pose T = X_[s.parent] * stepConst_[i];
    if (s.dofIndex >= 0) {
      const double v = q[s.dofIndex];
      if (s.prismatic) {
        T.translation() += T.linear() * (s.axis * v);
      } else if (s.axisZ) {
        const double c = std::cos(v), sn = std::sin(v);
        const Vec3 c0 = T.linear().col(0), c1 = T.linear().col(1);
        T.linear().col(0) = c * c0 + sn * c1;
        T.linear().col(1) = c * c1 - sn * c0;
      } else {
        T.linear() = T.linear() * Eigen::AngleAxisd(v, s.axis).toRotationMatrix();
      }
    }
    X_[s.child] = T;
  }
  for (int c : movingCovers_) {
    const Pose& P = X_[R.covers_[c].modelLink];
    LinkState& st = ls_[c];
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b)
        st.R[3 * a + b] = static_cast<float>(P.linear()(a, b));
      st.t[a] = static_cast<float>(P.translation()(a));
    }
  }
}

namespace {

// Squared distance from a point (world) to a primitive, minus nothing: callers compare with r^2
// (box, cylinder) or fold the primitive's own radius in (sphere, capsule).
struct PrimView {
  int type;
  float cx, cy, cz, r00, r01, r02, r10, r11, r12, r20, r21, r22, hx, hy, hz;
};

// True when the sphere (x, y, z, r) touches the primitive.
inline bool sphereHits(const PrimView& p, float x, float y, float z, float r) {
  const float dx = x - p.cx, dy = y - p.cy, dz = z - p.cz;
  // local = R^T d
  const float lx = p.r00 * dx + p.r10 * dy + p.r20 * dz;
  const float ly = p.r01 * dx + p.r11 * dy + p.r21 * dz;
  const float lz = p.r02 * dx + p.r12 * dy + p.r22 * dz;
  switch (p.type) {
    case 0: {
      const float qx = std::max(std::abs(lx) - p.hx, 0.0f);
      const float qy = std::max(std::abs(ly) - p.hy, 0.0f);
      const float qz = std::max(std::abs(lz) - p.hz, 0.0f);
      return qx * qx + qy * qy + qz * qz <= r * r;
    }
    case 1: {
      const float rr = r + p.hx;
      return lx * lx + ly * ly + lz * lz <= rr * rr;
    }
    case 2: {
      const float dr = std::max(std::sqrt(lx * lx + ly * ly) - p.hx, 0.0f);
      const float qz = std::max(std::abs(lz) - p.hz, 0.0f);
      return dr * dr + qz * qz <= r * r;
    }
    default: {
      const float qz = std::max(std::abs(lz) - p.hz, 0.0f);
      const float rr = r + p.hx;
      return lx * lx + ly * ly + qz * qz <= rr * rr;
    }
  }
}

// Any of the spheres [b, e) (link frame SoA, transformed by R, t; radii + h) touches p.
template <int Type>
inline bool anyHits(const PrimView& p, const float* X, const float* Y, const float* Z,
                    const float* Rad, int b, int e, const float* R, const float* t, float h) {
  bool hit = false;
  for (int i = b; i < e; ++i) {
    const float x = R[0] * X[i] + R[1] * Y[i] + R[2] * Z[i] + t[0];
    const float y = R[3] * X[i] + R[4] * Y[i] + R[5] * Z[i] + t[1];
    const float z = R[6] * X[i] + R[7] * Y[i] + R[8] * Z[i] + t[2];
    const float r = Rad[i] + h;
    const float dx = x - p.cx, dy = y - p.cy, dz = z - p.cz;
    const float lx = p.r00 * dx + p.r10 * dy + p.r20 * dz;
    const float ly = p.r01 * dx + p.r11 * dy + p.r21 * dz;
    const float lz = p.r02 * dx + p.r12 * dy + p.r22 * dz;
    float d2, rr;
    if constexpr (Type == 0) {
      const float qx = std::max(std::abs(lx) - p.hx, 0.0f);
      const float qy = std::max(std::abs(ly) - p.hy, 0.0f);
      const float qz = std::max(std::abs(lz) - p.hz, 0.0f);
      d2 = qx * qx + qy * qy + qz * qz;
      rr = r;
    } else if constexpr (Type == 1) {
      d2 = lx * lx + ly * ly + lz * lz;
      rr = r + p.hx;
    } else if constexpr (Type == 2) {
      const float dr = std::max(std::sqrt(lx * lx + ly * ly) - p.hx, 0.0f);
      const float qz = std::max(std::abs(lz) - p.hz, 0.0f);
      d2 = dr * dr + qz * qz;
      rr = r;
    } else {
      const float qz = std::max(std::abs(lz) - p.hz, 0.0f);
      d2 = lx * lx + ly * ly + qz * qz;
      rr = r + p.hx;
    }
    hit |= d2 <= rr * rr;
  }
  return hit;
}

inline void toWorld(const float* R, const float* t, float x, float y, float z, float& wx, float& wy,
                    float& wz) {
  wx = R[0] * x + R[1] * y + R[2] * z + t[0];
  wy = R[3] * x + R[4] * y + R[5] * z + t[1];
  wz = R[6] * x + R[7] * y + R[8] * z + t[2];
}

}  // namespace

namespace {

// Any sphere of clusters [kb, ke) of a level (link frame; world pose R, t; radii + h) touches p.
bool levelHits(const PrimView& p, const std::vector<SphereRobot::Cluster>& cl, const float* X,
               const float* Y, const float* Z, const float* Rad, int kb, int ke, const float* R,
               const float* t, float h, long& tests) {
  for (int k = kb; k < ke; ++k) {
    const SphereRobot::Cluster& c = cl[k];
    float cx, cy, cz;
    toWorld(R, t, c.x, c.y, c.z, cx, cy, cz);
    if (!sphereHits(p, cx, cy, cz, c.r + h)) continue;
    tests += c.end - c.begin;
    bool hit = false;
    switch (p.type) {
      case 0: hit = anyHits<0>(p, X, Y, Z, Rad, c.begin, c.end, R, t, h); break;
      case 1: hit = anyHits<1>(p, X, Y, Z, Rad, c.begin, c.end, R, t, h); break;
      case 2: hit = anyHits<2>(p, X, Y, Z, Rad, c.begin, c.end, R, t, h); break;
      default: hit = anyHits<3>(p, X, Y, Z, Rad, c.begin, c.end, R, t, h); break;
    }
    if (hit) return true;
  }
  return false;
}

PrimView viewOf(const auto& pr) {
  return PrimView{pr.type, pr.cx,  pr.cy,  pr.cz,  pr.r00, pr.r01, pr.r02, pr.r10,
                  pr.r11,  pr.r12, pr.r20, pr.r21, pr.r22, pr.hx,  pr.hy,  pr.hz};
}

}  // namespace

bool SphereProblem::fineFree(int c, int pi, float h) {
  const SphereRobot& R = *robot_;
  const SphereRobot::LinkCover& cv = R.covers_[c];
  if (cv.fineEnd <= cv.fineBegin) return false;
  const SphereRobot::Level& F = R.fine_;
  return !levelHits(viewOf(prims_[pi]), F.cl, F.x.data(), F.y.data(), F.z.data(), F.r.data(),
                    cv.fineBegin, cv.fineEnd, ls_[c].R, ls_[c].t, h, stats_.sphereTests);
}

bool SphereProblem::linkVsPrims(int c, float h) {
  const SphereRobot& R = *robot_;
  const SphereRobot::LinkCover& cv = R.covers_[c];
  const LinkState& st = ls_[c];
  float bx, by, bz;
  toWorld(st.R, st.t, cv.bx, cv.by, cv.bz, bx, by, bz);
  for (int pi : linkPrims_[c]) {
    const Prim& pr = prims_[pi];
    const float dx = bx - pr.cx, dy = by - pr.cy, dz = bz - pr.cz;
    const float reach = cv.br + h + pr.bound;
    if (dx * dx + dy * dy + dz * dz > reach * reach) continue;
    const PrimView p = viewOf(pr);
    if (!sphereHits(p, bx, by, bz, cv.br + h)) continue;
    // The link's hull (exact within the mesh's concavity, warm-started GJK) before the coarse
    // spheres: near an object it usually decides alone.
    if (hullPrimFree(c, pi, h)) continue;
    if (!levelHits(p, R.cl_, R.x_.data(), R.y_.data(), R.z_.data(), R.r_.data(), cv.clusterBegin,
                   cv.clusterEnd, st.R, st.t, h, stats_.sphereTests))
      continue;
    if (cheap_) return true;
    // The coarse cover touches: the fine cover, then the exact geometry, decide.
    if (fineFree(c, pi, h)) continue;
    if (!exactPrimFree(c, pi, h)) return true;
  }
  return false;
}

namespace {

// A point (the solid's frame) inside a box / the cylinder's enclosing prism (tested against
// the prism's circumscribed cylinder: a superset, so a piece near the prism counts as inside).
bool insideSolid(const ChainSphereExact::Part& b, const Vec3& p) {
  if (b.solid == 0)
    return std::abs(p.x()) <= b.half.x() && std::abs(p.y()) <= b.half.y() &&
           std::abs(p.z()) <= b.half.z();
  const double R = b.half.x() / std::cos(std::numbers::pi / 32) * (1 + 1e-9);
  return std::abs(p.z()) <= b.half.z() && p.x() * p.x() + p.y() * p.y() <= R * R;
}

double partsDistance(const std::vector<ChainSphereExact::Part>& A, const Pose& XA,
                     const std::vector<ChainSphereExact::Part>& B, const Pose& XB,
                     long* containment) {
  double best = INFINITY;
  fcl::DistanceRequestd req;
  for (const auto& a : A) {
    const Pose Ta = XA * a.X;
    for (const auto& b : B) {
      fcl::DistanceResultd res;
      if (a.mesh && b.solid >= 0) {
        if (!b.surface) b.surface = solidSurface(b.solid, b.half);
        // Surface to surface, then the solid: a piece of the mesh entirely inside the solid
        // leaves the surfaces apart but collides.
        fcl::distance(a.geometry.get(), Ta, b.surface.get(), XB * b.X, req, res);
        if (res.min_distance > 0) {
          const Pose M = b.Xinv * XB.inverse() * Ta;
          for (const Vec3& p : a.pieces) {
            if (insideSolid(b, M * p)) {
              res.min_distance = 0;
              if (containment) ++*containment;
              break;
            }
          }
        }
      } else {
        fcl::distance(a.geometry.get(), Ta, b.geometry.get(), XB * b.X, req, res);
      }
      best = std::min(best, res.min_distance);
      if (best <= 0) return best;
    }
  }
  return best;
}

}  // namespace

int SphereProblem::recallExact(ExactMemory& m, float h, const std::vector<int>& dofs,
                               const std::vector<double>& rates) {
  const int n = dof();
  const double* q = curQ_;
  if (!q) return -1;
  const double hh = static_cast<double>(h);
  const std::size_t nd = dofs.size();
  for (int s = 0; s < m.count; ++s) {
    const double* q0 = m.q.data() + static_cast<std::size_t>(s) * n;
    // Along the straight joint path q0 -> q a point moves at most sum_k R_k |dq_k| (weighted
    // L1; never more than the L2 bound L |dq| by Cauchy-Schwarz).
    double reach = 0;
    for (std::size_t i = 0; i < nd; ++i)
      reach += rates[i] * std::abs(q[dofs[i]] - q0[dofs[i]]);
    // A hair of slack for rounding: the answer must stay conservative.
    reach = reach * (1 + 1e-6) + 1e-9;
    if (m.d[s] - reach > hh) return 1;
    if (m.d[s] + reach <= hh) return 0;
  }
  return -1;
}

void SphereProblem::recordExact(ExactMemory& m, double d) {
  const int slots = robot_->options_.exactCacheSlots;
  if (slots <= 0 || !curQ_) return;
  const int n = dof();
  if (m.d.empty()) {
    m.q.resize(static_cast<std::size_t>(slots) * n);
    m.d.resize(static_cast<std::size_t>(slots));
  }
  std::copy(curQ_, curQ_ + n, m.q.data() + static_cast<std::size_t>(m.next) * n);
  // FCL reports contact as 0 or a negative value (a flag, not a depth): the distance is 0.
  m.d[m.next] = std::max(d, 0.0);
  m.next = (m.next + 1) % slots;
  m.count = std::min(m.count + 1, slots);
}

bool SphereProblem::vertexWithin(int c, int p, float h) const {
  const ChainSphereExact::Vertices& V = robot_->exact_->vertices[c];
  const int n = static_cast<int>(V.x.size());
  if (n == 0) return false;
  const PrimView pv = viewOf(prims_[p]);
  // Vertex -> primitive frame in one transform: M = Rp^T Rl, m = Rp^T (tl - cp).
  const LinkState& st = ls_[c];
  const float P[9] = {pv.r00, pv.r01, pv.r02, pv.r10, pv.r11, pv.r12, pv.r20, pv.r21, pv.r22};
  float M[9], mt[3];
  const float dt[3] = {st.t[0] - pv.cx, st.t[1] - pv.cy, st.t[2] - pv.cz};
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b)
      M[3 * a + b] = P[a] * st.R[b] + P[3 + a] * st.R[3 + b] + P[6 + a] * st.R[6 + b];
    mt[a] = P[a] * dt[0] + P[3 + a] * dt[1] + P[6 + a] * dt[2];
  }
  const float* X = V.x.data();
  const float* Y = V.y.data();
  const float* Z = V.z.data();
  bool hit = false;
  // Blocks of 64 vertices (vectorized), stopping after the first block with a hit.
  for (int b0 = 0; b0 < n && !hit; b0 += 64) {
    const int b1 = std::min(n, b0 + 64);
    for (int i = b0; i < b1; ++i) {
      const float lx = M[0] * X[i] + M[1] * Y[i] + M[2] * Z[i] + mt[0];
      const float ly = M[3] * X[i] + M[4] * Y[i] + M[5] * Z[i] + mt[1];
      const float lz = M[6] * X[i] + M[7] * Y[i] + M[8] * Z[i] + mt[2];
      float d2, rr;
      switch (pv.type) {
        case 0: {
          const float qx = std::max(std::abs(lx) - pv.hx, 0.0f);
          const float qy = std::max(std::abs(ly) - pv.hy, 0.0f);
          const float qz = std::max(std::abs(lz) - pv.hz, 0.0f);
          d2 = qx * qx + qy * qy + qz * qz;
          rr = h;
          break;
        }
        case 1:
          d2 = lx * lx + ly * ly + lz * lz;
          rr = h + pv.hx;
          break;
        case 2: {
          const float dr = std::max(std::sqrt(lx * lx + ly * ly) - pv.hx, 0.0f);
          const float qz = std::max(std::abs(lz) - pv.hz, 0.0f);
          d2 = dr * dr + qz * qz;
          rr = h;
          break;
        }
        default: {
          const float qz = std::max(std::abs(lz) - pv.hz, 0.0f);
          d2 = lx * lx + ly * ly + qz * qz;
          rr = h + pv.hx;
          break;
        }
      }
      hit |= d2 <= rr * rr;
    }
  }
  return hit;
}

bool SphereProblem::exactPrimFree(int c, int p, float h) {
  if (!exactPrims_) return false;
  const SphereRobot& R = *robot_;
  // A vertex of the link within h of the object: not free, and no FCL needed.
  if (R.options_.vertexShortcut && vertexWithin(c, p, h)) {
    ++stats_.vertexBlocks;
    return false;
  }
  ExactMemory* mem = nullptr;
  if (R.options_.exactCacheSlots > 0) {
    mem = &primMemory_[static_cast<std::size_t>(c) * prims_.size() + p];
    const int known = recallExact(*mem, h, coverDofs_[c], coverRates_[c]);
    if (known >= 0) {
      ++stats_.exactCacheHits;
      return known == 1;
    }
  }
  ++stats_.exactQueries;
  const auto t0 = std::chrono::steady_clock::now();
  const double d =
      partsDistance(R.exact_->parts[c], X_[R.covers_[c].modelLink], exactPrims_->parts[p],
                    Pose::Identity(), &stats_.containmentBlocks);
  stats_.exactSeconds +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (mem) recordExact(*mem, d);
  const bool free = d > static_cast<double>(h);
  stats_.exactRescues += free;
  return free;
}

ConvexShape SphereProblem::hullOf(int c) const {
  const SphereRobot::HullPoints& H = robot_->hulls_[c];
  const Pose& X = X_[robot_->covers_[c].modelLink];
  ConvexShape s;
  s.type = ConvexShape::Type::kPoints;
  s.R = X.linear();
  s.t = X.translation();
  s.px = H.x.data();
  s.py = H.y.data();
  s.pz = H.z.data();
  s.count = static_cast<int>(H.x.size());
  return s;
}

ConvexShape SphereProblem::pieceOf(int c, int k) const {
  const SphereRobot::HullPoints& H = robot_->hulls_[c];
  ConvexShape s = hullOf(c);
  const int b = H.begin[k];
  s.px = H.px.data() + b;
  s.py = H.py.data() + b;
  s.pz = H.pz.data() + b;
  s.count = H.begin[k + 1] - b;
  return s;
}

bool SphereProblem::piecesFree(int c, const ConvexShape& other, const Vec3& inside, double h,
                               Vec3 warm) {
  const SphereRobot::HullPoints& H = robot_->hulls_[c];
  if (H.begin.size() < 2) {
    return convexDistance(hullOf(c), other, h, h, 64, &warm).lower > h;
  }
  // `inside` outside the whole hull (so outside the link's solid): the other side, a convex set
  // that meets no piece (so not the surface), lies outside the solid altogether.
  ConvexShape pt;
  pt.type = ConvexShape::Type::kPoints;
  pt.t = inside;
  const double zero = 0.0;
  pt.px = pt.py = pt.pz = &zero;
  pt.count = 1;
  if (!(convexDistance(hullOf(c), pt, 0.0, -1.0, 64).lower > 0.0)) return false;
  const int pieces = static_cast<int>(H.begin.size()) - 1;
  for (int k = 0; k < pieces; ++k) {
    Vec3 w = warm;
    if (!(convexDistance(pieceOf(c, k), other, h, h, 64, &w).lower > h)) return false;
  }
  return true;
}

bool SphereProblem::hullPrimFree(int c, int p, float h) {
  const SphereRobot::HullPoints& H = robot_->hulls_[c];
  if (H.x.empty()) return false;
  ++stats_.hullTests;
  // Stop as soon as the hull is proven beyond h, or found within h (the mesh may still be
  // free: the finer tiers decide).
  const double hh = static_cast<double>(h);
  Vec3& warm = primWarm_[static_cast<std::size_t>(c) * prims_.size() + p];
  const ConvexBounds b = convexDistance(hullOf(c), primShapes_[p], hh, hh, 64, &warm);
  bool free = b.lower > hh;
  stats_.hullFree += free;
  if (!free && !H.begin.empty()) {
    ++stats_.pieceTests;
    const Prim& pr = prims_[p];
    free = piecesFree(c, primShapes_[p], Vec3(pr.cx, pr.cy, pr.cz), hh, warm);
    stats_.pieceFree += free;
  }
  return free;
}

bool SphereProblem::hullPairFree(int pair, float h) {
  const SelfPair& sp = selfPairs_[pair];
  const SphereRobot::HullPoints &A = robot_->hulls_[sp.a], &B = robot_->hulls_[sp.b];
  if (A.x.empty() || B.x.empty()) return false;
  ++stats_.hullTests;
  const double hh = static_cast<double>(h);
  const ConvexBounds b = convexDistance(hullOf(sp.a), hullOf(sp.b), hh, hh, 64, &pairWarm_[pair]);
  bool free = b.lower > hh;
  stats_.hullFree += free;
  if (free || (A.begin.empty() && B.begin.empty())) return free;
  // Pieces of one side against the other's whole hull: a vertex of each side outside the
  // other's hull keeps either solid from enclosing the other.
  ++stats_.pieceTests;
  const ConvexShape ha = hullOf(sp.a), hb = hullOf(sp.b);
  const Vec3 va = ha.R * Vec3(A.x[0], A.y[0], A.z[0]) + ha.t;
  const Vec3 vb = hb.R * Vec3(B.x[0], B.y[0], B.z[0]) + hb.t;
  if (!A.begin.empty() && !B.begin.empty()) {
    // Both have pieces: every piece pair, and the two containment points.
    ConvexShape pt;
    pt.type = ConvexShape::Type::kPoints;
    const double zero = 0.0;
    pt.px = pt.py = pt.pz = &zero;
    pt.count = 1;
    pt.t = vb;
    if (!(convexDistance(ha, pt, 0.0, -1.0, 64).lower > 0.0)) return false;
    pt.t = va;
    if (!(convexDistance(hb, pt, 0.0, -1.0, 64).lower > 0.0)) return false;
    const int na = static_cast<int>(A.begin.size()) - 1, nb = static_cast<int>(B.begin.size()) - 1;
    for (int i = 0; i < na; ++i)
      for (int j = 0; j < nb; ++j) {
        Vec3 w = pairWarm_[pair];
        if (!(convexDistance(pieceOf(sp.a, i), pieceOf(sp.b, j), hh, hh, 64, &w).lower > hh))
          return false;
      }
    free = true;
  } else if (!A.begin.empty()) {
    free = piecesFree(sp.a, hb, vb, hh, pairWarm_[pair]);
  } else {
    free = piecesFree(sp.b, ha, va, hh, -pairWarm_[pair]);
  }
  stats_.pieceFree += free;
  return free;
}

bool SphereProblem::exactPairFree(int pair, float h) {
  if (!exactPrims_) return false;
  const SphereRobot& R = *robot_;
  const SelfPair& sp = selfPairs_[pair];
  const int a = sp.a, b = sp.b;
  ExactMemory* mem = nullptr;
  if (R.options_.exactCacheSlots > 0) {
    mem = &pairMemory_[static_cast<std::size_t>(a) * R.covers_.size() + b];
    const int known = recallExact(*mem, h, sp.dofs, sp.rates);
    if (known >= 0) {
      ++stats_.exactCacheHits;
      return known == 1;
    }
  }
  ++stats_.exactQueries;
  const auto t0 = std::chrono::steady_clock::now();
  const double d = partsDistance(R.exact_->parts[a], X_[R.covers_[a].modelLink], R.exact_->parts[b],
                                 X_[R.covers_[b].modelLink]);
  stats_.exactSeconds +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (mem) recordExact(*mem, d);
  const bool free = d > static_cast<double>(h);
  stats_.exactRescues += free;
  return free;
}

bool SphereProblem::pairFree(int a, int b, float h) {
  const float ha = h, hb = 0.0f;
  const SphereRobot& R = *robot_;
  const SphereRobot::LinkCover &A = R.covers_[a], &B = R.covers_[b];
  const LinkState &sa = ls_[a], &sb = ls_[b];
  float ax, ay, az, bx, by, bz;
  toWorld(sa.R, sa.t, A.bx, A.by, A.bz, ax, ay, az);
  toWorld(sb.R, sb.t, B.bx, B.by, B.bz, bx, by, bz);
  {
    const float dx = ax - bx, dy = ay - by, dz = az - bz, rr = A.br + B.br + ha + hb;
    if (dx * dx + dy * dy + dz * dz > rr * rr) return true;
  }
  // Clusters of B in world (small: a link has tens of clusters).
  float cbx[256], cby[256], cbz[256];
  const int nb = std::min(B.clusterEnd - B.clusterBegin, 256);
  for (int j = 0; j < nb; ++j) {
    const SphereRobot::Cluster& cl = R.cl_[B.clusterBegin + j];
    toWorld(sb.R, sb.t, cl.x, cl.y, cl.z, cbx[j], cby[j], cbz[j]);
  }
  const bool clipped = B.clusterEnd - B.clusterBegin > 256;
  for (int i = A.clusterBegin; i < A.clusterEnd; ++i) {
    const SphereRobot::Cluster& ca = R.cl_[i];
    float cx, cy, cz;
    toWorld(sa.R, sa.t, ca.x, ca.y, ca.z, cx, cy, cz);
    for (int j = 0; j < B.clusterEnd - B.clusterBegin; ++j) {
      const SphereRobot::Cluster& cb = R.cl_[B.clusterBegin + j];
      float wx, wy, wz;
      if (clipped && j >= nb) {
        toWorld(sb.R, sb.t, cb.x, cb.y, cb.z, wx, wy, wz);
      } else {
        wx = cbx[j];
        wy = cby[j];
        wz = cbz[j];
      }
      const float dx = cx - wx, dy = cy - wy, dz = cz - wz, rr = ca.r + cb.r + ha + hb;
      if (dx * dx + dy * dy + dz * dz > rr * rr) continue;
      // Fine spheres: A's in world once, then B's against them.
      stats_.sphereTests += static_cast<long>(ca.end - ca.begin) * (cb.end - cb.begin);
      for (int u = ca.begin; u < ca.end; ++u) {
        float ux, uy, uz;
        toWorld(sa.R, sa.t, R.x_[u], R.y_[u], R.z_[u], ux, uy, uz);
        const float ru = R.r_[u] + ha + hb;
        bool hit = false;
        for (int v = cb.begin; v < cb.end; ++v) {
          const float vx = sb.R[0] * R.x_[v] + sb.R[1] * R.y_[v] + sb.R[2] * R.z_[v] + sb.t[0];
          const float vy = sb.R[3] * R.x_[v] + sb.R[4] * R.y_[v] + sb.R[5] * R.z_[v] + sb.t[1];
          const float vz = sb.R[6] * R.x_[v] + sb.R[7] * R.y_[v] + sb.R[8] * R.z_[v] + sb.t[2];
          const float ex = ux - vx, ey = uy - vy, ez = uz - vz, r = ru + R.r_[v];
          hit |= ex * ex + ey * ey + ez * ez <= r * r;
        }
        if (hit) return false;
      }
    }
  }
  return true;
}

inline float SphereRobot::Field::lower(float x, float y, float z) const {
  // Nearest node (round half up); outside the grid the value is `margin`: the grid reaches
  // margin beyond every sphere.
  const float fx = (x - ox) / cell + 0.5f, fy = (y - oy) / cell + 0.5f, fz = (z - oz) / cell + 0.5f;
  if (!(fx >= 0.0f && fy >= 0.0f && fz >= 0.0f)) return margin;
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
  if (ix >= nx || iy >= ny || iz >= nz) return margin;
  // 1-Lipschitz: the value at p is at least the nearest node's minus their distance.
  return v[(static_cast<std::size_t>(iz) * ny + iy) * nx + ix] - slack;
}

bool SphereRobot::probeLevels(int fc, int pc, const float* Rr, const float* tr, float h,
                              long& tests) const {
  const Field& F = fields_[fieldOfCover_[fc]];
  const LinkCover& P = covers_[pc];
  float x, y, z;
  toWorld(Rr, tr, P.bx, P.by, P.bz, x, y, z);
  if (F.lower(x, y, z) > P.br + h) return true;
  // The field link's coarse clusters (they enclose its spheres), for a cheap cluster-vs-cluster
  // test before the field lookups (random memory accesses).
  const LinkCover& FC = covers_[fc];
  const int nf = FC.clusterEnd - FC.clusterBegin;
  const Cluster* fcl = cl_.data() + FC.clusterBegin;
  auto touchesFieldClusters = [&](float px, float py, float pz, float pr) {
    for (int j = 0; j < nf; ++j) {
      const float dx = px - fcl[j].x, dy = py - fcl[j].y, dz = pz - fcl[j].z;
      const float rr = pr + fcl[j].r;
      if (dx * dx + dy * dy + dz * dz <= rr * rr) return true;
    }
    return false;
  };
  auto levelFree = [&](const Field& G, const std::vector<Cluster>& cl, const float* X,
                       const float* Y, const float* Z, const float* Rad, int kb, int ke) {
    const bool coarse = &cl == &cl_;
    for (int k = kb; k < ke; ++k) {
      const Cluster& c = cl[k];
      toWorld(Rr, tr, c.x, c.y, c.z, x, y, z);
      if (coarse && !touchesFieldClusters(x, y, z, c.r + h)) continue;
      if (G.lower(x, y, z) > c.r + h) continue;
      tests += c.end - c.begin;
      for (int i = c.begin; i < c.end; ++i) {
        toWorld(Rr, tr, X[i], Y[i], Z[i], x, y, z);
        if (!(G.lower(x, y, z) > Rad[i] + h)) return false;
      }
    }
    return true;
  };
  if (levelFree(F, cl_, x_.data(), y_.data(), z_.data(), r_.data(), P.clusterBegin, P.clusterEnd))
    return true;
  // The coarse covers touch: the fine probe spheres against the fine field.
  const Field& G = fineFields_[fieldOfCover_[fc]];
  if (G.v.empty() || P.fineEnd <= P.fineBegin) return false;
  return levelFree(G, fine_.cl, fine_.x.data(), fine_.y.data(), fine_.z.data(), fine_.r.data(),
                   P.fineBegin, P.fineEnd);
}

bool SphereProblem::probeFree(int fc, int pc, float h) {
  const LinkState &sf = ls_[fc], &sp = ls_[pc];
  {
    // Bound spheres apart: free (the field's link bound encloses its spheres, whose distance
    // the field bounds from below; the probe's bound encloses the probe's spheres).
    const SphereRobot::LinkCover &F = robot_->covers_[fc], &P = robot_->covers_[pc];
    float fx, fy, fz, px, py, pz;
    toWorld(sf.R, sf.t, F.bx, F.by, F.bz, fx, fy, fz);
    toWorld(sp.R, sp.t, P.bx, P.by, P.bz, px, py, pz);
    const float dx = fx - px, dy = fy - py, dz = fz - pz, rr = F.br + P.br + h;
    if (dx * dx + dy * dy + dz * dz > rr * rr) return true;
  }
  // Probe frame -> field frame: Rrel = Rf^T Rp, trel = Rf^T (tp - tf).
  float Rr[9], tr[3];
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b)
      Rr[3 * a + b] = sf.R[a] * sp.R[b] + sf.R[3 + a] * sp.R[3 + b] + sf.R[6 + a] * sp.R[6 + b];
    tr[a] = sf.R[a] * (sp.t[0] - sf.t[0]) + sf.R[3 + a] * (sp.t[1] - sf.t[1]) +
            sf.R[6 + a] * (sp.t[2] - sf.t[2]);
  }
  return robot_->probeLevels(fc, pc, Rr, tr, h, stats_.sphereTests);
}

bool SphereProblem::check(const double* q, float scale, std::string* contact) {
  ++stats_.states;
  computePoses(q);
  curQ_ = q;
  const SphereRobot& R = *robot_;
  const float pad = static_cast<float>(R.options_.padding);
  for (int c : movingCovers_) {
    const float h = pad + scale * coverRate_[c];
    if (linkVsPrims(c, h)) {
      if (contact) {
        // Which primitive: test them one by one.
        const std::vector<int> all = linkPrims_[c];
        for (int p : all) {
          linkPrims_[c] = {p};
          if (linkVsPrims(c, h)) {
            *contact = R.model().links[R.covers_[c].modelLink].name + " -- " +
                       objectNames_[prims_[p].object];
            break;
          }
        }
        linkPrims_[c] = all;
      }
      return false;
    }
  }
  for (std::size_t pi = 0; pi < selfPairs_.size(); ++pi) {
    const SelfPair& sp = selfPairs_[pi];
    const int a = sp.a, b = sp.b;
    // Centre distances change by at most (la + lb) per rad: one inflation on the pair.
    const float h = 2 * pad + scale * pairRate_[pi];
    bool blocked = false;
    if (sp.table >= 0) {
      const SphereRobot::PairTable& T = R.tables_[sp.table];
      const long cell = T.cellOf(q[T.d0], T.d1 >= 0 ? q[T.d1] : 0.0);
      if (cell >= 0) {
        if (!T.lower.empty()) {
          // The exact distance over the cell lies in [lower, upper]: free iff it exceeds h.
          if (h < T.lower[cell]) {
            ++stats_.tableFree;
            continue;
          }
          if (h >= T.upper[cell]) {
            ++stats_.tableBlocked;
            blocked = true;
          }
        } else if (h <= T.margin && T.free[cell]) {
          continue;
        }
      }
    }
    if (blocked || ((sp.field ? !probeFree(b, a, h) : !pairFree(a, b, h)) &&
                    !hullPairFree(static_cast<int>(pi), h) &&
                    (cheap_ || !exactPairFree(static_cast<int>(pi), h)))) {
      if (contact) {
        *contact = R.model().links[R.covers_[a].modelLink].name + " -- " +
                   R.model().links[R.covers_[b].modelLink].name;
      }
      return false;
    }
  }
  return true;
}

std::string SphereProblem::firstContact(const double* q, double scale) {
  std::string out;
  setDirection(nullptr);
  check(q, static_cast<float>(scale), &out);
  return out;
}

bool SphereProblem::stateFree(const double* q) {
  return check(q, 0.0f);
}

bool SphereProblem::edgeFree(const double* a, const double* b, double resolution) {
  ++stats_.edges;
  const int n = dof();
  double d2 = 0;
  for (int k = 0; k < n; ++k)
    d2 += (b[k] - a[k]) * (b[k] - a[k]);
  const double dist = std::sqrt(d2);
  const int steps = std::max(1, static_cast<int>(std::ceil(dist / resolution - 1e-9)));
  const double d = dist / steps;
  if (dist > 0) {
    double* u = sampleScratch_.data();
    for (int k = 0; k < n; ++k)
      u[k] = (b[k] - a[k]) / dist;
    setDirection(u);
  }
  double* q = sampleScratch_.data();
  // Sample at arc length t (rad) covering [t - w, t + w]: every configuration there is within w
  // of q(t), so the spheres inflated by L * w contain the swept ones. A sample that fails
  // inflated but is free itself is split in two halves (half the inflation), down to
  // kMaxDepth levels: near contact (a goal a few mm from an object) the edge is still certified
  // without inflating the whole edge by a full step.
  constexpr int kMaxDepth = 6;
  auto at = [&](double t, double scale) {
    const double s = dist > 0 ? t / dist : 0.0;
    for (int k = 0; k < n; ++k)
      q[k] = a[k] + (b[k] - a[k]) * s;
    // A hair more: the float conversion must not make the inflation smaller.
    return check(q, static_cast<float>(scale * (1 + 1e-6)));
  };
  auto cover = [&](auto&& self, double t, double w, int depth) -> bool {
    // Keep the sample on the segment: an interval reaching past an end is covered from the end.
    if (t - w > dist || t + w < 0) return true;
    if (t < 0) {
      w = t + w;
      t = 0;
    } else if (t > dist) {
      w = dist - (t - w);
      t = dist;
    }
    if (at(t, w)) return true;
    if (depth >= kMaxDepth || !at(t, 0.0)) return false;  // in collision itself: blocked
    return self(self, t - w / 2, w / 2, depth + 1) && self(self, t + w / 2, w / 2, depth + 1);
  };
  auto sample = [&](int i) { return cover(cover, i * d, d / 2, 0); };
  // Samples i0..i1 (their intervals together): one spheres-only test inflated over the whole
  // range, then halves, then the samples. The first level also tests the range's middle state
  // exactly, so an edge through an obstacle still fails early.
  const int g = robot_->options_.edgeBlock;
  auto group = [&](auto&& self, int i0, int i1, bool first) -> bool {
    if (i0 == i1) return sample(i0);
    const double lo = std::max(0.0, (i0 - 0.5) * d), hi = std::min(dist, (i1 + 0.5) * d);
    const double t = 0.5 * (lo + hi), w = 0.5 * (hi - lo);
    cheap_ = true;
    const bool ok = at(t, w);
    cheap_ = false;
    ++stats_.groupTests;
    if (ok) {
      ++stats_.groupPasses;
      return true;
    }
    if (first && !at(t, 0.0)) return false;
    const int mid = (i0 + i1) / 2;
    return self(self, i0, mid, false) && self(self, mid + 1, i1, false);
  };
  const int blocks = (steps + 1 + g - 1) / g;  // block j: samples j*g .. min(steps, j*g+g-1)
  auto block = [&](int j) {
    if (g == 1) return sample(j);
    return group(group, j * g, std::min(steps, j * g + g - 1), true);
  };
  if (!block(blocks - 1)) return false;
  if (blocks > 1 && !block(0)) return false;
  int top = 1;
  while (top < blocks - 1)
    top <<= 1;
  // Odd multiples of s, s halving: every interior index exactly once, coarse first.
  for (int s = top / 2; s >= 1; s /= 2) {
    for (int i = s; i < blocks - 1; i += 2 * s) {
      if (!block(i)) return false;
    }
  }
  return true;
}

}  // namespace fiore::planner::moveit
