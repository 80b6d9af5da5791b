# planner/moveit tests: MoveIt-format input, the Panda through the planner and the backends.
fiore_add_gtest(fiore_tests_planner_moveit
  LABELS unit
  SOURCES moveit_io_test.cpp chain_sphere_test.cpp convex_distance_test.cpp
  LIBS fiore::planner_moveit fiore::planner_arm fiore::planner_collision
  TIMEOUT 300)
