#include "apps/twin_referee.hpp"

#include <limits>
#include <map>

#include "twin/twin.hpp"
#include "worlds/world.hpp"

namespace fiore::apps {

TwinReferee::TwinReferee(const twin::Twin& twin) : twin_(twin) {}

std::vector<coordinator::RefereeFlower> TwinReferee::flowers() const {
  std::map<std::string, const worlds::FlowerTruth*> truth;
  for (const auto& f : twin_.world().data.truth.flowers)
    truth[f.id] = &f;
  std::vector<coordinator::RefereeFlower> out;
  for (const auto& s : twin_.flowers()) {
    coordinator::RefereeFlower f;
    f.id = s.id;
    const auto it = truth.find(s.id);
    if (it != truth.end()) {
      f.plantId = it->second->plantId;
      f.type = worlds::toString(it->second->type);
      f.ripe = it->second->ripe;
    }
    switch (s.status) {
      case twin::FlowerStatus::kAttached: f.status = "attached"; break;
      case twin::FlowerStatus::kFree: f.status = "free"; break;
      case twin::FlowerStatus::kHeld: f.status = "held"; break;
      case twin::FlowerStatus::kInBox: f.status = "in_box"; break;
      case twin::FlowerStatus::kTorn: f.status = "torn"; break;
    }
    // Torn off its peduncle (not severed by the blade) is torn wherever the flower is now: one
    // torn off inside the jaws is kHeld (and may be dropped into the box afterwards), but it is
    // not a clean harvest.
    if (s.torn) f.status = "torn";
    f.crushed = s.crushed;
    f.center = s.X_Map_Flower.translation();
    out.push_back(f);
  }
  return out;
}

Pose2D TwinReferee::trueBasePose() const {
  return twin_.basePose();
}

std::vector<coordinator::RefereeContact> TwinReferee::contacts() const {
  std::vector<coordinator::RefereeContact> out;
  for (const auto& c : twin_.contacts()) {
    coordinator::RefereeContact r;
    r.robotLink = c.robotLink;
    r.object = c.object;
    r.firstTime = c.firstTime;
    r.lastTime = c.lastTime;
    r.maxForce = c.maxForce;
    r.maxPenetration = c.maxPenetration;
    out.push_back(r);
  }
  return out;
}

int TwinReferee::flowersInBox() const {
  // Clean harvests only, so the count agrees with the "in_box" statuses above: a flower torn
  // off in the jaws and dropped into the box is scored torn.
  int n = 0;
  for (const auto& s : twin_.flowers())
    if (s.status == twin::FlowerStatus::kInBox && !s.torn) ++n;
  return n;
}

std::string TwinReferee::flowerNear(const Vec3& p_Map, double radius) const {
  std::string best;
  double bestD = std::numeric_limits<double>::infinity();
  for (const auto& f : twin_.world().data.truth.flowers) {
    const double d = (f.center - p_Map).norm();
    if (d <= radius && d < bestD) {
      bestD = d;
      best = f.id;
    }
  }
  return best;
}

}  // namespace fiore::apps
