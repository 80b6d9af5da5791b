# tests for core/ (owned by the core work). Test names start with "core" so `ctest -R core`
# selects them.
fiore_add_gtest(fiore_tests_core
  LABELS unit
  SOURCES mesh_test.cpp model_test.cpp model_errors_test.cpp srdf_test.cpp
  LIBS fiore::core)
