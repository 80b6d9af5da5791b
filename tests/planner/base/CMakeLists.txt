# tests for planner/base: roadmap, retraction, A*, stop points, lateral approach, time law,
# tracking.
fiore_add_gtest(fiore_tests_planner_base LABELS unit
  SOURCES
    test_roadmap.cpp
    test_stops.cpp
    test_time_law.cpp
  LIBS fiore::planner_base fiore::opencv)
target_compile_definitions(fiore_tests_planner_base PRIVATE
  FIORE_TEST_OUTPUT_DIR="${CMAKE_BINARY_DIR}")
