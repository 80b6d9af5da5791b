#pragma once
// The pure parts of the harvest skill (no robot, no images): unit-tested on their own.
//  - trajectory conversion planner -> core (the robot interface's message),
//  - camera viewpoints looking at a plant (optical frame: z forward, x right, y down),
//  - the grasp frame from a perceived cut point and peduncle axis,
//  - the IK branch choice (pre-grasp on the grasp's branch),
//  - matching of detections across views (one candidate per flower).

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/robot_interface.hpp"

namespace fiore::planner {
struct JointTrajectory;
}

namespace fiore::coordinator {

// planner::JointTrajectory -> fiore::JointTrajectory (same joints, points and times). Throws
// fiore::Error(kInvalidArgument) for an empty trajectory, rows of the wrong width or times that
// do not increase (a point with the same time as its predecessor is dropped when its positions
// are equal, as the planner emits at segment joins).
JointTrajectory toCoreTrajectory(const planner::JointTrajectory& trajectory);

// Optical frame at `eye` looking at `target`: z = (target - eye) / |.|, x = z x up (image
// right), y = z x x (image down). Throws kInvalidArgument when eye == target or the view is
// vertical (no image "up").
Pose lookAtOptical(const Vec3& eye, const Vec3& target, const Vec3& up = Vec3::UnitZ());

struct ViewpointSpec {
  double distance = 0.55;      // m, horizontal, camera to the stem axis
  double height = 0.80;        // m above the floor, camera
  double targetHeight = 0.80;  // m, the point of the stem looked at
  double spreadDeg = 20.0;     // azimuth step between views about the stem, deg
  double heightStep = 0.20;    // m between alternating views
};
// n camera poses (map) looking at the plant stem at p_Map_Stem (x, y of the stem; z ignored)
// from the side of the base that faces it: the aisle normal is -side * base_y (from the stem
// toward the base). Views alternate in azimuth (0, +s, -s, +2s, ...) and height (h, h + step,
// h - step, ...). Throws kInvalidArgument for n < 1 or side not +-1.
std::vector<Pose> plantViewpoints(const Pose2D& X_Map_Base, const Vec3& p_Map_Stem, int side, int n,
                                  const ViewpointSpec& spec = {});

// Tool0 frame for the cut: tool y = -axis (blade side, at tool y = +0.02, toward the stem), tool
// z (approach) perpendicular to the axis and as close as possible to `approachHint` (e.g. the
// viewing direction); origin at p_Map_Cut. `rollDeg` turns the approach about the axis from
// that preferred direction (for alternatives). Throws kInvalidArgument for a zero axis or a
// hint parallel to it.
Pose graspFrame(const Vec3& p_Map_Cut, const Vec3& axis, const Vec3& approachHint,
                double rollDeg = 0.0);

// Among IK solutions of the grasp and of the pre-grasp, the pair on one branch: the pre-grasp
// solution nearest (L2 in joint space) to any grasp solution, considering only pre-grasp
// solutions with `usable[i]` (e.g. collision-free). Returns {preIndex, graspIndex} or {-1, -1}.
struct BranchChoice {
  int pre = -1, grasp = -1;
  double distance = 0;
};
BranchChoice chooseBranch(const std::vector<Eigen::VectorXd>& preSolutions,
                          const std::vector<bool>& usable,
                          const std::vector<Eigen::VectorXd>& graspSolutions);

// One flower seen in several views.
struct Observation {
  Vec3 p_Map = Vec3::Zero();
  bool ripe = false;
  double confidence = 0;
  int view = 0;
};
struct FlowerCandidate {
  Vec3 p_Map = Vec3::Zero();  // mean of the members
  std::vector<int> members;   // indices into the observations
  int views = 0;              // distinct views it was seen in
  int ripeVotes = 0;          // members believed ripe
  double confidence = 0;      // best member's
};
// Greedy clustering: observations closer than `radius` to a candidate's running mean join it
// (at most one member per view; the nearest). Candidates ordered by first appearance.
std::vector<FlowerCandidate> matchAcrossViews(const std::vector<Observation>& observations,
                                              double radius);

// One configuration per stage of a chain of moves (e.g. the survey's views, each with its camera
// rolls and IK branches): the choice minimising cost(start, c_0) + sum cost(c_i, c_i+1) (+
// cost(c_last, *end) when `end` is given), by dynamic programming over the stages (exact: the
// cost of a chain is the sum of its links). Returns the chosen index per stage; empty when
// there are no stages or a stage has no candidate.
using MoveCost = std::function<double(const Eigen::VectorXd&, const Eigen::VectorXd&)>;
std::vector<int> cheapestChain(const Eigen::VectorXd& start,
                               const std::vector<std::vector<Eigen::VectorXd>>& stages,
                               const std::optional<Eigen::VectorXd>& end, const MoveCost& cost);

}  // namespace fiore::coordinator
