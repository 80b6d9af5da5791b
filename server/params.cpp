#include "server/detail/params.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>

#include "core/error.hpp"
#include "server/detail/base64.hpp"

namespace fiore::server::detail {
namespace {

std::string fmt(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "inf (overflows a double)" : "-inf (overflows a double)";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

std::string typeOf(const json& v) {
  if (v.is_number_integer() || v.is_number_unsigned()) return "integer";
  if (v.is_number_float()) return "number";
  return v.type_name();
}

}  // namespace

void Field::fail(const std::string& reason) const {
  throw rpc::RpcError(rpc::kInvalidParams, path_ + ": " + reason,
                      json{{"field", path_}, {"reason", reason}});
}

void Field::object(std::initializer_list<const char*> allowed) const {
  if (!v_->is_object()) fail("expected an object, got " + typeOf(*v_));
  for (const auto& [key, _] : v_->items()) {
    bool ok = false;
    for (const char* a : allowed)
      ok = ok || key == a;
    if (ok) continue;
    std::string list;
    for (const char* a : allowed)
      list += (list.empty() ? "" : ", ") + std::string(a);
    Field(*v_, path_ + "." + key).fail("unknown field (expected one of: " + list + ")");
  }
}

bool Field::has(const char* key) const {
  return v_->is_object() && v_->contains(key);
}

Field Field::at(const char* key) const {
  if (!v_->is_object()) fail("expected an object, got " + typeOf(*v_));
  const auto it = v_->find(key);
  if (it == v_->end()) Field(*v_, path_ + "." + key).fail("required field is missing");
  return Field(*it, path_ + "." + key);
}

std::optional<Field> Field::opt(const char* key) const {
  if (!v_->is_object()) fail("expected an object, got " + typeOf(*v_));
  const auto it = v_->find(key);
  if (it == v_->end()) return std::nullopt;
  return Field(*it, path_ + "." + key);
}

std::size_t Field::array(std::size_t minSize, std::size_t maxSize) const {
  if (!v_->is_array()) fail("expected an array, got " + typeOf(*v_));
  const std::size_t n = v_->size();
  if (n < minSize || n > maxSize) {
    if (minSize == maxSize)
      fail("expected " + std::to_string(minSize) + " elements, got " + std::to_string(n));
    fail("expected " + std::to_string(minSize) + " to " + std::to_string(maxSize) +
         " elements, got " + std::to_string(n));
  }
  return n;
}

Field Field::at(std::size_t index) const {
  return Field((*v_)[index], path_ + "[" + std::to_string(index) + "]");
}

double Field::number(double lo, double hi) const {
  if (!v_->is_number()) fail("expected a number, got " + typeOf(*v_));
  const double v = v_->get<double>();
  if (!std::isfinite(v)) fail("must be finite, got " + fmt(v));
  if (v < lo || v > hi) fail("must be in [" + fmt(lo) + ", " + fmt(hi) + "], got " + fmt(v));
  return v;
}

double Field::positive(double hi) const {
  const double v = number(-1e300, hi);
  if (!(v > 0)) fail("must be positive, got " + fmt(v));
  return v;
}

std::int64_t Field::integer(std::int64_t lo, std::int64_t hi) const {
  if (v_->is_number_float()) {
    const double d = v_->get<double>();
    if (!std::isfinite(d)) fail("must be finite, got " + fmt(d));
    if (d != std::floor(d) || std::fabs(d) > 9e15) fail("expected an integer, got " + fmt(d));
    if (d < static_cast<double>(lo) || d > static_cast<double>(hi))
      fail("must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + fmt(d));
    return static_cast<std::int64_t>(d);
  }
  if (v_->is_number_unsigned()) {
    const auto u = v_->get<std::uint64_t>();
    if (u > static_cast<std::uint64_t>(hi))
      fail("must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " +
           std::to_string(u));
    return static_cast<std::int64_t>(u);
  }
  if (!v_->is_number_integer()) fail("expected an integer, got " + typeOf(*v_));
  const auto i = v_->get<std::int64_t>();
  if (i < lo || i > hi)
    fail("must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " +
         std::to_string(i));
  return i;
}

bool Field::boolean() const {
  if (!v_->is_boolean()) fail("expected true or false, got " + typeOf(*v_));
  return v_->get<bool>();
}

std::string Field::string(std::size_t maxLength, bool allowEmpty) const {
  if (!v_->is_string()) fail("expected a string, got " + typeOf(*v_));
  const auto& s = v_->get_ref<const std::string&>();
  if (s.empty() && !allowEmpty) fail("must not be empty");
  if (s.size() > maxLength)
    fail("longer than " + std::to_string(maxLength) + " characters (" + std::to_string(s.size()) +
         ")");
  return s;
}

std::string Field::choice(std::initializer_list<const char*> options) const {
  const std::string s = string();
  std::string list;
  for (const char* o : options) {
    if (s == o) return s;
    list += (list.empty() ? "" : ", ") + std::string("\"") + o + "\"";
  }
  fail("must be one of " + list + ", got \"" + s + "\"");
}

std::vector<double> Field::numbers(std::size_t minSize, std::size_t maxSize) const {
  const std::size_t n = array(minSize, maxSize);
  std::vector<double> out(n);
  for (std::size_t i = 0; i < n; ++i)
    out[i] = at(i).number();
  return out;
}

Vec3 Field::vec3() const {
  const auto a = fixed<3>();
  return Vec3(a[0], a[1], a[2]);
}

Quat Field::quaternion() const {
  const auto a = fixed<4>();
  const double n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2] + a[3] * a[3]);
  if (!(n > 1e-9) || !std::isfinite(n))
    fail("quaternion [x, y, z, w] must have a non-zero norm, got " + fmt(n));
  try {
    return quatFromXyzw(a);
  } catch (const fiore::Error& e) {
    fail(e.reason());
  }
}

Pose Field::pose(const char* frame) const {
  object({"position", "orientation", "frame"});
  if (const auto fr = opt("frame")) {
    if (fr->string() != frame) fr->fail(std::string("must be \"") + frame + "\" (or omitted)");
  }
  Pose X = Pose::Identity();
  X.translation() = at("position").vec3();
  if (const auto o = opt("orientation")) X.linear() = o->quaternion().toRotationMatrix();
  return X;
}

// ---- shared pieces --------------------------------------------------------------------------

JointValues decodeJointValues(const Field& f, std::size_t maxSize) {
  JointValues jv;
  jv.path = f.path();
  if (f.raw().is_array()) {
    jv.values = f.numbers(1, maxSize);
    return jv;
  }
  if (!f.raw().is_object()) f.fail("expected an object {joint: value} or an array of numbers");
  if (f.raw().empty()) f.fail("must name at least one joint");
  if (f.raw().size() > maxSize) f.fail("more than " + std::to_string(maxSize) + " joints");
  for (const auto& [name, value] : f.raw().items()) {
    const Field jf(value, f.path() + "." + name);
    jv.names.push_back(name);
    jv.values.push_back(jf.number());
  }
  return jv;
}

BaseDecoded decodeBase(const Field& f) {
  BaseDecoded b;
  if (f.has("position")) {
    b.X_MapBase = f.pose();
    return b;
  }
  f.object({"x", "y", "yaw"});
  const double x = f.at("x").number(-1e4, 1e4), y = f.at("y").number(-1e4, 1e4);
  const double yaw = f.opt("yaw") ? f.at("yaw").number(-100, 100) : 0.0;
  b.X_MapBase.linear() = Eigen::AngleAxisd(yaw, Vec3::UnitZ()).toRotationMatrix();
  b.X_MapBase.translation() = Vec3(x, y, 0);
  return b;
}

StateDecoded decodeState(const Field& f) {
  StateDecoded s;
  s.path = f.path();
  f.object({"base", "joints"});
  if (const auto b = f.opt("base")) s.base = decodeBase(*b).X_MapBase;
  if (const auto j = f.opt("joints")) {
    s.joints = decodeJointValues(*j);
    if (!s.joints->byName()) j->fail("robot state joints must be given by name ({joint: value})");
  }
  return s;
}

AllowedDecoded decodeAllowed(const Field& f) {
  AllowedDecoded a;
  auto pairs = [](const Field& list, std::vector<std::pair<std::string, std::string>>& out) {
    const std::size_t n = list.array(0, 4096);
    for (std::size_t i = 0; i < n; ++i) {
      const Field p = list.at(i);
      p.array(2, 2);
      out.emplace_back(p.at(std::size_t{0}).string(), p.at(std::size_t{1}).string());
    }
  };
  if (f.raw().is_array()) {
    pairs(f, a.pairs);
    return a;
  }
  f.object({"pairs", "prefixes"});
  if (const auto p = f.opt("pairs")) pairs(*p, a.pairs);
  if (const auto p = f.opt("prefixes")) pairs(*p, a.prefixes);
  return a;
}

// ---- per-method params ----------------------------------------------------------------------

void decodeNoParams(const json& params) {
  Field(params, "params").object({});
}

WorldLoadParams decodeWorldLoad(const json& params) {
  const Field p(params, "params");
  p.object({"source", "spec", "dir", "seed"});
  WorldLoadParams w;
  const int given = p.has("source") + p.has("spec") + p.has("dir");
  if (given > 1) p.fail("give one of source, spec or dir");
  if (const auto s = p.opt("source")) s->choice({"default"});
  if (const auto s = p.opt("spec")) {
    if (!s->raw().is_object()) s->fail("expected a greenhouse spec object");
    w.kind = WorldLoadParams::Kind::kSpec;
    w.specText = s->raw().dump();
  }
  if (const auto d = p.opt("dir")) {
    w.kind = WorldLoadParams::Kind::kDirectory;
    w.directory = d->string(4096);
  }
  if (const auto s = p.opt("seed")) {
    if (w.kind == WorldLoadParams::Kind::kDirectory) s->fail("a generated directory has its seed");
    w.seed = static_cast<std::uint64_t>(s->integer(0, std::int64_t{1} << 53));
  }
  return w;
}

WorldDescribeParams decodeWorldDescribe(const json& params) {
  const Field p(params, "params");
  p.object({"flowers", "plants", "objects"});
  WorldDescribeParams d;
  if (const auto f = p.opt("flowers")) d.flowers = f->boolean();
  if (const auto f = p.opt("plants")) d.plants = f->boolean();
  if (const auto f = p.opt("objects")) d.objects = f->boolean();
  return d;
}

StateDecoded decodeSetState(const json& params) {
  const Field p(params, "params");
  StateDecoded s = decodeState(p);
  if (!s.base && !s.joints) p.fail("give base and/or joints");
  return s;
}

namespace {

Geometry decodeShape(const Field& f) {
  Geometry g;
  f.object({"type", "size", "radius", "length", "pose", "name"});
  const std::string type = f.at("type").choice({"box", "sphere", "cylinder", "capsule"});
  constexpr double kMax = 100.0;  // m; anything larger is a unit mistake
  if (type == "box") {
    g.shape.type = ShapeType::kBox;
    const Field s = f.at("size");
    s.array(3, 3);
    for (std::size_t i = 0; i < 3; ++i)
      g.shape.size[static_cast<int>(i)] = s.at(i).positive(kMax);
  } else {
    g.shape.type = type == "sphere"     ? ShapeType::kSphere
                   : type == "cylinder" ? ShapeType::kCylinder
                                        : ShapeType::kCapsule;
    g.shape.radius = f.at("radius").positive(kMax);
    if (type != "sphere") g.shape.length = f.at("length").positive(kMax);
  }
  if (const auto n = f.opt("name")) g.name = n->string();
  if (const auto ps = f.opt("pose")) g.X_LinkGeom = ps->pose();
  return g;
}

}  // namespace

AddObjectParams decodeAddObject(const json& params) {
  const Field p(params, "params");
  p.object({"name", "pose", "shapes"});
  AddObjectParams a;
  a.name = p.at("name").string();
  a.pose = p.at("pose").pose();
  const Field s = p.at("shapes");
  const std::size_t n = s.array(1, 256);
  for (std::size_t i = 0; i < n; ++i)
    a.shapes.push_back(decodeShape(s.at(i)));
  return a;
}

MoveObjectParams decodeMoveObject(const json& params) {
  const Field p(params, "params");
  p.object({"name", "pose"});
  return {p.at("name").string(), p.at("pose").pose()};
}

std::string decodeRemoveObject(const json& params) {
  const Field p(params, "params");
  p.object({"name"});
  return p.at("name").string();
}

FkParams decodeFk(const json& params) {
  const Field p(params, "params");
  p.object({"joints"});
  return {p.at("joints").fixed<6>()};
}

IkParams decodeIk(const json& params) {
  const Field p(params, "params");
  p.object({"pose", "seed", "ignore_limits"});
  IkParams k;
  k.pose = p.at("pose").pose("arm_base_link");
  if (const auto s = p.opt("seed")) k.seed = s->fixed<6>();
  if (const auto s = p.opt("ignore_limits")) k.ignoreLimits = s->boolean();
  return k;
}

CollisionCheckParams decodeCollisionCheck(const json& params, std::size_t maxStates) {
  const Field p(params, "params");
  p.object({"states", "backend", "contacts", "distance", "allowed_collisions", "ground_contacts"});
  CollisionCheckParams c;
  if (const auto b = p.opt("backend")) c.backend = b->choice({"fcl", "bullet", "sphere"});
  if (const auto b = p.opt("contacts")) c.contacts = b->boolean();
  if (const auto b = p.opt("distance")) c.distance = b->boolean();
  if (const auto b = p.opt("ground_contacts")) c.groundContacts = b->boolean();
  if (const auto a = p.opt("allowed_collisions")) c.allowed = decodeAllowed(*a);
  const Field s = p.at("states");
  const std::size_t n = s.array(1, maxStates);
  c.states.reserve(n);
  for (std::size_t i = 0; i < n; ++i)
    c.states.push_back(decodeState(s.at(i)));
  return c;
}

PlanArmParams decodePlanArm(const json& params, double maxPlanningTime) {
  const Field p(params, "params");
  p.object({"start_state", "group_name", "goal", "planner_id", "allowed_planning_time",
            "num_planning_attempts", "max_velocity_scaling_factor",
            "max_acceleration_scaling_factor", "allowed_collisions", "ground_contacts", "backend",
            "include_trajectory"});
  PlanArmParams a;
  if (const auto s = p.opt("start_state"))
    a.start = decodeState(*s);
  else
    a.start.path = "params.start_state";
  if (const auto g = p.opt("group_name")) a.group = g->string();
  const Field goal = p.at("goal");
  goal.object({"joints", "named_state", "pose", "position_tolerance", "orientation_tolerance"});
  const int kinds = goal.has("joints") + goal.has("named_state") + goal.has("pose");
  if (kinds != 1) goal.fail("give exactly one of joints, named_state or pose");
  if (const auto j = goal.opt("joints")) {
    a.goalKind = PlanArmParams::GoalKind::kJoints;
    a.goalJoints = decodeJointValues(*j);
  }
  if (const auto n = goal.opt("named_state")) {
    a.goalKind = PlanArmParams::GoalKind::kNamedState;
    a.namedState = n->string();
  }
  if (const auto ps = goal.opt("pose")) {
    a.goalKind = PlanArmParams::GoalKind::kPose;
    a.goalPose = ps->pose();
  }
  if (const auto t = goal.opt("position_tolerance")) a.positionTolerance = t->positive(1.0);
  if (const auto t = goal.opt("orientation_tolerance")) a.orientationTolerance = t->positive(M_PI);
  if (const auto s = p.opt("planner_id")) a.plannerId = s->string();
  if (const auto s = p.opt("allowed_planning_time"))
    a.allowedPlanningTime = s->positive(maxPlanningTime);
  if (const auto s = p.opt("num_planning_attempts"))
    a.attempts = static_cast<int>(s->integer(1, 64));
  if (const auto s = p.opt("max_velocity_scaling_factor")) a.velocityScaling = s->positive(1.0);
  if (const auto s = p.opt("max_acceleration_scaling_factor"))
    a.accelerationScaling = s->positive(1.0);
  if (const auto s = p.opt("allowed_collisions")) a.allowed = decodeAllowed(*s);
  if (const auto s = p.opt("ground_contacts")) a.groundContacts = s->boolean();
  if (const auto s = p.opt("backend")) a.backend = s->choice({"fcl", "bullet", "sphere"});
  if (const auto s = p.opt("include_trajectory")) a.includeTrajectory = s->boolean();
  return a;
}

namespace {
Vec2 decodeXy(const Field& f) {
  if (f.raw().is_array()) {
    const auto a = f.fixed<2>();
    return Vec2(a[0], a[1]);
  }
  f.object({"x", "y"});
  return Vec2(f.at("x").number(-1e4, 1e4), f.at("y").number(-1e4, 1e4));
}
}  // namespace

PlanBaseParams decodePlanBase(const json& params) {
  const Field p(params, "params");
  p.object({"start", "goal", "plant_id", "heading", "approach", "smoothing"});
  PlanBaseParams b;
  if (const auto s = p.opt("start")) b.start = decodeXy(*s);
  if (p.has("goal") == p.has("plant_id")) p.fail("give exactly one of goal or plant_id");
  if (const auto g = p.opt("goal")) b.goal = decodeXy(*g);
  if (const auto g = p.opt("plant_id")) b.plantId = g->string();
  if (const auto h = p.opt("heading")) b.heading = h->number(-100, 100);
  if (const auto a = p.opt("approach")) {
    if (!p.has("plant_id") && a->boolean()) a->fail("the lateral approach needs plant_id");
    b.approach = a->boolean();
  }
  if (const auto s = p.opt("smoothing"))
    b.smoothing = s->choice({"none", "moving_average", "shortcut"});
  return b;
}

namespace {

IntrinsicsDecoded decodeIntrinsics(const Field& f) {
  f.object({"width", "height", "fx", "fy", "cx", "cy"});
  IntrinsicsDecoded k;
  k.width = static_cast<int>(f.at("width").integer(1, 16384));
  k.height = static_cast<int>(f.at("height").integer(1, 16384));
  k.fx = f.at("fx").positive(1e6);
  k.fy = f.at("fy").positive(1e6);
  k.cx = f.at("cx").number(-1e6, 1e6);
  k.cy = f.at("cy").number(-1e6, 1e6);
  return k;
}

std::vector<std::uint8_t> decodeBytes(const Field& f, std::size_t maxBytes) {
  const std::string s = f.string(maxBytes / 3 * 4 + 8);
  std::string why;
  auto bytes = base64Decode(s, &why);
  if (!bytes) f.fail(why);
  return std::move(*bytes);
}

}  // namespace

DetectParams decodeDetect(const json& params, std::size_t maxPixels) {
  const Field p(params, "params");
  p.object({"color", "depth", "color_intrinsics", "depth_intrinsics", "X_color_depth",
            "camera_pose", "view", "config", "eta"});
  DetectParams d;
  const Field c = p.at("color");
  c.object({"encoding", "width", "height", "data"});
  const std::string enc = c.at("encoding").choice({"png", "bgr8", "rgb8"});
  d.color.encoding = enc == "png"    ? ImageDecoded::Encoding::kPng
                     : enc == "bgr8" ? ImageDecoded::Encoding::kBgr8
                                     : ImageDecoded::Encoding::kRgb8;
  d.color.bytes = decodeBytes(c.at("data"), maxPixels * 3);
  d.colorIntrinsics = decodeIntrinsics(p.at("color_intrinsics"));
  if (static_cast<std::size_t>(d.colorIntrinsics.width) * d.colorIntrinsics.height > maxPixels)
    p.at("color_intrinsics").fail("image larger than " + std::to_string(maxPixels) + " pixels");
  if (d.color.encoding != ImageDecoded::Encoding::kPng) {
    d.color.width = static_cast<int>(c.at("width").integer(1, 16384));
    d.color.height = static_cast<int>(c.at("height").integer(1, 16384));
    const std::size_t want = static_cast<std::size_t>(d.color.width) * d.color.height * 3;
    if (d.color.bytes.size() != want)
      c.at("data").fail("expected " + std::to_string(want) + " bytes for " +
                        std::to_string(d.color.width) + "x" + std::to_string(d.color.height) + " " +
                        enc + ", got " + std::to_string(d.color.bytes.size()));
  }
  if (const auto dep = p.opt("depth")) {
    dep->object({"width", "height", "data"});
    d.depthWidth = static_cast<int>(dep->at("width").integer(1, 16384));
    d.depthHeight = static_cast<int>(dep->at("height").integer(1, 16384));
    const std::size_t n = static_cast<std::size_t>(d.depthWidth) * d.depthHeight;
    if (n > maxPixels)
      dep->fail("depth image larger than " + std::to_string(maxPixels) + " pixels");
    const auto bytes = decodeBytes(dep->at("data"), maxPixels * 4);
    if (bytes.size() != n * 4)
      dep->at("data").fail("expected " + std::to_string(n * 4) + " bytes (float32 " +
                           std::to_string(d.depthWidth) + "x" + std::to_string(d.depthHeight) +
                           "), got " + std::to_string(bytes.size()));
    std::vector<float> depth(n);
    std::memcpy(depth.data(), bytes.data(), n * 4);  // little-endian float32 on the wire
    d.depth = std::move(depth);
    d.depthIntrinsics = decodeIntrinsics(p.at("depth_intrinsics"));
    if (d.depthIntrinsics.width != d.depthWidth || d.depthIntrinsics.height != d.depthHeight)
      p.at("depth_intrinsics").fail("size differs from the depth image");
  } else if (p.has("depth_intrinsics")) {
    p.at("depth_intrinsics").fail("given without depth");
  }
  if (const auto x = p.opt("X_color_depth")) d.X_ColorDepth = x->pose();
  if (const auto x = p.opt("camera_pose")) d.X_MapCamera = x->pose();
  if (const auto v = p.opt("view")) d.view = v->choice({"close", "far"});
  if (const auto v = p.opt("config")) d.config = v->choice({"fiore", "thesis"});
  if (const auto v = p.opt("eta")) d.eta = v->number(0.0, 2.0);
  return d;
}

MissionStartParams decodeMissionStart(const json& params) {
  const Field p(params, "params");
  p.object({"source", "spec", "dir", "seed", "max_plants", "faults", "out_dir"});
  MissionStartParams m;
  if (p.has("source") + p.has("spec") + p.has("dir") > 1) p.fail("give one of source, spec or dir");
  if (const auto s = p.opt("source")) s->choice({"default"});
  if (const auto s = p.opt("spec")) {
    if (!s->raw().is_object()) s->fail("expected a greenhouse spec object");
    m.specText = s->raw().dump();
  }
  if (const auto d = p.opt("dir")) m.directory = d->string(4096);
  if (const auto s = p.opt("seed"))
    m.seed = static_cast<std::uint64_t>(s->integer(0, std::int64_t{1} << 53));
  if (const auto n = p.opt("max_plants")) m.maxPlants = static_cast<int>(n->integer(0, 100000));
  if (const auto f = p.opt("faults")) {
    const std::size_t n = f->array(0, 64);
    for (std::size_t i = 0; i < n; ++i)
      m.faults.push_back(f->at(i).string(256));
  }
  if (const auto o = p.opt("out_dir")) m.outDir = o->string(4096);
  return m;
}

std::string decodeMissionId(const json& params) {
  const Field p(params, "params");
  p.object({"id"});
  if (const auto id = p.opt("id")) return id->string(128);
  return "";
}

json decodeCancel(const json& params) {
  const Field p(params, "params");
  p.object({"id"});
  const Field id = p.at("id");
  if (!(id.raw().is_string() || id.raw().is_number())) id.fail("expected a string or number id");
  return id.raw();
}

}  // namespace fiore::server::detail
