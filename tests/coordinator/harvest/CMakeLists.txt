# coordinator/harvest tests: the pure geometry (unit) and the skill on the twin (scenario).
fiore_add_gtest(fiore_tests_coordinator_harvest LABELS unit
  SOURCES harvest_geometry_test.cpp
  LIBS fiore::coordinator_harvest fiore::planner_arm fiore::robots)
fiore_add_gtest(fiore_tests_coordinator_harvest_scenario LABELS scenario
  SOURCES harvest_scenario_test.cpp
  LIBS fiore::coordinator_harvest fiore::twin fiore::planner_base fiore::planner_arm
       fiore::worlds fiore::opencv
  TIMEOUT 300)
