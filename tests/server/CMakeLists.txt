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
  set_tests_properties(server.python_client PROPERTIES LABELS "unit;server" TIMEOUT 300)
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

# The same server tests with the server's own code (protocol + service + transport) and the test
# compiled under AddressSanitizer + UndefinedBehaviorSanitizer, linked against the normal builds
# of the other modules: CI gets the sanitizer run for about two minutes of extra compilation
# instead of a whole second build tree. Uninstrumented libraries are not checked themselves, and
# their std::vector code cannot maintain container-overflow annotations, hence that one check
# is off. The full-tree sanitizer build remains `cmake --preset asan` (see the top of this file).
option(FIORE_SANITIZED_SERVER_TESTS "Also build and run the server tests under ASan + UBSan" ON)
if(FIORE_SANITIZED_SERVER_TESTS)
  set(FIORE_SANITIZE_FLAGS -g1 -fsanitize=address,undefined -fno-sanitize-recover=undefined
                           -fno-omit-frame-pointer)
  set(server_dir ${CMAKE_SOURCE_DIR}/server)
  add_library(fiore_server_sanitized STATIC
    ${server_dir}/framing.cpp ${server_dir}/jsonrpc.cpp ${server_dir}/params.cpp
    ${server_dir}/base64.cpp ${server_dir}/service.cpp ${server_dir}/server.cpp)
  # Eigen switches to its own offset-pointer aligned allocator under ASan
  # (!__SANITIZE_ADDRESS__ in Eigen/src/Core/util/Memory.h); the uninstrumented libraries use
  # plain malloc, and a vector allocated on one side and freed on the other would corrupt the
  # heap. glibc's malloc is 16-byte aligned on x86-64, which is all Eigen needs without AVX.
  set(FIORE_SANITIZE_DEFINES EIGEN_MALLOC_ALREADY_ALIGNED=1)
  target_compile_options(fiore_server_sanitized PRIVATE ${FIORE_SANITIZE_FLAGS})
  target_compile_definitions(fiore_server_sanitized PRIVATE ${FIORE_SANITIZE_DEFINES})
  target_link_libraries(fiore_server_sanitized
    PUBLIC fiore::core nlohmann_json::nlohmann_json
    PRIVATE fiore::options fiore_asio fiore::planner_arm fiore::planner_collision
            fiore::planner_base fiore::perception fiore::robots fiore::worlds fiore::opencv)
  add_executable(fiore_tests_server_sanitized server_test.cpp)
  target_compile_options(fiore_tests_server_sanitized PRIVATE ${FIORE_SANITIZE_FLAGS})
  target_link_options(fiore_tests_server_sanitized PRIVATE -fsanitize=address,undefined)
  target_link_libraries(fiore_tests_server_sanitized PRIVATE fiore::options GTest::gtest_main
    fiore_server_sanitized fiore::robots fiore::worlds fiore::opencv nlohmann_json::nlohmann_json)
  target_compile_definitions(fiore_tests_server_sanitized PRIVATE ${FIORE_SANITIZE_DEFINES}
    FIORE_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  # One ctest test for the whole binary: the per-case tests above already localize failures.
  add_test(NAME server.sanitized COMMAND fiore_tests_server_sanitized)
  set_tests_properties(server.sanitized PROPERTIES LABELS "unit;server;sanitizer" TIMEOUT 600
    ENVIRONMENT "ASAN_OPTIONS=detect_container_overflow=0:detect_leaks=1:abort_on_error=0;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
endif()
