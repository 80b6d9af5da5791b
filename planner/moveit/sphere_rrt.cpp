#include "planner/moveit/sphere_rrt.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include <time.h>

namespace fiore::planner::moveit {

namespace {

using Clock = std::chrono::steady_clock;

double threadCpu() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

struct Tree {
  int n = 0;              // dof
  std::vector<double> q;  // nodes, flat
  std::vector<int> parent;
  std::vector<float> scale;  // pocket escape: step scale per node (1 = range)
  std::vector<int> fails;    // ... and blocked extensions since its last halving
  int size() const { return static_cast<int>(parent.size()); }
  const double* at(int i) const { return q.data() + static_cast<std::size_t>(i) * n; }
  int add(const double* x, int p) {
    q.insert(q.end(), x, x + n);
    parent.push_back(p);
    scale.push_back(p < 0 ? 1.0f : std::min(1.0f, 2.0f * scale[p]));
    fails.push_back(0);
    return size() - 1;
  }
  // A blocked extension from node i: after `limit` of them its scale halves (floor lo).
  void fail(int i, int limit, float lo) {
    if (++fails[i] < limit) return;
    fails[i] = 0;
    scale[i] = std::max(lo, 0.5f * scale[i]);
  }
  int nearest(const double* x) const {
    int best = 0;
    double bd = INFINITY;
    const int m = size();
    for (int i = 0; i < m; ++i) {
      const double* y = at(i);
      double d = 0;
      for (int k = 0; k < n; ++k)
        d += (y[k] - x[k]) * (y[k] - x[k]);
      if (d < bd) {
        bd = d;
        best = i;
      }
    }
    return best;
  }
};

double dist(const double* a, const double* b, int n) {
  double d = 0;
  for (int k = 0; k < n; ++k)
    d += (a[k] - b[k]) * (a[k] - b[k]);
  return std::sqrt(d);
}

double pathLength(const std::vector<Eigen::VectorXd>& p) {
  double l = 0;
  for (std::size_t i = 1; i < p.size(); ++i)
    l += (p[i] - p[i - 1]).norm();
  return l;
}

// Greedy vertex reduction: from each kept waypoint jump to the farthest one the straight edge
// reaches. (Galloping from i + 2 outward instead measured no cheaper: it tests more free edges,
// which cost their whole length, where a blocked one usually stops at its first samples.)
std::vector<Eigen::VectorXd> reduceVertices(SphereProblem& P, const std::vector<Eigen::VectorXd>& p,
                                            double res) {
  if (p.size() <= 2) return p;
  std::vector<Eigen::VectorXd> out{p.front()};
  std::size_t i = 0;
  while (i + 1 < p.size()) {
    std::size_t j = p.size() - 1;
    for (; j > i + 1; --j) {
      if (P.edgeFree(p[i].data(), p[j].data(), res)) break;
    }
    out.push_back(p[j]);
    i = j;
  }
  return out;
}

}  // namespace

SphereRrtResult planSphereRrt(SphereProblem& P, const Eigen::VectorXd& start,
                              const Eigen::VectorXd& goal, const SphereRrtOptions& o) {
  const auto t0 = Clock::now();
  const double cpu0 = threadCpu();
  SphereRrtResult res;
  const SphereRobot& robot = P.robot();
  const int n = robot.dof();
  P.resetStats();
  auto finish = [&](PlanErrorCode code, std::string msg) {
    res.code = code;
    res.message = std::move(msg);
    res.state_checks = P.stats().states;
    res.edge_checks = P.stats().edges;
    res.exact_queries = P.stats().exactQueries;
    res.exact_rescues = P.stats().exactRescues;
    res.exact_cache_hits = P.stats().exactCacheHits;
    res.exact_time = P.stats().exactSeconds;
    res.hull_tests = P.stats().hullTests;
    res.hull_free = P.stats().hullFree;
    res.piece_tests = P.stats().pieceTests;
    res.piece_free = P.stats().pieceFree;
    if (res.plan_time == 0)
      res.plan_time = std::chrono::duration<double>(Clock::now() - t0).count();
    if (res.plan_cpu_time == 0) res.plan_cpu_time = threadCpu() - cpu0;
    return res;
  };
  auto badState = [&](const Eigen::VectorXd& q, const char* what) -> std::string {
    if (q.size() != n)
      return std::string(what) + " has " + std::to_string(q.size()) + " values, the group " +
             std::to_string(n);
    for (int k = 0; k < n; ++k) {
      if (!std::isfinite(q[k]))
        return std::string(what) + ": joint " + std::to_string(k) + " not finite";
      if (q[k] < robot.lower()[k] - 1e-9 || q[k] > robot.upper()[k] + 1e-9)
        return std::string(what) + ": joint " + std::to_string(k) + " outside its limits";
    }
    return {};
  };
  if (!(o.resolution > 0) || !(o.range >= 0) || !(o.time_limit > 0) || !(o.cpu_time_limit >= 0) ||
      !(o.retry_fraction >= 0 && o.retry_fraction < 1) ||
      !(o.root_retry_fraction >= 0 && o.root_retry_fraction < 1) ||
      !(o.pocket_min_scale >= 0 && o.pocket_min_scale <= 1) || o.pocket_failures < 1)
    return finish(
        PlanErrorCode::kInvalidMotionPlan,
        "resolution and time limit must be positive, range and CPU time limit non-negative, "
        "retry_fraction and root_retry_fraction in [0, 1), pocket_min_scale in "
        "[0, 1], pocket_failures at least 1");
  if (std::string m = badState(start, "start"); !m.empty())
    return finish(PlanErrorCode::kInvalidRobotState, m);
  if (std::string m = badState(goal, "goal"); !m.empty())
    return finish(PlanErrorCode::kInvalidRobotState, m);
  if (!P.stateFree(start.data()))
    return finish(PlanErrorCode::kStartStateInCollision,
                  "the start state's spheres collide: " + P.firstContact(start.data()));
  if (!P.stateFree(goal.data()))
    return finish(PlanErrorCode::kGoalInCollision,
                  "the goal state's spheres collide: " + P.firstContact(goal.data()));

  double diag = 0;
  for (int k = 0; k < n; ++k)
    diag += (robot.upper()[k] - robot.lower()[k]) * (robot.upper()[k] - robot.lower()[k]);
  const double range = o.range > 0 ? o.range : 0.2 * std::sqrt(diag);
  const double shortRange = o.retry_fraction * range;
  const double rootRange = o.root_retry_fraction * range;
  const bool pocket = o.pocket_min_scale > 0 && o.pocket_min_scale < 1;
  const float pocketLo = static_cast<float>(o.pocket_min_scale);
  const double deadline = o.time_limit;
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  // Past the wall-clock limit or the CPU-time one.
  auto overdue = [&] {
    return elapsed() > deadline || (o.cpu_time_limit > 0 && threadCpu() - cpu0 > o.cpu_time_limit);
  };

  std::vector<Eigen::VectorXd> raw;
  if (o.direct_connect && P.edgeFree(start.data(), goal.data(), o.resolution)) {
    raw = {start, goal};
    res.solved_direct = true;
  } else {
    std::mt19937_64 rng(o.seed);
    std::vector<std::uniform_real_distribution<double>> uni;
    for (int k = 0; k < n; ++k)
      uni.emplace_back(robot.lower()[k], robot.upper()[k]);
    Tree T[2];
    T[0].n = T[1].n = n;
    T[0].add(start.data(), -1);
    T[1].add(goal.data(), -1);
    std::vector<double> sample(n), qnew(n), step(n);
    int cur = 0;
    bool found = false;
    int connectA = -1, connectB = -1;  // node in T[0] and in T[1] joined by a free edge
    while (!found) {
      if (overdue()) break;
      if (o.cancel && o.cancel->load(std::memory_order_relaxed)) {
        res.tree_nodes = T[0].size() + T[1].size();
        return finish(PlanErrorCode::kPreempted, "cancelled while growing the trees");
      }
      for (int k = 0; k < n; ++k)
        sample[k] = uni[k](rng);
      Tree& A = T[cur];
      Tree& B = T[1 - cur];
      // Extend A toward the sample by at most range.
      const int na = A.nearest(sample.data());
      const double* qa = A.at(na);
      const double d = dist(qa, sample.data(), n);
      const double reach = pocket ? range * A.scale[na] : range;
      const double f = d > reach ? reach / d : 1.0;
      for (int k = 0; k < n; ++k)
        qnew[k] = qa[k] + (sample[k] - qa[k]) * f;
      bool extended = P.edgeFree(qa, qnew.data(), o.resolution);
      if (!extended && pocket) A.fail(na, o.pocket_failures, pocketLo);
      // Blocked: once more with a short step toward the sample.
      const double retry = shortRange > 0 ? shortRange : (A.size() == 1 ? rootRange : 0.0);
      if (!extended && retry > 0 && d * f > retry) {
        for (int k = 0; k < n; ++k)
          qnew[k] = qa[k] + (sample[k] - qa[k]) * (retry / d);
        extended = P.edgeFree(qa, qnew.data(), o.resolution);
        res.short_extensions += extended;
      }
      if (extended) {
        const int added = A.add(qnew.data(), na);
        res.scaled_nodes += A.scale[added] < 1.0f;
        // Connect B toward the new node, range at a time.
        int nb = B.nearest(qnew.data());
        bool first = true;
        while (true) {
          const double* qb = B.at(nb);
          const double db = dist(qb, qnew.data(), n);
          const double creach = pocket && o.pocket_connect ? range * B.scale[nb] : range;
          const bool last = db <= creach;
          const double g = last ? 1.0 : creach / db;
          for (int k = 0; k < n; ++k)
            step[k] = qb[k] + (qnew[k] - qb[k]) * g;
          if (!P.edgeFree(qb, step.data(), o.resolution)) {
            if (pocket && o.pocket_connect && first) B.fail(nb, o.pocket_failures, pocketLo);
            // Blocked: a short step toward the new node still grows B into the passage.
            if (shortRange > 0 && std::min(db, range) > shortRange) {
              for (int k = 0; k < n; ++k)
                step[k] = qb[k] + (qnew[k] - qb[k]) * (shortRange / db);
              if (P.edgeFree(qb, step.data(), o.resolution)) {
                B.add(step.data(), nb);
                ++res.short_extensions;
              }
            }
            break;
          }
          if (last) {
            found = true;
            connectA = cur == 0 ? added : nb;
            connectB = cur == 0 ? nb : added;
            break;
          }
          nb = B.add(step.data(), nb);
          res.scaled_nodes += B.scale[nb] < 1.0f;
          first = false;
        }
      }
      cur = 1 - cur;
    }
    res.tree_nodes = T[0].size() + T[1].size();
    if (!found) {
      res.plan_time = elapsed();
      res.plan_cpu_time = threadCpu() - cpu0;
      return finish(
          PlanErrorCode::kTimedOut,
          "no path within " + std::to_string(o.time_limit) + " s" +
              (o.cpu_time_limit > 0 ? " or " + std::to_string(o.cpu_time_limit) + " s of CPU time"
                                    : std::string()) +
              " (" + std::to_string(res.tree_nodes) + " tree nodes" +
              (T[0].size() == 1
                   ? "; no edge leaves the start: " + P.firstContact(start.data(), o.resolution / 2)
                   : std::string()) +
              (T[1].size() == 1
                   ? "; no edge leaves the goal: " + P.firstContact(goal.data(), o.resolution / 2)
                   : std::string()) +
              ")");
    }
    std::vector<Eigen::VectorXd> half;
    for (int i = connectA; i >= 0; i = T[0].parent[i])
      half.push_back(Eigen::Map<const Eigen::VectorXd>(T[0].at(i), n));
    raw.assign(half.rbegin(), half.rend());
    // The connection: T[1]'s node connectB equals (or is joined by a free edge to) the last
    // node; walk T[1] to its root (the goal).
    for (int i = connectB; i >= 0; i = T[1].parent[i]) {
      Eigen::VectorXd x = Eigen::Map<const Eigen::VectorXd>(T[1].at(i), n);
      if ((x - raw.back()).norm() > 0) raw.push_back(std::move(x));
    }
  }
  res.plan_time = elapsed();
  res.plan_cpu_time = threadCpu() - cpu0;
  res.raw_path = raw;
  res.initial_length = pathLength(raw);
  std::vector<Eigen::VectorXd> path = raw;
  if (o.simplify && path.size() > 2) {
    const auto s0 = Clock::now();
    path = reduceVertices(P, path, o.resolution);
    std::mt19937_64 rng(o.seed ^ 0x9e3779b97f4a7c15ull);
    const int attempts = o.shortcut_attempts > 0 ? o.shortcut_attempts
                                                 : std::max(8, 2 * static_cast<int>(path.size()));
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int a = 0; a < attempts && path.size() > 2; ++a) {
      if (overdue()) break;
      // Two points on the path (segment index + fraction), at least one segment apart.
      const int segs = static_cast<int>(path.size()) - 1;
      int i = std::min(segs - 1, static_cast<int>(u(rng) * segs));
      int j = std::min(segs - 1, static_cast<int>(u(rng) * segs));
      if (i > j) std::swap(i, j);
      if (j - i < 1) continue;
      const double si = u(rng), sj = u(rng);
      const Eigen::VectorXd pi = path[i] + (path[i + 1] - path[i]) * si;
      const Eigen::VectorXd pj = path[j] + (path[j + 1] - path[j]) * sj;
      // The shortcut replaces path[i+1 .. j] (the points between pi and pj).
      double old = (path[i + 1] - pi).norm() + (pj - path[j]).norm();
      for (int k = i + 1; k < j; ++k)
        old += (path[k + 1] - path[k]).norm();
      if ((pj - pi).norm() >= old - 1e-9) continue;
      if (!P.edgeFree(pi.data(), pj.data(), o.resolution)) continue;
      // pi lies on the free edge path[i] -> path[i+1] and pj on path[j] -> path[j+1]: the
      // sub-edges are free too (subsets of certified segments).
      std::vector<Eigen::VectorXd> next(path.begin(), path.begin() + i + 1);
      if (si > 0) next.push_back(pi);
      next.push_back(pj);
      if (sj < 1)
        next.insert(next.end(), path.begin() + j + 1, path.end());
      else
        next.insert(next.end(), path.begin() + j + 2, path.end());
      path = std::move(next);
    }
    if (path.size() > 2) path = reduceVertices(P, path, o.resolution);
    res.simplify_time = std::chrono::duration<double>(Clock::now() - s0).count();
  }
  res.path = std::move(path);
  res.length = pathLength(res.path);
  res.code = PlanErrorCode::kSuccess;
  res.state_checks = P.stats().states;
  res.edge_checks = P.stats().edges;
  res.exact_queries = P.stats().exactQueries;
  res.exact_rescues = P.stats().exactRescues;
  res.exact_cache_hits = P.stats().exactCacheHits;
  res.exact_time = P.stats().exactSeconds;
  res.hull_tests = P.stats().hullTests;
  res.hull_free = P.stats().hullFree;
  res.piece_tests = P.stats().pieceTests;
  res.piece_free = P.stats().pieceFree;
  return res;
}

}  // namespace fiore::planner::moveit
