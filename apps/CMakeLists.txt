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
