// Generated worlds: determinism, ground truth against the URDF (through core's loader), the
// flower band, aisle clearance, the lateral-approach reachability property and the floor map.
#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.hpp"
#include "worlds/reach.hpp"
#include "worlds/world.hpp"

namespace fiore::worlds {
namespace {

namespace fs = std::filesystem;

std::string readFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

fs::path tempDir(const std::string& tag) {
  const fs::path d =
      fs::temp_directory_path() / ("fiore_worlds_" + tag + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  return d;
}

std::map<std::string, std::string> readTree(const fs::path& root) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) out[fs::relative(e.path(), root).string()] = readFile(e.path());
  return out;
}

bool insidePolygon(const std::vector<Vec2>& poly, const Vec2& p, double tol = 1e-6) {
  // Convex CCW polygons (all map polygons are rectangles): inside when left of every edge.
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Vec2 a = poly[i], b = poly[(i + 1) % poly.size()];
    const Vec2 e = b - a, q = p - a;
    if (e.x() * q.y() - e.y() * q.x() < -tol * e.norm()) return false;
  }
  return true;
}

// Points on the surface hull of a geometry, in map.
std::vector<Vec3> geometryPoints(const Geometry& g, const Pose& X_MapLink) {
  const Pose X = X_MapLink * g.X_LinkGeom;
  std::vector<Vec3> pts;
  const Shape& s = g.shape;
  switch (s.type) {
    case ShapeType::kBox:
      for (int i = 0; i < 8; ++i)
        pts.push_back(X * Vec3((i & 1 ? 0.5 : -0.5) * s.size.x(), (i & 2 ? 0.5 : -0.5) * s.size.y(),
                               (i & 4 ? 0.5 : -0.5) * s.size.z()));
      break;
    case ShapeType::kCylinder:
    case ShapeType::kCapsule:
    case ShapeType::kSphere:
      for (int k = 0; k < 16; ++k) {
        const double a = 2 * 3.14159265358979 * k / 16;
        for (double z : {-0.5 * s.length, 0.5 * s.length})
          pts.push_back(X * Vec3(s.radius * std::cos(a), s.radius * std::sin(a), z));
      }
      break;
    case ShapeType::kMesh:
      if (s.mesh)
        for (const auto& v : s.mesh->vertices)
          pts.push_back(X * v);
      break;
  }
  return pts;
}

class DefaultWorld : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(tempDir("default"));
    world_ = new GeneratedWorld(generateWorld(defaultSpec()));
    writeWorld(*world_, dir_->string());
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete world_;
  }
  static const LoadedWorld& loaded() {
    static LoadedWorld lw = loadWorld(dir_->string());
    return lw;
  }
  static fs::path* dir_;
  static GeneratedWorld* world_;
};
fs::path* DefaultWorld::dir_ = nullptr;
GeneratedWorld* DefaultWorld::world_ = nullptr;

TEST_F(DefaultWorld, CountsAndBudget) {
  const WorldSummary s = summarize(world_->data);
  EXPECT_EQ(s.beds, 4);
  EXPECT_EQ(s.plants, 40);
  EXPECT_EQ(s.models, 41);
  EXPECT_GE(s.flowers, 100);
  EXPECT_GT(s.maleOpen, 0);
  EXPECT_GT(s.maleClosed, 0);
  EXPECT_GT(s.female, 0);
  EXPECT_EQ(s.ripe, s.maleOpen);
  EXPECT_GE(s.touchingPairs, 1);
  EXPECT_LT(s.triangles, 60000u);
  EXPECT_GT(s.triangles, 5000u);
  EXPECT_EQ(s.reachableFromCenterline, 0);
  EXPECT_EQ(s.reachableAfterApproach, s.flowers);
  EXPECT_NE(summaryJson(s).find("\"male_open\""), std::string::npos);
}

TEST_F(DefaultWorld, SameSeedGivesByteIdenticalFiles) {
  const fs::path other = tempDir("again");
  writeWorld(generateWorld(defaultSpec()), other.string());
  const auto a = readTree(*dir_), b = readTree(other);
  fs::remove_all(other);
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [path, text] : a) {
    ASSERT_TRUE(b.count(path)) << path;
    EXPECT_EQ(text, b.at(path)) << path;
  }
}

TEST_F(DefaultWorld, DifferentSeedGivesDifferentWorld) {
  GreenhouseSpec s = defaultSpec();
  s.seed += 1;
  const GeneratedWorld g = generateWorld(s);
  EXPECT_NE(g.textFiles.at("ground_truth.json"), world_->textFiles.at("ground_truth.json"));
  int differing = 0;
  for (const auto& [path, text] : g.textFiles)
    if (path.rfind("models/b", 0) == 0 && text != world_->textFiles.at(path)) ++differing;
  EXPECT_EQ(differing, 40);  // every plant changes
  EXPECT_EQ(g.textFiles.at("models/greenhouse.urdf"),
            world_->textFiles.at("models/greenhouse.urdf"));
}

TEST_F(DefaultWorld, LoadedWorldMatchesGenerated) {
  const LoadedWorld& lw = loaded();
  ASSERT_EQ(lw.models.size(), world_->data.models.size());
  EXPECT_EQ(lw.data.truth.flowers.size(), world_->data.truth.flowers.size());
  EXPECT_EQ(lw.data.floorMap.obstacles.size(), world_->data.floorMap.obstacles.size());
  EXPECT_EQ(lw.data.triangles, world_->data.triangles);  // recomputed from the loaded models
  EXPECT_EQ(specToJson(lw.data.spec), specToJson(world_->data.spec));
  for (std::size_t i = 0; i < lw.models.size(); ++i)
    EXPECT_EQ(lw.models[i].name, lw.data.models[i].name);
}

TEST_F(DefaultWorld, GroundTruthMatchesUrdf) {
  const LoadedWorld& lw = loaded();
  std::map<std::string, std::size_t> byName;
  for (std::size_t i = 0; i < lw.models.size(); ++i)
    byName[lw.data.models[i].name] = i;
  const double cut = lw.data.spec.flowers.cutFromFlower;
  for (const auto& f : lw.data.truth.flowers) {
    SCOPED_TRACE(f.id);
    ASSERT_TRUE(byName.count(f.model));
    const std::size_t mi = byName.at(f.model);
    const Model& m = lw.models[mi];
    const auto X = linkPoses(m, Eigen::VectorXd::Zero(m.nq()), lw.data.models[mi].X_MapModel);
    const int fl = m.linkIndex(f.link), pl = m.linkIndex(f.peduncleLink);
    EXPECT_EQ(f.peduncleLink, f.id + "_peduncle");
    EXPECT_LT((X[fl].translation() - f.center).norm(), 1e-5);
    EXPECT_LT((X[pl].translation() - f.peduncleStart).norm(), 1e-5);
    EXPECT_LT((X[pl].linear().col(2) - f.peduncleAxis).norm(), 1e-5);
    EXPECT_NEAR(f.peduncleAxis.norm(), 1.0, 1e-5);
    // The flower link hangs off the peduncle link.
    const Joint& j = m.joints[m.links[fl].parentJoint];
    EXPECT_EQ(m.links[j.parentLink].name, f.peduncleLink);
    // The cut point lies on the peduncle segment, cutFromFlower before its end.
    const Vec3 rel = f.cutPoint - f.peduncleStart;
    const double along = rel.dot(f.peduncleAxis);
    EXPECT_LT((rel - along * f.peduncleAxis).norm(), 1e-5);
    EXPECT_GT(along, 0.0);
    EXPECT_LT(along, f.peduncleLength);
    EXPECT_NEAR(along, f.peduncleLength - cut, 1e-5);
    // The peduncle geometry is the stated cylinder.
    const Link& ped = m.links[pl];
    ASSERT_EQ(ped.collisions.size(), 1u);
    EXPECT_EQ(ped.collisions[0].shape.type, ShapeType::kCylinder);
    EXPECT_NEAR(ped.collisions[0].shape.length, f.peduncleLength, 1e-6);
    EXPECT_NEAR(ped.collisions[0].shape.radius, f.peduncleRadius, 1e-6);
    // Grams, and present: the twin frees these bodies after a cut.
    ASSERT_TRUE(m.links[fl].inertial.has_value());
    ASSERT_TRUE(ped.inertial.has_value());
    EXPECT_GT(m.links[fl].inertial->mass, 0.001);
    EXPECT_LT(m.links[fl].inertial->mass, 0.1);
    EXPECT_GT(ped.inertial->mass, 0.0005);
    EXPECT_LT(ped.inertial->mass, 0.05);
    EXPECT_EQ(f.ripe, f.type == FlowerType::kMaleOpen);
    // Colours: ripe male flowers are yellow-orange (about RGB 255/220/0), buds paler/greener.
    ASSERT_FALSE(m.links[fl].visuals.empty());
    const auto rgba = m.links[fl].visuals.back().rgba;
    ASSERT_TRUE(rgba.has_value());
    if (f.type == FlowerType::kMaleOpen) {
      EXPECT_LT((*rgba - Vec4(1.0, 220.0 / 255.0, 0.0, 1.0)).norm(), 0.01);
    } else if (f.type == FlowerType::kMaleClosed) {
      EXPECT_LT((*rgba)[0], 0.9);
      EXPECT_GT((*rgba)[2], 0.2);
    }
  }
}

TEST_F(DefaultWorld, EveryLinkHasAPhysicalInertial) {
  for (const Model& m : loaded().models)
    for (const Link& l : m.links) {
      ASSERT_TRUE(l.inertial.has_value()) << m.name << "/" << l.name;
      EXPECT_GT(l.inertial->mass, 0.0) << l.name;
      EXPECT_GT(l.inertial->principalMoments.minCoeff(), 0.0) << m.name << "/" << l.name;
    }
}

TEST_F(DefaultWorld, FlowersInBandAndPedunclesInRange) {
  for (const auto& f : world_->data.truth.flowers) {
    EXPECT_GE(f.center.z(), 0.4 - 1e-9) << f.id;
    EXPECT_LE(f.center.z(), 1.2 + 1e-9) << f.id;
    EXPECT_GE(f.peduncleLength, 0.08 - 1e-9) << f.id;
    EXPECT_LE(f.peduncleLength, 0.15 + 1e-9) << f.id;
  }
}

TEST_F(DefaultWorld, TouchingPairsReallyTouch) {
  std::map<std::string, const FlowerTruth*> byId;
  for (const auto& f : world_->data.truth.flowers)
    byId[f.id] = &f;
  int pairs = 0;
  for (const auto& f : world_->data.truth.flowers) {
    if (f.touching.empty()) continue;
    ASSERT_TRUE(byId.count(f.touching));
    const FlowerTruth& o = *byId.at(f.touching);
    EXPECT_EQ(o.touching, f.id);
    EXPECT_NEAR((o.center - f.center).norm(), 0.09, 0.01);  // the two 45 mm blooms meet
    ++pairs;
  }
  EXPECT_EQ(pairs % 2, 0);
}

TEST_F(DefaultWorld, NoPlantGeometryInDrivableArea) {
  const LoadedWorld& lw = loaded();
  const auto& aisles = lw.data.floorMap.aisles;
  const double tubTop = lw.data.spec.beds.tubHeight;
  for (std::size_t mi = 0; mi < lw.models.size(); ++mi) {
    if (lw.data.models[mi].name == "greenhouse") continue;
    const Model& m = lw.models[mi];
    const auto X = linkPoses(m, Eigen::VectorXd::Zero(m.nq()), lw.data.models[mi].X_MapModel);
    for (std::size_t li = 0; li < m.links.size(); ++li)
      for (const auto* geoms : {&m.links[li].visuals, &m.links[li].collisions})
        for (const auto& g : *geoms)
          for (const Vec3& p : geometryPoints(g, X[li])) {
            for (const auto& a : aisles)
              EXPECT_FALSE(p.y() > a.driveYMin + 1e-6 && p.y() < a.driveYMax - 1e-6)
                  << m.links[li].name << " intrudes into aisle " << a.index << " at y " << p.y();
            EXPECT_GE(p.z(), tubTop - 1e-6) << m.links[li].name;
          }
  }
}

TEST_F(DefaultWorld, LateralApproachIsRequiredAndSufficient) {
  const ReachModel robot;  // DESIGN.md section 4: fiore_mm
  const auto reach = flowerReach(world_->data, robot);
  ASSERT_EQ(reach.size(), world_->data.truth.flowers.size());
  double minCenter = 1e9, maxWrist = 0;
  for (const auto& r : reach) {
    EXPECT_FALSE(r.reachableFromCenterline) << r.flowerId << " " << r.fromCenterline;
    EXPECT_TRUE(r.reachableAfterApproach) << r.flowerId << " " << r.wristAfterApproach;
    minCenter = std::min(minCenter, r.fromCenterline);
    maxWrist = std::max(maxWrist, r.wristAfterApproach);
  }
  EXPECT_GT(minCenter, robot.wristReach + robot.toolOffset);
  EXPECT_LT(maxWrist, robot.wristReach);
  // The approached platform stays inside the aisle's drivable strip; the aisle holds the
  // platform with 0.10 m each side on the centreline.
  for (const auto& f : world_->data.truth.flowers) {
    const Aisle& a = world_->data.floorMap.aisles.at(f.aisle);
    EXPECT_GE(a.yMax - a.yMin, robot.platformWidth + 2 * robot.tubClearance);
  }
  for (std::size_t i = 0; i < reach.size(); ++i) {
    const Aisle& a = world_->data.floorMap.aisles.at(world_->data.truth.flowers[i].aisle);
    EXPECT_GE(reach[i].approachBase.y() - robot.platformWidth / 2, a.driveYMin - 1e-9);
    EXPECT_LE(reach[i].approachBase.y() + robot.platformWidth / 2, a.driveYMax + 1e-9);
  }
}

TEST_F(DefaultWorld, FloorMapCoversTubsAndFlowers) {
  const LoadedWorld& lw = loaded();
  const auto& map = lw.data.floorMap;
  const Model& gh = lw.models.at(0);
  ASSERT_EQ(gh.name, "greenhouse");
  const auto X = linkPoses(gh, Eigen::VectorXd::Zero(gh.nq()), lw.data.models[0].X_MapModel);
  int tubs = 0;
  for (std::size_t li = 0; li < gh.links.size(); ++li) {
    if (gh.links[li].name.rfind("tub_", 0) != 0) continue;
    ++tubs;
    for (const auto& g : gh.links[li].collisions)
      for (const Vec3& p : geometryPoints(g, X[li])) {
        bool covered = false;
        for (const auto& poly : map.obstacles)
          if (poly.kind == "tub" && insidePolygon(poly.vertices, p.head<2>())) covered = true;
        EXPECT_TRUE(covered) << gh.links[li].name << " corner " << p.transpose();
      }
  }
  EXPECT_EQ(tubs, 4);
  for (const auto& f : lw.data.truth.flowers) {
    bool covered = false;
    for (const auto& poly : map.obstacles)
      if (poly.kind == "canopy" && insidePolygon(poly.vertices, f.center.head<2>())) covered = true;
    EXPECT_TRUE(covered) << f.id;
  }
  // The dock is the map origin, inside the walls and off every obstacle but its own station.
  EXPECT_TRUE(map.X_MapDock.isApprox(Pose::Identity()));
  for (const auto& poly : map.obstacles)
    EXPECT_FALSE(insidePolygon(poly.vertices, Vec2::Zero())) << poly.name;
  EXPECT_LT(map.boundsMin.x(), -0.4);
  EXPECT_LT(map.boundsMin.y(), -0.28);
}

TEST_F(DefaultWorld, MapPngIsWritten) {
  const fs::path png = *dir_ / "map_test.png";
  renderMapPng(world_->data, png.string(), 40.0);
  const std::string bytes = readFile(png);
  ASSERT_GT(bytes.size(), 5000u);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
  EXPECT_THROW(renderMapPng(world_->data, png.string(), 1.0), Error);
}

TEST(WorldGenerator, ObstacleOutsideWallsIsRejected) {
  GreenhouseSpec s = defaultSpec();
  s.obstacles.push_back({"crate", Vec2(100.0, 0.0), Vec3(0.6, 0.4, 0.4), 0.0});
  try {
    generateWorld(s);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidSpec);
    EXPECT_NE(std::string(e.what()).find("obstacles[0].center"), std::string::npos) << e.what();
  }
}

TEST(WorldGenerator, CrateAndSectionsAppearInUrdfAndMap) {
  GreenhouseSpec s = defaultSpec();
  s.beds.segments = 2;
  s.beds.plantsPerBed = 3;
  s.obstacles.push_back({"crate", Vec2(4.0, 1.1), Vec3(0.6, 0.4, 0.4), 0.3});
  const GeneratedWorld g = generateWorld(s);
  EXPECT_EQ(g.data.truth.plants.size(), 24u);
  EXPECT_NE(g.textFiles.at("models/greenhouse.urdf").find("obstacle_crate"), std::string::npos);
  int crates = 0, tubs = 0;
  for (const auto& p : g.data.floorMap.obstacles) {
    crates += p.kind == "obstacle";
    tubs += p.kind == "tub";
  }
  EXPECT_EQ(crates, 1);
  EXPECT_EQ(tubs, 8);
  EXPECT_TRUE(g.textFiles.count("models/b3_s1_p02.urdf"));
}

TEST(WorldGenerator, ExtremeSpecStaysInsideItsEnvelope) {
  const GreenhouseSpec s = parseSpecText(R"({
    "name": "extreme", "seed": 99,
    "beds": {"count": 2, "plantsPerBed": 4, "plantSpacing": 0.25, "aisleWidth": 0.9},
    "catwalks": {"width": 0.8},
    "plants": {"leaves": [30, 30], "leafLength": [0.5, 0.6], "lateralSpread": 0.08},
    "flowers": {"perPlant": [20, 20], "peduncleLength": [0.2, 0.3], "elevationDeg": [-30, 80],
                "azimuthSpreadDeg": 0, "touchingFraction": 1}})",
                                         "extreme");
  const GeneratedWorld g = generateWorld(s);
  EXPECT_EQ(g.data.truth.plants.size(), 8u);
  for (const auto& f : g.data.truth.flowers) {
    const double dy = std::abs(f.center.y() - g.data.truth.plants.front().base.y());
    EXPECT_TRUE(dy < 0.08 || std::abs(dy - 1.2) < 0.08) << f.id;  // two beds 1.2 m apart
    EXPECT_GE(f.center.z(), s.flowers.band.min - 1e-9);
  }
}

TEST(WorldGenerator, LoadMissingDirectoryIsFileNotFound) {
  try {
    loadWorld("/nonexistent/world");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kFileNotFound);
  }
}

}  // namespace
}  // namespace fiore::worlds
