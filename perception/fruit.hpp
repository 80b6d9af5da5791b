#pragma once
// fiore, after localization: the female's fruit as a cue for blooms whose size cannot be judged
// (cut by the image border). A female zucchini flower sits on its fruit: a green cylinder about
// 3 cm across leaving the bloom's base; a male's bloom hangs from a peduncle < 1 cm across. So a
// thick green region adjacent to the bloom, at the bloom's depth, marks a female. Colour and
// depth only (no twin knowledge): HSV hue/saturation/value of the green tissue, its inscribed
// radius in metres (distance transform in pixels times z / fx), its depth against the bloom's.

#include <opencv2/core.hpp>

#include "perception/localization.hpp"
#include "perception/types.hpp"

namespace fiore::perception {

struct FruitParams {
  // Green tissue, OpenCV HSV (hue 0-180): fruit, peduncle and stem are yellow-green (~49-51),
  // leaves bluer (~58); floors reject grey, dark and washed-out pixels.
  int hue_min = 30, hue_max = 54;
  int sat_min = 80, val_min = 25;
  double search = 0.05;  // m around the bloom's box (at its depth) searched for green tissue
  int touch_px = 3;      // a green region counts when it comes this close (px) to the bloom mask
  // Inscribed radius (m) of the adjacent green region marking a fruit (fruit ~15 mm, a
  // peduncle ~4 mm, the stem ~12 mm: the stem is not adjacent to a bloom at its depth).
  double min_radius = 0.009;
  // Depth of the green region (median of its registered returns) relative to the bloom's
  // visible surface: the fruit leaves the bloom's base, beside or behind it. Tuning seeds 1-5,
  // border-cut females: radius 10-21 mm at -27..+49 mm; the two males with a thick green region
  // beside them (r 9.4 and 12.2 mm: the stem) had it 79-80 mm behind, hence 60 mm.
  double max_in_front = 0.03, max_behind = 0.06;  // m
  int min_depth_px = 5;                           // registered returns needed on the region
  // Throws fiore::Error(kInvalidArgument) naming the field that is out of range.
  void validate() const;
};

struct FruitResult {
  bool found = false;
  double radius = 0;     // m, largest inscribed radius among the adjacent depth-consistent regions
  double depth_gap = 0;  // m, that region's median depth minus the bloom's (> 0: behind)
  int pixels = 0;        // colour px of that region
};

// Looks for the fruit next to detection `d` located at `loc` in frame `f` (`map`: its
// depthToColorMap, `index`: the map's DepthRoiIndex). Throws fiore::Error(kInvalidArgument) for
// malformed parameters or a detection outside the colour image.
FruitResult findFruit(const Detection& d, const FlowerLocation& loc, const RgbdFrame& f,
                      const cv::Mat& map, const DepthRoiIndex& index, const FruitParams& p);

}  // namespace fiore::perception
