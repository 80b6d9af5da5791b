# coordinator/harvest: survey a plant and harvest its ripe flowers into the box (issue #7).
# Robot through core/robot_interface.hpp only; targets from perception; arm motions from the
# planner. Never links the twin.
add_library(fiore_coordinator_harvest
  harvest_geometry.cpp
  harvester.cpp
)
add_library(fiore::coordinator_harvest ALIAS fiore_coordinator_harvest)
target_link_libraries(fiore_coordinator_harvest
  PUBLIC fiore::core fiore::robots fiore::worlds
  PRIVATE fiore::options fiore::planner_arm fiore::planner_collision fiore::perception
          fiore::opencv)
