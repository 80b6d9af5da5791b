// fiore_mm's URDF / SRDF / limits / camera files: load, validate, and agree with the DH model.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "core/error.hpp"
#include "robots/kinematics/arm_kinematics.hpp"
#include "robots/robot_description.hpp"

namespace fiore::robots {
namespace {

const RobotDescription& robot() {
  static const RobotDescription d = loadRobotDescription();
  return d;
}

Eigen::VectorXd armToModelQ(const RobotDescription& d, const Joints6& q,
                            Eigen::VectorXd base = Eigen::VectorXd()) {
  Eigen::VectorXd x = base.size() ? base : Eigen::VectorXd::Zero(d.model.nq());
  for (int i = 0; i < 6; ++i)
    x[d.model.joints[d.armJointIndices[i]].qIndex] = q[i];
  return x;
}

Pose linkPose(const RobotDescription& d, const std::vector<Pose>& poses, const std::string& n) {
  return poses[d.model.linkIndex(n)];
}

TEST(RobotDescription, LoadsAndMatchesDesign) {
  const auto& d = robot();
  EXPECT_EQ(d.model.name, "fiore_mm");
  EXPECT_DOUBLE_EQ(d.arm.a2, 0.40);
  EXPECT_DOUBLE_EQ(d.arm.d4, 0.40);
  EXPECT_DOUBLE_EQ(d.arm.d6, 0.15);
  EXPECT_DOUBLE_EQ(d.mecanum.wheelRadius, 0.10);
  EXPECT_DOUBLE_EQ(d.mecanum.halfWheelbase, 0.30);
  EXPECT_DOUBLE_EQ(d.mecanum.halfTrack, 0.24);
  EXPECT_DOUBLE_EQ(d.footprintLength, 0.80);  // DESIGN.md section 4
  EXPECT_DOUBLE_EQ(d.footprintWidth, 0.56);
  EXPECT_DOUBLE_EQ(d.base.cruiseSpeed, 0.5);
  EXPECT_DOUBLE_EQ(d.base.maxSpeed, 0.8);
  EXPECT_DOUBLE_EQ(d.base.maxYawRate, 1.0);
  EXPECT_LE(d.maxToolSpeed, 0.5);
  // Shoulder on the pedestal, forward of the platform centre, mid flower band.
  const Vec3 s = d.X_Base_ArmBase.translation();
  EXPECT_GT(s.x(), 0.0);
  EXPECT_NEAR(s.y(), 0.0, 1e-12);
  EXPECT_NEAR(s.z(), 0.75, 0.05);
  for (int i = 0; i < 6; ++i) {
    EXPECT_GE(d.arm.limits.velocity[i], 1.2);
    EXPECT_LE(d.arm.limits.velocity[i], 1.6);
    EXPECT_GT(d.arm.limits.acceleration[i], 0.0);
    EXPECT_LT(d.arm.limits.lower[i], d.arm.limits.upper[i]);
    const auto& j = d.model.joints[d.armJointIndices[i]];
    EXPECT_GT(j.limits.effort, 0.0);
    EXPECT_EQ(j.limits.acceleration, d.arm.limits.acceleration[i]);
  }
  // Frames the other modules rely on.
  for (const char* n :
       {"base_link", "arm_base_link", "tool0", "camera_link", "camera_color_optical_frame",
        "camera_depth_optical_frame", "collection_box", "blade", "blade_edge", "finger_left",
        "finger_right", "wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr"}) {
    EXPECT_TRUE(d.model.findLink(n)) << n;
  }
}

TEST(RobotDescription, UrdfChainEqualsDhOnRandomConfigurations) {
  const auto& d = robot();
  const ArmKinematics kin(d.arm);
  std::mt19937 rng(11);
  std::uniform_real_distribution<> u(-M_PI, M_PI);
  Eigen::VectorXd other = Eigen::VectorXd::Zero(d.model.nq());
  for (int k = 0; k < 10000; ++k) {
    Joints6 q;
    for (int i = 0; i < 6; ++i)
      q[i] = u(rng);
    for (int i = 0; i < other.size(); ++i)
      other[i] = 0.01 * u(rng);  // wheels and gripper move too
    const auto poses = linkPoses(d.model, armToModelQ(d, q, other));
    const Pose X = linkPose(d, poses, "arm_base_link").inverse() * linkPose(d, poses, "tool0");
    const auto T = kin.frames(q);
    ASSERT_LT((X.matrix() - T[6].matrix()).cwiseAbs().maxCoeff(), 1e-9) << q.transpose();
    // Each arm_link_i origin sits on DH frame i-1's origin (joint i axis).
    const Pose L5 =
        linkPose(d, poses, "arm_base_link").inverse() * linkPose(d, poses, "arm_link_5");
    ASSERT_LT((L5.translation() - T[4].translation()).norm(), 1e-9);
  }
}

TEST(RobotDescription, CameraOffsetIsPureTranslationBehindAndAbove) {
  const auto& d = robot();
  const Pose& X = d.X_Tool0_CameraColor;
  EXPECT_LT((X.linear() - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(X.translation().x(), 0.0, 1e-12);
  EXPECT_LT(X.translation().y(), 0.0);
  EXPECT_LT(X.translation().z(), 0.0);
  EXPECT_LT((d.X_Tool0_CameraDepth.linear() - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(d.camera.color.width, 1280);
  EXPECT_EQ(d.camera.color.height, 720);
  EXPECT_EQ(d.camera.depth.width, 480);
  EXPECT_EQ(d.camera.depth.height, 270);
  EXPECT_GT(d.camera.depthNoise.sigmaAt(2.0), d.camera.depthNoise.sigmaAt(0.5));
  // camera_link follows the ROS body convention: x forward along the approach.
  const auto poses = linkPoses(d.model, Eigen::VectorXd::Zero(d.model.nq()));
  const Pose C = linkPose(d, poses, "tool0").inverse() * linkPose(d, poses, "camera_link");
  EXPECT_LT((C.linear().col(0) - Vec3::UnitZ()).norm(), 1e-12);
  EXPECT_LT((C.linear().col(2) - Vec3(0, -1, 0)).norm(), 1e-12);
}

TEST(RobotDescription, EveryBodyHasValidInertial) {
  const auto& d = robot();
  // Pure frames carry no geometry and a negligible 1 g inertia (core requires mass on every
  // moving link).
  const std::set<std::string> frames{"tool0", "camera_color_optical_frame",
                                     "camera_depth_optical_frame", "blade_edge", "laser_link"};
  for (const auto& l : d.model.links) {
    if (frames.count(l.name)) {
      EXPECT_TRUE(l.collisions.empty()) << l.name;
      EXPECT_EQ(d.model.joints[l.parentJoint].type, JointType::kFixed) << l.name;
      ASSERT_TRUE(l.inertial.has_value()) << l.name;
      EXPECT_LE(l.inertial->mass, 0.001) << l.name;
      continue;
    }
    ASSERT_TRUE(l.inertial.has_value()) << l.name;
    EXPECT_GT(l.inertial->mass, 0.0) << l.name;
    const Vec3 m = l.inertial->principalMoments;
    EXPECT_TRUE((m.array() > 0.0).all()) << l.name;
    EXPECT_LE(m.maxCoeff(), m.sum() - m.maxCoeff() + 1e-12) << l.name << " triangle inequality";
    EXPECT_FALSE(l.collisions.empty()) << l.name;
    EXPECT_EQ(l.collisions.size(), l.visuals.size()) << l.name;
    for (const auto& g : l.collisions)
      EXPECT_NE(g.shape.type, ShapeType::kMesh) << l.name;
    for (const auto& g : l.visuals)
      EXPECT_TRUE(g.rgba.has_value()) << l.name << " colour";
  }
}

TEST(RobotDescription, SrdfGroupsStatesAndCollisionPairs) {
  const auto& d = robot();
  const auto arm = groupJointIndices(d.model, d.srdf, "arm");
  ASSERT_EQ(arm.size(), 6u);
  for (int i = 0; i < 6; ++i)
    EXPECT_EQ(arm[i], d.armJointIndices[i]);
  EXPECT_EQ(groupJointIndices(d.model, d.srdf, "gripper").size(), 3u);
  EXPECT_EQ(groupJointIndices(d.model, d.srdf, "base").size(), 4u);
  const ArmKinematics kin(d.arm);
  for (const char* s : {"home", "stow", "look_left", "look_right", "drop"}) {
    const Eigen::VectorXd v = namedStatePositions(d.model, d.srdf, s, arm);
    EXPECT_TRUE(kin.withinLimits(v)) << s;
    const Pose X = d.X_Base_ArmBase * kin.forward(v);
    EXPECT_GT(X.translation().z(), 0.45) << s << ": tool0 above the deck";
  }
  const auto fk = [&](const char* s) {
    return d.X_Base_ArmBase * kin.forward(namedStatePositions(d.model, d.srdf, s, arm));
  };
  // Looking sideways: horizontal approach toward +y / -y, camera (tool0 -y) on top.
  const Pose L = fk("look_left"), R = fk("look_right");
  EXPECT_LT((L.linear().col(2) - Vec3::UnitY()).norm(), 1e-3);
  EXPECT_LT((R.linear().col(2) + Vec3::UnitY()).norm(), 1e-3);
  EXPECT_LT((L.linear().col(1) + Vec3::UnitZ()).norm(), 1e-3);
  EXPECT_LT((R.linear().col(1) + Vec3::UnitZ()).norm(), 1e-3);
  // Stow stays within the footprint.
  const Pose S = fk("stow");
  EXPECT_LT(std::abs(S.translation().x()), 0.40);
  // Every gripper state within limits.
  const auto grip = groupJointIndices(d.model, d.srdf, "gripper");
  for (const char* s : {"open", "closed", "cut"}) {
    const Eigen::VectorXd v = namedStatePositions(d.model, d.srdf, s, grip);
    for (size_t i = 0; i < grip.size(); ++i) {
      const auto& lim = d.model.joints[grip[i]].limits;
      EXPECT_GE(v[i], lim.lower - 1e-12) << s;
      EXPECT_LE(v[i], lim.upper + 1e-12) << s;
    }
  }
  // Disabled pairs name real links, once each; all adjacent arm links are listed.
  std::set<std::pair<std::string, std::string>> pairs;
  for (const auto& p : d.srdf.disabledCollisions) {
    EXPECT_TRUE(d.model.findLink(p.link1) && d.model.findLink(p.link2));
    EXPECT_TRUE(p.reason == "Adjacent" || p.reason == "Never") << p.reason;
    EXPECT_TRUE(pairs.insert(std::minmax(p.link1, p.link2)).second) << p.link1 << " " << p.link2;
  }
  for (int i = 1; i < 6; ++i) {
    const std::string a = "arm_link_" + std::to_string(i), b = "arm_link_" + std::to_string(i + 1);
    EXPECT_TRUE(pairs.count(std::minmax(a, b))) << a;
  }
}

TEST(RobotDescription, DropStatePutsTool0AboveTheBoxOpening) {
  const auto& d = robot();
  const auto arm = groupJointIndices(d.model, d.srdf, "arm");
  const ArmKinematics kin(d.arm);
  const Pose X = d.X_Base_ArmBase * kin.forward(namedStatePositions(d.model, d.srdf, "drop", arm));
  const Vec3 lo = d.collectionBoxInsideMin, hi = d.collectionBoxInsideMax;
  EXPECT_GT(lo.z(), 0.40);  // floor on the deck
  const Vec3 p = X.translation();
  // Inside the opening's footprint with a 5 cm margin (the flower hangs below the jaws).
  EXPECT_GT(p.x(), lo.x() + 0.05);
  EXPECT_LT(p.x(), hi.x() - 0.05);
  EXPECT_GT(p.y(), lo.y() + 0.05);
  EXPECT_LT(p.y(), hi.y() - 0.05);
  EXPECT_GT(p.z(), hi.z() + 0.05);
  EXPECT_LT(p.z(), hi.z() + 0.30);
  EXPECT_LT((X.linear().col(2) + Vec3::UnitZ()).norm(), 1e-3);  // pointing down
  // The whole box (with the same collision geometry) is in the platform footprint.
  EXPECT_GT(lo.x(), -0.40);
}

TEST(RobotDescription, BladeSweepsAcrossTheJawGap) {
  // The cut is judged with blade_edge: the segment [0, 0.08] m along its z, in the plane
  // normal to its y. Closing must carry the edge across the jaw gap at tool0.
  const auto& d = robot();
  const int blade = d.model.joints[d.model.jointIndex("blade_joint")].qIndex;
  const auto edgeAt = [&](double qb) {
    Eigen::VectorXd q = Eigen::VectorXd::Zero(d.model.nq());
    q[blade] = qb;
    const auto poses = linkPoses(d.model, q);
    return Pose(linkPose(d, poses, "tool0").inverse() * linkPose(d, poses, "blade_edge"));
  };
  const Pose open = edgeAt(0.0), closed = edgeAt(0.95);
  EXPECT_NEAR(open.translation().y(), closed.translation().y(), 1e-12);
  EXPECT_GT(std::abs(open.translation().y()), 0.012);  // beside the jaws (|y| <= 0.012)
  // Open: edge outside the 40 mm gap; closed: edge crosses x = 0 near the tool point.
  EXPECT_GT(open.translation().x(), 0.02);
  const Vec3 a = closed.translation(), b = closed * Vec3(0, 0, 0.08);
  ASSERT_LT(b.x(), 0.0);
  const double t = a.x() / (a.x() - b.x());
  const double zCross = a.z() + t * (b.z() - a.z());
  EXPECT_NEAR(zCross, 0.0, 0.03);
}

TEST(RobotDescription, ValidationErrorsAreSpecific) {
  namespace fs = std::filesystem;
  const fs::path tmp =
      fs::temp_directory_path() / ("fiore_robots_test_desc_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  for (const char* f :
       {"fiore_mm.urdf", "fiore_mm.srdf", "fiore_mm.limits.json", "fiore_mm.camera.json"}) {
    fs::copy_file(fs::path(defaultRobotDirectory()) / f, tmp / f);
  }
  EXPECT_NO_THROW(loadRobotDescription(tmp.string()));
  const auto rewrite = [&](const char* file, const std::string& from, const std::string& to) {
    std::ifstream in(fs::path(defaultRobotDirectory()) / file);
    std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const auto pos = s.find(from);
    ASSERT_NE(pos, std::string::npos) << from;
    s.replace(pos, from.size(), to);
    std::ofstream(tmp / file) << s;
  };
  const auto expectError = [&](ErrorCode code, const std::string& needle) {
    try {
      loadRobotDescription(tmp.string());
      ADD_FAILURE() << "no error for " << needle;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), code) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  rewrite("fiore_mm.limits.json", "\"a2\": 0.40", "\"a2\": 0.41");
  expectError(ErrorCode::kInvalidModel, "arm_joint_3");
  rewrite("fiore_mm.limits.json", "\"acceleration\": 3.0", "\"acceleration\": -3.0");
  expectError(ErrorCode::kInvalidModel, "arm.joints.arm_joint_3.acceleration");
  rewrite("fiore_mm.limits.json", "\"max_speed\": 0.8,", "");
  expectError(ErrorCode::kInvalidModel, "base.max_speed");
  rewrite("fiore_mm.limits.json", "{", "{{");
  expectError(ErrorCode::kParseError, "fiore_mm.limits.json");
  fs::copy_file(fs::path(defaultRobotDirectory()) / "fiore_mm.limits.json",
                tmp / "fiore_mm.limits.json", fs::copy_options::overwrite_existing);
  rewrite("fiore_mm.camera.json", "\"width\": 480", "\"width\": \"480\"");
  expectError(ErrorCode::kInvalidModel, "depth.width");
  rewrite("fiore_mm.camera.json", "\"frame\": \"camera_depth_optical_frame\"",
          "\"frame\": \"nope\"");
  expectError(ErrorCode::kInvalidModel, "nope");
  fs::remove(tmp / "fiore_mm.camera.json");
  expectError(ErrorCode::kFileNotFound, "fiore_mm.camera.json");
  fs::remove_all(tmp);
}

}  // namespace
}  // namespace fiore::robots
