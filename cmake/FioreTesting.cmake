# fiore_add_gtest(<name> LABELS <labels...> SOURCES <files...> LIBS <targets...> [TIMEOUT s])
# One GoogleTest executable; each TEST becomes a ctest test carrying the labels.
include(GoogleTest)
function(fiore_add_gtest name)
  cmake_parse_arguments(T "" "TIMEOUT" "LABELS;SOURCES;LIBS" ${ARGN})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 120)
  endif()
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE fiore::options GTest::gtest_main ${T_LIBS})
  target_compile_definitions(${name} PRIVATE
    FIORE_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  # ctest names carry the suite's module: fiore_tests_planner_base -> "planner_base.Suite.Case",
  # so `ctest -R '^robots\.'` selects one module.
  string(REGEX REPLACE "^fiore_tests_" "" prefix "${name}")
  gtest_discover_tests(${name}
    TEST_PREFIX "${prefix}."
    DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT ${T_TIMEOUT})
  # Labels are set by a script of our own that runs after the discovered tests are defined:
  # gtest_discover_tests' PROPERTIES flattens a list value (LABELS "unit;server" became
  # "LABELS unit server", which dropped the second label and the properties after it).
  set(label_script "${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake")
  file(WRITE "${label_script}"
    "if(${name}_TESTS)\n"
    "  set_tests_properties(\${${name}_TESTS} PROPERTIES LABELS \"${T_LABELS}\")\n"
    "endif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${label_script}")
endfunction()
