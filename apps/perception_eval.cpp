#include "apps/perception_eval.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>

#include "core/error.hpp"
#include "perception/localization.hpp"
#include "perception/peduncle.hpp"
#include "perception/pipeline.hpp"
#include "perception/refine.hpp"
#include "robots/robot_description.hpp"
#include "twin/camera.hpp"
#include "twin/twin.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::apps::eval {

namespace {

// FIORE_EVAL_DEBUG=1: one stderr line per detection and peduncle (diagnosis); read once.
const bool evalDebug = std::getenv("FIORE_EVAL_DEBUG") != nullptr;

constexpr double kPi = 3.14159265358979323846;

double angleDeg(const Vec3& a, const Vec3& b) {
  const double c = a.normalized().dot(b.normalized());
  return std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / kPi;
}

}  // namespace

// ------------------------------------------------------------------ scoring

Stats statsOf(std::vector<double> v) {
  Stats s;
  s.count = static_cast<int>(v.size());
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  s.median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  // Nearest rank: the smallest value with at least 95 % of the values at or below it.
  const auto rank = static_cast<std::size_t>(std::ceil(0.95 * static_cast<double>(n)));
  s.p95 = v[std::max<std::size_t>(rank, 1) - 1];
  double sum = 0;
  for (double x : v)
    sum += x;
  s.mean = sum / static_cast<double>(n);
  return s;
}

std::vector<std::uint64_t> parseSeeds(const std::string& text) {
  auto bad = [&](const std::string& why) {
    return Error(ErrorCode::kInvalidArgument, "fiore perception eval", "--seeds",
                 "'" + text + "': " + why);
  };
  if (text == "tune") return kTuningSeeds;
  if (text == "test") return kHeldOutSeeds;
  auto number = [&](const std::string& w) -> std::uint64_t {
    if (w.empty() || w.size() > 18 || w.find_first_not_of("0123456789") != std::string::npos)
      throw bad("expected tune, test, A-B, a,b,c or a number");
    return std::stoull(w);
  };
  std::vector<std::uint64_t> out;
  if (const auto dash = text.find('-'); dash != std::string::npos) {
    const std::uint64_t a = number(text.substr(0, dash)), b = number(text.substr(dash + 1));
    if (b < a || b - a >= 1000) throw bad("a range A-B needs A <= B and at most 1000 seeds");
    for (std::uint64_t k = a; k <= b; ++k)
      out.push_back(k);
    return out;
  }
  std::size_t start = 0;
  while (true) {
    const auto comma = text.find(',', start);
    out.push_back(number(text.substr(start, comma - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  if (out.size() > 1000) throw bad("at most 1000 seeds");
  return out;
}

std::string seedSplitLabel(const std::vector<std::uint64_t>& seeds) {
  std::string list;
  for (std::size_t i = 0; i < seeds.size(); ++i)
    list += (i ? "," : "") + std::to_string(seeds[i]);
  auto all = [&](const std::vector<std::uint64_t>& set) {
    return !seeds.empty() && std::all_of(seeds.begin(), seeds.end(), [&](std::uint64_t k) {
      return std::find(set.begin(), set.end(), k) != set.end();
    });
  };
  if (all(kHeldOutSeeds)) return "held-out (" + list + ")";
  if (all(kTuningSeeds)) return "tuning (" + list + ")";
  return "other (" + list + ")";
}

namespace {

Metrics scoreImpl(const std::vector<ViewCase>& views, const ScoreParams& params, bool locatedOnly) {
  Metrics m;
  std::vector<double> centre, centreOrigin, centreCorrected, centrePed, cut, axis;
  for (std::size_t vi = 0; vi < views.size(); ++vi) {
    const ViewCase& v = views[vi];
    ++m.views;
    std::map<std::string, const TruthFlower*> byId;
    for (const TruthFlower& t : v.truth)
      byId[t.id] = &t;
    auto inRange = [&](const TruthFlower& t) { return t.distance <= params.maxDistance; };
    auto counts = [&](const TruthFlower& t) {
      return t.ripe && t.visiblePx >= params.minVisiblePx && inRange(t);
    };
    std::set<std::string> matched;
    for (const ScoredDetection& d : v.detections) {
      const TruthFlower* t = nullptr;
      if (!d.matchedId.empty()) {
        auto it = byId.find(d.matchedId);
        if (it == byId.end())
          throw Error(ErrorCode::kInvalidArgument, "eval::score",
                      "views[" + std::to_string(vi) + "].detections.matchedId",
                      "'" + d.matchedId + "' is not a ground-truth flower of the view");
        t = it->second;
      }
      if (v.close && t) {
        ++m.ripenessTotal;
        m.ripenessCorrect += d.ripe == t->ripe;
      }
      if (!d.positive || (locatedOnly && !d.located)) continue;
      if (t && !inRange(*t)) continue;            // another row: out of working range
      if (t && t->ripe && !counts(*t)) continue;  // barely visible ripe flower: don't care
      ++m.positives;
      m.positivesLocated += d.located;
      if (!t || !t->ripe) {
        ++m.fp;
        m.fpUnlocated += !d.located;
        ++(t ? m.fpNotRipe : m.fpNoFlower);
        continue;
      }
      if (!matched.insert(t->id).second) {
        ++m.fp;  // a second detection of the same flower
        m.fpUnlocated += !d.located;
        ++m.fpDuplicate;
        continue;
      }
      ++m.tp;
      m.tpUnlocated += !d.located;
      if (d.center) {
        centre.push_back(1000.0 * (*d.center - t->visibleCenter.value_or(t->center)).norm());
        centreOrigin.push_back(1000.0 * (*d.center - t->center).norm());
      }
      if (d.centreCorrected) {
        centreCorrected.push_back(1000.0 * (*d.centreCorrected - t->center).norm());
        if (d.centreFromPeduncle) centrePed.push_back(centreCorrected.back());
      }
      if (v.close && t->distance >= params.cutMinDistance && t->distance <= params.cutMaxDistance) {
        ++m.cutTargets;
        if (d.cut) {
          ++m.cutFound;
          cut.push_back(1000.0 * (*d.cut - t->cut).norm());
          if (d.axis) axis.push_back(angleDeg(*d.axis, t->axis));
        }
      }
    }
    for (const TruthFlower& t : v.truth)
      if (counts(t) && !matched.count(t.id)) ++m.fn;
  }
  m.precision = m.tp + m.fp ? static_cast<double>(m.tp) / (m.tp + m.fp) : 1.0;
  m.recall = m.tp + m.fn ? static_cast<double>(m.tp) / (m.tp + m.fn) : 1.0;
  m.f1 = m.precision + m.recall > 0 ? 2 * m.precision * m.recall / (m.precision + m.recall) : 0.0;
  m.ripenessAccuracy =
      m.ripenessTotal ? static_cast<double>(m.ripenessCorrect) / m.ripenessTotal : 1.0;
  m.centerErrMm = statsOf(centre);
  m.centerOriginErrMm = statsOf(centreOrigin);
  m.centreCorrectedErrMm = statsOf(centreCorrected);
  m.centrePeduncleErrMm = statsOf(centrePed);
  m.cutErrMm = statsOf(cut);
  m.axisErrDeg = statsOf(axis);
  m.locatedRate = m.positives ? static_cast<double>(m.positivesLocated) / m.positives : 1.0;
  return m;
}

}  // namespace

Metrics score(const std::vector<ViewCase>& views, const ScoreParams& params) {
  Metrics m = scoreImpl(views, params, false);
  const Metrics l = scoreImpl(views, params, true);
  m.tpLocatedOnly = l.tp;
  m.fpLocatedOnly = l.fp;
  m.fnLocatedOnly = l.fn;
  m.f1LocatedOnly = l.f1;
  return m;
}

// ------------------------------------------------------------------ harness

namespace {

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}
// CPU time of the process (ms, all threads: OpenCV parallelizes some calls; nothing else runs
// while the pipeline is timed): unlike wall time, not inflated by other processes.
double threadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

perception::CameraIntrinsics toPerception(const CameraIntrinsics& k) {
  // The twin measures (cx, cy) from the top-left pixel corner; perception puts pixel centres at
  // integer coordinates, half a pixel to the right and down.
  return {k.width, k.height, k.fx, k.fy, k.cx - 0.5, k.cy - 0.5};
}

// Optical frame at `eye` looking at `target`, image y as close to map -z as possible.
Pose lookAt(const Vec3& eye, const Vec3& target) {
  const Vec3 z = (target - eye).normalized();
  Vec3 x = Vec3(0, 0, -1).cross(z);
  if (x.norm() < 1e-6) x = Vec3::UnitX();
  x.normalize();
  const Vec3 y = z.cross(x);
  Pose X = Pose::Identity();
  X.linear().col(0) = x;
  X.linear().col(1) = y;
  X.linear().col(2) = z;
  X.translation() = eye;
  return X;
}

struct ViewPlan {
  int world = 0;  // index into the lighting worlds
  bool close = false;
  std::size_t target = 0;  // flower index in the world's truth
  Pose X_Map_Color = Pose::Identity();
  double distance = 0;
};

struct ConfigRun {
  perception::FlowerDetector detector;
  bool peduncle = false;  // fiore only: the thesis painted its stems
  bool refine = false;    // fiore only: merge and size check with depth
  std::vector<ViewCase> cases;
  double ms = 0;
  double cpuMs = 0;
};

// Per-view detection outcome for the overlay.
struct Drawn {
  std::vector<perception::Detection> dets;
  std::vector<perception::PeduncleResult> peds;
  std::vector<ScoredDetection> scored;
  cv::Mat depthToColor;
};

void drawPanel(cv::Mat& img, const Drawn& d, const Pose& X_Map_Color,
               const perception::CameraIntrinsics& kc, const perception::CameraIntrinsics& kd,
               const std::vector<TruthFlower>& truth, const std::string& title) {
  const Pose X_Color_Map = X_Map_Color.inverse();
  auto px = [&](const Vec3& p_map) -> std::optional<cv::Point> {
    const Vec3 p = X_Color_Map * p_map;
    if (p.z() <= 0.01) return std::nullopt;
    const cv::Point2d q = perception::project(kc, p);
    return cv::Point(static_cast<int>(std::lround(q.x)), static_cast<int>(std::lround(q.y)));
  };
  // Peduncle pixels (depth image) drawn where they land in the colour image.
  if (!d.depthToColor.empty())
    for (const auto& r : d.peds) {
      if (r.mask_depth.empty()) continue;
      for (int v = 0; v < r.mask_depth.rows; ++v)
        for (int u = 0; u < r.mask_depth.cols; ++u)
          if (r.mask_depth.at<std::uint8_t>(v, u)) {
            const cv::Vec2i c = d.depthToColor.at<cv::Vec2i>(v, u);
            if (c[0] >= 0)
              cv::circle(img, cv::Point(c[0], c[1]), 2, cv::Scalar(255, 0, 255), cv::FILLED);
          }
    }
  for (std::size_t i = 0; i < d.dets.size(); ++i) {
    const auto& det = d.dets[i];
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(det.mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE,
                     det.bbox.tl());
    const bool pos = d.scored[i].positive;
    const bool hit = !d.scored[i].matchedId.empty();
    const cv::Scalar col =
        pos ? (hit ? cv::Scalar(255, 255, 0) : cv::Scalar(0, 0, 255)) : cv::Scalar(255, 128, 0);
    cv::drawContours(img, contours, -1, col, 2);
    cv::circle(
        img,
        cv::Point(static_cast<int>(det.centroid_color.x), static_cast<int>(det.centroid_color.y)),
        4, col, cv::FILLED);
    if (i < d.peds.size() && d.peds[i].found()) {
      const Vec3 a = d.peds[i].p_Camera_Cut, b = a - 0.04 * d.peds[i].axis_Camera;
      const cv::Point2d pa = perception::project(kc, a), pb = perception::project(kc, b);
      cv::line(img, pa, pb, cv::Scalar(0, 0, 255), 2);
      cv::circle(img, pa, 6, cv::Scalar(0, 0, 255), 2);
    }
  }
  (void)kd;
  for (const TruthFlower& t : truth) {
    if (t.visiblePx <= 0) continue;
    const cv::Scalar gt = t.ripe ? cv::Scalar(255, 255, 255) : cv::Scalar(80, 80, 80);
    if (auto c = px(t.center)) cv::drawMarker(img, *c, gt, cv::MARKER_CROSS, 16, 2);
    if (t.ripe)
      if (auto c = px(t.cut))
        cv::drawMarker(img, *c, cv::Scalar(0, 255, 0), cv::MARKER_TILTED_CROSS, 12, 2);
  }
  cv::putText(img, title, cv::Point(12, 36), cv::FONT_HERSHEY_SIMPLEX, 1.1, cv::Scalar(0, 0, 0), 4);
  cv::putText(img, title, cv::Point(12, 36), cv::FONT_HERSHEY_SIMPLEX, 1.1,
              cv::Scalar(255, 255, 255), 2);
}

worlds::GreenhouseSpec evalSpec(std::uint64_t seed, worlds::LightingMode mode, int index) {
  worlds::GreenhouseSpec s = worlds::defaultSpec();
  std::mt19937_64 rng(seed * 1000003ULL + static_cast<std::uint64_t>(index));
  s.name = std::string("eval_") + worlds::toString(mode);
  s.seed = rng();
  s.beds.count = 2;
  s.beds.plantsPerBed = 4 + static_cast<int>(rng() % 3);
  const int lo = 2 + static_cast<int>(rng() % 2);
  s.flowers.perPlant = {lo, lo + 2 + static_cast<int>(rng() % 2)};
  s.flowers.touchingFraction = 0.35;  // enough touching pairs to exercise the split
  s.lighting.mode = mode;
  s.lighting.ambient =
      mode == worlds::LightingMode::kDim ? 0.05 : 0.15 + 0.2 * ((rng() % 100) / 100.0);
  // Round trip through the file format validates the spec like a user's file.
  return worlds::parseSpecText(worlds::specToJson(s), "<eval spec>");
}

}  // namespace

EvalReport runEval(const EvalOptions& o) {
  if (o.views < 1 || o.views > 10000)
    throw Error(ErrorCode::kInvalidArgument, "fiore perception eval", "--views",
                "must be in [1, 10000], got " + std::to_string(o.views));
  if (!o.thesis && !o.fiore)
    throw Error(ErrorCode::kInvalidArgument, "fiore perception eval", "--config",
                "at least one configuration");
  if (!(o.closeMin > 0.05 && o.closeMin < o.closeMax && o.closeMax < o.farMax && o.farMax < 5))
    throw Error(ErrorCode::kInvalidArgument, "fiore perception eval", "distances",
                "need 0.05 < closeMin < closeMax < farMax < 5 m");
  std::filesystem::create_directories(o.outDir);

  const robots::RobotDescription robot = robots::loadRobotDescription();
  const Pose X_ColorDepth = robot.X_Tool0_CameraColor.inverse() * robot.X_Tool0_CameraDepth;
  const worlds::LightingMode modes[] = {worlds::LightingMode::kFlash,
                                        worlds::LightingMode::kAmbient, worlds::LightingMode::kDim};
  const int nWorlds = std::min(o.views, 3);

  ConfigRun runs[2] = {
      {perception::FlowerDetector(perception::PipelineConfig::thesis()), false, false, {}, 0},
      {perception::FlowerDetector(perception::PipelineConfig::fiore()), true, true, {}, 0}};
  // FIORE_EVAL_ABLATE=session7: session 7's refine rules off (merge of pieces cut by a thing in
  // front, near-range depth check), to measure what they change on a seed set.
  const perception::RefineParams refineParams = [] {
    perception::RefineParams rp;
    const char* ablate = std::getenv("FIORE_EVAL_ABLATE");
    if (ablate && std::string(ablate) == "session7") {
      rp.merge_union_axis = 0;
      rp.min_depth_coverage = 0;
    }
    // FIORE_EVAL_ABLATE=chroma: the twin-only female chroma test (refine.hpp: why it is off)
    // with the rules it was tuned with (fruit cue off, size verdict at 2.5 cm);
    // FIORE_EVAL_ABLATE=fruit: the fruit cue off.
    if (ablate && std::string(ablate) == "chroma") {
      rp.female_chroma = true;
      rp.fruit_cue = false;
      rp.min_major_axis = 0.025;
    }
    if (ablate && std::string(ablate) == "fruit") rp.fruit_cue = false;
    if (const char* ma = std::getenv("FIORE_EVAL_MIN_MAJOR")) {
      char* end = nullptr;
      rp.min_major_axis = std::strtod(ma, &end);
      if (end == ma || *end != '\0')
        throw Error(ErrorCode::kInvalidArgument, "fiore perception eval", "FIORE_EVAL_MIN_MAJOR",
                    std::string("expected metres, got '") + ma + "'");
    }
    return rp;
  }();
  const bool enabled[2] = {o.thesis, o.fiore};
  const perception::PeduncleParams pedParams;
  double renderMs = 0;
  std::vector<std::uint64_t> seeds = o.seeds;
  if (seeds.empty()) seeds.push_back(o.seed);
  const bool manySeeds = seeds.size() > 1;

  for (const std::uint64_t seed : seeds)
    for (int w = 0; w < nWorlds; ++w) {
      const std::string dir = (std::filesystem::path(o.outDir) / "worlds" /
                               ((manySeeds ? "s" + std::to_string(seed) + "_" : std::string()) +
                                worlds::toString(modes[w])))
                                  .string();
      worlds::writeWorld(worlds::generateWorld(evalSpec(seed, modes[w], w)), dir);
      const worlds::LoadedWorld world = worlds::loadWorld(dir);
      twin::TwinOptions to;
      to.seed = seed;
      twin::Twin tw(robot, world, to);
      twin::CameraOptions co;
      co.seed = seed * 31 + static_cast<std::uint64_t>(w);
      twin::TwinCamera cam(tw, nullptr, co);
      const CameraIntrinsics KcT = cam.colorIntrinsics(), KdT = cam.depthIntrinsics();
      const perception::CameraIntrinsics kc = toPerception(KcT), kd = toPerception(KdT);
      const auto& truth = world.data.truth.flowers;
      std::vector<std::size_t> ripe;
      for (std::size_t i = 0; i < truth.size(); ++i)
        if (truth[i].ripe) ripe.push_back(i);
      // Instance id -> flower index.
      std::map<std::uint32_t, std::size_t> idFlower;
      for (std::size_t i = 0; i < truth.size(); ++i)
        if (const std::uint32_t id = cam.instanceId(truth[i].link)) idFlower[id] = i;

      twin::render::Frame cf, df;
      for (int vi = w; vi < o.views; vi += nWorlds) {
        std::mt19937_64 rng(seed * 7919ULL + static_cast<std::uint64_t>(vi));
        std::uniform_real_distribution<double> U(0.0, 1.0);
        const bool close = U(rng) < o.closeShare;
        const std::size_t target =
            close && !ripe.empty() ? ripe[rng() % ripe.size()] : rng() % truth.size();
        const worlds::FlowerTruth& ft = truth[target];
        const double dist = close ? o.closeMin + U(rng) * (o.closeMax - o.closeMin)
                                  : o.closeMax + U(rng) * (o.farMax - o.closeMax);
        // From the aisle the flower faces, within +-50 deg of its normal, -20..+35 deg elevation.
        const double side = ft.aisle > ft.bed ? 1.0 : -1.0;
        const double az = (U(rng) * 2 - 1) * 50.0 * kPi / 180.0;
        const double el = (-20.0 + U(rng) * 55.0) * kPi / 180.0;
        const Vec3 view(std::sin(az) * std::cos(el), side * std::cos(az) * std::cos(el),
                        std::sin(el));
        const double jitter = close ? 0.02 : 0.12 * dist;
        const Vec3 look = ft.center + Vec3((U(rng) * 2 - 1) * jitter, 0, (U(rng) * 2 - 1) * jitter);
        const Vec3 eye = ft.center + dist * view;
        const Pose X_Map_Color = lookAt(eye, look);
        const Pose X_Map_Depth = X_Map_Color * X_ColorDepth;

        const auto t0 = Clock::now();
        // Colour view with ids and a noise-free depth (ground truth of the visible surface).
        cam.renderView(X_Map_Color, KcT, robot.camera.colorNear, robot.camera.colorFar, cf, true,
                       true, true, false);
        cam.renderView(X_Map_Depth, KdT, 0.05, robot.camera.depthMaxRange + 1.0, df, false, true,
                       false, true);
        renderMs += msSince(t0);

        perception::RgbdFrame frame;
        cv::Mat rgb(KcT.height, KcT.width, CV_8UC3, cf.rgb.data());
        cv::cvtColor(rgb, frame.color, cv::COLOR_RGB2BGR);
        frame.color_intrinsics = kc;
        frame.depth = cv::Mat(KdT.height, KdT.width, CV_32F, df.depth.data()).clone();
        frame.depth_intrinsics = kd;
        frame.X_ColorDepth = X_ColorDepth;

        // Ground truth visible in the view.
        std::vector<int> visible(truth.size(), 0);
        std::vector<Vec3> surfaceSum(truth.size(), Vec3::Zero());
        std::vector<int> surfaceN(truth.size(), 0);
        for (int v = 0; v < KcT.height; ++v)
          for (int u = 0; u < KcT.width; ++u) {
            const std::size_t k = static_cast<std::size_t>(v) * KcT.width + u;
            auto it = idFlower.find(cf.ids[k]);
            if (it == idFlower.end()) continue;
            ++visible[it->second];
            const float z = cf.depth.empty() ? 0.f : cf.depth[k];
            if (z > 0) {
              surfaceSum[it->second] += perception::backProject(kc, cv::Point2d(u, v), z);
              ++surfaceN[it->second];
            }
          }
        std::vector<TruthFlower> gt;
        for (std::size_t i = 0; i < truth.size(); ++i) {
          if (!visible[i]) continue;
          TruthFlower t{truth[i].id,
                        truth[i].ripe,
                        visible[i],
                        truth[i].center,
                        truth[i].cutPoint,
                        truth[i].peduncleAxis,
                        (truth[i].center - eye).norm(),
                        std::nullopt};
          if (surfaceN[i] > 0) t.visibleCenter = X_Map_Color * (surfaceSum[i] / surfaceN[i]);
          gt.push_back(t);
        }

        Drawn drawn[2];
        for (int c = 0; c < 2; ++c) {
          if (!enabled[c]) continue;
          ConfigRun& run = runs[c];
          run.detector.resetCentres();  // a new plant for every view
          const auto t1 = Clock::now();
          const double c1 = threadCpuMs();
          const perception::View pv = close ? perception::View::kClose : perception::View::kFar;
          perception::DetectionResult dr = run.detector.detect(frame.color, pv);
          std::vector<std::optional<perception::FlowerLocation>> locs;
          std::vector<std::string> fruitInfo;  // FIORE_EVAL_DEBUG: the fruit cue's measures
          cv::Mat map;
          if (run.refine) {
            // fiore: merge pieces of one bloom, reject blooms too small for a male flower. One
            // depth-to-colour map per frame, shared with the peduncle search.
            map = perception::depthToColorMap(frame);
            auto refined = perception::refineDetections(std::move(dr.detections), frame,
                                                        run.detector.config().localization,
                                                        refineParams, close, map);
            dr.detections.clear();
            for (auto& ld : refined) {
              dr.detections.push_back(std::move(ld.detection));
              locs.push_back(ld.location);
              char buf[224] = "";
              int n = 0;
              if (ld.location)
                n = std::snprintf(buf, sizeof buf, " major %.0f mm valid %d%s",
                                  1000 * ld.major_axis, ld.location->depth.valid,
                                  ld.occluded ? " occluded" : "");
              if (ld.fruit && n >= 0 && n < static_cast<int>(sizeof buf))
                std::snprintf(buf + n, sizeof buf - static_cast<std::size_t>(n),
                              " truncated fruit %d r %.1f mm gap %.0f mm px %d", ld.fruit->found,
                              1000 * ld.fruit->radius, 1000 * ld.fruit->depth_gap,
                              ld.fruit->pixels);
              if (ld.chroma) {
                const int m = static_cast<int>(std::strlen(buf));
                std::snprintf(buf + m, sizeof buf - static_cast<std::size_t>(m),
                              " chroma %d/%d %.2f", ld.chroma->blue, ld.chroma->petal,
                              ld.chroma->share);
              }
              fruitInfo.emplace_back(buf);
            }
          } else {
            locs =
                perception::localizeAll(dr.detections, frame, run.detector.config().localization);
          }
          std::vector<perception::PeduncleResult> peds(dr.detections.size());
          if (run.peduncle && close) {
            if (map.empty()) map = perception::depthToColorMap(frame);
            for (std::size_t i = 0; i < dr.detections.size(); ++i)
              if (dr.detections[i].ripe)
                peds[i] = perception::findPeduncle(dr.detections[i], frame, pedParams, &map);
          }
          run.ms += msSince(t1);
          run.cpuMs += threadCpuMs() - c1;

          ViewCase vc;
          vc.close = close;
          vc.lighting = worlds::toString(modes[w]);
          vc.truth = gt;
          for (std::size_t i = 0; i < dr.detections.size(); ++i) {
            const perception::Detection& d = dr.detections[i];
            ScoredDetection s;
            // Match: the flower whose bloom holds the most mask pixels, at least 30 % of them.
            std::map<std::size_t, int> votes;
            for (int y = 0; y < d.mask.rows; ++y)
              for (int x = 0; x < d.mask.cols; ++x) {
                if (!d.mask.at<std::uint8_t>(y, x)) continue;
                const std::uint32_t id =
                    cf.ids[static_cast<std::size_t>(d.bbox.y + y) * KcT.width + d.bbox.x + x];
                if (auto it = idFlower.find(id); it != idFlower.end()) ++votes[it->second];
              }
            auto best =
                std::max_element(votes.begin(), votes.end(),
                                 [](const auto& a, const auto& b) { return a.second < b.second; });
            if (best != votes.end() && best->second * 10 >= d.area * 3)
              s.matchedId = truth[best->first].id;
            s.ripe = d.ripe;
            // A detection without usable depth can be neither localized nor size-checked, but
            // the coordinator still sees it (and fails to localize it): it counts by its image
            // match; `located` lets the scoring report the located rate beside.
            s.positive = close ? d.ripe : d.type != perception::FlowerType::kSmall;
            s.located = locs[i].has_value();
            if (evalDebug && !s.positive && best != votes.end() &&
                (truth[best->first].ripe || (i < fruitInfo.size() && !fruitInfo[i].empty())))
              std::fprintf(
                  stderr,
                  "s%llu %s view %d %s NEG area %d -> %s (%s) votes %d ripe_frac %.2f id_frac %.2f "
                  "type %d bbox %d,%d %dx%d%s\n",
                  static_cast<unsigned long long>(seed), worlds::toString(modes[w]), vi,
                  run.detector.config().name.c_str(), d.area, truth[best->first].id.c_str(),
                  worlds::toString(truth[best->first].type), best->second, d.ripe_fraction,
                  d.identified_fraction, static_cast<int>(d.type), d.bbox.x, d.bbox.y, d.bbox.width,
                  d.bbox.height, i < fruitInfo.size() ? fruitInfo[i].c_str() : "");
            if (evalDebug && s.positive && best != votes.end())
              std::fprintf(stderr,
                           "s%llu %s view %d %s det area %d -> %s (%s) votes %d dist %.2f bbox "
                           "%d,%d %dx%d at %s%s\n",
                           static_cast<unsigned long long>(seed), worlds::toString(modes[w]), vi,
                           run.detector.config().name.c_str(), d.area,
                           truth[best->first].id.c_str(), worlds::toString(truth[best->first].type),
                           best->second, (truth[best->first].center - eye).norm(), d.bbox.x,
                           d.bbox.y, d.bbox.width, d.bbox.height,
                           locs[i] ? (std::to_string(locs[i]->p_Camera_Flower.x()) + "," +
                                      std::to_string(locs[i]->p_Camera_Flower.y()) + "," +
                                      std::to_string(locs[i]->p_Camera_Flower.z()))
                                         .c_str()
                                   : "none",
                           i < fruitInfo.size() ? fruitInfo[i].c_str() : "");
            if (locs[i]) {
              s.center = X_Map_Color * locs[i]->p_Camera_Flower;
              s.centreCorrected = X_Map_Color * perception::flowerCentre(*locs[i], peds[i]);
              s.centreFromPeduncle = peds[i].found();
            }
            if (peds[i].found()) {
              s.cut = X_Map_Color * peds[i].p_Camera_Cut;
              s.axis = X_Map_Color.linear() * peds[i].axis_Camera;
              if (evalDebug && !s.matchedId.empty()) {
                const auto& t = truth[best->first];
                std::fprintf(
                    stderr,
                    "s%llu %s view %d cut err %.1f mm axis %.1f deg along %.1f mm occ %d conf %.2f "
                    "vis %.0f mm pts %d off %.0f beyond %.0f gap %.0f dist %.2f\n",
                    static_cast<unsigned long long>(seed), worlds::toString(modes[w]), vi,
                    1000 * (*s.cut - t.cutPoint).norm(), angleDeg(*s.axis, t.peduncleAxis),
                    1000 * (*s.cut - t.cutPoint).dot(t.peduncleAxis), peds[i].occluded_end,
                    peds[i].confidence, 1000 * peds[i].visible_length, peds[i].points,
                    1000 * peds[i].bloom_offset, 1000 * peds[i].bloom_beyond,
                    1000 * peds[i].end_gap, (t.center - eye).norm());
              }
            } else if (evalDebug && close && d.ripe) {
              const double td = best != votes.end() ? (truth[best->first].center - eye).norm() : -1;
              std::fprintf(stderr, "s%llu %s view %d ped %s dist %.2f: %s\n",
                           static_cast<unsigned long long>(seed), worlds::toString(modes[w]), vi,
                           s.matchedId.c_str(), td, peds[i].reason.c_str());
            }
            vc.detections.push_back(s);
          }
          if (evalDebug)
            for (const TruthFlower& t : gt) {
              if (!t.ripe || t.visiblePx < o.scoring.minVisiblePx) continue;
              int pos = 0, neg = 0;
              for (std::size_t i = 0; i < vc.detections.size(); ++i)
                if (vc.detections[i].matchedId == t.id) ++(vc.detections[i].positive ? pos : neg);
              if (!pos)
                std::fprintf(stderr, "s%llu %s view %d %s FN %s px %d dist %.2f negatives %d\n",
                             static_cast<unsigned long long>(seed), worlds::toString(modes[w]), vi,
                             run.detector.config().name.c_str(), t.id.c_str(), t.visiblePx,
                             t.distance, neg);
            }
          if (evalDebug) {
            const Metrics mv = score({vc}, o.scoring);
            if (mv.fp || mv.fn)
              std::fprintf(stderr,
                           "s%llu %s view %d %s %s %.2f m: TP %d FP %d (n/u/d %d/%d/%d, unlocated "
                           "%d) FN %d\n",
                           static_cast<unsigned long long>(seed), worlds::toString(modes[w]), vi,
                           run.detector.config().name.c_str(), close ? "close" : "far", dist, mv.tp,
                           mv.fp, mv.fpNotRipe, mv.fpNoFlower, mv.fpDuplicate, mv.fpUnlocated,
                           mv.fn);
          }
          drawn[c].dets = std::move(dr.detections);
          drawn[c].peds = std::move(peds);
          drawn[c].scored = vc.detections;
          drawn[c].depthToColor = map;
          run.cases.push_back(std::move(vc));
        }

        if (o.overlays) {
          std::vector<cv::Mat> panels;
          for (int c = 0; c < 2; ++c) {
            if (!enabled[c]) continue;
            cv::Mat img = frame.color.clone();
            char title[160];
            std::snprintf(title, sizeof title, "%s  view %d  %s  %.2f m  %s",
                          c == 0 ? "thesis" : "fiore", vi, worlds::toString(modes[w]), dist,
                          close ? "close" : "far");
            drawPanel(img, drawn[c], X_Map_Color, kc, kd, gt, title);
            cv::Mat half;
            cv::resize(img, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
            panels.push_back(half);
          }
          cv::Mat out;
          cv::hconcat(panels, out);
          char name[64];
          if (manySeeds)
            std::snprintf(name, sizeof name, "s%llu_view_%03d.png",
                          static_cast<unsigned long long>(seed), vi);
          else
            std::snprintf(name, sizeof name, "view_%03d.png", vi);
          cv::imwrite((std::filesystem::path(o.outDir) / name).string(), out);
        }
      }
    }

  EvalReport rep;
  const double nViews = static_cast<double>(o.views) * static_cast<double>(seeds.size());
  rep.views = static_cast<int>(nViews);
  rep.seeds = seeds;
  rep.outDir = o.outDir;
  rep.renderMsPerView = renderMs / nViews;
  rep.thesisMsPerView = runs[0].ms / nViews;
  rep.fioreMsPerView = runs[1].ms / nViews;
  rep.thesisCpuMsPerView = runs[0].cpuMs / nViews;
  rep.fioreCpuMsPerView = runs[1].cpuMs / nViews;
  auto subset = [&](const std::vector<ViewCase>& all, auto pred) {
    std::vector<ViewCase> out;
    for (const ViewCase& v : all)
      if (pred(v)) out.push_back(v);
    return out;
  };
  const std::pair<const char*, std::function<bool(const ViewCase&)>> groups[] = {
      {"all", [](const ViewCase&) { return true; }},
      {"nominal (flash)", [](const ViewCase& v) { return v.lighting == "flash"; }},
      {"harsh (ambient, dim)", [](const ViewCase& v) { return v.lighting != "flash"; }},
      {"close 0.2-0.6 m", [](const ViewCase& v) { return v.close; }},
      {"far 0.6-1.2 m", [](const ViewCase& v) { return !v.close; }},
  };
  for (const auto& [name, pred] : groups) {
    GroupMetrics g;
    g.group = name;
    g.thesis = score(subset(runs[0].cases, pred), o.scoring);
    g.fiore = score(subset(runs[1].cases, pred), o.scoring);
    rep.groups.push_back(g);
  }
  return rep;
}

std::string reportTable(const EvalReport& r) {
  std::string s;
  char line[512];
  std::snprintf(line, sizeof line,
                "perception eval: %d views (render %.0f ms/view; pipeline thesis %.0f ms/view, "
                "fiore %.0f ms/view; CPU thesis %.0f, fiore %.1f ms/view), overlays in %s\n",
                r.views, r.renderMsPerView, r.thesisMsPerView, r.fioreMsPerView,
                r.thesisCpuMsPerView, r.fioreCpuMsPerView, r.outDir.c_str());
  s += line;
  s += "seeds: " + seedSplitLabel(r.seeds) +
       " - the pipeline is tuned on seeds 1-5; the goals are judged on the held-out 101-105\n";
  std::snprintf(line, sizeof line,
                "%-21s %-6s %5s %4s %4s %4s %-9s %5s %5s %5s %-8s %5s %-11s %-11s %-7s %-11s\n",
                "group", "config", "views", "TP", "FP", "FN", "FP n/u/d", "prec", "rec", "F1",
                "located", "ripe", "centre mm", "cut mm", "cut", "axis deg");
  s += line;
  std::snprintf(line, sizeof line,
                "%-21s %-6s %5s %4s %4s %4s %-9s %5s %5s %5s %-8s %5s %-11s %-11s %-7s %-11s\n", "",
                "", "", "", "", "", "", "", "", "", "% / F1", "acc", "med / p95", "med / p95",
                "found", "med / p95");
  s += line;
  auto row = [&](const std::string& g, const char* cfg, const Metrics& m, bool hasCut) {
    char c0[32], c1[32], c2[32], c3[32], c4[32], c5[32];
    std::snprintf(c0, sizeof c0, "%d/%d/%d", m.fpNotRipe, m.fpNoFlower, m.fpDuplicate);
    std::snprintf(c5, sizeof c5, "%.0f/%.3f", 100.0 * m.locatedRate, m.f1LocatedOnly);
    if (m.centerErrMm.count)
      std::snprintf(c1, sizeof c1, "%.1f / %.1f", m.centerErrMm.median, m.centerErrMm.p95);
    else
      std::snprintf(c1, sizeof c1, "-");
    if (hasCut && m.cutErrMm.count) {
      std::snprintf(c2, sizeof c2, "%.1f / %.1f", m.cutErrMm.median, m.cutErrMm.p95);
      std::snprintf(c4, sizeof c4, "%.1f / %.1f", m.axisErrDeg.median, m.axisErrDeg.p95);
    } else {
      std::snprintf(c2, sizeof c2, "%s", hasCut ? "-" : "n/a");
      std::snprintf(c4, sizeof c4, "%s", hasCut ? "-" : "n/a");
    }
    std::snprintf(c3, sizeof c3, "%d/%d", m.cutFound, m.cutTargets);
    std::snprintf(
        line, sizeof line,
        "%-21s %-6s %5d %4d %4d %4d %-9s %5.3f %5.3f %5.3f %-8s %5.3f %-11s %-11s %-7s %-11s\n",
        g.c_str(), cfg, m.views, m.tp, m.fp, m.fn, c0, m.precision, m.recall, m.f1, c5,
        m.ripenessAccuracy, c1, c2, hasCut ? c3 : "n/a", c4);
    s += line;
  };
  for (const GroupMetrics& g : r.groups) {
    if (g.thesis.views) row(g.group, "thesis", g.thesis, false);
    if (g.fiore.views) row(g.group, "fiore", g.fiore, true);
  }
  for (const GroupMetrics& g : r.groups)
    if (g.group == "all" && g.fiore.centerOriginErrMm.count) {
      std::snprintf(line, sizeof line,
                    "centre mm: against the centroid of the bloom's visible surface (noise-free "
                    "render); against the flower link origin (inside the cup) fiore %.1f / %.1f\n",
                    g.fiore.centerOriginErrMm.median, g.fiore.centerOriginErrMm.p95);
      s += line;
      if (g.fiore.centreCorrectedErrMm.count) {
        std::snprintf(line, sizeof line,
                      "centre corrected toward the bloom's centre (flowerCentre: peduncle base + "
                      "axis, else the viewing ray) vs the link origin: fiore %.1f / %.1f (n %d; "
                      "from the peduncle %.1f / %.1f, n %d)\n",
                      g.fiore.centreCorrectedErrMm.median, g.fiore.centreCorrectedErrMm.p95,
                      g.fiore.centreCorrectedErrMm.count, g.fiore.centrePeduncleErrMm.median,
                      g.fiore.centrePeduncleErrMm.p95, g.fiore.centrePeduncleErrMm.count);
        s += line;
      }
    }
  for (const GroupMetrics& g : r.groups)
    if (g.group == "all" && g.fiore.views) {
      const Metrics& m = g.fiore;
      std::snprintf(line, sizeof line,
                    "fiore positives without a 3-D location: %d of %d (%d TP, %d FP); counting "
                    "located positives only: TP %d FP %d FN %d, F1 %.3f\n",
                    m.positives - m.positivesLocated, m.positives, m.tpUnlocated, m.fpUnlocated,
                    m.tpLocatedOnly, m.fpLocatedOnly, m.fnLocatedOnly, m.f1LocatedOnly);
      s += line;
    }
  s += "FP n/u/d: matched a non-ripe flower / no flower / a flower already matched. Positives: "
       "detections judged ripe (close) / not small (far), located in 3-D or not (located: % of "
       "the positives with a location / F1 counting located positives only). Thesis cut point "
       "n/a: the thesis painted its stems.\n";
  return s;
}

}  // namespace fiore::apps::eval
