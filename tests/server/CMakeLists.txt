# server tests: everything through real sockets (Unix and loopback TCP). Under ASan + UBSan:
#   cmake --preset asan && cmake --build build-asan --target fiore_tests_server fiore -j2 &&
#   ctest --test-dir build-asan -R '^server\.' --output-on-failure
find_package(Python3 COMPONENTS Interpreter)
fiore_add_gtest(fiore_tests_server
  LABELS unit server
  SOURCES server_test.cpp
  LIBS fiore::server fiore::server_protocol fiore::robots fiore::worlds fiore::opencv nlohmann_json::nlohmann_json
  TIMEOUT 120)

if(Python3_FOUND)
  # The standard-library Python client against a spawned `fiore serve`.
  add_test(NAME server.python_client
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/python_client_test.py
            $<TARGET_FILE:fiore> ${CMAKE_SOURCE_DIR}/server/clients/python)
  set_tests_properties(server.python_client PROPERTIES LABELS "unit;server" TIMEOUT 180)
endif()

# libFuzzer over framing + JSON-RPC envelope + parameter decoding, built with clang by a script
# (the main build uses g++), run for a bounded time. See tests/server/fuzz/run_fuzz.sh.
find_program(FIORE_CLANGXX clang++ PATHS /usr/bin NO_DEFAULT_PATH)
if(FIORE_CLANGXX)
  add_test(NAME server.fuzz_protocol
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run_fuzz.sh ${FIORE_CLANGXX} ${CMAKE_SOURCE_DIR}
            ${CMAKE_CURRENT_BINARY_DIR}/fuzz 20)
  # Not labelled "unit": the clang build takes about a minute on two cores. `ctest -L fuzz`.
  set_tests_properties(server.fuzz_protocol PROPERTIES LABELS "server;fuzz" TIMEOUT 400)
endif()
