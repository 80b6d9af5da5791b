# server: JSON-RPC 2.0 (newline-delimited) over a Unix socket or loopback TCP, exposing the
# planner, kinematics, perception and world services (docs/PROTOCOL.md). asio and nlohmann_json
# stay inside the .cpp files and server/detail/ (never in server.hpp / service.hpp).

# Standalone asio ships no CMake config.
if(NOT TARGET fiore_asio)
  find_path(FIORE_ASIO_INCLUDE asio.hpp REQUIRED)
  add_library(fiore_asio INTERFACE)
  target_include_directories(fiore_asio SYSTEM INTERFACE ${FIORE_ASIO_INCLUDE})
  target_compile_definitions(fiore_asio INTERFACE ASIO_STANDALONE ASIO_NO_DEPRECATED)
  target_link_libraries(fiore_asio INTERFACE Threads::Threads)
endif()

# The protocol layer (framing, JSON-RPC envelope, parameter decoding) depends only on core and
# nlohmann_json, so the libFuzzer target (tests/server/fuzz) can compile it with clang alone.
add_library(fiore_server_protocol
  framing.cpp
  jsonrpc.cpp
  params.cpp
  base64.cpp
)
add_library(fiore::server_protocol ALIAS fiore_server_protocol)
target_link_libraries(fiore_server_protocol
  PUBLIC fiore::core nlohmann_json::nlohmann_json
  PRIVATE fiore::options)

add_library(fiore_server
  service.cpp
  server.cpp
)
add_library(fiore::server ALIAS fiore_server)
target_link_libraries(fiore_server
  PUBLIC fiore::core
  PRIVATE fiore::options fiore::server_protocol fiore_asio nlohmann_json::nlohmann_json
          fiore::planner_arm fiore::planner_collision fiore::planner_base fiore::perception
          fiore::robots fiore::worlds fiore::opencv)
