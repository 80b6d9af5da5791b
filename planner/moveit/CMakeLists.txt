# planner/moveit: MoveIt PlanningScene / MotionPlanRequest (YAML or JSON text) into fiore's
# collision scene and arm planner request. yaml-cpp from Debian; its headers stay in the .cpp.
find_package(yaml-cpp REQUIRED)
find_package(fcl REQUIRED)

add_library(fiore_planner_moveit
  moveit_io.cpp
  sphere_model.cpp
  tight_sphere_checker.cpp
  chain_sphere_checker.cpp
  sphere_rrt.cpp
  convex_distance.cpp
)
add_library(fiore::planner_moveit ALIAS fiore_planner_moveit)
target_link_libraries(fiore_planner_moveit
  PUBLIC fiore::planner_arm fiore::planner_collision fiore::core
  PRIVATE fiore::options yaml-cpp fcl)
get_target_property(_fiore_yaml_inc yaml-cpp INTERFACE_INCLUDE_DIRECTORIES)
target_include_directories(fiore_planner_moveit SYSTEM PRIVATE ${_fiore_yaml_inc})

include(GNUInstallDirs)
install(TARGETS fiore_planner_moveit
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES moveit_io.hpp sphere_model.hpp tight_sphere_checker.hpp chain_sphere_checker.hpp
  sphere_rrt.hpp convex_distance.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/fiore/planner/moveit)
# tight_sphere_checker.cpp only configures planner/collision's sphere checker (its hot loops
# are compiled there with -O3).
# The fast checker's sphere loops are written to vectorize (float SoA); -O3 turns them on.
set_source_files_properties(chain_sphere_checker.cpp convex_distance.cpp PROPERTIES COMPILE_OPTIONS "-O3")
