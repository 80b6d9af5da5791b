#include "core/srdf.hpp"

#include "test_util.hpp"

namespace fiore {
namespace {

using test::dataDir;
using test::throwsError;

class coreSrdf : public ::testing::Test {
 protected:
  void SetUp() override { model = loadUrdfFile(dataDir() + "/kin.urdf"); }
  std::string srdf(const std::string& body) { return "<robot name=\"kin\">" + body + "</robot>"; }
  void load(const std::string& body) { loadSrdfString(srdf(body), "bad.srdf", &model); }
  Model model;
};

TEST_F(coreSrdf, ParsesEverySection) {
  const Srdf s = loadSrdfFile(dataDir() + "/kin.srdf", &model);
  EXPECT_EQ(s.robotName, "kin");
  ASSERT_EQ(s.groups.size(), 4u);
  const PlanningGroup* arm = s.findGroup("arm");
  ASSERT_NE(arm, nullptr);
  ASSERT_EQ(arm->chains.size(), 1u);
  EXPECT_EQ(arm->chains[0], (std::pair<std::string, std::string>{"base", "link3"}));
  EXPECT_EQ(s.findGroup("all")->subgroups, (std::vector<std::string>{"wheel", "arm", "finger"}));
  EXPECT_EQ(s.findGroup("finger")->links, std::vector<std::string>{"finger"});
  EXPECT_EQ(s.findGroup("nope"), nullptr);

  ASSERT_EQ(s.namedStates.size(), 2u);
  EXPECT_EQ(s.findState("home")->group, "arm");
  EXPECT_EQ(s.findState("home", "wheel")->jointValues.at("j5"), -1.0);
  EXPECT_EQ(s.findState("home", "finger"), nullptr);
  ASSERT_EQ(s.endEffectors.size(), 1u);
  EXPECT_EQ(s.endEffectors[0].name, "gripper");
  EXPECT_EQ(s.endEffectors[0].parentLink, "link3");
  EXPECT_EQ(s.endEffectors[0].group, "finger");
  EXPECT_EQ(s.endEffectors[0].parentGroup, "arm");
  ASSERT_EQ(s.disabledCollisions.size(), 2u);
  EXPECT_EQ(s.disabledCollisions[1].link1, "link2");
  EXPECT_EQ(s.disabledCollisions[1].link2, "finger");
  EXPECT_EQ(s.disabledCollisions[1].reason, "Never");
  EXPECT_EQ(s.passiveJoints, std::vector<std::string>{"j4"});
}

TEST_F(coreSrdf, GroupJointIndices) {
  const Srdf s = loadSrdfFile(dataDir() + "/kin.srdf", &model);
  const int j1 = model.jointIndex("j1"), j2 = model.jointIndex("j2"), j5 = model.jointIndex("j5");
  // Chain root -> tip: the fixed j3 is dropped.
  EXPECT_EQ(groupJointIndices(model, s, "arm"), (std::vector<int>{j1, j2}));
  EXPECT_EQ(groupJointIndices(model, s, "wheel"), std::vector<int>{j5});
  // The finger link's parent joint is a mimic (and passive): no independent joint.
  EXPECT_TRUE(groupJointIndices(model, s, "finger").empty());
  // Subgroups listed wheel-first still come out in tree order.
  EXPECT_EQ(groupJointIndices(model, s, "all"), (std::vector<int>{j1, j2, j5}));
  EXPECT_TRUE(throwsError([&] { groupJointIndices(model, s, "legs"); }, ErrorCode::kUnknownGroup,
                          {"kin.urdf", "group 'legs'"}));
}

TEST_F(coreSrdf, NamedStatePositions) {
  const Srdf s = loadSrdfFile(dataDir() + "/kin.srdf", &model);
  const auto arm = groupJointIndices(model, s, "arm");
  const Eigen::VectorXd q = namedStatePositions(model, s, "home", arm);
  ASSERT_EQ(q.size(), 2);
  EXPECT_DOUBLE_EQ(q[0], 0.5);
  EXPECT_DOUBLE_EQ(q[1], 0.25);
  // "home" exists for two groups: the one covering the wheel joint is chosen.
  EXPECT_DOUBLE_EQ(namedStatePositions(model, s, "home", {model.jointIndex("j5")})[0], -1.0);
  EXPECT_TRUE(throwsError([&] { namedStatePositions(model, s, "away", arm); },
                          ErrorCode::kInvalidArgument, {"group_state 'away'"}));
  const auto all = groupJointIndices(model, s, "all");
  EXPECT_TRUE(throwsError([&] { namedStatePositions(model, s, "home", all); },
                          ErrorCode::kInvalidArgument, {"group_state 'home'", "j5"}));
}

TEST_F(coreSrdf, WithoutModelOnlyGroupsAreChecked) {
  const Srdf s =
      loadSrdfString(srdf("<group name=\"g\"><joint name=\"whatever\"/></group>"), "x.srdf");
  EXPECT_EQ(s.groups.size(), 1u);
  EXPECT_TRUE(throwsError(
      [&] { loadSrdfString(srdf("<group name=\"g\"><group name=\"h\"/></group>"), "x.srdf"); },
      ErrorCode::kUnknownGroup, {"x.srdf", "group 'g'", "'h'"}));
}

TEST_F(coreSrdf, FileNotFound) {
  EXPECT_TRUE(throwsError([] { loadSrdfFile("/nonexistent/x.srdf"); }, ErrorCode::kFileNotFound,
                          {"/nonexistent/x.srdf"}));
}

TEST_F(coreSrdf, BadXml) {
  EXPECT_TRUE(throwsError(
      [&] { loadSrdfString("<robot name=\"kin\">\n<group name=\"a\">\n</robot>", "bad.srdf"); },
      ErrorCode::kParseError, {"bad.srdf", "line ", "malformed XML"}));
}

TEST_F(coreSrdf, UnknownLinkInChain) {
  EXPECT_TRUE(throwsError(
      [&] { load("<group name=\"arm\"><chain base_link=\"base\" tip_link=\"hand\"/></group>"); },
      ErrorCode::kUnknownLink, {"bad.srdf", "group 'arm' <chain base -> hand>", "'hand'"}));
}

TEST_F(coreSrdf, ChainTipNotBelowBase) {
  EXPECT_TRUE(throwsError(
      [&] { load("<group name=\"arm\"><chain base_link=\"link3\" tip_link=\"link1\"/></group>"); },
      ErrorCode::kInvalidModel, {"bad.srdf", "group 'arm' <chain link3 -> link1>", "not below"}));
}

TEST_F(coreSrdf, UnknownJointInGroup) {
  EXPECT_TRUE(throwsError([&] { load("<group name=\"arm\"><joint name=\"j9\"/></group>"); },
                          ErrorCode::kUnknownJoint, {"bad.srdf", "group 'arm' <joint 'j9'>"}));
}

TEST_F(coreSrdf, UnknownLinkInGroup) {
  EXPECT_TRUE(throwsError([&] { load("<group name=\"arm\"><link name=\"l9\"/></group>"); },
                          ErrorCode::kUnknownLink, {"bad.srdf", "group 'arm' <link 'l9'>"}));
}

TEST_F(coreSrdf, UnknownSubgroup) {
  EXPECT_TRUE(throwsError([&] { load("<group name=\"all\"><group name=\"legs\"/></group>"); },
                          ErrorCode::kUnknownGroup, {"bad.srdf", "group 'all' <group 'legs'>"}));
}

TEST_F(coreSrdf, SubgroupLoop) {
  EXPECT_TRUE(throwsError(
      [&] {
        load(
            "<group name=\"a\"><group name=\"b\"/></group><group name=\"b\"><group "
            "name=\"a\"/></group>");
      },
      ErrorCode::kInvalidModel, {"bad.srdf", "group 'a'", "loop"}));
}

TEST_F(coreSrdf, DuplicateGroup) {
  EXPECT_TRUE(throwsError([&] { load("<group name=\"a\"/><group name=\"a\"/>"); },
                          ErrorCode::kDuplicateName, {"bad.srdf", "group 'a'"}));
}

TEST_F(coreSrdf, StateOfUnknownGroup) {
  EXPECT_TRUE(throwsError(
      [&] {
        load(
            "<group_state name=\"home\" group=\"legs\"><joint name=\"j1\" "
            "value=\"0\"/></group_state>");
      },
      ErrorCode::kUnknownGroup, {"bad.srdf", "group_state 'home'", "'legs'"}));
}

TEST_F(coreSrdf, StateWithUnknownJointOrBadValue) {
  const std::string g = "<group name=\"arm\"><joint name=\"j1\"/></group>";
  EXPECT_TRUE(throwsError(
      [&] {
        load(g +
             "<group_state name=\"home\" group=\"arm\"><joint name=\"j9\" "
             "value=\"0\"/></group_state>");
      },
      ErrorCode::kUnknownJoint, {"bad.srdf", "group_state 'home' joint 'j9'"}));
  EXPECT_TRUE(throwsError(
      [&] {
        load(g +
             "<group_state name=\"home\" group=\"arm\"><joint name=\"j1\" "
             "value=\"up\"/></group_state>");
      },
      ErrorCode::kParseError, {"bad.srdf", "group_state 'home' joint 'j1'", "not a number"}));
}

TEST_F(coreSrdf, DisabledCollisionWithUnknownLink) {
  EXPECT_TRUE(throwsError(
      [&] { load("<disable_collisions link1=\"base\" link2=\"ghost\" reason=\"Never\"/>"); },
      ErrorCode::kUnknownLink, {"bad.srdf", "disable_collisions (base, ghost)", "'ghost'"}));
}

TEST_F(coreSrdf, EndEffectorWithUnknownParts) {
  const std::string g = "<group name=\"hand\"><link name=\"finger\"/></group>";
  EXPECT_TRUE(throwsError(
      [&] { load(g + "<end_effector name=\"ee\" parent_link=\"palm\" group=\"hand\"/>"); },
      ErrorCode::kUnknownLink, {"bad.srdf", "end_effector 'ee'", "'palm'"}));
  EXPECT_TRUE(throwsError(
      [&] { load(g + "<end_effector name=\"ee\" parent_link=\"link3\" group=\"claw\"/>"); },
      ErrorCode::kUnknownGroup, {"bad.srdf", "end_effector 'ee'", "'claw'"}));
}

TEST_F(coreSrdf, PassiveJointUnknown) {
  EXPECT_TRUE(throwsError([&] { load("<passive_joint name=\"jx\"/>"); }, ErrorCode::kUnknownJoint,
                          {"bad.srdf", "passive_joint 'jx'"}));
}

TEST_F(coreSrdf, MissingAttribute) {
  EXPECT_TRUE(throwsError([&] { load("<group name=\"arm\"><chain base_link=\"base\"/></group>"); },
                          ErrorCode::kInvalidModel,
                          {"bad.srdf", "group 'arm' <chain>", "tip_link"}));
}

}  // namespace
}  // namespace fiore
