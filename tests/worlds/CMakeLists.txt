# tests for worlds/ (owned by the worlds work)
fiore_add_gtest(fiore_tests_worlds
  LABELS unit
  SOURCES test_spec.cpp test_generator.cpp
  LIBS fiore::worlds nlohmann_json::nlohmann_json)
