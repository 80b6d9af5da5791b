#tests / coordinator / localization : the EKF, its motion model and the scan matcher.Unit tests use
#synthetic maps and a small generated world driven in the twin(realistic scans and odometry).
fiore_add_gtest(fiore_tests_coordinator_localization LABELS unit SOURCES
                    motion_model_test.cpp scan_matcher_test.cpp localizer_test.cpp LIBS
                        fiore::coordinator_localization fiore::twin)
# The default greenhouse, a long drive with heavy slip and a dropped crate (~10-20 s).
fiore_add_gtest(fiore_tests_coordinator_localization_scenario LABELS scenario
  SOURCES scenario_test.cpp
  LIBS fiore::coordinator_localization fiore::twin TIMEOUT 300)
