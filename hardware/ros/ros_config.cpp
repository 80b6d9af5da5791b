#include "hardware/ros/ros_config.hpp"

#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.hpp"

namespace fiore::hardware {

namespace {

using Json = nlohmann::json;

struct Fields {
  std::map<std::string, std::string RosConfig::*> strings;
  std::map<std::string, double RosConfig::*> numbers;
};

const Fields& fields() {
  static const Fields f = [] {
    Fields x;
    x.strings = {{"node_name", &RosConfig::nodeName},
                 {"master_uri", &RosConfig::masterUri},
                 {"arm_action", &RosConfig::armAction},
                 {"joint_states", &RosConfig::jointStates},
                 {"arm_velocity_command", &RosConfig::armVelocityCommand},
                 {"gripper_action", &RosConfig::gripperAction},
                 {"cutter_command", &RosConfig::cutterCommand},
                 {"cutter_state", &RosConfig::cutterState},
                 {"cutter_count", &RosConfig::cutterCount},
                 {"cmd_vel", &RosConfig::cmdVel},
                 {"odom", &RosConfig::odom},
                 {"tf", &RosConfig::tf},
                 {"wheel_states", &RosConfig::wheelStates},
                 {"odom_frame", &RosConfig::odomFrame},
                 {"base_frame", &RosConfig::baseFrame},
                 {"color_image", &RosConfig::colorImage},
                 {"color_info", &RosConfig::colorInfo},
                 {"depth_image", &RosConfig::depthImage},
                 {"depth_info", &RosConfig::depthInfo},
                 {"scan", &RosConfig::scan},
                 {"battery", &RosConfig::battery},
                 {"emergency_stop", &RosConfig::emergencyStop}};
    x.numbers = {{"base_command_timeout", &RosConfig::baseCommandTimeout},
                 {"base_command_rate", &RosConfig::baseCommandRate},
                 {"state_timeout", &RosConfig::stateTimeout},
                 {"connect_timeout", &RosConfig::connectTimeout},
                 {"master_check_period", &RosConfig::masterCheckPeriod},
                 {"velocity_scale", &RosConfig::velocityScale},
                 {"position_margin", &RosConfig::positionMargin},
                 {"goal_position_tolerance", &RosConfig::goalPositionTolerance},
                 {"goal_time_tolerance", &RosConfig::goalTimeTolerance},
                 {"camera_timeout", &RosConfig::cameraTimeout},
                 {"camera_sync_tolerance", &RosConfig::cameraSyncTolerance},
                 {"driver_wait_timeout", &RosConfig::driverWaitTimeout}};
    return x;
  }();
  return f;
}

[[noreturn]] void bad(const std::string& source, const std::string& key, const std::string& why) {
  throw Error(ErrorCode::kInvalidSpec, source, "key '" + key + "'", why);
}

}  // namespace

RosConfig parseRosConfig(const std::string& jsonText, const std::string& source) {
  Json j;
  try {
    j = Json::parse(jsonText);
  } catch (const Json::parse_error& e) {
    throw Error(ErrorCode::kParseError, source, "JSON", e.what());
  }
  if (!j.is_object()) throw Error(ErrorCode::kInvalidSpec, source, "root", "must be an object");
  RosConfig c;
  const Fields& f = fields();
  for (const auto& [key, value] : j.items()) {
    if (key.rfind("_", 0) == 0) continue;  // "_comment" and friends
    if (auto s = f.strings.find(key); s != f.strings.end()) {
      if (!value.is_string()) bad(source, key, "must be a string");
      const std::string v = value.get<std::string>();
      if (v.empty() && key != "master_uri") bad(source, key, "must not be empty");
      c.*(s->second) = v;
    } else if (auto n = f.numbers.find(key); n != f.numbers.end()) {
      if (!value.is_number()) bad(source, key, "must be a number");
      const double v = value.get<double>();
      const bool mayBeZero = key == "camera_sync_tolerance" || key == "position_margin" ||
                             key == "driver_wait_timeout";
      if (!std::isfinite(v) || v < 0.0 || (v == 0.0 && !mayBeZero))
        bad(source, key, mayBeZero ? "must be finite and >= 0" : "must be finite and > 0");
      c.*(n->second) = v;
    } else if (key == "gripper_joints") {
      if (!value.is_array() || value.empty()) bad(source, key, "must be a non-empty array");
      c.gripperJoints.clear();
      for (const auto& e : value) {
        if (!e.is_string() || e.get<std::string>().empty())
          bad(source, key, "entries must be non-empty strings");
        c.gripperJoints.push_back(e.get<std::string>());
      }
    } else {
      bad(source, key, "unknown key (docs/HARDWARE.md lists the keys)");
    }
  }
  if (c.velocityScale > 1.0) bad(source, "velocity_scale", "must be in (0, 1]");
  return c;
}

RosConfig loadRosConfig(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(ErrorCode::kFileNotFound, path, "", "cannot open the ROS configuration");
  std::stringstream ss;
  ss << in.rdbuf();
  return parseRosConfig(ss.str(), path);
}

std::string defaultRosConfigDirectory() {
  return FIORE_HARDWARE_CONFIG_DIR;
}

}  // namespace fiore::hardware
