#pragma once
// Parameter validation. Field walks a JSON value keeping its path ("params.goal.joints[3]"), so
// every rejection names the offending field: "params.goal.joints[3]: must be finite, got inf".
// The decoders turn each method's params into plain structs: shapes, types, finiteness, ranges
// and sizes are checked here; names (joints, links, objects, plants) are resolved by the
// methods against the loaded robot and world.

#include <array>
#include <cstdint>
#include <initializer_list>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/geometry.hpp"
#include "core/model.hpp"
#include "server/detail/jsonrpc.hpp"

namespace fiore::server::detail {

using rpc::json;

class Field {
 public:
  Field(const json& value, std::string path) : v_(&value), path_(std::move(path)) {}
  const json& raw() const { return *v_; }
  const std::string& path() const { return path_; }

  [[noreturn]] void fail(const std::string& reason) const;

  // Objects. keys(): rejects members outside `allowed` (typos must not be ignored silently).
  void object(std::initializer_list<const char*> allowed) const;
  bool has(const char* key) const;
  Field at(const char* key) const;  // required member
  std::optional<Field> opt(const char* key) const;

  // Arrays.
  std::size_t array(std::size_t minSize, std::size_t maxSize) const;
  Field at(std::size_t index) const;

  // Scalars (ranges inclusive).
  double number(double lo = -1e300, double hi = 1e300) const;
  double positive(double hi = 1e300) const;  // (0, hi]
  std::int64_t integer(std::int64_t lo, std::int64_t hi) const;
  bool boolean() const;
  std::string string(std::size_t maxLength = 256, bool allowEmpty = false) const;
  std::string choice(std::initializer_list<const char*> options) const;

  std::vector<double> numbers(std::size_t minSize, std::size_t maxSize) const;
  template <std::size_t N>
  std::array<double, N> fixed() const {
    const auto v = numbers(N, N);
    std::array<double, N> a{};
    for (std::size_t i = 0; i < N; ++i)
      a[i] = v[i];
    return a;
  }
  Vec3 vec3() const;
  Quat quaternion() const;  // [x, y, z, w], rejects zero / non-finite norm
  // {position: [x, y, z], orientation: [x, y, z, w] (default identity), frame (optional; when
  // given it must be `frame`: poses are never silently reinterpreted)}
  Pose pose(const char* frame = "map") const;

 private:
  const json* v_;
  std::string path_;
};

// ---- shared pieces --------------------------------------------------------------------------

// Joint values either by name ({"arm_joint_1": 0.1, ...}) or as an array in group order.
struct JointValues {
  std::string path;                // for error messages
  std::vector<std::string> names;  // empty for the array form
  std::vector<double> values;
  bool byName() const { return !names.empty(); }
};
JointValues decodeJointValues(const Field& f, std::size_t maxSize = 64);

// Planar base: {x, y, yaw} or a full pose.
struct BaseDecoded {
  Pose X_MapBase = Pose::Identity();
};
BaseDecoded decodeBase(const Field& f);

// A robot state override: base and/or joints (by name); unspecified parts come from the
// server's current robot state.
struct StateDecoded {
  std::string path;
  std::optional<Pose> base;
  std::optional<JointValues> joints;
};
StateDecoded decodeState(const Field& f);

struct AllowedDecoded {
  std::vector<std::pair<std::string, std::string>> pairs;     // [a, b], "*" wildcard
  std::vector<std::pair<std::string, std::string>> prefixes;  // [robot link, object prefix]
};
// [[a, b], ...] or {"pairs": [[a, b]], "prefixes": [[link, prefix]]}
AllowedDecoded decodeAllowed(const Field& f);

// ---- per-method params ----------------------------------------------------------------------

void decodeNoParams(const json& params);

struct WorldLoadParams {
  enum class Kind { kDefault, kSpec, kDirectory } kind = Kind::kDefault;
  std::string specText;  // kSpec: the spec JSON re-serialized
  std::string directory;
  std::optional<std::uint64_t> seed;
};
WorldLoadParams decodeWorldLoad(const json& params);

struct WorldDescribeParams {
  bool flowers = false, plants = false, objects = false;
};
WorldDescribeParams decodeWorldDescribe(const json& params);

StateDecoded decodeSetState(const json& params);

struct AddObjectParams {
  std::string name;
  Pose pose = Pose::Identity();
  std::vector<Geometry> shapes;
};
AddObjectParams decodeAddObject(const json& params);

struct MoveObjectParams {
  std::string name;
  Pose pose = Pose::Identity();
};
MoveObjectParams decodeMoveObject(const json& params);
std::string decodeRemoveObject(const json& params);

struct FkParams {
  std::array<double, 6> q{};
};
FkParams decodeFk(const json& params);

struct IkParams {
  Pose pose = Pose::Identity();
  std::optional<std::array<double, 6>> seed;
  bool ignoreLimits = false;
};
IkParams decodeIk(const json& params);

struct CollisionCheckParams {
  std::string backend = "fcl";
  std::vector<StateDecoded> states;
  bool contacts = false;
  bool distance = false;
  bool groundContacts = true;
  AllowedDecoded allowed;
};
CollisionCheckParams decodeCollisionCheck(const json& params, std::size_t maxStates);

struct PlanArmParams {
  StateDecoded start;
  std::string group = "arm";
  enum class GoalKind { kJoints, kNamedState, kPose } goalKind = GoalKind::kNamedState;
  JointValues goalJoints;
  std::string namedState;
  Pose goalPose = Pose::Identity();
  double positionTolerance = 1e-3, orientationTolerance = 1e-2;
  std::string plannerId = "RRTConnect";
  double allowedPlanningTime = 1.0;
  int attempts = 1;
  double velocityScaling = 1.0, accelerationScaling = 1.0;
  AllowedDecoded allowed;
  bool groundContacts = true;
  std::string backend = "fcl";
  bool includeTrajectory = true;
};
PlanArmParams decodePlanArm(const json& params, double maxPlanningTime);

struct PlanBaseParams {
  std::optional<Vec2> start;  // default: the current base position
  std::optional<Vec2> goal;
  std::string plantId;  // instead of goal: that plant's stop point
  double heading = 0.0;
  bool approach = false;  // with plant_id: add the lateral approach toward the bed
  std::string smoothing = "moving_average";
};
PlanBaseParams decodePlanBase(const json& params);

struct ImageDecoded {
  enum class Encoding { kPng, kBgr8, kRgb8 } encoding = Encoding::kPng;
  int width = 0, height = 0;  // raw encodings only (PNG carries its own)
  std::vector<std::uint8_t> bytes;
};
struct IntrinsicsDecoded {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
};
struct DetectParams {
  ImageDecoded color;
  IntrinsicsDecoded colorIntrinsics;
  std::optional<std::vector<float>> depth;  // row-major float32 metres
  int depthWidth = 0, depthHeight = 0;
  IntrinsicsDecoded depthIntrinsics;
  Pose X_ColorDepth = Pose::Identity();
  std::optional<Pose> X_MapCamera;
  std::string view = "close";
  std::string config = "fiore";
  double eta = 0.35;
};
DetectParams decodeDetect(const json& params, std::size_t maxPixels);

json decodeCancel(const json& params);  // the id to cancel

// mission.start: the world as world.load ({} default, {spec}, {dir}) plus the run's settings.
struct MissionStartParams {
  std::string directory;  // dir
  std::string specText;   // spec (re-serialized JSON)
  std::optional<std::uint64_t> seed;
  int maxPlants = 0;
  std::vector<std::string> faults;
  std::string outDir;
};
MissionStartParams decodeMissionStart(const json& params);
// mission.status / mission.cancel: {id?} ("" = the most recent mission).
std::string decodeMissionId(const json& params);

}  // namespace fiore::server::detail
