#include "hardware/ros/msg_convert.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "core/error.hpp"

namespace fiore::hardware::msg {

ros::Time toRosTime(double seconds) {
  if (!(seconds > 0.0)) return ros::Time(0, 0);
  return ros::Time(seconds);
}

sensor_msgs::JointState toRos(const JointState& s) {
  sensor_msgs::JointState m;
  m.header.stamp = toRosTime(s.stamp);
  m.name = s.names;
  m.position = s.positions;
  m.velocity = s.velocities;
  m.effort = s.efforts;
  return m;
}

JointState fromRos(const sensor_msgs::JointState& m) {
  JointState s;
  s.stamp = m.header.stamp.toSec();
  s.names = m.name;
  s.positions = m.position;
  s.velocities = m.velocity;
  s.efforts = m.effort;
  return s;
}

trajectory_msgs::JointTrajectory toRos(const JointTrajectory& t) {
  trajectory_msgs::JointTrajectory m;
  m.joint_names = t.jointNames;
  m.points.reserve(t.points.size());
  for (const auto& p : t.points) {
    trajectory_msgs::JointTrajectoryPoint q;
    q.positions = p.positions;
    q.velocities = p.velocities;
    q.accelerations = p.accelerations;
    q.time_from_start = ros::Duration(p.timeFromStart);
    m.points.push_back(std::move(q));
  }
  return m;
}

JointTrajectory fromRos(const trajectory_msgs::JointTrajectory& m) {
  JointTrajectory t;
  t.jointNames = m.joint_names;
  for (const auto& q : m.points) {
    JointTrajectoryPoint p;
    p.positions = q.positions;
    p.velocities = q.velocities;
    p.accelerations = q.accelerations;
    p.timeFromStart = q.time_from_start.toSec();
    t.points.push_back(std::move(p));
  }
  return t;
}

geometry_msgs::Twist toRos(const Twist2D& t) {
  geometry_msgs::Twist m;
  m.linear.x = t.vx;
  m.linear.y = t.vy;
  m.angular.z = t.wz;
  return m;
}

Twist2D fromRos(const geometry_msgs::Twist& m) {
  return Twist2D{m.linear.x, m.linear.y, m.angular.z};
}

double yawFromQuaternion(double x, double y, double z, double w) {
  return std::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
}

nav_msgs::Odometry toRos(const Odometry& o) {
  nav_msgs::Odometry m;
  m.header.stamp = toRosTime(o.stamp);
  m.header.frame_id = o.frame;
  m.child_frame_id = o.childFrame;
  m.pose.pose.position.x = o.pose.x;
  m.pose.pose.position.y = o.pose.y;
  m.pose.pose.orientation.z = std::sin(0.5 * o.pose.yaw);
  m.pose.pose.orientation.w = std::cos(0.5 * o.pose.yaw);
  m.twist.twist = toRos(o.twist);
  return m;
}

Odometry fromRos(const nav_msgs::Odometry& m) {
  Odometry o;
  o.stamp = m.header.stamp.toSec();
  o.frame = m.header.frame_id;
  o.childFrame = m.child_frame_id;
  o.pose.x = m.pose.pose.position.x;
  o.pose.y = m.pose.pose.position.y;
  const auto& q = m.pose.pose.orientation;
  o.pose.yaw = yawFromQuaternion(q.x, q.y, q.z, q.w);
  o.twist = fromRos(m.twist.twist);
  return o;
}

sensor_msgs::LaserScan toRos(const LaserScan& s) {
  sensor_msgs::LaserScan m;
  m.header.stamp = toRosTime(s.stamp);
  m.header.frame_id = s.frame;
  m.angle_min = static_cast<float>(s.angleMin);
  m.angle_max = static_cast<float>(s.angleMax);
  m.angle_increment = static_cast<float>(s.angleIncrement);
  m.range_min = static_cast<float>(s.rangeMin);
  m.range_max = static_cast<float>(s.rangeMax);
  m.ranges = s.ranges;
  return m;
}

LaserScan fromRos(const sensor_msgs::LaserScan& m) {
  LaserScan s;
  s.stamp = m.header.stamp.toSec();
  s.frame = m.header.frame_id;
  s.angleMin = m.angle_min;
  s.angleMax = m.angle_max;
  s.angleIncrement = m.angle_increment;
  s.rangeMin = m.range_min;
  s.rangeMax = m.range_max;
  s.ranges = m.ranges;
  return s;
}

sensor_msgs::BatteryState toRos(const BatteryState& b) {
  sensor_msgs::BatteryState m;
  m.header.stamp = toRosTime(b.stamp);
  m.voltage = static_cast<float>(b.voltage);
  m.current = static_cast<float>(b.current);
  m.percentage = static_cast<float>(b.stateOfCharge);
  m.power_supply_status = b.charging ? sensor_msgs::BatteryState::POWER_SUPPLY_STATUS_CHARGING
                                     : sensor_msgs::BatteryState::POWER_SUPPLY_STATUS_DISCHARGING;
  m.present = true;
  return m;
}

BatteryState fromRos(const sensor_msgs::BatteryState& m) {
  BatteryState b;
  b.stamp = m.header.stamp.toSec();
  b.voltage = m.voltage;
  b.current = m.current;
  b.stateOfCharge = m.percentage;
  b.charging = m.power_supply_status == sensor_msgs::BatteryState::POWER_SUPPLY_STATUS_CHARGING;
  return b;
}

sensor_msgs::CameraInfo cameraInfo(const CameraIntrinsics& k, const std::string& frame,
                                   double stamp) {
  sensor_msgs::CameraInfo m;
  m.header.stamp = toRosTime(stamp);
  m.header.frame_id = frame;
  m.width = static_cast<std::uint32_t>(k.width);
  m.height = static_cast<std::uint32_t>(k.height);
  m.distortion_model = "plumb_bob";
  m.D = {0, 0, 0, 0, 0};
  // ROS pixel centres are integers: a centre measured from the top-left corner is 0.5 more.
  const double cx = k.cx - 0.5, cy = k.cy - 0.5;
  m.K = {k.fx, 0, cx, 0, k.fy, cy, 0, 0, 1};
  m.R = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  m.P = {k.fx, 0, cx, 0, 0, k.fy, cy, 0, 0, 0, 1, 0};
  return m;
}

CameraIntrinsics intrinsicsFromRos(const sensor_msgs::CameraInfo& m) {
  CameraIntrinsics k;
  k.width = static_cast<int>(m.width);
  k.height = static_cast<int>(m.height);
  k.fx = m.K[0];
  k.fy = m.K[4];
  k.cx = m.K[2] + 0.5;
  k.cy = m.K[5] + 0.5;
  return k;
}

sensor_msgs::Image colorImage(const RgbdImage& img) {
  sensor_msgs::Image m;
  m.header.stamp = toRosTime(img.stamp);
  m.header.frame_id = img.colorFrame;
  m.width = static_cast<std::uint32_t>(img.colorIntrinsics.width);
  m.height = static_cast<std::uint32_t>(img.colorIntrinsics.height);
  m.encoding = "rgb8";
  m.is_bigendian = 0;
  m.step = m.width * 3;
  m.data = img.color;
  return m;
}

sensor_msgs::Image depthImage(const RgbdImage& img, DepthEncoding encoding) {
  sensor_msgs::Image m;
  m.header.stamp = toRosTime(img.stamp);
  m.header.frame_id = img.depthFrame;
  m.width = static_cast<std::uint32_t>(img.depthIntrinsics.width);
  m.height = static_cast<std::uint32_t>(img.depthIntrinsics.height);
  m.is_bigendian = 0;
  const std::size_t n = img.depth.size();
  if (encoding == DepthEncoding::k32FC1) {
    m.encoding = "32FC1";
    m.step = m.width * 4;
    m.data.resize(n * 4);
    std::memcpy(m.data.data(), img.depth.data(), n * 4);
  } else {
    m.encoding = "16UC1";
    m.step = m.width * 2;
    m.data.resize(n * 2);
    for (std::size_t i = 0; i < n; ++i) {
      const float z = img.depth[i];
      std::uint16_t mm = 0;
      if (std::isfinite(z) && z > 0.0f)
        mm = static_cast<std::uint16_t>(std::min(65535.0f, std::round(z * 1000.0f)));
      std::memcpy(&m.data[i * 2], &mm, 2);
    }
  }
  return m;
}

namespace {
void checkImage(const sensor_msgs::Image& m, std::size_t bytesPerPixel) {
  if (m.is_bigendian)
    throw Error(ErrorCode::kInvalidArgument, "sensor_msgs/Image", "is_bigendian",
                "big-endian images are not supported");
  if (m.step < m.width * bytesPerPixel ||
      m.data.size() < static_cast<std::size_t>(m.step) * m.height)
    throw Error(ErrorCode::kInvalidArgument, "sensor_msgs/Image", "step/data",
                "data of " + std::to_string(m.data.size()) + " bytes does not hold " +
                    std::to_string(m.height) + " rows of step " + std::to_string(m.step));
}
}  // namespace

std::vector<std::uint8_t> rgbFromRos(const sensor_msgs::Image& m) {
  const bool bgr = m.encoding == "bgr8";
  if (m.encoding != "rgb8" && !bgr)
    throw Error(ErrorCode::kInvalidArgument, "sensor_msgs/Image", "encoding '" + m.encoding + "'",
                "colour images must be rgb8 or bgr8");
  checkImage(m, 3);
  std::vector<std::uint8_t> out(static_cast<std::size_t>(m.width) * m.height * 3);
  for (std::uint32_t r = 0; r < m.height; ++r) {
    const std::uint8_t* src = &m.data[static_cast<std::size_t>(r) * m.step];
    std::uint8_t* dst = &out[static_cast<std::size_t>(r) * m.width * 3];
    for (std::uint32_t c = 0; c < m.width; ++c) {
      dst[3 * c + 0] = src[3 * c + (bgr ? 2 : 0)];
      dst[3 * c + 1] = src[3 * c + 1];
      dst[3 * c + 2] = src[3 * c + (bgr ? 0 : 2)];
    }
  }
  return out;
}

std::vector<float> depthFromRos(const sensor_msgs::Image& m) {
  const bool f32 = m.encoding == "32FC1";
  if (!f32 && m.encoding != "16UC1")
    throw Error(ErrorCode::kInvalidArgument, "sensor_msgs/Image", "encoding '" + m.encoding + "'",
                "depth images must be 32FC1 (m) or 16UC1 (mm), REP-118");
  checkImage(m, f32 ? 4 : 2);
  std::vector<float> out(static_cast<std::size_t>(m.width) * m.height);
  for (std::uint32_t r = 0; r < m.height; ++r) {
    const std::uint8_t* src = &m.data[static_cast<std::size_t>(r) * m.step];
    float* dst = &out[static_cast<std::size_t>(r) * m.width];
    if (f32) {
      std::memcpy(dst, src, static_cast<std::size_t>(m.width) * 4);
    } else {
      for (std::uint32_t c = 0; c < m.width; ++c) {
        std::uint16_t mm = 0;
        std::memcpy(&mm, src + 2 * c, 2);
        dst[c] = static_cast<float>(mm) * 0.001f;
      }
    }
  }
  return out;
}

}  // namespace fiore::hardware::msg
