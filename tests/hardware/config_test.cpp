#include <gtest/gtest.h>

#include "core/error.hpp"
#include "hardware/ros/ros_config.hpp"

namespace fiore::hardware {
namespace {

ErrorCode codeOf(const std::string& text) {
  try {
    parseRosConfig(text, "test.json");
  } catch (const Error& e) {
    return e.code();
  }
  ADD_FAILURE() << "no error for " << text;
  return ErrorCode::kInternal;
}

TEST(RosConfig, ShippedKortexConfigMatchesTheDefaults) {
  const RosConfig d;
  const RosConfig c = loadRosConfig(defaultRosConfigDirectory() + "/kortex_mpo500.json");
  EXPECT_EQ(c.armAction, d.armAction);
  EXPECT_EQ(c.armAction, "/my_gen3/gen3_joint_trajectory_controller/follow_joint_trajectory");
  EXPECT_EQ(c.jointStates, d.jointStates);
  EXPECT_EQ(c.gripperAction, d.gripperAction);
  EXPECT_EQ(c.gripperJoints, d.gripperJoints);
  EXPECT_EQ(c.cmdVel, "/cmd_vel");
  EXPECT_EQ(c.odom, "/odom");
  EXPECT_EQ(c.scan, "/scan");
  EXPECT_DOUBLE_EQ(c.baseCommandTimeout, d.baseCommandTimeout);
  EXPECT_DOUBLE_EQ(c.goalTimeTolerance, d.goalTimeTolerance);
}

TEST(RosConfig, OverridesOnlyTheGivenKeys) {
  const RosConfig c = parseRosConfig(
      R"({"arm_action": "/arm/fjt", "base_command_timeout": 0.2, "gripper_joints": ["g"],
          "_comment": "ignored"})",
      "t");
  EXPECT_EQ(c.armAction, "/arm/fjt");
  EXPECT_DOUBLE_EQ(c.baseCommandTimeout, 0.2);
  EXPECT_EQ(c.gripperJoints, std::vector<std::string>{"g"});
  EXPECT_EQ(c.cmdVel, RosConfig{}.cmdVel);
}

TEST(RosConfig, RejectsMalformedInputWithSpecificErrors) {
  EXPECT_EQ(codeOf("{"), ErrorCode::kParseError);
  EXPECT_EQ(codeOf("[]"), ErrorCode::kInvalidSpec);
  EXPECT_EQ(codeOf(R"({"arm_acton": "/x"})"), ErrorCode::kInvalidSpec);
  EXPECT_EQ(codeOf(R"({"arm_action": 3})"), ErrorCode::kInvalidSpec);
  EXPECT_EQ(codeOf(R"({"arm_action": ""})"), ErrorCode::kInvalidSpec);
  EXPECT_EQ(codeOf(R"({"state_timeout": -1})"), ErrorCode::kInvalidSpec);
  EXPECT_EQ(codeOf(R"({"state_timeout": 0})"), ErrorCode::kInvalidSpec);
  EXPECT_EQ(codeOf(R"({"velocity_scale": 1.5})"), ErrorCode::kInvalidSpec);
  EXPECT_EQ(codeOf(R"({"gripper_joints": []})"), ErrorCode::kInvalidSpec);
  EXPECT_EQ(codeOf(R"({"gripper_joints": [1]})"), ErrorCode::kInvalidSpec);
  try {
    parseRosConfig(R"({"odom_topic": "/o"})", "my.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("my.json"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("odom_topic"), std::string::npos);
  }
  EXPECT_THROW(loadRosConfig("/nonexistent/ros.json"), Error);
}

}  // namespace
}  // namespace fiore::hardware
