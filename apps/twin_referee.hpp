#pragma once
// The referee of a mission on the twin: what the twin really did, for scoring only (the
// coordinator never decides on it). coordinator/journal/referee.hpp is the interface.
#include <string>
#include <vector>

#include "coordinator/journal/referee.hpp"

namespace fiore::twin {
class Twin;
}

namespace fiore::apps {

class TwinReferee final : public coordinator::Referee {
 public:
  explicit TwinReferee(const twin::Twin& twin);
  // A flower torn off its peduncle (FlowerState::torn) reads "torn" wherever it is, also held
  // in the jaws or in the box: only a blade cut is a harvest. A crushed flower
  // (FlowerState::crushed) keeps its status and reads crushed = true.
  std::vector<coordinator::RefereeFlower> flowers() const override;
  Pose2D trueBasePose() const override;
  std::vector<coordinator::RefereeContact> contacts() const override;
  // Flowers in the box that the blade cut (torn ones in the box are not counted).
  int flowersInBox() const override;
  // Nearest flower by its ground-truth centre (where it grew), so a flower already cut and
  // carried away is still matched to the place the robot believed it picked it from.
  std::string flowerNear(const Vec3& p_Map, double radius) const override;

 private:
  const twin::Twin& twin_;
};

}  // namespace fiore::apps
