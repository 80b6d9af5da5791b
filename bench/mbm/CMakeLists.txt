# bench/mbm: MotionBenchMaker (Panda) through the MoveIt input; the runner library is shared
# with `fiore bench mbm` (apps/main.cpp), and so is the option registration (mbm_cli.cpp).
find_package(ompl REQUIRED)

add_library(fiore_bench_mbm_runner mbm_runner.cpp mbm_cli.cpp)
add_library(fiore::bench_mbm_runner ALIAS fiore_bench_mbm_runner)
target_link_libraries(fiore_bench_mbm_runner
  PUBLIC fiore::core
  PRIVATE fiore::options fiore::planner_moveit fiore::planner_arm fiore::planner_collision
          ${OMPL_LIBRARIES} CLI11::CLI11)
target_include_directories(fiore_bench_mbm_runner SYSTEM PRIVATE ${OMPL_INCLUDE_DIRS})

add_executable(fiore_bench_mbm main.cpp)
target_link_libraries(fiore_bench_mbm PRIVATE fiore::options fiore::bench_mbm_runner CLI11::CLI11)
