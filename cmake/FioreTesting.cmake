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
  gtest_discover_tests(${name}
    DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS "${T_LABELS}" TIMEOUT ${T_TIMEOUT})
endfunction()
