#pragma once
// Evaluation of the perception pipeline against the twin's ground truth. It needs the twin, so
// it lives in apps/ (perception/ never includes twin/). Two halves:
//  - scoring: a pure function of per-view detections already matched to ground-truth flowers
//    (tested without rendering),
//  - the harness: generates worlds, renders randomized views with the robot's camera model,
//    runs the thesis and fiore configurations, matches detections through the instance ids
//    and scores them.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/geometry.hpp"

namespace fiore::apps::eval {

// ------------------------------------------------------------------ scoring (pure)

// A ground-truth flower seen in one view (map frame).
struct TruthFlower {
  std::string id;
  bool ripe = false;  // male_open: the only kind to pick
  int visiblePx = 0;  // colour pixels of the bloom in the view (instance ids)
  Vec3 center = Vec3::Zero();
  Vec3 cut = Vec3::Zero();
  Vec3 axis = Vec3::UnitZ();  // unit, stem toward flower
  double distance = 0;        // m, camera to the bloom centre
  // Centroid of the bloom's visible surface (3-D mean of its pixels in a noise-free depth
  // render of the colour view): what a camera can measure. When set, the centre error is
  // taken against it; `center` (the flower link origin, inside the cup 3.5 cm in front of the
  // base) is then scored separately as centreOriginErrMm.
  std::optional<Vec3> visibleCenter;
};

// One detection of one configuration in one view, already matched (map frame).
struct ScoredDetection {
  std::string matchedId;  // ground-truth flower whose bloom holds most of the mask; "" none
  bool positive = false;  // reported as a pick candidate (close view: ripe; far view: a flower)
  bool ripe = false;      // the pipeline's ripeness verdict (close views)
  std::optional<Vec3> center;
  std::optional<Vec3> cut;   // close views, when the peduncle was found
  std::optional<Vec3> axis;  // idem
  // Estimate of the bloom's centre (flower link origin): perception::flowerCentre().
  std::optional<Vec3> centreCorrected;
  bool centreFromPeduncle = false;  // centreCorrected came from the peduncle (else the ray)
  // The detection got a 3-D location (usable depth). A positive without one is still counted
  // by its image match (the coordinator sees it and fails to localize it); the located rate
  // and the F1 of located positives only are reported beside.
  bool located = true;
};

struct ViewCase {
  bool close = false;    // 0.2-0.6 m
  std::string lighting;  // "flash", "ambient", "dim"
  std::vector<TruthFlower> truth;
  std::vector<ScoredDetection> detections;
};

struct ScoreParams {
  int minVisiblePx = 300;  // smaller ground-truth blooms are "don't care" (neither FN nor TP)
  double cutMinDistance = 0.2, cutMaxDistance = 0.6;  // m: blooms whose cut point is scored
  double maxDistance = 1.5;  // m: farther blooms (other rows) are "don't care" entirely
};

struct Stats {
  int count = 0;
  double median = 0, p95 = 0, mean = 0;
};
Stats statsOf(std::vector<double> values);  // nearest-rank p95; all zero when empty

struct Metrics {
  int views = 0;
  int tp = 0, fp = 0, fn = 0;
  int fpNotRipe = 0, fpNoFlower = 0, fpDuplicate = 0;  // the FPs by cause
  double precision = 0, recall = 0, f1 = 0;  // precision / recall 1 when their base is empty
  // Positive detections (in range, not ignored) and how many of them were located in 3-D;
  // TPs / FPs without a location.
  int positives = 0, positivesLocated = 0, tpUnlocated = 0, fpUnlocated = 0;
  double locatedRate = 1;  // positivesLocated / positives (1 when there are none)
  // The same counts when positives without a location are dropped (the session-5 rule): a
  // flower found only by an unlocated detection becomes an FN there.
  int tpLocatedOnly = 0, fpLocatedOnly = 0, fnLocatedOnly = 0;
  double f1LocatedOnly = 0;
  int ripenessCorrect = 0, ripenessTotal = 0;
  double ripenessAccuracy = 0;
  Stats centerErrMm;           // vs the visible-surface centroid (else the link origin)
  Stats centerOriginErrMm;     // vs the flower link origin (a definition gap, see TruthFlower)
  Stats centreCorrectedErrMm;  // the corrected centre estimate vs the flower link origin
  Stats centrePeduncleErrMm;   // the part of it taken from a found peduncle
  int cutTargets = 0;          // close-view true positives at 0.2-0.6 m: peduncles to find
  int cutFound = 0;
  Stats cutErrMm, axisErrDeg;
};

// Counting rules. Ground-truth positives: ripe flowers with visiblePx >= minVisiblePx within
// maxDistance of the camera.
// A positive detection matched to such a flower is a TP the first time, an FP when the flower
// was already matched (a duplicate); matched to a non-ripe flower or to nothing: an FP; matched
// to a ripe flower below minVisiblePx: ignored; matched to any flower beyond maxDistance from
// the camera: ignored (out of working range). Unmatched ground-truth positives: FN. Positives
// count whether located or not; the *LocatedOnly figures repeat the count with the unlocated
// positives dropped.
// Ripeness: every close-view detection matched to a flower (positive or not), verdict vs truth.
// Centre error: TPs with a centre, against visibleCenter when the truth has one (else center);
// centreOriginErrMm always against center, centreCorrectedErrMm (TPs with a centreCorrected)
// against center too. Cut targets: close-view TPs whose bloom is within
// [cutMinDistance, cutMaxDistance] of the camera; cut and axis errors over those found.
// Throws fiore::Error(kInvalidArgument) for a detection matched to an id the view lacks.
Metrics score(const std::vector<ViewCase>& views, const ScoreParams& params = {});

// ------------------------------------------------------------------ harness (renders)

struct EvalOptions {
  int views = 24;
  std::uint64_t seed = 1;
  // Several seeds pool their views (views per seed); empty: {seed}. The goals are judged on
  // seeds never tuned on: kTuningSeeds were used to develop the pipeline, kHeldOutSeeds not.
  std::vector<std::uint64_t> seeds;
  std::string outDir = "out/perception_eval";
  bool thesis = true, fiore = true;
  bool overlays = true;
  double closeMin = 0.2, closeMax = 0.6, farMax = 1.2;  // m, camera to target flower
  double closeShare = 0.5;                              // share of the views at close range
  ScoreParams scoring;
};

// The documented split (docs/BENCHMARKS.md): tune on 1-5, report on 101-105.
inline const std::vector<std::uint64_t> kTuningSeeds{1, 2, 3, 4, 5};
inline const std::vector<std::uint64_t> kHeldOutSeeds{101, 102, 103, 104, 105};
// "tune", "test" (held-out), "A-B" (a range), "a,b,c" or one number. Throws
// fiore::Error(kInvalidArgument) for anything else.
std::vector<std::uint64_t> parseSeeds(const std::string& text);
// "tuning (1-5)", "held-out (101-105)" or "other (...)": which side of the split a run is on.
std::string seedSplitLabel(const std::vector<std::uint64_t>& seeds);

struct GroupMetrics {
  std::string group;  // "all", "nominal", "harsh", "close", "far"
  Metrics thesis, fiore;
};

struct EvalReport {
  std::vector<GroupMetrics> groups;
  double thesisMsPerView = 0, fioreMsPerView = 0;        // detection + localization (+ peduncle)
  double thesisCpuMsPerView = 0, fioreCpuMsPerView = 0;  // the same, thread CPU time
  std::vector<std::uint64_t> seeds;
  double renderMsPerView = 0;
  int views = 0;
  std::string outDir;
};

// Throws fiore::Error(kInvalidArgument) for out-of-range options; rendering errors propagate.
EvalReport runEval(const EvalOptions& options);
std::string reportTable(const EvalReport& report);

}  // namespace fiore::apps::eval
