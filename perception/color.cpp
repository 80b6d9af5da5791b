#include "perception/color.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"
#include "perception/types.hpp"

namespace fiore::perception {

namespace {

void requireBgr(const cv::Mat& bgr, const char* fn) {
  if (bgr.empty()) throw Error(ErrorCode::kInvalidArgument, fn, "color", "image is empty");
  if (bgr.type() != CV_8UC3)
    throw Error(ErrorCode::kInvalidArgument, fn, "color", "image must be CV_8UC3 (BGR8)");
}

double sq(double x) {
  return x * x;
}

// Squared distance in the a*b* plane.
double dist2(const cv::Vec2f& a, const cv::Vec2f& b) {
  return sq(a[0] - b[0]) + sq(a[1] - b[1]);
}

// Nearest centre of every 8-bit (a, b): assigning a pixel is then one lookup.
std::vector<std::uint8_t> nearestTable(const std::vector<cv::Vec2f>& centres) {
  std::vector<std::uint8_t> table(256 * 256);
  for (int a = 0; a < 256; ++a) {
    for (int b = 0; b < 256; ++b) {
      const cv::Vec2f p(static_cast<float>(a), static_cast<float>(b));
      int best = 0;
      double bestD = std::numeric_limits<double>::infinity();
      for (int k = 0; k < static_cast<int>(centres.size()); ++k) {
        const double d = dist2(p, centres[k]);
        if (d < bestD) bestD = d, best = k;
      }
      table[a * 256 + b] = static_cast<std::uint8_t>(best);
    }
  }
  return table;
}

// Lloyd iterations from given centres (centres reused across frames).
std::vector<cv::Vec2f> lloyd(const cv::Mat& samples, std::vector<cv::Vec2f> centres, int iterations,
                             double epsilon) {
  const int k = static_cast<int>(centres.size());
  for (int it = 0; it < iterations; ++it) {
    std::vector<cv::Vec2d> sum(k, cv::Vec2d(0, 0));
    std::vector<int> n(k, 0);
    for (int i = 0; i < samples.rows; ++i) {
      const cv::Vec2f p(samples.at<float>(i, 0), samples.at<float>(i, 1));
      int best = 0;
      double bestD = std::numeric_limits<double>::infinity();
      for (int c = 0; c < k; ++c) {
        const double d = dist2(p, centres[c]);
        if (d < bestD) bestD = d, best = c;
      }
      sum[best] += cv::Vec2d(p[0], p[1]);
      ++n[best];
    }
    double moved = 0;
    for (int c = 0; c < k; ++c) {
      if (n[c] == 0) continue;  // an empty cluster keeps its centre
      const cv::Vec2f next(static_cast<float>(sum[c][0] / n[c]),
                           static_cast<float>(sum[c][1] / n[c]));
      moved = std::max(moved, std::sqrt(dist2(next, centres[c])));
      centres[c] = next;
    }
    if (moved <= epsilon) break;
  }
  return centres;
}

}  // namespace

cv::Mat normalizeBrightness(const cv::Mat& bgr, int min_value) {
  validateColor(bgr, nullptr);
  if (min_value < 1 || min_value > 255)
    throw Error(ErrorCode::kInvalidArgument, "normalizeBrightness", "min_value",
                "must be in [1, 255], got " + std::to_string(min_value));
  // 16.16 fixed-point reciprocals: one multiply per channel.
  std::uint32_t scale[256];
  for (int m = 0; m < 256; ++m)
    scale[m] = m >= min_value ? static_cast<std::uint32_t>((255u << 16) / m) : 0u;
  cv::Mat out(bgr.size(), CV_8UC3);
  for (int y = 0; y < bgr.rows; ++y) {
    const auto* in = bgr.ptr<cv::Vec3b>(y);
    auto* o = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const cv::Vec3b p = in[x];
      const std::uint32_t k = scale[std::max({p[0], p[1], p[2]})];
      for (int c = 0; c < 3; ++c)
        o[x][c] =
            static_cast<std::uint8_t>(std::min<std::uint32_t>(255u, (p[c] * k + 32768u) >> 16));
    }
  }
  return out;
}

cv::Mat normalizedRangeMask(const cv::Mat& bgr, int min_value, const RgbRange& range) {
  validateColor(bgr, nullptr);
  if (min_value < 1 || min_value > 255)
    throw Error(ErrorCode::kInvalidArgument, "normalizedRangeMask", "min_value",
                "must be in [1, 255], got " + std::to_string(min_value));
  // The same fixed-point arithmetic as normalizeBrightness, tested in place: no image written.
  std::uint32_t scale[256];
  for (int m = 0; m < 256; ++m)
    scale[m] = m >= min_value ? static_cast<std::uint32_t>((255u << 16) / m) : 0u;
  cv::Mat out(bgr.size(), CV_8U);
  for (int y = 0; y < bgr.rows; ++y) {
    const auto* in = bgr.ptr<cv::Vec3b>(y);
    auto* o = out.ptr<std::uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const cv::Vec3b p = in[x];
      const std::uint32_t k = scale[std::max({p[0], p[1], p[2]})];
      auto n = [&](int c) {
        return static_cast<int>(std::min<std::uint32_t>(255u, (p[c] * k + 32768u) >> 16));
      };
      o[x] = range.contains(n(2), n(1), n(0)) ? 255 : 0;
    }
  }
  return out;
}

cv::Mat rangeMask(const cv::Mat& bgr, const RgbRange& range) {
  requireBgr(bgr, "rangeMask");
  cv::Mat out(bgr.size(), CV_8U);
  for (int y = 0; y < bgr.rows; ++y) {
    const auto* px = bgr.ptr<cv::Vec3b>(y);
    auto* o = out.ptr<std::uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x)
      o[x] = range.contains(px[x][2], px[x][1], px[x][0]) ? 255 : 0;
  }
  return out;
}

double rangeFraction(const cv::Mat& bgr, const cv::Mat& mask, const RgbRange& range) {
  requireBgr(bgr, "rangeFraction");
  if (mask.size() != bgr.size() || mask.type() != CV_8U)
    throw Error(ErrorCode::kInvalidArgument, "rangeFraction", "mask",
                "mask must be CV_8U of the image's size");
  long in = 0, total = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    const auto* px = bgr.ptr<cv::Vec3b>(y);
    const auto* m = mask.ptr<std::uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      if (!m[x]) continue;
      ++total;
      in += range.contains(px[x][2], px[x][1], px[x][0]);
    }
  }
  return total ? static_cast<double>(in) / static_cast<double>(total) : 0.0;
}

void FemaleChromaParams::validate() const {
  auto bad = [](const char* field, const char* why) {
    throw Error(ErrorCode::kInvalidArgument, "FemaleChromaParams", field, why);
  };
  if (min_value < 1 || min_value > 255) bad("min_value", "must be in [1, 255]");
  if (g_min < 0 || g_min > 255) bad("g_min", "must be in [0, 255]");
  if (b_max < 0 || b_max > 255) bad("b_max", "must be in [0, 255]");
  if (blue_min < 1 || blue_min > b_max) bad("blue_min", "must be in [1, b_max]");
  if (!(female_share > 0 && female_share <= 1)) bad("female_share", "must be in (0, 1]");
  if (min_pixels < 1) bad("min_pixels", "must be >= 1");
}

ChromaShare femaleChroma(const cv::Mat& bgr, const cv::Mat& mask, const FemaleChromaParams& p) {
  requireBgr(bgr, "femaleChroma");
  if (mask.size() != bgr.size() || mask.type() != CV_8U)
    throw Error(ErrorCode::kInvalidArgument, "femaleChroma", "mask",
                "mask must be CV_8U of the image's size");
  p.validate();
  ChromaShare out;
  for (int y = 0; y < bgr.rows; ++y) {
    const auto* px = bgr.ptr<cv::Vec3b>(y);
    const auto* m = mask.ptr<std::uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      if (!m[x]) continue;
      const int b = px[x][0], g = px[x][1], r = px[x][2];
      if (r < p.min_value || r < g || r < b) continue;
      // Normalized channels (red scaled to 255), compared without dividing: c * 255 / r.
      if (g * 255 < p.g_min * r || b * 255 > p.b_max * r) continue;
      ++out.petal;
      if (b * 255 >= p.blue_min * r) ++out.blue;
    }
  }
  out.share = out.petal > 0 ? static_cast<double>(out.blue) / out.petal : 0.0;
  out.female = out.petal >= p.min_pixels && out.share >= p.female_share;
  return out;
}

cv::Mat abPlane(const cv::Mat& bgr) {
  requireBgr(bgr, "abPlane");
  cv::Mat lab;
  cv::cvtColor(bgr, lab, cv::COLOR_BGR2Lab);
  cv::Mat ab(bgr.size(), CV_8UC2);
  const int from_to[] = {1, 0, 2, 1};
  cv::mixChannels(&lab, 1, &ab, 1, from_to, 2);
  return ab;
}

Clustering clusterAb(const cv::Mat& bgr, const cv::Mat& ab, const KmeansParams& p,
                     const RgbRange& identification, const std::vector<cv::Vec2f>& initial) {
  requireBgr(bgr, "clusterAb");
  if (ab.type() != CV_8UC2 || ab.size() != bgr.size())
    throw Error(ErrorCode::kInvalidArgument, "clusterAb", "ab",
                "a*b* plane must be CV_8UC2 of the image's size");
  if (p.clusters < 2 || p.clusters > 255)
    throw Error(ErrorCode::kInvalidArgument, "clusterAb", "clusters", "K must be in [2, 255]");
  if (p.attempts < 1 || p.max_iterations < 1 || !(p.epsilon >= 0) || p.fit_samples < 0)
    throw Error(ErrorCode::kInvalidArgument, "clusterAb", "kmeans",
                "attempts and max_iterations must be >= 1, epsilon and fit_samples >= 0");
  if (!initial.empty() && static_cast<int>(initial.size()) != p.clusters)
    throw Error(ErrorCode::kInvalidArgument, "clusterAb", "initial",
                "initial centres must number K");
  const int n = ab.rows * ab.cols;
  if (n < p.clusters)
    throw Error(ErrorCode::kInvalidArgument, "clusterAb", "color", "fewer pixels than clusters");

  // Samples: every pixel (thesis) or a regular grid of about fit_samples pixels.
  const cv::Mat abc = ab.isContinuous() ? ab : ab.clone();
  const auto* abp = abc.ptr<cv::Vec2b>(0);
  const int stride = p.fit_samples > 0 ? std::max(1, n / std::max(p.fit_samples, p.clusters)) : 1;
  cv::Mat samples((n + stride - 1) / stride, 2, CV_32F);
  for (int i = 0, r = 0; i < n; i += stride, ++r) {
    samples.at<float>(r, 0) = abp[i][0];
    samples.at<float>(r, 1) = abp[i][1];
  }

  Clustering out;
  if (!initial.empty()) {
    out.centres = lloyd(samples, initial, p.max_iterations, p.epsilon);
  } else {
    // cv::kmeans draws from cv::theRNG(): seed it so a configuration is reproducible.
    cv::setRNGSeed(static_cast<int>(p.seed & 0x7fffffff));
    cv::Mat labels, centres;
    cv::kmeans(samples, p.clusters, labels,
               cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, p.max_iterations,
                                p.epsilon),
               p.attempts, cv::KMEANS_PP_CENTERS, centres);
    for (int k = 0; k < p.clusters; ++k)
      out.centres.emplace_back(centres.at<float>(k, 0), centres.at<float>(k, 1));
  }

  // Every pixel gets its nearest centre; for the full fit this equals cv::kmeans' own labels
  // (its last step is an assignment) up to ties.
  const auto table = nearestTable(out.centres);
  out.labels.create(ab.size(), CV_8U);
  auto* lp = out.labels.ptr<std::uint8_t>(0);
  for (int i = 0; i < n; ++i)
    lp[i] = table[abp[i][0] * 256 + abp[i][1]];

  const int k = p.clusters;
  std::vector<cv::Vec3d> sum(k, cv::Vec3d(0, 0, 0));
  std::vector<long> in(k, 0);
  out.counts.assign(k, 0);
  for (int y = 0; y < bgr.rows; ++y) {
    const auto* px = bgr.ptr<cv::Vec3b>(y);
    const auto* l = out.labels.ptr<std::uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      sum[l[x]] += cv::Vec3d(px[x][0], px[x][1], px[x][2]);
      ++out.counts[l[x]];
      in[l[x]] += identification.contains(px[x][2], px[x][1], px[x][0]);
    }
  }
  for (int c = 0; c < k; ++c) {
    const double m = std::max(out.counts[c], 1);
    out.mean_bgr.push_back(sum[c] / m);
    out.identified_fraction.push_back(static_cast<double>(in[c]) / m);
  }
  return out;
}

std::vector<int> flowerClusters(const Clustering& c, const MeanRgbRule& rule) {
  std::vector<int> idx;
  for (int k = 0; k < static_cast<int>(c.centres.size()); ++k) {
    const cv::Vec3d& m = c.mean_bgr[k];
    if (c.counts[k] > 0 && rule.accepts(m[2], m[1], m[0])) idx.push_back(k);
  }
  std::stable_sort(idx.begin(), idx.end(), [&](int a, int b) {
    return c.identified_fraction[a] > c.identified_fraction[b];
  });
  return idx;
}

}  // namespace fiore::perception
