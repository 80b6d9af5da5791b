#include "worlds/spec.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "core/error.hpp"

namespace fiore::worlds {

extern const char* const kDefaultWorldJson;  // generated from worlds/default_world.json

namespace {

using nlohmann::json;

std::string fmtNum(double v) {
  std::ostringstream os;
  os.precision(12);
  os << v;
  return os.str();
}

// Classic edit distance; used to suggest the key a typo most likely meant.
std::size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j)
    prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const bool same = std::tolower(static_cast<unsigned char>(a[i - 1])) ==
                        std::tolower(static_cast<unsigned char>(b[j - 1]));
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (same ? 0 : 1)});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

std::string describeValue(const json& v) {
  std::string s = v.dump();
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  const char* kind = v.is_string()           ? "string"
                     : v.is_boolean()        ? "boolean"
                     : v.is_number_integer() ? "integer"
                     : v.is_number()         ? "number"
                     : v.is_array()          ? "array"
                     : v.is_object()         ? "object"
                                             : "null";
  return s + " (" + kind + ")";
}

// Reads one JSON object, remembering which keys were consumed so finish() can reject the rest.
class ObjectReader {
 public:
  ObjectReader(const json* j, std::string path, const std::string* source)
      : j_(j), path_(std::move(path)), source_(source) {
    if (j_ && !j_->is_object())
      fail(path_.empty() ? "(root)" : path_, "must be an object, got " + describeValue(*j_));
  }

  [[noreturn]] void fail(const std::string& element, const std::string& reason) const {
    throw Error(ErrorCode::kInvalidSpec, *source_, element, reason);
  }
  std::string at(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  const json* get(const std::string& key) {
    known_.insert(key);
    if (!j_) return nullptr;
    auto it = j_->find(key);
    return it == j_->end() ? nullptr : &*it;
  }
  bool has(const std::string& key) const { return j_ && j_->contains(key); }

  double number(const std::string& key, double def, double lo, double hi, const char* unit = "") {
    const json* v = get(key);
    if (!v) return def;
    return checkNumber(*v, at(key), lo, hi, unit);
  }
  double requiredNumber(const std::string& key, double lo, double hi, const char* unit = "") {
    const json* v = get(key);
    if (!v) fail(at(key), "is required (a number in [" + fmtNum(lo) + ", " + fmtNum(hi) + "])");
    return checkNumber(*v, at(key), lo, hi, unit);
  }
  int integer(const std::string& key, int def, int lo, int hi) {
    const json* v = get(key);
    if (!v) return def;
    return checkInt(*v, at(key), lo, hi);
  }
  int requiredInteger(const std::string& key, int lo, int hi) {
    const json* v = get(key);
    if (!v)
      fail(at(key),
           "is required (an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "])");
    return checkInt(*v, at(key), lo, hi);
  }
  bool boolean(const std::string& key, bool def) {
    const json* v = get(key);
    if (!v) return def;
    if (!v->is_boolean()) fail(at(key), "must be true or false, got " + describeValue(*v));
    return v->get<bool>();
  }
  std::string string(const std::string& key, const std::string& def) {
    const json* v = get(key);
    if (!v) return def;
    if (!v->is_string()) fail(at(key), "must be a string, got " + describeValue(*v));
    return v->get<std::string>();
  }
  std::string requiredString(const std::string& key) {
    const json* v = get(key);
    if (!v) fail(at(key), "is required (a string)");
    if (!v->is_string()) fail(at(key), "must be a string, got " + describeValue(*v));
    return v->get<std::string>();
  }
  Range range(const std::string& key, Range def, double lo, double hi, const char* unit = "") {
    const json* v = get(key);
    if (!v) return def;
    const std::string p = at(key);
    if (!v->is_array() || v->size() != 2)
      fail(p, "must be [min, max] (two numbers in [" + fmtNum(lo) + ", " + fmtNum(hi) + "]" + unit +
                  "), got " + describeValue(*v));
    Range r{checkNumber((*v)[0], p + "[0]", lo, hi, unit),
            checkNumber((*v)[1], p + "[1]", lo, hi, unit)};
    if (r.min > r.max) fail(p, "min " + fmtNum(r.min) + " exceeds max " + fmtNum(r.max));
    return r;
  }
  IntRange intRange(const std::string& key, IntRange def, int lo, int hi) {
    const json* v = get(key);
    if (!v) return def;
    const std::string p = at(key);
    if (!v->is_array() || v->size() != 2)
      fail(p, "must be [min, max] (two integers in [" + std::to_string(lo) + ", " +
                  std::to_string(hi) + "]), got " + describeValue(*v));
    IntRange r{checkInt((*v)[0], p + "[0]", lo, hi), checkInt((*v)[1], p + "[1]", lo, hi)};
    if (r.min > r.max)
      fail(p, "min " + std::to_string(r.min) + " exceeds max " + std::to_string(r.max));
    return r;
  }
  Vec3 vec3(const std::string& key, const Vec3& def, double lo, double hi, bool required) {
    const json* v = get(key);
    if (!v) {
      if (required) fail(at(key), "is required ([x, y, z] in m)");
      return def;
    }
    const std::string p = at(key);
    if (!v->is_array() || v->size() != 3)
      fail(p, "must be [x, y, z] (three numbers), got " + describeValue(*v));
    return Vec3(checkNumber((*v)[0], p + "[0]", lo, hi, " m"),
                checkNumber((*v)[1], p + "[1]", lo, hi, " m"),
                checkNumber((*v)[2], p + "[2]", lo, hi, " m"));
  }
  Vec2 vec2(const std::string& key, double lo, double hi) {
    const json* v = get(key);
    if (!v) fail(at(key), "is required ([x, y] in m, map frame)");
    const std::string p = at(key);
    if (!v->is_array() || v->size() != 2)
      fail(p, "must be [x, y] (two numbers), got " + describeValue(*v));
    return Vec2(checkNumber((*v)[0], p + "[0]", lo, hi, " m"),
                checkNumber((*v)[1], p + "[1]", lo, hi, " m"));
  }
  ObjectReader object(const std::string& key) {
    const json* v = get(key);
    return ObjectReader(v, at(key), source_);
  }

  // Unknown keys are almost always typos: name the nearest known key.
  void finish() const {
    if (!j_) return;
    for (auto it = j_->begin(); it != j_->end(); ++it) {
      if (known_.count(it.key())) continue;
      std::string best;
      std::size_t bestD = std::numeric_limits<std::size_t>::max();
      for (const auto& k : known_) {
        const std::size_t d = editDistance(it.key(), k);
        if (d < bestD) bestD = d, best = k;
      }
      std::string reason = "unknown key";
      if (!best.empty() && bestD <= std::max<std::size_t>(2, best.size() / 3))
        reason += "; did you mean '" + best + "'?";
      std::string all;
      for (const auto& k : known_)
        all += (all.empty() ? "" : ", ") + k;
      reason += " (known keys: " + all + ")";
      fail(at(it.key()), reason);
    }
  }

 private:
  double checkNumber(const json& v, const std::string& p, double lo, double hi,
                     const char* unit) const {
    const std::string want = "must be a number in [" + fmtNum(lo) + ", " + fmtNum(hi) + "]" + unit;
    if (!v.is_number()) fail(p, want + ", got " + describeValue(v));
    const double d = v.get<double>();
    if (!std::isfinite(d) || d < lo || d > hi) fail(p, want + ", got " + fmtNum(d));
    return d;
  }
  int checkInt(const json& v, const std::string& p, int lo, int hi) const {
    const std::string want =
        "must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    if (!v.is_number_integer()) {
      // 3.0 is accepted as 3: JSON writers often emit integral doubles.
      if (v.is_number_float() && std::floor(v.get<double>()) == v.get<double>() &&
          std::abs(v.get<double>()) < 1e9) {
        const int i = static_cast<int>(v.get<double>());
        if (i < lo || i > hi) fail(p, want + ", got " + std::to_string(i));
        return i;
      }
      fail(p, want + ", got " + describeValue(v));
    }
    const long long i = v.get<long long>();
    if (i < lo || i > hi) fail(p, want + ", got " + std::to_string(i));
    return static_cast<int>(i);
  }

  const json* j_;
  std::string path_;
  const std::string* source_;
  std::set<std::string> known_;
};

bool validName(const std::string& s) {
  if (s.empty() || s.size() > 64) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
  });
}

GreenhouseSpec parseJson(const json& root, const std::string& source) {
  GreenhouseSpec s;
  ObjectReader r(&root, "", &source);
  s.name = r.requiredString("name");
  if (!validName(s.name))
    r.fail("name", "must be 1-64 characters of [A-Za-z0-9_-], got \"" + s.name + "\"");
  if (const json* v = r.get("seed")) {
    if (v->is_number_unsigned()) {
      s.seed = v->get<std::uint64_t>();
    } else if (v->is_number_integer() && v->get<long long>() >= 0) {
      s.seed = static_cast<std::uint64_t>(v->get<long long>());
    } else {
      r.fail("seed", "must be an integer in [0, 18446744073709551615], got " + describeValue(*v));
    }
  }

  {
    auto b = r.object("beds");
    if (!r.has("beds"))
      r.fail("beds",
             "is required (an object with at least 'count' and "
             "'plantsPerBed' or 'length')");
    auto& o = s.beds;
    o.count = b.requiredInteger("count", 1, 50);
    o.segments = b.integer("segments", o.segments, 1, 20);
    o.plantSpacing = b.number("plantSpacing", o.plantSpacing, 0.2, 3.0, " m");
    o.endMargin = b.number("endMargin", o.endMargin, 0.05, 2.0, " m");
    o.tubWidth = b.number("tubWidth", o.tubWidth, 0.1, 1.5, " m");
    o.tubHeight = b.number("tubHeight", o.tubHeight, 0.05, 0.8, " m");
    o.aisleWidth = b.number("aisleWidth", o.aisleWidth, 0.8, 6.0, " m");
    o.crossAisleWidth = b.number("crossAisleWidth", o.crossAisleWidth, 0.8, 10.0, " m");
    const bool hasCount = b.has("plantsPerBed"), hasLength = b.has("length");
    if (hasCount && hasLength)
      b.fail(b.at("length"), "give either 'length' or 'plantsPerBed', not both");
    if (!hasCount && !hasLength)
      b.fail(b.at("plantsPerBed"), "is required (an integer in [1, 200]; or give 'length' in m)");
    if (hasCount) {
      o.plantsPerBed = b.requiredInteger("plantsPerBed", 1, 200);
      b.get("length");
    } else {
      b.get("plantsPerBed");
      const double len = b.requiredNumber("length", 0.3, 200.0, " m");
      const double usable = len - 2.0 * o.endMargin;
      if (usable < 0.0)
        b.fail(b.at("length"), "must be at least 2 * endMargin = " + fmtNum(2 * o.endMargin) +
                                   " m, got " + fmtNum(len));
      o.plantsPerBed = static_cast<int>(std::floor(usable / o.plantSpacing + 1e-9)) + 1;
      if (o.plantsPerBed > 200) b.fail(b.at("length"), "gives more than 200 plants per bed");
    }
    const long total = static_cast<long>(o.count) * o.segments * o.plantsPerBed;
    if (total > 5000)  // keeps a hostile spec from exhausting memory and disk
      b.fail(b.at(hasCount ? "plantsPerBed" : "length"),
             "count x segments x plants per bed = " + std::to_string(total) +
                 " plants; at most 5000 are supported");
    b.finish();
  }
  {
    auto c = r.object("catwalks");
    auto& o = s.catwalks;
    o.enabled = c.boolean("enabled", o.enabled);
    o.width = c.number("width", o.width, 0.2, 6.0, " m");
    o.thickness = c.number("thickness", o.thickness, 0.002, 0.05, " m");
    if (o.width > s.beds.aisleWidth)
      c.fail(c.at("width"), "must not exceed beds.aisleWidth = " + fmtNum(s.beds.aisleWidth) +
                                " m, got " + fmtNum(o.width));
    c.finish();
  }
  {
    auto p = r.object("plants");
    auto& o = s.plants;
    o.height = p.range("height", o.height, 0.5, 1.2, " m");
    if (o.height.min < s.beds.tubHeight + 0.2)
      p.fail(p.at("height[0]"),
             "must be at least beds.tubHeight + 0.2 = " + fmtNum(s.beds.tubHeight + 0.2) +
                 " m, got " + fmtNum(o.height.min));
    o.stemRadius = p.number("stemRadius", o.stemRadius, 0.003, 0.04, " m");
    o.leaves = p.intRange("leaves", o.leaves, 0, 30);
    o.leafLength = p.range("leafLength", o.leafLength, 0.05, 0.6, " m");
    o.lateralSpread = p.number("lateralSpread", o.lateralSpread, 0.08, 1.0, " m");
    o.stringHeight = p.number("stringHeight", o.stringHeight, 0.5, 5.0, " m");
    if (o.stringHeight < o.height.max)
      p.fail(p.at("stringHeight"), "must be at least plants.height max = " + fmtNum(o.height.max) +
                                       " m, got " + fmtNum(o.stringHeight));
    p.finish();
  }
  {
    auto f = r.object("flowers");
    auto& o = s.flowers;
    o.perPlant = f.intRange("perPlant", o.perPlant, 0, 20);
    {
      auto m = f.object("mix");
      o.maleOpen = m.number("maleOpen", o.maleOpen, 0.0, 1e6);
      o.maleClosed = m.number("maleClosed", o.maleClosed, 0.0, 1e6);
      o.female = m.number("female", o.female, 0.0, 1e6);
      if (o.maleOpen + o.maleClosed + o.female <= 0.0)
        m.fail(f.at("mix"), "weights must not all be zero");
      m.finish();
    }
    o.peduncleLength = f.range("peduncleLength", o.peduncleLength, 0.03, 0.30, " m");
    o.peduncleRadius = f.number("peduncleRadius", o.peduncleRadius, 0.001, 0.012, " m");
    o.band = f.range("band", o.band, 0.1, 1.3, " m");
    if (o.band.min < s.beds.tubHeight + 0.05)
      f.fail(f.at("band[0]"),
             "must be at least beds.tubHeight + 0.05 = " + fmtNum(s.beds.tubHeight + 0.05) +
                 " m, got " + fmtNum(o.band.min));
    o.elevationDeg = f.range("elevationDeg", o.elevationDeg, -30.0, 80.0, " deg");
    o.azimuthSpreadDeg = f.number("azimuthSpreadDeg", o.azimuthSpreadDeg, 0.0, 90.0, " deg");
    o.cutFromFlower = f.number("cutFromFlower", o.cutFromFlower, 0.005, 0.1, " m");
    if (o.cutFromFlower > o.peduncleLength.min - 0.01)
      f.fail(f.at("cutFromFlower"),
             "must be at most peduncleLength min - 0.01 = " + fmtNum(o.peduncleLength.min - 0.01) +
                 " m, got " + fmtNum(o.cutFromFlower));
    o.touchingFraction = f.number("touchingFraction", o.touchingFraction, 0.0, 1.0);
    f.finish();
  }
  {
    auto l = r.object("lighting");
    auto& o = s.lighting;
    const std::string mode = l.string("mode", toString(o.mode));
    if (mode == "flash")
      o.mode = LightingMode::kFlash;
    else if (mode == "ambient")
      o.mode = LightingMode::kAmbient;
    else if (mode == "dim")
      o.mode = LightingMode::kDim;
    else
      l.fail(l.at("mode"), "must be one of \"flash\", \"ambient\", \"dim\", got \"" + mode + "\"");
    o.ambient = l.number("ambient", o.ambient, 0.0, 1.0);
    o.flash = l.number("flash", o.flash, 0.0, 1.0);
    l.finish();
  }
  {
    auto d = r.object("dock");
    auto& o = s.dock;
    o.aisle = d.integer("aisle", o.aisle, 0, s.beds.count);
    o.wallGap = d.number("wallGap", o.wallGap, 0.5, 5.0, " m");
    o.stationSize = d.vec3("stationSize", o.stationSize, 0.05, 3.0, false);
    if (o.stationSize.x() > o.wallGap - 0.45)
      d.fail(d.at("stationSize[0]"),
             "must leave 0.45 m for the docked platform: at most "
             "dock.wallGap - 0.45 = " +
                 fmtNum(o.wallGap - 0.45) + " m, got " + fmtNum(o.stationSize.x()));
    d.finish();
  }
  {
    auto w = r.object("walls");
    auto& o = s.walls;
    o.height = w.number("height", o.height, 0.5, 10.0, " m");
    o.thickness = w.number("thickness", o.thickness, 0.02, 1.0, " m");
    o.frontMargin = w.number("frontMargin", o.frontMargin, 0.8, 20.0, " m");
    o.backMargin = w.number("backMargin", o.backMargin, 0.8, 20.0, " m");
    // The outer aisles default to the inner aisle width so every bed has two working sides.
    o.sideMargin = w.number("sideMargin", s.beds.aisleWidth, 0.3, 20.0, " m");
    if (o.frontMargin < s.dock.wallGap + 1.0)
      w.fail(w.at("frontMargin"),
             "must be at least dock.wallGap + 1.0 = " + fmtNum(s.dock.wallGap + 1.0) +
                 " m (room for the docked robot), got " + fmtNum(o.frontMargin));
    w.finish();
  }
  if (const json* obs = r.get("obstacles")) {
    if (!obs->is_array()) r.fail("obstacles", "must be an array, got " + describeValue(*obs));
    std::set<std::string> names;
    for (std::size_t i = 0; i < obs->size(); ++i) {
      ObjectReader o(&(*obs)[i], "obstacles[" + std::to_string(i) + "]", &source);
      BoxObstacle b;
      b.name = o.string("name", "obstacle_" + std::to_string(i));
      if (!validName(b.name))
        o.fail(o.at("name"), "must be 1-64 characters of [A-Za-z0-9_-], got \"" + b.name + "\"");
      if (!names.insert(b.name).second) o.fail(o.at("name"), "duplicate name \"" + b.name + "\"");
      b.center = o.vec2("center", -1000.0, 1000.0);
      b.size = o.vec3("size", b.size, 0.01, 20.0, true);
      b.yaw = o.number("yaw", 0.0, -7.0, 7.0, " rad");
      o.finish();
      s.obstacles.push_back(b);
    }
  }
  r.finish();
  return s;
}

json rangeJson(Range r) {
  return json::array({r.min, r.max});
}
json rangeJson(IntRange r) {
  return json::array({r.min, r.max});
}
json vecJson(const Vec3& v) {
  return json::array({v.x(), v.y(), v.z()});
}

}  // namespace

const char* toString(LightingMode mode) {
  switch (mode) {
    case LightingMode::kFlash: return "flash";
    case LightingMode::kAmbient: return "ambient";
    case LightingMode::kDim: return "dim";
  }
  return "flash";
}

GreenhouseSpec parseSpecText(const std::string& text, const std::string& sourceName) {
  json root;
  try {
    root = json::parse(text);
  } catch (const json::parse_error& e) {
    throw Error(ErrorCode::kParseError, sourceName, "byte " + std::to_string(e.byte),
                std::string("malformed JSON: ") + e.what());
  }
  return parseJson(root, sourceName);
}

GreenhouseSpec parseSpecFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(ErrorCode::kFileNotFound, path, "", "cannot open the spec file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parseSpecText(ss.str(), path);
}

const std::string& defaultSpecText() {
  static const std::string text(kDefaultWorldJson);
  return text;
}

GreenhouseSpec defaultSpec() {
  return parseSpecText(defaultSpecText(), "<default_world.json>");
}

std::string specToJson(const GreenhouseSpec& s) {
  json j;
  j["name"] = s.name;
  j["seed"] = s.seed;
  j["beds"] = {{"count", s.beds.count},
               {"segments", s.beds.segments},
               {"plantsPerBed", s.beds.plantsPerBed},
               {"plantSpacing", s.beds.plantSpacing},
               {"endMargin", s.beds.endMargin},
               {"tubWidth", s.beds.tubWidth},
               {"tubHeight", s.beds.tubHeight},
               {"aisleWidth", s.beds.aisleWidth},
               {"crossAisleWidth", s.beds.crossAisleWidth}};
  j["catwalks"] = {{"enabled", s.catwalks.enabled},
                   {"width", s.catwalks.width},
                   {"thickness", s.catwalks.thickness}};
  j["plants"] = {
      {"height", rangeJson(s.plants.height)},    {"stemRadius", s.plants.stemRadius},
      {"leaves", rangeJson(s.plants.leaves)},    {"leafLength", rangeJson(s.plants.leafLength)},
      {"lateralSpread", s.plants.lateralSpread}, {"stringHeight", s.plants.stringHeight}};
  const auto& f = s.flowers;
  j["flowers"] = {
      {"perPlant", rangeJson(f.perPlant)},
      {"mix", {{"maleOpen", f.maleOpen}, {"maleClosed", f.maleClosed}, {"female", f.female}}},
      {"peduncleLength", rangeJson(f.peduncleLength)},
      {"peduncleRadius", f.peduncleRadius},
      {"band", rangeJson(f.band)},
      {"elevationDeg", rangeJson(f.elevationDeg)},
      {"azimuthSpreadDeg", f.azimuthSpreadDeg},
      {"cutFromFlower", f.cutFromFlower},
      {"touchingFraction", f.touchingFraction}};
  j["lighting"] = {{"mode", toString(s.lighting.mode)},
                   {"ambient", s.lighting.ambient},
                   {"flash", s.lighting.flash}};
  j["dock"] = {{"aisle", s.dock.aisle},
               {"wallGap", s.dock.wallGap},
               {"stationSize", vecJson(s.dock.stationSize)}};
  j["walls"] = {{"height", s.walls.height},
                {"thickness", s.walls.thickness},
                {"frontMargin", s.walls.frontMargin},
                {"backMargin", s.walls.backMargin},
                {"sideMargin", s.walls.sideMargin}};
  json obs = json::array();
  for (const auto& o : s.obstacles)
    obs.push_back({{"name", o.name},
                   {"center", json::array({o.center.x(), o.center.y()})},
                   {"size", vecJson(o.size)},
                   {"yaw", o.yaw}});
  j["obstacles"] = obs;
  return j.dump(2) + "\n";
}

}  // namespace fiore::worlds
