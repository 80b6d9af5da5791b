# coordinator/journal: the SQLite mission journal (WAL, committed per record, resume after a
# crash) and the end-of-mission report (JSON, text, top-down PNG of the run).
# sqlite3, nlohmann_json and OpenCV stay in the .cpp files.
find_package(SQLite3 REQUIRED)
add_library(fiore_coordinator_journal
  journal.cpp
  report.cpp
  report_png.cpp
)
add_library(fiore::coordinator_journal ALIAS fiore_coordinator_journal)
target_link_libraries(fiore_coordinator_journal
  PUBLIC fiore::core fiore::worlds
  PRIVATE fiore::options SQLite::SQLite3 nlohmann_json::nlohmann_json fiore::opencv)
