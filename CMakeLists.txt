cmake_minimum_required(VERSION 3.25)
project(fiore VERSION 0.1.0 LANGUAGES CXX)

# fiore: digital twin and planning service for a zucchini-flower harvesting mobile manipulator.
# Module layout and dependency rules: docs/ARCHITECTURE.md.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# Binaries land at the top of the build tree: build/fiore, build/fiore_tests_*.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

option(FIORE_WERROR "Treat compiler warnings as errors" OFF)
option(FIORE_BUILD_TESTS "Build the test suite" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
include(FioreOptions)
include(FioreDependencies)

enable_testing()

add_subdirectory(core)
add_subdirectory(robots)
add_subdirectory(worlds)
add_subdirectory(perception)
add_subdirectory(twin)
add_subdirectory(planner)
add_subdirectory(coordinator)
add_subdirectory(hardware)
add_subdirectory(server)
add_subdirectory(apps)
if(FIORE_BUILD_TESTS)
  add_subdirectory(tests)
endif()
add_subdirectory(bench)
