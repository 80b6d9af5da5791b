// The server through real sockets: every method's happy path, every class of bad input, the
// framing limits, slow and vanishing clients, concurrency, cancellation, deadlines, shutdown.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <limits>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <thread>

#include "core/error.hpp"
#include "robots/kinematics/arm_kinematics.hpp"
#include "robots/robot_description.hpp"
#include "server/detail/base64.hpp"
#include "server/detail/framing.hpp"
#include "server/detail/params.hpp"
#include "server/detail/service_core.hpp"
#include "server/mission_control.hpp"
#include "server/server.hpp"
#include "tests/server/test_client.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::server {
namespace {

using testing::Client;
using testing::json;
namespace fs = std::filesystem;

fs::path scratchDir() {
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("fiore_srv_" + std::to_string(::getpid()));
    fs::create_directories(d);
    fs::permissions(d, fs::perms::owner_all);
    return d;
  }();
  return dir;
}

// A service per process (the robot loads once); the default world only where a test needs it.
Service& sharedService(bool withWorld = false) {
  static Service service;
  static bool loaded = false;
  if (withWorld && !loaded) {
    EXPECT_EQ(service.call(R"({"jsonrpc":"2.0","id":1,"method":"world.load"})").find("error"),
              std::string::npos);
    loaded = true;
  }
  static std::once_flag once;
  std::call_once(once, [] {
    // A test method with a controllable duration: sleeps in 5 ms steps, honouring cancel and
    // deadlines like the real long methods (registered through the extension point).
    service.core().registerMethod("test.sleep", [](const json& p, const detail::CallContext& ctx) {
      const double s = p.value("seconds", 0.1);
      const auto end = detail::Clock::now() + std::chrono::duration_cast<detail::Clock::duration>(
                                                  std::chrono::duration<double>(s));
      while (detail::Clock::now() < end) {
        ctx.checkpoint();
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
      return json{{"slept", s}};
    });
  });
  return service;
}

struct Running {
  std::unique_ptr<Server> server;
  std::string path;
};

Running startServer(ServerOptions o = {}, bool withWorld = false) {
  static std::atomic<int> n{0};
  if (o.socketPath.empty() && o.unixSocket)
    o.socketPath = (scratchDir() / ("s" + std::to_string(n++) + ".sock")).string();
  Running r;
  r.server = std::make_unique<Server>(sharedService(withWorld), o);
  r.server->start();
  r.path = r.server->socketPath();
  return r;
}

int errorCode(const json& r) {
  return r.contains("error") ? r["error"]["code"].get<int>() : 0;
}
std::string errorMessage(const json& r) {
  return r.contains("error") ? r["error"]["message"].get<std::string>() : "";
}

json homeJoints() {
  return {{"arm_joint_1", 0.0}, {"arm_joint_2", 1.4},  {"arm_joint_3", -0.7},
          {"arm_joint_4", 0.0}, {"arm_joint_5", 0.87}, {"arm_joint_6", M_PI / 2}};
}

// ---- units of the protocol layer ------------------------------------------------------------

TEST(Framing, SplitsLinesAndSkipsOversized) {
  detail::LineFramer f(10);
  std::vector<detail::LineFramer::Event> ev;
  f.feed("abc\r\n\n12345678901234\nxy", ev);
  ASSERT_EQ(ev.size(), 2u);
  EXPECT_EQ(ev[0].line, "abc");
  EXPECT_EQ(ev[1].kind, detail::LineFramer::Event::Kind::kOversized);
  EXPECT_EQ(f.pending(), 2u);
  ev.clear();
  f.feed("z\n", ev);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].line, "xyz");
}

TEST(Base64, RoundTripAndStrictness) {
  const std::string s = "fiore!";
  const auto enc = detail::base64Encode(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
  std::string why;
  const auto dec = detail::base64Decode(enc, &why);
  ASSERT_TRUE(dec);
  EXPECT_EQ(std::string(dec->begin(), dec->end()), s);
  EXPECT_FALSE(detail::base64Decode("abc", &why));
  EXPECT_FALSE(detail::base64Decode("ab=c", &why));
  EXPECT_FALSE(detail::base64Decode("a*cd", &why));
}

TEST(Params, MessagesNameTheField) {
  // The parser already rejects literals that overflow; the decoder is the second line of defence
  // (and the one the fuzzer and in-process callers meet).
  json p = json::parse(R"({"goal": {"joints": [0, 0, 0, 0, 0, 0]}})");
  p["goal"]["joints"][3] = std::numeric_limits<double>::infinity();
  try {
    detail::decodePlanArm(p, 60);
    FAIL();
  } catch (const rpc::RpcError& e) {
    EXPECT_EQ(e.code, rpc::kInvalidParams);
    EXPECT_EQ(std::string(e.what()),
              "params.goal.joints[3]: must be finite, got inf (overflows a double)");
  }
}

// ---- happy paths through a socket -------------------------------------------------------------

TEST(Server, InfoAndHealth) {
  auto s = startServer();
  Client c(s.path);
  const json info = c.call("server.info");
  ASSERT_TRUE(info.contains("result")) << info;
  EXPECT_EQ(info["result"]["name"], "fiore");
  EXPECT_GE(info["result"]["methods"].size(), 16u);
  const json health = c.call("server.health");
  EXPECT_EQ(health["result"]["status"], "ok");
  struct stat st {};
  ASSERT_EQ(::stat(s.path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0660u);
}

TEST(Server, KinematicsFkIkRoundTrip) {
  auto s = startServer();
  Client c(s.path);
  const json q = {0.1, 1.2, -0.5, 0.3, 0.8, -0.2};
  const json fk = c.call("kin.fk", {{"joints", q}});
  ASSERT_TRUE(fk.contains("result")) << fk;
  const robots::ArmKinematics kin(robots::loadRobotDescription().arm);
  robots::Joints6 qv;
  for (int i = 0; i < 6; ++i)
    qv[i] = q[static_cast<std::size_t>(i)].get<double>();
  const Pose X = kin.forward(qv);
  for (int i = 0; i < 3; ++i)
    EXPECT_NEAR(fk["result"]["pose"]["position"][static_cast<std::size_t>(i)].get<double>(),
                X.translation()[i], 1e-12);
  const json ik = c.call("kin.ik", {{"pose", fk["result"]["pose"]}});
  ASSERT_TRUE(ik.contains("result")) << ik;
  const auto& sols = ik["result"]["solutions"];
  ASSERT_GE(sols.size(), 1u);
  bool found = false;
  for (const auto& sol : sols) {
    double d = 0;
    for (std::size_t i = 0; i < 6; ++i)
      d += std::fabs(sol["joints"][i].get<double>() - q[i].get<double>());
    found = found || d < 1e-6;
  }
  EXPECT_TRUE(found);
  const json far = c.call("kin.ik", {{"pose", {{"position", {5.0, 0.0, 0.0}}}}});
  EXPECT_EQ(errorCode(far), rpc::kDomainError);
  EXPECT_EQ(far["error"]["data"]["moveit_error_code"]["val"], -31);
}

TEST(Server, RobotStateAndSceneObjects) {
  auto s = startServer();
  Client c(s.path);
  const json set = c.call("robot.set_state", {{"base", {{"x", 1.0}, {"y", 2.0}, {"yaw", 0.5}}},
                                              {"joints", homeJoints()}});
  ASSERT_TRUE(set.contains("result")) << set;
  const json get = c.call("robot.get_state");
  EXPECT_NEAR(get["result"]["base"]["x"].get<double>(), 1.0, 1e-12);
  EXPECT_NEAR(get["result"]["base"]["yaw"].get<double>(), 0.5, 1e-12);
  EXPECT_NEAR(get["result"]["joints"]["arm_joint_2"].get<double>(), 1.4, 1e-12);

  // A crate right on the robot: in collision; moved away: free; removed: gone.
  const json add = c.call("scene.add_object",
                          {{"name", "crate"},
                           {"pose", {{"position", {1.0, 2.0, 0.3}}, {"orientation", {0, 0, 0, 1}}}},
                           {"shapes", {{{"type", "box"}, {"size", {0.4, 0.4, 0.4}}}}}});
  ASSERT_TRUE(add.contains("result")) << add;
  for (const char* backend : {"fcl", "bullet", "sphere"}) {
    const json chk = c.call("collision.check",
                            {{"backend", backend},
                             {"contacts", true},
                             {"states", {json::object(), {{"base", {{"x", 9.0}, {"y", 9.0}}}}}}});
    ASSERT_TRUE(chk.contains("result")) << chk;
    EXPECT_TRUE(chk["result"]["results"][0]["in_collision"].get<bool>()) << backend;
    EXPECT_FALSE(chk["result"]["results"][1]["in_collision"].get<bool>()) << backend;
    EXPECT_GE(chk["result"]["results"][0]["contacts"].size(), 1u);
  }
  const json dup =
      c.call("scene.add_object", {{"name", "crate"},
                                  {"pose", {{"position", {0, 0, 0}}}},
                                  {"shapes", {{{"type", "sphere"}, {"radius", 0.1}}}}});
  EXPECT_EQ(errorCode(dup), rpc::kInvalidParams);
  const json mv =
      c.call("scene.move_object", {{"name", "crate"}, {"pose", {{"position", {5.0, 5.0, 0.3}}}}});
  ASSERT_TRUE(mv.contains("result")) << mv;
  const json chk = c.call("collision.check", {{"states", {json::object()}}, {"distance", true}});
  EXPECT_FALSE(chk["result"]["results"][0]["in_collision"].get<bool>()) << chk;
  EXPECT_GT(chk["result"]["results"][0]["distance"].get<double>(), 0.0);
  EXPECT_TRUE(c.call("scene.remove_object", {{"name", "crate"}}).contains("result"));
  EXPECT_EQ(errorCode(c.call("scene.remove_object", {{"name", "crate"}})), rpc::kInvalidParams);
}

TEST(Server, WorldPlansAndArmPlan) {
  auto s = startServer({}, true);
  Client c(s.path);
  const json d = c.call("world.describe", {{"flowers", true}});
  ASSERT_TRUE(d.contains("result")) << d;
  EXPECT_TRUE(d["result"]["loaded"].get<bool>());
  const auto& flowers = d["result"]["flowers"];
  ASSERT_FALSE(flowers.empty());
  json flower;
  for (const auto& f : flowers)
    if (f["ripe"].get<bool>() && f.value("reachable_after_approach", false)) {
      flower = f;
      break;
    }
  ASSERT_FALSE(flower.is_null());

  const json base = c.call("plan.base", {{"plant_id", flower["plant_id"]}, {"approach", true}});
  ASSERT_TRUE(base.contains("result")) << base;
  EXPECT_GT(base["result"]["length"].get<double>(), 0.0);
  EXPECT_TRUE(base["result"].contains("approach"));
  EXPECT_EQ(errorCode(c.call("plan.base", {{"plant_id", "nope"}})), rpc::kInvalidParams);

  // Arm: from home to the named state "stow" with the base docked.
  const json plan = c.call("plan.arm", {{"start_state", {{"joints", homeJoints()}}},
                                        {"goal", {{"named_state", "stow"}}},
                                        {"allowed_planning_time", 2.0}});
  ASSERT_TRUE(plan.contains("result")) << plan;
  EXPECT_EQ(plan["result"]["error_code"]["val"], 1);
  EXPECT_GE(plan["result"]["trajectory"]["points"].size(), 2u);
  // Joint goal as an array in group order.
  const json plan2 = c.call("plan.arm", {{"start_state", {{"joints", homeJoints()}}},
                                         {"goal", {{"joints", {0.2, 1.4, -0.7, 0.0, 0.87, 1.5}}}},
                                         {"max_velocity_scaling_factor", 0.5}});
  ASSERT_TRUE(plan2.contains("result")) << plan2;
  // Goal in collision: arm folded into the platform.
  const json bad = c.call("plan.arm", {{"goal", {{"pose", {{"position", {5.0, 5.0, 5.0}}}}}}});
  ASSERT_EQ(errorCode(bad), rpc::kDomainError) << bad;
  EXPECT_TRUE(bad["error"]["data"].contains("moveit_error_code"));
  const json grp =
      c.call("plan.arm", {{"group_name", "legs"}, {"goal", {{"named_state", "home"}}}});
  EXPECT_EQ(grp["error"]["data"]["moveit_error_code"]["val"], -15) << grp;
}

// Cancelling a plan.arm stops OMPL itself: the only worker is free again long before the
// plan's 30 s of allowed time (RRTstar, an optimizing planner, would use all of it).
TEST(Server, CancelStopsPlanning) {
  ServerOptions o;
  o.workers = 1;
  auto s = startServer(o, true);
  Client c(s.path);
  c.sendRaw(json{{"jsonrpc", "2.0"},
                 {"id", "long"},
                 {"method", "plan.arm"},
                 {"params",
                  {{"start_state", {{"joints", homeJoints()}}},
                   {"goal", {{"named_state", "stow"}}},
                   {"planner_id", "RRTstar"},
                   {"allowed_planning_time", 30.0}}}}
                .dump() +
            "\n");
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  c.sendRaw(R"({"jsonrpc":"2.0","id":"c","method":"cancel","params":{"id":"long"}})"
            "\n");
  // Both answers come at once, in either order; then a call that needs the worker.
  std::map<std::string, json> got;
  for (int i = 0; i < 2; ++i) {
    const json r = c.readJson(5);
    ASSERT_TRUE(r.is_object()) << "no answer to the cancel";
    got[r["id"].get<std::string>()] = r;
  }
  EXPECT_TRUE(got["c"]["result"]["cancelled"].get<bool>()) << got["c"];
  EXPECT_EQ(errorCode(got["long"]), rpc::kCancelled) << got["long"];
  const json after = c.call("test.sleep", {{"seconds", 0.01}}, 5);
  EXPECT_TRUE(after.contains("result")) << "the worker was still planning after the cancel";
}

TEST(Server, PerceptionDetect) {
  auto s = startServer();
  Client c(s.path);
  // Green background with two yellow-orange discs; depth 0.8 m everywhere.
  cv::Mat bgr(240, 320, CV_8UC3, cv::Scalar(40, 120, 30));
  cv::circle(bgr, {100, 120}, 25, cv::Scalar(0, 220, 255), -1);
  cv::circle(bgr, {230, 110}, 20, cv::Scalar(0, 215, 250), -1);
  std::vector<std::uint8_t> png;
  cv::imencode(".png", bgr, png);
  std::vector<float> depth(320 * 240, 0.8f);
  const json K = {{"width", 320}, {"height", 240}, {"fx", 300.0},
                  {"fy", 300.0},  {"cx", 160.0},   {"cy", 120.0}};
  const json params = {
      {"color", {{"encoding", "png"}, {"data", detail::base64Encode(png.data(), png.size())}}},
      {"color_intrinsics", K},
      {"depth",
       {{"width", 320},
        {"height", 240},
        {"data", detail::base64Encode(reinterpret_cast<const std::uint8_t*>(depth.data()),
                                      depth.size() * 4)}}},
      {"depth_intrinsics", K}};
  const json r = c.call("perception.detect", params);
  ASSERT_TRUE(r.contains("result")) << r.dump().substr(0, 500);
  EXPECT_TRUE(r["result"]["flowers_present"].get<bool>());
  ASSERT_GE(r["result"]["detections"].size(), 1u);
  const auto& loc = r["result"]["detections"][0]["location"];
  ASSERT_TRUE(loc.is_object());
  EXPECT_NEAR(loc["p_camera"][2].get<double>(), 0.8, 0.05);
  // Raw bgr8 with a wrong byte count is rejected by name.
  const json raw =
      c.call("perception.detect",
             {{"color", {{"encoding", "bgr8"}, {"width", 320}, {"height", 240}, {"data", "AAAA"}}},
              {"color_intrinsics", K}});
  EXPECT_EQ(errorCode(raw), rpc::kInvalidParams);
  EXPECT_NE(errorMessage(raw).find("params.color.data"), std::string::npos) << raw;
  json notPng = params;
  notPng["color"]["data"] = "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA";
  EXPECT_NE(errorMessage(c.call("perception.detect", notPng)).find("not a PNG"), std::string::npos);
}

// ---- bad input
// -----------------------------------------------------------------------------------

TEST(Server, RejectsBadInputPrecisely) {
  auto s = startServer();
  Client c(s.path);
  auto raw = [&](const std::string& line) {
    c.sendRaw(line + "\n");
    return c.readJson(10);
  };
  EXPECT_EQ(errorCode(raw("{not json")), rpc::kParseError);
  EXPECT_EQ(
      errorCode(
          raw(R"({"jsonrpc":"2.0","id":1,"method":"kin.fk","params":{"joints":[NaN,0,0,0,0,0]}})")),
      rpc::kParseError);
  EXPECT_EQ(
      errorCode(raw(
          R"({"jsonrpc":"2.0","id":1,"method":"kin.fk","params":{"joints":[Infinity,0,0,0,0,0]}})")),
      rpc::kParseError);
  const json huge =
      raw(R"({"jsonrpc":"2.0","id":1,"method":"kin.fk","params":{"joints":[0,0,0,-1e999,0,0]}})");
  EXPECT_EQ(errorCode(huge), rpc::kParseError);
  EXPECT_NE(errorMessage(huge).find("number overflow parsing '-1e999'"), std::string::npos) << huge;
  const json len = c.call("kin.fk", {{"joints", {0, 0, 0}}});
  EXPECT_EQ(errorMessage(len), "params.joints: expected 6 elements, got 3");
  const json unk = c.call("robot.set_state", {{"joints", {{"elbow", 1.0}}}});
  EXPECT_EQ(errorMessage(unk), "params.joints.elbow: unknown joint of robot 'fiore_mm'") << unk;
  const json lim = c.call("robot.set_state", {{"joints", {{"arm_joint_2", 100.0}}}});
  EXPECT_EQ(errorCode(lim), rpc::kInvalidParams);
  const json quat =
      c.call("kin.ik", {{"pose", {{"position", {0.5, 0, 0.5}}, {"orientation", {0, 0, 0, 0}}}}});
  EXPECT_EQ(errorCode(quat), rpc::kInvalidParams);
  EXPECT_NE(errorMessage(quat).find("params.pose.orientation"), std::string::npos) << quat;
  const json typo = c.call("kin.fk", {{"joint", {0, 0, 0, 0, 0, 0}}});
  EXPECT_NE(errorMessage(typo).find("params.joint: unknown field"), std::string::npos) << typo;
  const json box =
      c.call("scene.add_object", {{"name", "x"},
                                  {"pose", {{"position", {0, 0, 0}}}},
                                  {"shapes", {{{"type", "box"}, {"size", {1, 1, 1e9}}}}}});
  EXPECT_EQ(errorMessage(box).rfind("params.shapes[0].size[2]: must be in", 0), 0u) << box;
  json many = json::array();
  for (int i = 0; i < 10001; ++i)
    many.push_back(json::object());
  const json tooMany = c.call("collision.check", {{"states", many}});
  EXPECT_EQ(errorMessage(tooMany), "params.states: expected 1 to 10000 elements, got 10001");
  const json goalLen = c.call("plan.arm", {{"goal", {{"joints", {0, 0, 0, 0, 0}}}}});
  EXPECT_NE(errorMessage(goalLen).find("params.goal.joints: expected 6 values for group 'arm'"),
            std::string::npos)
      << goalLen;
  const json spec = c.call("world.load", {{"spec", {{"name", "x"}, {"beds", {{"count", 0}}}}}});
  EXPECT_EQ(errorCode(spec), rpc::kInvalidParams);
  EXPECT_NE(errorMessage(spec).find("beds.count"), std::string::npos) << spec;
  EXPECT_EQ(errorMessage(c.call("world.load", {{"dir", "/nonexistent/world"}})),
            "params.dir: not a directory: '/nonexistent/world'");
  EXPECT_EQ(errorMessage(c.call("world.load", {{"source", "default"}, {"dir", "/tmp"}})),
            "params: give one of source, spec or dir");
  const json acm =
      c.call("collision.check",
             {{"states", {json::object()}},
              {"allowed_collisions", json::array({json::array({"arm_link_4", "nope"})})}});
  EXPECT_EQ(errorMessage(acm),
            "params.allowed_collisions[0][1]: unknown robot link or scene object 'nope'")
      << acm;
  const json backend =
      c.call("collision.check", {{"states", {json::object()}}, {"backend", "ode"}});
  EXPECT_NE(errorMessage(backend).find("params.backend: must be one of"), std::string::npos);
  const json planner =
      c.call("plan.arm", {{"goal", {{"named_state", "home"}}}, {"planner_id", "Foo"}});
  EXPECT_NE(errorMessage(planner).find("params.planner_id: unknown planner 'Foo'"),
            std::string::npos)
      << planner;
  const json scaling = c.call(
      "plan.arm", {{"goal", {{"named_state", "home"}}}, {"max_velocity_scaling_factor", 0.0}});
  EXPECT_EQ(errorMessage(scaling), "params.max_velocity_scaling_factor: must be positive, got 0");
  const json two =
      c.call("plan.arm", {{"goal", {{"named_state", "home"}, {"joints", {0, 0, 0, 0, 0, 0}}}}});
  EXPECT_EQ(errorMessage(two), "params.goal: give exactly one of joints, named_state or pose");
  const json named = c.call("plan.arm", {{"goal", {{"named_state", "dance"}}}});
  EXPECT_EQ(errorMessage(named), "params.goal.named_state: no state 'dance' for group 'arm'");
  const json b64 =
      c.call("perception.detect",
             {{"color", {{"encoding", "png"}, {"data", "!!!!"}}},
              {"color_intrinsics",
               {{"width", 2}, {"height", 2}, {"fx", 1}, {"fy", 1}, {"cx", 0}, {"cy", 0}}}});
  EXPECT_EQ(errorMessage(b64).rfind("params.color.data: invalid base64 character", 0), 0u) << b64;
  EXPECT_EQ(errorCode(c.call("no.such.method")), rpc::kMethodNotFound);
  EXPECT_EQ(errorCode(raw(R"({"jsonrpc":"1.0","id":1,"method":"server.info"})")),
            rpc::kInvalidRequest);
  EXPECT_EQ(errorCode(raw(R"({"jsonrpc":"2.0","id":{},"method":"server.info"})")),
            rpc::kInvalidRequest);
  EXPECT_EQ(errorCode(raw(R"({"jsonrpc":"2.0","id":1,"method":"kin.fk","params":[1,2]})")),
            rpc::kInvalidRequest);
  EXPECT_EQ(errorCode(raw(R"(42)")), rpc::kInvalidRequest);
  EXPECT_EQ(errorCode(raw(R"([])")), rpc::kInvalidRequest);
  EXPECT_EQ(errorCode(raw(std::string(100, '[') + std::string(100, ']'))), rpc::kParseError);
  // The server survived all of that.
  EXPECT_EQ(c.call("server.health")["result"]["status"], "ok");
}

TEST(Server, MethodsNeedingAWorldSayso) {
  Service fresh;  // no world loaded
  ServerOptions o;
  o.socketPath = (scratchDir() / "fresh.sock").string();
  Server srv(fresh, o);
  srv.start();
  Client c(o.socketPath);
  const json noWorld = c.call("plan.base", {{"goal", {1.0, 1.0}}});
  EXPECT_EQ(errorCode(noWorld), rpc::kDomainError);
  EXPECT_EQ(noWorld["error"]["data"]["moveit_error_code"]["val"], 99999);
  EXPECT_EQ(errorCode(c.call("world.describe", {{"flowers", true}})), rpc::kDomainError);
  EXPECT_FALSE(c.call("world.describe")["result"]["loaded"].get<bool>());
}

TEST(Server, WorldLoadOverSocketAllThreeSources) {
  Service fresh;
  ServerOptions o;
  o.socketPath = (scratchDir() / "worlds.sock").string();
  Server srv(fresh, o);
  srv.start();
  Client c(o.socketPath);
  const json def = c.call("world.load", {{"source", "default"}, {"seed", 7}});
  ASSERT_TRUE(def.contains("result")) << def;
  EXPECT_EQ(def["result"]["seed"], 7);
  EXPECT_GT(def["result"]["objects"].get<int>(), 10);
  json spec = json::parse(worlds::defaultSpecText());
  spec["beds"]["count"] = 2;
  const json fromSpec = c.call("world.load", {{"spec", spec}});
  ASSERT_TRUE(fromSpec.contains("result")) << fromSpec;
  EXPECT_EQ(fromSpec["result"]["source"], "spec");
  const fs::path dir = scratchDir() / "world_dir";
  worlds::writeWorld(worlds::generateWorld(worlds::defaultSpec()), dir.string());
  const json fromDir = c.call("world.load", {{"dir", dir.string()}});
  ASSERT_TRUE(fromDir.contains("result")) << fromDir;
  EXPECT_EQ(fromDir["result"]["plants"], def["result"]["plants"]);
  const json d = c.call("world.describe", {{"plants", true}, {"objects", true}});
  EXPECT_EQ(d["result"]["plants"].size(), def["result"]["plants"].get<std::size_t>());
  EXPECT_EQ(d["result"]["object_names"].size(), d["result"]["scene_objects"].get<std::size_t>());
  // The robot is docked in the new world.
  EXPECT_NEAR(c.call("robot.get_state")["result"]["base"]["x"].get<double>(), 0.0, 1e-9);
}

TEST(Server, BatchesAndNotifications) {
  auto s = startServer();
  Client c(s.path);
  c.sendRaw(R"([{"jsonrpc":"2.0","id":"a","method":"kin.fk","params":{"joints":[0,0,0,0,0,0]}},)"
            R"({"jsonrpc":"2.0","method":"server.health"},)"
            R"({"jsonrpc":"2.0","id":"b","method":"nope"}, 7,)"
            R"({"jsonrpc":"2.0","id":"c","method":"server.info"}])"
            "\n");
  const json r = c.readJson(10);
  ASSERT_TRUE(r.is_array()) << r;
  EXPECT_EQ(r.size(), 4u);  // the notification gets no entry
  std::set<std::string> ids;
  for (const auto& e : r)
    if (e["id"].is_string()) ids.insert(e["id"].get<std::string>());
  EXPECT_EQ(ids, (std::set<std::string>{"a", "b", "c"}));
  // Only notifications: nothing comes back; the next request is answered normally.
  c.sendRaw(
      R"([{"jsonrpc":"2.0","method":"server.health"},{"jsonrpc":"2.0","method":"kin.fk","params":{"joints":[0,0,0,0,0,0]}}])"
      "\n");
  c.sendRaw(R"({"jsonrpc":"2.0","method":"server.info"})"
            "\n");
  const json next = c.call("server.health");
  EXPECT_EQ(next["id"], 1);
}

TEST(Server, OversizedAndTruncatedMessages) {
  ServerOptions o;
  o.maxMessageBytes = 1024;
  auto s = startServer(o);
  Client c(s.path);
  c.sendRaw(std::string(5000, ' ') + "\n");
  const json big = c.readJson(10);
  EXPECT_EQ(errorCode(big), rpc::kMessageTooLarge) << big;
  EXPECT_EQ(c.call("server.health")["result"]["status"], "ok");  // connection still usable
  Client t(s.path);
  t.sendRaw(R"({"jsonrpc":"2.0","id":1,"method":"serv)");
  ::shutdown(t.fd(), SHUT_WR);
  const json trunc = t.readJson(10);
  EXPECT_EQ(errorCode(trunc), rpc::kParseError) << trunc;
  EXPECT_NE(errorMessage(trunc).find("truncated"), std::string::npos);
  EXPECT_TRUE(t.closedByServer());
}

TEST(Server, SlowClientByteByByte) {
  auto s = startServer();
  Client c(s.path);
  const std::string msg =
      R"({"jsonrpc":"2.0","id":7,"method":"kin.fk","params":{"joints":[0.1,0.2,0.3,0.4,0.5,0.6]}})"
      "\n";
  for (char ch : msg) {
    ASSERT_TRUE(c.sendRaw(std::string_view(&ch, 1)));
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  const json r = c.readJson(10);
  EXPECT_EQ(r["id"], 7);
  EXPECT_TRUE(r.contains("result")) << r;
}

TEST(Server, SixtyFourConcurrentClientsGetTheirOwnAnswers) {
  auto s = startServer();
  const robots::ArmKinematics kin(robots::loadRobotDescription().arm);
  std::atomic<int> wrong{0}, done{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 64; ++t) {
    threads.emplace_back([&, t] {
      Client c(s.path);
      for (int k = 0; k < 20; ++k) {
        robots::Joints6 q;
        for (int i = 0; i < 6; ++i)
          q[i] = 0.01 * t + 0.001 * k + 0.1 * i;
        json qj = json::array();
        for (int i = 0; i < 6; ++i)
          qj.push_back(q[i]);
        const json r = c.call("kin.fk", {{"joints", qj}}, 30);
        const Pose X = kin.forward(q);
        if (!r.contains("result") || std::fabs(r["result"]["pose"]["position"][0].get<double>() -
                                               X.translation().x()) > 1e-12)
          wrong++;
        else
          done++;
      }
    });
  }
  for (auto& th : threads)
    th.join();
  EXPECT_EQ(wrong.load(), 0);
  EXPECT_EQ(done.load(), 64 * 20);
}

TEST(Server, DisconnectMidRequestCostsNothing) {
  ServerOptions o;
  o.workers = 2;
  auto s = startServer(o);
  {
    Client gone(s.path);
    gone.sendRaw(R"({"jsonrpc":"2.0","id":1,"method":"test.sleep","params":{"seconds":5}})"
                 "\n");
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }  // closed mid-request
  Client c(s.path);
  const auto t0 = std::chrono::steady_clock::now();
  // The abandoned call stops at its next checkpoint: both workers are free again quickly.
  for (int i = 0; i < 20; ++i) {
    const json h = c.call("server.health");
    if (h["result"]["in_flight"] == 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
  EXPECT_EQ(c.call("server.health")["result"]["in_flight"], 0);
  EXPECT_TRUE(c.call("kin.fk", {{"joints", {0, 0, 0, 0, 0, 0}}}).contains("result"));
}

TEST(Server, CancelById) {
  ServerOptions o;
  o.workers = 1;
  auto s = startServer(o);
  Client c(s.path);
  c.sendRaw(R"({"jsonrpc":"2.0","id":"slow","method":"test.sleep","params":{"seconds":5}})"
            "\n");
  c.sendRaw(R"({"jsonrpc":"2.0","id":"queued","method":"test.sleep","params":{"seconds":5}})"
            "\n");
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  c.sendRaw(R"({"jsonrpc":"2.0","id":"c1","method":"cancel","params":{"id":"queued"}})"
            "\n");
  c.sendRaw(R"({"jsonrpc":"2.0","id":"c2","method":"cancel","params":{"id":"slow"}})"
            "\n");
  std::map<std::string, json> got;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 4; ++i) {
    const json r = c.readJson(5);
    ASSERT_FALSE(r.is_null());
    got[r["id"].get<std::string>()] = r;
  }
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
  EXPECT_EQ(errorCode(got["slow"]), rpc::kCancelled);
  EXPECT_EQ(errorCode(got["queued"]), rpc::kCancelled);
  EXPECT_TRUE(got["c1"]["result"]["cancelled"].get<bool>());
  const json none = c.call("cancel", {{"id", "unknown"}});
  EXPECT_FALSE(none["result"]["cancelled"].get<bool>());
}

TEST(Server, DeadlineAndBusy) {
  ServerOptions o;
  o.workers = 1;
  o.maxQueued = 2;
  o.requestTimeout = 0.2;
  auto s = startServer(o);
  Client c(s.path);
  const json late = c.call("test.sleep", {{"seconds", 2.0}}, 5);
  EXPECT_EQ(errorCode(late), rpc::kTimedOut) << late;
  EXPECT_EQ(late["error"]["data"]["moveit_error_code"]["val"], -6);
  for (int i = 0; i < 5; ++i)
    c.sendRaw(json{{"jsonrpc", "2.0"},
                   {"id", 100 + i},
                   {"method", "test.sleep"},
                   {"params", {{"seconds", 0.1}}}}
                  .dump() +
              "\n");
  int busy = 0;
  for (int i = 0; i < 5; ++i)
    busy += errorCode(c.readJson(5)) == rpc::kBusy;
  EXPECT_GE(busy, 2);
}

// A connection past its own cap is refused while another connection is still served: one
// client flooding the queue cannot starve the others.
TEST(Server, PerConnectionCap) {
  ServerOptions o;
  o.workers = 1;
  o.maxQueued = 64;
  o.maxQueuedPerConnection = 3;
  auto s = startServer(o);
  Client flood(s.path), other(s.path);
  for (int i = 0; i < 6; ++i)
    flood.sendRaw(json{{"jsonrpc", "2.0"},
                       {"id", i},
                       {"method", "test.sleep"},
                       {"params", {{"seconds", 0.05}}}}
                      .dump() +
                  "\n");
  const json answer = other.call("server.health", json::object(), 5);
  EXPECT_TRUE(answer.contains("result")) << answer;
  int busy = 0, served = 0;
  for (int i = 0; i < 6; ++i) {
    const json r = flood.readJson(5);
    if (errorCode(r) == rpc::kBusy) {
      ++busy;
      EXPECT_EQ(r["error"]["data"]["max_queued_per_connection"], 3) << r;
    } else {
      served += r.contains("result");
    }
  }
  EXPECT_EQ(busy, 3);
  EXPECT_EQ(served, 3);
  // Once answered, the connection may queue again.
  EXPECT_TRUE(flood.call("server.health", json::object(), 5).contains("result"));
}

TEST(Server, ConnectionLimit) {
  ServerOptions o;
  o.maxConnections = 2;
  auto s = startServer(o);
  Client a(s.path), b(s.path);
  EXPECT_TRUE(a.call("server.health").contains("result"));
  EXPECT_TRUE(b.call("server.health").contains("result"));
  Client third(s.path);
  const json r = third.readJson(5);
  EXPECT_EQ(errorCode(r), rpc::kBusy);
  EXPECT_TRUE(third.closedByServer());
}

TEST(Server, TcpNeedsTheToken) {
  ServerOptions o;
  o.unixSocket = false;
  o.tcpPort = 0;
  o.token = "s3cret";
  auto s = startServer(o);
  ASSERT_GT(s.server->tcpPort(), 0);
  {
    Client c(s.server->tcpPort());
    const json r = c.call("server.info");
    EXPECT_EQ(errorCode(r), rpc::kUnauthorized);
    EXPECT_TRUE(c.closedByServer());
  }
  {
    Client c(s.server->tcpPort());
    EXPECT_EQ(errorCode(c.call("auth", {{"token", "wrong"}})), rpc::kUnauthorized);
  }
  {
    Client c(s.server->tcpPort());
    EXPECT_TRUE(c.call("auth", {{"token", "s3cret"}})["result"]["authenticated"].get<bool>());
    EXPECT_TRUE(c.call("server.health").contains("result"));
  }
  {
    Client c(s.server->tcpPort());
    EXPECT_TRUE(
        c.call("kin.fk", {{"token", "s3cret"}, {"joints", {0, 0, 0, 0, 0, 0}}}).contains("result"));
  }
  ServerOptions noToken;
  noToken.unixSocket = false;
  noToken.tcpPort = 0;
  Server bad(sharedService(), noToken);
  EXPECT_THROW(bad.start(), fiore::Error);
}

TEST(Server, StaleSocketReplacedLiveOneRefused) {
  const std::string path = (scratchDir() / "stale.sock").string();
  {
    // A socket file nobody listens on (a crashed server).
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, path.c_str(), sizeof(a.sun_path) - 1);
    ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    ::close(fd);
  }
  ServerOptions o;
  o.socketPath = path;
  auto s = startServer(o);
  EXPECT_TRUE(Client(path).call("server.health").contains("result"));
  Server second(sharedService(), o);
  try {
    second.start();
    FAIL() << "a live socket must be refused";
  } catch (const fiore::Error& e) {
    EXPECT_NE(std::string(e.what()).find("another server is listening"), std::string::npos);
  }
  const std::string file = (scratchDir() / "plain.file").string();
  std::FILE* f = std::fopen(file.c_str(), "w");
  std::fclose(f);
  ServerOptions o2;
  o2.socketPath = file;
  Server third(sharedService(), o2);
  EXPECT_THROW(third.start(), fiore::Error);
}

TEST(Server, ShutdownWithRequestsInFlight) {
  ServerOptions o;
  o.workers = 2;
  o.shutdownGrace = 0.5;
  auto s = startServer(o);
  Client quick(s.path), slow(s.path);
  quick.sendRaw(R"({"jsonrpc":"2.0","id":1,"method":"test.sleep","params":{"seconds":0.1}})"
                "\n");
  slow.sendRaw(R"({"jsonrpc":"2.0","id":2,"method":"test.sleep","params":{"seconds":10}})"
               "\n");
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  const auto t0 = std::chrono::steady_clock::now();
  s.server->stop();
  const json q = quick.readJson(5);
  const json w = slow.readJson(5);
  s.server->wait();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 3.0);
  EXPECT_TRUE(q.contains("result")) << q;  // finished within the grace period
  EXPECT_EQ(errorCode(w), rpc::kShuttingDown) << w;
  EXPECT_FALSE(fs::exists(s.path));  // socket file removed
}

// ---- missions (server/mission_control.hpp) --------------------------------------------------

// The server's side of the contract: a scripted MissionControl whose missions run until the test
// finishes them. Validation the real one does (faults, dirs) is mimicked for one fault name.
class FakeMissions final : public MissionControl {
 public:
  std::string start(const MissionStartRequest& r) override {
    std::lock_guard lock(m);
    for (std::size_t i = 0; i < r.faults.size(); ++i)
      if (r.faults[i] == "no-such-fault")
        throw Error(ErrorCode::kInvalidArgument, "mission.start",
                    "faults[" + std::to_string(i) + "]", "unknown fault 'no-such-fault'");
    if (!missions.empty() && !missions.back().finished)
      throw MissionBusy("mission '" + missions.back().id + "' is still running",
                        missions.back().id);
    requests.push_back(r);
    MissionStatus s;
    s.id = "f" + std::to_string(missions.size() + 1);
    s.state = "running";
    s.phase = "survey";
    s.plantsDone = 1, s.plantsTotal = std::max(1, r.maxPlants);
    s.harvested = 2, s.attempted = 3;
    s.simTime = 42.5, s.wallTime = 1.25, s.battery = 0.75;
    s.outDir = r.outDir.empty() ? "/tmp/fake" : r.outDir;
    missions.push_back(s);
    return s.id;
  }
  std::optional<MissionStatus> status(const std::string& id) const override {
    std::lock_guard lock(m);
    const auto* s = find(id);
    return s ? std::optional<MissionStatus>(*s) : std::nullopt;
  }
  std::optional<MissionStatus> cancel(const std::string& id) override {
    std::lock_guard lock(m);
    auto* s = const_cast<MissionStatus*>(find(id));
    if (!s) return std::nullopt;
    if (!s->finished) s->cancelRequested = true, s->state = "cancelling";
    return *s;
  }
  // The running mission ends (cancelled when that was requested).
  void finish() {
    std::lock_guard lock(m);
    auto& s = missions.back();
    s.finished = true;
    s.state = s.cancelRequested ? "cancelled" : "finished";
    s.resultStatus = s.state;
    s.atDock = true;
    s.stopsVisited = 2;
    s.reportJsonPath = s.outDir + "/report.json";
  }
  std::size_t started() const {
    std::lock_guard lock(m);
    return requests.size();
  }

  mutable std::mutex m;
  std::vector<MissionStartRequest> requests;
  std::vector<MissionStatus> missions;

 private:
  const MissionStatus* find(const std::string& id) const {
    if (missions.empty()) return nullptr;
    if (id.empty()) return &missions.back();
    for (const auto& s : missions)
      if (s.id == id) return &s;
    return nullptr;
  }
};

struct MissionServer {
  std::shared_ptr<FakeMissions> fake = std::make_shared<FakeMissions>();
  std::unique_ptr<Service> service;
  std::unique_ptr<Server> server;
  std::string path;
  MissionServer() {
    ServiceOptions so;
    so.missions = fake;
    service = std::make_unique<Service>(so);
    ServerOptions o;
    static std::atomic<int> n{0};
    o.socketPath = (scratchDir() / ("mission" + std::to_string(n++) + ".sock")).string();
    o.workers = 2;
    server = std::make_unique<Server>(*service, o);
    server->start();
    path = server->socketPath();
  }
};

TEST(Mission, StartStatusCancelAgainstTheContract) {
  MissionServer s;
  Client c(s.path);
  // Nothing started yet: a domain error, not a crash or an empty status.
  const json none = c.call("mission.status");
  EXPECT_EQ(errorCode(none), rpc::kDomainError) << none;
  EXPECT_EQ(none["error"]["data"]["reason"], "no_mission");

  const json spec = {{"name", "tiny"}, {"beds", {{"count", 1}, {"plantsPerBed", 2}}}};
  const json started = c.call("mission.start", {{"spec", spec},
                                                {"seed", 7},
                                                {"max_plants", 1},
                                                {"faults", {"grasp-slip:0.5", "frame-drop"}},
                                                {"out_dir", "/tmp/x"}});
  ASSERT_TRUE(started.contains("result")) << started;
  EXPECT_EQ(started["result"]["id"], "f1");
  EXPECT_EQ(started["result"]["status"]["state"], "running");
  ASSERT_EQ(s.fake->started(), 1u);
  const MissionStartRequest& r = s.fake->requests[0];
  EXPECT_EQ(json::parse(r.specJson), spec);
  EXPECT_TRUE(r.worldDir.empty());
  ASSERT_TRUE(r.seed.has_value());
  EXPECT_EQ(*r.seed, 7u);
  EXPECT_EQ(r.maxPlants, 1);
  EXPECT_EQ(r.faults, (std::vector<std::string>{"grasp-slip:0.5", "frame-drop"}));
  EXPECT_EQ(r.outDir, "/tmp/x");

  // status: every figure of the MissionStatus on the wire, by id and as "the latest".
  for (const json& params : {json::object(), json{{"id", "f1"}}}) {
    const json st = c.call("mission.status", params);
    ASSERT_TRUE(st.contains("result")) << st;
    const json& v = st["result"];
    EXPECT_EQ(v["id"], "f1");
    EXPECT_EQ(v["state"], "running");
    EXPECT_EQ(v["phase"], "survey");
    EXPECT_FALSE(v["finished"].get<bool>());
    EXPECT_EQ(v["plants"]["done"], 1);
    EXPECT_EQ(v["plants"]["total"], 1);
    EXPECT_EQ(v["harvested"], 2);
    EXPECT_EQ(v["attempted"], 3);
    EXPECT_DOUBLE_EQ(v["sim_time"].get<double>(), 42.5);
    EXPECT_DOUBLE_EQ(v["wall_time"].get<double>(), 1.25);
    EXPECT_DOUBLE_EQ(v["battery"].get<double>(), 0.75);
    EXPECT_EQ(v["out_dir"], "/tmp/x");
    EXPECT_FALSE(v.contains("result"));  // only once finished
  }
  const json unknown = c.call("mission.status", {{"id", "nope"}});
  EXPECT_EQ(errorCode(unknown), rpc::kInvalidParams);
  EXPECT_EQ(unknown["error"]["data"]["field"], "params.id");

  // One mission at a time: a clear domain error naming the running one; nothing started.
  const json second = c.call("mission.start");
  EXPECT_EQ(errorCode(second), rpc::kDomainError) << second;
  EXPECT_EQ(second["error"]["data"]["reason"], "mission_running");
  EXPECT_EQ(second["error"]["data"]["running"], "f1");
  EXPECT_NE(errorMessage(second).find("f1"), std::string::npos);
  EXPECT_EQ(s.fake->started(), 1u);

  // cancel: requested at once, the mission ends on its own (at its next step boundary).
  const json cancelled = c.call("mission.cancel", {{"id", "f1"}});
  ASSERT_TRUE(cancelled.contains("result")) << cancelled;
  EXPECT_TRUE(cancelled["result"]["cancel_requested"].get<bool>());
  EXPECT_EQ(cancelled["result"]["state"], "cancelling");
  EXPECT_EQ(errorCode(c.call("mission.cancel", {{"id", "f9"}})), rpc::kInvalidParams);
  s.fake->finish();
  const json done = c.call("mission.status");
  ASSERT_TRUE(done.contains("result")) << done;
  EXPECT_EQ(done["result"]["state"], "cancelled");
  EXPECT_TRUE(done["result"]["finished"].get<bool>());
  EXPECT_EQ(done["result"]["result"]["status"], "cancelled");
  EXPECT_TRUE(done["result"]["result"]["at_dock"].get<bool>());
  EXPECT_EQ(done["result"]["result"]["stops_visited"], 2);
  EXPECT_EQ(done["result"]["result"]["report_json"], "/tmp/x/report.json");

  // Once it has ended the next one may start; the default world and no faults by default.
  const json next = c.call("mission.start", {{"dir", scratchDir().string()}});
  ASSERT_TRUE(next.contains("result")) << next;
  EXPECT_EQ(next["result"]["id"], "f2");
  EXPECT_EQ(s.fake->requests[1].worldDir, scratchDir().string());
  EXPECT_TRUE(s.fake->requests[1].specJson.empty());
  EXPECT_TRUE(s.fake->requests[1].faults.empty());
  EXPECT_EQ(s.fake->requests[1].maxPlants, 0);
  EXPECT_EQ(c.call("mission.status")["result"]["id"], "f2");
  EXPECT_EQ(c.call("mission.status", {{"id", "f1"}})["result"]["state"], "cancelled");
  s.fake->finish();
}

TEST(Mission, BadParamsRejectedPrecisely) {
  MissionServer s;
  Client c(s.path);
  struct Case {
    const char* method;
    json params;
    const char* field;
  };
  const std::vector<Case> cases = {
      {"mission.start", {{"max_plants", -1}}, "params.max_plants"},
      {"mission.start", {{"max_plants", 1.5}}, "params.max_plants"},
      {"mission.start", {{"max_plants", "2"}}, "params.max_plants"},
      {"mission.start", {{"seed", -3}}, "params.seed"},
      {"mission.start", {{"faults", "grasp-slip"}}, "params.faults"},
      {"mission.start", {{"faults", {1}}}, "params.faults[0]"},
      {"mission.start", {{"faults", {"ok", ""}}}, "params.faults[1]"},
      {"mission.start", {{"faults", json::array({"no-such-fault"})}}, "params.faults[0]"},
      {"mission.start", {{"spec", 3}}, "params.spec"},
      {"mission.start", {{"spec", json::object()}, {"dir", "/tmp"}}, "params"},
      {"mission.start", {{"source", "random"}}, "params.source"},
      {"mission.start", {{"out_dir", ""}}, "params.out_dir"},
      {"mission.start", {{"maxPlants", 1}}, "params.maxPlants"},
      {"mission.status", {{"id", 5}}, "params.id"},
      {"mission.status", {{"mission", "f1"}}, "params.mission"},
      {"mission.cancel", {{"id", ""}}, "params.id"},
      {"mission.cancel", {{"id", json::array()}}, "params.id"},
  };
  for (const auto& k : cases) {
    const json r = c.call(k.method, k.params);
    EXPECT_EQ(errorCode(r), rpc::kInvalidParams) << k.method << " " << k.params << " -> " << r;
    EXPECT_EQ(r["error"]["data"]["field"], k.field) << k.method << " " << k.params << " -> " << r;
    EXPECT_EQ(errorMessage(r).rfind(k.field, 0), 0u) << errorMessage(r);
  }
  // The "faults" array bound: 65 entries is too many.
  const json many = c.call("mission.start", {{"faults", std::vector<std::string>(65, "x")}});
  EXPECT_EQ(errorCode(many), rpc::kInvalidParams);
  EXPECT_EQ(s.fake->started(), 0u);  // nothing reached the mission control
}

TEST(Mission, WithoutMissionControlTheMethodsSaySo) {
  auto s = startServer();  // the shared service has no MissionControl
  Client c(s.path);
  for (const char* m : {"mission.start", "mission.status", "mission.cancel"}) {
    const json r = c.call(m);
    EXPECT_EQ(errorCode(r), rpc::kDomainError) << m << " " << r;
    EXPECT_EQ(r["error"]["data"]["reason"], "no_mission_control") << r;
    EXPECT_NE(errorMessage(r).find("runs no missions"), std::string::npos) << r;
  }
  // Bad params are still reported as such first.
  EXPECT_EQ(errorCode(c.call("mission.start", {{"max_plants", -1}})), rpc::kInvalidParams);
}

}  // namespace
}  // namespace fiore::server
