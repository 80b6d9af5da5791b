#include "perception/refine.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"
#include "perception/pipeline.hpp"
#include "perception/segmentation.hpp"

namespace fiore::perception {

void RefineParams::validate() const {
  auto bad = [](const char* field, const char* why) {
    throw Error(ErrorCode::kInvalidArgument, "RefineParams", field, why);
  };
  if (!(std::isfinite(merge_distance) && merge_distance >= 0))
    bad("merge_distance", "must be finite and >= 0");
  if (!(std::isfinite(min_major_axis) && min_major_axis >= 0))
    bad("min_major_axis", "must be finite and >= 0");
  if (!(ripe_fraction >= 0 && ripe_fraction <= 1)) bad("ripe_fraction", "must be in [0, 1]");
  if (!(std::isfinite(max_major_axis) && max_major_axis >= 0))
    bad("max_major_axis", "must be finite and >= 0");
  if (!(std::isfinite(split_axis) && split_axis > 0)) bad("split_axis", "must be finite and > 0");
  if (split_depth) depth_split.validate();
  if (fruit_cue) fruit.validate();
}

namespace {

Detection mergeMasks(const std::vector<const Detection*>& parts) {
  cv::Rect box = parts[0]->bbox;
  for (const Detection* p : parts)
    box |= p->bbox;
  Detection m;
  m.bbox = box;
  m.mask = cv::Mat::zeros(box.size(), CV_8U);
  double cx = 0, cy = 0, idf = 0, rf = 0, conf = 0;
  for (const Detection* p : parts) {
    cv::Mat roi = m.mask(cv::Rect(p->bbox.tl() - box.tl(), p->bbox.size()));
    roi |= p->mask;
    cx += p->centroid_color.x * p->area;
    cy += p->centroid_color.y * p->area;
    idf += p->identified_fraction * p->area;
    rf += p->ripe_fraction * p->area;
    m.area += p->area;
    conf = std::max(conf, p->confidence);
  }
  const double a = std::max(m.area, 1);
  m.centroid_color = {cx / a, cy / a};
  m.identified_fraction = idf / a;
  m.ripe_fraction = rf / a;
  m.confidence = conf;
  m.type = parts[0]->type;
  return m;
}

// 4 sqrt(lambda_max) of the mask's second moments: the full length of a uniform disc / bar.
double majorAxisPx(const Detection& d) {
  const cv::Moments mo = cv::moments(d.mask, true);
  if (mo.m00 <= 0) return 0;
  const double a = mo.mu20 / mo.m00, b = mo.mu11 / mo.m00, c = mo.mu02 / mo.m00;
  const double l = 0.5 * (a + c) + std::sqrt(0.25 * (a - c) * (a - c) + b * b);
  return 4.0 * std::sqrt(std::max(l, 0.0));
}

// Cuts an oversized detection into k pieces (splitInto) judged by colour as FlowerDetector
// does; fewer than two pieces when it cannot be cut.
std::vector<Detection> splitOversized(const Detection& d, const RgbdFrame& f,
                                      const RefineParams& rp, int k, bool close_view) {
  Region r;
  r.mask = d.mask;
  r.bbox = d.bbox;
  r.centroid = d.centroid_color;
  r.area = d.area;
  const DepthSplitParams& cp = rp.depth_split;
  std::vector<Region> parts = splitInto(r, k, cp.min_area);
  std::vector<Detection> out;
  if (parts.size() < 2) return out;
  const cv::Mat roi = f.color(d.bbox);
  const cv::Mat colour =
      cp.normalize_min_value > 0 ? normalizeBrightness(roi, cp.normalize_min_value) : roi;
  for (Region& part : parts) {
    Detection p;
    p.mask = std::move(part.mask);
    p.bbox = part.bbox;
    p.centroid_color = part.centroid;
    p.area = part.area;
    const cv::Mat pc = colour(cv::Rect(p.bbox.tl() - d.bbox.tl(), p.bbox.size()));
    p.identified_fraction = rangeFraction(pc, p.mask, cp.identification);
    p.ripe_fraction = rangeFraction(pc, p.mask, cp.ripeness);
    if (close_view) {
      p.ripe = p.ripe_fraction >= rp.ripe_fraction;
      p.type = p.ripe ? FlowerType::kOpen : FlowerType::kClosed;
    } else {
      p.ripe = false;
      p.type = d.type;
    }
    p.confidence = computeConfidence(p, cp.min_area);
    out.push_back(std::move(p));
  }
  return out;
}

}  // namespace

std::vector<LocatedDetection> refineDetections(std::vector<Detection> dets, const RgbdFrame& f,
                                               const LocalizationParams& lp, const RefineParams& rp,
                                               bool close_view) {
  rp.validate();
  validateFrame(f);
  return refineDetections(std::move(dets), f, lp, rp, close_view, depthToColorMap(f));
}

std::vector<LocatedDetection> refineDetections(std::vector<Detection> dets, const RgbdFrame& f,
                                               const LocalizationParams& lp, const RefineParams& rp,
                                               bool close_view, const cv::Mat& map) {
  rp.validate();
  validateFrame(f);
  if (map.size() != f.depth.size() || map.type() != CV_32SC2)
    throw Error(ErrorCode::kInvalidArgument, "refineDetections", "map",
                "depth-to-colour map must be CV_32SC2 of the depth image's size");
  const DepthRoiIndex index(map);  // per-detection passes scan their own window only
  std::vector<char> occluded(dets.size(), 0);
  if (rp.split_depth) {
    std::vector<Detection> split;
    std::vector<char> occ;
    for (const Detection& d : dets) {
      DepthSplit s = splitByDepth(d, f, map, rp.depth_split, close_view, &index);
      const auto nearest = static_cast<std::size_t>(
          std::min_element(s.depth.begin(), s.depth.end()) - s.depth.begin());
      for (std::size_t k = 0; k < s.pieces.size(); ++k) {
        split.push_back(std::move(s.pieces[k]));
        occ.push_back(s.split() && k != nearest);
      }
    }
    dets.swap(split);
    occluded.swap(occ);
  }
  auto locs = localizeAll(dets, f, lp, &map, &index);
  // Blooms touching at similar depth: a detection too large for one bloom is cut apart.
  std::vector<int> cutGroup(dets.size(), -1);
  if (rp.max_major_axis > 0) {
    std::vector<Detection> next;
    std::vector<std::optional<FlowerLocation>> nextLocs;
    std::vector<char> nextOcc;
    std::vector<int> nextGroup;
    for (std::size_t i = 0; i < dets.size(); ++i) {
      std::vector<Detection> pieces;
      if (locs[i]) {
        const double major =
            majorAxisPx(dets[i]) * locs[i]->p_Camera_Flower.z() / f.color_intrinsics.fx;
        if (major > rp.max_major_axis) {
          const int k = std::clamp(static_cast<int>(std::ceil(major / rp.split_axis)), 2, 4);
          pieces = splitOversized(dets[i], f, rp, k, close_view);
        }
      }
      if (pieces.size() < 2) {
        next.push_back(std::move(dets[i]));
        nextLocs.push_back(locs[i]);
        nextOcc.push_back(occluded[i]);
        nextGroup.push_back(-1);
        continue;
      }
      auto pl = localizeAll(pieces, f, lp, &map, &index);
      for (std::size_t k = 0; k < pieces.size(); ++k) {
        next.push_back(std::move(pieces[k]));
        nextLocs.push_back(pl[k]);
        nextOcc.push_back(occluded[i]);
        nextGroup.push_back(static_cast<int>(i));
      }
    }
    dets.swap(next);
    locs.swap(nextLocs);
    occluded.swap(nextOcc);
    cutGroup.swap(nextGroup);
  }
  // Union-find over located pairs closer than merge_distance.
  std::vector<std::size_t> parent(dets.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto root = [&](std::size_t i) {
    while (parent[i] != i)
      i = parent[i] = parent[parent[i]];
    return i;
  };
  for (std::size_t i = 0; i < dets.size(); ++i)
    for (std::size_t j = i + 1; j < dets.size(); ++j)
      if (locs[i] && locs[j] && (cutGroup[i] < 0 || cutGroup[i] != cutGroup[j]) &&
          (locs[i]->p_Camera_Flower - locs[j]->p_Camera_Flower).norm() < rp.merge_distance)
        parent[root(j)] = root(i);

  std::vector<LocatedDetection> out;
  for (std::size_t i = 0; i < dets.size(); ++i) {
    if (root(i) != i) continue;
    std::vector<const Detection*> parts;
    for (std::size_t j = 0; j < dets.size(); ++j)
      if (root(j) == i) parts.push_back(&dets[j]);
    LocatedDetection ld;
    if (parts.size() == 1) {
      ld.detection = std::move(dets[i]);
      ld.location = locs[i];
      ld.occluded = occluded[i];
    } else {
      ld.detection = mergeMasks(parts);
      if (close_view) ld.detection.ripe = ld.detection.ripe_fraction >= rp.ripe_fraction;
      std::vector<Detection> one{ld.detection};
      ld.location = localizeAll(one, f, lp, &map, &index)[0];
      ld.detection = std::move(one[0]);
    }
    if (ld.location) {
      ld.major_axis =
          majorAxisPx(ld.detection) * ld.location->p_Camera_Flower.z() / f.color_intrinsics.fx;
      // A bloom cut by the image border is only partly seen: its size says nothing.
      const cv::Rect& b = ld.detection.bbox;
      // (a margin of 2 px: the colour stage's clean-up may shave the outermost pixels)
      const bool truncated =
          b.x <= 2 || b.y <= 2 || b.br().x >= f.color.cols - 2 || b.br().y >= f.color.rows - 2;
      ld.truncated = truncated;
      if (!truncated && !ld.occluded && ld.major_axis < rp.min_major_axis) {
        ld.detection.type = FlowerType::kSmall;
        ld.detection.ripe = false;
      }
      if (truncated && rp.fruit_cue) {
        ld.fruit = findFruit(ld.detection, *ld.location, f, map, index, rp.fruit);
        if (ld.fruit->found) {
          ld.detection.type = FlowerType::kSmall;
          ld.detection.ripe = false;
        }
      }
    }
    out.push_back(std::move(ld));
  }
  return out;
}

}  // namespace fiore::perception
