// One test per malformed-URDF case: the specific ErrorCode, and what() naming the source file
// and the offending element.
#include "core/model.hpp"

#include "test_util.hpp"

namespace fiore {
namespace {

using test::dataDir;
using test::TempDir;
using test::throwsError;

const std::string kInertial =
    R"(<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>)";
const std::string kLimit = R"(<limit lower="-1" upper="1" effort="1" velocity="1"/>)";

std::string link(const std::string& name, const std::string& body = kInertial) {
  return "<link name=\"" + name + "\">" + body + "</link>\n";
}
std::string joint(const std::string& name, const std::string& type, const std::string& parent,
                  const std::string& child, const std::string& body = kLimit) {
  return "<joint name=\"" + name + "\" type=\"" + type + "\"><parent link=\"" + parent +
         "\"/><child link=\"" + child + "\"/>" + body + "</joint>\n";
}
std::string robot(const std::string& body) {
  return "<robot name=\"bad\">\n" + body + "</robot>\n";
}

// A two-link arm whose second link/joint the cases below vary.
std::string arm(const std::string& forearm, const std::string& elbowType = "revolute",
                const std::string& elbowBody = kLimit) {
  return robot(link("base", "") + "<link name=\"forearm\">" + forearm + "</link>\n" +
               joint("elbow", elbowType, "base", "forearm", elbowBody));
}

void load(const std::string& xml, const std::string& source = "bad.urdf",
          const UrdfLoadOptions& o = {}) {
  loadUrdfString(xml, source, dataDir(), o);
}

TEST(coreUrdfErrors, FileNotFound) {
  EXPECT_TRUE(throwsError([] { loadUrdfFile("/nonexistent/robot.urdf"); }, ErrorCode::kFileNotFound,
                          {"/nonexistent/robot.urdf"}));
}

TEST(coreUrdfErrors, BadXmlGivesLine) {
  TempDir dir;
  const auto p = dir.write("broken.urdf", "<robot name=\"r\">\n<link name=\"a\">\n</robot>\n");
  EXPECT_TRUE(throwsError([&] { loadUrdfFile(p); }, ErrorCode::kParseError,
                          {"broken.urdf", "line ", "malformed XML"}));
}

TEST(coreUrdfErrors, RootIsNotRobot) {
  EXPECT_TRUE(throwsError([] { load("<model name=\"x\"/>"); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "robot", "<model>"}));
}

TEST(coreUrdfErrors, JointNamesMissingParentLink) {
  const auto xml =
      robot(link("base", "") + link("forearm") + joint("elbow", "revolute", "basee", "forearm"));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kUnknownLink,
                          {"bad.urdf", "joint 'elbow'", "parent link 'basee'"}));
}

TEST(coreUrdfErrors, JointNamesMissingChildLink) {
  const auto xml = robot(link("base", "") + joint("elbow", "revolute", "base", "forearm"));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kUnknownLink,
                          {"bad.urdf", "joint 'elbow'", "child link 'forearm'"}));
}

TEST(coreUrdfErrors, LinkWithTwoParents) {
  const auto xml =
      robot(link("base", "") + link("a") + link("b") + joint("ja", "revolute", "base", "a") +
            joint("jb", "revolute", "base", "b") + joint("again", "revolute", "a", "b"));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kKinematicCycle,
                          {"bad.urdf", "link 'b'", "two parent joints"}));
}

TEST(coreUrdfErrors, CycleWithoutRoot) {
  const auto xml = robot(link("a") + link("b") + joint("ab", "revolute", "a", "b") +
                         joint("ba", "revolute", "b", "a"));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kKinematicCycle,
                          {"bad.urdf", "robot", "no root link"}));
}

TEST(coreUrdfErrors, CycleBesideTheRoot) {
  const auto xml = robot(link("base", "") + link("a") + link("b") + link("c") +
                         joint("ja", "revolute", "base", "a") + joint("bc", "revolute", "b", "c") +
                         joint("cb", "revolute", "c", "b"));
  EXPECT_TRUE(
      throwsError([&] { load(xml); }, ErrorCode::kKinematicCycle, {"bad.urdf", "link '", "cycle"}));
}

TEST(coreUrdfErrors, TwoRoots) {
  const auto xml = robot(link("base", "") + link("island", ""));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kKinematicCycle,
                          {"bad.urdf", "'base', 'island'", "no single root"}));
}

TEST(coreUrdfErrors, JointToItself) {
  const auto xml = robot(link("base") + joint("loop", "fixed", "base", "base", ""));
  EXPECT_TRUE(
      throwsError([&] { load(xml); }, ErrorCode::kKinematicCycle, {"bad.urdf", "joint 'loop'"}));
}

TEST(coreUrdfErrors, DuplicateLink) {
  const auto xml = robot(link("base", "") + link("base", ""));
  EXPECT_TRUE(
      throwsError([&] { load(xml); }, ErrorCode::kDuplicateName, {"bad.urdf", "link 'base'"}));
}

TEST(coreUrdfErrors, DuplicateJoint) {
  const auto xml = robot(link("base", "") + link("a") + link("b") +
                         joint("j", "revolute", "base", "a") + joint("j", "revolute", "a", "b"));
  EXPECT_TRUE(
      throwsError([&] { load(xml); }, ErrorCode::kDuplicateName, {"bad.urdf", "joint 'j'"}));
}

TEST(coreUrdfErrors, DuplicateMaterial) {
  const auto xml = robot(R"(<material name="m"><color rgba="1 0 0 1"/></material>
      <material name="m"><color rgba="0 1 0 1"/></material>)" +
                         link("base", ""));
  EXPECT_TRUE(
      throwsError([&] { load(xml); }, ErrorCode::kDuplicateName, {"bad.urdf", "material 'm'"}));
}

TEST(coreUrdfErrors, MissingInertialOnMovingLink) {
  EXPECT_TRUE(throwsError([] { load(arm("")); }, ErrorCode::kMissingInertial,
                          {"bad.urdf", "link 'forearm'", "joint 'elbow'"}));
  UrdfLoadOptions relaxed;
  relaxed.requireInertials = false;
  EXPECT_NO_THROW(load(arm(""), "bad.urdf", relaxed));
  // A link fixed to the root does not move: no inertial needed.
  EXPECT_NO_THROW(load(arm("", "fixed", "")));
}

TEST(coreUrdfErrors, MassPerRigidBodyNotPerLink) {
  // A massless frame link fixed below a massive moving link (tool0, optical frames) is fine:
  // physics needs mass per rigid body.
  EXPECT_NO_THROW(load(robot(link("base", "") + link("forearm") + link("tool", "") +
                             joint("elbow", "revolute", "base", "forearm") +
                             joint("mount", "fixed", "forearm", "tool", ""))));
  // A moving body where neither the link nor the links fixed to it carry an inertial is not;
  // the error names the body's head link and the joint that moves it.
  const auto xml = robot(link("base", "") + link("forearm", "") + link("tool", "") +
                         joint("elbow", "revolute", "base", "forearm") +
                         joint("mount", "fixed", "forearm", "tool", ""));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kMissingInertial,
                          {"bad.urdf", "link 'forearm'", "elbow", "fixed to it"}));
  // The mass may sit on a link fixed below the head.
  EXPECT_NO_THROW(load(robot(link("base", "") + link("forearm", "") + link("tool") +
                             joint("elbow", "revolute", "base", "forearm") +
                             joint("mount", "fixed", "forearm", "tool", ""))));
}

TEST(coreUrdfErrors, ZeroMassOnMovingLink) {
  const auto in =
      R"(<inertial><mass value="0"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>)";
  EXPECT_TRUE(throwsError([&] { load(arm(in)); }, ErrorCode::kInvalidInertial,
                          {"bad.urdf", "link 'forearm'", "zero mass"}));
  EXPECT_NO_THROW(load(arm(in, "fixed", "")));
}

TEST(coreUrdfErrors, NegativeMassAnywhere) {
  const auto in =
      R"(<inertial><mass value="-1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>)";
  const auto xml = robot(link("base", in));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kInvalidInertial,
                          {"bad.urdf", "link 'base' <inertial>", "negative mass"}));
  UrdfLoadOptions relaxed;
  relaxed.requireInertials = false;
  EXPECT_TRUE(throwsError([&] { load(xml, "bad.urdf", relaxed); }, ErrorCode::kInvalidInertial,
                          {"link 'base' <inertial>"}));
}

TEST(coreUrdfErrors, TensorNotPositiveDefinite) {
  // Eigenvalues of [[1, 2], [2, 1]] are 3 and -1.
  const auto in =
      R"(<inertial><mass value="1"/><inertia ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>)";
  EXPECT_TRUE(throwsError([&] { load(arm(in)); }, ErrorCode::kInvalidInertial,
                          {"bad.urdf", "link 'forearm' <inertial>", "positive definite"}));
  const auto zero =
      R"(<inertial><mass value="1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>)";
  EXPECT_TRUE(throwsError([&] { load(arm(zero)); }, ErrorCode::kInvalidInertial,
                          {"link 'forearm' <inertial>", "positive definite"}));
}

TEST(coreUrdfErrors, TensorViolatesTriangleInequality) {
  const auto in =
      R"(<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.5"/></inertial>)";
  EXPECT_TRUE(throwsError([&] { load(arm(in)); }, ErrorCode::kInvalidInertial,
                          {"bad.urdf", "link 'forearm' <inertial>", "triangle inequality"}));
}

TEST(coreUrdfErrors, InertialWithoutMassOrInertia) {
  EXPECT_TRUE(throwsError(
      [] {
        load(
            arm("<inertial><inertia ixx=\"1\" ixy=\"0\" ixz=\"0\" iyy=\"1\" iyz=\"0\" "
                "izz=\"1\"/></inertial>"));
      },
      ErrorCode::kInvalidInertial, {"link 'forearm' <inertial>", "<mass>"}));
  EXPECT_TRUE(throwsError([] { load(arm("<inertial><mass value=\"1\"/></inertial>")); },
                          ErrorCode::kInvalidInertial, {"link 'forearm' <inertial>", "<inertia>"}));
}

TEST(coreUrdfErrors, NonFiniteInertia) {
  const auto in =
      R"(<inertial><mass value="1"/><inertia ixx="inf" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>)";
  EXPECT_TRUE(throwsError([&] { load(arm(in)); }, ErrorCode::kInvalidInertial,
                          {"bad.urdf", "link 'forearm' <inertial>", "not finite"}));
}

TEST(coreUrdfErrors, NonFiniteOrigin) {
  const auto xml = arm(kInertial, "revolute", R"(<origin xyz="0 nan 0"/>)" + kLimit);
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "joint 'elbow'", "not finite"}));
}

TEST(coreUrdfErrors, NotANumber) {
  const auto xml = arm(kInertial, "revolute", R"(<origin xyz="0 zero 0"/>)" + kLimit);
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kParseError,
                          {"bad.urdf", "joint 'elbow'", "'zero' is not a number"}));
  const auto few = arm(kInertial, "revolute", R"(<origin rpy="0 0"/>)" + kLimit);
  EXPECT_TRUE(throwsError([&] { load(few); }, ErrorCode::kParseError,
                          {"bad.urdf", "joint 'elbow'", "3 number"}));
}

TEST(coreUrdfErrors, MissingMeshFile) {
  const auto xml = robot(link(
      "base",
      R"(<visual><geometry><mesh filename="package://nowhere/gone.stl"/></geometry></visual>)"));
  EXPECT_TRUE(throwsError(
      [&] { load(xml); }, ErrorCode::kUnknownMesh,
      {"bad.urdf", "link 'base' <visual #0>", "package://nowhere/gone.stl", "not found"}));
}

TEST(coreUrdfErrors, UnsupportedMeshExtension) {
  const auto xml = robot(link(
      "base", R"(<collision><geometry><mesh filename="meshes/cube.dae"/></geometry></collision>)"));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kUnknownMesh,
                          {"bad.urdf", "link 'base' <collision #0>", ".dae"}));
}

TEST(coreUrdfErrors, UnsupportedUriScheme) {
  const auto xml = robot(
      link("base",
           R"(<collision><geometry><mesh filename="http://x.org/a.stl"/></geometry></collision>)"));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kUnknownMesh,
                          {"bad.urdf", "link 'base' <collision #0>", "URI scheme"}));
}

TEST(coreUrdfErrors, MalformedMeshContentNamesUrdfElementAndMeshLine) {
  TempDir dir;
  dir.write("m/broken.obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\n");
  const auto p = dir.write(
      "r.urdf",
      robot(link("base",
                 R"(<visual><geometry><mesh filename="m/broken.obj"/></geometry></visual>)")));
  EXPECT_TRUE(throwsError([&] { loadUrdfFile(p); }, ErrorCode::kParseError,
                          {"r.urdf", "link 'base' <visual #0>", "broken.obj", "line 3"}));
}

TEST(coreUrdfErrors, RevoluteWithoutLimit) {
  EXPECT_TRUE(throwsError([] { load(arm(kInertial, "revolute", "")); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "joint 'elbow'", "without <limit>"}));
  EXPECT_TRUE(throwsError([] { load(arm(kInertial, "prismatic", "<axis xyz=\"1 0 0\"/>")); },
                          ErrorCode::kInvalidModel, {"joint 'elbow'", "without <limit>"}));
}

TEST(coreUrdfErrors, LowerAboveUpper) {
  const auto xml =
      arm(kInertial, "revolute", R"(<limit lower="1" upper="-1" effort="1" velocity="1"/>)");
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "joint 'elbow' <limit>", "above upper"}));
}

TEST(coreUrdfErrors, NonPositiveVelocity) {
  const auto zero =
      arm(kInertial, "revolute", R"(<limit lower="-1" upper="1" effort="1" velocity="0"/>)");
  EXPECT_TRUE(throwsError([&] { load(zero); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "joint 'elbow' <limit>", "velocity must be positive"}));
  const auto missing = arm(kInertial, "revolute", R"(<limit lower="-1" upper="1" effort="1"/>)");
  EXPECT_TRUE(throwsError([&] { load(missing); }, ErrorCode::kInvalidModel,
                          {"joint 'elbow' <limit>", "'velocity'"}));
  const auto continuous = arm(kInertial, "continuous", R"(<limit effort="1" velocity="-2"/>)");
  EXPECT_TRUE(throwsError([&] { load(continuous); }, ErrorCode::kInvalidModel,
                          {"joint 'elbow' <limit>", "velocity"}));
}

TEST(coreUrdfErrors, ZeroAxis) {
  const auto xml = arm(kInertial, "revolute", "<axis xyz=\"0 0 0\"/>" + kLimit);
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "joint 'elbow'", "axis is zero"}));
}

TEST(coreUrdfErrors, BadCalibration) {
  const auto xml = arm(kInertial, "revolute", kLimit + "<calibration rising=\"x\"/>");
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kParseError,
                          {"bad.urdf", "joint 'elbow' <calibration>", "'x' is not a number"}));
}

TEST(coreUrdfErrors, UnknownJointType) {
  EXPECT_TRUE(throwsError([] { load(arm(kInertial, "spherical")); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "joint 'elbow'", "spherical"}));
}

TEST(coreUrdfErrors, MimicOfUnknownJoint) {
  const auto xml = arm(kInertial, "revolute", kLimit + "<mimic joint=\"shoulder\"/>");
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kUnknownJoint,
                          {"bad.urdf", "joint 'elbow' <mimic>", "shoulder"}));
}

TEST(coreUrdfErrors, MimicLoop) {
  const auto xml = robot(link("base", "") + link("a") + link("b") +
                         joint("ja", "revolute", "base", "a", kLimit + "<mimic joint=\"jb\"/>") +
                         joint("jb", "revolute", "a", "b", kLimit + "<mimic joint=\"ja\"/>"));
  EXPECT_TRUE(
      throwsError([&] { load(xml); }, ErrorCode::kInvalidModel, {"bad.urdf", "<mimic>", "loop"}));
}

TEST(coreUrdfErrors, UnknownGeometry) {
  const auto xml = robot(
      link("base", "<visual><geometry><capsule radius=\"1\" length=\"1\"/></geometry></visual>"));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "link 'base' <visual #0>", "<capsule>"}));
}

TEST(coreUrdfErrors, NonPositiveShapeSize) {
  const auto xml =
      robot(link("base", "<collision><geometry><box size=\"1 0 1\"/></geometry></collision>"));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "link 'base' <collision #0>", "positive"}));
}

TEST(coreUrdfErrors, ColourOutOfRange) {
  const auto xml =
      robot("<material name=\"m\"><color rgba=\"2 0 0 1\"/></material>" + link("base", ""));
  EXPECT_TRUE(throwsError([&] { load(xml); }, ErrorCode::kInvalidModel,
                          {"bad.urdf", "material 'm'", "[0, 1]"}));
}

TEST(coreUrdfErrors, RobotWithoutName) {
  EXPECT_TRUE(throwsError([] { load("<robot><link name=\"a\"/></robot>"); },
                          ErrorCode::kInvalidModel, {"bad.urdf", "robot", "no name"}));
}

}  // namespace
}  // namespace fiore
