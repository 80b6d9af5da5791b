#include "planner/base/voronoi_roadmap.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <queue>
#include <set>
#include <sstream>

#include "core/error.hpp"

namespace fiore::planner {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string fmt(double v) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << v;
  return os.str();
}

std::string fmtPoint(const Vec2& p) {
  // ostringstream rather than operator+ chains: g++ 12 raises a false -Wrestrict on those.
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(3);
  os << "(" << p.x() << ", " << p.y() << ")";
  return os.str();
}

// 8-neighbourhood offsets in ring order E, NE, N, NW, W, SW, S, SE (y up).
constexpr int kDi[8] = {1, 1, 0, -1, -1, -1, 0, 1};
constexpr int kDj[8] = {0, 1, 1, 1, 0, -1, -1, -1};

}  // namespace

double polylineLength(const std::vector<Vec2>& pts) {
  double L = 0.0;
  for (std::size_t i = 1; i < pts.size(); ++i)
    L += (pts[i] - pts[i - 1]).norm();
  return L;
}

std::vector<Vec2> simplifyPolyline(const std::vector<Vec2>& pts, double tolerance) {
  if (pts.size() < 3) return pts;
  std::vector<char> keep(pts.size(), 0);
  keep.front() = keep.back() = 1;
  std::vector<std::pair<std::size_t, std::size_t>> stack{{0, pts.size() - 1}};
  while (!stack.empty()) {
    const auto [a, b] = stack.back();
    stack.pop_back();
    const Vec2 d = pts[b] - pts[a];
    const double len = d.norm();
    double worst = -1.0;
    std::size_t at = a;
    for (std::size_t k = a + 1; k < b; ++k) {
      const Vec2 r = pts[k] - pts[a];
      const double dist = len > 1e-12 ? std::abs(d.x() * r.y() - d.y() * r.x()) / len : r.norm();
      if (dist > worst) {
        worst = dist;
        at = k;
      }
    }
    if (worst > tolerance) {
      keep[at] = 1;
      stack.emplace_back(a, at);
      stack.emplace_back(at, b);
    }
  }
  std::vector<Vec2> out;
  for (std::size_t k = 0; k < pts.size(); ++k)
    if (keep[k]) out.push_back(pts[k]);
  return out;
}

VoronoiRoadmap::VoronoiRoadmap(const worlds::FloorMap& map, const RoadmapOptions& options)
    : options_(options),
      map_(map),
      grid_(map, ClearanceGridOptions{options.resolution, {}}),
      radius_(options.footprint.inscribedRadius() + options.safetyMargin) {
  if (!(options.safetyMargin >= 0.0 && std::isfinite(options.safetyMargin)))
    throw Error(ErrorCode::kInvalidArgument, "VoronoiRoadmap", "safetyMargin",
                "must be a finite number >= 0 m");
  if (!(options.footprint.length > 0.0 && options.footprint.width > 0.0))
    throw Error(ErrorCode::kInvalidArgument, "VoronoiRoadmap", "footprint",
                "length and width must be > 0 m");
  buildRidge();
  std::vector<std::uint8_t> sk(ridge_.size(), 0);
  for (std::size_t c = 0; c < sk.size(); ++c)
    sk[c] = ridge_[c] && grid_.clearance(static_cast<int>(c)) >= radius_ ? 1 : 0;
  thin(sk);
  extractGraph(sk);
  pruneSpurs();
  mergeDegreeTwo();
  finalizeGraph();
}

// Eq. 3.7 on the grid: a cell pair (p, q) straddles the ridge when their nearest obstacle cells
// belong to different obstacle components, or to one component but lie in clearly different
// directions (so the nearest set of the continuous point between them has two elements).
void VoronoiRoadmap::buildRidge() {
  const int w = grid_.width(), h = grid_.height();
  ridge_.assign(static_cast<std::size_t>(w) * h, 0);
  const double cosMin = std::cos(options_.sameObstacleMinAngle);
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      const int p = grid_.index(i, j);
      if (grid_.occupied(p)) continue;
      const int fp = grid_.nearestObstacle(p);
      if (fp < 0) continue;
      for (int d = 0; d < 2; ++d) {
        const int ni = i + (d == 0), nj = j + (d == 1);
        if (!grid_.inside(ni, nj)) continue;
        const int q = grid_.index(ni, nj);
        if (grid_.occupied(q)) continue;
        const int fq = grid_.nearestObstacle(q);
        if (fq == fp || fq < 0) continue;
        bool distinct = grid_.label(fp) != grid_.label(fq);
        if (!distinct) {
          const int si = grid_.cellI(fp) - grid_.cellI(fq), sj = grid_.cellJ(fp) - grid_.cellJ(fq);
          if (si * si + sj * sj <= 4) continue;
          const Vec2 a(i - grid_.cellI(fp), j - grid_.cellJ(fp));
          const Vec2 b(ni - grid_.cellI(fq), nj - grid_.cellJ(fq));
          distinct = a.dot(b) < cosMin * a.norm() * b.norm();
        }
        // The ridge passes between p and q: keep the cell nearer to it (more clearance; p on a
        // tie). Consecutive crossings share a 2x2 square whose corners are all 8-adjacent, so
        // the kept cells stay 8-connected and the band is about one cell wide before thinning
        // (a two-cell band would let the ordered thinning eat spurs from their tips).
        if (distinct) ridge_[grid_.clearance(p) >= grid_.clearance(q) ? p : q] = 1;
      }
    }
}

// Homotopic thinning ordered by clearance: simple points (Yokoi 8-connectivity number 1, so
// removing them changes no topology) that are not end points are deleted lowest clearance
// first until none is left. Zhang-Suen would keep an arbitrary side of a two-cell band and bias
// the line by a cell; the ordering keeps the cells nearest to the true ridge.
void VoronoiRoadmap::thin(std::vector<std::uint8_t>& sk) const {
  const int w = grid_.width();
  std::vector<int> cells;
  for (std::size_t c = 0; c < sk.size(); ++c)
    if (sk[c]) cells.push_back(static_cast<int>(c));
  std::stable_sort(cells.begin(), cells.end(),
                   [&](int a, int b) { return grid_.clearance(a) < grid_.clearance(b); });
  // Skeleton cells have clearance >= radius > 0, so they are never on the grid border.
  bool changed = true;
  while (changed) {
    changed = false;
    for (int c : cells) {
      if (!sk[c]) continue;
      int x[8], B = 0;
      for (int k = 0; k < 8; ++k)
        B += (x[k] = sk[c + kDj[k] * w + kDi[k]] ? 1 : 0);
      if (B < 2) continue;
      int C = 0;
      for (int k = 0; k < 8; k += 2) {
        const int a = 1 - x[k], b = 1 - x[(k + 1) % 8], d = 1 - x[(k + 2) % 8];
        C += a - a * b * d;
      }
      if (C == 1) {
        sk[c] = 0;
        changed = true;
      }
    }
  }
}

void VoronoiRoadmap::extractGraph(std::vector<std::uint8_t>& sk) {
  const int w = grid_.width();
  const std::size_t n = sk.size();
  std::vector<std::uint8_t> deg(n, 0);
  std::vector<int> cells;
  for (std::size_t c = 0; c < n; ++c) {
    if (!sk[c]) continue;
    int d = 0;
    for (int k = 0; k < 8; ++k)
      d += sk[c + kDj[k] * w + kDi[k]] ? 1 : 0;
    deg[c] = static_cast<std::uint8_t>(d);
    if (d == 0)
      sk[c] = 0;  // isolated cell: no road
    else
      cells.push_back(static_cast<int>(c));
  }
  cellNode_.assign(n, -1);
  std::vector<std::vector<int>> clusters;
  nodes_.clear();
  edges_.clear();
  // Nodes: end cells alone, 8-connected groups of junction cells together.
  for (int c : cells) {
    if (deg[c] == 2 || cellNode_[c] >= 0) continue;
    const int id = static_cast<int>(nodes_.size());
    std::vector<int> cl{c};
    cellNode_[c] = id;
    if (deg[c] >= 3) {
      for (std::size_t q = 0; q < cl.size(); ++q)
        for (int k = 0; k < 8; ++k) {
          const int m = cl[q] + kDj[k] * w + kDi[k];
          if (sk[m] && deg[m] >= 3 && cellNode_[m] < 0) {
            cellNode_[m] = id;
            cl.push_back(m);
          }
        }
    }
    int rep = cl.front();
    for (int m : cl)
      if (grid_.clearance(m) > grid_.clearance(rep)) rep = m;
    RoadmapNode node;
    node.cell = rep;
    node.position = grid_.cellCenter(rep);
    node.clearance = grid_.clearance(rep);
    nodes_.push_back(node);
    clusters.push_back(std::move(cl));
  }
  std::vector<std::uint8_t> visited(n, 0);
  std::set<std::pair<int, int>> direct;
  auto addEdge = [&](int a, int b, std::vector<int> path) {
    if (path.front() != nodes_[a].cell) path.insert(path.begin(), nodes_[a].cell);
    if (path.back() != nodes_[b].cell) path.push_back(nodes_[b].cell);
    RoadmapEdge e;
    e.a = a;
    e.b = b;
    e.cells = std::move(path);
    edges_.push_back(std::move(e));
  };
  auto traceFrom = [&](int u, int c, int first) {
    std::vector<int> path{c};
    int prev = c, cur = first;
    while (true) {
      path.push_back(cur);
      if (cellNode_[cur] >= 0) {
        addEdge(u, cellNode_[cur], path);
        return;
      }
      visited[cur] = 1;
      int next = -1;
      for (int k = 0; k < 8 && next < 0; ++k) {
        const int m = cur + kDj[k] * w + kDi[k];
        if (!sk[m] || m == prev) continue;
        if (cellNode_[m] < 0 && visited[m]) continue;
        next = m;
      }
      if (next < 0) {  // ran into an already traced part: close at the starting node
        addEdge(u, u, path);
        return;
      }
      prev = cur;
      cur = next;
    }
  };
  for (std::size_t u = 0; u < clusters.size(); ++u) {
    for (int c : clusters[u])
      for (int k = 0; k < 8; ++k) {
        const int m = c + kDj[k] * w + kDi[k];
        if (!sk[m] || cellNode_[m] == static_cast<int>(u)) continue;
        if (cellNode_[m] >= 0) {
          const int v = cellNode_[m];
          const auto key = std::make_pair(std::min(c, m), std::max(c, m));
          if (direct.count(key)) continue;
          // One direct link per node pair is enough.
          bool linked = false;
          for (const auto& [p, q] : direct)
            if ((cellNode_[p] == static_cast<int>(u) && cellNode_[q] == v) ||
                (cellNode_[q] == static_cast<int>(u) && cellNode_[p] == v))
              linked = true;
          direct.insert(key);
          if (!linked) addEdge(static_cast<int>(u), v, {c, m});
          continue;
        }
        if (visited[m]) continue;
        traceFrom(static_cast<int>(u), c, m);
      }
  }
  // Cycles made of degree-2 cells only: open each at one cell.
  for (int c : cells) {
    if (visited[c] || cellNode_[c] >= 0 || !sk[c]) continue;
    const int id = static_cast<int>(nodes_.size());
    RoadmapNode node;
    node.cell = c;
    node.position = grid_.cellCenter(c);
    node.clearance = grid_.clearance(c);
    nodes_.push_back(node);
    cellNode_[c] = id;
    visited[c] = 1;
    for (int k = 0; k < 8; ++k) {
      const int m = c + kDj[k] * w + kDi[k];
      if (sk[m] && !visited[m]) {
        traceFrom(id, c, m);
        break;
      }
    }
  }
  for (auto& e : edges_) {
    // Drop consecutive duplicates that the node-cell bookkeeping can leave.
    e.cells.erase(std::unique(e.cells.begin(), e.cells.end()), e.cells.end());
    e.length = 0.0;
    for (std::size_t k = 1; k < e.cells.size(); ++k)
      e.length += (grid_.cellCenter(e.cells[k]) - grid_.cellCenter(e.cells[k - 1])).norm();
  }
}

void VoronoiRoadmap::pruneSpurs() {
  std::vector<int> degree(nodes_.size(), 0);
  std::vector<char> alive(edges_.size(), 1);
  for (std::size_t e = 0; e < edges_.size(); ++e) {
    if (edges_[e].a == edges_[e].b && edges_[e].length < options_.spurPruneLength) {
      alive[e] = 0;  // tiny loops are holes in the thinned ridge
      continue;
    }
    ++degree[edges_[e].a];
    ++degree[edges_[e].b];
  }
  bool changed = true;
  while (changed) {
    changed = false;
    for (std::size_t e = 0; e < edges_.size(); ++e) {
      if (!alive[e]) continue;
      const int da = degree[edges_[e].a], db = degree[edges_[e].b];
      const bool spur = (da == 1 && db >= 3) || (db == 1 && da >= 3) || (da == 1 && db == 1);
      if (spur && edges_[e].length < options_.spurPruneLength) {
        alive[e] = 0;
        --degree[edges_[e].a];
        --degree[edges_[e].b];
        changed = true;
      }
    }
  }
  std::vector<RoadmapEdge> kept;
  for (std::size_t e = 0; e < edges_.size(); ++e)
    if (alive[e]) kept.push_back(std::move(edges_[e]));
  edges_ = std::move(kept);
}

void VoronoiRoadmap::mergeDegreeTwo() {
  std::vector<std::vector<int>> inc(nodes_.size());
  for (std::size_t e = 0; e < edges_.size(); ++e) {
    inc[edges_[e].a].push_back(static_cast<int>(e));
    if (edges_[e].b != edges_[e].a) inc[edges_[e].b].push_back(static_cast<int>(e));
  }
  std::vector<char> alive(edges_.size(), 1);
  for (std::size_t u = 0; u < nodes_.size(); ++u) {
    auto& lst = inc[u];
    lst.erase(std::remove_if(lst.begin(), lst.end(), [&](int e) { return !alive[e]; }), lst.end());
    if (lst.size() != 2 || lst[0] == lst[1]) continue;
    RoadmapEdge& e1 = edges_[lst[0]];
    RoadmapEdge& e2 = edges_[lst[1]];
    if (e1.a == e1.b || e2.a == e2.b) continue;
    const int U = static_cast<int>(u);
    // Orient e1 to end at u and e2 to start at u.
    if (e1.a == U) {
      std::reverse(e1.cells.begin(), e1.cells.end());
      std::swap(e1.a, e1.b);
    }
    if (e2.b == U) {
      std::reverse(e2.cells.begin(), e2.cells.end());
      std::swap(e2.a, e2.b);
    }
    e1.cells.insert(e1.cells.end(), e2.cells.begin() + 1, e2.cells.end());
    e1.b = e2.b;
    e1.length += e2.length;
    alive[lst[1]] = 0;
    const int keptEdge = lst[0], mergedEdge = lst[1];
    lst.clear();
    // The far end of e2 now holds e1 instead.
    for (int& x : inc[e1.b])
      if (x == mergedEdge) x = keptEdge;
  }
  std::vector<RoadmapEdge> kept;
  for (std::size_t e = 0; e < edges_.size(); ++e)
    if (alive[e]) kept.push_back(std::move(edges_[e]));
  edges_ = std::move(kept);
}

void VoronoiRoadmap::finalizeGraph() {
  // Keep nodes that still carry an edge.
  std::vector<int> remap(nodes_.size(), -1);
  std::vector<char> used(nodes_.size(), 0);
  for (const auto& e : edges_)
    used[e.a] = used[e.b] = 1;
  std::vector<RoadmapNode> nodes;
  for (std::size_t u = 0; u < nodes_.size(); ++u)
    if (used[u]) {
      remap[u] = static_cast<int>(nodes.size());
      nodes.push_back(nodes_[u]);
      nodes.back().edges.clear();
    }
  nodes_ = std::move(nodes);
  const std::size_t n = static_cast<std::size_t>(grid_.width()) * grid_.height();
  cellEdge_.assign(n, -1);
  cellIndex_.assign(n, -1);
  cellNode_.assign(n, -1);
  for (std::size_t e = 0; e < edges_.size(); ++e) {
    auto& E = edges_[e];
    E.a = remap[E.a];
    E.b = remap[E.b];
    nodes_[E.a].edges.push_back(static_cast<int>(e));
    if (E.b != E.a) nodes_[E.b].edges.push_back(static_cast<int>(e));
    E.polyline.clear();
    E.arcLength.clear();
    E.minClearance = kInf;
    double s = 0.0;
    for (std::size_t k = 0; k < E.cells.size(); ++k) {
      const Vec2 p = grid_.cellCenter(E.cells[k]);
      if (k > 0) s += (p - E.polyline.back()).norm();
      E.polyline.push_back(p);
      E.arcLength.push_back(s);
      E.minClearance = std::min(E.minClearance, grid_.clearance(E.cells[k]));
      cellEdge_[E.cells[k]] = static_cast<int>(e);
      cellIndex_[E.cells[k]] = static_cast<int>(k);
    }
    E.length = s;
  }
  for (std::size_t u = 0; u < nodes_.size(); ++u)
    cellNode_[nodes_[u].cell] = static_cast<int>(u);
  // Components.
  components_ = 0;
  std::vector<int> comp(nodes_.size(), -1);
  for (std::size_t s = 0; s < nodes_.size(); ++s) {
    if (comp[s] >= 0) continue;
    std::vector<int> stack{static_cast<int>(s)};
    comp[s] = components_;
    while (!stack.empty()) {
      const int u = stack.back();
      stack.pop_back();
      for (int e : nodes_[u].edges) {
        const int v = edges_[e].a == u ? edges_[e].b : edges_[e].a;
        if (comp[v] < 0) {
          comp[v] = components_;
          stack.push_back(v);
        }
      }
    }
    ++components_;
  }
  for (std::size_t u = 0; u < nodes_.size(); ++u)
    nodes_[u].component = comp[u];
}

RoadmapAnchor VoronoiRoadmap::anchorAt(int cell) const {
  RoadmapAnchor a;
  a.position = grid_.cellCenter(cell);
  if (cellNode_[cell] >= 0) {
    a.node = cellNode_[cell];
    a.position = nodes_[a.node].position;
  } else {
    a.edge = cellEdge_[cell];
    a.index = cellIndex_[cell];
  }
  return a;
}

std::string VoronoiRoadmap::checkPoint(const Vec2& q) const {
  if (!q.allFinite()) return "is not finite";
  if (q.x() < map_.boundsMin.x() || q.y() < map_.boundsMin.y() || q.x() > map_.boundsMax.x() ||
      q.y() > map_.boundsMax.y())
    return "lies outside the map bounds [" + fmtPoint(map_.boundsMin) + ", " +
           fmtPoint(map_.boundsMax) + "]";
  for (const auto& poly : map_.obstacles)
    if (pointInPolygon(q, poly.vertices))
      return "lies inside obstacle '" + poly.name + "' (" + poly.kind + ")";
  const int c = grid_.cellAt(q);
  if (c < 0 || grid_.occupied(c))
    return "lies in an obstacle cell of '" + grid_.nearestObstacleName(q) + "'";
  const double g = grid_.clearanceAt(q);
  if (g < radius_)
    return "has clearance " + fmt(g) + " m to '" + grid_.nearestObstacleName(q) +
           "', less than the platform's inflation radius " + fmt(radius_) + " m";
  return "";
}

Retraction VoronoiRoadmap::retract(const Vec2& q, const std::string& what) const {
  if (!q.allFinite())
    throw Error(ErrorCode::kInvalidArgument, "base planner", what, "coordinates are not finite");
  const std::string why = checkPoint(q);
  if (!why.empty())
    throw Error(ErrorCode::kNoSolution, "base planner", what + " " + fmtPoint(q), why);
  if (nodes_.empty())
    throw Error(ErrorCode::kNoSolution, "base planner", what + " " + fmtPoint(q),
                "the roadmap is empty (no free corridor wide enough for the platform)");
  const int w = grid_.width();
  Retraction r;
  r.path.push_back(q);
  r.clearances.push_back(grid_.clearanceAt(q));
  int c = grid_.cellAt(q);
  auto push = [&](int cell) {
    r.path.push_back(grid_.cellCenter(cell));
    r.clearances.push_back(grid_.clearance(cell));
  };
  push(c);
  const std::size_t maxSteps = static_cast<std::size_t>(w) * grid_.height();
  for (std::size_t step = 0; step < maxSteps && !onRoadmap(c); ++step) {
    int road = -1, up = -1;
    double bestRoad = -kInf, bestSlope = 0.0;
    for (int k = 0; k < 8; ++k) {
      const int m = c + kDj[k] * w + kDi[k];
      if (grid_.occupied(m)) continue;
      if (onRoadmap(m) && grid_.clearance(m) > bestRoad) {
        bestRoad = grid_.clearance(m);
        road = m;
      }
      // Steepest ascent: clearance gain per metre (the discrete grad gamma of 3.3.1).
      const double slope = (grid_.clearance(m) - grid_.clearance(c)) / ((k % 2) ? 1.41421356 : 1.0);
      if (slope > bestSlope) {
        bestSlope = slope;
        up = m;
      }
    }
    if (road >= 0) {
      c = road;
      push(c);
      break;
    }
    if (up < 0) {
      // A plateau or a local maximum off the pruned skeleton: breadth-first search through free
      // configuration space to the nearest roadmap cell.
      std::vector<int> parent(maxSteps, -1);
      std::deque<int> queue{c};
      parent[c] = c;
      int found = -1;
      while (!queue.empty() && found < 0) {
        const int u = queue.front();
        queue.pop_front();
        for (int k = 0; k < 8; ++k) {
          const int m = u + kDj[k] * w + kDi[k];
          if (parent[m] >= 0 || grid_.occupied(m) || grid_.clearance(m) < radius_) continue;
          parent[m] = u;
          if (onRoadmap(m)) {
            found = m;
            break;
          }
          queue.push_back(m);
        }
      }
      if (found < 0)
        throw Error(ErrorCode::kNoSolution, "base planner", what + " " + fmtPoint(q),
                    "lies in a pocket of free space the roadmap does not reach");
      std::vector<int> tail;
      for (int m = found; m != c; m = parent[m])
        tail.push_back(m);
      for (auto it = tail.rbegin(); it != tail.rend(); ++it)
        push(*it);
      c = found;
      break;
    }
    c = up;
    push(c);
  }
  r.anchor = anchorAt(c);
  return r;
}

std::vector<Vec2> VoronoiRoadmap::roadmapRoute(const RoadmapAnchor& from, const RoadmapAnchor& to,
                                               std::vector<int>* nodePath, double* length) const {
  const int N = static_cast<int>(nodes_.size());
  auto componentOf = [&](const RoadmapAnchor& a) {
    return a.node >= 0 ? nodes_[a.node].component : nodes_[edges_[a.edge].a].component;
  };
  if (componentOf(from) != componentOf(to))
    throw Error(ErrorCode::kNoSolution, "base planner", "goal " + fmtPoint(to.position),
                "is not connected to the start " + fmtPoint(from.position) +
                    " on the roadmap (components " + std::to_string(componentOf(from)) + " and " +
                    std::to_string(componentOf(to)) + " of " + std::to_string(components_) + ")");
  // Entry / exit options: (node, cost, edge) with edge = -1 when the anchor is the node.
  struct Link {
    int node;
    double cost;
  };
  auto links = [&](const RoadmapAnchor& a) {
    std::vector<Link> out;
    if (a.node >= 0) {
      out.push_back({a.node, 0.0});
    } else {
      const auto& e = edges_[a.edge];
      out.push_back({e.a, e.arcLength[a.index]});
      out.push_back({e.b, e.length - e.arcLength[a.index]});
    }
    return out;
  };
  const auto starts = links(from), goals = links(to);
  double direct = kInf;
  if (from.edge >= 0 && from.edge == to.edge)
    direct =
        std::abs(edges_[from.edge].arcLength[from.index] - edges_[to.edge].arcLength[to.index]);
  if (from.node >= 0 && from.node == to.node) direct = 0.0;

  // A* with a virtual goal node N reached from the goal links.
  std::vector<double> g(N + 1, kInf);
  std::vector<int> parent(N + 1, -1), parentEdge(N + 1, -1);
  std::vector<char> closed(N + 1, 0);
  std::vector<double> goalCost(N, kInf);
  for (const auto& l : goals)
    goalCost[l.node] = std::min(goalCost[l.node], l.cost);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> open;
  auto heuristic = [&](int u) { return u == N ? 0.0 : (nodes_[u].position - to.position).norm(); };
  for (const auto& l : starts)
    if (l.cost < g[l.node]) {
      g[l.node] = l.cost;
      parent[l.node] = -2;  // entered from the start anchor
      open.emplace(l.cost + heuristic(l.node), l.node);
    }
  while (!open.empty()) {
    const auto [f, u] = open.top();
    open.pop();
    if (closed[u]) continue;
    closed[u] = 1;
    if (u == N) break;
    if (g[u] >= direct) continue;
    if (goalCost[u] < kInf && g[u] + goalCost[u] < g[N]) {
      g[N] = g[u] + goalCost[u];
      parent[N] = u;
      open.emplace(g[N], N);
    }
    for (int e : nodes_[u].edges) {
      const auto& E = edges_[e];
      if (E.a == E.b) continue;
      const int v = E.a == u ? E.b : E.a;
      const double cand = g[u] + E.length;
      if (cand < g[v]) {
        g[v] = cand;
        parent[v] = u;
        parentEdge[v] = e;
        open.emplace(cand + heuristic(v), v);
      }
    }
  }
  std::vector<Vec2> out;
  auto appendEdge = [&](int e, int k0, int k1) {  // polyline indices k0 -> k1 inclusive
    const auto& P = edges_[e].polyline;
    if (k0 <= k1)
      for (int k = k0; k <= k1; ++k)
        out.push_back(P[k]);
    else
      for (int k = k0; k >= k1; --k)
        out.push_back(P[k]);
  };
  if (direct <= g[N]) {
    if (nodePath) nodePath->clear();
    if (length) *length = direct;
    if (from.node >= 0) return {nodes_[from.node].position};
    appendEdge(from.edge, from.index, to.index);
    return out;
  }
  if (!(g[N] < kInf))
    throw Error(ErrorCode::kInternal, "base planner", "A*",
                "no route inside one roadmap component");
  std::vector<int> chain;
  for (int u = parent[N]; u >= 0; u = parent[u])
    chain.push_back(u);
  std::reverse(chain.begin(), chain.end());
  if (nodePath) *nodePath = chain;
  if (length) *length = g[N];
  // Start anchor to the first node.
  if (from.node < 0) {
    const auto& E = edges_[from.edge];
    const double arc = E.arcLength[from.index];
    const bool viaA = chain.front() == E.a && (E.a != E.b || arc <= E.length - arc);
    appendEdge(from.edge, from.index, viaA ? 0 : static_cast<int>(E.polyline.size()) - 1);
  } else {
    out.push_back(nodes_[chain.front()].position);
  }
  for (std::size_t k = 1; k < chain.size(); ++k) {
    const int e = parentEdge[chain[k]];
    const auto& E = edges_[e];
    const int last = static_cast<int>(E.polyline.size()) - 1;
    if (E.a == chain[k - 1])
      appendEdge(e, 0, last);
    else
      appendEdge(e, last, 0);
  }
  if (to.node < 0) {
    const auto& E = edges_[to.edge];
    const int last = static_cast<int>(E.polyline.size()) - 1;
    const double arc = E.arcLength[to.index];
    const bool viaA = chain.back() == E.a && (E.a != E.b || arc <= E.length - arc);
    appendEdge(to.edge, viaA ? 0 : last, to.index);
  }
  // Remove consecutive duplicates where pieces join.
  out.erase(std::unique(out.begin(), out.end(),
                        [](const Vec2& a, const Vec2& b) { return (a - b).norm() < 1e-12; }),
            out.end());
  return out;
}

double VoronoiRoadmap::segmentClearance(const Vec2& a, const Vec2& b) const {
  const double step = 0.5 * grid_.resolution();
  const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step)));
  double m = kInf;
  for (int k = 0; k <= n; ++k)
    m = std::min(m, grid_.clearanceAt(a + (b - a) * (double(k) / n)));
  return m;
}

double VoronoiRoadmap::footprintClearance(const Pose2& X_MapBase, Vec2* worstPoint) const {
  const auto c = options_.footprint.corners(X_MapBase);
  const double step = 0.5 * grid_.resolution();
  double m = kInf;
  for (int k = 0; k < 4; ++k) {
    const Vec2& a = c[k];
    const Vec2& b = c[(k + 1) % 4];
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step)));
    for (int s = 0; s < n; ++s) {
      const Vec2 p = a + (b - a) * (double(s) / n);
      const int cell = grid_.cellAt(p);
      if (cell < 0 || grid_.occupied(cell)) {
        if (worstPoint) *worstPoint = p;
        return -grid_.resolution();
      }
      const double g = grid_.clearanceAt(p);
      if (g < m) {
        m = g;
        if (worstPoint) *worstPoint = p;
      }
    }
  }
  return m;
}

BasePath VoronoiRoadmap::plan(const Vec2& start, const Vec2& goal,
                              const PlanOptions& options) const {
  BasePath out;
  out.startRetraction = retract(start, "start");
  out.goalRetraction = retract(goal, "goal");
  if (options.checkFootprint) {
    // The rectangle at the end poses first, so the message names the end that does not fit.
    for (const auto& [q, what] : {std::pair{start, "start"}, std::pair{goal, "goal"}}) {
      Vec2 worst = q;
      const double fc = footprintClearance({q.x(), q.y(), options.heading}, &worst);
      if (fc <= options_.footprintMargin)
        throw Error(ErrorCode::kNoSolution, "base planner", std::string(what) + " " + fmtPoint(q),
                    "the platform rectangle at heading " + fmt(options.heading) +
                        " rad comes within " + fmt(fc) + " m of '" +
                        grid_.nearestObstacleName(worst) + "' (needs more than " +
                        fmt(options_.footprintMargin) + " m)");
    }
  }
  std::vector<Vec2> route = roadmapRoute(out.startRetraction.anchor, out.goalRetraction.anchor,
                                         &out.nodes, &out.roadmapLength);
  std::vector<Vec2> raw = out.startRetraction.path;
  raw.insert(raw.end(), route.begin(), route.end());
  raw.insert(raw.end(), out.goalRetraction.path.rbegin(), out.goalRetraction.path.rend());
  raw.erase(std::unique(raw.begin(), raw.end(),
                        [](const Vec2& a, const Vec2& b) { return (a - b).norm() < 1e-9; }),
            raw.end());
  const double h = grid_.resolution();
  std::vector<Vec2> pts = raw;
  if (options.smoothing == Smoothing::kMovingAverage && raw.size() > 2) {
    // Resample at one cell, average over the window (shrinking at the ends so start and goal
    // stay put), and keep the raw point wherever the average would lose clearance.
    std::vector<Vec2> res{raw.front()};
    double carry = 0.0;
    for (std::size_t k = 1; k < raw.size(); ++k) {
      const Vec2 a = raw[k - 1], b = raw[k];
      const double len = (b - a).norm();
      double s = h - carry;
      while (s < len) {
        res.push_back(a + (b - a) * (s / len));
        s += h;
      }
      carry = len - (s - h);
    }
    if ((res.back() - raw.back()).norm() > 1e-9) res.push_back(raw.back());
    const int n = static_cast<int>(res.size());
    const int half =
        std::max(1, static_cast<int>(std::lround(0.5 * options.movingAverageWindow / h)));
    std::vector<Vec2> avg(res.size());
    std::vector<Vec2> prefix(res.size() + 1, Vec2::Zero());
    for (int k = 0; k < n; ++k)
      prefix[k + 1] = prefix[k] + res[k];
    for (int k = 0; k < n; ++k) {
      const int m = std::min({half, k, n - 1 - k});
      avg[k] = (prefix[k + m + 1] - prefix[k - m]) / double(2 * m + 1);
      if (grid_.clearanceAt(avg[k]) < radius_) avg[k] = res[k];
    }
    avg.front() = res.front();
    avg.back() = res.back();
    for (int iter = 0; iter < 3; ++iter) {
      bool ok = true;
      for (int k = 1; k < n; ++k)
        if (segmentClearance(avg[k - 1], avg[k]) < radius_ &&
            !(avg[k - 1] == res[k - 1] && avg[k] == res[k])) {
          avg[k - 1] = res[k - 1];
          avg[k] = res[k];
          ok = false;
        }
      if (ok) break;
    }
    pts = avg;
  } else if (options.smoothing == Smoothing::kShortcut && raw.size() > 2) {
    const double need = radius_ + options.shortcutExtraClearance;
    std::vector<Vec2> sc{raw.front()};
    std::size_t i = 0;
    while (i + 1 < raw.size()) {
      std::size_t j = i + 1;
      while (j + 1 < raw.size() && segmentClearance(raw[i], raw[j + 1]) >= need)
        ++j;
      sc.push_back(raw[j]);
      i = j;
    }
    pts = sc;
  }
  if (options.simplifyTolerance > 0.0) {
    double before = kInf;
    for (std::size_t k = 1; k < pts.size(); ++k)
      before = std::min(before, segmentClearance(pts[k - 1], pts[k]));
    std::vector<Vec2> simple = simplifyPolyline(pts, options.simplifyTolerance);
    bool ok = true;
    for (std::size_t k = 1; k < simple.size() && ok; ++k)
      ok = segmentClearance(simple[k - 1], simple[k]) >= std::min(radius_, before) - 1e-9;
    if (ok) pts = std::move(simple);
  }
  out.points = pts;
  out.length = polylineLength(pts);
  out.minClearance = kInf;
  for (std::size_t k = 1; k < pts.size(); ++k)
    out.minClearance = std::min(out.minClearance, segmentClearance(pts[k - 1], pts[k]));
  if (pts.size() == 1) out.minClearance = grid_.clearanceAt(pts.front());
  out.minFootprintClearance = kInf;
  if (options.checkFootprint) {
    // Only where the centre is closer than the circumscribed radius can the rectangle touch.
    const double safe = options_.footprint.circumscribedRadius() + options_.footprintMargin + h;
    for (std::size_t k = 0; k < pts.size(); ++k) {
      const Vec2 a = pts[k], b = k + 1 < pts.size() ? pts[k + 1] : pts[k];
      const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / (0.5 * h))));
      for (int s = 0; s < n; ++s) {
        const Vec2 p = a + (b - a) * (double(s) / n);
        const double gc = grid_.clearanceAt(p);
        if (gc >= safe) {
          out.minFootprintClearance =
              std::min(out.minFootprintClearance, gc - options_.footprint.circumscribedRadius());
          continue;
        }
        Vec2 worst = p;
        const double fc = footprintClearance({p.x(), p.y(), options.heading}, &worst);
        out.minFootprintClearance = std::min(out.minFootprintClearance, fc);
        if (fc <= options_.footprintMargin)
          throw Error(ErrorCode::kNoSolution, "base planner",
                      "path from " + fmtPoint(start) + " to " + fmtPoint(goal),
                      "the platform rectangle at " + fmtPoint(p) + " (heading " +
                          fmt(options.heading) + " rad) comes within " + fmt(fc) + " m of '" +
                          grid_.nearestObstacleName(worst) + "' (needs more than " +
                          fmt(options_.footprintMargin) + " m)");
      }
    }
  }
  return out;
}

}  // namespace fiore::planner
