# worlds: greenhouse spec format, generator (URDF + ground truth + floor map), embedded default.
# The default world is compiled in: default_world.json is pasted into a generated .cpp, and a
# change to the JSON re-runs configure.
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/default_world.json FIORE_DEFAULT_WORLD_JSON)
configure_file(default_world.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/default_world.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/default_world.json)

add_library(fiore_worlds
  spec.cpp
  generator.cpp
  io.cpp
  summary.cpp
  reach.cpp
  map_drawing.cpp
  map_png.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/default_world.cpp
)
add_library(fiore::worlds ALIAS fiore_worlds)
target_link_libraries(fiore_worlds
  PUBLIC fiore::core
  PRIVATE nlohmann_json::nlohmann_json fiore::opencv)
