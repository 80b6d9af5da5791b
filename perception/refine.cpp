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
  if (!(std::isfinite(merge_reach) && merge_reach >= 0))
    bad("merge_reach", "must be finite and >= 0");
  if (!(std::isfinite(merge_depth_step) && merge_depth_step >= 0))
    bad("merge_depth_step", "must be finite and >= 0");
  if (!(std::isfinite(merge_union_axis) && merge_union_axis >= 0))
    bad("merge_union_axis", "must be finite and >= 0");
  if (!(min_depth_coverage >= 0 && min_depth_coverage <= 1))
    bad("min_depth_coverage", "must be in [0, 1]");
  if (split_depth) depth_split.validate();
  if (fruit_cue) fruit.validate();
  if (female_chroma) chroma.validate();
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

// True when detections a and b (located at za, zb, colour centroids ca, cb) look like one
// bloom cut apart by something in front of it: their union spans at most `max_extent` (m)
// along the line between their centroids, and that line's pixels outside both masks (the
// gap: at least 2, half of them with a return) see no farther than the pieces (+ `step`) in
// at least 80 % of their returns: a stem or leaf in front (a leaf touching the bloom may lie
// only 1-2 cm nearer). A gap showing the background is two blooms; no gap (blooms touching)
// is left to the 3-D distance rule.
bool cutByOccluder(const Detection& a, const Detection& b, double za, double zb, const RgbdFrame& f,
                   double max_extent, double step) {
  const cv::Point2d ca = a.centroid_color, cb = b.centroid_color;
  const cv::Point2d dir = cb - ca;
  const double len = std::hypot(dir.x, dir.y);
  if (len < 1) return false;
  const cv::Point2d u = dir / len;
  double lo = 0, hi = 0;
  for (const Detection* d : {&a, &b})
    for (int y = 0; y < d->mask.rows; ++y) {
      const auto* row = d->mask.ptr<std::uint8_t>(y);
      for (int x = 0; x < d->mask.cols; ++x)
        if (row[x]) {
          const double t = (x + d->bbox.x - ca.x) * u.x + (y + d->bbox.y - ca.y) * u.y;
          lo = std::min(lo, t);
          hi = std::max(hi, t);
        }
    }
  const double z = 0.5 * (za + zb);
  if ((hi - lo) * z / f.color_intrinsics.fx > max_extent) return false;
  auto inMask = [](const Detection& d, int x, int y) {
    const cv::Point p(x - d.bbox.x, y - d.bbox.y);
    return p.x >= 0 && p.y >= 0 && p.x < d.mask.cols && p.y < d.mask.rows &&
           d.mask.at<std::uint8_t>(p) != 0;
  };
  const Pose X_DepthColor = f.X_ColorDepth.inverse();
  int gap = 0, valid = 0, behind = 0;
  for (int k = 0; k <= static_cast<int>(len); ++k) {
    const int x = static_cast<int>(std::lround(ca.x + k * u.x));
    const int y = static_cast<int>(std::lround(ca.y + k * u.y));
    if (inMask(a, x, y) || inMask(b, x, y)) continue;
    ++gap;
    // The gap pixel at the pieces' depth, seen by the depth camera: what is there.
    const Vec3 p = X_DepthColor * backProject(f.color_intrinsics, cv::Point2d(x, y), z);
    if (p.z() <= 0) continue;
    const cv::Point2d q = project(f.depth_intrinsics, p);
    const int qx = static_cast<int>(std::lround(q.x)), qy = static_cast<int>(std::lround(q.y));
    if (qx < 0 || qy < 0 || qx >= f.depth.cols || qy >= f.depth.rows) continue;
    const float d = f.depth.at<float>(qy, qx);
    if (!(std::isfinite(d) && d > 0)) continue;
    ++valid;
    if (d > std::max(za, zb) + step) ++behind;
  }
  return gap >= 2 && valid >= 0.5 * gap && behind <= 0.2 * valid;
}

// A detection whose valid depth covers less than min_depth_coverage of its mask (counted in
// depth pixels: the two cameras' pixel densities): with a size too large for one bloom, the
// returns are background seen past a bloom nearer than the sensor's minimum range.
bool tooNearForDepth(const Detection& d, const FlowerLocation& loc, const RgbdFrame& f,
                     const RefineParams& rp) {
  const double depthArea = d.area * f.depth_intrinsics.fx * f.depth_intrinsics.fy /
                           (f.color_intrinsics.fx * f.color_intrinsics.fy);
  return loc.depth.valid < rp.min_depth_coverage * depthArea;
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
        if (major > rp.max_major_axis && tooNearForDepth(dets[i], *locs[i], f, rp)) {
          locs[i].reset();  // background seen past a bloom too near for the depth sensor
        } else if (major > rp.max_major_axis) {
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
  // Pieces of one bloom farther apart than merge_distance: cut by a stem or leaf in front.
  if (rp.merge_union_axis > 0)
    for (std::size_t i = 0; i < dets.size(); ++i)
      for (std::size_t j = i + 1; j < dets.size(); ++j) {
        if (!locs[i] || !locs[j] || (cutGroup[i] >= 0 && cutGroup[i] == cutGroup[j])) continue;
        if (root(i) == root(j)) continue;
        const Vec3& pi = locs[i]->p_Camera_Flower;
        const Vec3& pj = locs[j]->p_Camera_Flower;
        if ((pi - pj).norm() >= rp.merge_reach || std::abs(pi.z() - pj.z()) > rp.merge_depth_step)
          continue;
        if (cutByOccluder(dets[i], dets[j], pi.z(), pj.z(), f, rp.merge_union_axis,
                          rp.merge_depth_step))
          parent[root(j)] = root(i);
      }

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
      // (merged pieces are located again: the same check on the union)
      if (rp.max_major_axis > 0 && ld.major_axis > rp.max_major_axis &&
          tooNearForDepth(ld.detection, *ld.location, f, rp)) {
        ld.location.reset();
        ld.major_axis = 0;
      }
    }
    if (ld.location) {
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
    if (rp.female_chroma) {
      const Detection& d = ld.detection;
      ld.chroma = femaleChroma(f.color(d.bbox), d.mask, rp.chroma);
      if (ld.chroma->female) {
        ld.detection.type = FlowerType::kSmall;
        ld.detection.ripe = false;
      }
    }
    out.push_back(std::move(ld));
  }
  return out;
}

}  // namespace fiore::perception
