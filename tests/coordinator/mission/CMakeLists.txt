# tests/coordinator/mission: the mission's pure parts (unit) and `fiore run` end to end on a
# small generated greenhouse (scenario: clean, each fault class, low battery, kill -9 + resume).
fiore_add_gtest(fiore_tests_coordinator_mission LABELS unit
  SOURCES faults_test.cpp mission_plan_test.cpp
  LIBS fiore::coordinator_mission fiore::planner_base fiore::worlds)
fiore_add_gtest(fiore_tests_coordinator_mission_scenario LABELS scenario
  SOURCES mission_scenario_test.cpp
  LIBS fiore::coordinator_journal fiore::planner_base fiore::robots fiore::worlds
       nlohmann_json::nlohmann_json
  TIMEOUT 900)
add_dependencies(fiore_tests_coordinator_mission_scenario fiore)
target_compile_definitions(fiore_tests_coordinator_mission_scenario PRIVATE
  FIORE_BINARY="$<TARGET_FILE:fiore>")
