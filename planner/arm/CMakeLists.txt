# planner/arm: OMPL joint-space planner (MoveIt-style request/response), time laws.
find_package(ompl REQUIRED)

add_library(fiore_planner_arm
  arm_planner.cpp
  blended_timing.cpp
  cartesian_approach.cpp
)
add_library(fiore::planner_arm ALIAS fiore_planner_arm)
target_link_libraries(fiore_planner_arm
  PUBLIC fiore::planner_collision fiore::planner_common fiore::robots
  PRIVATE fiore::options ${OMPL_LIBRARIES})
target_include_directories(fiore_planner_arm SYSTEM PRIVATE ${OMPL_INCLUDE_DIRS})
