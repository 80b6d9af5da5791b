// The generated control_msgs and the message glue.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "core/error.hpp"
#include "hardware/ros/msg_convert.hpp"

namespace fiore::hardware {
namespace {

template <class M>
std::string md5() {
  return ros::message_traits::MD5Sum<M>::value();
}

// The wire MD5 sums of control_msgs 1.5 (the ROS 1 Noetic package drivers such as ros_kortex
// and joint_trajectory_controller use): a mismatch means no driver would talk to us.
TEST(ControlMsgs, GeneratedTypesCarryTheRealWireMd5) {
  EXPECT_EQ(md5<control_msgs::FollowJointTrajectoryActionGoal>(),
            "cff5c1d533bf2f82dd0138d57f4304bb");
  EXPECT_EQ(md5<control_msgs::FollowJointTrajectoryGoal>(), "69636787b6ecbde4d61d711979bc7ecb");
  EXPECT_EQ(md5<control_msgs::FollowJointTrajectoryResult>(), "493383b18409bfb604b4e26c676401d2");
  EXPECT_EQ(std::string(ros::message_traits::DataType<control_msgs::GripperCommandGoal>::value()),
            "control_msgs/GripperCommandGoal");
  EXPECT_EQ(control_msgs::FollowJointTrajectoryResult::GOAL_TOLERANCE_VIOLATED, -5);
}

TEST(ControlMsgs, GoalSerializesAndDeserializes) {
  control_msgs::FollowJointTrajectoryGoal g;
  g.trajectory.joint_names = {"a", "b"};
  g.trajectory.points.resize(1);
  g.trajectory.points[0].positions = {0.5, -0.25};
  g.trajectory.points[0].time_from_start = ros::Duration(1.5);
  control_msgs::JointTolerance t;
  t.name = "a";
  t.position = 0.01;
  g.goal_tolerance.push_back(t);
  g.goal_time_tolerance = ros::Duration(0.5);
  std::vector<std::uint8_t> buf(ros::serialization::serializationLength(g));
  ros::serialization::OStream out(buf.data(), static_cast<std::uint32_t>(buf.size()));
  ros::serialization::serialize(out, g);
  control_msgs::FollowJointTrajectoryGoal h;
  ros::serialization::IStream in(buf.data(), static_cast<std::uint32_t>(buf.size()));
  ros::serialization::deserialize(in, h);
  EXPECT_EQ(h.trajectory.joint_names, g.trajectory.joint_names);
  EXPECT_EQ(h.trajectory.points[0].positions, g.trajectory.points[0].positions);
  EXPECT_DOUBLE_EQ(h.trajectory.points[0].time_from_start.toSec(), 1.5);
  EXPECT_EQ(h.goal_tolerance.at(0).name, "a");
  EXPECT_DOUBLE_EQ(h.goal_time_tolerance.toSec(), 0.5);
}

RgbdImage image(int w, int h, std::mt19937& rng) {
  RgbdImage img;
  img.colorIntrinsics = {w, h, 100, 101, w / 2.0, h / 2.0};
  img.depthIntrinsics = img.colorIntrinsics;
  img.colorFrame = "c";
  img.depthFrame = "d";
  img.stamp = 12.25;
  std::uniform_int_distribution<int> b(0, 255);
  std::uniform_real_distribution<float> z(0.1f, 5.0f);
  for (int i = 0; i < w * h * 3; ++i)
    img.color.push_back(static_cast<std::uint8_t>(b(rng)));
  for (int i = 0; i < w * h; ++i)
    img.depth.push_back(z(rng));
  img.depth[0] = 0.0f;
  img.depth[1] = std::numeric_limits<float>::quiet_NaN();
  return img;
}

TEST(MsgConvert, DepthEncodingsFollowRep118) {
  std::mt19937 rng(7);
  const RgbdImage img = image(17, 9, rng);
  const auto f = msg::depthFromRos(msg::depthImage(img, DepthEncoding::k32FC1));
  ASSERT_EQ(f.size(), img.depth.size());
  for (std::size_t i = 2; i < f.size(); ++i)
    EXPECT_EQ(f[i], img.depth[i]);
  const auto m = msg::depthImage(img, DepthEncoding::k16UC1);
  EXPECT_EQ(m.encoding, "16UC1");
  EXPECT_EQ(m.step, 17u * 2u);
  const auto mm = msg::depthFromRos(m);
  EXPECT_EQ(mm[0], 0.0f);
  EXPECT_EQ(mm[1], 0.0f);  // NaN = no return = 0 mm
  for (std::size_t i = 2; i < mm.size(); ++i)
    EXPECT_NEAR(mm[i], img.depth[i], 0.0005 + 1e-6);
}

TEST(MsgConvert, ColorRowsWithPaddingAndBgr) {
  std::mt19937 rng(3);
  const RgbdImage img = image(5, 4, rng);
  sensor_msgs::Image m = msg::colorImage(img);
  EXPECT_EQ(msg::rgbFromRos(m), img.color);
  // A driver with padded rows, in BGR.
  sensor_msgs::Image p = m;
  p.encoding = "bgr8";
  p.step = 5 * 3 + 4;
  p.data.assign(p.step * 4, 0);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 5; ++c)
      for (int k = 0; k < 3; ++k)
        p.data[static_cast<std::size_t>(r * p.step + 3 * c + (2 - k))] =
            img.color[static_cast<std::size_t>((r * 5 + c) * 3 + k)];
  EXPECT_EQ(msg::rgbFromRos(p), img.color);
  p.encoding = "mono8";
  EXPECT_THROW(msg::rgbFromRos(p), Error);
  sensor_msgs::Image shortData = m;
  shortData.data.resize(10);
  EXPECT_THROW(msg::rgbFromRos(shortData), Error);
  sensor_msgs::Image d = msg::depthImage(img, DepthEncoding::k32FC1);
  d.encoding = "32FC3";
  EXPECT_THROW(msg::depthFromRos(d), Error);
}

TEST(MsgConvert, CameraInfoUsesRosPixelCentres) {
  const CameraIntrinsics k{640, 480, 615.0, 616.0, 320.0, 240.0};
  const auto m = msg::cameraInfo(k, "cam", 3.0);
  EXPECT_DOUBLE_EQ(m.K[2], 319.5);  // corner-based 320 = centre-based 319.5
  EXPECT_DOUBLE_EQ(m.P[5], 616.0);
  const CameraIntrinsics b = msg::intrinsicsFromRos(m);
  EXPECT_EQ(b.width, 640);
  EXPECT_DOUBLE_EQ(b.cx, 320.0);
  EXPECT_DOUBLE_EQ(b.cy, 240.0);
  EXPECT_DOUBLE_EQ(b.fy, 616.0);
}

TEST(MsgConvert, OdometryYawRoundTripsOverRandomAngles) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> a(-M_PI + 1e-9, M_PI - 1e-9);
  for (int i = 0; i < 200; ++i) {
    Odometry o;
    o.stamp = 5.0 + i;
    o.pose = {a(rng), a(rng), a(rng)};
    o.twist = {0.1, -0.2, 0.3};
    const Odometry b = msg::fromRos(msg::toRos(o));
    EXPECT_NEAR(b.pose.yaw, o.pose.yaw, 1e-12);
    EXPECT_DOUBLE_EQ(b.pose.x, o.pose.x);
    EXPECT_DOUBLE_EQ(b.twist.wz, 0.3);
    EXPECT_NEAR(b.stamp, o.stamp, 1e-9);
  }
  // Yaw of an independent quaternion: rotation of 0.7 rad about z.
  EXPECT_NEAR(msg::yawFromQuaternion(0, 0, std::sin(0.35), std::cos(0.35)), 0.7, 1e-12);
}

TEST(MsgConvert, TrajectoryAndScanRoundTrip) {
  JointTrajectory t;
  t.jointNames = {"j1", "j2"};
  t.points.push_back({{0.1, 0.2}, {}, {}, 0.5});
  t.points.push_back({{0.3, 0.4}, {0.0, 0.0}, {}, 1.25});
  const JointTrajectory b = msg::fromRos(msg::toRos(t));
  ASSERT_EQ(b.points.size(), 2u);
  EXPECT_EQ(b.points[1].positions, t.points[1].positions);
  EXPECT_EQ(b.points[1].velocities, t.points[1].velocities);
  EXPECT_DOUBLE_EQ(b.points[1].timeFromStart, 1.25);
  LaserScan s;
  s.angleMin = -1;
  s.angleMax = 1;
  s.angleIncrement = 0.5;
  s.rangeMax = 10;
  s.ranges = {1, 2, std::numeric_limits<float>::infinity(), 4, 5};
  const LaserScan sb = msg::fromRos(msg::toRos(s));
  EXPECT_EQ(sb.ranges.size(), 5u);
  EXPECT_TRUE(std::isinf(sb.ranges[2]));
  EXPECT_FLOAT_EQ(static_cast<float>(sb.angleIncrement), 0.5f);
}

}  // namespace
}  // namespace fiore::hardware
