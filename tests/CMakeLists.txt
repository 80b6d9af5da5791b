# Test suite: `ctest --test-dir build` runs all; `-L unit` / `-L scenario` select by label.
include(FioreTesting)
add_subdirectory(core)
add_subdirectory(robots)
add_subdirectory(worlds)
add_subdirectory(perception)
add_subdirectory(twin)
add_subdirectory(planner)
add_subdirectory(coordinator)
add_subdirectory(hardware)
add_subdirectory(server)

# Repository hygiene: module dependency rules (docs/ARCHITECTURE.md) and formatting.
add_test(NAME repo.dependency_rules COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/check_dependencies.sh)
set_tests_properties(repo.dependency_rules PROPERTIES LABELS "unit;repo")
add_test(NAME repo.format COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/format.sh)
set_tests_properties(repo.format PROPERTIES LABELS "unit;repo")

# The command line, end to end (exit codes, outputs, error messages).
add_test(NAME cli.end_to_end
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/cli_test.sh $<TARGET_FILE:fiore>
          ${CMAKE_CURRENT_BINARY_DIR}/cli_scratch)
set_tests_properties(cli.end_to_end PROPERTIES LABELS "unit;cli" TIMEOUT 120)
