# hardware/ tests: message glue and configuration (unit), and the ROS 1 backend against the
# twin-backed emulator over real ROS (label scenario-ros: each test starts its own rosmaster on a free
# loopback port and its own emulator process). Built only with the ROS 1 packages.
if(NOT FIORE_HAVE_ROS)
  return()
endif()
fiore_add_gtest(fiore_tests_hardware LABELS unit
  SOURCES msgs_test.cpp config_test.cpp
  LIBS fiore::hardware_ros)
# One label "scenario-ros": `ctest -L scenario` and `ctest -L ros` both select it (labels are
# regexes). fiore_add_gtest loses the TIMEOUT (and labels) after a second label: two labels
# reach set_tests_properties as "LABELS scenario ros TIMEOUT 120".
fiore_add_gtest(fiore_tests_hardware_ros LABELS scenario-ros
  SOURCES ros_backend_test.cpp
  LIBS fiore::hardware_ros fiore::hardware_ros_emulator TIMEOUT 120)
# ROS 1 message headers need C++17 (hardware/CMakeLists.txt).
set_target_properties(fiore_tests_hardware fiore_tests_hardware_ros PROPERTIES CXX_STANDARD 17)
target_compile_definitions(fiore_tests_hardware_ros PRIVATE FIORE_BIN="$<TARGET_FILE:fiore>")
add_dependencies(fiore_tests_hardware_ros fiore)
# The whole mission over ROS (rosmaster + emulator in sim time + `fiore run --backend ros`) against
# the twin backend, and the emulator killed mid-mission and restarted: minutes, label scenario too.
fiore_add_gtest(fiore_tests_hardware_mission LABELS scenario-ros scenario
  SOURCES ros_mission_test.cpp
  LIBS fiore::hardware_ros_emulator fiore::coordinator_journal fiore::worlds
       nlohmann_json::nlohmann_json
  TIMEOUT 420)
target_compile_definitions(fiore_tests_hardware_mission PRIVATE FIORE_BIN="$<TARGET_FILE:fiore>"
  FIORE_MISSION_WORLD_SPEC="${PROJECT_SOURCE_DIR}/tests/coordinator/mission/data/small_world.json")
add_dependencies(fiore_tests_hardware_mission fiore)
