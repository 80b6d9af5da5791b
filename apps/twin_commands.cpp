// `fiore twin render` and `fiore twin step`.
//
// Step script (JSON):
// {
//   "duration": 10.0,                 // s of simulated time
//   "record_interval": 0.05,          // s between trajectory rows
//   "base_pose": [x, y, yaw],         // start in map (default: the dock)
//   "arm_start": "home" | [6 angles],
//   "options": {"wheel_slip": 0.02, "wheel_noise": 0.0, "encoder_noise": 0.0},
//   "commands": [                      // each at "t" seconds, in order of t
//     {"t": 0.0, "base_twist": [vx, vy, wz]},
//     {"t": 0.0, "wheel_speeds": [fl, fr, rl, rr]},
//     {"t": 1.0, "arm_positions": [6]},  or  {"t": 1.0, "arm_named": "look_left"},
//     {"t": 2.0, "arm_trajectory": [{"time": 1.0, "positions": [6]}, ...]},
//     {"t": 3.0, "gripper": {"opening": 0.0, "force": 15.0}},
//     {"t": 4.0, "cutter": "close" | "open"},
//     {"t": 5.0, "release_flower": "b0_p03_f1"},
//     {"t": 6.0, "capture": "name"}     // RGB-D pair into outDir/name_*.png
//   ]
// }
#include "apps/twin_commands.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "apps/exit_codes.hpp"
#include "core/error.hpp"
#include "robots/robot_description.hpp"
#include "twin/camera.hpp"
#include "twin/twin.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::apps {
namespace {

using nlohmann::json;

worlds::LoadedWorld loadTwinWorld(const TwinWorldOptions& w, const std::string& outDir) {
  if (!w.worldDir.empty()) return worlds::loadWorld(w.worldDir);
  if (!w.useDefault)
    throw Error(ErrorCode::kInvalidArgument, "fiore twin", "--world",
                "give --world DIR or --default");
  const std::string dir = (std::filesystem::path(outDir) / "world").string();
  worlds::writeWorld(worlds::generateWorld(worlds::defaultSpec()), dir);
  return worlds::loadWorld(dir);
}

void ensureDir(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw Error(ErrorCode::kInvalidArgument, dir, "", "cannot create: " + ec.message());
}

void writePng(const std::string& path, const cv::Mat& m) {
  if (!cv::imwrite(path, m)) throw Error(ErrorCode::kInvalidArgument, path, "", "cannot write");
}

cv::Mat bgrFromRgb(const std::vector<std::uint8_t>& rgb, int w, int h) {
  cv::Mat m(h, w, CV_8UC3, const_cast<std::uint8_t*>(rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(m, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

// Near = warm, far = cool; no return = black.
cv::Mat depthVis(const std::vector<float>& d, int w, int h, double maxRange) {
  cv::Mat g(h, w, CV_8UC1);
  for (int i = 0; i < w * h; ++i)
    g.data[i] =
        d[i] > 0 ? static_cast<std::uint8_t>(255.0 * (1.0 - std::min(1.0, d[i] / maxRange))) : 0;
  cv::Mat c;
  cv::applyColorMap(g, c, cv::COLORMAP_TURBO);
  for (int i = 0; i < w * h; ++i)
    if (d[i] <= 0) c.at<cv::Vec3b>(i / w, i % w) = cv::Vec3b(0, 0, 0);
  return c;
}

cv::Mat instanceVis(const std::vector<std::uint32_t>& ids, int w, int h) {
  cv::Mat c(h, w, CV_8UC3);
  for (int i = 0; i < w * h; ++i) {
    const std::uint32_t id = ids[i];
    const std::uint32_t x = id * 2654435761u;  // spread neighbouring ids over the colours
    c.at<cv::Vec3b>(i / w, i % w) =
        id == 0 ? cv::Vec3b(0, 0, 0)
                : cv::Vec3b(64 + (x >> 8) % 192, 64 + (x >> 16) % 192, 64 + (x >> 24) % 192);
  }
  return c;
}

json poseJson(const Pose& X) {
  const Quat q(X.linear());
  return {{"xyz", {X.translation().x(), X.translation().y(), X.translation().z()}},
          {"xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

json intrinsicsJson(const CameraIntrinsics& k) {
  return {{"width", k.width}, {"height", k.height}, {"fx", k.fx},
          {"fy", k.fy},       {"cx", k.cx},         {"cy", k.cy}};
}

void writeText(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
  if (!f) throw Error(ErrorCode::kInvalidArgument, path, "", "cannot write");
}

// Writes one colour / depth / instance set with a name prefix.
void writeSet(const std::string& dir, const std::string& prefix, const twin::TwinCamera& cam,
              const std::vector<std::uint8_t>& rgb, const CameraIntrinsics& Kc,
              const std::vector<float>& depth, const CameraIntrinsics& Kd,
              const std::vector<std::uint32_t>& ids, const Pose& X_c, const Pose& X_d,
              double maxRange) {
  const std::string p = (std::filesystem::path(dir) / prefix).string();
  writePng(p + "color.png", bgrFromRgb(rgb, Kc.width, Kc.height));
  writePng(p + "depth.png", depthVis(depth, Kd.width, Kd.height, maxRange));
  {
    std::ofstream f(p + "depth.f32", std::ios::binary);
    f.write(reinterpret_cast<const char*>(depth.data()),
            static_cast<std::streamsize>(depth.size() * sizeof(float)));
    if (!f) throw Error(ErrorCode::kInvalidArgument, p + "depth.f32", "", "cannot write");
  }
  writeText(p + "depth.json",
            json{{"format", "float32 metres, row-major, top row first, 0 = no return"},
                 {"intrinsics", intrinsicsJson(Kd)},
                 {"X_map_optical", poseJson(X_d)}}
                .dump(2));
  if (ids.size() != static_cast<std::size_t>(Kc.width) * Kc.height) return;  // ids off
  writePng(p + "instances.png", instanceVis(ids, Kc.width, Kc.height));
  json names = json::object();
  for (std::size_t i = 1; i < cam.instanceNames().size(); ++i)
    names[std::to_string(i)] = cam.instanceNames()[i];
  writeText(
      p + "instances.json",
      json{{"intrinsics", intrinsicsJson(Kc)}, {"X_map_optical", poseJson(X_c)}, {"ids", names}}
          .dump(2));
}

robots::Joints6 homeJoints(const robots::RobotDescription& r, const std::string& state = "home") {
  const std::vector<int> idx(r.armJointIndices.begin(), r.armJointIndices.end());
  const Eigen::VectorXd q = namedStatePositions(r.model, r.srdf, state, idx);
  return q;
}

}  // namespace

int twinRender(const TwinRenderOptions& o) {
  ensureDir(o.outDir);
  const robots::RobotDescription robot = robots::loadRobotDescription();
  const worlds::LoadedWorld world = loadTwinWorld(o.world, o.outDir);
  twin::TwinOptions to;
  to.seed = o.seed;
  twin::Twin tw(robot, world, to);
  twin::CameraOptions co;
  co.depthNoise = o.noise;
  co.seed = o.seed;
  twin::TwinCamera cam(tw, nullptr, co);
  if (!o.base.empty()) {
    if (o.base.size() != 3)
      throw Error(ErrorCode::kInvalidArgument, "fiore twin render", "--base", "needs x y yaw");
    tw.setBasePose({o.base[0], o.base[1], o.base[2]});
  }
  if (!o.joints.empty()) {
    if (o.joints.size() != 6)
      throw Error(ErrorCode::kInvalidArgument, "fiore twin render", "--joints", "needs 6 angles");
    robots::Joints6 q;
    for (int k = 0; k < 6; ++k)
      q[k] = o.joints[k];
    tw.setArmPositions(q);
  }
  const auto& camp = robot.camera;
  if (!o.pose.empty()) {
    if (o.pose.size() != 7)
      throw Error(ErrorCode::kInvalidArgument, "fiore twin render", "--pose",
                  "needs x y z qx qy qz qw");
    Pose X = Pose::Identity();
    X.translation() = Vec3(o.pose[0], o.pose[1], o.pose[2]);
    X.linear() = quatFromXyzw({o.pose[3], o.pose[4], o.pose[5], o.pose[6]}).toRotationMatrix();
    twin::render::Frame c, d;
    cam.renderView(X, cam.colorIntrinsics(), camp.colorNear, camp.colorFar, c, true, false, true,
                   false);
    cam.renderView(X, cam.depthIntrinsics(), 0.05, camp.depthMaxRange + 1.0, d, false, true, false,
                   o.noise);
    writeSet(o.outDir, "", cam, c.rgb, cam.colorIntrinsics(), d.depth, cam.depthIntrinsics(), c.ids,
             X, X, camp.depthMaxRange);
  } else {
    const RgbdImage img = cam.capture();
    writeSet(o.outDir, "", cam, img.color, img.colorIntrinsics, img.depth, img.depthIntrinsics,
             cam.lastInstanceIds(), img.X_Map_ColorOptical, img.X_Map_DepthOptical,
             camp.depthMaxRange);
  }
  std::printf("rendered with %s\n  written   %s (color.png, depth.png, depth.f32, instances.png)\n",
              cam.renderer().description().c_str(), o.outDir.c_str());
  return kExitOk;
}

namespace {

std::vector<double> numbers(const json& j, std::size_t n, const std::string& src,
                            const std::string& el) {
  if (!j.is_array() || j.size() != n)
    throw Error(ErrorCode::kInvalidArgument, src, el,
                "needs an array of " + std::to_string(n) + " numbers");
  std::vector<double> v;
  for (const auto& x : j) {
    if (!x.is_number() || !std::isfinite(x.get<double>()))
      throw Error(ErrorCode::kInvalidArgument, src, el, "needs finite numbers");
    v.push_back(x.get<double>());
  }
  return v;
}

robots::Joints6 joints6(const std::vector<double>& v) {
  robots::Joints6 q;
  for (int k = 0; k < 6; ++k)
    q[k] = v[k];
  return q;
}

}  // namespace

int twinStep(const TwinStepOptions& o) {
  const std::string src = o.scriptPath;
  std::ifstream in(o.scriptPath);
  if (!in) throw Error(ErrorCode::kFileNotFound, src, "", "cannot read the script");
  json s;
  try {
    s = json::parse(in);
  } catch (const json::parse_error& e) {
    throw Error(ErrorCode::kParseError, src, "", e.what());
  }
  if (!s.is_object()) throw Error(ErrorCode::kInvalidArgument, src, "", "must be a JSON object");
  ensureDir(o.outDir);
  const robots::RobotDescription robot = robots::loadRobotDescription();
  const worlds::LoadedWorld world = loadTwinWorld(o.world, o.outDir);
  twin::TwinOptions to;
  to.seed = o.seed;
  if (s.contains("options")) {
    const json& op = s["options"];
    to.base.wheelSlip = op.value("wheel_slip", 0.0);
    to.base.wheelNoise = op.value("wheel_noise", 0.0);
    to.base.encoderNoise = op.value("encoder_noise", 0.0);
  }
  twin::Twin tw(robot, world, to);
  std::unique_ptr<twin::TwinCamera> cam;
  if (s.contains("base_pose")) {
    const auto b = numbers(s["base_pose"], 3, src, "base_pose");
    tw.setBasePose({b[0], b[1], b[2]});
  }
  if (s.contains("arm_start")) {
    const json& a = s["arm_start"];
    tw.setArmPositions(a.is_string() ? homeJoints(robot, a.get<std::string>())
                                     : joints6(numbers(a, 6, src, "arm_start")));
  }
  const double duration = s.value("duration", 5.0);
  const double recordEvery = s.value("record_interval", 0.05);
  if (!(duration > 0 && duration < 3600) || !(recordEvery > 0))
    throw Error(ErrorCode::kInvalidArgument, src, "duration",
                "needs 0 < duration < 3600 s and a positive record_interval");
  const json commands = s.value("commands", json::array());
  if (!commands.is_array()) throw Error(ErrorCode::kInvalidArgument, src, "commands", "array");
  std::size_t next = 0;
  std::ostringstream csv;
  csv << "t,x,y,yaw,odom_x,odom_y,odom_yaw,q1,q2,q3,q4,q5,q6,opening,blade,soc,in_box\n";
  double nextRecord = 0;
  auto apply = [&](const json& c, std::size_t i) {
    const std::string el = "commands[" + std::to_string(i) + "]";
    if (c.contains("base_twist")) {
      const auto v = numbers(c["base_twist"], 3, src, el + ".base_twist");
      tw.commandTwist({v[0], v[1], v[2]});
    }
    if (c.contains("wheel_speeds")) {
      const auto v = numbers(c["wheel_speeds"], 4, src, el + ".wheel_speeds");
      tw.commandWheelSpeeds({v[0], v[1], v[2], v[3]});
    }
    if (c.contains("arm_positions"))
      tw.commandArmPositions(joints6(numbers(c["arm_positions"], 6, src, el + ".arm_positions")));
    if (c.contains("arm_named"))
      tw.commandArmPositions(homeJoints(robot, c["arm_named"].get<std::string>()));
    if (c.contains("arm_trajectory")) {
      JointTrajectory tr;
      tr.jointNames.assign(robot.armJointNames.begin(), robot.armJointNames.end());
      for (const auto& p : c["arm_trajectory"]) {
        JointTrajectoryPoint pt;
        pt.timeFromStart = p.value("time", 0.0);
        pt.positions = numbers(p["positions"], 6, src, el + ".arm_trajectory.positions");
        tr.points.push_back(pt);
      }
      tw.executeTrajectory(tr);
    }
    if (c.contains("gripper")) {
      const json& g = c["gripper"];
      tw.commandGripper(g.value("opening", 0.0), g.value("force", 15.0));
    }
    if (c.contains("cutter")) tw.commandCutter(c["cutter"].get<std::string>() == "close");
    if (c.contains("release_flower")) tw.releaseFlower(c["release_flower"].get<std::string>());
    if (c.contains("capture")) {
      if (!cam) cam = std::make_unique<twin::TwinCamera>(tw);
      const RgbdImage img = cam->capture();
      writeSet(o.outDir, c["capture"].get<std::string>() + "_", *cam, img.color,
               img.colorIntrinsics, img.depth, img.depthIntrinsics, cam->lastInstanceIds(),
               img.X_Map_ColorOptical, img.X_Map_DepthOptical, robot.camera.depthMaxRange);
    }
  };
  try {
    while (tw.time() < duration - 1e-9) {
      while (next < commands.size() && commands[next].value("t", 0.0) <= tw.time() + 1e-9) {
        apply(commands[next], next);
        ++next;
      }
      if (tw.time() >= nextRecord - 1e-9) {
        const auto p = tw.basePose();
        const auto od = tw.odometry().pose;
        const auto q = tw.armPositions();
        char row[512];
        std::snprintf(row, sizeof row,
                      "%.4f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.5f,%.4f,"
                      "%.6f,%d\n",
                      tw.time(), p.x, p.y, p.yaw, od.x, od.y, od.yaw, q[0], q[1], q[2], q[3], q[4],
                      q[5], tw.gripperOpening(), tw.bladeAngle(), tw.battery().stateOfCharge,
                      tw.flowersInBox());
        csv << row;
        nextRecord += recordEvery;
      }
      tw.step();
    }
  } catch (const json::exception& e) {
    throw Error(ErrorCode::kInvalidArgument, src, "commands", e.what());
  }
  writeText((std::filesystem::path(o.outDir) / "trajectory.csv").string(), csv.str());
  json cuts = json::array();
  for (const auto& c : tw.cutEvents())
    cuts.push_back({{"t", c.time},
                    {"success", c.success},
                    {"flower", c.flowerId},
                    {"clearance", c.clearance}});
  json contacts = json::array();
  for (const auto& c : tw.contacts())
    contacts.push_back({{"robot_link", c.robotLink},
                        {"object", c.object},
                        {"first", c.firstTime},
                        {"last", c.lastTime},
                        {"max_force", c.maxForce}});
  json changed = json::object();
  for (const auto& f : tw.flowers())
    if (f.status != twin::FlowerStatus::kAttached) changed[f.id] = twin::toString(f.status);
  const auto p = tw.basePose();
  const json summary = {{"time", tw.time()},
                        {"steps", tw.stepCount()},
                        {"base", {p.x, p.y, p.yaw}},
                        {"flowers_in_box", tw.flowersInBox()},
                        {"state_of_charge", tw.battery().stateOfCharge},
                        {"cuts", cuts},
                        {"contacts", contacts},
                        {"flowers_changed", changed}};
  writeText((std::filesystem::path(o.outDir) / "summary.json").string(), summary.dump(2));
  std::printf("%s\n", summary.dump(2).c_str());
  return kExitOk;
}

}  // namespace fiore::apps
