# bench/hardware: per-command round-trip of the ROS 1 backend (through a private rosmaster and
# the twin-backed emulator) against the same commands on the in-process twin.
if(NOT FIORE_HAVE_ROS)
  return()
endif()
add_executable(fiore_bench_hardware bench_hardware.cpp)
target_link_libraries(fiore_bench_hardware PRIVATE fiore::options fiore::hardware_ros
  fiore::hardware_ros_emulator fiore::twin nlohmann_json::nlohmann_json)
set_target_properties(fiore_bench_hardware PROPERTIES CXX_STANDARD 17)
target_compile_definitions(fiore_bench_hardware PRIVATE FIORE_BIN="$<TARGET_FILE:fiore>"
  FIORE_MISSION_WORLD_SPEC="${PROJECT_SOURCE_DIR}/tests/coordinator/mission/data/small_world.json")
add_dependencies(fiore_bench_hardware fiore)
