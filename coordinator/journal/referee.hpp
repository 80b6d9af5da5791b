#pragma once
// The referee: what the world really did, for scoring only. The coordinator never consults it
// for a decision (no ground truth steers the mission); it asks at the end of each flower
// attempt and at the end of the mission so the journal and the report can compare what the
// robot believed with what happened. `apps` implements it on the twin; on live hardware there
// is none (nullptr) and the report says "not judged".

#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/robot_interface.hpp"

namespace fiore::coordinator {

// One flower of the world as the referee sees it now.
struct RefereeFlower {
  std::string id;       // ground-truth id, e.g. "b0_p03_f1"
  std::string plantId;  // e.g. "b0_p03"
  std::string type;     // "male_open", "male_closed", "female"
  bool ripe = false;    // the only kind that should be picked
  // "attached", "free" (cut, on the floor or falling), "held" (in the jaws), "in_box", "torn"
  std::string status;
  // Crushed by the robot after it fell (plant damage; the status still says where it is).
  bool crushed = false;
  Vec3 center = Vec3::Zero();  // map, now
};

// Contact of a robot link with a plant part or the greenhouse, merged over time per pair.
struct RefereeContact {
  std::string robotLink;
  std::string object;  // e.g. "b0_p03_leaves", "b0_p03_stem", "b0_p03_f1", "greenhouse/tub_b0"
  double firstTime = 0, lastTime = 0;  // robot clock, s
  double maxForce = 0;                 // N
  double maxPenetration = 0;           // m
};

class Referee {
 public:
  virtual ~Referee() = default;
  virtual std::vector<RefereeFlower> flowers() const = 0;
  // The true base pose in map (for the localization error in the report).
  virtual Pose2D trueBasePose() const = 0;
  virtual std::vector<RefereeContact> contacts() const = 0;
  virtual int flowersInBox() const = 0;
  // The ground-truth flower nearest to a map point within `radius` ("" when none): matches what
  // the robot believed it picked to what it actually picked.
  virtual std::string flowerNear(const Vec3& p_Map, double radius) const = 0;
};

}  // namespace fiore::coordinator
