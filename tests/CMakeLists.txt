# Test suite: `ctest --test-dir build` runs all; `-L unit` / `-L scenario` select by label.
include(FioreTesting)
add_subdirectory(core)
add_subdirectory(robots)
add_subdirectory(worlds)

# Repository hygiene: module dependency rules (docs/ARCHITECTURE.md) and formatting.
add_test(NAME repo.dependency_rules COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/check_dependencies.sh)
set_tests_properties(repo.dependency_rules PROPERTIES LABELS "unit;repo")
add_test(NAME repo.format COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/format.sh)
set_tests_properties(repo.format PROPERTIES LABELS "unit;repo")
