#include "core/model.hpp"

#include <console_bridge/console.h>
#include <tinyxml2.h>
#include <urdf_parser/urdf_parser.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <tuple>

#include "core/error.hpp"
#include "core/log.hpp"
#include "core/text_util.hpp"
#include "core/xml_util.hpp"

namespace fiore {
namespace fs = std::filesystem;
using tinyxml2::XMLElement;

// ---------------------------------------------------------------------------------------------
// Model

namespace {

std::string quoted(const std::string& kind, const std::string& name) {
  return kind + " '" + name + "'";
}

bool isOneDof(JointType t) {
  return t == JointType::kRevolute || t == JointType::kContinuous || t == JointType::kPrismatic;
}

}  // namespace

std::optional<int> Model::findLink(const std::string& linkName) const {
  const auto it = linkByName_.find(linkName);
  if (it == linkByName_.end()) return std::nullopt;
  return it->second;
}

std::optional<int> Model::findJoint(const std::string& jointName) const {
  const auto it = jointByName_.find(jointName);
  if (it == jointByName_.end()) return std::nullopt;
  return it->second;
}

int Model::linkIndex(const std::string& linkName) const {
  if (auto i = findLink(linkName)) return *i;
  throw Error(ErrorCode::kUnknownLink, sourcePath.empty() ? quoted("model", name) : sourcePath,
              quoted("link", linkName), "model '" + name + "' has no such link");
}

int Model::jointIndex(const std::string& jointName) const {
  if (auto i = findJoint(jointName)) return *i;
  throw Error(ErrorCode::kUnknownJoint, sourcePath.empty() ? quoted("model", name) : sourcePath,
              quoted("joint", jointName), "model '" + name + "' has no such joint");
}

void Model::finalize() {
  const std::string src = sourcePath.empty() ? quoted("model", name) : sourcePath;
  const int nLinks = static_cast<int>(links.size());
  const int nJoints = static_cast<int>(joints.size());
  if (nLinks == 0) throw Error(ErrorCode::kInvalidModel, src, "robot", "the model has no links");

  linkByName_.clear();
  jointByName_.clear();
  for (int i = 0; i < nLinks; ++i) {
    if (!linkByName_.emplace(links[i].name, i).second) {
      throw Error(ErrorCode::kDuplicateName, src, quoted("link", links[i].name),
                  "two links have this name");
    }
    // Hand-built models (not only URDF ones) must carry physical inertials too.
    if (const auto& in = links[i].inertial) {
      const std::string el = quoted("link", links[i].name) + " <inertial>";
      const Mat3 R = in->X_LinkInertia.linear();
      const Vec3& p = in->principalMoments;
      if (!std::isfinite(in->mass) || in->mass < 0.0) {
        throw Error(ErrorCode::kInvalidInertial, src, el, "mass must be finite and >= 0");
      }
      if (!in->inertiaAtCom.allFinite() ||
          !in->inertiaAtCom.isApprox(in->inertiaAtCom.transpose(), 1e-9)) {
        throw Error(ErrorCode::kInvalidInertial, src, el, "inertiaAtCom is not symmetric");
      }
      if (!allFinite(in->X_LinkInertia) || !(R.transpose() * R).isApprox(Mat3::Identity(), 1e-9) ||
          R.determinant() < 0.0) {
        throw Error(ErrorCode::kInvalidInertial, src, el,
                    "X_LinkInertia is not a right-handed rigid frame");
      }
      if (!p.allFinite() || p.minCoeff() < 0.0 ||
          p.maxCoeff() > p.sum() - p.maxCoeff() + 1e-6 * p.sum()) {
        throw Error(ErrorCode::kInvalidInertial, src, el,
                    "principal moments must be >= 0 and satisfy the triangle inequality");
      }
    }
    links[i].parentJoint = -1;
    links[i].childJoints.clear();
  }
  for (int j = 0; j < nJoints; ++j) {
    Joint& jt = joints[j];
    const std::string el = quoted("joint", jt.name);
    if (!jointByName_.emplace(jt.name, j).second) {
      throw Error(ErrorCode::kDuplicateName, src, el, "two joints have this name");
    }
    if (jt.parentLink < 0 || jt.parentLink >= nLinks || jt.childLink < 0 ||
        jt.childLink >= nLinks) {
      throw Error(ErrorCode::kUnknownLink, src, el, "parent or child link index out of range");
    }
    if (jt.parentLink == jt.childLink) {
      throw Error(ErrorCode::kKinematicCycle, src, el, "the joint connects a link to itself");
    }
    Link& child = links[jt.childLink];
    if (child.parentJoint >= 0) {
      throw Error(ErrorCode::kKinematicCycle, src, quoted("link", child.name),
                  "the link has two parent joints ('" + joints[child.parentJoint].name + "' and '" +
                      jt.name + "')");
    }
    child.parentJoint = j;
    links[jt.parentLink].childJoints.push_back(j);
    if (!allFinite(jt.X_ParentJoint)) {
      throw Error(ErrorCode::kInvalidModel, src, el, "non-finite origin");
    }
    if (jt.type != JointType::kFixed && jt.type != JointType::kFloating) {
      const double n = jt.axis.norm();
      if (!std::isfinite(n) || n < 1e-12) {
        throw Error(ErrorCode::kInvalidModel, src, el, "the joint axis is zero or non-finite");
      }
      jt.axis /= n;
    }
    if (jt.limits.hasPosition && !(jt.limits.lower <= jt.limits.upper)) {
      throw Error(ErrorCode::kInvalidModel, src, el, "lower limit is above the upper limit");
    }
  }

  std::vector<int> roots;
  for (int i = 0; i < nLinks; ++i) {
    if (links[i].parentJoint < 0) roots.push_back(i);
  }
  if (roots.size() != 1) {
    std::string names;
    for (int r : roots)
      names += (names.empty() ? "'" : ", '") + links[r].name + "'";
    throw Error(ErrorCode::kKinematicCycle, src, "robot",
                roots.empty() ? "no root link: every link has a parent joint, so the joints form "
                                "a cycle"
                              : "no single root link: " + names + " have no parent joint");
  }
  rootLink = roots.front();

  // Depth-first preorder keeps each branch's joints contiguous in q (arm joints stay together
  // even when wheels hang off the same base).
  topo_.clear();
  std::vector<char> seen(nLinks, 0);
  std::vector<int> stack{rootLink};
  while (!stack.empty()) {
    const int l = stack.back();
    stack.pop_back();
    seen[l] = 1;
    const auto& kids = links[l].childJoints;
    for (auto it = kids.rbegin(); it != kids.rend(); ++it) {
      stack.push_back(joints[*it].childLink);
    }
    if (links[l].parentJoint >= 0) topo_.push_back(links[l].parentJoint);
  }
  for (int i = 0; i < nLinks; ++i) {
    if (!seen[i]) {
      throw Error(ErrorCode::kKinematicCycle, src, quoted("link", links[i].name),
                  "the link is on a cycle of joints and cannot be reached from the root '" +
                      links[rootLink].name + "'");
    }
  }

  for (int j = 0; j < nJoints; ++j) {
    Joint& jt = joints[j];
    if (!jt.mimicJoint) continue;
    const auto leader = findJoint(*jt.mimicJoint);
    if (!leader) {
      throw Error(ErrorCode::kUnknownJoint, src, quoted("joint", jt.name) + " <mimic>",
                  "mimics joint '" + *jt.mimicJoint + "', which the model does not have");
    }
    if (!std::isfinite(jt.mimicMultiplier) || !std::isfinite(jt.mimicOffset)) {
      throw Error(ErrorCode::kInvalidModel, src, quoted("joint", jt.name) + " <mimic>",
                  "non-finite multiplier or offset");
    }
    // Follow the chain of leaders; coming back to a joint already visited is a mimic loop.
    std::set<int> chain{j};
    for (int k = *leader;;) {
      if (!chain.insert(k).second) {
        throw Error(ErrorCode::kInvalidModel, src, quoted("joint", jt.name) + " <mimic>",
                    "mimic joints form a loop");
      }
      if (!joints[k].mimicJoint) break;
      const auto next = findJoint(*joints[k].mimicJoint);
      if (!next) break;  // reported when k itself is checked
      k = *next;
    }
  }

  movable_.clear();
  for (auto& jt : joints)
    jt.qIndex = -1;
  for (int j : topo_) {
    Joint& jt = joints[j];
    if (isOneDof(jt.type) && !jt.mimicJoint) {
      jt.qIndex = static_cast<int>(movable_.size());
      movable_.push_back(j);
    }
  }
  nq_ = static_cast<int>(movable_.size());
}

Pose jointTransform(const Joint& joint, double qj) {
  Pose X = joint.X_ParentJoint;
  switch (joint.type) {
    case JointType::kRevolute:
    case JointType::kContinuous: X.rotate(Eigen::AngleAxisd(qj, joint.axis)); break;
    case JointType::kPrismatic: X.translate(joint.axis * qj); break;
    case JointType::kFixed:
    case JointType::kFloating:
    case JointType::kPlanar:
      break;  // multi-DOF joints have no scalar position; they sit at their zero pose here
  }
  return X;
}

std::vector<Pose> linkPoses(const Model& model, const Eigen::VectorXd& q, const Pose& X_WRoot) {
  const std::string src = model.sourcePath.empty() ? quoted("model", model.name) : model.sourcePath;
  if (q.size() != model.nq()) {
    throw Error(ErrorCode::kInvalidArgument, src, "q",
                "expected " + std::to_string(model.nq()) + " joint positions, got " +
                    std::to_string(q.size()));
  }
  if (!q.allFinite()) throw Error(ErrorCode::kInvalidArgument, src, "q", "non-finite entry");
  if (!allFinite(X_WRoot)) {
    throw Error(ErrorCode::kInvalidArgument, src, "X_WRoot", "non-finite pose");
  }
  const int nJoints = static_cast<int>(model.joints.size());
  std::vector<double> value(nJoints, 0.0);
  std::vector<char> known(nJoints, 0);
  // Mimic chains were checked for loops by finalize(), so this recursion terminates.
  std::function<double(int)> position = [&](int j) -> double {
    if (known[j]) return value[j];
    const Joint& jt = model.joints[j];
    double v = 0.0;
    if (jt.qIndex >= 0) {
      v = q[jt.qIndex];
    } else if (jt.mimicJoint) {
      if (auto leader = model.findJoint(*jt.mimicJoint)) {
        v = jt.mimicMultiplier * position(*leader) + jt.mimicOffset;
      }
    }
    known[j] = 1;
    value[j] = v;
    return v;
  };
  std::vector<Pose> X(model.links.size(), Pose::Identity());
  X[model.rootLink] = X_WRoot;
  for (int j : model.topologicalJoints()) {
    const Joint& jt = model.joints[j];
    X[jt.childLink] = X[jt.parentLink] * jointTransform(jt, position(j));
  }
  return X;
}

// ---------------------------------------------------------------------------------------------
// URDF loading: our own tinyxml2 pass gives specific errors, urdfdom then builds the model.

namespace {

// One load's context: where messages point and how paths resolve.
struct Ctx {
  std::string source;
  std::string filePath;  // "" for strings
  fs::path baseDir;
  const UrdfLoadOptions& options;

  [[noreturn]] void fail(ErrorCode code, const std::string& element, const std::string& reason,
                         const XMLElement* at = nullptr) const {
    detail::failAt(code, source, element, reason, at);
  }
};

std::string attr(const XMLElement* e, const char* name) {
  const char* v = e->Attribute(name);
  return v ? std::string(v) : std::string();
}

// Parses `count` numbers from attribute `name`; `code` reports a missing attribute or a
// non-finite value (kInvalidInertial inside <inertial>, else kInvalidModel).
std::vector<double> numbers(const Ctx& ctx, const XMLElement* e, const char* name,
                            std::size_t count, const std::string& element, ErrorCode code) {
  const char* v = e->Attribute(name);
  if (v == nullptr) {
    ctx.fail(code, element, std::string("<") + e->Name() + "> lacks attribute '" + name + "'", e);
  }
  const auto tok = detail::splitBlanks(v);
  if (tok.size() != count) {
    ctx.fail(ErrorCode::kParseError, element,
             std::string("<") + e->Name() + " " + name + "=\"" + v + "\"> needs " +
                 std::to_string(count) + " number(s)",
             e);
  }
  std::vector<double> out;
  for (auto t : tok) {
    const auto d = detail::parseDouble(t);
    if (!d) {
      ctx.fail(ErrorCode::kParseError, element,
               std::string("<") + e->Name() + " " + name + "=\"" + v + "\">: '" + std::string(t) +
                   "' is not a number",
               e);
    }
    if (!std::isfinite(*d)) {
      ctx.fail(code, element,
               std::string("<") + e->Name() + " " + name + "=\"" + v + "\"> is not finite", e);
    }
    out.push_back(*d);
  }
  return out;
}

double number(const Ctx& ctx, const XMLElement* e, const char* name, const std::string& element,
              ErrorCode code) {
  return numbers(ctx, e, name, 1, element, code)[0];
}

// Optional attribute: returns fallback when absent.
double numberOr(const Ctx& ctx, const XMLElement* e, const char* name, double fallback,
                const std::string& element, ErrorCode code) {
  if (e->Attribute(name) == nullptr) return fallback;
  return number(ctx, e, name, element, code);
}

void checkOrigin(const Ctx& ctx, const XMLElement* parent, const std::string& element,
                 ErrorCode code) {
  const XMLElement* o = parent->FirstChildElement("origin");
  if (o == nullptr) return;
  if (o->Attribute("xyz")) numbers(ctx, o, "xyz", 3, element, code);
  if (o->Attribute("rpy")) numbers(ctx, o, "rpy", 3, element, code);
}

Vec4 checkRgba(const Ctx& ctx, const XMLElement* color, const std::string& element) {
  const auto v = numbers(ctx, color, "rgba", 4, element, ErrorCode::kInvalidModel);
  for (double c : v) {
    if (c < 0.0 || c > 1.0) {
      ctx.fail(ErrorCode::kInvalidModel, element, "colour components must lie in [0, 1]", color);
    }
  }
  return Vec4(v[0], v[1], v[2], v[3]);
}

// A material element that defines a colour (or texture) rather than only naming one.
bool definesMaterial(const XMLElement* m) {
  return m->FirstChildElement("color") != nullptr || m->FirstChildElement("texture") != nullptr;
}

JointType jointTypeFromString(const std::string& s, bool& ok) {
  ok = true;
  if (s == "fixed") return JointType::kFixed;
  if (s == "revolute") return JointType::kRevolute;
  if (s == "continuous") return JointType::kContinuous;
  if (s == "prismatic") return JointType::kPrismatic;
  if (s == "floating") return JointType::kFloating;
  if (s == "planar") return JointType::kPlanar;
  ok = false;
  return JointType::kFixed;
}

std::string typeName(JointType t) {
  switch (t) {
    case JointType::kFixed: return "fixed";
    case JointType::kRevolute: return "revolute";
    case JointType::kContinuous: return "continuous";
    case JointType::kPrismatic: return "prismatic";
    case JointType::kFloating: return "floating";
    case JointType::kPlanar: return "planar";
  }
  return "?";
}

struct XJoint {
  std::string name, parent, child;
  JointType type;
  const XMLElement* el;
};

// Resolved mesh reference: absolute path plus the paths tried (for the message).
struct MeshRef {
  fs::path path;
  std::vector<fs::path> tried;
};

MeshRef resolveMeshPath(const Ctx& ctx, const std::string& uri, const std::string& element,
                        const XMLElement* at) {
  MeshRef ref;
  auto candidate = [&](const fs::path& p) {
    const fs::path abs = (p.is_absolute() ? p : ctx.baseDir / p).lexically_normal();
    ref.tried.push_back(abs);
    return abs;
  };
  const std::string pkg = "package://";
  const std::string file = "file://";
  if (uri.rfind(pkg, 0) == 0) {
    const std::string rest = uri.substr(pkg.size());
    const auto slash = rest.find('/');
    const std::string name = rest.substr(0, slash);
    const std::string tail = slash == std::string::npos ? std::string() : rest.substr(slash + 1);
    if (name.empty())
      ctx.fail(ErrorCode::kUnknownMesh, element, "empty package name in '" + uri + "'", at);
    const auto dir = ctx.options.packageDirs.find(name);
    if (dir != ctx.options.packageDirs.end()) {
      // A relative package folder is relative to the working directory, like a command line.
      ref.path = candidate(fs::absolute(fs::path(dir->second)) / tail);
    } else {
      // Unlisted package: the URDF's folder is taken as the package's parent, then as the
      // package itself (files shipped as package://meshes/... next to the URDF).
      const fs::path first = candidate(fs::path(name) / tail);
      std::error_code ec;
      ref.path = fs::exists(first, ec) ? first : candidate(fs::path(tail));
    }
  } else if (uri.rfind(file, 0) == 0) {
    ref.path = candidate(fs::path(uri.substr(file.size())));
  } else if (uri.find("://") != std::string::npos) {
    ctx.fail(ErrorCode::kUnknownMesh, element,
             "unsupported URI scheme in '" + uri + "' (use a path, file:// or package://)", at);
  } else {
    ref.path = candidate(fs::path(uri));
  }
  return ref;
}

// Process-wide cache so the twin and the planner loading the same URDF share mesh memory.
// Keyed by content identity (size, mtime) too, so a regenerated file is read again.
std::shared_ptr<const TriangleMesh> cachedMesh(const std::string& path, const Vec3& scale) {
  static std::mutex mutex;
  using Key = std::tuple<std::string, double, double, double, std::uintmax_t, long long>;
  static std::map<Key, std::weak_ptr<const TriangleMesh>> cache;
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  const auto mtime = fs::last_write_time(path, ec).time_since_epoch().count();
  const Key key{path, scale.x(), scale.y(), scale.z(), size, static_cast<long long>(mtime)};
  std::lock_guard<std::mutex> lock(mutex);
  if (auto it = cache.find(key); it != cache.end()) {
    if (auto mesh = it->second.lock()) return mesh;
  }
  auto mesh = loadMesh(path, scale);
  // Drop entries whose meshes are gone, so regenerated worlds do not grow the map forever.
  std::erase_if(cache, [](const auto& entry) { return entry.second.expired(); });
  cache[key] = mesh;
  return mesh;
}

// Validates one <visual> / <collision>; returns the resolved mesh (if a mesh) for conversion.
struct GeomCheck {
  std::optional<MeshRef> mesh;
  std::optional<Vec4> rgba;
  std::string materialName;
};

GeomCheck checkGeometry(const Ctx& ctx, const XMLElement* g, const std::string& element,
                        const std::map<std::string, Material>& materials) {
  GeomCheck out;
  checkOrigin(ctx, g, element, ErrorCode::kInvalidModel);
  const XMLElement* geom = g->FirstChildElement("geometry");
  if (geom == nullptr) ctx.fail(ErrorCode::kInvalidModel, element, "no <geometry>", g);
  const XMLElement* shape = geom->FirstChildElement();
  if (shape == nullptr) ctx.fail(ErrorCode::kInvalidModel, element, "empty <geometry>", geom);
  const std::string kind = shape->Name();
  auto positive = [&](double v, const char* what) {
    if (!(v > 0.0)) {
      ctx.fail(ErrorCode::kInvalidModel, element, "<" + kind + "> " + what + " must be positive",
               shape);
    }
  };
  if (kind == "box") {
    for (double v : numbers(ctx, shape, "size", 3, element, ErrorCode::kInvalidModel)) {
      positive(v, "size");
    }
  } else if (kind == "cylinder") {
    positive(number(ctx, shape, "radius", element, ErrorCode::kInvalidModel), "radius");
    positive(number(ctx, shape, "length", element, ErrorCode::kInvalidModel), "length");
  } else if (kind == "sphere") {
    positive(number(ctx, shape, "radius", element, ErrorCode::kInvalidModel), "radius");
  } else if (kind == "mesh") {
    const std::string uri = attr(shape, "filename");
    const std::string meshEl = element + " mesh '" + uri + "'";
    if (uri.empty()) ctx.fail(ErrorCode::kUnknownMesh, element, "<mesh> has no filename", shape);
    if (shape->Attribute("scale")) {
      for (double v : numbers(ctx, shape, "scale", 3, meshEl, ErrorCode::kInvalidModel)) {
        if (v == 0.0) ctx.fail(ErrorCode::kInvalidModel, meshEl, "zero mesh scale", shape);
      }
    }
    MeshRef ref = resolveMeshPath(ctx, uri, meshEl, shape);
    const std::string ext = detail::lowerExtension(ref.path.string());
    if (ext != "obj" && ext != "stl") {
      ctx.fail(ErrorCode::kUnknownMesh, meshEl,
               "unsupported mesh format '." + ext + "' (fiore reads .obj and .stl)", shape);
    }
    if (ctx.options.loadMeshes) {
      std::error_code ec;
      if (!fs::is_regular_file(ref.path, ec)) {
        std::string tried;
        for (const auto& p : ref.tried)
          tried += (tried.empty() ? "" : ", ") + p.string();
        ctx.fail(ErrorCode::kUnknownMesh, meshEl, "mesh file not found (tried " + tried + ")",
                 shape);
      }
    }
    out.mesh = std::move(ref);
  } else {
    ctx.fail(ErrorCode::kInvalidModel, element,
             "unknown geometry <" + kind + "> (expected box, cylinder, sphere or mesh)", shape);
  }

  if (const XMLElement* m = g->FirstChildElement("material");
      m && std::string(g->Name()) == "visual") {
    out.materialName = attr(m, "name");
    if (out.materialName.empty()) {
      ctx.fail(ErrorCode::kInvalidModel, element, "<material> has no name", m);
    }
    if (const XMLElement* c = m->FirstChildElement("color")) {
      out.rgba = checkRgba(ctx, c, element + " material '" + out.materialName + "'");
    } else if (auto it = materials.find(out.materialName); it != materials.end()) {
      out.rgba = it->second.rgba;
    } else if (!definesMaterial(m)) {
      // urdfdom silently paints undefined materials black; say so instead.
      log::warn(ctx.source + ": " + element + ": material '" + out.materialName +
                "' is not defined; no colour");
    }
  }
  return out;
}

// Validates one <inertial> and returns its mass. Whether a moving body has mass at all is
// decided per rigid body by the caller (a massless frame link fixed to a massive one is fine).
double checkInertial(const Ctx& ctx, const XMLElement* in, const std::string& linkEl, bool moving) {
  const std::string el = linkEl + " <inertial>";
  checkOrigin(ctx, in, el, ErrorCode::kInvalidInertial);
  const XMLElement* m = in->FirstChildElement("mass");
  if (m == nullptr) ctx.fail(ErrorCode::kInvalidInertial, el, "no <mass>", in);
  const double mass = number(ctx, m, "value", el, ErrorCode::kInvalidInertial);
  if (mass < 0.0) {
    ctx.fail(ErrorCode::kInvalidInertial, el, "negative mass " + detail::formatDouble(mass), m);
  }
  const XMLElement* t = in->FirstChildElement("inertia");
  if (t == nullptr) ctx.fail(ErrorCode::kInvalidInertial, el, "no <inertia>", in);
  const char* names[] = {"ixx", "ixy", "ixz", "iyy", "iyz", "izz"};
  double v[6];
  for (int i = 0; i < 6; ++i)
    v[i] = number(ctx, t, names[i], el, ErrorCode::kInvalidInertial);
  Mat3 I;
  I << v[0], v[1], v[2], v[1], v[3], v[4], v[2], v[4], v[5];
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(I, Eigen::EigenvaluesOnly);
  const Vec3 p = eig.eigenvalues();  // ascending
  const double scale = std::max(std::abs(p.maxCoeff()), 1e-300);
  // A body with mass that moves needs a strictly positive-definite tensor (physics divides by
  // it); otherwise only non-negative moments are required.
  const bool needPd = moving && mass > 0.0;
  if (needPd ? !(p.minCoeff() > 1e-12 * scale) : p.minCoeff() < -1e-9 * scale) {
    ctx.fail(ErrorCode::kInvalidInertial, el,
             std::string("inertia tensor is not positive ") +
                 (needPd ? "definite" : "semi-definite") + " (principal moments " +
                 detail::formatDouble(p[0]) + ", " + detail::formatDouble(p[1]) + ", " +
                 detail::formatDouble(p[2]) + ")",
             t);
  }
  // Real bodies satisfy I_a <= I_b + I_c; CAD exports round, so allow a little slack.
  if (p[2] > p[0] + p[1] + 1e-6 * (p[0] + p[1] + p[2])) {
    ctx.fail(ErrorCode::kInvalidInertial, el,
             "principal moments " + detail::formatDouble(p[0]) + ", " + detail::formatDouble(p[1]) +
                 ", " + detail::formatDouble(p[2]) + " violate the triangle inequality",
             t);
  }
  return mass;
}

Pose poseFromUrdf(const urdf::Pose& p) {
  Pose X = Pose::Identity();
  X.translation() = Vec3(p.position.x, p.position.y, p.position.z);
  X.linear() =
      Quat(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z).normalized().toRotationMatrix();
  return X;
}

// Collects console_bridge output while urdfdom parses, so its complaints end up in our error
// message instead of on stderr.
class CaptureHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN)
      text_ += (text_.empty() ? "" : "; ") + text;
  }
  const std::string& text() const { return text_; }

 private:
  std::string text_;
};

urdf::ModelInterfaceSharedPtr parseWithUrdfdom(const Ctx& ctx, const std::string& xml) {
  // console_bridge's handler is global; serialize the swap.
  static std::mutex mutex;
  std::lock_guard<std::mutex> lock(mutex);
  CaptureHandler capture;
  console_bridge::useOutputHandler(&capture);
  urdf::ModelInterfaceSharedPtr model;
  std::string what;
  try {
    model = urdf::parseURDF(xml);
  } catch (const std::exception& e) {
    what = e.what();
  }
  console_bridge::restorePreviousOutputHandler();
  if (!model) {
    ctx.fail(ErrorCode::kInvalidModel, "robot",
             "urdfdom rejected the model: " + (what.empty() ? capture.text() : what));
  }
  return model;
}

Model loadFromDocument(const Ctx& ctx, const std::string& xml) {
  tinyxml2::XMLDocument doc;
  const XMLElement* robot = detail::parseRobotDocument(doc, xml, ctx.source);
  const std::string robotName = attr(robot, "name");
  if (robotName.empty()) ctx.fail(ErrorCode::kInvalidModel, "robot", "<robot> has no name", robot);

  Model model;
  model.name = robotName;

  // Top-level materials.
  for (const XMLElement* m = robot->FirstChildElement("material"); m;
       m = m->NextSiblingElement("material")) {
    const std::string name = attr(m, "name");
    if (name.empty()) ctx.fail(ErrorCode::kInvalidModel, "material", "<material> has no name", m);
    const std::string el = quoted("material", name);
    if (model.materials.count(name)) {
      ctx.fail(ErrorCode::kDuplicateName, el, "two top-level materials have this name", m);
    }
    if (!definesMaterial(m))
      ctx.fail(ErrorCode::kInvalidModel, el, "neither <color> nor <texture>", m);
    Material mat{name, Vec4(0.7, 0.7, 0.7, 1.0)};
    if (const XMLElement* c = m->FirstChildElement("color")) mat.rgba = checkRgba(ctx, c, el);
    model.materials.emplace(name, mat);
  }

  // Links: names first, as joints refer to them.
  std::vector<const XMLElement*> linkEls;
  std::map<std::string, int> linkIdx;
  for (const XMLElement* l = robot->FirstChildElement("link"); l;
       l = l->NextSiblingElement("link")) {
    const std::string name = attr(l, "name");
    if (name.empty()) ctx.fail(ErrorCode::kInvalidModel, "link", "<link> has no name", l);
    if (!linkIdx.emplace(name, static_cast<int>(linkEls.size())).second) {
      ctx.fail(ErrorCode::kDuplicateName, quoted("link", name), "two links have this name", l);
    }
    linkEls.push_back(l);
  }
  if (linkEls.empty())
    ctx.fail(ErrorCode::kInvalidModel, "robot", "the robot has no <link>", robot);

  // Joints.
  std::vector<XJoint> xjoints;
  std::set<std::string> jointNames;
  for (const XMLElement* j = robot->FirstChildElement("joint"); j;
       j = j->NextSiblingElement("joint")) {
    XJoint xj;
    xj.el = j;
    xj.name = attr(j, "name");
    if (xj.name.empty()) ctx.fail(ErrorCode::kInvalidModel, "joint", "<joint> has no name", j);
    if (!jointNames.insert(xj.name).second) {
      ctx.fail(ErrorCode::kDuplicateName, quoted("joint", xj.name), "two joints have this name", j);
    }
    xjoints.push_back(xj);
  }
  for (XJoint& xj : xjoints) {
    const XMLElement* j = xj.el;
    const std::string el = quoted("joint", xj.name);
    bool ok = false;
    xj.type = jointTypeFromString(attr(j, "type"), ok);
    if (!ok)
      ctx.fail(ErrorCode::kInvalidModel, el, "unknown joint type '" + attr(j, "type") + "'", j);
    for (const char* role : {"parent", "child"}) {
      const XMLElement* r = j->FirstChildElement(role);
      const std::string name = r ? attr(r, "link") : std::string();
      if (name.empty()) {
        ctx.fail(ErrorCode::kInvalidModel, el, std::string("no <") + role + " link=...>", j);
      }
      if (!linkIdx.count(name)) {
        ctx.fail(ErrorCode::kUnknownLink, el,
                 std::string(role) + " link '" + name + "' is not a link of the robot", r);
      }
      (std::string(role) == "parent" ? xj.parent : xj.child) = name;
    }
    checkOrigin(ctx, j, el, ErrorCode::kInvalidModel);
    const bool movable = isOneDof(xj.type);
    if (movable || xj.type == JointType::kPlanar) {
      if (const XMLElement* a = j->FirstChildElement("axis")) {
        const auto v = numbers(ctx, a, "xyz", 3, el, ErrorCode::kInvalidModel);
        if (Vec3(v[0], v[1], v[2]).norm() < 1e-12) {
          ctx.fail(ErrorCode::kInvalidModel, el, "the joint axis is zero", a);
        }
      }
    }
    const XMLElement* lim = j->FirstChildElement("limit");
    if (lim == nullptr && (xj.type == JointType::kRevolute || xj.type == JointType::kPrismatic)) {
      ctx.fail(ErrorCode::kInvalidModel, el, typeName(xj.type) + " joint without <limit>", j);
    }
    if (lim) {
      const std::string lel = el + " <limit>";
      const double lower = numberOr(ctx, lim, "lower", 0.0, lel, ErrorCode::kInvalidModel);
      const double upper = numberOr(ctx, lim, "upper", 0.0, lel, ErrorCode::kInvalidModel);
      const double effort = number(ctx, lim, "effort", lel, ErrorCode::kInvalidModel);
      const double velocity = number(ctx, lim, "velocity", lel, ErrorCode::kInvalidModel);
      if ((xj.type == JointType::kRevolute || xj.type == JointType::kPrismatic) && lower > upper) {
        ctx.fail(ErrorCode::kInvalidModel, lel,
                 "lower " + detail::formatDouble(lower) + " is above upper " +
                     detail::formatDouble(upper),
                 lim);
      }
      if (effort < 0.0) ctx.fail(ErrorCode::kInvalidModel, lel, "negative effort", lim);
      if (movable ? !(velocity > 0.0) : velocity < 0.0) {
        ctx.fail(ErrorCode::kInvalidModel, lel,
                 "velocity must be positive (got " + detail::formatDouble(velocity) + ")", lim);
      }
    }
    if (const XMLElement* d = j->FirstChildElement("dynamics")) {
      const std::string del = el + " <dynamics>";
      if (!d->Attribute("damping") && !d->Attribute("friction")) {
        ctx.fail(ErrorCode::kInvalidModel, del, "neither damping nor friction given", d);
      }
      if (numberOr(ctx, d, "damping", 0.0, del, ErrorCode::kInvalidModel) < 0.0 ||
          numberOr(ctx, d, "friction", 0.0, del, ErrorCode::kInvalidModel) < 0.0) {
        ctx.fail(ErrorCode::kInvalidModel, del, "damping and friction must not be negative", d);
      }
    }
    if (const XMLElement* m = j->FirstChildElement("mimic")) {
      const std::string mel = el + " <mimic>";
      const std::string leader = attr(m, "joint");
      if (leader.empty()) ctx.fail(ErrorCode::kInvalidModel, mel, "<mimic> has no joint", m);
      if (!jointNames.count(leader)) {
        ctx.fail(ErrorCode::kUnknownJoint, mel, "mimics unknown joint '" + leader + "'", m);
      }
      if (leader == xj.name)
        ctx.fail(ErrorCode::kInvalidModel, mel, "a joint cannot mimic itself", m);
      numberOr(ctx, m, "multiplier", 1.0, mel, ErrorCode::kInvalidModel);
      numberOr(ctx, m, "offset", 0.0, mel, ErrorCode::kInvalidModel);
    }
    if (const XMLElement* c = j->FirstChildElement("calibration")) {
      for (const char* a : {"rising", "falling"}) {
        numberOr(ctx, c, a, 0.0, el + " <calibration>", ErrorCode::kInvalidModel);
      }
    }
    if (const XMLElement* s = j->FirstChildElement("safety_controller")) {
      const std::string sel = el + " <safety_controller>";
      number(ctx, s, "k_velocity", sel, ErrorCode::kInvalidModel);
      for (const char* a : {"k_position", "soft_lower_limit", "soft_upper_limit"}) {
        numberOr(ctx, s, a, 0.0, sel, ErrorCode::kInvalidModel);
      }
    }
  }

  // Tree shape: one parent per link, one root, no cycle.
  const int nLinks = static_cast<int>(linkEls.size());
  std::vector<int> parentOf(nLinks, -1);  // joint index in xjoints
  for (int k = 0; k < static_cast<int>(xjoints.size()); ++k) {
    const XJoint& xj = xjoints[k];
    if (xj.parent == xj.child) {
      ctx.fail(ErrorCode::kKinematicCycle, quoted("joint", xj.name),
               "parent and child are the same link '" + xj.child + "'", xj.el);
    }
    const int c = linkIdx.at(xj.child);
    if (parentOf[c] >= 0) {
      ctx.fail(ErrorCode::kKinematicCycle, quoted("link", xj.child),
               "the link has two parent joints ('" + xjoints[parentOf[c]].name + "' and '" +
                   xj.name + "')",
               xj.el);
    }
    parentOf[c] = k;
  }
  std::vector<int> roots;
  for (int i = 0; i < nLinks; ++i) {
    if (parentOf[i] < 0) roots.push_back(i);
  }
  if (roots.empty()) {
    ctx.fail(ErrorCode::kKinematicCycle, "robot",
             "no root link: every link has a parent joint, so the joints form a cycle");
  }
  if (roots.size() > 1) {
    std::string names;
    for (int r : roots)
      names += (names.empty() ? "'" : ", '") + attr(linkEls[r], "name") + "'";
    ctx.fail(ErrorCode::kKinematicCycle, "robot",
             "no single root link: " + names + " have no parent joint (connect them with joints)");
  }
  // With one parent per link and one root, a link is unreachable only if it sits on a cycle.
  for (int i = 0; i < nLinks; ++i) {
    std::set<int> path;
    for (int l = i; parentOf[l] >= 0; l = linkIdx.at(xjoints[parentOf[l]].parent)) {
      if (!path.insert(l).second) {
        ctx.fail(ErrorCode::kKinematicCycle, quoted("link", attr(linkEls[l], "name")),
                 "the joints form a cycle through this link", linkEls[l]);
      }
    }
  }
  // moving[i]: some non-fixed joint lies between link i and the root.
  std::vector<std::string> movingWhy(nLinks);
  std::function<const std::string&(int)> why = [&](int l) -> const std::string& {
    if (parentOf[l] < 0 || !movingWhy[l].empty()) return movingWhy[l];
    const XJoint& pj = xjoints[parentOf[l]];
    if (pj.type != JointType::kFixed) {
      movingWhy[l] = "joint '" + pj.name + "' on its path to the root is " + typeName(pj.type);
    } else {
      movingWhy[l] = why(linkIdx.at(pj.parent));
    }
    return movingWhy[l];
  };

  // Inline materials defined inside visuals count as named materials (urdfdom does the same).
  for (const XMLElement* l : linkEls) {
    for (const XMLElement* v = l->FirstChildElement("visual"); v;
         v = v->NextSiblingElement("visual")) {
      const XMLElement* m = v->FirstChildElement("material");
      if (m == nullptr) continue;
      const std::string name = attr(m, "name");
      const XMLElement* c = m->FirstChildElement("color");
      if (name.empty() || c == nullptr || model.materials.count(name)) continue;
      model.materials.emplace(
          name, Material{name, checkRgba(ctx, c, quoted("link", attr(l, "name")) + " <visual>")});
    }
  }

  // Rigid bodies: a link whose parent joint moves heads a body; links fixed below it belong to
  // it. Physics needs mass per body, not per link (tool frames and optical frames are massless).
  std::function<int(int)> bodyHead = [&](int l) -> int {
    if (parentOf[l] < 0) return l;
    const XJoint& pj = xjoints[parentOf[l]];
    return pj.type != JointType::kFixed ? l : bodyHead(linkIdx.at(pj.parent));
  };
  struct BodyMass {
    bool anyInertial = false;
    double mass = 0.0;
  };
  std::map<int, BodyMass> bodyMass;

  // Per-link content.
  std::vector<std::vector<GeomCheck>> visualChecks(nLinks), collisionChecks(nLinks);
  for (int i = 0; i < nLinks; ++i) {
    const XMLElement* l = linkEls[i];
    const std::string el = quoted("link", attr(l, "name"));
    const std::string& movingReason = why(i);
    const bool moving = !movingReason.empty();
    const XMLElement* in = l->FirstChildElement("inertial");
    if (in != nullptr) {
      const double mass = checkInertial(ctx, in, el, moving);
      if (moving) {
        BodyMass& body = bodyMass[bodyHead(i)];
        body.anyInertial = true;
        body.mass += mass;
      }
    } else if (moving) {
      bodyMass[bodyHead(i)];  // the body exists even if none of its links has an inertial
    }
    int n = 0;
    for (const XMLElement* v = l->FirstChildElement("visual"); v;
         v = v->NextSiblingElement("visual")) {
      visualChecks[i].push_back(
          checkGeometry(ctx, v, el + " <visual #" + std::to_string(n++) + ">", model.materials));
    }
    n = 0;
    for (const XMLElement* c = l->FirstChildElement("collision"); c;
         c = c->NextSiblingElement("collision")) {
      collisionChecks[i].push_back(
          checkGeometry(ctx, c, el + " <collision #" + std::to_string(n++) + ">", model.materials));
    }
  }

  if (ctx.options.requireInertials) {
    for (const auto& [head, body] : bodyMass) {
      if (body.mass > 0.0) continue;
      const std::string el = quoted("link", attr(linkEls[head], "name"));
      const std::string moves = "the link moves (" + movingWhy[head] + ")";
      if (!body.anyInertial) {
        ctx.fail(ErrorCode::kMissingInertial, el,
                 moves + " but neither it nor any link fixed to it has an <inertial>",
                 linkEls[head]);
      }
      ctx.fail(ErrorCode::kInvalidInertial, el,
               moves + " but its rigid body (it and the links fixed to it) has zero mass",
               linkEls[head]);
    }
  }

  // Our checks passed; urdfdom builds its model, which we convert.
  const auto urdfModel = parseWithUrdfdom(ctx, xml);

  auto convertGeometry = [&](const urdf::GeometrySharedPtr& g, const urdf::Pose& origin,
                             const std::string& name, const GeomCheck& check,
                             const std::string& element) {
    Geometry out;
    out.name = name;
    out.X_LinkGeom = poseFromUrdf(origin);
    out.rgba = check.rgba;
    out.materialName = check.materialName;
    if (!g) ctx.fail(ErrorCode::kInternal, element, "urdfdom returned no geometry");
    switch (g->type) {
      case urdf::Geometry::BOX: {
        const auto& b = static_cast<const urdf::Box&>(*g);
        out.shape.type = ShapeType::kBox;
        out.shape.size = Vec3(b.dim.x, b.dim.y, b.dim.z);
        break;
      }
      case urdf::Geometry::CYLINDER: {
        const auto& c = static_cast<const urdf::Cylinder&>(*g);
        out.shape.type = ShapeType::kCylinder;
        out.shape.radius = c.radius;
        out.shape.length = c.length;
        break;
      }
      case urdf::Geometry::SPHERE: {
        out.shape.type = ShapeType::kSphere;
        out.shape.radius = static_cast<const urdf::Sphere&>(*g).radius;
        break;
      }
      case urdf::Geometry::MESH: {
        const auto& m = static_cast<const urdf::Mesh&>(*g);
        out.shape.type = ShapeType::kMesh;
        out.shape.meshScale = Vec3(m.scale.x, m.scale.y, m.scale.z);
        if (!check.mesh) ctx.fail(ErrorCode::kInternal, element, "mesh was not resolved");
        out.shape.meshPath = check.mesh->path.string();
        if (ctx.options.loadMeshes) {
          try {
            out.shape.mesh = cachedMesh(out.shape.meshPath, out.shape.meshScale);
          } catch (const Error& e) {
            // Keep the mesh file's own message, but point at the URDF element using it.
            throw Error(e.code(), ctx.source, element + " mesh '" + m.filename + "'", e.what());
          }
        }
        break;
      }
    }
    return out;
  };

  for (int i = 0; i < nLinks; ++i) {
    const std::string name = attr(linkEls[i], "name");
    const std::string el = quoted("link", name);
    const auto ul = urdfModel->getLink(name);
    if (!ul) ctx.fail(ErrorCode::kInternal, el, "missing from urdfdom's model");
    Link link;
    link.name = name;
    if (ul->inertial) {
      const urdf::Inertial& ui = *ul->inertial;
      Inertial inertial;
      inertial.mass = ui.mass;
      Mat3 I;
      I << ui.ixx, ui.ixy, ui.ixz, ui.ixy, ui.iyy, ui.iyz, ui.ixz, ui.iyz, ui.izz;
      inertial.inertiaAtCom = I;
      const Pose X_LinkOrigin = poseFromUrdf(ui.origin);
      Mat3 R = Mat3::Identity();
      Vec3 moments = I.diagonal();
      // An already diagonal tensor keeps the URDF axes (no reordering by the solver).
      if (ui.ixy != 0.0 || ui.ixz != 0.0 || ui.iyz != 0.0) {
        const Eigen::SelfAdjointEigenSolver<Mat3> eig(I);
        R = eig.eigenvectors();
        moments = eig.eigenvalues();
        if (R.determinant() < 0.0) R.col(2) = -R.col(2);  // keep the frame right-handed
      }
      inertial.principalMoments = moments;
      inertial.X_LinkInertia = X_LinkOrigin;
      inertial.X_LinkInertia.linear() = X_LinkOrigin.linear() * R;
      link.inertial = inertial;
    }
    if (ul->visual_array.size() != visualChecks[i].size() ||
        ul->collision_array.size() != collisionChecks[i].size()) {
      ctx.fail(ErrorCode::kInternal, el, "urdfdom counted a different number of geometries");
    }
    for (std::size_t k = 0; k < ul->visual_array.size(); ++k) {
      const auto& v = ul->visual_array[k];
      link.visuals.push_back(convertGeometry(v->geometry, v->origin, v->name, visualChecks[i][k],
                                             el + " <visual #" + std::to_string(k) + ">"));
    }
    for (std::size_t k = 0; k < ul->collision_array.size(); ++k) {
      const auto& c = ul->collision_array[k];
      link.collisions.push_back(convertGeometry(c->geometry, c->origin, c->name,
                                                collisionChecks[i][k],
                                                el + " <collision #" + std::to_string(k) + ">"));
    }
    model.links.push_back(std::move(link));
  }

  for (const XJoint& xj : xjoints) {
    const auto uj = urdfModel->getJoint(xj.name);
    if (!uj)
      ctx.fail(ErrorCode::kInternal, quoted("joint", xj.name), "missing from urdfdom's model");
    Joint joint;
    joint.name = xj.name;
    joint.type = xj.type;
    joint.parentLink = linkIdx.at(xj.parent);
    joint.childLink = linkIdx.at(xj.child);
    joint.X_ParentJoint = poseFromUrdf(uj->parent_to_joint_origin_transform);
    joint.axis = Vec3(uj->axis.x, uj->axis.y, uj->axis.z);
    if (joint.type == JointType::kFixed || joint.type == JointType::kFloating ||
        joint.axis.norm() < 1e-12) {
      joint.axis = Vec3::UnitX();  // URDF's default; meaningless for these joint types
    } else {
      joint.axis.normalize();
    }
    if (uj->limits) {
      joint.limits.lower = uj->limits->lower;
      joint.limits.upper = uj->limits->upper;
      joint.limits.velocity = uj->limits->velocity;
      joint.limits.effort = uj->limits->effort;
    }
    joint.limits.hasPosition =
        joint.type == JointType::kRevolute || joint.type == JointType::kPrismatic;
    if (uj->dynamics) {
      joint.damping = uj->dynamics->damping;
      joint.friction = uj->dynamics->friction;
    }
    if (uj->mimic) {
      joint.mimicJoint = uj->mimic->joint_name;
      joint.mimicMultiplier = uj->mimic->multiplier;
      joint.mimicOffset = uj->mimic->offset;
    }
    model.joints.push_back(std::move(joint));
  }
  // finalize() names model.sourcePath in its messages; for strings that is the source name.
  model.sourcePath = ctx.source;
  model.finalize();
  model.sourcePath = ctx.filePath;
  return model;
}

}  // namespace

Model loadUrdfFile(const std::string& path, const UrdfLoadOptions& options) {
  const auto bytes = detail::readFileBytes(path);
  if (!bytes) throw Error(ErrorCode::kFileNotFound, path, "", "URDF file not found or unreadable");
  std::error_code ec;
  const fs::path dir = fs::absolute(fs::path(path), ec).parent_path();
  const Ctx ctx{path, path, dir, options};
  return loadFromDocument(ctx, *bytes);
}

Model loadUrdfString(const std::string& xml, const std::string& sourceName,
                     const std::string& baseDir, const UrdfLoadOptions& options) {
  std::error_code ec;
  const fs::path base = fs::absolute(baseDir.empty() ? fs::path(".") : fs::path(baseDir), ec);
  const Ctx ctx{sourceName.empty() ? std::string("<urdf string>") : sourceName, "", base, options};
  return loadFromDocument(ctx, xml);
}

}  // namespace fiore
