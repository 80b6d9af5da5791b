# planner: collision scene + backends, OMPL arm planner, Cartesian approach (collision/, arm/),
# Voronoi-roadmap base planner, time laws and tracking (base/). Never includes twin/.
add_subdirectory(common)
add_subdirectory(collision)
add_subdirectory(arm)
add_subdirectory(base)
add_subdirectory(moveit)
