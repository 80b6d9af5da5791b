#include "hardware/ros_emulator/emulator.hpp"

#include <actionlib/server/action_server.h>
#include <ros/ros.h>
#include <rosgraph_msgs/Clock.h>
#include <std_msgs/Bool.h>
#include <std_msgs/Float64MultiArray.h>
#include <std_msgs/Int32.h>
#include <tf2_msgs/TFMessage.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <thread>

#include "core/error.hpp"
#include "core/log.hpp"
#include "hardware/ros/msg_convert.hpp"
#include "twin/twin.hpp"
#include "twin/twin_robot.hpp"

namespace fiore::hardware {

namespace {

using ArmServer = actionlib::ActionServer<control_msgs::FollowJointTrajectoryAction>;
using GripperServer = actionlib::ActionServer<control_msgs::GripperCommandAction>;
using FJTResult = control_msgs::FollowJointTrajectoryResult;

double wallNow() {
  return ros::WallTime::now().toSec();
}

std::string fmt(double v, int prec = 3) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(prec);
  s << v;
  return s.str();
}

struct Periodic {
  double period = 0, next = 0;
  explicit Periodic(double rate) : period(rate > 0 ? 1.0 / rate : 1e9) {}
  bool due(double now) {
    if (now < next) return false;
    next = std::max(next + period, now - period);  // no bursts after a stall
    if (next <= now) next = now + period;
    return true;
  }
};

class Emulator {
 public:
  Emulator(twin::Twin& twin, const EmulatorOptions& o)
      : twin_(twin), o_(o), robotIf_(twin, cameraOptions(twin)) {
    const auto& lim = twin.robot().arm.limits;
    lower_ = lim.lower;
    upper_ = lim.upper;
    vmax_ = lim.velocity;
    names_ = twin.robot().armJointNames;
  }

  EmulatorStats run(const std::atomic<bool>& stop) {
    const RosConfig& n = o_.names;
    ros::NodeHandle nh;
    const auto hints = ros::TransportHints().tcpNoDelay();
    pubJs_ = nh.advertise<sensor_msgs::JointState>(n.jointStates, 10);
    pubOdom_ = nh.advertise<nav_msgs::Odometry>(n.odom, 10);
    pubTf_ = nh.advertise<tf2_msgs::TFMessage>(n.tf, 10);
    pubWheels_ = nh.advertise<sensor_msgs::JointState>(n.wheelStates, 10);
    pubScan_ = nh.advertise<sensor_msgs::LaserScan>(n.scan, 2);
    pubBattery_ = nh.advertise<sensor_msgs::BatteryState>(n.battery, 2);
    pubCutClosed_ = nh.advertise<std_msgs::Bool>(n.cutterState, 2);
    pubCutCount_ = nh.advertise<std_msgs::Int32>(n.cutterCount, 2);
    pubColor_ = nh.advertise<sensor_msgs::Image>(n.colorImage, 2);
    pubDepth_ = nh.advertise<sensor_msgs::Image>(n.depthImage, 2);
    pubColorInfo_ = nh.advertise<sensor_msgs::CameraInfo>(n.colorInfo, 2);
    pubDepthInfo_ = nh.advertise<sensor_msgs::CameraInfo>(n.depthInfo, 2);
    if (o_.simTime) {
      pubClock_ = nh.advertise<rosgraph_msgs::Clock>(o_.clockTopic, 10);
      ros::param::set("/use_sim_time", true);  // nodes started from now on follow /clock
      publishClock();
    }
    auto subVel = nh.subscribe<geometry_msgs::Twist>(
        n.cmdVel, 10, [this](const geometry_msgs::TwistConstPtr& m) { onCmdVel(*m); },
        ros::VoidConstPtr(), hints);
    auto subCut =
        nh.subscribe<std_msgs::Bool>(n.cutterCommand, 10, [this](const std_msgs::BoolConstPtr& m) {
          if (!estop_) twin_.commandCutter(m->data);
        });
    auto subArmVel = nh.subscribe<std_msgs::Float64MultiArray>(
        n.armVelocityCommand, 10,
        [this](const std_msgs::Float64MultiArrayConstPtr& m) { onArmVelocity(*m); });
    auto subEstop = nh.subscribe<std_msgs::Bool>(
        n.emergencyStop, 2, [this](const std_msgs::BoolConstPtr& m) { onEstop(m->data); });
    ArmServer arm(nh, n.armAction, false);
    arm.registerGoalCallback([this](ArmServer::GoalHandle gh) { onArmGoal(gh); });
    arm.registerCancelCallback([this](ArmServer::GoalHandle gh) { onArmCancel(gh); });
    arm.start();
    GripperServer grip(nh, n.gripperAction, false);
    grip.registerGoalCallback([this](GripperServer::GoalHandle gh) { onGripperGoal(gh); });
    grip.registerCancelCallback([this](GripperServer::GoalHandle gh) {
      if (gripGoal_ && gh == *gripGoal_) {
        gh.setCanceled();
        gripGoal_.reset();
      }
    });
    grip.start();
    log::info("ros emulator: serving " + n.armAction + ", " + n.gripperAction + ", " + n.cmdVel +
              " on " + ros::master::getURI() +
              (o_.simTime ? " (sim time on " + o_.clockTopic + " from " + fmt(simNow()) + " s, " +
                                (o_.realTimeFactor > 0 ? "x" + fmt(o_.realTimeFactor, 2)
                                                       : std::string("as fast as it steps")) +
                                ")"
                          : std::string(" (wall time)")));

    Periodic jsTick(o_.jointStateRate), odomTick(o_.odomRate), scanTick(o_.scanRate),
        batTick(o_.batteryRate), camTick(o_.cameraRate);
    const double dt = twin_.options().timeStep;
    double w0 = wallNow();
    double t0 = twin_.time();
    const double wStart = w0;
    const double wEnd = o_.duration > 0 ? w0 + o_.duration : 1e300;
    const bool flatOut = o_.simTime && o_.realTimeFactor <= 0;
    double nextState = 0;
    while (!stop && ros::ok() && wallNow() < wEnd) {
      ros::spinOnce();
      int steps = 0;
      if (flatOut) {  // as fast as it steps: a few steps between two spins (callbacks)
        for (; steps < 3; ++steps) {
          twin_.step();
          ++stats_.steps;
        }
      } else {
        const double target = t0 + (wallNow() - w0) * o_.realTimeFactor;
        while (twin_.time() + 0.5 * dt < target && steps < 48) {
          twin_.step();
          ++stats_.steps;
          ++steps;
        }
        if (target - twin_.time() > 0.25) {  // fell behind (rendering, a loaded machine)
          w0 = wallNow();
          t0 = twin_.time();
        }
      }
      if (o_.simTime && steps > 0) publishClock();
      const double w = tickNow();
      watchdog(w);
      checkArmGoal();
      if (jsTick.due(w)) publishJoints();
      if (odomTick.due(w)) publishOdom();
      if (scanTick.due(w) && pubScan_.getNumSubscribers() > 0)
        pubScan_.publish(msg::toRos(stamped(twin_.laserScan())));
      if (batTick.due(w)) pubBattery_.publish(msg::toRos(stamped(twin_.battery())));
      if (camTick.due(w) && (pubColor_.getNumSubscribers() + pubDepth_.getNumSubscribers()) > 0)
        publishCamera();
      if (!o_.statePath.empty() && twin_.time() >= nextState) {
        writeState();
        nextState = twin_.time() + o_.statePeriod;
      }
      if (!flatOut) std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
    twin_.commandTwist(robots::BaseTwist{});
    if (!o_.statePath.empty()) writeState();
    stats_.wallSeconds = wallNow() - wStart;
    return stats_;
  }

 private:
  static twin::CameraOptions cameraOptions(const twin::Twin& t) {
    twin::CameraOptions c;
    c.instanceIds = false;  // evaluation only
    c.seed = t.options().seed + 7;
    return c;
  }

  template <class T>
  T stamped(T m) {
    m.stamp = stampNow().toSec();
    return m;
  }

  // ------------------------------------------------------------ time
  double simNow() const { return o_.clockOffset + twin_.time(); }
  // Message stamps: twin time on /clock in sim-time mode, else the wall clock.
  ros::Time stampNow() const { return o_.simTime ? ros::Time(simNow()) : ros::Time::now(); }
  // Rates and the cmd_vel watchdog run on this clock.
  double tickNow() const { return o_.simTime ? simNow() : wallNow(); }
  void publishClock() {
    rosgraph_msgs::Clock c;
    c.clock = ros::Time(simNow());
    pubClock_.publish(c);
    ++stats_.clockMessages;
  }
  void writeState() {
    EmulatorState st;
    // A restart resumes the clock one state period later: never behind a /clock already sent.
    st.time = simNow() + o_.statePeriod + 0.05;
    st.base = twin_.basePose();
    const robots::Joints6 q = twin_.armPositions();
    for (int i = 0; i < 6; ++i)
      st.arm[static_cast<std::size_t>(i)] = q[i];
    st.gripperOpening = twin_.gripperOpening();
    st.stateOfCharge = twin_.battery().stateOfCharge;
    st.cutCount = cutCount();
    for (const auto& f : twin_.flowers()) {
      if (f.status == twin::FlowerStatus::kInBox)
        st.inBox.push_back(f.id);
      else if (f.status != twin::FlowerStatus::kAttached)
        st.released.push_back(f.id);
    }
    const nlohmann::json j{{"time", st.time},
                           {"base", {st.base.x, st.base.y, st.base.yaw}},
                           {"arm", st.arm},
                           {"gripper_opening", st.gripperOpening},
                           {"state_of_charge", st.stateOfCharge},
                           {"cut_count", st.cutCount},
                           {"in_box", st.inBox},
                           {"released", st.released}};
    const std::string tmp = o_.statePath + ".tmp";
    {
      std::ofstream f(tmp, std::ios::trunc);
      f << j.dump() << "\n";
      if (!f) {
        log::warn("ros emulator: cannot write the state file " + tmp);
        return;
      }
    }
    std::error_code ec;
    std::filesystem::rename(tmp, o_.statePath, ec);  // atomic: a kill never leaves half a file
    if (ec) log::warn("ros emulator: cannot rename " + tmp + ": " + ec.message());
    ++stats_.stateWrites;
  }
  int cutCount() const {
    const auto& ev = twin_.cutEvents();
    return o_.cutCountOffset +
           static_cast<int>(std::count_if(ev.begin(), ev.end(),
                                          [](const twin::CutEvent& c) { return c.success; }));
  }

  // ------------------------------------------------------------ base
  void onCmdVel(const geometry_msgs::Twist& m) {
    ++stats_.cmdVel;
    lastCmdVel_ = tickNow();
    if (estop_) return;
    const Twist2D t = msg::fromRos(m);
    if (!std::isfinite(t.vx) || !std::isfinite(t.vy) || !std::isfinite(t.wz)) return;
    twin_.commandTwist(robots::BaseTwist{t.vx, t.vy, t.wz});
    baseMoving_ = t.vx != 0 || t.vy != 0 || t.wz != 0;
  }
  void watchdog(double w) {
    if (baseMoving_ && w - lastCmdVel_ > o_.cmdVelTimeout) {
      twin_.commandTwist(robots::BaseTwist{});
      baseMoving_ = false;
      ++stats_.watchdogStops;
      log::warn("ros emulator: no " + o_.names.cmdVel + " for " + fmt(w - lastCmdVel_, 2) +
                " s: base stopped (watchdog)");
    }
  }
  void onEstop(bool on) {
    if (on && !estop_) {
      log::warn("ros emulator: emergency stop");
      twin_.commandTwist(robots::BaseTwist{});
      baseMoving_ = false;
      twin_.stopArm();
      if (armGoal_) {
        FJTResult r;
        r.error_code = FJTResult::INVALID_GOAL;
        r.error_string = "emergency stop";
        armGoal_->gh.setAborted(r, r.error_string);
        armGoal_.reset();
        ++stats_.goalsAborted;
      }
    }
    estop_ = on;
  }

  // ------------------------------------------------------------ arm
  struct ArmGoal {
    ArmServer::GoalHandle gh;
    JointTrajectory traj;  // canonical joint order
    double start = 0, end = 0, timeTol = 0;
    robots::Joints6 tol;  // < 0: unchecked
  };

  void reject(ArmServer::GoalHandle& gh, int code, const std::string& why) {
    FJTResult r;
    r.error_code = code;
    r.error_string = why;
    gh.setRejected(r, why);
    ++stats_.goalsRejected;
    log::warn("ros emulator: rejected arm goal: " + why);
  }

  void onArmGoal(ArmServer::GoalHandle gh) {
    const auto goal = gh.getGoal();
    const auto& tr = goal->trajectory;
    if (estop_) return reject(gh, FJTResult::INVALID_GOAL, "emergency stop engaged");
    std::array<int, 6> perm{};
    perm.fill(-1);
    if (tr.joint_names.size() != 6)
      return reject(gh, FJTResult::INVALID_JOINTS,
                    "expected 6 joints, got " + std::to_string(tr.joint_names.size()));
    for (std::size_t k = 0; k < tr.joint_names.size(); ++k) {
      const auto it = std::find(names_.begin(), names_.end(), tr.joint_names[k]);
      if (it == names_.end())
        return reject(gh, FJTResult::INVALID_JOINTS, "unknown joint '" + tr.joint_names[k] + "'");
      const auto i = static_cast<std::size_t>(it - names_.begin());
      if (perm[i] >= 0)
        return reject(gh, FJTResult::INVALID_JOINTS, "joint '" + tr.joint_names[k] + "' twice");
      perm[i] = static_cast<int>(k);
    }
    if (tr.points.empty()) return reject(gh, FJTResult::INVALID_GOAL, "no points");
    JointTrajectory t;
    t.jointNames.assign(names_.begin(), names_.end());
    robots::Joints6 prev = twin_.armPositions();
    double prevT = 0;
    for (std::size_t p = 0; p < tr.points.size(); ++p) {
      const auto& pt = tr.points[p];
      const std::string el = "point " + std::to_string(p);
      if (pt.positions.size() != 6)
        return reject(gh, FJTResult::INVALID_GOAL, el + ": needs 6 positions");
      const double tp = pt.time_from_start.toSec();
      if (!std::isfinite(tp) || tp < 0 || (p > 0 && tp <= prevT))
        return reject(gh, FJTResult::INVALID_GOAL, el + ": time_from_start not increasing");
      if (!pt.velocities.empty() && pt.velocities.size() != 6)
        return reject(gh, FJTResult::INVALID_GOAL, el + ": velocities must be empty or 6");
      JointTrajectoryPoint q;
      q.timeFromStart = tp;
      q.positions.resize(6);
      if (!pt.velocities.empty()) q.velocities.resize(6);
      for (int i = 0; i < 6; ++i) {
        const auto k = static_cast<std::size_t>(perm[static_cast<std::size_t>(i)]);
        const double v = pt.positions[k];
        const std::string jn = names_[static_cast<std::size_t>(i)];
        if (!std::isfinite(v) || v < lower_[i] - 1e-6 || v > upper_[i] + 1e-6)
          return reject(gh, FJTResult::INVALID_GOAL,
                        el + ": joint '" + jn + "' position " + fmt(v) + " outside the limits [" +
                            fmt(lower_[i]) + ", " + fmt(upper_[i]) + "]");
        if (!pt.velocities.empty()) {
          const double vd = pt.velocities[k];
          if (!std::isfinite(vd) || std::abs(vd) > vmax_[i] * (1 + 1e-6))
            return reject(gh, FJTResult::INVALID_GOAL,
                          el + ": joint '" + jn + "' velocity " + fmt(vd) + " above the limit " +
                              fmt(vmax_[i]));
          q.velocities[static_cast<std::size_t>(i)] = vd;
        }
        const double segT = tp - prevT;
        const double dq = std::abs(v - prev[i]);
        if (segT > 0 && dq / segT > vmax_[i] * 1.01)
          return reject(gh, FJTResult::INVALID_GOAL,
                        el + ": joint '" + jn + "' needs " + fmt(dq / segT) +
                            " rad/s, above the limit " + fmt(vmax_[i]));
        q.positions[static_cast<std::size_t>(i)] = v;
        prev[i] = v;
      }
      prevT = tp;
      t.points.push_back(std::move(q));
    }
    ArmGoal g;
    g.tol.setConstant(o_.defaultGoalTolerance);
    for (const auto& jt : goal->goal_tolerance) {
      const auto it = std::find(names_.begin(), names_.end(), jt.name);
      if (it == names_.end()) continue;
      const auto i = static_cast<int>(it - names_.begin());
      if (jt.position > 0)
        g.tol[i] = jt.position;
      else if (jt.position < 0)
        g.tol[i] = -1;
    }
    g.timeTol = std::max(0.0, goal->goal_time_tolerance.toSec());
    try {
      twin_.executeTrajectory(t);
    } catch (const Error& e) {
      return reject(gh, FJTResult::INVALID_GOAL, e.what());
    }
    if (armGoal_) {  // preempted by the new goal
      armGoal_->gh.setCanceled(FJTResult(), "preempted by a new goal");
      armGoal_.reset();
    }
    gh.setAccepted();
    ++stats_.goalsAccepted;
    g.gh = gh;
    g.traj = std::move(t);
    g.start = twin_.time();
    g.end = g.start + g.traj.points.back().timeFromStart;
    armGoal_ = std::move(g);
  }

  void onArmCancel(ArmServer::GoalHandle gh) {
    if (armGoal_ && gh == armGoal_->gh) {
      twin_.stopArm();
      armGoal_->gh.setCanceled(FJTResult(), "canceled");
      armGoal_.reset();
    }
  }

  void onArmVelocity(const std_msgs::Float64MultiArray& m) {
    if (estop_ || m.data.size() != 6) return;
    robots::Joints6 qd;
    for (int i = 0; i < 6; ++i)
      qd[i] = std::clamp(m.data[static_cast<std::size_t>(i)], -vmax_[i], vmax_[i]);
    if (armGoal_) {
      armGoal_->gh.setAborted(FJTResult(), "preempted by a velocity command");
      armGoal_.reset();
    }
    twin_.commandArmVelocities(qd);
  }

  // Linear interpolation of the goal at twin time t (feedback "desired").
  robots::Joints6 desiredAt(const ArmGoal& g, double t, const robots::Joints6& q0) const {
    const double s = t - g.start;
    const auto& pts = g.traj.points;
    robots::Joints6 a = q0;
    double ta = 0;
    for (const auto& p : pts) {
      robots::Joints6 b;
      for (int i = 0; i < 6; ++i)
        b[i] = p.positions[static_cast<std::size_t>(i)];
      if (s <= p.timeFromStart) {
        const double u = p.timeFromStart > ta ? (s - ta) / (p.timeFromStart - ta) : 1.0;
        return a + std::clamp(u, 0.0, 1.0) * (b - a);
      }
      a = b;
      ta = p.timeFromStart;
    }
    return a;
  }

  void checkArmGoal() {
    if (!armGoal_) return;
    const double t = twin_.time();
    if (t < armGoal_->end) return;
    const robots::Joints6 q = twin_.armPositions();
    const auto& last = armGoal_->traj.points.back().positions;
    std::string worst;
    for (int i = 0; i < 6; ++i) {
      const double e = std::abs(q[i] - last[static_cast<std::size_t>(i)]);
      if (armGoal_->tol[i] >= 0 && e > armGoal_->tol[i])
        worst = "joint '" + names_[static_cast<std::size_t>(i)] + "' " + fmt(e) +
                " rad from the goal (tolerance " + fmt(armGoal_->tol[i]) + ")";
    }
    if (worst.empty()) {
      FJTResult r;
      r.error_code = FJTResult::SUCCESSFUL;
      armGoal_->gh.setSucceeded(r);
      ++stats_.goalsSucceeded;
      armGoal_.reset();
    } else if (t > armGoal_->end + armGoal_->timeTol) {
      FJTResult r;
      r.error_code = FJTResult::GOAL_TOLERANCE_VIOLATED;
      r.error_string = worst;
      armGoal_->gh.setAborted(r, worst);
      ++stats_.goalsAborted;
      armGoal_.reset();
    }
  }

  // ------------------------------------------------------------ gripper
  void onGripperGoal(GripperServer::GoalHandle gh) {
    const auto goal = gh.getGoal();
    if (estop_ || !std::isfinite(goal->command.position)) {
      control_msgs::GripperCommandResult r;
      gh.setRejected(r, estop_ ? "emergency stop engaged" : "non-finite position");
      return;
    }
    if (gripGoal_) gripGoal_->setCanceled(control_msgs::GripperCommandResult(), "preempted");
    const double effort = goal->command.max_effort > 0 ? goal->command.max_effort : 20.0;
    twin_.commandGripper(goal->command.position, effort);
    gh.setAccepted();
    gripGoal_ = gh;
    gripTarget_ = goal->command.position;
    gripStart_ = twin_.time();
    gripLast_ = twin_.gripperOpening();
    gripStill_ = twin_.time();
  }

  void updateGripper() {
    if (!gripGoal_) return;
    const double t = twin_.time();
    const double open = twin_.gripperOpening();
    if (std::abs(open - gripLast_) > 2e-4) {
      gripLast_ = open;
      gripStill_ = t;
    }
    control_msgs::GripperCommandFeedback f;
    f.position = open;
    f.stalled = twin_.gripperHolding();
    f.reached_goal = std::abs(open - gripTarget_) < 2e-3;
    gripGoal_->publishFeedback(f);
    const bool settled = t - gripStill_ > 0.3 && t - gripStart_ > 0.3;
    if (f.reached_goal || f.stalled || settled || t - gripStart_ > 5.0) {
      control_msgs::GripperCommandResult r;
      r.position = f.position;
      r.stalled = f.stalled;
      r.reached_goal = f.reached_goal || (settled && !f.stalled);  // clamped to the stroke
      gripGoal_->setSucceeded(r);
      gripGoal_.reset();
    }
  }

  // ------------------------------------------------------------ publishing
  void publishJoints() {
    const ros::Time now = stampNow();
    sensor_msgs::JointState js = msg::toRos(twin_.jointState());
    js.header.stamp = now;
    pubJs_.publish(js);
    std_msgs::Bool closed;
    closed.data = twin_.bladeClosed();
    pubCutClosed_.publish(closed);
    std_msgs::Int32 count;
    count.data = cutCount();
    pubCutCount_.publish(count);
    if (armGoal_) {
      control_msgs::FollowJointTrajectoryFeedback f;
      f.header.stamp = now;
      f.joint_names.assign(names_.begin(), names_.end());
      const robots::Joints6 q = twin_.armPositions();
      const robots::Joints6 qd = twin_.armVelocities();
      const robots::Joints6 d = desiredAt(*armGoal_, twin_.time(), q);
      for (int i = 0; i < 6; ++i) {
        f.actual.positions.push_back(q[i]);
        f.actual.velocities.push_back(qd[i]);
        f.desired.positions.push_back(d[i]);
        f.error.positions.push_back(d[i] - q[i]);
      }
      f.actual.time_from_start = f.desired.time_from_start = f.error.time_from_start =
          ros::Duration(std::max(0.0, twin_.time() - armGoal_->start));
      armGoal_->gh.publishFeedback(f);
    }
    updateGripper();
  }

  void publishOdom() {
    const ros::Time now = stampNow();
    Odometry o = twin_.odometry();
    o.frame = o_.names.odomFrame;
    o.childFrame = o_.names.baseFrame;
    nav_msgs::Odometry m = msg::toRos(o);
    m.header.stamp = now;
    pubOdom_.publish(m);
    tf2_msgs::TFMessage tf;
    geometry_msgs::TransformStamped x;
    x.header = m.header;
    x.child_frame_id = m.child_frame_id;
    x.transform.translation.x = m.pose.pose.position.x;
    x.transform.translation.y = m.pose.pose.position.y;
    x.transform.rotation = m.pose.pose.orientation;
    tf.transforms.push_back(x);
    pubTf_.publish(tf);
    sensor_msgs::JointState w;
    const WheelEncoders e = twin_.encoders();
    w.header.stamp = now;
    w.name = e.names;
    w.position = e.positions;
    w.velocity = e.velocities;
    pubWheels_.publish(w);
  }

  void publishCamera() {
    RgbdImage img = robotIf_.camera().capture();
    img.stamp = stampNow().toSec();  // one stamp for all four messages
    pubColor_.publish(msg::colorImage(img));
    pubDepth_.publish(msg::depthImage(img, o_.depthEncoding));
    pubColorInfo_.publish(msg::cameraInfo(img.colorIntrinsics, img.colorFrame, img.stamp));
    pubDepthInfo_.publish(msg::cameraInfo(img.depthIntrinsics, img.depthFrame, img.stamp));
    ++stats_.images;
  }

  twin::Twin& twin_;
  EmulatorOptions o_;
  twin::TwinRobot robotIf_;
  robots::Joints6 lower_, upper_, vmax_;
  std::array<std::string, 6> names_;
  ros::Publisher pubJs_, pubOdom_, pubTf_, pubWheels_, pubScan_, pubBattery_, pubCutClosed_,
      pubCutCount_, pubColor_, pubDepth_, pubColorInfo_, pubDepthInfo_, pubClock_;
  std::optional<ArmGoal> armGoal_;
  std::optional<GripperServer::GoalHandle> gripGoal_;
  double gripTarget_ = 0, gripStart_ = 0, gripLast_ = 0, gripStill_ = 0;
  double lastCmdVel_ = 0;
  bool baseMoving_ = false;
  bool estop_ = false;
  EmulatorStats stats_;
};

}  // namespace

EmulatorState readEmulatorState(const std::string& path) {
  std::ifstream f(path);
  if (!f)
    throw Error(ErrorCode::kFileNotFound, path, "emulator state", "cannot open the state file");
  EmulatorState st;
  std::string field = "(document)";
  try {
    const nlohmann::json j = nlohmann::json::parse(f);
    field = "time";
    st.time = j.at("time").get<double>();
    field = "base";
    const auto b = j.at("base").get<std::vector<double>>();
    if (b.size() != 3) throw std::runtime_error("needs [x, y, yaw]");
    st.base = Pose2D{b[0], b[1], b[2]};
    field = "arm";
    st.arm = j.at("arm").get<std::array<double, 6>>();
    field = "gripper_opening";
    st.gripperOpening = j.at("gripper_opening").get<double>();
    field = "state_of_charge";
    st.stateOfCharge = j.at("state_of_charge").get<double>();
    field = "cut_count";
    st.cutCount = j.at("cut_count").get<int>();
    field = "in_box";
    st.inBox = j.at("in_box").get<std::vector<std::string>>();
    field = "released";
    st.released = j.at("released").get<std::vector<std::string>>();
  } catch (const std::exception& e) {
    throw Error(ErrorCode::kParseError, path, field, e.what());
  }
  if (!std::isfinite(st.time) || st.time < 0)
    throw Error(ErrorCode::kParseError, path, "time", "must be finite and >= 0");
  return st;
}

void applyEmulatorState(twin::Twin& twin, const EmulatorState& st) {
  twin.setBasePose(st.base);
  robots::Joints6 q;
  for (int i = 0; i < 6; ++i)
    q[i] = st.arm[static_cast<std::size_t>(i)];
  twin.setArmPositions(q);
  twin.commandGripper(st.gripperOpening, 20.0);
  for (const auto& id : st.inBox)
    twin.restoreFlowerInBox(id);
  for (const auto& id : st.released) {
    const int k = twin.flowerIndex(id);
    if (k >= 0 &&
        twin.flowers()[static_cast<std::size_t>(k)].status == twin::FlowerStatus::kAttached)
      twin.releaseFlower(id);  // a held flower falls: the restarted gripper holds nothing
  }
  twin.advance(0.1);
}

EmulatorStats runEmulator(twin::Twin& twin, const EmulatorOptions& options,
                          const std::atomic<bool>& stop) {
  if (!ros::isInitialized()) {
    ros::M_string remap;
    if (!options.names.masterUri.empty()) remap["__master"] = options.names.masterUri;
    ros::init(remap, "fiore_emulator",
              ros::init_options::NoSigintHandler | ros::init_options::NoRosout);
  }
  ros::master::setRetryTimeout(ros::WallDuration(0.5));
  const double deadline = wallNow() + options.names.connectTimeout;
  while (!ros::master::check()) {
    if (wallNow() > deadline || stop)
      throw Error(ErrorCode::kUnsupported, "ros emulator", "ROS master " + ros::master::getURI(),
                  "unreachable within " + fmt(options.names.connectTimeout, 1) + " s");
    ros::WallDuration(0.1).sleep();
  }
  EmulatorStats s;
  {
    Emulator e(twin, options);
    s = e.run(stop);
  }
  ros::shutdown();
  return s;
}

}  // namespace fiore::hardware
