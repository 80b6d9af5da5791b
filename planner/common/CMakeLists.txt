# planner/common: pieces shared by the base and arm planners (the 1-D trapezoidal time law).
add_library(fiore_planner_common
  trapezoid.cpp
)
add_library(fiore::planner_common ALIAS fiore_planner_common)
target_link_libraries(fiore_planner_common
  PUBLIC fiore::core
  PRIVATE fiore::options)
