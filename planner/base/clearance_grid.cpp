#include "planner/base/clearance_grid.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <sstream>

#include "core/error.hpp"

namespace fiore::planner {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Even-odd scanline fill at cell centres; the cells holding the vertices are added so that
// polygons thinner than a cell still leave a trace.
template <typename Mark>
void rasterizePolygon(const std::vector<Vec2>& poly, const Vec2& origin, double h, int w, int hgt,
                      Mark mark) {
  if (poly.size() < 3) return;
  double ymin = kInf, ymax = -kInf;
  for (const auto& v : poly) {
    ymin = std::min(ymin, v.y());
    ymax = std::max(ymax, v.y());
  }
  const int j0 = std::max(0, static_cast<int>(std::ceil((ymin - origin.y()) / h - 0.5)));
  const int j1 = std::min(hgt - 1, static_cast<int>(std::floor((ymax - origin.y()) / h - 0.5)));
  std::vector<double> xs;
  for (int j = j0; j <= j1; ++j) {
    const double yc = origin.y() + (j + 0.5) * h;
    xs.clear();
    for (std::size_t k = 0; k < poly.size(); ++k) {
      const Vec2& a = poly[k];
      const Vec2& b = poly[(k + 1) % poly.size()];
      if ((a.y() <= yc && yc < b.y()) || (b.y() <= yc && yc < a.y()))
        xs.push_back(a.x() + (yc - a.y()) / (b.y() - a.y()) * (b.x() - a.x()));
    }
    std::sort(xs.begin(), xs.end());
    for (std::size_t k = 0; k + 1 < xs.size(); k += 2) {
      const int i0 = std::max(0, static_cast<int>(std::ceil((xs[k] - origin.x()) / h - 0.5)));
      const int i1 =
          std::min(w - 1, static_cast<int>(std::floor((xs[k + 1] - origin.x()) / h - 0.5)));
      for (int i = i0; i <= i1; ++i)
        mark(j * w + i);
    }
  }
  for (const auto& v : poly) {
    const int i = static_cast<int>(std::floor((v.x() - origin.x()) / h));
    const int j = static_cast<int>(std::floor((v.y() - origin.y()) / h));
    if (i >= 0 && j >= 0 && i < w && j < hgt) mark(j * w + i);
  }
}

}  // namespace

void euclideanFeatureTransform(int width, int height, const std::vector<std::uint8_t>& seed,
                               std::vector<float>& squaredDistance,
                               std::vector<std::int32_t>& nearest) {
  const std::size_t n = static_cast<std::size_t>(width) * height;
  squaredDistance.assign(n, std::numeric_limits<float>::infinity());
  nearest.assign(n, -1);
  // Pass 1, per column: the nearest source row (two sweeps; exact in 1-D).
  std::vector<int> colRow(n, -1);
  for (int i = 0; i < width; ++i) {
    int last = -1;
    for (int j = 0; j < height; ++j) {
      if (seed[j * width + i]) last = j;
      colRow[j * width + i] = last;
    }
    last = -1;
    for (int j = height - 1; j >= 0; --j) {
      const int idx = j * width + i;
      if (seed[idx]) last = j;
      if (last >= 0 && (colRow[idx] < 0 || last - j < j - colRow[idx])) colRow[idx] = last;
    }
  }
  // Pass 2, per row: lower envelope of the parabolas (x - q)^2 + f(q), f = squared column
  // distance; columns without a source are left out of the envelope.
  std::vector<int> v(width);
  std::vector<double> z(width + 1), f(width);
  for (int j = 0; j < height; ++j) {
    int k = -1;
    for (int q = 0; q < width; ++q) {
      const int r = colRow[j * width + q];
      if (r < 0) continue;
      f[q] = static_cast<double>(r - j) * (r - j);
      if (k < 0) {
        k = 0;
        v[0] = q;
        z[0] = -kInf;
        z[1] = kInf;
        continue;
      }
      double s;
      while (true) {
        const int p = v[k];
        s = ((f[q] + static_cast<double>(q) * q) - (f[p] + static_cast<double>(p) * p)) /
            (2.0 * (q - p));
        if (s <= z[k] && k > 0) {
          --k;
          continue;
        }
        break;
      }
      if (s <= z[k]) {  // k == 0 and the new parabola dominates everywhere
        v[0] = q;
        z[0] = -kInf;
        z[1] = kInf;
        continue;
      }
      ++k;
      v[k] = q;
      z[k] = s;
      z[k + 1] = kInf;
    }
    if (k < 0) continue;
    int m = 0;
    for (int q = 0; q < width; ++q) {
      while (z[m + 1] < q)
        ++m;
      const int p = v[m];
      const int idx = j * width + q;
      squaredDistance[idx] = static_cast<float>(static_cast<double>(q - p) * (q - p) + f[p]);
      nearest[idx] = colRow[j * width + p] * width + p;
    }
  }
}

ClearanceGrid::ClearanceGrid(const worlds::FloorMap& map, const ClearanceGridOptions& options)
    : resolution_(options.resolution) {
  const double h = resolution_;
  if (!(std::isfinite(h) && h > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "ClearanceGrid", "resolution",
                "must be a positive finite number of metres");
  const Vec2 size = map.boundsMax - map.boundsMin;
  if (!(map.boundsMin.allFinite() && map.boundsMax.allFinite() && size.x() > 0.0 && size.y() > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "ClearanceGrid", "floor map bounds",
                "must be finite with max > min");
  const int pad = 2;  // border cells outside the walls' inner faces: obstacle by definition
  width_ = static_cast<int>(std::ceil(size.x() / h)) + 2 * pad;
  height_ = static_cast<int>(std::ceil(size.y() / h)) + 2 * pad;
  if (static_cast<double>(width_) * height_ > 2e7) {
    std::ostringstream os;
    os << "gives " << width_ << " x " << height_ << " cells (limit 20 million)";
    throw Error(ErrorCode::kInvalidArgument, "ClearanceGrid", "resolution", os.str());
  }
  origin_ = map.boundsMin - Vec2::Constant(pad * h);
  const std::size_t n = static_cast<std::size_t>(width_) * height_;
  occupied_.assign(n, 0);
  owner_.assign(n, -1);
  for (int j = 0; j < height_; ++j)
    for (int i = 0; i < width_; ++i) {
      const Vec2 c = origin_ + Vec2((i + 0.5) * h, (j + 0.5) * h);
      if (c.x() < map.boundsMin.x() || c.y() < map.boundsMin.y() || c.x() > map.boundsMax.x() ||
          c.y() > map.boundsMax.y())
        occupied_[index(i, j)] = 1;
    }
  for (const auto& poly : map.obstacles) {
    if (std::find(options.ignoreKinds.begin(), options.ignoreKinds.end(), poly.kind) !=
        options.ignoreKinds.end())
      continue;
    const int id = static_cast<int>(names_.size());
    names_.push_back(poly.name);
    rasterizePolygon(poly.vertices, origin_, h, width_, height_, [&](int idx) {
      occupied_[idx] = 1;
      owner_[idx] = id;
    });
  }
  // Components of the obstacle raster (8-connected): the "distinct obstacles" of eq. 3.7.
  label_.assign(n, -1);
  std::deque<int> queue;
  for (std::size_t s = 0; s < n; ++s) {
    if (!occupied_[s] || label_[s] >= 0) continue;
    label_[s] = labelCount_;
    queue.push_back(static_cast<int>(s));
    while (!queue.empty()) {
      const int c = queue.front();
      queue.pop_front();
      const int ci = cellI(c), cj = cellJ(c);
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          const int ni = ci + di, nj = cj + dj;
          if (!inside(ni, nj)) continue;
          const int nb = index(ni, nj);
          if (occupied_[nb] && label_[nb] < 0) {
            label_[nb] = labelCount_;
            queue.push_back(nb);
          }
        }
    }
    ++labelCount_;
  }
  std::vector<float> d2;
  euclideanFeatureTransform(width_, height_, occupied_, d2, nearest_);
  clearance_.resize(n);
  for (std::size_t s = 0; s < n; ++s)
    clearance_[s] =
        occupied_[s]
            ? 0.0f
            : static_cast<float>(std::max(0.0, (std::sqrt(static_cast<double>(d2[s])) - 0.5) * h));
}

Vec2 ClearanceGrid::cellCenter(int idx) const {
  return origin_ + Vec2((cellI(idx) + 0.5) * resolution_, (cellJ(idx) + 0.5) * resolution_);
}

int ClearanceGrid::cellAt(const Vec2& p) const {
  if (!p.allFinite()) return -1;
  const double fi = std::floor((p.x() - origin_.x()) / resolution_);
  const double fj = std::floor((p.y() - origin_.y()) / resolution_);
  if (fi < 0 || fj < 0 || fi >= width_ || fj >= height_) return -1;
  return index(static_cast<int>(fi), static_cast<int>(fj));
}

double ClearanceGrid::clearanceAt(const Vec2& p) const {
  if (!p.allFinite()) return 0.0;
  const double u = (p.x() - origin_.x()) / resolution_ - 0.5;
  const double w = (p.y() - origin_.y()) / resolution_ - 0.5;
  const int i0 = static_cast<int>(std::floor(u)), j0 = static_cast<int>(std::floor(w));
  if (i0 < 0 || j0 < 0 || i0 + 1 >= width_ || j0 + 1 >= height_) return 0.0;
  const double a = u - i0, b = w - j0;
  const int c = index(i0, j0);
  // An obstacle corner means the point may be inside: no interpolation across it.
  if (occupied_[c] || occupied_[c + 1] || occupied_[c + width_] || occupied_[c + width_ + 1]) {
    const int own = cellAt(p);
    if (own < 0 || occupied_[own]) return 0.0;
  }
  return (1 - a) * (1 - b) * clearance_[c] + a * (1 - b) * clearance_[c + 1] +
         (1 - a) * b * clearance_[c + width_] + a * b * clearance_[c + width_ + 1];
}

std::string ClearanceGrid::obstacleName(int obstacleIdx) const {
  if (obstacleIdx < 0 || obstacleIdx >= static_cast<int>(owner_.size())) return "";
  const int o = owner_[obstacleIdx];
  return o < 0 ? "outside the map bounds" : names_[o];
}

std::string ClearanceGrid::nearestObstacleName(const Vec2& p) const {
  int c = cellAt(p);
  if (c < 0) return "outside the map bounds";
  if (!occupied_[c]) c = nearest_[c];
  return obstacleName(c);
}

}  // namespace fiore::planner
