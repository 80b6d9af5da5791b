# apps: the `fiore` command line. CLI11 is included only by main.cpp (it is heavy).
add_executable(fiore
  main.cpp
  world_commands.cpp
  kin_commands.cpp
  twin_commands.cpp
)
target_link_libraries(fiore PRIVATE fiore::core fiore::robots fiore::worlds
  CLI11::CLI11 nlohmann_json::nlohmann_json)
# fiore twin ...
target_link_libraries(fiore PRIVATE fiore::twin fiore::opencv)
# fiore serve / fiore call
target_sources(fiore PRIVATE server_commands.cpp)
target_link_libraries(fiore PRIVATE fiore::server)
# fiore bench mbm
target_link_libraries(fiore PRIVATE fiore::bench_mbm_runner)
# fiore perception eval: the harness is a library (bench/perception and tests use it too)
add_library(fiore_apps_perception_eval STATIC perception_eval.cpp)
add_library(fiore::apps_perception_eval ALIAS fiore_apps_perception_eval)
target_link_libraries(fiore_apps_perception_eval
  PUBLIC fiore::core
  PRIVATE fiore::options fiore::perception fiore::twin fiore::worlds fiore::robots fiore::opencv)
target_sources(fiore PRIVATE perception_commands.cpp)
target_link_libraries(fiore PRIVATE fiore::apps_perception_eval)
# fiore run: the picking mission (coordinator) on a backend (apps/backends.cpp)
target_sources(fiore PRIVATE run_commands.cpp backends.cpp twin_referee.cpp)
# mission.* of `fiore serve` (server/mission_control.hpp) on the same machinery
target_sources(fiore PRIVATE mission_service.cpp)
target_link_libraries(fiore PRIVATE fiore::coordinator_mission fiore::coordinator_journal)
# fiore twin ros-emulate (hardware/ros_emulator, built only when the ROS 1 packages are present)
target_sources(fiore PRIVATE ros_commands.cpp)
if(FIORE_HAVE_ROS)
  target_link_libraries(fiore PRIVATE fiore::hardware_ros_emulator)
endif()
