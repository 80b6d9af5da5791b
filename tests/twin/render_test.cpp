// OSMesa renderer: analytic depth, projection vs instance masks, depth noise, PNG output.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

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
  int n = 0, drops = 0;
  for (std::size_t i = 0; i < clean.depth.size(); ++i) {
    if (std::abs(clean.depth[i] - 1.5) > 1e-3) continue;  // the wall facing the camera only
    if (noisy.depth[i] == 0) {
      ++drops;
      continue;
    }
    const double e = noisy.depth[i] - clean.depth[i];
    sum += e;
    sum2 += e * e;
    ++n;
  }
  ASSERT_GT(n, 10000);
  const double sd = std::sqrt(sum2 / n - (sum / n) * (sum / n));
  const double sigma = camp.depthNoise.sigmaAt(1.5);
  EXPECT_NEAR(sd, std::sqrt(sigma * sigma + std::pow(camp.depthNoise.quantizationStep, 2) / 12),
              0.15 * sigma);
  EXPECT_NEAR(static_cast<double>(drops) / (n + drops), camp.depthNoise.dropout, 0.005);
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

}  // namespace
}  // namespace fiore::twin
