// The per-detection depth windows (DepthRoiIndex) change nothing but the cost: on frames with a
// sensor baseline and different colour / depth resolutions, every depth pixel that maps into a
// colour box lies in the box's window, the windowed registration equals the whole-image one,
// and localization / depth split give identical results with and without the index. The
// pipeline is deterministic: the same frame gives bit-identical results on repeated runs and
// with one or several OpenCV threads.
#include <gtest/gtest.h>

#include <opencv2/core/utility.hpp>
#include <random>

#include "perception/depth_split.hpp"
#include "perception/localization.hpp"
#include "perception/peduncle.hpp"
#include "perception/pipeline.hpp"
#include "perception/refine.hpp"
#include "synthetic.hpp"

namespace fiore::perception {
namespace {

using test::expectError;

// Colour 320x240 (f 300), depth 160x120 (f 150) 3 cm to the right, slightly rotated; discs of
// flower colour at their own depths before a 1.5 m wall, depth noise and dropouts.
RgbdFrame baselineFrame(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  RgbdFrame f;
  f.color_intrinsics = test::intrinsics(320, 240, 300.0);
  f.depth_intrinsics = test::intrinsics(160, 120, 150.0);
  f.X_ColorDepth = Pose::Identity();
  f.X_ColorDepth.linear() =
      Eigen::AngleAxisd(0.01, Vec3(0.2, 1, 0).normalized()).toRotationMatrix();
  f.X_ColorDepth.translation() = Vec3(0.03, 0.002, 0.0);
  f.color = test::image(320, 240);
  // Scene: discs in the colour frame (centre, radius in m, depth), painted far to near.
  struct Disc {
    Vec3 c;
    double r;
  };
  std::vector<Disc> discs;
  const int n = 3 + static_cast<int>(rng() % 3);
  for (int i = 0; i < n; ++i)
    discs.push_back({Vec3(-0.25 + 0.5 * U(rng), -0.18 + 0.36 * U(rng), 0.35 + 0.6 * U(rng)),
                     0.025 + 0.02 * U(rng)});
  std::sort(discs.begin(), discs.end(),
            [](const Disc& a, const Disc& b) { return a.c.z() > b.c.z(); });
  auto hit = [&](const Vec3& o, const Vec3& ray, double& z) {
    z = 1.5;  // wall (colour-frame z)
    bool flower = false;
    for (const Disc& d : discs) {  // fronto-parallel discs
      const double t = (d.c.z() - o.z()) / ray.z();
      const Vec3 p = o + t * ray;
      if ((p - d.c).norm() <= d.r && d.c.z() < z) z = d.c.z(), flower = true;
    }
    return flower;
  };
  const CameraIntrinsics& kc = f.color_intrinsics;
  for (int v = 0; v < kc.height; ++v)
    for (int u = 0; u < kc.width; ++u) {
      double z;
      if (hit(Vec3::Zero(), Vec3((u - kc.cx) / kc.fx, (v - kc.cy) / kc.fy, 1.0), z))
        f.color.at<cv::Vec3b>(v, u) = cv::Vec3b(0, 220, 255);
    }
  const CameraIntrinsics& kd = f.depth_intrinsics;
  f.depth = cv::Mat(kd.height, kd.width, CV_32F);
  std::normal_distribution<float> noise(0.f, 0.002f);
  for (int v = 0; v < kd.height; ++v)
    for (int u = 0; u < kd.width; ++u) {
      const Vec3 o = f.X_ColorDepth.translation();
      const Vec3 ray =
          f.X_ColorDepth.linear() * Vec3((u - kd.cx) / kd.fx, (v - kd.cy) / kd.fy, 1.0);
      double z;
      hit(o, ray, z);
      // Depth along the depth camera's axis of the colour-frame point.
      const double t = (z - o.z()) / ray.z();
      const Vec3 pd = f.X_ColorDepth.inverse() * (o + t * ray);
      f.depth.at<float>(v, u) = U(rng) < 0.02 ? 0.f : static_cast<float>(pd.z()) + noise(rng);
    }
  return f;
}

TEST(DepthRoiIndex, WindowHoldsEveryDepthPixelOfTheBox) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    const RgbdFrame f = baselineFrame(seed);
    const cv::Mat map = depthToColorMap(f);
    const DepthRoiIndex index(map);
    std::mt19937 rng(seed * 7);
    for (int k = 0; k < 40; ++k) {
      const int x = static_cast<int>(rng() % 300), y = static_cast<int>(rng() % 220);
      const cv::Rect box(x, y, 1 + static_cast<int>(rng() % (320 - x)),
                         1 + static_cast<int>(rng() % (240 - y)));
      const cv::Rect roi = index.roi(box);
      int inside = 0, outside = 0;
      for (int v = 0; v < map.rows; ++v)
        for (int u = 0; u < map.cols; ++u) {
          const cv::Vec2i c = map.at<cv::Vec2i>(v, u);
          if (c[0] < 0 || !box.contains(cv::Point(c[0], c[1]))) continue;
          ++(roi.contains(cv::Point(u, v)) ? inside : outside);
        }
      EXPECT_EQ(outside, 0) << "seed " << seed << " box " << box;
      if (inside == 0) continue;
      // Windowed registration of a detection covering the box = the whole-image one there.
      Detection d;
      d.bbox = box;
      d.mask = cv::Mat(box.size(), CV_8U, cv::Scalar(0));
      cv::ellipse(d.mask, cv::Point(box.width / 2, box.height / 2),
                  cv::Size(box.width / 2 + 1, box.height / 2 + 1), 0, 0, 360, cv::Scalar(255),
                  cv::FILLED);
      const cv::Mat full = registerMask(d, f, Registration::kReproject, &map);
      const cv::Mat win = registerMaskRoi(d, map, roi);
      EXPECT_EQ(cv::countNonZero(full(roi) != win), 0);
      EXPECT_EQ(cv::countNonZero(full), cv::countNonZero(win));
    }
  }
  // A box no depth pixel reaches has an empty window.
  RgbdFrame f = baselineFrame(1);
  cv::Mat map = depthToColorMap(f);
  map(cv::Rect(0, 0, map.cols, map.rows)).setTo(cv::Vec2i(5, 5));
  EXPECT_EQ(DepthRoiIndex(map).roi(cv::Rect(100, 100, 20, 20)).area(), 0);
  EXPECT_EQ(DepthRoiIndex(map).roi(cv::Rect(0, 0, 20, 20)), cv::Rect(0, 0, map.cols, map.rows));
}

TEST(DepthRoiIndex, MalformedInputsThrow) {
  expectError([] { DepthRoiIndex i{cv::Mat()}; }, ErrorCode::kInvalidArgument, "map");
  expectError([] { DepthRoiIndex i{cv::Mat(4, 4, CV_32F)}; }, ErrorCode::kInvalidArgument, "map");
  const RgbdFrame f = baselineFrame(2);
  const cv::Mat map = depthToColorMap(f);
  Detection d;
  d.bbox = cv::Rect(10, 10, 5, 5);
  d.mask = cv::Mat(5, 5, CV_8U, cv::Scalar(255));
  expectError([&] { registerMaskRoi(d, map, cv::Rect(150, 0, 20, 20)); },
              ErrorCode::kInvalidArgument, "roi");
  const DepthRoiIndex other(cv::Mat(10, 10, CV_32SC2, cv::Scalar(0, 0)));
  expectError([&] { localize(d, f, LocalizationParams{}, &map, &other); },
              ErrorCode::kInvalidArgument, "index");
  expectError([&] { splitByDepth(d, f, map, DepthSplitParams{}, true, &other); },
              ErrorCode::kInvalidArgument, "index");
  expectError([&] { findPeduncle(d, f, PeduncleParams{}, &map, &other); },
              ErrorCode::kInvalidArgument, "index");
}

TEST(DepthRoiIndex, LocalizationAndDepthSplitUnchanged) {
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const RgbdFrame f = baselineFrame(seed);
    FlowerDetector det(PipelineConfig::fiore());
    auto r = det.detect(f.color, View::kClose);
    ASSERT_FALSE(r.detections.empty()) << seed;
    const cv::Mat map = depthToColorMap(f);
    const DepthRoiIndex index(map);
    const LocalizationParams lp = det.config().localization;
    for (const Detection& d : r.detections) {
      std::optional<FlowerLocation> a, b;
      try {
        a = localize(d, f, lp, &map);  // map only: whole-image passes
      } catch (const Error&) {
      }
      try {
        b = localize(d, f, lp, &map, &index);
      } catch (const Error&) {
      }
      ASSERT_EQ(a.has_value(), b.has_value());
      if (a) {
        EXPECT_EQ(a->p_Camera_Flower, b->p_Camera_Flower);
        EXPECT_EQ(a->depth.valid, b->depth.valid);
        EXPECT_EQ(a->depth.inliers, b->depth.inliers);
        EXPECT_EQ(a->centroid_depth, b->centroid_depth);
      }
      const DepthSplit s0 = splitByDepth(d, f, map, DepthSplitParams{}, true);
      const DepthSplit s1 = splitByDepth(d, f, map, DepthSplitParams{}, true, &index);
      ASSERT_EQ(s0.pieces.size(), s1.pieces.size());
      for (std::size_t k = 0; k < s0.pieces.size(); ++k) {
        EXPECT_EQ(s0.pieces[k].bbox, s1.pieces[k].bbox);
        EXPECT_EQ(cv::countNonZero(s0.pieces[k].mask != s1.pieces[k].mask), 0);
        EXPECT_EQ(s0.depth[k], s1.depth[k]);
      }
    }
  }
}

// Everything the pipeline outputs for one frame, for exact comparison.
struct Outcome {
  std::vector<cv::Rect> boxes;
  std::vector<cv::Mat> masks;
  std::vector<Vec3> points;
  std::vector<int> types;
  std::vector<Vec3> cuts;
};
Outcome runAll(const RgbdFrame& f) {
  FlowerDetector det(PipelineConfig::fiore());
  auto r = det.detect(f.color, View::kClose);
  const cv::Mat map = depthToColorMap(f);
  auto located = refineDetections(std::move(r.detections), f, det.config().localization,
                                  RefineParams{}, true, map);
  Outcome o;
  for (const LocatedDetection& ld : located) {
    o.boxes.push_back(ld.detection.bbox);
    o.masks.push_back(ld.detection.mask.clone());
    o.points.push_back(ld.location ? ld.location->p_Camera_Flower : Vec3::Constant(-1));
    o.types.push_back(static_cast<int>(ld.detection.type));
    const PeduncleResult p = findPeduncle(ld.detection, f, PeduncleParams{}, &map);
    o.cuts.push_back(p.found() ? p.p_Camera_Cut : Vec3::Constant(-1));
  }
  return o;
}
void expectSame(const Outcome& a, const Outcome& b, const std::string& what) {
  ASSERT_EQ(a.boxes.size(), b.boxes.size()) << what;
  for (std::size_t i = 0; i < a.boxes.size(); ++i) {
    EXPECT_EQ(a.boxes[i], b.boxes[i]) << what;
    EXPECT_EQ(cv::countNonZero(a.masks[i] != b.masks[i]), 0) << what;
    EXPECT_EQ(a.points[i], b.points[i]) << what;  // bit-identical
    EXPECT_EQ(a.types[i], b.types[i]) << what;
    EXPECT_EQ(a.cuts[i], b.cuts[i]) << what;
  }
}

TEST(Determinism, SameFrameSameResultAnyThreadCount) {
  const int threads = cv::getNumThreads();
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const RgbdFrame f = baselineFrame(seed);
    const Outcome first = runAll(f);
    ASSERT_FALSE(first.boxes.empty());
    expectSame(first, runAll(f), "repeat, seed " + std::to_string(seed));
    cv::setNumThreads(1);
    const Outcome single = runAll(f);
    cv::setNumThreads(threads);
    expectSame(first, single, "1 thread, seed " + std::to_string(seed));
  }
}

}  // namespace
}  // namespace fiore::perception
