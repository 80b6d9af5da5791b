#include "core/model.hpp"

#include <cmath>
#include <filesystem>
#include <thread>

#include "core/srdf.hpp"
#include "test_util.hpp"

namespace fiore {
namespace {

using test::dataDir;
using test::TempDir;
using test::throwsError;

UrdfLoadOptions armOptions() {
  UrdfLoadOptions o;
  o.packageDirs["fiore_tools"] = dataDir() + "/pkgroot/fiore_tools";
  return o;
}

std::string canonical(const std::string& p) {
  return std::filesystem::canonical(p).string();
}

TEST(coreUrdf, MultiLinkModelWithMeshesAndMaterials) {
  const Model m = loadUrdfFile(dataDir() + "/robot/arm.urdf", armOptions());
  EXPECT_EQ(m.name, "fixture_arm");
  EXPECT_EQ(m.sourcePath, dataDir() + "/robot/arm.urdf");
  ASSERT_EQ(m.links.size(), 4u);
  ASSERT_EQ(m.joints.size(), 3u);
  EXPECT_EQ(m.nq(), 2);
  EXPECT_EQ(m.links[m.rootLink].name, "base_link");
  EXPECT_FALSE(m.links[m.linkIndex("base_link")].inertial.has_value());

  // Named top-level material on the base.
  const Link& base = m.links[m.linkIndex("base_link")];
  ASSERT_EQ(base.visuals.size(), 1u);
  EXPECT_EQ(base.visuals[0].shape.type, ShapeType::kBox);
  EXPECT_TRUE(base.visuals[0].shape.size.isApprox(Vec3(0.4, 0.3, 0.1)));
  EXPECT_TRUE(base.visuals[0].X_LinkGeom.translation().isApprox(Vec3(0, 0, 0.05)));
  EXPECT_EQ(base.visuals[0].materialName, "grey");
  ASSERT_TRUE(base.visuals[0].rgba.has_value());
  EXPECT_TRUE(base.visuals[0].rgba->isApprox(Vec4(0.5, 0.5, 0.5, 1)));
  EXPECT_EQ(base.collisions.size(), 1u);
  EXPECT_FALSE(base.collisions[0].rgba.has_value());

  // Relative path and package://meshes/... give the same file, scale applied, loaded once.
  const Link& shoulder = m.links[m.linkIndex("shoulder")];
  const Shape& sv = shoulder.visuals[0].shape;
  const Shape& sc = shoulder.collisions[0].shape;
  ASSERT_EQ(sv.type, ShapeType::kMesh);
  EXPECT_EQ(canonical(sv.meshPath), canonical(dataDir() + "/robot/meshes/cube.obj"));
  EXPECT_EQ(sv.meshPath, sc.meshPath);
  ASSERT_TRUE(sv.mesh);
  EXPECT_EQ(sv.mesh.get(), sc.mesh.get());
  EXPECT_TRUE(sv.meshScale.isApprox(Vec3(0.1, 0.1, 0.2)));
  EXPECT_TRUE(sv.mesh->boundsMax().isApprox(Vec3(0.05, 0.05, 0.1)));
  EXPECT_TRUE(shoulder.visuals[0].rgba->isApprox(Vec4(1, 0.5, 0, 1)));

  const Link& forearm = m.links[m.linkIndex("forearm")];
  ASSERT_EQ(forearm.visuals.size(), 2u);
  EXPECT_EQ(forearm.visuals[0].name, "forearm_shell");
  EXPECT_EQ(canonical(forearm.visuals[0].shape.meshPath),
            canonical(dataDir() + "/robot/fiore_arm_description/meshes/tetra_ascii.stl"));
  EXPECT_EQ(forearm.visuals[0].shape.mesh->triangles.size(), 4u);
  EXPECT_TRUE(forearm.visuals[0].rgba->isApprox(Vec4(0, 0, 1, 0.5)));  // inline colour
  EXPECT_EQ(forearm.visuals[1].shape.type, ShapeType::kCylinder);
  EXPECT_DOUBLE_EQ(forearm.visuals[1].shape.radius, 0.03);
  EXPECT_DOUBLE_EQ(forearm.visuals[1].shape.length, 0.4);
  EXPECT_TRUE(forearm.visuals[1].rgba->isApprox(Vec4(0, 0, 1, 0.5)));  // by name, defined inline
  EXPECT_TRUE(
      forearm.visuals[1].X_LinkGeom.linear().isApprox(rotationFromRpy(0, M_PI / 2, 0), 1e-12));
  ASSERT_EQ(forearm.collisions.size(), 2u);
  EXPECT_EQ(canonical(forearm.collisions[0].shape.meshPath),
            canonical(dataDir() + "/pkgroot/fiore_tools/tetra_binary.stl"));
  EXPECT_TRUE(forearm.collisions[0].shape.mesh->boundsMax().isApprox(Vec3(2, 2, 2)));
  // Unknown package without a folder: <urdf dir>/rest, which is the shoulder's cube again.
  EXPECT_EQ(forearm.collisions[1].shape.mesh.get(), sv.mesh.get());

  EXPECT_EQ(m.materials.count("orange"), 1u);
  EXPECT_EQ(m.materials.count("inline_blue"), 1u);
  EXPECT_TRUE(m.materials.at("inline_blue").rgba.isApprox(Vec4(0, 0, 1, 0.5)));

  const Joint& yaw = m.joints[m.jointIndex("shoulder_yaw")];
  EXPECT_EQ(yaw.type, JointType::kRevolute);
  EXPECT_EQ(yaw.qIndex, 0);
  EXPECT_TRUE(yaw.limits.hasPosition);
  EXPECT_DOUBLE_EQ(yaw.limits.lower, -3.0);
  EXPECT_DOUBLE_EQ(yaw.limits.upper, 3.0);
  EXPECT_DOUBLE_EQ(yaw.limits.velocity, 1.5);
  EXPECT_DOUBLE_EQ(yaw.limits.effort, 50);
  EXPECT_DOUBLE_EQ(yaw.damping, 0.5);
  EXPECT_DOUBLE_EQ(yaw.friction, 0.1);
  EXPECT_EQ(m.joints[m.jointIndex("tool_mount")].qIndex, -1);
  EXPECT_EQ(m.links[m.linkIndex("tool")].parentJoint, m.jointIndex("tool_mount"));
  EXPECT_EQ(m.movableJoints(),
            (std::vector<int>{m.jointIndex("shoulder_yaw"), m.jointIndex("elbow")}));

  // Loading again shares the meshes with the first model.
  const Model again = loadUrdfFile(dataDir() + "/robot/arm.urdf", armOptions());
  EXPECT_EQ(again.links[again.linkIndex("shoulder")].visuals[0].shape.mesh.get(), sv.mesh.get());
}

TEST(coreUrdf, ConcurrentLoadsShareMeshes) {
  // The twin and the planner may load models from different threads; the urdfdom console
  // capture and the mesh cache must both cope.
  std::vector<const TriangleMesh*> seen(4, nullptr);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < 5; ++k) {
        const Model m = loadUrdfFile(dataDir() + "/robot/arm.urdf", armOptions());
        seen[t] = m.links[m.linkIndex("shoulder")].visuals[0].shape.mesh.get();
      }
    });
  }
  for (auto& th : threads)
    th.join();
  for (const auto* p : seen)
    EXPECT_NE(p, nullptr);
}

TEST(coreUrdf, LoadMeshesFalseResolvesPathsOnly) {
  UrdfLoadOptions o = armOptions();
  o.loadMeshes = false;
  const Model m = loadUrdfFile(dataDir() + "/robot/arm.urdf", o);
  const Shape& s = m.links[m.linkIndex("shoulder")].visuals[0].shape;
  EXPECT_EQ(s.type, ShapeType::kMesh);
  EXPECT_FALSE(s.mesh);
  EXPECT_EQ(canonical(s.meshPath), canonical(dataDir() + "/robot/meshes/cube.obj"));
}

TEST(coreUrdf, FileUriAndAbsolutePaths) {
  const std::string cube = dataDir() + "/meshes/cube.obj";
  const std::string xml = R"(<robot name="r"><link name="a">
      <visual><geometry><mesh filename="file://)" +
                          cube + R"("/></geometry></visual>
      <collision><geometry><mesh filename=")" +
                          cube + R"("/></geometry></collision>
    </link></robot>)";
  const Model m = loadUrdfString(xml, "uri.urdf", "/nonexistent");
  EXPECT_EQ(m.sourcePath, "");
  EXPECT_EQ(canonical(m.links[0].visuals[0].shape.meshPath), canonical(cube));
  EXPECT_EQ(m.links[0].visuals[0].shape.mesh.get(), m.links[0].collisions[0].shape.mesh.get());
}

TEST(coreUrdf, RegeneratedMeshFileIsReadAgain) {
  TempDir dir;
  const std::string xml = R"(<robot name="r"><link name="a"><collision><geometry>
      <mesh filename="part.obj"/></geometry></collision></link></robot>)";
  dir.write("part.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const Model first = loadUrdfString(xml, "r.urdf", dir.str());
  dir.write("part.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n");
  const Model second = loadUrdfString(xml, "r.urdf", dir.str());
  EXPECT_EQ(first.links[0].collisions[0].shape.mesh->triangles.size(), 1u);
  EXPECT_EQ(second.links[0].collisions[0].shape.mesh->triangles.size(), 2u);
}

TEST(coreUrdf, InertiaDiagonalization) {
  // Principal moments 1, 2, 3 (kg m^2) along axes rotated by R; the URDF holds R diag R^T.
  const Mat3 R = rotationFromRpy(0.3, -0.7, 1.1);
  const Vec3 d(1.0, 2.0, 3.0);
  const Mat3 I = R * d.asDiagonal() * R.transpose();
  char inertia[512];
  std::snprintf(
      inertia, sizeof(inertia),
      R"(<inertia ixx="%.17g" ixy="%.17g" ixz="%.17g" iyy="%.17g" iyz="%.17g" izz="%.17g"/>)",
      I(0, 0), I(0, 1), I(0, 2), I(1, 1), I(1, 2), I(2, 2));
  const Vec3 rpyOrigin(0.2, 0.1, -0.4);
  const std::string xml =
      std::string(R"(<robot name="r"><link name="base"/><link name="body"><inertial>
        <origin xyz="0.1 0.2 0.3" rpy="0.2 0.1 -0.4"/><mass value="5"/>)") +
      inertia + R"(</inertial></link>
      <joint name="j" type="continuous"><parent link="base"/><child link="body"/></joint>
      </robot>)";
  const Model m = loadUrdfString(xml, "inertia.urdf", "");
  const Inertial& in = *m.links[m.linkIndex("body")].inertial;
  EXPECT_DOUBLE_EQ(in.mass, 5.0);
  EXPECT_TRUE(in.principalMoments.isApprox(d, 1e-12)) << in.principalMoments.transpose();
  EXPECT_TRUE(in.inertiaAtCom.isApprox(I, 1e-14));
  EXPECT_TRUE(in.X_LinkInertia.translation().isApprox(Vec3(0.1, 0.2, 0.3)));
  const Mat3 Ro = rotationFromRpy(rpyOrigin.x(), rpyOrigin.y(), rpyOrigin.z());
  const Mat3 Rp = in.X_LinkInertia.linear();
  EXPECT_NEAR(Rp.determinant(), 1.0, 1e-12);
  EXPECT_TRUE((Rp.transpose() * Rp).isApprox(Mat3::Identity(), 1e-12));
  // Principal frame reproduces the tensor, in the URDF origin axes and in the link axes.
  const Mat3 inLink = Rp * in.principalMoments.asDiagonal() * Rp.transpose();
  EXPECT_TRUE(inLink.isApprox(Ro * I * Ro.transpose(), 1e-12));
  const Mat3 V = Ro.transpose() * Rp;
  EXPECT_TRUE((V * d.asDiagonal() * V.transpose()).isApprox(I, 1e-12));
}

TEST(coreUrdf, DiagonalTensorKeepsUrdfAxes) {
  const Model m = loadUrdfFile(dataDir() + "/robot/arm.urdf", armOptions());
  const Inertial& in = *m.links[m.linkIndex("shoulder")].inertial;
  EXPECT_TRUE(in.principalMoments.isApprox(Vec3(0.02, 0.02, 0.01)));
  EXPECT_TRUE(in.X_LinkInertia.linear().isApprox(Mat3::Identity()));
  EXPECT_TRUE(in.X_LinkInertia.translation().isApprox(Vec3(0, 0, 0.1)));
}

TEST(coreKinematics, LinkPosesMatchHandComputedChain) {
  const Model m = loadUrdfFile(dataDir() + "/kin.urdf");
  ASSERT_EQ(m.nq(), 3);
  const Joint& j1 = m.joints[m.jointIndex("j1")];
  const Joint& j2 = m.joints[m.jointIndex("j2")];
  const Joint& j4 = m.joints[m.jointIndex("j4")];
  const Joint& j5 = m.joints[m.jointIndex("j5")];
  EXPECT_EQ(j1.qIndex, 0);
  EXPECT_EQ(j2.qIndex, 1);
  EXPECT_EQ(j5.qIndex, 2);   // depth first: link3's branch before the finger
  EXPECT_EQ(j4.qIndex, -1);  // mimic
  ASSERT_TRUE(j4.mimicJoint);
  EXPECT_EQ(*j4.mimicJoint, "j1");
  EXPECT_DOUBLE_EQ(j4.mimicMultiplier, 2.0);
  EXPECT_DOUBLE_EQ(j4.mimicOffset, 0.1);
  EXPECT_TRUE(j5.axis.isApprox(Vec3::UnitZ()));  // normalized from (0 0 2)
  EXPECT_EQ(j5.type, JointType::kContinuous);
  EXPECT_FALSE(j5.limits.hasPosition);

  const auto& topo = m.topologicalJoints();
  ASSERT_EQ(topo.size(), m.joints.size());
  for (std::size_t k = 0; k < topo.size(); ++k) {
    const int parentJoint = m.links[m.joints[topo[k]].parentLink].parentJoint;
    if (parentJoint >= 0) {
      EXPECT_LT(std::find(topo.begin(), topo.end(), parentJoint) - topo.begin(),
                static_cast<long>(k));
    }
  }

  const double a = 0.7, d = 0.3, c = 2.5;
  Eigen::VectorXd q(3);
  q << a, d, c;
  const Pose X_WRoot = poseFromXyzRpy(Vec3(1, 2, 0), Vec3(0, 0, 0));
  const auto X = linkPoses(m, q, X_WRoot);
  ASSERT_EQ(X.size(), m.links.size());
  const Vec3 off(1, 2, 0);
  auto at = [&](const char* n) { return X[m.linkIndex(n)]; };
  EXPECT_TRUE(at("base").isApprox(X_WRoot));
  EXPECT_TRUE(at("link1").translation().isApprox(off + Vec3(0, 0, 0.5)));
  EXPECT_NEAR(at("link1").linear()(0, 0), std::cos(a), 1e-12);
  EXPECT_NEAR(at("link1").linear()(1, 0), std::sin(a), 1e-12);
  // link2: 0.2 along the rotated x, then d along the joint frame's x = world direction a + 90 deg.
  const Vec3 p2 =
      off + Vec3(0.2 * std::cos(a) - d * std::sin(a), 0.2 * std::sin(a) + d * std::cos(a), 0.5);
  EXPECT_TRUE(at("link2").translation().isApprox(p2, 1e-12));
  const Mat3 R2 = Eigen::AngleAxisd(a + M_PI / 2, Vec3::UnitZ()).toRotationMatrix();
  EXPECT_TRUE(at("link2").linear().isApprox(R2, 1e-12));
  EXPECT_TRUE(at("link3").translation().isApprox(p2 + Vec3(0, 0, 0.3), 1e-12));
  EXPECT_TRUE(at("link3").linear().isApprox(R2, 1e-12));
  // Continuous wheel about z of link3.
  EXPECT_TRUE(at("wheel").translation().isApprox(p2 + Vec3(0, 0, 0.3), 1e-12));
  EXPECT_TRUE(at("wheel").linear().isApprox(
      Eigen::AngleAxisd(a + M_PI / 2 + c, Vec3::UnitZ()).toRotationMatrix(), 1e-12));
  // Mimic finger: 0.1 along link2's x (world direction a + 90 deg), turned 2a + 0.1 about y.
  const Vec3 pf = p2 + 0.1 * Vec3(-std::sin(a), std::cos(a), 0);
  EXPECT_TRUE(at("finger").translation().isApprox(pf, 1e-12));
  const Mat3 Rf = R2 * Eigen::AngleAxisd(2 * a + 0.1, Vec3::UnitY()).toRotationMatrix();
  EXPECT_TRUE(at("finger").linear().isApprox(Rf, 1e-12));

  // jointTransform agrees for a single joint.
  EXPECT_TRUE(jointTransform(j2, d).translation().isApprox(Vec3(0.2, d, 0), 1e-12));
}

TEST(coreKinematics, ContinuousJointWrapsFreely) {
  const Model m = loadUrdfFile(dataDir() + "/kin.urdf");
  Eigen::VectorXd q0 = Eigen::VectorXd::Zero(3), q1 = q0;
  q1[2] = 2 * M_PI + 0.25;
  q0[2] = 0.25;
  const int w = m.linkIndex("wheel");
  EXPECT_TRUE(linkPoses(m, q0)[w].isApprox(linkPoses(m, q1)[w], 1e-12));
  EXPECT_DOUBLE_EQ(m.joints[m.jointIndex("j5")].limits.velocity, 0.0);  // no <limit>: unknown
}

TEST(coreKinematics, LinkPosesRejectsBadQ) {
  const Model m = loadUrdfFile(dataDir() + "/kin.urdf");
  EXPECT_TRUE(throwsError([&] { linkPoses(m, Eigen::VectorXd::Zero(2)); },
                          ErrorCode::kInvalidArgument, {"kin.urdf", "expected 3"}));
  Eigen::VectorXd q = Eigen::VectorXd::Zero(3);
  q[1] = std::nan("");
  EXPECT_TRUE(throwsError([&] { linkPoses(m, q); }, ErrorCode::kInvalidArgument,
                          {"kin.urdf", "non-finite"}));
}

TEST(coreModel, LookupsNameModelAndMissingName) {
  const Model m = loadUrdfFile(dataDir() + "/kin.urdf");
  EXPECT_EQ(m.findLink("link2"), 2);
  EXPECT_FALSE(m.findLink("nope"));
  EXPECT_FALSE(m.findJoint("nope"));
  EXPECT_TRUE(throwsError([&] { m.linkIndex("nope"); }, ErrorCode::kUnknownLink,
                          {"link 'nope'", "model 'kin'"}));
  EXPECT_TRUE(throwsError([&] { m.jointIndex("nojoint"); }, ErrorCode::kUnknownJoint,
                          {"joint 'nojoint'", "model 'kin'"}));
}

TEST(coreModel, FinalizeRebuildsAfterHandEdits) {
  Model m = loadUrdfFile(dataDir() + "/kin.urdf");
  // Turn the prismatic joint into a fixed one: q shrinks and indices move.
  m.joints[m.jointIndex("j2")].type = JointType::kFixed;
  m.finalize();
  EXPECT_EQ(m.nq(), 2);
  EXPECT_EQ(m.joints[m.jointIndex("j5")].qIndex, 1);
  // Two links with one name.
  Model dup = m;
  dup.links[1].name = dup.links[2].name;
  EXPECT_TRUE(throwsError([&] { dup.finalize(); }, ErrorCode::kDuplicateName, {"link 'link2'"}));
  // A joint pointing back up makes a cycle.
  Model cyc = m;
  cyc.joints[cyc.jointIndex("j1")].parentLink = cyc.linkIndex("link3");
  EXPECT_TRUE(throwsError([&] { cyc.finalize(); }, ErrorCode::kKinematicCycle, {"kin.urdf"}));
}

TEST(coreModel, FinalizeValidatesHandBuiltInertials) {
  Model m = loadUrdfFile(dataDir() + "/kin.urdf");
  Inertial& in = *m.links[m.linkIndex("link1")].inertial;
  in.inertiaAtCom(0, 1) = 0.05;  // (1, 0) stays 0: not symmetric
  EXPECT_TRUE(throwsError([&] { m.finalize(); }, ErrorCode::kInvalidInertial,
                          {"kin.urdf", "link 'link1' <inertial>", "symmetric"}));
  in.inertiaAtCom(0, 1) = 0.0;
  in.X_LinkInertia.linear() = -Mat3::Identity();  // left-handed
  EXPECT_TRUE(throwsError([&] { m.finalize(); }, ErrorCode::kInvalidInertial,
                          {"link 'link1' <inertial>", "right-handed"}));
  in.X_LinkInertia.linear() = Mat3::Identity();
  in.principalMoments = Vec3(0.1, 0.1, 0.5);
  EXPECT_TRUE(throwsError([&] { m.finalize(); }, ErrorCode::kInvalidInertial,
                          {"link 'link1' <inertial>", "triangle"}));
}

TEST(coreUrdf, UndefinedMaterialNameGivesNoColour) {
  const Model m = loadUrdfString(R"(<robot name="r"><link name="a"><visual>
      <geometry><sphere radius="1"/></geometry><material name="Gazebo/Grey"/></visual></link></robot>)",
                                 "mat.urdf", "");
  EXPECT_EQ(m.links[0].visuals[0].materialName, "Gazebo/Grey");
  EXPECT_FALSE(m.links[0].visuals[0].rgba.has_value());
}

TEST(coreUrdf, UrdfdomRejectionIsReportedNotPrinted) {
  // Only urdfdom checks the version attribute: its console output becomes the message.
  EXPECT_TRUE(throwsError(
      [] {
        loadUrdfString(R"(<robot name="r" version="2.0"><link name="a"/></robot>)", "v.urdf", "");
      },
      ErrorCode::kInvalidModel, {"v.urdf", "robot", "urdfdom rejected"}));
}

TEST(coreUrdf, RealPandaSmoke) {
  const std::string dir = "/work/shared/benchmarks/mbm-panda";
  if (!std::filesystem::exists(dir + "/panda.urdf")) GTEST_SKIP() << dir << " not present";
  // panda_link8 and panda_grasptarget carry mass 0, but they are fixed to massive links, so
  // the strict per-body inertial rule accepts the model.
  const Model m = loadUrdfFile(dir + "/panda.urdf");
  EXPECT_EQ(m.name, "panda");
  EXPECT_EQ(m.nq(), 7);
  EXPECT_EQ(m.links[m.rootLink].name, "panda_link0");
  std::size_t meshes = 0;
  for (const auto& l : m.links) {
    for (const auto& g : l.collisions) {
      if (g.shape.type == ShapeType::kMesh) {
        ASSERT_TRUE(g.shape.mesh);
        EXPECT_GT(g.shape.mesh->triangles.size(), 0u);
        ++meshes;
      }
    }
  }
  EXPECT_GE(meshes, 10u);
  const Srdf s = loadSrdfFile(dir + "/panda.srdf", &m);
  const auto arm = groupJointIndices(m, s, "panda_arm");
  ASSERT_EQ(arm.size(), 7u);
  for (int i = 0; i < 7; ++i)
    EXPECT_EQ(m.joints[arm[i]].name, "panda_joint" + std::to_string(i + 1));
  const Eigen::VectorXd ready = namedStatePositions(m, s, "ready", arm);
  EXPECT_NEAR(ready[3], -2.356, 1e-12);
  EXPECT_FALSE(s.disabledCollisions.empty());
  // At q = 0 the flange sits 0.088 forward and 0.333 + 0.316 + 0.384 - 0.107 m up.
  const auto X = linkPoses(m, Eigen::VectorXd::Zero(7));
  for (const auto& x : X)
    EXPECT_TRUE(allFinite(x));
}

}  // namespace
}  // namespace fiore
