// OSMesa renderer: analytic depth, projection vs instance masks, depth noise, PNG output.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"
#include "tests/twin/twin_test_util.hpp"
#include "twin/camera.hpp"
#include "twin/render/renderer.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {
namespace {

using testing::robotDescription;
using testing::smallWorld;

CameraIntrinsics intrinsics(int w, int h, double f) {
  CameraIntrinsics k;
  k.width = w;
  k.height = h;
  k.fx = k.fy = f;
  k.cx = w / 2.0;
  k.cy = h / 2.0;
  return k;
}

// Camera looking from `eye` at `target`, optical frame (z forward, y down), world z up.
Pose lookAt(const Vec3& eye, const Vec3& target) {
  const Vec3 z = (target - eye).normalized();
  Vec3 x = z.cross(Vec3::UnitZ());
  if (x.norm() < 1e-6) x = Vec3::UnitX();
  x.normalize();
  const Vec3 y = z.cross(x);
  Pose X = Pose::Identity();
  X.linear().col(0) = x;
  X.linear().col(1) = y;
  X.linear().col(2) = z;
  X.translation() = eye;
  return X;
}

TEST(OsmesaRenderer, DepthOfABoxFaceIsAnalytic) {
  auto r = render::makeOsmesaRenderer();
  EXPECT_FALSE(r->description().empty());
  const int mesh = r->addMesh(render::boxMesh(Vec3(0.4, 0.4, 0.4)));
  const int obj = r->addObject(mesh, Vec4(1, 0, 0, 1), 7);
  Pose X = Pose::Identity();
  X.translation() = Vec3(0, 0, 1.5);  // box centre 1.5 m ahead: front face at 1.3 m
  r->setPose(obj, X);
  render::View v;
  v.intrinsics = intrinsics(320, 240, 300.0);
  v.nearClip = 0.05;
  v.farClip = 10.0;
  render::Frame f;
  r->render(v, f, true, true, true);
  ASSERT_EQ(f.depth.size(), 320u * 240u);
  // The whole face is at z = 1.3 (depth along the optical axis, not along the ray).
  for (int px : {160, 120, 200}) {
    const std::size_t i = static_cast<std::size_t>(120) * 320 + px;
    EXPECT_NEAR(f.depth[i], 1.3, 1e-4);
    EXPECT_EQ(f.ids[i], 7u);
    EXPECT_GT(f.rgb[3 * i], 40);  // lit red
    EXPECT_EQ(f.rgb[3 * i + 1], 0);
  }
  // The face edge projects at u = cx + f * 0.2 / 1.3 = 206.15: pixel 205 in, 207 out.
  EXPECT_EQ(f.ids[120 * 320 + 205], 7u);
  EXPECT_EQ(f.ids[120 * 320 + 207], 0u);
  EXPECT_EQ(f.depth[5], 0.0f);  // background: no return
  // Top rows are image top (y down): move the box up (-y) and it appears in the top half.
  X.translation() = Vec3(0, -0.5, 1.5);
  r->setPose(obj, X);
  r->render(v, f, false, false, true);
  EXPECT_EQ(f.ids[40 * 320 + 160], 7u);
  EXPECT_EQ(f.ids[200 * 320 + 160], 0u);
}

// Back faces of closed meshes are culled, except when the camera may be inside: from inside a
// room-sized box the far wall's inner face shows. Meshes added after a render (runtime
// obstacles) are uploaded at the next one.
TEST(OsmesaRenderer, InsideAClosedMeshItsInnerFacesShowAndLateMeshesAppear) {
  auto r = render::makeOsmesaRenderer();
  const int room = r->addObject(r->addMesh(render::boxMesh(Vec3(4, 4, 4))), Vec4(0, 1, 0, 1), 3);
  r->setPose(room, Pose::Identity());  // the camera at its centre, looking along +z
  render::View v;
  v.intrinsics = intrinsics(160, 120, 100.0);
  render::Frame f;
  r->render(v, f, false, true, true);
  const std::size_t c = static_cast<std::size_t>(60) * 160 + 80;
  EXPECT_NEAR(f.depth[c], 2.0, 1e-4);
  EXPECT_EQ(f.ids[c], 3u);
  const int box =
      r->addObject(r->addMesh(render::boxMesh(Vec3(0.2, 0.2, 0.2))), Vec4(1, 0, 0, 1), 4);
  Pose X = Pose::Identity();
  X.translation() = Vec3(0, 0, 1.0);
  r->setPose(box, X);
  r->render(v, f, false, true, true);
  EXPECT_NEAR(f.depth[c], 0.9, 1e-4);
  EXPECT_EQ(f.ids[c], 4u);
  EXPECT_EQ(f.ids[5], 3u);  // the room around it
  // Seen from outside, the room's near face hides everything inside.
  X.translation() = Vec3(0, 0, 2.5);
  r->setPose(room, X);
  X.translation() = Vec3(0, 0, 2.5);
  r->setPose(box, X);
  r->render(v, f, false, true, true);
  EXPECT_NEAR(f.depth[c], 0.5, 1e-4);
  EXPECT_EQ(f.ids[c], 3u);
}

TEST(TwinCamera, FlowerCentresProjectIntoTheirInstanceMasks) {
  Twin twin(robotDescription(), smallWorld());
  TwinCamera cam(twin);
  const CameraIntrinsics K = cam.colorIntrinsics();
  render::Frame f;
  int inside = 0, total = 0;
  for (const auto& fl : smallWorld().data.truth.flowers) {
    // View from the aisle side, 0.4 m out along the peduncle direction, a bit above.
    const Vec3 eye = fl.center + 0.4 * fl.peduncleAxis + Vec3(0, 0, 0.05);
    const Pose X = lookAt(eye, fl.center);
    cam.renderView(X, K, 0.05, 10.0, f, false, false, true, false);
    const Vec3 p = X.inverse() * fl.center;
    const int u = static_cast<int>(K.fx * p.x() / p.z() + K.cx);
    const int v = static_cast<int>(K.fy * p.y() / p.z() + K.cy);
    ASSERT_TRUE(u >= 0 && u < K.width && v >= 0 && v < K.height);
    ++total;
    inside += f.ids[static_cast<std::size_t>(v) * K.width + u] == cam.instanceId(fl.id);
  }
  ASSERT_GT(total, 0);
  EXPECT_GE(inside, total * 9 / 10) << inside << " of " << total;
}

TEST(TwinCamera, DepthNoiseFollowsTheModel) {
  Twin twin(robotDescription(), smallWorld());
  TwinCamera cam(twin);
  const auto& camp = robotDescription().camera;
  // Look at the front wall from 1.5 m (station to the side).
  const double wallX = -smallWorld().data.spec.dock.wallGap;
  const Pose X = lookAt(Vec3(wallX + 1.5, -0.8, 1.5), Vec3(wallX, -0.8, 1.5));
  const CameraIntrinsics K = cam.depthIntrinsics();
  render::Frame clean, noisy;
  cam.renderView(X, K, 0.05, 10.0, clean, false, true, false, false);
  cam.renderView(X, K, 0.05, 10.0, noisy, false, true, false, true);
  const std::size_t c = static_cast<std::size_t>(K.height / 2) * K.width + K.width / 2;
  EXPECT_NEAR(clean.depth[c], 1.5, 1e-4);
  double sum = 0, sum2 = 0;
  int n = 0, drops = 0, tail = 0;
  const double sigma = camp.depthNoise.sigmaAt(1.5), q = camp.depthNoise.quantizationStep;
  // Tail beyond 2 sigma, between two quantisation levels: Gaussian tails, not just the spread.
  const double tailAt = (std::floor(2 * sigma / q) + 0.5) * q;
  for (std::size_t i = 0; i < clean.depth.size(); ++i) {
    if (std::abs(clean.depth[i] - 1.5) > 1e-3) continue;  // the wall facing the camera only
    if (noisy.depth[i] == 0) {
      ++drops;
      continue;
    }
    const double e = noisy.depth[i] - clean.depth[i];
    sum += e;
    sum2 += e * e;
    tail += std::abs(e) > tailAt;
    ++n;
  }
  ASSERT_GT(n, 10000);
  const double sd = std::sqrt(sum2 / n - (sum / n) * (sum / n));
  EXPECT_NEAR(sd, std::sqrt(sigma * sigma + std::pow(camp.depthNoise.quantizationStep, 2) / 12),
              0.15 * sigma);
  EXPECT_NEAR(static_cast<double>(drops) / (n + drops), camp.depthNoise.dropout, 0.005);
  // P(|sigma g| > tailAt) = erfc(tailAt / (sigma sqrt 2)) for a standard normal g.
  EXPECT_NEAR(static_cast<double>(tail) / n, std::erfc(tailAt / (sigma * std::sqrt(2.0))), 0.006);
  EXPECT_NEAR(sum / n, 0.0, 0.1 * sigma);  // unbiased
}

TEST(TwinCamera, CaptureGivesBothStreamsAtTheirResolutions) {
  Twin twin(robotDescription(), smallWorld());
  TwinCamera cam(twin);
  const RgbdImage img = cam.capture();
  const auto& camp = robotDescription().camera;
  EXPECT_EQ(img.colorIntrinsics.width, camp.color.width);
  EXPECT_EQ(img.depthIntrinsics.height, camp.depth.height);
  EXPECT_EQ(img.color.size(), static_cast<std::size_t>(camp.color.width) * camp.color.height * 3);
  EXPECT_EQ(img.depth.size(), static_cast<std::size_t>(camp.depth.width) * camp.depth.height);
  EXPECT_EQ(cam.lastInstanceIds().size(),
            static_cast<std::size_t>(camp.color.width) * camp.color.height);
  EXPECT_EQ(img.colorFrame, "camera_color_optical_frame");
  EXPECT_TRUE(img.flashUsed);  // the default world's lighting mode is flash
  // Write the pair for a look (not checked here).
  const auto dir = std::filesystem::temp_directory_path() /
                   ("fiore_twin_render_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  cv::Mat rgb(img.colorIntrinsics.height, img.colorIntrinsics.width, CV_8UC3,
              const_cast<std::uint8_t*>(img.color.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  EXPECT_TRUE(cv::imwrite((dir / "home_color.png").string(), bgr));
}

// Reproducibility (perception runs must repeat exactly): two captures of the same twin state
// by cameras with the same seed give identical colour, depth (noise included) and ids, bit for
// bit; the same camera repeats its colour and ids exactly, its depth noise moves on with its
// stream; a camera with another seed differs only in the noise. Views down a plant row (many
// small triangles, level of detail in play) and the robot's own camera.
TEST(TwinCamera, CapturesOfTheSameStateAreIdentical) {
  Twin twin(robotDescription(), smallWorld());
  const auto& fl = smallWorld().data.truth.flowers.front();
  CameraOptions o;
  TwinCamera a(twin, nullptr, o), b(twin, nullptr, o);
  o.seed = 8;
  TwinCamera c(twin, nullptr, o);
  {
    const RgbdImage x = a.capture(), y = b.capture();
    EXPECT_EQ(x.color, y.color);
    EXPECT_EQ(x.depth, y.depth);
    EXPECT_EQ(a.lastInstanceIds(), b.lastInstanceIds());
  }
  const std::vector<Pose> views = {
      lookAt(fl.center + 0.4 * fl.peduncleAxis + Vec3(0, 0, 0.05), fl.center),
      lookAt(fl.center + Vec3(-3.0, 0.0, 0.3), fl.center + Vec3(1.0, 0.0, 0.0))};
  for (const Pose& X : views) {
    for (bool depth : {false, true}) {
      const CameraIntrinsics K = depth ? a.depthIntrinsics() : a.colorIntrinsics();
      render::Frame fa1, fa2, fb, fc;
      a.renderView(X, K, 0.05, 10.0, fa1, !depth, depth, !depth, true);
      a.renderView(X, K, 0.05, 10.0, fa2, !depth, depth, !depth, true);
      b.renderView(X, K, 0.05, 10.0, fb, !depth, depth, !depth, true);
      c.renderView(X, K, 0.05, 10.0, fc, !depth, depth, !depth, true);
      if (!depth) {
        EXPECT_EQ(fa1.rgb, fa2.rgb);
        EXPECT_EQ(fa1.rgb, fb.rgb);
        EXPECT_EQ(fa1.rgb, fc.rgb);
        EXPECT_EQ(fa1.ids, fb.ids);
        const auto lit =
            std::count_if(fa1.ids.begin(), fa1.ids.end(), [](std::uint32_t id) { return id != 0; });
        EXPECT_GT(lit, static_cast<long>(fa1.ids.size() / 20));  // the view shows the plants
      } else {
        EXPECT_EQ(fa1.depth, fb.depth);  // same seed, same draws: bit for bit
        const auto valid =
            std::count_if(fa1.depth.begin(), fa1.depth.end(), [](float z) { return z > 0; });
        if (valid > 100) {  // in the depth stream's range (the close view is too close)
          EXPECT_NE(fa1.depth, fa2.depth);  // the stream moved on
          EXPECT_NE(fa1.depth, fc.depth);   // another seed
        }
      }
    }
  }
  // A capture depends on the state and the seed only, not on the camera's history: `a` has
  // rendered a dozen noisy views since, `d` none.
  twin.advance(0.1);
  TwinCamera d(twin, nullptr, CameraOptions{});
  const RgbdImage x = a.capture(), y = d.capture(), z = c.capture();
  EXPECT_EQ(x.color, y.color);
  EXPECT_EQ(x.depth, y.depth);
  EXPECT_NE(x.depth, z.depth);  // another seed
  twin.step();
  EXPECT_NE(d.capture().depth, x.depth);  // the next step draws other noise
}

// The render thread: a capture started at one state and finished after the twin stepped on
// (arm and base moving) equals the synchronous capture of that state by a camera without a
// render thread, bit for bit; misuse is rejected.
TEST(TwinCamera, AThreadedCaptureEqualsTheSynchronousOne) {
  Twin twin(robotDescription(), smallWorld());
  CameraOptions threaded, inline_;
  inline_.renderThread = false;
  TwinCamera a(twin, nullptr, threaded), b(twin, nullptr, inline_);
  RgbdImage x, y;
  EXPECT_THROW(a.finishCapture(x), Error);
  twin.commandTwist({0.3, 0.0, 0.2});
  robots::Joints6 q = twin.armPositions();
  q[0] += 0.5;
  twin.commandArmPositions(q);
  twin.advance(0.5);
  b.capture(y);
  const std::vector<std::uint32_t> idsB = b.lastInstanceIds();
  a.startCapture();
  EXPECT_TRUE(a.captureInFlight());
  EXPECT_THROW(a.startCapture(), Error);
  const Pose before = twin.X_Map_ColorOptical();
  twin.advance(0.2);  // physics goes on while the frame renders
  ASSERT_GT((twin.X_Map_ColorOptical().translation() - before.translation()).norm(), 0.01);
  a.finishCapture(x);
  EXPECT_FALSE(a.captureInFlight());
  EXPECT_EQ(x.stamp, y.stamp);
  EXPECT_TRUE(x.X_Map_ColorOptical.isApprox(y.X_Map_ColorOptical, 0.0));
  EXPECT_EQ(x.color, y.color);
  EXPECT_EQ(x.depth, y.depth);
  EXPECT_EQ(a.lastInstanceIds(), idsB);
  EXPECT_GT(a.renderThreadCpuSeconds(), 0.0);
  EXPECT_EQ(b.renderThreadCpuSeconds(), 0.0);
}

// ---- The fast renderer against the images of the original one ----------------------------
// tests/twin/data/render_reference_*.png were written by the first renderer (per-pixel normals
// from screen-space derivatives, one draw per object, session 1) from the scene below; the
// renderer of session 3 (flat normals per vertex, batched draws) must reproduce them.
// Regenerate (only when the scene or the look is meant to change) with
// FIORE_WRITE_RENDER_REFERENCE=1 fiore_tests_twin --gtest_filter='*MatchesTheReference*'.
namespace reference {

struct Scene {
  std::unique_ptr<render::Renderer> r = render::makeOsmesaRenderer();
  void add(const render::MeshData& m, const Vec4& rgba, std::uint32_t id, const Pose& X) {
    const int o = r->addObject(r->addMesh(m), rgba, id);
    r->setPose(o, X);
  }
};

Pose at(double x, double y, double z, double rx = 0, double ry = 0, double rz = 0) {
  Pose X = Pose::Identity();
  X.linear() = (Eigen::AngleAxisd(rz, Vec3::UnitZ()) * Eigen::AngleAxisd(ry, Vec3::UnitY()) *
                Eigen::AngleAxisd(rx, Vec3::UnitX()))
                   .toRotationMatrix();
  X.translation() = Vec3(x, y, z);
  return X;
}

// An open, curved leaf: a fan of triangles bent along its length (single-sided surface).
render::MeshData leaf(double length, double width) {
  render::MeshData m;
  const int n = 8;
  for (int i = 0; i <= n; ++i) {
    const double s = static_cast<double>(i) / n;
    const double w = width * std::sin(M_PI * s) / 2;
    const double bend = 0.25 * length * s * s;
    for (double side : {-1.0, 1.0}) {
      m.positions.push_back(static_cast<float>(length * s));
      m.positions.push_back(static_cast<float>(side * w));
      m.positions.push_back(static_cast<float>(-bend + 0.02 * side * s));
    }
  }
  for (int i = 0; i < n; ++i) {
    const std::uint32_t a = 2 * i, b = 2 * i + 1, c = 2 * i + 2, d = 2 * i + 3;
    m.indices.insert(m.indices.end(), {a, b, d, a, d, c});
  }
  return m;
}

// A greenhouse corner in the map frame (z up): floor, wall, a gutter, a stem with leaves and
// flowers, a box close to the camera (flash fall-off), a capsule crossing the frame edge.
void build(Scene& s) {
  s.add(render::boxMesh(Vec3(8, 8, 0.05)), Vec4(0.45, 0.33, 0.2, 1), 1, at(2, 0, -0.025));
  s.add(render::boxMesh(Vec3(0.1, 8, 3)), Vec4(0.55, 0.58, 0.6, 1), 2, at(3.5, 0, 1.5));
  s.add(render::boxMesh(Vec3(0.3, 3, 0.15)), Vec4(0.85, 0.87, 0.9, 1), 3,
        at(1.8, 0.3, 0.7, 0, 0, 0.1));
  s.add(render::cylinderMesh(0.012, 1.4), Vec4(0.2, 0.45, 0.15, 1), 4, at(1.6, -0.2, 1.4));
  for (int k = 0; k < 5; ++k)
    s.add(leaf(0.35, 0.12), Vec4(0.15 + 0.03 * k, 0.5, 0.12, 1), 10 + k,
          at(1.6, -0.2, 0.9 + 0.22 * k, 0.3 * k, -0.4, 1.3 * k));
  for (int k = 0; k < 3; ++k) {
    s.add(render::sphereMesh(0.035), Vec4(0.95, 0.75, 0.1, 1), 20 + k,
          at(1.45 + 0.05 * k, -0.05 - 0.12 * k, 1.1 + 0.25 * k));
    s.add(render::capsuleMesh(0.02, 0.09), Vec4(0.3, 0.6, 0.2, 1), 30 + k,
          at(1.45 + 0.05 * k, -0.05 - 0.12 * k, 1.02 + 0.25 * k, 0.4, 0.2, 0));
  }
  s.add(render::boxMesh(Vec3(0.12, 0.08, 0.1)), Vec4(0.7, 0.1, 0.1, 1), 40,
        at(0.55, 0.12, 1.05, 0.3, 0.5, 0.7));
  s.add(render::capsuleMesh(0.05, 1.2), Vec4(0.2, 0.3, 0.8, 1), 41,
        at(1.2, 0.75, 1.2, 0.9, 0.0, 0.4));
}

render::View view(bool flash) {
  render::View v;
  v.intrinsics = intrinsics(640, 480, 520.0);
  v.intrinsics.cx = 317.5;
  v.intrinsics.cy = 243.0;
  v.X_Map_Optical = lookAt(Vec3(0.1, -0.1, 1.25), Vec3(1.6, 0.0, 1.05));
  v.nearClip = 0.05;
  v.farClip = 6.0;
  if (flash) {
    v.lighting.ambient = 0.2;
    v.lighting.sun = 0.25;
    v.lighting.flash = 0.7;
    v.lighting.flashRange = 0.6;
  } else {
    v.lighting.ambient = 0.3;
    v.lighting.sun = 0.6;
  }
  return v;
}

std::string file(const std::string& what) {
  return std::string(FIORE_TEST_DATA_DIR) + "/render_reference_" + what + ".png";
}

// Pixels with another id in their 3x3 neighbourhood (in either image): silhouette edges, where
// a rasteriser may legitimately decide a pixel centre on the edge either way.
std::vector<char> edges(const std::vector<std::uint32_t>& a, const std::vector<std::uint32_t>& b,
                        int w, int h) {
  std::vector<char> e(a.size(), 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * w + x;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int u = std::clamp(x + dx, 0, w - 1), v = std::clamp(y + dy, 0, h - 1);
          const std::size_t j = static_cast<std::size_t>(v) * w + u;
          e[i] = e[i] || a[j] != a[i] || b[j] != b[i] || a[i] != b[i];
        }
    }
  return e;
}

}  // namespace reference

TEST(OsmesaRenderer, FastPathMatchesTheReferenceImages) {
  for (bool flash : {true, false}) {
    SCOPED_TRACE(flash ? "flash" : "daylight");
    reference::Scene s;
    reference::build(s);
    const render::View v = reference::view(flash);
    render::Frame f;
    s.r->render(v, f, true, true, true);
    const int W = f.width, H = f.height;
    const std::string tag = flash ? "flash" : "daylight";
    cv::Mat rgb(H, W, CV_8UC3, f.rgb.data()), bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    cv::Mat ids(H, W, CV_16UC1), depth(H, W, CV_16UC1);  // depth in 0.1 mm
    for (int i = 0; i < W * H; ++i) {
      ids.at<std::uint16_t>(i) = static_cast<std::uint16_t>(f.ids[i]);
      depth.at<std::uint16_t>(i) = static_cast<std::uint16_t>(std::lround(f.depth[i] * 1e4));
    }
    // Geometry does not depend on the lighting: one ids and one depth file.
    if (std::getenv("FIORE_WRITE_RENDER_REFERENCE")) {
      ASSERT_TRUE(cv::imwrite(reference::file(tag + "_color"), bgr));
      ASSERT_TRUE(cv::imwrite(reference::file("ids"), ids));
      ASSERT_TRUE(cv::imwrite(reference::file("depth"), depth));
      continue;
    }
    const cv::Mat refBgr = cv::imread(reference::file(tag + "_color"), cv::IMREAD_COLOR);
    const cv::Mat refIds = cv::imread(reference::file("ids"), cv::IMREAD_UNCHANGED);
    const cv::Mat refDepth = cv::imread(reference::file("depth"), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(refBgr.cols, W);
    ASSERT_EQ(refBgr.rows, H);
    ASSERT_EQ(refIds.type(), CV_16UC1);
    ASSERT_EQ(refDepth.type(), CV_16UC1);
    std::vector<std::uint32_t> a(f.ids.begin(), f.ids.end()), b(a.size());
    for (int i = 0; i < W * H; ++i)
      b[i] = refIds.at<std::uint16_t>(i);
    const std::vector<char> edge = reference::edges(a, b, W, H);
    // Tolerance: away from silhouette edges the colour is within 2 levels per channel and the
    // depth within 0.2 mm (the files' 0.1 mm steps); at most 0.2 % of the pixels have another
    // id and at most 1 % another colour at all (measured: 0 ids, 0.2 % colour by 1 level).
    int idDiff = 0, colorInner = 0, colorDiff = 0, depthInner = 0, edgeCount = 0;
    double maxColor = 0, maxDepth = 0;
    for (int i = 0; i < W * H; ++i) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(i), q = refBgr.at<cv::Vec3b>(i);
      const int dc =
          std::max({std::abs(p[0] - q[0]), std::abs(p[1] - q[1]), std::abs(p[2] - q[2])});
      const int dd = std::abs(depth.at<std::uint16_t>(i) - refDepth.at<std::uint16_t>(i));
      idDiff += a[i] != b[i];
      colorDiff += dc > 0;
      edgeCount += edge[i];
      if (edge[i]) continue;
      colorInner += dc > 2;
      depthInner += dd > 2;
      maxColor = std::max<double>(maxColor, dc);
      maxDepth = std::max<double>(maxDepth, dd * 1e-4);
    }
    EXPECT_EQ(colorInner, 0) << "max colour difference off edges " << maxColor;
    EXPECT_EQ(depthInner, 0) << "max depth difference off edges " << maxDepth << " m";
    EXPECT_LE(idDiff, W * H / 500) << idDiff << " pixels with another id";
    EXPECT_LE(colorDiff, W * H / 100) << colorDiff << " pixels differ in colour at all";
    EXPECT_LE(edgeCount, W * H / 10);  // the scene is not all edges (the test would be void)
    std::printf(
        "reference %s: ids differ at %d px, colour at %d px (%d off edges), max off "
        "edges %.0f levels / %.5f m\n",
        tag.c_str(), idDiff, colorDiff, colorInner, maxColor, maxDepth);
  }
}

}  // namespace
}  // namespace fiore::twin
