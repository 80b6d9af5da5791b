#include "perception/pipeline.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "core/error.hpp"

namespace fiore::perception {

PipelineConfig PipelineConfig::thesis() {
  PipelineConfig c;
  c.name = "thesis";
  c.colour_stage = ColourStage::kKmeans;
  c.normalize_min_value = 0;
  c.kmeans.clusters = 3;  // listing B.1: n_Clusters = 3, 'NumAttempt', 3
  c.kmeans.attempts = 3;
  c.kmeans.fit_samples = 0;
  c.reuse_centres = false;
  c.merge_passing_clusters = false;
  c.binarize = Binarize::kOtsuGray;
  c.min_area = 20;  // bwareaopen(bw, 20)
  c.close_radius = 0;
  c.fill_holes = true;
  c.split_touching = false;
  c.localization.registration = Registration::kScale;
  c.localization.depth = DepthEstimate::kCentroidPixel;
  c.localization.erode_px = 0;
  c.localization.offset = OffsetMode::kOpticalAxis;
  c.localization.roll = ApproachRoll::kThesisPsiZero;
  c.localization.eta = 0.35;
  return c;
}

PipelineConfig PipelineConfig::fiore() {
  PipelineConfig c;
  c.name = "fiore";
  c.colour_stage = ColourStage::kPixelRange;
  c.normalize_min_value = 20;
  // Normalized colours bring soil and wood close to the petals' orange: one more cluster keeps
  // them apart (sky/walls, leaves, soil, flowers).
  c.kmeans.clusters = 4;
  c.kmeans.attempts = 3;
  c.kmeans.fit_samples = 20000;
  c.reuse_centres = true;
  c.merge_passing_clusters = true;
  c.binarize = Binarize::kClusterMask;
  c.min_area = 40;
  c.close_radius = 1;
  c.fill_holes = true;
  c.split_touching = true;
  c.split.min_area = c.min_area;
  c.localization.registration = Registration::kReproject;
  c.localization.depth = DepthEstimate::kRobustMedian;
  c.localization.erode_px = 1;
  c.localization.offset = OffsetMode::kViewingRay;
  c.localization.roll = ApproachRoll::kMinimal;
  c.localization.eta = 0.35;
  return c;
}

void PipelineConfig::validate() const {
  auto bad = [&](const char* field, const char* why) {
    throw Error(ErrorCode::kInvalidArgument, "PipelineConfig '" + name + "'", field, why);
  };
  if (kmeans.clusters < 2 || kmeans.clusters > 255) bad("kmeans.clusters", "K must be in [2, 255]");
  if (kmeans.attempts < 1) bad("kmeans.attempts", "must be >= 1");
  if (kmeans.max_iterations < 1) bad("kmeans.max_iterations", "must be >= 1");
  if (!(kmeans.epsilon >= 0)) bad("kmeans.epsilon", "must be >= 0");
  if (kmeans.fit_samples < 0) bad("kmeans.fit_samples", "must be >= 0");
  if (!(presence_fraction >= 0 && presence_fraction <= 1))
    bad("presence_fraction", "must be in [0, 1]");
  if (!(ripe_fraction >= 0 && ripe_fraction <= 1)) bad("ripe_fraction", "must be in [0, 1]");
  if (normalize_min_value < 0 || normalize_min_value > 255)
    bad("normalize_min_value", "must be in [0, 255]");
  if (min_area < 0) bad("min_area", "must be >= 0");
  if (close_radius < 0) bad("close_radius", "must be >= 0");
  if (!(split.peak_ratio > 0 && split.peak_ratio < 1)) bad("split.peak_ratio", "must be in (0, 1)");
  if (!std::isfinite(localization.eta) || localization.eta < 0)
    bad("localization.eta", "must be finite and >= 0");
}

double computeConfidence(const Detection& d, int min_area) {
  if (d.area <= 0 || d.mask.empty()) return 0.0;
  const double colour = std::max(d.identified_fraction, d.ripe_fraction);
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(d.mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
  std::vector<cv::Point> all;
  for (const auto& c : contours)
    all.insert(all.end(), c.begin(), c.end());
  double solidity = 1.0;
  if (all.size() >= 3) {
    std::vector<cv::Point> hull;
    cv::convexHull(all, hull);
    // Contour areas are measured between pixel centres: add half a pixel of perimeter so a
    // filled convex blob scores about 1.
    const double hullArea = cv::contourArea(hull) + 0.5 * cv::arcLength(hull, true) + 1.0;
    solidity = std::clamp(d.area / hullArea, 0.0, 1.0);
  }
  const double size = std::clamp(d.area / (4.0 * std::max(min_area, 1)), 0.0, 1.0);
  return std::clamp(0.5 * colour + 0.3 * solidity + 0.2 * size, 0.0, 1.0);
}

FlowerDetector::FlowerDetector(PipelineConfig config) : config_(std::move(config)) {
  config_.validate();
}

DetectionResult FlowerDetector::detect(const cv::Mat& raw, View view) {
  validateColor(raw, nullptr);
  // The pixel-range stage tests normalized colours in place and normalizes only the
  // detections' boxes afterwards (session 8: one pass less over the image, same result).
  const bool fused = config_.colour_stage == ColourStage::kPixelRange &&
                     config_.normalize_min_value > 0 && config_.binarize == Binarize::kClusterMask;
  const cv::Mat bgr = config_.normalize_min_value > 0 && !fused
                          ? normalizeBrightness(raw, config_.normalize_min_value)
                          : raw;
  DetectionResult out;
  out.view = view;
  cv::Mat clusterMask;
  if (config_.colour_stage == ColourStage::kPixelRange) {
    // Brightness-normalized colours make the identification range a per-pixel test: no
    // clusters for small or dim flowers to be merged into.
    clusterMask =
        fused ? normalizedRangeMask(raw, config_.normalize_min_value, config_.identification)
              : rangeMask(bgr, config_.identification);
    out.flowers_present = cv::countNonZero(clusterMask) >= std::max(config_.min_area, 1);
  } else {
    const cv::Mat ab = abPlane(bgr);

    const bool reuse = config_.reuse_centres && !centres_.empty();
    out.clustering = clusterAb(bgr, ab, config_.kmeans, config_.identification,
                               reuse ? centres_ : std::vector<cv::Vec2f>{});
    out.flower_clusters = flowerClusters(out.clustering, config_.cluster_rule);
    if (reuse && out.flower_clusters.empty()) {
      // The scene may have changed under the old centres: refit from scratch once.
      out.clustering = clusterAb(bgr, ab, config_.kmeans, config_.identification);
      out.flower_clusters = flowerClusters(out.clustering, config_.cluster_rule);
    }
    if (config_.reuse_centres) centres_ = out.clustering.centres;

    if (!config_.merge_passing_clusters && out.flower_clusters.size() > 1)
      out.flower_clusters.erase(out.flower_clusters.begin() + 1, out.flower_clusters.end());
    // Presence (4.3.2): the best flower cluster must hold enough identification-range pixels.
    out.flowers_present =
        !out.flower_clusters.empty() &&
        out.clustering.identified_fraction[out.flower_clusters[0]] >= config_.presence_fraction;
    if (out.flowers_present) {
      clusterMask = cv::Mat::zeros(bgr.size(), CV_8U);
      for (int k : out.flower_clusters)
        clusterMask |= (out.clustering.labels == k);
    }
  }
  if (!out.flowers_present) {
    out.flower_mask = cv::Mat::zeros(bgr.size(), CV_8U);
    return out;
  }

  cv::Mat bw =
      config_.binarize == Binarize::kOtsuGray ? binarizeOtsu(bgr, clusterMask) : clusterMask;
  bw = removeSmallAreas(bw, config_.min_area);
  bw = closeDisk(bw, config_.close_radius);
  if (config_.fill_holes) bw = fillHoles(bw);
  out.flower_mask = bw;

  std::vector<Region> regions;
  for (Region& r : labelRegions(bw)) {
    if (config_.split_touching) {
      for (Region& piece : splitTouching(r, config_.split))
        regions.push_back(std::move(piece));
    } else {
      regions.push_back(std::move(r));
    }
  }

  for (Region& r : regions) {
    Detection d;
    d.mask = std::move(r.mask);
    d.bbox = r.bbox;
    d.centroid_color = r.centroid;
    d.area = r.area;
    const cv::Mat roi =
        fused ? normalizeBrightness(raw(d.bbox), config_.normalize_min_value) : bgr(d.bbox);
    d.identified_fraction = rangeFraction(roi, d.mask, config_.identification);
    d.ripe_fraction = rangeFraction(roi, d.mask, config_.ripeness);
    if (view == View::kClose) {
      d.ripe = d.ripe_fraction >= config_.ripe_fraction;
      d.type = d.ripe ? FlowerType::kOpen : FlowerType::kClosed;
    } else {
      d.type = FlowerType::kUnknown;
    }
    d.confidence = computeConfidence(d, config_.min_area);
    out.detections.push_back(std::move(d));
  }
  return out;
}

}  // namespace fiore::perception
