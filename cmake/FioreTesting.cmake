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
  # A list passed through gtest_discover_tests' PROPERTIES loses all but its first element
  # unless its separators are escaped.
  string(REPLACE ";" "\\;" labels_escaped "${T_LABELS}")
  # ctest names carry the suite's module: fiore_tests_planner_base -> "planner_base.Suite.Case",
  # so `ctest -R '^robots\.'` selects one module.
  string(REGEX REPLACE "^fiore_tests_" "" prefix "${name}")
  gtest_discover_tests(${name}
    TEST_PREFIX "${prefix}."
    DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS "${labels_escaped}" TIMEOUT ${T_TIMEOUT})
endfunction()
