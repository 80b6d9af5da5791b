# coordinator/mission: the picking mission state machine (thesis ch. 2 flow chart, blocks
# 1-22), its visiting plan, battery logic, recovery and fault injection (issue #7).
# Robot through core/robot_interface.hpp only; never links the twin.
add_library(fiore_coordinator_mission
  faults.cpp
  mission_plan.cpp
  mission.cpp
)
add_library(fiore::coordinator_mission ALIAS fiore_coordinator_mission)
target_link_libraries(fiore_coordinator_mission
  PUBLIC fiore::core fiore::robots fiore::worlds fiore::planner_base
         fiore::coordinator_localization fiore::coordinator_journal fiore::coordinator_harvest
  PRIVATE fiore::options nlohmann_json::nlohmann_json)
