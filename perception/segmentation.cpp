#include "perception/segmentation.hpp"

#include <algorithm>
#include <cstdint>
#include <opencv2/imgproc.hpp>
#include <queue>
#include <tuple>

#include "core/error.hpp"

namespace fiore::perception {

namespace {

void requireBinary(const cv::Mat& bw, const char* fn) {
  if (bw.empty()) throw Error(ErrorCode::kInvalidArgument, fn, "bw", "binary image is empty");
  if (bw.type() != CV_8U)
    throw Error(ErrorCode::kInvalidArgument, fn, "bw", "binary image must be CV_8U");
}

// Priority flood from the labelled seeds of `lab` (CV_32S, padded size) over the foreground of
// `padded`, highest distance first; ties in insertion order so the result does not depend on
// the queue's implementation.
void floodFromSeeds(const cv::Mat& padded, const cv::Mat& dist, cv::Mat& lab) {
  using Item = std::tuple<float, long, int, int>;  // distance, -order, x, y
  std::priority_queue<Item> queue;
  long order = 0;
  for (int y = 0; y < lab.rows; ++y)
    for (int x = 0; x < lab.cols; ++x)
      if (lab.at<int>(y, x) > 0) queue.emplace(dist.at<float>(y, x), -(order++), x, y);
  while (!queue.empty()) {
    const auto [d, o, x, y] = queue.top();
    queue.pop();
    const int l = lab.at<int>(y, x);
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const int nx = x + dx, ny = y + dy;
        if ((dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= lab.cols || ny >= lab.rows) continue;
        if (!padded.at<std::uint8_t>(ny, nx) || lab.at<int>(ny, nx) != 0) continue;
        lab.at<int>(ny, nx) = l;
        queue.emplace(dist.at<float>(ny, nx), -(order++), nx, ny);
      }
    }
  }
}

// The flooded labels 1..n of `lab` (padded) as regions of r's image; r itself when a piece is
// smaller than min_area (a sliver, not a flower).
std::vector<Region> piecesOf(const Region& r, const cv::Mat& lab, int n, int min_area) {
  std::vector<Region> pieces;
  const cv::Mat inner = lab(cv::Rect(1, 1, r.bbox.width, r.bbox.height));
  for (int s = 1; s <= n; ++s) {
    cv::Mat m = inner == s;
    const cv::Rect box = cv::boundingRect(m);
    if (box.area() == 0) return {r};
    Region piece;
    piece.bbox = box + r.bbox.tl();
    piece.mask = m(box).clone();
    const cv::Moments mo = cv::moments(piece.mask, true);
    piece.area = static_cast<int>(mo.m00);
    if (piece.area < min_area) return {r};
    piece.centroid = cv::Point2d(piece.bbox.x + mo.m10 / mo.m00, piece.bbox.y + mo.m01 / mo.m00);
    pieces.push_back(std::move(piece));
  }
  return pieces;
}

}  // namespace

cv::Mat binarizeOtsu(const cv::Mat& bgr, const cv::Mat& cluster_mask) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw Error(ErrorCode::kInvalidArgument, "binarizeOtsu", "color",
                "image must be a non-empty CV_8UC3");
  if (cluster_mask.size() != bgr.size() || cluster_mask.type() != CV_8U)
    throw Error(ErrorCode::kInvalidArgument, "binarizeOtsu", "cluster_mask",
                "mask must be CV_8U of the image's size");
  cv::Mat cluster = cv::Mat::zeros(bgr.size(), CV_8UC3);
  bgr.copyTo(cluster, cluster_mask);
  cv::Mat gray, bw;
  cv::cvtColor(cluster, gray, cv::COLOR_BGR2GRAY);  // same luma weights as rgb2gray
  cv::threshold(gray, bw, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
  return bw;
}

cv::Mat removeSmallAreas(const cv::Mat& bw, int min_area) {
  requireBinary(bw, "removeSmallAreas");
  if (min_area < 0)
    throw Error(ErrorCode::kInvalidArgument, "removeSmallAreas", "min_area", "must be >= 0");
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(bw, labels, stats, centroids, 8, CV_32S);
  std::vector<std::uint8_t> keep(n, 0);
  for (int i = 1; i < n; ++i)
    keep[i] = stats.at<int>(i, cv::CC_STAT_AREA) >= min_area ? 255 : 0;
  cv::Mat out(bw.size(), CV_8U);
  for (int y = 0; y < bw.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    auto* o = out.ptr<std::uint8_t>(y);
    for (int x = 0; x < bw.cols; ++x)
      o[x] = keep[l[x]];
  }
  return out;
}

cv::Mat closeDisk(const cv::Mat& bw, int radius) {
  requireBinary(bw, "closeDisk");
  if (radius < 0) throw Error(ErrorCode::kInvalidArgument, "closeDisk", "radius", "must be >= 0");
  if (radius == 0) return bw.clone();
  const cv::Mat disk =
      cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * radius + 1, 2 * radius + 1));
  cv::Mat grown, out;
  // Dilate over a background frame, erode over a foreground frame: a region touching the
  // border keeps its border pixels (erosion with a background frame would eat them, and the
  // bloom would no longer look cut by the border); regions farther than `radius` from the
  // border are not glued to it.
  cv::dilate(bw, grown, disk, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::erode(grown, out, disk, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(255));
  return out;
}

cv::Mat fillHoles(const cv::Mat& bw) {
  requireBinary(bw, "fillHoles");
  // Flood the background from a 1-px frame around the image: whatever background it cannot
  // reach (4-connected, imfill's default) is a hole.
  cv::Mat padded;
  cv::copyMakeBorder(bw, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::Mat fg = padded != 0;
  cv::Mat flooded = fg.clone();
  cv::floodFill(flooded, cv::Point(0, 0), cv::Scalar(255), nullptr, cv::Scalar(0), cv::Scalar(0),
                4);
  cv::Mat holes = flooded == 0;
  cv::Mat out = fg | holes;
  return out(cv::Rect(1, 1, bw.cols, bw.rows)).clone();
}

std::vector<Region> labelRegions(const cv::Mat& bw) {
  requireBinary(bw, "labelRegions");
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(bw, labels, stats, centroids, 8, CV_32S);
  std::vector<Region> out;
  out.reserve(n > 0 ? n - 1 : 0);
  for (int i = 1; i < n; ++i) {
    Region r;
    r.bbox = cv::Rect(stats.at<int>(i, cv::CC_STAT_LEFT), stats.at<int>(i, cv::CC_STAT_TOP),
                      stats.at<int>(i, cv::CC_STAT_WIDTH), stats.at<int>(i, cv::CC_STAT_HEIGHT));
    r.area = stats.at<int>(i, cv::CC_STAT_AREA);
    r.centroid = cv::Point2d(centroids.at<double>(i, 0), centroids.at<double>(i, 1));
    r.mask = labels(r.bbox) == i;
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<Region> splitTouching(const Region& r, const SplitParams& p) {
  if (r.mask.empty() || r.mask.type() != CV_8U || r.mask.size() != r.bbox.size())
    throw Error(ErrorCode::kInvalidArgument, "splitTouching", "region",
                "mask must be CV_8U of the bbox size");
  if (!(p.peak_ratio > 0 && p.peak_ratio < 1))
    throw Error(ErrorCode::kInvalidArgument, "splitTouching", "peak_ratio", "must be in (0, 1)");

  // Distance to the background, with a background frame so border pixels count as edges.
  cv::Mat padded, dist;
  cv::copyMakeBorder(r.mask, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::distanceTransform(padded, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  double maxDist = 0;
  cv::minMaxLoc(dist, nullptr, &maxDist);
  const double level = std::max(p.peak_ratio * maxDist, p.min_peak_px);
  cv::Mat seeds = dist >= level, seedLabels;
  const int nSeeds = cv::connectedComponents(seeds, seedLabels, 8, CV_32S) - 1;
  if (nSeeds < 2) return {r};

  cv::Mat lab = seedLabels.clone();
  floodFromSeeds(padded, dist, lab);
  return piecesOf(r, lab, nSeeds, p.min_area);
}

std::vector<Region> splitInto(const Region& r, int pieces, int min_area) {
  if (r.mask.empty() || r.mask.type() != CV_8U || r.mask.size() != r.bbox.size())
    throw Error(ErrorCode::kInvalidArgument, "splitInto", "region",
                "mask must be CV_8U of the bbox size");
  if (pieces < 2 || pieces > 16)
    throw Error(ErrorCode::kInvalidArgument, "splitInto", "pieces", "must be in [2, 16]");
  std::vector<cv::Point> px;
  cv::findNonZero(r.mask, px);
  if (static_cast<int>(px.size()) < 2 * pieces) return {r};
  cv::Mat samples(static_cast<int>(px.size()), 2, CV_32F);
  for (int i = 0; i < samples.rows; ++i) {
    samples.at<float>(i, 0) = static_cast<float>(px[static_cast<std::size_t>(i)].x);
    samples.at<float>(i, 1) = static_cast<float>(px[static_cast<std::size_t>(i)].y);
  }
  cv::setRNGSeed(0x5e9);
  cv::Mat labels;
  cv::kmeans(samples, pieces, labels,
             cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 0.1), 3,
             cv::KMEANS_PP_CENTERS);
  cv::Mat padded, dist;
  cv::copyMakeBorder(r.mask, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::distanceTransform(padded, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  // One seed per cluster: its pixel deepest inside the region.
  std::vector<cv::Point> seed(static_cast<std::size_t>(pieces), cv::Point(-1, -1));
  std::vector<float> best(static_cast<std::size_t>(pieces), -1.f);
  for (int i = 0; i < samples.rows; ++i) {
    const auto k = static_cast<std::size_t>(labels.at<int>(i));
    const cv::Point q = px[static_cast<std::size_t>(i)] + cv::Point(1, 1);
    const float d = dist.at<float>(q);
    if (d > best[k]) best[k] = d, seed[k] = q;
  }
  cv::Mat lab = cv::Mat::zeros(padded.size(), CV_32S);
  for (int k = 0; k < pieces; ++k) {
    if (seed[static_cast<std::size_t>(k)].x < 0) return {r};
    lab.at<int>(seed[static_cast<std::size_t>(k)]) = k + 1;
  }
  floodFromSeeds(padded, dist, lab);
  return piecesOf(r, lab, pieces, min_area);
}

}  // namespace fiore::perception
