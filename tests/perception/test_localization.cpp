#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "perception/localization.hpp"
#include "robots/kinematics/euler_zyz.hpp"
#include "synthetic.hpp"

namespace fiore::perception {
namespace {

using test::expectError;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Colour 640x480, depth 320x240 with exactly half the focal length: the same camera at half
// resolution (pixel centres aligned), so the thesis' shrink is exact.
RgbdFrame planeFrame(float z) {
  RgbdFrame f;
  f.color_intrinsics = test::intrinsics(640, 480, 500);
  f.depth_intrinsics = test::intrinsics(320, 240, 250);
  f.color = test::image(640, 480);
  f.depth = cv::Mat(240, 320, CV_32F, cv::Scalar(z));
  return f;
}

Detection rectDetection(cv::Rect r) {
  Detection d;
  d.bbox = r;
  d.mask = cv::Mat(r.size(), CV_8U, cv::Scalar(255));
  d.area = r.area();
  d.centroid_color = {r.x + (r.width - 1) / 2.0, r.y + (r.height - 1) / 2.0};
  return d;
}

TEST(Localization, BackProjectionIsThePinholeInverse) {
  const CameraIntrinsics k{640, 480, 600, 550, 320.5, 241.0};
  const Vec3 p = backProject(k, {100.5, 400.0}, 1.6);
  EXPECT_DOUBLE_EQ(p.x(), (100.5 - 320.5) * 1.6 / 600);
  EXPECT_DOUBLE_EQ(p.y(), (400.0 - 241.0) * 1.6 / 550);
  EXPECT_DOUBLE_EQ(p.z(), 1.6);
  const cv::Point2d px = project(k, p);
  EXPECT_NEAR(px.x, 100.5, 1e-12);
  EXPECT_NEAR(px.y, 400.0, 1e-12);
}

void expectOnPlane(const LocalizationParams& p) {
  const RgbdFrame f = planeFrame(1.25f);
  const Detection d = rectDetection(cv::Rect(200, 300, 60, 40));  // centroid (229.5, 319.5)
  const FlowerLocation loc = localize(d, f, p);
  EXPECT_DOUBLE_EQ(loc.depth.depth, 1.25);
  EXPECT_NEAR(loc.p_Camera_Flower.x(), (229.5 - 319.5) * 1.25 / 500, 1e-12);
  EXPECT_NEAR(loc.p_Camera_Flower.y(), (319.5 - 239.5) * 1.25 / 500, 1e-12);
  EXPECT_DOUBLE_EQ(loc.p_Camera_Flower.z(), 1.25);
  EXPECT_NEAR(loc.centroid_depth.x, 114.5, 1e-12);
  EXPECT_NEAR(loc.centroid_depth.y, 159.5, 1e-12);
}

TEST(Localization, PlaneAtKnownDepthThesisScaleAndCentroidPixel) {
  LocalizationParams p;
  p.registration = Registration::kScale;
  p.depth = DepthEstimate::kCentroidPixel;
  expectOnPlane(p);
}

TEST(Localization, PlaneAtKnownDepthReprojectAndMedian) {
  LocalizationParams p;  // defaults: reproject + robust median
  expectOnPlane(p);
  p.erode_px = 0;
  expectOnPlane(p);
}

TEST(Localization, ScaledMaskCoversTheShrunkRectangle) {
  const RgbdFrame f = planeFrame(1.0f);
  const Detection d = rectDetection(cv::Rect(200, 300, 60, 40));
  for (Registration mode : {Registration::kScale, Registration::kReproject}) {
    const cv::Mat m = registerMask(d, f, mode);
    EXPECT_EQ(cv::countNonZero(m), 30 * 20);
    EXPECT_EQ(cv::boundingRect(m), cv::Rect(100, 150, 30, 20));
  }
}

TEST(Localization, ReprojectionHonoursTheExtrinsic) {
  // Depth sensor 5 cm to the right of the colour camera (p_Color = p_Depth + (0.05, 0, 0)).
  RgbdFrame f = planeFrame(1.0f);
  f.X_ColorDepth = Pose::Identity();
  f.X_ColorDepth.translation() = Vec3(0.05, 0, 0);
  const Detection d = rectDetection(cv::Rect(300, 220, 40, 40));  // centroid (319.5, 239.5)
  const FlowerLocation loc = localize(d, f, LocalizationParams{});
  EXPECT_NEAR(loc.p_Camera_Flower.x(), 0.0, 0.004);  // within one depth pixel at 1 m
  EXPECT_NEAR(loc.p_Camera_Flower.y(), 0.0, 1e-12);
  EXPECT_DOUBLE_EQ(loc.p_Camera_Flower.z(), 1.0);
  // The depth image sees the flower shifted by fx_d * 0.05 / 1 = 12.5 px to the left.
  EXPECT_NEAR(loc.centroid_depth.x, 159.5 - 12.5, 0.6);
}

// A Gen3-like pair: colour 1280x720, depth 480x270 with a wider field of view than the colour
// stream (not a scaled copy). The thesis' shrink assumes a scaled copy and misplaces the
// flower off-axis; reprojection through both intrinsics does not.
TEST(Localization, DifferentFieldsOfViewNeedReprojection) {
  RgbdFrame f;
  f.color_intrinsics = {1280, 720, 910, 910, 639.5, 359.5};
  f.depth_intrinsics = {480, 270, 300, 300, 239.5, 134.5};  // a scaled copy would have 341.25
  f.color = test::image(1280, 720);
  f.depth = cv::Mat(270, 480, CV_32F, cv::Scalar(0.8f));
  const Detection d = rectDetection(cv::Rect(1000, 500, 40, 40));  // centroid (1019.5, 519.5)
  const Vec3 truth = backProject(f.color_intrinsics, d.centroid_color, 0.8);
  const cv::Mat map = depthToColorMap(f);
  const FlowerLocation good = localize(d, f, LocalizationParams{}, &map);
  EXPECT_NEAR((good.p_Camera_Flower - truth).norm(), 0, 0.002);       // within a depth pixel
  const FlowerLocation again = localize(d, f, LocalizationParams{});  // map computed inside
  EXPECT_NEAR((again.p_Camera_Flower - good.p_Camera_Flower).norm(), 0, 1e-15);
  LocalizationParams thesis;
  thesis.registration = Registration::kScale;
  thesis.depth = DepthEstimate::kCentroidPixel;
  const FlowerLocation shrunk = localize(d, f, thesis);
  EXPECT_GT((shrunk.p_Camera_Flower - truth).norm(), 0.03);  // centimetres off
  const cv::Mat wrong(10, 10, CV_32SC2);
  expectError([&] { localize(d, f, LocalizationParams{}, &wrong); }, ErrorCode::kInvalidArgument,
              "depth-to-colour map must be CV_32SC2");
}

TEST(Localization, RobustMedianRejectsHolesAndOutliers) {
  cv::Mat depth(20, 20, CV_32F, cv::Scalar(1.25f));
  cv::Mat mask(20, 20, CV_8U, cv::Scalar(255));
  for (int i = 0; i < 60; ++i)
    depth.at<float>(i / 20, i % 20) = 0.0f;  // holes
  for (int i = 60; i < 90; ++i)
    depth.at<float>(i / 20, i % 20) = NAN;  // holes
  for (int i = 90; i < 130; ++i)
    depth.at<float>(i / 20, i % 20) = 3.0f;  // background
  for (int i = 130; i < 150; ++i)
    depth.at<float>(i / 20, i % 20) = 0.4f;  // a leaf
  for (int i = 150; i < 160; ++i)
    depth.at<float>(i / 20, i % 20) = INFINITY;  // invalid
  for (int i = 160; i < 200; ++i)
    depth.at<float>(i / 20, i % 20) = 1.25f + (i % 2 ? 0.002f : -0.002f);
  mask.at<uchar>(19, 19) = 0;
  depth.at<float>(19, 19) = 100.0f;  // outside the mask: ignored
  const DepthStats s = robustDepth(depth, mask, LocalizationParams{});
  EXPECT_EQ(s.valid, 400 - 1 - 100);
  EXPECT_EQ(s.inliers, s.valid - 60);
  EXPECT_NEAR(s.depth, 1.25, 1e-6);
}

TEST(Localization, AllInvalidDepthIsAnError) {
  RgbdFrame f = planeFrame(0.0f);
  f.depth(cv::Rect(0, 0, 160, 240)).setTo(NAN);
  const Detection d = rectDetection(cv::Rect(200, 300, 60, 40));
  expectError([&] { localize(d, f, LocalizationParams{}); }, ErrorCode::kNoSolution,
              "no valid depth return inside the flower mask");
  LocalizationParams thesis;
  thesis.registration = Registration::kScale;
  thesis.depth = DepthEstimate::kCentroidPixel;
  expectError([&] { localize(d, f, thesis); }, ErrorCode::kNoSolution,
              "no valid depth return at the flower centroid");
  f.depth.setTo(9.0f);  // beyond max_depth
  expectError([&] { localize(d, f, LocalizationParams{}); }, ErrorCode::kNoSolution,
              "no valid depth return");
}

TEST(Localization, MalformedFramesAreRejected) {
  const Detection d = rectDetection(cv::Rect(200, 300, 60, 40));
  RgbdFrame f = planeFrame(1.0f);
  f.color = cv::Mat();
  expectError([&] { localize(d, f, {}); }, ErrorCode::kInvalidArgument, "color: image is empty");
  f = planeFrame(1.0f);
  f.depth = cv::Mat(200, 320, CV_32F, cv::Scalar(1.0f));
  expectError([&] { localize(d, f, {}); }, ErrorCode::kInvalidArgument,
              "image is 320x200 but depth_intrinsics say 320x240");
  f = planeFrame(1.0f);
  f.color_intrinsics.width = 1280;
  expectError([&] { localize(d, f, {}); }, ErrorCode::kInvalidArgument,
              "image is 640x480 but color_intrinsics say 1280x480");
  f = planeFrame(1.0f);
  f.depth_intrinsics.fx = kNaN;
  expectError([&] { localize(d, f, {}); }, ErrorCode::kInvalidArgument,
              "fx, fy, cx and cy must be finite");
  f = planeFrame(1.0f);
  f.color_intrinsics.cy = std::numeric_limits<double>::infinity();
  expectError([&] { localize(d, f, {}); }, ErrorCode::kInvalidArgument, "color_intrinsics");
  f = planeFrame(1.0f);
  f.depth_intrinsics.fy = -250;
  expectError([&] { localize(d, f, {}); }, ErrorCode::kInvalidArgument,
              "focal lengths fx and fy must be positive");
  f = planeFrame(1.0f);
  f.depth.convertTo(f.depth, CV_16U);
  expectError([&] { localize(d, f, {}); }, ErrorCode::kInvalidArgument, "CV_32FC1");
  f = planeFrame(1.0f);
  f.X_ColorDepth.translation().x() = kNaN;
  expectError([&] { localize(d, f, {}); }, ErrorCode::kInvalidArgument, "X_ColorDepth");
  f = planeFrame(1.0f);
  Detection off = rectDetection(cv::Rect(700, 500, 10, 10));  // outside the image
  expectError([&] { localize(off, f, {}); }, ErrorCode::kNoSolution, "outside the depth image");
  LocalizationParams bad;
  bad.max_depth = 0.01;
  expectError([&] { localize(d, planeFrame(1.0f), bad); }, ErrorCode::kInvalidArgument,
              "min_depth < max_depth");
}

void expectApproach(const Vec3& P, double eta, ApproachRoll roll) {
  const ApproachPose a = preApproach(P, eta, OffsetMode::kViewingRay, roll);
  const Pose& X = a.X_Camera_PreApproach;
  const Vec3 z = X.linear().col(2);
  const Vec3 toFlower = P - X.translation();
  EXPECT_NEAR((P - X.translation()).norm(), eta, 1e-12);      // exactly eta away
  EXPECT_NEAR((z - toFlower.normalized()).norm(), 0, 1e-12);  // z points at the flower
  EXPECT_NEAR((z - P.normalized()).norm(), 0, 1e-12);         // along the viewing ray
  EXPECT_NEAR(X.translation().cross(P).norm(), 0, 1e-12);     // origin on the ray
  EXPECT_NEAR((X.linear().transpose() * X.linear() - Mat3::Identity()).norm(), 0, 1e-12);
  EXPECT_NEAR(X.linear().determinant(), 1, 1e-12);
  // The angles are a ZYZ triple of R (eq. 4.51): R = Rz(phi) Ry(theta) Rz(psi).
  const Mat3 R = robots::rotationFromZyz({a.phi, a.theta, a.psi});
  EXPECT_NEAR((R - X.linear()).norm(), 0, 1e-12);
  // Spherical coordinates from their definitions: theta from +z, phi from +x in the xy plane.
  EXPECT_NEAR(std::cos(a.theta), P.z() / P.norm(), 1e-12);
  if (P.head<2>().norm() > 0) {
    EXPECT_NEAR(std::cos(a.phi), P.x() / P.head<2>().norm(), 1e-12);
    EXPECT_NEAR(std::sin(a.phi), P.y() / P.head<2>().norm(), 1e-12);
  }
}

TEST(PreApproach, ToolZPointsAtTheFlowerFromEta) {
  for (ApproachRoll roll : {ApproachRoll::kThesisPsiZero, ApproachRoll::kMinimal}) {
    expectApproach({0.2, -0.1, 1.0}, 0.35, roll);
    expectApproach({-0.3, 0.25, 0.8}, 0.30, roll);  // phi in the third quadrant (atan2)
    expectApproach({-0.3, -0.01, 0.9}, 0.40, roll);
    expectApproach({0.0, 0.0, 1.1}, 0.35, roll);  // on the optical axis: identity rotation
  }
}

TEST(PreApproach, ThesisMatrixAndMinimalRoll) {
  const Vec3 P(0.2, -0.1, 1.0);
  const ApproachPose t =
      preApproach(P, 0.35, OffsetMode::kViewingRay, ApproachRoll::kThesisPsiZero);
  const Mat3& R = t.X_Camera_PreApproach.linear();
  const double cp = std::cos(t.phi), sp = std::sin(t.phi), ct = std::cos(t.theta),
               st = std::sin(t.theta);
  // Rz(phi) Ry(theta) entry by entry; the printed 4.49 has sin(phi) cos(theta) at (2, 3).
  Mat3 expected;
  expected << cp * ct, -sp, cp * st, sp * ct, cp, sp * st, -st, 0, ct;
  EXPECT_NEAR((R - expected).norm(), 0, 1e-12);
  EXPECT_DOUBLE_EQ(t.psi, 0.0);
  // Minimal roll: the rotation axis is perpendicular to z (no twist about the ray).
  const ApproachPose m = preApproach(P, 0.35, OffsetMode::kViewingRay, ApproachRoll::kMinimal);
  const Eigen::AngleAxisd aa(m.X_Camera_PreApproach.linear());
  EXPECT_NEAR(aa.axis().z(), 0, 1e-12);
  EXPECT_NEAR(aa.angle(), std::acos(P.normalized().z()), 1e-12);
  // Continuity across the optical axis: flowers just left and right of it give nearby frames
  // with the minimal roll, frames rolled by about pi with the thesis' psi = 0.
  auto rot = [](const Vec3& p, ApproachRoll r) -> Mat3 {
    return preApproach(p, 0.3, OffsetMode::kViewingRay, r).X_Camera_PreApproach.linear();
  };
  const Vec3 left(-1e-3, 0, 1), right(1e-3, 0, 1);
  EXPECT_LT((rot(left, ApproachRoll::kMinimal) - rot(right, ApproachRoll::kMinimal)).norm(), 1e-2);
  EXPECT_GT(
      (rot(left, ApproachRoll::kThesisPsiZero) - rot(right, ApproachRoll::kThesisPsiZero)).norm(),
      2.0);
}

TEST(PreApproach, ThesisOffsetAlongTheOpticalAxis) {
  const Vec3 P(0.3, 0.2, 1.0);
  const ApproachPose a =
      preApproach(P, 0.35, OffsetMode::kOpticalAxis, ApproachRoll::kThesisPsiZero);
  const Vec3 o = a.X_Camera_PreApproach.translation();
  // Eqs. 4.41-4.43 with D = 1: z = D - eta, x = z (X_I - cx) / fx = z * P.x / P.z.
  EXPECT_NEAR(o.z(), 0.65, 1e-12);
  EXPECT_NEAR(o.x(), 0.65 * 0.3, 1e-12);
  EXPECT_NEAR(o.y(), 0.65 * 0.2, 1e-12);
  EXPECT_NEAR((P - o).norm(), 0.35 * P.norm() / P.z(), 1e-12);  // more than eta off-axis
}

TEST(PreApproach, MapFrame) {
  const Vec3 P(0.1, 0.05, 0.9);
  const ApproachPose a = preApproach(P, 0.35, OffsetMode::kViewingRay, ApproachRoll::kMinimal);
  // Camera optical frame looking along map +x from (1, 2, 0.8): z_opt = x_map, x_opt = -y_map,
  // y_opt = -z_map.
  Pose X_Map_Camera = Pose::Identity();
  Mat3 R;
  R << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  X_Map_Camera.linear() = R;
  X_Map_Camera.translation() = Vec3(1, 2, 0.8);
  const MapApproach m = toMap(X_Map_Camera, a);
  EXPECT_NEAR((m.p_Map_Flower - Vec3(1 + 0.9, 2 - 0.1, 0.8 - 0.05)).norm(), 0, 1e-12);
  const Vec3 z = m.X_Map_PreApproach.linear().col(2);
  const Vec3 toFlower = m.p_Map_Flower - m.X_Map_PreApproach.translation();
  EXPECT_NEAR(toFlower.norm(), 0.35, 1e-12);
  EXPECT_NEAR((z - toFlower.normalized()).norm(), 0, 1e-12);
  Pose bad = X_Map_Camera;
  bad.translation().z() = kNaN;
  expectError([&] { toMap(bad, a); }, ErrorCode::kInvalidArgument, "X_Map_Camera");
}

TEST(PreApproach, RejectsBadInput) {
  expectError(
      [] {
        preApproach({0, 0, 0.3}, 0.35, OffsetMode::kViewingRay, ApproachRoll::kMinimal);
      },
      ErrorCode::kNoSolution, "not farther than eta");
  expectError(
      [] {
        preApproach({0, 0, -1}, 0.35, OffsetMode::kViewingRay, ApproachRoll::kMinimal);
      },
      ErrorCode::kInvalidArgument, "in front of the camera");
  expectError(
      [] {
        preApproach({kNaN, 0, 1}, 0.35, OffsetMode::kViewingRay, ApproachRoll::kMinimal);
      },
      ErrorCode::kInvalidArgument, "must be finite");
  expectError(
      [] {
        preApproach({0, 0, 1}, -0.1, OffsetMode::kViewingRay, ApproachRoll::kMinimal);
      },
      ErrorCode::kInvalidArgument, "eta");
}

}  // namespace
}  // namespace fiore::perception
