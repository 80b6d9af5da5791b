#pragma once
// `fiore kin ...` subcommands: arm kinematics of fiore_mm, JSON on stdout.
#include <optional>
#include <vector>

namespace fiore::apps {

struct KinFkOptions {
  std::vector<double> q;  // 6 joint angles, rad
};
int kinFk(const KinFkOptions& options);

struct KinIkOptions {
  std::vector<double> position;    // x y z of tool0 in arm_base_link, m
  std::vector<double> quaternion;  // x y z w (empty: use rpy)
  std::vector<double> rpy;         // roll pitch yaw, rad
  std::vector<double> seed;        // optional 6 values: sort nearest first
  bool ignoreLimits = false;       // report all branches, even outside joint limits
};
int kinIk(const KinIkOptions& options);

}  // namespace fiore::apps
