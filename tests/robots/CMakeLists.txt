# tests for robots/ (owned by the robots work)
fiore_add_gtest(fiore_tests_robots LABELS unit
  SOURCES
    test_arm_kinematics.cpp
    test_euler_mecanum.cpp
    test_robot_description.cpp
    test_collision_sanity.cpp
  LIBS fiore::robots)

# fiore_mm.urdf is generated: the committed file must be what the generator writes.
add_test(NAME robots.urdf_matches_generator
  COMMAND bash -c "python3 '${CMAKE_SOURCE_DIR}/robots/tools/gen_fiore_mm_urdf.py' '${CMAKE_CURRENT_BINARY_DIR}/fiore_mm.generated.urdf' >/dev/null && cmp '${CMAKE_CURRENT_BINARY_DIR}/fiore_mm.generated.urdf' '${CMAKE_SOURCE_DIR}/robots/fiore_mm.urdf'")
set_tests_properties(robots.urdf_matches_generator PROPERTIES LABELS "unit;robots")
