#include "robots/robot_description.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.hpp"

namespace fiore::robots {

namespace {

using nlohmann::json;

json readJson(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(ErrorCode::kFileNotFound, path, "", "cannot open file");
  try {
    return json::parse(in);
  } catch (const json::parse_error& e) {
    throw Error(ErrorCode::kParseError, path, "byte " + std::to_string(e.byte), e.what());
  }
}

// A small cursor into a JSON document that names the full field path in every error.
class Field {
 public:
  Field(const json& j, std::string file, std::string path)
      : j_(j), file_(std::move(file)), path_(std::move(path)) {}

  Field operator[](const std::string& key) const {
    const std::string p = path_.empty() ? key : path_ + "." + key;
    if (!j_.is_object()) fail(path_, "must be an object");
    auto it = j_.find(key);
    if (it == j_.end()) fail(p, "missing");
    return Field(*it, file_, p);
  }
  bool has(const std::string& key) const { return j_.is_object() && j_.contains(key); }

  double number(double lo, double hi) const {
    if (!j_.is_number()) fail(path_, "must be a number");
    const double v = j_.get<double>();
    if (!std::isfinite(v) || v < lo || v > hi) {
      std::ostringstream os;
      os << "must be in [" << lo << ", " << hi << "] (got " << v << ")";
      fail(path_, os.str());
    }
    return v;
  }
  double positive(double hi = 1e9) const {
    const double v = number(0.0, hi);
    if (v <= 0.0) fail(path_, "must be > 0");
    return v;
  }
  int integer(int lo, int hi) const {
    if (!j_.is_number_integer()) fail(path_, "must be an integer");
    const auto v = j_.get<long long>();
    if (v < lo || v > hi) {
      fail(path_, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (got " +
                      std::to_string(v) + ")");
    }
    return static_cast<int>(v);
  }
  std::string string() const {
    if (!j_.is_string()) fail(path_, "must be a string");
    return j_.get<std::string>();
  }
  [[noreturn]] void fail(const std::string& path, const std::string& why) const {
    throw Error(ErrorCode::kInvalidModel, file_, path, why);
  }

 private:
  const json& j_;
  std::string file_;
  std::string path_;
};

PinholeIntrinsics readIntrinsics(const Field& f) {
  PinholeIntrinsics k;
  k.frame = f["frame"].string();
  k.width = f["width"].integer(16, 16384);
  k.height = f["height"].integer(16, 16384);
  k.fx = f["fx"].positive(1e6);
  k.fy = f["fy"].positive(1e6);
  k.cx = f["cx"].number(0.0, k.width);
  k.cy = f["cy"].number(0.0, k.height);
  k.fps = f["fps"].positive(1000.0);
  return k;
}

[[noreturn]] void modelError(const std::string& file, const std::string& element,
                             const std::string& why) {
  throw Error(ErrorCode::kInvalidModel, file, element, why);
}

bool isPureTranslation(const Pose& X, double tol = 1e-9) {
  return (X.linear() - Mat3::Identity()).cwiseAbs().maxCoeff() < tol;
}

}  // namespace

std::string defaultRobotDirectory() {
  return std::string(FIORE_SOURCE_DIR) + "/robots";
}

RobotDescription loadRobotDescription(const std::string& directory,
                                      const UrdfLoadOptions& options) {
  namespace fs = std::filesystem;
  RobotDescription d;
  d.directory = directory;
  const std::string urdfPath = (fs::path(directory) / "fiore_mm.urdf").string();
  const std::string srdfPath = (fs::path(directory) / "fiore_mm.srdf").string();
  const std::string limitsPath = (fs::path(directory) / "fiore_mm.limits.json").string();
  const std::string cameraPath = (fs::path(directory) / "fiore_mm.camera.json").string();

  d.model = loadUrdfFile(urdfPath, options);
  d.srdf = loadSrdfFile(srdfPath, &d.model);
  const Model& M = d.model;

  // --- limits file: DH lengths, accelerations, speeds -------------------------------------
  const json limitsJson = readJson(limitsPath);
  const Field L(limitsJson, limitsPath, "");
  const Field dh = L["arm"]["dh"];
  d.arm.a2 = dh["a2"].positive(5.0);
  d.arm.d4 = dh["d4"].positive(5.0);
  d.arm.d6 = dh["d6"].number(0.0, 5.0);
  d.maxToolSpeed = L["arm"]["max_tool_speed"].positive(10.0);
  d.maxToolAcceleration = L["arm"]["max_tool_acceleration"].positive(100.0);

  // The URDF must reproduce the DH chain exactly: joint i+1 origin in arm_link_i is
  // Tz(d_i) Tx(a_i) Rx(alpha_i), every axis +z.
  const ArmKinematics dhOnly(d.arm);
  for (int i = 0; i < 6; ++i) {
    const std::string name = "arm_joint_" + std::to_string(i + 1);
    d.armJointNames[i] = name;
    const auto ji = M.findJoint(name);
    if (!ji) modelError(urdfPath, "joint '" + name + "'", "missing");
    d.armJointIndices[i] = *ji;
    const Joint& j = M.joints[*ji];
    if (j.type != JointType::kRevolute)
      modelError(urdfPath, "joint '" + name + "'", "not revolute");
    Pose expected = Pose::Identity();
    if (i > 0) {
      const DhRow& r = dhOnly.dh()[i - 1];
      expected.translation() = Vec3(r.a, 0.0, r.d);
      expected.linear() = Eigen::AngleAxisd(r.alpha, Vec3::UnitX()).toRotationMatrix();
    }
    if ((j.X_ParentJoint.matrix() - expected.matrix()).cwiseAbs().maxCoeff() > 1e-12 ||
        (j.axis - Vec3::UnitZ()).norm() > 1e-12) {
      modelError(urdfPath, "joint '" + name + "'",
                 "origin/axis does not reproduce DH row " + std::to_string(i) + " of " +
                     limitsPath + " (expected Tz(d) Tx(a) Rx(alpha), axis z)");
    }
    if (i > 0 && M.links[j.parentLink].name != "arm_link_" + std::to_string(i)) {
      modelError(urdfPath, "joint '" + name + "'", "parent must be arm_link_" + std::to_string(i));
    }
    d.arm.limits.lower[i] = j.limits.lower;
    d.arm.limits.upper[i] = j.limits.upper;
    d.arm.limits.velocity[i] = j.limits.velocity;
    d.arm.limits.acceleration[i] = L["arm"]["joints"][name]["acceleration"].positive(1000.0);
  }
  {
    const auto t = M.findJoint("tool0_joint");
    const DhRow& r = dhOnly.dh()[5];
    if (!t || M.links[M.joints[*t].childLink].name != "tool0" ||
        !isPureTranslation(M.joints[*t].X_ParentJoint, 1e-12) ||
        (M.joints[*t].X_ParentJoint.translation() - Vec3(r.a, 0.0, r.d)).norm() > 1e-12) {
      modelError(urdfPath, "joint 'tool0_joint'", "must fix tool0 at Tz(d6) in arm_link_6");
    }
  }
  for (auto& j : d.model.joints) {
    const Field gripper = L["gripper"];
    if (gripper.has(j.name)) j.limits.acceleration = gripper[j.name]["acceleration"].positive(1e4);
    for (int i = 0; i < 6; ++i) {
      if (j.name == d.armJointNames[i]) j.limits.acceleration = d.arm.limits.acceleration[i];
    }
  }

  // --- base --------------------------------------------------------------------------------
  const Field B = L["base"];
  d.base.cruiseSpeed = B["cruise_speed"].positive(5.0);
  d.base.maxSpeed = B["max_speed"].positive(5.0);
  d.base.maxYawRate = B["max_yaw_rate"].positive(10.0);
  d.base.maxAcceleration = B["max_acceleration"].positive(20.0);
  d.base.maxYawAcceleration = B["max_yaw_acceleration"].positive(50.0);
  if (d.base.cruiseSpeed > d.base.maxSpeed) B.fail("base.cruise_speed", "exceeds max_speed");
  d.mecanum.wheelRadius = B["wheel_radius"].positive(2.0);
  d.mecanum.halfWheelbase = B["half_wheelbase"].positive(5.0);
  d.mecanum.halfTrack = B["half_track"].positive(5.0);
  const std::array<std::string, 4> tags{"fl", "fr", "rl", "rr"};
  const std::array<Vec2, 4> signs{Vec2(1, 1), Vec2(1, -1), Vec2(-1, 1), Vec2(-1, -1)};
  for (int w = 0; w < 4; ++w) {
    const std::string name = "wheel_" + tags[w] + "_joint";
    d.wheelJointNames[w] = name;
    const auto ji = M.findJoint(name);
    if (!ji) modelError(urdfPath, "joint '" + name + "'", "missing");
    const Joint& j = M.joints[*ji];
    const Vec3 p = j.X_ParentJoint.translation();
    const Vec3 expect(signs[w].x() * d.mecanum.halfWheelbase, signs[w].y() * d.mecanum.halfTrack,
                      d.mecanum.wheelRadius);
    if (j.type != JointType::kContinuous || (p - expect).norm() > 1e-9 ||
        (j.X_ParentJoint.linear() * j.axis - Vec3::UnitY()).norm() > 1e-9) {
      modelError(urdfPath, "joint '" + name + "'",
                 "must be continuous about +y at (+-half_wheelbase, +-half_track, wheel_radius) "
                 "of " +
                     limitsPath);
    }
  }

  d.footprintLength = B["footprint_length"].positive(5.0);
  d.footprintWidth = B["footprint_width"].positive(5.0);
  {
    // The footprint is the x/y extent of base_link's collision boxes (wheels sit inside it).
    Eigen::Vector2d lo = Eigen::Vector2d::Constant(1e9), hi = Eigen::Vector2d::Constant(-1e9);
    for (const Geometry& g : M.links[M.rootLink].collisions) {
      if (g.shape.type != ShapeType::kBox) continue;
      for (int c = 0; c < 8; ++c) {
        const Vec3 corner(((c & 1) ? 0.5 : -0.5) * g.shape.size.x(),
                          ((c & 2) ? 0.5 : -0.5) * g.shape.size.y(),
                          ((c & 4) ? 0.5 : -0.5) * g.shape.size.z());
        const Vec3 p = g.X_LinkGeom * corner;
        lo = lo.cwiseMin(p.head<2>());
        hi = hi.cwiseMax(p.head<2>());
      }
    }
    const Eigen::Vector2d extent = hi - lo;
    if (std::abs(extent.x() - d.footprintLength) > 1e-6 ||
        std::abs(extent.y() - d.footprintWidth) > 1e-6 || lo.norm() > 1e8) {
      modelError(limitsPath, "base.footprint_length/footprint_width",
                 "must equal the x/y extent of base_link's collision boxes in " + urdfPath);
    }
  }

  // --- fixed transforms ----------------------------------------------------------------------
  const auto poses = linkPoses(M, Eigen::VectorXd::Zero(M.nq()));
  const auto pose = [&](const std::string& link) { return poses[M.linkIndex(link)]; };
  if (M.links[M.rootLink].name != "base_link") {
    modelError(urdfPath, "root link", "must be base_link");
  }
  d.X_Base_ArmBase = pose("arm_base_link");
  if (!isPureTranslation(d.X_Base_ArmBase)) {
    modelError(urdfPath, "arm_base_link", "must be a pure translation of base_link (z up)");
  }

  // --- camera --------------------------------------------------------------------------------
  const json camJson = readJson(cameraPath);
  const Field C(camJson, cameraPath, "");
  d.camera.color = readIntrinsics(C["color"]);
  d.camera.depth = readIntrinsics(C["depth"]);
  d.camera.colorNear = C["color"]["near"].positive(10.0);
  d.camera.colorFar = C["color"]["far"].positive(1000.0);
  if (d.camera.colorFar <= d.camera.colorNear) C.fail("color.far", "must exceed color.near");
  d.camera.depthMinRange = C["depth"]["min_range"].positive(10.0);
  d.camera.depthMaxRange = C["depth"]["max_range"].positive(100.0);
  if (d.camera.depthMaxRange <= d.camera.depthMinRange) {
    C.fail("depth.max_range", "must exceed depth.min_range");
  }
  const Field N = C["depth"]["noise"];
  d.camera.depthNoise.model = N["model"].string();
  if (d.camera.depthNoise.model != "stereo_quadratic") {
    N.fail("depth.noise.model", "unsupported (only \"stereo_quadratic\")");
  }
  d.camera.depthNoise.sigma0 = N["sigma0"].number(0.0, 1.0);
  d.camera.depthNoise.k = N["k"].number(0.0, 1.0);
  d.camera.depthNoise.dropout = N["dropout"].number(0.0, 1.0);
  d.camera.depthNoise.quantizationStep = N["quantization_step"].number(0.0, 1.0);
  d.camera.flashThresholdLux = C["flash"]["threshold_lux"].number(0.0, 1e6);
  d.camera.flashIntensity = C["flash"]["intensity"].number(0.0, 100.0);

  const Pose X_B_T0 = pose("tool0");
  for (const auto* k : {&d.camera.color, &d.camera.depth}) {
    if (!M.findLink(k->frame)) {
      modelError(cameraPath, "frame '" + k->frame + "'", "no such link in " + urdfPath);
    }
  }
  d.X_Tool0_CameraColor = X_B_T0.inverse() * pose(d.camera.color.frame);
  d.X_Tool0_CameraDepth = X_B_T0.inverse() * pose(d.camera.depth.frame);
  const Vec3 c = d.X_Tool0_CameraColor.translation();
  if (!isPureTranslation(d.X_Tool0_CameraColor) || std::abs(c.x()) > 1e-9 || c.y() >= 0.0 ||
      c.z() >= 0.0) {
    modelError(urdfPath, "camera_color_optical_frame",
               "must be a pure translation (0, y_c, z_c) of tool0 with y_c, z_c < 0 (eq. 4.38)");
  }
  if (!isPureTranslation(d.X_Tool0_CameraDepth)) {
    modelError(urdfPath, "camera_depth_optical_frame", "must be a pure translation of tool0");
  }

  // --- collection box inside volume: bounded by its wall boxes -------------------------------
  {
    const int li = M.linkIndex("collection_box");
    const Pose X = poses[li];
    Vec3 lo = Vec3::Constant(1e9), hi = Vec3::Constant(-1e9);
    double floorTop = -1e9;
    for (const auto& g : M.links[li].collisions) {
      if (g.shape.type != ShapeType::kBox)
        modelError(urdfPath, "collection_box", "walls must be boxes");
      const Vec3 ctr = (X * g.X_LinkGeom).translation();
      const Vec3 half = 0.5 * g.shape.size;
      if (g.name == "box_floor") floorTop = ctr.z() + half.z();
      if (g.name == "box_wall_front") hi.x() = ctr.x() - half.x();
      if (g.name == "box_wall_rear") lo.x() = ctr.x() + half.x();
      if (g.name == "box_wall_left") hi.y() = ctr.y() - half.y();
      if (g.name == "box_wall_right") lo.y() = ctr.y() + half.y();
      hi.z() = std::max(hi.z(), ctr.z() + half.z());
    }
    lo.z() = floorTop;
    if (!((hi - lo).array() > 0.0).all() || hi.x() > 1e8 || lo.x() < -1e8) {
      modelError(urdfPath, "collection_box",
                 "needs box_floor and box_wall_front/rear/left/right collision boxes");
    }
    d.collectionBoxInsideMin = lo;
    d.collectionBoxInsideMax = hi;
  }
  return d;
}

}  // namespace fiore::robots
