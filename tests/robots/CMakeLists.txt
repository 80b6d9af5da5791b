# tests for robots/ (owned by the robots work)
fiore_add_gtest(fiore_tests_robots LABELS unit
  SOURCES
    test_arm_kinematics.cpp
    test_euler_mecanum.cpp
    test_robot_description.cpp
    test_collision_sanity.cpp
  LIBS fiore::robots)
