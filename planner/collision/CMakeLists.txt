# planner/collision: collision scene (shared, immutable) + per-worker workspaces; backends FCL,
# Bullet and our conservative sphere checker behind one interface (checker.hpp). FCL / Bullet
# headers stay in the .cpp files.
find_package(fcl REQUIRED)
find_package(ccd)
find_package(Bullet REQUIRED)

add_library(fiore_planner_collision
  scene.cpp
  fcl_checker.cpp
  fcl_geometry.cpp
  bullet_checker.cpp
  sphere_checker.cpp
)
add_library(fiore::planner_collision ALIAS fiore_planner_collision)
target_link_libraries(fiore_planner_collision
  PUBLIC fiore::core fiore::worlds
  PRIVATE fiore::options fcl ${BULLET_LIBRARIES})
target_include_directories(fiore_planner_collision SYSTEM PRIVATE ${BULLET_INCLUDE_DIRS})
# The sphere-vs-primitive loops are written to vectorize; -O3 turns GCC's full vectorizer on.
set_source_files_properties(sphere_checker.cpp PROPERTIES COMPILE_OPTIONS "-O3")
