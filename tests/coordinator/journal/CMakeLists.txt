# tests for coordinator/journal: schema, round trips, crash safety (fork + SIGKILL), errors,
# report figures against independent computations, JSON, PNG colours.
find_package(SQLite3 REQUIRED)
fiore_add_gtest(fiore_tests_coordinator_journal
  LABELS unit
  SOURCES journal_test.cpp report_test.cpp
  LIBS fiore::coordinator_journal fiore::worlds SQLite::SQLite3 nlohmann_json::nlohmann_json
       fiore::opencv)
