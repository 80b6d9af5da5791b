# bench/planner: collision backends (fiore_bench_collision) and arm planning (fiore_bench_arm)
# against FCL / Bullet / OMPL + FCL as MoveIt configures them.
add_executable(fiore_bench_collision bench_collision.cpp)
target_link_libraries(fiore_bench_collision
  PRIVATE fiore::options fiore::planner_collision fiore::robots fiore::worlds)

find_package(ompl REQUIRED)
add_executable(fiore_bench_arm bench_arm.cpp)
target_link_libraries(fiore_bench_arm
  PRIVATE fiore::options fiore::planner_arm fiore::planner_collision fiore::robots fiore::worlds
          ${OMPL_LIBRARIES})
target_include_directories(fiore_bench_arm SYSTEM PRIVATE ${OMPL_INCLUDE_DIRS})
