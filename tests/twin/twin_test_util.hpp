#pragma once
// Shared fixtures of the twin tests: the robot description and generated worlds, loaded once.
#include <unistd.h>
#include <filesystem>
#include <string>

#include "robots/robot_description.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace fiore::twin::testing {

inline const robots::RobotDescription& robotDescription() {
  static const robots::RobotDescription r = robots::loadRobotDescription();
  return r;
}

inline worlds::LoadedWorld makeWorld(const worlds::GreenhouseSpec& spec, const std::string& tag) {
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("fiore_twin_test_" + tag + "_" + std::to_string(::getpid())))
                              .string();
  worlds::writeWorld(worlds::generateWorld(spec), dir);
  return worlds::loadWorld(dir);
}

// One bed of three plants: fast to build, every code path present.
inline worlds::GreenhouseSpec smallSpec() {
  worlds::GreenhouseSpec s = worlds::defaultSpec();
  s.name = "twin_small";
  s.beds.count = 1;
  s.beds.segments = 1;
  s.beds.plantsPerBed = 3;
  s.obstacles.clear();
  s.dock.aisle = 0;
  return s;
}

inline const worlds::LoadedWorld& smallWorld() {
  static const worlds::LoadedWorld w = makeWorld(smallSpec(), "small");
  return w;
}

// The first open male flower facing aisle 0 that hangs above 0.8 m (or null): high enough to
// fall onto the platform's deck when freed over it.
inline const worlds::FlowerTruth* highOpenMaleInAisle0(const worlds::LoadedWorld& world) {
  for (const auto& f : world.data.truth.flowers)
    if (f.center.z() > 0.8 && f.aisle == 0 && f.type == worlds::FlowerType::kMaleOpen) return &f;
  return nullptr;
}

inline const worlds::LoadedWorld& defaultWorld() {
  static const worlds::LoadedWorld w = makeWorld(worlds::defaultSpec(), "default");
  return w;
}

}  // namespace fiore::twin::testing
