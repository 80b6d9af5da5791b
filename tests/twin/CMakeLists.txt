# twin/ tests. Unit tests run on a small generated world; `scenario` tests use the default world.
fiore_add_gtest(fiore_tests_twin LABELS unit
  SOURCES physics_test.cpp actuators_test.cpp plants_test.cpp sensors_test.cpp render_test.cpp
    hooks_test.cpp peduncle_test.cpp prefetch_test.cpp crush_test.cpp
  LIBS fiore::twin fiore::opencv)
# The twin's referee (apps/twin_referee.cpp, compiled in: it lives in the fiore executable).
fiore_add_gtest(fiore_tests_twin_referee LABELS unit
  SOURCES referee_test.cpp ${PROJECT_SOURCE_DIR}/apps/twin_referee.cpp
  LIBS fiore::twin)
fiore_add_gtest(fiore_tests_twin_scenario LABELS scenario
  SOURCES scenario_test.cpp
  LIBS fiore::twin fiore::opencv TIMEOUT 600)
