# planner/base: Voronoi-roadmap base planner (thesis 3.3.1), trapezoidal time law (3.3.2, 4.4.1),
# backstepping tracking through the Mecanum kinematics (3.3.3), lateral approach (3.4).
add_library(fiore_planner_base
  base_types.cpp
  clearance_grid.cpp
  voronoi_roadmap.cpp
  roadmap_png.cpp
  stops.cpp
  time_law.cpp
  tracking.cpp
)
add_library(fiore::planner_base ALIAS fiore_planner_base)
target_link_libraries(fiore_planner_base
  PUBLIC fiore::core fiore::robots fiore::worlds fiore::planner_common
  PRIVATE fiore::options fiore::opencv)
