#pragma once
// The flower detection pipeline and its two named configurations:
//  - thesis(): the thesis' pipeline as published (listing B.1 + C.1, 4.3.2-4.3.4): k-means on
//    every pixel, one flower cluster by the mean-RGB rule, Otsu binarization, bwareaopen(20),
//    imfill, labelling; depth at the shrunk centroid; pre-approach eta along the optical axis.
//  - fiore(): brightness-normalized colour (shading and light level removed, hue kept) tested
//    per pixel against the identification range (the k-means path stays available: subsample
//    fit, centres reused, all passing clusters merged), touching flowers split, robust median
//    depth on reprojected masks, pre-approach exactly eta along the viewing ray with a
//    continuous roll. refine.hpp and peduncle.hpp add the depth-based steps after localization.

#include <string>
#include <vector>

#include "perception/color.hpp"
#include "perception/localization.hpp"
#include "perception/segmentation.hpp"
#include "perception/types.hpp"

namespace fiore::perception {

// Far view: identification only (is there a flower?); close view: ripeness too (4.3.3).
enum class View { kFar, kClose };

enum class ColourStage {
  kKmeans,      // appendix B: k-means in a*b*, flower clusters by the mean-RGB rule
  kPixelRange,  // the identification range per pixel (meant for brightness-normalized colour)
};

enum class Binarize {
  kOtsuGray,     // listing C.1: grey of the masked cluster image, Otsu threshold
  kClusterMask,  // the cluster's label mask itself (no threshold to fool on dark petals)
};

struct PipelineConfig {
  std::string name = "fiore";
  // Colour
  ColourStage colour_stage = ColourStage::kKmeans;
  int normalize_min_value = 0;  // > 0: normalizeBrightness() first (fiore); 0: raw RGB (thesis)
  KmeansParams kmeans;
  bool reuse_centres = false;  // seed the next frame's fit with this frame's centres
  MeanRgbRule cluster_rule;
  bool merge_passing_clusters = false;
  RgbRange identification = RgbRange::identification();
  RgbRange ripeness = RgbRange::ripeness();
  double presence_fraction = 0.25;  // a cluster signals flowers when this share is in range
  double ripe_fraction = 0.5;       // a detection is ripe when this share is in the ripe range
  // Separation
  Binarize binarize = Binarize::kOtsuGray;
  int min_area = 20;     // px (bwareaopen)
  int close_radius = 0;  // px (imclose with a disk; 0 in the thesis)
  bool fill_holes = true;
  bool split_touching = false;
  SplitParams split;
  // 3D
  LocalizationParams localization;

  static PipelineConfig thesis();
  static PipelineConfig fiore();
  // Throws fiore::Error(kInvalidArgument) naming the field that is out of range.
  void validate() const;
};

struct DetectionResult {
  View view = View::kFar;
  bool flowers_present = false;      // some cluster passes the rule and presence_fraction
  std::vector<int> flower_clusters;  // indices into clustering.centres, best first
  Clustering clustering;
  cv::Mat flower_mask;  // CV_8U 0/255, the separation stage's input after binarization
  std::vector<Detection> detections;
};

class FlowerDetector {
 public:
  explicit FlowerDetector(PipelineConfig config);
  const PipelineConfig& config() const { return config_; }

  // Colour stage + separation on one BGR8 image (brightness-normalized first when the config
  // says so). In the far view the detections carry the
  // identification result and ripe = false; in the close view ripeness is evaluated.
  DetectionResult detect(const cv::Mat& bgr, View view = View::kClose);

  // Forget the centres kept for reuse (e.g. when the camera moves to another plant).
  void resetCentres() { centres_.clear(); }
  const std::vector<cv::Vec2f>& centres() const { return centres_; }

 private:
  PipelineConfig config_;
  std::vector<cv::Vec2f> centres_;
};

// Confidence in [0, 1] from colour (share of mask pixels in the identification or ripeness
// range, whichever is larger), shape (solidity: area / convex hull area) and size (area
// relative to 4 x min_area, saturating): 0.5 colour + 0.3 solidity + 0.2 size.
double computeConfidence(const Detection& d, int min_area);

}  // namespace fiore::perception
