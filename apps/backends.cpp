#include "apps/backends.hpp"

#include <cmath>

#include "apps/twin_referee.hpp"
#include "coordinator/mission/mission_plan.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "robots/robot_description.hpp"
#include "twin/twin.hpp"
#include "twin/twin_robot.hpp"
#include "worlds/world.hpp"
#ifdef FIORE_HAVE_ROS
#include <cstdlib>

#include "hardware/ros/ros_robot.hpp"
#endif

namespace fiore::apps {

namespace {

class TwinBackend final : public Backend {
 public:
  explicit TwinBackend(const BackendOptions& o) : faults_(o.faults) {
    twin::TwinOptions to;
    to.seed = o.seed;
    to.base.wheelSlip = o.faults.odometrySlip;
    if (o.batteryCapacityWh) to.battery.capacityWh = *o.batteryCapacityWh;
    if (o.initialStateOfCharge) to.battery.initialStateOfCharge = *o.initialStateOfCharge;
    twin_ = std::make_unique<twin::Twin>(*o.description, *o.world, to);
    twin::TwinFaults tf;
    tf.graspSlipProbability = o.faults.graspSlip;
    tf.cutFailureProbability = o.faults.cutFailure;
    twin_->setFaults(tf);
    twin::CameraOptions co;
    co.seed = o.seed + 7;
    co.instanceIds = false;  // evaluation only; the mission does not need them
    twinRobot_ = std::make_unique<twin::TwinRobot>(*twin_, co);
    RobotInterface* robot = twinRobot_.get();
    if (o.faults.frameDrop > 0 || o.faults.falsePositive > 0 || o.faults.armStuckAfter > 0) {
      if (o.faults.frameDrop > 0 || o.faults.falsePositive > 0)
        camera_ = std::make_unique<coordinator::FaultyCamera>(
            twinRobot_->camera(), o.faults.frameDrop, o.faults.falsePositive, o.seed + 101);
      if (o.faults.armStuckAfter > 0)
        arm_ = std::make_unique<coordinator::StuckArm>(twinRobot_->arm(), o.faults.armStuckAfter);
      faulty_ = std::make_unique<coordinator::DeviceOverrideRobot>(*twinRobot_, camera_.get(),
                                                                   arm_.get());
      robot = faulty_.get();
    }
    robot_ = robot;
    referee_ = std::make_unique<TwinReferee>(*twin_);
  }

  std::string name() const override { return "twin"; }
  RobotInterface& robot() override { return *robot_; }
  const coordinator::Referee* referee() const override { return referee_.get(); }
  Pose X_Base_Laser() const override { return twin_->options().laser.X_Base_Laser; }

  void restore(const std::optional<Pose2D>& truePose,
               const std::vector<std::string>& flowersInBox) override {
    if (truePose) twin_->setBasePose(*truePose);
    for (const auto& id : flowersInBox)
      twin_->restoreFlowerInBox(id);
    twin_->advance(0.1);
  }

  void onTransition(const std::string& state, const coordinator::StopTask* stop) override {
    if (!faults_.blockedAisle || dropped_ || state != "drive_to_stop" || !stop) return;
    // The obstacle falls on the catwalk while the robot drives to its second stop, ahead of
    // that stop in the travel direction (or where --fault blocked-aisle:x,y says).
    if (++drives_ < 2) return;
    const auto& map = twin_->world().data.floorMap;
    Vec2 c;
    double halfY = 0.4;
    if (faults_.blockedAt) {
      c = *faults_.blockedAt;
    } else {
      const double dir = std::cos(stop->X_MapStop.theta) >= 0 ? 1.0 : -1.0;
      c = Vec2(stop->X_MapStop.x + dir * 0.9, stop->X_MapStop.y);
    }
    for (const auto& a : map.aisles)
      if (c.y() >= a.yMin && c.y() <= a.yMax) halfY = 0.5 * (a.yMax - a.yMin) - 0.05;
    Pose X = Pose::Identity();
    X.translation() = Vec3(c.x(), c.y(), 0.3);
    twin_->addObstacle("fault_crate", X, Vec3(0.2, halfY, 0.3));
    dropped_ = true;
    injected_.push_back("blocked-aisle: crate 0.4 x " + std::to_string(2 * halfY) + " m at (" +
                        std::to_string(c.x()) + ", " + std::to_string(c.y()) +
                        ") at t = " + std::to_string(twin_->time()) + " s");
    log::info("fault injected: " + injected_.back());
  }

  std::vector<std::string> injected() const override { return injected_; }

 private:
  coordinator::FaultPlan faults_;
  std::unique_ptr<twin::Twin> twin_;
  std::unique_ptr<twin::TwinRobot> twinRobot_;
  std::unique_ptr<coordinator::FaultyCamera> camera_;
  std::unique_ptr<coordinator::StuckArm> arm_;
  std::unique_ptr<coordinator::DeviceOverrideRobot> faulty_;
  RobotInterface* robot_ = nullptr;
  std::unique_ptr<TwinReferee> referee_;
  bool dropped_ = false;
  int drives_ = 0;
  std::vector<std::string> injected_;
};

#ifdef FIORE_HAVE_ROS
// Live hardware over ROS 1 (hardware/ros, docs/HARDWARE.md): names from $FIORE_ROS_CONFIG
// (a JSON file) or the built-in defaults, the master from ROS_MASTER_URI.
class RosBackend final : public Backend {
 public:
  explicit RosBackend(const BackendOptions& o) {
    hardware::RosConfig c;
    if (const char* p = std::getenv("FIORE_ROS_CONFIG"); p && *p) c = hardware::loadRosConfig(p);
    robot_ = std::make_unique<hardware::RosRobot>(*o.description, c);
    robot_->waitForState(c.connectTimeout);
  }
  std::string name() const override { return "ros"; }
  RobotInterface& robot() override { return *robot_; }
  const coordinator::Referee* referee() const override { return nullptr; }
  Pose X_Base_Laser() const override { return twin::LaserOptions{}.X_Base_Laser; }
  void restore(const std::optional<Pose2D>&, const std::vector<std::string>&) override {}
  void onTransition(const std::string&, const coordinator::StopTask*) override {}
  std::vector<std::string> injected() const override { return {}; }

 private:
  std::unique_ptr<hardware::RosRobot> robot_;
};
#endif

}  // namespace

std::unique_ptr<Backend> createBackend(const BackendOptions& o) {
  if (!o.description || !o.world)
    throw Error(ErrorCode::kInvalidArgument, "fiore run", "backend",
                "needs the robot description and the world");
  if (o.kind == "twin") return std::make_unique<TwinBackend>(o);
#ifdef FIORE_HAVE_ROS
  if (o.kind == "ros") return std::make_unique<RosBackend>(o);
#endif
  throw Error(ErrorCode::kInvalidArgument, "fiore run", "--backend",
              "unknown backend '" + o.kind + "' (known: twin)");
}

}  // namespace fiore::apps
