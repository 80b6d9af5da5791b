#include "hardware/ros/ros_robot.hpp"

#include <actionlib/client/simple_action_client.h>
#include <ros/ros.h>
#include <std_msgs/Bool.h>
#include <std_msgs/Float64MultiArray.h>
#include <std_msgs/Int32.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/error.hpp"
#include "core/log.hpp"
#include "hardware/ros/msg_convert.hpp"
#include "robots/kinematics/arm_kinematics.hpp"
#include "robots/kinematics/mecanum.hpp"

namespace fiore::hardware {

namespace {

using ArmClient = actionlib::SimpleActionClient<control_msgs::FollowJointTrajectoryAction>;
using GripperClient = actionlib::SimpleActionClient<control_msgs::GripperCommandAction>;

double wallNow() {
  return ros::WallTime::now().toSec();
}

std::string fmt(double v, int prec = 2) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(prec);
  s << v;
  return s.str();
}

[[noreturn]] void refuse(const std::string& what, const std::string& element,
                         const std::string& why) {
  throw Error(ErrorCode::kInvalidArgument, "ros backend: " + what, element,
              why + " (refused before sending)");
}

}  // namespace

struct RosRobot::Impl {
  robots::RobotDescription robot;
  RosConfig cfg;
  robots::ArmKinematics kin;
  std::string masterUri;

  std::unique_ptr<ros::NodeHandle> nh;
  std::unique_ptr<ros::AsyncSpinner> spinner;
  ros::Subscriber subJs, subOdom, subWheels, subCutClosed, subCutCount, subColor, subDepth,
      subColorInfo, subDepthInfo, subScan, subBattery;
  ros::Publisher pubCmdVel, pubCutter, pubArmVel, pubEstop;
  std::unique_ptr<ArmClient> armClient;
  std::unique_ptr<GripperClient> gripperClient;

  mutable std::mutex m;
  std::condition_variable cv;
  // state (under m)
  sensor_msgs::JointState js;
  double jsWall = -1;
  nav_msgs::Odometry odom;
  double odomWall = -1;
  sensor_msgs::JointState wheels;
  bool cutterClosed = false;
  int cutCount = 0;
  sensor_msgs::LaserScanConstPtr scan;
  sensor_msgs::BatteryStateConstPtr battery;
  std::deque<sensor_msgs::ImageConstPtr> colors, depths;
  std::deque<sensor_msgs::CameraInfoConstPtr> colorInfos, depthInfos;
  Twist2D held;
  double heldRos = -1;  // ROS time (sim time under /use_sim_time) of the last commandTwist
  bool baseActive = false;
  bool estop = false;
  bool trajActive = false;
  std::string lastResult;
  bool gripperStalled = false, gripperReached = false;
  RosTraffic traffic;
  // lost-driver handling (under m)
  JointTrajectory sentTraj;  // the last trajectory sent (checked, canonical order)
  double sentTrajStart = 0;  // its ROS start time
  bool gripActive = false;
  control_msgs::GripperCommandGoal sentGrip;
  double odomOffX = 0, odomOffY = 0, odomOffYaw = 0;  // reported = offset o raw
  std::mutex holdMutex;                               // one pause at a time
  mutable std::mutex timeMutex;
  mutable double lastNow = 0;

  std::atomic<bool> masterOk{true};
  std::atomic<bool> quit{false};
  std::thread baseThread, healthThread;
  std::function<void()> subscribeCamera;

  Impl(const robots::RobotDescription& r, const RosConfig& c) : robot(r), cfg(c), kin(r.arm) {}

  // ------------------------------------------------------------ health
  std::string unhealthyReason(double now) const {  // m held
    if (!masterOk) return "ROS master " + masterUri + " unreachable";
    if (jsWall < 0) return "no joint states received yet on " + cfg.jointStates;
    if (odomWall < 0) return "no odometry received yet on " + cfg.odom;
    if (now - jsWall > cfg.stateTimeout)
      return "driver silent: no " + cfg.jointStates + " for " + fmt(now - jsWall, 1) + " s";
    if (now - odomWall > cfg.stateTimeout)
      return "driver silent: no " + cfg.odom + " for " + fmt(now - odomWall, 1) + " s";
    if (estop) return "emergency stop engaged";
    return "";
  }
  // Driver lost (silent after it was heard) or master gone: what pauses the caller.
  std::string lostReason(double now) const {  // m held
    if (!masterOk) return "ROS master " + masterUri + " unreachable";
    if (jsWall >= 0 && now - jsWall > cfg.stateTimeout)
      return "driver silent: no " + cfg.jointStates + " for " + fmt(now - jsWall, 1) + " s";
    if (odomWall >= 0 && now - odomWall > cfg.stateTimeout)
      return "driver silent: no " + cfg.odom + " for " + fmt(now - odomWall, 1) + " s";
    return "";
  }

  // ROS time, never going backwards (a restarted simulator may resume its clock a bit early).
  double rosNow() const {
    const double t = ros::Time::now().toSec();
    std::lock_guard<std::mutex> lk(timeMutex);
    lastNow = std::max(lastNow, t);
    return lastNow;
  }

  // Pauses the caller while the driver or the master is lost (see ros_robot.hpp), then resumes
  // the interrupted goals. Throws kUnsupported after driverWaitTimeout.
  void holdWhileDriverLost(const std::string& what) {
    if (cfg.driverWaitTimeout <= 0) return;
    {
      std::lock_guard<std::mutex> lk(m);
      if (lostReason(wallNow()).empty()) return;
    }
    std::lock_guard<std::mutex> hold(holdMutex);
    std::string reason;
    bool resumeTraj = false, resumeGrip = false;
    double elapsed = 0;
    JointTrajectory traj;
    control_msgs::GripperCommandGoal grip;
    {
      std::lock_guard<std::mutex> lk(m);
      reason = lostReason(wallNow());
      if (reason.empty()) return;  // another thread's pause already ended it
      resumeTraj = trajActive && !sentTraj.points.empty();
      if (resumeTraj) {
        traj = sentTraj;
        elapsed = std::max(0.0, js.header.stamp.toSec() - sentTrajStart);
      }
      resumeGrip = gripActive;
      grip = sentGrip;
      baseActive = false;
      ++traffic.pauses;
    }
    const double w0 = wallNow();
    log::warn("ros backend: MISSION PAUSED: " + reason + " (" + what +
              " waits for the driver, up to " + fmt(cfg.driverWaitTimeout, 0) + " s" +
              (resumeTraj ? "; the arm trajectory under way resumes after it" : "") + ")");
    while (true) {
      ros::WallDuration(0.05).sleep();
      std::string r;
      {
        std::lock_guard<std::mutex> lk(m);
        r = lostReason(wallNow());
      }
      if (r.empty() && !armClient->isServerConnected())
        r = "arm action " + cfg.armAction + " not connected";
      if (r.empty() && !gripperClient->isServerConnected())
        r = "gripper action " + cfg.gripperAction + " not connected";
      if (r.empty()) break;
      if (wallNow() - w0 > cfg.driverWaitTimeout) {
        std::lock_guard<std::mutex> lk(m);
        traffic.pausedSeconds += wallNow() - w0;
        throw Error(ErrorCode::kUnsupported, "ros backend: " + what, "driver",
                    r + ": not back within " + fmt(cfg.driverWaitTimeout, 0) +
                        " s (driver_wait_timeout; nothing sent)");
      }
    }
    {
      std::lock_guard<std::mutex> lk(m);
      traffic.pausedSeconds += wallNow() - w0;
    }
    log::warn("ros backend: MISSION RESUMED after " + fmt(wallNow() - w0, 1) +
              " s: the driver answers again on " + masterUri);
    if (resumeTraj) resumeTrajectory(traj, elapsed);
    if (resumeGrip) {
      gripperClient->sendGoal(grip);
      log::info("ros backend: gripper goal re-sent after the pause");
    }
  }

  // The rest of `t` from `elapsed` s into it, from where the arm is now (times shifted so the
  // first segment respects the velocity caps), sent as a new goal.
  void resumeTrajectory(const JointTrajectory& t, double elapsed) {
    robots::Joints6 q0;
    {
      std::lock_guard<std::mutex> lk(m);
      if (!armPositions(q0)) return;
    }
    std::size_t k = 0;
    while (k + 1 < t.points.size() && t.points[k].timeFromStart <= elapsed + 1e-3)
      ++k;
    const auto& lim = robot.arm.limits;
    double d0 = std::max(0.2, t.points[k].timeFromStart - elapsed);
    for (int j = 0; j < 6; ++j)
      d0 = std::max(d0, 1.5 * std::abs(t.points[k].positions[static_cast<std::size_t>(j)] - q0[j]) /
                            (lim.velocity[j] * cfg.velocityScale));
    JointTrajectory rest;
    rest.jointNames = t.jointNames;
    for (std::size_t p = k; p < t.points.size(); ++p) {
      JointTrajectoryPoint q = t.points[p];
      q.timeFromStart = t.points[p].timeFromStart - t.points[k].timeFromStart + d0;
      rest.points.push_back(std::move(q));
    }
    try {
      sendTrajectory(checkTrajectory(rest, q0));
      std::lock_guard<std::mutex> lk(m);
      ++traffic.trajectoriesResumed;
      log::info("ros backend: arm trajectory resumed at point " + std::to_string(k) + " of " +
                std::to_string(t.points.size()) + " (" + fmt(elapsed, 2) + " s had run)");
    } catch (const Error& e) {
      std::lock_guard<std::mutex> lk(m);
      trajActive = false;
      lastResult = std::string("aborted: cannot resume after the driver was lost: ") + e.what();
      log::warn("ros backend: " + lastResult);
    }
  }

  void requireReady(const std::string& what) {
    holdWhileDriverLost(what);
    std::lock_guard<std::mutex> lk(m);
    const std::string r = unhealthyReason(wallNow());
    if (!r.empty())
      throw Error(ErrorCode::kUnsupported, "ros backend: " + what, "robot state",
                  r + " (nothing sent)");
  }

  // ------------------------------------------------------------ arm helpers
  // Current arm positions in robot.armJointNames order (m held); false when a joint is missing.
  bool armPositions(robots::Joints6& q) const {
    for (int i = 0; i < 6; ++i) {
      bool found = false;
      for (std::size_t k = 0; k < js.name.size() && k < js.position.size(); ++k)
        if (js.name[k] == robot.armJointNames[static_cast<std::size_t>(i)]) {
          q[i] = js.position[k];
          found = true;
          break;
        }
      if (!found) return false;
    }
    return true;
  }

  // Checks limits and caps; returns the trajectory reordered to robot.armJointNames.
  JointTrajectory checkTrajectory(const JointTrajectory& t, const robots::Joints6& q0) const {
    const std::string what = "arm trajectory";
    if (t.jointNames.size() != 6)
      refuse(what, "joint_names",
             "expected the 6 arm joints, got " + std::to_string(t.jointNames.size()));
    std::array<int, 6> perm{};  // perm[i] = index in t of robot joint i
    for (int i = 0; i < 6; ++i) {
      perm[static_cast<std::size_t>(i)] = -1;
      for (std::size_t k = 0; k < 6; ++k)
        if (t.jointNames[k] == robot.armJointNames[static_cast<std::size_t>(i)]) {
          if (perm[static_cast<std::size_t>(i)] >= 0)
            refuse(what, "joint '" + t.jointNames[k] + "'", "named twice");
          perm[static_cast<std::size_t>(i)] = static_cast<int>(k);
        }
      if (perm[static_cast<std::size_t>(i)] < 0)
        refuse(what, "joint_names",
               "missing arm joint '" + robot.armJointNames[static_cast<std::size_t>(i)] + "'");
    }
    if (t.points.empty()) refuse(what, "points", "empty trajectory");
    const auto& lim = robot.arm.limits;
    JointTrajectory out;
    out.jointNames.assign(robot.armJointNames.begin(), robot.armJointNames.end());
    robots::Joints6 prev = q0;
    double prevT = 0.0;
    for (std::size_t p = 0; p < t.points.size(); ++p) {
      const auto& pt = t.points[p];
      const std::string el = "point " + std::to_string(p);
      if (pt.positions.size() != 6) refuse(what, el, "needs 6 positions");
      if (!pt.velocities.empty() && pt.velocities.size() != 6)
        refuse(what, el, "velocities must be empty or 6");
      if (!pt.accelerations.empty() && pt.accelerations.size() != 6)
        refuse(what, el, "accelerations must be empty or 6");
      if (!std::isfinite(pt.timeFromStart) || pt.timeFromStart < 0.0 ||
          (p > 0 && pt.timeFromStart <= prevT))
        refuse(what, el,
               "time_from_start " + fmt(pt.timeFromStart, 3) +
                   " s must be finite and strictly increasing from >= 0");
      JointTrajectoryPoint o;
      o.timeFromStart = pt.timeFromStart;
      o.positions.resize(6);
      if (!pt.velocities.empty()) o.velocities.resize(6);
      if (!pt.accelerations.empty()) o.accelerations.resize(6);
      robots::Joints6 q;
      for (int i = 0; i < 6; ++i) {
        const auto k = static_cast<std::size_t>(perm[static_cast<std::size_t>(i)]);
        const std::string& jn = robot.armJointNames[static_cast<std::size_t>(i)];
        const double v = pt.positions[k];
        if (!std::isfinite(v)) refuse(what, el + " joint '" + jn + "'", "non-finite position");
        if (v < lim.lower[i] - cfg.positionMargin || v > lim.upper[i] + cfg.positionMargin)
          refuse(what, el + " joint '" + jn + "'",
                 "position " + fmt(v, 4) + " rad outside the limits [" + fmt(lim.lower[i], 4) +
                     ", " + fmt(lim.upper[i], 4) + "]");
        const double cap = lim.velocity[i] * cfg.velocityScale;
        if (!pt.velocities.empty()) {
          const double vd = pt.velocities[k];
          if (!std::isfinite(vd) || std::abs(vd) > cap * (1 + 1e-9))
            refuse(what, el + " joint '" + jn + "'",
                   "velocity " + fmt(vd, 3) + " rad/s above the cap " + fmt(cap, 3));
          o.velocities[static_cast<std::size_t>(i)] = vd;
        }
        if (!pt.accelerations.empty())
          o.accelerations[static_cast<std::size_t>(i)] = pt.accelerations[k];
        q[i] = v;
        o.positions[static_cast<std::size_t>(i)] = v;
        const double dt = pt.timeFromStart - prevT;
        const double dq = std::abs(v - prev[i]);
        if (dt <= 0.0) {
          if (dq > cfg.goalPositionTolerance)
            refuse(what, el + " joint '" + jn + "'",
                   "a point at t = 0 must start at the current position (" + fmt(dq, 3) +
                       " rad away)");
        } else if (dq / dt > cap * (1 + 1e-6)) {
          refuse(what, el + " joint '" + jn + "'",
                 "segment velocity " + fmt(dq / dt, 3) + " rad/s above the cap " + fmt(cap, 3) +
                     " rad/s");
        }
      }
      prev = q;
      prevT = pt.timeFromStart;
      out.points.push_back(std::move(o));
    }
    return out;
  }

  void sendTrajectory(const JointTrajectory& checked) {
    control_msgs::FollowJointTrajectoryGoal goal;
    goal.trajectory = msg::toRos(checked);
    goal.trajectory.header.stamp = ros::Time(0);  // start now
    for (const auto& n : checked.jointNames) {
      control_msgs::JointTolerance tol;
      tol.name = n;
      tol.position = cfg.goalPositionTolerance;
      goal.goal_tolerance.push_back(tol);
    }
    goal.goal_time_tolerance = ros::Duration(cfg.goalTimeTolerance);
    {
      std::lock_guard<std::mutex> lk(m);
      trajActive = true;
      lastResult.clear();
      ++traffic.trajectoryGoals;
      sentTraj = checked;
      sentTrajStart = ros::Time::now().toSec();
    }
    armClient->sendGoal(
        goal,
        [this](const actionlib::SimpleClientGoalState& state,
               const control_msgs::FollowJointTrajectoryResultConstPtr& result) {
          std::lock_guard<std::mutex> lk(m);
          trajActive = false;
          std::string r = state.toString();
          for (auto& c : r)
            c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
          if (result && (result->error_code != 0 || !result->error_string.empty()))
            r += ": " + result->error_string + " (error_code " +
                 std::to_string(result->error_code) + ")";
          lastResult = r;
          if (state != actionlib::SimpleClientGoalState::SUCCEEDED)
            log::warn("ros backend: arm goal ended " + r);
          cv.notify_all();
        },
        ArmClient::SimpleActiveCallback(),
        [this](const control_msgs::FollowJointTrajectoryFeedbackConstPtr&) {
          std::lock_guard<std::mutex> lk(m);
          ++traffic.trajectoryFeedback;
        });
  }

  // ------------------------------------------------------------ base
  void publishTwist(const Twist2D& t) {
    pubCmdVel.publish(msg::toRos(t));
    std::lock_guard<std::mutex> lk(m);
    ++traffic.cmdVel;
  }

  // Sleeps `seconds` of ROS time, at most `seconds` of wall time (a frozen sim clock, quit).
  void sleepRosCapped(double seconds) const {
    const double w0 = wallNow(), t0 = rosNow();
    while (!quit && wallNow() - w0 < seconds && rosNow() - t0 < seconds)
      std::this_thread::sleep_for(std::chrono::microseconds(500));
  }

  void baseLoop() {
    const double period = 1.0 / cfg.baseCommandRate;
    int zerosLeft = 0;
    while (!quit) {
      sleepRosCapped(period);
      Twist2D cmd;
      bool send = false;
      {
        const double tRos = rosNow();
        std::lock_guard<std::mutex> lk(m);
        const double now = wallNow();
        if (baseActive) {
          const std::string bad = unhealthyReason(now);
          if (tRos - heldRos > cfg.baseCommandTimeout || !bad.empty()) {
            baseActive = false;
            zerosLeft = 5;
            log::warn(bad.empty() ? "ros backend: base command not refreshed within " +
                                        fmt(cfg.baseCommandTimeout) + " s: stopping the base"
                                  : "ros backend: " + bad + ": stopping the base");
          } else {
            cmd = held;
            send = true;
          }
        }
        if (!send && zerosLeft > 0) {
          --zerosLeft;
          send = true;
        }
      }
      if (send) publishTwist(cmd);
    }
  }

  void healthLoop() {
    while (!quit) {
      const bool ok = ros::master::check();
      if (ok != masterOk.load()) {
        if (!ok)
          log::error("ros backend: ROS master " + masterUri + " unreachable");
        else
          log::info("ros backend: ROS master " + masterUri + " back");
      }
      masterOk = ok;
      const auto step = std::chrono::duration<double>(cfg.masterCheckPeriod / 5.0);
      for (int i = 0; i < 5 && !quit; ++i)
        std::this_thread::sleep_for(step);
    }
  }

  // ------------------------------------------------------------ camera
  // A colour/depth/info set with matching stamps, newest first, not older than `after`.
  bool findSet(double after, sensor_msgs::ImageConstPtr& c, sensor_msgs::ImageConstPtr& d,
               sensor_msgs::CameraInfoConstPtr& ci, sensor_msgs::CameraInfoConstPtr& di) const {
    const double tol = cfg.cameraSyncTolerance + 1e-6;
    for (auto it = colors.rbegin(); it != colors.rend(); ++it) {
      const double t = (*it)->header.stamp.toSec();
      if (t < after) break;
      auto match = [&](const auto& q, auto& out) {
        for (auto jt = q.rbegin(); jt != q.rend(); ++jt)
          if (std::abs((*jt)->header.stamp.toSec() - t) <= tol) {
            out = *jt;
            return true;
          }
        return false;
      };
      if (match(depths, d) && match(colorInfos, ci) && match(depthInfos, di)) {
        c = *it;
        return true;
      }
    }
    return false;
  }

  // ------------------------------------------------------------ odometry
  // Reported odometry = offset o raw. After a gap longer than stateTimeout (a driver restart
  // resets its odometry) the offset is chosen so the first new reading continues the last one
  // reported: the base stood still meanwhile (both watchdogs stopped it). m held.
  void onOdometry(const nav_msgs::Odometry& raw, double now) {
    const Odometry r = msg::fromRos(raw);
    if (odomWall >= 0 && now - odomWall > cfg.stateTimeout) {
      const Odometry last = msg::fromRos(odom);
      odomOffYaw = last.pose.yaw - r.pose.yaw;
      const double c = std::cos(odomOffYaw), s = std::sin(odomOffYaw);
      odomOffX = last.pose.x - (c * r.pose.x - s * r.pose.y);
      odomOffY = last.pose.y - (s * r.pose.x + c * r.pose.y);
      ++traffic.odometryReanchors;
      log::warn("ros backend: odometry re-anchored after a " + fmt(now - odomWall, 1) +
                " s gap (driver restarted?): raw (" + fmt(r.pose.x, 3) + ", " + fmt(r.pose.y, 3) +
                ") continues the last reported (" + fmt(last.pose.x, 3) + ", " +
                fmt(last.pose.y, 3) + ")");
    }
    odom = raw;
    if (odomOffX != 0 || odomOffY != 0 || odomOffYaw != 0) {
      const double c = std::cos(odomOffYaw), s = std::sin(odomOffYaw);
      odom.pose.pose.position.x = odomOffX + c * r.pose.x - s * r.pose.y;
      odom.pose.pose.position.y = odomOffY + s * r.pose.x + c * r.pose.y;
      const double yaw = r.pose.yaw + odomOffYaw;
      odom.pose.pose.orientation.x = 0;
      odom.pose.pose.orientation.y = 0;
      odom.pose.pose.orientation.z = std::sin(0.5 * yaw);
      odom.pose.pose.orientation.w = std::cos(0.5 * yaw);
    }
    odomWall = now;
    ++traffic.odometry;
  }

  template <class Q, class P>
  void keep(Q& q, const P& p) {
    q.push_back(p);
    while (q.size() > 4)
      q.pop_front();
  }
};

// =================================================================== parts
namespace {

class Clock final : public RobotClock {
 public:
  explicit Clock(RosRobot::Impl& i) : i_(i) {}
  double now() const override { return i_.rosNow(); }
  // ROS time: sim time under /use_sim_time. Pauses while the driver is lost (ros_robot.hpp).
  void sleep(double seconds) override {
    i_.holdWhileDriverLost("sleep");
    if (!(seconds > 0)) return;
    if (!ros::Time::isSimTime()) {
      ros::WallDuration(seconds).sleep();
      return;
    }
    const double target = i_.rosNow() + seconds;
    double lastCheck = wallNow();
    while (i_.rosNow() < target) {
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      if (wallNow() - lastCheck > 0.05) {  // a dead simulator freezes its clock: pause
        i_.holdWhileDriverLost("sleep");
        lastCheck = wallNow();
      }
    }
  }

 private:
  RosRobot::Impl& i_;
};

class Base final : public BaseInterface {
 public:
  explicit Base(RosRobot::Impl& i) : i_(i) {}
  void commandWheelSpeeds(const std::vector<double>& speeds) override {
    if (speeds.size() != 4)
      refuse("base wheel speeds", "speeds",
             "expected 4 (FL, FR, RL, RR), got " + std::to_string(speeds.size()));
    robots::WheelSpeeds w{speeds[0], speeds[1], speeds[2], speeds[3]};
    const robots::BaseTwist t = robots::mecanumForward(i_.robot.mecanum, w);
    commandTwist(Twist2D{t.vx, t.vy, t.wz});
  }
  void commandTwist(const Twist2D& t) override {
    const auto& b = i_.robot.base;
    if (!std::isfinite(t.vx) || !std::isfinite(t.vy) || !std::isfinite(t.wz))
      refuse("base twist", "twist", "non-finite component");
    if (std::hypot(t.vx, t.vy) > b.maxSpeed * (1 + 1e-9))
      refuse(
          "base twist", "linear",
          "speed " + fmt(std::hypot(t.vx, t.vy), 3) + " m/s above the limit " + fmt(b.maxSpeed, 3));
    if (std::abs(t.wz) > b.maxYawRate * (1 + 1e-9))
      refuse("base twist", "angular.z",
             "yaw rate " + fmt(t.wz, 3) + " rad/s above the limit " + fmt(b.maxYawRate, 3));
    i_.requireReady("base twist");
    {
      std::lock_guard<std::mutex> lk(i_.m);
      i_.held = t;
      i_.heldRos = i_.rosNow();
      i_.baseActive = true;
    }
    i_.publishTwist(t);
  }
  void stop() override {
    {
      std::lock_guard<std::mutex> lk(i_.m);
      i_.held = Twist2D{};
      i_.baseActive = false;
    }
    for (int k = 0; k < 3; ++k)
      i_.publishTwist(Twist2D{});
  }
  Odometry odometry() const override {
    std::lock_guard<std::mutex> lk(i_.m);
    if (i_.odomWall < 0) return Odometry{};
    return msg::fromRos(i_.odom);
  }
  WheelEncoders encoders() const override {
    std::lock_guard<std::mutex> lk(i_.m);
    WheelEncoders e;
    e.stamp = i_.wheels.header.stamp.toSec();
    e.names = i_.wheels.name;
    e.positions = i_.wheels.position;
    e.velocities = i_.wheels.velocity;
    return e;
  }

 private:
  RosRobot::Impl& i_;
};

class Arm final : public ArmInterface {
 public:
  explicit Arm(RosRobot::Impl& i) : i_(i) {}
  std::vector<std::string> jointNames() const override {
    return {i_.robot.armJointNames.begin(), i_.robot.armJointNames.end()};
  }
  JointState jointState() const override {
    std::lock_guard<std::mutex> lk(i_.m);
    return msg::fromRos(i_.js);
  }
  void commandPositions(const std::vector<double>& positions) override {
    if (positions.size() != 6)
      refuse("arm positions", "positions", "expected 6, got " + std::to_string(positions.size()));
    const robots::Joints6 q0 = current("arm positions");
    const auto& lim = i_.robot.arm.limits;
    double T = 0.1;
    for (int k = 0; k < 6; ++k) {
      const double dq = std::abs(positions[static_cast<std::size_t>(k)] - q0[k]);
      const double v = lim.velocity[k] * i_.cfg.velocityScale;
      const double a = lim.acceleration[k] > 0 ? lim.acceleration[k] : 1.0;
      T = std::max({T, 1.5 * dq / v, 2.0 * std::sqrt(dq / a)});
    }
    JointTrajectory t;
    t.jointNames = jointNames();
    JointTrajectoryPoint p;
    p.positions = positions;
    p.velocities.assign(6, 0.0);
    p.timeFromStart = T;
    t.points.push_back(p);
    i_.sendTrajectory(i_.checkTrajectory(t, q0));
  }
  void commandVelocities(const std::vector<double>& v) override {
    if (v.size() != 6)
      refuse("arm velocities", "velocities", "expected 6, got " + std::to_string(v.size()));
    for (int k = 0; k < 6; ++k) {
      const double cap = i_.robot.arm.limits.velocity[k] * i_.cfg.velocityScale;
      if (!std::isfinite(v[static_cast<std::size_t>(k)]) ||
          std::abs(v[static_cast<std::size_t>(k)]) > cap * (1 + 1e-9))
        refuse("arm velocities",
               "joint '" + i_.robot.armJointNames[static_cast<std::size_t>(k)] + "'",
               "velocity " + fmt(v[static_cast<std::size_t>(k)], 3) + " rad/s above the cap " +
                   fmt(cap, 3));
    }
    current("arm velocities");
    std_msgs::Float64MultiArray m;
    m.data = v;
    i_.pubArmVel.publish(m);
    std::lock_guard<std::mutex> lk(i_.m);
    ++i_.traffic.velocityCommands;
  }
  void executeTrajectory(const JointTrajectory& t) override {
    const robots::Joints6 q0 = current("arm trajectory");
    i_.sendTrajectory(i_.checkTrajectory(t, q0));
  }
  bool trajectoryActive() const override {
    std::lock_guard<std::mutex> lk(i_.m);
    return i_.trajActive;
  }
  void stop() override {
    i_.armClient->cancelAllGoals();
    std_msgs::Float64MultiArray m;
    m.data.assign(6, 0.0);
    i_.pubArmVel.publish(m);
    std::lock_guard<std::mutex> lk(i_.m);
    i_.trajActive = false;
  }

 private:
  robots::Joints6 current(const std::string& what) const {
    i_.requireReady(what);
    std::lock_guard<std::mutex> lk(i_.m);
    robots::Joints6 q;
    if (!i_.armPositions(q))
      throw Error(ErrorCode::kUnsupported, "ros backend: " + what, i_.cfg.jointStates,
                  "joint states do not name all 6 arm joints (nothing sent)");
    return q;
  }
  RosRobot::Impl& i_;
};

class Gripper final : public GripperInterface {
 public:
  explicit Gripper(RosRobot::Impl& i) : i_(i) {}
  void commandOpening(double opening, double maxForce) override {
    if (!std::isfinite(opening) || !std::isfinite(maxForce) || maxForce <= 0)
      refuse("gripper", "command", "opening must be finite and the force limit positive");
    i_.requireReady("gripper");
    control_msgs::GripperCommandGoal g;
    g.command.position = opening;
    g.command.max_effort = maxForce;
    {
      std::lock_guard<std::mutex> lk(i_.m);
      i_.gripperStalled = i_.gripperReached = false;
      ++i_.traffic.gripperGoals;
      i_.gripActive = true;
      i_.sentGrip = g;
    }
    i_.gripperClient->sendGoal(
        g,
        [this](const actionlib::SimpleClientGoalState&,
               const control_msgs::GripperCommandResultConstPtr& r) {
          std::lock_guard<std::mutex> lk(i_.m);
          i_.gripActive = false;
          if (!r) return;
          i_.gripperStalled = r->stalled;
          i_.gripperReached = r->reached_goal;
        },
        GripperClient::SimpleActiveCallback(),
        [this](const control_msgs::GripperCommandFeedbackConstPtr& f) {
          std::lock_guard<std::mutex> lk(i_.m);
          i_.gripperStalled = f->stalled;
          i_.gripperReached = f->reached_goal;
        });
  }
  double opening() const override {
    std::lock_guard<std::mutex> lk(i_.m);
    double s = 0;
    for (const auto& n : i_.cfg.gripperJoints)
      for (std::size_t k = 0; k < i_.js.name.size() && k < i_.js.position.size(); ++k)
        if (i_.js.name[k] == n) s += i_.js.position[k];
    return s;
  }
  bool holdingObject() const override {
    std::lock_guard<std::mutex> lk(i_.m);
    return i_.gripperStalled && !i_.gripperReached;
  }

 private:
  RosRobot::Impl& i_;
};

class Cutter final : public CutterInterface {
 public:
  explicit Cutter(RosRobot::Impl& i) : i_(i) {}
  void close() override { send(true); }
  void open() override { send(false); }
  bool closed() const override {
    std::lock_guard<std::mutex> lk(i_.m);
    return i_.cutterClosed;
  }
  int cutCount() const override {
    std::lock_guard<std::mutex> lk(i_.m);
    return i_.cutCount;
  }

 private:
  void send(bool close) {
    i_.requireReady("cutter");
    std_msgs::Bool b;
    b.data = close;
    i_.pubCutter.publish(b);
    std::lock_guard<std::mutex> lk(i_.m);
    ++i_.traffic.cutterCommands;
  }
  RosRobot::Impl& i_;
};

class Camera final : public CameraInterface {
 public:
  explicit Camera(RosRobot::Impl& i) : i_(i) {}
  CameraIntrinsics colorIntrinsics() const override { return info(true); }
  CameraIntrinsics depthIntrinsics() const override { return info(false); }
  RgbdImage capture() override {
    i_.holdWhileDriverLost("camera capture");
    if (!i_.masterOk)
      throw Error(ErrorCode::kUnsupported, "ros backend: camera", "ROS master " + i_.masterUri,
                  "unreachable: cannot subscribe to the camera");
    const double after = i_.rosNow();
    i_.subscribeCamera();
    sensor_msgs::ImageConstPtr c, d;
    sensor_msgs::CameraInfoConstPtr ci, di;
    {
      std::unique_lock<std::mutex> lk(i_.m);
      const bool ok = i_.cv.wait_for(lk, std::chrono::duration<double>(i_.cfg.cameraTimeout),
                                     [&] { return i_.findSet(after, c, d, ci, di); });
      lk.unlock();
      i_.subColor.shutdown();
      i_.subDepth.shutdown();
      i_.subColorInfo.shutdown();
      i_.subDepthInfo.shutdown();
      lk.lock();
      if (!ok)
        throw Error(ErrorCode::kUnsupported, "ros backend: camera",
                    i_.cfg.colorImage + " + " + i_.cfg.depthImage,
                    "no time-synchronized colour/depth/camera_info set newer than the request "
                    "within " +
                        fmt(i_.cfg.cameraTimeout, 1) + " s");
    }
    RgbdImage img;
    img.stamp = c->header.stamp.toSec();
    img.colorFrame = c->header.frame_id;
    img.depthFrame = d->header.frame_id;
    img.colorIntrinsics = msg::intrinsicsFromRos(*ci);
    img.depthIntrinsics = msg::intrinsicsFromRos(*di);
    if (static_cast<int>(c->width) != img.colorIntrinsics.width ||
        static_cast<int>(d->width) != img.depthIntrinsics.width ||
        static_cast<int>(c->height) != img.colorIntrinsics.height ||
        static_cast<int>(d->height) != img.depthIntrinsics.height)
      throw Error(ErrorCode::kInvalidArgument, "ros backend: camera", "camera_info",
                  "image size differs from its camera_info");
    img.color = msg::rgbFromRos(*c);
    img.depth = msg::depthFromRos(*d);
    // Where the image was taken: odometry (odom taken as map: no localization here) x arm FK.
    std::lock_guard<std::mutex> lk(i_.m);
    robots::Joints6 q;
    if (i_.odomWall >= 0 && i_.armPositions(q)) {
      const Odometry o = msg::fromRos(i_.odom);
      const Pose X_Map_Base = Pose(Eigen::Translation3d(o.pose.x, o.pose.y, 0.0)) *
                              Eigen::AngleAxisd(o.pose.yaw, Vec3::UnitZ());
      const Pose X_Map_Tool0 = X_Map_Base * i_.robot.X_Base_ArmBase * i_.kin.forward(q);
      img.X_Map_ColorOptical = X_Map_Tool0 * i_.robot.X_Tool0_CameraColor;
      img.X_Map_DepthOptical = X_Map_Tool0 * i_.robot.X_Tool0_CameraDepth;
    }
    ++i_.traffic.images;
    return img;
  }

 private:
  CameraIntrinsics info(bool color) const {
    std::lock_guard<std::mutex> lk(i_.m);
    const auto& q = color ? i_.colorInfos : i_.depthInfos;
    if (!q.empty()) return msg::intrinsicsFromRos(*q.back());
    const auto& p = color ? i_.robot.camera.color : i_.robot.camera.depth;
    return CameraIntrinsics{p.width, p.height, p.fx, p.fy, p.cx, p.cy};
  }
  RosRobot::Impl& i_;
};

class Laser final : public LaserInterface {
 public:
  explicit Laser(RosRobot::Impl& i) : i_(i) {}
  LaserScan scan() override {
    i_.holdWhileDriverLost("laser scan");
    std::unique_lock<std::mutex> lk(i_.m);
    if (!i_.cv.wait_for(lk, std::chrono::duration<double>(i_.cfg.connectTimeout),
                        [&] { return static_cast<bool>(i_.scan); }))
      throw Error(ErrorCode::kUnsupported, "ros backend: laser", i_.cfg.scan,
                  "no scan received within " + fmt(i_.cfg.connectTimeout, 1) + " s");
    return msg::fromRos(*i_.scan);
  }

 private:
  RosRobot::Impl& i_;
};

class Battery final : public BatteryInterface {
 public:
  explicit Battery(RosRobot::Impl& i) : i_(i) {}
  BatteryState battery() const override {
    std::lock_guard<std::mutex> lk(i_.m);
    return i_.battery ? msg::fromRos(*i_.battery) : BatteryState{};
  }

 private:
  RosRobot::Impl& i_;
};

}  // namespace

struct RosParts {
  Clock clock;
  Base base;
  Arm arm;
  Gripper gripper;
  Cutter cutter;
  Camera camera;
  Laser laser;
  Battery battery;
  explicit RosParts(RosRobot::Impl& i)
      : clock(i), base(i), arm(i), gripper(i), cutter(i), camera(i), laser(i), battery(i) {}
};

namespace {
// One node per process (ROS 1): parts live beside the Impl of the only RosRobot.
std::unique_ptr<RosParts>& partsOf() {
  static std::unique_ptr<RosParts> p;
  return p;
}
}  // namespace

// =================================================================== RosRobot
RosRobot::RosRobot(const robots::RobotDescription& robot, const RosConfig& config)
    : impl_(std::make_unique<Impl>(robot, config)) {
  Impl& i = *impl_;
  if (partsOf())
    throw Error(ErrorCode::kUnsupported, "ros backend", "RosRobot",
                "one RosRobot per process (ROS 1 allows one node per process)");
  if (!ros::isInitialized()) {
    ros::M_string remap;
    if (!config.masterUri.empty()) remap["__master"] = config.masterUri;
    ros::init(remap, config.nodeName,
              ros::init_options::NoSigintHandler | ros::init_options::NoRosout);
  }
  i.masterUri = ros::master::getURI();
  ros::master::setRetryTimeout(ros::WallDuration(0.5));
  const double deadline = wallNow() + config.connectTimeout;
  while (!ros::master::check()) {
    if (wallNow() > deadline)
      throw Error(ErrorCode::kUnsupported, "ros backend", "ROS master " + i.masterUri,
                  "unreachable within " + fmt(config.connectTimeout, 1) +
                      " s (is roscore running? ROS_MASTER_URI?)");
    ros::WallDuration(0.1).sleep();
  }
  i.nh = std::make_unique<ros::NodeHandle>();
  ros::NodeHandle& nh = *i.nh;
  const auto hints = ros::TransportHints().tcpNoDelay();
  i.subJs = nh.subscribe<sensor_msgs::JointState>(
      config.jointStates, 10,
      [&i](const sensor_msgs::JointStateConstPtr& m) {
        std::lock_guard<std::mutex> lk(i.m);
        i.js = *m;
        i.jsWall = wallNow();
        ++i.traffic.jointStates;
      },
      ros::VoidConstPtr(), hints);
  i.subOdom = nh.subscribe<nav_msgs::Odometry>(
      config.odom, 10,
      [&i](const nav_msgs::OdometryConstPtr& m) {
        std::lock_guard<std::mutex> lk(i.m);
        i.onOdometry(*m, wallNow());
      },
      ros::VoidConstPtr(), hints);
  i.subWheels = nh.subscribe<sensor_msgs::JointState>(
      config.wheelStates, 10,
      [&i](const sensor_msgs::JointStateConstPtr& m) {
        std::lock_guard<std::mutex> lk(i.m);
        i.wheels = *m;
      },
      ros::VoidConstPtr(), hints);
  i.subCutClosed =
      nh.subscribe<std_msgs::Bool>(config.cutterState, 10, [&i](const std_msgs::BoolConstPtr& m) {
        std::lock_guard<std::mutex> lk(i.m);
        i.cutterClosed = m->data;
      });
  i.subCutCount =
      nh.subscribe<std_msgs::Int32>(config.cutterCount, 10, [&i](const std_msgs::Int32ConstPtr& m) {
        std::lock_guard<std::mutex> lk(i.m);
        i.cutCount = m->data;
      });
  auto image = [&i](std::deque<sensor_msgs::ImageConstPtr>& q) {
    return [&i, &q](const sensor_msgs::ImageConstPtr& m) {
      std::lock_guard<std::mutex> lk(i.m);
      i.keep(q, m);
      i.cv.notify_all();
    };
  };
  auto info = [&i](std::deque<sensor_msgs::CameraInfoConstPtr>& q) {
    return [&i, &q](const sensor_msgs::CameraInfoConstPtr& m) {
      std::lock_guard<std::mutex> lk(i.m);
      i.keep(q, m);
      i.cv.notify_all();
    };
  };
  // The camera streams are subscribed while a capture waits (an idle camera costs nothing).
  i.subscribeCamera = [&i, image, info] {
    ros::NodeHandle& n = *i.nh;
    i.subColor = n.subscribe<sensor_msgs::Image>(i.cfg.colorImage, 2, image(i.colors));
    i.subDepth = n.subscribe<sensor_msgs::Image>(i.cfg.depthImage, 2, image(i.depths));
    i.subColorInfo = n.subscribe<sensor_msgs::CameraInfo>(i.cfg.colorInfo, 4, info(i.colorInfos));
    i.subDepthInfo = n.subscribe<sensor_msgs::CameraInfo>(i.cfg.depthInfo, 4, info(i.depthInfos));
  };
  i.subScan = nh.subscribe<sensor_msgs::LaserScan>(config.scan, 2,
                                                   [&i](const sensor_msgs::LaserScanConstPtr& m) {
                                                     std::lock_guard<std::mutex> lk(i.m);
                                                     i.scan = m;
                                                     ++i.traffic.scans;
                                                     i.cv.notify_all();
                                                   });
  i.subBattery = nh.subscribe<sensor_msgs::BatteryState>(
      config.battery, 2, [&i](const sensor_msgs::BatteryStateConstPtr& m) {
        std::lock_guard<std::mutex> lk(i.m);
        i.battery = m;
        ++i.traffic.batteries;
      });
  i.pubCmdVel = nh.advertise<geometry_msgs::Twist>(config.cmdVel, 10);
  i.pubCutter = nh.advertise<std_msgs::Bool>(config.cutterCommand, 10);
  i.pubArmVel = nh.advertise<std_msgs::Float64MultiArray>(config.armVelocityCommand, 10);
  i.pubEstop = nh.advertise<std_msgs::Bool>(config.emergencyStop, 1, /*latch=*/true);
  i.armClient = std::make_unique<ArmClient>(nh, config.armAction, false);
  i.gripperClient = std::make_unique<GripperClient>(nh, config.gripperAction, false);
  i.spinner = std::make_unique<ros::AsyncSpinner>(2);
  i.spinner->start();
  i.baseThread = std::thread([&i] { i.baseLoop(); });
  i.healthThread = std::thread([&i] { i.healthLoop(); });
  partsOf() = std::make_unique<RosParts>(i);
  log::info("ros backend: connected to " + i.masterUri);
}

RosRobot::~RosRobot() {
  Impl& i = *impl_;
  try {
    std::lock_guard<std::mutex> lk(i.m);
    i.baseActive = false;
  } catch (...) {
  }
  if (i.nh) {
    for (int k = 0; k < 3; ++k)
      i.pubCmdVel.publish(msg::toRos(Twist2D{}));
  }
  i.quit = true;
  if (i.baseThread.joinable()) i.baseThread.join();
  if (i.healthThread.joinable()) i.healthThread.join();
  partsOf().reset();
  if (i.spinner) i.spinner->stop();
  i.armClient.reset();
  i.gripperClient.reset();
  i.nh.reset();
  ros::shutdown();
}

RobotClock& RosRobot::clock() {
  return partsOf()->clock;
}
BaseInterface& RosRobot::base() {
  return partsOf()->base;
}
ArmInterface& RosRobot::arm() {
  return partsOf()->arm;
}
GripperInterface& RosRobot::gripper() {
  return partsOf()->gripper;
}
CutterInterface& RosRobot::cutter() {
  return partsOf()->cutter;
}
CameraInterface& RosRobot::camera() {
  return partsOf()->camera;
}
LaserInterface& RosRobot::laser() {
  return partsOf()->laser;
}
BatteryInterface& RosRobot::battery() {
  return partsOf()->battery;
}

void RosRobot::waitForState(double timeout) {
  Impl& i = *impl_;
  const double deadline = wallNow() + timeout;
  std::string missing;
  while (true) {
    missing.clear();
    {
      std::lock_guard<std::mutex> lk(i.m);
      if (i.jsWall < 0) missing += " joint states (" + i.cfg.jointStates + ")";
      if (i.odomWall < 0) missing += " odometry (" + i.cfg.odom + ")";
      if (!i.battery) missing += " battery (" + i.cfg.battery + ")";
    }
    if (!i.armClient->isServerConnected()) missing += " arm action (" + i.cfg.armAction + ")";
    if (!i.gripperClient->isServerConnected())
      missing += " gripper action (" + i.cfg.gripperAction + ")";
    if (!i.masterOk) missing += " master (" + i.masterUri + ")";
    if (ros::Time::isSimTime() && ros::Time::now().isZero())
      missing += " clock (/use_sim_time is set: nothing on /clock)";
    if (missing.empty()) return;
    if (wallNow() > deadline) break;
    ros::WallDuration(0.02).sleep();
  }
  throw Error(ErrorCode::kUnsupported, "ros backend", "waiting for the robot",
              "after " + fmt(timeout, 1) + " s still missing:" + missing);
}

RosHealth RosRobot::health() const {
  std::lock_guard<std::mutex> lk(impl_->m);
  RosHealth h;
  h.reason = impl_->unhealthyReason(wallNow());
  h.ok = h.reason.empty();
  return h;
}

void RosRobot::emergencyStop() {
  Impl& i = *impl_;
  {
    std::lock_guard<std::mutex> lk(i.m);
    i.estop = true;
    i.baseActive = false;
    i.held = Twist2D{};
    i.trajActive = false;
  }
  std_msgs::Bool b;
  b.data = true;
  i.pubEstop.publish(b);
  i.armClient->cancelAllGoals();
  i.gripperClient->cancelAllGoals();
  for (int k = 0; k < 3; ++k)
    i.publishTwist(Twist2D{});
  log::warn("ros backend: EMERGENCY STOP");
}

void RosRobot::releaseEmergencyStop() {
  std_msgs::Bool b;
  b.data = false;
  impl_->pubEstop.publish(b);
  std::lock_guard<std::mutex> lk(impl_->m);
  impl_->estop = false;
}

bool RosRobot::emergencyStopped() const {
  std::lock_guard<std::mutex> lk(impl_->m);
  return impl_->estop;
}

std::string RosRobot::lastTrajectoryResult() const {
  std::lock_guard<std::mutex> lk(impl_->m);
  return impl_->lastResult;
}

RosTraffic RosRobot::traffic() const {
  std::lock_guard<std::mutex> lk(impl_->m);
  return impl_->traffic;
}

const RosConfig& RosRobot::config() const {
  return impl_->cfg;
}

}  // namespace fiore::hardware
