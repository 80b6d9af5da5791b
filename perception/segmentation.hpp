#pragma once
// Separation stage (appendix C): binarize, remove small areas, close, fill holes, label,
// centroids; plus the splitting of touching flowers the thesis left as future work
// (distance transform + marker-based watershed by flooding).

#include <opencv2/core.hpp>
#include <vector>

namespace fiore::perception {

// Listing C.1 lines 9-10: grey image of the cluster (`bgr` with pixels outside `cluster_mask`
// black, rgb2gray weights) binarized with Otsu's global threshold (imbinarize).
cv::Mat binarizeOtsu(const cv::Mat& bgr, const cv::Mat& cluster_mask);

// bwareaopen: drop 8-connected regions with fewer than min_area pixels.
cv::Mat removeSmallAreas(const cv::Mat& bw, int min_area);
// imclose with a disk of `radius` px (0 = no-op, as in listing C.1).
cv::Mat closeDisk(const cv::Mat& bw, int radius);
// imfill 'holes': background pixels not 4-connected to the image border become foreground.
cv::Mat fillHoles(const cv::Mat& bw);

struct Region {
  cv::Mat mask;  // CV_8U 0/255, bbox-sized crop
  cv::Rect bbox;
  cv::Point2d centroid;  // px, mean of the pixel coordinates (regionprops 'Centroid' - 1)
  int area = 0;
};

// 8-connected regions of `bw` (bwboundaries 'noholes' + regionprops), in label order
// (top-to-bottom, left-to-right of each region's first pixel).
std::vector<Region> labelRegions(const cv::Mat& bw);

struct SplitParams {
  // A distance-transform plateau is a seed when its distance >= peak_ratio * region's maximum;
  // two discs joined by a neck narrower than peak_ratio * radius are split.
  double peak_ratio = 0.7;
  double min_peak_px = 3;  // seeds closer than this to the border are noise
  int min_area = 20;       // pieces smaller than this are not split off
};

// Splits one region into touching blobs: seeds = connected plateaus of the distance transform
// above peak_ratio of its maximum; every pixel then joins the seed that floods it first in
// decreasing-distance order (watershed by flooding, no watershed lines, so areas add up).
// Returns the region itself when fewer than two seeds are found.
std::vector<Region> splitTouching(const Region& r, const SplitParams& p);

// Splits a region known to hold `pieces` blobs (e.g. too large for one flower) whose necks are
// too wide for splitTouching: k-means (K = pieces) on the pixel coordinates gives one seed per
// blob, the point of its cluster deepest inside the region (distance-transform maximum); the
// pixels then join the seeds by the same flooding as splitTouching, so the cut follows the
// narrowest place between the seeds. Returns the region itself when a piece would be smaller
// than min_area or the region has fewer than 2 * pieces pixels. Deterministic (seeds
// cv::theRNG() of the calling thread). Throws fiore::Error(kInvalidArgument) for a malformed
// region or pieces outside [2, 16].
std::vector<Region> splitInto(const Region& r, int pieces, int min_area);

}  // namespace fiore::perception
