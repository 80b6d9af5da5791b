#pragma once
// 3D localization (thesis 4.3.4): registration of a colour detection to the depth image, a
// depth estimate, pinhole back-projection, and the pre-approach pose at a distance eta from
// the flower with the tool z axis pointing at it (eqs. 4.41-4.51, derived afresh: see below).

#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "core/geometry.hpp"
#include "perception/types.hpp"

namespace fiore::perception {

enum class Registration {
  kScale,      // thesis: shrink the colour image to the depth resolution (same optical centre)
  kReproject,  // each valid depth pixel is back-projected, moved by X_ColorDepth and projected
               // into the colour image: exact for any intrinsics and extrinsic
};

enum class DepthEstimate {
  kCentroidPixel,  // thesis: D(X_I, Y_I) at the registered centroid
  kRobustMedian,   // median of the mask's valid depths after a MAD outlier rejection
};

// Eq. 4.41 puts the pre-approach point eta closer along the optical axis (z - eta), which on
// the viewing ray is eta * |ray| / z away from the flower; kViewingRay keeps exactly eta.
enum class OffsetMode { kOpticalAxis, kViewingRay };

// Roll about the approach axis. The thesis' R = Rz(phi) Ry(theta) (ZYZ with psi = 0) rolls the
// frame by phi, which jumps by pi when the flower crosses the optical axis; kMinimal uses
// Rz(phi) Ry(theta) Rz(-phi), the smallest rotation taking z onto the ray (continuous there).
enum class ApproachRoll { kThesisPsiZero, kMinimal };

struct LocalizationParams {
  Registration registration = Registration::kReproject;
  DepthEstimate depth = DepthEstimate::kRobustMedian;
  double min_depth = 0.05, max_depth = 6.0;  // m; returns outside are rejected
  double mad_k = 3.0;       // inliers: |z - median| <= max(mad_k * 1.4826 * MAD, mad_floor)
  double mad_floor = 0.01;  // m
  int erode_px = 1;         // erode the registered mask (depth px) to avoid edge mixing
  double eta = 0.35;        // m, pre-approach offset (thesis: 0.30-0.40)
  OffsetMode offset = OffsetMode::kViewingRay;
  ApproachRoll roll = ApproachRoll::kMinimal;
  // The camera sees the bloom's near surface, so p_Camera_Flower lies in front of the bloom's
  // centre. For a sphere of radius R the mean depth of the visible surface is 2R/3 in front of
  // its centre (the mean of sqrt(R^2 - rho^2) over the disc of radius R): 30 mm for an open
  // male's R = 45 mm (petal tips) is an upper bound; the cup is hollow and shallower seen from
  // the side, and 15 mm is what the evaluation's tuning seeds (1-5) favour (30 mm: 18.9 / 46.6
  // mm median / p95 from the link origin, 15 mm: 13.1 / 41.0). Used for
  // FlowerLocation::p_Camera_Centre only; 0 turns the correction off.
  double centre_depth_offset = 0.015;  // m
};

// X = (u - cx) Z / fx, Y = (v - cy) Z / fy, Z: pinhole back-projection (eqs. 4.42-4.43 with
// eta = 0). Z is depth along the optical axis (REP-118), not range along the ray.
Vec3 backProject(const CameraIntrinsics& k, const cv::Point2d& px, double z);
// Inverse: pixel of a point in front of the camera (z > 0).
cv::Point2d project(const CameraIntrinsics& k, const Vec3& p);

// Colour pixel (rounded, CV_32SC2 at depth size; (-1, -1) behind the colour camera) seen by
// each depth pixel: back-project with the depth intrinsics at the measured depth (1 m where
// there is no return, exact when the two frames share an origin), move by X_ColorDepth,
// project with the colour intrinsics. Returns the colour camera cannot see (behind a nearer
// surface by > 2 cm + 1 % z^2 in a z-buffer of ~1.25 depth-pixel cells; only with a
// baseline) also map to (-1, -1). Computed once per frame, shared by its detections.
cv::Mat depthToColorMap(const RgbdFrame& f);

// The detection's mask at the depth resolution (CV_8U 0/255, depth image size). kReproject
// uses `map` from depthToColorMap() when given, else computes it.
cv::Mat registerMask(const Detection& d, const RgbdFrame& f, Registration mode,
                     const cv::Mat* map = nullptr);

// Extents of a depthToColorMap(): for every depth row the colour rows its pixels reach, for
// every depth column the colour columns (unmapped pixels skipped). roi() bounds, exactly, the
// depth pixels that can land in a colour box, so per-detection passes (registration, depth
// split, robust depth, peduncle) scan that window instead of the whole depth image. Built once
// per frame in one pass over the map.
class DepthRoiIndex {
 public:
  DepthRoiIndex() = default;
  // Throws fiore::Error(kInvalidArgument) for a map that is empty or not CV_32SC2.
  explicit DepthRoiIndex(const cv::Mat& map);
  // Depth-pixel window holding every depth pixel whose colour pixel lies in colour_box, grown
  // by pad px on each side and clipped to the depth image; empty when no pixel can.
  cv::Rect roi(const cv::Rect& colour_box, int pad = 0) const;
  cv::Size size() const { return size_; }

 private:
  cv::Size size_;
  std::vector<int> rowMinY_, rowMaxY_, colMinX_, colMaxX_;
};

// kReproject registration inside `roi` only (a window of the depth image holding every depth
// pixel that maps into the detection, e.g. DepthRoiIndex::roi(d.bbox)): CV_8U 0/255 of roi's
// size, equal to registerMask(d, f, kReproject, &map)(roi). Throws fiore::Error(kInvalidArgument)
// for a malformed mask or map, or a roi outside the map.
cv::Mat registerMaskRoi(const Detection& d, const cv::Mat& map, const cv::Rect& roi);

struct DepthStats {
  double depth = 0;  // m
  int valid = 0;     // valid returns inside the mask
  int inliers = 0;   // of those, kept by the outlier rejection
};
// Median depth over the valid pixels of `mask` (0/NaN/inf and out-of-range values skipped),
// then the median of the inliers of a MAD test. Throws fiore::Error(kNoSolution) when the mask
// holds no valid depth.
DepthStats robustDepth(const cv::Mat& depth, const cv::Mat& mask, const LocalizationParams& p);

struct FlowerLocation {
  Vec3 p_Camera_Flower = Vec3::Zero();  // colour optical frame
  cv::Point2d centroid_depth;           // registered centroid, depth px
  DepthStats depth;
  // Estimate of the bloom's centre (the flower link origin, inside the cup): p_Camera_Flower
  // moved centre_depth_offset farther along its viewing ray. p_Camera_Flower keeps its meaning
  // (the visible surface, what the depth measures); with a peduncle found in the close view,
  // flowerCentre() (peduncle.hpp) gives a better estimate from the flower base and axis.
  Vec3 p_Camera_Centre = Vec3::Zero();
};
// Registration + depth + back-projection at the depth resolution, moved into the colour
// optical frame by X_ColorDepth. Validates the frame. `map`: as for registerMask().
FlowerLocation localize(const Detection& d, const RgbdFrame& f, const LocalizationParams& p,
                        const cv::Mat* map = nullptr);
// Same, kReproject restricted to the detection's window of `index` (built from *map): the
// same result at a fraction of the cost. index == nullptr: as above.
FlowerLocation localize(const Detection& d, const RgbdFrame& f, const LocalizationParams& p,
                        const cv::Mat* map, const DepthRoiIndex* index);

// Every detection of one frame, sharing one depth-to-colour map; fills each centroid_depth.
// A detection without usable depth (kNoSolution) gets std::nullopt; malformed input throws.
std::vector<std::optional<FlowerLocation>> localizeAll(std::vector<Detection>& detections,
                                                       const RgbdFrame& f,
                                                       const LocalizationParams& p);
// Same with the frame's depthToColorMap() already computed (kReproject; ignored by kScale).
std::vector<std::optional<FlowerLocation>> localizeAll(std::vector<Detection>& detections,
                                                       const RgbdFrame& f,
                                                       const LocalizationParams& p,
                                                       const cv::Mat* map);
// Same with the map's DepthRoiIndex already built (index may be nullptr: built here).
std::vector<std::optional<FlowerLocation>> localizeAll(std::vector<Detection>& detections,
                                                       const RgbdFrame& f,
                                                       const LocalizationParams& p,
                                                       const cv::Mat* map,
                                                       const DepthRoiIndex* index);

// Pre-approach pose (4.44-4.51). Spherical coordinates of the flower point P = (x, y, z):
// r = |P|, polar theta = atan2(sqrt(x^2 + y^2), z) (from +z), azimuth phi = atan2(y, x) (the
// printed 4.45/4.46 swap the two names). R = Rz(phi) Ry(theta) [Rz(psi)] maps z onto P / r.
struct ApproachPose {
  Pose X_Camera_PreApproach = Pose::Identity();  // frame for tool0: z axis points at the flower
  Vec3 p_Camera_Flower = Vec3::Zero();
  double phi = 0, theta = 0, psi = 0;  // ZYZ angles of the rotation (eq. 4.51 minimal form)
};
// Throws fiore::Error(kInvalidArgument) for a non-finite point, z <= 0 or eta < 0, and
// kNoSolution when the flower is not farther than eta.
ApproachPose preApproach(const Vec3& p_Camera_Flower, double eta, OffsetMode offset,
                         ApproachRoll roll);

struct MapApproach {
  Pose X_Map_PreApproach = Pose::Identity();
  Vec3 p_Map_Flower = Vec3::Zero();
};
// X_Map_Camera: pose of the colour optical frame in `map` at the frame's stamp.
MapApproach toMap(const Pose& X_Map_Camera, const ApproachPose& a);

}  // namespace fiore::perception
