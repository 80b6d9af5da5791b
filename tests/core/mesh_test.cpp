#include "core/mesh.hpp"

#include <Eigen/Geometry>
#include <cstring>

#include "test_util.hpp"

namespace fiore {
namespace {

using test::dataDir;
using test::TempDir;
using test::throwsError;

// Signed volume of a closed mesh: positive when the triangles wind outward.
double signedVolume(const TriangleMesh& m) {
  double v = 0.0;
  for (const auto& t : m.triangles) {
    v += m.vertices[t[0]].dot(m.vertices[t[1]].cross(m.vertices[t[2]])) / 6.0;
  }
  return v;
}

TEST(coreMesh, ObjAllFaceFormsNegativeIndicesAndFans) {
  const auto mesh = loadMesh(dataDir() + "/meshes/cube.obj");
  EXPECT_EQ(mesh->vertices.size(), 8u);
  EXPECT_EQ(mesh->triangles.size(), 12u);  // six quads, fan-triangulated
  EXPECT_NEAR(signedVolume(*mesh), 1.0, 1e-12);
  EXPECT_TRUE(mesh->boundsMin().isApprox(Eigen::Vector3d(-0.5, -0.5, -0.5)));
  EXPECT_TRUE(mesh->boundsMax().isApprox(Eigen::Vector3d(0.5, 0.5, 0.5)));
  EXPECT_EQ(mesh->sourcePath, dataDir() + "/meshes/cube.obj");
}

TEST(coreMesh, ScaleMultipliesVerticesAndMirroringKeepsOutwardWinding) {
  const auto scaled = loadMesh(dataDir() + "/meshes/cube.obj", {2, 3, 4});
  EXPECT_TRUE(scaled->boundsMax().isApprox(Eigen::Vector3d(1.0, 1.5, 2.0)));
  EXPECT_NEAR(signedVolume(*scaled), 24.0, 1e-9);
  const auto mirrored = loadMesh(dataDir() + "/meshes/cube.obj", {-1, 1, 1});
  EXPECT_NEAR(signedVolume(*mirrored), 1.0, 1e-12);
}

TEST(coreMesh, AsciiStl) {
  const auto mesh = loadMesh(dataDir() + "/meshes/tetra_ascii.stl");
  EXPECT_EQ(mesh->triangles.size(), 4u);
  EXPECT_EQ(mesh->vertices.size(), 4u);  // identical corners are welded
  EXPECT_NEAR(signedVolume(*mesh), 1.0 / 6.0, 1e-12);
}

TEST(coreMesh, BinaryStlDetectedBySizeEvenWithSolidHeader) {
  const std::string path = dataDir() + "/meshes/tetra_binary.stl";
  const auto mesh = loadMesh(path);
  EXPECT_EQ(mesh->triangles.size(), 4u);
  EXPECT_EQ(mesh->vertices.size(), 4u);
  EXPECT_NEAR(signedVolume(*mesh), 8.0 / 6.0, 1e-6);
  EXPECT_TRUE(mesh->boundsMax().isApprox(Eigen::Vector3d(2, 2, 2)));
}

TEST(coreMesh, UppercaseExtension) {
  TempDir dir;
  const auto p = dir.write("T.OBJ", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_EQ(loadMesh(p)->triangles.size(), 1u);
}

TEST(coreMesh, ObjIndexOutOfRangeNamesLine) {
  TempDir dir;
  const auto p = dir.write("bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n# comment\nf 1 2 7\n");
  EXPECT_TRUE(
      throwsError([&] { loadMesh(p); }, ErrorCode::kParseError, {p, "line 5", "out of range"}));
}

TEST(coreMesh, ObjNegativeIndexBeforeFirstVertex) {
  TempDir dir;
  const auto p = dir.write("bad.obj", "v 0 0 0\nv 1 0 0\nf -1 -2 -3\n");
  EXPECT_TRUE(throwsError([&] { loadMesh(p); }, ErrorCode::kParseError, {p, "line 3"}));
}

TEST(coreMesh, ObjBadTokens) {
  TempDir dir;
  const auto a = dir.write("a.obj", "v 0 0 zero\n");
  EXPECT_TRUE(throwsError([&] { loadMesh(a); }, ErrorCode::kParseError, {a, "line 1", "zero"}));
  const auto b = dir.write("b.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 x 3\n");
  EXPECT_TRUE(throwsError([&] { loadMesh(b); }, ErrorCode::kParseError, {b, "line 4"}));
  const auto c = dir.write("c.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n");
  EXPECT_TRUE(
      throwsError([&] { loadMesh(c); }, ErrorCode::kParseError, {c, "line 3", "at least three"}));
  const auto d = dir.write("d.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
  EXPECT_TRUE(throwsError([&] { loadMesh(d); }, ErrorCode::kParseError, {d, "line 4"}));
  const auto e = dir.write("e.obj", "v 0 nan 0\n");
  EXPECT_TRUE(throwsError([&] { loadMesh(e); }, ErrorCode::kParseError, {e, "line 1"}));
}

TEST(coreMesh, NoTrianglesUnknownExtensionMissingFile) {
  TempDir dir;
  const auto empty = dir.write("empty.obj", "# nothing\nv 0 0 0\n");
  EXPECT_TRUE(
      throwsError([&] { loadMesh(empty); }, ErrorCode::kUnknownMesh, {empty, "no triangles"}));
  const auto dae = dir.write("x.dae", "<COLLADA/>");
  EXPECT_TRUE(throwsError([&] { loadMesh(dae); }, ErrorCode::kUnknownMesh, {dae, "dae"}));
  EXPECT_TRUE(throwsError([&] { loadMesh(dir.file("missing.stl")); }, ErrorCode::kUnknownMesh,
                          {"missing.stl", "not found"}));
  EXPECT_TRUE(throwsError(
      [&] {
        loadMesh(empty, {1, 0, 1});
      },
      ErrorCode::kInvalidArgument, {"scale"}));
}

TEST(coreMesh, StlNeitherBinaryNorAscii) {
  TempDir dir;
  // 100 bytes claiming 5 facets: wrong size for binary, and no "solid" keyword.
  std::string bytes(100, '\0');
  const std::uint32_t n = 5;
  std::memcpy(&bytes[80], &n, 4);
  const auto p = dir.write("trunc.stl", bytes);
  EXPECT_TRUE(throwsError([&] { loadMesh(p); }, ErrorCode::kParseError, {p, "84 + 50"}));
}

TEST(coreMesh, AsciiStlBadLoop) {
  TempDir dir;
  const auto p = dir.write("bad.stl",
                           "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                           "endloop\nendfacet\nendsolid x\n");
  EXPECT_TRUE(
      throwsError([&] { loadMesh(p); }, ErrorCode::kParseError, {p, "line 3", "exactly three"}));
  const auto q = dir.write("bad2.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 a\n");
  EXPECT_TRUE(throwsError([&] { loadMesh(q); }, ErrorCode::kParseError, {q, "line 4"}));
}

TEST(coreMesh, WriteObjRoundTrip) {
  TempDir dir;
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {0.1, 0, 0}, {0, 1.0 / 3.0, 0}, {0, 0, 1e-7}};
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  const auto p = dir.file("out.obj");
  writeObj(m, p);
  const auto back = loadMesh(p);
  ASSERT_EQ(back->vertices.size(), m.vertices.size());
  for (std::size_t i = 0; i < m.vertices.size(); ++i) {
    EXPECT_EQ(back->vertices[i], m.vertices[i]);  // exact: shortest round-trip formatting
  }
  EXPECT_EQ(back->triangles, m.triangles);
  m.triangles.push_back({0, 1, 9});
  EXPECT_TRUE(throwsError([&] { writeObj(m, p); }, ErrorCode::kInvalidArgument, {"triangle 4"}));
}

TEST(coreMesh, EmptyBounds) {
  TriangleMesh m;
  EXPECT_EQ(m.boundsMin(), Eigen::Vector3d::Zero());
  EXPECT_EQ(m.boundsMax(), Eigen::Vector3d::Zero());
}

}  // namespace
}  // namespace fiore
