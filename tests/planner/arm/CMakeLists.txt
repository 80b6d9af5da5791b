# planner/arm tests.
fiore_add_gtest(fiore_tests_planner_arm
  LABELS unit
  SOURCES arm_planner_test.cpp blended_timing_test.cpp cartesian_approach_test.cpp
    trapezoid_test.cpp
  LIBS fiore::planner_arm fiore::planner_collision fiore::robots fiore::worlds
  TIMEOUT 300)
