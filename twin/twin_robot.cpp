// The robot interface's parts, each a thin adapter onto Twin.
#include "twin/twin_robot.hpp"

#include <algorithm>

#include "core/error.hpp"

namespace fiore::twin {
namespace {

robots::Joints6 toJoints6(const std::vector<double>& v, const char* what) {
  if (v.size() != 6)
    throw Error(ErrorCode::kInvalidArgument, "twin robot", what,
                "needs 6 values, got " + std::to_string(v.size()));
  robots::Joints6 q;
  for (int k = 0; k < 6; ++k)
    q[k] = v[static_cast<std::size_t>(k)];
  return q;
}

class Clock final : public RobotClock {
 public:
  explicit Clock(Twin& t) : t_(t) {}
  double now() const override { return t_.time(); }
  void sleep(double seconds) override {
    if (seconds > 0) t_.advance(seconds);
  }

 private:
  Twin& t_;
};

class Base final : public BaseInterface {
 public:
  explicit Base(Twin& t) : t_(t) {}
  void commandWheelSpeeds(const std::vector<double>& s) override {
    if (s.size() != 4)
      throw Error(ErrorCode::kInvalidArgument, "twin robot", "wheel speeds", "needs 4 values");
    t_.commandWheelSpeeds({s[0], s[1], s[2], s[3]});
  }
  void commandTwist(const Twist2D& tw) override { t_.commandTwist({tw.vx, tw.vy, tw.wz}); }
  void stop() override { t_.commandWheelSpeeds({0, 0, 0, 0}); }
  Odometry odometry() const override { return t_.odometry(); }
  WheelEncoders encoders() const override { return t_.encoders(); }

 private:
  Twin& t_;
};

class Arm final : public ArmInterface {
 public:
  explicit Arm(Twin& t) : t_(t) {}
  std::vector<std::string> jointNames() const override {
    return {t_.armJointNames().begin(), t_.armJointNames().end()};
  }
  JointState jointState() const override { return t_.jointState(); }
  void commandPositions(const std::vector<double>& q) override {
    t_.commandArmPositions(toJoints6(q, "arm positions"));
  }
  void commandVelocities(const std::vector<double>& v) override {
    t_.commandArmVelocities(toJoints6(v, "arm velocities"));
  }
  void executeTrajectory(const JointTrajectory& tr) override { t_.executeTrajectory(tr); }
  bool trajectoryActive() const override { return t_.trajectoryActive(); }
  void stop() override { t_.stopArm(); }

 private:
  Twin& t_;
};

class Gripper final : public GripperInterface {
 public:
  explicit Gripper(Twin& t) : t_(t) {}
  void commandOpening(double opening, double maxForce) override {
    t_.commandGripper(opening, maxForce);
  }
  double opening() const override { return t_.gripperOpening(); }
  bool holdingObject() const override { return t_.gripperHolding(); }

 private:
  Twin& t_;
};

class Cutter final : public CutterInterface {
 public:
  explicit Cutter(Twin& t) : t_(t) {}
  void close() override { t_.commandCutter(true); }
  void open() override { t_.commandCutter(false); }
  bool closed() const override { return t_.bladeClosed(); }
  int cutCount() const override {
    const auto& e = t_.cutEvents();
    return static_cast<int>(
        std::count_if(e.begin(), e.end(), [](const CutEvent& c) { return c.success; }));
  }

 private:
  Twin& t_;
};

class Laser final : public LaserInterface {
 public:
  explicit Laser(Twin& t) : t_(t) {}
  LaserScan scan() override { return t_.laserScan(); }

 private:
  Twin& t_;
};

class Battery final : public BatteryInterface {
 public:
  explicit Battery(Twin& t) : t_(t) {}
  BatteryState battery() const override { return t_.battery(); }

 private:
  Twin& t_;
};

class Camera final : public CameraInterface {
 public:
  explicit Camera(TwinRobot& r) : r_(r) {}
  CameraIntrinsics colorIntrinsics() const override { return r_.twinCamera().colorIntrinsics(); }
  CameraIntrinsics depthIntrinsics() const override { return r_.twinCamera().depthIntrinsics(); }
  RgbdImage capture() override { return r_.twinCamera().capture(); }

 private:
  TwinRobot& r_;
};

}  // namespace

struct TwinRobot::Parts {
  Clock clock;
  Base base;
  Arm arm;
  Gripper gripper;
  Cutter cutter;
  Laser laser;
  Battery battery;
  Camera camera;
  Parts(Twin& t, TwinRobot& r)
      : clock(t), base(t), arm(t), gripper(t), cutter(t), laser(t), battery(t), camera(r) {}
};

TwinRobot::TwinRobot(Twin& twin, const CameraOptions& cameraOptions)
    : twin_(twin), cameraOptions_(cameraOptions), parts_(std::make_unique<Parts>(twin, *this)) {}
TwinRobot::~TwinRobot() = default;

RobotClock& TwinRobot::clock() {
  return parts_->clock;
}
BaseInterface& TwinRobot::base() {
  return parts_->base;
}
ArmInterface& TwinRobot::arm() {
  return parts_->arm;
}
GripperInterface& TwinRobot::gripper() {
  return parts_->gripper;
}
CutterInterface& TwinRobot::cutter() {
  return parts_->cutter;
}
CameraInterface& TwinRobot::camera() {
  return parts_->camera;
}
LaserInterface& TwinRobot::laser() {
  return parts_->laser;
}
BatteryInterface& TwinRobot::battery() {
  return parts_->battery;
}

TwinCamera& TwinRobot::twinCamera() {
  if (!camera_) camera_ = std::make_unique<TwinCamera>(twin_, nullptr, cameraOptions_);
  return *camera_;
}

}  // namespace fiore::twin
