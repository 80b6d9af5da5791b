// World files: manifest, ground truth and floor map as JSON; writing and loading a directory.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.hpp"
#include "worlds/internal.hpp"
#include "worlds/world.hpp"

namespace fiore::worlds {
namespace detail {

using nlohmann::json;
using nlohmann::ordered_json;

double round6(double v) {
  const double r = std::round(v * 1e6) / 1e6;
  return r == 0.0 ? 0.0 : r;  // no "-0"
}

std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6f", round6(v));
  std::string s = buf;
  while (!s.empty() && s.back() == '0')
    s.pop_back();
  if (!s.empty() && s.back() == '.') s.pop_back();
  if (s == "-0") s = "0";
  return s;
}

namespace {

ordered_json jv(const Vec3& v) {
  return {round6(v.x()), round6(v.y()), round6(v.z())};
}
ordered_json jv(const Vec2& v) {
  return {round6(v.x()), round6(v.y())};
}
ordered_json jpose(const Pose& X) {
  const Quat q(X.rotation());
  const auto a = xyzwFromQuat(q.normalized());
  return {{"xyz", jv(Vec3(X.translation()))},
          {"quat_xyzw", {round6(a[0]), round6(a[1]), round6(a[2]), round6(a[3])}}};
}

// Strict readers for our own files: a damaged file names the element that is wrong.
class In {
 public:
  In(const std::string& source) : source_(source) {}
  [[noreturn]] void fail(const std::string& el, const std::string& why) const {
    throw Error(ErrorCode::kInvalidSpec, source_, el, why);
  }
  const json& at(const json& j, const std::string& key, const std::string& path) const {
    if (!j.is_object() || !j.contains(key)) fail(path + key, "is missing");
    return j.at(key);
  }
  double d(const json& j, const std::string& key, const std::string& path) const {
    const json& v = at(j, key, path);
    if (!v.is_number()) fail(path + key, "must be a number");
    return v.get<double>();
  }
  int i(const json& j, const std::string& key, const std::string& path) const {
    const json& v = at(j, key, path);
    if (!v.is_number_integer()) fail(path + key, "must be an integer");
    return v.get<int>();
  }
  bool b(const json& j, const std::string& key, const std::string& path) const {
    const json& v = at(j, key, path);
    if (!v.is_boolean()) fail(path + key, "must be a boolean");
    return v.get<bool>();
  }
  std::string s(const json& j, const std::string& key, const std::string& path) const {
    const json& v = at(j, key, path);
    if (!v.is_string()) fail(path + key, "must be a string");
    return v.get<std::string>();
  }
  std::vector<double> arr(const json& v, std::size_t n, const std::string& el) const {
    if (!v.is_array() || v.size() != n)
      fail(el, "must be an array of " + std::to_string(n) + " numbers");
    std::vector<double> out;
    for (const auto& e : v) {
      if (!e.is_number()) fail(el, "must be an array of numbers");
      out.push_back(e.get<double>());
    }
    return out;
  }
  Vec3 v3(const json& j, const std::string& key, const std::string& path) const {
    const auto a = arr(at(j, key, path), 3, path + key);
    return Vec3(a[0], a[1], a[2]);
  }
  Vec2 v2(const json& v, const std::string& el) const {
    const auto a = arr(v, 2, el);
    return Vec2(a[0], a[1]);
  }
  Pose pose(const json& j, const std::string& key, const std::string& path) const {
    const json& p = at(j, key, path);
    Pose X = Pose::Identity();
    X.translation() = v3(p, "xyz", path + key + ".");
    const auto q = arr(at(p, "quat_xyzw", path + key + "."), 4, path + key + ".quat_xyzw");
    try {
      X.linear() = quatFromXyzw({q[0], q[1], q[2], q[3]}).toRotationMatrix();
    } catch (const Error&) {
      fail(path + key + ".quat_xyzw", "is not a valid quaternion");
    }
    return X;
  }
  json parse(const std::string& text) const {
    try {
      return json::parse(text);
    } catch (const json::parse_error& e) {
      throw Error(ErrorCode::kParseError, source_, "byte " + std::to_string(e.byte),
                  std::string("malformed JSON: ") + e.what());
    }
  }

 private:
  std::string source_;
};

FlowerType flowerTypeFrom(const In& in, const std::string& s, const std::string& el) {
  if (s == "male_open") return FlowerType::kMaleOpen;
  if (s == "male_closed") return FlowerType::kMaleClosed;
  if (s == "female") return FlowerType::kFemale;
  in.fail(el, "must be male_open, male_closed or female, got \"" + s + "\"");
}

ordered_json polyJson(const MapPolygon& p) {
  ordered_json v = ordered_json::array();
  for (const auto& q : p.vertices)
    v.push_back(jv(q));
  return {{"name", p.name}, {"kind", p.kind}, {"polygon", v}};
}
MapPolygon polyFrom(const In& in, const json& j, const std::string& path) {
  MapPolygon p;
  p.name = in.s(j, "name", path);
  p.kind = in.s(j, "kind", path);
  const json& v = in.at(j, "polygon", path);
  if (!v.is_array() || v.size() < 3) in.fail(path + "polygon", "must hold at least 3 points");
  for (std::size_t k = 0; k < v.size(); ++k)
    p.vertices.push_back(in.v2(v[k], path + "polygon[" + std::to_string(k) + "]"));
  return p;
}

}  // namespace

std::string truthToJson(const GroundTruth& t) {
  ordered_json j;
  j["frame"] = "map";
  ordered_json plants = ordered_json::array();
  for (const auto& p : t.plants)
    plants.push_back({{"id", p.id},
                      {"bed", p.bed},
                      {"section", p.section},
                      {"index", p.index},
                      {"base", jv(p.base)},
                      {"height", round6(p.height)},
                      {"flowers", p.flowerIds}});
  j["plants"] = plants;
  ordered_json fl = ordered_json::array();
  for (const auto& f : t.flowers)
    fl.push_back({{"id", f.id},
                  {"plant", f.plantId},
                  {"type", toString(f.type)},
                  {"ripe", f.ripe},
                  {"bed", f.bed},
                  {"section", f.section},
                  {"aisle", f.aisle},
                  {"center", jv(f.center)},
                  {"cut_point", jv(f.cutPoint)},
                  {"peduncle_axis", jv(f.peduncleAxis)},
                  {"peduncle_start", jv(f.peduncleStart)},
                  {"peduncle_length", round6(f.peduncleLength)},
                  {"peduncle_radius", round6(f.peduncleRadius)},
                  {"model", f.model},
                  {"link", f.link},
                  {"peduncle_link", f.peduncleLink},
                  {"touching", f.touching}});
  j["flowers"] = fl;
  return j.dump(1) + "\n";
}

GroundTruth truthFromJson(const std::string& text, const std::string& source) {
  In in(source);
  const json j = in.parse(text);
  GroundTruth t;
  const json& plants = in.at(j, "plants", "");
  const json& flowers = in.at(j, "flowers", "");
  if (!plants.is_array() || !flowers.is_array())
    in.fail("plants", "plants and flowers must be arrays");
  for (std::size_t k = 0; k < plants.size(); ++k) {
    const std::string p = "plants[" + std::to_string(k) + "].";
    const json& e = plants[k];
    PlantTruth pt;
    pt.id = in.s(e, "id", p);
    pt.bed = in.i(e, "bed", p);
    pt.section = in.i(e, "section", p);
    pt.index = in.i(e, "index", p);
    pt.base = in.v3(e, "base", p);
    pt.height = in.d(e, "height", p);
    for (const auto& f : in.at(e, "flowers", p)) {
      if (!f.is_string()) in.fail(p + "flowers", "must be an array of ids");
      pt.flowerIds.push_back(f.get<std::string>());
    }
    t.plants.push_back(pt);
  }
  for (std::size_t k = 0; k < flowers.size(); ++k) {
    const std::string p = "flowers[" + std::to_string(k) + "].";
    const json& e = flowers[k];
    FlowerTruth f;
    f.id = in.s(e, "id", p);
    f.plantId = in.s(e, "plant", p);
    f.type = flowerTypeFrom(in, in.s(e, "type", p), p + "type");
    f.ripe = in.b(e, "ripe", p);
    f.bed = in.i(e, "bed", p);
    f.section = in.i(e, "section", p);
    f.aisle = in.i(e, "aisle", p);
    f.center = in.v3(e, "center", p);
    f.cutPoint = in.v3(e, "cut_point", p);
    f.peduncleAxis = in.v3(e, "peduncle_axis", p);
    f.peduncleStart = in.v3(e, "peduncle_start", p);
    f.peduncleLength = in.d(e, "peduncle_length", p);
    f.peduncleRadius = in.d(e, "peduncle_radius", p);
    f.model = in.s(e, "model", p);
    f.link = in.s(e, "link", p);
    f.peduncleLink = in.s(e, "peduncle_link", p);
    f.touching = in.s(e, "touching", p);
    t.flowers.push_back(f);
  }
  return t;
}

std::string floorMapToJson(const FloorMap& m) {
  ordered_json j;
  j["frame"] = "map";
  j["bounds"] = {{"min", jv(m.boundsMin)}, {"max", jv(m.boundsMax)}};
  j["dock"] = jpose(m.X_MapDock);
  ordered_json obs = ordered_json::array(), reg = ordered_json::array(), ai = ordered_json::array();
  for (const auto& p : m.obstacles)
    obs.push_back(polyJson(p));
  for (const auto& p : m.regions)
    reg.push_back(polyJson(p));
  for (const auto& a : m.aisles)
    ai.push_back({{"index", a.index},
                  {"y_center", round6(a.yCenter)},
                  {"y_min", round6(a.yMin)},
                  {"y_max", round6(a.yMax)},
                  {"x_min", round6(a.xMin)},
                  {"x_max", round6(a.xMax)},
                  {"drive_y_min", round6(a.driveYMin)},
                  {"drive_y_max", round6(a.driveYMax)}});
  j["obstacles"] = obs;
  j["regions"] = reg;
  j["aisles"] = ai;
  return j.dump(1) + "\n";
}

FloorMap floorMapFromJson(const std::string& text, const std::string& source) {
  In in(source);
  const json j = in.parse(text);
  FloorMap m;
  const json& b = in.at(j, "bounds", "");
  m.boundsMin = in.v2(in.at(b, "min", "bounds."), "bounds.min");
  m.boundsMax = in.v2(in.at(b, "max", "bounds."), "bounds.max");
  m.X_MapDock = in.pose(j, "dock", "");
  for (const char* key : {"obstacles", "regions"}) {
    const json& a = in.at(j, key, "");
    if (!a.is_array()) in.fail(key, "must be an array");
    for (std::size_t k = 0; k < a.size(); ++k)
      (std::string(key) == "obstacles" ? m.obstacles : m.regions)
          .push_back(polyFrom(in, a[k], std::string(key) + "[" + std::to_string(k) + "]."));
  }
  const json& a = in.at(j, "aisles", "");
  if (!a.is_array()) in.fail("aisles", "must be an array");
  for (std::size_t k = 0; k < a.size(); ++k) {
    const std::string p = "aisles[" + std::to_string(k) + "].";
    Aisle x;
    x.index = in.i(a[k], "index", p);
    x.yCenter = in.d(a[k], "y_center", p);
    x.yMin = in.d(a[k], "y_min", p);
    x.yMax = in.d(a[k], "y_max", p);
    x.xMin = in.d(a[k], "x_min", p);
    x.xMax = in.d(a[k], "x_max", p);
    x.driveYMin = in.d(a[k], "drive_y_min", p);
    x.driveYMax = in.d(a[k], "drive_y_max", p);
    m.aisles.push_back(x);
  }
  return m;
}

std::string manifestToJson(const WorldData& w) {
  ordered_json j;
  j["format"] = "fiore.world";
  j["version"] = 1;
  j["name"] = w.name;
  j["seed"] = w.seed;
  j["frame"] = "map";
  const auto& l = w.spec.lighting;
  j["lighting"] = {{"mode", toString(l.mode)}, {"ambient", l.ambient}, {"flash", l.flash}};
  j["dock"] = jpose(w.floorMap.X_MapDock);
  ordered_json models = ordered_json::array();
  for (const auto& m : w.models) {
    ordered_json e = {{"name", m.name}, {"urdf", m.urdf}, {"static", m.isStatic}};
    e["pose"] = jpose(m.X_MapModel);
    auto it = w.triangles.find(m.name);
    e["triangles"] = it == w.triangles.end() ? 0 : it->second;
    models.push_back(e);
  }
  j["models"] = models;
  j["ground_truth"] = "ground_truth.json";
  j["floor_map"] = "floor_map.json";
  j["spec"] = ordered_json::parse(specToJson(w.spec));
  return j.dump(1) + "\n";
}

WorldData manifestFromJson(const std::string& text, const std::string& source) {
  In in(source);
  const json j = in.parse(text);
  if (in.s(j, "format", "") != "fiore.world") in.fail("format", "must be \"fiore.world\"");
  if (in.i(j, "version", "") != 1) in.fail("version", "unsupported version (this fiore reads 1)");
  WorldData w;
  w.name = in.s(j, "name", "");
  const json& seed = in.at(j, "seed", "");
  if (!seed.is_number_unsigned() && !(seed.is_number_integer() && seed.get<long long>() >= 0))
    in.fail("seed", "must be a non-negative integer");
  w.seed = seed.get<std::uint64_t>();
  w.spec = parseSpecText(in.at(j, "spec", "").dump(), source + " (spec)");
  const json& models = in.at(j, "models", "");
  if (!models.is_array()) in.fail("models", "must be an array");
  for (std::size_t k = 0; k < models.size(); ++k) {
    const std::string p = "models[" + std::to_string(k) + "].";
    ModelEntry e;
    e.name = in.s(models[k], "name", p);
    e.urdf = in.s(models[k], "urdf", p);
    e.isStatic = in.b(models[k], "static", p);
    e.X_MapModel = in.pose(models[k], "pose", p);
    if (models[k].contains("triangles") && models[k]["triangles"].is_number_unsigned())
      w.triangles[e.name] = models[k]["triangles"].get<std::size_t>();
    w.models.push_back(e);
  }
  return w;
}

}  // namespace detail

namespace {

void writeText(const std::filesystem::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << text;
  if (!out) throw Error(ErrorCode::kInvalidArgument, p.string(), "", "cannot write the file");
}

std::string readText(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw Error(ErrorCode::kFileNotFound, p.string(), "", "cannot open the file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

void writeWorld(const GeneratedWorld& world, const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(fs::path(dir) / "models" / "meshes", ec);
  if (ec)
    throw Error(ErrorCode::kInvalidArgument, dir, "",
                "cannot create the directory: " + ec.message());
  for (const auto& [rel, text] : world.textFiles)
    writeText(fs::path(dir) / rel, text);
  for (const auto& [rel, mesh] : world.meshFiles)
    writeObj(mesh, (fs::path(dir) / rel).string());
}

LoadedWorld loadWorld(const std::string& dir, const UrdfLoadOptions& options) {
  namespace fs = std::filesystem;
  LoadedWorld lw;
  lw.directory = dir;
  const fs::path root(dir);
  const std::string manifest = (root / "world.json").string();
  lw.data = detail::manifestFromJson(readText(manifest), manifest);
  const std::string truth = (root / "ground_truth.json").string();
  lw.data.truth = detail::truthFromJson(readText(truth), truth);
  const std::string map = (root / "floor_map.json").string();
  lw.data.floorMap = detail::floorMapFromJson(readText(map), map);
  for (const auto& e : lw.data.models) {
    lw.models.push_back(loadUrdfFile((root / e.urdf).string(), options));
    if (options.loadMeshes) lw.data.triangles[e.name] = renderTriangles(lw.models.back());
  }
  return lw;
}

}  // namespace fiore::worlds
