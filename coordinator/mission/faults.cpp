#include "coordinator/mission/faults.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.hpp"

namespace fiore::coordinator {

namespace {

const char* const kFaultNames =
    "grasp-slip, cut-failure, false-positive, frame-drop, odometry-drift, blocked-aisle, "
    "planner-timeout, arm-stuck, none (clears the faults, e.g. on a resume)";

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

// Strict number: the whole string must be consumed and finite.
bool parseNumber(const std::string& s, double& out) {
  const std::string t = trim(s);
  if (t.empty()) return false;
  std::size_t used = 0;
  try {
    out = std::stod(t, &used);
  } catch (const std::exception&) {
    return false;
  }
  return used == t.size() && std::isfinite(out);
}

std::string fmt(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

}  // namespace

bool FaultPlan::empty() const {
  return graspSlip == 0 && cutFailure == 0 && falsePositive == 0 && frameDrop == 0 &&
         odometrySlip == 0 && !blockedAisle && plannerTimeouts == 0 && armStuckAfter == 0;
}

std::string FaultPlan::describe() const {
  std::vector<std::string> parts;
  if (graspSlip > 0) parts.push_back("grasp-slip:" + fmt(graspSlip));
  if (cutFailure > 0) parts.push_back("cut-failure:" + fmt(cutFailure));
  if (falsePositive > 0) parts.push_back("false-positive:" + fmt(falsePositive));
  if (frameDrop > 0) parts.push_back("frame-drop:" + fmt(frameDrop));
  if (odometrySlip > 0) parts.push_back("odometry-drift:" + fmt(odometrySlip));
  if (blockedAisle)
    parts.push_back(blockedAt ? "blocked-aisle:" + fmt(blockedAt->x()) + "," + fmt(blockedAt->y())
                              : std::string("blocked-aisle"));
  if (plannerTimeouts > 0) parts.push_back("planner-timeout:" + std::to_string(plannerTimeouts));
  if (armStuckAfter > 0) parts.push_back("arm-stuck:" + std::to_string(armStuckAfter));
  if (parts.empty()) return "none";
  std::string s;
  for (const auto& p : parts)
    s += (s.empty() ? "" : " ") + p;
  return s;
}

void addFault(FaultPlan& plan, const std::string& text, const std::string& source) {
  const std::string t = trim(text);
  const auto colon = t.find(':');
  const std::string name = t.substr(0, colon);
  const bool hasValue = colon != std::string::npos;
  const std::string value = hasValue ? t.substr(colon + 1) : "";
  const std::string element = "fault '" + text + "'";
  auto fail = [&](const std::string& why) {
    throw Error(ErrorCode::kInvalidArgument, source, element, why);
  };
  if (hasValue && trim(value).empty()) fail("the value after ':' is empty");
  if (name == "none") {
    // No fault: lets `--resume --fault none` clear the faults the mission was started with.
    if (hasValue) fail("'none' takes no value");
    return;
  }
  auto probability = [&](double& field, double def) {
    if (field != 0) fail("'" + name + "' is given twice");
    double p = def;
    if (hasValue && !parseNumber(value, p)) fail("'" + value + "' is not a number");
    if (p <= 0 || p > 1) fail("probability must be in (0, 1], got " + fmt(p));
    field = p;
  };
  if (name == "grasp-slip") {
    probability(plan.graspSlip, kDefaultGraspSlip);
  } else if (name == "cut-failure") {
    probability(plan.cutFailure, kDefaultCutFailure);
  } else if (name == "false-positive") {
    probability(plan.falsePositive, kDefaultFalsePositive);
  } else if (name == "frame-drop") {
    probability(plan.frameDrop, kDefaultFrameDrop);
  } else if (name == "odometry-drift") {
    if (plan.odometrySlip != 0) fail("'odometry-drift' is given twice");
    double s = kDefaultOdometrySlip;
    if (hasValue && !parseNumber(value, s)) fail("'" + value + "' is not a number");
    if (s <= 0 || s > 0.5) fail("wheel slip must be in (0, 0.5], got " + fmt(s));
    plan.odometrySlip = s;
  } else if (name == "blocked-aisle") {
    if (plan.blockedAisle) fail("'blocked-aisle' is given twice");
    plan.blockedAisle = true;
    if (hasValue) {
      const auto comma = value.find(',');
      double x = 0, y = 0;
      if (comma == std::string::npos || !parseNumber(value.substr(0, comma), x) ||
          !parseNumber(value.substr(comma + 1), y))
        fail("expected 'blocked-aisle:x,y' with two numbers (map metres), got '" + value + "'");
      plan.blockedAt = Vec2(x, y);
    }
  } else if (name == "planner-timeout") {
    if (plan.plannerTimeouts != 0) fail("'planner-timeout' is given twice");
    double n = kDefaultPlannerTimeouts;
    if (hasValue && !parseNumber(value, n)) fail("'" + value + "' is not a number");
    if (n < 1 || n > 1000 || n != std::floor(n))
      fail("the number of timed-out plans must be an integer in [1, 1000], got " + fmt(n));
    plan.plannerTimeouts = static_cast<int>(n);
  } else if (name == "arm-stuck") {
    if (plan.armStuckAfter != 0) fail("'arm-stuck' is given twice");
    double n = kDefaultArmStuckAfter;
    if (hasValue && !parseNumber(value, n)) fail("'" + value + "' is not a number");
    if (n < 1 || n > 100000 || n != std::floor(n))
      fail("the number of trajectories the arm obeys must be an integer in [1, 100000], got " +
           fmt(n));
    plan.armStuckAfter = static_cast<int>(n);
  } else {
    fail("unknown fault '" + name + "' (known: " + kFaultNames + ")");
  }
}

FaultPlan parseFaults(const std::vector<std::string>& texts, const std::string& source) {
  FaultPlan plan;
  for (const auto& t : texts)
    addFault(plan, t, source);
  return plan;
}

MissionConfig parseMissionConfigText(const std::string& text, const std::string& source) {
  using nlohmann::json;
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    throw Error(ErrorCode::kParseError, source, "", e.what());
  }
  if (!j.is_object())
    throw Error(ErrorCode::kInvalidArgument, source, "", "the mission config must be an object");
  MissionConfig c;
  auto bad = [&](const std::string& key, const std::string& why) {
    throw Error(ErrorCode::kInvalidArgument, source, key, why);
  };
  auto number = [&](const json& v, const std::string& key, double lo, double hi) {
    if (!v.is_number()) bad(key, "must be a number");
    const double x = v.get<double>();
    if (!(x >= lo && x <= hi))
      bad(key, "must be in [" + fmt(lo) + ", " + fmt(hi) + "], got " + fmt(x));
    return x;
  };
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& k = it.key();
    const json& v = it.value();
    if (k == "faults") {
      if (!v.is_array()) bad(k, "must be an array of fault strings");
      for (std::size_t i = 0; i < v.size(); ++i) {
        if (!v[i].is_string()) bad(k + "[" + std::to_string(i) + "]", "must be a string");
        addFault(c.faults, v[i].get<std::string>(), source + ": faults[" + std::to_string(i) + "]");
        c.faultTexts.push_back(v[i].get<std::string>());
      }
    } else if (k == "max_plants") {
      if (!v.is_number_integer() || v.get<long long>() < 0 || v.get<long long>() > 100000)
        bad(k, "must be an integer in [0, 100000]");
      c.maxPlants = v.get<int>();
    } else if (k == "battery") {
      if (!v.is_object()) bad(k, "must be an object");
      for (auto b = v.begin(); b != v.end(); ++b) {
        if (b.key() == "capacity_wh")
          c.batteryCapacityWh = number(b.value(), "battery.capacity_wh", 0.01, 1e6);
        else if (b.key() == "initial_state_of_charge")
          c.initialStateOfCharge = number(b.value(), "battery.initial_state_of_charge", 0.0, 1.0);
        else
          bad("battery." + b.key(), "unknown key (known: capacity_wh, initial_state_of_charge)");
      }
    } else if (k == "low_battery") {
      c.lowBattery = number(v, k, 0.0, 0.9);
    } else if (k == "seed") {
      if (!v.is_number_unsigned()) bad(k, "must be a non-negative integer");
      c.seed = v.get<std::uint64_t>();
    } else if (k == "pair_plants_within") {
      c.pairPlantsWithin = number(v, k, 0.0, 2.0);
    } else if (k == "retry_shifted") {
      if (!v.is_boolean()) bad(k, "must be true or false");
      c.retryShifted = v.get<bool>();
    } else if (k == "approach_stand_off") {
      c.approachStandOff = number(v, k, 0.02, 0.5);
    } else {
      bad(k,
          "unknown key (known: faults, max_plants, battery, low_battery, seed, "
          "pair_plants_within, retry_shifted, approach_stand_off)");
    }
  }
  return c;
}

MissionConfig parseMissionConfigFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(ErrorCode::kFileNotFound, path, "", "cannot open the mission config");
  std::ostringstream ss;
  ss << f.rdbuf();
  return parseMissionConfigText(ss.str(), path);
}

// ------------------------------------------------------------------ camera decorator

FaultyCamera::FaultyCamera(CameraInterface& inner, double frameDrop, double falsePositive,
                           std::uint64_t seed)
    : inner_(inner), frameDrop_(frameDrop), falsePositive_(falsePositive), rng_(seed) {
  if (!(frameDrop >= 0 && frameDrop <= 1 && falsePositive >= 0 && falsePositive <= 1))
    throw Error(ErrorCode::kInvalidArgument, "faulty camera", "probabilities", "must be in [0, 1]");
}

RgbdImage FaultyCamera::capture() {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  // Draw both numbers every time so the sequence does not depend on which faults are on.
  const double drop = u(rng_), fp = u(rng_);
  if (drop < frameDrop_) {
    ++dropped_;
    throw Error(ErrorCode::kNoSolution, "camera", "capture",
                "frame dropped (fault injection: frame-drop)");
  }
  RgbdImage img = inner_.capture();
  if (fp < falsePositive_ && paintFalseFlower(img, rng_)) ++painted_;
  return img;
}

bool paintFalseFlower(RgbdImage& img, std::mt19937_64& rng, Vec2* centerPx, double* radiusPx) {
  const int W = img.colorIntrinsics.width, H = img.colorIntrinsics.height;
  if (W <= 0 || H <= 0 || img.color.size() != static_cast<std::size_t>(W) * H * 3) return false;
  auto green = [&](int u, int v) {
    if (u < 0 || v < 0 || u >= W || v >= H) return false;
    const std::uint8_t* p = &img.color[(static_cast<std::size_t>(v) * W + u) * 3];
    return p[1] > p[0] + 12 && p[1] > p[2] + 12 && p[1] > 40;
  };
  // Depth at a colour pixel (the streams have their own intrinsics; same optical axis).
  auto depthAt = [&](int u, int v) -> double {
    const auto& Kc = img.colorIntrinsics;
    const auto& Kd = img.depthIntrinsics;
    if (Kd.width <= 0 || img.depth.size() != static_cast<std::size_t>(Kd.width) * Kd.height)
      return 0.0;
    const double xn = (u + 0.5 - Kc.cx) / Kc.fx, yn = (v + 0.5 - Kc.cy) / Kc.fy;
    const int du = static_cast<int>(std::floor(Kd.cx + xn * Kd.fx));
    const int dv = static_cast<int>(std::floor(Kd.cy + yn * Kd.fy));
    if (du < 0 || dv < 0 || du >= Kd.width || dv >= Kd.height) return 0.0;
    const float d = img.depth[static_cast<std::size_t>(dv) * Kd.width + du];
    return std::isfinite(d) && d > 0 ? d : 0.0;
  };
  std::uniform_int_distribution<int> U(0, W - 1), V(0, H - 1);
  for (int attempt = 0; attempt < 400; ++attempt) {
    const int u = U(rng), v = V(rng);
    if (!green(u, v)) continue;
    const double z = depthAt(u, v);
    if (z <= 0.1) continue;
    // A bloom of about 4 cm radius at that depth, at least 6 px.
    const double r = std::max(6.0, img.colorIntrinsics.fx * 0.04 / z);
    if (r > 0.25 * std::min(W, H)) continue;
    // Mostly on leaf: 12 probes on the rim and the centre must be green.
    int ok = 0;
    for (int k = 0; k < 12; ++k) {
      const double a = 2.0 * 3.14159265358979323846 * k / 12;
      ok += green(static_cast<int>(u + 0.8 * r * std::cos(a)),
                  static_cast<int>(v + 0.8 * r * std::sin(a)));
    }
    if (ok < 10) continue;
    const int r2 = static_cast<int>(std::ceil(r));
    std::uniform_int_distribution<int> noise(-6, 6);
    for (int dv = -r2; dv <= r2; ++dv)
      for (int du = -r2; du <= r2; ++du) {
        if (du * du + dv * dv > r * r) continue;
        const int x = u + du, y = v + dv;
        if (x < 0 || y < 0 || x >= W || y >= H) continue;
        std::uint8_t* p = &img.color[(static_cast<std::size_t>(y) * W + x) * 3];
        // Petal yellow-orange, darker toward the rim like a shaded bloom.
        const double shade = 1.0 - 0.15 * std::sqrt(du * du + dv * dv) / r;
        p[0] = static_cast<std::uint8_t>(std::clamp(250.0 * shade + noise(rng), 0.0, 255.0));
        p[1] = static_cast<std::uint8_t>(std::clamp(212.0 * shade + noise(rng), 0.0, 255.0));
        p[2] = static_cast<std::uint8_t>(std::clamp(15.0 + noise(rng), 0.0, 255.0));
      }
    if (centerPx) *centerPx = Vec2(u, v);
    if (radiusPx) *radiusPx = r;
    return true;
  }
  return false;
}

}  // namespace fiore::coordinator

namespace fiore::coordinator {

void StuckArm::executeTrajectory(const JointTrajectory& trajectory) {
  if (executed_ < obey_) {
    ++executed_;
    inner_.executeTrajectory(trajectory);
    return;
  }
  ++ignored_;
}

void StuckArm::commandPositions(const std::vector<double>& positions) {
  if (executed_ < obey_) {
    inner_.commandPositions(positions);
    return;
  }
  ++ignored_;
}

void StuckArm::commandVelocities(const std::vector<double>& velocities) {
  if (executed_ < obey_) {
    inner_.commandVelocities(velocities);
    return;
  }
  ++ignored_;
}

}  // namespace fiore::coordinator
