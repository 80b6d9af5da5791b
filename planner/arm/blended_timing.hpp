#pragma once
// Time parametrization of a joint path that does not stop at its waypoints: linear segments
// with parabolic blends (LSPB through via points, the textbook scheme of Craig's chapter 7 and
// the idea behind MoveIt's parabolic parametrizations), synchronized across joints.
//
// Waypoints q_0..q_N get nominal times t_0 < ... < t_N (T_k = t_k - t_{k-1}). Between them the
// joints move on lines L_k(t) = q_{k-1} + v_k (t - t_{k-1}), v_k = (q_k - q_{k-1}) / T_k, and
// v_0 = v_{N+1} = 0 (at rest before the start and after the end). Around each t_k a blend of
// duration tb_k = max_j |v_{k+1,j} - v_{k,j}| / a_j switches from L_k to L_{k+1} at constant
// acceleration (v_{k+1} - v_k) / tb_k: it starts on L_k at t_k - tb_k / 2 and ends on L_{k+1}
// at t_k + tb_k / 2, passing q_k + (v_{k+1} - v_k) tb_k / 8 at t_k (the only deviation from
// the waypoint polyline). The trajectory starts at rest on q_0 at t_0 - tb_0 / 2 and ends at
// rest on q_N at t_N + tb_N / 2. Every T_k starts at the velocity bound
// max_j |q_kj - q_{k-1,j}| / v_j and is stretched until the blends fit their segments,
// T_k >= (tb_{k-1} + tb_k) / 2; so |qd_j| <= v_j and |qdd_j| <= a_j hold everywhere. A single
// segment gives exactly the rest-to-rest trapezoid (or triangle) of planner/common/trapezoid.
//
// Because a blend leaves the polyline the planner validated, the checked variant samples every
// blend at a stated joint resolution and turns the waypoints whose blend is not free into full
// stops (deviation zero there), until the whole trajectory is free.

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "planner/arm/arm_planner.hpp"

namespace fiore::planner {

struct BlendedTimingLimits {
  Eigen::VectorXd maxVelocity, maxAcceleration;  // per joint, > 0
  double velocityScaling = 1.0, accelerationScaling = 1.0;
  double period = 0.01;  // s between samples (plus the last point)
};

// stopAt (optional, one flag per waypoint): the trajectory comes to rest at these waypoints.
// Repeated consecutive waypoints are merged. Throws fiore::Error on mismatched sizes or
// non-positive limits.
JointTrajectory blendedParametrize(const std::vector<Eigen::VectorXd>& path,
                                   const std::vector<std::string>& names,
                                   const BlendedTimingLimits& limits,
                                   const std::vector<bool>* stopAt = nullptr);

// As above; every blend is sampled so that consecutive states differ by at most `resolution`
// (rad, max over joints) and handed to `isFree`. Waypoints whose blend touches a non-free state
// become stops; *stops (optional) receives how many did.
JointTrajectory blendedParametrizeChecked(const std::vector<Eigen::VectorXd>& path,
                                          const std::vector<std::string>& names,
                                          const BlendedTimingLimits& limits,
                                          const std::function<bool(const Eigen::VectorXd&)>& isFree,
                                          double resolution, int* stops = nullptr);

}  // namespace fiore::planner
