#pragma once
// fiore's use of depth after localization (the thesis stops at the labels):
//  - pieces of one bloom (cut apart by a stem or leaf in front, or over-split) are merged when
//    their 3-D centres are closer than any two blooms can be,
//  - blooms whose metric size is below a male flower's are marked kSmall and not ripe: female
//    flowers carry petals about 0.6 times a male's, which colour alone cannot tell apart.

#include <optional>
#include <vector>

#include "perception/color.hpp"
#include "perception/depth_split.hpp"
#include "perception/fruit.hpp"
#include "perception/localization.hpp"
#include "perception/types.hpp"

namespace fiore::perception {

struct RefineParams {
  double merge_distance = 0.05;  // m; two open blooms touching are >= 0.09 m apart
  // Pieces of one bloom cut apart by a stem or leaf in front can lie farther apart than
  // merge_distance (two halves of a 9 cm bloom behind a 2.4 cm stem: ~5 cm). Two located
  // detections closer than merge_reach, at depths within merge_depth_step, are one bloom when
  // together they span at most merge_union_axis along the line between their centroids and
  // that line's pixels between them see something in front (not background farther than
  // merge_depth_step behind them): the occluder. A gap that shows background, or no gap
  // (touching blooms), keeps them apart.
  // merge_union_axis = 0 turns it off.
  double merge_reach = 0.09;        // m
  double merge_depth_step = 0.03;   // m
  double merge_union_axis = 0.105;  // m
  // A detection too large for one bloom at its measured depth whose valid depth covers less
  // than this share of its mask (in depth pixels) is not cut (max_major_axis): the returns are
  // background seen past a bloom nearer than the sensor's minimum range, so it is left without
  // a location instead (the coordinator backs off). 0 turns the check off.
  double min_depth_coverage = 0.5;
  // m; open male ~0.09 m across, female petals ~0.055 m. 0.055: on the tuning seeds (1-5)
  // 0.06 rejected partly hidden males (kSmall FN) that 0.055 keeps at no female FP; 0.045
  // let females through (FP 15 -> 37). With female_chroma on, 0.025 was chosen (session 8).
  double min_major_axis = 0.055;
  double ripe_fraction = 0.5;  // ripeness rule re-applied to merged masks
  // A detection whose major axis exceeds max_major_axis is more than one bloom (an open male
  // is <= ~0.09 m across from any side): blooms touching at similar depth, which neither the
  // colour split nor the depth split separates. It is cut into ceil(axis / split_axis) pieces
  // (2-4, splitInto) that are judged, localized and size-checked as detections; pieces of one
  // cut are never merged back. 0 turns it off.
  double max_major_axis = 0.12;  // m
  double split_axis = 0.10;      // m
  // Before localization: detections holding two surfaces separated by a depth jump (a bloom
  // in front of another) are cut into one detection per surface (depth_split.hpp).
  bool split_depth = true;
  DepthSplitParams depth_split;
  // A bloom cut by the image border gets no size verdict; with fruit_cue, one with the
  // female's fruit beside it (fruit.hpp: a thick green region adjacent to the bloom at its
  // depth) is marked kSmall and not ripe.
  bool fruit_cue = true;
  FruitParams fruit;
  // Session 8, off: every detection whose petal pixels show the female's chroma
  // (color.hpp: femaleChroma) is marked kSmall and not ripe. It separates the twin's two petal
  // materials perfectly, which is the problem: their colours are a modelling choice of
  // worlds/generator.cpp, not a measured difference between real female and male petals, so a
  // default that relies on it would be the "painted stems" of the thesis again. Kept for a
  // real camera whose petal colours have been measured, and for the eval's A/B.
  bool female_chroma = false;
  FemaleChromaParams chroma;
  // Throws fiore::Error(kInvalidArgument) naming the field that is out of range.
  void validate() const;
};

struct LocatedDetection {
  Detection detection;
  std::optional<FlowerLocation> location;  // nullopt: no usable depth
  double major_axis = 0;                   // m, 4 sqrt(largest mask moment) at the depth
  // Cut from a detection by a depth jump and not its nearest surface: partly hidden by a
  // nearer bloom, so (as for a bloom cut by the image border) its size is not judged.
  bool occluded = false;
  bool truncated = false;  // cut by the image border (2 px margin): no size verdict
  // Fruit cue (RefineParams::fruit_cue), looked for on truncated located detections only.
  std::optional<FruitResult> fruit;
  // Female chroma (RefineParams::female_chroma), measured on every detection when enabled.
  std::optional<ChromaShare> chroma;
};

// Splits by depth (when rp.split_depth), localizes, merges and size-checks one frame's
// detections (colour masks of `f`). In the far
// view merged detections keep ripe = false. Malformed input throws as localizeAll does.
std::vector<LocatedDetection> refineDetections(std::vector<Detection> detections,
                                               const RgbdFrame& f, const LocalizationParams& lp,
                                               const RefineParams& rp, bool close_view);
// Same with the frame's depthToColorMap() already computed (shared with findPeduncle: one
// reprojection of the depth image per frame). Throws for a map of the wrong size or type.
std::vector<LocatedDetection> refineDetections(std::vector<Detection> detections,
                                               const RgbdFrame& f, const LocalizationParams& lp,
                                               const RefineParams& rp, bool close_view,
                                               const cv::Mat& map);

}  // namespace fiore::perception
