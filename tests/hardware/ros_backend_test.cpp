// The ROS 1 backend against the twin-backed emulator over real ROS: each test (one process
// under ctest) starts its own rosmaster on a free loopback port and `fiore twin ros-emulate`.
#include <gtest/gtest.h>
#include <unistd.h>

#include <actionlib/client/simple_action_client.h>
#include <ros/ros.h>
#include <tf2_msgs/TFMessage.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <thread>

#include "core/error.hpp"
#include "hardware/ros/msg_convert.hpp"
#include "hardware/ros/ros_robot.hpp"
#include "hardware/ros_emulator/launch.hpp"
#include "robots/robot_description.hpp"

namespace fiore::hardware {
namespace {

namespace fs = std::filesystem;

double wall() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
void sleepFor(double s) {
  std::this_thread::sleep_for(std::chrono::duration<double>(s));
}
template <class F>
bool waitUntil(F f, double timeout) {
  const double end = wall() + timeout;
  while (wall() < end) {
    if (f()) return true;
    sleepFor(0.01);
  }
  return f();
}

const robots::RobotDescription& description() {
  static const robots::RobotDescription r = robots::loadRobotDescription();
  return r;
}

class RosBackend : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("fiore_hw_ros_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    master_ = std::make_unique<RosMaster>((dir_ / "master.log").string());
    config_.masterUri = master_->uri();
    config_.connectTimeout = 10;
  }
  void TearDown() override {
    robot_.reset();
    emulator_ = ChildProcess();
    master_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  void startEmulator(const std::vector<std::string>& extra = {}) {
    std::vector<std::string> argv = {
        FIORE_BIN,  "twin",         "ros-emulate",   "--small", "--out", (dir_ / "emu").string(),
        "--master", master_->uri(), "--camera-rate", "5"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    emulator_ = ChildProcess(
        argv, {"ROS_MASTER_URI=" + master_->uri(), "ROS_IP=127.0.0.1", "ROS_HOME=" + dir_.string()},
        (dir_ / "emulator.log").string());
  }
  RosRobot& connect(bool waitState = true) {
    robot_ = std::make_unique<RosRobot>(description(), config_);
    if (waitState) robot_->waitForState(40.0);
    return *robot_;
  }
  std::vector<double> armNow() {
    const JointState s = robot_->arm().jointState();
    std::vector<double> q(6);
    const auto names = robot_->arm().jointNames();
    for (std::size_t i = 0; i < 6; ++i)
      for (std::size_t k = 0; k < s.names.size(); ++k)
        if (s.names[k] == names[i]) q[i] = s.positions[k];
    return q;
  }
  JointTrajectory moveBy(const std::vector<double>& dq, double T) {
    JointTrajectory t;
    t.jointNames = robot_->arm().jointNames();
    const auto q0 = armNow();
    std::vector<double> mid(6), end(6);
    for (int i = 0; i < 6; ++i) {
      mid[static_cast<std::size_t>(i)] =
          q0[static_cast<std::size_t>(i)] + 0.5 * dq[static_cast<std::size_t>(i)];
      end[static_cast<std::size_t>(i)] =
          q0[static_cast<std::size_t>(i)] + dq[static_cast<std::size_t>(i)];
    }
    t.points.push_back({mid, {}, {}, 0.5 * T});
    t.points.push_back({end, std::vector<double>(6, 0.0), {}, T});
    return t;
  }
  std::string log() {
    std::ifstream in(dir_ / "emulator.log");
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

  fs::path dir_;
  std::unique_ptr<RosMaster> master_;
  ChildProcess emulator_;
  RosConfig config_;
  std::unique_ptr<RosRobot> robot_;
};

ErrorCode codeOf(const std::function<void()>& f, std::string* what = nullptr) {
  try {
    f();
  } catch (const Error& e) {
    if (what) *what = e.what();
    return e.code();
  }
  return ErrorCode::kInternal;
}

TEST_F(RosBackend, NoMotionBeforeTheStateIsKnown) {
  RosRobot& r = connect(false);  // a master, no driver
  std::string what;
  EXPECT_EQ(codeOf([&] { r.base().commandTwist({0.1, 0, 0}); }, &what), ErrorCode::kUnsupported);
  EXPECT_NE(what.find("no joint states received yet"), std::string::npos) << what;
  EXPECT_EQ(codeOf([&] { r.arm().commandPositions(std::vector<double>(6, 0.0)); }),
            ErrorCode::kUnsupported);
  EXPECT_EQ(codeOf([&] { r.cutter().close(); }), ErrorCode::kUnsupported);
  EXPECT_EQ(codeOf([&] { r.waitForState(0.3); }, &what), ErrorCode::kUnsupported);
  EXPECT_NE(what.find("arm action"), std::string::npos) << what;
  EXPECT_FALSE(r.health().ok);
  EXPECT_EQ(r.traffic().cmdVel, 0u);
  EXPECT_EQ(r.traffic().trajectoryGoals, 0u);
}

TEST_F(RosBackend, ArmTrajectoryWithFeedbackAndJointStatesAt40Hz) {
  startEmulator();
  RosRobot& r = connect();
  // joint state rate
  const auto n0 = r.traffic().jointStates;
  sleepFor(1.0);
  const double rate = static_cast<double>(r.traffic().jointStates - n0) / 1.0;
  EXPECT_GT(rate, 30.0);
  EXPECT_LT(rate, 50.0);

  const std::vector<double> dq = {0.25, -0.15, 0.2, 0.0, 0.1, -0.2};
  const auto q0 = armNow();
  const JointTrajectory t = moveBy(dq, 1.5);
  const double t0 = wall();
  r.arm().executeTrajectory(t);
  EXPECT_TRUE(r.arm().trajectoryActive());
  ASSERT_TRUE(waitUntil([&] { return !r.arm().trajectoryActive(); }, 8.0));
  const double took = wall() - t0;
  EXPECT_EQ(r.lastTrajectoryResult(), "succeeded") << log();
  EXPECT_GT(took, 1.4);                            // the driver executes in real time
  EXPECT_GT(r.traffic().trajectoryFeedback, 20u);  // ~40 Hz over 1.5 s
  sleepFor(0.1);
  const auto q1 = armNow();
  for (int i = 0; i < 6; ++i)
    EXPECT_NEAR(q1[static_cast<std::size_t>(i)],
                q0[static_cast<std::size_t>(i)] + dq[static_cast<std::size_t>(i)], 0.02)
        << i;
  EXPECT_EQ(r.traffic().trajectoryGoals, 1u);
}

TEST_F(RosBackend, GoalsOutsideLimitsAreRefusedBeforeSendingAndByTheDriver) {
  startEmulator();
  RosRobot& r = connect();
  const auto& lim = description().arm.limits;
  const auto q0 = armNow();
  // Position limit.
  std::vector<double> q = q0;
  q[1] = lim.upper[1] + 0.05;
  std::string what;
  EXPECT_EQ(codeOf([&] { r.arm().commandPositions(q); }, &what), ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("outside the limits"), std::string::npos) << what;
  // Velocity cap: 0.5 rad in 0.1 s.
  JointTrajectory fast = moveBy({0.5, 0, 0, 0, 0, 0}, 0.1);
  EXPECT_EQ(codeOf([&] { r.arm().executeTrajectory(fast); }, &what), ErrorCode::kInvalidArgument);
  EXPECT_NE(what.find("above the cap"), std::string::npos) << what;
  // Unknown joint, times not increasing.
  JointTrajectory bad = moveBy({0.1, 0, 0, 0, 0, 0}, 1.0);
  bad.jointNames[2] = "elbow";
  EXPECT_EQ(codeOf([&] { r.arm().executeTrajectory(bad); }), ErrorCode::kInvalidArgument);
  JointTrajectory back = moveBy({0.1, 0, 0, 0, 0, 0}, 1.0);
  back.points[1].timeFromStart = 0.2;
  EXPECT_EQ(codeOf([&] { r.arm().executeTrajectory(back); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(r.traffic().trajectoryGoals, 0u);  // nothing crossed ROS

  // The emulator rejects like a real driver when a client skips the checks.
  actionlib::SimpleActionClient<control_msgs::FollowJointTrajectoryAction> raw(config_.armAction,
                                                                               false);
  ASSERT_TRUE(raw.waitForServer(ros::Duration(5.0)));
  control_msgs::FollowJointTrajectoryGoal g;
  JointTrajectory out = moveBy({0, 0, 0, 0, 0, 0}, 1.0);
  out.points[1].positions[1] = lim.upper[1] + 0.3;
  out.points[0].positions[1] = q0[1];
  g.trajectory = msg::toRos(out);
  raw.sendGoal(g);
  ASSERT_TRUE(raw.waitForResult(ros::Duration(5.0)));
  EXPECT_EQ(raw.getState(), actionlib::SimpleClientGoalState::REJECTED);
  EXPECT_EQ(raw.getResult()->error_code, control_msgs::FollowJointTrajectoryResult::INVALID_GOAL);
  EXPECT_NE(raw.getResult()->error_string.find("outside the limits"), std::string::npos);
  g.trajectory.joint_names[0] = "shoulder";
  raw.sendGoal(g);
  ASSERT_TRUE(raw.waitForResult(ros::Duration(5.0)));
  EXPECT_EQ(raw.getResult()->error_code, control_msgs::FollowJointTrajectoryResult::INVALID_JOINTS);
  // The arm did not move.
  const auto q1 = armNow();
  for (int i = 0; i < 6; ++i)
    EXPECT_NEAR(q1[static_cast<std::size_t>(i)], q0[static_cast<std::size_t>(i)], 0.01);
}

TEST_F(RosBackend, BaseTwistOdometryTfAndBothWatchdogs) {
  startEmulator();
  RosRobot& r = connect();
  std::atomic<int> tfSeen{0};
  ros::NodeHandle nh;
  auto sub =
      nh.subscribe<tf2_msgs::TFMessage>("/tf", 10, [&](const tf2_msgs::TFMessageConstPtr& m) {
        for (const auto& t : m->transforms)
          if (t.header.frame_id == "odom" && t.child_frame_id == "base_link") ++tfSeen;
      });
  const double x0 = r.base().odometry().pose.x;
  // Refresh at 10 Hz for 1 s.
  for (int k = 0; k < 10; ++k) {
    r.base().commandTwist({0.2, 0.0, 0.0});
    sleepFor(0.1);
  }
  const double x1 = r.base().odometry().pose.x;
  EXPECT_GT(x1 - x0, 0.12);
  EXPECT_LT(x1 - x0, 0.26);
  EXPECT_GT(tfSeen.load(), 10);
  // Stop refreshing: the backend stops re-sending after base_command_timeout (0.5 s).
  ASSERT_TRUE(waitUntil([&] { return std::abs(r.base().odometry().twist.vx) < 1e-3; }, 1.5));
  const double x2 = r.base().odometry().pose.x;
  sleepFor(0.5);
  EXPECT_NEAR(r.base().odometry().pose.x, x2, 0.01);
  EXPECT_LT(x2 - x0, 0.2 * (1.0 + 0.5 + 0.3) + 0.02);

  // The driver-side watchdog: one raw Twist, then silence.
  ros::Publisher pub = nh.advertise<geometry_msgs::Twist>("/cmd_vel", 1);
  ASSERT_TRUE(waitUntil([&] { return pub.getNumSubscribers() > 0; }, 3.0));
  geometry_msgs::Twist tw;
  tw.linear.x = 0.2;
  const double x3 = r.base().odometry().pose.x;
  pub.publish(tw);
  sleepFor(1.0);
  const double moved = r.base().odometry().pose.x - x3;
  EXPECT_GT(moved, 0.01);
  EXPECT_LT(moved, 0.2 * 0.25 + 0.03);  // stopped after cmd_vel_timeout = 0.25 s
  EXPECT_NE(log().find("watchdog"), std::string::npos);
  // Limits checked before sending.
  EXPECT_EQ(codeOf([&] { r.base().commandTwist({5.0, 0, 0}); }), ErrorCode::kInvalidArgument);
}

TEST_F(RosBackend, GripperCutterCameraLaserBattery) {
  startEmulator({"--depth-encoding", "16UC1"});
  RosRobot& r = connect();
  // Camera: time-synchronized colour + depth + infos newer than the request.
  const double asked = r.clock().now();
  const RgbdImage img = r.camera().capture();
  EXPECT_GE(img.stamp, asked);
  EXPECT_EQ(static_cast<int>(img.color.size()),
            img.colorIntrinsics.width * img.colorIntrinsics.height * 3);
  EXPECT_EQ(static_cast<int>(img.depth.size()),
            img.depthIntrinsics.width * img.depthIntrinsics.height);
  EXPECT_EQ(img.colorIntrinsics.width, description().camera.color.width);
  EXPECT_NEAR(img.depthIntrinsics.fx, description().camera.depth.fx, 1e-9);
  int valid = 0;
  for (float z : img.depth)
    if (z > 0) {
      ++valid;
      EXPECT_LT(z, 65.6f);
      EXPECT_NEAR(z * 1000.0f, std::round(z * 1000.0f), 1e-2f);  // mm quantized: 16UC1
    }
  EXPECT_GT(valid, 0);
  // Laser and battery.
  const LaserScan s = r.laser().scan();
  EXPECT_EQ(s.ranges.size(), 541u);
  EXPECT_TRUE(waitUntil([&] { return r.battery().battery().stateOfCharge > 0; }, 3.0));
  EXPECT_LE(r.battery().battery().stateOfCharge, 1.0);
  // Gripper action.
  r.gripper().open();
  ASSERT_TRUE(waitUntil([&] { return r.gripper().opening() > 0.03; }, 4.0));
  const double wide = r.gripper().opening();
  r.gripper().close();
  ASSERT_TRUE(waitUntil([&] { return r.gripper().opening() < 0.005; }, 4.0));
  EXPECT_LT(r.gripper().opening(), wide);
  EXPECT_FALSE(r.gripper().holdingObject());  // closed on nothing
  // Cutter.
  r.cutter().close();
  ASSERT_TRUE(waitUntil([&] { return r.cutter().closed(); }, 3.0));
  r.cutter().open();
  ASSERT_TRUE(waitUntil([&] { return !r.cutter().closed(); }, 3.0));
  EXPECT_EQ(r.cutter().cutCount(), 0);  // no peduncle in the blade at home
  EXPECT_EQ(r.traffic().cutterCommands, 2u);
  EXPECT_EQ(r.traffic().gripperGoals, 2u);
}

TEST_F(RosBackend, EmergencyStopCancelsAndLatches) {
  startEmulator();
  RosRobot& r = connect();
  r.arm().executeTrajectory(moveBy({0.4, 0, 0, 0, 0, 0}, 3.0));
  r.base().commandTwist({0.1, 0, 0});
  sleepFor(0.5);
  r.emergencyStop();
  EXPECT_TRUE(r.emergencyStopped());
  EXPECT_FALSE(r.arm().trajectoryActive());
  std::string what;
  EXPECT_EQ(codeOf([&] { r.base().commandTwist({0.1, 0, 0}); }, &what), ErrorCode::kUnsupported);
  EXPECT_NE(what.find("emergency stop"), std::string::npos);
  EXPECT_EQ(codeOf([&] {
              r.arm().executeTrajectory(moveBy({0.1, 0, 0, 0, 0, 0}, 1));
            }),
            ErrorCode::kUnsupported);
  const auto qa = armNow();
  sleepFor(0.6);
  const auto qb = armNow();
  EXPECT_NEAR(qa[0], qb[0], 0.01);  // the arm holds
  EXPECT_LT(std::abs(r.base().odometry().twist.vx), 1e-3);
  EXPECT_NE(log().find("emergency stop"), std::string::npos);
  r.releaseEmergencyStop();
  sleepFor(0.3);
  r.arm().executeTrajectory(moveBy({0.1, 0, 0, 0, 0, 0}, 0.8));
  ASSERT_TRUE(waitUntil([&] { return !r.arm().trajectoryActive(); }, 6.0));
  EXPECT_EQ(r.lastTrajectoryResult(), "succeeded") << log();
}

TEST_F(RosBackend, SilentDriverAndLostMasterReportAndResume) {
  startEmulator();
  config_.driverWaitTimeout = 0.5;  // a short pause, then the command fails with the reason
  RosRobot& r = connect();
  EXPECT_TRUE(r.health().ok) << r.health().reason;
  emulator_.kill9();  // the driver crashes
  ASSERT_TRUE(waitUntil([&] { return !r.health().ok; }, 2.0));
  EXPECT_NE(r.health().reason.find("driver silent"), std::string::npos) << r.health().reason;
  std::string what;
  EXPECT_EQ(codeOf([&] { r.base().commandTwist({0.1, 0, 0}); }, &what), ErrorCode::kUnsupported);
  EXPECT_NE(what.find("driver silent"), std::string::npos) << what;
  EXPECT_NE(what.find("not back within"), std::string::npos) << what;
  EXPECT_GE(r.traffic().pauses, 1u);
  // The driver restarts: the backend reconnects through the master and motion resumes.
  startEmulator();
  ASSERT_TRUE(waitUntil([&] { return r.health().ok; }, 40.0)) << r.health().reason;
  r.waitForState(10.0);
  r.arm().executeTrajectory(moveBy({0.1, 0, 0, 0, 0, 0}, 0.8));
  ASSERT_TRUE(waitUntil([&] { return !r.arm().trajectoryActive(); }, 6.0));
  EXPECT_EQ(r.lastTrajectoryResult(), "succeeded") << log();
  // The master dies.
  master_->process().kill9();
  ASSERT_TRUE(waitUntil([&] { return !r.health().ok; }, 3.0));
  EXPECT_NE(r.health().reason.find("master"), std::string::npos) << r.health().reason;
  EXPECT_EQ(codeOf([&] { r.cutter().close(); }), ErrorCode::kUnsupported);
}

}  // namespace
}  // namespace fiore::hardware
