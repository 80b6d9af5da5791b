# planner/collision tests; the 100k-state conservativeness check is a scenario (minutes).
fiore_add_gtest(fiore_tests_planner_collision
  LABELS unit
  SOURCES collision_test.cpp
  LIBS fiore::planner_collision fiore::robots fiore::worlds)
fiore_add_gtest(fiore_tests_planner_collision_scenario
  LABELS scenario
  SOURCES conservative_scenario_test.cpp
  LIBS fiore::planner_collision fiore::robots fiore::worlds
  TIMEOUT 900)
