#pragma once
// Colour stage: the thesis' RGB ranges (4.3.2, 4.3.3), k-means in the CIE Lab a*b* plane
// (appendix B) in its full form and a fast subsample-then-assign form, and the choice of the
// flower cluster by the mean-RGB rule of listing B.1.

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

namespace fiore::perception {

// Per-pixel RGB box: R > r_above, G in [g_min, g_max], B in [b_min, b_max] (inclusive), and,
// when set, R - G > r_minus_g_above. Strict / inclusive bounds follow the thesis' wording.
struct RgbRange {
  int r_above = 0;
  int g_min = 0, g_max = 255;
  int b_min = 0, b_max = 255;
  std::optional<int> r_minus_g_above;

  bool contains(int r, int g, int b) const {
    return r > r_above && g >= g_min && g <= g_max && b >= b_min && b <= b_max &&
           (!r_minus_g_above || r - g > *r_minus_g_above);
  }
  // Far view, flower identification (4.3.2).
  static RgbRange identification() { return {220, 180, 240, 0, 80, 15}; }
  // Close view, ripeness (4.3.3): brighter, no R - G constraint.
  static RgbRange ripeness() { return {240, 180, 255, 0, 40, std::nullopt}; }
};

// Brightness normalization (fiore): every pixel scaled so its largest channel is 255, which
// keeps hue and saturation and removes the light level (shading, flash fall-off, dim light)
// that the thesis' absolute RGB ranges are sensitive to. Pixels whose largest channel is below
// `min_value` (too dark for a reliable hue) become black. Returns a new CV_8UC3 image.
cv::Mat normalizeBrightness(const cv::Mat& bgr, int min_value);

// rangeMask(normalizeBrightness(bgr, min_value), range), bit for bit, in one pass without the
// normalized image (the fiore colour stage). Throws as normalizeBrightness does.
cv::Mat normalizedRangeMask(const cv::Mat& bgr, int min_value, const RgbRange& range);
// CV_8U 0/255 mask of the pixels of `bgr` (CV_8UC3) inside `range`.
cv::Mat rangeMask(const cv::Mat& bgr, const RgbRange& range);
// Share of the non-zero pixels of `mask` (CV_8U, same size) whose colour is inside `range`;
// 0 for an empty mask.
double rangeFraction(const cv::Mat& bgr, const cv::Mat& mask, const RgbRange& range);

// Female petal colour (fiore, session 8). The twin's female petals are a warmer, slightly
// bluish yellow than a male's (materials: male RGB 1.0 / 0.863 / 0.0, female 1.0 / 0.80 / 0.05;
// white light scales all three channels alike), so after brightness normalization a male
// petal pixel has B = 0 and a female one B ~ 13 (more where R and G clip). Among the mask's
// petal pixels (red the largest channel, raw value >= min_value, normalized G >= g_min, B <=
// b_max) the share with normalized B >= blue_min marks a female when >= female_share. On a real
// camera these numbers must be measured on its own images of both flowers.
struct FemaleChromaParams {
  int min_value = 20;  // raw largest channel: darker pixels have no reliable hue
  int g_min = 150;     // normalized G: yellow, not orange / brown
  int b_max = 80;      // normalized B: not white / grey
  int blue_min = 6;    // normalized B of a female petal pixel (female ~13, male 0)
  double female_share = 0.5;
  int min_pixels = 8;  // petal pixels needed for a verdict
  // Throws fiore::Error(kInvalidArgument) naming the field that is out of range.
  void validate() const;
};

struct ChromaShare {
  int petal = 0;        // petal pixels counted
  int blue = 0;         // of them, with normalized B >= blue_min
  double share = 0;     // blue / petal (0 without petal pixels)
  bool female = false;  // petal >= min_pixels and share >= female_share
};

// Measures the female chroma over the non-zero pixels of `mask` (CV_8U) in the raw BGR8 image
// `bgr` (same size). Throws fiore::Error(kInvalidArgument) for a wrong type or size.
ChromaShare femaleChroma(const cv::Mat& bgr, const cv::Mat& mask, const FemaleChromaParams& p);

// Rule of listing B.1 on a cluster's mean colour: meanR > 210, 160 < meanG < 240, meanB < 80.
struct MeanRgbRule {
  double r_above = 210;
  double g_above = 160, g_below = 240;
  double b_below = 80;
  bool accepts(double r, double g, double b) const {
    return r > r_above && g > g_above && g < g_below && b < b_below;
  }
};

struct KmeansParams {
  int clusters = 3;  // K
  int attempts = 3;  // restarts, best compactness kept ('NumAttempt' of imsegkmeans)
  int max_iterations = 100;
  double epsilon = 1e-4;  // centre motion, in 8-bit a*b* units
  std::uint64_t seed = 0x5eed;
  // 0 = fit on every pixel (thesis). Otherwise fit on about this many pixels taken on a
  // regular grid, then give every pixel the nearest centre (fast; TOOLCHAIN.md timings).
  int fit_samples = 0;
};

struct Clustering {
  cv::Mat labels;                           // CV_8U, label per pixel, colour resolution
  std::vector<cv::Vec2f> centres;           // a*b* (OpenCV 8-bit Lab: value + 128)
  std::vector<cv::Vec3d> mean_bgr;          // per cluster, over its pixels
  std::vector<int> counts;                  // pixels per cluster
  std::vector<double> identified_fraction;  // per cluster, share inside the identification range
};

// a*b* plane of `bgr` as CV_8UC2 (OpenCV's 8-bit Lab: a + 128, b + 128). The 8-bit form only
// shifts and quantizes a*, b* by less than 0.5, which leaves k-means' partition unchanged in
// practice and enables the 256 x 256 nearest-centre table of the fast mode.
cv::Mat abPlane(const cv::Mat& bgr);

// k-means on the a*b* plane. `initial` (if not empty, size K) seeds a few Lloyd iterations on
// the subsample instead of a fresh k-means++ fit: centres reused from the previous frame.
Clustering clusterAb(const cv::Mat& bgr, const cv::Mat& ab, const KmeansParams& params,
                     const RgbRange& identification, const std::vector<cv::Vec2f>& initial = {});

// Indices of the clusters whose mean colour passes `rule`, best first (highest identification
// fraction). The thesis keeps one; fiore may merge them (K > 3 can split the flowers' colour).
std::vector<int> flowerClusters(const Clustering& c, const MeanRgbRule& rule);

}  // namespace fiore::perception
